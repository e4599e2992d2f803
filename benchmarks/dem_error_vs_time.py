"""Error against run time of netmodel's mechanics solvers and of YADE, on the same loads.

Wraps :func:`dem_check.study.run_study` (the cases of ``python -m dem_check study``, or
``--quick``) and prints, per case whose lattice DEM converged:

- every netmodel solver: its max displacement error against the lattice DEM and against
  the isolated-chain DEM (relative to the largest DEM displacement), its median solve time
  and that time as a ratio to ``paper_s1`` in the same run;
- YADE at each convergence tolerance: its error against its own tightest run and against
  netmodel's newton_2d, and the run time of a YADE run stopped there (interpreter + import
  + stepping), also as a ratio to ``paper_s1``.

All figures come from this one run on this machine; only ratios should be compared across
machines. With ``--out`` the whole study is also saved (layout: dem_check/results.py).

Usage: python benchmarks/dem_error_vs_time.py [--quick] [--out FILE.h5] [--overwrite]
"""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import replace

from dem_check import yade_available
from dem_check.runner import INSTALL_HINT
from dem_check.study import DEFAULT, QUICK, run_study, write_study


def _table(study) -> list[str]:
    lines = []
    for case in study.cases:
        lat = case.dem.get("lattice")
        head = (f"{case.name}: DEM lattice {lat.status if lat else '-'}, chains "
                f"{case.dem['chains'].status if 'chains' in case.dem else '-'}, "
                f"pre-stressed eigenvalue {case.stability['min_eigenvalue_over_K']:+.4f}")
        lines.append(head)
        base = case.solvers["paper_s1"].wall_time_s
        lines.append(f"  {'method':16s} {'err vs lattice':>14s} {'err vs chains':>14s} "
                     f"{'time [s]':>10s} {'time/paper_s1':>14s}")
        for name, run in case.solvers.items():
            e_l = case.errors[name].get("lattice", {}).get("displacement_max", float("nan"))
            e_c = case.errors[name].get("chains", {}).get("displacement_max", float("nan"))
            lines.append(f"  {name:16s} {e_l:14.3e} {e_c:14.3e} {run.wall_time_s:10.3e} "
                         f"{run.wall_time_s / base:14.1f}")
        c = case.yade_curve
        if c is None:
            lines.append("  (no YADE tolerance curve: the lattice DEM did not converge)")
            continue
        lines.append(f"  {'YADE tol':16s} {'err vs tight':>14s} {'err vs newton':>14s} "
                     f"{'time [s]':>10s} {'time/paper_s1':>14s}")
        for k in range(c.tolerance.size):
            lines.append(f"  {c.tolerance[k]:<16.0e} {c.displacement_error_max[k]:14.3e} "
                         f"{c.error_vs_newton_2d_max[k]:14.3e} {c.run_time_s[k]:10.3f} "
                         f"{c.run_time_s[k] / base:14.0f}")
    return lines


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="the small CI-sized set")
    p.add_argument("--out", help="also save the study (HDF5)")
    p.add_argument("--overwrite", action="store_true")
    args = p.parse_args(argv)
    if not yade_available("double"):
        sys.stderr.write(f"error: YADE not found; {INSTALL_HINT}\n")
        return 2
    if args.out and os.path.exists(args.out) and not args.overwrite:
        sys.stderr.write(f"error: --out {args.out!r} exists; pass --overwrite\n")
        return 2
    config = replace(QUICK if args.quick else DEFAULT)
    study = run_study(config, log=lambda s: print(s, file=sys.stderr, flush=True))
    print("\n".join(_table(study)))
    print(f"study wall time {study.wall_time_s:.1f} s on {os.cpu_count()} cores")
    if args.out:
        write_study(args.out, study)
    return 0


if __name__ == "__main__":
    sys.exit(main())
