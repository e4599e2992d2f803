"""Mechanics solvers with one interface: ``solver.solve(pressure) -> MechanicsResult``.

Three models (spec §4), built by :func:`netmodel.mechanics.make_solver`:

- ``PaperSolver`` ("paper"): the paper's Eqs. 5-6, incremental Taylor steps on
  decoupled chains, with an honest fallback where a contact opens.
- ``ChainExactSolver`` ("chain_exact"): exact Hertz equilibrium of the same
  decoupled chains under the total loads.
- ``Newton2DSolver`` ("newton_2d"): full 2-D Hertz equilibrium with rotating
  bond normals and the geometric stiffness, plus a stability check.

Each solver owns a :class:`MechanicsState` (displacement, contact overlaps and
the pressure at the last solve), starting from the pre-stressed state (p = 0,
every overlap h0, zero displacement). ``solve`` moves it to the new pressures.

``residual`` in every result is the largest force imbalance on a free DOF
divided by the initial contact force f(h0). For the chain models it is the
imbalance of the chain (axis-aligned) equilibrium evaluated with the exact
Hertz forces of the returned overlaps; for newton_2d it is the 2-D residual.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import compiled
from .chains import (TIE_TOLERANCE, ChainSolution, chain_displacement, chain_force_residual,
                     indeterminate_particles, solve_chains_exact, taylor_chain_increment)
from .hertz import hertz_coefficient, hertz_energy, hertz_stiffness
from .lattice import NON_FINITE_PRESSURE, Lattice
from .newton2d import (contact_geometry, contact_topology, force_residual, min_eigenvalue,
                       softest_modes, spd_factor, split_overlaps, tangent_inertia,
                       tangent_matrix)

__all__ = [
    "MechanicsState",
    "MechanicsResult",
    "PaperSolver",
    "ChainExactSolver",
    "ChainIndeterminacy",
    "chain_indeterminacy",
    "Newton2DSolver",
]


@dataclass
class MechanicsState:
    """Current mechanical state of a solver.

    displacement: (ny+1, nx+1, 2) particle displacement from the initial
    positions (m). overlap_horizontal: (ny+1, nx) and overlap_vertical:
    (ny, nx+1) contact overlaps (m, > 0 compressed). pressure: (ny, nx) pore
    gauge pressure at the last solve (Pa).
    """

    displacement: np.ndarray
    overlap_horizontal: np.ndarray
    overlap_vertical: np.ndarray
    pressure: np.ndarray

    @classmethod
    def prestressed(cls, lattice: Lattice) -> "MechanicsState":
        """The initial state: zero displacement, every overlap h0, p = 0."""
        overlap_h, overlap_v = lattice.initial_overlaps()
        return cls(displacement=np.zeros(lattice.particle_shape),
                   overlap_horizontal=overlap_h, overlap_vertical=overlap_v,
                   pressure=np.zeros(lattice.pore_shape))


@dataclass(frozen=True)
class MechanicsResult:
    """Outcome of one ``solve`` (m unless stated).

    Arrays are snapshots that later solves never change: read-only arrays shared
    with ``solver.state`` (chain models) or private copies (newton_2d).
    displacement (ny+1, nx+1, 2) from the initial positions; overlap_horizontal
    (ny+1, nx); overlap_vertical (ny, nx+1). open_contacts: number of contacts
    with h <= 0.
    max_displacement_over_R: max particle |u| / R. fallbacks: chains the "paper"
    scheme handed to the exact chain solver in this call (0 for other models).
    converged: the model's equations were solved to its tolerance. residual: max
    free-DOF force imbalance / f(h0) (see module docstring). iterations: "paper":
    Taylor substeps; "chain_exact": Newton iterations of the slowest re-solved
    chain (0 if no chain needed a root-find); "newton_2d": Newton iterations.
    min_tangent_eigenvalue_over_K: smallest eigenvalue of the 2-D tangent / K(h0)
    at the solution (newton_2d with stability="eigenvalue"; NaN otherwise).
    stable: newton_2d: the 2-D tangent is positive definite; the chain models are
    always True because their kinematics contain no buckling mode (use
    ``tangent_min_eigenvalue_over_K`` for the 2-D stability of the lattice).
    energy: newton_2d: potential energy Pi = sum W(h) - F . u of the returned state (J;
    :func:`netmodel.mechanics.newton2d.potential_energy`); NaN for the chain models.
    branches: newton_2d with ``branches="lowest"``: distinct stable equilibria the branch
    search found under this load, the returned one included (>= 2: the equilibrium is not
    unique); 0 when no search ran (no open contact, not converged, the open contacts
    unchanged since the last solve, or ``branches="continue"``).
    other_branch_energy: the lowest energy (J) among the other stable equilibria found
    (NaN if none). branch_energies: the energies (J) of every distinct stable equilibrium
    found, ascending (empty when no search ran). branch_switched: the returned state is a lower-energy branch than the
    one Newton's method reached from its warm start. finite: every value of the three arrays
    is finite (the chain models say so from the pass that publishes them; None: not said).
    """

    displacement: np.ndarray
    overlap_horizontal: np.ndarray
    overlap_vertical: np.ndarray
    open_contacts: int
    max_displacement_over_R: float
    fallbacks: int
    converged: bool
    residual: float
    iterations: int
    min_tangent_eigenvalue_over_K: float
    stable: bool
    energy: float = float("nan")
    branches: int = 0
    other_branch_energy: float = float("nan")
    branch_switched: bool = False
    branch_energies: tuple = ()
    #: every displacement and overlap of the result is finite, as the solver found while
    #: building them (the chain models), or None: not known (the caller checks)
    finite: bool | None = None


def _validate_positive_int(name: str, value, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"mechanics option {name} must be an integer >= {minimum}, "
                         f"got {value!r}")
    return int(value)


def _validate_positive_float(name: str, value, upper: float | None = None) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"mechanics option {name} must be a number > 0, got {value!r}") from None
    if not (np.isfinite(number) and number > 0.0) or (upper is not None and number > upper):
        allowed = f"in (0, {upper}]" if upper is not None else "> 0"
        raise ValueError(f"mechanics option {name} must be {allowed}, got {value!r}")
    return number


def _max_norm(u: np.ndarray) -> float:
    """max |u| over particles ((..., 2) m); exact even where |u|^2 overflows."""
    u = u.reshape(-1, 2)
    if u.size == 0:
        return 0.0
    with np.errstate(over="ignore", invalid="ignore"):
        value = float(np.sqrt(np.max(u[:, 0] * u[:, 0] + u[:, 1] * u[:, 1])))
        if not np.isfinite(value):  # |u|^2 overflowed (or u is not finite)
            value = float(np.max(np.hypot(u[:, 0], u[:, 1])))
    return value


def finite_state(*arrays) -> bool:
    """Every value of every array finite: a state that can be called converged."""
    return all(bool(np.all(np.isfinite(a))) for a in arrays)


#: where the chain models' per-event arithmetic runs: "compiled" (the Cython module
#: netmodel._chains, see :mod:`netmodel.compiled`: numba's kernels bit for bit, without
#: loading numba), "numba" (the kernels of :mod:`netmodel.kernels`), "numpy" (the reference
#: path; it agrees with the other two to rounding, tested), "auto" (from KERNEL_MIN_PORES
#: pores up: compiled where built, else numba where importable; NumPy below)
KERNELS = ("auto", "compiled", "numba", "numpy")
#: "auto" uses the kernels from this many pores up (64 x 64): loading numba and its cached
#: kernels takes ~0.5 s a process, which smaller lattices do not win back (the break-even
#: of a `paper` run to breakthrough lies near 50 x 50, benchmarks/kernels.py). The compiled
#: module costs no such load, but below this size "auto" keeps the NumPy path it always
#: ran, whose numbers differ from the kernels' by rounding
KERNEL_MIN_PORES = 64 * 64


def numba_available() -> bool:
    """Can the numba kernels (:mod:`netmodel.kernels`) be imported here?"""
    try:
        from .. import kernels  # noqa: F401
    except ImportError:
        return False
    return True


def _kernels(kernel: str, pores: int):
    """The kernels ``kernel`` names for a lattice of ``pores`` pores (an object with the
    functions of :mod:`netmodel.kernels`), or None for NumPy."""
    if kernel not in KERNELS:
        raise ValueError(f"kernel must be one of {KERNELS}, got {kernel!r}")
    if kernel == "numpy" or (kernel == "auto" and pores < KERNEL_MIN_PORES):
        return None
    if kernel in ("auto", "compiled") and compiled.chains is not None:
        return compiled.chains
    if kernel == "compiled":  # scenes check it first
        raise ImportError("netmodel's compiled module netmodel._chains is not built")
    if kernel == "auto" and not numba_available():
        return None
    from .. import kernels  # "numba" without numba: ImportError (scenes check it first)

    return kernels


def _frozen(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


class _Resumable:
    """Export and restore a solver's evolving state exactly (for a resumed drying run).

    ``_RESUME`` names the attributes that change between solves: arrays, or lists of
    arrays (stored as ``name.0``, ``name.1``, ...); the published ``state`` is stored
    too. Restoring on a solver built from the same lattice and options gives the same
    next solves bit for bit.
    """

    _RESUME: tuple[str, ...] = ()

    def checkpoint(self) -> dict[str, np.ndarray]:
        out = {f"state.{name}": np.array(getattr(self.state, name))
               for name in ("displacement", "overlap_horizontal", "overlap_vertical",
                            "pressure")}
        for name in self._RESUME:
            value = getattr(self, name)
            if isinstance(value, list):
                out.update({f"{name}.{i}": np.array(v) for i, v in enumerate(value)})
            else:
                out[name] = np.array(value)
        return out

    def restore(self, state: dict[str, np.ndarray]) -> None:
        for name in self._RESUME:
            value = getattr(self, name)
            if isinstance(value, list):
                setattr(self, name, [np.array(state[f"{name}.{i}"]) for i in range(len(value))])
            else:
                setattr(self, name, np.array(state[name]))
        self.state = MechanicsState(**{
            name: np.array(state[f"state.{name}"])
            for name in ("displacement", "overlap_horizontal", "overlap_vertical", "pressure")})


class _ChainSolverBase(_Resumable):
    """Shared bookkeeping of the two chain models.

    The ny+1 x-chains (particle rows J, bonds = horizontal contacts [J, :]) and
    the nx+1 y-chains (particle columns I, bonds = vertical contacts [:, I]) are
    stored chain-major in *blocks* of equal bond count: one block holding both
    families when nx == ny (so every step is one vectorised pass), else one each.
    A chain is re-solved only when its loads changed; the others keep their state
    exactly (for "chain_exact" the answer depends only on the chain's own loads;
    for "paper" a zero increment gives dh = 0). Every solve builds fresh state
    arrays and marks them read-only; the result holds the same read-only arrays,
    so a reference kept by the caller stays a valid snapshot.
    """

    model = ""
    _RESUME = ("_cumulative", "_overlap", "_u", "_chain_residual")

    def __init__(self, lattice: Lattice, kernel: str = "auto") -> None:
        if not isinstance(lattice, Lattice):
            raise ValueError(f"lattice must be a netmodel.mechanics.Lattice, got {type(lattice)!r}")
        self.lattice = lattice
        #: the compiled kernels (see :func:`_kernels`), or None: NumPy
        self.kernels = _kernels(kernel, lattice.nx * lattice.ny)
        self.kernel = compiled.kernels_name(self.kernels)
        nx, ny = lattice.nx, lattice.ny
        n_x, n_y = ny + 1, nx + 1           # number of x- and y-chains
        if nx == ny:
            self._blocks = [((0, 0, n_x), (1, n_x, n_x + n_y))]
            sizes = [(n_x + n_y, nx)]
        else:
            self._blocks = [((0, 0, n_x),), ((1, 0, n_y),)]
            sizes = [(n_x, nx), (n_y, ny)]
        #: per family (0: x-chains, 1: y-chains), its block and rows there
        self._family_place = {fam: (block, start, stop)
                              for block, parts in enumerate(self._blocks)
                              for fam, start, stop in parts}
        # per block: cumulative loads (N), overlaps (m), displacements (m), residual (N)
        self._cumulative = [np.zeros(size) for size in sizes]
        self._all_chains = [np.arange(n) for n, _ in sizes]
        self._overlap = [np.full(size, lattice.h0) for size in sizes]
        self._u = [np.zeros((n, m - 1)) for n, m in sizes]
        self._chain_residual = [np.zeros(n) for n, _ in sizes]
        #: f = coefficient h^1.5 (N), the kernels' argument
        self._coefficient = hertz_coefficient(lattice.R, lattice.E)
        #: the compiled chain_state + publish of the one block of an n x n lattice, or None
        #: (numba's kernels, NumPy, or two blocks: the two steps apart)
        self._commit = self.kernels.__dict__.get("chain_commit") \
            if self.kernels is not None and len(self._blocks) == 1 else None
        self._publish(np.zeros(lattice.pore_shape))

    def _block_cumulative(self, pressure: np.ndarray) -> list[np.ndarray]:
        lat = self.lattice
        if self.kernels is not None:
            n_x, n_y = lat.ny + 1, lat.nx + 1
            if len(self._blocks) == 1:  # one block, the x-chains then the y-chains
                block = np.empty((n_x + n_y, lat.nx))
                blocks, (x_chains, y_chains) = [block], (block[:n_x], block[n_x:])
            else:
                blocks = [np.empty((n_x, lat.nx)), np.empty((n_y, lat.ny))]
                x_chains, y_chains = blocks
            finite = self.kernels.chain_loads(pressure, lat.pressure_area / np.sqrt(2.0),
                                              x_chains, y_chains)
            if finite is None:  # numba's kernel: NumPy's check (the compiled one checks)
                finite = bool(np.all(np.isfinite(pressure)))
            if not finite:  # the solves' validate_pressure left this check to the kernels
                raise ValueError(NON_FINITE_PRESSURE)
            return blocks
        families = lat.chain_cumulative_loads(pressure)
        if len(self._blocks) == 1:
            return [np.concatenate(families)]
        return list(families)

    def _family(self, store: list[np.ndarray], family: int) -> np.ndarray:
        block, start, stop = self._family_place[family]
        return store[block][start:stop]

    def _publish(self, pressure: np.ndarray) -> None:
        lat = self.lattice
        if self.kernels is not None:
            displacement, horizontal, vertical, *self._summary = self.kernels.publish(
                self._family(self._u, 0), self._family(self._u, 1),
                self._family(self._overlap, 0), self._family(self._overlap, 1))
            self._set_state(displacement, horizontal, vertical, pressure)
            return
        displacement = np.zeros(lat.particle_shape)
        displacement[:, 1:lat.nx, 0] = self._family(self._u, 0)
        displacement[1:lat.ny, :, 1] = self._family(self._u, 1).T
        self.state = MechanicsState(
            displacement=_frozen(displacement),
            overlap_horizontal=_frozen(np.array(self._family(self._overlap, 0))),
            overlap_vertical=_frozen(np.array(self._family(self._overlap, 1).T)),
            pressure=_frozen(np.array(pressure, dtype=float)))

    def _set_state(self, displacement, horizontal, vertical, pressure) -> None:
        """Publish the kernels' fresh arrays (read-only) as the state, with ``pressure``."""
        self.state = MechanicsState(
            displacement=_frozen(displacement), overlap_horizontal=_frozen(horizontal),
            overlap_vertical=_frozen(vertical),
            pressure=_frozen(np.array(pressure, dtype=float)))

    def _update(self, pressure, cumulative, updates) -> None:
        """Store the re-solved chains (fresh arrays) and publish a new state.

        cumulative: per block, the new cumulative loads; updates: per block,
        (rows, overlap (len(rows), m)) of the re-solved chains.
        """
        lat = self.lattice
        if self._commit is not None and updates[0][0].size == self._overlap[0].shape[0]:
            # every chain of the one block stored afresh: its state and the published one
            # in one compiled call, the numbers of the two steps below
            overlap = updates[0][1]
            u, residual, displacement, horizontal, vertical, *self._summary = self._commit(
                overlap, cumulative[0], lat.h0, self._coefficient, lat.ny + 1)
            self._overlap[0], self._u[0], self._chain_residual[0] = overlap, u, residual
            self._cumulative = cumulative
            self._set_state(displacement, horizontal, vertical, pressure)
            return
        for block, (rows, overlap) in enumerate(updates):
            if rows.size == 0:
                continue
            n_chains = self._overlap[block].shape[0]
            every = rows.size == n_chains
            loads = cumulative[block] if every else cumulative[block][rows]
            if self.kernels is not None:
                u, residual = self.kernels.chain_state(overlap, loads, lat.h0,
                                                       self._coefficient)
            else:
                u = chain_displacement(overlap, lat.h0)
                residual = np.max(np.abs(chain_force_residual(overlap, None, lat.R, lat.E,
                                                              cumulative=loads)),
                                  axis=1, initial=0.0)
            if every:
                self._overlap[block] = overlap
                self._u[block] = u
                self._chain_residual[block] = residual
            else:
                for store, values in ((self._overlap, overlap), (self._u, u),
                                      (self._chain_residual, residual)):
                    fresh = store[block].copy()
                    fresh[rows] = values
                    store[block] = fresh
        self._cumulative = cumulative
        self._publish(pressure)

    def _exact(self, cumulative: np.ndarray, guess: np.ndarray | None = None, *,
               tolerance: float = 1e-14, max_iterations: int = 60) -> ChainSolution:
        """:func:`~netmodel.mechanics.chains.solve_chains_exact` of chains with cumulative
        loads ``cumulative`` (N), wall-force estimate ``guess`` (N), compiled or NumPy."""
        lat = self.lattice
        if self.kernels is None:
            return solve_chains_exact(None, lat.h0, lat.R, lat.E, cumulative=cumulative,
                                      wall_force_guess=guess, tolerance=tolerance,
                                      max_iterations=max_iterations)
        use = guess is not None and bool(np.all(np.isfinite(guess)))
        out = self.kernels.chain_exact(
            np.ascontiguousarray(cumulative, dtype=float), lat.h0,
            self._coefficient,
            np.asarray(guess, dtype=float) if use else np.zeros(len(cumulative)), use,
            tolerance, max_iterations, TIE_TOLERANCE)
        overlap, wall_force, compliance, open_chain, tied, iterations, converged = out
        return ChainSolution(overlap=overlap, wall_force=wall_force,
                             bond_compliance=compliance, open_chain=open_chain, tied=tied,
                             iterations=int(iterations), converged=bool(converged))

    def _result(self, *, fallbacks: int, converged: bool, iterations: int) -> MechanicsResult:
        state = self.state
        # ndarray.max's reduction, called directly (the same number)
        worst = max(float(np.maximum.reduce(r, initial=0.0)) for r in self._chain_residual)
        residual = worst / self.lattice.initial_contact_force
        if self.kernels is not None:  # the summary the compiled _publish took
            open_contacts, largest, finite = self._summary
            max_u = float(np.sqrt(largest)) if np.isfinite(largest) else \
                _max_norm(state.displacement)  # |u|^2 overflowed, or a non-finite state
            max_u /= self.lattice.R
        else:
            open_contacts = sum(int(np.count_nonzero(h <= 0.0)) for h in self._overlap)
            max_u = _max_norm(state.displacement) / self.lattice.R
            finite = finite_state(state.displacement, state.overlap_horizontal,
                                  state.overlap_vertical)
        # a non-finite state is never converged
        converged = converged and np.isfinite(max_u) and np.isfinite(residual) and finite
        return MechanicsResult(
            displacement=state.displacement, overlap_horizontal=state.overlap_horizontal,
            overlap_vertical=state.overlap_vertical, open_contacts=open_contacts,
            max_displacement_over_R=max_u, fallbacks=int(fallbacks), converged=bool(converged),
            residual=residual, iterations=int(iterations),
            min_tangent_eigenvalue_over_K=float("nan"), stable=True, finite=bool(finite))


_NONE = np.zeros(0, dtype=np.int64)


def _changed_rows(new: np.ndarray, old: np.ndarray) -> np.ndarray:
    """Indices of the chains (rows) whose cumulative loads differ."""
    return np.flatnonzero(np.any(new != old, axis=1))


class ChainExactSolver(_ChainSolverBase):
    """Exact Hertz equilibrium of every decoupled chain under the current total loads.

    Not incremental: the answer depends only on the pressure field. The previous
    solution only seeds Newton: chains whose loads did not change are not
    re-solved, and the others start from the linear (Taylor) prediction
    f_0 = f_0,old - sum_b h'_b dC_b / sum_b h'_b. See
    :func:`netmodel.mechanics.chains.solve_chains_exact` for the method and the
    treatment of open contacts. Options: tolerance (relative accuracy of the
    overlaps, default 1e-14), max_iterations (default 60).
    """

    model = "chain_exact"

    _RESUME = _ChainSolverBase._RESUME + ("_wall_force", "_compliance")

    def __init__(self, lattice: Lattice, *, tolerance: float = 1e-14,
                 max_iterations: int = 60, kernel: str = "auto") -> None:
        super().__init__(lattice, kernel)
        self.tolerance = _validate_positive_float("tolerance", tolerance, upper=1e-3)
        self.max_iterations = _validate_positive_int("max_iterations", max_iterations)
        compliance_h0 = 1.0 / lattice.initial_contact_stiffness
        self._wall_force = [np.full(h.shape[0], lattice.initial_contact_force)
                            for h in self._overlap]
        self._compliance = [np.full(h.shape, compliance_h0) for h in self._overlap]

    def solve(self, pressure) -> MechanicsResult:
        """Bring the state to the exact chain equilibrium under ``pressure`` (ny, nx), Pa."""
        lat = self.lattice
        p = lat.validate_pressure(pressure, finite=self.kernels is None)
        cumulative = self._block_cumulative(p)  # with kernels: checks that p is finite
        if self.kernels is not None:
            return self._solve_compiled(p, cumulative)
        updates = []
        converged = True
        iterations = 0
        for block, cumul in enumerate(cumulative):
            rows = _changed_rows(cumul, self._cumulative[block])
            if rows.size == 0:
                updates.append((rows, None))
                continue
            every = rows.size == cumul.shape[0]
            new = cumul if every else cumul[rows]
            change = new - (self._cumulative[block] if every else self._cumulative[block][rows])
            compliance = self._compliance[block] if every else self._compliance[block][rows]
            total = compliance.sum(axis=1)
            wall_force = self._wall_force[block] if every else self._wall_force[block][rows]
            with np.errstate(divide="ignore", invalid="ignore"):
                predicted = wall_force - np.einsum("ij,ij->i", compliance, change) / total
            guess = np.where(total > 0.0, predicted, wall_force)
            solution = self._exact(new, guess, tolerance=self.tolerance,
                                   max_iterations=self.max_iterations)
            if every:
                self._wall_force[block] = solution.wall_force
                self._compliance[block] = solution.bond_compliance
            else:
                for store, values in ((self._wall_force, solution.wall_force),
                                      (self._compliance, solution.bond_compliance)):
                    fresh = store[block].copy()
                    fresh[rows] = values
                    store[block] = fresh
            updates.append((rows, solution.overlap))
            converged &= solution.converged
            iterations = max(iterations, solution.iterations)
        self._update(p, cumulative, updates)
        return self._result(fallbacks=0, converged=converged, iterations=iterations)

    def _solve_compiled(self, p: np.ndarray, cumulative: list[np.ndarray]) -> MechanicsResult:
        """:meth:`solve` with every chain's prediction and root-find in one compiled call
        (:func:`netmodel.kernels.chain_exact_step`)."""
        lat = self.lattice
        updates = []
        converged = True
        iterations = 0
        for block, cumul in enumerate(cumulative):
            overlap, compliance, wall_force, changed, its, fine = \
                self.kernels.chain_exact_step(
                    cumul, self._cumulative[block], self._overlap[block],
                    self._compliance[block], self._wall_force[block], lat.h0,
                    self._coefficient, self.tolerance, self.max_iterations,
                    TIE_TOLERANCE)
            self._compliance[block], self._wall_force[block] = compliance, wall_force
            # every chain stored afresh, as in PaperSolver._solve_compiled
            updates.append((self._all_chains[block] if np.count_nonzero(changed) else _NONE, overlap))
            converged &= bool(fine)
            iterations = max(iterations, int(its))
        self._update(p, cumulative, updates)
        return self._result(fallbacks=0, converged=converged, iterations=iterations)


@dataclass(frozen=True)
class ChainIndeterminacy:
    """What the decoupled-chain equilibrium under one load leaves undetermined.

    displacement: (ny+1, nx+1, 2) True on the displacement components of particles that
    float between two or more tied open bonds of their chain
    (:func:`netmodel.mechanics.chains.indeterminate_particles`); overlap_horizontal
    (ny+1, nx) and overlap_vertical (ny, nx+1): True on those tied bonds, whose
    individual overlaps are free (their sum is not). Every other component of the chain
    models' state (``paper`` falls back to the exact chains wherever a contact opens) is
    unique, so a comparison with another equilibrium of the same chain equations (the
    isolated-chain DEM) is an error only there.
    """

    displacement: np.ndarray
    overlap_horizontal: np.ndarray
    overlap_vertical: np.ndarray

    @property
    def components(self) -> int:
        """Number of undetermined displacement components."""
        return int(np.count_nonzero(self.displacement))

    @property
    def tied_bonds(self) -> int:
        """Number of tied open bonds whose individual overlaps are free."""
        return int(np.count_nonzero(self.overlap_horizontal)
                   + np.count_nonzero(self.overlap_vertical))

    @property
    def unique(self) -> bool:
        return self.components == 0


def chain_indeterminacy(lattice: Lattice, pressure) -> ChainIndeterminacy:
    """The undetermined parts of the exact chain equilibrium under ``pressure`` (ny, nx), Pa.

    Solves the chains exactly (as :class:`ChainExactSolver` does, same tie tolerance) and
    maps the tied open bonds and the particles between them onto the lattice arrays.
    """
    lat = lattice
    families = lat.chain_cumulative_loads(lat.validate_pressure(pressure))
    masks = []
    for cumul in families:
        tied = solve_chains_exact(None, lat.h0, lat.R, lat.E, cumulative=cumul).tied
        floating = indeterminate_particles(tied)
        several = np.count_nonzero(tied, axis=1) >= 2
        masks.append((floating, tied & several[:, None]))
    (float_x, tied_x), (float_y, tied_y) = masks
    displacement = np.zeros(lat.particle_shape, dtype=bool)
    displacement[:, 1:lat.nx, 0] = float_x
    displacement[1:lat.ny, :, 1] = float_y.T
    return ChainIndeterminacy(displacement=displacement, overlap_horizontal=tied_x,
                              overlap_vertical=np.ascontiguousarray(tied_y.T))


class PaperSolver(_ChainSolverBase):
    """The paper's incremental scheme (Eqs. 5-6) on decoupled chains, with fallback.

    Each solve applies dF = F(p_new) - F(p_last) in ``substeps`` equal Taylor
    steps; every step re-evaluates K at the current overlaps and solves the
    symmetric tridiagonal K du = dF of every chain whose load changed
    (:func:`netmodel.mechanics.chains.taylor_chain_increment`, vectorised over
    chains), then h += dh.

    Fallback (contact opening). A chain leaves the Taylor scheme for this event
    and is solved by the exact chain solver under the total loads F(p_new) when,
    at any substep, (a) it already has an open contact (h <= 0, K = 0: its
    tangent system is singular), or (b) the trial increment leaves the range
    where the linearisation holds on some contact, |dh| >= linear_range * h
    (the Taylor force error of a step is about |dh| / (4 h) of the force
    change); since linear_range <= 1 this includes every step that would drive
    a contact to h <= 0. The number of such chains is reported as
    ``fallbacks``. Options: substeps (>= 1, default 1), linear_range (in (0, 1],
    default 0.25).

    ``residual`` is the exact-Hertz chain residual of the returned state, so it
    measures the accumulated Taylor error (it does not fall to round-off).
    """

    model = "paper"

    def __init__(self, lattice: Lattice, *, substeps: int = 1,
                 linear_range: float = 0.25, kernel: str = "auto") -> None:
        super().__init__(lattice, kernel)
        self.substeps = _validate_positive_int("substeps", substeps)
        self.linear_range = _validate_positive_float("linear_range", linear_range, upper=1.0)

    def solve(self, pressure) -> MechanicsResult:
        """Apply the load increment since the last solve; return the new state."""
        lat = self.lattice
        p = lat.validate_pressure(pressure, finite=self.kernels is None)
        cumulative = self._block_cumulative(p)  # with kernels: checks that p is finite
        if self.kernels is not None:
            return self._solve_compiled(p, cumulative)
        updates = []
        fallbacks = 0
        converged = True
        for block, cumul in enumerate(cumulative):
            rows = _changed_rows(cumul, self._cumulative[block])
            if rows.size == 0:
                updates.append((rows, None))
                continue
            every = rows.size == cumul.shape[0]
            increment = cumul - self._cumulative[block]
            h = self._overlap[block] if every else self._overlap[block][rows]
            step_increment = (increment if every else increment[rows]) / self.substeps
            flagged = np.zeros(rows.size, dtype=bool)
            for _ in range(self.substeps):
                stiffness = hertz_stiffness(h, lat.R, lat.E)
                dh, singular = taylor_chain_increment(stiffness,
                                                      cumulative_increment=step_increment)
                flagged |= singular | np.any(np.abs(dh) >= self.linear_range * h, axis=1)
                h = h + dh if not np.any(flagged) else np.where(flagged[:, None], h, h + dh)
            if np.any(flagged):
                chains = rows[flagged]
                exact = self._exact(cumul[chains])
                h[flagged] = exact.overlap
                converged &= exact.converged
                fallbacks += int(chains.size)
            updates.append((rows, h))
        self._update(p, cumulative, updates)
        return self._result(fallbacks=fallbacks, converged=converged,
                            iterations=self.substeps)

    def _solve_compiled(self, p: np.ndarray, cumulative: list[np.ndarray]) -> MechanicsResult:
        """:meth:`solve` with the Taylor steps of every chain in one compiled pass
        (:func:`netmodel.kernels.paper_steps`); the fallback as there."""
        lat = self.lattice
        updates = []
        fallbacks = 0
        converged = True
        for block, cumul in enumerate(cumulative):
            after, changed, flagged = self.kernels.paper_steps(
                self._overlap[block], cumul, self._cumulative[block], self.substeps,
                self.linear_range, lat.E, lat.R)
            if np.count_nonzero(flagged):  # (any: the same answer, fewer steps)
                chains = np.flatnonzero(flagged)
                exact = self._exact(cumul[chains])
                after[chains] = exact.overlap
                converged &= exact.converged
                fallbacks += int(chains.size)
            # every chain is stored afresh: an unchanged one's overlaps are copied exactly,
            # and its displacements and residual, recomputed from them, are its old ones
            updates.append((self._all_chains[block] if np.count_nonzero(changed) else _NONE, after))
        self._update(p, cumulative, updates)
        return self._result(fallbacks=fallbacks, converged=converged,
                            iterations=self.substeps)


STABILITY_CHECKS = ("eigenvalue", "inertia")

#: diagonal shifts (in units of K(h0)) tried to make an indefinite tangent positive definite
_ENERGY_SHIFTS = (1e-6, 1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0)
#: shifts tried when a general (pivoted) factorisation is exactly singular
_SINGULAR_SHIFTS = (1e-10, 1e-7, 1e-4, 1e-1)
_SMALLEST_STEP = 2.0 ** -20

BRANCH_CHOICES = ("lowest", "continue")
#: softest tangent modes along which the branch search perturbs a solution
BRANCH_MODES = 3
#: perturbation amplitudes along each mode, in units of max(max |u|, h0). A neighbouring
#: branch reached by moving a floating segment (a chain detached at one end) across its gap
#: lies about max |u| away: the two stable branches of the 12 x 12, eps0 = 0.001 stability
#: case are 1.1 max |u| apart, and only the amplitude 2 trials reach the second one
BRANCH_AMPLITUDES = (0.5, 1.0, 2.0)
#: two converged solves are one branch when they differ by at most this many h0 (max norm):
#: solves of one equilibrium to the residual tolerance tol (1e-10 f(h0)) differ by about
#: tol f(h0) / (lambda_min K0) = tol h0 / (1.5 lambda_min / K0), below 1e-5 h0 for
#: lambda_min >= 1e-5 K0, while a branch with another set of open contacts is O(h0) away
BRANCH_DISTINCT_H0 = 1e-4
#: energy-descent iterations per branch trial (the trials above took 6-105)
BRANCH_MAX_ITERATIONS = 200
#: a branch whose particles moved more than this many R is not taken: it is off the fixed
#: lattice and contact list the model assumes (netmodel.coupling.LARGE_DISPLACEMENT)
BRANCH_MAX_DISPLACEMENT_OVER_R = 0.5
#: Levenberg-Marquardt shift range of the energy descent, in units of K(h0)
_LM_SHIFT_MIN, _LM_SHIFT_MAX = 1e-6, 1e6
#: step fractions tried along one descent direction before the shift is raised
_LM_STEPS = (1.0, 0.5, 0.25)
#: an energy descent whose particles moved more than this many R is abandoned: twice the
#: validity limit, so it cannot end on a state the search would take (a collapsing lattice,
#: e.g. E = 1e6 Pa, would otherwise spend its whole iteration budget going nowhere)
_LM_ABANDON_OVER_R = 2.0 * BRANCH_MAX_DISPLACEMENT_OVER_R


@dataclass(frozen=True, eq=False)
class _Branch:
    u: np.ndarray            # full flat displacement (m)
    residual: np.ndarray     # free-DOF residual (N)
    geometry: object
    energy: float            # J
    magnitude: float         # J, scale of the energy's rounding
    stable: bool


class Newton2DSolver(_Resumable):
    """Full 2-D Hertz equilibrium (rotating normals, geometric stiffness), Newton's method.

    Residual r(u) = pressure forces + contact forces on the free DOFs (see
    :mod:`netmodel.mechanics.newton2d`); it is minus the gradient of the
    potential energy Pi(u) = sum_c W(h_c) - F . u (Hertz energies, dead pressure
    loads), and the tangent K_t = -dr/du is its Hessian. Warm-started from the
    last converged solve. Each iteration solves K_t du = r; the globalisation depends on
    the tangent at the *start* of the solve:

    - positive definite (the state is a stable equilibrium branch): modified
      Newton on the energy. An indefinite K_t is shifted by s K(h0) I (s from
      1e-6 up) until a sparse LDL^T certifies it positive definite, and the step
      is backtracked (Armijo) on Pi, so the iteration descends to a stable
      equilibrium, and near it takes pure Newton steps (quadratic convergence);
    - not positive definite (the start is already an unstable stationary point,
      e.g. the pre-stressed 16 x 16 lattice at eps0 = 0.05): plain Newton with a
      backtracking line search on |r|_2 (the Newton direction is a descent
      direction of |r|^2 for any nonsingular K_t), which continues the unstable
      branch instead of escaping into an unmodelled collapse.

    A singular K_t in the second case is regularised by small diagonal shifts.
    Stops when max |r_free| / f(h0) <= tolerance (converged=True), or after
    max_iterations or a failed line search (converged=False; the state then holds
    the last iterate, which is finite, and the result says so; the next solve
    starts again from the last converged state, not from that iterate).

    Stability at the returned state: stability="eigenvalue" (default) computes
    the smallest tangent eigenvalue (dense eigvalsh, or shift-invert Lanczos for
    large lattices, see :func:`netmodel.mechanics.newton2d.min_eigenvalue`) and
    sets stable = (eigenvalue > 0); stability="inertia" counts the negative
    pivots of a sparse symmetric LDL^T instead (cheaper; eigenvalue NaN; falls
    back to the eigenvalue when the factorisation cannot certify the inertia;
    if neither certifies positive definiteness, stable=False).
    An unstable stationary point is returned with stable=False: it satisfies the
    force balance but is not a physical equilibrium of a frictionless packing.
    Overlaps are the 2-D ones, h = 2a - |X_q - X_p|; only lattice neighbours
    are contacts, so a collapsed state (|u| ~ R) is outside the model.

    Non-unique equilibria (branches="lowest", the default). Where contacts are open a
    chain segment can float (force-free along its chain) and rest against either end:
    two or more stable equilibria under one load, with different sets of open contacts
    and different energies. Newton's method returns whichever its start leads to. After a
    converged solve with open contacts whose set of open contacts differs from that of the
    warm start, the solver searches for other branches: it perturbs the solution along each
    of the BRANCH_MODES softest tangent modes, by +-BRANCH_AMPLITUDES x max(max |u|, h0),
    and descends the energy from each start (Newton with a Levenberg-Marquardt shift,
    accepting only steps that lower Pi, so each trial ends at a local minimum). Distinct
    stable minima (more than BRANCH_DISTINCT_H0 h0 apart, within
    BRANCH_MAX_DISPLACEMENT_OVER_R R) are the branches; the one with the lowest Pi is
    returned (the first one reached on a tie) and ``branches``, ``other_branch_energy``
    and ``branch_switched`` say what was found. A converged unstable stationary point with
    open contacts (e.g. a symmetric state at a pitchfork) is replaced by the lowest stable
    branch found, if any. A solve that does not converge while contacts are open is retried
    once by the same energy descent from its start; a local minimum within
    BRANCH_MAX_DISPLACEMENT_OVER_R R is then the answer (and the search follows). The search
    cannot prove that no other branch exists.
    branches="continue" keeps the branch Newton reached (the quasi-static continuation
    along the sequence of loads) and runs no search.
    """

    model = "newton_2d"

    _RESUME = ("_warm_start", "_warm_open")

    def __init__(self, lattice: Lattice, *, tolerance: float = 1e-10,
                 max_iterations: int = 50, stability: str = "eigenvalue",
                 branches: str = "lowest") -> None:
        if not isinstance(lattice, Lattice):
            raise ValueError(f"lattice must be a netmodel.mechanics.Lattice, got {type(lattice)!r}")
        self.lattice = lattice
        self.tolerance = _validate_positive_float("tolerance", tolerance, upper=1e-2)
        self.max_iterations = _validate_positive_int("max_iterations", max_iterations)
        if stability not in STABILITY_CHECKS:
            raise ValueError(f"mechanics option stability must be one of {STABILITY_CHECKS}, "
                             f"got {stability!r}")
        self.stability = stability
        if branches not in BRANCH_CHOICES:
            raise ValueError(f"mechanics option branches must be one of {BRANCH_CHOICES}, "
                             f"got {branches!r}")
        self.branches = branches
        self.state = MechanicsState.prestressed(lattice)
        self._topology = contact_topology(lattice)
        self._warm_start = self.state.displacement.copy()
        self._warm_open = np.zeros(self._topology.first.size, dtype=bool)

    # ---- pieces -------------------------------------------------------------
    def _evaluate(self, u_flat, pressure_force_free):
        """(free residual (N), geometry, potential energy (J), energy magnitude (J))."""
        lat = self.lattice
        free = self._topology.free_dofs
        u = u_flat.reshape(lat.particle_shape)
        geometry = contact_geometry(lat, u)
        r = force_residual(lat, u, np.zeros(lat.particle_shape), geometry).reshape(-1)[free]
        r += pressure_force_free
        stored = hertz_energy(geometry.overlap, lat.R, lat.E)
        work = float(np.dot(pressure_force_free, u_flat[free]))
        stored_total = float(stored.sum())
        return r, geometry, stored_total - work, stored_total + abs(work)

    def _general_direction(self, tangent, residual):
        import scipy.sparse as sp  # imported where they run (newton_2d only)
        from scipy.sparse.linalg import splu

        identity = None
        shifts = (0.0,) + _SINGULAR_SHIFTS
        if not np.all(abs(tangent).sum(axis=1)):
            # a particle that lost every contact leaves a zero row: the tangent is exactly
            # singular, and SuperLU would find that out only after printing BLAS argument
            # errors to stdout; start from the shifted matrices
            shifts = _SINGULAR_SHIFTS
        for shift in shifts:
            if shift == 0.0:
                matrix = tangent
            else:
                if identity is None:
                    identity = sp.identity(tangent.shape[0], format="csc")
                matrix = (tangent + shift * self.lattice.initial_contact_stiffness
                          * identity).tocsc()
            try:
                du = splu(matrix).solve(residual)
            except RuntimeError:
                continue
            if np.all(np.isfinite(du)):
                return du
        return None

    def _descent_direction(self, tangent, residual, lu=None):
        if lu is None:
            lu = spd_factor(tangent)
        if lu is None:
            import scipy.sparse as sp  # imported where it runs (newton_2d only)

            identity = sp.identity(tangent.shape[0], format="csc")
            for shift in _ENERGY_SHIFTS:
                lu = spd_factor((tangent + shift * self.lattice.initial_contact_stiffness
                                  * identity).tocsc())
                if lu is not None:
                    break
        if lu is None:
            return None
        du = lu.solve(residual)
        return du if np.all(np.isfinite(du)) else None

    def _minimise_energy(self, u, pressure_force_free, max_iterations):
        """Descend Pi from full flat displacement u (m) to a local minimum.

        Newton steps on K_t + mu K(h0) I with a Levenberg-Marquardt shift mu >= 0 (0 when
        K_t is positive definite, raised tenfold when the step, halved twice, does not
        lower Pi enough (Armijo, with a rounding slack), lowered tenfold on every accepted
        step). Returns (branch, or None if it did not reach the tolerance or moved a particle
        more than _LM_ABANDON_OVER_R R, iterations).
        """
        lat = self.lattice
        free = self._topology.free_dofs
        k0 = lat.initial_contact_stiffness
        force_scale = lat.initial_contact_force
        import scipy.sparse as sp  # imported where it runs (newton_2d only)

        identity = sp.identity(free.size, format="csc")
        r, geometry, energy, magnitude = self._evaluate(u, pressure_force_free)
        mu = 0.0
        for iteration in range(max_iterations + 1):
            if r.size == 0 or float(np.max(np.abs(r))) / force_scale <= self.tolerance:
                return _Branch(u, r, geometry, energy, magnitude, False), iteration
            if iteration == max_iterations:
                break
            tangent = tangent_matrix(lat, u.reshape(lat.particle_shape), geometry)
            lu = spd_factor(tangent) if mu == 0.0 else None
            if lu is None and mu == 0.0:
                mu = _LM_SHIFT_MIN
            while lu is None:
                if mu > _LM_SHIFT_MAX:
                    return None, iteration
                lu = spd_factor((tangent + mu * k0 * identity).tocsc())
                if lu is None:
                    mu *= 10.0
            du = lu.solve(r)
            slack = 64.0 * np.finfo(float).eps * magnitude
            accepted = False
            for step in _LM_STEPS if np.all(np.isfinite(du)) else ():
                trial = u.copy()
                trial[free] += step * du
                r_t, g_t, energy_t, magnitude_t = self._evaluate(trial, pressure_force_free)
                if (np.isfinite(energy_t)
                        and energy_t <= energy - 1e-4 * step * float(np.dot(r, du)) + slack):
                    accepted = True
                    break
            if accepted:
                u, r, geometry, energy, magnitude = trial, r_t, g_t, energy_t, magnitude_t
                mu = 0.0 if mu <= _LM_SHIFT_MIN else mu / 10.0
                moved = u.reshape(-1, 2)
                if (float(np.sqrt(np.max(np.einsum("ij,ij->i", moved, moved)))) / lat.R
                        > _LM_ABANDON_OVER_R):
                    return None, iteration + 1
            else:
                mu = max(10.0 * mu, _LM_SHIFT_MIN)
                if mu > _LM_SHIFT_MAX:
                    return None, iteration
        return None, max_iterations

    def _search_branches(self, start: _Branch, pressure_force_free):
        """Other stable equilibria near ``start`` (see the class docstring).

        Returns (chosen branch, stable energies found (J), ascending, switched).
        """
        lat = self.lattice
        free = self._topology.free_dofs
        tangent = tangent_matrix(lat, start.u.reshape(lat.particle_shape), start.geometry)
        try:
            _, vectors = softest_modes(tangent, BRANCH_MODES)
        except RuntimeError:
            return start, ([start.energy] if start.stable else []), False
        scale = max(float(np.max(np.abs(start.u))), lat.h0)
        found = [start]
        for mode in vectors.T:
            mode = mode / np.max(np.abs(mode))
            for sign in (1.0, -1.0):
                for amplitude in BRANCH_AMPLITUDES:
                    trial = start.u.copy()
                    trial[free] += sign * amplitude * scale * mode
                    branch, _ = self._minimise_energy(trial, pressure_force_free,
                                                      BRANCH_MAX_ITERATIONS)
                    if branch is None:
                        continue
                    u = branch.u.reshape(-1, 2)
                    if (float(np.sqrt(np.max(np.einsum("ij,ij->i", u, u)))) / lat.R
                            > BRANCH_MAX_DISPLACEMENT_OVER_R):
                        continue
                    if any(float(np.max(np.abs(branch.u - b.u))) <= BRANCH_DISTINCT_H0 * lat.h0
                           for b in found):
                        continue
                    t = tangent_matrix(lat, branch.u.reshape(lat.particle_shape),
                                       branch.geometry)
                    if spd_factor(t) is None:
                        continue
                    found.append(_Branch(branch.u, branch.residual, branch.geometry,
                                         branch.energy, branch.magnitude, True))
        stable = [b for b in found if b.stable]
        if not stable:
            return start, [], False
        best = min(stable, key=lambda b: b.energy)   # min keeps the first on a tie
        slack = 64.0 * np.finfo(float).eps * max(b.magnitude for b in found)
        if start.stable and not best.energy < start.energy - slack:
            best = start
        return best, sorted(b.energy for b in stable), best is not start

    # ---- driver ---------------------------------------------------------------
    def solve(self, pressure) -> MechanicsResult:
        """Iterate the 2-D Hertz equilibrium under ``pressure`` (ny, nx), Pa."""
        lat = self.lattice
        p = lat.validate_pressure(pressure)
        free = self._topology.free_dofs
        pressure_force_free = lat.pressure_forces(p).reshape(-1)[free]
        force_scale = lat.initial_contact_force
        u = self._warm_start.reshape(-1).copy()
        r, geometry, energy, magnitude = self._evaluate(u, pressure_force_free)
        residual = float(np.max(np.abs(r))) / force_scale if r.size else 0.0
        iterations = 0
        converged = residual <= self.tolerance
        energy_mode = None
        while not converged and iterations < self.max_iterations:
            tangent = tangent_matrix(lat, u.reshape(lat.particle_shape), geometry)
            first_factor = None
            if energy_mode is None:
                first_factor = spd_factor(tangent)
                energy_mode = first_factor is not None
            du = (self._descent_direction(tangent, r, first_factor) if energy_mode
                  else self._general_direction(tangent, r))
            if du is None:
                break
            slope = float(np.dot(r, du))                 # -dPi/dstep at step 0, J
            norm0 = float(np.dot(r, r))
            slack = 64.0 * np.finfo(float).eps * magnitude
            step = 1.0
            accepted = False
            while step >= _SMALLEST_STEP:
                trial = u.copy()
                trial[free] += step * du
                r_t, g_t, energy_t, magnitude_t = self._evaluate(trial, pressure_force_free)
                norm = float(np.dot(r_t, r_t))
                if np.isfinite(norm) and np.isfinite(energy_t):
                    if energy_mode:
                        accepted = energy_t <= energy - 1e-4 * step * slope + slack
                    else:
                        accepted = norm <= (1.0 - 1e-4 * step) * norm0
                if accepted:
                    break
                step *= 0.5
            if not accepted:
                break
            u, r, geometry, energy, magnitude = trial, r_t, g_t, energy_t, magnitude_t
            iterations += 1
            residual = float(np.max(np.abs(r))) / force_scale
            converged = residual <= self.tolerance

        n_branches, other_energy, switched, energies = 0, float("nan"), False, []
        open_now = geometry.overlap <= 0.0
        if not converged and self.branches == "lowest" and np.any(open_now):
            # Newton's globalisation failed where contacts open (several branches compete):
            # descend the energy from the same start instead; a local minimum inside the
            # model's validity is an equilibrium like any other
            start = self._warm_start.reshape(-1).copy()
            rescued, steps = self._minimise_energy(start, pressure_force_free,
                                                   BRANCH_MAX_ITERATIONS)
            if rescued is not None:
                moved = rescued.u.reshape(-1, 2)
                if (float(np.sqrt(np.max(np.einsum("ij,ij->i", moved, moved)))) / lat.R
                        <= BRANCH_MAX_DISPLACEMENT_OVER_R):
                    u, r, geometry = rescued.u, rescued.residual, rescued.geometry
                    energy, magnitude = rescued.energy, rescued.magnitude
                    iterations += steps
                    residual = float(np.max(np.abs(r))) / force_scale if r.size else 0.0
                    converged = True
                    open_now = geometry.overlap <= 0.0
        if (converged and self.branches == "lowest" and np.any(open_now)
                and not np.array_equal(open_now, self._warm_open)):
            start = _Branch(u, r, geometry, energy, magnitude,
                            spd_factor(tangent_matrix(lat, u.reshape(lat.particle_shape),
                                                      geometry)) is not None)
            chosen, energies, switched = self._search_branches(start, pressure_force_free)
            n_branches = len(energies)
            u, r, geometry, energy = chosen.u, chosen.residual, chosen.geometry, chosen.energy
            residual = float(np.max(np.abs(r))) / force_scale if r.size else 0.0
            others = list(energies)
            if chosen.stable and chosen.energy in others:
                others.remove(chosen.energy)
            other_energy = min(others) if others else float("nan")

        displacement = u.reshape(lat.particle_shape)
        if converged:
            self._warm_start = displacement.copy()
            self._warm_open = geometry.overlap <= 0.0
        overlap_h, overlap_v = split_overlaps(lat, geometry.overlap)
        self.state = MechanicsState(displacement=displacement.copy(),
                                    overlap_horizontal=overlap_h.copy(),
                                    overlap_vertical=overlap_v.copy(), pressure=p.copy())
        tangent = tangent_matrix(lat, displacement, geometry)
        eigenvalue = float("nan")
        inertia = tangent_inertia(tangent) if self.stability == "inertia" else None
        if tangent.shape[0] == 0:
            stable = True                        # no free DOF: nothing can move
        elif inertia is not None:
            stable = inertia == (0, 0)
        else:
            try:
                eigenvalue = min_eigenvalue(tangent) / lat.initial_contact_stiffness
                stable = bool(eigenvalue > 0.0)
            except RuntimeError:
                # Lanczos failed: certify by inertia if possible, never assume stability
                inertia = tangent_inertia(tangent)
                stable = inertia == (0, 0)
        open_contacts = int(np.count_nonzero(geometry.overlap <= 0.0))
        with np.errstate(over="ignore", invalid="ignore"):
            max_u = float(np.sqrt(np.max(np.einsum("...i,...i->...", displacement,
                                                   displacement)))) / lat.R
        if not np.isfinite(max_u):
            max_u = _max_norm(displacement) / lat.R
        converged = converged and np.isfinite(max_u) and \
            finite_state(displacement, overlap_h, overlap_v)
        return MechanicsResult(
            displacement=displacement.copy(), overlap_horizontal=overlap_h.copy(),
            overlap_vertical=overlap_v.copy(), open_contacts=open_contacts,
            max_displacement_over_R=max_u, fallbacks=0, converged=bool(converged),
            residual=residual, iterations=iterations,
            min_tangent_eigenvalue_over_K=eigenvalue, stable=bool(stable),
            energy=float(energy), branches=n_branches, other_branch_energy=other_energy,
            branch_switched=bool(switched), branch_energies=tuple(float(e) for e in energies))
