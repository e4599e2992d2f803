"""Window radius, Eq. 7 and the throat-radius update (spec §4, paper Eq. 7)."""

import numpy as np
import pytest

from mech_helpers import A, R, make_lattice
from netmodel.mechanics import (eq7_increment, update_throat_radii, updated_throat_radii,
                                window_radius)

EPS = np.finfo(float).eps


def test_window_radius_of_the_unstrained_square_window():
    # h = 0, R = a: four spheres at the corners of a 2a x 2a square leave a circle of
    # radius sqrt(2) a - a (half diagonal minus the sphere radius)
    assert window_radius(0.0, A, A) == pytest.approx((np.sqrt(2) - 1) * A, rel=4 * EPS, abs=0)


def test_eq7_is_the_derivative_of_the_window_radius():
    # central difference with step d = 1e-4 a: with z = a - h/2, rho = sqrt(a^2 + z^2) >= a,
    # r''' = (3/8) a^2 z / rho^5, so |r'''| <= (3/8) / a^2 and the truncation error is
    # <= d^2/6 * 3/8 / a^2 = d^2 / (16 a^2); rounding ~ 4 eps rho / (2 d).
    h = np.linspace(-0.2, 0.4, 31) * 2 * A          # includes open contacts (h < 0)
    d = 1e-4 * A
    fd = (window_radius(h + d, A, R) - window_radius(h - d, A, R)) / (2 * d)
    slope = eq7_increment(h, 1.0, A)                # dr for dh = 1 is dr/dh
    bound = d ** 2 / (16 * A ** 2) + 4 * EPS * 1.5 * A / (2 * d)
    assert np.max(np.abs(fd - slope)) <= bound


def test_summed_eq7_increments_converge_to_the_exact_radius_at_first_order():
    # Euler integration of dr/dh from h0 to h1 in N steps: error <= N * (dh^2 / 2) max|r''|
    # with |r''| = a^2 / (4 rho^3) <= 1 / (4 a); it falls like 1/N.
    h0, h1 = 0.1 * A, -0.3 * A
    exact = window_radius(h1, A, R) - window_radius(h0, A, R)
    errors = []
    for n in (4, 8, 16, 32):
        h = np.linspace(h0, h1, n + 1)
        total = np.sum(eq7_increment(h[:-1], np.diff(h), A))
        errors.append(abs(total - exact))
        assert errors[-1] <= n * ((h1 - h0) / n) ** 2 / 2 / (4 * A)
    order = -np.polyfit(np.log([4, 8, 16, 32]), np.log(errors), 1)[0]
    assert 0.9 <= order <= 1.1



def test_each_throat_reads_the_contact_it_crosses():
    # spec §1: vertical throat (i, j) crosses horizontal contact [J=j, I=i]; horizontal
    # throat (i, j) crosses vertical contact [J=j, I=i+1]. Open exactly one contact of each
    # kind and check that exactly the matching throat changes.
    lat = make_lattice(5, 0.05, ny=4)
    rv0 = np.full((4, 5), 0.4 * A)
    rh0 = np.full((4, 4), 0.4 * A)
    oh, ov = lat.initial_overlaps()
    oh[2, 3] = 0.0
    ov[1, 2] = 0.0
    for mode in ("eq7", "exact"):
        update = updated_throat_radii(
            rv0, rh0, oh, ov, mode=mode, a=A, R=R,
            previous_overlap_horizontal=np.full_like(oh, lat.h0),
            previous_overlap_vertical=np.full_like(ov, lat.h0),
            initial_radius_vertical=rv0, initial_radius_horizontal=rh0,
            initial_overlap=lat.h0)
        changed_v = np.argwhere(update.vertical != rv0)
        changed_h = np.argwhere(update.horizontal != rh0)
        assert changed_v.tolist() == [[2, 3]]            # [j, i] of vertical throat (3, 2)
        assert changed_h.tolist() == [[1, 1]]            # [j, i] of horizontal throat (1, 1)
        assert update.vertical[2, 3] > rv0[2, 3]         # unloading a contact opens its throat
        assert update.clipped == 0


def test_modes_agree_to_first_order_and_exact_mode_is_the_formula():
    lat = make_lattice(3, 0.05)
    rng = np.random.default_rng(3)
    rv0 = 0.4 * A * (1 + 0.1 * rng.uniform(-1, 1, (3, 3)))
    rh0 = 0.4 * A * (1 + 0.1 * rng.uniform(-1, 1, (3, 2)))
    oh, ov = lat.initial_overlaps()
    dh = 1e-3 * lat.h0
    oh += dh
    ov -= dh
    kw = dict(a=A, R=R, previous_overlap_horizontal=np.full_like(oh, lat.h0),
              previous_overlap_vertical=np.full_like(ov, lat.h0),
              initial_radius_vertical=rv0, initial_radius_horizontal=rh0, initial_overlap=lat.h0)
    exact = updated_throat_radii(rv0, rh0, oh, ov, mode="exact", **kw)
    eq7 = updated_throat_radii(rv0, rh0, oh, ov, mode="eq7", **kw)
    expected_v = rv0 + window_radius(lat.h0 + dh, A, R) - window_radius(lat.h0, A, R)
    np.testing.assert_allclose(exact.vertical, expected_v, rtol=0, atol=8 * EPS * A)
    # one Euler step of size dh: difference <= dh^2 / 2 * max|r''| <= dh^2 / (8 a)
    assert np.max(np.abs(exact.vertical - eq7.vertical)) <= dh ** 2 / (8 * A) + 8 * EPS * A
    assert np.max(np.abs(exact.horizontal - eq7.horizontal)) <= dh ** 2 / (8 * A) + 8 * EPS * A


def test_clipping_is_counted_and_in_place_update_returns_the_count():
    lat = make_lattice(3, 0.05)
    rv = np.full((3, 3), 0.4 * A)
    rh = np.full((3, 2), 0.4 * A)
    rv[0, 0] = 1e-4 * A                                  # about to close
    oh, ov = lat.initial_overlaps()
    prev_h, prev_v = oh.copy(), ov.copy()
    oh[0, 0] += 0.5 * lat.h0                             # compress: the window shrinks
    clipped = update_throat_radii(rv, rh, oh, ov, mode="eq7", a=A, R=R,
                                  previous_overlap_horizontal=prev_h,
                                  previous_overlap_vertical=prev_v, min_radius=1e-3 * A)
    assert clipped == 1
    assert rv[0, 0] == 1e-3 * A
    assert np.all(rv[1:, :] == 0.4 * A) and np.all(rh == 0.4 * A)


def test_bad_arguments_are_one_clear_error():
    lat = make_lattice(3, 0.05)
    oh, ov = lat.initial_overlaps()
    rv, rh = np.full((3, 3), 0.4 * A), np.full((3, 2), 0.4 * A)
    with pytest.raises(ValueError, match="mode"):
        updated_throat_radii(rv, rh, oh, ov, mode="linear", a=A, R=R)
    with pytest.raises(ValueError, match="previous"):
        updated_throat_radii(rv, rh, oh, ov, mode="eq7", a=A, R=R)
    with pytest.raises(ValueError, match="initial"):
        updated_throat_radii(rv, rh, oh, ov, mode="exact", a=A, R=R)
