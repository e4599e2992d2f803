"""netmodel's mechanics against YADE packings: each error source measured on its own.

Media have the paper's constants (2a = 2e-6 m, R = a, E = 1e8 Pa, gamma = 0.07 N/m,
r_bar = 0.4a); loads are the synthetic finger and random pore pressures of
dem_check.scenes at the full capillary pressure 2 gamma / r_bar = 3.5e5 Pa unless a test
says otherwise. All reference values come from YADE or from the closed forms of
dem_check.theory, never from netmodel's own output.
"""

import numpy as np
import pytest

from dem_check import theory, yade_available
from dem_check.compare import dem_equilibrium
from dem_check.runner import INSTALL_HINT
from dem_check.scenes import Medium, synthetic_load

needs_yade = pytest.mark.skipif(not yade_available("double"),
                                reason=f"YADE (double build) not installed; {INSTALL_HINT}")

A = 1e-6  # m
E = 1e8   # Pa


def medium(n, eps0):
    return Medium(n, n, A, A, E, eps0)


def setup(n, eps0, load="finger", scale=1.0, seed=0):
    """(medium, netmodel lattice, pressure (n, n) Pa, particle forces (N))."""
    m = medium(n, eps0)
    lattice = m.lattice()
    p = synthetic_load(m, load, seed=seed, scale=scale).pressure
    return m, lattice, p, lattice.pressure_forces(p)


def solve(model, lattice, pressure, **options):
    from netmodel.mechanics import make_solver
    return make_solver(model, lattice, **options).solve(pressure)


def rel_max(u, ref):
    """max |u - ref| (particle vector norm) / max |ref|."""
    return float(np.max(np.linalg.norm(u - ref, axis=-1)) / np.max(np.linalg.norm(ref, axis=-1)))


# --------------------------------------------------------------- Taylor (chains)
@pytest.mark.parametrize("n, eps0, load", [(8, 0.05, "finger"), (8, 0.02, "random"),
                                           (16, 0.01, "finger")])
@needs_yade
def test_isolated_chains_match_chain_exact(n, eps0, load):
    # Same kinematics on both sides (every row and column alone), so only the DEM
    # convergence separates them. Tolerance: a residual <= 1e-12 of the mean bond force f
    # leaves a force error <= 1e-12 f per particle; through at most n bonds of compliance
    # h / (1.5 f) each it moves a particle by <= n 1e-12 h / 1.5 ~ 1e-11 h0, against
    # displacements of 0.1-1 h0: <= 1e-10 relative, the tolerance below (the README quotes
    # it; far below any modelling error: the Taylor error of "paper" is 1e-3 .. 1e-2 here).
    # 16 x 16 at eps0 0.01 under the full capillary load opens contacts (the loads exceed
    # the pre-load): chain_exact's open-bond treatment is checked too.
    m, lattice, p, forces = setup(n, eps0, load)
    dem = dem_equilibrium(m, forces, "chains")
    assert dem.status == "converged", dem.message
    res = solve("chain_exact", lattice, p)
    assert res.converged
    scale = dem.max_displacement
    assert rel_max(res.displacement, dem.displacement) < 1e-10
    for mine, theirs in ((res.overlap_horizontal, dem.overlap_horizontal),
                         (res.overlap_vertical, dem.overlap_vertical)):
        assert np.max(np.abs(mine - theirs)) / scale < 1e-10
    if (n, eps0) == (16, 0.01):
        assert res.open_contacts > 0  # the test really covers open bonds
        assert np.count_nonzero(dem.overlap_horizontal <= 0) + np.count_nonzero(
            dem.overlap_vertical <= 0) == res.open_contacts


@pytest.mark.parametrize("load", ["finger", "random"])
@needs_yade
def test_paper_taylor_error_is_first_order(load):
    # One Taylor increment per substep: the chain equations are solved with K frozen at the
    # start of each step, a local error O(dF^2) per step, so the global error over k steps is
    # O(1/k): order 1. The reference is the isolated-chain DEM (identical kinematics), so
    # nothing but the linearisation is measured. Fit over 1, 2, 4, 8, 16 substeps.
    m, lattice, p, forces = setup(8, 0.05, load)
    dem = dem_equilibrium(m, forces, "chains")
    assert dem.status == "converged", dem.message
    substeps = np.array([1, 2, 4, 8, 16])
    errors = []
    for k in substeps:
        res = solve("paper", lattice, p, substeps=int(k))
        # Precondition: no chain fell back to the exact solver (that would zero its error).
        assert res.fallbacks == 0 and res.open_contacts == 0
        errors.append(rel_max(res.displacement, dem.displacement))
    errors = np.array(errors)
    order = -np.polyfit(np.log(substeps), np.log(errors), 1)[0]
    # Order 1 up to the next term of the expansion, e(k) = C / k + D / k^2 with D / C of
    # the size of the one-step error (1e-2 here), which moves the fitted slope by a few
    # 1e-2: +-0.05 covers that and the README's quoted 0.98-0.99 for these two loads.
    assert 0.95 <= order <= 1.05, (order, errors)
    assert np.all(np.diff(errors) < 0)
    # The smallest error is far above the DEM's own accuracy (< 1e-8, test above), so the
    # fit measures the Taylor error, not the reference.
    assert errors[-1] > 1e-5
    # The one-step error is the number users cite: the README quotes 0.8-3.8 % (the study's
    # cases without fallback, these two among them); the interval is that range at its
    # printed digits.
    assert 0.0075 <= errors[0] < 0.0385, errors[0]


# ---------------------------------------------------------- 2-D lattice (newton)
@pytest.mark.parametrize("n, eps0, load, scale", [
    (8, 0.05, "finger", 1.0),
    (8, 0.02, "random", 1.0),
    (12, 0.02, "finger", 1.0),
    (16, 0.01, "finger", 0.1),  # the full capillary load buckles this packing (see study)
])
@needs_yade
def test_lattice_dem_matches_newton_2d(n, eps0, load, scale):
    # Both sides solve the same problem: full 2-D Hertz equilibrium of the neighbour
    # contacts with rotating normals. First the lattice must be stable (spec §4): netmodel's
    # eigenvalue and the closed form agree and are > 0. Tolerance: YADE's residual <= 1e-12
    # of the mean contact force f and newton_2d's <= 1e-12 of f(h0); a force error e moves
    # the packing by at most e / lambda_min, lambda_min = (smallest eigenvalue / K) K0 >=
    # 0.011 K0 here, i.e. <= 1e-12 (2/3) h0 / 0.011 per unit of residual spread over the
    # DOFs; against max |u| ~ 0.1-1 h0 that is ~1e-10 relative. 1e-8 keeps a 100x margin,
    # and is 1e7 x below the kinematic error of the chain models (10-50 %).
    from netmodel.mechanics import tangent_min_eigenvalue_over_K

    m, lattice, p, forces = setup(n, eps0, load, scale)
    lam = tangent_min_eigenvalue_over_K(lattice)
    assert lam == pytest.approx(theory.min_eigenvalue_over_K(n, n, eps0), abs=1e-12)
    assert lam > 0.01
    dem = dem_equilibrium(m, forces, "lattice")
    assert dem.status == "converged", dem.message
    run = dem.runs["lattice"]
    assert run.extra_contacts.size == 0 and run.missing_contacts.size == 0
    res = solve("newton_2d", lattice, p, tolerance=1e-12)
    assert res.converged and res.stable
    assert rel_max(res.displacement, dem.displacement) < 1e-8
    scale_u = dem.max_displacement
    assert np.max(np.abs(res.overlap_horizontal - dem.overlap_horizontal)) / scale_u < 1e-8
    assert np.max(np.abs(res.overlap_vertical - dem.overlap_vertical)) / scale_u < 1e-8


# --------------------------------------------------------------- kinematics
def rms_ratio(delta, ref):
    return float(np.linalg.norm(delta) / np.linalg.norm(ref))


def check_kinematic_error(n, eps0, load, scale):
    """Measure the lattice-DEM minus chain_exact displacement and check it (see callers)."""
    m, lattice, p, forces = setup(n, eps0, load, scale)
    dem = dem_equilibrium(m, forces, "lattice")
    assert dem.status == "converged", dem.message
    chain = solve("chain_exact", lattice, p).displacement
    delta = dem.displacement - chain
    predicted = theory.kinematic_first_order(chain, eps0)
    a_max = theory.kinematic_amplification_max(n, n, eps0)
    measured = rms_ratio(delta, chain)
    assert measured <= a_max                                          # (1)
    h = np.concatenate([dem.overlap_horizontal.ravel(), dem.overlap_vertical.ravel()])
    eta = float(np.max(np.abs(h - m.h0)) / m.h0)
    d1 = 4 * np.sin(np.pi / (2 * n)) ** 2
    gap = theory.min_eigenvalue_over_K(n, n, eps0)
    remainder_bound = 1.5 * eta * d1 / gap
    assert remainder_bound < 1, "load too large for the first-order check to say anything"
    assert rms_ratio(delta - predicted, predicted) <= remainder_bound   # (2)
    return measured, rms_ratio(delta - predicted, predicted), remainder_bound


@pytest.mark.parametrize("n, eps0", [(8, 0.05), (12, 0.02), (16, 0.01)])
@needs_yade
def test_kinematic_error_is_the_geometric_term(n, eps0):
    # The chain models drop the transverse stiffness -F/L of every compressed contact,
    # rho = F0 / (K0 L0) = eps0 / (1.5 (1 - eps0)) relative to K0 (dem_check.theory).
    # About the pre-stressed state the lattice displacement is u = u_c + delta with, mode by
    # mode, delta_kl = a_kl u_c,kl, a_kl = rho t_l / (d_k - rho t_l). Two checks:
    #  (1) bound: ||delta||_2 <= a_max ||u_c||_2, a_max = rho t_max / (d_1 - rho t_max);
    #  (2) size: delta equals that first-order prediction up to the terms it neglects. The
    #      load changes F/K = (2/3) h by at most eta = max |h - h0| / h0 and K by eta / 2,
    #      which moves a_kl by at most (d_1 / (d_1 - rho t_max)) (eta + eta / 2) relative:
    #      ||delta - delta_lin|| <= 1.5 eta d_1 / (d_1 - rho t_max) ||delta_lin||.
    # A small load (3 % of 2 gamma / r_bar, eta 0.3-3.5 %) keeps (2) sharp (bound 4-17 %,
    # measured 0.2-0.5 %); (2) also fails if the kinematic error vanished, and it is
    # 44-93 % of ||u_c|| here.
    measured, _, _ = check_kinematic_error(n, eps0, "finger", 0.03)
    assert measured > 0.2


@pytest.mark.parametrize("n, eps0", [(8, 0.05), (8, 0.02)])
@needs_yade
def test_kinematic_error_at_full_capillary_load(n, eps0):
    # The same two checks under the full capillary load (random pressures in
    # [-2 gamma / r_bar, 0], eta 7-27 %): the bound (2) is weaker (60-97 %) but must hold,
    # and the a-priori bound (1) is independent of the load size.
    measured, _, _ = check_kinematic_error(n, eps0, "random", 1.0)
    assert measured > 0.05


# --------------------------------------------------------------- apertures
@pytest.mark.parametrize("n, eps0, load", [(8, 0.05, "finger"), (8, 0.02, "random")])
@needs_yade
def test_eq7_against_dem_apertures(n, eps0, load):
    # Eq. 7 is r_geo'(h0) dh. On the DEM's own overlaps its error against the DEM window
    # radius change r_geo(h) - r_geo(h0) is the Taylor remainder r_geo''(xi) dh^2 / 2, so
    # it must lie between r''min dh^2 / 2 and r''max dh^2 / 2 (r'' > 0 and monotone: Eq. 7
    # always underestimates the opening). Ratios are taken where |dh| > 1e-6 a; their
    # rounding is < 1e-9 relative (dem_check.compare.eq7_on_dem), hence the 1e-6 slack.
    from netmodel.mechanics import eq7_increment, window_radius

    m, lattice, p, forces = setup(n, eps0, load)
    dem = dem_equilibrium(m, forces, "lattice")
    assert dem.converged
    hv, hh = theory.throat_overlaps(dem.overlap_horizontal, dem.overlap_vertical)
    h = np.concatenate([hv.ravel(), hh.ravel()])
    exact = theory.window_radius_change(m.h0, h, A)
    eq7 = eq7_increment(np.full_like(h, m.h0), h - m.h0, A)
    lower, upper = theory.eq7_remainder_bounds(m.h0, h, A)
    moving = np.abs(h - m.h0) > 1e-6 * A
    assert moving.sum() > 0.5 * h.size
    err = exact - eq7
    assert np.all(err[moving] <= upper[moving] * (1 + 1e-6))
    assert np.all(err[moving] >= lower[moving] * (1 - 1e-6))
    # netmodel's exact window radius is the same geometry (to rounding of two ~0.4a radii).
    ref = window_radius(h, A, A) - window_radius(m.h0, A, A)
    assert np.max(np.abs(ref - exact)) < 1e-20
    # Eq. 7 on netmodel's newton_2d overlaps: the Taylor bound plus the overlap error
    # (<= 1e-8 max |u|, test above) times |r'| < 1/2.
    res = solve("newton_2d", lattice, p, tolerance=1e-12)
    nv, nh = theory.throat_overlaps(res.overlap_horizontal, res.overlap_vertical)
    hn = np.concatenate([nv.ravel(), nh.ravel()])
    dr = eq7_increment(np.full_like(hn, m.h0), hn - m.h0, A)
    slack = 0.5 * 1e-8 * dem.max_displacement
    assert np.all(np.abs(dr - exact) <= upper + slack)
    # Size of the effect: Eq. 7's error relative to the largest aperture change is
    # eps-sized (dh / h0 times r'' h0 / 2 |r'|). The README quotes 0.08-0.24 % over the
    # study's stable lattice states (these two among them); the interval is that range at
    # its printed digits.
    rel = np.max(np.abs(err)) / np.max(np.abs(exact))
    assert 7.5e-4 <= rel < 2.45e-3, rel


# --------------------------------------------------------------- stability
@pytest.mark.parametrize("n, eps0, expect", [(8, 0.05, "stable"), (12, 0.05, "unstable"),
                                             (16, 0.01, "stable")])
@needs_yade
def test_stability_points_reported(n, eps0, expect):
    # Spec §4 reference values of the pre-stressed eigenvalue / K: +0.016 (8x8, 0.05),
    # -0.07 (12x12, 0.05), +0.012 (16x16, 0.01); the closed form gives them to 1e-12.
    # netmodel must report the sign, newton_2d must flag an unstable state, and YADE under
    # a small finger load must converge where stable and leave the lattice where not.
    from netmodel.mechanics import tangent_min_eigenvalue_over_K

    spec = {(8, 0.05): 0.016, (12, 0.05): -0.07, (16, 0.01): 0.012}[(n, eps0)]
    m, lattice, p, forces = setup(n, eps0, "finger", scale=0.03)
    lam = tangent_min_eigenvalue_over_K(lattice)
    # the spec prints these to 0.001 (0.016, 0.012) and 0.01 (-0.07); 0.0015 is that last
    # digit's rounding (0.0005) plus the spread between the spec's lattice sizes and ours
    # at the next digit, and still separates every value from 0 by > 7 tolerances
    assert lam == pytest.approx(spec, abs=0.0015)
    assert lam == pytest.approx(theory.min_eigenvalue_over_K(n, n, eps0), abs=1e-12)
    res = solve("newton_2d", lattice, p)
    dem = dem_equilibrium(m, forces, "lattice")
    if expect == "stable":
        assert lam > 0 and res.stable and res.converged
        assert dem.status == "converged", dem.message
    else:
        assert lam < 0 and not res.stable
        assert dem.status == "buckled", dem.message
        assert dem.runs["lattice"].max_disp_over_R > 0.5
    # The chains never buckle: their kinematics have no shear mode.
    chains = dem_equilibrium(m, forces, "chains")
    assert chains.status == "converged"


@needs_yade
def test_chain_dem_differs_from_chain_exact_only_where_the_chains_leave_it_free():
    # Load: the pore pressures of a paper drying run's snapshot (16 x 16, eps0 0.01,
    # lambda 0.1, seed 0, S = 0.53; the committed DEM study's case
    # drying_16x16_lambda0.1_eps0.01_seed0, saved in tests/data). Air pores sit at p = 0
    # in a row, so chains crossing them carry equal cumulative loads there and open with
    # several tied weakest bonds: the particles between them float (no net load, no
    # force through the open bonds) and any split of the gap is an equilibrium of equal
    # energy. YADE's isolated chains stop somewhere in that set, chain_exact centres it.
    from pathlib import Path
    from dem_check.compare import field_errors
    from netmodel.mechanics import chain_indeterminacy
    p = np.load(Path(__file__).resolve().parents[1] / "data"
                / "floating_segments_16x16_pressure.npy")
    m = medium(16, 0.01)
    lattice = m.lattice()
    dem = dem_equilibrium(m, lattice.pressure_forces(p), "chains")
    assert dem.status == "converged", dem.message
    res = solve("chain_exact", lattice, p)
    free = chain_indeterminacy(lattice, p)
    assert free.components > 0
    # the DEM found another member of the set: the raw difference is far above the DEM's
    # convergence (1e-10, test_isolated_chains_match_chain_exact)...
    raw = field_errors(res.displacement, res.overlap_horizontal, res.overlap_vertical, dem, m)
    assert raw["displacement_max"] > 1e-3
    # ...it holds every tied bond open too...
    assert np.all(dem.overlap_horizontal[free.overlap_horizontal] <= 0)
    assert np.all(dem.overlap_vertical[free.overlap_vertical] <= 0)
    # ...and on everything the chain equations determine the two agree to that 1e-10
    det = field_errors(res.displacement, res.overlap_horizontal, res.overlap_vertical, dem, m,
                       free)
    for key in ("displacement_max", "overlap_max", "aperture_exact_max"):
        assert det[key] < 1e-10, (key, det[key])
    # the floating particles are the ones that differ: outside them the raw difference is
    # at the DEM's convergence, on them it is not (every floating row moved)
    du = np.abs(np.asarray(res.displacement) - dem.displacement) / dem.max_displacement
    assert np.max(du[~free.displacement]) < 1e-10
    assert np.max(du[free.displacement]) > 1e-3
