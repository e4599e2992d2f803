"""Compiled per-event kernels of the deformable models (numba).

A deformable drying event solves the ~2 n chains of an n x n lattice (a Taylor step, or an
exact root-find per chain for ``chain_exact``), moves all its throats, solves every
cluster's critical deficit and curvature and writes the vapour factor's entries anew. In
NumPy that is about a hundred whole-lattice array passes and Python-level loops over the
clusters per event, each cheap but each paying its own call and memory traffic. The
kernels below do the same arithmetic element by element, chain by chain and cluster by
cluster, in one or two passes each.

They compute what the NumPy functions they stand for compute, in the same order of
operations, so that most give the same numbers bit for bit (tested): the closed-form chain
loads, the displacements and residuals, the published state, the Eq. 7 aperture rule, the
critical deficits and the vapour factor's entries (r**4 is taken from NumPy where it
enters: numba's power can differ from NumPy's in the last bit, in loops that LLVM
vectorises, for ~5 % of radii). Three places differ by rounding only: the Taylor step's
two sums per chain, sum_b dC_b / K_b and sum_b 1 / K_b, and the exact chain solve's sums
over its bonds are accumulated left to right here and in NumPy's blocked order there (and
its cube roots come from Halley steps, within 4 ulp of np.cbrt, see _cube_root); and
the curvature solve's sin, cos and arcsin come from the C library here and from NumPy's
own implementations there (an ulp apart).

numba compiles each kernel at its first call and caches the machine code next to this file
(``cache=True``), so only a machine's first deformable run pays the compilation (about
5 s here); this module is imported only where ``mechanics.kernels`` selects it, so rigid
runs never load numba. ``error_model="numpy"``: a division by zero gives inf or nan as in NumPy.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["chain_loads", "paper_steps", "chain_state", "publish", "eq7_update",
           "eq7_update_throats", "cluster_curvature", "kept_values", "chain_exact",
           "chain_exact_step", "critical_deficits"]


@njit(cache=True, error_model="numpy")
def chain_loads(pressure, scale, out_x, out_y):
    """Cumulative chain loads (N) of pore pressures ``pressure`` (ny, nx) Pa, written into
    ``out_x`` (ny+1, nx) and ``out_y`` (nx+1, ny); ``scale`` = A_p / sqrt 2 (m^2).

    The closed form of :meth:`netmodel.mechanics.Lattice.chain_cumulative_loads`: for
    x-chain J, C_b = scale ((P[J-1, 0] - P[J-1, b]) + (P[J, 0] - P[J, b])) with P = 0 off
    the lattice; the y-chains likewise with rows and columns swapped.
    """
    ny, nx = pressure.shape
    for J in range(ny + 1):
        for b in range(nx):
            above = pressure[J - 1, 0] - pressure[J - 1, b] if J >= 1 else 0.0
            below = pressure[J, 0] - pressure[J, b] if J < ny else 0.0
            out_x[J, b] = scale * (above + below)
    for I in range(nx + 1):
        for b in range(ny):
            left = pressure[0, I - 1] - pressure[b, I - 1] if I >= 1 else 0.0
            right = pressure[0, I] - pressure[b, I] if I < nx else 0.0
            out_y[I, b] = scale * (left + right)


@njit(cache=True, error_model="numpy")
def _row_changed(new, old, i):
    """Does chain ``i`` have any cumulative load in ``new`` that differs from ``old``?"""
    for b in range(new.shape[1]):
        if new[i, b] != old[i, b]:
            return True
    return False


@njit(cache=True, error_model="numpy")
def paper_steps(overlap, new, old, substeps, linear_range, E, R):
    """The paper's Taylor steps (Eqs. 5-6) of every chain whose cumulative loads changed.

    overlap: (n, m) bond overlaps before (m); new, old: (n, m) cumulative loads (N) now and
    at the last solve; E, R: Hertz modulus (Pa) and radius (m). Each of ``substeps`` steps
    takes K = 2 E sqrt(h R / 2) at the current overlaps and the compliance solution
    df_0 = -sum(dC / K) / sum(1 / K), dh = (dC + df_0) / K of the step's share dC of the
    increment. A chain is *flagged* (its overlaps frozen at the step before) when a bond
    has K <= 0 (an open contact) or a step moves a bond by |dh| >= linear_range h.

    Returns (overlap after (n, m), changed (n,), flagged (n,)); unchanged chains keep
    their overlaps exactly.
    """
    n, m = overlap.shape
    after = overlap.copy()
    changed = np.zeros(n, dtype=np.bool_)
    flagged = np.zeros(n, dtype=np.bool_)
    compliance = np.empty(m)
    step = np.empty(m)
    increment = np.empty(m)
    half_R = R / 2.0
    for i in range(n):
        changed[i] = _row_changed(new, old, i)
        if not changed[i]:
            continue
        for b in range(m):
            step[b] = (new[i, b] - old[i, b]) / substeps
        for _ in range(substeps):
            # the compliances and the checks in loops without early exits, which the
            # compiler vectorises; the sums stay left to right
            closed = True
            for b in range(m):
                K = 2.0 * E * np.sqrt(max(after[i, b], 0.0) * half_R)
                closed &= K > 0.0
                compliance[b] = 1.0 / K
            if not closed:
                flagged[i] = True
                break
            weighted = 0.0
            total = 0.0
            for b in range(m):
                weighted += step[b] * compliance[b]
                total += compliance[b]
            df0 = -weighted / total
            linear = True
            for b in range(m):
                increment[b] = (step[b] + df0) * compliance[b]
                linear &= not abs(increment[b]) >= linear_range * after[i, b]
            if not linear:
                flagged[i] = True
                break
            for b in range(m):
                after[i, b] = after[i, b] + increment[b]
    return after, changed, flagged


@njit(cache=True, error_model="numpy")
def chain_state(overlap, cumulative, h0, coefficient):
    """Interior displacements (n, m-1) in m and the largest exact-Hertz force residual
    per chain (n,) in N of overlaps ``overlap`` (n, m) under cumulative loads
    ``cumulative`` (n, m): u_I = sum_{b<I} (h0 - h_b) (as
    :func:`netmodel.mechanics.chains.chain_displacement`) and
    max_I |(f - C)_{I-1} - (f - C)_I| with f = coefficient h^{3/2} for h > 0, else 0
    (:func:`netmodel.mechanics.chains.chain_force_residual`)."""
    n, m = overlap.shape
    u = np.empty((n, m - 1))
    residual = np.zeros(n)
    free = np.empty(m)
    for i in range(n):
        total = 0.0
        for b in range(m - 1):
            total += h0 - overlap[i, b]
            u[i, b] = total
        for b in range(m):  # apart from the maximum, so that it vectorises
            h = max(overlap[i, b], 0.0)
            free[b] = coefficient * h * np.sqrt(h) - cumulative[i, b]
        worst = 0.0
        for b in range(1, m):
            r = abs(free[b - 1] - free[b])
            worst = r if (r > worst or r != r) else worst  # a nan stays
        residual[i] = worst
    return u, residual


@njit(cache=True, error_model="numpy")
def publish(u_x, u_y, h_x, h_y):
    """A chain-model state from its chains, with its summary.

    u_x (ny+1, nx-1), h_x (ny+1, nx): interior displacements and overlaps (m) of the
    x-chains (particle rows, horizontal contacts); u_y (nx+1, ny-1), h_y (nx+1, ny): those
    of the y-chains. Returns (displacement (ny+1, nx+1, 2), overlap_horizontal (ny+1, nx),
    overlap_vertical (ny, nx+1), open contacts (h <= 0), max particle |u|^2 (m^2; it may
    overflow to inf for a diverged state, the caller then takes the exact norm), every
    value finite).
    """
    n_x, nx = h_x.shape
    n_y, ny = h_y.shape
    displacement = np.zeros((n_x, n_y, 2))
    for J in range(n_x):
        for I in range(1, nx):
            displacement[J, I, 0] = u_x[J, I - 1]
    for I in range(n_y):
        for J in range(1, ny):
            displacement[J, I, 1] = u_y[I, J - 1]
    finite = True
    largest = 0.0
    for J in range(n_x):
        for I in range(n_y):
            ux = displacement[J, I, 0]
            uy = displacement[J, I, 1]
            finite &= np.isfinite(ux) & np.isfinite(uy)
            square = ux * ux + uy * uy
            largest = square if (square > largest or square != square) else largest
    horizontal = np.empty((n_x, nx))
    vertical = np.empty((ny, n_y))
    open_x, finite_x = _copy_overlaps(h_x, horizontal)
    open_y, finite_y = _copy_overlaps(h_y, vertical.T)  # the y-chains are its columns
    return (displacement, horizontal, vertical, open_x + open_y, largest,
            finite and finite_x and finite_y)


@njit(cache=True, error_model="numpy")
def _copy_overlaps(overlap, out):
    """Copy the chains' overlaps ``overlap`` (m) into ``out`` (same shape, any layout);
    return (contacts with h <= 0, every h finite)."""
    count = 0
    finite = True
    for i in range(overlap.shape[0]):
        for b in range(overlap.shape[1]):
            h = overlap[i, b]
            out[i, b] = h
            count += h <= 0.0
            finite &= np.isfinite(h)
    return count, finite


@njit(cache=True, error_model="numpy")
def eq7_update(radius, after, before, a, min_radius):
    """Eq. 7 in place: radius += -dh (1 - eps) / (2 sqrt(1 + (1 - eps)^2)), eps = h / 2a,
    for the contact overlaps ``before`` -> ``after`` (m) of each throat, then radii below
    ``min_radius`` (m) raised to it; returns how many were. All arrays of one shape (m);
    as :func:`netmodel.mechanics.aperture.updated_throat_radii` with mode "eq7"."""
    clipped = 0
    rows, cols = radius.shape
    for j in range(rows):
        for i in range(cols):
            one_minus_eps = 1.0 - before[j, i] / (2.0 * a)
            r = radius[j, i] + (-(after[j, i] - before[j, i]) * one_minus_eps
                                / (2.0 * np.sqrt(1.0 + one_minus_eps * one_minus_eps)))
            if r < min_radius:
                r = min_radius
                clipped += 1
            radius[j, i] = r
    return clipped


@njit(cache=True, error_model="numpy")
def _cap_volume(curvature, r, r4):
    """:func:`netmodel.meniscus.meniscus_volume` of one meniscus (m^3; C in 1/m, r in m,
    r4 = r**4 in m^4 as NumPy computes it: numba's power can differ from NumPy's in the
    last bit where LLVM vectorises the loop, so the callers take r**4 from NumPy)."""
    x = min(max(curvature * r / 2.0, 0.0), 1.0)
    c = 2.0 * x / r
    s = np.sqrt((1.0 - x) * (1.0 + x))
    return (np.pi / 6.0) * c * r4 * (2.0 + s) / ((1.0 + s) * (1.0 + s))


@njit(cache=True, error_model="numpy")
def cluster_curvature(deficit, owner, radius, radius4, rmax, guess, rtol, max_iter):
    """:func:`netmodel.meniscus.cluster_curvature` (``radius4`` = radius**4 from NumPy;
    ``rmax`` given, per cluster id, m; ``guess`` per cluster id, 1/m, 0 for none), cluster
    by cluster: the same safeguarded
    Newton iteration in theta (C = C* sin theta) with the same start, steps, bisection and
    stopping rules, and each cluster's sums over its menisci taken in meniscus order, as
    the NumPy version's bincounts take them. Returns C (1/m) per cluster id."""
    n = rmax.size
    m = owner.size
    # the menisci of each cluster, in meniscus order (a stable counting sort)
    start = np.zeros(n + 1, dtype=np.int64)
    for k in range(m):
        start[owner[k] + 1] += 1
    for c in range(n):
        start[c + 1] += start[c]
    fill = start[:n].copy()
    order = np.empty(m, dtype=np.int64)
    for k in range(m):
        order[fill[owner[k]]] = k
        fill[owner[k]] += 1
    out = np.zeros(n)
    half_pi = 0.5 * np.pi
    for c in range(n):
        if not rmax[c] > 0.0:
            continue
        c_hi = 2.0 / rmax[c]
        v_star = 0.0
        r4_sum = 0.0
        for j in range(start[c], start[c + 1]):
            k = order[j]
            v_star += _cap_volume(c_hi, radius[k], radius4[k])
            r4_sum += radius4[k]
        d = deficit[c]
        if d >= v_star:
            out[c] = c_hi
            continue
        if not d > 0.0:
            continue
        # the small-curvature law (a lower bound), or the warm start inside the bracket
        ci = min(8.0 * d / (np.pi * (r4_sum if r4_sum > 0.0 else 1.0)), c_hi)
        g = guess[c]
        if g > 0.0 and g < c_hi:
            ci = g
        tol = 4e-16 * d * max(start[c + 1] - start[c], 1)
        th = np.arcsin(min(ci / c_hi, 1.0))
        lo, hi = 0.0, half_pi
        ci = c_hi * np.sin(th)
        for _ in range(max_iter):
            v = 0.0
            dv = 0.0
            for j in range(start[c], start[c + 1]):
                r = radius[order[j]]
                r4 = (np.pi / 6.0) * radius4[order[j]]
                x = min(ci * (0.5 * r), 1.0)
                s = np.sqrt((1.0 - x) * (1.0 + x))
                one_s = 1.0 + s
                shape = (2.0 + s) / (one_s * one_s)
                v += r4 * ci * shape
                dv += r4 * (shape + ci * (3.0 + s) / (one_s * one_s * one_s)
                            * (ci * (0.25 * (r * r))) / s)
            f = v - d
            if abs(f) <= tol:
                break
            df = dv * (c_hi * np.cos(th))
            if f <= 0.0:
                lo = th
            elif f > 0.0:
                hi = th
            step = th - f / df
            if not np.isfinite(step) or step <= lo or step >= hi:
                step = 0.5 * (lo + hi)
            if hi - lo <= rtol:  # a bracket narrower than rtol: its midpoint
                th = 0.5 * (lo + hi)
                ci = c_hi * np.sin(th)
                break
            th = step
            ci = c_hi * np.sin(th)
        out[c] = ci
    return out


@njit(cache=True, error_model="numpy", inline="always")
def _diagonal_term(radius, throat, other, air, n_throats, prefactor_pi, length):
    """One throat slot's term of a diagonal entry (see kept_values): g to an air
    neighbour, 2 g to a meniscus, 0 for an empty slot."""
    if throat >= n_throats:
        return 0.0
    r = radius[throat]
    return (prefactor_pi * (r * r) / length) * (1.0 if air[other] else 2.0)


@njit(cache=True, error_model="numpy")
def kept_values(radius, prefactor_pi, length, bl_values, entry_source, stored_entries,
                diag_throat, diag_other, air, bl_diagonal, column_first, order):
    """:meth:`netmodel.vapour.IncrementalVapour._kept_values` in one pass: the kept
    factor's stored entries for throat radii ``radius`` (m) and occupancy ``air`` (per
    unknown), with g = prefactor_pi r^2 / length per throat (prefactor_pi = rho_v_sat D pi
    in kg/(m s), length = 2a in m, multiplied and divided in the NumPy version's order).

    An off-diagonal entry is -g of its throat or a constant of the condensed boundary
    layer (``bl_values``), as ``entry_source`` of its lattice-pattern entry
    (``stored_entries``) names; the diagonal of the unknown ``order[k]``, the first entry
    of column k (at ``column_first[k]``), sums g (air neighbour) or 2 g (meniscus) over
    its four throat slots in slot order and then its BL diagonal, as the NumPy version
    sums them, so the two give the same numbers bit for bit."""
    n_throats = radius.size
    n_bl = bl_values.size
    data = np.empty(stored_entries.size)
    for k in range(stored_entries.size):
        source = entry_source[stored_entries[k]]
        if source < n_throats:
            r = radius[source]
            data[k] = -(prefactor_pi * (r * r) / length)
        elif source < n_throats + n_bl:
            data[k] = bl_values[source - n_throats]
        else:
            data[k] = 0.0
    for k in range(order.size):
        u = order[k]
        data[column_first[k]] = (((_diagonal_term(radius, diag_throat[u, 0], diag_other[u, 0],
                                                  air, n_throats, prefactor_pi, length)
                                   + _diagonal_term(radius, diag_throat[u, 1], diag_other[u, 1],
                                                    air, n_throats, prefactor_pi, length))
                                  + _diagonal_term(radius, diag_throat[u, 2], diag_other[u, 2],
                                                   air, n_throats, prefactor_pi, length))
                                 + _diagonal_term(radius, diag_throat[u, 3], diag_other[u, 3],
                                                  air, n_throats, prefactor_pi, length)) \
            + bl_diagonal[u]
    return data


@njit(cache=True, error_model="numpy")
def eq7_update_throats(radius_vertical, overlap_horizontal, previous_horizontal,
                       radius_horizontal, overlap_vertical, previous_vertical, a, min_radius):
    """:func:`eq7_update` of both throat families in one call (vertical throats cross the
    horizontal contacts [:-1], horizontal throats the vertical contacts [:, 1:-1]);
    returns the number of clipped throats."""
    return eq7_update(radius_vertical, overlap_horizontal[:-1], previous_horizontal[:-1],
                      a, min_radius) \
        + eq7_update(radius_horizontal, overlap_vertical[:, 1:-1], previous_vertical[:, 1:-1],
                     a, min_radius)


#: Halley steps a cube root may take from its start before np.cbrt is used instead
HALLEY_STEPS = 2


@njit(cache=True, error_model="numpy", inline="always")
def _cube_root(y, start):
    """The cube root of ``y`` > 0, from ``start`` by Halley steps where that converges
    within HALLEY_STEPS of them, else ``np.cbrt(y)``.

    Halley's step for q^3 = y, q1 = q0 + q0 (y - q0^3) / (2 q0^3 + y), leaves a relative
    error of (2/3) e^3 from a start e off. A step whose correction is within 1e-6 of q
    therefore started within about 1e-6 and ends within 1e-18: the cube root to rounding
    (within 4 ulp of np.cbrt over random cases from starts up to 1e-2 off,
    against np.cbrt's correct rounding; tests/mechanics/test_mechanics_kernels.py). Two
    steps reach that from starts up to about 1e-2 off, as the last solve's overlaps are
    for most bonds one event later. ``start`` <= 0, or a start too far off, takes
    np.cbrt.
    """
    if start > 0.0:
        q = start
        for _ in range(HALLEY_STEPS):
            q3 = q * q * q
            correction = q * (y - q3) / (q3 + q3 + y)
            q += correction
            if abs(correction) <= 1e-6 * q:
                return q
    return np.cbrt(y)


@njit(cache=True, error_model="numpy", inline="always")
def _chain_constants(h0, coefficient, tolerance, m):
    """The per-solve constants of :func:`_solve_chain`: 1 / c, f(h0) = c h0^{3/2} (N),
    the overlap sum m h0 (m) and the Newton acceptance 3 sqrt(tolerance)."""
    return 1.0 / coefficient, coefficient * h0 ** 1.5, m * h0, 3.0 * np.sqrt(tolerance)


@njit(cache=True, error_model="numpy")
def _solve_chain(cumulative, start, use_start, guess, use_guess, m, inv_c, force_h0, target,
                 accept, tolerance_tie, max_iterations, overlap, compliance, tied, spread, q):
    """One chain of :func:`chain_exact` (the row views ``cumulative``, loads in N; ``start``,
    the overlaps of its last solve in m, seeding the cube roots where ``use_start``),
    written into the row views ``overlap``, ``compliance`` and ``tied``. ``spread`` and
    ``q`` are (m,) scratch. Returns (wall force N, open chain, iterations, converged)."""
    two_thirds_inv_c = 2.0 / 3.0 * inv_c
    c_min = cumulative[0]
    for b in range(1, m):
        c_min = min(c_min, cumulative[b])
    total = 0.0
    for b in range(m):
        spread[b] = cumulative[b] - c_min
        total += spread[b]
        compliance[b] = 0.0
        tied[b] = False
    if total >= m * force_h0:  # Jensen's bound allows an open bond: evaluate g(0)
        g0 = 0.0
        for b in range(m):
            q0 = np.cbrt(spread[b] * inv_c)
            q[b] = q0 * q0
            g0 += q[b]
        if g0 >= target:
            scale = 0.0
            for b in range(m):
                scale = max(scale, abs(cumulative[b]))
            scale += force_h0
            leftover = target
            n_tied = 0
            for b in range(m):
                tied[b] = spread[b] <= tolerance_tie * scale
                if tied[b]:
                    n_tied += 1
                else:
                    leftover -= q[b]
            for b in range(m):
                overlap[b] = leftover / n_tied if tied[b] else q[b]
            return -c_min, True, 0, True
    lo, hi = 0.0, force_h0
    if use_guess:
        x = guess + c_min
    else:
        x = force_h0 - total / m
    if not (x > 1e-6 * hi and x <= hi):
        x = 0.5 * hi
    for b in range(m):  # the cube roots' starts: the last solve's, or none
        q[b] = np.sqrt(start[b]) if use_start and start[b] > 0.0 else 0.0
    for it in range(1, max_iterations + 1):
        g = 0.0
        inverse_sum = 0.0
        for b in range(m):
            q[b] = _cube_root((x + spread[b]) * inv_c, q[b])
            g += q[b] * q[b]
            inverse_sum += 1.0 / q[b]
        step = (target - g) / (two_thirds_inv_c * inverse_sum)
        if abs(step) <= accept * x:
            for b in range(m):
                slope = two_thirds_inv_c * (1.0 / q[b])
                overlap[b] = q[b] * q[b] + slope * step
                compliance[b] = slope
            return (x + step) - c_min, False, it, True
        if g > target:
            hi = x
        else:
            lo = x
        x_new = x + step
        x = x_new if (x_new > lo and x_new < hi) else 0.5 * (lo + hi)
    # not converged: keep the last finite iterate, reported as such
    for b in range(m):
        qb = np.cbrt((x + spread[b]) * inv_c)
        overlap[b] = qb * qb
        compliance[b] = two_thirds_inv_c / qb
    return x - c_min, False, max_iterations, False


@njit(cache=True, error_model="numpy")
def _solve_chains(solve, cumulative, start, use_start, guess, use_guess, h0, coefficient,
                  tolerance, max_iterations, tie_tolerance, overlap, compliance, wall_force,
                  open_chain, tied):
    """:func:`_solve_chain` on every chain i with ``solve[i]`` (loads ``cumulative[i]``,
    cube roots seeded from ``start[i]`` where ``use_start``, wall-force estimate
    ``guess[i]`` where ``use_guess``), written into row i of ``overlap``, ``compliance``,
    ``tied`` and entry i of ``wall_force``, ``open_chain``; the other rows are left as
    they are. Returns (iterations, max over the chains solved; converged, all of them)."""
    n, m = cumulative.shape
    spread = np.empty(m)
    q = np.empty(m)
    inv_c, force_h0, target, accept = _chain_constants(h0, coefficient, tolerance, m)
    iterations = 0
    converged = True
    for i in range(n):
        if solve[i]:
            wall_force[i], open_chain[i], its, fine = _solve_chain(
                cumulative[i], start[i], use_start, guess[i], use_guess, m, inv_c, force_h0,
                target, accept, tie_tolerance, max_iterations, overlap[i], compliance[i],
                tied[i], spread, q)
            iterations = max(iterations, its)
            converged = converged and fine
    return iterations, converged


@njit(cache=True, error_model="numpy")
def chain_exact(cumulative, h0, coefficient, guess, use_guess, tolerance, max_iterations,
                tie_tolerance):
    """:func:`netmodel.mechanics.chains.solve_chains_exact` chain by chain: the same Jensen
    screen and open-chain rule, the same safeguarded Newton iteration on the weakest
    bond's force x (start, bracket, stopping rule and first-order last step), with each
    chain's sums taken left to right and each iteration's cube roots from the previous
    iteration's by Halley steps where they reach them to rounding (see _cube_root).

    cumulative: (n, m) loads (N); h0 (m); coefficient c of f = c h^{3/2} (N/m^{3/2});
    guess: (n,) wall-force estimates (N), used when ``use_guess`` (the caller checks that
    they are finite). Returns (overlap (n, m) m, wall force (n,) N, bond compliance (n, m)
    m/N, open chain (n,), tied bonds (n, m), iterations (max over chains), converged).
    """
    n, m = cumulative.shape
    overlap = np.empty((n, m))
    compliance = np.empty((n, m))
    wall_force = np.zeros(n)
    open_chain = np.zeros(n, dtype=np.bool_)
    tied = np.empty((n, m), dtype=np.bool_)
    iterations, converged = _solve_chains(
        np.ones(n, dtype=np.bool_), cumulative, cumulative, False, guess, use_guess, h0,
        coefficient, tolerance, max_iterations, tie_tolerance, overlap, compliance,
        wall_force, open_chain, tied)
    return overlap, wall_force, compliance, open_chain, tied, iterations, converged


@njit(cache=True, error_model="numpy")
def chain_exact_step(new, old, overlap, compliance, wall_force, h0, coefficient, tolerance,
                     max_iterations, tie_tolerance):
    """:class:`netmodel.mechanics.ChainExactSolver`'s solve of every chain in one call.

    new, old: (n, m) cumulative loads (N) now and at the last solve; overlap, compliance,
    wall_force: the chains' state after it (m, m/N, N). A chain whose loads are unchanged
    keeps its state exactly; the others are solved as by :func:`chain_exact` from the
    linear prediction f_0 = f_0,old - sum_b h'_b dC_b / sum_b h'_b (h' = dh/df, the bond
    compliance; f_0,old where the chain was open), used when every changed chain's
    prediction is finite, as in the NumPy solver, with their cube roots started from the
    last solve's overlaps (see _cube_root). Returns (overlap, compliance, wall force,
    changed (n,), iterations, converged), fresh arrays.
    """
    n, m = new.shape
    changed = np.zeros(n, dtype=np.bool_)
    guess = np.empty(n)
    finite = True
    for i in range(n):
        changed[i] = _row_changed(new, old, i)
        if not changed[i]:
            continue
        total = 0.0
        weighted = 0.0
        for b in range(m):
            total += compliance[i, b]
            weighted += compliance[i, b] * (new[i, b] - old[i, b])
        guess[i] = wall_force[i] - weighted / total if total > 0.0 else wall_force[i]
        finite = finite and np.isfinite(guess[i])
    out_overlap = overlap.copy()
    out_compliance = compliance.copy()
    out_wall = wall_force.copy()
    iterations, converged = _solve_chains(
        changed, new, overlap, True, guess, finite, h0, coefficient, tolerance,
        max_iterations, tie_tolerance, out_overlap, out_compliance, out_wall,
        np.zeros(n, dtype=np.bool_), np.empty((n, m), dtype=np.bool_))
    return out_overlap, out_compliance, out_wall, changed, iterations, converged


@njit(cache=True, error_model="numpy")
def critical_deficits(owner, radius, radius4, n_pores, alive, pore_volume):
    """:func:`netmodel.clusters.critical_deficits` in one pass: V*_c (m^3) per cluster id
    from each meniscus's owner and radius (m; ``radius4`` = radius**4 from NumPy), the
    clusters' pore counts, alive flags and the pore volume (m^3). The same per-meniscus volumes summed per cluster in meniscus
    order (as the bincount there), so the same numbers bit for bit."""
    n = n_pores.size
    rmax = np.zeros(n)
    for k in range(owner.size):
        rmax[owner[k]] = max(rmax[owner[k]], radius[k])
    vstar = np.zeros(n)
    for k in range(owner.size):
        vstar[owner[k]] += _cap_volume(2.0 / rmax[owner[k]], radius[k], radius4[k])
    out = np.empty(n)
    for c in range(n):
        if not alive[c]:
            out[c] = np.inf
        elif n_pores[c] == 1:
            out[c] = pore_volume
        else:
            out[c] = min(vstar[c], n_pores[c] * pore_volume)
    return out
