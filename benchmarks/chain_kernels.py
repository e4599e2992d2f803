"""Time of each chain kernel per event inside a deformable run, by implementation.

    python benchmarks/chain_kernels.py [--n 100] [--kernels avx2 baseline numba]
                                       [--rounds 2] [--set KEY=VALUE ...]

Runs the default scene at n x n pores with n BL rows, ``mechanics.model = paper`` (or
the model a ``--set mechanics.model=...`` names, e.g. chain_exact), to breakthrough, in
this process, once per implementation per round (in turn, so that the machine's drift
reaches each alike): ``avx2`` and ``baseline`` are the two builds of the
compiled module (netmodel._chains_avx2, netmodel._chains, behind
netmodel.compiled.ChainKernels), ``numba`` netmodel.kernels. Each kernel call is timed
with perf_counter (~0.2 us a call of overhead, the same for each), and the median over the
rounds of the time per event is printed per kernel, with the run's own wall time. The
runs give the same numbers whichever ran (tests/mechanics/test_chain_kernels.py), so
their events are the same. numba's kernels are compiled (or loaded from its cache) by a
warm-up run of 16 x 16 pores first.
"""

from __future__ import annotations

import argparse
import collections
import importlib
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

KERNELS = ("chain_loads", "paper_steps", "chain_exact_step", "chain_exact", "chain_state",
           "publish", "eq7_update_throats", "cluster_curvature", "critical_deficits",
           "kept_values")


class Timed:
    """The kernels of ``base`` with each call of KERNELS timed into ``spent`` (s)."""

    def __init__(self, base, name: str, spent: collections.Counter) -> None:
        self.base, self.name, self.spent = base, name, spent

    def __getattr__(self, attr: str):
        function = getattr(self.base, attr)
        if attr not in KERNELS:
            return function

        def timed(*args):
            t0 = time.perf_counter()
            out = function(*args)
            self.spent[attr] += time.perf_counter() - t0
            return out

        return timed


def implementation(name: str):
    from netmodel import compiled

    if name == "numba":
        return importlib.import_module("netmodel.kernels")
    module = importlib.import_module("netmodel._chains_avx2" if name == "avx2"
                                     else "netmodel._chains")
    return compiled.ChainKernels(module)


def run(n: int, name: str, settings: list[str]) -> tuple[int, float, collections.Counter]:
    """(events, wall time of the run in s, seconds per kernel) of one run."""
    import netmodel.mechanics.solvers as solvers
    from netmodel.drying import DryingModel
    from netmodel.scene import resolve_scene

    spent: collections.Counter = collections.Counter()
    base = implementation(name)
    chosen = solvers._kernels
    solvers._kernels = lambda kernel, pores: Timed(base, "compiled" if name != "numba"
                                                   else "numba", spent)
    try:
        scene = resolve_scene(None, [f"network.nx={n}", f"network.ny={n}",
                                     f"boundary_layer.rows={n}", "mechanics.model=paper",
                                     *settings])
        model = DryingModel(scene)
        t0 = time.perf_counter()
        result = model.run()
        wall = time.perf_counter() - t0
    finally:
        solvers._kernels = chosen
    return result.events, wall, spent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--kernels", nargs="+", default=["avx2", "baseline", "numba"],
                    choices=("avx2", "baseline", "numba"))
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    if "numba" in args.kernels:
        run(16, "numba", [])  # numba compiles or loads its kernels
    per_event: dict[str, dict[str, list[float]]] = {
        k: collections.defaultdict(list) for k in args.kernels}
    events = {}
    for _ in range(args.rounds):
        for name in args.kernels:
            count, wall, spent = run(args.n, name, args.set)
            events[name] = count
            per_event[name]["run (s)"].append(wall)
            for kernel in KERNELS:
                per_event[name][kernel].append(1e3 * spent[kernel] / count)
            per_event[name]["sum"].append(1e3 * sum(spent.values()) / count)
    model = ([s.split("=", 1)[1] for s in args.set if s.startswith("mechanics.model=")]
             or ["paper"])[-1]
    print(f"{model}, {args.n} x {args.n} pores, {args.n} BL rows"
          f"{''.join(', ' + s for s in args.set)}; medians of {args.rounds} rounds; "
          f"ms per event ({', '.join(f'{k}: {events[k]} events' for k in args.kernels)})")
    print(f"{'kernel':>20} " + " ".join(f"{k:>10}" for k in args.kernels))
    for row in (*KERNELS, "sum", "run (s)"):
        print(f"{row:>20} " + " ".join(f"{statistics.median(per_event[k][row]):10.4f}"
                                       for k in args.kernels))


if __name__ == "__main__":
    main()
