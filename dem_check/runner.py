"""Project-side API of the DEM cross-check: run YADE in a subprocess, return the equilibrium.

:func:`run_dem` writes the :class:`~dem_check.packing.DemProblem` to an .npz in a temporary
folder, runs ``/usr/bin/python3.11 dem_check/yade_worker.py in.npz out.npz PRECISION``
with a hard timeout, reads the result back and maps every failure to one exception of
:mod:`dem_check.errors`. YADE is never imported in this process.

Axes: the project uses x to the right and y DOWN in the plane; the YADE scene uses
X = x, Y = -y, Z = 0 (spheres in the plane Z = 0, blocked in Z). The conversion lives only
in :func:`to_yade_axes` / :func:`from_yade_axes`; everything returned is in project axes.
The scene handed to YADE is also shifted so that the packing's bounding box is centred on
the origin (:func:`scene_shift`): positions are then at most half the packing size, which
halves the round-off floor of the residual (see :func:`residual_floor`). Returned positions
are shifted back; displacements are computed from the shifted coordinates.
"""

from __future__ import annotations

import os
import signal
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import DemBuckled, DemCrashed, DemNotConverged, DemTimeout, YadeMissing
from .packing import DemProblem, hertz_residual, problem_overlaps

#: the system interpreter that can import YADE; the environment variable DEM_CHECK_PYTHON
#: (read at import) points elsewhere, e.g. to a YADE built for another Python.
DEFAULT_INTERPRETER = os.environ.get("DEM_CHECK_PYTHON", "/usr/bin/python3.11")
YADE_PY = "/usr/lib/x86_64-linux-gnu/yade-{precision}/py"
PRECISIONS = ("double", "longdouble", "float128", "mpfr150")
WORKER = Path(__file__).with_name("yade_worker.py")
INSTALL_HINT = "install it with: apt-get install -y --no-install-recommends yade"

# Convergence knobs (see DemSettings). The static answer does not depend on them.
# (DEFAULT_DAMPING, DEFAULT_DENSITY below.)
DEFAULT_DAMPING = 0.4
DEFAULT_DENSITY = 2600.0


@dataclass(frozen=True)
class DemSettings:
    """Numerical settings of a YADE run; none of them changes the static answer.

    Attributes:
        damping: NewtonIntegrator (Cundall, non-viscous) damping, 0..1.
        density: sphere density (kg/m^3). Only rescales time: with O.dt tied to
            PWaveTimeStep() the number of steps does not depend on it.
        dt_factor: O.dt = dt_factor * utils.PWaveTimeStep().
        buckle_threshold: the full-load equilibrium "left the lattice" (status buckled,
            criterion ``converged_off_lattice``) when a particle sits farther than this many
            radii from its initial position: the validity limit of the small-displacement
            lattice (netmodel's LARGE_DISPLACEMENT, 0.5).
        ramp_stages: the load is applied in this many equal increments, each brought to
            ``stage_tolerance`` before the next (quasi-static); 1 = all at once (the dynamic
            overshoot of a sudden load can then carry a stable packing past the threshold).
        stage_tolerance: residual at which an intermediate load stage counts as settled:
            at 1e-2 of the mean contact force the packing is near its equilibrium for that
            load, so the next stage starts from rest and any overshoot is that of one
            increment (1 / ramp_stages of the load), not of the whole load.
        runaway_threshold: stop as buckled (criterion ``runaway``) once a particle moved
            farther than this many radii while stepping: at 2 R it has left its site by a
            whole diameter and no lattice equilibrium is that far.
        perturbation: after convergence every free DOF is kicked by up to this many h0
            (uniform random, fixed seed) and the packing re-equilibrated. 1e-3 h0 changes
            contact forces by ~0.15 %, linear about the equilibrium, yet 1e6 x above the
            ~1e-10 h0 that a converged state is known to (residual 1e-12 f / lambda K).
            0 = no test.
        perturbation_tolerance: residual to which the kicked packing is re-equilibrated:
            enough to tell "came back" from "moved away" (at 1e-9 of the mean contact force it
            sits within ~1e-9 h0 / (1.5 lambda / K) of its equilibrium, below 1e-5 kicks for
            lambda >= 1e-4 K), at a fraction of the steps to 1e-12.
        perturbation_growth_limit: the kick "grew" when the packing ended farther than this
            many kicks from where it was: a stable equilibrium comes back to within the
            convergence noise (growth ~1e-6), an unstable one moves to another equilibrium
            O(h0) or more away (growth >= 1e3); 10 separates the two.
        chunk_steps: steps between two convergence checks.
        threads: OMP_NUM_THREADS of the worker (1 is fastest for these small scenes).
    """

    damping: float = DEFAULT_DAMPING
    density: float = DEFAULT_DENSITY
    dt_factor: float = 0.5
    buckle_threshold: float = 0.5
    ramp_stages: int = 10
    stage_tolerance: float = 1e-2
    runaway_threshold: float = 2.0
    perturbation: float = 1e-3
    perturbation_tolerance: float = 1e-9
    perturbation_growth_limit: float = 10.0
    chunk_steps: int = 100
    threads: int = 1

    def __post_init__(self):
        if not 0 <= self.damping < 1:
            raise ValueError(f"damping {self.damping} must be in [0, 1)")
        if not self.density > 0:
            raise ValueError(f"density {self.density} must be > 0 kg/m^3")
        if not 0 < self.dt_factor <= 1:
            raise ValueError(f"dt_factor {self.dt_factor} must be in (0, 1]")
        if not self.buckle_threshold > 0:
            raise ValueError(f"buckle_threshold {self.buckle_threshold} must be > 0 (radii)")
        if not (int(self.ramp_stages) == self.ramp_stages and self.ramp_stages >= 1):
            raise ValueError(f"ramp_stages {self.ramp_stages} must be an integer >= 1")
        if not 0 < self.stage_tolerance < 1:
            raise ValueError(f"stage_tolerance {self.stage_tolerance} must be in (0, 1)")
        if not self.runaway_threshold >= self.buckle_threshold:
            raise ValueError(f"runaway_threshold {self.runaway_threshold} must be >= "
                             f"buckle_threshold {self.buckle_threshold} (radii)")
        if not 0 <= self.perturbation < 1:
            raise ValueError(f"perturbation {self.perturbation} must be in [0, 1) (h0)")
        if not 0 < self.perturbation_tolerance < 1:
            raise ValueError(f"perturbation_tolerance {self.perturbation_tolerance} must be in "
                             f"(0, 1)")
        if not self.perturbation_growth_limit > 1:
            raise ValueError(f"perturbation_growth_limit {self.perturbation_growth_limit} "
                             f"must be > 1")
        if not (int(self.chunk_steps) == self.chunk_steps and self.chunk_steps >= 1):
            raise ValueError(f"chunk_steps {self.chunk_steps} must be an integer >= 1")
        if not (int(self.threads) == self.threads and self.threads >= 1):
            raise ValueError(f"threads {self.threads} must be an integer >= 1")


@dataclass
class DemResult:
    """DEM static equilibrium, project axes, SI units.

    Attributes:
        status: converged | not_converged | buckled.
        message: one line from the worker.
        buckling_criterion: for buckled: which test decided, ``converged_off_lattice``
            (the full-load equilibrium is more than buckle_threshold R off the lattice),
            ``runaway`` (a particle passed runaway_threshold R while stepping) or
            ``perturbation_grew`` (the equilibrium did not recover from a small kick);
            "" otherwise (see :class:`DemSettings`).
        perturbation_growth: how far the packing moved after the stability kick, in kicks
            (NaN when not tested). perturbation_time: s of stepping after the kick (not in
            wall_time, which ends at convergence; NaN when the state changed or untested).
            ramp_stages: load increments used.
        displacement: (ny+1, nx+1, 2) displacement from the initial state (m).
        overlap_horizontal: (ny+1, nx) overlaps of (I,J)-(I+1,J) (m); NaN for y-chains.
        overlap_vertical: (ny, nx+1) overlaps of (I,J)-(I,J+1) (m); NaN for x-chains.
        positions: (n, 2) final scene centres (m), body order of the problem.
        residual: YADE residual: max |net force| on free DOFs / mean contact force, from
            YADE's interaction forces at the last force evaluation.
        residual_hertz: the same measure recomputed here from the final positions with the
            model's Hertz law over the problem's neighbour pairs.
        steps: time steps run; wall_time: seconds of stepping in the worker;
        total_time: seconds of the whole subprocess (import, setup, stepping, output).
        max_disp_over_R: max |u| / R at the end.
        extra_contacts / missing_contacts: (k, 2) body-id pairs where YADE's contacts differ
            from the neighbour pairs overlapping at the final positions (empty if none).
        history: (k, 3) rows [step, residual, max|u|/R] at each convergence check.
        setup_time: seconds from the worker's start to the first step (YADE import, scene).
        checkpoints: one :class:`Checkpoint` per requested ``record_tolerances`` entry that
            the run reached, loosest first.
    """

    status: str
    message: str
    displacement: np.ndarray
    overlap_horizontal: np.ndarray
    overlap_vertical: np.ndarray
    positions: np.ndarray
    residual: float
    residual_hertz: float
    steps: int
    wall_time: float
    total_time: float
    dt: float
    max_disp_over_R: float
    n_contacts: int
    extra_contacts: np.ndarray
    missing_contacts: np.ndarray
    history: np.ndarray
    yade_version: str
    precision: str
    problem: DemProblem = field(repr=False)
    setup_time: float = float("nan")
    buckling_criterion: str = ""
    perturbation_growth: float = float("nan")
    perturbation_time: float = float("nan")
    ramp_stages: int = 1
    checkpoints: list = field(default_factory=list, repr=False)


@dataclass(frozen=True)
class Checkpoint:
    """The state of a run at the first convergence check with residual <= ``tolerance``.

    It is exactly what a run stopped at that tolerance would return (same steps, same
    chunking). displacement: (ny+1, nx+1, 2) m, project axes; steps; stepping_time: s of
    stepping since the first step; residual: the worker's residual there.
    """

    tolerance: float
    steps: int
    stepping_time: float
    residual: float
    displacement: np.ndarray


# ----------------------------------------------------------------------------- axes
def to_yade_axes(v: np.ndarray) -> np.ndarray:
    """Project (n, 2) [x, y-down] vectors -> YADE (n, 3) [X, Y-up, Z=0]."""
    v = np.asarray(v, dtype=float)
    return np.stack([v[:, 0], -v[:, 1], np.zeros(len(v))], axis=1)


def from_yade_axes(v: np.ndarray) -> np.ndarray:
    """YADE (n, 3) [X, Y-up, Z] vectors -> project (n, 2) [x, y-down] (Z dropped)."""
    v = np.asarray(v, dtype=float)
    return np.stack([v[:, 0], -v[:, 1]], axis=1)


def scene_shift(problem: DemProblem) -> np.ndarray:
    """(2,) offset (m) subtracted from every position before YADE sees it: the centre of
    the packing's bounding box, so the scene is centred on the origin."""
    p = problem.positions
    return 0.5 * (p.min(axis=0) + p.max(axis=0))


def residual_floor(problem: DemProblem) -> float:
    """Round-off floor of the worker's residual in double precision (dimensionless).

    A centre stored at |x| is known to eps |x| (eps = 2.2e-16); an overlap error d h moves
    a Hertz force by K d h = 1.5 (f / h) d h. With the largest free coordinate |x|max of the
    centred scene and the initial overlap h0 this gives 1.5 eps |x|max / h0 of the contact
    force per contact. Below a few times this value YADE can stall without converging
    (measured: 20 x 20 pores at eps0 0.005 stalled at 1.5e-12, this estimate 1.3e-12 before
    centring).
    """
    if problem.h0 <= 0:
        return 0.0
    p = np.abs(problem.positions - scene_shift(problem))
    free = ~problem.blocked
    xmax = float(np.max(np.where(free, p, 0.0), initial=0.0))
    return 1.5 * np.finfo(float).eps * xmax / problem.h0


def reachable_tolerance(problem: DemProblem, tolerance: float, margin: float = 4.0) -> float:
    """``tolerance`` raised to ``margin`` times :func:`residual_floor` where it is below."""
    return max(float(tolerance), margin * residual_floor(problem))


# ------------------------------------------------------------------------ availability
def yade_py_path(precision: str = "double") -> Path:
    """Folder of YADE's Python package for one precision build."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision {precision!r} must be one of {PRECISIONS}")
    return Path(YADE_PY.format(precision=precision))


def available_precisions() -> list[str]:
    """YADE precision builds installed on this machine (by their Python folders)."""
    return [p for p in PRECISIONS if (yade_py_path(p) / "yade" / "__init__.py").is_file()]


def yade_available(precision: str = "double", interpreter: str = DEFAULT_INTERPRETER) -> bool:
    """True if the system interpreter and YADE's module for ``precision`` are present.

    A file check only (fast); a broken installation still surfaces as YadeMissing from
    :func:`run_dem`.
    """
    return _missing_reason(precision, interpreter) is None


def require_yade(precision: str = "double", interpreter: str | None = None) -> None:
    """Raise :class:`YadeMissing` (one line with the install hint) unless YADE can run."""
    reason = _missing_reason(precision, interpreter or DEFAULT_INTERPRETER)
    if reason:
        raise YadeMissing(reason)


def _missing_reason(precision: str, interpreter: str) -> str | None:
    if not (os.path.isfile(interpreter) and os.access(interpreter, os.X_OK)):
        return f"YADE interpreter {interpreter} not found; {INSTALL_HINT}"
    py = yade_py_path(precision)
    if not (py / "yade" / "__init__.py").is_file():
        return f"YADE {precision} build not found at {py}; {INSTALL_HINT}"
    return None


# ------------------------------------------------------------------------------ run
def _worker_input(problem: DemProblem, tolerance: float, max_steps: int, wall_cap_s: float,
                  s: DemSettings, record_tolerances=()) -> dict:
    blocked = np.concatenate([problem.blocked, np.ones((problem.n_bodies, 1), bool)], axis=1)
    return dict(positions=to_yade_axes(problem.positions - scene_shift(problem)),
                radius=problem.radius,
                record_tolerances=np.asarray(record_tolerances, dtype=float).reshape(-1),
                young=problem.young, blocked=blocked, forces=to_yade_axes(problem.forces),
                pairs=problem.pairs.astype(np.int64), tolerance=tolerance,
                max_steps=max_steps, wall_cap_s=wall_cap_s, buckle_threshold=s.buckle_threshold,
                ramp_stages=int(s.ramp_stages), stage_tolerance=float(s.stage_tolerance),
                runaway_threshold=float(s.runaway_threshold),
                perturbation_m=float(s.perturbation) * float(problem.h0),
                perturbation_growth_limit=float(s.perturbation_growth_limit),
                perturbation_tolerance=float(s.perturbation_tolerance),
                damping=s.damping, density=s.density, chunk_steps=s.chunk_steps,
                dt_factor=s.dt_factor)


def _worker_env(threads: int) -> dict:
    """Environment of the system interpreter: no trace of the project's venv."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "PYTHONSTARTUP")}
    env["OMP_NUM_THREADS"] = str(threads)
    return env


def _last_line(text: str) -> str:
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    return lines[-1] if lines else "(no output)"


def _wall_cap(timeout_s: float) -> float:
    """The worker's own wall-time cap: leaves time to import YADE and write the output."""
    return max(0.0, timeout_s - max(2.0, 0.1 * timeout_s))


def _as_str(x) -> str:
    return str(np.asarray(x)[()])


def _displacement(problem: DemProblem, yade_positions: np.ndarray) -> np.ndarray:
    """Grid displacement (m) from worker positions of the centred scene."""
    shift = scene_shift(problem)
    u = from_yade_axes(yade_positions) - (problem.positions - shift)
    out = np.zeros(problem.grid_shape + (2,))
    out[problem.grid_index[:, 0], problem.grid_index[:, 1]] = u
    return out


def _checkpoints(problem: DemProblem, out: dict) -> list:
    if "checkpoint_tolerance" not in out:
        return []
    return [Checkpoint(tolerance=float(t), steps=int(n), stepping_time=float(w),
                       residual=float(r), displacement=_displacement(problem, pos))
            for t, n, w, r, pos in zip(out["checkpoint_tolerance"], out["checkpoint_steps"],
                                       out["checkpoint_time"], out["checkpoint_residual"],
                                       out["checkpoint_positions"])]


def _result(problem: DemProblem, out: dict, total_time: float, precision: str) -> DemResult:
    positions = from_yade_axes(out["positions"]) + scene_shift(problem)
    u = _displacement(problem, out["positions"])
    h_hor, h_ver = problem_overlaps(problem, u)
    return DemResult(
        status=_as_str(out["status"]), message=_as_str(out["message"]), displacement=u,
        overlap_horizontal=h_hor, overlap_vertical=h_ver, positions=positions,
        residual=float(out["residual"]),
        # translation invariant: evaluated on the centred coordinates YADE used
        residual_hertz=hertz_residual(problem, from_yade_axes(out["positions"])),
        steps=int(out["steps"]), wall_time=float(out["wall_time"]), total_time=total_time,
        dt=float(out["dt"]), max_disp_over_R=float(out["max_disp_over_R"]),
        n_contacts=int(out["n_contacts"]), extra_contacts=np.asarray(out["extra_contacts"]),
        missing_contacts=np.asarray(out["missing_contacts"]), history=np.asarray(out["history"]),
        yade_version=_as_str(out["yade_version"]), precision=precision, problem=problem,
        setup_time=float(out.get("setup_time", float("nan"))),
        checkpoints=_checkpoints(problem, out),
        buckling_criterion=_as_str(out.get("buckling_criterion", "")),
        perturbation_growth=float(out.get("perturbation_growth", float("nan"))),
        perturbation_time=float(out.get("perturbation_time", float("nan"))),
        ramp_stages=int(out.get("ramp_stages", 1)))


#: seconds a worker gets to exit after SIGTERM before it is killed
STOP_GRACE_S = 5.0


def _stop_worker(proc: subprocess.Popen) -> None:
    """End the worker and everything it started (its own process group): SIGTERM, then
    SIGKILL after :data:`STOP_GRACE_S`; reap it."""
    for sig, wait in ((signal.SIGTERM, STOP_GRACE_S), (signal.SIGKILL, None)):
        try:
            os.killpg(proc.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass
        try:
            proc.wait(timeout=wait)
            return
        except subprocess.TimeoutExpired:
            continue


def _run_worker(cmd, cwd, env, timeout_s) -> subprocess.CompletedProcess:
    """Run the YADE worker in its own session (process group) with a hard timeout.

    On the timeout, or on anything that interrupts this process (KeyboardInterrupt, the
    CLI's SIGTERM handler, SystemExit), the worker's group is stopped and reaped before
    the exception goes on, so no worker outlives the call and its temporary folder can be
    removed.
    """
    proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            errors="replace", start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout_s)
    except BaseException:
        _stop_worker(proc)
        proc.communicate()  # close the pipes
        raise
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err)


def run_dem(problem: DemProblem, tolerance: float = 1e-12, timeout_s: float = 120.0,
            max_steps: int = 1_000_000, precision: str = "double",
            settings: DemSettings | None = None, interpreter: str = DEFAULT_INTERPRETER,
            check: bool = True, record_tolerances=()) -> DemResult:
    """Static DEM equilibrium of ``problem`` computed by YADE.

    Args:
        problem: the packing (see :mod:`dem_check.packing`).
        tolerance: stop when the residual (max |net force| on free DOFs / mean contact
            force, dimensionless) is <= tolerance.
        timeout_s: hard wall-time limit of the subprocess (s); the worker stops itself a
            little earlier and reports how far it got.
        max_steps: step cap.
        precision: YADE build, one of ``PRECISIONS`` (only 'double' applies external
            loads correctly in YADE 2023.02a; the others fail the worker's self-check).
        settings: convergence knobs (:class:`DemSettings`).
        interpreter: the system Python that can import YADE.
        check: raise DemBuckled / DemNotConverged / DemTimeout (worker cap) when the run did
            not converge; with False those runs are returned with their status instead.
        record_tolerances: residual levels (dimensionless) at which to keep the state; each
            reached one becomes a :class:`Checkpoint` in ``result.checkpoints`` (a whole
            tolerance sweep from one run).

    Raises:
        YadeMissing, DemTimeout, DemNotConverged, DemCrashed, DemBuckled (one-line
        messages; the partial DemResult is attached as ``.result`` when there is one).
    """
    if not tolerance > 0:
        raise ValueError(f"tolerance {tolerance} must be > 0")
    if not timeout_s > 0:
        raise ValueError(f"timeout_s {timeout_s} must be > 0 s")
    if not (int(max_steps) == max_steps and max_steps >= 1):
        raise ValueError(f"max_steps {max_steps} must be an integer >= 1")
    settings = settings or DemSettings()
    reason = _missing_reason(precision, interpreter)
    if reason:
        raise YadeMissing(reason)

    with tempfile.TemporaryDirectory(prefix="dem_check_") as tmp:
        in_path, out_path = os.path.join(tmp, "in.npz"), os.path.join(tmp, "out.npz")
        np.savez(in_path, **_worker_input(problem, tolerance, int(max_steps),
                                          _wall_cap(timeout_s), settings, record_tolerances))
        cmd = [interpreter, str(WORKER), in_path, out_path, precision]
        t0 = time.monotonic()
        try:
            proc = _run_worker(cmd, tmp, _worker_env(settings.threads), timeout_s)
        except subprocess.TimeoutExpired:
            raise DemTimeout(f"YADE worker killed after the {timeout_s:g} s timeout "
                             f"({problem.n_bodies} spheres, tolerance {tolerance:g})") from None
        total = time.monotonic() - t0
        if not os.path.isfile(out_path):
            how = (f"killed by signal {-proc.returncode}" if proc.returncode < 0
                   else f"exit code {proc.returncode}")
            raise DemCrashed(f"YADE worker wrote no result ({how}): {_last_line(proc.stderr)}")
        try:
            with np.load(out_path, allow_pickle=False) as data:
                out = {k: data[k] for k in data.files}
        except Exception as exc:  # noqa: BLE001 - any unreadable output is a crash
            raise DemCrashed(f"YADE worker output unreadable: {exc}") from None

    status = _as_str(out["status"])
    message = " ".join(_as_str(out["message"]).split())  # one line
    if status == "yade_missing":
        raise YadeMissing(f"{message}; {INSTALL_HINT}")
    if status == "crashed":
        raise DemCrashed(f"YADE worker crashed: {message}")
    result = _result(problem, out, total, precision)
    if not check or status == "converged":
        return result
    if status == "buckled":
        raise DemBuckled(f"DEM packing buckled ({result.buckling_criterion}): max |u|/R = "
                         f"{result.max_disp_over_R:.3g} after {result.steps} steps", result)
    if _as_str(out["reason"]) == "wall_cap":
        raise DemTimeout(f"YADE did not converge within the {timeout_s:g} s timeout: {message}",
                         result)
    raise DemNotConverged(f"YADE did not converge: {message}", result)

