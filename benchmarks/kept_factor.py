"""The kept vapour factor's routes to CHOLMOD, timed in whole runs.

    python benchmarks/kept_factor.py [--n 100] [--rounds 3] [--modes sksparse binding background]
                                     [--interleave] [--set KEY=VALUE ...]

Runs the default scene at n x n pores with n BL rows, ``mechanics.model = paper`` (the
exact path, which refactorises at every event), to breakthrough, in this process, once
per mode per round, in turn (so that the machine's drift reaches each alike):

- ``sksparse``: the kept factor through scikit-sparse (``netmodel.compiled.cholmod`` set
  to None), as before netmodel._cholmod;
- ``binding``: through netmodel._cholmod, the symbolic analysis at the factorisation
  (``netmodel.vapour.WORK_AHEAD = False``);
- ``background``: through netmodel._cholmod, the analysis begun on a thread of its own
  when the pore empties (the default);
- ``whole``: as ``binding``, but the low-rank update's solves of unit vectors and psi0's
  solve at each factorisation are CHOLMOD's whole solves (``netmodel.vapour.REACH_SOLVES
  = False``) instead of ``unit_solve``'s, which compute them only at the rows read, and
  ``solve_tail``'s, which begins at b's first nonzero (the same numbers). Compare it with
  ``binding`` on the paths that update, e.g. ``--set vapour.radius_tolerance=3e-3`` or
  ``--set mechanics.model=rigid``, and on the exact path for psi0's solve.
  ``binding`` and ``background`` use both; ``sksparse`` has whole solves.

Prints per mode the median wall time of the run (range), its CPU time (both threads),
and per round the ratio of each mode's wall time to the first mode's, with the median
and range of those ratios; and whether every run's series equal the first mode's, bit
for bit (they must: every route gives the same factor and solutions).

This machine's speed drifts by 10-20 % within minutes, more than the differences
measured here, and runs later in a process ran faster in tries here. ``--interleave``
therefore runs each round as one run whose mode changes at every event (each recorded
event to the next: the time step, the invasion with its early analysis, the curvatures,
the mechanics and the next refactorisation, all in that event's mode; every mode once in
each block of len(modes) events, in an order drawn afresh, so that no mode always follows
the same one: a fixed order moved the ratios by 3-6 % in tries here), and prints per mode
the mean time of its events and its ratio to the first mode's. The modes then meet the
same drift, event by event, on the same sequence of matrices (the run is the same
whichever mode an event takes). One whole run in the first mode comes first, the
reference for the bitwise check.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

MODES = ("sksparse", "binding", "background", "whole")


def scene(n: int, settings: list[str]):
    """The benchmarked scene: n x n pores, n BL rows, ``paper``, then ``settings``."""
    from netmodel.scene import resolve_scene

    return resolve_scene(None, [f"network.nx={n}", f"network.ny={n}",
                                f"boundary_layer.rows={n}", "mechanics.model=paper", *settings])


class Routes:
    """Sets the route of the kept factor (a mode of MODES) as the engine reads it at each
    use; as a context, puts the module's settings back afterwards."""

    def __init__(self) -> None:
        from netmodel import compiled, vapour

        self.compiled, self.vapour = compiled, vapour
        self.module, self.work_ahead = compiled.cholmod, vapour.WORK_AHEAD
        self.reach = vapour.REACH_SOLVES

    def set(self, mode: str) -> None:
        self.compiled.cholmod = None if mode == "sksparse" else self.module
        self.vapour.WORK_AHEAD = mode == "background"
        self.vapour.REACH_SOLVES = mode != "whole"

    def __enter__(self) -> "Routes":
        return self

    def __exit__(self, *exc) -> None:
        self.compiled.cholmod, self.vapour.WORK_AHEAD = self.module, self.work_ahead
        self.vapour.REACH_SOLVES = self.reach


def run(n: int, mode: str, settings: list[str]):
    """(result, wall s, CPU s) of one run in ``mode``."""
    from netmodel.drying import DryingModel

    with Routes() as routes:
        routes.set(mode)
        model = DryingModel(scene(n, settings))
        wall, cpu = time.perf_counter(), time.process_time()
        result = model.run()
        return result, time.perf_counter() - wall, time.process_time() - cpu


def interleaved(n: int, modes: list[str], settings: list[str], seed: int):
    """(result, [seconds of each event of modes[i]] for each i) of one run that changes mode
    at every recorded event: every mode of ``modes`` (a mode may be named twice, as a
    control) once in each block of len(modes) events, in an order drawn afresh (``seed``)."""
    import numpy as np

    from netmodel.drying import DryingModel

    spent = [[] for _ in modes]
    rng = np.random.default_rng(seed)

    class Switch:
        def __init__(self):
            self.slot, self.t, self.k = None, None, 0

        def on_advance(self, *args):
            pass

        def on_record(self, model, record):
            now = time.perf_counter()
            if self.slot is not None:
                spent[self.slot].append(now - self.t)
            if self.k % len(modes) == 0:  # the next block of events: every mode once
                self.block = rng.permutation(len(modes))
            self.slot = int(self.block[self.k % len(modes)])
            self.k += 1
            routes.set(modes[self.slot])
            self.t = time.perf_counter()

    with Routes() as routes:
        result = DryingModel(scene(n, settings), observers=[Switch()]).run()
    return result, spent


def same_series(a, b) -> bool:
    import numpy as np

    return a.series.keys() == b.series.keys() and all(
        np.array_equal(np.asarray(a.series[k]), np.asarray(b.series[k]), equal_nan=True)
        for k in a.series)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=100)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES),
                        help="with --interleave a mode may be named twice (a control)")
    parser.add_argument("--interleave", action="store_true",
                        help="one run per round whose mode changes at every event")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args(argv)
    from netmodel import compiled

    if compiled.cholmod is None and set(args.modes) - {"sksparse"}:
        print("netmodel._cholmod is not built: only --modes sksparse can run")
        return 2
    walls = {m: [] for m in args.modes}
    cpus = {m: [] for m in args.modes}
    reference, identical = None, True
    for r in range(1 if args.interleave else args.rounds):
        for mode in args.modes[:1] if args.interleave else args.modes:
            result, wall, cpu = run(args.n, mode, args.set)
            walls[mode].append(wall)
            cpus[mode].append(cpu)
            if reference is None:
                reference = result
            else:
                identical &= same_series(reference, result)
            print(f"round {r + 1} {mode}: {wall:.2f} s wall, {cpu:.2f} s CPU, "
                  f"{int(result.timing['events'])} events", flush=True)
    first = args.modes[0]
    print(f"\n{args.n} x {args.n} + {args.n} BL rows, {args.rounds} rounds, "
          f"mechanics.model=paper {' '.join(args.set)}")
    if not args.interleave:
        print("| mode | wall, median (range) | CPU, median | wall / " + first
              + ", median (range) |")
        print("|---|---|---|---|")
    for mode in [] if args.interleave else args.modes:
        ratios = [w / f for w, f in zip(walls[mode], walls[first])]
        print(f"| {mode} | {statistics.median(walls[mode]):.2f} s "
              f"({min(walls[mode]):.2f}-{max(walls[mode]):.2f}) | "
              f"{statistics.median(cpus[mode]):.2f} s | {statistics.median(ratios):.3f} "
              f"({min(ratios):.3f}-{max(ratios):.3f}) |")
    if args.interleave:
        labels = [m if args.modes.count(m) == 1 else f"{m} ({i + 1})"
                  for i, m in enumerate(args.modes)]
        means = [[] for _ in args.modes]
        for r in range(args.rounds):
            result, spent = interleaved(args.n, args.modes, args.set, seed=r)
            identical &= same_series(reference, result)
            for i, times in enumerate(spent):
                means[i].append(statistics.fmean(times))
            print(f"interleaved round {r + 1}: " + ", ".join(
                f"{label} {1e3 * m[-1]:.3f} ms" for label, m in zip(labels, means)),
                flush=True)
        print("\n| mode (interleaved, event by event) | ms an event, median of the rounds | "
              f"/ {labels[0]}, median (range) |")
        print("|---|---|---|")
        for label, m in zip(labels, means):
            ratios = [a / b for a, b in zip(m, means[0])]
            print(f"| {label} | {1e3 * statistics.median(m):.3f} | "
                  f"{statistics.median(ratios):.3f} ({min(ratios):.3f}-{max(ratios):.3f}) |")
    print("series identical in every run:", identical)
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())
