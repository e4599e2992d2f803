"""One-dimensional Hertz chains between two rigid walls (linearised kinematics, spec §4).

With bond normals frozen on the lattice axes, x-equilibrium of particle row J
involves only the x-displacements of that row, and y-equilibrium of column I only
the y-displacements of that column. Each such *chain* has m bonds b = 0..m-1
between fixed wall particles 0 and m, and m-1 interior particles with loads F_I
(N, the load component along the chain). Everything here works on a stack of
chains of equal length at once:

    interior_load : (n_chains, m-1)  N
    cumulative    : (n_chains, m)    N, C_b = sum_{I=1..b} F_I, C_0 = 0
    overlap       : (n_chains, m)    m, bond b between particles b and b+1
    stiffness     : (n_chains, m)    N/m

Kinematics: h_b = h0 - (u_{b+1} - u_b), with u_0 = u_m = 0, so a chain's total
overlap is fixed: sum_b h_b = m h0.
Equilibrium of interior particle I: f_{I-1} - f_I + F_I = 0, hence
f_b = f_0 + C_b. The functions take the loads either as interior loads or as
cumulative loads (the lattice computes the latter in closed form,
:meth:`netmodel.mechanics.Lattice.chain_cumulative_loads`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .hertz import hertz_coefficient, hertz_force

__all__ = [
    "ChainSolution",
    "TAYLOR_METHODS",
    "cumulative_load",
    "solve_chains_exact",
    "taylor_chain_increment",
    "chain_displacement",
    "chain_force_residual",
    "indeterminate_particles",
]

TAYLOR_METHODS = ("compliance", "tridiagonal")
#: solve_chains_exact: bonds this close (relative to a chain's force scale) to the chain's
#: weakest one are tied
TIE_TOLERANCE = 1e-12


@dataclass(frozen=True)
class ChainSolution:
    """Exact Hertz equilibrium of a stack of chains.

    overlap: (n_chains, m) bond overlaps (m); an open bond has h <= 0 and takes the
    chain's leftover length. wall_force: (n_chains,) compressive force f_0 of bond 0
    (N). bond_compliance: (n_chains, m) dh/df of every bond at the solution (m/N;
    0 on open chains), for a linear predictor at the next load. open_chain:
    (n_chains,) True where some bond is open. tied: (n_chains, m) True on the open
    chains' weakest bonds, which carry no force and share the leftover length (one per
    open chain unless several tie; see :func:`indeterminate_particles`). iterations:
    Newton iterations used (max over chains). converged: every closed chain met the
    tolerance within max_iterations.
    """

    overlap: np.ndarray
    wall_force: np.ndarray
    bond_compliance: np.ndarray
    open_chain: np.ndarray
    tied: np.ndarray
    iterations: int
    converged: bool


def cumulative_load(interior_load: np.ndarray) -> np.ndarray:
    """Cumulative loads C_b = sum_{I=1..b} F_I (N), shape (n_chains, m), C_0 = 0."""
    load = np.asarray(interior_load, dtype=float)
    cumulative = np.zeros((load.shape[0], load.shape[1] + 1))
    np.cumsum(load, axis=1, out=cumulative[:, 1:])
    return cumulative


def _cumulative(interior_load, cumulative) -> np.ndarray:
    if (interior_load is None) == (cumulative is None):
        raise ValueError("give exactly one of interior_load and cumulative")
    if cumulative is not None:
        return np.asarray(cumulative, dtype=float)
    return cumulative_load(interior_load)


def solve_chains_exact(
    interior_load: np.ndarray | None,
    h0: float,
    R: float,
    E: float,
    *,
    cumulative: np.ndarray | None = None,
    wall_force_guess: np.ndarray | None = None,
    tolerance: float = 1e-14,
    max_iterations: int = 60,
    tie_tolerance: float = TIE_TOLERANCE,
) -> ChainSolution:
    """Exact Hertz equilibrium of every chain under its total loads.

    interior_load: (n_chains, m-1) loads (N) along the chain, or None and
    cumulative: (n_chains, m) cumulative loads (N). h0: initial overlap (m); the
    chain length fixes sum_b h_b = m h0. R, E: Hertz parameters (m, Pa).
    wall_force_guess: (n_chains,) estimate of f_0 (N) for a warm start.
    tolerance: relative accuracy of every bond overlap (dimensionless).
    tie_tolerance: bonds whose cumulative load is within tie_tolerance times the
    chain's force scale f(h0) + max|C| of the minimum count as tied (see below).

    Method. Write x = f_0 + min_b C_b >= 0, the force in the weakest bond, and
    S_b = C_b - min C >= 0; then g(x) = sum_b h(x + S_b) is increasing and
    concave. If g(0) >= m h0 the weakest bond is open: x = 0, every other bond
    has h(S_b) and the open bond takes the leftover m h0 - sum of the others
    (<= 0); several tied weakest bonds share it equally (the particles between
    them then carry no net load and their split is indeterminate). g(0) is
    evaluated only where Jensen's bound g(0) <= m h(mean S) allows an open bond.
    Otherwise x in (0, f(h0)] solves g(x) = m h0 by Newton's method, safeguarded
    by bisection on the bracket, vectorised over all chains. A chain stops when
    the Newton step is below 3 sqrt(tolerance) x: the last step is then applied
    to the overlaps to first order (h_b += h'_b dx), whose neglected second-order
    term is at most (dx / x)^2 / 9 <= tolerance relative, and which keeps
    sum_b h_b = m h0 to rounding.
    """
    cumul = _cumulative(interior_load, cumulative)
    n_chains, m = cumul.shape
    c = hertz_coefficient(R, E)
    inv_c = 1.0 / c
    two_thirds_inv_c = 2.0 / 3.0 * inv_c
    force_h0 = c * h0 ** 1.5
    target = m * h0

    c_min = cumul.min(axis=1)
    spread = cumul - c_min[:, None]                       # S_b >= 0, N

    overlap = np.empty((n_chains, m))
    compliance = np.zeros((n_chains, m))
    weakest_force = np.zeros(n_chains)
    open_chain = np.zeros(n_chains, dtype=bool)
    tied_bonds = np.zeros((n_chains, m), dtype=bool)

    maybe_open = np.flatnonzero(spread.sum(axis=1) >= m * force_h0)   # Jensen screen
    if maybe_open.size:
        s_open = spread[maybe_open]
        q0 = np.cbrt(s_open * inv_c)
        h_at_zero = q0 * q0
        is_open = h_at_zero.sum(axis=1) >= target
        rows = maybe_open[is_open]
        open_chain[rows] = True
        if rows.size:
            scale = force_h0 + np.abs(cumul[rows]).max(axis=1)
            tied = s_open[is_open] <= (tie_tolerance * scale)[:, None]
            h_open = np.where(tied, 0.0, h_at_zero[is_open])
            leftover = target - h_open.sum(axis=1)
            n_tied = tied.sum(axis=1)
            overlap[rows] = np.where(tied, (leftover / n_tied)[:, None], h_open)
            tied_bonds[rows] = tied

    iterations = 0
    converged = True
    work = np.flatnonzero(~open_chain)
    if work.size:
        every = work.size == n_chains
        s = spread if every else spread[work]
        lo = np.zeros(work.size)
        hi = np.full(work.size, force_h0)   # g(f(h0)) >= m h(f(h0)) = m h0
        x = None
        if wall_force_guess is not None:
            guess = np.asarray(wall_force_guess, dtype=float)
            guess = (guess if every else guess[work]) + (c_min if every else c_min[work])
            if np.all(np.isfinite(guess)):
                x = guess
        if x is None:
            x = force_h0 - s.mean(axis=1)    # linearisation about the pre-stress
        # a guess at (or within rounding of) x = 0 would see the infinite slope of
        # the weakest bond and stall; such guesses restart from the bracket midpoint
        bad = ~((x > 1e-6 * hi) & (x <= hi))
        if np.any(bad):
            x = np.where(bad, 0.5 * hi, x)
        accept = 3.0 * np.sqrt(tolerance)
        for iterations in range(1, max_iterations + 1):
            q = x[:, None] + s
            q *= inv_c
            np.cbrt(q, out=q)
            g = np.einsum("ij,ij->i", q, q)
            inv_q = np.reciprocal(q)
            slope = two_thirds_inv_c * inv_q.sum(axis=1)
            step = (target - g) / slope
            done = np.abs(step) <= accept * x
            if np.all(done) and work.size == n_chains:
                # common case: every chain finishes together; no gathers needed
                inv_q *= two_thirds_inv_c
                compliance = inv_q
                q *= q
                q += inv_q * step[:, None]
                overlap = q
                weakest_force = x + step
                work = work[:0]
                break
            if np.any(done):
                rows = work[done]
                slope_b = two_thirds_inv_c * inv_q[done]
                qd = q[done]
                overlap[rows] = qd * qd + slope_b * step[done, None]
                compliance[rows] = slope_b
                weakest_force[rows] = x[done] + step[done]
                keep = ~done
                if not np.any(keep):
                    work = work[keep]
                    break
                work, s, x, lo, hi, g, step = (work[keep], s[keep], x[keep], lo[keep],
                                               hi[keep], g[keep], step[keep])
            above = g > target
            hi = np.where(above, x, hi)
            lo = np.where(above, lo, x)
            x_new = x + step
            outside = ~((x_new > lo) & (x_new < hi))
            x = np.where(outside, 0.5 * (lo + hi), x_new) if np.any(outside) else x_new
        if work.size:
            # max_iterations reached: report, and keep the last finite iterate
            converged = False
            q = np.cbrt((x[:, None] + s) * inv_c)
            overlap[work] = q * q
            compliance[work] = two_thirds_inv_c / q
            weakest_force[work] = x

    wall_force = weakest_force - c_min
    return ChainSolution(overlap=overlap, wall_force=wall_force, bond_compliance=compliance,
                         open_chain=open_chain, tied=tied_bonds, iterations=iterations,
                         converged=converged)


def indeterminate_particles(tied: np.ndarray) -> np.ndarray:
    """Interior particles whose position the chain equilibrium does not fix, (n, m-1).

    tied: (n_chains, m) the tied open bonds (:attr:`ChainSolution.tied`). With two or more
    tied bonds t_1 < ... < t_k in a chain, the particles I with t_1 < I <= t_k (between
    the first and the last of them; particle I lies between bonds I-1 and I) form
    segments that carry no net load and touch the rest of the chain only through
    force-free open bonds: any split of the leftover length among the tied bonds that
    keeps every one of them open (h <= 0) is an equilibrium with the same energy. The
    other particles, the other bonds' overlaps and the sum of the tied overlaps are
    unique. A chain with one open bond is fully determined.
    """
    tied = np.asarray(tied, dtype=bool)
    n_chains, m = tied.shape
    if m < 2:
        return np.zeros((n_chains, 0), dtype=bool)
    index = np.arange(m)
    first = np.where(tied, index, m).min(axis=1)
    last = np.where(tied, index, -1).max(axis=1)
    particle = np.arange(1, m)
    return (particle > first[:, None]) & (particle <= last[:, None])


def taylor_chain_increment(
    stiffness: np.ndarray,
    load_increment: np.ndarray | None = None,
    *,
    cumulative_increment: np.ndarray | None = None,
    method: str = "compliance",
) -> tuple[np.ndarray, np.ndarray]:
    """One linearised (Eq. 5) step of every chain: solve K du = dF, return dh.

    stiffness: (n_chains, m) bond tangent stiffnesses K_b (N/m) at the current state.
    load_increment: (n_chains, m-1) interior load increments dF (N), or None and
    cumulative_increment: (n_chains, m) their cumulative sums dC (N).
    Returns (overlap_increment (n_chains, m) in m, singular (n_chains,) bool).

    The chain stiffness matrix is the symmetric tridiagonal
    (K_{I-1} + K_I) du_I - K_{I-1} du_{I-1} - K_I du_{I+1} = dF_I with du_0 = du_m = 0.
    method "compliance" (default) uses its closed-form solution: with bond force
    increments df_b = df_0 + dC_b and dh_b = df_b / K_b, the fixed length
    sum_b dh_b = 0 gives df_0 = -sum_b (dC_b / K_b) / sum_b (1 / K_b); a handful
    of vectorised array operations. method "tridiagonal" stacks all chains into
    one block-diagonal tridiagonal system solved by LAPACK dptsv (LDL^T); the two
    agree to rounding (tested), the first is several times faster.
    A chain with any bond of K <= 0 (open contact) is *singular* for this scheme:
    it is returned with dh = 0 and flagged, never solved.
    """
    K = np.asarray(stiffness, dtype=float)
    d_cumulative = _cumulative(load_increment, cumulative_increment)
    n_chains, m = K.shape
    singular = ~np.all(K > 0.0, axis=1)
    if m == 1 or n_chains == 0:
        return np.zeros((n_chains, m)), singular
    if np.any(singular):
        K = np.where(singular[:, None], 1.0, K)
        d_cumulative = np.where(singular[:, None], 0.0, d_cumulative)
    if method == "compliance":
        compliance = np.reciprocal(K)
        df0 = -np.einsum("ij,ij->i", d_cumulative, compliance) / compliance.sum(axis=1)
        overlap_increment = (d_cumulative + df0[:, None]) * compliance
    elif method == "tridiagonal":
        d_load = np.diff(d_cumulative, axis=1)           # dF_I = dC_I - dC_{I-1}
        diagonal = K[:, :-1] + K[:, 1:]                  # (n, m-1)
        coupling = np.zeros((n_chains, m - 1))
        coupling[:, :-1] = -K[:, 1:-1]                   # between interior I and I+1
        from scipy.linalg import lapack  # imported where it runs

        _, _, solution, info = lapack.dptsv(diagonal.ravel(), coupling.ravel()[:-1],
                                            d_load.reshape(-1, 1))
        if info != 0:
            # not positive definite in floating point: refuse all, the caller falls back
            return np.zeros((n_chains, m)), np.ones(n_chains, dtype=bool)
        du = np.zeros((n_chains, m + 1))
        du[:, 1:-1] = solution.reshape(n_chains, m - 1)
        overlap_increment = -(du[:, 1:] - du[:, :-1])
    else:
        raise ValueError(f"taylor_chain_increment method must be one of {TAYLOR_METHODS}, "
                         f"got {method!r}")
    if np.any(singular):
        overlap_increment[singular] = 0.0
    return overlap_increment, singular


def chain_displacement(overlap: np.ndarray, h0: float) -> np.ndarray:
    """Interior displacements (m) along the chain from the bond overlaps.

    overlap: (n_chains, m) (m). Returns (n_chains, m-1): u_I = sum_{b<I} (h0 - h_b),
    summed from wall particle 0 (u_0 = 0). The wall values are fixed and omitted.
    """
    h = np.asarray(overlap, dtype=float)
    return np.cumsum(h0 - h[:, :-1], axis=1)


def chain_force_residual(overlap: np.ndarray, interior_load: np.ndarray | None,
                         R: float, E: float, *,
                         cumulative: np.ndarray | None = None) -> np.ndarray:
    """Exact-Hertz force residual f_{I-1} - f_I + F_I (N) of interior particles, (n, m-1).

    Loads as interior_load (n, m-1) or cumulative (n, m); with cumulative loads the
    residual is evaluated as (f - C)_{I-1} - (f - C)_I (the same quantity).
    """
    f = hertz_force(overlap, R, E)
    if cumulative is None:
        return f[:, :-1] - f[:, 1:] + np.asarray(interior_load, dtype=float)
    if interior_load is not None:
        raise ValueError("give exactly one of interior_load and cumulative")
    free = f - cumulative
    return free[:, :-1] - free[:, 1:]
