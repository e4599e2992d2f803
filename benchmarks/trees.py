"""Two source trees' engines on the same run, event by event in turn, in one process.

    python benchmarks/trees.py BASELINE [--tree .] [--n 100] [--rounds 3]
                               [--model paper] [--set KEY=VALUE ...]

A change that only makes the engine faster by a few percent cannot be seen in whole
commands run one after the other here: this machine's speed moves by 10-30 % within
minutes (whole 100 x 100 commands of two trees a few percent apart, paired A B A B with
farm-bench, gave pair ratios from 0.81 to 1.22). This script loads both trees'
``netmodel`` packages into one process (each from its folder, its compiled modules built
in place: ``python setup.py build_ext --inplace`` there) and runs the default scene at
n x n pores with n BL rows, ``mechanics.model = --model``, to breakthrough (or the
``--set`` stop), in both at once, one thread each, handing over at every
recorded event: event k of the one tree, then event k of the other, and so on. Each
tree's clock runs only during its own events (from taking its turn to handing it on, at
the record of each event), so both meet the machine's drift alike, event by event, on the
same sequence of states (a change that is only faster leaves the run as it was; the
script checks that the two runs' series, final states and mechanics fields are the same,
bit for bit, and stops with exit 1 where they are not). The tree that takes
the first turn alternates from round to round. While a tree runs, ``sys.modules`` holds
its own ``netmodel`` modules, so that an import inside a function finds its tree's.

``--allow-differences`` times two trees whose runs are not the same (another rounding, or
another refactorisation schedule) and prints, per round, where their invasion sequences
part and how far their time and saturation series are apart before that, instead of
stopping; where the sequences part, the two runs are no longer the same work event by
event, and the ratio is of two runs of the scene.

Prints per round each tree's loop time (the sum of its events' times, s) and the ratio
of the tree's to the baseline's; then the median ratio over the rounds with its range.
``--tree`` is the tree measured (default: the one this script is in). Two engines in
one process share the caches, so each runs slower than alone (the 100 x 100 ``paper`` +
3e-3 loop took 8-10 s a tree here, ~6.5 s alone); the ratio is of the two under the same
conditions.

Neither tree may start threads of its own that run during the other's turn: the early
symbolic analysis does (``NETMODEL_WORK_AHEAD``), so it is turned off in both
(``NETMODEL_WORK_AHEAD=0``, read at import): what it gains is not in these ratios
(benchmarks/kept_factor.py --interleave, modes binding and background, measures it).
"""

from __future__ import annotations

import argparse
import importlib
import os
import statistics
import sys
import threading
import time

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def load(tree: str) -> dict:
    """``netmodel`` of the folder ``tree``, imported afresh: its modules (name -> module)."""
    for name in [m for m in sys.modules if m == "netmodel" or m.startswith("netmodel.")]:
        del sys.modules[name]
    sys.path.insert(0, os.path.abspath(tree))
    importlib.invalidate_caches()
    try:
        for name in ("netmodel.drying", "netmodel.result", "netmodel.scene"):
            importlib.import_module(name)  # the engine and what it imports
        folder = os.path.dirname(sys.modules["netmodel"].__file__)
        if os.path.dirname(folder) != os.path.abspath(tree):
            raise SystemExit(f"trees.py: netmodel came from {folder}, not from {tree}")
        return {m: mod for m, mod in sys.modules.items()
                if m == "netmodel" or m.startswith("netmodel.")}
    finally:
        sys.path.pop(0)


class Turns:
    """The hand-over between the trees' runs: an observer of each run that, at every
    recorded event, stops its tree's clock, passes the turn to the other tree (unless
    that one has finished) and waits for its own turn again."""

    def __init__(self, trees: list[dict]) -> None:
        self.trees = trees
        self.turn = 0
        self.done = [False, False]
        self.spent = [0.0, 0.0]
        self.events = [0, 0]
        self.started = [0.0, 0.0]
        self.cond = threading.Condition()

    def _enter(self, me: int) -> None:
        """Wait for ``me``'s turn; put its modules in place; start its clock."""
        with self.cond:
            self.cond.wait_for(lambda: self.turn == me)
        sys.modules.update(self.trees[me])
        self.started[me] = time.perf_counter()

    def _leave(self, me: int, finished: bool = False) -> None:
        """Stop ``me``'s clock; hand the turn to the other tree unless it has finished.
        The time to the first record (the model's set-up) is not counted."""
        if self.events[me] > 1 or finished:
            self.spent[me] += time.perf_counter() - self.started[me]
        with self.cond:
            self.done[me] = self.done[me] or finished
            if not self.done[1 - me]:
                self.turn = 1 - me
            self.cond.notify_all()

    def observer(self, me: int):
        turns = self

        class Observer:
            def on_advance(self, model, saturation_before, time_before_nd):
                pass

            def on_record(self, model, record):
                turns.events[me] += 1
                turns._leave(me)
                turns._enter(me)

        return Observer()

    def run(self, me: int, scene_settings: list[str], out: list) -> None:
        """The thread of tree ``me``: build its model and run it, in its turns."""
        self._enter(me)
        try:
            mods = self.trees[me]
            scene = mods["netmodel.scene"].resolve_scene(None, scene_settings)
            model = mods["netmodel.drying"].DryingModel(scene, observers=[self.observer(me)])
            out[me] = model.run()
        finally:
            self._leave(me, finished=True)


def one_round(trees: list[dict], first: int, settings: list[str]):
    """Both runs, event by event in turn, tree ``first`` first: (loop times (s), events,
    results)."""
    turns = Turns(trees)
    turns.turn = first
    results = [None, None]
    threads = [threading.Thread(target=turns.run, args=(me, settings, results))
               for me in (0, 1)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return turns.spent, turns.events, results


def same_results(a, b) -> bool:
    """Are two results' series, final state and mechanics fields the same, bit for bit?"""
    import numpy as np

    for ra, rb in ((a.series, b.series), (a.final, b.final), (a.mechanics, b.mechanics)):
        if set(ra) != set(rb) or any(np.asarray(ra[k]).tobytes() != np.asarray(rb[k]).tobytes()
                                     for k in ra):
            return False
    return True


def differences(a, b) -> str:
    """How two runs' results differ (the tree's ``a`` against the baseline's ``b``): where
    their invasion sequences part, the largest relative differences of the time and
    saturation series over the events before that, and each run's vapour
    factorisations."""
    import numpy as np

    pa, pb = np.asarray(a.series["invaded_pore"]), np.asarray(b.series["invaded_pore"])
    n = min(len(pa), len(pb))
    apart = np.flatnonzero(pa[:n] != pb[:n])
    same = n if apart.size == 0 else int(apart[0])
    sequence = (f"the same invasion sequence ({len(pa)} events)" if same == n == len(pa) == len(pb)
                else f"invasion sequences part at event {same} ({len(pa)} / {len(pb)} events)")
    worst = []
    for name in ("time_nd", "saturation"):
        x, y = np.asarray(a.series[name])[:same], np.asarray(b.series[name])[:same]
        scale = np.maximum(np.abs(y), np.finfo(float).tiny)
        worst.append(f"{name} within {float(np.max(np.abs(x - y) / scale, initial=0.0)):.1e}")
    counts = ""
    if "vapour_factorisations" in a.timing and "vapour_factorisations" in b.timing:
        counts = (f"; vapour factorisations {a.timing['vapour_factorisations']} / "
                  f"{b.timing['vapour_factorisations']}")
    return f"{sequence}; before it {', '.join(worst)} (relative){counts}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("baseline", help="the baseline tree's folder")
    ap.add_argument("--tree", default=HERE, help="the tree measured (default: this one)")
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--model", default="paper")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--allow-differences", action="store_true",
                    help="time trees whose runs differ (a change of rounding or of the "
                         "refactorisation schedule): print how they differ, go on")
    args = ap.parse_args()
    os.environ["NETMODEL_WORK_AHEAD"] = "0"
    trees = [load(args.tree), load(args.baseline)]
    settings = [f"network.nx={args.n}", f"network.ny={args.n}",
                f"boundary_layer.rows={args.n}", f"mechanics.model={args.model}",
                "stop.at=breakthrough", *args.set]
    stop = "" if any(s.startswith("stop.") for s in args.set) else ", to breakthrough"
    print(f"{args.n} x {args.n}, {args.model}{''.join(', ' + s for s in args.set)}{stop}; "
          f"tree {args.tree} against baseline {args.baseline}")
    ratios = []
    for r in range(args.rounds):
        spent, events, results = one_round(trees, r % 2, settings)
        same = same_results(*results)
        ratios.append(spent[0] / spent[1])
        print(f"round {r + 1} ({'tree' if r % 2 == 0 else 'baseline'} first): tree "
              f"{spent[0]:.3f} s, baseline {spent[1]:.3f} s ({events[0]} / {events[1]} "
              f"events), ratio {ratios[-1]:.3f}; results {'the same' if same else 'DIFFER'}")
        if not same:
            if not args.allow_differences:
                raise SystemExit("trees.py: the two trees' runs differ")
            print(f"  {differences(*results)}")
    print(f"tree / baseline: median {statistics.median(ratios):.3f} "
          f"({min(ratios):.3f}-{max(ratios):.3f}) over {args.rounds} rounds")


if __name__ == "__main__":
    main()
