"""Concurrent runs with and without single-threaded numerical libraries.

    python benchmarks/sweep_threads.py [--runs 2] [--repeat 3] [--compare threads|work-ahead]
                                       [--set KEY=VALUE ...]

A sweep starts its runs in parallel, one per core (``--workers``, default the number of
cores). Each run is one ``python -m netmodel run`` process; numpy's OpenBLAS starts a thread
per core of its own in each, for the small dense products of the low-rank vapour update.
This script times ``--runs`` concurrent runs of the default scene (rigid, 100 x 100, to
breakthrough) twice per repeat, in turn: with the environment a sweep gives its runs
(:func:`netmodel.sweep.run_environment`: OPENBLAS / OMP / MKL threads 1) and with those
variables removed (the libraries' default). It prints the wall time of each batch and the
median ratio pinned / default (< 1: pinning is faster). Since the engine runs BLAS on one
thread itself during a run (:func:`netmodel.drying.one_blas_thread`), the variables now
decide only how many threads the libraries start when they load, and the ratio the README
quotes (0.95) was measured before that.

``--compare work-ahead`` times instead the sweep's environment (which sets
``NETMODEL_WORK_AHEAD=0``) against the same with ``NETMODEL_WORK_AHEAD=1``: the exact
deformable runs' symbolic analysis on a thread of its own (netmodel.vapour.WORK_AHEAD), in
runs that fill the cores (use with ``--set mechanics.model=paper``); it prints the median
ratio off / on (< 1: the sweep's setting is faster).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

from netmodel.sweep import RUN_THREAD_VARIABLES, run_environment


def batch(runs: int, env: dict[str, str], overrides: list[str], folder: str) -> float:
    """Wall time (s) of ``runs`` concurrent runs started together."""
    sets = [arg for kv in overrides for arg in ("--set", kv)]
    t0 = time.perf_counter()
    procs = [subprocess.Popen([sys.executable, "-m", "netmodel", "-q", "run", *sets, "--out",
                               os.path.join(folder, f"r{k}.h5"), "--overwrite"],
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
             for k in range(runs)]
    for proc in procs:
        _, err = proc.communicate()
        if proc.returncode != 0:
            raise SystemExit(f"a run failed: {err.decode().strip()}")
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--compare", choices=("threads", "work-ahead"), default="threads")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    if args.compare == "threads":
        default = {k: v for k, v in os.environ.items() if k not in RUN_THREAD_VARIABLES}
        envs = {"pinned": run_environment(default), "default": default}
    else:
        sweep = run_environment({k: v for k, v in os.environ.items()
                                 if k != "NETMODEL_WORK_AHEAD"})
        envs = {"off": sweep, "on": {**sweep, "NETMODEL_WORK_AHEAD": "1"}}
    a, b = envs
    times: dict[str, list[float]] = {a: [], b: []}
    with tempfile.TemporaryDirectory() as folder:
        for _ in range(args.repeat):
            for name, env in envs.items():
                times[name].append(batch(args.runs, env, args.set, folder))
    for name, values in times.items():
        print(f"{name:8s} {args.runs} concurrent runs: "
              + " ".join(f"{v:.2f}" for v in values) + " s")
    ratios = [x / y for x, y in zip(times[a], times[b])]
    print(f"{a} / {b} wall time: median {statistics.median(ratios):.3f} "
          f"(range {min(ratios):.3f}-{max(ratios):.3f}, {args.repeat} pairs)")


if __name__ == "__main__":
    main()
