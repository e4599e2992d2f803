"""Command line: ``python -m validation report | all | paper``.

    python -m validation report --out DIR INPUT [INPUT ...]
    python -m validation all --out DIR [--quick] [--jobs N] [--work DIR] [--no-dem]
    python -m validation paper --sweep SWEEP_DIR --out DIR

``paper`` builds the paper's Figs. 2 and 4-7 with verdicts from a ``netmodel sweep``
folder (see :mod:`validation.paper`).

``report`` builds ``DIR/index.html`` (PNGs beside it, extracts in ``DIR/data/``) from
netmodel result files, dem_check result files and a stability-study manifest (.json);
it runs no simulation. ``all`` first runs the netmodel and dem_check jobs the report needs
(through ``python -m netmodel run``, ``python -m dem_check study|run`` and netmodel's API),
then builds the report from their files. Every error a user can cause (a missing,
unreadable or foreign input, a bad option) prints one line ``error: ...`` and exits 2.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time

from .errors import ValidationError

_EXIT_INPUT = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2, no usage dump
        sys.stderr.write(f"error: {message} (see --help)\n")
        raise SystemExit(_EXIT_INPUT)


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--jobs must be an integer >= 1, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"--jobs must be an integer >= 1, got {text!r}")
    return v


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m validation",
                description="validation reports of netmodel (HTML with off-screen renders)")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    rep = sub.add_parser("report", help="build the report from result files (no simulation)")
    rep.add_argument("--out", required=True, help="report folder (index.html, PNGs, data/)")
    rep.add_argument("inputs", nargs="+", metavar="INPUT",
                     help="netmodel result (.h5), dem_check run/study (.h5), stability "
                          "manifest (.json)")
    al = sub.add_parser("all", help="run the netmodel and dem_check jobs, then build the report")
    al.add_argument("--out", required=True, help="report folder")
    al.add_argument("--quick", action="store_true", help="small, CI-sized set")
    al.add_argument("--jobs", type=_positive_int, default=None,
                    help="worker processes (default: the CPU count)")
    al.add_argument("--work", default=None, metavar="DIR",
                    help="keep the raw result files in DIR (default: a temporary folder, "
                         "removed afterwards)")
    al.add_argument("--no-dem", action="store_true",
                    help="skip every dem_check job (no YADE needed)")
    pp = sub.add_parser("paper", help="the paper's figures and verdicts from a sweep folder")
    pp.add_argument("--sweep", required=True, metavar="DIR",
                    help="a folder written by python -m netmodel sweep")
    pp.add_argument("--out", required=True, help="report folder (index.html, PNGs, paper.json)")
    pp.add_argument("--sensitivity", action="append", default=None, metavar="DIR",
                    help="a sweep folder varying the paper's open choices (e.g. "
                         "grains.pressure_area_factor); its runs, pooled with --sweep's, make "
                         "the report's sensitivity section (repeatable)")
    return p


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = _parser().parse_args(argv)
    command = "python -m validation " + " ".join(shlex.quote(a) for a in argv)
    t0 = time.monotonic()
    try:
        if args.command == "paper":
            from .paper import build_paper
            res = build_paper(args.sweep, args.out, command=command,
                              sensitivity=args.sensitivity)
        elif args.command == "report":
            from .report import build_report
            res = build_report(args.out, args.inputs, command=command)
        else:
            from .jobs import run_all
            res = run_all(args.out, quick=args.quick, jobs=args.jobs, work=args.work,
                          dem=not args.no_dem, command=command,
                          log=lambda s: print(s, flush=True))
    except ValidationError as exc:
        sys.stderr.write(f"error: {' '.join(str(exc).split())}\n")
        return _EXIT_INPUT
    except KeyboardInterrupt:
        sys.stderr.write("error: interrupted\n")
        return 130
    for n in res.notes:
        sys.stderr.write(f"warning: {n}\n")
    print(f"wrote {res.index} ({len(res.figures)} figures, {len(res.data_files)} data files) "
          f"in {time.monotonic() - t0:.1f} s")
    return 0
