"""The compiled event loops (netmodel._events) against the NumPy rules they stand for.

Each kernel must give the NumPy rule's numbers bit for bit, on random states (ties,
bursts, several critical clusters, nothing evaporating) and on whole runs, so that a
build without the extension writes the same files. ``NETMODEL_REQUIRE_COMPILED=1`` (set
by .ci/run) makes a missing build a failure instead of a skip.
"""

import os

import numpy as np
import pytest

from netmodel import compiled
from netmodel.clusters import critical_deficits
from netmodel.drying import (CRITICAL_RTOL, DryingModel, critical_clusters,
                             time_to_thresholds)

from conftest import small_scene

if compiled.events is None and os.environ.get("NETMODEL_REQUIRE_COMPILED") == "1":
    raise RuntimeError("netmodel._events is not built (setup.py), and this run requires it")
fast = compiled.events
pytestmark = pytest.mark.skipif(fast is None, reason="netmodel._events is not built")
FACTOR = 1.0 - CRITICAL_RTOL


def random_menisci(rng, n_ids, n_menisci, spread):
    owner = rng.integers(0, n_ids, n_menisci)
    throat = rng.permutation(4 * n_menisci)[:n_menisci]
    throat_radius = 1e-5 * (1 + spread * rng.uniform(-1, 1, 4 * n_menisci))
    return owner, throat, throat_radius


def test_critical_deficits_equal_the_numpy_rule_bit_for_bit():
    rng = np.random.default_rng(0)
    for trial in range(200):
        n_ids = int(rng.integers(1, 40))
        # radii up to the pore size in some trials: the n V_p cap binds there
        spread = rng.choice([0.0, 0.1, 0.5, 0.9])
        owner, throat, throat_radius = random_menisci(rng, n_ids, int(rng.integers(1, 300)),
                                                      spread)
        radius = throat_radius[throat]
        n_pores = rng.integers(1, 6, n_ids)
        alive = rng.random(n_ids) < 0.8
        pore_volume = rng.choice([1e-15, 8e-15, 1e-14])
        out = np.empty(n_ids)
        fast.critical_deficits(owner, radius, throat, throat_radius ** 4, n_pores,
                               alive.view(np.uint8), pore_volume, np.pi / 6.0, out)
        ref = critical_deficits(owner, radius, n_pores, alive, pore_volume)
        np.testing.assert_array_equal(out, ref)


def test_next_event_equals_the_numpy_rule():
    rng = np.random.default_rng(1)
    for trial in range(300):
        n = int(rng.integers(1, 30))
        alive = rng.random(n) < 0.7
        threshold = rng.uniform(1, 2, n)
        deficit = threshold * rng.uniform(0.5, 1.0, n)
        if trial % 3 == 0:  # some at their threshold, or within CRITICAL_RTOL of it
            hit = rng.random(n) < 0.2
            deficit[hit] = threshold[hit] * (1.0 - rng.choice([0.0, 0.5e-12, 2e-12]))
        q = rng.choice([0.0, 1.0, 2.0], n) * rng.uniform(0.5, 1.5, n)
        if trial % 5 == 0:  # equal times: the first cluster wins, as np.argmin picks it
            q[:] = 1.0
            deficit[:] = threshold - 0.5
        burst, c_next, dt = fast.next_event(alive.view(np.uint8), deficit, threshold, q, FACTOR)
        critical = critical_clusters(alive, deficit, threshold)
        assert burst == bool(critical.any())
        if not burst:
            tau = time_to_thresholds(alive, q, deficit, threshold)
            assert c_next == int(np.argmin(tau)) and dt == float(tau[c_next])


def numpy_choice(alive, deficit, threshold, forced, owner, radius, key, liquid_pore):
    """The engine's NumPy rule (DryingModel.advance) for one critical cluster."""
    critical = critical_clusters(alive, deficit, threshold)
    if forced >= 0:
        critical[forced] = True
    ids = np.flatnonzero(critical)
    if ids.size != 1 or not np.any(owner == ids[0]):
        return -1, -1
    c = int(ids[0])
    sub = np.flatnonzero(owner == c)
    tied = sub[radius[sub] == radius[sub].max()]
    return c, int(liquid_pore[tied[np.argmin(key[tied])]])


def test_invasion_pore_equals_the_numpy_rule():
    rng = np.random.default_rng(2)
    seen = set()
    for trial in range(400):
        n = int(rng.integers(1, 8))
        alive = rng.random(n) < 0.8
        threshold = rng.uniform(1, 2, n)
        deficit = threshold * np.where(rng.random(n) < 0.15, 1.0, 0.5)
        forced = int(rng.integers(-1, n))
        m = int(rng.integers(1, 30))
        owner = rng.integers(0, n, m)
        radius = rng.choice([1e-5, 1.1e-5, 1.2e-5], m)  # many ties: the key decides
        key = rng.permutation(1000)[:m].astype(np.int64)
        liquid_pore = rng.integers(0, 10**4, m)
        got = fast.invasion_pore(alive.view(np.uint8), deficit, threshold, FACTOR, forced,
                                 owner, radius, key, liquid_pore)
        ref = numpy_choice(alive, deficit, threshold, forced, owner, radius, key, liquid_pore)
        assert tuple(got) == ref
        seen.add(ref[0] >= 0)
    assert seen == {True, False}


@pytest.mark.parametrize("sets", [
    dict(seed=3, lam=0.5, stop__at="saturation", stop__saturation=0.0),
    dict(seed=4, lam=0.1, drying__redistribution="false", stop__at="saturation",
         stop__saturation=0.2),
    dict(seed=5, lam=0.3, mechanics__model="paper", grains__eps0=0.05),
    dict(seed=6, lam=0.3, mechanics__model="paper", grains__eps0=0.05,
         vapour__radius_tolerance=1e-3),
    dict(seed=7, lam=0.2, vapour__factorisation="superlu", stop__at="saturation",
         stop__saturation=0.3),
])
def test_runs_with_and_without_the_compiled_loops_are_identical(monkeypatch, sets):
    """Whole runs (rigid dried out, rigid with pinned curvatures, paper, paper with a
    radius tolerance (radius changes in the low-rank update), rigid on SuperLU): every
    series and field the same with the compiled event loops and with NumPy's."""
    scene = small_scene(nx=20, ny=18, rows=10, **sets)
    fast_run = DryingModel(scene).run()
    monkeypatch.setattr(compiled, "events", None)
    plain = DryingModel(scene).run()
    assert fast_run.timing["event_kernels"] == "compiled"
    assert plain.timing["event_kernels"] == "numpy"
    assert fast_run.events == plain.events > 100
    for name in fast_run.series:
        np.testing.assert_array_equal(fast_run.series[name], plain.series[name], err_msg=name)
    np.testing.assert_array_equal(fast_run.final["cluster"], plain.final["cluster"])
    np.testing.assert_array_equal(fast_run.final["liquid"], plain.final["liquid"])


def _vapour_rules(n_nodes, n_throats, rng, a=1e-4, prefactor=3.7e-10):
    """An IncrementalVapour's throat rules (_contributions) on a random graph (no solver)."""
    from types import SimpleNamespace

    from netmodel.vapour import IncrementalVapour

    rules = SimpleNamespace(t_u=rng.integers(0, n_nodes, n_throats),
                            t_w=rng.integers(0, n_nodes, n_throats), prefactor=prefactor,
                            network=SimpleNamespace(a=a))
    for name in ("_throat_terms", "_link_conductance", "_contributions"):
        method = getattr(IncrementalVapour, name)
        setattr(rules, name, lambda *args, _m=method: _m(rules, *args))
    return rules


def test_radius_tolerance_loops_equal_set_radiis_numpy_rules_bit_for_bit():
    """set_radii under a radius tolerance, compiled: the effective radii and the throats
    that changed (moved past the tolerance, back inside it, a nan, exactly at it), their
    air ends once each in increasing order (np.unique), and the change of A on them
    (_record_change: _contributions with the new radii, then minus with the old ones) in
    the same order, so that D sums the same terms."""
    rng = np.random.default_rng(11)
    n_nodes, n_throats, tolerance = 300, 1000, 2.0 ** -9  # a power of 2: exact steps
    rules = _vapour_rules(n_nodes, n_throats, rng)
    base = 1e-5 * rng.uniform(0.5, 1.5, n_throats)
    step = tolerance * rng.choice([0.0, 0.5, 1.0, 1.5, -2.0], n_throats)
    actual = base * (1 + step)
    actual[:5] = np.nan
    base[5:10], actual[5:10] = 2.0 ** -17, 2.0 ** -17 * (1 + tolerance)  # exactly at it
    current = np.where(rng.random(n_throats) < 0.5, base, actual)
    air = rng.random(n_nodes) < 0.6
    effective = np.empty(n_throats)
    changed = np.empty(n_throats, dtype=np.int64)
    changed = changed[:fast.tolerance_radii(actual, base, current, tolerance, effective,
                                            changed)]
    moved = np.abs(actual - base) > tolerance * base
    want = np.where(moved, actual, base)
    np.testing.assert_array_equal(effective, want)
    np.testing.assert_array_equal(changed, np.flatnonzero(want != current))
    assert 0 < changed.size < n_throats and moved.any() and (~moved).any()
    assert np.abs(actual - base)[5] == tolerance * base[5] and not moved[5]

    mark = np.zeros(n_nodes, dtype=np.uint8)
    ends = np.empty(2 * changed.size, dtype=np.int64)
    ends = ends[:fast.air_ends(changed, rules.t_u, rules.t_w, air.view(np.uint8), mark,
                               ends)]
    every = np.concatenate([rules.t_u[changed], rules.t_w[changed]])
    np.testing.assert_array_equal(ends, np.unique(every[air[every]]))
    assert not mark.any() and ends.size < every.size  # shared ends listed once

    size = 8 * changed.size
    rows, cols = np.empty(size, dtype=np.int64), np.empty(size, dtype=np.int64)
    values = np.empty(size)
    n = fast.radius_change(changed, rules.t_u, rules.t_w, effective, current,
                           air.view(np.uint8), rules.prefactor * np.pi,
                           2.0 * rules.network.a, rows, cols, values)
    r1, c1, v1 = rules._contributions(changed, air, effective)
    r0, c0, v0 = rules._contributions(changed, air, current)
    np.testing.assert_array_equal(rows[:n], np.concatenate([r1, r0]))
    np.testing.assert_array_equal(cols[:n], np.concatenate([c1, c0]))
    np.testing.assert_array_equal(values[:n], np.concatenate([v1, -v0]))
    au, aw = air[rules.t_u][changed], air[rules.t_w][changed]
    assert (au & aw).any() and (au & ~aw).any() and (~au & aw).any() and (~au & ~aw).any()


def test_fronts_and_the_updates_selection_equal_the_numpy_rules():
    """IncrementalVapour's fronts (_front_rows: the air end of each throat whose other end
    is liquid, np.unique of them) and _touch's selection (each node not in S joins once,
    in order, at the next position; those air in the kept factor give their factor row),
    compiled, on a random graph: the same nodes, positions and rows, the mark left 0."""
    rng = np.random.default_rng(12)
    n_nodes, n_throats = 400, 1200
    t_u, t_w = rng.integers(0, n_nodes, n_throats), rng.integers(0, n_nodes, n_throats)
    air = rng.random(n_nodes) < 0.6
    mark = np.zeros(n_nodes, dtype=np.uint8)
    out = np.empty(n_nodes, dtype=np.int64)
    fronts = out[:fast.front_nodes(t_u, t_w, air.view(np.uint8), mark, out)]
    want = np.unique(np.concatenate([t_u[air[t_u] & ~air[t_w]], t_w[~air[t_u] & air[t_w]]]))
    np.testing.assert_array_equal(fronts, want)
    assert not mark.any() and 0 < fronts.size < n_nodes

    compact = np.where(air, np.cumsum(air) - 1, -1)
    position = np.full(n_nodes, -1, dtype=np.int64)
    position[rng.choice(n_nodes, 30, replace=False)] = np.arange(30)  # already in S
    nodes = rng.integers(0, n_nodes, 200)  # with repeats
    expected_position, joined = position.copy(), []
    for node in nodes:  # the NumPy path's loop
        if expected_position[node] < 0:
            expected_position[node] = 30 + len(joined)
            joined.append(int(node))
    new, rows = np.empty(200, dtype=np.int64), np.empty(200, dtype=np.int64)
    n_new, n_rows = fast.join_update(nodes, position, 30, air.view(np.uint8), compact, new,
                                     rows)
    assert new[:n_new].tolist() == joined
    assert len(joined) < len(set(nodes.tolist())) < nodes.size  # some in S, some repeated
    assert rows[:n_rows].tolist() == [int(compact[node]) for node in joined if air[node]]
    assert 0 < n_rows < n_new
    np.testing.assert_array_equal(position, expected_position)
    # _joins: how many of them are not in S and air in the kept factor
    count = int(np.count_nonzero((position[nodes] < 0) & air[nodes]))
    assert fast.count_joins(nodes, position, air) == count
    first = nodes[air[nodes]][0]  # an air node at position 0 of S is in S: no join
    position[position == 0] = 1
    position[first] = 0
    count = int(np.count_nonzero((position[nodes] < 0) & air[nodes]))
    assert fast.count_joins(nodes, position, air) == count
    position[:] = -1
    assert fast.count_joins(nodes, position, air) == int(np.count_nonzero(air[nodes])) > count
    with pytest.raises(IndexError):
        fast.count_joins(np.array([n_nodes]), position, air)


def test_the_menisci_and_their_owners_equal_the_numpy_rule():
    """Interface.owned_menisci (one compiled pass) against Interface.menisci and the
    owners' gather, at every event of a run: the same arrays, values and dtypes; new
    arrays, so that the interface's next change leaves a pattern as it was; and each
    meniscus's vapour unknown in front (its air pore, or n_pores + its BL column; both
    kinds met)."""
    from netmodel.interface import Interface

    dm = DryingModel(small_scene(nx=14, ny=12))
    seen = []

    class Check:
        def on_advance(self, model, saturation_before, time_before_nd):
            pass

        def on_record(self, model, record):
            cluster = model.state.cluster.ravel()
            m, owner = model.interface.owned_menisci(model._radius, cluster)
            want = Interface.menisci(model.interface, model._radius)
            for name in ("liquid_pore", "air_pore", "bl_column", "radius", "key", "throat"):
                got, ref = getattr(m, name), getattr(want, name)
                assert got.dtype == ref.dtype and got.tobytes() == ref.tobytes(), name
                assert not np.shares_memory(got, getattr(model.interface, name, model._radius))
            np.testing.assert_array_equal(owner, cluster[want.liquid_pore])
            front = np.where(want.bl_column >= 0, cluster.size + want.bl_column, want.air_pore)
            assert m.front.dtype == front.dtype and np.array_equal(m.front, front)
            seen.append(len(m))
            bl.append(int(np.count_nonzero(want.bl_column >= 0)))

    bl = []
    dm.observers.append(Check())
    dm.run()
    assert len(seen) > 50 and max(seen) > 10 and min(seen) < max(seen)
    assert max(bl) > 0 and min(np.subtract(seen, bl)) < max(np.subtract(seen, bl))
    interface = dm.interface
    with pytest.raises(IndexError):  # a throat past the radii
        fast.menisci_arrays(interface.count, interface.throat, interface.liquid_pore,
                            interface.air_pore, interface.bl_column, dm._radius[:1],
                            dm.topology.key, dm.state.cluster.ravel())


def test_the_kernels_check_their_arrays_as_a_typed_memoryview_did():
    """netmodel._events takes its arrays by their data pointers (_arrays.pxi): an argument
    of another element type, not C-contiguous, of other dimensions, not an array, or an
    output that is read-only is refused with a ValueError naming it, before anything is
    written; a boolean array passes where uint8 is asked, and gives uint8's answer."""
    alive = np.array([True, False, True])
    deficit, threshold, q = np.array([1.0, 0.0, 2.0]), np.array([4.0, 1.0, 3.0]), np.ones(3)
    expected = fast.next_event(alive.view(np.uint8), deficit, threshold, q, FACTOR)
    assert fast.next_event(alive, deficit, threshold, q, FACTOR) == expected == (False, 2, 1.0)
    bad = {"deficit": [deficit.astype(np.float32), np.ones(6)[::2], deficit.reshape(3, 1),
                       [1.0, 0.0, 2.0]],
           "alive": [alive.astype(np.int64), alive.astype(np.int8)]}
    for name, values in bad.items():
        for value in values:
            args = {"alive": alive, "deficit": deficit}
            args[name] = value
            with pytest.raises(ValueError, match=rf"^{name}: "):
                fast.next_event(args["alive"], args["deficit"], threshold, q, FACTOR)
    out = np.zeros(3)
    out.flags.writeable = False
    owner = np.array([0, 0, 2])
    with pytest.raises(ValueError, match=r"^out: a writable array"):
        fast.cluster_rates(np.ones(3), np.ones(3), owner, 1.0, 1.0, 1.0, out)
    assert not out.any()
    with pytest.raises(ValueError, match=r"^d: a C-contiguous 2-D"):  # a matrix's order
        fast.add_changes(np.zeros((3, 3)).T[:, :2], np.arange(3), owner, owner, np.ones(3))
    d = np.zeros((3, 3))
    fast.add_changes(d, np.array([2, 1, 0]), owner, np.array([1, 1, 2]), np.array([1.0, 2.0, 4.0]))
    assert d.tolist() == [[4.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 3.0, 0.0]]


def test_the_split_rules_common_curvature_equals_the_numpy_rule_bit_for_bit():
    """netmodel.compiled.common_curvature (the split rule's union of menisci, compiled)
    against netmodel.meniscus.cluster_curvature on one cluster: the same number bit for
    bit over random unions (1 to 300 menisci, radii uniform or spread up to 90 %) and
    deficits inside (0, V*), just below V* (the square-root end, where the iteration
    bisects), tiny, at and past V*, zero and negative; and the split rule's shares with
    it equal the rule's own."""
    from netmodel.clusters import split_deficit
    from netmodel.meniscus import cluster_curvature, meniscus_volume

    rng = np.random.default_rng(21)
    cases = {"inside": 0, "at or past V*": 0, "none": 0}
    for trial in range(3000):
        m = int(rng.integers(1, 300))
        r = 1e-5 * (1 + rng.choice([0.0, 0.1, 0.5, 0.9]) * rng.uniform(-1, 1, m))
        v_star = meniscus_volume(2 / r.max(), r).sum()
        share = [rng.uniform(0, 1), rng.uniform(0.999999, 1.0), rng.uniform(0, 1e-9), 1.0, 1.5,
                 0.0, -0.2][trial % 7]
        d = v_star * share
        want = cluster_curvature(np.array([d]), np.zeros(m, dtype=np.int64), r, 1)[0]
        got = compiled.common_curvature(d, r)
        assert np.float64(got).tobytes() == want.tobytes(), (trial, m, share)
        cases["inside" if 0 < d < v_star else "none" if d <= 0 else "at or past V*"] += 1
    assert min(cases.values()) > 300
    part = rng.integers(0, 3, 200)
    r = 1e-5 * (1 + 0.5 * rng.uniform(-1, 1, 200))
    key = rng.permutation(200)
    remaining = 0.4 * meniscus_volume(2 / r.max(), r).sum()
    counts = np.bincount(part, minlength=3)
    np.testing.assert_array_equal(
        split_deficit(remaining, counts, part, r, key, 1e-15, compiled.common_curvature),
        split_deficit(remaining, counts, part, r, key, 1e-15))


def test_the_live_clusters_sums_are_numpys_bit_for_bit():
    """live_sum and live_liquid (the loop's sum of the live clusters' rates, and their
    liquid volume for the saturation; count_alive, their number) against np.sum of the same gathered values: every
    length from 0 to 600 live ids and a few long ones (NumPy's pairwise blocks of 8, of
    128 and their halves), values over ten decades of both signs, zeros of both signs,
    and a nan or an inf."""
    rng = np.random.default_rng(8)
    sizes = list(range(0, 601)) + [1000, 1023, 1024, 1025, 4099]
    for n_live in sizes:
        n_ids = n_live + int(rng.integers(0, 40))
        alive = np.zeros(n_ids, dtype=bool)
        alive[rng.permutation(n_ids)[:n_live]] = True
        q = rng.standard_normal(n_ids) * 10.0 ** rng.integers(-5, 5, n_ids)
        if n_live % 7 == 3:
            q[rng.integers(0, n_ids)] = rng.choice([0.0, -0.0, np.nan, np.inf])
        n_pores = rng.integers(0, 50, n_ids)
        deficit = rng.random(n_ids) * 1e-12
        assert np.float64(fast.live_sum(alive, q)).tobytes() == q[alive].sum().tobytes(), n_live
        assert fast.count_alive(alive) == n_live
        want = np.sum(n_pores[alive] * 3.3e-14 - deficit[alive])
        got = fast.live_liquid(alive, n_pores, deficit, 3.3e-14)
        assert np.float64(got).tobytes() == want.tobytes(), n_live
    zeros = -np.zeros(9)
    assert np.float64(fast.live_sum(np.ones(9, dtype=bool), zeros)).tobytes() == \
        zeros.sum().tobytes()


def test_the_split_flood_equals_the_python_flood():
    """DryingModel._split's flood, compiled: on random lattices of cluster ids, from 2-4
    seeds in different parts of one cluster (and from seeds in one part, where the floods
    share it), the same marks, the same pores of each part in the order reached, and the
    same part left unfinished as the Python flood."""
    from scipy import ndimage

    from netmodel.drying import _flood_parts

    rng = np.random.default_rng(5)
    cases = 0
    for trial in range(300):
        ny, nx = rng.integers(1, 14), rng.integers(1, 14)
        liquid = rng.random((ny, nx)) < rng.uniform(0.4, 0.9)
        labels, count = ndimage.label(liquid)
        if count < 1:
            continue
        c = 7  # the cluster split: every liquid pore, whatever its component
        cluster = np.where(liquid, c, -1).astype(np.int64)
        cluster[liquid & (rng.random((ny, nx)) < 0.1)] = 3  # another cluster's pores
        parts = [np.flatnonzero((labels.ravel() == k) & (cluster.ravel() == c))
                 for k in range(1, count + 1)]
        parts = [p for p in parts if p.size]
        if trial % 5 == 0 and parts and parts[0].size >= 2:  # two seeds in one part
            seeds = rng.choice(parts[0], 2, replace=False).tolist()
        elif len(parts) >= 2:
            picked = rng.choice(len(parts), min(len(parts), rng.integers(2, 5)), replace=False)
            seeds = [int(rng.choice(parts[k])) for k in picked]
        else:
            continue
        capacity = int(np.count_nonzero(cluster == c))
        want_flat = cluster.ravel().copy()
        members, rest = _flood_parts(want_flat, c, seeds, ny, nx)
        got_flat = cluster.ravel().copy()
        flooded = np.full(len(seeds) * capacity, -9, dtype=np.int64)
        counts = np.empty(len(seeds), dtype=np.int64)
        got_rest = fast.split_flood(got_flat, c, np.array(seeds, dtype=np.int64), ny, nx,
                                    capacity, flooded, counts)
        assert got_rest == rest
        np.testing.assert_array_equal(got_flat, want_flat)
        for k in range(len(seeds)):
            np.testing.assert_array_equal(flooded[k * capacity:k * capacity + counts[k]],
                                          members[k])
        cases += 1
    assert cases > 150
    with pytest.raises(ValueError, match="seed"):  # a seed outside the cluster
        fast.split_flood(np.array([7, 3, 7], dtype=np.int64), 7, np.array([0, 1]), 1, 3, 3,
                         np.empty(6, dtype=np.int64), np.empty(2, dtype=np.int64))
    with pytest.raises(ValueError, match="seeds"):  # one seed is no split
        fast.split_flood(np.array([7, 7], dtype=np.int64), 7, np.array([0]), 1, 2, 2,
                         np.empty(2, dtype=np.int64), np.empty(1, dtype=np.int64))
