"""Where an event's time goes: a per-stage profile of one run, in ms per event.

    python benchmarks/profile_event.py [--n 100] [--models rigid paper] [--factorisation auto]
                                       [--kernels auto] [--set KEY=VALUE ...]

Runs the default scene at n x n pores and n BL rows to breakthrough (or to the stop a
``--set stop.*`` gives) in this process, with each stage of the engine wrapped in a timer
(the wrappers cost ~1 us a call, well below the stages they time):

- vapour update: the rates stage (i) minus the refactorisations below (low-rank update,
  solves with the kept factor, psi at the fronts);
- refactorisation: assembling and factorising the kept factor (``_set_base``);
- menisci: the incremental meniscus list and owners (``pattern``);
- advance: critical deficits and the time step (ii);
- invade / split: emptying, redistribution, the ring test and any labelling (iii);
- curvatures: the cluster curvatures and pore pressures (iv);
- mechanics: the coupling's deformation and the throat radii (v).

"other" is the loop's own bookkeeping (records, observers). The shares add up to the
run's wall time (start-up excluded). ``--kernels`` is ``mechanics.kernels`` of the
deformable models (``auto``: the compiled kernels at this size; ``numpy`` for the NumPy
path); a model name may carry its own as ``paper:numpy``.
"""

from __future__ import annotations

import argparse
import functools
import time

STAGES = (("vapour update", "rates"), ("menisci", "pattern"), ("advance", "advance"),
          ("invade / split", "invade"), ("curvatures", "pressures"), ("mechanics", "deform"))


def profile(n: int, model: str, factorisation: str, kernels: str,
            settings: tuple[str, ...] = ()) -> tuple[dict[str, float], int, str]:
    from netmodel.drying import DryingModel
    from netmodel.scene import resolve_scene

    scene = resolve_scene(None, [f"network.nx={n}", f"network.ny={n}",
                                 f"boundary_layer.rows={n}", f"mechanics.model={model}",
                                 f"vapour.factorisation={factorisation}",
                                 f"mechanics.kernels={kernels}", *settings])
    dm = DryingModel(scene)
    spent = {name: 0.0 for name, _ in STAGES}
    spent["refactorisation"] = 0.0

    def timed(name, fn):
        @functools.wraps(fn)
        def wrapper(*a, **k):
            t = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                spent[name] += time.perf_counter() - t
        return wrapper

    for name, method in STAGES:
        setattr(dm, method, timed(name, getattr(dm, method)))
    vap = dm.vapour
    if hasattr(vap, "_set_base"):
        vap._set_base = timed("refactorisation", vap._set_base)
    t0 = time.perf_counter()
    res = dm.run()
    total = time.perf_counter() - t0
    spent["vapour update"] -= spent["refactorisation"]  # _set_base runs inside rates
    spent["other"] = total - sum(spent.values())
    spent["total"] = total
    backend = res.timing["vapour_backend"]
    if model != "rigid":
        backend += ", " + res.timing["mechanics_kernels"]
    return spent, res.events, backend


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--models", nargs="+", default=["rigid", "paper"])
    ap.add_argument("--factorisation", default="auto", choices=("auto", "cholmod", "superlu"))
    ap.add_argument("--kernels", default="auto", choices=("auto", "compiled", "numba", "numpy"))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a scene setting for every model, as for `netmodel run --set` "
                         "(e.g. vapour.radius_tolerance=3e-3)")
    args = ap.parse_args()
    rows = {}
    for name in args.models:
        model, _, kernels = name.partition(":")
        rows[name] = profile(args.n, model, args.factorisation, kernels or args.kernels,
                             tuple(args.set))
    names = [name for name, _ in STAGES] + ["refactorisation", "other", "total"]
    head = " ".join(f"{m + ' (' + str(rows[m][1]) + ' events, ' + rows[m][2] + ')':>34}"
                    for m in rows)
    stop = ("" if any(s.startswith("stop.") for s in args.set) else ", to breakthrough")
    print(f"{args.n} x {args.n} pores, {args.n} BL rows{stop}"
          f"{''.join(', ' + s for s in args.set)}; ms per event (share of the loop)")
    print(f"{'stage':>16} {head}")
    for name in names:
        cells = []
        for spent, events, _ in rows.values():
            cells.append(f"{1e3 * spent[name] / events:>24.3f} ({100 * spent[name] / spent['total']:5.1f} %)")
        print(f"{name:>16} {' '.join(cells)}")


if __name__ == "__main__":
    main()
