"""How the work an exact event must do grows with the lattice: menisci per event, events.

    python benchmarks/front_size.py [--sizes 25 50 100 141 200 283 400] [--model rigid]

Every event of the engine needs the evaporation rate of every liquid cluster (the next
event is the cluster that first reaches its critical deficit, and one invasion changes the
vapour field everywhere), and a cluster's rate is the sum over its menisci. So a run that
refreshes every cluster's rate at every event, as this engine does, reads every meniscus
once per event, and its time is at least proportional to the sum over events of the
number of menisci. This script runs the default
scene (lambda 0.1, seed 0, n x n pores, n BL rows, to breakthrough) in this process for
each size, counts the menisci at every event, and prints the events, the mean menisci per
event and their sum, with the least-squares exponents of each against the number of pores
(over all sizes and from 100 x 100 on). The exponent of the sum is, on these realisations,
a lower bound on the exponent that such a run's time approaches on large lattices. Times
are not measured.
"""

from __future__ import annotations

import argparse

import numpy as np


def count(n: int, model: str) -> tuple[int, float]:
    """(events, mean menisci per event) of the default scene at n x n to breakthrough."""
    from netmodel.drying import DryingModel
    from netmodel.scene import resolve_scene

    scene = resolve_scene(None, [f"network.nx={n}", f"network.ny={n}",
                                 f"boundary_layer.rows={n}", f"mechanics.model={model}"])
    model_ = DryingModel(scene)
    per_event: list[int] = []

    class Count:
        def on_advance(self, *args):
            pass

        def on_record(self, m, record):
            per_event.append(m.interface.count)

    model_.observers.append(Count())
    result = model_.run()
    return result.events, float(np.mean(per_event))


def exponent(pores, values) -> float:
    return float(np.polyfit(np.log(pores), np.log(values), 1)[0])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[25, 50, 100, 141, 200, 283, 400])
    ap.add_argument("--model", default="rigid")
    args = ap.parse_args(argv)
    pores, events, menisci = [], [], []
    print(f"{'pores':>11} {'events':>7} {'menisci/event':>14} {'sum':>12}")
    for n in args.sizes:
        e, m = count(n, args.model)
        pores.append(n * n)
        events.append(e)
        menisci.append(m)
        print(f"{n:>5} x {n:<4} {e:>7d} {m:>14.1f} {e * m:>12.4g}", flush=True)
    pores, events, menisci = (np.array(x, dtype=float) for x in (pores, events, menisci))
    for label, keep in (("all sizes", pores > 0), (">= 100 x 100", pores >= 100 * 100)):
        if keep.sum() < 2:
            continue
        print(f"{label}: events ~ pores^{exponent(pores[keep], events[keep]):.2f}, "
              f"menisci per event ~ pores^{exponent(pores[keep], menisci[keep]):.2f}, "
              f"their sum ~ pores^{exponent(pores[keep], events[keep] * menisci[keep]):.2f}")


if __name__ == "__main__":
    main()
