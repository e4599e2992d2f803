"""``python -m dem_check``: bad input is one ``error:`` line and exit 2; results are complete."""

import os
import subprocess
import sys

import h5py
import numpy as np
import pytest

from dem_check import yade_available
from dem_check.runner import INSTALL_HINT

needs_yade = pytest.mark.skipif(not yade_available("double"),
                                reason=f"YADE (double build) not installed; {INSTALL_HINT}")

SCENE = """\
[network]
nx = 6
ny = 6
[boundary_layer]
rows = 6
[grains]
eps0 = 0.05
"""


def dem_check(*args, env=None, timeout=300):
    full_env = dict(os.environ)
    full_env.update(env or {})
    return subprocess.run([sys.executable, "-m", "dem_check", *args], capture_output=True,
                          text=True, timeout=timeout, env=full_env)


def netmodel(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "netmodel", *args], capture_output=True,
                          text=True, timeout=timeout)


def assert_input_error(proc, *fragments):
    """Exit 2, exactly one stderr line 'error: ...' containing the fragments, no traceback."""
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert "Traceback" not in proc.stderr
    for f in fragments:
        assert f in lines[0], (f, lines[0])


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A scene, two drying results (4 x 4, paper mechanics), a non-netmodel HDF5 file and a
    binary file."""
    d = tmp_path_factory.mktemp("dem_cli")
    scene = d / "scene.toml"
    scene.write_text(SCENE)
    def drying(path, seed):
        proc = netmodel("run", "--out", str(path), "--set", "network.nx=4", "--set",
                        "network.ny=4", "--set", "boundary_layer.rows=4", "--set",
                        "mechanics.model=paper", "--set", "grains.eps0=0.05", "--set",
                        f"disorder.seed={seed}", "--set", "output.snapshots=[0.9, 0.8]")
        assert proc.returncode == 0, proc.stderr
        return path

    # Seed 1: the breakthrough snapshot loads the lattice. Seed 0: its pressures are all
    # zero (the BT burst left the cluster with flat menisci), snapshots 0 and 1 are loaded.
    result = drying(d / "drying.h5", 1)
    flat_bt = drying(d / "drying_flat_bt.h5", 0)
    other = d / "other.h5"
    with h5py.File(other, "w") as h5:
        h5.create_dataset("x", data=[1.0])
    garbage = d / "garbage.bin"
    garbage.write_bytes(bytes(range(256)) * 4)
    return dict(dir=d, scene=scene, result=result, flat_bt=flat_bt, other=other,
                garbage=garbage)


def test_missing_source(tmp_path):
    assert_input_error(dem_check("run", str(tmp_path / "nope.toml"), "--out",
                                 str(tmp_path / "o.h5")), "does not exist")


def test_source_is_a_folder(tmp_path):
    assert_input_error(dem_check("run", str(tmp_path), "--out", str(tmp_path / "o.h5")),
                       "is a folder")


def test_unreadable_source(files, tmp_path):
    assert_input_error(dem_check("run", str(files["garbage"]), "--out", str(tmp_path / "o.h5")),
                       "garbage.bin")


def test_hdf5_that_is_not_a_result(files, tmp_path):
    assert_input_error(dem_check("run", str(files["other"]), "--out", str(tmp_path / "o.h5")),
                       "not a netmodel result")


def test_bad_snapshot_index(files, tmp_path):
    proc = dem_check("run", str(files["result"]), "--snapshot", "7", "--out",
                     str(tmp_path / "o.h5"))
    assert_input_error(proc, "--snapshot 7 does not exist", "breakthrough")


def test_negative_snapshot_index(files, tmp_path):
    assert_input_error(dem_check("run", str(files["result"]), "--snapshot", "-1", "--out",
                                 str(tmp_path / "o.h5")), "--snapshot")


def test_snapshot_on_a_scene(files, tmp_path):
    assert_input_error(dem_check("run", str(files["scene"]), "--snapshot", "0", "--out",
                                 str(tmp_path / "o.h5")), "--snapshot applies to result files")


def test_snapshot_without_load(files, tmp_path):
    with h5py.File(files["flat_bt"], "r") as h5:
        assert h5["snapshots/2"].attrs["kind"] == "breakthrough"
        assert not np.any(h5["snapshots/2/pressure"][()])  # precondition of this test
    assert_input_error(dem_check("run", str(files["flat_bt"]), "--snapshot", "2", "--out",
                                 str(tmp_path / "o.h5")), "zero pressure")


def test_load_on_a_result(files, tmp_path):
    assert_input_error(dem_check("run", str(files["result"]), "--load", "random", "--out",
                                 str(tmp_path / "o.h5")), "--load")


def test_bad_kind(files, tmp_path):
    assert_input_error(dem_check("run", str(files["scene"]), "--kind", "grid", "--out",
                                 str(tmp_path / "o.h5")), "--kind")


def test_bad_timeout(files, tmp_path):
    assert_input_error(dem_check("run", str(files["scene"]), "--timeout", "0", "--out",
                                 str(tmp_path / "o.h5")), "--timeout")


def test_invalid_scene_key(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[grains]\neps0 = 0.9\n")
    assert_input_error(dem_check("run", str(bad), "--out", str(tmp_path / "o.h5")),
                       "grains.eps0")


def test_radius_must_equal_a(tmp_path):
    bad = tmp_path / "r.toml"
    bad.write_text(SCENE + "radius = 1.2e-6\n")
    assert_input_error(dem_check("run", str(bad), "--out", str(tmp_path / "o.h5")),
                       "grains.radius")


def test_existing_output_needs_overwrite(files, tmp_path):
    out = tmp_path / "o.h5"
    out.write_bytes(b"keep me")
    assert_input_error(dem_check("run", str(files["scene"]), "--out", str(out)), "--overwrite")
    assert out.read_bytes() == b"keep me"
    assert_input_error(dem_check("study", "--quick", "--out", str(out)), "--overwrite")


def test_output_folder_missing(files, tmp_path):
    assert_input_error(dem_check("run", str(files["scene"]), "--out",
                                 str(tmp_path / "no" / "o.h5")), "does not exist")


def test_yade_missing(files, tmp_path):
    env = {"DEM_CHECK_PYTHON": str(tmp_path / "no-python3.11")}
    out = tmp_path / "o.h5"
    assert_input_error(dem_check("run", str(files["scene"]), "--out", str(out), env=env),
                       "apt-get install")
    assert_input_error(dem_check("study", "--quick", "--out", str(out), env=env),
                       "apt-get install")
    assert not out.exists()


@needs_yade
def test_yade_timeout_is_one_line_and_writes_nothing(files, tmp_path):
    out = tmp_path / "o.h5"
    assert_input_error(dem_check("run", str(files["scene"]), "--timeout", "0.05", "--out",
                                 str(out)), "timeout")
    assert not out.exists() and os.listdir(tmp_path) == []


@needs_yade
@pytest.mark.parametrize("kind, model", [("chains", "chain_exact"), ("lattice", "newton_2d")])
def test_run_displacement_has_netmodel_convention(files, tmp_path, kind, model):
    # /dem/displacement must be directly comparable with netmodel's /mechanics/displacement:
    # a netmodel mechanics-only run of the same pressures with the model of the same
    # kinematics agrees to the DEM accuracy (1e-8 relative, see test_dem_vs_netmodel).
    out = tmp_path / "dem.h5"
    proc = dem_check("run", str(files["scene"]), "--kind", kind, "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert os.listdir(tmp_path) == ["dem.h5"]  # no temporary file left
    with h5py.File(out, "r") as h5:
        assert h5.attrs["format"] == "dem_check.run/1" and h5.attrs["kind"] == kind
        assert h5["dem"].attrs["status"] == "converged"
        u_dem = h5["dem/displacement"][()]
        pressure = h5["input/pressure"][()]
        for name in ("paper_s1", "paper_s4", "paper_s16", "chain_exact", "newton_2d"):
            assert f"{kind}_displacement_max" in h5["netmodel"][name].attrs
    assert u_dem.shape == (7, 7, 2)
    np.save(tmp_path / "p.npy", pressure)
    scene = tmp_path / "mech.toml"
    scene.write_text(SCENE + f'[mechanics]\nmodel = "{model}"\n'
                     '[run]\nmode = "mechanics"\npressure_file = "p.npy"\n')
    proc = netmodel("run", str(scene), "--out", str(tmp_path / "nm.h5"))
    assert proc.returncode == 0, proc.stderr
    with h5py.File(tmp_path / "nm.h5", "r") as h5:
        u_nm = h5["mechanics/displacement"][()]
    assert u_nm.shape == u_dem.shape
    scale = np.max(np.linalg.norm(u_dem, axis=-1))
    assert np.max(np.linalg.norm(u_nm - u_dem, axis=-1)) / scale < 1e-8
    # The finger pulls the tip particles apart along x and the medium down into the
    # liquid: the sign convention is visible in the DEM field itself (y down).
    tip_left, tip_right = u_dem[3, 3, 0], u_dem[3, 4, 0]
    assert tip_left < 0 < tip_right


@needs_yade
def test_run_on_a_result_file(files, tmp_path):
    out = tmp_path / "r.h5"
    proc = dem_check("run", str(files["result"]), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    with h5py.File(out, "r") as h5, h5py.File(files["result"], "r") as src:
        snap = int(h5.attrs["snapshot"])
        assert h5.attrs["source_type"] == "result" and h5.attrs["load"] == "snapshot"
        assert np.array_equal(h5["input/pressure"][()],
                              src[f"snapshots/{snap}/pressure"][()])
        assert h5["dem/displacement"].shape == src["mechanics/displacement"].shape
        assert src[f"snapshots/{snap}"].attrs["kind"] == "breakthrough"
        assert h5["netmodel/stored"].attrs["model"] == "paper"
        assert h5["input/pressure"].attrs["stored_mechanics"] == "compared"
        assert "yade_tolerance/run_time_s" in h5


@needs_yade
def test_run_on_a_result_with_flat_breakthrough(files, tmp_path):
    # Default snapshot: breakthrough unless its pressures are all zero, then the latest
    # loaded one (here saturation snapshot 1). Its stored mechanics belong to the last
    # event, not to its pressure, so they are not compared.
    out = tmp_path / "r.h5"
    proc = dem_check("run", str(files["flat_bt"]), "--kind", "chains", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    with h5py.File(out, "r") as h5:
        assert h5.attrs["snapshot"] == 1
        assert h5["input/pressure"].attrs["stored_mechanics"].startswith("skipped")
        assert "stored" not in h5["netmodel"]
        assert "yade_tolerance" not in h5  # chains: no tolerance curve


@needs_yade
def test_study_quick_layout(tmp_path):
    out = tmp_path / "study.h5"
    proc = dem_check("study", "--quick", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    with h5py.File(out, "r") as h5:
        assert h5.attrs["format"] == "dem_check.study/1" and h5.attrs["quick"]
        st = h5["stability"]
        lam = st["min_eigenvalue_over_K"][()]
        assert lam.shape == (st["eps0"].size, st["n"].size)
        np.testing.assert_allclose(lam, st["min_eigenvalue_over_K_closed_form"][()],
                                   atol=1e-12)
        points = [dict(g.attrs) for g in st["dem"].values()]
        assert {p["predicted"] for p in points} == {"stable", "unstable"}
        assert all(p["confirmed"] for p in points)
        for name, case in h5["cases"].items():
            for kind in ("dem_lattice", "dem_chains"):
                assert case[kind]["displacement"].shape == case["input/forces"].shape
            assert "chains_displacement_max" in case["netmodel/paper_s1"].attrs
        t = h5["error_vs_time"]
        methods = {m.decode() if isinstance(m, bytes) else m for m in t["method"][()]}
        assert {"paper_s1", "newton_2d", "yade_tol_1e-03"} <= methods
        assert np.all(t["time_s"][()] > 0)
