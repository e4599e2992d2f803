"""Hertz law: force, stiffness = df/dh, inverse, energy (spec §4, paper Eqs. 5-6)."""

import numpy as np
import pytest

from mech_helpers import A, E, R
from netmodel.mechanics import (hertz_coefficient, hertz_energy, hertz_force, hertz_overlap,
                                hertz_stiffness)

EPS = np.finfo(float).eps
H = np.geomspace(1e-4, 0.3, 25) * 2 * A      # overlaps from eps = 5e-5 to 0.15 (m)


def test_force_matches_the_spec_preload_at_eps0_001():
    # spec §4: the contact pre-load at eps0 = 0.01 is 2.7e-7 N (quoted to 2 digits,
    # so it stands for [2.65e-7, 2.75e-7])
    f = hertz_force(0.01 * 2 * A, R, E)
    assert 2.65e-7 <= f <= 2.75e-7


def test_force_is_the_closed_form():
    # (4/3) sqrt(R/2) E h^{3/2} written out independently; a few ulps of rounding
    expected = 4.0 / 3.0 * np.sqrt(R / 2.0) * E * H ** 1.5
    np.testing.assert_allclose(hertz_force(H, R, E), expected, rtol=8 * EPS)
    assert hertz_coefficient(R, E) == pytest.approx(4.0 / 3.0 * np.sqrt(R / 2.0) * E, rel=4 * EPS, abs=0)


def test_stiffness_is_the_derivative_of_the_force():
    # central difference with step d = 1e-4 h: truncation error d^2/6 |f'''| with
    # |f'''| = (3/8) c h^{-3/2} at most ((1 - 1e-4)^{-3/2} factor), rounding error
    # ~ 2 eps f / (2 d); both relative to K = (3/2) c h^{1/2} below.
    d = 1e-4 * H
    c = 4.0 / 3.0 * np.sqrt(R / 2.0) * E
    fd = (hertz_force(H + d, R, E) - hertz_force(H - d, R, E)) / (2 * d)
    K = hertz_stiffness(H, R, E)
    truncation = d ** 2 / 6 * (3.0 / 8.0) * c * (H - d) ** -1.5
    rounding = 4 * EPS * hertz_force(H + d, R, E) / (2 * d)
    assert np.all(np.abs(fd - K) <= truncation + rounding)
    # and the closed form of Eq. 6
    np.testing.assert_allclose(K, 2 * E * np.sqrt(H * R / 2), rtol=8 * EPS)


def test_energy_derivative_is_the_force():
    # same FD argument one order up: W''' = f'' = (3/4) c h^{-1/2}
    d = 1e-4 * H
    c = 4.0 / 3.0 * np.sqrt(R / 2.0) * E
    fd = (hertz_energy(H + d, R, E) - hertz_energy(H - d, R, E)) / (2 * d)
    truncation = d ** 2 / 6 * 0.75 * c * (H - d) ** -0.5
    rounding = 4 * EPS * hertz_energy(H + d, R, E) / (2 * d)
    assert np.all(np.abs(fd - hertz_force(H, R, E)) <= truncation + rounding)


def test_inverse_round_trip():
    # cbrt, square, sqrt and products: each a correctly rounded op, so a handful of ulps
    np.testing.assert_allclose(hertz_overlap(hertz_force(H, R, E), R, E), H, rtol=16 * EPS)
    f = np.geomspace(1e-12, 1e-5, 20)
    np.testing.assert_allclose(hertz_force(hertz_overlap(f, R, E), R, E), f, rtol=16 * EPS)


def test_no_tension():
    h = np.array([-1e-7, -1e-30, 0.0])
    assert np.all(hertz_force(h, R, E) == 0.0)
    assert np.all(hertz_stiffness(h, R, E) == 0.0)
    assert np.all(hertz_energy(h, R, E) == 0.0)
    assert np.all(hertz_overlap(np.array([-1e-6, 0.0]), R, E) == 0.0)
