"""Command line: ``python -m netmodel run | scene | keys``.

Every error a user can cause prints one line ``error: ...`` on stderr and exits 2.
An interrupted run (Ctrl-C, SIGTERM) writes what it has, with ``complete = false``.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from pathlib import Path

from .errors import NetmodelError, OutputError
from .scene import keys_table, resolve_scene, scene_to_toml


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2, no usage dump
        sys.stderr.write(f"error: {message} (see --help)\n")
        raise SystemExit(2)


class Terminated(BaseException):
    """Raised by the SIGTERM handler so a run can save its partial result."""


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m netmodel", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    run = sub.add_parser("run", help="run a scene (the paper's default scene without SCENE)")
    run.add_argument("scene", nargs="?", help="scene file (TOML)")
    run.add_argument("--out", required=True, help="result file (HDF5)")
    run.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                     help="override one scene key (repeatable)")
    run.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    show = sub.add_parser("scene", help="print the resolved scene as TOML")
    show.add_argument("scene", nargs="?", help="scene file (TOML)")
    show.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    sub.add_parser("keys", help="print the table of scene keys")
    return p


def check_output(path: str, overwrite: bool) -> Path:
    """Validate the result path before any work is done."""
    out = Path(path)
    if out.is_dir():
        raise OutputError(f"--out {path!r} is a folder; give a file name such as run.h5")
    if not out.parent.exists() or not out.parent.is_dir():
        raise OutputError(f"--out {path!r}: folder {str(out.parent)!r} does not exist")
    if out.exists() and not overwrite:
        raise OutputError(f"--out {path!r} exists; pass --overwrite to replace it")
    return out


class _Progress:
    """A one-line progress display on a terminal; silent otherwise."""

    def __init__(self, stream=sys.stderr, interval: float = 0.2):
        self.stream = stream
        self.enabled = stream.isatty()
        self.interval = interval
        self.last = 0.0

    def __call__(self, events: int, saturation: float, time_nd: float, fraction: float) -> None:
        now = time.monotonic()
        if self.enabled and now - self.last >= self.interval:
            self.last = now
            filled = int(round(24 * min(max(fraction, 0.0), 1.0)))
            bar = "#" * filled + "-" * (24 - filled)
            self.stream.write(f"\r  [{bar}] events {events:8d}   S {saturation:.4f}   "
                              f"t~ {time_nd:.4f} ")
            self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.last:
            self.stream.write("\r" + " " * 80 + "\r")
            self.stream.flush()


def _summary(result) -> str:
    bt = result.breakthrough
    events = len(result.series["time_nd"]) - 1
    if bt is None:
        bt_text = "no breakthrough"
    else:
        bt_text = (f"S_BT {bt['saturation']:.4f}, t~_BT {bt['time_nd']:.4f}, "
                   f"e~_BT {bt['rate_nd']:.4f}")
    return (f"events {events}, {bt_text}, S_end {result.series['saturation'][-1]:.4f}, "
            f"wall {result.timing['wall_time_s']:.1f} s")


def _run(args) -> int:
    from .drying import DryingModel
    from .results import write_result

    scene = resolve_scene(args.scene, args.set)
    out = check_output(args.out, args.overwrite)
    scene_text = scene_to_toml(scene)
    if scene["run"]["mode"] == "mechanics":
        return _run_mechanics(scene, out, scene_text)
    model = DryingModel(scene)
    progress = _Progress()

    def on_term(signum, frame):
        raise Terminated()

    previous = signal.signal(signal.SIGTERM, on_term)
    try:
        result = model.run(progress=progress)
    except (KeyboardInterrupt, Terminated) as exc:
        progress.close()
        result = model.partial(complete=False)
        write_result(out, result, scene_text)
        events = len(result.series["time_nd"]) - 1
        sys.stderr.write(
            f"interrupted after {events} events: partial result written to {out} "
            f"(complete = false)\n"
        )
        return 143 if isinstance(exc, Terminated) else 130
    except NetmodelError as exc:  # the run itself failed (e.g. a solver): keep the work
        progress.close()
        result = model.partial(complete=False)
        write_result(out, result, scene_text)
        sys.stderr.write(f"error: {exc}; partial result written to {out} (complete = false)\n")
        return 1
    except Exception:  # a bug: keep the work, then show the traceback
        progress.close()
        write_result(out, model.partial(complete=False), scene_text)
        sys.stderr.write(f"internal error: partial result written to {out} (complete = false)\n")
        raise
    finally:
        signal.signal(signal.SIGTERM, previous)
    progress.close()
    write_result(out, result, scene_text)
    print(_summary(result))
    coupling = model.coupling
    if coupling is not None and (coupling.unstable_events or coupling.unconverged_events):
        sys.stderr.write(
            f"warning: mechanics.model = {coupling.model_name!r}: "
            f"{coupling.unconverged_events} events did not converge (their grains kept the "
            f"last converged state), {coupling.unstable_events} had a tangent that is not "
            f"positive definite (see /series/mechanics_converged and "
            f"/series/min_tangent_eigenvalue_over_K)\n")
    if coupling is not None and coupling.large_displacement_events:
        sys.stderr.write(
            f"warning: {coupling.large_displacement_events} events moved a particle more than "
            f"{coupling.LARGE_DISPLACEMENT} R, outside the small-displacement lattice the "
            f"mechanics assumes (see /series/max_displacement_over_R)\n")
    return 0


def _run_mechanics(scene, out, scene_text) -> int:
    from .mechanics_run import run_mechanics, summary, write_mechanics_result

    result = run_mechanics(scene)
    write_mechanics_result(out, result, scene_text)
    print(summary(result))
    if not (result.attrs["converged"] and result.attrs["stable"]):
        sys.stderr.write(f"warning: {summary(result)}\n")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "keys":
            print(keys_table())
            return 0
        if args.command == "scene":
            sys.stdout.write(scene_to_toml(resolve_scene(args.scene, args.set)))
            return 0
        return _run(args)
    except NetmodelError as exc:
        sys.stderr.write(f"error: {exc}\n")
        return 2
