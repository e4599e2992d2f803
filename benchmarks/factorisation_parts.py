"""What one refactorisation of the kept vapour factor costs, part by part (CHOLMOD).

    python benchmarks/factorisation_parts.py [--n 100] [--saturation 0.6] [--repeat 50]

Runs the default scene with ``mechanics.model = paper`` at n x n pores and n BL rows until
S <= ``--saturation`` (a deformable run refactorises at every event), then times, on the
air system of that state (min over ``--repeat`` calls, in microseconds):

- the factor's matrix (its entries and the CSC arrays handed to CHOLMOD): entries written
  from the throat conductances (what the engine does, ``IncrementalVapour._kept_values``)
  and summed over the lattice pattern then gathered through the kept order (the previous
  way, ``_lattice_values`` + ``_KeptOrder.matrix``);
- CHOLMOD's symbolic analysis alone, its numeric factorisation alone (the pattern analysed
  once), and the two together as the engine calls them (simplicial, the kept order);
- the supernodal factorisation of the same matrix, for comparison;
- one solve with the factor, and three unit right-hand sides solved one by one and in
  one call (as the low-rank update solves for unknowns that join it together,
  ``vapour.SOLVE_BATCH``).

The symbolic analysis is redone at every event because each event adds an air unknown, so
the pattern changes; the numeric part is the floor of an exact deformable event.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def best_us(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return 1e6 * best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--saturation", type=float, default=0.6)
    ap.add_argument("--repeat", type=int, default=50)
    args = ap.parse_args()
    from sksparse.cholmod import analyze, cholesky

    from netmodel.drying import DryingModel
    from netmodel.scene import resolve_scene

    n = args.n
    scene = resolve_scene(None, [f"network.nx={n}", f"network.ny={n}", f"boundary_layer.rows={n}",
                                 "mechanics.model=paper", "vapour.factorisation=cholmod",
                                 "stop.at=saturation", f"stop.saturation={args.saturation}"])
    model = DryingModel(scene)
    model.run()
    v = model.vapour
    v.psi(np.array([v.n - 1]))  # the factor of this state
    kept, air, radius = v._kept, v.base_air, v.base_radius
    matrix = kept.csc(v._kept_values(air, radius))
    symbolic = analyze(matrix, mode="simplicial", ordering_method="natural")
    factor = symbolic.cholesky(matrix)
    rhs = np.ones(matrix.shape[0])
    three = np.zeros((matrix.shape[0], 3))  # three unit columns, as the update's solves
    three[[0, matrix.shape[0] // 2, matrix.shape[0] - 1], [0, 1, 2]] = 1.0
    singles = [np.ascontiguousarray(three[:, j]) for j in range(3)]
    rows = [
        ("entries, written from the conductances",
         lambda: kept.csc(v._kept_values(air, radius))),
        ("entries, lattice sums + gather (previous)",
         lambda: kept.matrix(v._lattice_values(air, radius))),
        ("CHOLMOD symbolic analysis (natural order)",
         lambda: analyze(matrix, mode="simplicial", ordering_method="natural")),
        ("CHOLMOD numeric factorisation (analysed)", lambda: symbolic.cholesky(matrix)),
        ("CHOLMOD analysis + factorisation (engine)",
         lambda: cholesky(matrix, mode="simplicial", ordering_method="natural")),
        ("CHOLMOD supernodal, same matrix",
         lambda: cholesky(matrix, mode="supernodal", ordering_method="natural")),
        ("one solve with the factor", lambda: factor(rhs)),
        ("three unit columns, one solve each", lambda: [factor(x) for x in singles]),
        ("three unit columns in one solve (SOLVE_BATCH)", lambda: factor(three)),
    ]
    print(f"{n} x {n} pores + {n} BL rows, paper, S = {model.saturation():.3f}: "
          f"{matrix.shape[0]} air unknowns, {matrix.nnz} stored entries, "
          f"nnz(L) = {factor.L().nnz}; min of {args.repeat}")
    for label, fn in rows:
        print(f"  {label:44s} {best_us(fn, args.repeat):9.1f} us")


if __name__ == "__main__":
    main()
