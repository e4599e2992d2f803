"""Fault injection: kill a run at random moments and check what it leaves.

A 60 x 60 run (60 boundary-layer rows, dried to S = 0.05, a checkpoint every 0.5 s) is
started ``--trials`` times per signal (SIGINT, SIGTERM, SIGKILL), each killed at a moment
drawn uniformly between the interpreter's own start-up time and the uninterrupted run's
wall time (both measured first, in the same command), so netmodel's imports, scene
building, event loop and result writing are all hit. A signal inside the interpreter's
start-up (``python -c pass``, ~40 ms here, before any netmodel code runs) gets Python's
own behaviour (a KeyboardInterrupt traceback, or death by the signal) and is not drawn.
Every outcome is checked:

- the exit code is 130 / 143 (or -9 for SIGKILL), stderr holds no traceback and at most
  one line;
- there is either no file (stopped before the run started), or the finished result,
  bitwise equal to the uninterrupted one except ``/timing``, or a partial result that is
  the state after its last recorded event (one air pore per event, the cluster count
  of its last row) and that ``run --resume`` continues to the uninterrupted result
  bitwise;
- no temporary file is left (SIGKILL during a checkpoint write may leave one; counted).

    python benchmarks/faults.py [--trials 20] [--seed 1]

Prints one line per trial and a summary table.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import h5py
import numpy as np

from netmodel.results import comparable_items

SCENE = ["--set", "network.nx=60", "--set", "network.ny=60", "--set", "boundary_layer.rows=60",
         "--set", "stop.at=saturation", "--set", "stop.saturation=0.05"]
CHECKPOINT = ["--checkpoint-every", "0.5"]
CODES = {signal.SIGINT: 130, signal.SIGTERM: 143, signal.SIGKILL: -signal.SIGKILL}


def netmodel(*args) -> list[str]:
    return [sys.executable, "-m", "netmodel", *args]


items = comparable_items


def consistent(path: Path) -> bool:
    """A partial result is the state after its last event: one air pore per event, the
    recorded pores, and the recorded cluster count."""
    with h5py.File(path) as h5:
        liquid, cluster = h5["final/liquid"][()], h5["final/cluster"][()]
        pores, count = h5["series/invaded_pore"][()], h5["series/cluster_count"][()]
    emptied = np.zeros(liquid.size, dtype=bool)
    emptied[pores[1:]] = True
    return bool(np.array_equal(~liquid.ravel(), emptied) and len(pores) - 1 == emptied.sum()
                and len(np.unique(cluster[liquid])) == count[-1])


def trial(folder: Path, sig: int, delay: float, reference: dict) -> tuple[str, str]:
    out = folder / "r.h5"
    proc = subprocess.Popen(netmodel("run", "--out", str(out), *SCENE, *CHECKPOINT),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(delay)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    problems = []
    if proc.returncode not in (CODES[sig], 0):
        problems.append(f"exit {proc.returncode}")
    if "Traceback" in err or len(err.strip().splitlines()) > 1:
        problems.append("stderr: " + " | ".join(err.strip().splitlines()[-2:]))
    temps = [n for n in os.listdir(folder) if n.endswith(".tmp")]
    if temps and sig != signal.SIGKILL:
        problems.append(f"temp file left: {temps}")
    for name in temps:
        os.unlink(folder / name)
    if not out.exists():
        outcome = ("no file (killed before the first checkpoint)" if sig == signal.SIGKILL
                   else "no file (stopped before the run)")
    else:
        with h5py.File(out) as h5:
            complete = bool(h5.attrs["complete"])
        if complete:
            outcome = "finished result"
            if items(out) != reference:
                problems.append("finished result differs from the uninterrupted run")
        else:
            outcome = "partial, resumed"
            if not consistent(out):
                problems.append("partial result inconsistent")
            res = subprocess.run(netmodel("run", "--out", str(out), *SCENE, "--resume"),
                                 check=False, capture_output=True, text=True, timeout=300)
            if res.returncode != 0:
                problems.append(f"--resume exit {res.returncode}: {res.stderr.strip()}")
            elif items(out) != reference:
                problems.append("resumed result differs from the uninterrupted run")
        out.unlink()
    if sig == signal.SIGKILL and temps:
        outcome += " (+1 temp file)"
    return outcome, "; ".join(problems)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=20, help="random moments per signal")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    rng = random.Random(args.seed)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        ref = folder / "reference.h5"
        starts = []
        for _ in range(5):
            t = time.perf_counter()
            subprocess.run([sys.executable, "-c", "pass"], check=True)
            starts.append(time.perf_counter() - t)
        startup = float(np.median(starts))
        t = time.perf_counter()
        subprocess.run(netmodel("run", "--out", str(ref), *SCENE), check=True,
                       capture_output=True)
        wall = time.perf_counter() - t
        reference = items(ref)
        print(f"interpreter start-up {startup * 1e3:.0f} ms; uninterrupted run {wall:.2f} s "
              f"(whole command); signals at U({startup:.3f}, {wall:.2f}) s")
        work = folder / "w"
        work.mkdir()
        table: Counter = Counter()
        failures = 0
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            for k in range(args.trials):
                delay = rng.uniform(startup, wall)
                outcome, problem = trial(work, sig, delay, reference)
                table[(sig.name, outcome)] += 1
                failures += bool(problem)
                print(f"{sig.name:8s} {k:2d} at {delay:5.2f} s: {outcome:28s} "
                      f"{'FAIL ' + problem if problem else 'ok'}", flush=True)
    print("\n| signal | outcome | trials |\n|---|---|---|")
    for (name, outcome), n in sorted(table.items()):
        print(f"| {name} | {outcome} | {n} |")
    total = 3 * args.trials
    print(f"\n{total - failures} of {total} trials ok")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
