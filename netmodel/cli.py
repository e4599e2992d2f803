"""Command line: ``python -m netmodel run | sweep | scene | keys | export``.

Every error a user can cause prints one line ``error: ...`` on stderr and exits 2; a run
or write that fails (a solver failure, a full disk, no memory) prints one such line and
exits 1.
Ctrl-C or SIGTERM stops a run right after its current event and writes what it has, with
``complete = false`` (exit 130 or 143); a signal while a result is being written lets the
write finish.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import time
from pathlib import Path

from . import __version__
from .errors import NetmodelError, OutputError

log = logging.getLogger("netmodel")

#: exit codes of a run stopped by a signal
SIGNAL_EXIT = {signal.SIGINT: 130, signal.SIGTERM: 143}


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2, no usage dump
        sys.stderr.write(f"error: {message} (see --help)\n")
        raise SystemExit(2)


class Interrupted(BaseException):
    """A signal arrived before there was any run to stop."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


class _Signals:
    """SIGINT / SIGTERM handling for the three phases of a command.

    Before a run exists a signal raises :class:`Interrupted`; during a run it asks the
    model to stop after its current event; while a result is written it is only noted.
    """

    def __init__(self):
        self.received: int | None = None
        self.model = None
        self.deferred = False
        self._previous = {}

    def __enter__(self):
        for sig in SIGNAL_EXIT:
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc):
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)

    def _handle(self, signum, frame):
        if self.received is None:
            self.received = signum
        if self.model is not None:
            self.model.request_stop("interrupted")
        elif not self.deferred:
            raise Interrupted(signum)


def _size(text: str) -> int:
    from .resources import parse_size

    try:
        return parse_size(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _parser() -> argparse.ArgumentParser:
    # -v / -q work before or after the command name
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("-v", "--verbose", action="count", default=argparse.SUPPRESS,
                        help="more messages on stderr (-vv: debug)")
    common.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS,
                        help="errors only on stderr")
    p = _Parser(prog="python -m netmodel", description=__doc__.splitlines()[0],
                parents=[common])
    p.add_argument("--version", action="version", version=f"netmodel {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    run = sub.add_parser("run", help="run a scene (the paper's default scene without SCENE)",
                         parents=[common])
    run.add_argument("scene", nargs="?", help="scene file (TOML)")
    run.add_argument("--out", required=True, help="result file (HDF5)")
    run.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                     help="override one scene key (repeatable)")
    run.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    run.add_argument("--resume", action="store_true",
                     help="continue the interrupted result in --out (complete = false) to the "
                          "result an uninterrupted run gives; starts the run if --out is missing")
    run.add_argument("--checkpoint-every", type=float, default=None, metavar="SECONDS",
                     help="also write a resumable partial result to --out every SECONDS of "
                          "wall time, so a crash or SIGKILL loses at most that much work")
    run.add_argument("--max-memory", type=_size, default=None, metavar="SIZE",
                     help="refuse scenes whose memory estimate exceeds SIZE (e.g. 8GiB; "
                          "default: the machine's memory)")
    sw = sub.add_parser("sweep", help="run an ensemble: a grid of scene keys x seeds",
                        parents=[common])
    sw.add_argument("sweep", help="sweep file (TOML: a base scene, [grid], [realisations])")
    sw.add_argument("--out", required=True, metavar="DIR", help="output folder")
    sw.add_argument("--workers", type=int, default=None,
                    help="runs at a time on this machine (default: the number of cores)")
    sw.add_argument("--dask", metavar="ADDRESS", default=None,
                    help="run on an existing Dask scheduler (tcp://host:port) instead")
    sw.add_argument("--resume", action="store_true",
                    help="continue an existing sweep folder (a re-run does the same)")
    show = sub.add_parser("scene", help="print the resolved scene as TOML", parents=[common])
    show.add_argument("scene", nargs="?", help="scene file (TOML)")
    show.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    sub.add_parser("keys", help="print the table of scene keys")
    export = sub.add_parser("export", help="write a result as VTK files for ParaView",
                            parents=[common])
    export.add_argument("result", help="result file (HDF5)")
    export.add_argument("--vtk", required=True, metavar="DIR", help="output folder")
    return p


def check_output(path: str, overwrite: bool, inputs=()) -> Path:
    """Validate the result path before any work is done (see
    :func:`netmodel.results.check_target`): never a folder, an input, a FIFO or device, or
    a file that is not a result; an existing result only with ``overwrite``; the folder
    must take a temporary file of that name."""
    from .results import check_target

    return check_target(path, overwrite, "--out", inputs)


class Progress:
    """A one-line progress display on a terminal; silent otherwise (an Observer callback)."""

    def __init__(self, stream=None, interval: float = 0.2):
        self.stream = stream = sys.stderr if stream is None else stream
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


def summary(result) -> str:
    """The one-line summary of a drying result."""
    bt = result.breakthrough
    if bt is None:
        bt_text = "no breakthrough"
    else:
        bt_text = (f"S_BT {bt['saturation']:.4f}, t~_BT {bt['time_nd']:.4f}, "
                   f"e~_BT {bt['rate_nd']:.4f}")
    return (f"events {result.events}, {bt_text}, S_end {result.series['saturation'][-1]:.4f}, "
            f"wall {result.timing['wall_time_s']:.1f} s")


def check_resume(out: Path, scene: dict):
    """The result ``run --resume`` continues: None to start afresh (no file), else the
    loaded :class:`~netmodel.result.Result` (complete: nothing left to do).

    ``out`` has passed :func:`check_output`. Raises :class:`ResumeError` for a file of
    another scene or version, a failed run, or one without saved state;
    :class:`InputFileError` for a file that is not a readable result."""
    from .errors import ResumeError
    from .result import Result
    from .results import read_fields
    from .scene import resolve_scene_text, same_scene, scene_differences, scene_to_toml

    if not out.exists():
        log.info("--resume: %s does not exist; the run starts from the beginning", out)
        return None
    fields = read_fields(out)
    stored = str(fields.get("/@netmodel_version", ""))
    if stored != __version__:
        raise ResumeError(f"--resume {str(out)!r}: written by netmodel {stored!r}, this is "
                          f"{__version__!r}; allowed: a result of this version")
    if not same_scene(str(fields["/@scene"]), scene_to_toml(scene)):
        differ = scene_differences(resolve_scene_text(str(fields["/@scene"])), scene)
        raise ResumeError(f"--resume {str(out)!r}: the file holds another scene (differs in "
                          f"{', '.join(repr(k) for k in differ[:4])}); allowed: the scene and "
                          f"--set options the run was started with")
    result = Result.from_fields(fields)
    if result.complete:
        return result
    if result.stop_reason == "failed":
        raise ResumeError(f"--resume {str(out)!r}: the run failed at event {result.events}; "
                          f"resuming would repeat the failure")
    if result.resume_state is None:
        raise ResumeError(f"--resume {str(out)!r}: the file holds no resume state "
                          f"(no /resume/state); allowed: a result interrupted by a signal "
                          f"or written by --checkpoint-every")
    return result


class Checkpoints:
    """Writes the resumable partial result every ``every`` seconds (an Observer)."""

    def __init__(self, out: Path, every: float):
        self.out, self.every = out, every
        self.last = time.monotonic()

    def on_advance(self, model, saturation_before, time_before_nd):
        pass

    def on_record(self, model, record):
        if time.monotonic() - self.last >= self.every:
            from .results import write_result

            write_result(self.out, model.result())
            self.last = time.monotonic()


def _write(out: Path, result, signals: _Signals) -> None:
    from .results import write_result

    signals.model, signals.deferred = None, True  # a signal now only notes itself
    write_result(out, result)
    log.info("wrote %s", out)


def _run(args, signals: _Signals) -> int:
    from .drying import DryingModel, ProgressObserver
    from .resources import check_memory, format_size
    from .scene import resolve_scene

    scene = resolve_scene(args.scene, args.set)
    every = args.checkpoint_every
    if every is not None and not (every > 0 and every < float("inf")):
        raise OutputError(f"--checkpoint-every {every}; allowed: a number of seconds > 0")
    # an interrupted result of this scene is continued in place (replaced when written)
    out = check_output(args.out, args.overwrite or args.resume,
                       inputs=(args.scene, scene["run"]["pressure_file"] or None))
    previous = check_resume(out, scene) if args.resume else None
    if previous is not None and previous.complete:  # nothing left to do
        print(f"{out} is already complete: {summary(previous)}"
              if previous.run_mode == "drying" else f"{out} is already complete")
        return 0
    need = check_memory(scene, args.max_memory)  # before anything is built
    log.debug("memory estimate %s", format_size(need))
    if scene["run"]["mode"] == "mechanics":
        return _run_mechanics(scene, out, signals)
    progress = Progress()
    observers = [ProgressObserver(progress)]
    if every is not None:
        observers.append(Checkpoints(out, every))
    model = DryingModel(scene, observers=observers)
    if previous is not None:
        model.restore(previous, previous.resume_state)
        log.info("resuming %s after event %d", out, previous.events)
    signals.model = model
    net = scene["network"]
    log.info("running %d x %d pores (%s, vapour %s, %s): the event loop starts",
             net["nx"], net["ny"], scene["mechanics"]["model"], scene["vapour"]["solver"],
             model.vapour.backend_name)
    try:
        result = model.run()
    except NetmodelError as exc:  # the run itself failed (e.g. a solver): keep the work
        progress.close()
        result = model.result()
        _write(out, result, signals)
        sys.stderr.write(f"error: {exc}; partial result written to {out} (complete = false, "
                         f"{result.events} events)\n")
        return 1
    except MemoryError:  # the estimate was passed (--max-memory) or others took memory
        progress.close()
        raise
    except Exception:  # a bug: keep the work, then show the traceback
        progress.close()
        _write(out, model.result(), signals)
        sys.stderr.write(f"internal error: partial result written to {out} (complete = false)\n")
        raise
    progress.close()
    _write(out, result, signals)
    if signals.received is not None:
        state = "partial result" if not result.complete else "finished result"
        sys.stderr.write(f"interrupted after {result.events} events: {state} written to {out} "
                         f"(complete = {str(result.complete).lower()})\n")
        return SIGNAL_EXIT[signals.received]
    print(summary(result))
    for line in model.coupling.warnings() if model.coupling is not None else ():
        log.warning(line)
    return 0


def _run_mechanics(scene, out, signals: _Signals) -> int:
    from .coupling import LARGE_DISPLACEMENT, MechanicsFailure
    from .mechanics_run import run_mechanics
    from .mechanics_run import summary as mechanics_summary

    signals.deferred = True  # one solve: let it finish, then write it
    try:
        result = run_mechanics(scene)
    except MechanicsFailure as exc:  # a solver failure: exit 1, its result kept
        if exc.result is None:
            raise MechanicsFailure(f"{exc}; nothing was written") from None
        _write(out, exc.result, signals)
        sys.stderr.write(f"error: {exc}; result written to {out} (complete = false)\n")
        return 1
    _write(out, result, signals)
    if signals.received is not None:
        sys.stderr.write(f"interrupted: the finished result was written to {out}\n")
        return SIGNAL_EXIT[signals.received]
    print(mechanics_summary(result))
    flags = result.mechanics_flags
    if not (flags["converged"] and flags["stable"]):
        log.warning(mechanics_summary(result))
    if flags["max_displacement_over_R"] > LARGE_DISPLACEMENT:
        log.warning(f"a particle moved {flags['max_displacement_over_R']:.3g} R, more than "
                    f"{LARGE_DISPLACEMENT} R: outside the small-displacement lattice the "
                    f"mechanics assumes")
    return 0


class _StopPool:
    """Lets the signal handler stop a sweep: no new runs, the signal passed on."""

    def __init__(self, pool, signals: _Signals):
        self.pool, self.signals = pool, signals

    def request_stop(self, reason: str) -> None:
        self.pool.stop(self.signals.received)


def _sweep(args, signals: _Signals) -> int:
    import os

    from . import sweep as sw

    sweep = sw.load_sweep(args.sweep)
    if args.workers is not None and args.workers < 1:
        raise sw.SweepError(f"--workers {args.workers}; allowed: >= 1")
    if args.dask and args.workers is not None:
        raise sw.SweepError("--workers applies to the local pool; allowed: --workers or "
                            "--dask, not both (a Dask cluster sizes itself)")
    out = Path(args.out)
    workers = args.workers or os.cpu_count() or 1
    pool = sw.DaskPool(args.dask) if args.dask else sw.LocalPool(workers)
    try:
        sw.prepare_folder(sweep, out, args.resume)
    except BaseException:
        if args.dask:
            pool.close()
        raise
    log.info("sweep: %d runs (%d points x seeds) into %s, %s", len(sweep.runs),
             len(sweep.points), out, f"Dask {args.dask}" if args.dask else f"{workers} workers")
    signals.model = _StopPool(pool, signals)
    try:
        done, skipped, failed = sw.execute(sweep, out, pool,
                                           verbose_runs=workers == 1 and not args.dask)
    finally:
        signals.model, signals.deferred = None, True
        if args.dask:
            pool.close()
    sw.rebuild_tables(out)
    line = (f"sweep: {done + skipped} of {len(sweep.runs)} runs complete ({done} run now, "
            f"{skipped} already done, {failed} failed); {out / 'summary.csv'}, "
            f"{out / 'ensemble.csv'}")
    if signals.received is not None:
        sys.stderr.write(f"interrupted: {line}; run the same command again to continue\n")
        return SIGNAL_EXIT[signals.received]
    print(line)
    return 1 if failed else 0


def _export(args) -> int:
    from .export import export_vtk

    for path in export_vtk(args.result, args.vtk):
        log.info("wrote %s", path)
    return 0


def _setup_logging(verbose: int, quiet: bool) -> None:
    level = logging.ERROR if quiet else (logging.WARNING, logging.INFO, logging.DEBUG)[
        min(verbose, 2)]
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(levelname)s: %(message)s"))
    logging.addLevelName(logging.WARNING, "warning")
    logging.addLevelName(logging.INFO, "info")
    logging.addLevelName(logging.DEBUG, "debug")
    log.handlers[:] = [handler]
    log.setLevel(level)
    log.propagate = False


def main(argv: list[str] | None = None) -> int:
    with _Signals() as signals:
        try:
            args = _parser().parse_args(argv)
            _setup_logging(getattr(args, "verbose", 0), getattr(args, "quiet", False))
            if args.command == "keys":
                from .scene import keys_table

                print(keys_table())
                return 0
            if args.command == "scene":
                from .scene import resolve_scene, scene_to_toml

                sys.stdout.write(scene_to_toml(resolve_scene(args.scene, args.set)))
                return 0
            if args.command == "export":
                return _export(args)
            if args.command == "sweep":
                return _sweep(args, signals)
            return _run(args, signals)
        except NetmodelError as exc:  # bad input: 2; a write or run failure: 1
            sys.stderr.write(f"error: {exc}\n")
            return exc.exit_code
        except MemoryError:
            sys.stderr.write("error: out of memory; allowed: a smaller scene (see the memory "
                             "estimate of python -m netmodel -vv run, and --max-memory)\n")
            return 1
        except Interrupted as exc:
            sys.stderr.write("interrupted before the run started; nothing was written\n")
            return SIGNAL_EXIT[exc.signum]
