"""Interrupted runs: a partial result is the state after its last recorded event, and
``--resume`` continues it to the uninterrupted result, bit for bit except ``/timing``."""

import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest
from conftest import assert_error_line, run_cli, small_scene

from netmodel.drying import DryingModel
from netmodel.results import comparable_items, load, write_result

SMALL = ["--set", "network.nx=20", "--set", "network.ny=20", "--set", "boundary_layer.rows=10"]


class StopAfter:
    """Asks the model to stop once ``n`` events are recorded (as a signal handler would)."""

    def __init__(self, n):
        self.n = n

    def on_advance(self, model, saturation_before, time_before_nd):
        pass

    def on_record(self, model, record):
        if model.state.events == self.n:
            model.request_stop("interrupted")


file_items = comparable_items


def assert_same_files(a, b):
    fa, fb = file_items(a), file_items(b)
    assert sorted(fa) == sorted(fb)
    differ = [k for k in fa if fa[k] != fb[k]]
    assert not differ, differ


SCENES = {
    "rigid": {},
    "rigid_direct": {"vapour__solver": "direct"},
    "paper": {"mechanics__model": "paper"},
    "paper_tolerance": {"mechanics__model": "paper", "vapour__radius_tolerance": 1e-3},
    "chain_exact": {"mechanics__model": "chain_exact"},
    "paper_kernels": {"mechanics__model": "paper", "mechanics__kernels": "numba"},
    "chain_exact_kernels": {"mechanics__model": "chain_exact", "mechanics__kernels": "numba"},
    "paper_compiled": {"mechanics__model": "paper", "mechanics__kernels": "compiled"},
    "newton_2d": {"mechanics__model": "newton_2d"},
    "no_redistribution": {"drying__redistribution": "false"},
    "to_saturation": {"stop__at": "saturation", "stop__saturation": 0.1,
                      "output__snapshots": "[0.9, 0.5, 0.2]"},
}


@pytest.mark.parametrize("name", sorted(SCENES))
def test_resume_gives_the_uninterrupted_result(name, tmp_path):
    assert_resumes_bitwise(small_scene(rows=10, **SCENES[name]), 3, tmp_path)


def assert_resumes_bitwise(scene, parts: int, tmp_path) -> None:
    """Stopped after the first event, after 1/parts of the run and before the last, then
    resumed from the written file: the same file as the uninterrupted run."""
    write_result(tmp_path / "full.h5", DryingModel(scene).run())
    events = load(tmp_path / "full.h5").events
    for stop in (1, events // parts, events - 1):
        part = DryingModel(scene, observers=[StopAfter(stop)]).run()
        assert not part.complete and part.events == stop
        write_result(tmp_path / "part.h5", part)
        back = load(tmp_path / "part.h5")
        model = DryingModel(back.scene.values)
        model.restore(back, back.resume_state)
        write_result(tmp_path / "resumed.h5", model.run())
        assert_same_files(tmp_path / "full.h5", tmp_path / "resumed.h5")


@pytest.mark.parametrize("sets", [
    {"mechanics__model": "paper", "mechanics__coupling": "quasi_static"},
    {"mechanics__model": "chain_exact", "mechanics__coupling": "quasi_static",
     "drying__redistribution": "false"},
], ids=["quasi_static_paper", "quasi_static_chain_exact_no_redistribution"])
def test_resume_quasi_static_gives_the_uninterrupted_result(sets, tmp_path):
    """The fixed point starts from the committed grain state after the last event, which
    the checkpoint holds; its trial solves leave nothing else behind."""
    assert_resumes_bitwise(small_scene(nx=12, ny=12, rows=6, **sets), 2, tmp_path)


def test_partial_result_is_the_state_after_its_last_event():
    """Pattern, clusters and counts of an interrupted result agree with its series."""
    scene = small_scene(rows=10, mechanics__model="paper")
    part = DryingModel(scene, observers=[StopAfter(57)]).run()
    nx, ny = scene["network"]["nx"], scene["network"]["ny"]
    liquid, cluster = part.final["liquid"], part.final["cluster"]
    s = part.series
    assert len(s["time_nd"]) == 58
    # every event empties exactly one pore: the ones the series names
    emptied = np.zeros(nx * ny, dtype=bool)
    emptied[s["invaded_pore"][1:]] = True
    assert np.array_equal(~liquid.ravel(), emptied)
    assert len(np.unique(cluster[liquid])) == s["cluster_count"][-1]
    assert np.all(cluster[~liquid] == -1)
    # the mechanics state is the one after event 57 (its row is the last of the series)
    assert len(s["open_contacts"]) == 58
    # and the radii are those that state's overlaps give: a fresh run stopped at the same
    # event has the same radii bit for bit
    again = DryingModel(scene, observers=[StopAfter(57)]).run()
    assert np.array_equal(again.network["throat_radius_vertical"],
                          part.network["throat_radius_vertical"])


def test_newton_2d_runs_are_bitwise_deterministic():
    """The tangent's smallest eigenvalue (ARPACK) starts from a fixed vector."""
    scene = small_scene(rows=10, mechanics__model="newton_2d")
    a = DryingModel(scene, observers=[StopAfter(20)]).run()
    b = DryingModel(scene, observers=[StopAfter(20)]).run()
    ka, kb = (r.series["min_tangent_eigenvalue_over_K"] for r in (a, b))
    assert ka.tobytes() == kb.tobytes()


def test_complete_and_failed_results_carry_no_resume_state(tmp_path):
    scene = small_scene(rows=10)
    assert DryingModel(scene).run().resume_state is None
    with h5py.File(write_result(tmp_path / "r.h5", DryingModel(scene).run())) as h5:
        assert "resume" not in h5


# ------------------------------------------------------------------ command line
def _interrupted_file(tmp_path, extra=()):
    """A partial result written by the CLI after a SIGKILL (periodic checkpoints)."""
    out = tmp_path / "r.h5"
    args = [sys.executable, "-m", "netmodel", "run", "--out", str(out),
            "--checkpoint-every", "0.05", "--set", "network.nx=60", "--set", "network.ny=60",
            "--set", "boundary_layer.rows=30", "--set", "stop.at=saturation",
            "--set", "stop.saturation=0.05", *extra]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while not out.exists() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL, "the run ended before its first checkpoint"
    assert load(out).complete is False
    return out, args[3:]


def test_checkpoint_then_sigkill_then_resume_is_bitwise_the_full_run(tmp_path):
    out, args = _interrupted_file(tmp_path)
    events_before = load(out).events
    full = tmp_path / "full.h5"
    plain = [a for a in args if a not in ("--checkpoint-every", "0.05")]
    plain[plain.index("--out") + 1] = str(full)
    assert run_cli(*plain).returncode == 0
    proc = run_cli(*[a if a != str(full) else str(out) for a in plain], "--resume")
    assert proc.returncode == 0, proc.stderr
    assert "S_end" in proc.stdout
    assert load(out).events > events_before
    assert_same_files(full, out)
    leftovers = [n for n in os.listdir(tmp_path) if n.endswith(".tmp")]
    assert len(leftovers) <= 1  # SIGKILL during a checkpoint write may leave its temp file


def test_resume_refuses_what_it_cannot_continue(tmp_path):
    scene_args = ["run", *SMALL]
    out = tmp_path / "r.h5"
    model = DryingModel(small_scene(rows=10), observers=[StopAfter(30)])
    write_result(out, model.run())
    # another scene
    assert_error_line(run_cli(*scene_args, "--set", "disorder.seed=3", "--out", str(out),
                              "--resume"), 2, "another scene", "disorder.seed")
    # another version
    with h5py.File(out, "a") as h5:
        h5.attrs["netmodel_version"] = "0.0.1"
    assert_error_line(run_cli(*scene_args, "--out", str(out), "--resume"), 2, "0.0.1",
                      "version")
    # no saved state
    write_result(out, model.result())
    with h5py.File(out, "a") as h5:
        del h5["resume"]
    assert_error_line(run_cli(*scene_args, "--out", str(out), "--resume"), 2,
                      "no resume state")
    # not a result file at all
    (tmp_path / "x.h5").write_text("no hdf5")
    assert run_cli(*scene_args, "--out", str(tmp_path / "x.h5"), "--resume").returncode == 2
    # bad period
    assert_error_line(run_cli(*scene_args, "--out", str(tmp_path / "n.h5"),
                              "--checkpoint-every", "0"), 2, "--checkpoint-every")


def test_resume_of_a_failed_run_is_refused(tmp_path, monkeypatch):
    import dataclasses

    from netmodel import cli
    from netmodel.mechanics.solvers import PaperSolver

    real = PaperSolver.solve
    calls = []

    def failing(self, pressure):  # the sixth solve gives a non-finite state
        calls.append(1)
        res = real(self, pressure)
        return res if len(calls) < 6 else dataclasses.replace(
            res, displacement=np.full_like(res.displacement, np.nan))

    monkeypatch.setattr(PaperSolver, "solve", failing)
    out = tmp_path / "r.h5"
    args = ["run", "--out", str(out), *SMALL, "--set", "mechanics.model=paper"]
    assert cli.main(args) == 1
    assert load(out).stop_reason == "failed" and load(out).resume_state is None
    assert_error_line(run_cli(*args, "--resume"), 2, "failed")


def test_resume_of_complete_or_missing_files(tmp_path):
    out = tmp_path / "r.h5"
    first = run_cli("run", *SMALL, "--out", str(out), "--resume")  # missing: a full run
    assert first.returncode == 0 and load(out).complete
    stamp = out.stat().st_mtime_ns
    again = run_cli("run", *SMALL, "--out", str(out), "--resume")
    assert again.returncode == 0 and "already complete" in again.stdout
    assert out.stat().st_mtime_ns == stamp  # not rewritten


# ------------------------------------------------------- signals at every phase
def _signal_self(sig):
    os.kill(os.getpid(), sig)


def _lines(capsys):
    return capsys.readouterr().err.strip().splitlines()


def test_signal_while_the_scene_is_built(tmp_path, monkeypatch, capsys):
    from netmodel import cli
    from netmodel.network import Network

    real = Network.from_scene.__func__

    def building(cls, scene):
        _signal_self(signal.SIGINT)
        return real(cls, scene)

    monkeypatch.setattr(Network, "from_scene", classmethod(building))
    assert cli.main(["run", "--out", str(tmp_path / "r.h5"), *SMALL]) == 130
    assert _lines(capsys) == ["interrupted before the run started; nothing was written"]
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_while_the_finished_result_is_written(tmp_path, monkeypatch, capsys, sig, code):
    """The write finishes: the complete result under its name, no temp file, one line."""
    from netmodel import cli, results

    real = results.write_fields

    def writing(h5, fields):
        _signal_self(sig)
        real(h5, fields)

    monkeypatch.setattr(results, "write_fields", writing)
    out = tmp_path / "r.h5"
    assert cli.main(["run", "--out", str(out), *SMALL]) == code
    lines = _lines(capsys)
    assert len(lines) == 1 and "finished result written" in lines[0], lines
    assert load(out).complete
    assert os.listdir(tmp_path) == ["r.h5"]


def test_signals_during_the_partial_write(tmp_path, monkeypatch, capsys):
    """A first signal stops the run; two more during the write change nothing: the partial
    result is written whole, consistent and resumable; the exit code is the first signal's."""
    from netmodel import cli, results

    real_invade, real_write = DryingModel.invade, results.write_fields

    def invading(self, c, pore):
        if self.state.events == 25:
            _signal_self(signal.SIGINT)
        return real_invade(self, c, pore)

    def writing(h5, fields):
        _signal_self(signal.SIGTERM)
        _signal_self(signal.SIGINT)
        real_write(h5, fields)

    monkeypatch.setattr(DryingModel, "invade", invading)
    monkeypatch.setattr(results, "write_fields", writing)
    out = tmp_path / "r.h5"
    assert cli.main(["run", "--out", str(out), *SMALL]) == 130
    lines = _lines(capsys)
    assert len(lines) == 1 and "partial result" in lines[0], lines
    part = load(out)
    assert not part.complete and part.events == 26 and part.resume_state is not None
    assert os.listdir(tmp_path) == ["r.h5"]
    monkeypatch.undo()
    assert cli.main(["run", "--out", str(out), *SMALL, "--resume"]) == 0
    full = tmp_path / "full.h5"
    assert cli.main(["run", "--out", str(full), *SMALL]) == 0
    assert_same_files(full, out)


def test_signal_during_a_mechanics_only_run(tmp_path, monkeypatch, capsys):
    from netmodel import cli, mechanics_run

    real = mechanics_run.run_mechanics

    def solving(scene):
        _signal_self(signal.SIGINT)
        return real(scene)

    monkeypatch.setattr(mechanics_run, "run_mechanics", solving)
    pressure = tmp_path / "p.npy"
    np.save(pressure, np.full((20, 20), -1000.0))
    out = tmp_path / "m.h5"
    code = cli.main(["run", "--out", str(out), *SMALL, "--set", "run.mode=mechanics",
                     "--set", "mechanics.model=paper", "--set", f"run.pressure_file='{pressure}'"])
    assert code == 130
    lines = _lines(capsys)
    assert len(lines) == 1 and "finished result was written" in lines[0], lines
    assert load(out).complete
    assert sorted(os.listdir(tmp_path)) == ["m.h5", "p.npy"]
