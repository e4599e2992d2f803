"""The kept vapour factor's matrix, built two ways inside a deformable run: per event, us.

    python benchmarks/kept_matrix.py [--n 100] [--set KEY=VALUE ...]

Runs the default scene at n x n pores and n BL rows with ``mechanics.model = paper`` to
breakthrough (the exact path refactorises at every event). At each factorisation the matrix
handed to CHOLMOD is built twice, in alternating order, each timed with perf_counter:

- ``one pass``: what the engine does (``IncrementalVapour._kept_matrix``): the values, row
  indices and column pointers in one compiled pass over tables kept in the elimination
  order (``_KeptOrder.tables``), and the matrix object set up from them directly;
- ``two steps``: the previous way: the values from the lattice-numbered tables
  (``_kept_values``), then the index arrays shifted in NumPy and the matrix built by SciPy's
  checking constructor.

The run itself goes on with the one-pass matrix; the two are checked to be the same arrays
at every event. Inside a run these arrays and SciPy's Python code are cold in the caches
(the factorisation before them has replaced them), so both take several times what they
take in a loop of their own; this is the cost the run pays.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--set", action="append", default=[], dest="settings")
    args = ap.parse_args()

    import netmodel.vapour as vapour
    from netmodel import compiled
    from netmodel.drying import DryingModel
    from netmodel.scene import resolve_scene

    if compiled.events is None:
        raise SystemExit("netmodel._events is not built: there is only one way here")
    spent = {"one pass": [], "two steps": []}
    one_pass = vapour.IncrementalVapour._kept_matrix

    def two_steps(v, air, radius):
        kept = v._kept
        return vapour._csc_checked(v._kept_values(air, radius),
                                   kept.rows[kept.start:] - np.int32(kept.first),
                                   kept.indptr(), 2 * kept.n - kept.first)

    def both(v, air, radius):
        ways = (("one pass", lambda: one_pass(v, air, radius)),
                ("two steps", lambda: two_steps(v, air, radius)))
        if len(spent["one pass"]) % 2:
            ways = ways[::-1]
        built = {}
        for name, build in ways:
            t = time.perf_counter()
            built[name] = build()
            spent[name].append(time.perf_counter() - t)
        a, b = built["one pass"], built["two steps"]
        if not (np.array_equal(a.data, b.data) and np.array_equal(a.indices, b.indices)
                and np.array_equal(a.indptr, b.indptr) and a.shape == b.shape):
            raise SystemExit("the two ways built different matrices")
        return a

    vapour.IncrementalVapour._kept_matrix = both
    n = args.n
    scene = resolve_scene(None, [f"network.nx={n}", f"network.ny={n}", f"boundary_layer.rows={n}",
                                 "mechanics.model=paper", "stop.at=breakthrough", *args.settings])
    DryingModel(scene).run()
    one, two = (np.array(spent[k]) for k in ("one pass", "two steps"))
    print(f"{n} x {n} pores + {n} BL rows, paper to breakthrough: {one.size} matrices built "
          f"both ways (the same arrays each time), us per matrix")
    for label, values in (("one pass (the engine)", one), ("two steps (previous)", two)):
        print(f"  {label:22s}  mean {1e6 * values.mean():7.1f}  "
              f"median {1e6 * np.median(values):7.1f}")
    print(f"  ratio of the sums {one.sum() / two.sum():.3f}, median of the per-event ratios "
          f"{np.median(one / two):.3f}")


if __name__ == "__main__":
    main()
