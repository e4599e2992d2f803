"""Menisci in cylindrical throats: Eq. 3 of the paper and the per-cluster curvature.

A meniscus in a throat of radius r (m) with total curvature C (1/m) has receded from
flat by the spherical-cap volume (Eq. 3)

    dV(C; r) = (pi/3) (2/C)^3 (1 - s)^2 (2 + s),   s = sqrt(1 - (C/C*)^2),  C* = 2/r.

Using 1 - s = x^2 / (1 + s) with x = C/C* = C r / 2 this is rewritten without any
cancellation or 0/0 as

    dV(C; r) = (pi/6) C r^4 (2 + s) / (1 + s)^2,

which gives pi r^4 C / 8 for C -> 0 and the hemisphere (2/3) pi r^3 at C = C*.
"""

from __future__ import annotations

import numpy as np


def _cap(curvature, radius):
    """(C clipped to [0, 2/r], s = sqrt(1 - (C r / 2)^2), radius) as float arrays."""
    radius = np.asarray(radius, dtype=float)
    # np.clip's own numbers, without its per-call checks
    x = np.minimum(np.maximum(np.asarray(curvature, dtype=float) * radius / 2.0, 0.0), 1.0)
    return 2.0 * x / radius, np.sqrt((1.0 - x) * (1.0 + x)), radius


def _slope_term(c, s, r2_4):
    """The part of d(dV)/dC / ((pi/6) r^4) that comes from s(C), for r2_4 = r^2 / 4 (m^2);
    infinite at the hemisphere (s = 0, by the division: call under
    ``np.errstate(divide="ignore")``)."""
    one_s = 1.0 + s
    return c * (3.0 + s) / (one_s * one_s * one_s) * (c * r2_4) / s


def meniscus_volume(curvature, radius, radius4=None):
    """Volume (m^3) receded from a flat meniscus at total curvature C (1/m) in a throat r (m).

    Valid for 0 <= C <= 2/r; C is clipped to that range (a meniscus cannot pass its
    hemisphere without invading). ``radius4``: ``radius**4`` (m^4) where the caller keeps
    it (the power is the costliest step here).
    """
    c, s, radius = _cap(curvature, radius)
    r4 = radius**4 if radius4 is None else radius4
    return (np.pi / 6.0) * c * r4 * (2.0 + s) / (1.0 + s) ** 2


def meniscus_volume_dC(curvature, radius):
    """d(meniscus_volume)/dC (m^4); infinite at the hemisphere C = 2/r."""
    c, s, radius = _cap(curvature, radius)
    with np.errstate(divide="ignore", invalid="ignore"):
        return (np.pi / 6.0) * radius**4 * ((2.0 + s) / (1.0 + s) ** 2
                                           + _slope_term(c, s, 0.25 * radius**2))


def _radius_parts(radius):
    """What :func:`_volume_and_slope` needs of the radii (m), computed once per solve."""
    return 0.5 * radius, (np.pi / 6.0) * radius**4, 0.25 * radius**2


def _volume_and_slope(curvature, parts):
    """meniscus_volume and meniscus_volume_dC in one pass at ``curvature`` (1/m), for
    radii given as :func:`_radius_parts` (their powers hoisted out of the Newton loop).

    For the curvature solve: ``curvature`` lies in [0, 2 / r] up to rounding, so only
    x = C r / 2 is clamped (at 1), and the slope is infinite where s = 0 by the division
    itself (call under ``np.errstate(divide="ignore")``)."""
    half_r, r4, r2_4 = parts
    x = np.minimum(curvature * half_r, 1.0)
    s = np.sqrt((1.0 - x) * (1.0 + x))
    shape = (2.0 + s) / (1.0 + s) ** 2
    return r4 * curvature * shape, r4 * (shape + _slope_term(curvature, s, r2_4))


def cluster_max_radius(owner, radius, n_clusters):
    """Largest meniscus radius (m) of every cluster; 0 where a cluster has no meniscus."""
    rmax = np.zeros(n_clusters)
    np.maximum.at(rmax, owner, radius)
    return rmax


def critical_deficit(owner, radius, n_clusters, rmax=None):
    """V*_c (m^3): deficit at which the largest meniscus of cluster c is a hemisphere."""
    if rmax is None:
        rmax = cluster_max_radius(owner, radius, n_clusters)
    c_star = 2.0 / rmax[owner]
    return np.bincount(owner, meniscus_volume(c_star, radius), minlength=n_clusters)


#: cluster_curvature's bracket tolerance (in theta, rad) and iteration limit
CURVATURE_RTOL, CURVATURE_MAX_ITERATIONS = 1e-13, 100


def cluster_curvature(deficit, owner, radius, n_clusters, rmax=None, rtol=CURVATURE_RTOL,
                      max_iter=CURVATURE_MAX_ITERATIONS, guess=None):
    """Uniform curvature C_c (1/m) of every cluster, solving sum_m dV(C; r_m) = deficit_c.

    The root lies in [0, C*], C* = 2 / max r_m; C = 0 where deficit <= 0, and C = C* where
    the deficit reaches the critical deficit. The unknown is the angle theta in
    [0, pi/2] with C = C* sin(theta): in C the volume sum has a square-root singularity at
    C* (its largest meniscus's s = cos(theta) -> 0), where clusters spend much of their
    time (just below their invasion), and Newton in C is slow there; in theta the sum is
    smooth on the whole bracket. Safeguarded Newton on all clusters at once: a step that
    leaves the bracket is replaced by bisection, so convergence is guaranteed; iteration
    stops once the volume sum matches to rounding or the bracket is below ``rtol`` (in
    theta, so below rtol C* in C). ``guess`` (1/m per cluster, e.g. the previous event's
    curvatures) is the starting point where it lies inside the bracket; it changes the
    cost, not the answer.
    """
    deficit = np.asarray(deficit, dtype=float)
    if rmax is None:
        rmax = cluster_max_radius(owner, radius, n_clusters)
    has = rmax > 0
    c_hi = np.where(has, 2.0 / np.where(has, rmax, 1.0), 0.0)
    v_star = np.bincount(owner, meniscus_volume(c_hi[owner], radius), minlength=n_clusters)
    active = has & (deficit > 0) & (deficit < v_star)
    out = np.where(has & (deficit >= v_star), c_hi, 0.0)
    if not active.any():
        return out
    # Start from the small-curvature law, which is a lower bound (dV is convex in C).
    r4 = np.bincount(owner, radius**4, minlength=n_clusters)
    c = np.where(active, np.minimum(8.0 * deficit / (np.pi * np.where(r4 > 0, r4, 1.0)), c_hi), 0.0)
    if guess is not None:
        guess = np.asarray(guess, dtype=float)
        c = np.where(active & (guess > 0) & (guess < c_hi), guess, c)
    # converged where the volume sum matches to rounding (a few ulp per meniscus)
    tol = 4e-16 * deficit * np.maximum(np.bincount(owner, minlength=n_clusters), 1)
    # The iteration runs on the clusters still iterating only (``ids``, numbered 0..k-1
    # in ``local``), so that its cost follows them and not every cluster id; each
    # cluster's arithmetic is the same as on the whole set.
    ids = np.flatnonzero(active)
    idx = np.flatnonzero(active[owner])  # menisci of the clusters still iterating
    local = np.cumsum(active) - 1  # cluster id -> place in ids (for ids only)
    o = local[owner[idx]]
    r = radius[idx]
    chi_i = c_hi[ids]
    th = np.arcsin(np.minimum(c[ids] / chi_i, 1.0))
    lo, hi = np.zeros(ids.size), np.full(ids.size, 0.5 * np.pi)
    d_i, tol_i = deficit[ids], tol[ids]
    r_parts = _radius_parts(r)
    ci = chi_i * np.sin(th)
    with np.errstate(divide="ignore", invalid="ignore"):
        for _ in range(max_iter):
            k = ids.size
            v, dv = _volume_and_slope(ci[o], r_parts)
            f = np.bincount(o, v, minlength=k) - d_i
            going = ~(np.abs(f) <= tol_i)  # converged ones keep this C as it is
            if going.any():
                # dF/dtheta = dF/dC * C* cos(theta): finite at C*, where dF/dC is not
                df = np.bincount(o, dv, minlength=k) * (chi_i * np.cos(th))
                lo = np.where(going & (f <= 0), th, lo)
                hi = np.where(going & (f > 0), th, hi)
                step = th - f / df
                bad = ~np.isfinite(step) | (step <= lo) | (step >= hi)
                th_new = np.where(bad, 0.5 * (lo + hi), step)
                # a bracket narrower than rtol: its midpoint is the answer
                narrow = going & (hi - lo <= rtol)
                going &= ~narrow
                th = np.where(going, th_new, np.where(narrow, 0.5 * (lo + hi), th))
                ci = np.where(going | narrow, chi_i * np.sin(th), ci)
            if going.all():
                continue
            c[ids[~going]] = ci[~going]
            if not going.any():
                break
            keep = going[o]
            renumber = np.cumsum(going) - 1
            o, r_parts = renumber[o[keep]], tuple(part[keep] for part in r_parts)
            ids, th, ci, lo, hi = ids[going], th[going], ci[going], lo[going], hi[going]
            d_i, tol_i, chi_i = d_i[going], tol_i[going], chi_i[going]
        else:
            c[ids] = ci
    return np.where(has & (deficit > 0) & (deficit < v_star), c, out)
