"""The event loop: volume balance, a 1 x N column by hand, determinism, lambda = 0."""

import math

import numpy as np
import pytest

from netmodel.drying import DryingModel

from conftest import small_scene


def integrated_rate(series):
    """int_0^t e~ dt~ at every row; e~ is piecewise constant between events."""
    t, e = series["time_nd"], series["rate_nd"]
    return np.concatenate([[0.0], np.cumsum(e[:-1] * np.diff(t))])


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_volume_balance(seed):
    # 1 - S(t~) = int e~ dt~ holds exactly (liquid volume changes only by evaporation);
    # 1e-10 relative leaves room for rounding over ~10^3 events of ~1e-16 each.
    scene = small_scene(nx=24, ny=24, rows=24, seed=seed, lam=0.3, stop__at="saturation",
                        stop__saturation=0.0)
    res = DryingModel(scene).run()
    s = res.series
    lost = 1 - s["saturation"][1:]
    np.testing.assert_allclose(integrated_rate(s)[1:], lost, rtol=1e-10)
    assert res.stop_reason == "dry"
    assert abs(s["saturation"][-1]) < 1e-12
    assert np.all((s["saturation"] >= -1e-12) & (s["saturation"] <= 1))
    # every pore is emptied exactly once
    assert sorted(s["invaded_pore"][1:]) == list(range(24 * 24))


def test_column_against_hand_derivation():
    """1 x N column: the cluster is the liquid below the front; its only meniscus is the
    throat above the front pore. Event k needs V*_k - D_k at the rate 1 / R_k with
    R_k = a / (c pi r_k^2) + sum_{j<k} 2a / (c pi r_j^2) + R_BL, and leaves the deficit
    D_{k+1} = V*_k - V_p (redistribution). V*_k is the hemisphere (2/3) pi r_k^3 while
    two or more pores are left, and V_p for the last pore."""
    n, rows = 7, 5
    scene = small_scene(nx=1, ny=n, rows=rows, lam=0.5, seed=4)
    model = DryingModel(scene)
    res = model.run()
    a = scene["network"]["lattice_spacing"] / 2
    c = scene["fluid"]["saturated_vapour_density"] * scene["fluid"]["vapour_diffusivity"]
    rho_l = scene["fluid"]["liquid_density"]
    r = model.throat_radius_initial_vertical[:, 0]
    v_p = (8 - 4 * math.pi / 3) * a**3
    # BL: rows-1 cell links of length 2a and a half-cell link of length a, area 4a^2
    r_bl = ((rows - 1) * 2 * a + a) / (c * 4 * a * a)
    delta = rows * 2 * a
    e0 = c / rho_l / delta
    t0 = (1 - math.pi / 6) * n * 2 * a / e0
    t, deficit, evaporated = 0.0, 0.0, 0.0
    times, sats, rates = [0.0], [1.0], []
    for k in range(n):
        resistance = a / (c * math.pi * r[k] ** 2) + sum(
            2 * a / (c * math.pi * r[j] ** 2) for j in range(k)) + r_bl
        q = 1 / resistance / rho_l
        rates.append(q / (4 * a * a) / e0)
        v_star = v_p if n - k == 1 else 2 / 3 * math.pi * r[k] ** 3
        tau = (v_star - deficit) / q
        t += tau
        evaporated += q * tau
        deficit = v_star - v_p
        times.append(t / t0)
        sats.append(1 - evaporated / (n * v_p))
    rates.append(0.0)  # nothing left to evaporate
    s = res.series
    assert list(s["invaded_pore"]) == [-1] + list(range(n))
    # same closed-form arithmetic in a different order: rounding only
    np.testing.assert_allclose(s["time_nd"], times, rtol=1e-12)
    np.testing.assert_allclose(s["saturation"], sats, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(s["rate_nd"], rates, rtol=1e-12)
    assert res.breakthrough["saturation"] == pytest.approx(0.0, abs=1e-15)


def test_row_medium_single_row():
    # N x 1: every pore touches the BL; all pores must eventually empty, S stays in [0, 1]
    scene = small_scene(nx=9, ny=1, rows=3, lam=0.5, seed=2)
    res = DryingModel(scene).run()
    s = res.series
    assert res.breakthrough is not None  # the top row is the bottom row
    assert s["invaded_pore"][1] == int(np.argmax(DryingModel(scene).throat_radius_initial_vertical[0]))
    np.testing.assert_allclose(integrated_rate(s)[1:], 1 - s["saturation"][1:], rtol=1e-10)


def test_deterministic():
    scene = small_scene(nx=30, ny=30, rows=30, seed=7)
    a, b = DryingModel(scene).run(), DryingModel(scene).run()
    for name in a.series:
        np.testing.assert_array_equal(a.series[name], b.series[name])
    assert a.breakthrough == b.breakthrough
    for sa, sb in zip(a.snapshots, b.snapshots):
        np.testing.assert_array_equal(sa.liquid, sb.liquid)
        np.testing.assert_array_equal(sa.pressure, sb.pressure)


def test_results_do_not_depend_on_the_blas_thread_count():
    """The engine runs BLAS on one thread (netmodel.drying.one_blas_thread), so a run gives
    the same numbers under any outer thread limit, e.g. a machine's core count or
    OPENBLAS_NUM_THREADS. The scene is one where the low-rank update's dense solves round
    differently with 2 OpenBLAS threads than with 1 (`paper`, radius_tolerance 3e-3,
    30 x 30: the time series 4e-11 apart without the pin)."""
    threadpoolctl = pytest.importorskip("threadpoolctl")
    blas = [lib for lib in threadpoolctl.threadpool_info() if lib["user_api"] == "blas"]
    if max((lib["num_threads"] for lib in blas), default=1) < 2:
        pytest.skip("BLAS runs one thread on this machine: nothing to compare")
    scene = small_scene(nx=30, ny=30, rows=30, mechanics__model="paper",
                        vapour__radius_tolerance=3e-3)
    runs = []
    for threads in (1, 2):
        with threadpoolctl.threadpool_limits(limits=threads, user_api="blas"):
            runs.append(DryingModel(scene).run())
    a, b = runs
    for name in a.series:
        np.testing.assert_array_equal(a.series[name], b.series[name])
    np.testing.assert_array_equal(a.mechanics["displacement"], b.mechanics["displacement"])
    np.testing.assert_array_equal(a.network["throat_radius_vertical"],
                                  b.network["throat_radius_vertical"])


def test_lambda_zero_tie_break():
    """All radii equal: the documented tie-break picks the throat nearest the open face,
    then the leftmost, so the first pore emptied is (0, 0) and the run is reproducible."""
    scene = small_scene(nx=12, ny=12, rows=12, lam=0.0, stop__at="saturation",
                        stop__saturation=0.0)
    model = DryingModel(scene)
    assert np.all(model.throat_radius_initial_vertical == scene["network"]["mean_throat_radius"])
    res = model.run()
    s = res.series
    assert s["invaded_pore"][1] == 0
    assert sorted(s["invaded_pore"][1:]) == list(range(144))
    np.testing.assert_allclose(integrated_rate(s)[1:], 1 - s["saturation"][1:], rtol=1e-10)
    again = DryingModel(scene).run()
    np.testing.assert_array_equal(s["invaded_pore"], again.series["invaded_pore"])


def test_snapshots_at_requested_saturations():
    scene = small_scene(nx=20, ny=20, rows=20, output__snapshots="[0.9, 0.75]")
    res = DryingModel(scene).run()
    kinds = [(sn.kind, sn.saturation) for sn in res.snapshots]
    assert kinds[:2] == [("saturation", 0.9), ("saturation", 0.75)]
    assert kinds[-1][0] == "breakthrough"
    inv = res.series["invaded_pore"]
    t = res.series["time_nd"]
    for sn in res.snapshots:
        # the pattern in force at the snapshot time is the one left by every event up to
        # that time, rebuilt here from the event series alone
        k = np.searchsorted(t, sn.time_nd, side="right") - 1
        expect = np.ones(400, bool)
        expect[inv[1:k + 1]] = False
        np.testing.assert_array_equal(sn.liquid.ravel(), expect)
        assert np.all(sn.pressure[~sn.liquid] == 0) and np.all(sn.pressure[sn.liquid] <= 0)
        assert sn.front_depth.shape == (20,) and np.all(sn.front_depth >= -1)
    # snapshot times are interpolated inside their event interval
    t = res.series["time_nd"]
    assert t[0] < res.snapshots[0].time_nd < res.snapshots[1].time_nd <= t[-1]


def test_front_depth_is_the_deepest_air_connected_to_the_face():
    """front_depth against a labelling of the air (4-connected components that touch the
    top row), on random patterns whose air is partly cut off from the face, and on a hand
    case: a column whose only air is an enclosed pocket has no front (-1)."""
    from scipy import ndimage

    from netmodel.drying import front_depth

    rng = np.random.default_rng(3)
    for _ in range(40):
        liquid = rng.random((rng.integers(1, 12), rng.integers(1, 12))) < rng.uniform(0.2, 0.8)
        air = ~liquid
        lab, _ = ndimage.label(air)
        connected = np.isin(lab, np.unique(lab[0][air[0]])) & air
        ref = np.where(connected, np.arange(liquid.shape[0])[:, None], -1).max(axis=0)
        np.testing.assert_array_equal(front_depth(liquid), ref)
    pocket = np.ones((4, 3), dtype=bool)
    pocket[0, 0] = pocket[1, 0] = False  # air reaching down from the face in column 0
    pocket[2, 2] = False  # an enclosed air pore in column 2
    np.testing.assert_array_equal(front_depth(pocket), [1, -1, -1])
