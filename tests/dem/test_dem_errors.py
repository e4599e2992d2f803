"""Every way a DEM run can fail surfaces as one clear exception of dem_check.errors."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from dem_check import (DemBuckled, DemCrashed, DemNotConverged, DemTimeout, YadeMissing,
                       available_precisions, lattice_problem, run_dem, yade_available)
from dem_check import runner
from dem_check.runner import INSTALL_HINT, DemSettings

# Skip cleanly where YADE is absent (CI installs it, so these tests run there).
needs_yade = pytest.mark.skipif(not yade_available("double"),
                                reason=f"YADE (double build) not installed; {INSTALL_HINT}")

R = A = 1e-6  # m
E = 1e8  # Pa
FINGER_PRESSURE = -1e4  # Pa: liquid pores; forces ~7e-9 N, ~0.2 % of the preload at eps0 0.05


def finger_forces(n: int, pressure: float = FINGER_PRESSURE) -> np.ndarray:
    """Particle forces (ny+1, nx+1, 2) (N) of an n x n medium with one air finger.

    All pores are liquid at gauge ``pressure`` except an air finger (p = 0) in column
    n//2 - 1 from the top to half depth. Pore (i, j) pulls each of its four corner particles
    with p R^2 along the diagonal from the pore centre to the particle (spec §4), y down.
    """
    p = np.full((n, n), pressure)
    p[: n // 2, n // 2 - 1] = 0.0
    f = np.zeros((n + 1, n + 1, 2))
    for di in (0, 1):
        for dj in (0, 1):
            unit = np.array([2 * di - 1, 2 * dj - 1]) / np.sqrt(2.0)
            f[dj:dj + n, di:di + n] += p[..., None] * R**2 * unit
    return f


def small_problem():
    return lattice_problem(2, 2, A, R, E, 0.05, np.zeros((3, 3, 2)))


def test_missing_interpreter_is_yade_missing(tmp_path):
    missing = str(tmp_path / "no-python3.11")
    assert not yade_available(interpreter=missing)
    with pytest.raises(YadeMissing, match="apt-get install"):
        run_dem(small_problem(), interpreter=missing)


def test_missing_build_is_yade_missing(monkeypatch, tmp_path):
    monkeypatch.setattr(runner, "YADE_PY", str(tmp_path / "yade-{precision}" / "py"))
    assert runner.available_precisions() == []
    with pytest.raises(YadeMissing, match="apt-get install"):
        run_dem(small_problem())


def test_unknown_precision_is_rejected():
    with pytest.raises(ValueError, match="precision"):
        yade_available("quad")


@needs_yade
def test_tiny_timeout_is_dem_timeout():
    # 50 ms is less than the ~0.8 s YADE needs to import: the hard timeout kills the worker.
    with pytest.raises(DemTimeout, match="timeout"):
        run_dem(lattice_problem(8, 8, A, R, E, 0.05, finger_forces(8)), timeout_s=0.05)


@needs_yade
def test_step_cap_is_dem_not_converged():
    settings = DemSettings(chunk_steps=100)
    with pytest.raises(DemNotConverged, match="step cap 100") as info:
        run_dem(lattice_problem(8, 8, A, R, E, 0.05, finger_forces(8)), max_steps=100,
                settings=settings)
    assert info.value.result.steps == 100 and info.value.result.residual > 1e-12


@needs_yade
def test_lattice_8x8_eps005_converges():
    # Spec §4: the smallest eigenvalue of the 2-D tangent is +0.016 K at 8 x 8, eps0 0.05:
    # stable, so YADE must reach the tolerance with every contact a lattice contact.
    res = run_dem(lattice_problem(8, 8, A, R, E, 0.05, finger_forces(8)), tolerance=1e-12,
                  timeout_s=60)
    assert res.status == "converged" and res.residual <= 1e-12
    # The same equilibrium seen from the positions with the model's Hertz law; the margin
    # over 1e-12 covers the one-step lag between YADE's forces and its final positions.
    assert res.residual_hertz < 1e-11
    assert res.n_contacts == 2 * 8 * 9
    assert res.extra_contacts.size == 0 and res.missing_contacts.size == 0
    assert res.max_disp_over_R < 0.05
    assert np.all(res.overlap_horizontal > 0) and np.all(res.overlap_vertical > 0)


@needs_yade
def test_lattice_16x16_eps005_buckles():
    # Spec §4: at 16 x 16, eps0 0.05 the pre-stressed frictionless lattice is past its
    # stability limit and the DEM packing collapses (max |u| ~ 1.7 R) under a small load.
    with pytest.raises(DemBuckled, match=r"max \|u\|/R") as info:
        run_dem(lattice_problem(16, 16, A, R, E, 0.05, finger_forces(16)), timeout_s=60)
    assert info.value.result.max_disp_over_R > 0.5
    assert info.value.result.status == "buckled"


@needs_yade
def test_buckled_run_returned_without_check():
    res = run_dem(lattice_problem(16, 16, A, R, E, 0.05, finger_forces(16)), timeout_s=60,
                  check=False)
    assert res.status == "buckled" and res.max_disp_over_R > 0.5


@pytest.mark.skipif("longdouble" not in available_precisions(), reason="no YADE longdouble build")
@needs_yade
def test_high_precision_build_refused():
    # YADE 2023.02a high-precision builds drop O.forces.setPermF loads once contacts exist;
    # the worker's force-container self-check must catch it instead of returning a
    # wrong equilibrium.
    with pytest.raises(DemCrashed, match="setPermF"):
        run_dem(lattice_problem(4, 4, A, R, E, 0.05, finger_forces(4)), timeout_s=60,
                precision="longdouble")


@needs_yade
def test_worker_writes_crashed_on_bad_input(tmp_path):
    bad = tmp_path / "in.npz"
    bad.write_text("not an npz")
    out = tmp_path / "out.npz"
    subprocess.run([runner.DEFAULT_INTERPRETER, str(runner.WORKER), str(bad), str(out)],
                   check=True, capture_output=True, timeout=60)
    with np.load(out, allow_pickle=False) as data:
        assert str(data["status"]) == "crashed" and str(data["message"])


@needs_yade
def test_worker_killed_by_signal_is_dem_crashed(monkeypatch, tmp_path):
    script = tmp_path / "segfault_worker.py"
    script.write_text("import os, signal\nos.kill(os.getpid(), signal.SIGSEGV)\n")
    monkeypatch.setattr(runner, "WORKER", script)
    with pytest.raises(DemCrashed, match="signal 11"):
        run_dem(small_problem(), timeout_s=30)


@needs_yade
def test_worker_wall_cap_is_dem_timeout_with_result():
    # An unreachable tolerance: the worker stops itself at its cap (timeout - 2 s) and
    # reports how far it got, before the hard timeout would kill it.
    with pytest.raises(DemTimeout, match="wall-time cap") as info:
        run_dem(lattice_problem(8, 8, A, R, E, 0.05, finger_forces(8)), tolerance=1e-30,
                timeout_s=3.0)
    assert info.value.result is not None and info.value.result.steps > 0


@needs_yade
def test_checkpoint_is_what_a_run_stopped_there_returns():
    # YADE's error-against-time curve is read from checkpoints of one tight run. A separate
    # run stopped at the checkpoint's tolerance must return the same state: same steps and,
    # YADE being deterministic in one thread, bit-identical displacements.
    problem = lattice_problem(8, 8, A, R, E, 0.05, finger_forces(8))
    tight = run_dem(problem, tolerance=1e-12, timeout_s=60, record_tolerances=[1e-4, 1e-8])
    assert [c.tolerance for c in tight.checkpoints] == [1e-4, 1e-8]
    for c in tight.checkpoints:
        alone = run_dem(problem, tolerance=c.tolerance, timeout_s=60)
        assert alone.steps == c.steps and alone.residual == c.residual
        assert np.array_equal(alone.displacement, c.displacement)
        assert c.stepping_time <= tight.wall_time


# ------------------------------------------------------------------- signals
def _children(pid: int) -> list[tuple[int, list[str]]]:
    """(pid, argv) of the live processes whose parent is ``pid``."""
    out = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
            with open(f"/proc/{entry}/cmdline", "rb") as fh:
                argv = [a.decode(errors="replace") for a in fh.read().split(b"\0") if a]
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            out.append((int(entry), argv))
    return out


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@needs_yade
@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_stops_the_yade_worker_and_removes_its_folder(tmp_path, sig, code):
    """dem_check run on a tolerance it never reaches (the worker would step until its
    wall cap, ~100 s): the signal, sent to dem_check alone once its worker runs, ends the
    worker's process group, removes the temporary folder, exits 143 / 130 with one line."""
    scene = tmp_path / "s.toml"
    scene.write_text("[network]\nnx = 8\nny = 8\n[boundary_layer]\nrows = 4\n"
                     "[grains]\neps0 = 0.05\n")
    out = tmp_path / "o.h5"
    proc = subprocess.Popen([sys.executable, "-m", "dem_check", "run", str(scene), "--out",
                             str(out), "--tolerance", "1e-30", "--timeout", "120"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    worker = None
    try:
        while worker is None and proc.poll() is None:  # until the worker has started
            found = [(p, a) for p, a in _children(proc.pid)
                     if any(x.endswith("yade_worker.py") for x in a)]
            worker = found[0] if found else None
            time.sleep(0.05)  # a poll, not a measurement
        assert worker is not None, proc.communicate()
        pid, argv = worker
        folder = os.path.dirname(argv[2])  # the worker's in.npz
        assert os.path.isdir(folder)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == code, err
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: ") and "worker" in lines[0]
        assert not _alive(pid), "the YADE worker outlived dem_check"
        assert not os.path.exists(folder)
        assert not out.exists() and sorted(os.listdir(tmp_path)) == ["s.toml"]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        if worker is not None and _alive(worker[0]):
            os.kill(worker[0], signal.SIGKILL)
