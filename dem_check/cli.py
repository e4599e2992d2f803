"""Command line: ``python -m dem_check run | study | apertures``.

    python -m dem_check run SCENE_OR_RESULT --out FILE.h5 [--snapshot K]
        [--kind lattice|chains] [--load finger|random|pressure_file] [--seed N]
        [--tolerance TOL] [--timeout S] [--overwrite]
    python -m dem_check study --out FILE.h5 [--quick] [--timeout S] [--overwrite]
    python -m dem_check apertures --data DIR_OR_FILE [...] --out DIR

``apertures`` runs no DEM: it measures the throat apertures of stored DEM lattice states
from their particle positions and compares netmodel's Eq. 7 and solvers with them
(:mod:`dem_check.apertures`).

Every error a user can cause (a missing or unreadable file, a bad snapshot index, an
existing output without --overwrite, YADE missing, a YADE run that crashed or timed out)
prints one line ``error: ...`` on stderr and exits 2; no traceback. A DEM packing that
buckles is a result, not an error: the file is written with ``/dem`` attr status =
"buckled", a ``warning:`` line says so, and the exit code is 0. Writing the result can
fail (a full disk): one line, exit 1, nothing under the final name. Ctrl-C or SIGTERM
stops the YADE worker (its whole process group), removes its temporary folder and exits
130 or 143 with one line; no result is written.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from pathlib import Path

from .errors import DemError, InputError

_EXIT_INPUT = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2, no usage dump
        sys.stderr.write(f"error: {message} (see --help)\n")
        raise SystemExit(_EXIT_INPUT)


def _positive_float(name):
    def parse(text):
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"{name} must be > 0, got {text!r}")
        return value
    return parse


def _nonnegative_int(name):
    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer >= 0, "
                                             f"got {text!r}") from None
        if value < 0:
            raise argparse.ArgumentTypeError(f"{name} must be an integer >= 0, got {text!r}")
        return value
    return parse


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m dem_check",
                description="DEM (YADE) cross-check of netmodel's block-spring mechanics")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    run = sub.add_parser("run", help="DEM equilibrium of one scene or result snapshot, "
                                     "compared with every netmodel solver")
    run.add_argument("source", metavar="SCENE_OR_RESULT",
                     help="netmodel scene (TOML) or result file (HDF5)")
    run.add_argument("--out", required=True, help="result file (HDF5)")
    run.add_argument("--snapshot", type=_nonnegative_int("--snapshot"), default=None,
                     metavar="K", help="snapshot of a result file (default: breakthrough, "
                                       "else the last)")
    run.add_argument("--kind", choices=("lattice", "chains"), default="lattice",
                     help="DEM scene: the lattice, or isolated rows and columns (default "
                          "lattice)")
    run.add_argument("--load", choices=("finger", "random", "pressure_file"), default=None,
                     help="scene files only: synthetic load (default finger; pressure_file "
                          "for run.mode = 'mechanics')")
    run.add_argument("--seed", type=_nonnegative_int("--seed"), default=0,
                     help="seed of --load random (default 0)")
    run.add_argument("--tolerance", type=_positive_float("--tolerance"), default=1e-12,
                     help="DEM residual tolerance (default 1e-12)")
    run.add_argument("--timeout", type=_positive_float("--timeout"), default=600.0,
                     metavar="S", help="wall-time limit of each YADE run in s (default 600)")
    run.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    study = sub.add_parser("study", help="stability map and error-against-run-time study")
    study.add_argument("--out", required=True, help="result file (HDF5)")
    study.add_argument("--quick", action="store_true", help="small set (CI-sized)")
    study.add_argument("--timeout", type=_positive_float("--timeout"), default=300.0,
                       metavar="S", help="wall-time limit of each YADE run in s (default 300)")
    study.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    ap = sub.add_parser("apertures", help="throat apertures of stored DEM states, measured "
                                          "from positions, against netmodel's Eq. 7")
    ap.add_argument("--data", required=True, nargs="+", metavar="DIR_OR_FILE",
                    help="dem_check run/study files, or folders searched for *.h5")
    ap.add_argument("--out", required=True, metavar="DIR",
                    help="output folder (apertures.csv, summary.csv, apertures.md, "
                         "apertures.png; created if missing, files replaced)")
    return p


def check_output(path: str, overwrite: bool, inputs=()) -> Path:
    """Validate the output path before any work is done (netmodel's rules, see
    :func:`netmodel.results.check_target`): never a folder, an input, a FIFO or device, or
    a file that is not a result; an existing result only with ``overwrite``."""
    from netmodel.errors import OutputError
    from netmodel.results import check_target

    try:
        return check_target(path, overwrite, "--out", inputs)
    except OutputError as exc:
        raise InputError(str(exc)) from None


def _check_yade() -> None:
    from .runner import require_yade
    require_yade("double")


def _run(args) -> int:
    from .compare import run_case
    from .results import write_run
    from .scenes import load_source

    t0 = time.monotonic()
    out = check_output(args.out, args.overwrite, inputs=(args.source,))
    source = load_source(args.source, args.snapshot, args.load, args.seed)
    _check_yade()
    case = run_case("run", source.medium, source.load, kinds=(args.kind,),
                    tolerance=args.tolerance, timeout_s=args.timeout, stored=source.stored)
    write_run(out, case, source, args.kind, args.tolerance, args.timeout,
              time.monotonic() - t0)
    dem = case.dem[args.kind]
    a = dem.attrs()
    print(f"DEM {args.kind} {a['status']}: {a['steps']} steps, residual {a['residual']:.2e}, "
          f"max |u|/R {a['max_disp_over_R']:.3g}, YADE {a['total_time_s']:.1f} s; wrote {out}")
    if dem.converged:
        parts = [f"{name} {case.errors[name][args.kind]['displacement_max']:.3g}"
                 for name in case.errors]
        print("max |u - u_DEM| / max |u_DEM|: " + ", ".join(parts))
    else:
        sys.stderr.write(f"warning: the DEM did not converge ({a['status']}): {a['message']}; "
                         f"errors against it are NaN\n")
    return 0


def _study(args) -> int:
    from dataclasses import replace

    from .study import DEFAULT, QUICK, run_study, write_study

    out = check_output(args.out, args.overwrite)
    _check_yade()
    config = replace(QUICK if args.quick else DEFAULT, timeout_s=args.timeout)
    study = run_study(config, log=lambda s: print(s, flush=True))
    write_study(out, study)
    bad = [c for c in study.confirmations if not c["confirmed"]]
    print(f"study done in {study.wall_time_s:.1f} s: {len(study.cases)} cases, "
          f"{len(study.confirmations) - len(bad)}/{len(study.confirmations)} stability "
          f"points confirmed by DEM; wrote {out}")
    for c in bad:
        sys.stderr.write(f"warning: DEM did not confirm {c['n']}x{c['n']} eps0 {c['eps0']} "
                         f"({c['predicted']}, DEM {c['status']})\n")
    return 0


def _apertures(args, argv) -> int:
    import shlex

    from .apertures import run_apertures

    t0 = time.monotonic()
    command = "python -m dem_check " + " ".join(shlex.quote(a) for a in argv)
    res = run_apertures(args.data, args.out, command=command)
    for n in res["notes"]:
        sys.stderr.write(f"warning: {n}\n")
    summaries = res["summaries"]
    valid = [s for s in summaries if s["valid"]]
    invalid = [s["state"] for s in summaries if not s["valid"]]
    if invalid:
        sys.stderr.write(f"warning: {len(invalid)} state(s) outside the model (DEM not "
                         f"converged on the lattice or max |u| > 0.5 R), flagged invalid: "
                         f"{', '.join(invalid)}\n")
    if valid:
        worst = max(s["eq7_dem_max"] for s in valid)
        print(f"{len(valid)}/{len(summaries)} valid DEM states: Eq. 7 on DEM overlaps within "
              f"{worst:.3g} of max |dr_DEM| (worst state)")
    print(f"wrote {args.out} ({len(summaries)} states) in {time.monotonic() - t0:.1f} s")
    return 0


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that everything unwinds: the YADE worker is
    stopped (its process group), its temporary folder removed, no temporary file left."""


_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _on_signal(signum, frame):
    for sig in _SIGNALS:  # one is enough: a second one must not break the cleanup
        signal.signal(sig, signal.SIG_IGN)
    raise KeyboardInterrupt() if signum == signal.SIGINT else Terminated()


def main(argv: list[str] | None = None) -> int:
    from netmodel.errors import NetmodelError

    argv = list(sys.argv[1:] if argv is None else argv)
    args = _parser().parse_args(argv)
    previous = {sig: signal.signal(sig, _on_signal) for sig in _SIGNALS}
    try:
        if args.command == "apertures":
            return _apertures(args, argv)
        return _run(args) if args.command == "run" else _study(args)
    except (InputError, DemError) as exc:
        sys.stderr.write(f"error: {' '.join(str(exc).split())}\n")
        return _EXIT_INPUT
    except NetmodelError as exc:  # writing the result failed (a full disk, say): exit 1
        sys.stderr.write(f"error: {' '.join(str(exc).split())}\n")
        return exc.exit_code
    except KeyboardInterrupt:
        sys.stderr.write("error: interrupted (SIGINT); the YADE worker was stopped, no "
                         "result written\n")
        return 130
    except Terminated:
        sys.stderr.write("error: terminated (SIGTERM); the YADE worker was stopped, no "
                         "result written\n")
        return 143
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
