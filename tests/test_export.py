"""ParaView export (netmodel.export.export_vtk) against the HDF5 result it was made from.

Small real result files are made by the CLI (8 x 6 pores, one saturation snapshot plus the
breakthrough one); every written file is read back with pyvista and compared with the HDF5
arrays exactly (the export copies values, it computes nothing but geometry).
"""

import subprocess
import sys
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np
import pytest

pv = pytest.importorskip("pyvista")

from netmodel.drying import front_depth  # noqa: E402
from netmodel.errors import InputFileError  # noqa: E402
from netmodel.export import export_vtk  # noqa: E402

NX, NY = 8, 6
SMALL = ["--set", f"network.nx={NX}", "--set", f"network.ny={NY}",
         "--set", "boundary_layer.rows=4", "--set", "output.snapshots=[0.9]"]
DEFORMABLE = ["--set", "mechanics.model=paper", "--set", "grains.eps0=0.05"]


def run_netmodel(out: Path, *extra: str) -> Path:
    cmd = [sys.executable, "-m", "netmodel", "run", "--out", str(out), *SMALL, *extra]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return out


class Export:
    """A result file, its export and the parsed .pvd."""

    def __init__(self, h5_path: Path, out_dir: Path):
        self.h5_path = h5_path
        self.out_dir = out_dir
        self.files = export_vtk(h5_path, out_dir)
        self.h5 = h5py.File(h5_path, "r")
        scene = tomllib.loads(self.h5.attrs["scene"])
        self.a = scene["network"]["lattice_spacing"] / 2.0
        self.eps0 = scene["grains"]["eps0"]
        self.R = scene["grains"]["radius"]
        root = ET.parse(self.files[0]).getroot()
        self.entries = [ds.attrib for ds in root.iter("DataSet")]

    def groups(self) -> list[str]:
        return list(dict.fromkeys(e["group"] for e in self.entries))

    def mesh(self, group: str, name: str):
        (entry,) = [e for e in self.entries if e["group"] == group and e["name"] == name]
        return pv.read(self.out_dir / entry["file"])

    def snapshot_keys(self) -> list[str]:
        return sorted(self.h5["snapshots"], key=int)


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    base = tmp_path_factory.mktemp("export")
    rigid = Export(run_netmodel(base / "rigid.h5"), base / "vtk_rigid")
    deformable = Export(run_netmodel(base / "deformable.h5", *DEFORMABLE),
                        base / "nested" / "vtk_def")
    yield {"rigid": rigid, "deformable": deformable}
    rigid.h5.close()
    deformable.h5.close()


@pytest.fixture(params=["rigid", "deformable"])
def ex(request, results):
    return results[request.param]


def test_pvd_lists_every_snapshot_then_the_final_state(ex):
    assert ex.files[0] == ex.out_dir / f"{ex.h5_path.stem}.pvd"
    keys = ex.snapshot_keys()
    assert len(keys) == 2  # S = 0.9 and breakthrough
    assert ex.groups() == [f"s{int(k):03d}" for k in keys] + ["final"]
    times = [float(e["timestep"]) for e in ex.entries]
    assert times == sorted(times)  # non-decreasing: breakthrough and final share t~
    for k in keys:
        snap_times = {float(e["timestep"]) for e in ex.entries if e["group"] == f"s{int(k):03d}"}
        assert snap_times == {ex.h5[f"snapshots/{k}"].attrs["time_nd"]}
    final_times = {float(e["timestep"]) for e in ex.entries if e["group"] == "final"}
    assert final_times == {ex.h5["series/time_nd"][-1]}
    assert float(ex.entries[0]["timestep"]) < final_times.pop()
    # the returned list is exactly the pvd plus the files it references, all present
    listed = [ex.out_dir / e["file"] for e in ex.entries]
    assert ex.files[1:] == listed
    assert all(p.is_file() for p in ex.files)
    # no temporary file is left behind
    assert sorted(ex.out_dir.iterdir()) == sorted(ex.files)


def test_parts_per_timestep(ex):
    deformable = "mechanics" in ex.h5
    expected = [("0", "pores"), ("1", "particles"), ("2", "throats")] if deformable \
        else [("0", "pores"), ("2", "throats")]
    for group in ex.groups():
        parts = [(e["part"], e["name"]) for e in ex.entries if e["group"] == group]
        assert parts == expected


def test_every_file_reads_back_with_field_data(ex):
    scene = ex.h5.attrs["scene"]
    for entry in ex.entries:
        mesh = pv.read(ex.out_dir / entry["file"])
        assert mesh.n_cells > 0
        assert mesh.field_data["scene"][0] == scene
        assert mesh.field_data["time_nd"][0] == float(entry["timestep"])
        if entry["group"] == "final":
            assert mesh.field_data["kind"][0] == "final"
            assert mesh.field_data["saturation"][0] == ex.h5["series/saturation"][-1]
        else:
            snap = ex.h5[f"snapshots/{int(entry['group'][1:])}"]
            assert mesh.field_data["kind"][0] == snap.attrs["kind"]
            assert mesh.field_data["saturation"][0] == snap.attrs["saturation"]


def test_pvd_opens_as_a_time_series(ex):
    reader = pv.get_reader(ex.files[0])
    times = sorted({float(e["timestep"]) for e in ex.entries})
    np.testing.assert_array_equal(reader.time_values, times)
    reader.set_active_time_value(times[0])
    data = reader.read()
    first = [e for e in ex.entries if e["group"] == "s000"]
    assert data.n_blocks == len(first)  # pyvista's own PVD reader ignores the names
    np.testing.assert_array_equal(data[0].cell_data["liquid"],
                                  ex.h5["snapshots/0/liquid"][()].ravel())


def test_pore_cells_match_snapshots_exactly(ex):
    for k in ex.snapshot_keys():
        snap = ex.h5[f"snapshots/{k}"]
        grid = ex.mesh(f"s{int(k):03d}", "pores")
        assert grid.n_cells == NX * NY
        assert grid.cell_data["liquid"].dtype == np.uint8
        np.testing.assert_array_equal(grid.cell_data["liquid"], snap["liquid"][()].ravel())
        np.testing.assert_array_equal(grid.cell_data["cluster"], snap["cluster"][()].ravel())
        np.testing.assert_array_equal(grid.cell_data["pressure"], snap["pressure"][()].ravel())
        depth = snap["front_depth"][()]
        front = grid.cell_data["front"].reshape(NY, NX)
        for i in range(NX):
            rows = np.flatnonzero(front[:, i])
            assert rows.tolist() == ([] if depth[i] < 0 else [depth[i]])
        assert grid.field_data["pressure_source"][0] == f"/snapshots/{k}/pressure"


def test_pore_cell_index_is_the_flat_pore_index(ex):
    grid = ex.mesh("final", "pores")
    a = ex.a
    centres = grid.cell_centers().points
    i, j = 5, 3  # chosen by hand
    np.testing.assert_allclose(centres[j * NX + i], [11 * a, -7 * a, 0.0], rtol=0, atol=1e-18)
    jj, ii = np.mgrid[0:NY, 0:NX]
    np.testing.assert_allclose(centres[:, 0], ((2 * ii + 1) * a).ravel(), rtol=0, atol=1e-18)
    np.testing.assert_allclose(centres[:, 1], (-(2 * jj + 1) * a).ravel(), rtol=0, atol=1e-18)
    # same numbering as /series/invaded_pore: every event empties exactly the pores listed
    invaded = ex.h5["series/invaded_pore"][1:]
    air = np.flatnonzero(grid.cell_data["liquid"] == 0)
    assert sorted(invaded.tolist()) == air.tolist()


def test_final_state_fields(ex):
    grid = ex.mesh("final", "pores")
    liquid = ex.h5["final/liquid"][()]
    np.testing.assert_array_equal(grid.cell_data["liquid"], liquid.ravel())
    np.testing.assert_array_equal(grid.cell_data["cluster"], ex.h5["final/cluster"][()].ravel())
    np.testing.assert_array_equal(grid.cell_data["front"].reshape(NY, NX),
                                  np.arange(NY)[:, None] == front_depth(liquid)[None, :])
    if "mechanics/pressure" in ex.h5:
        np.testing.assert_array_equal(grid.cell_data["pressure"],
                                      ex.h5["mechanics/pressure"][()].ravel())
        assert grid.field_data["pressure_source"][0] == "/mechanics/pressure"
    else:
        assert not np.any(grid.cell_data["pressure"])
        assert "zeros" in grid.field_data["pressure_source"][0]


def test_rigid_runs_have_no_particles(results):
    ex = results["rigid"]
    assert not any(e["name"] == "particles" for e in ex.entries)


def particle_checks(ex, group, displacement):
    cloud = ex.mesh(group, "particles")
    assert cloud.n_points == (NY + 1) * (NX + 1)
    spacing = 2 * ex.a * (1 - ex.eps0)  # 2a - h0
    I, J = 3, 4  # chosen by hand
    idx = J * (NX + 1) + I
    np.testing.assert_allclose(cloud.points[idx], [3 * spacing, -4 * spacing, 0.0],
                               rtol=1e-15, atol=0)
    u = cloud.point_data["displacement"]
    np.testing.assert_array_equal(u[:, 0], displacement[..., 0].ravel())
    np.testing.assert_array_equal(u[:, 1], -displacement[..., 1].ravel())  # y down -> y up
    assert not np.any(u[:, 2])
    np.testing.assert_allclose(cloud.point_data["displacement_over_R"],
                               np.hypot(displacement[..., 0], displacement[..., 1]).ravel()
                               / ex.R, rtol=1e-15, atol=0)
    return cloud


def test_particles_positions_and_displacement_sign(results):
    ex = results["deformable"]
    for k in ex.snapshot_keys():
        particle_checks(ex, f"s{int(k):03d}", ex.h5[f"snapshots/{k}/mechanics/displacement"][()])
    d = ex.h5["mechanics/displacement"][()]
    cloud = particle_checks(ex, "final", d)
    # a particle the file moves down (u_y > 0, y down) moves down in VTK too
    J, I = np.unravel_index(np.argmax(d[..., 1]), d.shape[:2])
    assert d[J, I, 1] > 0
    assert cloud.point_data["displacement"][J * (NX + 1) + I, 1] == -d[J, I, 1] < 0


def test_throat_lines(ex):
    n_v, n_h = NY * NX, NY * (NX - 1)
    initial = np.concatenate([ex.h5["network/throat_radius_initial_vertical"][()].ravel(),
                              ex.h5["network/throat_radius_initial_horizontal"][()].ravel()])
    a = ex.a
    for group in ex.groups():
        lines = ex.mesh(group, "throats")
        assert lines.n_cells == n_v + n_h
        np.testing.assert_array_equal(lines.cell_data["orientation"],
                                      np.r_[np.zeros(n_v), np.ones(n_h)])
        np.testing.assert_array_equal(lines.cell_data["radius_initial"], initial)
        if group == "final":
            prefix = "network/"
        else:
            prefix = f"snapshots/{int(group[1:])}/"
            if prefix + "throat_radius_vertical" not in ex.h5:
                prefix = "network/throat_radius_initial_"
        radius = np.concatenate([ex.h5[prefix + "throat_radius_vertical"][()].ravel(),
                                 ex.h5[prefix + "throat_radius_horizontal"][()].ravel()]) \
            if not prefix.endswith("initial_") else initial
        np.testing.assert_array_equal(lines.cell_data["radius"], radius)

        def ends(cell):
            return sorted(map(tuple, np.round(lines.get_cell(cell).points / a, 9)))

        i, j = 2, 0  # top-face throat of column 2: from y = 0 down to pore (2, 0)
        assert ends(j * NX + i) == sorted([(5.0, 0.0, 0.0), (5.0, -1.0, 0.0)])
        i, j = 4, 3  # vertical: pores (4, 2) and (4, 3)
        assert ends(j * NX + i) == sorted([(9.0, -5.0, 0.0), (9.0, -7.0, 0.0)])
        i, j = 6, 5  # horizontal: pores (6, 5) and (7, 5)
        assert ends(n_v + j * (NX - 1) + i) == sorted([(13.0, -11.0, 0.0), (15.0, -11.0, 0.0)])


def test_deformable_radii_change(results):
    ex = results["deformable"]
    lines = ex.mesh("final", "throats")
    assert np.any(lines.cell_data["radius"] != lines.cell_data["radius_initial"])


def test_mechanics_only_result(tmp_path):
    np.save(tmp_path / "p.npy", np.full((NY, NX), -2000.0))
    h5_path = run_netmodel(tmp_path / "mech.h5", *DEFORMABLE, "--set", "run.mode=mechanics",
                           "--set", f"run.pressure_file={tmp_path / 'p.npy'}")
    ex = Export(h5_path, tmp_path / "vtk")
    assert ex.groups() == ["final"]
    assert [e["name"] for e in ex.entries] == ["pores", "particles", "throats"]
    grid = ex.mesh("final", "pores")
    np.testing.assert_array_equal(grid.cell_data["pressure"], np.full(NY * NX, -2000.0))
    assert "liquid" not in grid.cell_data
    particle_checks(ex, "final", ex.h5["mechanics/displacement"][()])
    ex.h5.close()


def test_export_overwrites_a_previous_export(results, tmp_path):
    ex = results["rigid"]
    first = export_vtk(ex.h5_path, tmp_path)
    assert export_vtk(str(ex.h5_path), str(tmp_path)) == first
    assert sorted(tmp_path.iterdir()) == sorted(first)


@pytest.mark.parametrize("make", ["missing", "text", "bare_h5", "drying_without_series"])
def test_bad_input_raises_input_file_error(tmp_path, make):
    path = tmp_path / "bad.h5"
    if make == "text":
        path.write_text("not hdf5\n")
    elif make == "bare_h5":
        with h5py.File(path, "w") as h5:
            h5["x"] = np.zeros(3)
    elif make == "drying_without_series":
        with h5py.File(path, "w") as h5:
            h5.attrs["scene"] = f"[network]\nnx = {NX}\nny = {NY}\nlattice_spacing = 2e-6\n" \
                                "[grains]\neps0 = 0.05\nradius = 1e-6\n"
            h5["network/throat_radius_initial_vertical"] = np.ones((NY, NX))
            h5["network/throat_radius_initial_horizontal"] = np.ones((NY, NX - 1))
    with pytest.raises(InputFileError) as info:
        export_vtk(path, tmp_path / "out")
    message = str(info.value)
    assert str(path) in message and "\n" not in message
    assert not (tmp_path / "out").exists()


def test_import_needs_no_pyvista():
    code = "import sys, netmodel.export; assert 'pyvista' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_missing_pyvista_is_a_netmodel_error(results, tmp_path, monkeypatch):
    from netmodel.errors import NetmodelError

    monkeypatch.setitem(sys.modules, "pyvista", None)  # makes `import pyvista` fail
    with pytest.raises(NetmodelError, match="pip install pyvista"):
        export_vtk(results["rigid"].h5_path, tmp_path)
