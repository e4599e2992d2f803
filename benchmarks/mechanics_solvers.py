"""Per-event cost of the mechanics solvers (netmodel.mechanics) on realistic pressure fields.

Two event sequences per lattice size, each event one ``solver.solve(pressure)``
timed with ``time.perf_counter``:

- ``finger``: liquid everywhere at p = -gamma C, an air finger grows down from
  the top one pore per event in the middle column; C drifts by a few percent per
  event (a drying cluster's curvature changes continuously), so every loaded
  chain changes at every event;
- ``scattered``: a random 30 % of the pores are air (a disordered invasion
  pattern), a few more pores invade per event and C drifts; almost every chain
  is loaded and changes at every event (the worst case for the chain solvers).

Parameters are the paper's (§2.3): 2a = 2e-6 m, R = a, E = 1e8 Pa,
gamma = 0.07 N/m, r_bar = 0.4a, and eps0 = 0.05 (no contact opens) by default.
Reported: median and 90th-percentile ms per event, and the median ratio to
"paper" in the same run. newton_2d is timed on fewer events (it is ~100x slower)
with the default stability check (smallest eigenvalue) and with the cheaper
inertia check; at eps0 = 0.05 the 50 x 50 and 100 x 100 lattices are unstable
as frictionless packings, so its rows also say whether it converged and how
often the tangent was positive definite.

Usage: python benchmarks/mechanics_solvers.py [--sizes 50 100] [--events 60]
       [--newton-events 3 (0 skips newton_2d)] [--eps0 0.05] [--seed 1]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

from netmodel.mechanics import Lattice, make_solver

A = 1e-6            # m, half lattice spacing
R = 1e-6            # m, particle radius
E = 1e8             # Pa
GAMMA = 0.07        # N/m
R_BAR = 0.4 * A     # m, mean throat radius


def finger_events(n: int, n_events: int, rng: np.random.Generator):
    """Pressure fields (Pa) of an air finger growing down the middle column."""
    curvature = 2.0 / (R_BAR * 1.1)
    column = n // 2
    for event in range(n_events):
        curvature *= 1.0 + 0.02 * rng.uniform(-1.0, 1.0)
        pressure = np.full((n, n), -GAMMA * curvature)
        pressure[: min(event + 1, n), column] = 0.0
        yield pressure


def scattered_events(n: int, n_events: int, rng: np.random.Generator):
    """Pressure fields (Pa) of a disordered pattern invading a few pores per event."""
    curvature = 2.0 / (R_BAR * 1.1)
    air = rng.random((n, n)) < 0.3
    for _ in range(n_events):
        curvature *= 1.0 + 0.02 * rng.uniform(-1.0, 1.0)
        liquid = np.flatnonzero(~air)
        air.flat[rng.choice(liquid, size=min(3, liquid.size), replace=False)] = True
        yield np.where(air, 0.0, -GAMMA * curvature)


def time_solver(model: str, lattice: Lattice, fields, **options):
    solver = make_solver(model, lattice, **options)
    times, results = [], []
    for pressure in fields:
        start = time.perf_counter()
        result = solver.solve(pressure)
        times.append(time.perf_counter() - start)
        results.append(result)
    return np.array(times) * 1e3, results


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[50, 100])
    parser.add_argument("--events", type=int, default=60)
    parser.add_argument("--newton-events", type=int, default=3)
    parser.add_argument("--eps0", type=float, default=0.05)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)

    header = (f"{'size':>8} {'events':>9} {'model':>22} {'n':>4} {'median ms':>10} "
              f"{'p90 ms':>9} {'x paper':>8} {'conv':>5} {'stable':>7} {'fallbk':>6} "
              f"{'max resid':>10}")
    print(f"mechanics per-event cost, eps0 = {args.eps0}, seed = {args.seed}")
    print(header)
    print("-" * len(header))
    for n in args.sizes:
        lattice = Lattice(n, n, A, R, E, args.eps0)
        for name, generator in (("finger", finger_events), ("scattered", scattered_events)):
            runs = [("paper", {}, args.events), ("paper", {"substeps": 4}, args.events),
                    ("chain_exact", {}, args.events),
                    ("newton_2d", {}, args.newton_events),
                    ("newton_2d", {"stability": "inertia"}, args.newton_events)]
            paper_median = None
            for model, options, n_events in runs:
                if n_events < 1:
                    continue
                fields = list(generator(n, n_events, np.random.default_rng(args.seed)))
                times, results = time_solver(model, lattice, fields, **options)
                median = statistics.median(times)
                if model == "paper" and not options:
                    paper_median = median
                label = model + "".join(f" {k}={v}" for k, v in options.items())
                n_conv = sum(r.converged for r in results)
                n_stable = sum(r.stable for r in results)
                fallbacks = sum(r.fallbacks for r in results)
                worst = max(r.residual for r in results)
                print(f"{n:>4}x{n:<3} {name:>9} {label:>22} {n_events:>4} {median:>10.3f} "
                      f"{np.percentile(times, 90):>9.3f} {median / paper_median:>8.2f} "
                      f"{n_conv:>2}/{n_events:<2} {n_stable:>3}/{n_events:<3} {fallbacks:>6} "
                      f"{worst:>10.2e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
