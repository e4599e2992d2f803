"""Values that pass the types but cannot run: sizes past memory, scales past what a double
holds, unbounded loops; solver breakdowns; unusable pressure files; line breaks in --set.
Bad input is one ``error:`` line naming the key, exit 2; a solver failure one line, exit 1,
the partial result kept."""

import os
import resource
import subprocess
import sys

import h5py
import numpy as np
import pytest

from conftest import SMALL_ARGS, assert_error_line, run_cli

SMALL = SMALL_ARGS


# --------------------------------------------------------------- sizes, memory
@pytest.mark.parametrize("sets, fragments", [
    (["network.nx=99999999999999999999999"], ["network.nx", "<= 1000000000"]),
    (["boundary_layer.rows=1000000000"], ["boundary_layer.rows", "<= 1000000"]),
    (["mechanics.substeps=1000000000000"], ["mechanics.substeps", "<= 1024"]),
    (["mechanics.max_iterations=1000000000000"], ["mechanics.max_iterations", "<= 10000"]),
])
def test_sizes_past_their_bounds_name_the_key(tmp_path, sets, fragments):
    args = [a for s in sets for a in ("--set", s)]
    proc = run_cli("run", "--out", str(tmp_path / "r.h5"), *args)
    assert_error_line(proc, 2, *fragments)
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("sets", [
    ["network.nx=1000000000"],
    ["network.ny=1000000000"],
    ["network.nx=100000", "network.ny=100000"],
])
def test_a_scene_larger_than_the_machine_is_refused_with_its_estimate(tmp_path, sets):
    args = [a for s in sets for a in ("--set", s)]
    proc = run_cli("-v", "run", "--out", str(tmp_path / "r.h5"), *args)
    line = assert_error_line(proc, 2, "needs about", "TiB", "network.nx x network.ny",
                             "--max-memory")
    assert "of this machine" in line
    assert os.listdir(tmp_path) == []


def test_max_memory_sets_the_limit(tmp_path):
    out = tmp_path / "r.h5"
    proc = run_cli("run", "--out", str(out), *SMALL, "--max-memory", "20MiB")
    assert_error_line(proc, 2, "needs about", "MiB", "more than --max-memory 20.0 MiB")
    assert not out.exists()
    assert run_cli("run", "--out", str(out), *SMALL, "--max-memory", "4GiB").returncode == 0
    assert_error_line(run_cli("run", "--out", str(out), *SMALL, "--max-memory", "lots"),
                      2, "--max-memory", "8GiB")


def test_the_estimate_bounds_a_measured_run():
    """The estimate is at least the peak memory of a real run (100 x 100, to breakthrough)
    and within a factor 3 of it."""
    from netmodel.resources import estimate_memory
    from netmodel.scene import resolve_scene

    # VmHWM, the peak of this process's own memory (ru_maxrss would include the peak of
    # the pytest process it was forked from)
    code = ("import netmodel; netmodel.run(None, network__nx=100, "
            "network__ny=100, boundary_layer__rows=100); "
            "print([int(l.split()[1]) * 1024 for l in open('/proc/self/status') "
            "if l.startswith('VmHWM:')][0])")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    peak = int(proc.stdout.split()[-1])
    estimate = estimate_memory(resolve_scene(None, ["network.nx=100", "network.ny=100",
                                                    "boundary_layer.rows=100"]))
    assert peak <= estimate <= 3 * peak, (peak, estimate)


def test_running_out_of_memory_anyway_is_one_line(tmp_path):
    """Past the estimate with --max-memory, a MemoryError is one line, exit 1 (the address
    space is limited to 1.2 GB so that it happens at once, in the 20000-wide boundary
    layer's dense block)."""
    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (1200 << 20, 1200 << 20))

    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-m", "netmodel", "run", "--out",
                           str(tmp_path / "r.h5"), "--set", "network.nx=20000", "--set",
                           "network.ny=2", "--set", "boundary_layer.rows=2", "--max-memory",
                           "1TiB"], capture_output=True, text=True, timeout=300,
                          preexec_fn=limit, env=env)
    assert_error_line(proc, 1, "out of memory")
    assert os.listdir(tmp_path) == []


# ---------------------------------------------------------------------- scales
@pytest.mark.parametrize("key", ["network.lattice_spacing", "fluid.vapour_diffusivity",
                                 "fluid.saturated_vapour_density", "fluid.liquid_density",
                                 "fluid.surface_tension", "grains.young_modulus",
                                 "grains.radius", "mechanics.min_throat_radius"])
@pytest.mark.parametrize("value", ["1e300", "1e-300"])
def test_scales_a_double_cannot_carry_name_the_key(tmp_path, key, value):
    proc = run_cli("run", "--out", str(tmp_path / "r.h5"), *SMALL, "--set", f"{key}={value}")
    assert_error_line(proc, 2, key, "1e-30 .. 1e30")
    assert os.listdir(tmp_path) == []


def test_pore_volume_has_the_cube_of_the_length_range(tmp_path):
    proc = run_cli("run", "--out", str(tmp_path / "r.h5"), *SMALL,
                   "--set", "network.pore_volume=1e-300")
    assert_error_line(proc, 2, "network.pore_volume", "1e-90 .. 1e90")


def test_the_model_is_scale_free_across_the_allowed_range(tmp_path):
    """Every length x 1e-29 / 2e-6 and the fluid at its bounds: the dimensionless result
    is the default's (a wrong power of a scale, or an underflow, would change it)."""
    ref = tmp_path / "ref.h5"
    assert run_cli("run", "--out", str(ref), *SMALL).returncode == 0
    out = tmp_path / "small.h5"
    proc = run_cli("run", "--out", str(out), *SMALL, "--set", "network.lattice_spacing=2e-29",
                   "--set", "network.mean_throat_radius=4e-30", "--set",
                   "fluid.vapour_diffusivity=1e-30", "--set",
                   "fluid.saturated_vapour_density=1e30", "--set", "fluid.liquid_density=1e30")
    assert proc.returncode == 0, proc.stderr
    with h5py.File(ref) as a, h5py.File(out) as b:
        assert np.array_equal(a["series/invaded_pore"][()], b["series/invaded_pore"][()])
        np.testing.assert_allclose(b["series/time_nd"][()], a["series/time_nd"][()],
                                   rtol=1e-6, atol=0)  # rounding of the solves


# ------------------------------------------------------------- solver failures
def test_a_soft_medium_that_breaks_the_vapour_solve_is_a_solver_failure(tmp_path):
    """grains.young_modulus = 1e-30 Pa: the grains fly apart, throat radii span 50 orders,
    the vapour system is not positive definite for CHOLMOD: one line, exit 1, the events
    done so far written with complete = false."""
    from netmodel.vapour import cholmod_available

    if not cholmod_available():
        pytest.skip("needs scikit-sparse's CHOLMOD (SuperLU factorises this system)")
    out = tmp_path / "r.h5"
    proc = run_cli("run", "--out", str(out), *SMALL, "--set", "mechanics.model=paper",
                   "--set", "grains.young_modulus=1e-30", "--set", "vapour.factorisation=cholmod")
    assert_error_line(proc, 1, "vapour system cannot be factorised", "partial result written")
    with h5py.File(out) as h5:
        assert not h5.attrs["complete"] and h5.attrs["stop_reason"] == "failed"
    assert os.listdir(tmp_path) == ["r.h5"]


@pytest.mark.parametrize("backend", ["superlu", "cholmod"])
def test_a_singular_vapour_matrix_is_a_vapour_failure(backend):
    import scipy.sparse as sp

    from netmodel.vapour import VapourFailure, _Factor, cholmod_available

    if backend == "cholmod" and not cholmod_available():
        pytest.skip("scikit-sparse not installed")
    singular = sp.csc_matrix(np.array([[1.0, 1.0], [1.0, 1.0]]))
    with pytest.raises(VapourFailure, match="cannot be factorised"):
        _Factor(singular, backend)
    with pytest.raises(VapourFailure, match="non-finite"):
        _Factor(sp.csc_matrix(np.array([[np.inf, 0.0], [0.0, 1.0]])), backend)


def test_a_mechanics_solver_breakdown_keeps_the_work(tmp_path, monkeypatch):
    """A solver raising inside an event (SuperLU's "Factor is exactly singular"): one
    line, exit 1, the partial result written."""
    from netmodel import cli
    from netmodel.mechanics.solvers import PaperSolver

    real, calls = PaperSolver.solve, []

    def failing(self, pressure):
        calls.append(1)
        if len(calls) > 3:
            raise RuntimeError("Factor is exactly singular")
        return real(self, pressure)

    monkeypatch.setattr(PaperSolver, "solve", failing)
    out = tmp_path / "r.h5"
    import io
    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    assert cli.main(["run", "--out", str(out), *SMALL, "--set", "mechanics.model=paper"]) == 1
    lines = err.getvalue().strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err.getvalue()
    assert "exactly singular" in lines[0] and "partial result written" in lines[0]
    with h5py.File(out) as h5:
        assert not h5.attrs["complete"] and h5.attrs["stop_reason"] == "failed"


def test_a_non_finite_chain_state_is_never_converged():
    from netmodel.mechanics import Lattice, make_solver

    lattice = Lattice(6, 6, 1e-6, 1e-6, 1e-300, 0.05)
    pressure = -1e300 * np.random.default_rng(0).uniform(0, 1, (6, 6))
    with np.errstate(all="ignore"):
        for model in ("paper", "chain_exact"):
            res = make_solver(model, lattice).solve(pressure)
            assert not np.all(np.isfinite(res.displacement))
            assert not res.converged, model


def test_a_mechanics_only_run_with_a_non_finite_state_fails(tmp_path, monkeypatch, capsys):
    """A solver that returns a non-finite state (and calls it converged): one error line,
    exit 1, the result written with complete = false and converged = false."""
    from dataclasses import replace

    from netmodel import cli, mechanics_run

    pressure = tmp_path / "p.npy"
    np.save(pressure, np.full((4, 4), -1e4))
    real = mechanics_run.solver_from_scene

    class Broken:
        def __init__(self, solver):
            self.solver = solver

        def solve(self, p):
            res = self.solver.solve(p)
            u = res.displacement.copy()
            u[0, 0, 0] = np.nan
            return replace(res, displacement=u, max_displacement_over_R=float("nan"),
                           converged=True)

    monkeypatch.setattr(mechanics_run, "solver_from_scene",
                        lambda scene, lattice: Broken(real(scene, lattice)))
    out = tmp_path / "m.h5"
    code = cli.main(["run", "--out", str(out), "--set", "network.nx=4", "--set",
                     "network.ny=4", "--set", "run.mode=mechanics", "--set",
                     "mechanics.model=paper", "--set", f"run.pressure_file={pressure}"])
    captured = capsys.readouterr()
    assert code == 1, captured
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "non-finite" in lines[0]
    assert "converged" not in captured.out
    with h5py.File(out) as h5:
        assert not h5.attrs["complete"] and h5.attrs["stop_reason"] == "failed"
        assert not h5["mechanics"].attrs["converged"]


def test_pressures_past_the_scale_limit_are_bad_input(tmp_path):
    pressure = tmp_path / "p.npy"
    np.save(pressure, -1e300 * np.random.default_rng(0).uniform(0, 1, (4, 4)))
    proc = run_cli("run", "--out", str(tmp_path / "m.h5"), "--set", "network.nx=4", "--set",
                   "network.ny=4", "--set", "run.mode=mechanics", "--set",
                   "mechanics.model=paper", "--set", f"run.pressure_file={pressure}")
    assert_error_line(proc, 2, "run.pressure_file", "1e+30 Pa")
    assert not (tmp_path / "m.h5").exists()


# -------------------------------------------------------------- pressure files
def _pressure_files(d):
    good = d / "good.npy"
    np.save(good, np.full((4, 4), -1e4))
    data = good.read_bytes()
    files = {}
    npz = d / "npz.npy"
    np.savez(d / "x.npz", p=np.full((4, 4), -1e4))
    (d / "x.npz").rename(npz)
    files["npz renamed .npy"] = npz
    files["empty"] = d / "empty.npy"
    files["empty"].write_bytes(b"")
    files["malformed header"] = d / "header.npy"
    files["malformed header"].write_bytes(data[:10] + b"{'descr': '<f8', 'fortran_order': "
                                          b"False, 'shape': (4, 4, }" + data[80:])
    files["bad dtype"] = d / "dtype.npy"
    files["bad dtype"].write_bytes(data.replace(b"<f8", b"<q9"))
    files["truncated"] = d / "trunc.npy"
    files["truncated"].write_bytes(data[:-8])
    files["huge shape"] = d / "huge.npy"
    files["huge shape"].write_bytes(data.replace(b"(4, 4)", b"(4, 9)"))
    files["object array"] = d / "obj.npy"
    np.save(files["object array"], np.array([[None] * 4] * 4, dtype=object), allow_pickle=True)
    files["a folder"] = d / "folder.npy"
    files["a folder"].mkdir()
    return files


CASES = ["npz renamed .npy", "empty", "malformed header", "bad dtype", "truncated",
         "huge shape", "object array", "a folder"]


@pytest.mark.parametrize("case", CASES)
def test_unusable_pressure_files_are_one_line(tmp_path, case):
    path = _pressure_files(tmp_path)[case]
    proc = run_cli("run", "--out", str(tmp_path / "m.h5"), "--set", "network.nx=4", "--set",
                   "network.ny=4", "--set", "run.mode=mechanics", "--set",
                   "mechanics.model=paper", "--set", f"run.pressure_file={path}")
    assert_error_line(proc, 2, "run.pressure_file", path.name)
    assert not (tmp_path / "m.h5").exists()


@pytest.mark.parametrize("case", ["npz renamed .npy", "empty", "malformed header"])
def test_unusable_pressure_files_in_dem_check_are_one_line(tmp_path, case):
    path = _pressure_files(tmp_path)[case]
    scene = tmp_path / "s.toml"
    scene.write_text(f"[network]\nnx = 4\nny = 4\n[run]\nmode = 'mechanics'\n"
                     f"pressure_file = '{path}'\n[mechanics]\nmodel = 'paper'\n")
    proc = subprocess.run([sys.executable, "-m", "dem_check", "run", str(scene), "--load",
                           "pressure_file", "--out", str(tmp_path / "d.h5")],
                          capture_output=True, text=True, timeout=120)
    assert_error_line(proc, 2, "run.pressure_file", path.name)
    assert not (tmp_path / "d.h5").exists()


# ------------------------------------------------------------------ error text
@pytest.mark.parametrize("text", ["network.n\nx=10", "network.nx=10\n[evil]\nx=1",
                                  "network.nx=10\r", "stop.at=saturation\nx"])
def test_a_line_break_in_set_is_refused_on_one_line(tmp_path, text):
    proc = run_cli("run", "--out", str(tmp_path / "r.h5"), *SMALL, "--set", text)
    line = assert_error_line(proc, 2, "--set", "line break")
    assert repr(text) in line
    assert os.listdir(tmp_path) == []


def test_names_with_line_breaks_in_scene_files_are_quoted(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text('[network]\n"n\\nx" = 3\n')
    assert_error_line(run_cli("scene", str(scene)), 2, "'network.n\\nx'")
    scene.write_text('["net\\nwork"]\nnx = 3\n')
    assert_error_line(run_cli("scene", str(scene)), 2, "['net\\nwork']")
