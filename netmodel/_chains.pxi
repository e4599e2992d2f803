# The body of netmodel._chains and netmodel._chains_avx2 (the same source, built for the
# x86-64 baseline and with AVX2; netmodel.compiled loads the second where the CPU has it).
"""Compiled per-event arithmetic of the ``paper`` model (optional; built by ``pip install``).

The same loops as the numba kernels of :mod:`netmodel.kernels` that a ``paper`` or
``chain_exact`` run calls at every event (the chain loads, the Taylor steps, the exact
chain solves of ``chain_exact`` and of ``paper``'s fallback, the chain state, the
published state, the Eq. 7 aperture rule and the cluster curvatures), written operation by
operation in the same order, so that they give the numba kernels' numbers bit for bit
(tested): the module is built with ``-ffp-contract=off`` (no fused multiply-adds, as numba
does not fuse without ``fastmath``), and sqrt, cbrt, pow, sin, cos and asin come from the
C library, as numba's do. A run that uses them does not load numba (its import and the
loading of its cached kernels take ~0.6 s a process).

``min`` and ``max`` follow Python's rule as numba does (``max(a, b)`` is ``b`` only where
``b > a``), so a nan stays where it stays there.
"""

import numpy as np

from libc.math cimport asin, cbrt, cos, fabs, isfinite, pow, sin, sqrt
from libc.stdint cimport int64_t, uint8_t

cdef double PI = np.pi


cdef inline double _max(double a, double b) noexcept nogil:
    return b if b > a else a


cdef inline double _min(double a, double b) noexcept nogil:
    return b if b < a else a


def chain_loads(const double[:, ::1] pressure, double scale, double[:, ::1] out_x,
                double[:, ::1] out_y):
    """:func:`netmodel.kernels.chain_loads`: cumulative chain loads (N) of pore pressures
    ``pressure`` (ny, nx) Pa into ``out_x`` (ny+1, nx) and ``out_y`` (nx+1, ny);
    ``scale`` = A_p / sqrt 2 (m^2). Returns whether every pressure is finite (the solves'
    check, made here in one pass; numba's kernel returns None)."""
    cdef Py_ssize_t ny = pressure.shape[0], nx = pressure.shape[1], J, I, b
    cdef double above, below, left, right
    cdef bint finite = True
    for J in range(ny):
        for b in range(nx):
            finite = finite & isfinite(pressure[J, b])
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
    return bool(finite)


def paper_steps(overlap, const double[:, ::1] new,
                const double[:, ::1] old, long substeps, double linear_range, double E,
                double R):
    """:func:`netmodel.kernels.paper_steps`: the Taylor steps (Eqs. 5-6) of every chain
    whose cumulative loads changed; returns (overlap after (n, m) in m, changed (n,),
    flagged (n,))."""
    after_array = np.array(overlap, dtype=np.float64, order="C")  # copied
    cdef Py_ssize_t n = after_array.shape[0], m = after_array.shape[1], i, b, k
    changed_array = np.zeros(n, dtype=bool)
    flagged_array = np.zeros(n, dtype=bool)
    cdef double[:, ::1] after = after_array
    cdef uint8_t[::1] changed = changed_array.view(np.uint8)
    cdef uint8_t[::1] flagged = flagged_array.view(np.uint8)
    cdef double[::1] scratch = np.empty(3 * m + 3)  # the rows' compliances, steps, dh
    cdef double *compliance = &scratch[0]
    cdef double *step = &scratch[m + 1]
    cdef double *increment = &scratch[2 * m + 2]
    cdef double *row
    cdef const double *new_row
    cdef const double *old_row
    cdef double half_R = R / 2.0, weighted, total, df0
    cdef Py_ssize_t count
    cdef bint differs
    for i in range(n):
        new_row, old_row = &new[i, 0], &old[i, 0]
        differs = False
        for b in range(m):
            if new_row[b] != old_row[b]:
                differs = True
                break
        changed[i] = differs
        if not differs:
            continue
        row = &after[i, 0]
        for b in range(m):
            step[b] = (new_row[b] - old_row[b]) / <double>substeps
        for k in range(substeps):
            # each loop apart, so that the compiler vectorises the element-wise ones
            for b in range(m):
                compliance[b] = 2.0 * E * sqrt(_max(row[b], 0.0) * half_R)  # K
            count = 0
            for b in range(m):
                count += not compliance[b] > 0.0
            if count:  # an open contact
                flagged[i] = True
                break
            for b in range(m):
                compliance[b] = 1.0 / compliance[b]
            weighted = 0.0
            total = 0.0
            for b in range(m):
                weighted += step[b] * compliance[b]
                total += compliance[b]
            df0 = -weighted / total
            for b in range(m):
                increment[b] = (step[b] + df0) * compliance[b]
            count = 0
            for b in range(m):
                count += fabs(increment[b]) >= linear_range * row[b]
            if count:  # a step beyond the linear range
                flagged[i] = True
                break
            for b in range(m):
                row[b] = row[b] + increment[b]
    return after_array, changed_array, flagged_array


cdef void _chain_states(const double[:, ::1] overlap, const double[:, ::1] cumulative,
                        double h0, double coefficient, double[:, ::1] u,
                        double[::1] residual) noexcept:
    """chain_state's loops: per chain, the interior displacements (cumulative sums of
    h0 - h, m) into ``u`` and the largest exact-Hertz force residual (N) into
    ``residual``.

    Four chains at a time, each with its own running sum and maximum in bond order (the
    same operations as one chain at a time, so the same numbers): a chain's sums and
    maxima are one chain of dependent operations each, which four independent ones
    overlap."""
    cdef Py_ssize_t n = overlap.shape[0], m = overlap.shape[1], i, b, k, rows
    cdef double[:, ::1] free_view = np.empty((4, m))
    cdef double *free[4]
    cdef double *u_row[4]
    cdef const double *h_row[4]
    cdef const double *c_row[4]
    cdef double total[4]
    cdef double worst[4]
    cdef double h, r
    for k in range(4):
        free[k] = &free_view[k, 0]
    i = 0
    while i < n:
        rows = 4 if i + 4 <= n else n - i
        for k in range(rows):
            u_row[k], h_row[k], c_row[k] = &u[i + k, 0], &overlap[i + k, 0], &cumulative[i + k, 0]
            total[k] = 0.0
            worst[k] = 0.0
        for b in range(m - 1):
            for k in range(rows):
                total[k] += h0 - h_row[k][b]
                u_row[k][b] = total[k]
        for k in range(rows):
            for b in range(m):
                h = _max(h_row[k][b], 0.0)
                free[k][b] = coefficient * h * sqrt(h) - c_row[k][b]
        for b in range(1, m):
            for k in range(rows):
                r = fabs(free[k][b - 1] - free[k][b])
                worst[k] = r if (r > worst[k] or r != r) else worst[k]  # a nan stays
        for k in range(rows):
            residual[i + k] = worst[k]
        i += rows


def chain_state(const double[:, ::1] overlap, const double[:, ::1] cumulative, double h0,
                double coefficient):
    """:func:`netmodel.kernels.chain_state`: interior displacements (n, m-1) in m and the
    largest exact-Hertz force residual per chain (n,) in N."""
    cdef Py_ssize_t n = overlap.shape[0], m = overlap.shape[1]
    u_array = np.empty((n, m - 1))
    residual_array = np.zeros(n)
    _chain_states(overlap, cumulative, h0, coefficient, u_array, residual_array)
    return u_array, residual_array


cdef Py_ssize_t _copy_overlaps(const double[:, ::1] overlap, double[:, :] out,
                               bint *finite) noexcept:
    """Copy ``overlap`` (m) into ``out`` (any layout; None: no copy); return the contacts
    with h <= 0 and clear ``finite`` where an h is not finite."""
    cdef Py_ssize_t i, b, count = 0
    cdef bint copy = out is not None
    cdef double h
    for i in range(overlap.shape[0]):
        for b in range(overlap.shape[1]):
            h = overlap[i, b]
            if copy:
                out[i, b] = h
            count += h <= 0.0
            finite[0] = finite[0] & isfinite(h)
    return count


cdef tuple _displacements(const double[:, ::1] u_x, const double[:, ::1] u_y,
                          Py_ssize_t n_x, Py_ssize_t nx, Py_ssize_t n_y, Py_ssize_t ny):
    """publish's particle displacements (n_x, n_y, 2) from the chains' interior ones, the
    largest |u|^2 and whether every component is finite."""
    cdef Py_ssize_t I, J
    displacement_array = np.zeros((n_x, n_y, 2))
    cdef double[:, :, ::1] displacement = displacement_array
    cdef double ux, uy, square, largest = 0.0
    cdef bint finite = True
    for J in range(n_x):
        for I in range(1, nx):
            displacement[J, I, 0] = u_x[J, I - 1]
    for I in range(n_y):
        for J in range(1, ny):
            displacement[J, I, 1] = u_y[I, J - 1]
    # the largest |u|^2 over the particles in four running maxima (the maximum of finite
    # values does not depend on the order); where a square is nan, the rule's pass over
    # them in order, whose last nan is the one it keeps
    cdef const double *flat = &displacement[0, 0, 0]
    cdef Py_ssize_t p, k, count = n_x * n_y
    cdef double best[4]
    cdef bint nan = False
    for k in range(4):
        best[k] = 0.0
    p = 0
    while p < count:
        for k in range(4 if p + 4 <= count else count - p):
            ux = flat[2 * (p + k)]
            uy = flat[2 * (p + k) + 1]
            finite = finite & (isfinite(ux) & isfinite(uy))
            square = ux * ux + uy * uy
            nan = nan | (square != square)
            best[k] = square if square > best[k] else best[k]
        p += 4
    if nan:
        for p in range(count):
            ux = flat[2 * p]
            uy = flat[2 * p + 1]
            square = ux * ux + uy * uy
            largest = square if (square > largest or square != square) else largest
    else:
        for k in range(4):
            largest = best[k] if best[k] > largest else largest
    return displacement_array, largest, finite


def publish(const double[:, ::1] u_x, const double[:, ::1] u_y, const double[:, ::1] h_x,
            const double[:, ::1] h_y):
    """:func:`netmodel.kernels.publish`: (displacement (ny+1, nx+1, 2), overlap_horizontal
    (ny+1, nx), overlap_vertical (ny, nx+1), open contacts, max particle |u|^2 in m^2,
    every value finite)."""
    cdef Py_ssize_t n_x = h_x.shape[0], nx = h_x.shape[1], n_y = h_y.shape[0]
    cdef Py_ssize_t ny = h_y.shape[1]
    cdef bint finite_x = True, finite_y = True
    displacement_array, largest, finite = _displacements(u_x, u_y, n_x, nx, n_y, ny)
    horizontal = np.empty((n_x, nx))
    vertical = np.empty((ny, n_y))
    cdef Py_ssize_t open_x = _copy_overlaps(h_x, horizontal, &finite_x)
    cdef Py_ssize_t open_y = _copy_overlaps(h_y, vertical.T, &finite_y)
    return (displacement_array, horizontal, vertical, open_x + open_y, largest,
            bool(finite and finite_x and finite_y))


def chain_commit(overlap_array, const double[:, ::1] cumulative, double h0,
                 double coefficient, Py_ssize_t n_x):
    """chain_state then publish of one block holding both chain families (an n x n
    lattice: the x-chains are its first ``n_x`` rows, the y-chains the rest), in one call:
    (u, residual, then publish's six results), the same numbers as the two calls. The
    published overlaps are views of ``overlap_array`` (its x-chain rows, and its y-chain
    rows transposed) instead of copies: the caller keeps that array unchanged, and a
    copy of it was, inside a run, a fifth of the call."""
    cdef const double[:, ::1] overlap = overlap_array
    cdef Py_ssize_t n = overlap.shape[0], m = overlap.shape[1]
    u_array = np.empty((n, m - 1))
    residual_array = np.zeros(n)
    _chain_states(overlap, cumulative, h0, coefficient, u_array, residual_array)
    cdef const double[:, ::1] u = u_array
    displacement_array, largest, finite = _displacements(u[:n_x], u[n_x:], n_x, m,
                                                         n - n_x, m)
    cdef bint finite_h = True
    cdef Py_ssize_t open_contacts = _copy_overlaps(overlap, None, &finite_h)
    return (u_array, residual_array, displacement_array, overlap_array[:n_x],
            overlap_array[n_x:].T, open_contacts, largest, bool(finite and finite_h))


cdef Py_ssize_t _eq7(double[:, ::1] radius, const double[:, :] after,
                     const double[:, :] before, double a, double min_radius) noexcept:
    cdef Py_ssize_t j, i, clipped = 0
    cdef double one_minus_eps, r
    for j in range(radius.shape[0]):
        for i in range(radius.shape[1]):
            one_minus_eps = 1.0 - before[j, i] / (2.0 * a)
            r = radius[j, i] + (-(after[j, i] - before[j, i]) * one_minus_eps
                                / (2.0 * sqrt(1.0 + one_minus_eps * one_minus_eps)))
            if r < min_radius:
                r = min_radius
                clipped += 1
            radius[j, i] = r
    return clipped


def eq7_update_throats(double[:, ::1] radius_vertical, const double[:, :] overlap_horizontal,
                       const double[:, :] previous_horizontal, double[:, ::1] radius_horizontal,
                       const double[:, :] overlap_vertical, const double[:, :] previous_vertical,
                       double a, double min_radius):
    """:func:`netmodel.kernels.eq7_update_throats`: Eq. 7 in place for both throat
    families (vertical throats cross the horizontal contacts [:-1], horizontal throats the
    vertical contacts [:, 1:-1]); returns the number of radii raised to ``min_radius``."""
    cdef Py_ssize_t rows = overlap_horizontal.shape[0] - 1
    cdef Py_ssize_t cols = overlap_vertical.shape[1] - 1
    return _eq7(radius_vertical, overlap_horizontal[:rows], previous_horizontal[:rows],
                a, min_radius) \
        + _eq7(radius_horizontal, overlap_vertical[:, 1:cols], previous_vertical[:, 1:cols],
               a, min_radius)


cdef inline double _cap_volume(double curvature, double r, double r4) noexcept nogil:
    cdef double x = _min(_max(curvature * r / 2.0, 0.0), 1.0)
    cdef double c = 2.0 * x / r
    cdef double s = sqrt((1.0 - x) * (1.0 + x))
    return (PI / 6.0) * c * r4 * (2.0 + s) / ((1.0 + s) * (1.0 + s))


def cluster_curvature(const double[::1] deficit, const int64_t[::1] owner,
                      const double[::1] radius, const double[::1] radius4,
                      const double[::1] rmax, const double[::1] guess, double rtol,
                      long max_iter):
    """:func:`netmodel.kernels.cluster_curvature`: C (1/m) per cluster id, the safeguarded
    Newton iteration in theta (C = C* sin theta) cluster by cluster, each cluster's sums
    over its menisci in meniscus order."""
    out_array = np.zeros(rmax.shape[0])
    _curvatures(deficit, owner, radius, radius4, rmax, guess, rtol, max_iter, out_array)
    return out_array


def cluster_pressures(const double[::1] deficit, const int64_t[::1] owner,
                      const double[::1] radius, const double[::1] radius4,
                      const int64_t[::1] n_pores, const uint8_t[::1] alive,
                      const double[::1] guess, double rtol, long max_iter,
                      const int64_t[::1] cluster, double minus_gamma):
    """The engine's stage (iv) in one call (:meth:`netmodel.drying.DryingModel.pressures`
    with the compiled kernels): returns (C (1/m) per cluster id, the pore gauge pressures
    (Pa) per pore of ``cluster``).

    The same numbers as its NumPy composition: the largest meniscus radius per cluster
    (``np.maximum.at``), single-pore clusters left out of the solve (zero deficit) and
    pinned at 2 / r_max, :func:`cluster_curvature` for the others, dead ids 0, and
    ``minus_gamma`` C of its cluster in every liquid pore (``cluster`` >= 0), 0 in air."""
    cdef Py_ssize_t n = guess.shape[0], m = owner.shape[0], k, c, p
    rmax_array = np.zeros(n)
    solve_array = np.empty(n)
    out_array = np.zeros(n)
    pressure_array = np.empty(cluster.shape[0])
    cdef double[::1] rmax = rmax_array, solve = solve_array, out = out_array
    cdef double[::1] pressure = pressure_array
    cdef double r
    cdef int64_t owner_id
    for k in range(m):
        r = radius[k]
        owner_id = owner[k]
        if r > rmax[owner_id] or r != r:  # np.maximum: a nan stays
            rmax[owner_id] = r
    for c in range(n):  # a single pore's curvature is pinned below: no solve for it
        solve[c] = 0.0 if (n_pores[c] == 1 and rmax[c] > 0.0) else deficit[c]
    _curvatures(solve, owner, radius, radius4, rmax, guess, rtol, max_iter, out_array)
    for c in range(n):
        if not alive[c]:
            out[c] = 0.0
        elif n_pores[c] == 1 and rmax[c] > 0.0:
            out[c] = 2.0 / rmax[c]
    for p in range(cluster.shape[0]):
        pressure[p] = minus_gamma * out[cluster[p]] if cluster[p] >= 0 else 0.0
    return out_array, pressure_array


cdef void _curvatures(const double[::1] deficit, const int64_t[::1] owner,
                      const double[::1] radius, const double[::1] radius4,
                      const double[::1] rmax, const double[::1] guess, double rtol,
                      long max_iter, double[::1] out):
    """cluster_curvature's iteration into ``out`` (zeros on entry).

    The menisci are gathered once into cluster order, with the factors of r that every
    Newton step uses (the same products as the step computes, so the same values). Each
    sum over a cluster's menisci is then two loops: the terms, meniscus by meniscus into a
    scratch array (no term depends on another, so the compiler may evaluate several at a
    time in vector registers, each with the same IEEE operations), and their sum in
    meniscus order. The numbers are those of the one-loop form, bit for bit."""
    cdef Py_ssize_t n = rmax.shape[0], m = owner.shape[0], k, c, j, it, first, last
    cdef int64_t[::1] start = np.zeros(n + 1, dtype=np.int64)
    cdef int64_t[::1] fill = np.empty(n, dtype=np.int64)
    # per meniscus in cluster order: r, r^4, (pi / 6) r^4, r / 2, r^2 / 4, and two terms
    cdef double[:, ::1] scratch = np.empty((7, m if m > 0 else 1))
    cdef double *rr = &scratch[0, 0]
    cdef double *r4r = &scratch[1, 0]
    cdef double *p6r4 = &scratch[2, 0]
    cdef double *hr = &scratch[3, 0]
    cdef double *qr = &scratch[4, 0]
    cdef double *tv = &scratch[5, 0]
    cdef double *tdv = &scratch[6, 0]
    cdef double half_pi = 0.5 * PI, pi_6 = PI / 6.0, c_hi, v_star, r4_sum, d, ci, g, tol
    cdef double th, lo, hi, v, dv, r, x, s, one_s, shape, f, df, step
    for k in range(m):
        start[owner[k] + 1] += 1
    for c in range(n):
        start[c + 1] += start[c]
    for c in range(n):
        fill[c] = start[c]
    for k in range(m):
        j = fill[owner[k]]
        fill[owner[k]] += 1
        r = radius[k]
        rr[j] = r
        r4r[j] = radius4[k]
        p6r4[j] = pi_6 * radius4[k]
        hr[j] = 0.5 * r
        qr[j] = 0.25 * (r * r)
    for c in range(n):
        if not rmax[c] > 0.0:
            continue
        first, last = start[c], start[c + 1]
        c_hi = 2.0 / rmax[c]
        for j in range(first, last):
            tv[j] = _cap_volume(c_hi, rr[j], r4r[j])
        v_star = 0.0
        r4_sum = 0.0
        for j in range(first, last):
            v_star += tv[j]
            r4_sum += r4r[j]
        d = deficit[c]
        if d >= v_star:
            out[c] = c_hi
            continue
        if not d > 0.0:
            continue
        ci = _min(8.0 * d / (PI * (r4_sum if r4_sum > 0.0 else 1.0)), c_hi)
        g = guess[c]
        if g > 0.0 and g < c_hi:
            ci = g
        tol = 4e-16 * d * <double>(last - first if last - first > 1 else 1)
        th = asin(_min(ci / c_hi, 1.0))
        lo, hi = 0.0, half_pi
        ci = c_hi * sin(th)
        for it in range(max_iter):
            for j in range(first, last):
                x = _min(ci * hr[j], 1.0)
                s = sqrt((1.0 - x) * (1.0 + x))
                one_s = 1.0 + s
                shape = (2.0 + s) / (one_s * one_s)
                tv[j] = p6r4[j] * ci * shape
                tdv[j] = p6r4[j] * (shape + ci * (3.0 + s) / (one_s * one_s * one_s)
                                    * (ci * qr[j]) / s)
            v = 0.0
            dv = 0.0
            for j in range(first, last):
                v += tv[j]
                dv += tdv[j]
            f = v - d
            if fabs(f) <= tol:
                break
            df = dv * (c_hi * cos(th))
            if f <= 0.0:
                lo = th
            elif f > 0.0:
                hi = th
            step = th - f / df
            if not isfinite(step) or step <= lo or step >= hi:
                step = 0.5 * (lo + hi)
            if hi - lo <= rtol:  # a bracket narrower than rtol: its midpoint
                th = 0.5 * (lo + hi)
                ci = c_hi * sin(th)
                break
            th = step
            ci = c_hi * sin(th)
        out[c] = ci


# ------------------------------------------------------------------ exact chain solves
#: :data:`netmodel.kernels.HALLEY_STEPS`
cdef int HALLEY_STEPS = 2


cdef inline double _cube_root(double y, double start) noexcept nogil:
    """:func:`netmodel.kernels._cube_root`: Halley steps from ``start`` where they reach
    the root to rounding within HALLEY_STEPS, else the C library's cbrt (numba's
    np.cbrt)."""
    cdef double q, q3, correction
    cdef int k
    if start > 0.0:
        q = start
        for k in range(HALLEY_STEPS):
            q3 = q * q * q
            correction = q * (y - q3) / (q3 + q3 + y)
            q += correction
            if fabs(correction) <= 1e-6 * q:
                return q
    return cbrt(y)


cdef struct ChainOutcome:
    double wall_force
    bint open_chain
    long iterations
    bint converged


cdef ChainOutcome _solve_chain(const double *cumulative, const double *start, bint use_start,
                               double guess, bint use_guess, Py_ssize_t m, double inv_c,
                               double force_h0, double target, double accept,
                               double tolerance_tie, long max_iterations, double *overlap,
                               double *compliance, uint8_t *tied, double *spread,
                               double *q) noexcept:
    """:func:`netmodel.kernels._solve_chain` (one chain, row pointers), operation by
    operation."""
    cdef ChainOutcome out
    cdef double two_thirds_inv_c = 2.0 / 3.0 * inv_c
    cdef double c_min = cumulative[0], total = 0.0, g0, q0, scale, leftover, lo, hi, x
    cdef double g, inverse_sum, step, slope, x_new, qb
    cdef Py_ssize_t b, n_tied
    cdef long it
    for b in range(1, m):
        c_min = _min(c_min, cumulative[b])
    for b in range(m):
        spread[b] = cumulative[b] - c_min
        total += spread[b]
        compliance[b] = 0.0
        tied[b] = False
    if total >= m * force_h0:  # Jensen's bound allows an open bond: evaluate g(0)
        g0 = 0.0
        for b in range(m):
            q0 = cbrt(spread[b] * inv_c)
            q[b] = q0 * q0
            g0 += q[b]
        if g0 >= target:
            scale = 0.0
            for b in range(m):
                scale = _max(scale, fabs(cumulative[b]))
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
            out.wall_force, out.open_chain, out.iterations, out.converged = \
                -c_min, True, 0, True
            return out
    lo, hi = 0.0, force_h0
    if use_guess:
        x = guess + c_min
    else:
        x = force_h0 - total / m
    if not (x > 1e-6 * hi and x <= hi):
        x = 0.5 * hi
    for b in range(m):  # the cube roots' starts: the last solve's, or none
        q[b] = sqrt(start[b]) if use_start and start[b] > 0.0 else 0.0
    for it in range(1, max_iterations + 1):
        g = 0.0
        inverse_sum = 0.0
        for b in range(m):
            q[b] = _cube_root((x + spread[b]) * inv_c, q[b])
            g += q[b] * q[b]
            inverse_sum += 1.0 / q[b]
        step = (target - g) / (two_thirds_inv_c * inverse_sum)
        if fabs(step) <= accept * x:
            for b in range(m):
                slope = two_thirds_inv_c * (1.0 / q[b])
                overlap[b] = q[b] * q[b] + slope * step
                compliance[b] = slope
            out.wall_force, out.open_chain, out.iterations, out.converged = \
                (x + step) - c_min, False, it, True
            return out
        if g > target:
            hi = x
        else:
            lo = x
        x_new = x + step
        x = x_new if (x_new > lo and x_new < hi) else 0.5 * (lo + hi)
    # not converged: keep the last finite iterate, reported as such
    for b in range(m):
        qb = cbrt((x + spread[b]) * inv_c)
        overlap[b] = qb * qb
        compliance[b] = two_thirds_inv_c / qb
    out.wall_force, out.open_chain, out.iterations, out.converged = \
        x - c_min, False, max_iterations, False
    return out


cdef tuple _solve_chains(const uint8_t[::1] solve, const double[:, ::1] cumulative,
                         const double[:, ::1] start, bint use_start, const double[::1] guess,
                         bint use_guess, double h0, double coefficient, double tolerance,
                         long max_iterations, double tie_tolerance, double[:, ::1] overlap,
                         double[:, ::1] compliance, double[::1] wall_force,
                         uint8_t[::1] open_chain, uint8_t[:, ::1] tied):
    """:func:`netmodel.kernels._solve_chains`: every chain i with ``solve[i]``; returns
    (iterations, max over them; converged, all of them)."""
    cdef Py_ssize_t n = cumulative.shape[0], m = cumulative.shape[1], i
    cdef double[::1] scratch = np.empty(2 * m + 2)
    # _chain_constants
    cdef double inv_c = 1.0 / coefficient, force_h0 = coefficient * pow(h0, 1.5)
    cdef double target = m * h0, accept = 3.0 * sqrt(tolerance)
    cdef long iterations = 0
    cdef bint converged = True
    cdef ChainOutcome outcome
    for i in range(n):
        if solve[i]:
            outcome = _solve_chain(&cumulative[i, 0], &start[i, 0], use_start, guess[i],
                                   use_guess, m, inv_c, force_h0, target, accept,
                                   tie_tolerance, max_iterations, &overlap[i, 0],
                                   &compliance[i, 0], &tied[i, 0], &scratch[0],
                                   &scratch[m + 1])
            wall_force[i] = outcome.wall_force
            open_chain[i] = outcome.open_chain
            iterations = outcome.iterations if outcome.iterations > iterations else iterations
            converged = converged and outcome.converged
    return iterations, bool(converged)


def chain_exact(cumulative_array, double h0, double coefficient, guess_array,
                bint use_guess, double tolerance, long max_iterations, double tie_tolerance):
    """:func:`netmodel.kernels.chain_exact`: every chain's exact Hertz equilibrium under
    its loads ``cumulative`` (n, m) N; returns (overlap (n, m) m, wall force (n,) N, bond
    compliance (n, m) m/N, open chain (n,), tied bonds (n, m), iterations, converged)."""
    cdef const double[:, ::1] cumulative = cumulative_array
    cdef Py_ssize_t n = cumulative.shape[0], m = cumulative.shape[1]
    overlap = np.empty((n, m))
    compliance = np.empty((n, m))
    wall_force = np.zeros(n)
    open_chain = np.zeros(n, dtype=bool)
    tied = np.empty((n, m), dtype=bool)
    iterations, converged = _solve_chains(
        np.ones(n, dtype=np.uint8), cumulative, cumulative, False,
        np.ascontiguousarray(guess_array, dtype=np.float64), use_guess, h0, coefficient,
        tolerance, max_iterations, tie_tolerance, overlap, compliance, wall_force,
        open_chain.view(np.uint8), tied.view(np.uint8))
    return overlap, wall_force, compliance, open_chain, tied, iterations, converged


def chain_exact_step(const double[:, ::1] new, const double[:, ::1] old, overlap,
                     compliance, wall_force, double h0, double coefficient, double tolerance,
                     long max_iterations, double tie_tolerance):
    """:func:`netmodel.kernels.chain_exact_step`: the chains whose loads changed solved
    from the linear prediction of their wall force; returns (overlap, compliance, wall
    force, changed (n,), iterations, converged), fresh arrays."""
    cdef Py_ssize_t n = new.shape[0], m = new.shape[1], i, b
    cdef const double[:, ::1] h = overlap
    cdef const double[:, ::1] c = compliance
    cdef const double[::1] f = wall_force
    changed_array = np.zeros(n, dtype=bool)
    cdef uint8_t[::1] changed = changed_array.view(np.uint8)
    cdef double[::1] guess = np.empty(n)
    cdef bint finite = True
    cdef double total, weighted
    for i in range(n):
        for b in range(m):
            if new[i, b] != old[i, b]:
                changed[i] = True
                break
        if not changed[i]:
            continue
        total = 0.0
        weighted = 0.0
        for b in range(m):
            total += c[i, b]
            weighted += c[i, b] * (new[i, b] - old[i, b])
        guess[i] = f[i] - weighted / total if total > 0.0 else f[i]
        finite = finite and isfinite(guess[i])
    out_overlap = np.array(overlap, dtype=np.float64, order="C")
    out_compliance = np.array(compliance, dtype=np.float64, order="C")
    out_wall = np.array(wall_force, dtype=np.float64)
    iterations, converged = _solve_chains(
        changed, new, h, True, guess, finite, h0, coefficient, tolerance, max_iterations,
        tie_tolerance, out_overlap, out_compliance, out_wall, np.zeros(n, dtype=np.uint8),
        np.empty((n, m), dtype=np.uint8))
    return out_overlap, out_compliance, out_wall, changed_array, iterations, converged
