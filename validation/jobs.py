"""``python -m validation all``: run the jobs the report needs, then build it.

Jobs (all through public entry points, in parallel where they are independent):

1. ``python -m dem_check study --out W/dem_study.h5 [--quick]``: stability map, DEM
   confirmations, DEM cases with every netmodel solver, error against run time (the
   longest job; started first, in the background);
2. the pattern runs, ``python -m netmodel run`` to S = 0: rigid and ``paper`` mechanics at
   lambda 0.1 and 0.01, eps0 0.05 and 0.01, on an N x N medium with an N-row boundary layer
   (N = 40, quick: 16), seed 0 (one throat realisation for all, as in the paper's Fig. 2);
3. the numerical stability study (:mod:`validation.stability`), including its
   ``python -m dem_check run`` jobs.

A dem_check job that cannot run (YADE missing, a crash) does not stop the report: the page
and stderr say what is missing and why.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from .errors import InputFileError, JobError

__all__ = ["pattern_runs", "run_all"]


def pattern_runs(quick: bool) -> list[tuple[str, list[str]]]:
    """(file stem, netmodel --set overrides) of the pattern and drying-curve runs."""
    n = 16 if quick else 40
    base = [f"network.nx={n}", f"network.ny={n}", f"boundary_layer.rows={n}",
            "disorder.seed=0", "stop.at=saturation", "stop.saturation=0.0"]
    runs = []
    for lam in (0.1, 0.01):
        runs.append((f"drying_rigid_lambda{lam:g}", base + [f"disorder.lambda={lam:g}",
                                                             "mechanics.model=rigid"]))
        for eps0 in (0.05, 0.01):
            runs.append((f"drying_paper_lambda{lam:g}_eps{eps0:g}",
                         base + [f"disorder.lambda={lam:g}", "mechanics.model=paper",
                                 f"grains.eps0={eps0:g}"]))
    return runs


def _netmodel_run(out: Path, sets: list[str]) -> tuple[Path, str]:
    cmd = [sys.executable, "-m", "netmodel", "run", "--out", str(out), "--overwrite"]
    for s in sets:
        cmd += ["--set", s]
    proc = subprocess.run(cmd, capture_output=True, text=True, stdin=subprocess.DEVNULL)
    if proc.returncode != 0 or not out.exists():
        last = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
        return out, f"netmodel run {' '.join(sets)} failed (exit {proc.returncode}): {last}"
    return out, ""


def run_all(out: str | Path, quick: bool = False, jobs: int | None = None,
            work: str | Path | None = None, dem: bool = True, command: str = "", log=None):
    """Run every job into ``work`` (default: a temporary folder), then build the report in
    ``out``. Returns :class:`validation.report.ReportResult`."""
    from .report import build_report
    from .stability import run_study

    say = log or (lambda s: None)
    from .report import check_out_folder

    out = Path(out)
    check_out_folder(out)  # before any job: a folder the report may not rebuild is refused
    jobs = jobs or os.cpu_count() or 1
    keep = work is not None
    wdir = Path(work) if keep else Path(tempfile.mkdtemp(prefix="validation_all_"))
    wdir.mkdir(parents=True, exist_ok=True)
    notes, timing = [], {}
    t_all = time.perf_counter()
    study_proc = None
    try:
        study_out = wdir / "dem_study.h5"
        if dem:
            cmd = [sys.executable, "-m", "dem_check", "study", "--out", str(study_out),
                   "--overwrite"] + (["--quick"] if quick else [])
            say(f"starting: {' '.join(cmd[1:])}")
            study_log = open(wdir / "dem_study.log", "w")
            study_proc = subprocess.Popen(cmd, stdout=study_log, stderr=subprocess.PIPE,
                                          text=True, stdin=subprocess.DEVNULL)
            t_study = time.perf_counter()
        else:
            notes.append("DEM jobs skipped (--no-dem): no DEM figures, no DEM column")

        t1 = time.perf_counter()
        runs = pattern_runs(quick)
        with ThreadPoolExecutor(max_workers=jobs) as ex:
            done = list(ex.map(lambda r: _netmodel_run(wdir / f"{r[0]}.h5", r[1]), runs))
        pattern_files = []
        for path, err in done:
            if err:
                notes.append(err)
            else:
                pattern_files.append(str(path))
        timing["pattern runs"] = time.perf_counter() - t1
        say(f"pattern runs: {len(pattern_files)}/{len(runs)} in {timing['pattern runs']:.1f} s")

        t2 = time.perf_counter()
        manifest = run_study(wdir / "stability", quick=quick, jobs=jobs, dem=dem, log=say)
        timing["stability study"] = time.perf_counter() - t2

        inputs = pattern_files + [str(manifest)]
        if study_proc is not None:
            say("waiting for the dem_check study")
            _, err = study_proc.communicate()
            study_log.close()
            timing["dem_check study"] = time.perf_counter() - t_study
            if study_proc.returncode == 0 and study_out.exists():
                inputs.append(str(study_out))
                say(f"dem_check study: {timing['dem_check study']:.1f} s")
            else:
                last = (err.strip().splitlines() or ["(no output)"])[-1]
                notes.append(f"dem_check study failed (exit {study_proc.returncode}): {last}; "
                             f"the DEM figures are missing")
        timing["jobs total"] = time.perf_counter() - t_all
        say("building the report")
        res = build_report(out, inputs, command=command, notes=notes, jobs_info=timing,
                           log=say)
        return res
    except OSError as exc:
        raise JobError(f"a job could not be started: {exc}") from None
    finally:
        if study_proc is not None and study_proc.poll() is None:  # interrupted: stop our child
            study_proc.terminate()
            try:
                study_proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                study_proc.kill()
        if not keep:
            shutil.rmtree(wdir, ignore_errors=True)
