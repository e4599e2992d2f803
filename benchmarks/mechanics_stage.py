"""The mechanics stage of a drying run, replayed: ms per event of step (v) alone.

    python benchmarks/mechanics_stage.py [--n 100] [--models paper chain_exact]
                                         [--events 1500] [--rounds 5]
                                         [--baseline WORKTREE] [--set KEY=VALUE ...]

Runs the default scene (n x n pores, n BL rows) of each model for its first ``--events``
events and keeps the pore pressures each event handed to the mechanics. Then, ``--rounds``
times, a fresh model of the same scene replays them: one ``coupling.deform`` per event
(the chain solve, the published state and its checks, the Eq. 7 throat update and the
coupling's series row), each timed with perf_counter. The replays see the same pressures in
the same order as the run, so they repeat its mechanics exactly, without the vapour,
curvature and invasion stages around it: far less noisy than a whole run's profile, and
for comparisons only. Its times are below the stage's inside a run, where the other
stages leave the mechanics' arrays and Python code cold in the caches (the default
``paper`` run: 0.27 ms an event replayed against 0.38 in the run's own
``/timing@mechanics_solve_s``, one hour).

``--baseline WORKTREE``: the same replay also runs with the code of another checkout (a
``git worktree`` of an earlier commit, its compiled modules built) in a second process,
the two processes taking turns round by round; printed are both medians and their ratio
(this code / baseline), with the ratio's range over the rounds.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _scene(n: int, model: str, settings):
    from netmodel.scene import resolve_scene

    return resolve_scene(None, [f"network.nx={n}", f"network.ny={n}", f"boundary_layer.rows={n}",
                                f"mechanics.model={model}", "stop.at=breakthrough",
                                *settings])


def record(n: int, model: str, events: int, settings) -> list:
    """The pressure fields (Pa, (ny, nx)) the first ``events`` events of the run hand to
    the mechanics, in order."""
    import numpy as np
    from netmodel.drying import DryingModel

    dm = DryingModel(_scene(n, model, settings))
    pressures = []
    deform = dm.coupling.deform

    class Enough(Exception):
        pass

    def recording(model_, pressure):
        pressures.append(np.array(pressure))
        deform(model_, pressure)
        if len(pressures) >= events:
            raise Enough

    dm.coupling.deform = recording
    try:
        dm.run()
    except Enough:
        pass
    return pressures


def replay(n: int, model: str, pressures, settings) -> float:
    """Seconds per event of ``coupling.deform`` over ``pressures`` from a fresh model."""
    from netmodel.drying import DryingModel

    dm = DryingModel(_scene(n, model, settings))
    coupling = dm.coupling
    spent = 0.0
    for pressure in pressures:
        t = time.perf_counter()
        coupling.deform(dm, pressure)
        spent += time.perf_counter() - t
    return spent / len(pressures)


def worker() -> None:
    """One process of a ``--baseline`` comparison: reads jobs from stdin, one JSON line each
    ({"n", "model", "events", "settings"} records; {"replay": model} replays), answers each
    with one JSON line."""
    recorded = {}
    for line in sys.stdin:
        job = json.loads(line)
        if "replay" in job:
            out = replay(job["n"], job["replay"], recorded[job["replay"]], job["settings"])
        else:
            recorded[job["model"]] = record(job["n"], job["model"], job["events"],
                                            job["settings"])
            out = len(recorded[job["model"]])
        print(json.dumps(out), flush=True)


class _Process:
    def __init__(self, root: str) -> None:
        env = dict(os.environ, PYTHONPATH=root)
        self.p = subprocess.Popen([sys.executable, os.path.abspath(__file__), "--worker"],
                                  cwd=root, env=env, stdin=subprocess.PIPE,
                                  stdout=subprocess.PIPE, text=True)

    def ask(self, job: dict):
        self.p.stdin.write(json.dumps(job) + "\n")
        self.p.stdin.flush()
        line = self.p.stdout.readline()
        if not line:
            raise SystemExit(f"the worker in {self.p.args} stopped")
        return json.loads(line)

    def close(self) -> None:
        self.p.stdin.close()
        self.p.wait()


def main() -> None:
    if "--worker" in sys.argv:
        worker()
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--models", nargs="+", default=["paper", "chain_exact"])
    ap.add_argument("--events", type=int, default=1500)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--baseline", help="a worktree of the code to compare with")
    ap.add_argument("--set", action="append", default=[], dest="settings")
    args = ap.parse_args()
    roots = {"this": HERE}
    if args.baseline:
        roots["baseline"] = os.path.abspath(args.baseline)
    procs = {name: _Process(root) for name, root in roots.items()}
    try:
        for model in args.models:
            for proc in procs.values():
                proc.ask({"n": args.n, "model": model, "events": args.events,
                          "settings": args.settings})
            times = {name: [] for name in procs}
            for _ in range(args.rounds):  # in turn, so that drift reaches both alike
                for name, proc in procs.items():
                    times[name].append(proc.ask({"n": args.n, "replay": model,
                                                 "settings": args.settings}))
            line = [f"{model}: {args.events} events at {args.n} x {args.n}"]
            for name, values in times.items():
                line.append(f"{name} {1e3 * statistics.median(values):.3f} ms/event "
                            f"({1e3 * min(values):.3f}-{1e3 * max(values):.3f})")
            if args.baseline:
                ratios = [a / b for a, b in zip(times["this"], times["baseline"])]
                line.append(f"ratio {statistics.median(ratios):.3f} "
                            f"({min(ratios):.3f}-{max(ratios):.3f})")
            print("; ".join(line), flush=True)
    finally:
        for proc in procs.values():
            proc.close()


if __name__ == "__main__":
    main()
