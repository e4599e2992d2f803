"""What the radius tolerance's bound on an update's solves (``vapour.MAX_JOINS``) costs.

    python benchmarks/join_bound.py [--bounds 1e9 32 48 64 96 128] [--rounds 2]
                                    [--set KEY=VALUE ...]

Runs one scene (default: 100 x 100 pores and BL rows, ``mechanics.model = paper``,
``vapour.radius_tolerance = 3e-3``, eps0 0.005, to S = 0.05; ``--set`` adds or overrides
keys) in this process once per bound per round, the bounds in turn (so that the machine's
drift reaches each alike), with ``netmodel.vapour.MAX_JOINS`` set to the bound (1e9: no
bound). Prints per run the factorisations, the solves with the kept factor, the run's wall
time and its breakthrough saturation. Run it with nothing else on the machine.
"""

from __future__ import annotations

import argparse
import time

DEFAULT = ("network.nx=100", "network.ny=100", "boundary_layer.rows=100",
           "mechanics.model=paper", "vapour.radius_tolerance=3e-3", "grains.eps0=0.005",
           "stop.at=saturation", "stop.saturation=0.05")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bounds", nargs="+", type=float, default=[1e9, 32, 48, 64, 96, 128])
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    from netmodel import vapour
    from netmodel.drying import DryingModel
    from netmodel.scene import resolve_scene

    scene_settings = [*DEFAULT, *args.set]
    print(f"{', '.join(scene_settings)}")
    print(f"{'round':>5} {'bound':>10} {'factorisations':>15} {'solves':>10} {'wall s':>8} "
          f"{'S_BT':>10}")
    for round_ in range(1, args.rounds + 1):
        for bound in args.bounds:
            vapour.MAX_JOINS = int(bound)
            model = DryingModel(resolve_scene(None, scene_settings))
            t0 = time.perf_counter()
            res = model.run()
            wall = time.perf_counter() - t0
            s_bt = res.breakthrough["saturation"] if res.breakthrough else float("nan")
            print(f"{round_:>5} {bound:>10.3g} {res.timing['vapour_factorisations']:>15} "
                  f"{res.timing['vapour_solves']:>10} {wall:>8.1f} {s_bt:>10.6f}", flush=True)


if __name__ == "__main__":
    main()
