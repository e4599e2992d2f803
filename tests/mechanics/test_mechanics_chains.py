"""Decoupled Hertz chains: the paper's Taylor scheme and the exact chain solver (spec §4)."""

import numpy as np
import pytest
from scipy.optimize import brentq, fsolve

from mech_helpers import SEED, A, E, R, make_lattice
from netmodel.mechanics import chain_indeterminacy, hertz_energy, make_solver
from netmodel.mechanics.chains import (chain_displacement, chain_force_residual,
                                       cumulative_load, indeterminate_particles,
                                       solve_chains_exact, taylor_chain_increment)

C_HERTZ = 4.0 / 3.0 * np.sqrt(R / 2.0) * E      # f = C h^{3/2}, written out here


def force(h):
    return C_HERTZ * np.maximum(h, 0.0) ** 1.5


def overlap(f):
    return (np.maximum(f, 0.0) / C_HERTZ) ** (2.0 / 3.0)


def brute_force_chain(load, h0):
    """Independent solve of one chain: fsolve on the particle force balance.

    Unknowns: interior displacements u_1..u_{m-1} in units of h0; residual in units
    of f(h0): f(h_{I-1}) - f(h_I) + F_I with h_b = h0 - (u_{b+1} - u_b).
    """
    f0 = force(h0)

    def residual(v):
        u = np.concatenate([[0.0], v * h0, [0.0]])
        h = h0 - np.diff(u)
        f = force(h)
        return (f[:-1] - f[1:] + load) / f0

    v, info, ier, msg = fsolve(residual, np.zeros(load.size), xtol=1e-15, full_output=True)
    # ier 3 = "no further improvement possible": converged to rounding; the residual
    # check below is what certifies the reference
    assert ier in (1, 3), msg
    assert np.max(np.abs(residual(v))) < 1e-12
    u = np.concatenate([[0.0], v * h0, [0.0]])
    return h0 - np.diff(u)


def one_particle_exact(load, h0):
    """Single interior particle between two walls: f(h_0) ... solve h(f) + h(f + F) = 2 h0."""
    lo = max(0.0, -load) * (1 + 1e-15)
    f_left = brentq(lambda f: overlap(f) + overlap(f + load) - 2 * h0, lo, 10 * force(2 * h0),
                    xtol=1e-30, rtol=1e-15)
    return overlap(f_left), overlap(f_left + load)


# ---------------------------------------------------------------------------------------
# the paper scheme is first order in the load step
# ---------------------------------------------------------------------------------------
def test_paper_scheme_error_falls_like_one_over_substeps():
    # 2 x 1 pores: each particle row J = 0, 1 is a chain with one interior particle
    # (I = 1) between the walls. Pore (0, 0) liquid at p, pore (1, 0) air: the particle
    # gets F_x = p R^2 / sqrt2 (toward the liquid pore, -x). |F| = 0.3 f(h0): no contact
    # leaves the linear range, so no fallback may happen.
    lat = make_lattice(2, 0.05, ny=1)
    load = -0.3 * lat.initial_contact_force
    pressure = np.array([[load * np.sqrt(2) / R ** 2, 0.0]])
    h_left, _ = one_particle_exact(load, lat.h0)
    u_exact = lat.h0 - h_left                            # h_0 = h0 - (u_1 - 0)
    substeps = np.array([1, 2, 4, 8, 16])
    errors = []
    for n in substeps:
        result = make_solver("paper", lat, substeps=int(n)).solve(pressure)
        assert result.fallbacks == 0
        assert result.displacement[0, 1, 0] < 0          # moved toward the liquid pore
        errors.append(abs(result.displacement[0, 1, 0] - u_exact))
    order = -np.polyfit(np.log(substeps), np.log(errors), 1)[0]
    assert 0.8 <= order <= 1.2                           # first-order Taylor (Eq. 5)
    # the reported residual is the exact-Hertz residual of that Taylor answer: nonzero
    # and shrinking with the error
    r1 = make_solver("paper", lat, substeps=1).solve(pressure).residual
    r16 = make_solver("paper", lat, substeps=16).solve(pressure).residual
    assert r1 > 4 * r16 > 0


def test_chain_exact_matches_the_one_particle_solution():
    lat = make_lattice(2, 0.05, ny=1)
    for fraction in (0.3, -0.8):                         # both directions, both closed
        load = fraction * lat.initial_contact_force
        pressure = np.array([[load * np.sqrt(2) / R ** 2, 0.0]])
        h_left, h_right = one_particle_exact(load, lat.h0)
        result = make_solver("chain_exact", lat).solve(pressure)
        # brentq to 1e-15 relative in f, i.e. ~1e-15 in h: allow 1e-13 relative
        np.testing.assert_allclose(result.overlap_horizontal[0], [h_left, h_right],
                                   rtol=1e-13)
        assert result.residual < 1e-13


def test_an_opening_contact_takes_the_leftover_length_in_both_chain_solvers():
    # F = -3 f(h0) on the single interior particle: the right bond would need tension.
    # Closed form: the left bond carries 3 f(h0), h_left = 3^{2/3} h0, and the open right
    # bond takes the rest of the fixed length 2 h0: h_right = (2 - 3^{2/3}) h0 < 0.
    lat = make_lattice(2, 0.05, ny=1)
    load = -3.0 * lat.initial_contact_force
    pressure = np.array([[load * np.sqrt(2) / R ** 2, 0.0]])
    expected = np.array([3 ** (2 / 3), 2 - 3 ** (2 / 3)]) * lat.h0
    for model in ("chain_exact", "paper"):
        result = make_solver(model, lat).solve(pressure)
        np.testing.assert_allclose(result.overlap_horizontal[0], expected, rtol=1e-13)
        np.testing.assert_allclose(result.overlap_horizontal[1], expected, rtol=1e-13)
        assert result.open_contacts == 2
        if model == "paper":
            assert result.fallbacks == 2                 # both x-chains handed over
        assert np.all(np.isfinite(result.displacement))


def test_a_step_beyond_the_linear_range_falls_back_to_the_exact_chain():
    # |F| = 0.9 f(h0): the bonds go to about f(h0) (1 -+ 0.45), |dh| / h ~ 0.3, beyond the
    # default linear_range 0.25 but no contact opens. Default: both x-chains are handed to
    # the exact solver; with linear_range = 1 the plain Taylor answer is kept, and its error,
    # second order in the step (h'' df^2 / 2 ~ (dh/h)^2 h / 9 ~ 1e-2 h0 per bond, partly
    # cancelled by the fixed chain length), is far above the exact answer's 1e-13.
    lat = make_lattice(2, 0.05, ny=1)
    load = -0.9 * lat.initial_contact_force
    pressure = np.array([[load * np.sqrt(2) / R ** 2, 0.0]])
    expected = np.array(one_particle_exact(load, lat.h0))
    guarded = make_solver("paper", lat).solve(pressure)
    assert guarded.fallbacks == 2 and guarded.open_contacts == 0
    np.testing.assert_allclose(guarded.overlap_horizontal[0], expected, rtol=1e-13)
    plain = make_solver("paper", lat, linear_range=1.0).solve(pressure)
    assert plain.fallbacks == 0
    error = np.max(np.abs(plain.overlap_horizontal[0] - expected)) / lat.h0
    assert 1e-4 < error < 5e-2


def test_elastic_deformation_is_reversible():
    # paper §2.2: the deformation is elastic, hence reversible. Load until contacts open,
    # then unload to p = 0: the exact chains return to h0 to rounding; so does "paper",
    # whose opened chains come back through the exact fallback.
    lat = make_lattice(6, 0.005)
    pressure = np.full((6, 6), -3.5e5)
    pressure[:3, 2] = 0.0
    for model in ("chain_exact", "paper"):
        solver = make_solver(model, lat)
        loaded = solver.solve(pressure)
        assert loaded.open_contacts > 0
        unloaded = solver.solve(np.zeros((6, 6)))
        np.testing.assert_allclose(unloaded.overlap_horizontal, lat.h0, rtol=1e-12)
        np.testing.assert_allclose(unloaded.overlap_vertical, lat.h0, rtol=1e-12)
        assert unloaded.open_contacts == 0


# ---------------------------------------------------------------------------------------
# chain_exact against an independent nonlinear solve
# ---------------------------------------------------------------------------------------
def test_solve_chains_exact_matches_fsolve_with_and_without_open_contacts():
    rng = np.random.default_rng(SEED)
    h0 = 0.01 * 2 * A
    f0 = force(h0)
    m = 7
    loads = rng.uniform(-1, 1, (6, m - 1)) * np.array([0.2, 0.5, 1.0, 2.0, 3.0, 4.0])[:, None] * f0
    solution = solve_chains_exact(loads, h0, R, E)
    assert solution.converged
    assert solution.open_chain[-1]                       # the strongest loads open a bond
    assert not solution.open_chain[0]
    for chain in range(loads.shape[0]):
        reference = brute_force_chain(loads[chain], h0)
        # fsolve to xtol 1e-15 on a well-conditioned 6-unknown system: 1e-10 h0 is loose
        np.testing.assert_allclose(solution.overlap[chain], reference, rtol=0, atol=1e-10 * h0)
    # the fixed wall-to-wall length, to rounding of m terms
    np.testing.assert_allclose(solution.overlap.sum(axis=1), m * h0, rtol=1e-14)


def test_chain_exact_solver_matches_a_lattice_wide_brute_force_solve():
    rng = np.random.default_rng(SEED)
    # the whole 4 x 3 lattice in the chain kinematics, assembled here particle by particle
    # (no chain code): unknowns every free x and y displacement, residual the Hertz force
    # balance with axis-aligned bonds. Pressures strong enough to open contacts.
    nx, ny = 4, 3
    lat = make_lattice(nx, 0.01, ny=ny)
    pressure = rng.uniform(-6e5, -3e5, (ny, nx))     # liquid, uneven curvatures
    pressure[[0, 1, 2], [1, 1, 3]] = 0.0               # air pores (1,0), (1,1), (3,2)
    forces = lat.pressure_forces(pressure)
    free = lat.free_dof_mask
    h0, f0 = lat.h0, lat.initial_contact_force

    def unpack(v):
        u = np.zeros((ny + 1, nx + 1, 2))
        u[free] = v * h0
        return u

    def residual(v):
        u = unpack(v)
        net = forces.copy()
        for J in range(ny + 1):
            for I in range(nx):                          # horizontal contact (I,J)-(I+1,J)
                f = force(h0 - (u[J, I + 1, 0] - u[J, I, 0]))
                net[J, I, 0] -= f
                net[J, I + 1, 0] += f
        for J in range(ny):
            for I in range(nx + 1):                      # vertical contact (I,J)-(I,J+1)
                f = force(h0 - (u[J + 1, I, 1] - u[J, I, 1]))
                net[J, I, 1] -= f
                net[J + 1, I, 1] += f
        return net[free] / f0

    v, info, ier, msg = fsolve(residual, np.zeros(free.sum()), xtol=1e-15, full_output=True)
    assert ier in (1, 3), msg                            # 3: converged to rounding
    assert np.max(np.abs(residual(v))) < 1e-12           # certifies the reference
    reference = unpack(v)
    result = make_solver("chain_exact", lat).solve(pressure)
    assert result.open_contacts > 0
    np.testing.assert_allclose(result.displacement, reference, rtol=0, atol=1e-10 * h0)
    assert np.max(np.abs(residual(result.displacement[free] / h0))) < 1e-12


# ---------------------------------------------------------------------------------------
# the Taylor step itself
# ---------------------------------------------------------------------------------------
def test_compliance_solution_equals_the_lapack_tridiagonal_solve():
    rng = np.random.default_rng(SEED)
    K = rng.uniform(0.2, 5.0, (9, 11)) * 40.0
    dF = rng.normal(size=(9, 10)) * 1e-7
    dh_c, sing_c = taylor_chain_increment(K, dF, method="compliance")
    dh_t, sing_t = taylor_chain_increment(K, dF, method="tridiagonal")
    assert not sing_c.any() and not sing_t.any()
    # two direct solvers of the same SPD system (condition number <~ 1e3): 1e-12 of the scale
    np.testing.assert_allclose(dh_c, dh_t, rtol=0, atol=1e-12 * np.abs(dh_t).max())
    # it is the linear force balance: K_{b} dh_b - K_{b-1} dh_{b-1} ... as df_b = df_0 + dC_b
    df = K * dh_c
    np.testing.assert_allclose(np.diff(df, axis=1), dF, rtol=0, atol=1e-12 * np.abs(dF).max())
    np.testing.assert_allclose(dh_c.sum(axis=1), 0.0, atol=1e-12 * np.abs(dh_c).max())
    # cumulative input gives the same step
    dh_cum, _ = taylor_chain_increment(K, cumulative_increment=cumulative_load(dF))
    np.testing.assert_allclose(dh_cum, dh_c, rtol=0, atol=1e-14 * np.abs(dh_c).max())


def test_a_chain_with_open_contacts_is_flagged_not_solved():
    K = np.array([[10.0, 0.0, 10.0], [0.0, 0.0, 0.0], [5.0, 6.0, 7.0]])
    dF = np.full((3, 2), 1e-7)
    for method in ("compliance", "tridiagonal"):
        dh, singular = taylor_chain_increment(K, dF, method=method)
        assert singular.tolist() == [True, True, False]
        assert np.all(np.isfinite(dh)) and np.all(dh[:2] == 0.0)


# ---------------------------------------------------------------------------------------
# tied open bonds: the floating segment between them is not determined
# ---------------------------------------------------------------------------------------
def _floating_chain_load(h0):
    """Interior loads -F, +F, -F, +F on a 5-bond chain: C = (0, -F, 0, -F, 0), so bonds 1
    and 3 tie as the weakest. F = 2 f(2.5 h0) makes the three others longer than the chain
    (3 h(F) = 3 2^(2/3) 2.5 h0 > 5 h0): the tied bonds must open."""
    F = 2.0 * force(2.5 * h0)
    return np.array([-F, F, -F, F]), F


def test_tied_open_bonds_leave_the_particles_between_them_free():
    h0 = make_lattice(5, 0.05).h0
    load, F = _floating_chain_load(h0)
    sol = solve_chains_exact(load[None], h0, R, E)
    assert sol.open_chain[0]
    np.testing.assert_array_equal(sol.tied[0], [False, True, False, True, False])
    floating = indeterminate_particles(sol.tied)[0]
    # particles 2 and 3 (between bonds 1 and 3) float; 1 and 4 are held by the walls
    np.testing.assert_array_equal(floating, [False, True, True, False])
    # a second equilibrium: move half the gap of the last tied bond onto the first
    h = sol.overlap[0]
    assert np.all(h[sol.tied[0]] < 0)
    other = h.copy()
    other[1] += 0.5 * h[3]
    other[3] -= 0.5 * h[3]
    assert np.all(other[sol.tied[0]] < 0)
    assert other.sum() == pytest.approx(5 * h0, rel=1e-14, abs=0)   # same chain length
    f0 = force(h0)
    for state in (h, other):                                          # both balanced
        assert np.max(np.abs(chain_force_residual(state[None], load[None], R, E))) < 1e-12 * f0
    u, u_other = chain_displacement(np.stack([h, other]), h0)
    # exactly the flagged particles move (by the gap moved), the others stay
    np.testing.assert_array_equal(np.abs(u_other - u) > 1e-6 * abs(h[3]), floating)
    # and the two states have the same energy: elastic (tied bonds carry none) minus the
    # work of the loads (the floating segment's loads sum to zero)
    def energy(hb, ub):
        return float(np.sum(hertz_energy(hb, R, E)) - load @ ub)
    scale = float(np.sum(hertz_energy(h, R, E)))
    assert abs(energy(other, u_other) - energy(h, u)) <= 1e-12 * scale


def test_one_open_bond_or_none_leaves_the_chain_determined():
    h0 = make_lattice(5, 0.05).h0
    f0 = force(h0)
    loads = np.array([[2.0 * f0, 0.0, 0.0, 0.0],       # C = (0, 2f0, ...): bond 0 opens
                      [0.1 * f0, -0.2 * f0, 0.05 * f0, 0.0]])   # all closed
    sol = solve_chains_exact(loads, h0, R, E)
    np.testing.assert_array_equal(sol.open_chain, [True, False])
    np.testing.assert_array_equal(sol.tied.sum(axis=1), [1, 0])
    assert not np.any(indeterminate_particles(sol.tied))


def test_chain_indeterminacy_marks_the_lattice_components_that_are_free():
    # One pore row, pressures (-q, 0, -q, 0, -q) with q = F sqrt2 / A_p: both x-chains
    # carry C = (0, -F, 0, -F, 0) (Lattice.chain_cumulative_loads); y-chains have one bond.
    lat = make_lattice(5, 0.05, ny=1)
    _, F = _floating_chain_load(lat.h0)
    q = F * np.sqrt(2.0) / lat.pressure_area
    pressure = np.array([[-q, 0.0, -q, 0.0, -q]])
    free = chain_indeterminacy(lat, pressure)
    expected = np.zeros(lat.particle_shape, dtype=bool)
    expected[:, 2:4, 0] = True                          # particles 2 and 3 of each row, x
    np.testing.assert_array_equal(free.displacement, expected)
    np.testing.assert_array_equal(free.overlap_horizontal,
                                  np.tile([False, True, False, True, False], (2, 1)))
    assert not np.any(free.overlap_vertical) and free.components == 4 and not free.unique
    # through the lattice's own kinematics: shifting the flagged components changes only
    # tied bonds, which stay open, so the shifted state is an equilibrium too
    state = make_solver("chain_exact", lat).solve(pressure)
    shift = 0.4 * np.min(state.overlap_horizontal)      # < 0: opens the first tied bond more
    moved = np.asarray(state.displacement) + np.where(free.displacement, -shift, 0.0) * [1, 0]
    hh, hv = lat.linearised_overlaps(moved)
    changed = ~np.isclose(hh, state.overlap_horizontal, rtol=0, atol=1e-9 * lat.h0)
    np.testing.assert_array_equal(changed, free.overlap_horizontal)
    assert np.all(hh[free.overlap_horizontal] < 0)
    np.testing.assert_allclose(hv, state.overlap_vertical, rtol=0, atol=1e-12 * lat.h0)
    # a closed lattice has nothing free
    assert chain_indeterminacy(lat, 0.01 * pressure).unique
