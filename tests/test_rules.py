"""The model's rules pinned on hand-built cases (model spec §3, README "Model choices").

Every expected value here is derived independently of the engine's own output: from Eq. 3
(the spherical-cap volume, checked against its closed form below), from the documented
splitting / tie-break / burst rules, from the window geometry of spec §4, or from volume
conservation. Each test says where its numbers come from.

a. ``netmodel.clusters.split_deficit`` and ``invasion_throats`` on hand-made menisci;
b. the engine's stages (``DryingModel.invade`` / ``advance``) on hand-set states;
c. coupled runs: deformation-triggered bursts, the aperture modes against the exact
   window formula, a sign-flipped coupling that must be caught;
d. ``stop.at = "saturation"`` with a positive threshold.
"""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from netmodel.clusters import critical_deficits, invasion_throats, split_deficit
from netmodel.coupling import MechanicsCoupling
from netmodel.drying import CRITICAL_RTOL, DryingModel, EventRecord
from netmodel.mechanics import window_radius
from netmodel.meniscus import meniscus_volume

from conftest import small_scene

A = 1e-6  # half the lattice spacing of the paper's scenes (lattice_spacing = 2e-6 m)
V_P = (8.0 - 4.0 * math.pi / 3.0) * A**3  # spec §3: cubic-cell void around a sphere of radius a


def integrated_rate(series):
    """int_0^t e~ dt~ at every row; e~ is piecewise constant between events."""
    t, e = series["time_nd"], series["rate_nd"]
    return np.concatenate([[0.0], np.cumsum(e[:-1] * np.diff(t))])


def eq3_closed_form(c, r):
    """Eq. 3 as printed: (pi/3)(2/C)^3 (1-s)^2 (2+s), s = sqrt(1 - (C r/2)^2)."""
    s = math.sqrt(1.0 - (c * r / 2.0) ** 2)
    return math.pi / 3.0 * (2.0 / c) ** 3 * (1.0 - s) ** 2 * (2.0 + s)


def test_meniscus_volume_is_eq3():
    """The helpers below use meniscus_volume; it must be Eq. 3 (closed form, hemisphere)."""
    for r in (0.3e-6, 0.4e-6, 0.55e-6):
        for x in (0.3, 0.7, 0.95, 1.0):  # C / C*, where the closed form has no cancellation
            c = x * 2.0 / r
            assert meniscus_volume(c, r) == pytest.approx(eq3_closed_form(c, r), rel=1e-12, abs=0)
        assert meniscus_volume(2.0 / r, r) == pytest.approx(2.0 / 3.0 * math.pi * r**3, rel=1e-14, abs=0)


def union_volume(c, radii):
    return float(np.sum(meniscus_volume(c, np.asarray(radii))))


def common_curvature(remaining, radii):
    """C' with sum_m dV(C'; r_m) = remaining over the union (brentq, independent of the
    engine's Newton solve): the union volume rises monotonically from 0 at C = 0 to V* at
    C = 2 / max r, so the root is bracketed by [0, 2 / max r]."""
    c_hi = 2.0 / max(radii)
    return brentq(lambda c: union_volume(c, radii) - remaining, 0.0, c_hi, xtol=1e-12, rtol=1e-15)


def part_volumes(c, part_radii):
    """Volume of every part's own menisci at the curvature c."""
    return np.array([union_volume(c, r) for r in part_radii])


def flat(part_radii, part_keys=None):
    """(part, radius, key) arrays for split_deficit from per-part lists."""
    part = np.concatenate([[k] * len(r) for k, r in enumerate(part_radii)]).astype(np.int64)
    radius = np.concatenate([np.asarray(r, dtype=float) for r in part_radii])
    if part_keys is None:
        key = np.arange(len(radius), dtype=np.int64)
    else:
        key = np.concatenate([np.asarray(k, dtype=np.int64) for k in part_keys])
    return part, radius, key


# ------------------------------------------------------------------ a. split_deficit

TWO = [[0.40e-6, 0.30e-6, 0.35e-6], [0.50e-6, 0.32e-6]]
THREE = [[0.42e-6, 0.30e-6], [0.36e-6, 0.33e-6, 0.31e-6, 0.38e-6], [0.45e-6]]


@pytest.mark.parametrize("parts, counts", [(TWO, [3, 7]), (THREE, [2, 6, 1])],
                         ids=["two", "three"])
@pytest.mark.parametrize("fraction", [1e-6, 0.2, 0.6, 0.97])
def test_split_common_curvature(parts, counts, fraction):
    """0 < remaining < V*(union): every part at the one curvature C' at which the union
    holds `remaining`; a part's share is the volume of its own menisci at C'. C' from
    brentq on the union volume; V*(union) = union volume at 2 / max r."""
    part, radius, key = flat(parts)
    v_star = union_volume(2.0 / radius.max(), radius)
    remaining = fraction * v_star
    c_prime = common_curvature(remaining, radius)
    expected = part_volumes(c_prime, parts)
    shares = split_deficit(remaining, np.array(counts), part, radius, key, V_P)
    np.testing.assert_allclose(shares, expected, rtol=1e-10)
    assert shares.sum() == pytest.approx(remaining, rel=1e-14, abs=0)  # volume conservation
    # not a split by pore count (the parts' menisci, not their pores, share the deficit)
    assert not np.allclose(shares, remaining * np.array(counts) / sum(counts),
                           rtol=1e-3, atol=0)


def test_split_equal_radii_by_hand():
    """All menisci equal: at any common curvature they hold equal volumes, so the shares
    are remaining x (menisci of the part) / (all menisci) = 1/4 and 3/4, whatever the
    pore counts (5 and 1 here, i.e. a count split would give 5/6 and 1/6)."""
    r = 0.4e-6
    parts = [[r], [r, r, r]]
    part, radius, key = flat(parts)
    v_star = 4 * 2.0 / 3.0 * math.pi * r**3  # four hemispheres
    for remaining in (0.1 * v_star, 0.5 * v_star, 0.9 * v_star):
        shares = split_deficit(remaining, np.array([5, 1]), part, radius, key, V_P)
        np.testing.assert_allclose(shares, [remaining / 4, 3 * remaining / 4], rtol=1e-12)


def test_split_past_critical_two_parts():
    """remaining >= V*(union): each part at the union's critical curvature 2 / max r (its
    share of V*), the excess to the part owning the largest throat. The largest throat
    (0.50) is in part 1, the smallest (0.30) in part 0."""
    part, radius, key = flat(TWO)
    c_star = 2.0 / 0.50e-6
    stars = part_volumes(c_star, TWO)
    # the largest meniscus is a hemisphere at C*
    assert meniscus_volume(c_star, 0.50e-6) == pytest.approx(2 / 3 * math.pi * 0.5e-6**3,
                                                             rel=1e-14, abs=0)
    v_star = stars.sum()
    for excess in (0.0, 0.3 * v_star, 0.5 * V_P):
        remaining = v_star + excess
        shares = split_deficit(remaining, np.array([3, 7]), part, radius, key, V_P)
        np.testing.assert_allclose(shares, [stars[0], stars[1] + excess], rtol=1e-12)
        assert shares.sum() == pytest.approx(remaining, rel=1e-14, abs=0)


def test_split_past_critical_three_parts_excess_to_largest_throat():
    """Three parts; the largest throat (0.45) is in part 2, the next (0.42) in part 0, the
    smallest (0.30) in part 0 too, so only the owner of the largest gets the excess."""
    part, radius, key = flat(THREE)
    stars = part_volumes(2.0 / 0.45e-6, THREE)
    excess = 0.25 * V_P  # below the capacity V_P - stars[2] of the one-pore part
    shares = split_deficit(stars.sum() + excess, np.array([2, 6, 1]), part, radius, key, V_P)
    np.testing.assert_allclose(shares, [stars[0], stars[1], stars[2] + excess], rtol=1e-12)


def test_split_capacity_cap_and_pass_on_with_key_tie():
    """The part owning the largest throat (0.55, one pore) cannot hold more than its liquid
    V_P; the surplus passes on to the part with the next-largest throat. Parts 1 and 2 both
    have 0.50 as their largest: the tie goes to the smaller key (part 2, key 3 < key 7)."""
    parts = [[0.55e-6, 0.30e-6], [0.50e-6, 0.40e-6], [0.50e-6, 0.35e-6]]
    keys = [[5, 1], [7, 2], [3, 9]]
    part, radius, key = flat(parts, keys)
    counts = np.array([1, 4, 4])
    stars = part_volumes(2.0 / 0.55e-6, parts)
    remaining = stars.sum() + 1.5 * V_P
    shares = split_deficit(remaining, counts, part, radius, key, V_P)
    # part 0 full (V_P); it took V_P - stars[0] of the excess, the rest goes to part 2
    surplus = 1.5 * V_P - (V_P - stars[0])
    np.testing.assert_allclose(shares, [V_P, stars[1], stars[2] + surplus], rtol=1e-12)
    assert shares.sum() == pytest.approx(remaining, rel=1e-14, abs=0)
    assert np.all(shares <= counts * V_P * (1 + 1e-15))  # never more than the liquid held

    # swap the keys: now part 1's 0.50 throat has key 1 < part 2's key 3, so part 1 wins
    keys = [[5, 9], [1, 2], [3, 7]]
    part, radius, key = flat(parts, keys)
    shares = split_deficit(remaining, counts, part, radius, key, V_P)
    np.testing.assert_allclose(shares, [V_P, stars[1] + surplus, stars[2]], rtol=1e-12)


def test_split_cap_chain_passes_on_twice():
    """Two one-pore parts own the two largest throats; the surplus fills both (V_P each)
    and the rest reaches the third part (next-largest throat after them)."""
    parts = [[0.40e-6], [0.55e-6], [0.50e-6, 0.30e-6]]
    part, radius, key = flat(parts)
    counts = np.array([3, 1, 1])
    stars = part_volumes(2.0 / 0.55e-6, parts)
    remaining = 2.5 * V_P  # < total capacity 5 V_P
    shares = split_deficit(remaining, counts, part, radius, key, V_P)
    np.testing.assert_allclose(shares, [remaining - 2 * V_P, V_P, V_P], rtol=1e-12)
    assert shares[0] > stars[0]
    assert shares.sum() == pytest.approx(remaining, rel=1e-14, abs=0)


@pytest.mark.parametrize("remaining_over_vp", [-2.5, -1e-3, 0.0])
def test_split_nonpositive_deficit_by_pore_count(remaining_over_vp):
    """remaining <= 0: shared in proportion to pore count (all parts stay flat, C = 0)."""
    counts = np.array([1, 2, 5])
    part, radius, key = flat(THREE)
    remaining = remaining_over_vp * V_P
    shares = split_deficit(remaining, counts, part, radius, key, V_P)
    np.testing.assert_allclose(shares, remaining * counts / 8.0, rtol=1e-14, atol=0)
    assert shares.sum() == pytest.approx(remaining, rel=1e-14, abs=0)


def test_split_is_continuous_at_the_critical_deficit():
    """Both branches give each part its share of V* at remaining = V*: the shares just
    below and just above agree (no jump in the rule)."""
    part, radius, key = flat(THREE)
    v_star = union_volume(2.0 / radius.max(), radius)
    below = split_deficit(v_star * (1 - 1e-9), np.array([2, 6, 1]), part, radius, key, V_P)
    above = split_deficit(v_star * (1 + 1e-9), np.array([2, 6, 1]), part, radius, key, V_P)
    np.testing.assert_allclose(below, above, rtol=1e-4)


def test_invasion_throats_largest_radius_then_smallest_key():
    """Per cluster the largest throat; among equal radii the smallest key."""
    owner = np.array([0, 0, 0, 1, 1, 1, 1, 3])
    radius = np.array([0.4, 0.5, 0.5, 0.3, 0.3, 0.3, 0.2, 0.1]) * 1e-6
    key = np.array([1, 30, 20, 9, 4, 7, 2, 11])
    best, best_key = invasion_throats(owner, radius, key, 5)
    assert list(best[:2]) == [2, 4] and best[3] == 7
    assert list(best_key[:2]) == [20, 4] and best_key[3] == 11
    assert best[2] == -1 and best[4] == -1  # ids without menisci


# ------------------------------------------------------------ b. engine stages

def hand_model(nx=5, ny=5, r=0.4e-6, **sets):
    """A small model whose throats all have radius r (state to be hand-set)."""
    model = DryingModel(small_scene(nx=nx, ny=ny, rows=3, **sets))
    assert model.network.pore_volume == pytest.approx(V_P, rel=1e-15, abs=0)
    model.state.throat_radius_vertical[:] = r
    model.state.throat_radius_horizontal[:] = r
    return model


def set_clusters(model, clusters, deficits):
    """Hand-set the pattern: clusters[c] lists the pores (j, i) = (row, column) of id c."""
    s = model.state
    s.liquid[:] = False
    s.cluster[:] = -1
    for c, pores in enumerate(clusters):
        for j, i in pores:
            s.liquid[j, i] = True
            s.cluster[j, i] = c
    s.deficit = np.array(deficits, dtype=float)
    s.n_pores = np.array([len(p) for p in clusters], dtype=np.int64)
    s.alive = np.ones(len(clusters), dtype=bool)
    # a committed row, as run() would have made (the snapshot observer reads the last one)
    s.rows = [EventRecord(s.time / model.t0, model.saturation(), 1.0, -1, len(clusters))]
    model.sync()  # the interface, cluster boxes and vapour factor of the hand-set state


def hand_menisci(model, pores):
    """Radii and keys of the interface throats of the pores `pores`, from the layout of
    network.py (not from find_menisci): vertical [j, i] is the throat above the pore in
    row j, column i (j = 0: to the BL, always air); horizontal [j, i] joins columns i and
    i+1 of row j; the left, right and bottom faces carry none. Pores are (j, i).
    Returns (radius list, key list, liquid pore list)."""
    s = model.state
    ny, nx = s.liquid.shape
    rv, rh = s.throat_radius_vertical, s.throat_radius_horizontal
    out = []
    for j, i in pores:
        if j == 0 or not s.liquid[j - 1, i]:
            out.append((rv[j, i], model.key_v[j, i], j * nx + i))
        if j + 1 < ny and not s.liquid[j + 1, i]:
            out.append((rv[j + 1, i], model.key_v[j + 1, i], j * nx + i))
        if i > 0 and not s.liquid[j, i - 1]:
            out.append((rh[j, i - 1], model.key_h[j, i - 1], j * nx + i))
        if i + 1 < nx and not s.liquid[j, i + 1]:
            out.append((rh[j, i], model.key_h[j, i], j * nx + i))
    return [o[0] for o in out], [o[1] for o in out], [o[2] for o in out]


ROW = [(2, 0), (2, 1), (2, 2), (2, 3), (2, 4)]
LEFT, RIGHT, DOWN = [(2, 0), (2, 1)], [(2, 3), (2, 4)], [(3, 2)]


def split_model(three):
    """Row j = 2 of a 5 x 5 medium (plus the pore below the middle, (j, i) = (3, 2), when
    `three`); emptying the middle pore (2, 2) splits it into LEFT, RIGHT (and DOWN)."""
    model = hand_model()
    rv, rh = model.state.throat_radius_vertical, model.state.throat_radius_horizontal
    rv[2, 0], rv[3, 1], rh[2, 1] = 0.42e-6, 0.33e-6, 0.37e-6   # LEFT's throats
    rv[3, 3], rv[2, 4] = 0.50e-6, 0.31e-6                      # RIGHT owns the largest
    if three:
        rv[3, 3] = 0.50e-6
        rv[3, 0] = 0.50e-6  # LEFT ties RIGHT at 0.50; same depth, LEFT is leftmost
        rh[3, 1] = 0.55e-6  # DOWN owns the largest throat
        rv[4, 2] = 0.32e-6
    return model


def parts_after(model, groups):
    """The new id of each group of pores (all pores of a group share one id)."""
    ids = []
    for g in groups:
        got = {int(model.state.cluster[j, i]) for j, i in g}
        assert len(got) == 1, g
        ids.append(got.pop())
    assert len(set(ids)) == len(ids)
    return ids


def invade_split(three, deficit_fn):
    """Invade the middle pore of split_model(three) with the deficit deficit_fn(parts_radii)
    and return (model, new ids, expected radii per part, remaining)."""
    model = split_model(three)
    pores = ROW + (DOWN if three else [])
    groups = [LEFT, RIGHT] + ([DOWN] if three else [])
    set_clusters(model, [pores], [0.0])
    model.state.liquid[2, 2] = False  # the menisci the parts will have after the invasion
    radii = [hand_menisci(model, g)[0] for g in groups]
    model.state.liquid[2, 2] = True
    deficit = deficit_fn(radii)
    model.state.deficit[0] = deficit
    sat_before = model.saturation()
    model.invade(0, 2 * 5 + 2)
    ids = parts_after(model, groups)
    s = model.state
    # the old id is retired, the new ones hold the parts
    assert not s.alive[0] and s.n_pores[0] == 0 and s.deficit[0] == 0.0
    assert s.alive[ids].all() and len(s.deficit) == 1 + len(groups)
    assert list(s.n_pores[ids]) == [len(g) for g in groups]
    assert not s.liquid[2, 2] and s.cluster[2, 2] == -1
    # redistribution: the invaded pore's liquid stays in the cluster, so S is unchanged
    assert model.saturation() == pytest.approx(sat_before, rel=1e-14, abs=0)
    assert s.deficit[ids].sum() == pytest.approx(deficit - V_P, rel=1e-13, abs=1e-30)
    return model, ids, radii, deficit - V_P


@pytest.mark.parametrize("three", [False, True], ids=["two", "three"])
def test_invade_split_common_curvature(three):
    """Deficit V_P + 0.6 V*(union): after redistribution 0.6 V* remains, shared at the
    common curvature of the union of the parts' menisci (brentq)."""
    def deficit(radii):
        flat_r = np.concatenate(radii)
        return V_P + 0.6 * union_volume(2.0 / flat_r.max(), flat_r)

    model, ids, radii, remaining = invade_split(three, deficit)
    c_prime = common_curvature(remaining, np.concatenate(radii))
    np.testing.assert_allclose(model.state.deficit[ids], part_volumes(c_prime, radii),
                               rtol=1e-10)


def test_invade_split_past_critical_excess_to_largest_throat():
    """Two parts; RIGHT owns the largest throat (0.50): it takes its share of V*(union)
    plus the whole excess 0.3 V_P, LEFT only its share at C* = 2 / 0.50 um."""
    stars = {}

    def deficit(radii):
        stars["v"] = part_volumes(2.0 / 0.50e-6, radii)
        return V_P + stars["v"].sum() + 0.3 * V_P

    model, ids, radii, remaining = invade_split(False, deficit)
    np.testing.assert_allclose(model.state.deficit[ids],
                               [stars["v"][0], stars["v"][1] + 0.3 * V_P], rtol=1e-12)


def test_invade_split_three_parts_cap_and_burst():
    """Three parts; DOWN (one pore) owns the largest throat (0.55) but holds at most V_P;
    the surplus passes to the next-largest throat, a 0.50 tie between LEFT (vertical
    throat [3, 0]) and RIGHT (vertical throat [3, 3]) at the same depth: the leftmost,
    LEFT, wins. Then the parts past their critical deficit invade at the same time."""
    stars = {}

    def deficit(radii):
        stars["v"] = part_volumes(2.0 / 0.55e-6, radii)
        return V_P + stars["v"].sum() + 1.5 * V_P

    model, ids, radii, remaining = invade_split(True, deficit)
    v = stars["v"]
    surplus = 1.5 * V_P - (V_P - v[2])
    np.testing.assert_allclose(model.state.deficit[ids], [v[0] + surplus, v[1], V_P],
                               rtol=1e-12)
    # stage (ii) of the next pass: a burst (no time step)
    t = model.state.time
    step = model.advance(model.pattern(), np.full(model.n_ids, 1e-18))
    assert step.burst and step.dt == 0.0 and model.state.time == t
    # DOWN holds V_P = its V* (one pore); LEFT is past its own V* (surplus > V_P / 2 >>
    # any hemisphere here); both critical: the invasion throat nearer the open face wins,
    # LEFT's vertical throat [3, 0] (depth 6a) before DOWN's horizontal [3, 1] (depth 7a)
    assert step.cluster == ids[0] and step.pore == 2 * 5 + 0


def test_invade_split_negative_deficit_by_pore_count():
    """Deficit 0.5 V_P: after redistribution -0.5 V_P, split by pore count 2 : 2 : 1."""
    model, ids, radii, remaining = invade_split(True, lambda radii: 0.5 * V_P)
    np.testing.assert_allclose(model.state.deficit[ids], -0.5 * V_P * np.array([2, 2, 1]) / 5,
                               rtol=1e-14)


def test_invade_without_split_keeps_the_id():
    """No split: same id, one pore fewer, deficit minus V_P (redistribution)."""
    model = hand_model()
    set_clusters(model, [LEFT + [(2, 2)]], [0.2 * V_P])
    model.invade(0, 2 * 5 + 0)
    s = model.state
    assert s.alive[0] and s.n_pores[0] == 2 and len(s.deficit) == 1
    assert s.deficit[0] == pytest.approx(-0.8 * V_P, rel=1e-14, abs=0)


def hand_vstar(model, pores):
    """V*_c from the hand-listed menisci: Eq. 3 at 2 / max r (hemisphere in the largest)."""
    radii = hand_menisci(model, pores)[0]
    if len(pores) == 1:
        return V_P  # single pore: dries in place
    return union_volume(2.0 / max(radii), radii)


CLUSTER_A = [(1, 0), (1, 1)]  # invasion throat: vertical throat above (1, 1), depth 2a
CLUSTER_B = [(3, 3), (3, 4)]  # invasion throat: vertical throat below (3, 3), depth 8a


def two_cluster_model():
    model = hand_model()
    model.state.throat_radius_vertical[1, 1] = 0.45e-6
    model.state.throat_radius_vertical[4, 3] = 0.45e-6
    set_clusters(model, [CLUSTER_A, CLUSTER_B], [0.0, 0.0])
    v_a, v_b = hand_vstar(model, CLUSTER_A), hand_vstar(model, CLUSTER_B)
    m, owner = model.pattern()
    np.testing.assert_allclose(model.critical_deficits(m, owner), [v_a, v_b], rtol=1e-14)
    return model, v_a, v_b


def test_simultaneous_critical_clusters_smaller_key_first_then_burst():
    """A and B reach V* at the same time T (to 1e-13, inside CRITICAL_RTOL = 1e-12); B's
    tau is the smaller by rounding, but the rule picks the cluster whose invasion throat
    has the smaller key: A's (depth 2a) before B's (depth 8a). Time advances by tau_B and
    both deficits grow by Q tau. B then invades in the next pass at the same time."""
    model, v_a, v_b = two_cluster_model()
    q = np.array([1e-18, 3e-18])
    T = 0.5 * v_a / q[0]
    model.state.deficit = np.array([v_a - q[0] * T, v_b - q[1] * T * (1 - 1e-13)])
    tau = (np.array([v_a, v_b]) - model.state.deficit) / q
    assert tau[1] < tau[0] and tau[0] - tau[1] < 1e-12 * tau[0]
    step = model.advance(model.pattern(), q)
    assert not step.burst and step.dt == pytest.approx(tau[1], rel=1e-15, abs=0)
    assert step.cluster == 0 and step.pore == 1 * 5 + 1  # A, the pore behind (1, 1)'s top
    assert model.state.time == step.dt
    np.testing.assert_allclose(model.state.deficit, [v_a, v_b], rtol=1e-12)

    model.invade(step.cluster, step.pore)
    t = model.state.time
    step = model.advance(model.pattern(), q)
    assert step.burst and step.dt == 0.0 and model.state.time == t
    assert step.cluster == 1 and step.pore == 3 * 5 + 3


def test_both_exactly_critical_is_a_burst_in_key_order():
    model, v_a, v_b = two_cluster_model()
    model.state.deficit = np.array([v_a, v_b])
    step = model.advance(model.pattern(), np.array([1e-18, 1e-18]))
    assert step.burst and step.dt == 0.0 and step.cluster == 0
    # the same with the ids swapped: the key decides, not the id
    set_clusters(model, [CLUSTER_B, CLUSTER_A], [v_b, v_a])
    step = model.advance(model.pattern(), np.array([1e-18, 1e-18]))
    assert step.burst and step.cluster == 1 and step.pore == 1 * 5 + 1


def test_burst_past_critical_no_time_step():
    """A cluster already past V* invades at once: dt = 0, time and deficits unchanged."""
    model, v_a, v_b = two_cluster_model()
    model.state.time = 3.0
    model.state.deficit = np.array([0.1 * v_a, 1.2 * v_b])
    step = model.advance(model.pattern(), np.array([1e-18, 1e-18]))
    assert step.burst and step.dt == 0.0 and step.cluster == 1 and step.pore == 3 * 5 + 3
    assert model.state.time == 3.0
    np.testing.assert_array_equal(model.state.deficit, [0.1 * v_a, 1.2 * v_b])


def test_equal_radii_invade_nearest_the_open_face_then_leftmost():
    """All throats of a 2 x 2 block equal: the top-face throat of the left pore wins."""
    model = hand_model()
    block = [(1, 1), (1, 2), (2, 1), (2, 2)]
    set_clusters(model, [block], [0.0])
    q = np.array([1e-18])
    step = model.advance(model.pattern(), q)
    # menisci at depths 2a (above row 1), 3a (sides of row 1), 5a, 6a: the two above row 1
    # tie on depth; the leftmost is above (1, 1)
    assert step.pore == 1 * 5 + 1
    # V* = 8 hemispheres of 0.4 um, reached after V* / Q
    assert step.dt == pytest.approx(8 * 2 / 3 * math.pi * 0.4e-6**3 / 1e-18, rel=1e-13, abs=0)


# ---------------------------------------------------------------- c. coupled runs

def any_critical(model):
    """Ids of the clusters at or past their critical deficit (spec §3: V* from Eq. 3 at
    2 / max r, V_P for one pore, never more than n V_P), within CRITICAL_RTOL."""
    m, owner = model.pattern()
    s = model.state
    vstar = critical_deficits(owner, m.radius, s.n_pores, s.alive, model.network.pore_volume)
    return set(np.nonzero(s.alive & (s.deficit >= vstar * (1 - CRITICAL_RTOL)))[0].tolist())


class Recorder(DryingModel):
    """Records, per event, the critical clusters after (iii) and after (v), and the step."""

    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        self.after_invade, self.after_deform, self.steps = [], [], []

    def advance(self, pattern, q):
        step = super().advance(pattern, q)
        self.steps.append(step)
        return step

    def invade(self, c, pore):
        super().invade(c, pore)
        self.after_invade.append(any_critical(self))
        self.after_deform.append(self.after_invade[-1])  # rigid: nothing deforms

    def deform(self, pressure):
        assert self.after_deform[-1] == self.after_invade[-1]
        super().deform(pressure)
        self.after_deform[-1] = any_critical(self)


def burst_scene(model):
    # 16 x 16, lambda 0.01, eps0 0.02, seed 3: found by a search over seeds 0-9 and
    # eps0 0.01/0.02 at lambda 0.01-0.1 (deformation-triggered bursts are rare: one or two
    # per run in a few of those runs)
    return small_scene(nx=16, ny=16, rows=16, lam=0.01, seed=3, mechanics__model=model,
                       grains__eps0=0.02)


def check_bursts_follow_critical_states(model, res):
    """Spec §3 event loop: a cluster past its critical deficit after an event (split
    excess or lowered threshold) invades at the same time, and only then is dt = 0."""
    t = res.series["time_nd"]
    steps = model.steps
    assert len(steps) == len(t) - 1
    for k, step in enumerate(steps):
        prior = model.after_deform[k - 1] if k > 0 else set()
        assert step.burst == bool(prior), k
        assert (t[k + 1] == t[k]) == step.burst, k
        if step.burst:
            assert step.cluster in prior and step.dt == 0.0


def test_deformation_triggered_burst():
    """paper mechanics: some event leaves no critical cluster after its invasion, but the
    deformation of step (v) makes one critical; it then invades at the same time."""
    paper = Recorder(burst_scene("paper"))
    res = paper.run()
    check_bursts_follow_critical_states(paper, res)
    t = res.series["time_nd"]
    triggered = [k for k in range(len(paper.after_deform) - 1)
                 if paper.after_deform[k] and not paper.after_invade[k]]
    assert triggered
    for k in triggered:
        # event k+1 (row k+1) made the state; event k+2 is the burst at the same time
        assert t[k + 2] == t[k + 1]
        assert paper.steps[k + 1].burst and paper.steps[k + 1].cluster in paper.after_deform[k]
        assert paper.steps[k + 1].cluster not in paper.after_invade[k]

    # rigid: radii never change, so every burst follows an invasion (a split's excess)
    rigid = Recorder(burst_scene("rigid"))
    res = rigid.run()
    check_bursts_follow_critical_states(rigid, res)
    assert np.array_equal(res.network["throat_radius_vertical"],
                          rigid.throat_radius_initial_vertical)


def r_geo(h, a, R):
    """Spec §4: inscribed radius of the (2a - h) x 2a window, sqrt(a^2 + (a - h/2)^2) - R."""
    return np.sqrt(a**2 + (a - h / 2) ** 2) - R


def throat_overlaps(overlap_horizontal, overlap_vertical):
    """Contact each throat crosses (lattice.py layout: particle (I, J) at pore corners).
    The vertical throat above pore (i, j) lies on its top edge, between particles (i, j)
    and (i+1, j): horizontal contact [J=j, I=i]. The horizontal throat between (i, j) and
    (i+1, j) lies on their shared edge, between particles (i+1, j) and (i+1, j+1):
    vertical contact [J=j, I=i+1]."""
    return overlap_horizontal[:-1, :], overlap_vertical[:, 1:-1]


def exact_radii(model_or_res, scene):
    """r_init + r_geo(h) - r_geo(h0) from the stored overlaps of a finished run."""
    res = model_or_res
    a = scene["network"]["lattice_spacing"] / 2
    R = scene["grains"]["radius"]
    h0 = scene["grains"]["eps0"] * 2 * a
    h_v, h_h = throat_overlaps(res.mechanics["overlap_horizontal"],
                               res.mechanics["overlap_vertical"])
    r_v = res.network["throat_radius_initial_vertical"] + r_geo(h_v, a, R) - r_geo(h0, a, R)
    r_h = res.network["throat_radius_initial_horizontal"] + r_geo(h_h, a, R) - r_geo(h0, a, R)
    return r_v, r_h


def coupled_scene(aperture, substeps, eps0=0.02, seed=4):
    return small_scene(nx=14, ny=14, rows=14, lam=0.05, seed=seed, mechanics__model="paper",
                       grains__eps0=eps0, mechanics__aperture=aperture,
                       mechanics__substeps=substeps)


# radii must match the exact formula to rounding: terms of ~a = 1e-6 m cancel to ~1e-22 m;
# 1e-18 m is far above that and far below any deformation (|dr| ~ 1e-10 .. 1e-8 m here)
RADIUS_ATOL = 1e-18


def test_window_radius_is_the_spec_formula():
    h = np.linspace(-0.2, 0.2, 9) * A
    np.testing.assert_allclose(window_radius(h, A, A), r_geo(h, A, A), rtol=0, atol=1e-22)


class OverlapLog(MechanicsCoupling):
    """Keeps the overlaps of every accepted mechanics state (initial one first)."""

    def __init__(self, scene):
        super().__init__(scene)
        self.log = [(self.overlap_horizontal.copy(), self.overlap_vertical.copy())]

    def deform(self, model, pressure):
        super().deform(model, pressure)
        self.log.append((self.overlap_horizontal.copy(), self.overlap_vertical.copy()))


@pytest.mark.parametrize("aperture, substeps", [("exact", 1), ("exact", 4), ("eq7", 4)])
def test_coupled_aperture_modes(aperture, substeps):
    """Both aperture modes, with and without substeps: the run completes, the volume
    balance 1 - S = int e~ dt~ holds to 1e-10 (deformation moves no liquid), and the radii
    follow the window geometry:

    - exact: r = r_init + r_geo(h) - r_geo(h0), to rounding;
    - eq7: per event r += r_geo'(h_prev) dh (first-order Taylor step), so
      r_exact - r_eq7 = sum over events of the Taylor remainder (1/2) r_geo''(xi) dh^2.
      With u = a - h/2, r_geo'' = a^2 / (4 (a^2 + u^2)^(3/2)): at most 1/(4a) (u = 0), and
      while every contact stays closed (0 < h, so u < a) at least 1/(8 sqrt(2) a). Hence,
      throat by throat, sum dh^2 / (16 sqrt(2) a) <= r_exact - r_eq7 <= sum dh^2 / (8a).
    """
    scene = coupled_scene(aperture, substeps)
    coupling = OverlapLog(scene)
    res = DryingModel(scene, coupling=coupling).run()
    s = res.series
    assert res.complete and res.stop_reason == "breakthrough"
    np.testing.assert_allclose(integrated_rate(s)[1:], 1 - s["saturation"][1:], rtol=1e-10)
    assert np.all(s["clipped_throats"] == 0) and np.all(s["mechanics_converged"])
    r_v, r_h = exact_radii(res, scene)
    got_v, got_h = res.network["throat_radius_vertical"], res.network["throat_radius_horizontal"]
    change = np.abs(r_v - res.network["throat_radius_initial_vertical"]).max()
    assert change > 1e-11  # the grains did move the throats
    if aperture == "exact":
        np.testing.assert_allclose(got_v, r_v, rtol=0, atol=RADIUS_ATOL)
        np.testing.assert_allclose(got_h, r_h, rtol=0, atol=RADIUS_ATOL)
        return
    a = scene["network"]["lattice_spacing"] / 2
    sq_v = sum((throat_overlaps(*b)[0] - throat_overlaps(*f)[0]) ** 2
               for f, b in zip(coupling.log[:-1], coupling.log[1:]))
    sq_h = sum((throat_overlaps(*b)[1] - throat_overlaps(*f)[1]) ** 2
               for f, b in zip(coupling.log[:-1], coupling.log[1:]))
    # the lower bound needs closed contacts at every logged state
    assert min(min(throat_overlaps(*o)[0].min(), throat_overlaps(*o)[1].min())
               for o in coupling.log) > 0
    for exact, got, sq in ((r_v, got_v, sq_v), (r_h, got_h, sq_h)):
        gap = exact - got
        assert np.all(gap >= sq / (16 * math.sqrt(2) * a) - RADIUS_ATOL)
        assert np.all(gap <= sq / (8 * a) + RADIUS_ATOL)
    # eq7 is not the exact formula: the second-order gap is there (and within the bound)
    assert np.abs(r_v - got_v).max() > 1e3 * RADIUS_ATOL


class FlippedCoupling(MechanicsCoupling):
    """A wrong coupling: the same mechanics, the radius change applied with the wrong sign
    (eq7: the event's increment; exact: the change from the initial radius)."""

    def deform(self, model, pressure):
        s = model.state
        if self.aperture == "exact":
            ref_v = model.throat_radius_initial_vertical
            ref_h = model.throat_radius_initial_horizontal
        else:
            ref_v, ref_h = s.throat_radius_vertical.copy(), s.throat_radius_horizontal.copy()
        super().deform(model, pressure)
        s.throat_radius_vertical[...] = 2 * ref_v - s.throat_radius_vertical
        s.throat_radius_horizontal[...] = 2 * ref_h - s.throat_radius_horizontal


def finger_tip_opens(coupling_cls, aperture):
    """Liquid at -gamma 2 / r_bar everywhere except an air finger down column 4 (rows
    0-2): the liquid pulls the particles toward itself, the tip particles (4, 3) and
    (5, 3) apart, so the throat just ahead of the tip (vertical throat (4, 3)) widens."""
    scene = small_scene(nx=8, ny=8, rows=4, lam=0.0, mechanics__model="paper",
                        mechanics__aperture=aperture)
    model = DryingModel(scene, coupling=coupling_cls(scene))
    p = np.full((8, 8), -0.07 * 2 / 0.4e-6)
    p[:3, 4] = 0.0
    model.deform(p)
    return model.throat_radius_vertical[3, 4] > model.throat_radius_initial_vertical[3, 4]


@pytest.mark.parametrize("aperture", ["eq7", "exact"])
def test_a_sign_flipped_coupling_is_caught(aperture):
    """Both checks that pin the sign of the aperture change reject the flipped coupling:
    the finger-tip throat closes instead of opening, and the radii of a run are not
    r_init + r_geo(h) - r_geo(h0) of its own overlaps."""
    assert finger_tip_opens(MechanicsCoupling, aperture)
    assert not finger_tip_opens(FlippedCoupling, aperture)

    scene = coupled_scene("exact", 1)
    res = DryingModel(scene, coupling=FlippedCoupling(scene)).run()
    r_v, r_h = exact_radii(res, scene)
    err = max(np.abs(res.network["throat_radius_vertical"] - r_v).max(),
              np.abs(res.network["throat_radius_horizontal"] - r_h).max())
    assert err > 1e6 * RADIUS_ATOL


# ------------------------------------------------------------ d. stop at saturation

def test_stop_at_positive_saturation():
    """stop.at = "saturation", 0.4: the run stops after the first event leaving S <= 0.4."""
    scene = small_scene(nx=12, ny=12, rows=12, lam=0.1, seed=2, stop__at="saturation",
                        stop__saturation=0.4)
    res = DryingModel(scene).run()
    sat = res.series["saturation"]
    assert res.stop_reason == "saturation" and res.complete
    assert sat[-1] <= 0.4 and np.all(sat[:-1] > 0.4)
    assert len(sat) >= 2
    # and the volume balance holds up to the stop
    np.testing.assert_allclose(integrated_rate(res.series)[1:], 1 - sat[1:], rtol=1e-10)


@pytest.mark.parametrize("model", ["paper", "chain_exact", "newton_2d"])
def test_lambda_zero_tie_break_holds_for_every_model(model):
    """lambda = 0: every throat is r_bar and, right after redistribution, every pressure
    the mechanics sees is zero (the spec's rule resets the deficit), so the grains must not
    move and the deterministic tie-break must give exactly the rigid invasion sequence.
    (An overlap computed from absolute positions carries +-1e-21 m of rounding, which
    Eq. 7 turns into radius differences that override the tie-break.)"""
    base = dict(nx=10, ny=10, rows=5, lam=0.0)
    rigid = DryingModel(small_scene(**base)).run()
    deformable = DryingModel(small_scene(mechanics__model=model, **base)).run()
    np.testing.assert_array_equal(deformable.series["invaded_pore"],
                                  rigid.series["invaded_pore"])
    assert deformable.series["invaded_pore"][1] == 0  # pore (0, 0) first
