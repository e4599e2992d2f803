"""A compiled chain-module step inside a run, against an earlier build: us per event.

    python benchmarks/chain_commit.py --baseline WORKTREE [--model chain_exact] [--n 100]
                                      [--kernel chain_commit] [--set KEY=VALUE ...]

Runs the default scene (n x n pores, n BL rows) with the model to breakthrough (or to the
stop a ``--set stop.*`` gives). At every event this build's step and the earlier build's
(the compiled chain module of another checkout, loaded from its built file, e.g. a ``git
worktree`` of an earlier commit) run on the same arrays, in alternating order, each timed
with perf_counter; the run goes on with this build's results, which are checked to hold
the earlier build's numbers at every event. Inside a run these arrays are cold in the
caches, so both take longer than in a loop of their own. ``--kernel``:

- ``chain_commit`` (default): this build's ``chain_commit`` (the chains' displacements and
  residuals and the published state in one call) against the earlier build's
  ``chain_state`` then ``publish``;
- ``cluster_pressures``: stage (iv), the cluster curvatures and pore pressures, in both
  builds.
"""

from __future__ import annotations

import argparse
import glob
import importlib.util
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", required=True, help="a checkout with its modules built")
    ap.add_argument("--model", default="chain_exact", choices=("chain_exact", "paper"))
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--kernel", default="chain_commit",
                    choices=("chain_commit", "cluster_pressures"))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a scene setting (repeatable), e.g. vapour.radius_tolerance=3e-3")
    args = ap.parse_args()

    from netmodel import compiled  # this build first: it registers its own module name

    if compiled.chains is None:
        raise SystemExit("netmodel's compiled chain module is not built here")
    name = compiled.chains.module.__name__.rsplit(".", 1)[-1]
    found = glob.glob(os.path.join(args.baseline, "netmodel", f"{name}.*.so"))
    if not found:
        raise SystemExit(f"--baseline: no built netmodel/{name} in {args.baseline}")
    spec = importlib.util.spec_from_file_location(f"baseline_build.{name}", found[0])
    earlier = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(earlier)
    kernels = compiled.chains
    spent = {"this": [], "baseline": []}

    def timed_pair(this, baseline):
        """Run both ways (alternating which goes first), check they agree; this build's."""
        ways = [("this", this), ("baseline", baseline)]
        if len(spent["this"]) % 2:
            ways.reverse()
        out = {}
        for label, way in ways:
            t = time.perf_counter()
            out[label] = way()
            spent[label].append(time.perf_counter() - t)
        for a, b in zip(out["this"], out["baseline"]):
            if np.asarray(a).tobytes() != np.asarray(b).tobytes():
                raise SystemExit("the two builds gave different numbers")
        return out["this"]

    if args.kernel == "chain_commit":
        commit = kernels.chain_commit

        def paired(h, c, h0, coefficient, n_x):
            def baseline():
                u, residual = earlier.chain_state(h, c, h0, coefficient)
                return (u, residual) + tuple(earlier.publish(u[:n_x], u[n_x:], h[:n_x],
                                                             h[n_x:]))
            return timed_pair(lambda: commit(h, c, h0, coefficient, n_x), baseline)
    else:
        step = kernels.cluster_pressures

        def paired(*arrays):
            return timed_pair(lambda: step(*arrays), lambda: earlier.cluster_pressures(*arrays))

    setattr(kernels, args.kernel, paired)
    from netmodel.drying import DryingModel
    from netmodel.scene import resolve_scene

    n = args.n
    DryingModel(resolve_scene(None, [f"network.nx={n}", f"network.ny={n}",
                                     f"boundary_layer.rows={n}", f"mechanics.model={args.model}",
                                     "stop.at=breakthrough", *args.set])).run()
    this, base = (np.array(spent[k]) for k in ("this", "baseline"))
    print(f"{args.kernel}, {args.model}, {n} x {n} pores + {n} BL rows, {this.size} events "
          f"(the same numbers each time), us per event: this build {1e6 * this.mean():.1f}, "
          f"baseline {1e6 * base.mean():.1f}, ratio {this.sum() / base.sum():.3f}")


if __name__ == "__main__":
    main()
