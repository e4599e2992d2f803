"""Full 2-D Hertz equilibrium of the block-spring lattice and its stability (spec §4).

Contacts are the lattice neighbour pairs (horizontal (I,J)-(I+1,J) and vertical
(I,J)-(I,J+1)); no other pair is ever tested for contact. For a contact from
particle p to particle q with centre vector d = X_q - X_p (m):

    L = |d| (m),  n = d / L,  overlap h = 2a - L (m),
    force on q: +f(h) n,  force on p: -f(h) n          (f Hertz, N).

The force residual is r(u) = pressure forces + contact forces (N), and the
tangent (stiffness) matrix is -dr/du, assembled from the per-contact 2x2 block

    k = K n n^T - (F / L) (I - n n^T)                  (N/m)

(K = Hertz stiffness at h, F = f(h)), with +k on the (p,p) and (q,q) blocks and
-k on (p,q), (q,p). The second term is the geometric (transverse) stiffness of a
compressed contact: it is negative, and it is what lets a large frictionless
square lattice buckle. Only free DOFs (spec §1 walls) enter the matrix.

Smallest eigenvalue: dense ``numpy.linalg.eigvalsh`` up to
``DENSE_EIGEN_LIMIT`` free DOFs; above it, Lanczos in shift-invert mode
(``scipy.sparse.linalg.eigsh``) about a shift sigma below the Gershgorin lower
bound of the spectrum, asking for the largest eigenvalue of (A - sigma I)^{-1},
which is the algebraically smallest eigenvalue of A. A cheaper yes/no test is
:func:`tangent_inertia`: a sparse LDL^T (SuperLU with symmetric ordering and
diagonal pivoting) counts negative pivots = negative eigenvalues (Sylvester).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from .hertz import hertz_energy, hertz_force, hertz_stiffness
from .lattice import Lattice

if TYPE_CHECKING:  # imported where a sparse matrix is built: the newton_2d model's
    # solves, not a paper or chain_exact run (a command's start-up)
    import scipy.sparse as sp

__all__ = [
    "DENSE_EIGEN_LIMIT",
    "ContactGeometry",
    "contact_topology",
    "contact_geometry",
    "split_overlaps",
    "force_residual",
    "tangent_matrix",
    "min_eigenvalue",
    "softest_modes",
    "potential_energy",
    "tangent_inertia",
    "spd_factor",
    "tangent_min_eigenvalue_over_K",
]

#: largest number of free DOFs for which the smallest eigenvalue is computed densely.
#: Kept small on purpose: multithreaded OpenBLAS eigvalsh of a few hundred rows took
#: seconds on a loaded 2-core machine, while shift-invert Lanczos takes milliseconds.
DENSE_EIGEN_LIMIT = 150


@dataclass(frozen=True)
class _Topology:
    first: np.ndarray        # (n_contacts,) flat particle index p
    second: np.ndarray       # (n_contacts,) flat particle index q
    n_horizontal: int        # contacts [0, n_horizontal) are horizontal, rest vertical
    free_dofs: np.ndarray    # flat DOF indices (particle*2 + component) that are free
    rows: np.ndarray         # (n_entries,) free-DOF row of each kept tangent entry
    cols: np.ndarray         # (n_entries,) free-DOF column
    entry_contact: np.ndarray  # (n_entries,) contact of each kept entry
    entry_ab: np.ndarray     # (n_entries,) 2a+b index into the 2x2 block
    entry_sign: np.ndarray   # (n_entries,) +1 on (p,p),(q,q), -1 on (p,q),(q,p)


@lru_cache(maxsize=16)
def contact_topology(lattice: Lattice) -> _Topology:
    """Contact list and the sparse pattern of the free-DOF tangent (cached per lattice)."""
    nx, ny = lattice.nx, lattice.ny
    index = np.arange((ny + 1) * (nx + 1)).reshape(ny + 1, nx + 1)
    first = np.concatenate([index[:, :-1].ravel(), index[:-1, :].ravel()])
    second = np.concatenate([index[:, 1:].ravel(), index[1:, :].ravel()])
    n_horizontal = (ny + 1) * nx
    free_mask = lattice.free_dof_mask.reshape(-1)
    free_dofs = np.flatnonzero(free_mask)
    free_index = np.full(free_mask.size, -1)
    free_index[free_dofs] = np.arange(free_dofs.size)

    n_contacts = first.size
    rows, cols, contacts, ab, sign = [], [], [], [], []
    for row_particle, col_particle, s in ((first, first, 1.0), (second, second, 1.0),
                                          (first, second, -1.0), (second, first, -1.0)):
        for comp_a in (0, 1):
            for comp_b in (0, 1):
                rows.append(free_index[2 * row_particle + comp_a])
                cols.append(free_index[2 * col_particle + comp_b])
                contacts.append(np.arange(n_contacts))
                ab.append(np.full(n_contacts, 2 * comp_a + comp_b))
                sign.append(np.full(n_contacts, s))
    rows = np.concatenate(rows)
    cols = np.concatenate(cols)
    keep = (rows >= 0) & (cols >= 0)
    return _Topology(first=first, second=second, n_horizontal=n_horizontal,
                     free_dofs=free_dofs, rows=rows[keep], cols=cols[keep],
                     entry_contact=np.concatenate(contacts)[keep],
                     entry_ab=np.concatenate(ab)[keep], entry_sign=np.concatenate(sign)[keep])


@lru_cache(maxsize=16)
def _contact_axes(lattice: Lattice) -> tuple[np.ndarray, np.ndarray]:
    """Per contact: the axis of its initial separation (0 = x, 1 = y) and its sign (+-1)."""
    topo = contact_topology(lattice)
    x0 = lattice.initial_positions.reshape(-1, 2)
    d0 = x0[topo.second] - x0[topo.first]
    axis = np.where(np.arange(topo.first.size) < topo.n_horizontal, 0, 1)
    sign = np.sign(d0[np.arange(axis.size), axis])
    return axis, sign


@dataclass(frozen=True)
class ContactGeometry:
    """Geometry and forces of every contact at one configuration.

    normal: (n_contacts, 2) unit vector from p to q; length: (n_contacts,) L (m);
    overlap: (n_contacts,) h = 2a - L (m); force: Hertz f(h) (N);
    stiffness: Hertz K(h) (N/m). Contacts are ordered horizontal [J, I] (row-major
    over (ny+1, nx)) then vertical [J, I] (row-major over (ny, nx+1)).
    """

    normal: np.ndarray
    length: np.ndarray
    overlap: np.ndarray
    force: np.ndarray
    stiffness: np.ndarray


def contact_geometry(lattice: Lattice, displacement: np.ndarray) -> ContactGeometry:
    """Contact normals, lengths, overlaps, forces and stiffnesses at displacement u (m).

    displacement: (ny+1, nx+1, 2) from the initial positions (m).
    """
    topo = contact_topology(lattice)
    axis, sign = _contact_axes(lattice)
    s0, n = lattice.initial_spacing, topo.first.size
    u = np.asarray(displacement, dtype=float).reshape(-1, 2)
    delta = u[topo.second] - u[topo.first]  # relative displacement of q from p (m)
    rows = np.arange(n)
    along = sign * delta[rows, axis]  # stretch component along the initial p -> q direction
    across = delta[rows, 1 - axis]
    d = delta.copy()
    d[rows, axis] += sign * s0  # p -> q = exact initial separation + relative displacement
    length = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
    normal = d / length[:, None]
    # h = 2a - L = h0 - (L - s0), with L - s0 = (2 s0 along + along^2 + across^2) / (L + s0):
    # no cancellation between absolute positions, so zero displacement gives exactly h0
    overlap = lattice.h0 - (2.0 * s0 * along + along * along + across * across) / (length + s0)
    return ContactGeometry(normal=normal, length=length, overlap=overlap,
                           force=hertz_force(overlap, lattice.R, lattice.E),
                           stiffness=hertz_stiffness(overlap, lattice.R, lattice.E))


def split_overlaps(lattice: Lattice, overlap: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split the flat contact overlaps into (horizontal (ny+1, nx), vertical (ny, nx+1))."""
    n_h = contact_topology(lattice).n_horizontal
    return (overlap[:n_h].reshape(lattice.horizontal_contact_shape),
            overlap[n_h:].reshape(lattice.vertical_contact_shape))


def force_residual(lattice: Lattice, displacement: np.ndarray, pressure_force: np.ndarray,
                   geometry: ContactGeometry | None = None) -> np.ndarray:
    """Net force (N) on every particle, (ny+1, nx+1, 2): pressure + contact forces.

    pressure_force: (ny+1, nx+1, 2) from :meth:`Lattice.pressure_forces` (N).
    Equilibrium is a zero residual on the free DOFs (walls take the rest).
    """
    topo = contact_topology(lattice)
    if geometry is None:
        geometry = contact_geometry(lattice, displacement)
    contact_force = geometry.force[:, None] * geometry.normal     # on q
    n_particles = (lattice.nx + 1) * (lattice.ny + 1)
    total = np.array(pressure_force, dtype=float).reshape(n_particles, 2)
    for comp in (0, 1):
        total[:, comp] += np.bincount(topo.second, contact_force[:, comp], n_particles)
        total[:, comp] -= np.bincount(topo.first, contact_force[:, comp], n_particles)
    return total.reshape(lattice.particle_shape)


def tangent_matrix(lattice: Lattice, displacement: np.ndarray,
                   geometry: ContactGeometry | None = None) -> sp.csc_matrix:
    """Free-DOF tangent stiffness -dr/du (N/m), sparse symmetric (n_free, n_free).

    Free DOFs are ordered as ``np.flatnonzero(lattice.free_dof_mask.ravel())``.
    """
    topo = contact_topology(lattice)
    if geometry is None:
        geometry = contact_geometry(lattice, displacement)
    n = geometry.normal
    geometric = geometry.force / geometry.length                   # F / L, N/m
    axial = geometry.stiffness + geometric
    block = np.empty((n.shape[0], 4))
    block[:, 0] = axial * n[:, 0] * n[:, 0] - geometric
    block[:, 1] = axial * n[:, 0] * n[:, 1]
    block[:, 2] = block[:, 1]
    block[:, 3] = axial * n[:, 1] * n[:, 1] - geometric
    data = topo.entry_sign * block[topo.entry_contact, topo.entry_ab]
    n_free = topo.free_dofs.size
    import scipy.sparse as sp

    return sp.csc_matrix((data, (topo.rows, topo.cols)), shape=(n_free, n_free))


def _gershgorin_lower_bound(matrix: sp.spmatrix) -> float:
    diagonal = matrix.diagonal()
    off = np.asarray(abs(matrix).sum(axis=1)).ravel() - np.abs(diagonal)
    return float(np.min(diagonal - off))


def min_eigenvalue(matrix, method: str = "auto", tolerance: float = 1e-10) -> float:
    """Algebraically smallest eigenvalue of a symmetric matrix (same units as the matrix).

    method: "dense" (numpy eigvalsh), "sparse" (shift-invert Lanczos below the
    Gershgorin bound, relative accuracy ~tolerance), or "auto" (dense up to
    DENSE_EIGEN_LIMIT rows). Returns NaN for an empty matrix; raises RuntimeError
    if Lanczos does not converge.
    """
    size = matrix.shape[0]
    if size == 0:
        return float("nan")
    if method == "auto":
        method = "dense" if size <= DENSE_EIGEN_LIMIT else "sparse"
    import scipy.sparse as sp

    if method == "dense" or size < 3:
        dense = matrix.toarray() if sp.issparse(matrix) else np.asarray(matrix)
        return float(np.linalg.eigvalsh(dense)[0])
    if method != "sparse":
        raise ValueError(f"min_eigenvalue method must be 'auto', 'dense' or 'sparse', "
                         f"got {method!r}")
    matrix = sp.csc_matrix(matrix)
    lower = _gershgorin_lower_bound(matrix)
    magnitude = float(np.max(np.abs(matrix.diagonal())))
    sigma = lower - 1e-3 * magnitude      # strictly below the spectrum: A - sigma I is SPD
    # a fixed start vector: ARPACK's default is random, which makes the value differ in
    # its last bits between two runs of the same scene
    start = np.random.default_rng(0).standard_normal(size)
    from scipy.sparse.linalg import ArpackNoConvergence, eigsh  # imported where it runs

    try:
        value = eigsh(matrix, k=1, sigma=sigma, which="LA", tol=tolerance, v0=start,
                      return_eigenvectors=False, ncv=min(size - 1, 40), maxiter=5000)
    except ArpackNoConvergence as exc:  # pragma: no cover - reported, never hidden
        raise RuntimeError(f"smallest tangent eigenvalue did not converge: {exc}") from exc
    return float(value[0])


def softest_modes(matrix, count: int = 3, tolerance: float = 1e-10
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The ``count`` algebraically smallest eigenpairs of a symmetric matrix.

    Returns (values (k,), vectors (n, k), columns of unit 2-norm), values ascending, in the
    matrix's units; k = min(count, n). Dense ``eigh`` up to ``DENSE_EIGEN_LIMIT`` rows,
    else shift-invert Lanczos below the Gershgorin bound (as :func:`min_eigenvalue`).
    Raises RuntimeError if Lanczos does not converge.
    """
    size = matrix.shape[0]
    k = min(int(count), size)
    if k <= 0:
        return np.zeros(0), np.zeros((size, 0))
    import scipy.sparse as sp

    if size <= DENSE_EIGEN_LIMIT or k >= size - 1:
        dense = matrix.toarray() if sp.issparse(matrix) else np.asarray(matrix)
        values, vectors = np.linalg.eigh(dense)
        return values[:k], vectors[:, :k]
    matrix = sp.csc_matrix(matrix)
    lower = _gershgorin_lower_bound(matrix)
    magnitude = float(np.max(np.abs(matrix.diagonal())))
    sigma = lower - 1e-3 * magnitude
    from scipy.sparse.linalg import ArpackNoConvergence, eigsh  # imported where it runs

    try:
        values, vectors = eigsh(matrix, k=k, sigma=sigma, which="LA", tol=tolerance,
                                ncv=min(size - 1, max(40, 2 * k + 1)), maxiter=5000)
    except ArpackNoConvergence as exc:  # pragma: no cover - reported, never hidden
        raise RuntimeError(f"softest tangent modes did not converge: {exc}") from exc
    order = np.argsort(values)
    return values[order], vectors[:, order]


def potential_energy(lattice: Lattice, displacement: np.ndarray, pressure_force: np.ndarray,
                     geometry: ContactGeometry | None = None) -> float:
    """Potential energy Pi(u) = sum_c W(h_c) - F . u (J) of the 2-D lattice.

    W: Hertz elastic energy of each contact (0 where open); F: the dead pressure loads
    (N, (ny+1, nx+1, 2), from :meth:`Lattice.pressure_forces`) working through the
    displacement u (m). Stationary points of Pi are the equilibria (its gradient is minus
    :func:`force_residual` on the free DOFs; wall DOFs have u = 0 and do no work); a stable
    one is a local minimum. Of two equilibria under the same load, the one with the lower
    Pi is the more stable branch.
    """
    if geometry is None:
        geometry = contact_geometry(lattice, displacement)
    stored = float(hertz_energy(geometry.overlap, lattice.R, lattice.E).sum())
    work = float(np.sum(np.asarray(pressure_force, dtype=float)
                        * np.asarray(displacement, dtype=float)))
    return stored - work


def _symmetric_ldl(matrix):
    """SuperLU with symmetric ordering and diagonal pivoting: (lu, n_negative, n_zero) or None."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu  # imported where it runs

    try:
        lu = splu(sp.csc_matrix(matrix), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                  options={"SymmetricMode": True})
    except RuntimeError:
        return None
    if not np.array_equal(lu.perm_r, lu.perm_c):
        return None
    pivots = lu.U.diagonal()
    return lu, int(np.count_nonzero(pivots < 0.0)), int(np.count_nonzero(pivots == 0.0))


def tangent_inertia(matrix) -> tuple[int, int] | None:
    """(negative, zero) pivot counts of a symmetric LDL^T of the matrix, or None.

    Uses SuperLU with a symmetric (A + A^T) ordering and diagonal pivoting; by
    Sylvester's law of inertia the counts equal the numbers of negative and zero
    eigenvalues. Returns None when SuperLU pivoted off the diagonal or the matrix
    is exactly singular (then the counts prove nothing; use :func:`min_eigenvalue`).
    """
    factor = _symmetric_ldl(matrix)
    return None if factor is None else factor[1:]


def spd_factor(matrix):
    """A SuperLU factorisation of the matrix if it certifies positive definiteness, else None.

    The factorisation (no off-diagonal pivoting, all pivots > 0) is then a
    Cholesky-like LDL^T and safe to solve with (``factor.solve(rhs)``).
    """
    factor = _symmetric_ldl(matrix)
    if factor is None or factor[1] or factor[2]:
        return None
    return factor[0]


def tangent_min_eigenvalue_over_K(lattice: Lattice, method: str = "auto") -> float:
    """Smallest eigenvalue of the full 2-D tangent in the pre-stressed state, / K(h0).

    Pre-stressed state: zero displacement, p = 0, every contact at h0 (an
    equilibrium for any lattice). Negative means the frictionless square packing
    buckles (spec §4 reference values: eps0 = 0.05: +0.13 (6x6), +0.016 (8x8),
    -0.07 (12x12); eps0 = 0.01: +0.012 (16x16), -0.010 (24x24)).
    """
    tangent = tangent_matrix(lattice, np.zeros(lattice.particle_shape))
    return min_eigenvalue(tangent, method=method) / lattice.initial_contact_stiffness
