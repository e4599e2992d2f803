"""``mechanics.coupling`` and ``drying.redistribution``: effect and cost on small media.

    python benchmarks/coupling_options.py [--n 20] [--seeds 0 1 2] [--eps0 0.05 0.01]
                                          [--model paper]

For each eps0 and seed (lambda 0.1, n x n pores, n/2 BL rows, to breakthrough) runs the
default (after_event, redistribution on), ``mechanics.coupling = "quasi_static"`` and
``drying.redistribution = false`` and prints S_BT, t~_BT, events, wall time and, for
quasi_static, the mechanics solves per event its fixed point made. Single realisations:
differences between options are only meaningful against the seed-to-seed scatter shown.
"""

from __future__ import annotations

import argparse
import time

from netmodel.drying import DryingModel
from netmodel.scene import resolve_scene

OPTIONS = {"default": [], "quasi_static": ["mechanics.coupling=quasi_static"],
           "no_redistribution": ["drying.redistribution=false"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--eps0", type=float, nargs="+", default=[0.05, 0.01])
    ap.add_argument("--model", default="paper", choices=("paper", "chain_exact"))
    args = ap.parse_args()
    print(f"{args.model}, {args.n} x {args.n}, lambda 0.1, BL rows {args.n // 2}")
    print("eps0   seed option             S_BT     t_BT     events  wall_s  solves/event")
    for eps0 in args.eps0:
        for seed in args.seeds:
            for name, sets in OPTIONS.items():
                scene = resolve_scene(None, [
                    f"network.nx={args.n}", f"network.ny={args.n}",
                    f"boundary_layer.rows={max(args.n // 2, 1)}", "disorder.lambda=0.1",
                    f"disorder.seed={seed}", f"mechanics.model={args.model}",
                    f"grains.eps0={eps0}", *sets])
                model = DryingModel(scene)
                t0 = time.perf_counter()
                res = model.run()
                wall = time.perf_counter() - t0
                solves = model.quasi_static.trials / res.events if model.quasi_static else 0
                bt = res.breakthrough
                print(f"{eps0:<6} {seed:<4} {name:<18} {bt['saturation']:.4f}   "
                      f"{bt['time_nd']:.4f}   {res.events:<7} {wall:<7.2f} {solves:.1f}")


if __name__ == "__main__":
    main()
