"""Ensembles: ``python -m netmodel sweep SWEEP.toml --out DIR/``.

A sweep file is a base scene plus a grid of scene keys and a number of realisations::

    scene = "base.toml"              # optional: a scene file the sections below override
    [network]                        # any scene section: the base scene
    nx = 100
    [grid]                           # scene keys to lists; every combination is a point
    "disorder.lambda" = [0.01, 0.1]
    "grains.eps0" = [0.01, 0.05]
    [realisations]
    seeds = 20                       # seeds 0..19, or a list [3, 7, 11]

``[[grid]]`` (an array of tables) gives a union of such grids, for sweeps that are not one
product (the paper's eps0 series at lambda = 0.1 plus its lambda series at two eps0).

The output folder::

    DIR/sweep.json      what the folder is a sweep of (base scene, grid keys, runs)
    DIR/scenes/NAME.toml  the resolved scene of every run (rerun one by hand with it)
    DIR/runs/NAME.h5    one ordinary result file per run, written atomically by the CLI
    DIR/logs/NAME.log   stderr of a run that failed
    DIR/summary.csv     one row per run, rebuilt from the files
    DIR/ensemble.csv    per grid point: n, mean and standard error, rebuilt from the files

NAME is stable: the point's overrides sorted by key, then the seed
(``disorder.lambda=0.1__grains.eps0=0.05__seed=3``). Every run is a separate
``python -m netmodel run`` process, so a killed run loses only itself; a run whose file
is complete and holds the expected scene is never redone.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import math
import os
import re
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import THREAD_VARIABLES
from .errors import NetmodelError, SceneError
from .results import atomic_text
from .scene import (KEY_INDEX, SECTIONS, Scene, _parse, _resolve, _suggest, read_text,
                    same_scene)

MANIFEST = "sweep.json"

#: per-run outputs of summary.csv (besides the grid keys and the seed)
SUMMARY_FIELDS = ("complete", "stop_reason", "events", "S_BT", "t_BT", "e_BT", "S_end",
                  "t_end", "wall_time_s", "large_displacement_share", "open_contact_share",
                  "unstable_events", "unconverged_events")
#: outputs averaged per grid point in ensemble.csv
ENSEMBLE_FIELDS = ("S_BT", "t_BT", "e_BT", "events", "S_end", "t_end",
                   "large_displacement_share", "open_contact_share")


class SweepError(SceneError):
    """A sweep file or output folder that cannot be run (one line; exit code 2)."""


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: a grid point (sorted ``(key, value)`` pairs) and a seed."""

    point: tuple[tuple[str, Any], ...]
    seed: int
    scene: Scene = field(compare=False)

    @property
    def name(self) -> str:
        return run_name(self.point, self.seed)


@dataclass
class Sweep:
    """A checked sweep: the base scene, the grid keys (in file order), the runs."""

    base: Scene
    keys: list[str]
    runs: list[RunSpec]

    @property
    def points(self) -> list[tuple[tuple[str, Any], ...]]:
        return list(dict.fromkeys(r.point for r in self.runs))


def _format(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def run_name(point, seed: int) -> str:
    """The stable file name (without extension) of a run."""
    parts = [f"{k}={_format(v)}" for k, v in sorted(point)] + [f"seed={seed}"]
    return "__".join(parts)


_SAFE = re.compile(r"^[A-Za-z0-9_.+\-]+$")


def _seeds(doc: dict, origin: str) -> list[int]:
    table = doc.get("realisations", {})
    if not isinstance(table, dict):
        raise SweepError(f"{origin}: [realisations] must be a table with seeds = N or a list")
    unknown = set(table) - {"seeds"}
    if unknown:
        raise SweepError(f"{origin}: unknown key {'realisations.' + min(unknown)!r}; "
                         "allowed: realisations.seeds")
    seeds = table.get("seeds", 1)
    if isinstance(seeds, bool) or not isinstance(seeds, (int, list)):
        raise SweepError(f"{origin}: realisations.seeds = {seeds!r}; allowed: a count >= 1 "
                         "or a list of distinct seeds >= 0")
    if isinstance(seeds, int):
        if seeds < 1:
            raise SweepError(f"{origin}: realisations.seeds = {seeds!r}; allowed: >= 1")
        return list(range(seeds))
    if not seeds or any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in seeds) \
            or len(set(seeds)) != len(seeds):
        raise SweepError(f"{origin}: realisations.seeds = {seeds!r}; allowed: a non-empty "
                         "list of distinct integers >= 0")
    return list(seeds)


def _grids(doc: dict, origin: str) -> list[dict[str, list]]:
    grid = doc.get("grid", {})
    grids = grid if isinstance(grid, list) else [grid]
    out = []
    for g in grids:
        if not isinstance(g, dict):
            raise SweepError(f"{origin}: [grid] must be a table of scene keys to lists")
        for key, values in g.items():
            if key not in KEY_INDEX:
                raise SweepError(f"{origin}: [grid] unknown scene key {key!r}"
                                 f"{_suggest(key, list(KEY_INDEX))}")
            if key == "disorder.seed":
                raise SweepError(f"{origin}: [grid] 'disorder.seed' is not a grid key; "
                                 "allowed: [realisations] seeds = N or a list")
            if not isinstance(values, list) or not values:
                raise SweepError(f"{origin}: [grid] {key!r} = {values!r}; allowed: a "
                                 "non-empty list of values")
        out.append(g)
    return out


def load_sweep(path: str | Path) -> Sweep:
    """Read and check a sweep file: every run's scene is resolved before anything runs."""
    path = Path(path)
    origin = f"sweep file {str(path)!r}"
    doc = _parse(read_text(path, origin, SweepError), origin)
    allowed = {"scene", "grid", "realisations", *SECTIONS}
    for key in doc:
        if key not in allowed:
            raise SweepError(f"{origin}: unknown entry {key!r}; allowed: scene, grid, "
                             f"realisations, or a scene section ({', '.join(SECTIONS)})")
    scene_doc: dict = {}
    base_dir = path.parent
    if "scene" in doc:
        ref = doc["scene"]
        if not isinstance(ref, str) or not ref:
            raise SweepError(f"{origin}: scene = {ref!r}; allowed: a scene file path")
        scene_path = (path.parent / ref) if not Path(ref).is_absolute() else Path(ref)
        try:
            scene_text = scene_path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise SweepError(f"{origin}: scene = {ref!r} cannot be read: {exc}") from None
        scene_doc = _parse(scene_text, f"scene file {str(scene_path)!r}")
        base_dir = scene_path.parent
    sections = {k: v for k, v in doc.items() if k in SECTIONS}
    merged = {sec: dict(body) if isinstance(body, dict) else body
              for sec, body in scene_doc.items()}
    for sec, body in sections.items():
        if isinstance(body, dict) and isinstance(merged.get(sec), dict):
            merged[sec].update(body)
        else:
            merged[sec] = body
    base = Scene(_resolve(merged, origin, [], base_dir))
    if "disorder" in sections and "seed" in (sections["disorder"] or {}):
        raise SweepError(f"{origin}: disorder.seed is set by [realisations] seeds; "
                         "remove it from the base scene")
    seeds = _seeds(doc, origin)
    grids = _grids(doc, origin)
    keys = list(dict.fromkeys(k for g in grids for k in g))
    runs: dict[str, RunSpec] = {}
    for g in grids:
        for key, values in g.items():  # each value on its own: the error names it
            for value in values:
                try:
                    base.override({key: value})
                except SceneError as exc:
                    raise SweepError(f"{origin}: [grid] {key!r} = {value!r}: {exc}") from None
        names = list(g)
        for combo in itertools.product(*(g[k] for k in names)):
            point = tuple(sorted(zip(names, combo)))
            for k, v in point:
                if isinstance(v, str) and not _SAFE.match(v):
                    raise SweepError(f"{origin}: [grid] {k!r} = {v!r}: grid strings must be "
                                     "letters, digits and _ . + - (they name files)")
            try:
                point_scene = base.override(dict(point))
            except SceneError as exc:
                shown = ", ".join(f"{k} = {v!r}" for k, v in point)
                raise SweepError(f"{origin}: [grid] point {shown}: {exc}") from None
            for seed in seeds:
                spec = RunSpec(point, seed, point_scene.override({"disorder.seed": seed}))
                runs.setdefault(spec.name, spec)
    return Sweep(base, keys, list(runs.values()))


# ----------------------------------------------------------------- the folder
def _scene_diff(old: str, new: str) -> str:
    from .scene import resolve_scene_text

    a, b = resolve_scene_text(old, "the folder's base scene"), resolve_scene_text(new)
    for sec in SECTIONS:
        for k in a[sec]:
            if a[sec][k] != b[sec][k]:
                return f"{sec}.{k}: {a[sec][k]!r} -> {b[sec][k]!r}"
    return "unknown"


def prepare_folder(sweep: Sweep, out: Path, resume: bool) -> None:
    """Create or check the output folder and write its manifest and scene files.

    An existing folder must be a sweep of the same base scene whose runs the new sweep
    keeps: a sweep file may only add points or seeds.
    """
    manifest = out / MANIFEST
    base_text = sweep.base.to_toml()
    if out.exists() and not out.is_dir():
        raise SweepError(f"--out {str(out)!r} is a file; give a folder")
    if resume and not manifest.exists():
        raise SweepError(f"--resume: {str(out)!r} is not a sweep folder (no {MANIFEST})")
    if manifest.exists():
        try:
            old = json.loads(manifest.read_text())
            old_base, old_runs = old["base_scene"], old["runs"]
        except (OSError, ValueError, KeyError) as exc:
            raise SweepError(f"{str(manifest)!r} cannot be read: {exc}") from None
        if not same_scene(old_base, base_text):
            raise SweepError(
                f"--out {str(out)!r} holds a sweep of another base scene "
                f"({_scene_diff(old_base, base_text)}); allowed for an existing folder: "
                "the same base scene with points or seeds only added; use a new --out")
        missing = sorted(set(old_runs) - {r.name for r in sweep.runs})
        if missing:
            raise SweepError(
                f"--out {str(out)!r}: the sweep file drops {len(missing)} of the folder's "
                f"runs (e.g. {missing[0]}); allowed for an existing folder: points or seeds "
                "only added; use a new --out")
    elif out.exists() and any(out.iterdir()):
        raise SweepError(f"--out {str(out)!r} exists and is not a sweep folder "
                         f"(no {MANIFEST}); give a new or empty folder")
    for sub in ("runs", "scenes", "logs"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    from . import __version__

    atomic_text(manifest, json.dumps({
        "netmodel_version": __version__, "base_scene": base_text, "grid_keys": sweep.keys,
        "runs": [r.name for r in sweep.runs]}, indent=1) + "\n")
    for run in sweep.runs:
        path = out / "scenes" / f"{run.name}.toml"
        text = run.scene.to_toml()
        if not path.exists() or path.read_text() != text:
            atomic_text(path, text)


def is_complete(path: Path, scene_text: str) -> bool:
    """Is ``path`` a complete result of this scene?"""
    import h5py

    try:
        with h5py.File(path, "r") as h5:
            if not bool(h5.attrs.get("complete", False)):
                return False
            stored = h5.attrs.get("scene", "")
    except (OSError, ValueError):
        return False
    return same_scene(stored, scene_text)


# ------------------------------------------------------------------ execution
def run_command(scene_path: str, out_path: str) -> list[str]:
    """The command of one run (``python -m netmodel run``)."""
    return [sys.executable, "-m", "netmodel", "-q", "run", scene_path, "--out", out_path,
            "--overwrite"]


#: thread-pool sizes of the numerical libraries (OpenBLAS, OpenMP, MKL) that a run is
#: given unless the environment already sets them: the runs of a sweep go in parallel, one
#: per core, and a run's own BLAS threads would only compete with the other runs (two
#: concurrent 100 x 100 rigid runs on 2 cores: 0.95x the wall time with one thread each,
#: median of 8 pairs, benchmarks/sweep_threads.py; 60 x 60 `paper` runs: no difference)
RUN_THREAD_VARIABLES = THREAD_VARIABLES
#: and the exact deformable runs' symbolic analysis on a thread of its own
#: (:data:`netmodel.vapour.WORK_AHEAD`) off, for the same reason: two default `paper` runs
#: at once on 2 cores took 0.91 (0.89-1.07) of the time without it than with it
#: (benchmarks/sweep_threads.py --compare work-ahead, README "Where the speed targets
#: stand"); on where a local pool leaves a core per run spare (``spare_core``)
RUN_SETTINGS = {"NETMODEL_WORK_AHEAD": "0"}


def run_environment(environ=None, spare_core: bool = False) -> dict[str, str]:
    """The environment of one run: ``environ`` (default this process's) with each of
    RUN_THREAD_VARIABLES set to 1 and RUN_SETTINGS set where they are not set (a value
    the user set is kept); ``spare_core``: each run has a second core to itself, so the
    analysis thread stays on."""
    env = dict(os.environ if environ is None else environ)
    for name in RUN_THREAD_VARIABLES:
        env.setdefault(name, "1")
    settings = {**RUN_SETTINGS, "NETMODEL_WORK_AHEAD": "1"} if spare_core else RUN_SETTINGS
    for name, value in settings.items():
        env.setdefault(name, value)
    return env


def run_task(command: list[str]) -> tuple[int, str, str]:
    """Run one command in its own process: (exit code, stdout, stderr). This is what a Dask
    worker executes, so a run that crashes takes no worker state with it; the run gets
    the worker's environment with single-threaded numerical libraries (run_environment)."""
    proc = subprocess.run(command, capture_output=True, text=True, check=False,
                          env=run_environment())
    return proc.returncode, proc.stdout, proc.stderr


@dataclass
class Outcome:
    name: str
    code: int
    stdout: str
    stderr: str


class LocalPool:
    """Runs commands as child processes, ``workers`` at a time (no sockets)."""

    def __init__(self, workers: int):
        self.workers = workers
        #: at most half the cores run: each run may keep its analysis thread (RUN_SETTINGS)
        self.spare_core = 2 * workers <= (os.cpu_count() or 1)
        self._procs: dict[str, subprocess.Popen] = {}
        self._lock = threading.Lock()
        self._stopping = False

    def _one(self, name: str, command: list[str]) -> Outcome:
        with self._lock:
            if self._stopping:
                return Outcome(name, -1, "", "not started")
            proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                    text=True, start_new_session=True,
                                    env=run_environment(spare_core=self.spare_core))
            self._procs[name] = proc
        out, err = proc.communicate()
        with self._lock:
            self._procs.pop(name, None)
        return Outcome(name, proc.returncode, out, err)

    def run(self, tasks, on_done: Callable[[Outcome], None]) -> None:
        with ThreadPoolExecutor(self.workers) as ex:
            pending = {ex.submit(self._one, name, cmd) for name, cmd in tasks}
            while pending:
                done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                for fut in done:
                    on_done(fut.result())

    def running(self) -> int:
        with self._lock:
            return len(self._procs)

    def stop(self, sig: int) -> None:
        """Start no more runs; pass the signal on to the running ones (they write their
        partial results and exit)."""
        with self._lock:
            self._stopping = True
            for proc in self._procs.values():
                if proc.poll() is None:
                    proc.send_signal(sig)


class DaskPool:
    """Runs commands on an existing Dask scheduler, each in its own process on a worker.

    The workers must see the same file system path for ``--out`` (a shared folder on a
    cluster) and have netmodel installed.
    """

    def __init__(self, address: str):
        try:
            from distributed import Client
        except ImportError:
            raise SweepError("--dask needs dask.distributed; allowed: pip install "
                             "'netmodel[dask]', or run without --dask") from None
        try:
            self.client = Client(address, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepError(f"--dask {address!r}: cannot connect to a scheduler: "
                             f"{' '.join(str(exc).split())}") from None
        self._futures: list = []
        self._stopping = False

    def run(self, tasks, on_done: Callable[[Outcome], None]) -> None:
        from distributed import as_completed

        names = {}
        for name, cmd in tasks:
            fut = self.client.submit(run_task, cmd, key=f"netmodel-run-{name}-{time.time_ns()}",
                                     pure=False)
            names[fut.key] = name
            self._futures.append(fut)
        for fut in as_completed(self._futures):
            if self._stopping:
                break
            try:
                code, out, err = fut.result()
            except Exception as exc:  # the worker died or the task was lost
                code, out, err = -1, "", f"dask: {exc}"
            on_done(Outcome(names[fut.key], code, out, err))

    def running(self) -> int:
        return sum(not f.done() for f in self._futures)

    def stop(self, sig: int) -> None:
        self._stopping = True
        for f in self._futures:
            f.cancel()

    def close(self) -> None:
        self.client.close()


class SweepProgress:
    """A one-line progress bar over runs on a terminal (stderr)."""

    def __init__(self, total: int, stream=sys.stderr):
        self.total, self.stream = total, stream
        self.enabled = stream.isatty()
        self.start = time.monotonic()

    def show(self, done: int, failed: int, running: int) -> None:
        if not self.enabled:
            return
        frac = done / self.total if self.total else 1.0
        bar = "#" * int(round(24 * frac)) + "-" * (24 - int(round(24 * frac)))
        elapsed = time.monotonic() - self.start
        eta = f", eta {elapsed / done * (self.total - done):.0f} s" if done else ""
        self.stream.write(f"\r  [{bar}] runs {done}/{self.total}, {running} running, "
                          f"{failed} failed, {elapsed:.0f} s{eta} ")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\r" + " " * 90 + "\r")
            self.stream.flush()


def run_order(runs: list[RunSpec]) -> list[RunSpec]:
    """``runs`` by the position of their seed in the sweep, then in file order (stable)."""
    seeds = list(dict.fromkeys(r.seed for r in runs))
    rank = {seed: k for k, seed in enumerate(seeds)}
    return sorted(runs, key=lambda r: rank[r.seed])


def execute(sweep: Sweep, out: Path, pool, *, verbose_runs: bool = False,
            echo=print) -> tuple[int, int, int]:
    """Run every run of ``sweep`` whose file is not complete. Returns (done now, skipped,
    failed).

    Runs start seed by seed across the grid (every point's first seed, then every point's
    second, ...), so a sweep stopped early has its points at the same seeds, the pairs
    the paired statistics need."""
    todo, skipped = [], 0
    for run in run_order(sweep.runs):
        result = out / "runs" / f"{run.name}.h5"
        if is_complete(result, run.scene.to_toml()):
            skipped += 1
            continue
        todo.append((run.name, run_command(str(out / "scenes" / f"{run.name}.toml"),
                                           str(result))))
    progress = SweepProgress(len(todo))
    counts = {"done": 0, "failed": 0}

    def on_done(o: Outcome) -> None:
        log = out / "logs" / f"{o.name}.log"
        if o.code == 0:
            counts["done"] += 1
            if log.exists():
                log.unlink()
            if verbose_runs:
                progress.close()
                echo(f"{o.name}: {o.stdout.strip()}")
        elif o.code in (130, 143) or o.stderr == "not started":
            pass  # interrupted: its partial result (if any) is redone next time
        else:
            counts["failed"] += 1
            atomic_text(log, o.stderr)
            progress.close()
            last = o.stderr.strip().splitlines()[-1] if o.stderr.strip() else f"exit {o.code}"
            sys.stderr.write(f"run {o.name} failed: {last} (see {log})\n")
        progress.show(counts["done"] + counts["failed"], counts["failed"], pool.running())

    progress.show(0, 0, 0)
    pool.run(todo, on_done)
    progress.close()
    return counts["done"], skipped, counts["failed"]


# --------------------------------------------------------------------- tables
def mean_sem(values) -> tuple[float, float, int]:
    """(mean, standard error of the mean, n) of the finite values; SE needs n >= 2 (NaN
    otherwise), the mean n >= 1."""
    x = np.asarray([v for v in values if np.isfinite(v)], dtype=float)
    if x.size == 0:
        return math.nan, math.nan, 0
    sem = float(x.std(ddof=1) / math.sqrt(x.size)) if x.size > 1 else math.nan
    return float(x.mean()), sem, int(x.size)


def _share(mask: np.ndarray) -> float:
    return float(np.mean(mask)) if mask.size else 0.0


def run_row(path: Path) -> dict[str, Any]:
    """The summary.csv values of one result file (see SUMMARY_FIELDS)."""
    from .results import load

    r = load(path)
    bt = r.breakthrough
    row: dict[str, Any] = {
        "complete": bool(r.complete), "stop_reason": r.stop_reason, "events": int(r.events),
        "S_BT": bt["saturation"] if bt else math.nan, "t_BT": bt["time_nd"] if bt else math.nan,
        "e_BT": bt["rate_nd"] if bt else math.nan,
        "S_end": float(r.series["saturation"][-1]), "t_end": float(r.series["time_nd"][-1]),
        "wall_time_s": float(r.timing["wall_time_s"]),
        "large_displacement_share": 0.0, "open_contact_share": 0.0,
        "unstable_events": 0, "unconverged_events": 0}
    if r.mechanics_flags:  # a deformable run
        events = slice(1, None)  # row 0 is the initial state
        limit = float(r.mechanics_flags["large_displacement_over_R"])
        row["large_displacement_share"] = _share(
            r.series["max_displacement_over_R"][events] > limit)
        row["open_contact_share"] = _share(r.series["open_contacts"][events] > 0)
        row["unstable_events"] = int(r.mechanics_flags["unstable_events"])
        row["unconverged_events"] = int(r.mechanics_flags["unconverged_events"])
    return row


def _csv_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    return str(v)


def _write_csv(path: Path, header: list[str], rows: list[list[Any]]) -> None:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for row in rows:
        w.writerow([_csv_value(v) for v in row])
    atomic_text(path, buf.getvalue())


def rebuild_tables(out: Path) -> None:
    """Rebuild DIR/summary.csv and DIR/ensemble.csv from the result files of the folder's
    runs (as listed in its manifest)."""
    manifest = json.loads((out / MANIFEST).read_text())
    keys = manifest["grid_keys"]
    rows, groups = [], {}
    for name in manifest["runs"]:
        path = out / "runs" / f"{name}.h5"
        values = parse_run_name(name)
        point = tuple(values.get(k, "") for k in keys)
        if path.exists():
            try:
                row = run_row(path)
            except NetmodelError as exc:
                row = {"complete": False, "stop_reason": f"unreadable: {exc}"}
        else:
            row = {"complete": False, "stop_reason": "not run"}
        rows.append([name, *point, values["seed"], *(row.get(f, math.nan) for f in SUMMARY_FIELDS)])
        groups.setdefault(point, []).append(row)
    _write_csv(out / "summary.csv", ["run", *keys, "seed", *SUMMARY_FIELDS], rows)
    ens = []
    for point, members in groups.items():
        done = [m for m in members if m.get("complete")]
        line: list[Any] = [*point, len(done), len(members)]
        for f in ENSEMBLE_FIELDS:
            line += mean_sem(m[f] for m in done)[:2]
        ens.append(line)
    header = [*keys, "n", "n_runs"] + [f"{f}_{s}" for f in ENSEMBLE_FIELDS for s in ("mean", "sem")]
    _write_csv(out / "ensemble.csv", header, ens)


def parse_run_name(name: str) -> dict[str, Any]:
    """{key: value text, ..., "seed": int} from a run name."""
    out: dict[str, Any] = {}
    for part in name.split("__"):
        key, _, value = part.partition("=")
        out[key] = int(value) if key == "seed" else value
    return out


def read_summary(out: str | Path) -> list[dict[str, Any]]:
    """summary.csv as dicts with numbers parsed (empty cells are NaN); ``out`` is a sweep
    folder or the CSV file itself."""
    path = Path(out)
    if path.is_dir():
        path = path / "summary.csv"
    rows = []
    with open(path, newline="") as fh:
        for row in csv.DictReader(fh):
            parsed: dict[str, Any] = {}
            for k, v in row.items():
                if v in ("true", "false"):
                    parsed[k] = v == "true"
                else:
                    try:
                        parsed[k] = float(v) if v != "" else math.nan
                    except ValueError:
                        parsed[k] = v
            rows.append(parsed)
    return rows
