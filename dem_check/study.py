"""The cross-check study: stability map, DEM confirmations, error against run time.

:func:`run_study` runs a :class:`StudyConfig` (:data:`DEFAULT` or :data:`QUICK`) and
:func:`write_study` saves it (layout: :mod:`dem_check.results`).

1. Stability map: netmodel's ``tangent_min_eigenvalue_over_K`` of n x n lattices in the
   pre-stressed state over (n, eps0), next to the closed form of :mod:`dem_check.theory`.
2. DEM confirmations: at chosen (n, eps0) points YADE gets a small finger load
   (``confirm_scale`` x 2 gamma / r_bar); a point is confirmed when the DEM converges where
   the eigenvalue is positive and buckles (leaves the lattice) where it is negative.
3. Cases: synthetic loads (finger, random at the full capillary pressure 2 gamma / r_bar) and
   real snapshots of netmodel drying runs (``python -m netmodel run`` with
   mechanics.model = paper, in a temporary folder) at breakthrough, or just before it where
   the breakthrough pressures are all zero (:data:`DRYING_SNAPSHOTS`). For each: DEM lattice and chains,
   every netmodel solver with its run time, the errors, and YADE's own tolerance curve.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field

import numpy as np

from . import theory
from .compare import dem_equilibrium, run_case, run_solver
from .errors import InputError
from .results import STUDY_FORMAT, atomic_h5, common_attrs, string_array, write_case
from .scenes import Medium, load_source, synthetic_load

__all__ = ["StudyConfig", "DEFAULT", "QUICK", "Study", "run_study", "write_study",
           "drying_snapshot"]

A = 1e-6  # m, the paper's half lattice spacing (2a = 2e-6 m), R = a
E = 1e8   # Pa


@dataclass(frozen=True)
class StudyConfig:
    """What a study computes.

    stability_n, stability_eps0: the eigenvalue map axes. dem_points: (n, eps0) DEM
    confirmations. synthetic: (load, n, eps0) cases. drying: (n, lambda, eps0, seed) drying
    runs whose breakthrough snapshot is a case. tolerance: DEM residual tolerance.
    timeout_s: per YADE run (s). confirm_scale: confirmation load / (2 gamma / r_bar).
    """

    stability_n: tuple
    stability_eps0: tuple
    dem_points: tuple
    synthetic: tuple
    drying: tuple
    tolerance: float = 1e-12
    timeout_s: float = 300.0
    confirm_scale: float = 0.03
    quick: bool = False


DEFAULT = StudyConfig(
    stability_n=(4, 6, 8, 10, 12, 14, 16, 20, 24, 28, 32, 40, 50, 64, 80, 100),
    stability_eps0=(0.001, 0.002, 0.005, 0.01, 0.02, 0.05),
    dem_points=((8, 0.05), (12, 0.05), (16, 0.01), (24, 0.01), (24, 0.005), (32, 0.005)),
    synthetic=(("finger", 8, 0.05), ("finger", 8, 0.02), ("finger", 12, 0.02),
               ("finger", 16, 0.01), ("finger", 20, 0.005),
               ("random", 8, 0.05), ("random", 8, 0.02), ("random", 16, 0.01)),
    drying=((8, 0.1, 0.05, 0), (8, 0.01, 0.05, 0), (8, 0.1, 0.02, 0), (12, 0.1, 0.02, 0),
            (16, 0.1, 0.01, 0), (16, 0.01, 0.01, 0), (20, 0.1, 0.005, 0),
            (20, 0.01, 0.005, 0)),
)

QUICK = StudyConfig(
    stability_n=(4, 8, 12, 16, 20, 24),
    stability_eps0=(0.01, 0.05),
    dem_points=((8, 0.05), (12, 0.05)),
    synthetic=(("finger", 8, 0.05), ("random", 8, 0.02)),
    drying=((8, 0.1, 0.05, 0),),
    quick=True,
)


@dataclass
class Study:
    config: StudyConfig
    stability: dict
    confirmations: list
    cases: list
    case_origin: dict = field(default_factory=dict)
    wall_time_s: float = 0.0


def stability_map(ns, eps0s) -> dict:
    """netmodel's pre-stressed eigenvalue / K over (eps0, n), with the closed form."""
    from netmodel.mechanics import Lattice, tangent_min_eigenvalue_over_K

    lam = np.empty((len(eps0s), len(ns)))
    closed = np.empty_like(lam)
    seconds = np.empty_like(lam)
    for i, e in enumerate(eps0s):
        for j, n in enumerate(ns):
            t0 = time.perf_counter()
            lam[i, j] = tangent_min_eigenvalue_over_K(Lattice(n, n, A, A, E, e))
            seconds[i, j] = time.perf_counter() - t0
            closed[i, j] = theory.min_eigenvalue_over_K(n, n, e)
    return dict(n=np.array(ns), eps0=np.array(eps0s), min_eigenvalue_over_K=lam,
                min_eigenvalue_over_K_closed_form=closed, eigenvalue_time_s=seconds,
                critical_n=np.array([theory.critical_size(e) for e in eps0s]),
                geometric_ratio=np.array([theory.geometric_ratio(e) for e in eps0s]))


def confirm_point(n: int, eps0: float, scale: float, tolerance: float,
                  timeout_s: float) -> dict:
    """DEM of one (n, eps0) point under a small finger load, against the eigenvalue sign."""
    medium = Medium(n, n, A, A, E, eps0)
    lattice = medium.lattice()
    load = synthetic_load(medium, "finger", scale=scale)
    from netmodel.mechanics import tangent_min_eigenvalue_over_K
    lam = float(tangent_min_eigenvalue_over_K(lattice))
    dem = dem_equilibrium(medium, lattice.pressure_forces(load.pressure), "lattice",
                          tolerance=tolerance, timeout_s=timeout_s)
    a = dem.attrs()
    predicted = "stable" if lam > 0 else "unstable"
    confirmed = (a["status"] == "converged") if lam > 0 else (a["status"] == "buckled")
    out = dict(n=n, eps0=eps0, min_eigenvalue_over_K=lam, predicted=predicted,
               pressure_liquid=load.attrs["pressure_liquid"], status=a["status"],
               message=a["message"], confirmed=bool(confirmed),
               max_disp_over_R=a["max_disp_over_R"], steps=a["steps"],
               wall_time_s=a["wall_time_s"], total_time_s=a["total_time_s"],
               residual=a["residual"], newton_2d_displacement_error_max=float("nan"))
    if dem.converged:
        newton = run_solver(lattice, load.pressure, "newton_2d", min_time_s=0.0)
        d = np.linalg.norm(newton.displacement - dem.displacement, axis=-1)
        out["newton_2d_displacement_error_max"] = float(d.max()) / dem.max_displacement
    return out


#: saturation snapshots requested from the drying runs (every 0.01): the load is the
#: breakthrough snapshot, or, where its pressures are all zero (flat menisci right after the
#: BT burst), the latest one before it, within 0.01 of S_BT.
DRYING_SNAPSHOTS = "[" + ", ".join(f"{k / 100:.2f}" for k in range(99, 0, -1)) + "]"


def drying_snapshot(n: int, lam: float, eps0: float, seed: int, folder: str,
                    timeout_s: float = 600.0):
    """Run netmodel's CLI to breakthrough (paper mechanics) and read its load snapshot.

    Returns the :class:`dem_check.scenes.Source` (scene, medium, load, stored mechanics).
    """
    out = os.path.join(folder, f"drying_{n}_{lam}_{eps0}_{seed}.h5")
    sets = [f"network.nx={n}", f"network.ny={n}", f"boundary_layer.rows={n}",
            f"disorder.lambda={lam}", f"disorder.seed={seed}", "mechanics.model=paper",
            f"grains.eps0={eps0}", f"output.snapshots={DRYING_SNAPSHOTS}"]
    cmd = [sys.executable, "-m", "netmodel", "run", "--out", out, "--overwrite"]
    for s in sets:
        cmd += ["--set", s]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s,
                              stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        raise InputError(f"netmodel drying run ({' '.join(sets)}) exceeded {timeout_s:g} s") from None
    if proc.returncode != 0 or not os.path.exists(out):
        last = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise InputError(f"netmodel drying run ({' '.join(sets)}) failed with exit code "
                         f"{proc.returncode}: {last}")
    return load_source(out)


def run_study(config: StudyConfig = DEFAULT, log=None) -> Study:
    """Run the whole study; ``log`` gets one progress line per step (or None)."""
    t0 = time.monotonic()
    say = log or (lambda s: None)
    say(f"stability map: {len(config.stability_n)} sizes x {len(config.stability_eps0)} eps0")
    stability = stability_map(config.stability_n, config.stability_eps0)
    confirmations = []
    for n, e in config.dem_points:
        c = confirm_point(n, e, config.confirm_scale, config.tolerance, config.timeout_s)
        confirmations.append(c)
        say(f"  DEM {n}x{n} eps0 {e}: eigenvalue {c['min_eigenvalue_over_K']:+.4f} "
            f"({c['predicted']}), DEM {c['status']} max|u|/R {c['max_disp_over_R']:.3g} "
            f"in {c['total_time_s']:.1f} s -> {'confirmed' if c['confirmed'] else 'NOT confirmed'}")
    cases, origin = [], {}
    for load, n, e in config.synthetic:
        medium = Medium(n, n, A, A, E, e)
        name = f"{load}_{n}x{n}_eps{e:g}"
        say(f"case {name}")
        cases.append(run_case(name, medium, synthetic_load(medium, load), tolerance=config.tolerance,
                              timeout_s=config.timeout_s, log=say))
        origin[name] = dict(origin="synthetic")
    with tempfile.TemporaryDirectory(prefix="dem_check_study_") as tmp:
        for n, lam, e, seed in config.drying:
            name = f"drying_{n}x{n}_lambda{lam:g}_eps{e:g}_seed{seed}"
            say(f"case {name}")
            src = drying_snapshot(n, lam, e, seed, tmp)
            cases.append(run_case(name, src.medium, src.load, tolerance=config.tolerance,
                                  timeout_s=config.timeout_s, stored=src.stored, log=say))
            origin[name] = dict(origin="drying_run", scene=src.scene_text, **{"lambda": lam},
                                seed=seed, drying_model=src.scene["mechanics"]["model"],
                                snapshot=src.load.attrs["snapshot"],
                                saturation=src.load.attrs["saturation"])
    return Study(config=config, stability=stability, confirmations=confirmations, cases=cases,
                 case_origin=origin, wall_time_s=time.monotonic() - t0)


def _error_table(cases) -> dict:
    rows = []
    for case in cases:
        for name, run in case.solvers.items():
            for kind in case.dem:
                e = case.errors[name][kind]
                rows.append((case.name, name, kind, e["displacement_max"],
                             e["displacement_rms"], run.wall_time_s))
        c = case.yade_curve
        if c is not None:
            for k in range(c.tolerance.size):
                rows.append((case.name, f"yade_tol_{c.tolerance[k]:.0e}", "yade_tightest",
                             c.displacement_error_max[k], c.displacement_error_rms[k],
                             c.run_time_s[k]))
    cols = list(zip(*rows)) if rows else [()] * 6
    return dict(case=string_array(cols[0]), method=string_array(cols[1]),
                reference=string_array(cols[2]),
                displacement_error_max=np.array(cols[3], dtype=float),
                displacement_error_rms=np.array(cols[4], dtype=float),
                time_s=np.array(cols[5], dtype=float))


def write_study(path, study: Study) -> None:
    """Write the study file (layout in :mod:`dem_check.results`), atomically."""
    yade_version = ""
    for case in study.cases:
        for dem in case.dem.values():
            yade_version = next(iter(dem.runs.values())).yade_version
    with atomic_h5(path) as h5:
        for k, v in common_attrs().items():
            h5.attrs[k] = v
        h5.attrs.update(dict(format=STUDY_FORMAT, quick=study.config.quick,
                             yade_version=yade_version, wall_time_s=study.wall_time_s,
                             cpu_count=os.cpu_count() or 0, tolerance=study.config.tolerance,
                             timeout_s=study.config.timeout_s))
        st = h5.create_group("stability")
        for k, v in study.stability.items():
            st.create_dataset(k, data=v)
        dem = st.create_group("dem")
        for j, c in enumerate(study.confirmations):
            g = dem.create_group(str(j))
            for k, v in c.items():
                g.attrs[k] = v
        cases = h5.create_group("cases")
        for case in study.cases:
            g = cases.create_group(case.name)
            write_case(g, case, {"lattice": "dem_lattice", "chains": "dem_chains"})
            g.attrs["name"] = case.name
            g.attrs["load"] = case.load.name
            g.attrs["wall_time_s"] = case.wall_time_s
            for k, v in study.case_origin.get(case.name, {}).items():
                g.attrs[k] = v
        t = h5.create_group("error_vs_time")
        for k, v in _error_table(study.cases).items():
            t.create_dataset(k, data=v)
