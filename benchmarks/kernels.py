"""Whole deformable runs with the compiled kernels against NumPy, by lattice size.

    python benchmarks/kernels.py [--sizes 32 48 64 100] [--repeat 3] [--model paper]
                                 [--kernels compiled numba numpy] [--set KEY=VALUE ...]

For each size n, runs ``python -m netmodel run`` on the default scene at n x n pores and n
BL rows with ``mechanics.model = --model``, to breakthrough, once with each
``mechanics.kernels`` of ``--kernels`` per repeat, in turn (each round under the same
conditions), and prints the median wall time of each, the median of the per-round ratios
of each to the last one named (NumPy by default; < 1: faster) with their range, and the
median peak resident memory of each (the child process's maximum RSS: numba's code
generator has its own cost). A process that runs numba's kernels pays numba's load (its
import and the cached kernels) once, so their ratio falls with the size; where it crosses
1 is what ``mechanics.kernels = auto`` uses (netmodel.mechanics.solvers.KERNEL_MIN_PORES).
The compiled module (``compiled``) has no such load. numba's kernels are compiled before
the first round (a warm-up run), so the compilation itself (once per machine) is not in
the times; ``--compile`` also times a run with an empty numba cache.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def run(n: int, kernels: str, model: str, overrides: list[str], folder: str,
        env: dict[str, str] | None = None) -> tuple[float, float]:
    """(wall time in s, peak resident memory in MiB) of one run command."""
    sets = [f"network.nx={n}", f"network.ny={n}", f"boundary_layer.rows={n}",
            f"mechanics.model={model}", f"mechanics.kernels={kernels}", *overrides]
    args = [arg for kv in sets for arg in ("--set", kv)]
    t0 = time.perf_counter()
    with tempfile.TemporaryFile() as err:
        proc = subprocess.Popen([sys.executable, "-m", "netmodel", "-q", "run", *args,
                                 "--out", os.path.join(folder, "r.h5"), "--overwrite"],
                                stdout=subprocess.DEVNULL, stderr=err, env=env)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            err.seek(0)
            raise SystemExit(f"a run failed: {err.read().decode().strip()}")
    return wall, usage.ru_maxrss / 1024.0  # Linux: ru_maxrss in KiB


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[32, 48, 64, 100])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--model", default="paper", choices=("paper", "chain_exact"))
    ap.add_argument("--compile", action="store_true",
                    help="also time one run that compiles the kernels (empty cache)")
    ap.add_argument("--kernels", nargs="+", default=["compiled", "numba", "numpy"],
                    choices=("compiled", "numba", "numpy"),
                    help="mechanics.kernels values to run; ratios are to the last one")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        if args.compile:
            cache = Path(folder) / "numba-cache"
            env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
            n = min(args.sizes)
            cold, _ = run(n, "numba", args.model, args.set, folder, env)
            warm, _ = run(n, "numba", args.model, args.set, folder, env)
            print(f"{n} x {n}: empty kernel cache {cold:.2f} s, cached {warm:.2f} s "
                  f"(compilation ~{cold - warm:.1f} s, once per machine)")
            shutil.rmtree(cache, ignore_errors=True)
        if "numba" in args.kernels:
            run(min(args.sizes), "numba", args.model, args.set, folder)  # compiled, cached
        names, ref = args.kernels, args.kernels[-1]
        print(f"{args.model}, to breakthrough; medians of {args.repeat} rounds; ratios to {ref}")
        print(f"{'size':>9s} " + " ".join(f"{k + ' s':>10s} {k + '/' + ref:>16s} {'range':>11s}"
                                           for k in names[:-1])
              + f" {ref + ' s':>10s} " + " ".join(f"{k + ' MiB':>13s}" for k in names))
        for n in args.sizes:
            times: dict[str, list[float]] = {k: [] for k in names}
            peaks: dict[str, list[float]] = {k: [] for k in names}
            for _ in range(args.repeat):
                for kernels in names:
                    wall, peak = run(n, kernels, args.model, args.set, folder)
                    times[kernels].append(wall)
                    peaks[kernels].append(peak)
            cells = []
            for k in names[:-1]:
                ratios = [a / b for a, b in zip(times[k], times[ref])]
                cells.append(f"{statistics.median(times[k]):10.2f} "
                             f"{statistics.median(ratios):16.3f} "
                             f"{min(ratios):5.3f}-{max(ratios):5.3f}")
            print(f"{n:4d}x{n:<4d} " + " ".join(cells)
                  + f" {statistics.median(times[ref]):10.2f} "
                  + " ".join(f"{statistics.median(peaks[k]):13.1f}" for k in names))


if __name__ == "__main__":
    main()
