"""Eq. 3 of the paper: limits, monotonicity, and the per-cluster curvature solve."""

import numpy as np
import pytest

from netmodel.meniscus import (cluster_curvature, critical_deficit, meniscus_volume,
                               meniscus_volume_dC)

R = np.array([0.2e-6, 0.4e-6, 0.5e-6, 0.72e-6])


def eq3_textbook(c, r):
    """Eq. 3 exactly as printed in the paper."""
    s = np.sqrt(1 - (c / (2 / r)) ** 2)
    return np.pi * (2 / c) ** 3 / 3 * (1 - s) ** 2 * (2 + s)


def test_hemisphere_at_critical_curvature():
    # At C = C* = 2/r the cap is a hemisphere, (2/3) pi r^3: an exact value, so only
    # floating-point rounding (a few ulp) is allowed.
    np.testing.assert_allclose(meniscus_volume(2 / R, R), 2 / 3 * np.pi * R**3, rtol=1e-14)


def test_small_curvature_limit():
    # For C -> 0, dV = pi r^4 C / 8 + O(C^3); the relative correction is O((C r / 2)^2),
    # so at C r / 2 = 1e-6 the two agree to ~1e-12, and at C = 1e-300 (where the printed
    # formula gives 0/0) the rewritten form is still exact.
    c = 2e-6 / R
    np.testing.assert_allclose(meniscus_volume(c, R), np.pi * R**4 * c / 8, rtol=1e-11)
    tiny = meniscus_volume(1e-300, R)
    assert np.all(np.isfinite(tiny))
    np.testing.assert_allclose(tiny, np.pi * R**4 * 1e-300 / 8, rtol=1e-14)
    assert meniscus_volume(0.0, 0.4e-6) == 0.0


def test_matches_printed_formula_at_moderate_curvature():
    # Away from both ends the printed Eq. 3 has no cancellation problem: the rewrite
    # must agree with it to rounding (1e-13 covers the cancellation in 1 - s at x = 0.1).
    for x in (0.1, 0.3, 0.6, 0.9, 0.999):
        c = x * 2 / R
        np.testing.assert_allclose(meniscus_volume(c, R), eq3_textbook(c, R), rtol=1e-13)


def test_monotone_in_curvature():
    c = np.linspace(0, 1, 2001)[:, None] * (2 / R)[None, :]
    v = meniscus_volume(c, R[None, :])
    assert np.all(np.diff(v, axis=0) > 0)


def test_derivative_matches_finite_differences():
    # Central differences have O(h^2) truncation error; with h = 1e-5 C the relative
    # error is ~1e-10 times the curvature of dV, well below 1e-6.
    for x in (0.05, 0.4, 0.8):
        c = x * 2 / R
        h = 1e-5 * c
        fd = (meniscus_volume(c + h, R) - meniscus_volume(c - h, R)) / (2 * h)
        np.testing.assert_allclose(meniscus_volume_dC(c, R), fd, rtol=1e-6)


def test_cluster_curvature_inverts_the_volume_sum():
    rng = np.random.default_rng(3)
    owner = np.repeat(np.arange(4), [1, 3, 10, 50])
    r = rng.uniform(0.36e-6, 0.44e-6, owner.size)
    rmax = np.zeros(4)
    np.maximum.at(rmax, owner, r)
    vstar = critical_deficit(owner, r, 4)
    targets = np.array([0.0, 0.2, 0.7, 0.999999]) * vstar
    targets[0] = -1e-20  # negative deficit: flat menisci
    c = cluster_curvature(targets, owner, r, 4)
    assert c[0] == 0.0
    back = np.bincount(owner, meniscus_volume(c[owner], r), minlength=4)
    # The solve stops when the volume sum matches to a few ulp per meniscus (4e-16 n), or
    # at a bracket of 1e-13 C*: a curvature error of at most 1e-13 C* moves the volume by
    # dV/dC 1e-13 C*, which near C* (dV/dC diverges as 1 / s) is far above rounding. Each
    # cluster's bound is the larger of the two, with a factor 2 for dV/dC rising across
    # the bracket (dV is convex in C).
    n_menisci = np.bincount(owner, minlength=4)
    slope = np.bincount(owner, meniscus_volume_dC(c[owner], r), minlength=4)
    bound = np.maximum(4e-16 * n_menisci * targets,
                       2 * slope * 1e-13 * (2 / rmax))
    assert np.all(np.abs(back[1:] - targets[1:]) <= bound[1:])
    assert np.all(c <= 2 / rmax)
    at_critical = cluster_curvature(vstar * 1.5, owner, r, 4)
    np.testing.assert_allclose(at_critical, 2 / rmax, rtol=0)


def test_cluster_curvature_many_clusters_near_and_far_from_critical():
    # Regression: a Newton iterate that lands on the root must be kept, not replaced by a
    # bisection midpoint. Deficits spread over (0, V*) including 1 - 1e-9 of V*, where the
    # slope of dV(C) at the largest throat diverges.
    rng = np.random.default_rng(11)
    sizes = rng.integers(1, 40, 300)
    owner = np.repeat(np.arange(300), sizes)
    r = rng.uniform(0.2e-6, 0.6e-6, owner.size)
    vstar = critical_deficit(owner, r, 300)
    frac = np.concatenate([rng.uniform(0, 1, 290), 1 - np.logspace(-12, -3, 10)])
    c = cluster_curvature(frac * vstar, owner, r, 300)
    target = frac * vstar
    vol = lambda cc: np.bincount(owner, meniscus_volume(cc[owner], r), minlength=300)
    # Either the volume sum matches to rounding, or the root is bracketed within the
    # solver's curvature tolerance (1e-13 C*): near C* the volume has a square-root
    # singularity, so there the curvature, which is what the pressure needs, is the
    # accurate quantity.
    c_star = 2 / np.maximum.reduceat(r, np.r_[0, np.cumsum(sizes)[:-1]])
    volume_ok = np.abs(vol(c) - target) <= 1e-12 * target
    width = 2e-13 * c_star
    bracket_ok = (vol(c - width) <= target) & (vol(np.minimum(c + width, c_star)) >= target)
    assert np.all(volume_ok | bracket_ok)
    assert volume_ok[:290].mean() > 0.95  # away from C* the volume itself is matched
