"""Full 2-D Hertz equilibrium: tangent, residual, convergence and stability (spec §4)."""

import numpy as np
import pytest

from mech_helpers import SEED, P_LIQUID, finger_pressure, make_lattice
from netmodel.mechanics import make_solver, tangent_min_eigenvalue_over_K
from netmodel.mechanics.newton2d import (force_residual, min_eigenvalue, tangent_inertia,
                                         tangent_matrix)

C_HERTZ_FACTOR = 4.0 / 3.0      # f = (4/3) sqrt(R/2) E h^{3/2}


def independent_net_force(lattice, displacement, pressure):
    """Net force on every particle, contact by contact in plain Python (no solver code).

    Contacts are the lattice neighbour pairs; overlap h = 2a - |X_q - X_p|, Hertz force
    along the current centre line, pushing the two particles apart.
    """
    c = C_HERTZ_FACTOR * np.sqrt(lattice.R / 2) * lattice.E
    x = lattice.initial_positions + displacement
    net = lattice.pressure_forces(pressure).copy()
    pairs = []
    for J in range(lattice.ny + 1):
        for I in range(lattice.nx + 1):
            if I < lattice.nx:
                pairs.append(((J, I), (J, I + 1)))
            if J < lattice.ny:
                pairs.append(((J, I), (J + 1, I)))
    for p, q in pairs:
        d = x[q] - x[p]
        length = np.hypot(d[0], d[1])
        h = 2 * lattice.a - length
        f = c * h ** 1.5 if h > 0 else 0.0
        net[q] += f * d / length
        net[p] -= f * d / length
    return net


def test_tangent_is_minus_the_derivative_of_the_residual():
    rng = np.random.default_rng(SEED)
    # central differences of the residual on a loaded, deformed state with every contact
    # closed (the residual is smooth there). Step d = 1e-4 h0: truncation ~ (d/h)^2 K ~ 1e-8 K,
    # rounding ~ eps f(h0) / d ~ 1e-12 K; tolerance 1e-6 K(h0) covers both with margin.
    lat = make_lattice(4, 0.05, ny=3)
    u = rng.uniform(-1, 1, lat.particle_shape) * 0.05 * lat.h0 * lat.free_dof_mask
    pressure = rng.uniform(-3e5, 0, (3, 4))
    pressure_force = lat.pressure_forces(pressure)
    tangent = tangent_matrix(lat, u).toarray()
    free = np.flatnonzero(lat.free_dof_mask.ravel())
    d = 1e-4 * lat.h0
    fd = np.empty_like(tangent)
    for column, dof in enumerate(free):
        step = np.zeros(u.size)
        step[dof] = d
        plus = force_residual(lat, u + step.reshape(u.shape), pressure_force).ravel()[free]
        minus = force_residual(lat, u - step.reshape(u.shape), pressure_force).ravel()[free]
        fd[:, column] = -(plus - minus) / (2 * d)
    assert np.max(np.abs(fd - tangent)) < 1e-6 * lat.initial_contact_stiffness
    assert np.allclose(tangent, tangent.T, rtol=0, atol=1e-12 * lat.initial_contact_stiffness)


def test_newton_converges_on_a_stable_lattice_and_its_answer_balances_forces():
    # 8 x 8 at eps0 = 0.05 is stable (spec: smallest eigenvalue +0.016 K). The returned
    # displacement must balance the forces as recomputed here independently.
    n = 8
    lat = make_lattice(n, 0.05)
    solver = make_solver("newton_2d", lat, tolerance=1e-10)
    for depth in (1, 2, 3):                              # a growing finger, warm-started
        pressure = finger_pressure(n, n, 3, depth)
        result = solver.solve(pressure)
        assert result.converged and result.residual <= 1e-10
        assert result.stable and result.min_tangent_eigenvalue_over_K > 0
        net = independent_net_force(lat, result.displacement, pressure)
        # same physics, different summation order: rounding ~ 1e-15 f(h0) on top of 1e-10
        assert np.max(np.abs(net[lat.free_dof_mask])) <= 1.01e-10 * lat.initial_contact_force
    assert 1 <= result.iterations <= 10
    # 2-D overlaps are those of the returned positions
    x = lat.initial_positions + result.displacement
    h = 2 * lat.a - np.linalg.norm(x[:, 1:] - x[:, :-1], axis=-1)
    np.testing.assert_allclose(result.overlap_horizontal, h, rtol=0, atol=1e-12 * lat.h0)


def test_newton_2d_reduces_to_the_chains_without_prestress_and_rotation():
    # the 2-D tangent differs from the chain one by the geometric term F/L ~ (eps0/1.5) K and
    # by bond rotations ~ (u/L)^2. At eps0 = 1e-4 on a 4 x 4 lattice (smallest eigenvalue
    # ~0.6 K) and loads of a few % of f(h0) both are < 1e-3 of the displacement scale.
    lat = make_lattice(4, 1e-4)
    pressure = finger_pressure(4, 4, 1, 1, p_liquid=-0.05 * lat.initial_contact_force / lat.R ** 2)
    chains = make_solver("chain_exact", lat).solve(pressure)
    full = make_solver("newton_2d", lat).solve(pressure)
    assert full.converged and full.stable and chains.open_contacts == 0
    scale = np.max(np.abs(chains.displacement))
    assert scale > 0
    assert np.max(np.abs(full.displacement - chains.displacement)) < 1e-3 * scale


# spec §4 reference values (measured independently elsewhere): smallest eigenvalue of the
# pre-stressed 2-D tangent / K(h0). They are quoted to one or two significant digits, so each
# stands for an interval of half a unit in its last digit (3-7 % of the value): that is the
# tolerance.
REFERENCE = [  # (eps0, n, value, half unit of the last quoted digit)
    (0.05, 6, 0.13, 0.005),
    (0.05, 8, 0.016, 0.0005),
    (0.05, 12, -0.07, 0.005),
    (0.01, 16, 0.012, 0.0005),
    (0.01, 24, -0.010, 0.0005),
]


@pytest.mark.parametrize("eps0, n, value, half_unit", REFERENCE)
def test_prestressed_smallest_eigenvalue_matches_the_reference(eps0, n, value, half_unit):
    assert abs(tangent_min_eigenvalue_over_K(make_lattice(n, eps0)) - value) <= half_unit


@pytest.mark.parametrize("eps0, n", [(0.05, 6), (0.05, 12), (0.01, 24), (0.001, 50)])
def test_prestressed_smallest_eigenvalue_matches_the_separable_formula(eps0, n):
    # In the pre-stressed state every horizontal contact has k = diag(K, -g) and every
    # vertical one diag(-g, K), g = f(h0)/(2a - h0) = K eps0 / (1.5 (1 - eps0)). x and y
    # decouple; the x block is K (Dirichlet path Laplacian along rows, nx-1 nodes) (+) -g
    # (free-free path Laplacian along columns, ny+1 nodes): a Kronecker sum, so
    # lambda_min / K = (2 - 2 cos(pi/nx)) - (g/K) (2 + 2 cos(pi/(ny+1))).
    # Dense or Lanczos eigensolver: relative accuracy ~1e-10 of the spectrum's scale (8 K).
    g = eps0 / (1.5 * (1 - eps0))
    expected = (2 - 2 * np.cos(np.pi / n)) - g * (2 + 2 * np.cos(np.pi / (n + 1)))
    assert tangent_min_eigenvalue_over_K(make_lattice(n, eps0)) == pytest.approx(expected,
                                                                                   abs=1e-8)


def test_dense_and_sparse_eigenvalues_agree_on_a_loaded_tangent():
    lat = make_lattice(12, 0.05)
    result = make_solver("newton_2d", lat).solve(finger_pressure(12, 12, 5, 3))
    tangent = tangent_matrix(lat, result.displacement)
    dense = min_eigenvalue(tangent, method="dense")
    sparse = min_eigenvalue(tangent, method="sparse")
    # Lanczos tolerance 1e-10 relative to the largest eigenvalue (~8 K)
    assert sparse == pytest.approx(dense, abs=1e-8 * lat.initial_contact_stiffness)


def test_instability_is_flagged_never_hidden():
    # 16 x 16 at eps0 = 0.05: the pre-stressed lattice is a stationary point but its tangent
    # has a negative eigenvalue (-0.10 K by the separable formula above). The unloaded
    # solve is "converged" (zero residual) and must say stable=False; so must a finger load.
    lat = make_lattice(16, 0.05)
    for stability in ("eigenvalue", "inertia"):
        solver = make_solver("newton_2d", lat, stability=stability)
        at_rest = solver.solve(np.zeros((16, 16)))
        assert at_rest.converged and at_rest.residual < 1e-12
        assert not at_rest.stable
        if stability == "eigenvalue":
            assert at_rest.min_tangent_eigenvalue_over_K == pytest.approx(-0.1007, abs=1e-3)
        loaded = solver.solve(finger_pressure(16, 16, 7, 3))
        assert not loaded.stable
        assert np.all(np.isfinite(loaded.displacement))
        assert loaded.converged == (loaded.residual <= 1e-10)    # never a silent success
    # the inertia check agrees with the sign of the eigenvalue on a stable lattice
    stable_lat = make_lattice(8, 0.05)
    tangent = tangent_matrix(stable_lat, np.zeros(stable_lat.particle_shape))
    assert tangent_inertia(tangent) == (0, 0)


def test_non_convergence_is_reported():
    lat = make_lattice(8, 0.05)
    result = make_solver("newton_2d", lat, max_iterations=1).solve(
        finger_pressure(8, 8, 3, 3, p_liquid=2 * P_LIQUID))
    assert not result.converged
    assert result.iterations == 1 and result.residual > 1e-10
    assert np.all(np.isfinite(result.displacement))


def test_overlaps_at_zero_displacement_are_exactly_h0():
    """Overlaps come from relative displacements, not from differences of absolute
    positions (which leave +-1e-21 m of rounding): at zero load every contact is h0."""
    from netmodel.mechanics.newton2d import contact_geometry

    lat = make_lattice(9, 0.05)
    g = contact_geometry(lat, np.zeros(lat.particle_shape))
    assert np.all(g.overlap == lat.h0)
    # and away from zero the formula is the plain geometry 2a - |x_q - x_p|
    rng = np.random.default_rng(1)
    u = 0.05 * lat.a * rng.standard_normal(lat.particle_shape)
    g = contact_geometry(lat, u)
    x = (lat.initial_positions + u).reshape(-1, 2)
    from netmodel.mechanics.newton2d import contact_topology

    topo = contact_topology(lat)
    plain = lat.lattice_spacing - np.linalg.norm(x[topo.second] - x[topo.first], axis=1)
    # the plain formula itself carries eps * |x| ~ 4e-21 m of rounding here
    np.testing.assert_allclose(g.overlap, plain, rtol=0, atol=1e-20)


# ---- non-unique equilibria: the branch search -------------------------------------------
def independent_energy(lattice, displacement, pressure):
    """Potential energy (J) contact by contact in plain Python: sum (2/5) c h^{5/2} over the
    lattice neighbour pairs (h = 2a - |X_q - X_p| > 0) minus the work F . u of the loads."""
    c = C_HERTZ_FACTOR * np.sqrt(lattice.R / 2) * lattice.E
    x = lattice.initial_positions + displacement
    stored = 0.0
    for J in range(lattice.ny + 1):
        for I in range(lattice.nx + 1):
            for q in ((J, I + 1), (J + 1, I)):
                if q[0] <= lattice.ny and q[1] <= lattice.nx:
                    h = 2 * lattice.a - np.hypot(*(x[q] - x[J, I]))
                    stored += 0.4 * c * h ** 2.5 if h > 0 else 0.0
    return stored - float(np.sum(lattice.pressure_forces(pressure) * displacement))


def mirror_y(displacement):
    """The displacement field reflected about the lattice's horizontal mid-line."""
    out = displacement[::-1].copy()
    out[..., 1] *= -1.0
    return out


def mirror_x(displacement):
    """The displacement field reflected about the lattice's vertical mid-line."""
    out = displacement[:, ::-1].copy()
    out[..., 0] *= -1.0
    return out


def free_force(lattice, displacement, pressure):
    """Largest independent net force on a free DOF / f(h0)."""
    net = independent_net_force(lattice, displacement, pressure)
    return np.max(np.abs(net[lattice.free_dof_mask])) / lattice.initial_contact_force


def centre_pore_pressure(n=3):
    """One liquid pore at the centre of an n x n medium (n odd), the rest air: a load with
    the lattice's mirror symmetries."""
    pressure = np.zeros((n, n))
    pressure[n // 2, n // 2] = P_LIQUID
    return pressure


def test_symmetric_pitchfork_takes_a_stable_branch_and_reports_its_mirror_twin():
    """3 x 3 pores, eps0 = 0.001, one liquid pore at the centre: it pulls its four corner
    particles together with ~30 f(h0), their contacts to the walls open, and the four turn
    like a pinwheel one way or the other. Newton from the pre-stressed state stops on an
    unstable stationary point (the tangent is indefinite). The branch search must return a
    stable equilibrium of lower energy; by the load's mirror symmetry the reflected state is
    an equilibrium too, distinct, with the same energy, so the search must report >= 2
    branches with the other branch's energy equal to the kept one's."""
    lat = make_lattice(3, 0.001)
    pressure = centre_pore_pressure()
    newton = make_solver("newton_2d", lat, branches="continue").solve(pressure)
    assert newton.converged and not newton.stable and newton.branches == 0
    chosen = make_solver("newton_2d", lat).solve(pressure)
    assert chosen.converged and chosen.stable and chosen.min_tangent_eigenvalue_over_K > 0
    assert chosen.branch_switched
    # residual and energy from the independent contact-by-contact code: the solver's
    # tolerance 1e-10 f(h0); energies to rounding (1e-12 relative: sums of ~40 terms)
    u = chosen.displacement
    assert free_force(lat, u, pressure) <= 1e-10
    energy = independent_energy(lat, u, pressure)
    assert chosen.energy == pytest.approx(energy, rel=1e-12, abs=0)
    assert energy < independent_energy(lat, newton.displacement, pressure)
    twin = mirror_y(u)
    assert free_force(lat, twin, pressure) <= 1e-9     # tolerance + rounding of the mirror
    assert independent_energy(lat, twin, pressure) == pytest.approx(energy, rel=1e-12, abs=0)
    assert np.max(np.abs(twin - u)) > 0.5 * np.max(np.abs(u))      # a different state
    assert chosen.branches >= 2
    assert chosen.other_branch_energy == pytest.approx(energy, rel=1e-12, abs=0)


def test_branch_choice_follows_the_load_asymmetry():
    """Break the mirror symmetry with a small pressure in the pore above the centre: the two
    twin branches now differ in energy and the search keeps the lower one. Reflecting the
    load must reflect the choice (a choice by order of discovery would not follow it): the
    two answers are mirror images to 1e-6 of max |u| (each solve is converged to 1e-10
    f(h0) with lambda_min > 0.1 K0, so they differ by ~1e-10 h0 / 0.15 ~ 1e-10 max |u|).

    The load keeps the left-right mirror (the extra pore is in the middle column), so the
    chosen state's left-right twin has exactly its energy; whether the search meets that
    twin depends on rounding in the trials, so the test asks for a strictly higher branch
    among those found (the top-bottom twin), not that every other branch is higher."""
    lat = make_lattice(3, 0.001)
    pressure = centre_pore_pressure()
    pressure[0, 1] = 1e-3 * P_LIQUID
    first = make_solver("newton_2d", lat).solve(pressure)
    second = make_solver("newton_2d", lat).solve(pressure[::-1].copy())
    for result in (first, second):
        assert result.converged and result.stable and result.branches >= 2
        assert result.min_tangent_eigenvalue_over_K > 0.1
        # the search keeps the lowest branch, and the top-bottom twin is now strictly
        # higher: by more than rounding (1e-12 relative)
        assert result.energy == min(result.branch_energies)
        assert max(result.branch_energies) > result.energy + 1e-12 * abs(result.energy)
    scale = np.max(np.abs(first.displacement))
    # the reflected load's answer is the top-bottom image of the first, or that image's
    # left-right twin (the same energy exactly: a tie the search settles by order)
    image = mirror_y(first.displacement)
    assert min(np.max(np.abs(twin - second.displacement))
               for twin in (image, mirror_x(image))) <= 1e-6 * scale


def test_continue_keeps_the_branch_newton_reaches():
    """branches='continue' runs no search: the answer is Newton's, and reports none."""
    lat = make_lattice(3, 0.001)
    pressure = centre_pore_pressure()
    plain = make_solver("newton_2d", lat, branches="continue").solve(pressure)
    assert plain.branches == 0 and not plain.branch_switched
    assert np.isnan(plain.other_branch_energy)
    assert plain.energy == pytest.approx(independent_energy(lat, plain.displacement, pressure),
                                         rel=1e-12, abs=0)
    with pytest.raises(ValueError, match="branches must be one of"):
        make_solver("newton_2d", lat, branches="all")


def test_a_tangent_with_a_detached_particle_gives_a_direction_and_prints_nothing(capfd):
    # A particle whose contacts all opened has a zero row and column in the tangent: the
    # matrix is exactly singular, and SuperLU prints BLAS argument errors ("On entry to
    # DGEMV ...") to stdout before it raises; they reached the terminal of netmodel run
    # (40 lines in the stability study's 12 x 12, eps0 0.01, E = 1e6 Pa newton_2d case).
    # The tangent below is one of that run's (tests/data, 286 free dofs, 28 zero rows).
    # The general (pivoted) direction must come from the shifted tangent, silently.
    import scipy.sparse as sp
    from pathlib import Path
    from netmodel.mechanics import Lattice
    from netmodel.mechanics.solvers import _SINGULAR_SHIFTS
    singular = sp.load_npz(Path(__file__).resolve().parents[1] / "data"
                           / "detached_particle_tangent.npz").tocsc()
    lat = Lattice(12, 12, 1e-6, 1e-6, 1e6, 0.01)
    solver = make_solver("newton_2d", lat)
    assert singular.shape[0] == np.count_nonzero(solver._topology.free_dofs)
    assert np.count_nonzero(np.asarray(abs(singular).sum(axis=1)).ravel() == 0) == 28
    residual = np.ones(singular.shape[0]) * lat.initial_contact_force
    du = solver._general_direction(singular, residual)
    assert du is not None and np.all(np.isfinite(du))
    # it solves the first shifted system (K + s K0 I) du = r, s = _SINGULAR_SHIFTS[0], to
    # the rounding of a direct solve (condition ~ K0 / (s K0) = 1e10: 1e-16 * 1e10 = 1e-6)
    shifted = singular + _SINGULAR_SHIFTS[0] * lat.initial_contact_stiffness * sp.identity(
        singular.shape[0])
    assert np.max(np.abs(shifted @ du - residual)) <= 1e-6 * np.max(np.abs(residual))
    out, err = capfd.readouterr()
    assert "illegal value" not in out + err
