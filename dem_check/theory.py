"""Closed-form reference values of the cross-check, derived here from the geometry alone.

Nothing in this module calls netmodel or YADE: these are the analytic values the DEM and
netmodel numbers are checked against (units SI; dimensionless names end in ``_over_K`` or
say ``ratio``).

Pre-stressed lattice (spec §1, §4), R = a, every contact at overlap h0 = eps0 2a, centre
distance L0 = 2a - h0, Hertz force F0 = c h0^{3/2}, stiffness K0 = 1.5 c h0^{1/2}:

* geometric ratio rho = F0 / (K0 L0) = (2/3) h0 / L0 = eps0 / (1.5 (1 - eps0)). The full
  2-D contact tangent is K0 n n^T - (F0/L0) (I - n n^T): along a bond K0, across it
  -rho K0. (The spec's "about 1.3 eps" reads L as the radius a; with L the centre distance
  the ratio is about 0.67 eps0.)

* In the pre-stressed state x and y decouple exactly. The free x-DOFs (I = 1..nx-1, all
  rows J = 0..ny, the wall rows slide in x) see K0 times the path Laplacian of the
  horizontal bonds (walls fixed: eigenvalues d_k = 4 sin^2(k pi / 2nx), k = 1..nx-1,
  modes sin(k pi I / nx)) plus -rho K0 times the path Laplacian of the vertical bonds
  (ends free: t_l = 4 sin^2(l pi / 2(ny+1)), l = 0..ny, modes cos(l pi (J+1/2) / (ny+1))).
  The two commute, so the tangent's eigenvalues are K0 (d_k - rho t_l); likewise for y
  with nx and ny swapped. The smallest is K0 (d_1 - rho t_max): :func:`min_eigenvalue_over_K`.

* The decoupled chains keep only K0 d_k. For the same loads the lattice displacement
  differs from the chain displacement u_c by delta = (K_c + G)^{-1} (-G) u_c, i.e. mode by
  mode delta_kl = a_kl u_c,kl with the amplification a_kl = rho t_l / (d_k - rho t_l)
  (first order about the pre-stressed state: :func:`kinematic_first_order`). Hence the
  bound ||delta||_2 <= a_max ||u_c||_2, a_max = rho t_max / (d_1 - rho t_max)
  (:func:`kinematic_amplification_max`), and a transversely uniform load (l = 0) has no
  kinematic error at all.

* Window radius r_geo(h) = sqrt(a^2 + (a - h/2)^2) - R (spec §4), with
  r_geo''(h) = a^2 / (4 q^3), q = sqrt(a^2 + (a - h/2)^2) > 0, increasing with h for
  h < 2a. Eq. 7 is r_geo'(h0) dh, so r_geo(h0 + dh) - r_geo(h0) - Eq.7 =
  r_geo''(xi) dh^2 / 2 lies between r''(min) dh^2/2 and r''(max) dh^2/2 over [h0, h0+dh]:
  :func:`eq7_remainder_bounds`.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "geometric_ratio",
    "min_eigenvalue_over_K",
    "critical_size",
    "kinematic_amplification_max",
    "kinematic_first_order",
    "window_radius",
    "window_radius_change",
    "window_radius_second_derivative",
    "eq7_remainder_bounds",
    "throat_overlaps",
]


def geometric_ratio(eps0: float) -> float:
    """rho = F0 / (K0 L0) = eps0 / (1.5 (1 - eps0)) of the pre-stressed Hertz contact (-)."""
    return eps0 / (1.5 * (1.0 - eps0))


def _dirichlet_eigenvalues(n_bonds: int) -> np.ndarray:
    """4 sin^2(k pi / 2n), k = 1..n-1: path of n bonds, both ends fixed."""
    k = np.arange(1, n_bonds)
    return 4.0 * np.sin(k * np.pi / (2.0 * n_bonds)) ** 2


def _free_eigenvalues(n_nodes: int) -> np.ndarray:
    """4 sin^2(l pi / 2N), l = 0..N-1: path of N nodes, both ends free."""
    l = np.arange(n_nodes)
    return 4.0 * np.sin(l * np.pi / (2.0 * n_nodes)) ** 2


def _subsystems(nx: int, ny: int):
    """(d, t) eigenvalue sets of the x and y subsystems (empty when a direction has no DOF)."""
    out = []
    for along, across in ((nx, ny), (ny, nx)):
        d = _dirichlet_eigenvalues(along)
        if d.size:
            out.append((d, _free_eigenvalues(across + 1)))
    return out


def min_eigenvalue_over_K(nx: int, ny: int, eps0: float) -> float:
    """Smallest eigenvalue / K0 of the pre-stressed 2-D tangent, closed form (-).

    min over the two directions of 4 sin^2(pi / 2 n_along) - rho 4 sin^2(n_across pi /
    2(n_across + 1)). Negative: the frictionless packing buckles (spec §4).
    """
    rho = geometric_ratio(eps0)
    return float(min(d.min() - rho * t.max() for d, t in _subsystems(nx, ny)))


def critical_size(eps0: float, n_max: int = 100_000) -> int:
    """Smallest n for which the n x n lattice at ``eps0`` is unstable (closed form).

    The eigenvalue falls monotonically with n; returns ``n_max + 1`` if none up to n_max.
    """
    lo, hi = 1, n_max
    if min_eigenvalue_over_K(hi, hi, eps0) >= 0:
        return n_max + 1
    while lo < hi:  # invariant: hi unstable
        mid = (lo + hi) // 2
        if mid >= 2 and min_eigenvalue_over_K(mid, mid, eps0) < 0:
            hi = mid
        else:
            lo = mid + 1
    return hi


def kinematic_amplification_max(nx: int, ny: int, eps0: float) -> float:
    """a_max = rho t_max / (d_1 - rho t_max): worst-mode ratio of kinematic error to chain
    displacement (-); inf where the lattice is unstable."""
    rho = geometric_ratio(eps0)
    worst = 0.0
    for d, t in _subsystems(nx, ny):
        gap = d.min() - rho * t.max()
        if gap <= 0:
            return float("inf")
        worst = max(worst, rho * t.max() / gap)
    return float(worst)


def _sine_basis(n_bonds: int) -> np.ndarray:
    """Orthonormal rows sin(k pi i / n), k, i = 1..n-1."""
    k = np.arange(1, n_bonds)
    m = np.sin(np.outer(k, k) * np.pi / n_bonds)
    return m / np.linalg.norm(m, axis=1, keepdims=True)


def _cosine_basis(n_nodes: int) -> np.ndarray:
    """Orthonormal rows cos(l pi (j + 1/2) / N), l, j = 0..N-1."""
    l = np.arange(n_nodes)
    m = np.cos(np.outer(l, l + 0.5) * np.pi / n_nodes)
    return m / np.linalg.norm(m, axis=1, keepdims=True)


def _amplify(field: np.ndarray, n_along: int, n_across: int, rho: float) -> np.ndarray:
    """delta of one subsystem; field indexed [across node 0..n_across, along 1..n_along-1]."""
    S = _sine_basis(n_along)
    C = _cosine_basis(n_across + 1)
    d = _dirichlet_eigenvalues(n_along)
    t = _free_eigenvalues(n_across + 1)
    gap = d[None, :] - rho * t[:, None]
    if np.any(gap <= 0):
        raise ValueError("the lattice is unstable (a tangent eigenvalue <= 0): the "
                         "first-order kinematic correction does not exist")
    amplification = rho * t[:, None] / gap
    modal = C @ field @ S.T
    return C.T @ (amplification * modal) @ S


def kinematic_first_order(chain_displacement: np.ndarray, eps0: float) -> np.ndarray:
    """First-order kinematic correction delta (m) of a decoupled-chain displacement field.

    chain_displacement: (ny+1, nx+1, 2) displacement of the decoupled chains (m), project
    layout. Returns delta (same shape): the lattice displacement minus the chain one that
    the transverse stiffness -rho K0 produces to first order (module docstring).
    Raises ValueError on an unstable lattice.
    """
    u = np.asarray(chain_displacement, dtype=float)
    ny, nx = u.shape[0] - 1, u.shape[1] - 1
    rho = geometric_ratio(eps0)
    delta = np.zeros_like(u)
    if nx >= 2:
        delta[:, 1:nx, 0] = _amplify(u[:, 1:nx, 0], nx, ny, rho)
    if ny >= 2:
        delta[1:ny, :, 1] = _amplify(u[1:ny, :, 1].T, ny, nx, rho).T
    return delta


def window_radius(contact_overlap, a: float, R: float):
    """r_geo(h) = sqrt(a^2 + (a - h/2)^2) - R (m): the inscribed radius of the (2a - h) x 2a
    window a throat crosses (spec §4). contact_overlap h (m), a, R (m)."""
    s = a - 0.5 * np.asarray(contact_overlap, dtype=float)
    return np.sqrt(a * a + s * s) - R


def window_radius_change(h_from, h_to, a: float):
    """r_geo(h_to) - r_geo(h_from) (m) without cancellation.

    With s = a - h/2 and q = sqrt(a^2 + s^2): q1 - q0 = (s1 - s0)(s1 + s0) / (q1 + q0) and
    s1 - s0 = -(h_to - h_from) / 2, so the change keeps full relative precision however
    small it is (the plain difference of two radii ~0.4 a loses ~eps a = 2e-22 m).
    """
    h0 = np.asarray(h_from, dtype=float)
    h1 = np.asarray(h_to, dtype=float)
    s0, s1 = a - 0.5 * h0, a - 0.5 * h1
    q0, q1 = np.sqrt(a * a + s0 * s0), np.sqrt(a * a + s1 * s1)
    return -0.5 * (h1 - h0) * (s0 + s1) / (q0 + q1)


def window_radius_second_derivative(contact_overlap, a: float):
    """r_geo''(h) = a^2 / (4 q^3), q = sqrt(a^2 + (a - h/2)^2) (1/m); > 0 everywhere."""
    s = a - 0.5 * np.asarray(contact_overlap, dtype=float)
    q = np.sqrt(a * a + s * s)
    return a * a / (4.0 * q ** 3)


def eq7_remainder_bounds(h_start, h_end, a: float):
    """(lower, upper) bounds (m) of r_geo(h_end) - r_geo(h_start) - r_geo'(h_start) dh.

    Taylor with Lagrange remainder: r''(xi) dh^2 / 2 for some xi between the two overlaps;
    r'' is monotone in h (for h < 2a), so its extremes are at the interval ends.
    """
    h0 = np.asarray(h_start, dtype=float)
    h1 = np.asarray(h_end, dtype=float)
    c0 = window_radius_second_derivative(h0, a)
    c1 = window_radius_second_derivative(h1, a)
    half_dh2 = 0.5 * (h1 - h0) ** 2
    return np.minimum(c0, c1) * half_dh2, np.maximum(c0, c1) * half_dh2


def throat_overlaps(overlap_horizontal, overlap_vertical):
    """Overlaps (m) of the contacts the throats cross (spec §1).

    Returns (vertical throats (ny, nx): horizontal contact [J=j, I=i], rows J < ny;
    horizontal throats (ny, nx-1): vertical contact [J=j, I=i+1], columns 1..nx-1).
    """
    return (np.asarray(overlap_horizontal)[:-1, :], np.asarray(overlap_vertical)[:, 1:-1])
