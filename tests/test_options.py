"""The paper's open choices as named scene options: each reaches the model and has the
effect its definition implies (checked against a scaling law, not a stored number)."""

import math

import numpy as np
import pytest

import netmodel
from netmodel.drying import DryingModel

from conftest import small_scene


@pytest.mark.parametrize("model", ["paper", "chain_exact"])
def test_pressure_area_factor_scales_the_load(tmp_path, model):
    """A_p = factor R^2: the corner loads are factor times those of A_p = R^2, so a small
    load (linear response: 'paper' is one Taylor step, 'chain_exact' is linear to
    O(load^2)) moves the grains factor times as far."""
    rng = np.random.default_rng(3)
    pressure = -1e3 * rng.random((6, 6))  # Pa, far below the contact pre-load scale
    path = tmp_path / "p.npy"
    np.save(path, pressure)
    out = {}
    for factor in (1.0, math.pi):
        r = netmodel.run(None, network__nx=6, network__ny=6, boundary_layer__rows=3,
                         mechanics__model=model, run__mode="mechanics",
                         run__pressure_file=str(path), grains__pressure_area_factor=factor)
        out[factor] = np.asarray(r.mechanics["displacement"])
    ratio = np.max(np.abs(out[math.pi])) / np.max(np.abs(out[1.0]))
    rtol = 1e-12 if model == "paper" else 1e-4  # chain_exact: the O(load) nonlinearity
    assert ratio == pytest.approx(math.pi, rel=rtol, abs=0)


def test_pressure_area_factor_reaches_the_coupled_lattice():
    scene = small_scene(nx=5, ny=5, rows=3, mechanics__model="paper",
                        grains__pressure_area_factor=1.5)
    model = DryingModel(scene)
    R = scene["grains"]["radius"]
    assert model.coupling.lattice.pressure_area / (R * R) == pytest.approx(1.5, rel=1e-15, abs=0)


def test_pore_volume_sets_the_time_to_empty_a_pore():
    """One pore: its evaporation rate does not depend on V_p (the vapour field sees only
    the throats), so the time to empty it is V_p / Q: doubling V_p doubles it."""
    default = DryingModel(small_scene(nx=1, ny=1, rows=4))
    vp = default.network.pore_volume
    assert vp / (1e-6) ** 3 == pytest.approx(8 - 4 * math.pi / 3, rel=1e-14, abs=0)
    times = {}
    for volume in (0.0, 2 * vp):
        model = DryingModel(small_scene(nx=1, ny=1, rows=4, network__pore_volume=volume))
        model.run()
        times[volume] = model.state.time
    assert times[2 * vp] / times[0.0] == pytest.approx(2.0, rel=1e-13, abs=0)


def _one_particle_chains_run(tmp_path, **sets):
    """2 x 1 pores, eps0 0.05: one pore's pressure pulls the middle particle of both x-chains
    (rows J = 0, 1) with F_x = -0.9 f(h0); no y-chain has an interior particle."""
    from netmodel.mechanics import hertz_force
    a = R = 1e-6
    h0 = 0.05 * 2 * a
    load = -0.9 * float(hertz_force(h0, R, 1e8))                  # N
    pressure = np.array([[load * np.sqrt(2) / R ** 2, 0.0]])     # Pa: F_x = p R^2 / sqrt 2
    path = tmp_path / "p.npy"
    np.save(path, pressure)
    return netmodel.run(None, network__nx=2, network__ny=1, boundary_layer__rows=1,
                        grains__eps0=0.05, mechanics__model="paper", run__mode="mechanics",
                        run__pressure_file=str(path), **sets)


@pytest.mark.parametrize("linear_range, fallbacks", [(None, 2), (0.29, 2), (0.31, 0), (1.0, 0)])
def test_linear_range_decides_which_chains_leave_the_taylor_step(tmp_path, linear_range,
                                                                  fallbacks):
    """mechanics.linear_range reaches the 'paper' solver. The Taylor trial step of a
    two-bond chain under F is du = F / (2 K(h0)), so |dh| / h0 = |F| / (2 K h0) = 0.9 / 3 =
    0.3 exactly (K h = 1.5 f for Hertz): a range at or below 0.3 (the default 0.25, 0.29)
    hands both x-chains to the exact solver, one above it (0.31, 1) keeps the Taylor step."""
    sets = {} if linear_range is None else {"mechanics__linear_range": linear_range}
    result = _one_particle_chains_run(tmp_path, **sets)
    assert result.mechanics_flags["fallbacks"] == fallbacks
    assert result.mechanics_flags["open_contacts"] == 0


def test_linear_range_reaches_the_coupled_solver():
    scene = small_scene(nx=5, ny=5, rows=3, mechanics__model="paper",
                        mechanics__linear_range=0.5)
    assert DryingModel(scene).coupling.solver.linear_range == 0.5


@pytest.mark.parametrize("value", [0.0, -0.1, 1.5])
def test_linear_range_outside_its_range_is_a_scene_error(value):
    from netmodel.errors import SceneError
    with pytest.raises(SceneError, match=r"mechanics.linear_range .* allowed: 0 < linear_range <= 1"):
        small_scene(nx=5, ny=5, rows=3, mechanics__model="paper",
                    mechanics__linear_range=value)


# ------------------------------------------- mechanics.coupling = "quasi_static" (§2.1 v)
# Hand derivations use the model's equations directly (spec §3-4), not the code:
#   Hertz f(h) = (4/3) sqrt(R/2) E h^1.5; a pore at pressure p pulls each corner particle
#   with |p| A_p / sqrt(2) per axis (A_p = R^2); Eq. 7 dr = -dh (1 - eps) / (2 sqrt(1 +
#   (1 - eps)^2)) at eps = h0 / 2a; Young-Laplace p = -gamma C; Eq. 3 meniscus volumes.
A = R_GRAIN = 1e-6          # m, half lattice spacing and grain radius (paper defaults)
E_GRAIN, GAMMA, EPS0 = 1e8, 0.07, 0.05
H0 = EPS0 * 2 * A
V_P = (8 - 4 * math.pi / 3) * A ** 3


def hertz(h):
    return (4 / 3) * math.sqrt(R_GRAIN / 2) * E_GRAIN * max(h, 0.0) ** 1.5


def hertz_overlap(f):
    return (f / ((4 / 3) * math.sqrt(R_GRAIN / 2) * E_GRAIN)) ** (2 / 3) if f > 0 else 0.0


def eq7(dh):
    return -dh * (1 - EPS0) / (2 * math.sqrt(1 + (1 - EPS0) ** 2))


def cap(C, r):
    """Eq. 3 in its textbook form (pi/3)(2/C)^3 (1-s)^2 (2+s)."""
    s = math.sqrt(max(0.0, 1 - (C * r / 2) ** 2))
    return math.pi / 3 * (2 / C) ** 3 * (1 - s) ** 2 * (2 + s)


def corner_force(C):
    """N: the load on a particle with one liquid pore (curvature C) on one side only."""
    return GAMMA * C * R_GRAIN ** 2 / math.sqrt(2)


def two_bond_shift(F, model):
    """u (m) of the free middle particle of a 2-bond chain with fixed ends under F:
    chain_exact: f(h0 + u) - f(h0 - u) = F; paper: one Taylor step from h0,
    u = F / (2 K(h0)), K = 2 E sqrt(h R / 2) (Eq. 6)."""
    from scipy.optimize import brentq
    if model == "paper":
        return F / (2 * 2 * E_GRAIN * math.sqrt(H0 * R_GRAIN / 2))
    return brentq(lambda u: hertz(H0 + u) - hertz(H0 - u) - F, 0.0, H0, xtol=1e-30,
                  rtol=1e-15)


def hand_set_model(scene, r_v, r_h):
    """A model of ``scene`` whose initial throat radii are r_v (ny, nx), r_h (ny, nx-1)."""
    model = DryingModel(scene)
    for arr, value in ((model.state.throat_radius_vertical, r_v),
                       (model.state.throat_radius_horizontal, r_h),
                       (model.throat_radius_initial_vertical, r_v),
                       (model.throat_radius_initial_horizontal, r_h)):
        arr[...] = value
    model.sync()
    return model


#: relative accuracy of the quasi-static solve: QUASI_STATIC_TIME_RTOL and _CURVATURE_RTOL
#: are 1e-10; 1e-8 leaves a factor 100 for their propagation into volumes and times
QS_RTOL = 1e-8

# 2 x 2: top throats 0.45 (pore (0,0), invades first) and 0.41 um (pore (1,0)); the throat
# from (0,0) down to (0,1) 0.409 um, from (0,0) right to (1,0) 0.40 um; internal 0.35 um
R_V_2X2 = np.array([[0.45e-6, 0.41e-6], [0.409e-6, 0.35e-6]])
R_H_2X2 = np.array([[0.40e-6], [0.35e-6]])


def run_2x2(coupling, model="chain_exact"):
    scene = small_scene(nx=2, ny=2, rows=4, lam=0.0, mechanics__model=model,
                        grains__eps0=EPS0, mechanics__coupling=coupling)
    return hand_set_model(scene, R_V_2X2, R_H_2X2).run()


@pytest.mark.parametrize("model", ["chain_exact", "paper"])
def test_quasi_static_2x2_invades_the_throat_deformation_opened(model):
    """2 x 2 by hand. Event 1: all four pores share one pressure, every particle's loads
    cancel, so both couplings empty (0,0) at V*_1 = hemisphere(0.45) + dV(2/0.45; 0.41).
    Its deficit V*_1 - V_p < 0 leaves the cluster flat (C = 0): after_event's grains see no
    load and event 2 takes the largest throat as drawn, the top throat of (1,0) (pore 1).
    quasi_static: at curvature C the 3-pore cluster pulls particle (1,0) right and the
    centre particle right and down, each with F = gamma C R^2 / sqrt 2 on a 2-bond chain:
    the top throat of (1,0) narrows by delta(C) = |Eq. 7 (u)|, the throats (0,0)-(0,1) and
    (0,0)-(1,0) widen by delta(C). The fixed point C = 2 / (0.409 um + delta(C)) is
    reached first by (0,0)-(0,1): pore (0,1) (flat index 2), a bottom pore: breakthrough.
    Both runs evaporate at the same rate Q_2 between events 1 and 2, so the time ratio
    (t_2 - t_1)_qs / (t_2 - t_1)_ae = (V*_qs - d_1) / (V*_ae - d_1) needs no vapour solve."""
    ae, qs = run_2x2("after_event", model).series, run_2x2("quasi_static", model).series
    C = 2 / 0.409e-6
    for _ in range(100):  # contraction ~3e-3 per step: converged to rounding
        C = 2 / (0.409e-6 + abs(eq7(two_bond_shift(corner_force(C), model))))
    d = abs(eq7(two_bond_shift(corner_force(C), model)))
    v1 = cap(2 / 0.45e-6, 0.45e-6) + cap(2 / 0.45e-6, 0.41e-6)
    d1 = v1 - V_P
    c_ae = 2 / 0.41e-6
    v2_ae = cap(c_ae, 0.41e-6) + cap(c_ae, 0.409e-6) + cap(c_ae, 0.40e-6)
    v2_qs = cap(C, 0.409e-6 + d) + cap(C, 0.41e-6 - d) + cap(C, 0.40e-6 + d)
    assert list(ae["invaded_pore"][:3]) == [-1, 0, 1]
    assert list(qs["invaded_pore"]) == [-1, 0, 2]          # stopped: breakthrough
    # event 1 and the rates after it: no load, no deformation (rounding only)
    np.testing.assert_allclose(qs["time_nd"][1], ae["time_nd"][1], rtol=1e-14)
    np.testing.assert_allclose(qs["rate_nd"][1], ae["rate_nd"][1], rtol=1e-14)
    np.testing.assert_allclose(ae["saturation"][1], 1 - v1 / (4 * V_P), rtol=1e-13)
    # event 2: volumes by hand (after_event: closed-form arithmetic, rounding only)
    np.testing.assert_allclose(ae["saturation"][2], 1 - (v1 + v2_ae - d1) / (4 * V_P),
                               rtol=1e-13)
    np.testing.assert_allclose(qs["saturation"][2], 1 - (v1 + v2_qs - d1) / (4 * V_P),
                               rtol=QS_RTOL)
    ratio = (qs["time_nd"][2] - qs["time_nd"][1]) / (ae["time_nd"][2] - ae["time_nd"][1])
    assert ratio == pytest.approx((v2_qs - d1) / (v2_ae - d1), rel=QS_RTOL, abs=0)
    # the effect is far above the tolerance: the deficit at invasion moved by ~1e-3
    assert abs(v2_qs / v2_ae - 1) > 1e4 * QS_RTOL


def test_quasi_static_one_row_invades_at_the_curvature_of_the_narrowed_throat():
    """1 x 3 row, run dry. Top throats 0.45, 0.41, 0.38 um; throats between the pores
    0.30, 0.30 um. Event 1 empties pore 0 (no load before it, as in the 2 x 2 case).
    Cluster {1, 2} at curvature C pulls particle (1, 0) of the top x-chain (3 bonds, fixed
    ends) right with F; particle (2, 0) is unloaded. Exact Hertz: the two bonds right of
    the load carry f_1, the left one f_1 - F, and the chain keeps its length:
    h(f_1 - F) + 2 h(f_1) = 3 h0. The top throats of pores 1 and 2 narrow by
    delta = |Eq. 7 (h(f_1) - h0)|; the throats between pores cross wall-to-wall chains and
    do not move. Pore 1 is invaded at C = 2 / (0.41 um - delta(C)), a higher curvature,
    and at the deficit hemisphere(0.41 - delta) + dV(C; 0.38 - delta) + dV(C; 0.30): the
    narrowed throats hold less, so the same pore goes earlier."""
    from scipy.optimize import brentq
    r_v = np.array([[0.45e-6, 0.41e-6, 0.38e-6]])
    r_h = np.array([[0.30e-6, 0.30e-6]])
    runs, results = {}, {}
    for coupling in ("after_event", "quasi_static"):
        scene = small_scene(nx=3, ny=1, rows=4, lam=0.0, mechanics__model="chain_exact",
                            grains__eps0=EPS0, mechanics__coupling=coupling,
                            stop__at="saturation", stop__saturation=0.0)
        results[coupling] = hand_set_model(scene, r_v, r_h).run()
        runs[coupling] = results[coupling].series

    def delta(C):
        F = corner_force(C)
        f1 = brentq(lambda f: hertz_overlap(f - F) + 2 * hertz_overlap(f) - 3 * H0,
                    F, F + 10 * hertz(H0), xtol=1e-30, rtol=1e-15)
        return abs(eq7(hertz_overlap(f1) - H0))

    C = 2 / 0.41e-6
    for _ in range(100):
        C = 2 / (0.41e-6 - delta(C))
    d = delta(C)
    v1 = cap(2 / 0.45e-6, 0.45e-6) + cap(2 / 0.45e-6, 0.41e-6) + cap(2 / 0.45e-6, 0.38e-6)
    d1 = v1 - V_P
    v2_ae = cap(2 / 0.41e-6, 0.41e-6) + cap(2 / 0.41e-6, 0.38e-6) + cap(2 / 0.41e-6, 0.30e-6)
    v2_qs = cap(C, 0.41e-6 - d) + cap(C, 0.38e-6 - d) + cap(C, 0.30e-6)
    ae, qs = runs["after_event"], runs["quasi_static"]
    assert list(ae["invaded_pore"]) == list(qs["invaded_pore"]) == [-1, 0, 1, 2]
    np.testing.assert_allclose(qs["saturation"][2], 1 - (v1 + v2_qs - d1) / (3 * V_P),
                               rtol=QS_RTOL)
    ratio = (qs["time_nd"][2] - qs["time_nd"][1]) / (ae["time_nd"][2] - ae["time_nd"][1])
    assert ratio == pytest.approx((v2_qs - d1) / (v2_ae - d1), rel=QS_RTOL, abs=0)
    assert C > 2 / 0.41e-6 * (1 + 1e4 * QS_RTOL)  # the throat narrowed: higher suction
    assert ratio < 1 - 1e4 * QS_RTOL  # ... reached with less evaporated: earlier
    # Dry at the end: no load, the chains are back at h0 and the radii where they started,
    # up to Eq. 7's second-order error along the closed path of overlaps: per step
    # |d2 r_geo / dh2| dh^2 / 2 = 0.048 dh^2 / a <= 6.2e-13 m for |dh| <= 3.6e-9 m (the
    # left bond's 2 h(f_1) shift here), at most 4 steps with motion: 2.5e-12 m, so 5e-12.
    # (The grain state committed before an invasion must be the one the next increment
    # starts from: an increment counted twice would leave ~delta ~ 6e-10 m.)
    final = results["quasi_static"]
    np.testing.assert_allclose(final.mechanics["overlap_horizontal"], H0, rtol=1e-12)
    assert np.max(np.abs(final.network["throat_radius_vertical"] - r_v)) <= 5e-12


def test_quasi_static_equals_after_event_without_deformation(tmp_path):
    """Rigid: no mechanics is built, the option changes nothing (every dataset and
    attribute bit for bit, except the scene text that names it). One column, deformable:
    every throat crosses a chain between two walls, so no radius moves and the event
    sequence is bit for bit that of after_event."""
    from netmodel.results import comparable_items, write_result
    items = {}
    for coupling in ("after_event", "quasi_static"):
        scene = small_scene(nx=12, ny=12, rows=6, mechanics__coupling=coupling)
        items[coupling] = comparable_items(write_result(tmp_path / f"{coupling}.h5",
                                                        DryingModel(scene).run()))
    for item in (items["after_event"], items["quasi_static"]):
        item.pop("/@scene")
    assert items["after_event"] == items["quasi_static"]
    for model in ("paper", "chain_exact"):
        runs = [DryingModel(small_scene(nx=1, ny=8, rows=4, lam=0.3, grains__eps0=0.01,
                                        mechanics__model=model,
                                        mechanics__coupling=c)).run()
                for c in ("after_event", "quasi_static")]
        for name in ("time_nd", "saturation", "rate_nd", "invaded_pore", "cluster_count"):
            assert runs[0].series[name].tobytes() == runs[1].series[name].tobytes(), name
        assert runs[0].series["max_displacement_over_R"].max() > 0  # the grains do move


def test_quasi_static_commits_the_equilibrium_at_the_invasion():
    """Measures the fixed point's error on a disordered 10 x 10 medium: the grains it
    commits before an invasion are in equilibrium with the pressure of that instant. The
    invading cluster sits at its critical curvature 2 / r_max with the committed radii;
    the committed mechanics state is the solve under -gamma C of the same cluster. The
    two curvatures may differ by the inner tolerance QUASI_STATIC_CURVATURE_RTOL (1e-10:
    the last solve's loads are one iteration behind its radii)."""
    scene = small_scene(nx=10, ny=10, rows=5, lam=0.1, mechanics__model="chain_exact",
                        grains__eps0=EPS0, mechanics__coupling="quasi_static")
    model = DryingModel(scene)
    errors = []
    settle = model.quasi_static.settle

    def checked(m, pattern, q):
        out = settle(m, pattern, q)
        if out is pattern:  # a burst, or nothing moved
            return out
        mm, owner = out
        vstar = m.invasion_thresholds(mm, owner)
        with np.errstate(divide="ignore", invalid="ignore"):
            tau = np.where(m.alive & (q > 0), (vstar - m.deficit) / q, np.inf)
        c = int(np.argmin(tau))
        c_geometric = 2 / mm.radius[owner == c].max()
        pore = np.flatnonzero(m.cluster.ravel() == c)[0]
        c_mechanics = -m.coupling.pressure.ravel()[pore] / GAMMA
        errors.append(abs(c_mechanics / c_geometric - 1))
        return out

    model.quasi_static.settle = checked
    model.run()
    assert len(errors) >= 20
    assert max(errors) <= 1e-9, max(errors)  # 10 x the documented tolerance


def test_quasi_static_reports_the_state_that_decided_each_event(tmp_path):
    """The grain state committed before an invasion is recorded per event
    (/series/open_contacts_at_invasion, /series/max_displacement_over_R_at_invasion), so
    validity concerns of that state are not hidden by the relaxed post-event one. At
    eps0 = 0.005 the pre-load f(h0) = 9.4e-8 N is below the pull of one pore at the
    invasion suction, gamma (2 / r) R^2 / sqrt 2 ~ 2.5e-7 N (r ~ 0.4 um): contacts open."""
    from netmodel.results import load, write_result
    scene = small_scene(nx=20, ny=20, rows=20, lam=0.05, mechanics__model="chain_exact",
                        grains__eps0=0.005, mechanics__coupling="quasi_static")
    res = DryingModel(scene).run()
    back = load(write_result(tmp_path / "q.h5", res))  # the writer checks the schema
    s = back.series
    n = len(s["time_nd"])
    assert s["open_contacts_at_invasion"].shape == s["max_displacement_over_R_at_invasion"].shape == (n,)
    assert s["open_contacts_at_invasion"][0] == 0 and s["max_displacement_over_R_at_invasion"][0] == 0
    assert s["open_contacts_at_invasion"].max() > 0
    plain = DryingModel(small_scene(nx=6, ny=6, rows=3, mechanics__model="paper")).run()
    assert "open_contacts_at_invasion" not in plain.series


# ------------------------------------------------------- drying.redistribution = false
def _row(nx, redistribution, r_v, r_h, stop_after=None):
    scene = small_scene(nx=nx, ny=1, rows=4, lam=0.0, stop__at="saturation",
                        stop__saturation=0.0, drying__redistribution=redistribution)
    model = hand_set_model(scene, r_v, r_h)
    if stop_after is not None:
        from test_resume import StopAfter
        model.observers.append(StopAfter(stop_after))
    return model, model.run()


def test_no_redistribution_pins_the_curvature_while_the_pore_empties():
    """1 x 2 row, rigid: top throats 0.45 (pore 0) and 0.41 um (pore 1), 0.38 um between.
    true (the paper): pore 0 goes at V*_1 = hemisphere(0.45) + dV(C*; 0.41), C* = 2/0.45,
    its liquid refills pore 1's menisci (deficit V*_1 - V_p < 0); the lone pore 1 dries at
    V_p, another 2 V_p - V*_1. false: C stays at C* while pore 0 empties: the event comes
    when the deficit is V_p + dV(C*; 0.41) + dV(C*; 0.38) (pore 1's menisci at C*), which
    pore 1 keeps (V_pin = dV(C*; 0.41) + dV(C*; 0.38)); it dries after V_p - V_pin more.
    The rates of the two patterns (Q_1, Q_2) are the same in both runs, so times compare
    as volume ratios."""
    r_v, r_h = np.array([[0.45e-6, 0.41e-6]]), np.array([[0.38e-6]])
    c_star = 2 / 0.45e-6
    v1 = cap(c_star, 0.45e-6) + cap(c_star, 0.41e-6)
    v_pin = cap(c_star, 0.41e-6) + cap(c_star, 0.38e-6)
    _, on = _row(2, "true", r_v, r_h)
    _, off = _row(2, "false", r_v, r_h)
    a, b = on.series, off.series
    assert list(a["invaded_pore"]) == list(b["invaded_pore"]) == [-1, 0, 1]
    np.testing.assert_allclose(b["rate_nd"], a["rate_nd"], rtol=1e-14)  # same patterns
    # closed-form arithmetic in another order: rounding only
    np.testing.assert_allclose(a["saturation"][1], 1 - v1 / (2 * V_P), rtol=1e-13)
    np.testing.assert_allclose(b["saturation"][1], 1 - (V_P + v_pin) / (2 * V_P), rtol=1e-13)
    assert b["time_nd"][1] / a["time_nd"][1] == pytest.approx((V_P + v_pin) / v1, rel=1e-13, abs=0)
    second = (b["time_nd"][2] - b["time_nd"][1]) / (a["time_nd"][2] - a["time_nd"][1])
    assert second == pytest.approx((V_P - v_pin) / (2 * V_P - v1), rel=1e-13, abs=0)
    # the deficit left by event 1
    on_part = _row(2, "true", r_v, r_h, stop_after=1)[0]
    off_part = _row(2, "false", r_v, r_h, stop_after=1)[0]
    alive_on, alive_off = on_part.alive, off_part.alive
    assert on_part.deficit[alive_on] == pytest.approx([v1 - V_P], rel=1e-13, abs=0)
    assert off_part.deficit[alive_off] == pytest.approx([v_pin], rel=1e-13, abs=0)


def test_no_redistribution_leaves_the_cluster_at_its_critical_curvature():
    """1 x 3 row: top throats 0.45, 0.41, 0.38 um, 0.30 um between pores. After pore 0
    empties without redistribution, cluster {1, 2} (menisci 0.41, 0.38 and the new 0.30)
    still has C* = 2 / 0.45 um: its deficit is their Eq. 3 volumes at C*. With
    redistribution it is flat (deficit V*_1 - V_p < 0, C = 0)."""
    r_v, r_h = np.array([[0.45e-6, 0.41e-6, 0.38e-6]]), np.array([[0.30e-6, 0.30e-6]])
    c_star = 2 / 0.45e-6
    for flag, expected in (("false", c_star), ("true", 0.0)):
        model = _row(3, flag, r_v, r_h, stop_after=1)[0]
        (c,) = np.flatnonzero(model.alive)
        assert model.curvatures()[c] == pytest.approx(expected, rel=1e-12, abs=0)
    model = _row(3, "false", r_v, r_h, stop_after=1)[0]
    (c,) = np.flatnonzero(model.alive)
    held = cap(c_star, 0.41e-6) + cap(c_star, 0.38e-6) + cap(c_star, 0.30e-6)
    assert model.deficit[c] == pytest.approx(held, rel=1e-13, abs=0)


@pytest.mark.parametrize("seed", [0, 1])
def test_no_redistribution_keeps_the_volume_balance(seed):
    """1 - S(t~) = int e~ dt~ holds for any invasion rule (liquid leaves only by
    evaporation); 1e-10 relative as in test_drying.test_volume_balance."""
    scene = small_scene(nx=12, ny=12, rows=6, seed=seed, lam=0.3, stop__at="saturation",
                        stop__saturation=0.0, drying__redistribution="false")
    s = DryingModel(scene).run().series
    lost = 1 - s["saturation"][1:]
    integrated = np.cumsum(s["rate_nd"][:-1] * np.diff(s["time_nd"]))
    np.testing.assert_allclose(integrated, lost, rtol=1e-10)
    assert sorted(s["invaded_pore"][1:]) == list(range(144))


# --------------------------------------------------------------- command line, sweeps
def test_the_options_from_the_command_line(tmp_path):
    from conftest import SMALL_ARGS, assert_error_line, run_cli
    out = tmp_path / "q.h5"
    proc = run_cli("run", "--out", str(out), *SMALL_ARGS, "--set", "mechanics.model=paper",
                   "--set", "mechanics.coupling=quasi_static",
                   "--set", "drying.redistribution=false")
    assert proc.returncode == 0, proc.stderr
    from netmodel import results
    r = results.load(out)
    assert r.scene["mechanics"]["coupling"] == "quasi_static"
    assert r.scene["drying"]["redistribution"] is False
    assert_error_line(run_cli("run", "--out", str(tmp_path / "x.h5"), *SMALL_ARGS,
                              "--set", "mechanics.coupling=quasi"),
                      2, "mechanics.coupling", "'after_event', 'quasi_static'")
    assert_error_line(run_cli("run", "--out", str(tmp_path / "x.h5"), *SMALL_ARGS,
                              "--set", "drying.redistribution=maybe"),
                      2, "drying.redistribution", "true or false")
    assert_error_line(run_cli("run", "--out", str(tmp_path / "x.h5"), *SMALL_ARGS,
                              "--set", "mechanics.model=newton_2d",
                              "--set", "mechanics.coupling=quasi_static"),
                      2, "mechanics.coupling = 'quasi_static'", "newton_2d", "after_event")


def test_the_options_are_sweep_grid_keys(tmp_path):
    from netmodel import sweep as sw
    path = tmp_path / "s.toml"
    path.write_text('[network]\nnx = 6\nny = 6\n[mechanics]\nmodel = "paper"\n'
                    '[grid]\n"mechanics.coupling" = ["after_event", "quasi_static"]\n'
                    '"drying.redistribution" = [true, false]\n[realisations]\nseeds = 1\n')
    s = sw.load_sweep(path)
    assert len(s.runs) == 4
    assert {(r.scene["mechanics"]["coupling"], r.scene["drying"]["redistribution"])
            for r in s.runs} == {("after_event", True), ("after_event", False),
                                 ("quasi_static", True), ("quasi_static", False)}
    assert any("drying.redistribution=false" in r.name for r in s.runs)
    path.write_text('[network]\nnx = 6\nny = 6\n[mechanics]\nmodel = "newton_2d"\n'
                    '[grid]\n"mechanics.coupling" = ["after_event", "quasi_static"]\n'
                    '[realisations]\nseeds = 1\n')
    with pytest.raises(sw.SweepError, match="quasi_static.*newton_2d"):
        sw.load_sweep(path)
