"""netmodel's mechanics solvers against YADE: displacements, overlaps, throat apertures.

For one medium and one load (:mod:`dem_check.scenes`) a :class:`Case` holds

* the DEM equilibria (:func:`dem_equilibrium`): ``"lattice"`` (the spec §1 packing) and/or
  ``"chains"`` (every row and column alone, the decoupled kinematics);
* every netmodel solver of :data:`SOLVERS` started from the pre-stressed state and given the
  whole load in one ``solve`` (what ``run.mode = "mechanics"`` does), with its run time;
* the errors of each solver against each DEM equilibrium (:func:`field_errors`).

Error measures (all dimensionless):

* ``displacement_max`` / ``_rms``: max / RMS over particles of |u - u_DEM| (vector norm),
  divided by the largest DEM displacement max |u_DEM|;
* ``overlap_max`` / ``_rms``: over all lattice contacts of |h - h_DEM|, divided by the same
  max |u_DEM|;
* ``aperture_eq7_*``: netmodel's Eq. 7 increment (``eq7_increment(h0, h - h0)``) against
  the throat radius change the DEM positions give, r_geo(h_DEM) - r_geo(h0), divided by the
  largest DEM change max |dr_DEM|; ``aperture_exact_*``: the same with netmodel's exact
  change r_geo(h) - r_geo(h0).

Separating the error sources: against ``"chains"`` the kinematics are identical, so
``chain_exact`` must agree to the DEM tolerance and ``paper`` shows the Taylor linearisation
alone; against ``"lattice"`` ``newton_2d`` must agree (where the lattice is stable) and
``chain_exact`` shows the kinematic error alone.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from netmodel.mechanics import ChainIndeterminacy, chain_indeterminacy

from . import theory
from .runner import DemResult, DemSettings, reachable_tolerance, run_dem
from .scenes import Load, Medium, dem_problems

__all__ = [
    "SOLVERS", "SOLVER_NAMES", "ERROR_NAMES", "YADE_TOLERANCES", "SolverRun", "DemEquilibrium",
    "Case", "YadeCurve", "run_solver", "run_solvers", "dem_equilibrium", "run_attrs",
    "field_errors", "dem_scales", "eq7_on_dem", "throat_radius_change", "yade_tolerance_curve",
    "stability_info", "run_case",
]

#: result name -> (netmodel model, options)
SOLVERS = {
    "paper_s1": ("paper", {"substeps": 1}),
    "paper_s4": ("paper", {"substeps": 4}),
    "paper_s16": ("paper", {"substeps": 16}),
    "chain_exact": ("chain_exact", {}),
    "newton_2d": ("newton_2d", {}),
}
SOLVER_NAMES = tuple(SOLVERS)

ERROR_NAMES = tuple(f"{q}_{m}" for q in ("displacement", "overlap", "aperture_eq7",
                                         "aperture_exact") for m in ("max", "rms"))

#: convergence tolerances of YADE's own error-against-time curve
YADE_TOLERANCES = tuple(10.0 ** -k for k in range(3, 13))


# ------------------------------------------------------------------ netmodel side
@dataclass
class SolverRun:
    """One netmodel solve from the pre-stressed state (SI units).

    displacement (ny+1, nx+1, 2) m; overlap_horizontal (ny+1, nx) m; overlap_vertical
    (ny, nx+1) m; wall_time_s: median over ``repeats`` timed calls of
    ``make_solver(...).solve(pressure)`` (s); the rest copied from the MechanicsResult.
    """

    name: str
    model: str
    options: dict
    displacement: np.ndarray
    overlap_horizontal: np.ndarray
    overlap_vertical: np.ndarray
    wall_time_s: float
    repeats: int
    converged: bool
    stable: bool
    residual: float
    open_contacts: int
    fallbacks: int
    max_displacement_over_R: float
    min_tangent_eigenvalue_over_K: float
    energy: float = float("nan")
    branches: int = 0
    other_branch_energy: float = float("nan")
    branch_switched: bool = False

    def attrs(self) -> dict:
        out = dict(model=self.model, wall_time_s=self.wall_time_s, repeats=self.repeats,
                   converged=self.converged, stable=self.stable, residual=self.residual,
                   open_contacts=self.open_contacts, fallbacks=self.fallbacks,
                   max_displacement_over_R=self.max_displacement_over_R,
                   min_tangent_eigenvalue_over_K=self.min_tangent_eigenvalue_over_K,
                   energy=self.energy, branches=self.branches,
                   other_branch_energy=self.other_branch_energy,
                   branch_switched=self.branch_switched)
        out.update({f"option_{k}": v for k, v in self.options.items()})
        return out


def run_solver(lattice, pressure: np.ndarray, name: str, min_time_s: float = 0.2,
               max_repeats: int = 15) -> SolverRun:
    """Solve with one of :data:`SOLVERS`; time it (one warm-up, then >= 3 timed calls, until
    ``min_time_s`` or ``max_repeats``; the median is reported)."""
    from netmodel.mechanics import make_solver

    model, options = SOLVERS[name]
    res = make_solver(model, lattice, **options).solve(pressure)  # warm-up (caches)
    times = []
    while len(times) < 3 or (sum(times) < min_time_s and len(times) < max_repeats):
        t0 = time.perf_counter()
        res = make_solver(model, lattice, **options).solve(pressure)
        times.append(time.perf_counter() - t0)
    return SolverRun(
        name=name, model=model, options=dict(options),
        displacement=np.array(res.displacement), overlap_horizontal=np.array(res.overlap_horizontal),
        overlap_vertical=np.array(res.overlap_vertical), wall_time_s=float(np.median(times)),
        repeats=len(times), converged=bool(res.converged), stable=bool(res.stable),
        residual=float(res.residual), open_contacts=int(res.open_contacts),
        fallbacks=int(res.fallbacks), max_displacement_over_R=float(res.max_displacement_over_R),
        min_tangent_eigenvalue_over_K=float(res.min_tangent_eigenvalue_over_K),
        energy=float(res.energy), branches=int(res.branches),
        other_branch_energy=float(res.other_branch_energy),
        branch_switched=bool(res.branch_switched))


def run_solvers(lattice, pressure, names=SOLVER_NAMES, **timing) -> dict[str, SolverRun]:
    """:func:`run_solver` for every name, in order."""
    return {name: run_solver(lattice, pressure, name, **timing) for name in names}


# ---------------------------------------------------------------------- DEM side
@dataclass
class DemEquilibrium:
    """The DEM equilibrium of one scene kind, assembled on the full particle grid.

    kind: "lattice" or "chains". displacement (ny+1, nx+1, 2) m (for chains: x from the
    x-chains, y from the y-chains); overlap_horizontal (ny+1, nx) m (chains: x-chains);
    overlap_vertical (ny, nx+1) m (chains: y-chains). runs: the YADE runs ("lattice", or
    "chain_x" and "chain_y"). status: "converged" only if every run converged, else the
    first other status (buckled, not_converged). tolerance: the requested residual
    tolerance; each run's used tolerance is in ``tolerances`` (raised above the round-off
    floor where needed, :func:`dem_check.runner.reachable_tolerance`).
    """

    kind: str
    displacement: np.ndarray
    overlap_horizontal: np.ndarray
    overlap_vertical: np.ndarray
    runs: dict
    tolerance: float
    tolerances: dict

    @property
    def status(self) -> str:
        for r in self.runs.values():
            if r.status != "converged":
                return r.status
        return "converged"

    @property
    def converged(self) -> bool:
        return self.status == "converged"

    @property
    def message(self) -> str:
        return "; ".join(f"{k}: {r.message}" for k, r in self.runs.items())

    @property
    def max_displacement(self) -> float:
        """max |u_DEM| over particles (m)."""
        return float(np.max(np.linalg.norm(self.displacement, axis=-1)))

    def attrs(self) -> dict:
        runs = list(self.runs.values())
        return dict(kind=self.kind, status=self.status, message=self.message,
                    tolerance=self.tolerance,
                    residual=max(r.residual for r in runs),
                    residual_hertz=max(r.residual_hertz for r in runs),
                    steps=sum(r.steps for r in runs),
                    wall_time_s=sum(r.wall_time for r in runs),
                    total_time_s=sum(r.total_time for r in runs),
                    max_disp_over_R=max(r.max_disp_over_R for r in runs),
                    n_contacts=sum(r.n_contacts for r in runs),
                    n_extra_contacts=sum(len(r.extra_contacts) for r in runs),
                    n_missing_contacts=sum(len(r.missing_contacts) for r in runs),
                    yade_version=runs[0].yade_version, precision=runs[0].precision,
                    buckling_criterion=next((r.buckling_criterion for r in runs
                                             if r.buckling_criterion), ""),
                    perturbation_growth=float(np.nanmax([r.perturbation_growth for r in runs]))
                    if any(np.isfinite(r.perturbation_growth) for r in runs) else float("nan"),
                    ramp_stages=max(r.ramp_stages for r in runs))


def run_attrs(run: DemResult, tolerance: float) -> dict:
    """HDF5 attributes of one YADE run."""
    return dict(status=run.status, message=run.message, tolerance=tolerance,
                residual=run.residual, residual_hertz=run.residual_hertz, steps=run.steps,
                wall_time_s=run.wall_time, total_time_s=run.total_time,
                setup_time_s=run.setup_time, dt=run.dt, max_disp_over_R=run.max_disp_over_R,
                n_contacts=run.n_contacts, n_extra_contacts=len(run.extra_contacts),
                n_missing_contacts=len(run.missing_contacts), n_bodies=run.problem.n_bodies,
                buckling_criterion=run.buckling_criterion,
                perturbation_growth=run.perturbation_growth, ramp_stages=run.ramp_stages)


def dem_equilibrium(medium: Medium, forces: np.ndarray, kind: str, tolerance: float = 1e-12,
                    timeout_s: float = 300.0, settings: DemSettings | None = None,
                    record_tolerances=(), max_steps: int = 2_000_000) -> DemEquilibrium:
    """Run YADE for one scene kind; never raises for buckled / unconverged runs (see status).

    forces: (ny+1, nx+1, 2) N. tolerance: residual tolerance (raised to 4x the round-off
    floor where below it). timeout_s: hard limit of each YADE subprocess (s).
    Raises YadeMissing, DemCrashed, DemTimeout (hard timeout: no result at all).
    """
    problems = dem_problems(medium, forces, kind)
    runs, used = {}, {}
    for name, problem in problems.items():
        tol = reachable_tolerance(problem, tolerance)
        used[name] = tol
        record = [t for t in record_tolerances if t >= tol]
        runs[name] = run_dem(problem, tolerance=tol, timeout_s=timeout_s, max_steps=max_steps,
                             settings=settings, check=False, record_tolerances=record)
    if kind == "lattice":
        r = runs["lattice"]
        u, hh, hv = r.displacement, r.overlap_horizontal, r.overlap_vertical
    else:
        rx, ry = runs["chain_x"], runs["chain_y"]
        u = np.zeros_like(rx.displacement)
        u[..., 0] = rx.displacement[..., 0]
        u[..., 1] = ry.displacement[..., 1]
        hh, hv = rx.overlap_horizontal, ry.overlap_vertical
    return DemEquilibrium(kind=kind, displacement=u, overlap_horizontal=hh, overlap_vertical=hv,
                          runs=runs, tolerance=tolerance, tolerances=used)


# ----------------------------------------------------------------------- metrics
def throat_radius_change(overlap_horizontal, overlap_vertical, medium: Medium,
                         mode: str = "dem"):
    """Throat radius changes (m) from the pre-stressed state: (vertical (ny, nx),
    horizontal (ny, nx-1)).

    mode "dem": r_geo(h) - r_geo(h0) with this package's own window geometry
    (:func:`dem_check.theory.window_radius`); "eq7": netmodel's ``eq7_increment(h0, h - h0)``;
    "exact": netmodel's ``window_radius(h) - window_radius(h0)``.
    """
    hv, hh = theory.throat_overlaps(overlap_horizontal, overlap_vertical)
    a, R, h0 = medium.a, medium.R, medium.h0
    if mode == "dem":
        f = lambda h: theory.window_radius_change(h0, h, a)  # noqa: E731
    elif mode == "eq7":
        from netmodel.mechanics import eq7_increment
        f = lambda h: eq7_increment(np.full_like(h, h0), h - h0, a)  # noqa: E731
    elif mode == "exact":
        from netmodel.mechanics import window_radius
        f = lambda h: window_radius(h, a, R) - window_radius(h0, a, R)  # noqa: E731
    else:
        raise ValueError(f"mode {mode!r} must be 'dem', 'eq7' or 'exact'")
    return f(np.asarray(hv, float)), f(np.asarray(hh, float))


def _max_rms(diff: np.ndarray, scale: float) -> tuple[float, float]:
    if diff.size == 0 or not scale > 0:
        return float("nan"), float("nan")
    return (float(np.max(diff)) / scale, float(np.sqrt(np.mean(diff ** 2))) / scale)


def field_errors(displacement, overlap_horizontal, overlap_vertical, ref: DemEquilibrium,
                 medium: Medium, undetermined=None) -> dict:
    """Errors of one model state against a DEM equilibrium (names :data:`ERROR_NAMES`).

    All NaN when the DEM did not converge (its state is then no reference).
    undetermined: a :class:`netmodel.mechanics.ChainIndeterminacy` of the load, for a
    comparison with the isolated-chain DEM, whose equilibrium is not unique there. Its
    floating particles' displacement components count as zero error, and the model's tied
    open bonds take the DEM's overlaps where the DEM has them open too (both splits of the
    gap are equilibria of the same chains with the same energy); the errors then measure
    only what the chain equations determine, and a different equilibrium still shows (a
    tied bond the DEM holds closed keeps its difference, and so do the particles beyond
    the floating segment, which carry the sum of the tied overlaps).
    """
    if not ref.converged:
        return {k: float("nan") for k in ERROR_NAMES}
    hh = np.asarray(overlap_horizontal, dtype=float)
    hv = np.asarray(overlap_vertical, dtype=float)
    u_diff = np.asarray(displacement, dtype=float) - ref.displacement
    if undetermined is not None:
        u_diff = np.where(undetermined.displacement, 0.0, u_diff)
        hh = np.where(undetermined.overlap_horizontal & (ref.overlap_horizontal <= 0.0),
                      ref.overlap_horizontal, hh)
        hv = np.where(undetermined.overlap_vertical & (ref.overlap_vertical <= 0.0),
                      ref.overlap_vertical, hv)
    out = {}
    scale = ref.max_displacement
    du = np.linalg.norm(u_diff, axis=-1).ravel()
    out["displacement_max"], out["displacement_rms"] = _max_rms(du, scale)
    dh = np.concatenate([np.abs(hh - ref.overlap_horizontal).ravel(),
                         np.abs(hv - ref.overlap_vertical).ravel()])
    out["overlap_max"], out["overlap_rms"] = _max_rms(dh, scale)
    dem_v, dem_h = throat_radius_change(ref.overlap_horizontal, ref.overlap_vertical, medium)
    dr_scale = float(np.max(np.abs(np.concatenate([dem_v.ravel(), dem_h.ravel()]))))
    for mode in ("eq7", "exact"):
        mv, mh = throat_radius_change(hh, hv, medium, mode)
        diff = np.abs(np.concatenate([(mv - dem_v).ravel(), (mh - dem_h).ravel()]))
        out[f"aperture_{mode}_max"], out[f"aperture_{mode}_rms"] = _max_rms(diff, dr_scale)
    return out


def dem_scales(ref: DemEquilibrium, medium: Medium) -> dict:
    """The DEM scales the errors are divided by (m): max |u|, max |h - h0|, max |dr|."""
    dem_v, dem_h = throat_radius_change(ref.overlap_horizontal, ref.overlap_vertical, medium)
    h = np.concatenate([ref.overlap_horizontal.ravel(), ref.overlap_vertical.ravel()])
    return dict(max_displacement=ref.max_displacement,
                max_overlap_change=float(np.max(np.abs(h - medium.h0))),
                max_aperture_change=float(np.max(np.abs(np.concatenate([dem_v.ravel(),
                                                                        dem_h.ravel()])))))


def dem_in_model(ref: DemEquilibrium, medium: Medium, forces: np.ndarray) -> dict:
    """The converged lattice DEM state seen through netmodel's 2-D lattice equations.

    energy: potential energy Pi = sum W(h) - F . u at the DEM displacement (J,
    :func:`netmodel.mechanics.newton2d.potential_energy`), comparable with newton_2d's;
    model_residual: netmodel's force residual there / f(h0) (small: the DEM state is an
    equilibrium of the model); model_min_eigenvalue_over_K: smallest eigenvalue of the
    model's tangent there / K(h0) (> 0: a stable equilibrium of the model). Empty unless
    the lattice DEM converged.
    """
    if ref.kind != "lattice" or not ref.converged:
        return {}
    from netmodel.mechanics.newton2d import (force_residual, min_eigenvalue, potential_energy,
                                             tangent_matrix)
    lattice = medium.lattice()
    u = ref.displacement
    r = force_residual(lattice, u, forces)[lattice.free_dof_mask]
    return dict(energy=potential_energy(lattice, u, forces),
                model_residual=float(np.max(np.abs(r), initial=0.0))
                / lattice.initial_contact_force,
                model_min_eigenvalue_over_K=min_eigenvalue(tangent_matrix(lattice, u))
                / lattice.initial_contact_stiffness)


def kinematic_check(run_displacement, chain_exact_displacement, ref: DemEquilibrium,
                    medium: Medium) -> dict:
    """A chain-model state against the lattice DEM, in the norm of the kinematic bound.

    dem_check.theory: to first order in the load, with every contact closed, the lattice
    equilibrium is u_L = u_c + delta with ||delta||_2 <= a_max ||u_c||_2 (u_c the exact
    chain equilibrium, a_max = rho t_max / (d_1 - rho t_max) the worst modal amplification
    of the transverse stiffness the chains omit). A chain-model state u_s = u_c + tau (tau
    its own linearisation or path error, measured against chain_exact) is then within
    ||tau|| + a_max ||u_c|| of u_L. Returns lattice_displacement_l2 =
    ||u_s - u_L||_2 / ||u_c||_2 and lattice_kinematic_bound = a_max + ||tau||_2 / ||u_c||_2
    (dimensionless); NaN where the DEM did not converge, u_c = 0, or the pre-stressed lattice
    is unstable (then a_max is no bound).
    """
    nan = dict(lattice_displacement_l2=float("nan"), lattice_kinematic_bound=float("nan"))
    if ref.kind != "lattice" or not ref.converged:
        return nan
    norm_c = float(np.linalg.norm(chain_exact_displacement))
    a_max = theory.kinematic_amplification_max(medium.nx, medium.ny, medium.eps0)
    if not (norm_c > 0 and np.isfinite(a_max) and a_max > 0):
        return nan
    u = np.asarray(run_displacement)
    return dict(lattice_displacement_l2=float(np.linalg.norm(u - ref.displacement)) / norm_c,
                lattice_kinematic_bound=a_max + float(np.linalg.norm(
                    u - chain_exact_displacement)) / norm_c)


def eq7_on_dem(ref: DemEquilibrium, medium: Medium) -> dict:
    """Eq. 7 applied to the DEM overlaps against the DEM's exact r_geo change (m).

    Returns max |error| and the largest Taylor bound r''max dh^2 / 2 over throats, the
    worst ratio error / upper bound (<= 1 by Taylor's theorem) and the smallest ratio
    error / lower bound (>= 1), over throats with |dh| > 1e-6 a. Only the linearisation of
    r_geo is measured here.
    """
    from netmodel.mechanics import eq7_increment

    hv, hh = theory.throat_overlaps(ref.overlap_horizontal, ref.overlap_vertical)
    h = np.concatenate([np.ravel(hv), np.ravel(hh)])
    exact = theory.window_radius_change(medium.h0, h, medium.a)
    eq7 = eq7_increment(np.full_like(h, medium.h0), h - medium.h0, medium.a)
    err = exact - eq7
    lower, upper = theory.eq7_remainder_bounds(medium.h0, h, medium.a)
    # The remainder ~ r'' dh^2 / 2 is the difference of two numbers ~ r' dh known to
    # ~eps: its relative rounding is ~ 4 eps r' / (r'' dh) ~ 1e-21 m / dh. Ratios are taken
    # where |dh| > 1e-6 a (rounding < 1e-9 relative).
    moving = np.abs(h - medium.h0) > 1e-6 * medium.a
    return dict(error_max=float(np.max(np.abs(err))), bound_max=float(np.max(upper)),
                worst_ratio_to_upper=float(np.max(err[moving] / upper[moving]))
                if moving.any() else float("nan"),
                worst_ratio_to_lower=float(np.min(err[moving] / lower[moving]))
                if moving.any() else float("nan"))


@dataclass
class YadeCurve:
    """YADE's error against its own tightest converged state, per convergence tolerance.

    tolerance (k,); steps (k,); stepping_time_s (k,): s of stepping until the tolerance was
    first met; run_time_s (k,): stepping_time_s plus the run's fixed cost (interpreter, YADE
    import, scene set-up, output) = what a separate run stopped there would take;
    displacement_error_max / _rms (k,): against the final state, relative to its max |u|;
    error_vs_newton_2d_max (k,): against netmodel's newton_2d (NaN without it).
    """

    tolerance: np.ndarray
    steps: np.ndarray
    stepping_time_s: np.ndarray
    run_time_s: np.ndarray
    residual: np.ndarray
    displacement_error_max: np.ndarray
    displacement_error_rms: np.ndarray
    error_vs_newton_2d_max: np.ndarray
    reference_tolerance: float


def yade_tolerance_curve(ref: DemEquilibrium, newton: SolverRun | None = None) -> YadeCurve | None:
    """The curve from the checkpoints of a converged lattice run (None otherwise)."""
    if ref.kind != "lattice" or not ref.converged:
        return None
    run = ref.runs["lattice"]
    final = run.displacement
    scale = float(np.max(np.linalg.norm(final, axis=-1)))
    # fixed cost of a run: everything but the stepping to convergence (and the stability
    # kick after it, which a run stopped at a checkpoint's tolerance would also make)
    fixed = run.total_time - run.wall_time - (run.perturbation_time
                                              if np.isfinite(run.perturbation_time) else 0.0)
    rows = []
    for c in run.checkpoints:
        d = np.linalg.norm(c.displacement - final, axis=-1)
        if newton is not None and newton.converged and newton.stable:
            dn = float(np.max(np.linalg.norm(c.displacement - newton.displacement, axis=-1)))
        else:
            dn = float("nan")
        rows.append((c.tolerance, c.steps, c.stepping_time, fixed + c.stepping_time,
                     c.residual, float(np.max(d)) / scale,
                     float(np.sqrt(np.mean(d ** 2))) / scale, dn / scale))
    cols = list(zip(*rows)) if rows else [()] * 8
    arr = [np.array(c, dtype=float) for c in cols]
    return YadeCurve(tolerance=arr[0], steps=arr[1].astype(np.int64), stepping_time_s=arr[2],
                     run_time_s=arr[3], residual=arr[4], displacement_error_max=arr[5],
                     displacement_error_rms=arr[6], error_vs_newton_2d_max=arr[7],
                     reference_tolerance=ref.tolerances["lattice"])


# -------------------------------------------------------------------------- cases
@dataclass
class Case:
    """One medium + load, its DEM equilibria, netmodel's solvers and all errors.

    errors[solver][kind]: :func:`field_errors` against ``dem[kind]``. undetermined: what
    the chain equations leave free under this load (set when the chain DEM ran; the
    ``chains`` errors exclude it). stored: a state read
    from a netmodel result file, compared like a solver under the name ``"stored"``. stability: the
    pre-stressed eigenvalue (netmodel and closed form), rho and a_max.
    """

    name: str
    medium: Medium
    load: Load
    forces: np.ndarray
    dem: dict
    solvers: dict
    errors: dict
    stability: dict
    yade_curve: YadeCurve | None = None
    eq7_dem: dict = field(default_factory=dict)
    scales: dict = field(default_factory=dict)
    stored: dict | None = None
    wall_time_s: float = 0.0
    dem_model: dict = field(default_factory=dict)
    kinematic: dict = field(default_factory=dict)
    undetermined: ChainIndeterminacy | None = None


def stability_info(medium: Medium) -> dict:
    """Pre-stressed stability of the medium's lattice: netmodel's eigenvalue and theory."""
    from netmodel.mechanics import tangent_min_eigenvalue_over_K

    lam = float(tangent_min_eigenvalue_over_K(medium.lattice()))
    return dict(min_eigenvalue_over_K=lam,
                min_eigenvalue_over_K_closed_form=theory.min_eigenvalue_over_K(
                    medium.nx, medium.ny, medium.eps0),
                stable=bool(lam > 0), geometric_ratio=theory.geometric_ratio(medium.eps0),
                kinematic_amplification_max=theory.kinematic_amplification_max(
                    medium.nx, medium.ny, medium.eps0))


def run_case(name: str, medium: Medium, load: Load, kinds=("lattice", "chains"),
             solvers=SOLVER_NAMES, tolerance: float = 1e-12, timeout_s: float = 300.0,
             yade_tolerances=YADE_TOLERANCES, settings: DemSettings | None = None,
             stored: dict | None = None, log=None) -> Case:
    """Everything for one load: DEM of each kind, netmodel solvers, errors, YADE's curve.

    yade_tolerances: checkpoints recorded in the lattice run (its tolerance curve).
    log: optional callable(str) for progress lines.
    """
    t0 = time.monotonic()
    lattice = medium.lattice()
    forces = lattice.pressure_forces(load.pressure)
    dem = {}
    for kind in kinds:
        rec = yade_tolerances if kind == "lattice" else ()
        dem[kind] = dem_equilibrium(medium, forces, kind, tolerance=tolerance,
                                    timeout_s=timeout_s, settings=settings,
                                    record_tolerances=rec)
        if log:
            a = dem[kind].attrs()
            log(f"  {name}: DEM {kind} {a['status']} in {a['total_time_s']:.1f} s "
                f"({a['steps']} steps, residual {a['residual']:.1e}, max|u|/R "
                f"{a['max_disp_over_R']:.3g})")
    runs = run_solvers(lattice, load.pressure, solvers)
    # the isolated-chain DEM is compared on what the chain equations determine
    undetermined = chain_indeterminacy(lattice, load.pressure) if "chains" in dem else None
    free = {k: undetermined if k == "chains" else None for k in dem}
    errors = {s: {k: field_errors(r.displacement, r.overlap_horizontal, r.overlap_vertical,
                                  dem[k], medium, free[k]) for k in dem}
              for s, r in runs.items()}
    if stored is not None and "displacement" in stored:
        errors["stored"] = {k: field_errors(stored["displacement"],
                                            stored["overlap_horizontal"],
                                            stored["overlap_vertical"], dem[k], medium, free[k])
                            for k in dem}
    curve = None
    if "lattice" in dem:
        curve = yade_tolerance_curve(dem["lattice"], runs.get("newton_2d"))
    eq7 = {k: eq7_on_dem(d, medium) for k, d in dem.items() if d.converged}
    scales = {k: dem_scales(d, medium) for k, d in dem.items()}
    dem_model = {k: dem_in_model(d, medium, forces) for k, d in dem.items()}
    kinematic = {}
    if "lattice" in dem and "chain_exact" in runs:
        u_c = runs["chain_exact"].displacement
        for s, r in runs.items():
            if r.model != "newton_2d":
                kinematic[s] = kinematic_check(r.displacement, u_c, dem["lattice"], medium)
        if (stored is not None and "displacement" in stored
                and stored.get("model") in ("paper", "chain_exact")):
            kinematic["stored"] = kinematic_check(stored["displacement"], u_c, dem["lattice"],
                                                  medium)
    return Case(name=name, medium=medium, load=load, forces=forces, dem=dem, solvers=runs,
                errors=errors, stability=stability_info(medium), yade_curve=curve,
                eq7_dem=eq7, scales=scales, stored=stored, wall_time_s=time.monotonic() - t0,
                dem_model=dem_model, kinematic=kinematic, undetermined=undetermined)
