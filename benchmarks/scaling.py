"""Scaling of the engine with the lattice size: time to breakthrough, events, peak memory.

    python benchmarks/scaling.py [--sizes 25 50 100 141 200] [--models rigid paper]

Runs ``python -m netmodel run`` (n x n pores, n BL rows, lambda 0.1, seed 0, to
breakthrough) for each size and model as a separate process, and prints the whole-command
wall time, the events, the CPU time of the process (user + system: above wall time when
BLAS runs its threads), the peak resident memory (``ru_maxrss`` of the child) and the
exponent of a least-squares fit of log(time) against log(pores), per model: over
all sizes, and over the sizes of 100 x 100 and more, where start-up (about 0.5 s) no longer
dominates. The number of events to breakthrough depends on the realisation (seed 0 here),
so the time per event is printed too, with its own fit.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np


def run(n: int, model: str, out: str, *settings: str) -> tuple[float, float, float]:
    """(wall time s, CPU time s, peak RSS MB) of one whole command; ``settings``: more
    ``KEY=VALUE`` scene settings."""
    cmd = [sys.executable, "-m", "netmodel", "run", "--out", out, "--overwrite", "-q",
           "--set", f"network.nx={n}", "--set", f"network.ny={n}",
           "--set", f"boundary_layer.rows={n}", "--set", f"mechanics.model={model}"]
    for setting in settings:
        cmd += ["--set", setting]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    if status != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({status})")
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024.0  # Linux: kB


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[25, 50, 100, 141, 200])
    ap.add_argument("--models", nargs="+", default=["rigid", "paper"])
    args = ap.parse_args()
    import netmodel

    print(f"{'model':>8} {'pores':>11} {'events':>7} {'wall s':>8} {'ms/event':>9} "
          f"{'cpu s':>8} {'peak RSS MB':>12}")
    with tempfile.TemporaryDirectory() as tmp:
        for model in args.models:
            pores, walls, per_event = [], [], []
            for n in args.sizes:
                out = os.path.join(tmp, f"{model}_{n}.h5")
                wall, cpu, rss = run(n, model, out)
                events = netmodel.load(out).events
                pores.append(n * n)
                walls.append(wall)
                per_event.append(wall / max(events, 1))
                print(f"{model:>8} {n:>5} x {n:<4} {events:>7d} {wall:>8.2f} "
                      f"{1e3 * per_event[-1]:>9.3f} {cpu:>8.2f} {rss:>12.0f}")
            for label, keep in (("all sizes", [True] * len(pores)),
                                (">= 100 x 100", [p >= 100 * 100 for p in pores])):
                if sum(keep) < 2:
                    continue
                x = np.log(np.array(pores)[keep])
                fit_time = np.polyfit(x, np.log(np.array(walls)[keep]), 1)[0]
                fit_event = np.polyfit(x, np.log(np.array(per_event)[keep]), 1)[0]
                print(f"{model:>8} {label}: time ~ pores^{fit_time:.2f}, "
                      f"time per event ~ pores^{fit_event:.2f}")


if __name__ == "__main__":
    main()
