"""The Python API and the result schema: run, load, Scene, Result, the writer's checks."""

import subprocess
import sys

import h5py
import numpy as np
import pytest

import netmodel
from netmodel import schema
from netmodel.errors import InputFileError, SceneError
from netmodel.results import write_result

from conftest import run_cli

SMALL = dict(network__nx=10, network__ny=8, boundary_layer__rows=4)


def test_public_names_and_version():
    assert set(netmodel.__all__) >= {"run", "load", "Scene", "Result", "Medium", "__version__"}
    from importlib.metadata import version

    assert netmodel.__version__ == version("netmodel")
    proc = run_cli("--version")
    assert proc.returncode == 0 and proc.stdout.strip() == f"netmodel {netmodel.__version__}"


def test_import_is_light():
    """``import netmodel`` loads neither the engine, h5py nor the mechanics."""
    code = ("import sys, netmodel; print(sorted(m for m in ('h5py', 'scipy', 'netmodel.drying',"
            " 'netmodel.mechanics') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]"


def test_scene_load_override_and_toml_round_trip(tmp_path):
    scene = netmodel.Scene.load(overrides=["network.nx=12"])
    changed = scene.override({"disorder.lambda": 0.3}, grains__eps0=0.02)
    assert scene["disorder"]["lambda"] == 0.1  # the original is unchanged
    assert changed["disorder"]["lambda"] == 0.3 and changed["grains"]["eps0"] == 0.02
    path = tmp_path / "s.toml"
    path.write_text(changed.to_toml())
    assert netmodel.Scene.load(path) == changed
    with pytest.raises(SceneError, match="disorder.lamda"):
        scene.override({"disorder.lamda": 0.3})
    with pytest.raises(SceneError, match="disorder.lambda"):
        scene.override({"disorder.lambda": 2.0})


def test_run_write_load_round_trip(tmp_path):
    res = netmodel.run(None, mechanics__model="paper", grains__eps0=0.05,
                       output__snapshots=[0.9], **SMALL)
    assert res.complete and res.stop_reason == "breakthrough"
    out = write_result(tmp_path / "r.h5", res)
    back = netmodel.load(out)
    assert back.scene == res.scene and back.complete and back.stop_reason == "breakthrough"
    for name, values in res.series.items():
        np.testing.assert_array_equal(back.series[name], values)
    assert back.breakthrough == res.breakthrough
    assert [s.kind for s in back.snapshots] == ["saturation", "breakthrough"]
    np.testing.assert_array_equal(back.snapshot().liquid, res.snapshot().liquid)
    np.testing.assert_array_equal(back.snapshots[0].extra["mechanics/displacement"],
                                  res.snapshots[0].extra["mechanics/displacement"])
    np.testing.assert_array_equal(back.mechanics.displacement, res.mechanics.displacement)
    assert back.mechanics_flags["large_displacement_over_R"] == 0.5
    assert back.series.time_nd is back.series["time_nd"]


def test_writer_refuses_what_the_schema_does_not_list(tmp_path):
    res = netmodel.run(None, **SMALL)
    res.series["mystery"] = np.zeros(3)
    with pytest.raises(schema.SchemaError, match="/series/mystery"):
        write_result(tmp_path / "a.h5", res)
    del res.series["mystery"]
    res.final["liquid"] = res.final["liquid"][:-1]  # wrong shape
    with pytest.raises(schema.SchemaError, match="/final/liquid.*shape"):
        write_result(tmp_path / "b.h5", res)
    res = netmodel.run(None, **SMALL)
    del res.network["throat_radius_vertical"]
    with pytest.raises(schema.SchemaError, match="throat_radius_vertical.*missing"):
        write_result(tmp_path / "c.h5", res)
    assert not list(tmp_path.iterdir())  # nothing half-written


def test_every_field_a_run_writes_is_in_the_schema(tmp_path):
    """A rigid, a newton_2d, a quasi-static and a mechanics-only file hold exactly the
    schema's fields (the ``_at_invasion`` series: quasi-static runs only)."""
    cases = {
        "rigid": ["--set", "output.snapshots=[0.9]"],
        "newton": ["--set", "mechanics.model=newton_2d", "--set", "output.snapshots=[0.9]"],
        "quasi_static": ["--set", "mechanics.model=paper",
                         "--set", "mechanics.coupling=quasi_static",
                         "--set", "output.snapshots=[0.9]"],
    }
    small = ["--set", "network.nx=6", "--set", "network.ny=6", "--set", "boundary_layer.rows=3"]
    for name, extra in cases.items():
        out = tmp_path / f"{name}.h5"
        assert run_cli("run", "--out", str(out), *small, *extra).returncode == 0
        with h5py.File(out) as h5:
            kinds, n = schema.validate_file(h5)
            fields = schema.read_all(h5)
        # /resume is written by interrupted runs only (tests/test_resume.py reads it back)
        listed = {f.path for f in schema.FIELDS if set(f.runs) & set(kinds)
                  and not f.path.startswith("/resume")
                  and (name == "quasi_static" or not f.path.endswith("_at_invasion"))}
        assert {schema.field_for(p).path for p in fields} == listed, name


def test_load_rejects_foreign_files(tmp_path):
    bad = tmp_path / "x.h5"
    bad.write_bytes(b"not hdf5")
    with pytest.raises(InputFileError, match="cannot be read as HDF5"):
        netmodel.load(bad)
    with h5py.File(tmp_path / "y.h5", "w") as h5:
        h5["series/time_nd"] = np.zeros(2)
    with pytest.raises(InputFileError, match="scene"):
        netmodel.load(tmp_path / "y.h5")


def test_quiet_and_verbose(tmp_path):
    args = ["run", "--out", str(tmp_path / "r.h5"), "--set", "network.nx=6", "--set",
            "network.ny=6", "--set", "boundary_layer.rows=3", "--overwrite"]
    loud = run_cli("-v", *args)
    assert loud.returncode == 0 and "info: wrote" in loud.stderr
    quiet = run_cli("-q", *args)
    assert quiet.returncode == 0 and quiet.stderr == ""
    after = run_cli(*args, "-v")  # the options work after the command name too
    assert after.returncode == 0 and "info: wrote" in after.stderr


def test_export_command(tmp_path):
    out = tmp_path / "r.h5"
    assert run_cli("run", "--out", str(out), "--set", "network.nx=6", "--set", "network.ny=5",
                   "--set", "boundary_layer.rows=3").returncode == 0
    proc = run_cli("export", str(out), "--vtk", str(tmp_path / "vtk"))
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "vtk" / "r.pvd").exists()
    bad = run_cli("export", str(tmp_path / "missing.h5"), "--vtk", str(tmp_path / "v2"))
    assert bad.returncode == 2 and bad.stderr.startswith("error: ")
    assert len(bad.stderr.strip().splitlines()) == 1


class MinimalCoupling:
    """Exactly the methods of :class:`netmodel.drying.Coupling`, nothing more: widens every
    throat by a fixed 1e-4 relative per event (a made-up deformation)."""

    name = "minimal"

    def __init__(self):
        self.rows = [0]

    def deform(self, model, pressure):
        model.state.throat_radius_vertical *= 1.0 + 1e-4
        model.state.throat_radius_horizontal *= 1.0 + 1e-4
        self.rows.append(len(self.rows))

    def series(self, n_rows):
        return {"open_contacts": np.array(self.rows[:n_rows], dtype=np.int64)}

    def fields(self):
        return {}

    def snapshot_fields(self, model):
        return {}

    def flags(self):
        return {"unstable_events": 0}

    def warnings(self):
        return ["made-up deformation"]


def test_a_coupling_with_exactly_the_protocol_runs():
    from netmodel.drying import Coupling, DryingModel

    coupling = MinimalCoupling()
    assert isinstance(coupling, Coupling)
    scene = netmodel.Scene.load(overrides=["network.nx=8", "network.ny=8",
                                           "boundary_layer.rows=4"]).values
    model = DryingModel(scene, coupling=coupling)
    res = model.run()
    assert res.complete and len(res.series["open_contacts"]) == res.events + 1
    assert res.mechanics_flags == {"unstable_events": 0}
    # the coupling really acted: every throat is wider than at the start
    assert np.all(res.network["throat_radius_vertical"]
                  > res.network["throat_radius_initial_vertical"])


def test_observers_see_every_record():
    seen = []

    class Count:
        def on_advance(self, model, saturation_before, time_before_nd):
            assert model.saturation() < saturation_before

        def on_record(self, model, record):
            seen.append(record.invaded_pore)

    res = netmodel.run(None, observers=[Count()], **SMALL)
    assert seen == list(res.series["invaded_pore"])


def test_requested_stop_gives_the_state_after_the_last_record():
    """A stop requested mid-run (what the CLI's signal handler does) takes effect after the
    next record: the partial result's final pattern is exactly the one its series built."""
    from netmodel.drying import DryingModel

    scene = netmodel.Scene.load(overrides=["network.nx=20", "network.ny=20",
                                           "boundary_layer.rows=10",
                                           "mechanics.model=paper"]).values

    class StopAt:
        def on_advance(self, model, s, t):
            pass

        def on_record(self, model, record):
            if model.state.events == 25:
                model.request_stop()

    res = DryingModel(scene, observers=[StopAt()]).run()
    assert not res.complete and res.stop_reason == "interrupted" and res.events == 25
    liquid = np.ones(400, dtype=bool)
    liquid[res.series["invaded_pore"][1:]] = False
    np.testing.assert_array_equal(res.final["liquid"].ravel(), liquid)
    assert len(np.unique(res.final["cluster"][res.final["liquid"]])) \
        == res.series["cluster_count"][-1]
    assert all(len(v) == 26 for v in res.series.values())
