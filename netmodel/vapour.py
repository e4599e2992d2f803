"""Quasi-static vapour diffusion through the air pores and the boundary layer (Eqs. 1-2).

Unknown: psi = 1 - phi (phi = rho_v / rho_v_sat), so psi = 0 on every meniscus and
psi = 1 at the outer edge of the boundary layer; the evaporation rate of a meniscus is
then g psi with no cancellation. Mass balance in every air cell: sum_j g_ij (psi_j - psi_i) = 0
with g_ij = rho_v_sat D A_ij / l_ij (kg/s per unit of psi):

============================  ==============  =========================
link                          A_ij            l_ij
============================  ==============  =========================
air pore - air pore           pi r^2          2a
meniscus - air pore / BL      pi r^2          a
BL cell - BL cell             4 a^2           2a
top air pore - BL cell        pi r^2          2a
last BL row - outer edge      4 a^2           a
============================  ==============  =========================

The boundary layer never changes, so it is condensed once onto its first row (the
cells touching the top throats): ``bl_schur`` returns the exact Schur complement, built
from the Neumann cosine modes of the rectangular BL grid, in O(nx * rows + nx^2).
Per event only the medium's air pores and those nx cells are solved for.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from . import compiled
from .errors import SolverError
from .network import Network, Topology

if TYPE_CHECKING:  # scipy.sparse is imported where a matrix object is built (not on the
    # kept path of netmodel._cholmod, which passes arrays): ~60 ms of a command's start-up
    import scipy.sparse as sp


@dataclass
class Menisci:
    """Every liquid-air interface throat of a pattern (arrays of equal length)."""

    liquid_pore: np.ndarray  #: flat index of the liquid pore behind the meniscus
    air_pore: np.ndarray  #: flat index of the air pore in front, or -1 for a BL cell
    bl_column: np.ndarray  #: BL column in front (top-face throats), or -1
    radius: np.ndarray  #: throat radius, m
    key: np.ndarray  #: tie-break key of the throat (smaller wins), see Network.throat_keys
    throat: np.ndarray | None = None  #: throat numbers (netmodel.interface), if known
    #: the vapour unknown in front of each meniscus (its air pore, or n_pores + its BL
    #: column), if known (the compiled interface gives it with the rest)
    front: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.radius)


def find_menisci(liquid, r_v, r_h, key_v, key_h) -> Menisci:
    """All interface throats of the occupancy ``liquid`` (ny, nx, bool)."""
    ny, nx = liquid.shape
    flat = np.arange(ny * nx).reshape(ny, nx)
    parts = []

    def add(mask, lp, ap, bl, r, k):
        parts.append((lp[mask], ap[mask], bl[mask], r[mask], k[mask]))

    neg = np.full((ny, nx), -1)
    cols = np.broadcast_to(np.arange(nx), (ny, nx))
    # top face: liquid pore (i, 0) meets BL cell i
    add(liquid[0], flat[0], neg[0], cols[0], r_v[0], key_v[0])
    if ny > 1:
        below, above = liquid[1:], liquid[:-1]
        add(below & ~above, flat[1:], flat[:-1], neg[1:], r_v[1:], key_v[1:])
        add(~below & above, flat[:-1], flat[1:], neg[1:], r_v[1:], key_v[1:])
    if nx > 1:
        left, right = liquid[:, :-1], liquid[:, 1:]
        neg_h = neg[:, 1:]
        add(left & ~right, flat[:, :-1], flat[:, 1:], neg_h, r_h, key_h)
        add(~left & right, flat[:, 1:], flat[:, :-1], neg_h, r_h, key_h)
    lp, ap, bl, r, k = (np.concatenate(x) for x in zip(*parts))
    return Menisci(lp, ap, bl, r, k)


def bl_schur(nx: int, rows: int, g_cell: float, g_edge: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact condensation of the boundary layer onto its first row.

    The BL is an nx x rows grid of cells with link conductance ``g_cell`` (kg/s) between
    neighbours, no flux through its sides and ``g_edge`` from each last-row cell to the
    outer edge where psi = 1. Eliminating rows 1..rows-1 leaves, for the first-row values
    psi_b, the balance ``S @ psi_b = q + (inflow from the top throats)``. Returns (S, q).

    Lateral Neumann modes v_k(i) = cos(pi k (i + 1/2) / nx) diagonalise the x-coupling
    with eigenvalue mu_k = 2 g (1 - cos(pi k / nx)); each mode is a tridiagonal chain
    in depth, condensed by a backward (Thomas) sweep. Only mode 0 carries the edge load.
    """
    k = np.arange(nx)
    mu = 2.0 * g_cell * (1.0 - np.cos(np.pi * k / nx))
    # backward elimination from the last row to row 0, all modes at once
    d = mu + g_edge + (g_cell if rows > 1 else 0.0)
    q = np.zeros(nx)
    q[0] = g_edge
    for b in range(rows - 2, -1, -1):
        diag = mu + g_cell + (g_cell if b >= 1 else 0.0)
        q = g_cell * q / d
        d = diag - g_cell**2 / d
    i = np.arange(nx)
    modes = np.cos(np.pi * np.outer(i + 0.5, k) / nx)
    modes /= np.linalg.norm(modes, axis=0)
    schur = (modes * d) @ modes.T
    # symmetric exactly (the product is only to rounding), so that a solver reading one
    # triangle (CHOLMOD) and one reading both (SuperLU) factorise the same matrix
    schur = 0.5 * (schur + schur.T)
    # the edge load g_edge * ones is sqrt(nx) times mode 0 (= ones / sqrt(nx))
    rhs = np.full(nx, q[0])
    return schur, rhs


class VapourSolver:
    """Solves psi on the air pores and the first BL row for a given pattern.

    ``prefactor`` = rho_v_sat * D (kg/(m s)); conductances are prefactor * A / l.
    """

    def __init__(self, network: Network, prefactor: float):
        self.network = network
        self.prefactor = prefactor
        a = network.a
        g_cell = prefactor * 4 * a * a / (2 * a)
        g_edge = prefactor * 4 * a * a / a
        self.bl_matrix, self.bl_rhs = bl_schur(network.nx, network.bl_rows, g_cell, g_edge)
        nx = network.nx
        bi, bj = np.meshgrid(np.arange(nx), np.arange(nx), indexing="ij")
        self._bl_rows_idx, self._bl_cols_idx = bi.ravel(), bj.ravel()
        self._bl_vals = self.bl_matrix.ravel()

    def throat_conductance(self, radius, length):
        """g = rho_v_sat D pi r^2 / l (kg/s per unit psi)."""
        return self.prefactor * np.pi * radius * radius / length

    def solve(self, liquid, r_v, r_h, menisci: Menisci):
        """Return (psi on pores (ny, nx), 0 at liquid pores; psi on the first BL row (nx,))."""
        net = self.network
        ny, nx, a = net.ny, net.nx, net.a
        air = ~liquid
        n_air = int(air.sum())
        node = np.full(ny * nx, -1, dtype=np.int64)
        node[air.ravel()] = np.arange(n_air)
        n = n_air + nx
        bl_node = n_air + np.arange(nx)

        rows = [self._bl_rows_idx + n_air]
        cols = [self._bl_cols_idx + n_air]
        vals = [self._bl_vals]
        diag = np.zeros(n)

        def link(u, v, g):
            rows.extend((u, v))
            cols.extend((v, u))
            vals.extend((-g, -g))
            np.add.at(diag, u, g)
            np.add.at(diag, v, g)

        flat = np.arange(ny * nx).reshape(ny, nx)
        g2a_v = self.throat_conductance(r_v, 2 * a)
        # top throats of air pores join BL cells
        top_air = air[0]
        link(node[flat[0][top_air]], bl_node[top_air], g2a_v[0][top_air])
        if ny > 1:
            both = air[1:] & air[:-1]
            link(node[flat[1:][both]], node[flat[:-1][both]], g2a_v[1:][both])
        if nx > 1:
            both = air[:, 1:] & air[:, :-1]
            g2a_h = self.throat_conductance(r_h, 2 * a)
            link(node[flat[:, 1:][both]], node[flat[:, :-1][both]], g2a_h[both])
        # menisci: psi = 0 on the liquid side, conductance with l = a
        g_m = self.throat_conductance(menisci.radius, a)
        front = np.where(menisci.bl_column >= 0, bl_node[menisci.bl_column], node[menisci.air_pore])
        np.add.at(diag, front, g_m)

        rows.append(np.arange(n))
        cols.append(np.arange(n))
        vals.append(diag)
        import scipy.sparse as sp

        matrix = sp.csc_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
        )
        rhs = np.zeros(n)
        rhs[n_air:] = self.bl_rhs
        psi = _Factor(matrix, "superlu").solve(rhs)
        psi_pores = np.zeros(ny * nx)
        psi_pores[air.ravel()] = psi[:n_air]
        return psi_pores.reshape(ny, nx), psi[n_air:]



#: events between refactorisations of the kept vapour factor up to AUTO_PORES pores
#: (measured, see benchmarks/engine_speed.py)
REFACTOR_EVERY = 32
#: ``vapour.refactor_every = 0`` (auto): above this many pores the interval grows as
#: sqrt(pores / AUTO_PORES), up to AUTO_MAX_INTERVAL events (see :func:`refactor_interval`)
AUTO_PORES = 10_000
AUTO_MAX_INTERVAL = 96
#: largest low-rank update (changed unknowns) before a refactorisation
MAX_UPDATE = 192
#: ``vapour.radius_tolerance``: a set_radii whose moved throats would bring more than this
#: many unknowns that were air in the kept factor into the update (each a solve with that
#: factor, in batches of SOLVE_BATCH) renews the factor instead: at 100 x 100 three columns
#: in one solve cost 110-166 us and a refactorisation 1.0-3.0 ms
#: (benchmarks/factorisation_parts.py), so 64 such unknowns cost about one refactorisation,
#: and an update that grows by that much in one event reaches MAX_UPDATE within a few.
#: Strongly deforming runs meet it (100 x 100, eps0 0.005: a median of 105 such unknowns
#: an event; the bound took the run to 0.65-0.79 of its time, 32-96 alike within the
#: noise, README Benchmarks); the default scene's events bring at most 64
MAX_JOINS = 64
#: with netmodel._cholmod: as soon as an event's pore has emptied and the next evaluation
#: refactorises (every event of an exact deformable run; an update due by its age or size
#: on the others), begin the next factorisation's symbolic analysis on a thread of its
#: own, while the event's curvatures, mechanics (and the next pattern) run
#: (IncrementalVapour._begin_analysis; the same factor; benchmarks/kept_factor.py
#: --interleave, modes binding and background). ``NETMODEL_WORK_AHEAD=0`` in the
#: environment turns it off (the analysis then runs at the factorisation, on the run's own
#: thread). (The kept-factor solves of an
#: emptied pore's air neighbours, begun the same way on the radius-tolerance path, were
#: tried and gained nothing benchmarks/kept_factor.py --interleave could show; not kept)
WORK_AHEAD = os.environ.get("NETMODEL_WORK_AHEAD", "1") != "0"
#: CHOLMOD: unknowns put in front of the kept elimination order (see :class:`_KeptOrder`)
#: before a fresh fill-reducing ordering is computed (100 x 100 `paper`: 16, 64 and 256
#: cost the same within the noise of a loaded machine; 1024 left 2.6x the fill)
ORDER_RENEW_AFTER = 128


def _sksparse_available() -> bool:
    """Is scikit-sparse's CHOLMOD importable (and built against this numpy)?"""
    try:
        from sksparse.cholmod import cholesky  # noqa: F401
    except (ImportError, ValueError):  # absent, or built against another numpy
        return False
    return True


def cholmod_available() -> bool:
    """Can CHOLMOD factorise here: through netmodel._cholmod (built where
    libsuitesparse-dev's headers were found) or scikit-sparse? Either gives the same
    factors, orders and solves bit for bit (tests/test_kept_factor.py)."""
    return compiled.cholmod is not None or _sksparse_available()


def uses_cholmod(backend: str) -> bool:
    """Does ``vapour.factorisation = backend`` factorise with CHOLMOD?"""
    return backend == "cholmod" or (backend == "auto" and cholmod_available())


class _Factor:
    """A sparse factorisation with one method, ``solve(rhs)``.

    ``backend``: "cholmod" (scikit-sparse; the matrix is symmetric positive definite, so a
    simplicial Cholesky factor, measured ~2.5x faster to build than SuperLU's LU here, see
    benchmarks/engine_speed.py), "superlu" (scipy), or "auto" (CHOLMOD when importable,
    else SuperLU). ``name`` says which one ran. ``ordering`` (CHOLMOD): "default" (its
    fill-reducing choice, AMD here) or "natural" for a matrix already in elimination order
    (then only its lower triangle is read).
    """

    def __init__(self, matrix: sp.csc_matrix, backend: str = "auto", ordering: str = "default"):
        if not np.all(np.isfinite(matrix.data)):
            raise _non_finite(matrix)
        #: the kept factor's solves of unit vectors read at a few rows (see REACH_SOLVES), or
        #: None: not a kept factor of netmodel._cholmod
        self.unit = None
        failures: tuple = (RuntimeError, ArithmeticError)  # SuperLU: "exactly singular"
        try:
            if uses_cholmod(backend) and not _sksparse_available():  # netmodel._cholmod
                chm = compiled.cholmod
                failures += (chm.CholmodFailure,)  # e.g. not positive definite
                self.name, self.route = "cholmod", "netmodel._cholmod"
                import scipy.sparse as sp

                lower = sp.tril(matrix, format="csc")
                lower.sort_indices()
                self._f = chm.analyse(lower.indptr.astype(np.int32),
                                      lower.indices.astype(np.int32), lower.shape[0],
                                      reorder=ordering != "natural")
                self._f.factorise(np.ascontiguousarray(lower.data, dtype=float))
            elif uses_cholmod(backend):
                from sksparse.cholmod import CholmodError, cholesky

                failures += (CholmodError,)  # e.g. not positive definite
                self.name, self.route = "cholmod", "scikit-sparse"
                self._f = cholesky(matrix, mode="simplicial", ordering_method=ordering)
            else:
                from scipy.sparse.linalg import splu  # not imported where CHOLMOD runs

                self.name, self.route = "superlu", "-"
                self._f = splu(matrix, permc_spec="MMD_AT_PLUS_A")
        except failures as exc:
            raise _not_factorised(self.name, exc, matrix) from None

    @classmethod
    def kept(cls, symbolic, data: np.ndarray, matrix) -> "_Factor":
        """The kept factor through :mod:`netmodel._cholmod`: ``symbolic`` (the analysis of
        the kept order's pattern, perhaps still running) factorised with the values
        ``data``; ``matrix()`` gives the matrix for a failure's message. The same factor,
        and the same failures, as ``_Factor(matrix(), "cholmod", ordering="natural")``."""
        chm = compiled.cholmod
        self = cls.__new__(cls)
        self.name, self.route = "cholmod", "netmodel._cholmod"
        try:
            symbolic.factorise(data)
        except chm.NonFinite:
            raise _non_finite(matrix()) from None
        except chm.CholmodFailure as exc:
            raise _not_factorised("cholmod", exc, matrix()) from None
        self._f = self.unit = symbolic
        return self

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        return self._f(rhs) if self.name == "cholmod" else self._f.solve(rhs)


class VapourFailure(SolverError):
    """The vapour system of a pattern cannot be solved (singular or not positive definite:
    conductances far apart, e.g. after deformation moved throat radii by many orders)."""


def _non_finite(matrix) -> VapourFailure:
    """The failure of a conductance matrix with a non-finite value."""
    return VapourFailure("the vapour conductance matrix holds non-finite values "
                         f"({_radius_hint(matrix)})")


def _not_factorised(name: str, exc: Exception, matrix) -> VapourFailure:
    """The failure of backend ``name``'s factorisation of ``matrix`` (its error ``exc``)."""
    return VapourFailure(f"the vapour system cannot be factorised ({name}: "
                         f"{' '.join(str(exc).split())}; {_radius_hint(matrix)})")


def _radius_hint(matrix) -> str:
    data = np.abs(matrix.data[np.isfinite(matrix.data) & (matrix.data != 0)])
    if data.size == 0:
        return "no finite conductance"
    return (f"conductances span {data.min():.3g} .. {data.max():.3g}: throat radii out of "
            f"scale, e.g. moved by the mechanics")


def refactor_interval(refactor_every: int, n_pores: int) -> int:
    """Events between refactorisations of the kept factor: ``refactor_every``, or for 0
    (auto) REFACTOR_EVERY (32) up to AUTO_PORES (100 x 100) pores and
    32 sqrt(pores / 10^4) above, at most AUTO_MAX_INTERVAL (96). A factorisation's cost
    grows faster with the lattice than an event's update (whose dense capacitance solve
    grows with the update's size, not the lattice's), so larger lattices refactorise less
    often: rigid whole command to breakthrough, 200 x 200: 32 / 64 / 96 / 128 events took
    48.6 / 42.8 / 40.6 / 46.0 s; 283 x 283: 96 took 0.82 of 32's time per event; 400 x 400:
    96 and 128 took the same within the noise (191.0 and 186.2 s; README, Benchmarks).
    Only the cost depends on it, not the answer (beyond rounding)."""
    if refactor_every > 0:
        return refactor_every
    scaled = round(REFACTOR_EVERY * math.sqrt(n_pores / AUTO_PORES))
    return min(AUTO_MAX_INTERVAL, max(REFACTOR_EVERY, scaled))


def make_vapour(network: Network, prefactor: float, liquid, r_v, r_h, solver: str = "incremental",
                refactor_every: int = 0, radius_tolerance: float = 0.0,
                factorisation: str = "auto", kernels=None):
    """The vapour solver a scene names (``vapour.*``), bound to the pattern arrays;
    ``kernels``: :mod:`netmodel.kernels` for a deformable run, or None."""
    if solver == "direct":
        return DirectVapour(network, prefactor, liquid, r_v, r_h)
    return IncrementalVapour(network, prefactor, liquid, r_v, r_h,
                             refactor_every=refactor_every, radius_tolerance=radius_tolerance,
                             backend=factorisation, kernels=kernels)



def _csc_checked(data, indices, indptr, n: int) -> sp.csc_matrix:
    """SciPy's constructor: an n x n CSC matrix of these arrays (32-bit indices, sorted)."""
    import scipy.sparse as sp

    matrix = sp.csc_matrix((data, indices, indptr), shape=(n, n))
    matrix.has_sorted_indices = True
    return matrix


def _csc_direct(data, indices, indptr, n: int) -> sp.csc_matrix:
    """The same matrix with the arrays set directly: SciPy's constructor checks and
    converts them (about 16 us a call here, and several times that inside a run, where its
    Python code is cold), which arrays built by this module in the right dtypes and order
    do not need. It sets attributes that SciPy keeps private, so :func:`csc_from_arrays`
    uses it only after checking that it gives what the constructor gives."""
    import scipy.sparse as sp

    matrix = sp.csc_matrix.__new__(sp.csc_matrix)
    matrix.data, matrix.indices, matrix.indptr = data, indices, indptr
    matrix._shape = (n, n)
    matrix.maxprint = 50
    matrix._has_sorted_indices = True
    return matrix


def _direct_works() -> bool:
    """Does :func:`_csc_direct` give the constructor's matrix with this SciPy (its shape,
    format, arrays, products and conversions)? Checked once, on a small matrix."""
    data = np.array([4.0, -1.0, 4.0, -1.0, 4.0])
    indices = np.array([0, 1, 1, 2, 2], dtype=np.int32)
    indptr = np.array([0, 2, 4, 5], dtype=np.int32)
    try:
        a, b = _csc_checked(data, indices, indptr, 3), _csc_direct(data, indices, indptr, 3)
        x = np.array([1.0, 2.0, 3.0])
        return (type(a) is type(b) and a.shape == b.shape and a.format == b.format == "csc"
                and a.nnz == b.nnz and a.dtype == b.dtype and b.has_sorted_indices
                and b.indices.dtype == a.indices.dtype and b.indptr.dtype == a.indptr.dtype
                and np.array_equal(a @ x, b @ x) and np.array_equal(a.toarray(), b.toarray())
                and (a != b).nnz == 0)
    except Exception:  # noqa: BLE001 - any failure: SciPy's internals differ
        return False


#: how the kept factor's matrix is built: directly where that gives the constructor's
#: matrix with the SciPy installed (tests/test_incremental.py checks it does here)
csc_from_arrays = None


def _csc(data, indices, indptr, n: int) -> sp.csc_matrix:
    """An n x n CSC matrix of arrays in SciPy's dtypes (float64 values, int32 indices and
    pointers, rows sorted in each column), by :data:`csc_from_arrays`."""
    global csc_from_arrays
    if csc_from_arrays is None:
        csc_from_arrays = _csc_direct if _direct_works() else _csc_checked
    return csc_from_arrays(data, indices, indptr, n)


class _KeptOrder:
    """The lower triangle of A on the air unknowns, in an elimination order kept from one
    factorisation to the next (CHOLMOD only), so that most factorisations skip the
    fill-reducing ordering (AMD, ~45 % of a factorisation at 100 x 100) and the matrix
    assembly is three gathers.

    The order is AMD's at a renewal; an unknown that became air since is put in front of
    it (eliminated first: its <= 4 air neighbours gain at most 6 fill entries). Putting a
    column in front of the lower triangle's CSC arrays leaves every other column as it is
    (its new entries lie in the new column), so the arrays are kept in buffers filled from
    their end, and a factorisation reads their tails. ``rank`` numbers the unknowns
    downwards from ``2 n`` so that a column put in front gets the next lower number.

    Each stored entry names its entry in the lattice pattern of
    :meth:`IncrementalVapour._air_matrix`, whose values it takes; A is symmetric, so a
    column's values are its row's.
    """

    def __init__(self, lattice_indptr: np.ndarray, entry_col: np.ndarray, n: int):
        self.lattice_indptr, self.entry_col, self.n = lattice_indptr, entry_col, n
        size = len(entry_col)
        # the CSC index arrays are kept as 32-bit integers, the width SciPy stores them in
        # (int64 ones are checked and narrowed at every construction)
        if 2 * n + 2 > np.iinfo(np.int32).max or size > np.iinfo(np.int32).max:
            raise ValueError("the vapour system is too large for 32-bit sparse indices")
        self.rows = np.zeros(size, dtype=np.int32)  #: absolute rank of each stored entry
        self.entry = np.zeros(size, dtype=np.int32)  #: its lattice-pattern entry
        self.column_start = np.zeros(2 * n + 2, dtype=np.int32)  #: per absolute rank
        self.rank = np.full(n, -1, dtype=np.int64)  #: absolute rank per unknown, -1 = liquid
        self.order: np.ndarray | None = None  #: unknowns in elimination order (None: none yet)
        self.prepended = 0  #: unknowns put in front since the last renewal
        self._sources = self._diag = None  #: see :meth:`tables`

    def renew(self, order: np.ndarray, prepended: int = 0) -> None:
        """Build the arrays for elimination order ``order`` (unknowns); the first
        ``prepended`` of them count as put in front since the last renewal."""
        n = self.n
        self.rank[:] = -1
        self.first = 2 * n - len(order)  #: absolute rank of the first column
        self.rank[order] = np.arange(self.first, 2 * n)
        # every column at once, as _put_in_front would build them one by one from the back
        entry_row = np.repeat(np.arange(n), np.diff(self.lattice_indptr))
        column, row = self.rank[entry_row], self.rank[self.entry_col]
        lower = np.flatnonzero((column >= 0) & (row >= column))
        lower = lower[np.argsort(column[lower] * (2 * n + 1) + row[lower], kind="stable")]
        self.start = len(self.entry_col) - len(lower)  #: the stored entries are rows[start:]
        self.rows[self.start:] = row[lower]
        self.entry[self.start:] = lower
        counts = np.bincount(column[lower] - self.first, minlength=len(order))
        self.column_start[self.first] = self.start
        self.column_start[self.first + 1:2 * n + 1] = self.start + np.cumsum(counts)
        self.order = np.array(order, dtype=np.int64)
        self.prepended = prepended
        # the gathered tables of :meth:`tables` are rebuilt at their next use
        self._sources = self._diag = None

    def _put_in_front(self, node: int) -> None:
        self.first -= 1
        self.rank[node] = self.first
        entries = np.arange(self.lattice_indptr[node], self.lattice_indptr[node + 1])
        ranks = self.rank[self.entry_col[entries]]
        low = ranks >= self.rank[node]  # the lower triangle: this rank or later ones
        entries, ranks = entries[low], ranks[low]
        by_rank = np.argsort(ranks)
        k = len(entries)
        self.start -= k
        self.rows[self.start:self.start + k] = ranks[by_rank]
        self.entry[self.start:self.start + k] = entries[by_rank]
        self.column_start[self.rank[node]] = self.start

    def put_in_front(self, nodes: np.ndarray) -> None:
        """Unknowns ``nodes`` became air: eliminate them first, the last one first."""
        if len(nodes) == 0:  # the order as it is (not copied)
            return
        fast = compiled.events
        if fast is not None:  # the same columns, compiled
            self.first, self.start = fast.put_in_front(
                np.asarray(nodes, dtype=np.int64), self.lattice_indptr, self.entry_col,
                self.rank, self.rows, self.entry, self.column_start, self.first, self.start)
        else:
            for node in nodes:
                self._put_in_front(int(node))
        self.order = np.concatenate([np.asarray(nodes, dtype=np.int64)[::-1], self.order])
        self.prepended += len(nodes)

    def mark(self) -> tuple:
        """The order as it stands, for :meth:`undo`."""
        return self.first, self.start, self.order, self.prepended

    def undo(self, mark: tuple) -> None:
        """Take back the unknowns put in front since :meth:`mark` gave ``mark`` (their
        columns lie below the marked start in the buffers, which nothing else reads)."""
        first, start, order, prepended = mark
        self.rank[self.order[:len(self.order) - len(order)]] = -1
        self.first, self.start, self.order, self.prepended = first, start, order, prepended
        if self._sources is not None:  # gathered tables below the marked start are stale
            self._tables_start = max(self._tables_start, start)
            self._tables_first = max(self._tables_first, first)

    def matrix(self, lattice_data: np.ndarray) -> sp.csc_matrix:
        """The lower triangle of A in the kept order, values from ``lattice_data``."""
        return self.csc(lattice_data[self.entry[self.start:]])

    def csc(self, data: np.ndarray) -> sp.csc_matrix:
        """The lower triangle of A in the kept order with ``data`` per stored entry."""
        return _csc(data, *self.pattern(), 2 * self.n - self.first)

    def pattern(self) -> tuple[np.ndarray, np.ndarray]:
        """(indices, indptr) of the lower triangle's CSC arrays in the kept order (32-bit;
        the rows of a column are sorted by construction, see renew, _put_in_front)."""
        return self.rows[self.start:] - np.int32(self.first), self.indptr()

    def indptr(self) -> np.ndarray:
        """Column pointers of the stored entries (the kept order's CSC ``indptr``)."""
        return self.column_start[self.first:2 * self.n + 1] - np.int32(self.start)

    def stored_entries(self) -> np.ndarray:
        """The lattice-pattern entry of every stored entry, in CSC order."""
        return self.entry[self.start:]

    def tables(self, entry_source: np.ndarray, diag_throat: np.ndarray,
               diag_other: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``entry_source`` of every stored entry (CSC order), and the rows of
        ``diag_throat`` and ``diag_other`` (per unknown, (n, 4)) of every column's unknown
        (elimination order): the tables a factorisation's values are written from, gathered
        so that it reads them in order (in a run they are cold in the cache, and gathering
        them through the lattice numbering entry by entry cost more than the arithmetic).

        Each is kept in a buffer by absolute position (stored entry or rank), filled from
        its end like the CSC arrays: a column put in front adds only its own rows, gathered
        at the first use after it; a renewal rebuilds them."""
        if self._sources is None:
            self._sources = np.empty(len(self.entry), dtype=np.int32)
            self._diag = (np.empty((2 * self.n, 4), dtype=np.int32),
                          np.empty((2 * self.n, 4), dtype=np.int32))
            self._tables_start, self._tables_first = len(self.entry), 2 * self.n
        start, first = self.start, self.first
        if start < self._tables_start:
            stop = self._tables_start
            self._sources[start:stop] = entry_source[self.entry[start:stop]]
            self._tables_start = start
        if first < self._tables_first:
            unknowns = self.order[:self._tables_first - first]
            self._diag[0][first:self._tables_first] = diag_throat[unknowns]
            self._diag[1][first:self._tables_first] = diag_other[unknowns]
            self._tables_first = first
        end = 2 * self.n
        return (self._sources[start:], self._diag[0][first:end], self._diag[1][first:end])


#: the low-rank update's solves with a kept factor of netmodel._cholmod, A0^-1 e_j for an
#: unknown j that joins S, are read only at the unknowns of S and at A0's fronts
#: (IncrementalVapour._touch); ``Factor.unit_solve`` computes them there only: the forward
#: solve on j's path to the root of the elimination tree, the backward one on the ancestors
#: of the rows read, in CHOLMOD's groups and order, so the same numbers bit for bit
#: (tests/test_kept_factor.py). psi0's solve at a factorisation (b zero but at the BL
#: cells, eliminated last) begins its forward solve at b's first nonzero
#: (``Factor.solve_tail``, the same numbers). False: CHOLMOD's whole solves for both
#: (benchmarks/kept_factor.py compares the two)
REACH_SOLVES = True
#: right-hand sides solved together with the kept CHOLMOD factor when several unknowns join
#: the update set at once: CHOLMOD's solves of up to three of them give each column bit
#: for bit as a solve of its own (checked by tests/test_incremental.py), four or more do
#: not; three cost about 0.6 of three single solves (benchmarks/factorisation_parts.py)
SOLVE_BATCH = 3
#: entries of an emptied pore's change of A at most: 5 per throat (an air-air link's 4 and
#: the other end's former meniscus) and its liquid row
EMPTIED_ENTRIES = 4 * 5 + 1


class IncrementalVapour:
    """psi at the menisci of a changing pattern: one kept factorisation + low-rank updates.

    The unknowns are every pore and the nx cells of the first BL row (condensed exactly,
    see :func:`bl_schur`); a liquid pore is a decoupled diagonal row (psi = 0). The matrix
    A of the current pattern differs from the factorised A0 only on the set S of unknowns
    touched by the pores emptied (and throats changed) since the factorisation, on the
    block S x S: A = A0 + E_S D E_S^T. Then (Woodbury, in the capacitance form that needs
    no inverse of D)

        psi = psi0 - W (I + D G)^-1 D psi0[S],   psi0 = A0^-1 b,  W = A0^-1 E_S,  G = W[S]

    where the column of W of an unknown that was a liquid pore in A0 is simply its unit
    vector (its row of A0 is the identity), so only unknowns that were already air need a
    solve with the kept factor. W itself is not stored: each unknown's solve, when it joins
    S, gives its column (and by symmetry its row) of G, and its column at the unknowns
    psi can be asked for until the next factorisation (the air ends of A0's menisci, since
    pores only empty; see :meth:`_front_rows`), so that W z needs no solve. (Storing all
    of W, n x 192 doubles, cost more in strided writes and clearing than one more solve
    per evaluation: dropping it took 100 x 100 rigid to S = 0.05 to 0.93x the wall time;
    kept as contiguous rows of W^T over every unknown, the default command took 1.06x.)
    psi is evaluated only where rates are needed (in front of the menisci), with 0.78
    solves an event in the default run. The factor is renewed every
    ``refactor_every`` events, when S grows past ``max_update`` unknowns, or when throat
    radii change (``set_radii``).

    The answer equals a direct solve up to rounding (tested to 1e-12 relative on the
    meniscus rates of whole runs).
    """

    def __init__(self, network: Network, prefactor: float, liquid: np.ndarray,
                 r_v: np.ndarray, r_h: np.ndarray, *, refactor_every: int = 0,
                 max_update: int = MAX_UPDATE, backend: str = "auto",
                 radius_tolerance: float = 0.0, kernels=None):
        self.network = net = network
        #: compiled kernels (:mod:`netmodel.kernels`) for the refactorisations of a
        #: deformable run, or None (NumPy; the same numbers)
        self.kernels = kernels
        self.prefactor = prefactor
        #: events between refactorisations (``refactor_every``; 0: by lattice size)
        self.refactor_every = refactor_interval(refactor_every, net.ny * net.nx)
        self.radius_tolerance = radius_tolerance
        self.max_update = max_update
        self.backend = backend
        ny, nx = net.ny, net.nx
        self.n_pores = n_pores = ny * nx
        self.n = n = n_pores + nx
        a = net.a
        g_cell = prefactor * 4 * a * a / (2 * a)
        g_edge = prefactor * 4 * a * a / a
        # A liquid pore's row is g_cell times the identity: the same scale as the
        # conductances that replace it when the pore empties, so the update does not
        # cancel a 1 against numbers 1e13 smaller
        self.liquid_diagonal = g_cell
        bl_matrix, bl_rhs = bl_schur(nx, net.bl_rows, g_cell, g_edge)
        bi, bj = np.meshgrid(np.arange(nx), np.arange(nx), indexing="ij")
        self._bl = (bi.ravel() + n_pores, bj.ravel() + n_pores, bl_matrix.ravel())
        self.rhs = np.zeros(n)
        self.rhs[n_pores:] = bl_rhs
        # throats as numbered by Topology; each unknown's (<= 4) throats
        topo = Topology(net)
        self.t_u, self.t_w = topo.throat_upper, topo.throat_lower
        self.adjacent = np.full((n, 4), -1, dtype=np.int64)
        self.adjacent[:n_pores] = topo.pore_throat
        self.adjacent[n_pores:, 0] = np.arange(nx)  # BL cell i: top-face throat i
        self.factorisations = 0
        self.solves = 0
        self._build_pattern()
        #: CHOLMOD's kept elimination order (None: SuperLU)
        self._kept = _KeptOrder(self._lattice_indptr, self._pattern[2], n) \
            if uses_cholmod(backend) else None
        if self._kept is not None:
            self._build_direct_values()
        #: exact deformable runs: the radii move every event and each set_radii renews the
        #: factor, so an emptied pore only marks it stale (set by the first set_radii)
        self._radii_renew = False
        self._emptied: list[int] | None = None
        #: (analysis, kept-order mark, emptied) of :meth:`_begin_analysis`, or None
        self._analysis = None
        self._others = np.empty(4, dtype=np.int64)  #: an emptied pore's air neighbours
        #: set_radii's scratch with the compiled loops: the changed throats, and a mark per
        #: unknown (all 0 between calls) for their air ends
        self._changed_buffer = np.empty(self.t_u.size, dtype=np.int64)
        self._mark = np.zeros(n, dtype=np.uint8)
        self._set_base(liquid, np.concatenate([r_v.ravel(), r_h.ravel()]))

    # ------------------------------------------------------------------ base
    def _node_air(self, liquid_flat: np.ndarray) -> np.ndarray:
        return np.concatenate([~liquid_flat, np.ones(self.network.nx, dtype=bool)])

    def _throat_terms(self, throats, air, radius):
        """What each of ``throats`` contributes to A for occupancy ``air`` (per node) and
        radii ``radius`` (m, per throat): (u, w, g, both, menisci_u, menisci_w) = its two
        ends as unknowns, its conductance g (l = 2a), whether it links two air nodes, and
        whether it holds a meniscus with the air on the u or on the w side.

        An air-air link puts g on both diagonals and -g off them; a meniscus puts 2g
        (l = a) on its air side's diagonal.
        """
        u, w = self.t_u[throats], self.t_w[throats]
        g = self._link_conductance(radius[throats])
        au, aw = air[u], air[w]
        return u, w, g, au & aw, au & ~aw, ~au & aw

    def _link_conductance(self, radius: np.ndarray) -> np.ndarray:
        """g = rho_v_sat D pi r^2 / (2a) (kg/s per unit psi) of throats of radius r (m)."""
        return self.prefactor * np.pi * radius ** 2 / (2.0 * self.network.a)

    def _contributions(self, throats, air, radius):
        """The non-zero matrix entries (rows, cols, values) of ``throats`` (see
        :meth:`_throat_terms` for the arguments and the rule)."""
        u, w, g, both, menisci_u, menisci_w = self._throat_terms(throats, air, radius)
        gb = g[both]
        rows = np.concatenate([u[both], w[both], u[both], w[both], u[menisci_u], w[menisci_w]])
        cols = np.concatenate([u[both], w[both], w[both], u[both], u[menisci_u], w[menisci_w]])
        vals = np.concatenate([gb, gb, -gb, -gb, 2 * g[menisci_u], 2 * g[menisci_w]])
        return rows, cols, vals

    def _set_base(self, liquid: np.ndarray, radius: np.ndarray) -> None:
        """Factorise the matrix of this pattern and radii; clear the update.

        Only the air unknowns are factorised (the liquid rows of A0 are diagonal):
        ``self._compact`` maps an unknown to its row in the factor (-1 for liquid).
        """
        liquid_flat = liquid.ravel().copy()
        air = self._node_air(liquid_flat)
        symbolic_early = False
        if self._kept is not None:
            # begun when the pore emptied: the order is extended already (_emptied empty,
            # so that _kept_order leaves it as it is)
            symbolic = self._take_analysis()
            symbolic_early = symbolic is not None
            kept = self._kept_order(air, radius, self._emptied)
            self.factor = self._kept_factor(air, radius, symbolic)
            air_nodes = kept.order
            compact = None  # numbered when an update first needs it (see compact)
        else:
            air_nodes = np.flatnonzero(air)
            compact = self._numbering(air_nodes)
            self.factor = _Factor(self._air_matrix(air, self._lattice_values(air, radius),
                                                   compact), self.backend)
        self.backend_name = self.factor.name
        #: how the last factorisation reached CHOLMOD (see /timing@vapour_cholmod)
        self.cholmod_route = self.factor.route + (", early analysis" if symbolic_early else "")
        self.factorisations += 1
        self._compact, self._air_nodes = compact, air_nodes
        #: the pores emptied since this factorisation, in order (None: not known, after a
        #: restore), so that the next one need not search the lattice for them
        self._emptied: list[int] | None = []
        self.base_air = air
        # not copied: the radii handed to a factorisation are never written into later
        # (set_radii and restore give new arrays, and so does the caller of set_radii)
        self.base_radius = radius
        self.psi0 = np.zeros(self.n)
        unit = self.factor.unit if REACH_SOLVES else None  # b is zero but at the BL cells
        self.psi0[air_nodes] = self.factor.solve(self.rhs[air_nodes]) if unit is None \
            else unit.solve_tail(self.rhs[air_nodes])
        self.solves += 1
        self.liquid = liquid_flat.copy()
        self.air = air.copy()  #: per unknown, air (or a BL cell) in the current pattern
        self.radius = self.base_radius  #: the radii the current matrix uses, m
        self.actual_radius = self.base_radius  #: the throats' radii, m
        self.events = 0
        self._stale = False  #: a refactorisation is due before the next evaluation
        self._pending: list[int] = []  #: unknowns to join S before the next evaluation
        if hasattr(self, "position"):  # only _touch sets a position: those of S
            self.position[self.update_nodes] = -1
        else:
            self.position = np.full(self.n, -1, dtype=np.int64)
        self.update_nodes: list[int] = []
        self._changes: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        if not hasattr(self, "_g"):
            #: G = W[S] = E_S^T A0^-1 E_S (k x k, symmetric) in position order. W itself is
            # never stored: a new unknown's solve gives its column of G at the unknowns
            # already in S and, by symmetry, its row, and its column at the fronts (psi).
            # Every entry of G that is read was written since the factorisation
            self._g = np.zeros((self.max_update, self.max_update))
            self._d = np.zeros((self.max_update, self.max_update))
        else:  #: D = A - A0 on S x S (position order), accumulated from each change
            self._d[:self._used, :self._used] = 0.0
        self._used = 0
        #: per unknown of S (position order, the first len(update_nodes)), its row in the
        #: factor, or -1 for an unknown that is liquid in A0 (whose column of W is its unit
        #: vector / liquid_diagonal)
        self._s_row = np.empty(self.max_update, dtype=np.int64)
        #: W at the fronts of A0 (see :meth:`_front_rows`), built at the first update
        self._front = self._front_row = self._wf = None
        #: the positions in S of the unknowns air in A0 (the first _n_air)
        self._s_air = np.empty(self.max_update, dtype=np.int64)
        self._n_air = 0

    @property
    def compact(self) -> np.ndarray:
        """Per unknown, its row in the kept factor (-1 for liquid); numbered at first use
        after a factorisation (exact deformable runs refactorise at every event and never
        use it)."""
        if self._compact is None:
            self._compact = self._numbering(self._air_nodes)
        return self._compact

    def _numbering(self, nodes: np.ndarray) -> np.ndarray:
        """Per unknown, its place in ``nodes`` (-1 for the unknowns not in it)."""
        compact = np.full(self.n, -1, dtype=np.int64)
        compact[nodes] = np.arange(nodes.size)
        return compact

    def _kept_order(self, air: np.ndarray, radius: np.ndarray,
                    emptied: list[int] | None = None) -> _KeptOrder:
        """The elimination order for air set ``air``: the kept one with the unknowns that
        became air put in front, or AMD's for this matrix (radii ``radius``, m) after
        ORDER_RENEW_AFTER of them, before the first ordering, or when an ordered unknown
        is no longer air. ``emptied``: the pores emptied since the kept order was last
        extended, when ``air`` is that order's air set with them added (then the lattice
        is not searched: the same unknowns, in the same increasing order)."""
        kept = self._kept
        if kept.order is not None:
            if emptied is not None:  # air only grew, by these pores
                new, still_air = np.sort(np.array(emptied, dtype=np.int64)), True
            else:
                new = np.flatnonzero(air & (kept.rank < 0))
                still_air = bool(np.all(air[kept.order]))
            if kept.prepended + new.size <= ORDER_RENEW_AFTER and still_air:
                kept.put_in_front(new)
                return kept
        air_nodes = np.flatnonzero(air)
        chm = compiled.cholmod
        if chm is not None:  # CHOLMOD's order, as scikit-sparse's analyze gives it (of the
            # pattern alone)
            _, indices, indptr = self._air_arrays(air, None, self._numbering(air_nodes))
            order = chm.fill_reducing_order(indptr.astype(np.int32), indices.astype(np.int32),
                                            len(indptr) - 1)
        else:
            from sksparse.cholmod import analyze

            matrix = self._air_matrix(air, self._lattice_values(air, radius),
                                      self._numbering(air_nodes))
            order = analyze(matrix, mode="simplicial").P()
        kept.renew(air_nodes[order])
        return kept

    def _build_pattern(self) -> None:
        """The sparsity pattern of A on all unknowns (every throat's four entries and the
        BL block), sorted by (row, column) once: ``_pattern`` = (for each of those
        entries its place in the pattern, the pattern's rows, its columns)."""
        n, u, w = self.n, self.t_u, self.t_w
        bl_r, bl_c, _ = self._bl
        keys = np.concatenate([u * n + w, w * n + u, u * n + u, w * n + w, bl_r * n + bl_c])
        unique, inverse = np.unique(keys, return_inverse=True)
        rows = unique // n
        self._pattern = (inverse, rows, unique % n)
        self._values = np.concatenate([np.zeros(4 * len(u)), self._bl[2]])
        self._lattice_indptr = np.searchsorted(rows, np.arange(n + 1))

    def _build_direct_values(self) -> None:
        """Tables for :meth:`_kept_values`: each unknown's throats in the order in which
        the lattice pattern sums its diagonal (those it is the first end of, by throat
        number, then those it is the second end of; padded with a throat number past the
        last, whose conductance is 0; (n, 4), unknown by slot, 32-bit like every index
        table the factorisations read), the unknown at each one's
        other end, the condensed BL block's diagonal, and per lattice-pattern entry where
        an off-diagonal value comes from: throat t (-g_t), BL entry b (its constant), or
        nothing (a diagonal)."""
        n, u, w = self.n, self.t_u, self.t_w
        n_throats = len(u)
        ends, others = np.concatenate([u, w]), np.concatenate([w, u])
        throats = np.concatenate([np.arange(n_throats)] * 2)
        order = np.argsort(ends, kind="stable")
        ends, others, throats = ends[order], others[order], throats[order]
        slot = np.arange(ends.size) - np.searchsorted(ends, ends)
        self._diag_throat = np.full((n, 4), n_throats, dtype=np.int32)
        self._diag_other = np.zeros((n, 4), dtype=np.int32)
        self._diag_throat[ends, slot] = throats
        self._diag_other[ends, slot] = others
        bl_r, bl_c, bl_v = self._bl
        self._bl_diagonal = np.zeros(n)
        self._bl_diagonal[bl_r[bl_r == bl_c]] = bl_v[bl_r == bl_c]
        inverse, rows, _ = self._pattern
        n_bl = len(bl_v)
        no_source = n_throats + n_bl  # the zero at the end of the sources
        source = np.full(len(rows), no_source, dtype=np.int32)
        source[inverse[:n_throats]] = np.arange(n_throats)
        source[inverse[n_throats:2 * n_throats]] = np.arange(n_throats)
        off = bl_r != bl_c
        source[inverse[4 * n_throats:][off]] = n_throats + np.flatnonzero(off)
        self._entry_source = source

    def _kept_matrix(self, air: np.ndarray, radius: np.ndarray) -> sp.csc_matrix:
        """The kept factor's matrix (the lower triangle of A on the air unknowns in the kept
        order) for occupancy ``air`` and radii ``radius`` (m): :meth:`_kept_values` in
        :meth:`_KeptOrder.csc`'s arrays. Compiled, all three arrays come from one pass over
        the kept order's gathered tables (:meth:`_KeptOrder.tables`), the same numbers bit
        for bit (tested)."""
        fast = compiled.events
        kept = self._kept
        if fast is None:
            return kept.csc(self._kept_values(air, radius))
        return _csc(*self._kept_arrays(air, radius), len(kept.order))  # rows sorted

    def _kept_arrays(self, air: np.ndarray, radius: np.ndarray):
        """The CSC arrays (data, indices, indptr) of :meth:`_kept_matrix`, compiled."""
        kept = self._kept
        sources, diag_throat, diag_other = kept.tables(self._entry_source, self._diag_throat,
                                                       self._diag_other)
        n_air = len(kept.order)
        data = np.empty(sources.size)
        indices = np.empty(sources.size, dtype=np.int32)
        indptr = np.empty(n_air + 1, dtype=np.int32)
        compiled.events.kept_arrays(
            radius, self.prefactor * np.pi, 2.0 * self.network.a, self._bl[2], sources,
            kept.rows[kept.start:], kept.first, kept.start, kept.column_start, diag_throat,
            diag_other, air, self._bl_diagonal, kept.order, data, indices,
            indptr)
        return data, indices, indptr

    def _kept_factor(self, air: np.ndarray, radius: np.ndarray, symbolic=None) -> _Factor:
        """The kept factor for occupancy ``air`` and radii ``radius`` (m) in the kept
        order: through :mod:`netmodel._cholmod` where built (``symbolic``: the pattern's
        analysis, begun when the pore emptied; else analysed here), else scikit-sparse."""
        chm = compiled.cholmod
        if chm is None or compiled.events is None:
            return _Factor(self._kept_matrix(air, radius), "cholmod", ordering="natural")
        data, indices, indptr = self._kept_arrays(air, radius)
        n_air = len(indptr) - 1
        if symbolic is None:
            symbolic = chm.analyse(indptr, indices, n_air)
        return _Factor.kept(symbolic, data, lambda: _csc(data, indices, indptr, n_air))

    # ------------------------------------------------------ early analysis
    def _begin_analysis(self) -> None:
        """A pore just emptied and the next evaluation refactorises (stale: an exact
        deformable run's radii move at every event, or the update is due by its age or
        size): put the pores emptied since the last factorisation in front of the kept
        order now, as that factorisation would (:meth:`_kept_order`), and start the
        symbolic analysis of the new pattern on a thread of its own, to run while the
        event's curvatures and mechanics move the radii (the analysis reads only the
        pattern; the factor is the same). Not where the order is due for renewal, nor
        without :mod:`netmodel._cholmod` or with WORK_AHEAD off."""
        chm, kept, emptied = compiled.cholmod, self._kept, self._emptied
        if (not WORK_AHEAD or chm is None or compiled.events is None or kept is None
                or kept.order is None or emptied is None
                or kept.prepended + len(emptied) > ORDER_RENEW_AFTER):
            return
        mark = kept.mark()
        kept.put_in_front(np.sort(np.array(emptied, dtype=np.int64)))
        indices, indptr = kept.pattern()
        self._analysis = (chm.analyse(indptr, indices, len(kept.order), background=True),
                          mark, emptied)
        self._emptied = []

    def _take_analysis(self):
        """The analysis :meth:`_begin_analysis` started (the kept order extended), or None."""
        analysis, self._analysis = self._analysis, None
        return None if analysis is None else analysis[0]

    def _drop_analysis(self) -> None:
        """Forget a started analysis and take the kept order back to what it was: another
        pore emptied before the factorisation (a restore renews the order instead)."""
        if self._analysis is not None:
            _, mark, emptied = self._analysis
            self._analysis = None
            self._kept.undo(mark)
            self._emptied = emptied

    def _kept_values(self, air: np.ndarray, radius: np.ndarray) -> np.ndarray:
        """The kept factor's stored entries (CHOLMOD, in its CSC order) for occupancy
        ``air`` and radii ``radius`` (m), written straight from the throat conductances.

        The same numbers as :meth:`_lattice_values` gathered through the kept order, bit
        for bit (the diagonal summed in the same order; tested), from a few contiguous
        gathers over the unknowns instead of a bincount over every lattice entry (0.27
        against 0.38 ms at 100 x 100, benchmarks/factorisation_parts.py). A stored entry
        joins two air unknowns, so an off-diagonal one is -g of its throat (or a BL
        constant); a diagonal one sums g per throat to an air neighbour and 2g per
        meniscus (l = a).
        """
        kept = self._kept
        # the same numbers in one compiled pass: the deformable run's kernels, else
        # netmodel._events (where built)
        compute = self.kernels.kept_values if self.kernels is not None else \
            compiled.kept_values if compiled.events is not None else None
        if compute is not None:
            return compute(radius, self.prefactor * np.pi, 2.0 * self.network.a, self._bl[2],
                           self._entry_source, kept.stored_entries(), self._diag_throat,
                           self._diag_other, air, self._bl_diagonal, kept.indptr()[:-1],
                           kept.order)
        g = self._link_conductance(radius)
        sources = np.concatenate([-g, self._bl[2], [0.0]])
        data = sources.take(self._entry_source.take(kept.stored_entries()))
        # the diagonal of every unknown (contiguous gathers beat a gather of table rows):
        # per throat g (air neighbour) or 2g (meniscus), exactly as 2 - air is 1 or 2
        c = np.append(g, 0.0).take(self._diag_throat.T)
        c *= 2.0 - air.take(self._diag_other.T)
        diagonal = c[0] + c[1]
        diagonal += c[2]
        diagonal += c[3]
        diagonal += self._bl_diagonal
        # a column's first stored entry is its diagonal
        data[kept.indptr()[:-1]] = diagonal.take(kept.order)
        return data

    def _lattice_values(self, air: np.ndarray, radius: np.ndarray) -> np.ndarray:
        """The values of A in the lattice pattern for occupancy ``air`` and radii
        ``radius`` (m); a liquid unknown's row and column are zero."""
        inverse, entry_row, _ = self._pattern
        _, _, g, both, menisci_u, menisci_w = self._throat_terms(slice(None), air, radius)
        # written into one kept buffer: fresh temporaries of this size cost more in page
        # faults than the arithmetic
        t = len(g)
        values = self._values
        link, link_w, diag_u, diag_w = (values[k * t:(k + 1) * t] for k in range(4))
        np.multiply(g, both, out=link)
        np.multiply(g, menisci_u, out=diag_u)
        diag_u *= 2.0
        diag_u += link
        np.multiply(g, menisci_w, out=diag_w)
        diag_w *= 2.0
        diag_w += link
        np.negative(link, out=link)
        link_w[:] = link
        return np.bincount(inverse, values, minlength=len(entry_row))

    def _air_matrix(self, air: np.ndarray, data: np.ndarray,
                    compact: np.ndarray) -> sp.csc_matrix:
        """A on the air unknowns (``compact`` numbers them, in increasing order) from its
        values ``data`` in the lattice pattern (:meth:`_lattice_values`: every throat's
        entries plus the condensed BL block, summed in a pattern sorted once, so that each
        factorisation costs one weighted bincount instead of a COO -> CSC conversion)."""
        import scipy.sparse as sp

        values, indices, indptr = self._air_arrays(air, data, compact)
        return sp.csc_matrix((values, indices, indptr), shape=(len(indptr) - 1,) * 2)

    def _air_arrays(self, air: np.ndarray, data: np.ndarray | None, compact: np.ndarray):
        """The CSC arrays (values, indices, indptr; int64) of :meth:`_air_matrix`, values
        None for ``data`` None (the pattern alone). A is symmetric, so its CSR arrays are
        its CSC arrays."""
        _, entry_row, entry_col = self._pattern
        keep = air[entry_row] & air[entry_col]  # a liquid row of A0 is not factorised
        n_air = int(np.count_nonzero(air))
        indptr = np.zeros(n_air + 1, dtype=np.int64)
        np.cumsum(np.bincount(compact[entry_row[keep]], minlength=n_air), out=indptr[1:])
        return None if data is None else data[keep], compact[entry_col[keep]], indptr

    # --------------------------------------------------------------- changes
    def _touch(self, nodes) -> None:
        """Add unknowns to the update set S, with their row and column of G = W[S]
        (W = A0^-1 E_S: one solve with the kept factor for an unknown that was air in A0;
        the unit vector / liquid_diagonal for one that was a liquid row). With CHOLMOD
        the solves of one call go SOLVE_BATCH right-hand sides at a time."""
        fast = compiled.events
        if fast is not None:  # the same selection, compiled
            nodes = np.asarray(nodes, dtype=np.int64)
            new, rows = np.empty(nodes.size, dtype=np.int64), np.empty(nodes.size, dtype=np.int64)
            n_new, n_rows = fast.join_update(nodes, self.position, len(self.update_nodes),
                                             self.base_air, self.compact, new,
                                             rows)
            new, rows = new[:n_new].tolist(), rows[:n_rows]
        else:
            new = []
            for node in nodes:
                if self.position[node] < 0:
                    self.position[node] = len(self.update_nodes) + len(new)
                    new.append(int(node))
            rows = [int(self.compact[node]) for node in new if self.base_air[node]]
        if not new:
            return
        solutions = []  # A0^-1 e_row for each of ``rows`` (the new unknowns air in A0)
        if self._wf is None:
            self._front_rows()
        unit = self.factor.unit
        batch = SOLVE_BATCH if self.factor.name == "cholmod" else 1
        for first in range(0, len(rows), batch):
            chunk = rows[first:first + batch]
            if unit is not None and REACH_SOLVES:  # the numbers at the rows read, fewer terms
                x = unit.unit_solve(np.asarray(chunk, dtype=np.int64))
                if first + batch < len(rows):  # the next chunk overwrites the workspace
                    x = x.copy()
                self.solves += len(chunk)
                solutions.extend(x[:, j] for j in range(len(chunk)))
                continue
            if unit is not None:  # whole solves: their rows are read at later unit solves too
                unit.reach_rows(np.asarray(chunk, dtype=np.int64))
            if len(chunk) == 1:
                e = np.zeros(self._air_nodes.size)
                e[chunk[0]] = 1.0
            else:
                e = np.zeros((self._air_nodes.size, len(chunk)))
                e[chunk, np.arange(len(chunk))] = 1.0
            x = self.factor.solve(e)
            self.solves += len(chunk)
            if len(chunk) == 1:
                solutions.append(x)
            else:
                solutions.extend(x[:, j] for j in range(len(chunk)))
        g = self._g
        wf, front_row = self._wf, self._front_row
        if fast is not None:  # the same entries of G and W, compiled
            k = len(self.update_nodes)
            self.update_nodes.extend(new)
            self._used, self._n_air = fast.fill_update(
                np.array(new, dtype=np.int64), self.base_air, self.compact,
                solutions, k, self._s_row, g, wf, front_row, self._n_air,
                1.0 / self.liquid_diagonal, self._s_air)
            return
        joined = 0  # the new unknowns air in A0 so far: their rows and solutions
        for node in new:
            k = len(self.update_nodes)
            self.update_nodes.append(node)
            self._used = k + 1
            if self.base_air[node]:
                x, self._s_row[k] = solutions[joined], rows[joined]
                joined += 1
                s_rows = self._s_row[:k + 1]
                column = np.where(s_rows >= 0, x[np.maximum(s_rows, 0)], 0.0)
                wf[self._n_air] = x[front_row]
                self._s_air[self._n_air] = k
                self._n_air += 1
            else:  # a liquid row of A0: A0^-1 e = e / liquid_diagonal
                self._s_row[k] = -1
                column = np.zeros(k + 1)
                column[k] = 1.0 / self.liquid_diagonal
            g[:k + 1, k] = column
            g[k, :k] = column[:k]

    def _front_rows(self) -> None:
        """The unknowns at which psi can be asked for until the next factorisation
        (``_front``), and the array their rows of W are filled into as unknowns join S
        (``_wf``: row m is the column of W, at these unknowns, of the m-th unknown of S
        that was air in A0; the column of one that was liquid in A0 is nonzero only at
        itself).

        psi is read in front of the menisci (:meth:`front_psi`): at the air end of a
        throat whose other end is liquid. An unknown that was air in A0 and is asked for
        now was therefore already in front of a meniscus in A0, since pores only empty:
        these are the air ends of A0's liquid-air throats. Every other unknown asked for
        became air since the factorisation and is in S with a unit column. With these
        rows W z needs no solve.
        """
        air, u, w = self.base_air, self.t_u, self.t_w
        fast = compiled.events
        if fast is not None:  # the same nodes, compiled
            front = np.empty(self.n, dtype=np.int64)
            front = front[:fast.front_nodes(u, w, air, self._mark, front)]
        else:
            front = np.unique(np.concatenate([u[air[u] & ~air[w]], w[~air[u] & air[w]]]))
        self._front = front
        self._front_pos = np.full(self.n, -1, dtype=np.int64)  #: place in _front, or -1
        self._front_pos[front] = np.arange(front.size)
        self._front_row = self.compact[front]
        self._wf = np.empty((self.max_update, front.size))
        if self.factor.unit is not None:  # rows its unit solves are read at (REACH_SOLVES)
            self.factor.unit.reach_rows(self._front_row)

    def _joins(self, nodes: np.ndarray) -> int:
        """How many of ``nodes`` (distinct unknowns) would join S with a solve: not in S
        yet, and air in the kept factor (see :meth:`_touch`)."""
        fast = compiled.events
        if fast is not None:  # the same count, compiled
            return fast.count_joins(nodes, self.position, self.base_air)
        return int(np.count_nonzero((self.position[nodes] < 0) & self.base_air[nodes]))

    def _due(self, extra: int) -> bool:
        """Is a refactorisation due (age, or the update would grow past max_update)?"""
        return (self._stale or self.events >= self.refactor_every
                or len(self.update_nodes) + len(self._pending) + extra > self.max_update)

    def empty(self, pore: int) -> None:
        """Pore ``pore`` (flat index) became air.

        Only the pore and its air neighbours join S: a throat from the pore to a liquid
        neighbour only adds a meniscus term to the pore's own diagonal.
        """
        self._drop_analysis()  # begun for an earlier pore: the order extends by both
        self.liquid[pore] = False
        self.air[pore] = True
        self.events += 1
        if self._emptied is not None:
            self._emptied.append(pore)
        if self._radii_renew:  # the next set_radii refactorises anyway: no update to build
            self._stale = True
            self._begin_analysis()
            return
        adjacent = self.adjacent[pore]
        throats = adjacent[adjacent >= 0]
        fast = compiled.events
        if fast is not None:  # the same neighbours in the same order, compiled
            buf = self._others
            others = buf[:fast.air_neighbours(pore, throats, self.t_u, self.t_w,
                                              self.air, buf)].tolist()
        else:
            others = np.where(self.t_u[throats] == pore, self.t_w[throats], self.t_u[throats])
            others = others[self.air[others]].tolist()
        if self._due(1 + len(others)):
            self._stale = True
            self._begin_analysis()  # the next factorisation's pattern is this one
            return
        self._pending.extend([pore, *others])
        self._changes.append(self._emptied_change(pore, throats))

    def _emptied_change(self, pore: int, throats: np.ndarray):
        """The change of A when liquid pore ``pore`` empties, its ``throats`` keeping the
        radii of the current matrix: the pore's throats with it air (after) minus with it
        liquid (before), and its liquid row (liquid_diagonal * identity) gone.

        (rows, cols, values) in the order of the general rule (:meth:`_contributions`
        with the pore air, then minus those with it liquid, then the liquid row: every
        term of one throat kind, throat by throat, then the next kind), so that D sums
        each entry's terms as that rule would, bit for bit (tested); built in plain
        Python (or compiled, ``netmodel._events.emptied_change``), because numpy's
        per-call cost dominates on <= 4 throats.
        """
        fast = compiled.events
        if fast is not None:
            rows = np.empty(EMPTIED_ENTRIES, dtype=np.int64)
            cols = np.empty(EMPTIED_ENTRIES, dtype=np.int64)
            values = np.empty(EMPTIED_ENTRIES)
            n = fast.emptied_change(pore, throats, self.t_u, self.t_w, self.radius,
                                    self.air, self.prefactor * np.pi,
                                    2.0 * self.network.a, self.liquid_diagonal, rows, cols,
                                    values)
            return rows[:n], cols[:n], values[:n]
        us, ws = self.t_u[throats].tolist(), self.t_w[throats].tolist()
        # _link_conductance's arithmetic in Python floats (the same operations, in order)
        scale, two_a = self.prefactor * np.pi, 2.0 * self.network.a
        air = self.air  # the pore is air already
        link_u, link_w, link_g = [], [], []
        after, after_g, before, before_g = [[], []], [[], []], [[], []], [[], []]
        for u, w, r in zip(us, ws, self.radius[throats].tolist()):
            g = scale * (r * r) / two_a
            au, aw = air[u], air[w]
            if au and aw:  # a link between two air unknowns
                link_u.append(u)
                link_w.append(w)
                link_g.append(g)
            # after: a meniscus on the pore's side where the other end is liquid; before
            # (the pore liquid): a meniscus on the other end's side where that end is air
            elif au:
                after[0].append(u)
                after_g[0].append(2.0 * g)
            elif aw:
                after[1].append(w)
                after_g[1].append(2.0 * g)
            if u != pore and au:
                before[0].append(u)
                before_g[0].append(-(2.0 * g))
            if w != pore and aw:
                before[1].append(w)
                before_g[1].append(-(2.0 * g))
        diagonal = after[0] + after[1] + before[0] + before[1] + [pore]
        rows = link_u + link_w + link_u + link_w + diagonal
        cols = link_u + link_w + link_w + link_u + diagonal
        values = (link_g + link_g + [-g for g in link_g] * 2 + after_g[0] + after_g[1]
                  + before_g[0] + before_g[1] + [-self.liquid_diagonal])
        return (np.array(rows, dtype=np.int64), np.array(cols, dtype=np.int64),
                np.array(values))

    def _record_change(self, throats, radius_before) -> None:
        """Queue the change of A on ``throats`` (their entries now minus their entries for
        ``radius_before``), to be added to D at the next evaluation (see :meth:`psi`)."""
        fast = compiled.events
        if fast is not None:  # the same entries in the same order, compiled
            size = 8 * throats.size
            rows, cols = np.empty(size, dtype=np.int64), np.empty(size, dtype=np.int64)
            values = np.empty(size)
            n = fast.radius_change(throats, self.t_u, self.t_w, self.radius, radius_before,
                                   self.air, self.prefactor * np.pi,
                                   2.0 * self.network.a, rows, cols, values)
            self._changes.append((rows[:n], cols[:n], values[:n]))
            return
        r1, c1, v1 = self._contributions(throats, self.air, self.radius)
        r0, c0, v0 = self._contributions(throats, self.air, radius_before)
        self._changes.append((np.concatenate([r1, r0]), np.concatenate([c1, c0]),
                              np.concatenate([v1, -v0])))

    def set_radii(self, r_v: np.ndarray, r_h: np.ndarray,
                  radius: np.ndarray | None = None) -> None:
        """Throat radii changed (deformation): ``r_v``, ``r_h`` (m); ``radius``, where the
        caller has it, the same radii by throat number (:meth:`Topology.radius`), kept
        without a copy (the caller never writes into it later).

        ``radius_tolerance = 0`` (exact): refactorise for the new conductances. Otherwise a
        throat keeps its conductance of the last factorisation until its radius has moved
        by more than that fraction of it; the throats past it enter the low-rank update.
        """
        self.actual_radius = np.concatenate([r_v.ravel(), r_h.ravel()]) if radius is None \
            else radius
        if self.radius_tolerance == 0.0:
            self.radius = self.actual_radius
            self._stale = True
            self._radii_renew = True
            return
        fast = compiled.events
        if fast is not None:  # the same radii, throats, ends and entries in one pass each
            effective = np.empty_like(self.actual_radius)
            changed = self._changed_buffer
            changed = changed[:fast.tolerance_radii(self.actual_radius, self.base_radius,
                                                    self.radius, self.radius_tolerance,
                                                    effective, changed)]
        else:
            moved = np.abs(self.actual_radius - self.base_radius) \
                > self.radius_tolerance * self.base_radius
            effective = np.where(moved, self.actual_radius, self.base_radius)
            changed = np.flatnonzero(effective != self.radius)
        previous, self.radius = self.radius, effective
        if changed.size == 0 or self._stale:
            return
        air = self.air
        if fast is not None:
            ends = np.empty(2 * changed.size, dtype=np.int64)
            ends = ends[:fast.air_ends(changed, self.t_u, self.t_w, air,
                                       self._mark, ends)]
        else:
            ends = np.concatenate([self.t_u[changed], self.t_w[changed]])
            ends = np.unique(ends[air[ends]])
        joins = self._joins(ends)  # the ends not in S yet: by these the update grows
        if self._due(joins) or joins > MAX_JOINS:
            self._stale = True
            return
        self._pending.extend(ends.tolist())
        self._record_change(changed, previous)

    def conductance_radius(self, menisci: Menisci) -> np.ndarray:
        """The radii (m) the vapour solve uses for the menisci's conductances (with a
        radius tolerance: those of the last factorisation for throats that moved less)."""
        if menisci.throat is None or self.radius_tolerance == 0.0:  # the radii themselves
            return menisci.radius
        return self.radius[menisci.throat]

    # ---------------------------------------------------------------- resume
    _COUNTERS = ("events", "factorisations", "solves", "_stale", "_radii_renew")

    def checkpoint(self) -> dict[str, np.ndarray]:
        """The solver's evolving state: the pattern and radii of the kept factor, the
        update set S with its block D, and what is queued (see :meth:`restore`)."""
        k = len(self.update_nodes)
        changes = [np.concatenate(x) for x in zip(*self._changes)] if self._changes \
            else [np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)]
        return {"base_liquid": ~self.base_air[:self.n_pores], "base_radius": self.base_radius,
                "update_nodes": np.array(self.update_nodes, dtype=np.int64),
                "pending": np.array(self._pending, dtype=np.int64), "d": self._d[:k, :k].copy(),
                "change_rows": changes[0], "change_cols": changes[1], "change_values": changes[2],
                **({} if self._kept is None else self._saved_order()),
                "liquid": self.liquid.copy(), "radius": self.radius,
                "actual_radius": self.actual_radius,
                "counters": np.array([int(getattr(self, n)) for n in self._COUNTERS],
                                     dtype=np.int64)}

    def _saved_order(self) -> dict[str, np.ndarray]:
        """The kept order as checkpointed: as it stood before an early analysis extended it
        (:meth:`_begin_analysis`), so that a saved state does not depend on one."""
        order, prepended = (self._kept.order, self._kept.prepended) if self._analysis is None \
            else self._analysis[1][2:]
        return {"order": order.copy(), "order_prepended": np.array(prepended, dtype=np.int64)}

    def restore(self, state: dict[str, np.ndarray]) -> None:
        """Rebuild the state of :meth:`checkpoint`: the same factor (the same matrix
        factorised), the same G and D, so later answers are identical bit for
        bit to those of the solver that was saved."""
        net = self.network
        self._analysis = None  # the kept order is renewed from the state below
        self._emptied = None  # the kept order is renewed from the state, not extended
        counters = dict(zip(self._COUNTERS, state["counters"].tolist()))
        if "order" in state and self._kept is not None:  # the saved factor's order, as it was
            self._kept.renew(np.asarray(state["order"], dtype=np.int64),
                             int(state["order_prepended"]))
        if not counters["_stale"]:  # a stale factor is rebuilt from scratch before use
            self._set_base(np.asarray(state["base_liquid"]).reshape(net.ny, net.nx),
                           np.array(state["base_radius"]))
            self._touch(state["update_nodes"].tolist())
            k = len(self.update_nodes)
            self._d[:k, :k] = state["d"]
        self.liquid = np.array(state["liquid"])
        self.air = self._node_air(self.liquid)
        self._emptied = None  # the next factorisation compares liquid with the kept order
        self.radius = np.array(state["radius"])
        self.actual_radius = np.array(state["actual_radius"])
        self._pending = state["pending"].tolist()
        self._changes = [(np.array(state["change_rows"]), np.array(state["change_cols"]),
                          np.array(state["change_values"]))] if state["change_rows"].size else []
        for name, value in counters.items():
            setattr(self, name, bool(value) if name.startswith("_") else int(value))

    # ----------------------------------------------------------------- solve
    def psi(self, nodes: np.ndarray) -> np.ndarray:
        """psi at ``nodes`` (flat pore indices, or n_pores + i for BL cell i) for the
        current pattern."""
        if self._stale:
            self._set_base(self.liquid.reshape(self.network.ny, self.network.nx),
                           self.actual_radius)
        elif self._pending:
            self._touch(self._pending)
            self._pending = []
        fast = compiled.events
        if self._changes:  # every changed entry lies in S x S (see ``empty``, ``set_radii``)
            if fast is not None:  # np.add.at's sums, entry by entry in the same order
                for rows, cols, vals in self._changes:
                    fast.add_changes(self._d, self.position, rows, cols, vals)
            else:
                rows, cols, vals = (np.concatenate(x) for x in zip(*self._changes))
                np.add.at(self._d, (self.position[rows], self.position[cols]), vals)
            self._changes = []
        k = len(self.update_nodes)
        if k == 0:
            return self.psi0[nodes]
        S = np.asarray(self.update_nodes)
        d = self._d[:k, :k]
        capacitance = d @ self._g[:k, :k]
        capacitance.reshape(-1)[::k + 1] += 1.0  # I + D G (a view of its diagonal)
        z = np.linalg.solve(capacitance, d @ self.psi0[S])
        # W z = A0^-1 E_S z where psi can be asked for: at A0's fronts from their rows of
        # W (a liquid row of A0 has a zero there), z_j / liquid_diagonal at the unknowns of
        # S that were liquid rows (see _front_rows), then read at the nodes
        n_air = self._n_air
        air = self._s_air[:n_air]
        if fast is not None:  # the same numbers, assembled at the nodes only
            front = z[air] @ self._wf[:n_air] if n_air else np.empty(0)
            out = np.empty(len(nodes))
            fast.psi_at(nodes, self.psi0, self._front_pos, front, self.position, self._s_row,
                        z, self.liquid_diagonal, out)
            return out
        liquid = self._s_row[:k] < 0
        correction = np.zeros(self.n)
        if n_air:
            correction[self._front] = z[air] @ self._wf[:n_air]
        correction[S[liquid]] = z[liquid] / self.liquid_diagonal
        return self.psi0[nodes] - correction[nodes]

    def front_psi(self, menisci: Menisci) -> np.ndarray:
        """psi in front of every meniscus (the air pore or BL cell it faces)."""
        nodes = menisci.front
        if nodes is None:
            nodes = np.where(menisci.bl_column >= 0, self.n_pores + menisci.bl_column,
                             menisci.air_pore)
        return self.psi(nodes)


class DirectVapour:
    """The reference solver behind the same interface as :class:`IncrementalVapour`: a
    fresh assembly and factorisation of the air-pore system for every evaluation
    (:class:`VapourSolver`). ``vapour.solver = "direct"``."""

    def __init__(self, network: Network, prefactor: float, liquid: np.ndarray,
                 r_v: np.ndarray, r_h: np.ndarray):
        self.solver = VapourSolver(network, prefactor)
        self.prefactor = prefactor
        self.backend_name = "direct (superlu)"
        self.refactor_every = 1  #: a fresh factorisation for every evaluation
        self.liquid, self.r_v, self.r_h = liquid, r_v, r_h  # views of the engine's state
        self.factorisations = self.solves = 0

    def empty(self, pore: int) -> None:
        """Nothing to do: every evaluation reads the current pattern."""

    def checkpoint(self) -> dict[str, np.ndarray]:
        """No state beyond the pattern and radii (the engine's own)."""
        return {"counters": np.array([self.factorisations, self.solves], dtype=np.int64)}

    def restore(self, state: dict[str, np.ndarray]) -> None:
        self.factorisations, self.solves = (int(v) for v in state["counters"])

    def set_radii(self, r_v: np.ndarray, r_h: np.ndarray,
                  radius: np.ndarray | None = None) -> None:
        self.r_v, self.r_h = r_v, r_h

    def conductance_radius(self, menisci: Menisci) -> np.ndarray:
        return menisci.radius

    def front_psi(self, menisci: Menisci) -> np.ndarray:
        psi, psi_bl = self.solver.solve(self.liquid, self.r_v, self.r_h, menisci)
        self.factorisations += 1
        self.solves += 1
        return np.where(menisci.bl_column >= 0, psi_bl[np.maximum(menisci.bl_column, 0)],
                        psi.ravel()[np.maximum(menisci.air_pore, 0)])


def meniscus_rates(radius: np.ndarray, front_psi: np.ndarray, prefactor: float, a: float,
                   liquid_density: float) -> np.ndarray:
    """Evaporation rate of every meniscus, g_m psi_front / rho_l (m^3/s), clamped >= 0;
    g_m = rho_v_sat D pi r^2 / a (the half-throat from the meniscus to the pore centre),
    r the meniscus throat's radius (m)."""
    g_m = prefactor * np.pi * radius * radius / a
    return np.maximum(g_m * front_psi, 0.0) / liquid_density
