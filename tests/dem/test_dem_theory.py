"""The closed-form references of dem_check.theory (no YADE needed).

These are the analytic values the DEM tests compare against; here they are checked against
independent constructions (spec §4 reference values, test-local matrix assembly, Taylor's
theorem) and netmodel's eigenvalue is checked against them.
"""

import numpy as np
import pytest

from dem_check import theory

A = 1e-6  # m


@pytest.mark.parametrize("n, eps0, spec", [
    (6, 0.05, 0.13), (8, 0.05, 0.016), (12, 0.05, -0.07),
    (16, 0.01, 0.012), (24, 0.01, -0.010), (50, 0.001, 0.0013), (100, 0.001, -0.0017),
])
def test_closed_form_eigenvalue_matches_spec_values(n, eps0, spec):
    # Spec §4 quotes 2 significant digits: agreement to half a unit of the last digit.
    digits = 10.0 ** (np.floor(np.log10(abs(spec))) - 1)
    assert theory.min_eigenvalue_over_K(n, n, eps0) == pytest.approx(spec, abs=0.5 * digits)


@pytest.mark.parametrize("nx, ny, eps0", [(4, 4, 0.05), (8, 8, 0.05), (5, 9, 0.05),
                                          (12, 7, 0.02), (1, 6, 0.05), (16, 16, 0.01),
                                          (24, 24, 0.01), (40, 30, 0.005)])
def test_netmodel_eigenvalue_equals_closed_form(nx, ny, eps0):
    # Tolerance: netmodel uses dense eigvalsh (~1e-15) up to 150 free DOFs and shift-invert
    # Lanczos with tol 1e-10 above; relative to a spectrum of width <= 8 K0 that is <= 1e-9.
    from netmodel.mechanics import Lattice, tangent_min_eigenvalue_over_K

    lam = tangent_min_eigenvalue_over_K(Lattice(nx, ny, A, A, 1e8, eps0))
    assert lam == pytest.approx(theory.min_eigenvalue_over_K(nx, ny, eps0), abs=1e-9)


def test_critical_size():
    # Smallest unstable n x n lattice; consistent with the spec's stable/unstable pairs.
    assert theory.critical_size(0.05) == 9       # 8 stable, 12 unstable
    assert theory.critical_size(0.01) == 20      # 16 stable, 24 unstable
    # the READMEs quote 61; the loop below checks it is the first n with a negative
    # closed-form eigenvalue
    assert theory.critical_size(0.001) == 61
    sizes = [theory.critical_size(e) for e in (0.05, 0.02, 0.01, 0.005, 0.002, 0.001)]
    assert sizes == sorted(sizes)
    for e in (0.05, 0.01, 0.001):
        n = theory.critical_size(e)
        assert theory.min_eigenvalue_over_K(n, n, e) < 0 <= theory.min_eigenvalue_over_K(
            n - 1, n - 1, e)


def _assemble(nx, ny, eps0):
    """Test-local pre-stressed chain stiffness K_c and geometric part G (units of K0), over
    all 2 (nx+1)(ny+1) DOFs, walls removed afterwards. Bond (p, q) with unit normal n adds
    n n^T to K_c and -rho (I - n n^T) to G on (p,p), (q,q) and minus that on (p,q), (q,p)."""
    rho = theory.geometric_ratio(eps0)
    idx = lambda I, J: J * (nx + 1) + I  # noqa: E731
    size = 2 * (nx + 1) * (ny + 1)
    Kc, G = np.zeros((size, size)), np.zeros((size, size))
    bonds = [(idx(I, J), idx(I + 1, J), 0) for J in range(ny + 1) for I in range(nx)]
    bonds += [(idx(I, J), idx(I, J + 1), 1) for J in range(ny) for I in range(nx + 1)]
    for p, q, axis in bonds:
        nn = np.zeros((2, 2))
        nn[axis, axis] = 1.0
        for M, block in ((Kc, nn), (G, -rho * (np.eye(2) - nn))):
            for a, b, s in ((p, p, 1), (q, q, 1), (p, q, -1), (q, p, -1)):
                M[2 * a:2 * a + 2, 2 * b:2 * b + 2] += s * block
    free = np.ones((ny + 1, nx + 1, 2), bool)
    free[:, [0, nx], 0] = False
    free[[0, ny], :, 1] = False
    keep = np.flatnonzero(free.ravel())
    return Kc[np.ix_(keep, keep)], G[np.ix_(keep, keep)], keep


@pytest.mark.parametrize("nx, ny, eps0", [(6, 6, 0.05), (7, 5, 0.02), (8, 8, 0.05)])
def test_kinematic_first_order_equals_direct_solve(nx, ny, eps0):
    # delta = (K_c + G)^{-1} F - K_c^{-1} F by dense solves, against the modal formula.
    Kc, G, keep = _assemble(nx, ny, eps0)
    F = np.random.default_rng(3).normal(size=keep.size)
    u_c, u = np.zeros(2 * (nx + 1) * (ny + 1)), np.zeros(2 * (nx + 1) * (ny + 1))
    u_c[keep] = np.linalg.solve(Kc, F)
    u[keep] = np.linalg.solve(Kc + G, F)
    delta = theory.kinematic_first_order(u_c.reshape(ny + 1, nx + 1, 2), eps0)
    expected = (u - u_c).reshape(ny + 1, nx + 1, 2)
    assert np.max(np.abs(delta - expected)) < 1e-10 * np.max(np.abs(expected))
    # and the bound ||delta|| <= a_max ||u_c||, with the eigenvalue of K_c + G
    assert np.linalg.norm(delta) <= theory.kinematic_amplification_max(nx, ny, eps0) * \
        np.linalg.norm(u_c)
    assert np.linalg.eigvalsh(Kc + G)[0] == pytest.approx(
        theory.min_eigenvalue_over_K(nx, ny, eps0), abs=1e-12)


def test_window_radius_change_and_eq7_remainder():
    from netmodel.mechanics import eq7_increment

    h0 = 0.05 * 2 * A
    dh = np.concatenate([-np.logspace(-16, -7, 40), np.logspace(-16, -7, 40)])
    h = h0 + dh
    dh = h - h0  # exact (Sterbenz): the increment both formulas see
    change = theory.window_radius_change(h0, h, A)
    # The cancellation-free change equals the plain difference where that is accurate.
    plain = theory.window_radius(h, A, A) - theory.window_radius(h0, A, A)
    big = np.abs(dh) > 1e-10
    np.testing.assert_allclose(change[big], plain[big], rtol=1e-9)
    # Taylor: exact - Eq. 7 = r''(xi) dh^2 / 2 within the bounds (to rounding, 1e-9).
    lower, upper = theory.eq7_remainder_bounds(h0, h, A)
    rem = change - eq7_increment(np.full_like(h, h0), dh, A)
    ok = np.abs(dh) > 1e-12
    assert np.all(rem[ok] <= upper[ok] * (1 + 1e-9))
    assert np.all(rem[ok] >= lower[ok] * (1 - 1e-9))
    # r'' at h = 0 is 1 / (8 sqrt(2) a) analytically.
    assert theory.window_radius_second_derivative(0.0, A) == pytest.approx(
        1 / (8 * np.sqrt(2) * A), rel=1e-14, abs=0)
