"""End to end: deformable drying to breakthrough next to the rigid run, as a ratio.

    python benchmarks/drying_deformable.py [--n 100] [--eps0 0.05] [--models paper chain_exact]

Runs the default scene (n x n pores, n BL rows, lambda = 0.1) rigid and with each
mechanics model, in this one process, and prints wall time, events, the time spent in
vapour solves and in step (v) (pressures, mechanics solve, radius update) per event, and
the ratio of each deformable run's wall time to the rigid run's.
"""

from __future__ import annotations

import argparse

from netmodel.drying import DryingModel
from netmodel.scene import resolve_scene


def run(n: int, model: str, eps0: float):
    scene = resolve_scene(None, [f"network.nx={n}", f"network.ny={n}", f"boundary_layer.rows={n}",
                                 f"mechanics.model={model}", f"grains.eps0={eps0}"])
    res = DryingModel(scene).run()
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--eps0", type=float, default=0.05)
    ap.add_argument("--models", nargs="+", default=["paper", "chain_exact"])
    args = ap.parse_args()
    print(f"{args.n} x {args.n}, lambda 0.1, eps0 {args.eps0}, to breakthrough")
    print(f"{'model':>12} {'events':>7} {'wall s':>8} {'vapour ms/ev':>13} "
          f"{'step v ms/ev':>13} {'S_BT':>7} {'wall / rigid':>13}")
    base = None
    for model in ["rigid", *args.models]:
        res = run(args.n, model, args.eps0)
        t = res.timing
        ev = t["events"]
        wall = t["wall_time_s"]
        base = base or wall
        mech = t.get("mechanics_solve_s", 0.0)
        print(f"{model:>12} {int(ev):>7d} {wall:>8.2f} {1e3 * t['vapour_solve_s'] / ev:>13.2f} "
              f"{1e3 * mech / ev:>13.2f} {res.breakthrough['saturation']:>7.4f} "
              f"{wall / base:>13.2f}")


if __name__ == "__main__":
    main()
