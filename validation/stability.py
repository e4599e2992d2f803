"""The numerical stability study: stiff and extreme scenes through netmodel (and dem_check).

:func:`study_cases` lists the cases (small media, every mechanics model that applies);
:func:`run_study` runs each through netmodel's public API (``resolve_scene`` ->
``netmodel.run`` -> ``write_result``, exactly what ``python -m netmodel run`` does) in a
pool of worker processes, then, where the DEM applies, ``python -m dem_check run RESULT
--kind lattice`` on the result, and writes a manifest (JSON, format
``validation.stability/1``) that :mod:`validation.report` reads. A case that raises, times
out or produces garbage is recorded as such, with the exact ``python -m netmodel run``
command that reproduces it; nothing is dropped.

Groups (base: 12 x 12 pores, BL 12 rows, lambda 0.1, seed 0, eps0 0.01, E 1e8 Pa; the
quick set uses 10 x 10):

* ``E``: young_modulus in {1e6, 1e8, 1e10, 1e12} Pa;
* ``eps0``: eps0 in {0.001, 0.005, 0.01, 0.05, 0.2};
* ``lambda``: disorder in {0, 0.5, 0.9, 0.99} (rigid too);
* ``boundary layer``: one BL row (rigid too);
* ``1 x N`` and ``N x 1``: a single column (N = 20) and a single row, dried to S = 0;
* ``capillary 10x``: eps0 chosen so that the capillary force of the mean throat,
  2 gamma / r_bar * R^2, is 10 times the contact pre-load f(h0) = (4/3) sqrt(R/2) E h0^{3/2};
* ``stability``: newton_2d on lattices whose pre-stressed tangent is known stable (8 x 8,
  eps0 0.05; 16 x 16, eps0 0.01) and unstable (16 x 16, eps0 0.05), model-spec §4.
"""

from __future__ import annotations

import datetime
import json
import math
import multiprocessing
import os
import re
import shlex
import signal
import subprocess
import sys
import time
import traceback
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from .inputs import STABILITY_FORMAT

__all__ = ["Case", "study_cases", "run_study", "capillary_eps0", "DEFORMABLE", "ALL_MODELS"]

DEFORMABLE = ("paper", "chain_exact", "newton_2d")
ALL_MODELS = ("rigid",) + DEFORMABLE
#: saturations at which every case stores a snapshot, so that dem_check has a loaded state
#: to compare when the breakthrough pressures are all zero (flat menisci after a burst)
SNAPSHOTS = "[0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2, 0.1]"


@dataclass(frozen=True)
class Case:
    """One stability-study case.

    name: unique, file-safe; group: the study group; description: what is varied (text);
    model: mechanics.model; sets: netmodel ``--set`` overrides (complete: the case does not
    depend on netmodel's defaults for what it varies); dem: also run dem_check on it.
    """

    name: str
    group: str
    description: str
    model: str
    sets: tuple
    dem: bool = False
    info: dict = field(default_factory=dict, compare=False, hash=False)

    def command(self, out: str | None = None) -> str:
        """The ``python -m netmodel run`` command that reproduces this case."""
        parts = ["python", "-m", "netmodel", "run", "--out", out or f"{self.name}.h5",
                 "--overwrite"]
        for s in self.sets:
            parts += ["--set", s]
        return " ".join(shlex.quote(p) for p in parts)


def capillary_eps0(ratio: float = 10.0, overrides: tuple = ()) -> tuple[float, dict]:
    """eps0 at which 2 gamma / r_bar * R^2 = ratio * f(h0), f = (4/3) sqrt(R/2) E h0^{3/2}.

    Uses the scene defaults (gamma N/m, r_bar m, R m, E Pa, 2a m) with ``overrides``.
    Returns eps0 (-) and the quantities (SI) for the report. This sets up an input; the
    report reads the ratio back from the scene stored in the result.
    """
    from netmodel.scene import resolve_scene

    sc = resolve_scene(None, list(overrides))
    gamma = sc["fluid"]["surface_tension"]
    r_bar = sc["network"]["mean_throat_radius"]
    R = sc["grains"]["radius"]
    E = sc["grains"]["young_modulus"]
    two_a = sc["network"]["lattice_spacing"]
    force_cap = 2.0 * gamma / r_bar * R**2
    h0 = (force_cap / ratio / ((4.0 / 3.0) * math.sqrt(R / 2.0) * E)) ** (2.0 / 3.0)
    return h0 / two_a, dict(capillary_force_N=force_cap, preload_N=force_cap / ratio,
                            h0_m=h0, ratio=ratio)


def _base(n: int, rows: int | None = None, lam: float = 0.1, eps0: float = 0.01,
          E: float = 1e8, nx: int | None = None, ny: int | None = None,
          stop: str = "breakthrough") -> list[str]:
    nx = n if nx is None else nx
    ny = n if ny is None else ny
    rows = nx if rows is None else rows
    sets = [f"network.nx={nx}", f"network.ny={ny}", f"boundary_layer.rows={rows}",
            f"disorder.lambda={lam:g}", "disorder.seed=0", f"grains.eps0={eps0!r}",
            f"grains.young_modulus={E:g}", f"stop.at={stop}", "stop.saturation=0.0"]
    return sets


def study_cases(quick: bool = False) -> list[Case]:
    """The study's cases, in table order (see the module docstring)."""
    n = 10 if quick else 12
    column = 12 if quick else 20
    cases: list[Case] = []
    seen: dict[tuple, int] = {}

    def add(group, desc, model, sets, dem=False, info=None):
        sets = tuple(sets) + (f"mechanics.model={model}",)
        if dem:  # saturation snapshots give dem_check a loaded state (see SNAPSHOTS)
            sets += (f"output.snapshots={SNAPSHOTS}",)
        key = tuple(sorted(sets))
        if key in seen:  # the same scene in two groups: one case, both groups named
            k = seen[key]
            c = cases[k]
            cases[k] = Case(c.name, f"{c.group}, {group}", f"{c.description}; {desc}", c.model,
                            c.sets, c.dem or dem, c.info)
            return
        prefix = {"boundary layer": "bl_", "capillary 10x": "cap10_",
                  "stability": "stab_"}.get(group, "")
        slug = re.sub(r"[^A-Za-z0-9.+-]+", "_", prefix + desc.replace("=", "_"))
        name = f"{slug}_{model}"
        seen[key] = len(cases)
        cases.append(Case(name, group, desc, model, sets, dem, info or {}))

    # DEM on the paper run of each parameter point (dem_check solves every netmodel model on
    # that load itself); the quick set keeps only E = 1e8 of these
    for E in (1e6, 1e8, 1e10, 1e12):
        for m in DEFORMABLE:
            add("E", f"E={E:.0e}", m, _base(n, E=E),
                dem=(m == "paper" and (not quick or E == 1e8)))
    for eps0 in (0.001, 0.005, 0.01, 0.05, 0.2):
        for m in DEFORMABLE:
            add("eps0", f"eps0={eps0:g}", m, _base(n, eps0=eps0),
                dem=(m == "paper" and (not quick or eps0 == 0.01)))
    for lam in (0.0, 0.5, 0.9, 0.99):
        for m in ALL_MODELS:
            add("lambda", f"lambda={lam:g}", m, _base(n, lam=lam))
    for m in ALL_MODELS:
        add("boundary layer", "rows=1", m, _base(n, rows=1))
    for m in ALL_MODELS:
        add("1 x N", f"{1}x{column}", m, _base(0, nx=1, ny=column, rows=1, stop="saturation"))
    for m in ALL_MODELS:
        add("N x 1", f"{column}x{1}", m, _base(0, nx=column, ny=1, rows=column,
                                                   stop="saturation"))
    eps_cap, info = capillary_eps0(10.0)
    for m in DEFORMABLE:
        add("capillary 10x", f"eps0={eps_cap:.4g}", m, _base(n, eps0=eps_cap),
            dem=(m == "paper"), info=info)
    stab = ((8, 0.05), (16, 0.05)) if quick else ((8, 0.05), (16, 0.01), (16, 0.05))
    for size, eps0 in stab:
        add("stability", f"{size}x{size} eps0={eps0:g}", "newton_2d", _base(size, eps0=eps0),
            dem=True)
    return cases


# ----------------------------------------------------------------------- running
class _CaseTimeout(BaseException):
    pass


def _on_alarm(signum, frame):
    raise _CaseTimeout()


def _run_case(job: tuple) -> dict:
    """Worker: run one case through netmodel's API; never raises."""
    name, sets, out, timeout_s = job
    t0 = time.perf_counter()
    status, error, caught = "finished", "", []
    previous = signal.signal(signal.SIGALRM, _on_alarm)
    signal.alarm(max(1, int(math.ceil(timeout_s))))
    try:
        import netmodel
        from netmodel.results import write_result

        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            write_result(out, netmodel.run(netmodel.Scene.load(overrides=list(sets))))
        caught = sorted({f"{x.category.__name__}: {x.message}" for x in w})
    except _CaseTimeout:
        status, error = "timeout", f"no finish within {timeout_s:g} s"
    except Exception as exc:  # a genuine failure of the case: record it, do not hide it
        status = "failed"
        tb = traceback.extract_tb(exc.__traceback__)
        where = f" (at {Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
        error = f"{type(exc).__name__}: {' '.join(str(exc).split())}{where}"
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    if status != "finished" and os.path.exists(out):
        os.unlink(out)
    return dict(name=name, status=status, error=error, wall_time_s=time.perf_counter() - t0,
                warnings=caught)


def _run_dem(result: Path, out: Path, timeout_s: float) -> dict:
    cmd = [sys.executable, "-m", "dem_check", "run", str(result), "--out", str(out),
           "--kind", "lattice", "--timeout", f"{timeout_s:g}", "--overwrite"]
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, stdin=subprocess.DEVNULL,
                              timeout=3 * timeout_s + 120)
    except subprocess.TimeoutExpired:
        return dict(dem_status="timeout", dem_error=f"dem_check did not finish in "
                    f"{3 * timeout_s + 120:g} s", dem_wall_time_s=time.perf_counter() - t0)
    lines = (proc.stderr.strip().splitlines() or [""])
    if proc.returncode == 0 and out.exists():
        warn = [ln for ln in lines if ln.startswith("warning:")]
        return dict(dem_status="ok", dem_error=warn[-1] if warn else "",
                    dem_wall_time_s=time.perf_counter() - t0)
    return dict(dem_status="failed", dem_error=f"exit {proc.returncode}: {lines[-1]}",
                dem_wall_time_s=time.perf_counter() - t0)


def run_study(folder: str | Path, quick: bool = False, jobs: int | None = None,
              timeout_s: float = 300.0, dem: bool = True, dem_timeout_s: float = 120.0,
              log=None) -> Path:
    """Run every case into ``folder`` and write ``folder/stability.json``; returns its path.

    jobs: worker processes (default: the CPU count); timeout_s: per netmodel case (s);
    dem: run dem_check on the cases marked for it (needs YADE; a failure is recorded, not
    raised); dem_timeout_s: dem_check's per-YADE-run limit (s).
    """
    say = log or (lambda s: None)
    folder = Path(folder)
    (folder / "cases").mkdir(parents=True, exist_ok=True)
    cases = study_cases(quick)
    jobs = max(1, jobs or os.cpu_count() or 1)
    t0 = time.perf_counter()
    work = [(c.name, c.sets, str(folder / "cases" / f"{c.name}.h5"), timeout_s) for c in cases]
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(processes=min(jobs, len(work))) as pool:
        outcomes = {r["name"]: r for r in pool.imap_unordered(_run_case, work)}
    bad = [n for n, r in outcomes.items() if r["status"] != "finished"]
    say(f"stability study: {len(cases) - len(bad)}/{len(cases)} netmodel cases finished in "
        f"{time.perf_counter() - t0:.1f} s")
    records = []
    for c in cases:
        r = outcomes[c.name]
        rec = dict(name=c.name, group=c.group, description=c.description, model=c.model,
                   sets=list(c.sets), command=c.command(), status=r["status"],
                   error=r["error"], wall_time_s=r["wall_time_s"], warnings=r["warnings"],
                   result=f"cases/{c.name}.h5" if r["status"] == "finished" else None,
                   info=c.info, dem_status="", dem_error="", dem_command="", dem_result=None)
        if c.dem:
            rec["dem_command"] = (f"python -m dem_check run {shlex.quote(c.name + '.h5')} "
                                  f"--out {shlex.quote(c.name + '_dem.h5')} --kind lattice")
        records.append(rec)
    if dem:
        todo = [(rec, folder / rec["result"], folder / "cases" / f"{rec['name']}_dem.h5")
                for rec, c in zip(records, cases) if c.dem and rec["result"]]
        t1 = time.perf_counter()
        with ThreadPoolExecutor(max_workers=jobs) as ex:
            futures = [(rec, out, ex.submit(_run_dem, res, out, dem_timeout_s))
                       for rec, res, out in todo]
            for rec, out, fut in futures:
                rec.update(fut.result())
                if rec["dem_status"] == "ok":
                    rec["dem_result"] = f"cases/{out.name}"
        say(f"stability study: {sum(r['dem_status'] == 'ok' for r, _, _ in todo)}/{len(todo)} "
            f"DEM runs written in {time.perf_counter() - t1:.1f} s")
    import netmodel
    manifest = dict(format=STABILITY_FORMAT, quick=bool(quick),
                    created=datetime.datetime.now(datetime.timezone.utc)
                    .isoformat(timespec="seconds"),
                    netmodel_version=getattr(netmodel, "__version__", "unknown"),
                    jobs=jobs, timeout_s=timeout_s, dem=bool(dem),
                    wall_time_s=time.perf_counter() - t0, cases=records)
    path = folder / "stability.json"
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(manifest, indent=1), encoding="utf-8")
    os.replace(tmp, path)
    return path
