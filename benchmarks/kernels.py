"""Whole deformable runs with the compiled kernels against NumPy, by lattice size.

    python benchmarks/kernels.py [--sizes 32 48 64 100] [--repeat 3] [--model paper]
                                 [--set KEY=VALUE ...]

For each size n, runs ``python -m netmodel run`` on the default scene at n x n pores and n
BL rows with ``mechanics.model = --model``, to breakthrough, once with
``mechanics.kernels = numba`` and once with ``numpy`` per repeat, in turn (each pair under
the same conditions), and prints the median wall time of each and the median of the
per-pair ratios numba / numpy (< 1: the kernels are faster), and the median peak resident
memory of each (the child process's maximum RSS: numba's code generator has its own
cost). A process pays numba's load
(its import and the cached kernels) once, so the ratio falls with the size; where it
crosses 1 is what ``mechanics.kernels = auto`` uses (netmodel.mechanics.solvers
.KERNEL_MIN_PORES). The kernels are compiled before the first pair (a warm-up run), so
the compilation itself (once per machine) is not in the times; ``--compile`` also times a
run with an empty kernel cache.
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
        run(min(args.sizes), "numba", args.model, args.set, folder)  # compiled and cached
        print(f"{args.model}, to breakthrough; medians of {args.repeat} pairs")
        print(f"{'size':>9s} {'numba s':>9s} {'numpy s':>9s} {'ratio':>7s} {'range':>13s} "
              f"{'numba MiB':>10s} {'numpy MiB':>10s}")
        for n in args.sizes:
            times: dict[str, list[float]] = {"numba": [], "numpy": []}
            peaks: dict[str, list[float]] = {"numba": [], "numpy": []}
            for _ in range(args.repeat):
                for kernels in ("numba", "numpy"):
                    wall, peak = run(n, kernels, args.model, args.set, folder)
                    times[kernels].append(wall)
                    peaks[kernels].append(peak)
            ratios = [a / b for a, b in zip(times["numba"], times["numpy"])]
            print(f"{n:4d}x{n:<4d} {statistics.median(times['numba']):9.2f} "
                  f"{statistics.median(times['numpy']):9.2f} {statistics.median(ratios):7.3f} "
                  f"  {min(ratios):.3f}-{max(ratios):.3f} "
                  f"{statistics.median(peaks['numba']):10.1f} "
                  f"{statistics.median(peaks['numpy']):10.1f}")


if __name__ == "__main__":
    main()
