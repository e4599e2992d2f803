"""Ensemble statistics of breakthrough over realisations (paper §2.3: mean +- standard error).

    python -m validation.ensemble [--n 50] [--lambda 0.1] [--seeds 8]
                                  [--eps0 0.2 0.05 0.02 0.01] [--model paper]

Runs the default scene on an n x n medium (n BL rows) rigid and with the mechanics model at
each eps0, for seeds 0..seeds-1 (the same throat arrangement for every eps0, as in the
paper), and prints S_BT, e~_BT and t~_BT as mean +- standard error. It runs netmodel only;
the numbers are what the Fig. 4 / Fig. 5 trends of the paper are checked against.
"""

from __future__ import annotations

import argparse

from netmodel.drying import DryingModel
from netmodel.scene import resolve_scene
from netmodel.sweep import mean_sem


def breakthrough(n: int, lam: float, seed: int, model: str, eps0: float) -> dict[str, float]:
    scene = resolve_scene(None, [f"network.nx={n}", f"network.ny={n}", f"boundary_layer.rows={n}",
                                 f"disorder.lambda={lam}", f"disorder.seed={seed}",
                                 f"mechanics.model={model}", f"grains.eps0={eps0}"])
    return DryingModel(scene).run().breakthrough


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--lambda", dest="lam", type=float, default=0.1)
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--eps0", type=float, nargs="+", default=[0.2, 0.05, 0.02, 0.01])
    ap.add_argument("--model", default="paper", choices=["paper", "chain_exact", "newton_2d"])
    args = ap.parse_args(argv)
    print(f"{args.n} x {args.n}, lambda {args.lam}, seeds 0..{args.seeds - 1}: "
          f"mean +- standard error")
    print(f"{'model':>12} {'eps0':>6} {'S_BT':>16} {'e~_BT':>16} {'t~_BT':>16}")
    for model, eps0 in [("rigid", 0.05)] + [(args.model, e) for e in args.eps0]:
        bts = [breakthrough(args.n, args.lam, s, model, eps0) for s in range(args.seeds)]
        cells = []
        for key in ("saturation", "rate_nd", "time_nd"):
            mean, sem, _ = mean_sem(bt[key] for bt in bts)
            cells.append(f"{mean:.3f} +- {sem:.3f}")
        label = "-" if model == "rigid" else f"{eps0:g}"
        print(f"{model:>12} {label:>6} " + " ".join(f"{c:>16}" for c in cells), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
