"""The largest sphere through a window ring (dem_check.window) against hand-derived cases.

Every expected value below is derived here from the geometry (closed forms in the test, or
a brute-force search), never from the module's output. Rounding: a radius ~0.4 a computed
from coordinates ~a is exact to a few eps a; ROUND = 16 eps a covers it with margin and is
~1e-7 of the smallest geometric effect tested (a shift of 1e-3 a changes r by >= 1e-7 a).
"""

import itertools

import numpy as np
import pytest

from dem_check.window import largest_passing_sphere, throat_window_radii, window_ring

A = 1e-6                               # m, half the lattice spacing = R
ROUND = 16 * np.finfo(float).eps * A   # m, see the module docstring


def closed_rect(L, P=2 * A, R=A):
    """Rectangle L x P of spheres R: the largest sphere sits at the centre, at the half
    diagonal from all four centres (any other point of the rectangle is nearer to one)."""
    return np.sqrt((L / 2) ** 2 + (P / 2) ** 2) - R


@pytest.mark.parametrize("eps0", [0.001, 0.01, 0.05, 0.2])
def test_undeformed_window_is_the_spec_formula(eps0):
    # Spec §4: the pre-stressed window is (2a - h0) x 2a, r = sqrt(a^2 + (a - h0/2)^2) - R;
    # netmodel's window_radius is that formula.
    from netmodel.mechanics import window_radius

    h0 = eps0 * 2 * A
    s = largest_passing_sphere(window_ring([0, 0], [2 * A - h0, 0], 2 * A), A)
    assert abs(s.radius - np.sqrt(A ** 2 + (A - h0 / 2) ** 2) + A) <= ROUND
    assert abs(s.radius - window_radius(h0, A, A)) <= ROUND
    assert s.touching == (0, 1, 2, 3)  # symmetric: all four spheres touch it
    np.testing.assert_allclose(s.centre, [(2 * A - h0) / 2, 0, A], atol=ROUND)


@pytest.mark.parametrize("delta_over_h0", [-0.5, 1e-3, 0.1, 1.0])
def test_symmetric_approach(delta_over_h0):
    # Both neighbours move towards each other by delta / 2 along the bond: the window is
    # (2a - h0 - delta) x 2a, r = sqrt(a^2 + (a - (h0 + delta)/2)^2) - a (negative delta:
    # they separate).
    h0 = 0.05 * 2 * A
    d = delta_over_h0 * h0
    s = largest_passing_sphere(window_ring([d / 2, 0], [2 * A - h0 - d / 2, 0], 2 * A), A)
    assert abs(s.radius - (np.sqrt(A ** 2 + (A - (h0 + d) / 2) ** 2) - A)) <= ROUND


@pytest.mark.parametrize("shift_over_a", [1e-3, 0.05, 0.3])
def test_pure_transverse_shift(shift_over_a):
    # p2 moves by t across the bond. The image offset P e_z stays perpendicular to
    # p2 - p1 = (L, t, 0), so the window is still a rectangle, of sides sqrt(L^2 + t^2)
    # x P: r = sqrt(a^2 + (L^2 + t^2)/4) - a. To leading order it is larger than the axial
    # reading (L x P) by t^2 / (8 q), q = sqrt(a^2 + L^2/4); the test's tolerance is far
    # below that, so a window that ignored the offset would fail.
    L = 2 * A * (1 - 0.02)
    t = shift_over_a * A
    s = largest_passing_sphere(window_ring([0, 0], [L, t], 2 * A), A)
    assert abs(s.radius - closed_rect(np.hypot(L, t))) <= ROUND
    q = np.sqrt(A ** 2 + L ** 2 / 4)
    # relative: the next term is -t^2 / (16 q^2) < shift^2 / 16; plus rounding (ROUND)
    assert s.radius - closed_rect(L) == pytest.approx(t * t / (8 * q), rel=shift_over_a ** 2,
                                                      abs=2 * ROUND)
    assert s.radius - closed_rect(L) > 1e3 * ROUND
    np.testing.assert_allclose(s.centre, [L / 2, t / 2, A], atol=ROUND)


def test_rigid_motion_of_the_pair():
    # Translating both neighbours, or turning the bond in the plane, moves the rectangle
    # but does not change it: same radius.
    L = 2 * A * 0.97
    ref = closed_rect(L)
    for p1, angle in (([0.3 * A, -0.2 * A], 0.0), ([5 * A, 7 * A], 0.4), ([0, 0], np.pi / 2)):
        p2 = np.asarray(p1) + L * np.array([np.cos(angle), np.sin(angle)])
        assert abs(largest_passing_sphere(window_ring(p1, p2, 2 * A), A).radius - ref) <= ROUND


def test_sheared_window_touches_three_spheres():
    # Not a DEM state (the DEM layer is blocked in z) but a check of the general
    # construction: p2 = (L, 0, w) makes the ring a parallelogram with corners (0, 0),
    # (L, w), (L, w + P), (0, P) in its plane. The point equidistant from (0, 0), (0, P)
    # and (L, w) has y = P/2 and x = (L^2 - P w + w^2) / (2L) (subtracting the squared
    # distances); the fourth corner is farther, (P/2 + w)^2 > (P/2 - w)^2. So r =
    # sqrt(x^2 + P^2/4) - a, which beats the parallelogram's centre (its short half
    # diagonal).
    L, P, w = 2 * A * 0.98, 2 * A, 0.05 * A
    s = largest_passing_sphere(window_ring([0, 0, 0], [L, 0, w], P), A)
    x = (L * L - P * w + w * w) / (2 * L)
    expected = np.sqrt(x * x + P * P / 4) - A
    assert abs(s.radius - expected) <= ROUND
    assert len(s.touching) == 3
    centre_value = 0.5 * np.hypot(L, P - w) - A   # short half diagonal
    assert expected - centre_value > 1e3 * ROUND


def convex_ring(rng):
    """Four points in convex position, in a random plane: sorted angles on a circle (a
    convex polygon), then a random affine map of the plane (keeps convexity)."""
    ang = np.sort(rng.uniform(0, 2 * np.pi, 4))
    while np.max(np.diff(np.r_[ang, ang[0] + 2 * np.pi])) > 0.9 * np.pi:
        ang = np.sort(rng.uniform(0, 2 * np.pi, 4))
    pts2 = 1.2 * A * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    pts2 = pts2 @ (np.eye(2) + 0.3 * rng.uniform(-1, 1, (2, 2)))
    basis = np.linalg.qr(rng.normal(size=(3, 3)))[0][:, :2].T
    return pts2, pts2 @ basis + rng.normal(size=3) * A


@pytest.mark.parametrize("seed", range(6))
def test_random_rings_against_brute_force(seed):
    # Unequal radii, general convex quadrilaterals in a tilted plane. Reference: the best
    # point of a grid of spacing g over the polygon. The clearance min_k |x - c_k| - R_k is
    # 1-Lipschitz and the true optimum is within g / sqrt(2) of a grid point, so
    # exact - g / sqrt(2) <= grid max <= exact. (A construction missing any candidate
    # family - three-way points or boundary points - fails this on some of these rings.)
    rng = np.random.default_rng(seed)
    pts2, pts3 = convex_ring(rng)
    radii = A * rng.uniform(0.3, 1.0, 4)
    s = largest_passing_sphere(pts3, radii)
    g = 2e-3 * A
    lo, hi = pts2.min(axis=0), pts2.max(axis=0)
    X, Y = np.meshgrid(np.arange(lo[0], hi[0], g), np.arange(lo[1], hi[1], g))
    grid = np.stack([X.ravel(), Y.ravel()], axis=1)
    edges = np.roll(pts2, -1, axis=0) - pts2
    cross = [(edges[k, 0] * (grid[:, 1] - pts2[k, 1]) - edges[k, 1] * (grid[:, 0] - pts2[k, 0]))
             for k in range(4)]
    inside = np.all(np.array(cross) >= 0, axis=0) | np.all(np.array(cross) <= 0, axis=0)
    grid = grid[inside]
    clearance = np.min(np.linalg.norm(grid[:, None, :] - pts2[None], axis=2) - radii, axis=1)
    best = clearance.max()
    assert best <= s.radius + ROUND
    assert best >= s.radius - g / np.sqrt(2) - ROUND


def test_bad_rings_are_value_errors():
    L = 2 * A * 0.98
    ring = window_ring([0, 0], [L, 0], 2 * A)
    tilted = ring.copy()
    tilted[2, 1] += 1e-3 * A   # one corner off the plane
    with pytest.raises(ValueError, match="not coplanar"):
        largest_passing_sphere(tilted, A)
    with pytest.raises(ValueError, match="convex"):
        largest_passing_sphere(ring[[0, 2, 1, 3]], A)   # crossed order
    with pytest.raises(ValueError, match="collinear"):
        largest_passing_sphere([[0, 0, 0], [A, 0, 0], [2 * A, 0, 0]], A)
    with pytest.raises(ValueError, match="shape"):
        largest_passing_sphere(ring[:2], A)
    with pytest.raises(ValueError, match="radii"):
        largest_passing_sphere(ring, -A)


def test_throat_window_radii_maps_throats_to_contacts():
    # Spec §1 on a 4 x 3 lattice: move particle (I=2, J=1) by (dx, dy). Vertical throats
    # (i, j) cross contact (i, j)-(i+1, j): those of contacts (1,1)-(2,1) and (2,1)-(3,1)
    # are vertical throats (1, 1) and (2, 1). Horizontal throats (i, j) cross contact
    # (i+1, j)-(i+1, j+1): contacts (2,0)-(2,1) and (2,1)-(2,2) are horizontal throats
    # (1, 0) and (1, 1). Nothing else changes; each changed window is the rectangle of the
    # new centre distance (the image offset is perpendicular to every in-plane bond).
    nx, ny, s = 4, 3, 2 * A * 0.98
    u = np.zeros((ny + 1, nx + 1, 2))
    dx, dy = 0.03 * A, -0.02 * A
    u[1, 2] = [dx, dy]
    rv, rh = throat_window_radii(u, s, A, 2 * A)
    r0 = closed_rect(s)
    ev = np.full((ny, nx), r0)
    eh = np.full((ny, nx - 1), r0)
    ev[1, 1] = closed_rect(np.hypot(s + dx, dy))   # (1,1)-(2,1): p2 moved
    ev[1, 2] = closed_rect(np.hypot(s - dx, dy))   # (2,1)-(3,1): p1 moved
    eh[0, 1] = closed_rect(np.hypot(s + dy, dx))   # (2,0)-(2,1): p2 moved
    eh[1, 1] = closed_rect(np.hypot(s - dy, dx))   # (2,1)-(2,2): p1 moved
    assert rv.shape == (ny, nx) and rh.shape == (ny, nx - 1)
    assert np.max(np.abs(rv - ev)) <= ROUND
    assert np.max(np.abs(rh - eh)) <= ROUND
    # and the changed ones really changed (so the map is tested, not just r0 everywhere)
    assert min(abs(ev[1, 1] - r0), abs(ev[1, 2] - r0), abs(eh[0, 1] - r0),
               abs(eh[1, 1] - r0)) > 1e3 * ROUND


def test_window_ring_order():
    ring = window_ring([1.0, 2.0], [3.0, 4.0], 5.0)
    np.testing.assert_array_equal(ring, [[1, 2, 0], [3, 4, 0], [3, 4, 5], [1, 2, 5]])
    # every consecutive pair is a ring edge: the four edges are the bond, the image
    # offsets and the image bond
    for k, l in itertools.pairwise(list(range(4)) + [0]):   # coordinates ~1: rounding 1e-15
        assert np.linalg.norm(ring[l] - ring[k]) in (pytest.approx(np.hypot(2, 2), abs=1e-12),
                                                     pytest.approx(5.0, abs=1e-12))


def test_degenerate_window_is_nan_in_the_lattice_map():
    # Two neighbours on one point (only a packing far off the lattice does this): the ring
    # has no area; the lattice map reports NaN for that throat, the others are unaffected.
    nx, ny, s = 2, 1, 2 * A * 0.98
    u = np.zeros((ny + 1, nx + 1, 2))
    u[0, 1, 0] = -s          # particle (1, 0) onto particle (0, 0)
    rv, rh = throat_window_radii(u, s, A, 2 * A)
    assert np.isnan(rv[0, 0])
    assert abs(rh[0, 0] - closed_rect(np.hypot(s, s))) <= ROUND  # (1,0)-(1,1) now diagonal
