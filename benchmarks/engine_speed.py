"""End-to-end speed of the engine, as ratios against the direct vapour path in the same run.

    python benchmarks/engine_speed.py [--n 100] [--repeat 1] [--models rigid paper]

For each model, runs ``python -m netmodel run`` on the default scene at n x n pores with
n boundary-layer rows to breakthrough, once with ``vapour.solver = "incremental"`` (the
default: a kept factorisation with low-rank updates and the incremental interface) and once
with ``vapour.solver = "direct"`` (a fresh factorisation every event, the previous engine's
vapour path), and prints the whole-command wall time (start-up included), the events, the
vapour time per event from ``/timing``, and the ratio direct / incremental. The invasion
sequences of the two runs are compared too (they must be identical).

``--refactor-every 16 32 64 128`` instead times the rigid run for each
``vapour.refactor_every`` (the values behind its default, 0 = by lattice size, were
measured this way; see the README, Benchmarks).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np


def cli_run(n: int, model: str, solver: str, out: str, *extra: str) -> float:
    cmd = [sys.executable, "-m", "netmodel", "run", "--out", out, "--overwrite", "-q",
           "--set", f"network.nx={n}", "--set", f"network.ny={n}",
           "--set", f"boundary_layer.rows={n}", "--set", f"mechanics.model={model}",
           "--set", f"vapour.solver={solver}", *extra]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--models", nargs="+", default=["rigid", "paper"])
    ap.add_argument("--refactor-every", type=int, nargs="+", default=None)
    args = ap.parse_args()
    import netmodel

    if args.refactor_every:
        print(f"rigid, {args.n} x {args.n}, whole command, min of {args.repeat}")
        with tempfile.TemporaryDirectory() as tmp:
            out = os.path.join(tmp, "r.h5")
            for k in args.refactor_every:
                wall = min(cli_run(args.n, "rigid", "incremental", out, "--set",
                                   f"vapour.refactor_every={k}") for _ in range(args.repeat))
                print(f"  refactor_every {k:>4}: {wall:6.2f} s")
        return

    print(f"{args.n} x {args.n} pores, {args.n} BL rows, lambda 0.1, seed 0, to breakthrough; "
          f"whole command, min of {args.repeat}")
    print(f"{'model':>8} {'vapour':>12} {'events':>7} {'wall s':>8} {'vapour ms/ev':>13} "
          f"{'factorisations':>15} {'direct/incr':>12}")
    with tempfile.TemporaryDirectory() as tmp:
        for model in args.models:
            walls, results = {}, {}
            for solver in ("direct", "incremental"):
                out = os.path.join(tmp, f"{model}_{solver}.h5")
                walls[solver] = min(cli_run(args.n, model, solver, out)
                                    for _ in range(args.repeat))
                results[solver] = netmodel.load(out)
            same = np.array_equal(results["direct"].series.invaded_pore,
                                  results["incremental"].series.invaded_pore)
            for solver in ("direct", "incremental"):
                r, t = results[solver], results[solver].timing
                ratio = walls["direct"] / walls[solver]
                print(f"{model:>8} {solver:>12} {r.events:>7d} {walls[solver]:>8.2f} "
                      f"{1e3 * t['vapour_solve_s'] / r.events:>13.3f} "
                      f"{t['vapour_factorisations']:>15d} {ratio:>12.2f}")
            print(f"{'':>8} same invasion sequence: {same}")


if __name__ == "__main__":
    main()
