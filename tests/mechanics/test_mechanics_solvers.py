"""The common solver interface, the finger-tip sign, and open contacts (spec §4)."""

import numpy as np
import pytest

from mech_helpers import A, P_LIQUID, R, finger_pressure, make_lattice
from netmodel.mechanics import (MODELS, MechanicsResult, make_solver, update_throat_radii,
                                updated_throat_radii)


def test_make_solver_builds_each_model_and_rejects_bad_requests():
    lat = make_lattice(4, 0.05)
    assert set(MODELS) == {"paper", "chain_exact", "newton_2d"}
    for model in MODELS:
        assert make_solver(model, lat).model == model
    with pytest.raises(ValueError, match="rigid"):
        make_solver("rigid", lat)                        # the drying code builds nothing
    with pytest.raises(ValueError, match="substeps"):
        make_solver("chain_exact", lat, substeps=2)     # "paper" only
    with pytest.raises(ValueError, match="substeps"):
        make_solver("paper", lat, substeps=0)
    with pytest.raises(ValueError, match="tolerance"):
        make_solver("newton_2d", lat, tolerance=-1.0)
    with pytest.raises(ValueError, match="stability"):
        make_solver("newton_2d", lat, stability="guess")


@pytest.mark.parametrize("model", sorted(MODELS))
def test_initial_state_is_the_prestressed_lattice(model):
    lat = make_lattice(5, 0.05, ny=4)
    state = make_solver(model, lat).state
    assert state.displacement.shape == (5, 6, 2) and np.all(state.displacement == 0.0)
    assert state.overlap_horizontal.shape == (5, 5) and np.all(state.overlap_horizontal == lat.h0)
    assert state.overlap_vertical.shape == (4, 6) and np.all(state.overlap_vertical == lat.h0)
    assert state.pressure.shape == (4, 5) and np.all(state.pressure == 0.0)


@pytest.mark.parametrize("model", sorted(MODELS))
def test_results_are_snapshots(model):
    lat = make_lattice(6, 0.05)
    solver = make_solver(model, lat)
    first = solver.solve(finger_pressure(6, 6, 2, 1))
    kept = first.overlap_horizontal.copy()
    solver.solve(finger_pressure(6, 6, 2, 3))
    # a later solve does not change an earlier result
    assert np.array_equal(first.overlap_horizontal, kept)
    assert isinstance(first, MechanicsResult)
    # result arrays are read-only views or private copies of the state
    for name in ("displacement", "overlap_horizontal", "overlap_vertical"):
        array = getattr(first, name)
        if array.flags.writeable:
            assert not np.shares_memory(array, getattr(solver.state, name))
        else:
            with pytest.raises(ValueError):
                array[0, 0] = 1.0


@pytest.mark.parametrize("model", sorted(MODELS))
def test_the_throat_ahead_of_a_finger_tip_opens(model):
    # spec §4 and paper Fig. 3: the particles at a finger tip are pulled apart. Air pores
    # (i0, 0..k), liquid elsewhere at -gamma 2 / r_bar: vertical throat (i0, k+1), which
    # crosses horizontal contact [J = k+1, I = i0], must widen. 8 x 8 at eps0 = 0.05 is a
    # stable lattice, so newton_2d answers the same physical question.
    n, i0, k = 8, 3, 2
    lat = make_lattice(n, 0.05)
    result = make_solver(model, lat).solve(finger_pressure(n, n, i0, k))
    assert result.converged and result.stable
    assert result.overlap_horizontal[k + 1, i0] < lat.h0
    radius_v = np.full((n, n), 0.4 * A)
    radius_h = np.full((n, n - 1), 0.4 * A)
    for mode in ("eq7", "exact"):
        update = updated_throat_radii(
            radius_v, radius_h, result.overlap_horizontal, result.overlap_vertical,
            mode=mode, a=A, R=R, previous_overlap_horizontal=np.full((n + 1, n), lat.h0),
            previous_overlap_vertical=np.full((n, n + 1), lat.h0),
            initial_radius_vertical=radius_v, initial_radius_horizontal=radius_h,
            initial_overlap=lat.h0)
        assert update.vertical[k + 1, i0] > 0.4 * A
        # and it is the widest of all vertical throats from the tip down (the throats
        # inside the finger widen too: its side walls are pulled apart)
        ahead = update.vertical[k + 1:]
        assert np.argmax(ahead) == np.ravel_multi_index((0, i0), ahead.shape)


@pytest.mark.parametrize("model", ["paper", "chain_exact", "newton_2d"])
def test_no_nan_with_open_contacts_at_eps0_0005(model):
    # spec §4: at eps0 <= 0.01 capillary forces exceed the pre-load, contacts open. A
    # growing finger at eps0 = 0.005 must give finite answers in every model; the chain
    # models must open contacts and solve them exactly (residual at rounding level),
    # "paper" by handing the opened chains to the exact solver.
    n = 10
    lat = make_lattice(n, 0.005)
    solver = make_solver(model, lat)
    radius_v = np.full((n, n), 0.4 * A)
    radius_h = np.full((n, n - 1), 0.4 * A)
    previous = (solver.state.overlap_horizontal, solver.state.overlap_vertical)
    for depth in range(5):
        result = solver.solve(finger_pressure(n, n, 4, depth, 1.05 ** depth * P_LIQUID))
        for array in (result.displacement, result.overlap_horizontal, result.overlap_vertical):
            assert np.all(np.isfinite(array))
        assert np.isfinite(result.residual) and np.isfinite(result.max_displacement_over_R)
        update_throat_radii(radius_v, radius_h, result.overlap_horizontal,
                            result.overlap_vertical, mode="eq7", a=A, R=R,
                            previous_overlap_horizontal=previous[0],
                            previous_overlap_vertical=previous[1])
        previous = (result.overlap_horizontal, result.overlap_vertical)
        assert np.all(np.isfinite(radius_v)) and np.all(radius_v > 0)
        assert result.open_contacts > 0
        if model != "newton_2d":
            assert result.converged
            # f(h0) at eps0 = 0.005 is ~1e-7 N; the exact chains balance to ~1e-15 of it
            assert result.residual < 1e-12
        if model == "paper":
            assert result.fallbacks > 0
    assert radius_v[5, 4] > 0.4 * A                      # ahead of the tip at depth 4


def test_paper_and_chain_exact_agree_when_the_load_steps_are_small():
    # many small Taylor steps converge to the exact chain answer (first order)
    n = 6
    lat = make_lattice(n, 0.05)
    target = finger_pressure(n, n, 2, 2)
    exact = make_solver("chain_exact", lat).solve(target)
    gaps = []
    for substeps in (1, 8):
        paper = make_solver("paper", lat, substeps=substeps).solve(target)
        gaps.append(np.max(np.abs(paper.overlap_horizontal - exact.overlap_horizontal)))
    assert gaps[1] < gaps[0] / 4


@pytest.mark.parametrize("model", ["paper", "chain_exact"])
@pytest.mark.parametrize("kernel", ["numpy", "numba", "compiled"])
def test_a_pressure_that_is_not_finite_is_refused_and_leaves_the_state(model, kernel):
    """Every kernel set refuses a pressure field with a nan or an inf (the NumPy path in
    Lattice.validate_pressure, the compiled one in its chain_loads pass, numba's with
    NumPy's check after its loads): the same ValueError, before the state changes."""
    from netmodel import compiled
    from netmodel.mechanics.solvers import numba_available

    if kernel == "compiled" and compiled.chains is None:
        pytest.skip("netmodel._chains is not built")
    if kernel == "numba" and not numba_available():
        pytest.skip("numba is not installed")
    lat = make_lattice(6, 0.05, ny=5)
    solver = make_solver(model, lat, kernel=kernel)
    p = finger_pressure(6, 5, 2, 1)
    solver.solve(p)
    before = solver.state
    for bad in (np.nan, np.inf, -np.inf):
        q = p.copy()
        q[3, 2] = bad
        with pytest.raises(ValueError, match="^pore pressure must be finite everywhere$"):
            solver.solve(q)
        assert solver.state is before
    assert solver.solve(1.5 * p).converged
