"""Error against run time of the ``vapour.radius_tolerance`` approximation (deformable runs).

    python benchmarks/vapour_tolerance.py [--n 60] [--seeds 0 1] [--eps0 0.05]
                                          [--tolerances 0 1e-6 1e-5 1e-4 1e-3 1e-2]
                                          [--saturation S]

For each seed, runs ``mechanics.model = "paper"`` (lambda 0.1, n x n pores, n BL rows, to
breakthrough, or with ``--saturation`` on to that S, as the paper sweep's drying curves do;
the breakthrough values are recorded on the way) with the exact vapour path (tolerance 0) and with each tolerance, in this one
process, and prints per tolerance: wall time and its ratio to the exact run's, the
differences of S_BT, t~_BT and e~_BT from the exact run (max over seeds), the share of events
whose invaded pore differs from the exact sequence (position by position; the two sequences
are compared up to the shorter one), and the factorisations per event.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import netmodel


def run(n: int, seed: int, eps0: float, tol: float, saturation: float | None = None):
    t0 = time.perf_counter()
    stop = {} if saturation is None else {"stop__at": "saturation", "stop__saturation": saturation}
    res = netmodel.run(None, network__nx=n, network__ny=n, boundary_layer__rows=n,
                       disorder__seed=seed, mechanics__model="paper", grains__eps0=eps0,
                       vapour__radius_tolerance=tol, **stop)
    return res, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=60)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--eps0", type=float, default=0.05)
    ap.add_argument("--tolerances", type=float, nargs="+",
                    default=[0.0, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2])
    ap.add_argument("--saturation", type=float, default=None,
                    help="run on to this saturation (default: stop at breakthrough)")
    args = ap.parse_args()
    to = "breakthrough" if args.saturation is None else f"S = {args.saturation:g}"
    print(f"paper, {args.n} x {args.n}, lambda 0.1, eps0 {args.eps0}, seeds {args.seeds}, "
          f"to {to}; differences are max over seeds against tolerance 0")
    print(f"{'tolerance':>10} {'wall s':>8} {'wall/exact':>11} {'|dS_BT|':>9} {'|dt~_BT|':>9} "
          f"{'|de~_BT|':>9} {'seq. diff':>10} {'fact./event':>12}")
    exact = {}
    for tol in args.tolerances:
        walls, ds, dt, de, seq, fact = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        for seed in args.seeds:
            res, wall = run(args.n, seed, args.eps0, tol, args.saturation)
            walls += wall
            bt = res.breakthrough
            fact = max(fact, res.timing["vapour_factorisations"] / res.events)
            if tol == 0.0:
                exact[seed] = (res, wall)
                continue
            ref = exact[seed][0]
            rb = ref.breakthrough
            ds = max(ds, abs(bt["saturation"] - rb["saturation"]))
            dt = max(dt, abs(bt["time_nd"] - rb["time_nd"]))
            de = max(de, abs(bt["rate_nd"] - rb["rate_nd"]))
            a, b = ref.series.invaded_pore, res.series.invaded_pore
            m = min(len(a), len(b))
            seq = max(seq, float(np.mean(a[:m] != b[:m])) + abs(len(a) - len(b)) / len(a))
        base = sum(w for _, w in exact.values())
        print(f"{tol:>10.0e} {walls:>8.2f} {walls / base:>11.3f} {ds:>9.2e} {dt:>9.2e} "
              f"{de:>9.2e} {seq:>10.4f} {fact:>12.3f}")


if __name__ == "__main__":
    main()
