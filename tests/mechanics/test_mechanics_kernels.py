"""The compiled kernels (netmodel.kernels) against the NumPy code they stand for.

Where a kernel does the NumPy version's arithmetic element by element in the same order,
it must give the same numbers bit for bit; the two sums per chain of the Taylor step and
the transcendental functions of the curvature solve are the only places allowed to differ,
by rounding, with bounds stated where they are asserted.
"""

import numpy as np
import pytest

from mech_helpers import A, P_LIQUID, SEED, finger_pressure, make_lattice

kernels = pytest.importorskip("netmodel.kernels")

from netmodel.drying import DryingModel  # noqa: E402
from netmodel.mechanics import make_solver, updated_throat_radii  # noqa: E402
from netmodel.mechanics.chains import chain_displacement, chain_force_residual  # noqa: E402
from netmodel.mechanics.chains import taylor_chain_increment  # noqa: E402
from netmodel.mechanics.hertz import hertz_coefficient, hertz_stiffness  # noqa: E402
from netmodel.mechanics.solvers import KERNEL_MIN_PORES  # noqa: E402
from netmodel.meniscus import cluster_curvature, cluster_max_radius, critical_deficit  # noqa: E402

EPS = np.finfo(float).eps


def random_pressure(rng, nx, ny):
    """Liquid pores at capillary pressures around P_LIQUID, some air pores (0 Pa)."""
    p = P_LIQUID * rng.uniform(0.5, 1.5, (ny, nx))
    p[rng.random((ny, nx)) < 0.3] = 0.0
    return p


@pytest.mark.parametrize("nx, ny", [(7, 7), (9, 5), (1, 4)])
def test_chain_loads_are_the_closed_form_bit_for_bit(nx, ny):
    lat = make_lattice(nx, 0.05, ny=ny)
    p = random_pressure(np.random.default_rng(SEED), nx, ny)
    x_chains, y_chains = np.empty((ny + 1, nx)), np.empty((nx + 1, ny))
    kernels.chain_loads(p, lat.pressure_area / np.sqrt(2.0), x_chains, y_chains)
    ref_x, ref_y = lat.chain_cumulative_loads(p)
    np.testing.assert_array_equal(x_chains, ref_x)
    np.testing.assert_array_equal(y_chains, ref_y)


def numpy_paper_steps(h, new, old, substeps, linear_range, E, R):
    """PaperSolver's NumPy Taylor steps on all chains (flagged chains frozen)."""
    step = (new - old) / substeps
    flagged = np.zeros(h.shape[0], dtype=bool)
    for _ in range(substeps):
        dh, singular = taylor_chain_increment(hertz_stiffness(h, R, E),
                                              cumulative_increment=step)
        flagged |= singular | np.any(np.abs(dh) >= linear_range * h, axis=1)
        h = np.where(flagged[:, None], h, h + dh)
    return h, flagged


@pytest.mark.parametrize("substeps", [1, 3])
def test_paper_steps_are_the_numpy_taylor_steps(substeps):
    """Overlaps to the rounding of the two per-chain sums (each of m terms, so at most
    (m - 1) eps relative in either order, which moves dh by at most ~2 m eps of the chain's
    largest |dh|); which chains changed and which were flagged exactly; unchanged chains
    bit for bit."""
    lat = make_lattice(12, 0.05)
    rng = np.random.default_rng(SEED)
    n, m = 26, 12
    h = lat.h0 * rng.uniform(0.8, 1.2, (n, m))
    old = rng.normal(0.0, 1e-3, (n, m)) * lat.initial_contact_force
    new = old + rng.normal(0.0, 1e-3, (n, m)) * lat.initial_contact_force
    new[3] = old[3]                                # unchanged: kept exactly
    h[5, 4] = -0.1 * lat.h0                        # an open contact: singular, flagged
    # a load on particle 6 moving the bonds by ~2.7 h0 / substeps (K = 1.5 f(h0) / h0):
    # past the linear range at the first step, flagged
    new[7, 6:] += 4.0 * lat.initial_contact_force
    after, changed, flagged = kernels.paper_steps(h, new, old, substeps, 0.25, lat.E, lat.R)
    ref, ref_flagged = numpy_paper_steps(h, new, old, substeps, 0.25, lat.E, lat.R)
    np.testing.assert_array_equal(changed, np.any(new != old, axis=1))
    np.testing.assert_array_equal(flagged, ref_flagged)
    assert flagged[5] and flagged[7] and flagged.sum() == 2
    np.testing.assert_array_equal(after[3], h[3])
    np.testing.assert_array_equal(after[flagged], h[flagged])  # frozen before the first step
    moved = ~flagged
    bound = 4 * m * EPS * np.abs(ref - h)[moved].max(axis=1, keepdims=True)
    assert np.all(np.abs(after - ref)[moved] <= bound)


@pytest.mark.parametrize("use_guess", [False, True])
def test_chain_exact_kernel_solves_the_chains_as_solve_chains_exact(use_guess):
    """Closed chains, open ones (strong loads) and tied open bonds, with and without a
    warm start: the same open chains, tied bonds and iteration count, overlaps within
    1e-13 h0 (each solve stops within its 1e-14 relative tolerance of the root, on overlaps
    of a few h0; an open chain's leftover is a sum of m terms either way) and wall forces
    within 1e-14 f(h0)."""
    from netmodel.mechanics.chains import solve_chains_exact

    lat = make_lattice(12, 0.01)
    rng = np.random.default_rng(SEED)
    f0 = lat.initial_contact_force
    cumulative = rng.normal(0.0, 0.5, (120, 12)) * f0
    cumulative[:20] *= 8.0                          # strong loads: open chains
    cumulative[0, [3, 7]] = cumulative[0].min() - f0  # two tied weakest bonds
    guess = rng.normal(f0, 0.1 * f0, 120)
    ref = solve_chains_exact(None, lat.h0, lat.R, lat.E, cumulative=cumulative,
                             wall_force_guess=guess if use_guess else None)
    overlap, wall, compliance, open_chain, tied, iterations, converged = kernels.chain_exact(
        cumulative, lat.h0, hertz_coefficient(lat.R, lat.E), guess, use_guess, 1e-14, 60,
        1e-12)
    np.testing.assert_array_equal(open_chain, ref.open_chain)
    np.testing.assert_array_equal(tied, ref.tied)
    assert open_chain[0] and tied[0].sum() == 2 and 0 < open_chain.sum() < 120
    assert (iterations, converged) == (ref.iterations, ref.converged)
    np.testing.assert_allclose(overlap, ref.overlap, rtol=0, atol=1e-13 * lat.h0)
    np.testing.assert_allclose(wall, ref.wall_force, rtol=0, atol=1e-14 * f0)
    np.testing.assert_allclose(compliance, ref.bond_compliance, rtol=1e-13, atol=0)
    # too few iterations: the last iterate, reported as not converged, as in NumPy
    ref = solve_chains_exact(None, lat.h0, lat.R, lat.E, cumulative=cumulative,
                             max_iterations=2)
    out = kernels.chain_exact(cumulative, lat.h0, hertz_coefficient(lat.R, lat.E), guess,
                              False, 1e-14, 2, 1e-12)
    assert (out[5], out[6]) == (ref.iterations, ref.converged) == (2, False)
    np.testing.assert_allclose(out[0], ref.overlap, rtol=0, atol=1e-13 * lat.h0)


def test_chain_state_is_the_numpy_displacement_and_residual_bit_for_bit():
    lat = make_lattice(10, 0.05)
    rng = np.random.default_rng(SEED)
    h = lat.h0 * rng.uniform(0.8, 1.2, (22, 10))
    h[4, 2] = -0.3 * lat.h0                        # an open contact carries no force
    cumulative = rng.normal(0.0, 1e-2, (22, 10)) * lat.initial_contact_force
    u, residual = kernels.chain_state(h, cumulative, lat.h0, hertz_coefficient(lat.R, lat.E))
    np.testing.assert_array_equal(u, chain_displacement(h, lat.h0))
    ref = np.max(np.abs(chain_force_residual(h, None, lat.R, lat.E, cumulative=cumulative)),
                 axis=1, initial=0.0)
    np.testing.assert_array_equal(residual, ref)


@pytest.mark.parametrize("model", ["paper", "chain_exact"])
@pytest.mark.parametrize("nx, ny", [(8, 8), (9, 6)])
def test_a_solve_with_kernels_is_the_numpy_solve(model, nx, ny):
    """One solve each from the same state (restored from one checkpoint): the same
    published state and summary as the NumPy path, to the rounding the Taylor step's sums
    leave (paper) or the root-finder's tolerance (chain_exact: 1e-14 relative per bond)."""
    lat = make_lattice(nx, 0.005, ny=ny)
    fast = make_solver(model, lat, kernel="numba")
    slow = make_solver(model, lat, kernel="numpy")
    assert fast.kernel == "numba" and slow.kernel == "numpy"
    first = finger_pressure(nx, ny, 2, 3)
    a, b = fast.solve(first), slow.solve(first)
    for name in ("displacement", "overlap_horizontal", "overlap_vertical"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0,
                                   atol=1e-12 * lat.h0)
    slow.restore(fast.checkpoint())                # the same state on both
    second = finger_pressure(nx, ny, 2, 5, 1.3 * P_LIQUID)  # opens contacts: fallbacks
    a, b = fast.solve(second), slow.solve(second)
    for name in ("displacement", "overlap_horizontal", "overlap_vertical"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0,
                                   atol=1e-12 * lat.h0)
    for name in ("open_contacts", "fallbacks", "converged"):
        assert getattr(a, name) == getattr(b, name), name
    assert a.open_contacts > 0
    assert a.max_displacement_over_R == pytest.approx(b.max_displacement_over_R, rel=1e-10,
                                                      abs=1e-12)
    # the residual is a difference of forces of size f(h0): rounding of 1e-12 h0 in the
    # overlaps moves it by about 1.5e-12 f(h0)
    assert a.residual == pytest.approx(b.residual, rel=0, abs=1e-11)


def test_published_state_and_summary_are_the_numpy_ones_bit_for_bit():
    lat = make_lattice(7, 0.05, ny=5)
    fast = make_solver("paper", lat, kernel="numba")
    slow = make_solver("paper", lat, kernel="numpy")
    rng = np.random.default_rng(SEED)
    for solver in (fast, slow):  # the same chains in both: random, an open contact
        for block in range(len(solver._overlap)):
            shape = solver._overlap[block].shape
            solver._overlap[block] = lat.h0 * np.random.default_rng(block).uniform(
                0.5, 1.5, shape)
            solver._overlap[block][0, 1] = -0.2 * lat.h0
            solver._overlap[block][1, 2] = 0.0  # touching, no force: counts as open
            solver._u[block] = np.random.default_rng(10 + block).normal(
                0.0, lat.h0, solver._u[block].shape)
    p = random_pressure(rng, 7, 5)
    fast._publish(p)
    slow._publish(p)
    for name in ("displacement", "overlap_horizontal", "overlap_vertical", "pressure"):
        np.testing.assert_array_equal(getattr(fast.state, name), getattr(slow.state, name))
        assert not getattr(fast.state, name).flags.writeable
    a, b = (s._result(fallbacks=0, converged=True, iterations=1) for s in (fast, slow))
    assert (a.open_contacts, a.max_displacement_over_R, a.converged) == \
        (b.open_contacts, b.max_displacement_over_R, b.converged)
    assert a.open_contacts == 4                   # two per block


def test_a_non_finite_state_is_not_converged_with_kernels():
    lat = make_lattice(6, 0.05)
    solver = make_solver("paper", lat, kernel="numba")
    solver._u[0] = np.full_like(solver._u[0], np.inf)
    solver._publish(np.zeros(lat.pore_shape))
    res = solver._result(fallbacks=0, converged=True, iterations=1)
    assert not res.converged and res.max_displacement_over_R == np.inf


def test_eq7_update_is_the_numpy_rule_bit_for_bit():
    rng = np.random.default_rng(SEED)
    ny, nx = 6, 8
    radius = A * rng.uniform(0.2, 0.6, (ny, nx))
    before = 0.01 * A * rng.uniform(0.5, 1.5, (ny + 1, nx))
    after = before * rng.uniform(0.9, 1.1, (ny + 1, nx))
    after[2, 3] = before[2, 3] + 2.0 * A          # closes that throat: clipped
    v_radius = A * rng.uniform(0.2, 0.6, (ny, nx - 1))
    v_before = 0.01 * A * rng.uniform(0.5, 1.5, (ny, nx + 1))
    v_after = v_before * rng.uniform(0.9, 1.1, (ny, nx + 1))
    ref = updated_throat_radii(radius, v_radius, after, v_after, mode="eq7", a=A, R=A,
                               previous_overlap_horizontal=before,
                               previous_overlap_vertical=v_before, min_radius=1e-9)
    r_v, r_h = radius.copy(), v_radius.copy()
    clipped = kernels.eq7_update(r_v, after[:-1], before[:-1], A, 1e-9) \
        + kernels.eq7_update(r_h, v_after[:, 1:-1], v_before[:, 1:-1], A, 1e-9)
    np.testing.assert_array_equal(r_v, ref.vertical)
    np.testing.assert_array_equal(r_h, ref.horizontal)
    assert clipped == ref.clipped == 1
    # both families in one call, as the coupling makes it
    r_v, r_h = radius.copy(), v_radius.copy()
    assert kernels.eq7_update_throats(r_v, after, before, r_h, v_after, v_before, A,
                                      1e-9) == 1
    np.testing.assert_array_equal(r_v, ref.vertical)
    np.testing.assert_array_equal(r_h, ref.horizontal)


def test_cluster_curvature_kernel_solves_the_same_equation():
    """Random clusters (deficits below zero, inside the bracket, at and past V*; with and
    without a warm start): the kernel's curvatures equal meniscus.cluster_curvature's
    (tested against its volume equation in tests/test_meniscus.py) to 1e-14 relative: the
    same formulas and steps (r**4 from NumPy), but NumPy's and the C library's sin, cos and
    arcsin differ by an ulp, which the last Newton step passes on (5e-16 measured)."""
    rng = np.random.default_rng(SEED)
    checked = 0
    for _ in range(20):
        n, m = 25, 300
        owner = rng.integers(0, n, m)
        radius = A * rng.uniform(0.1, 0.8, m)
        rmax = cluster_max_radius(owner, radius, n)
        v_star = critical_deficit(owner, radius, n, rmax)
        deficit = rng.uniform(-0.1, 1.1, n) * v_star
        deficit[:2] = v_star[:2]                   # exactly critical: C*
        guess = np.where(rng.random(n) < 0.5, rng.uniform(0, 1.2, n) * 2.0 / rmax, 0.0)
        got = kernels.cluster_curvature(deficit, owner, radius, radius ** 4, rmax, guess,
                                        1e-13, 100)
        ref = cluster_curvature(deficit, owner, radius, n, rmax=rmax, guess=guess)
        np.testing.assert_allclose(got, ref, rtol=1e-14, atol=0)
        inside = (deficit > 0) & (deficit < v_star)
        np.testing.assert_array_equal(got[deficit >= v_star], (2.0 / rmax)[deficit >= v_star])
        assert np.all(got[deficit <= 0] == 0.0)
        checked += int(inside.sum())
    assert checked > 300


def test_critical_deficits_kernel_is_the_numpy_rule_bit_for_bit():
    """V*_c of random clusters (single-pore ones, dead ids, the pore-count cap): the same
    numbers as netmodel.clusters.critical_deficits, given NumPy's r**4."""
    from netmodel.clusters import critical_deficits

    rng = np.random.default_rng(SEED)
    for _ in range(20):
        n, m = 40, 500
        owner = rng.integers(0, n, m)
        radius = A * rng.uniform(0.1, 0.8, m)
        n_pores = rng.integers(1, 50, n)
        alive = rng.random(n) < 0.8
        pore_volume = 0.02 * A ** 3                # small: the n V_p cap binds for some
        ref = critical_deficits(owner, radius, n_pores, alive, pore_volume)
        got = kernels.critical_deficits(owner, radius, radius ** 4, n_pores, alive,
                                        pore_volume)
        np.testing.assert_array_equal(got, ref)
        assert np.any(ref[alive & (n_pores > 1)] == (n_pores * pore_volume)[alive & (n_pores > 1)])


def test_auto_uses_the_kernels_from_the_size_where_they_pay(monkeypatch):
    """From KERNEL_MIN_PORES up, auto runs the compiled module where it is built
    (numba's numbers bit for bit, tests/mechanics/test_chain_kernels.py), else numba."""
    from netmodel import compiled

    small = int(np.sqrt(KERNEL_MIN_PORES)) - 1
    assert make_solver("paper", make_lattice(small, 0.05)).kernel == "numpy"
    big = make_lattice(int(np.sqrt(KERNEL_MIN_PORES)), 0.05)
    assert make_solver("paper", big).kernel == ("numba" if compiled.chains is None
                                                else "compiled")
    assert make_solver("paper", big, kernel="numba").kernel == "numba"
    monkeypatch.setattr(compiled, "chains", None)
    assert make_solver("paper", big).kernel == "numba"
    assert make_solver("chain_exact", big, kernel="numpy").kernel == "numpy"
    with pytest.raises(ValueError, match="kernel must be one of"):
        make_solver("paper", big, kernel="fortran")


def test_a_drying_run_with_kernels_invades_as_the_numpy_run(scene_factory):
    """A deformable run whose contacts open (fallbacks): the same invasion sequence and
    the same contact counts as with NumPy, /timing says which ran, and at every event the
    mechanics solve from the same state gives the same state to rounding (checked as in
    test_a_solve_with_kernels_is_the_numpy_solve)."""
    base = dict(nx=20, ny=20, rows=20, seed=3, lam=0.1, mechanics__model="paper",
                grains__eps0=0.005)
    fast_model = DryingModel(scene_factory(mechanics__kernels="numba", **base))
    reference = make_solver("paper", fast_model.coupling.lattice, kernel="numpy")
    solve = fast_model.coupling.solver.solve
    worst = {"overlap": 0.0}

    def compared(pressure):
        reference.restore(fast_model.coupling.solver.checkpoint())
        res = solve(pressure)
        ref = reference.solve(pressure)
        worst["overlap"] = max(worst["overlap"], float(np.max(np.abs(
            res.overlap_horizontal - ref.overlap_horizontal))))
        assert (res.open_contacts, res.fallbacks) == (ref.open_contacts, ref.fallbacks)
        return res

    fast_model.coupling.solver.solve = compared
    fast = fast_model.run()
    slow = DryingModel(scene_factory(mechanics__kernels="numpy", **base)).run()
    assert fast.timing["mechanics_kernels"] == "numba"
    assert slow.timing["mechanics_kernels"] == "numpy"
    np.testing.assert_array_equal(fast.series["invaded_pore"], slow.series["invaded_pore"])
    for name in ("open_contacts", "mechanics_fallbacks", "clipped_throats"):
        np.testing.assert_array_equal(fast.series[name], slow.series[name])
    assert fast.series["open_contacts"].max() > 0 and fast.series["mechanics_fallbacks"].sum() > 0
    assert worst["overlap"] <= 1e-12 * fast_model.coupling.lattice.h0


def test_kept_values_kernel_writes_the_numpy_entries_bit_for_bit(scene_factory):
    """The vapour factor's entries from the kernel and from NumPy at the states of a
    deformable run (the kernel is also checked against the lattice sums at every event,
    tests/test_incremental.py)."""
    model = DryingModel(scene_factory(nx=16, ny=16, rows=16, mechanics__model="paper",
                                      grains__eps0=0.05, mechanics__kernels="numba",
                                      vapour__factorisation="cholmod",
                                      stop__at="saturation", stop__saturation=0.5))
    vapour = model.vapour
    assert vapour.kernels is not None
    seen = {"states": 0}

    class Compare:
        def on_advance(self, *a):
            pass

        def on_record(self, m, record):
            v = m.vapour
            v.psi(np.array([v.n - 1]))  # the factor of this state
            got = v._kept_values(v.base_air, v.base_radius)
            v.kernels, kept = None, v.kernels
            try:
                ref = v._kept_values(v.base_air, v.base_radius)
            finally:
                v.kernels = kept
            np.testing.assert_array_equal(got, ref)
            seen["states"] += 1

    model.observers.append(Compare())
    model.run()
    assert seen["states"] > 50


def test_numpy_kernels_do_not_load_numba_in_a_fresh_process(tmp_path):
    """A rigid run and a small deformable run never import numba (its load time would be
    most of a small run's)."""
    import subprocess
    import sys

    code = ("import sys\n"
            "from netmodel.drying import DryingModel\n"
            "from conftest import small_scene\n"
            "DryingModel(small_scene(nx=8, ny=8, rows=4)).run()\n"
            "DryingModel(small_scene(nx=8, ny=8, rows=4, mechanics__model='paper')).run()\n"
            "print('numba' in sys.modules)\n")
    tests = str(__import__("pathlib").Path(__file__).resolve().parents[1])
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=tests, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


def test_the_kernel_option_is_validated_once_per_scene(scene_factory, monkeypatch):
    """A bad value, or 'numba' where numba cannot be imported, is one scene error; 'auto'
    then falls back to NumPy at any size."""
    import netmodel.mechanics.solvers as solvers
    from netmodel.errors import SceneError

    with pytest.raises(SceneError, match="mechanics.kernels"):
        scene_factory(mechanics__kernels="fortran")
    from netmodel import compiled

    monkeypatch.setattr(solvers, "numba_available", lambda: False)
    with pytest.raises(SceneError, match=r"mechanics.kernels = 'numba' needs numba"):
        scene_factory(mechanics__model="paper", mechanics__kernels="numba")
    monkeypatch.setattr(compiled, "chains", None)  # nor the compiled module
    big = make_lattice(int(np.sqrt(KERNEL_MIN_PORES)), 0.05)
    assert make_solver("paper", big).kernel == "numpy"


def test_cube_root_from_a_start_is_np_cbrt_to_rounding_or_np_cbrt_itself():
    """The chain solve's cube roots: from starts up to 1e-2 off, two Halley steps land
    within 4 ulp of np.cbrt (the error left, (2/3) e^3 per step, is below 1e-18 once a
    correction is within 1e-6, so what remains is the rounding of the step's few
    operations, about 3 ulp); from starts 3e-2 off, two steps leave ~2e-5 and the kernel
    falls back to np.cbrt exactly as numba computes it; no start (<= 0) is that np.cbrt.

    numba's np.cbrt is the C library's cbrt (math.cbrt); NumPy's is the same function
    except where NumPy dispatches its own SIMD cube root (AVX-512 machines, this one
    included), which differs from it by 1-3 ulp in about half the cases: the fallback is
    compared with numba's own np.cbrt."""
    from numba import njit

    cube_root = kernels._cube_root

    @njit(cache=False)
    def roots(y, start):
        out = np.empty(y.size)
        for k in range(y.size):
            out[k] = cube_root(y[k], start[k])
        return out

    @njit(cache=False)
    def library_roots(y):
        out = np.empty(y.size)
        for k in range(y.size):
            out[k] = np.cbrt(y[k])
        return out

    rng = np.random.default_rng(SEED)
    y = 10.0 ** rng.uniform(-30.0, 5.0, 200_000)
    exact = np.cbrt(y)
    for off in (1e-9, 1e-4, 1e-2):
        start = exact * (1.0 + off * rng.uniform(-1.0, 1.0, y.size))
        assert np.max(np.abs(roots(y, start) - exact) / np.spacing(exact)) <= 4.0
    far = exact * (1.0 + 3e-2 * rng.choice([-1.0, 1.0], y.size))
    fallback = library_roots(y)
    np.testing.assert_array_equal(roots(y, far), fallback)
    np.testing.assert_array_equal(roots(y, np.zeros(y.size)), fallback)
