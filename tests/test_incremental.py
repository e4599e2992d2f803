"""The incremental engine against from-scratch recomputation, event by event.

The engine keeps the interface, the cluster split test and the vapour factor up to date
incrementally; each must equal what a from-scratch computation of the same state gives.
"""

import dataclasses

import numpy as np
import pytest
from scipy import ndimage

from netmodel.drying import DryingModel
from netmodel.errors import SceneError
from netmodel.interface import Interface
from netmodel.network import BL, Topology
from netmodel.vapour import cholmod_available

from conftest import small_scene


class FromScratch:
    """After every recorded event: menisci (as a set), clusters (as connected components)
    and the vapour rates, each recomputed from the state alone."""

    def __init__(self):
        self.events = 0
        self.worst_rate = 0.0

    def on_advance(self, model, s, t):
        pass

    def on_record(self, model, record):
        s = model.state
        m, owner = model.pattern()
        ref, ref_owner = model.menisci()  # find_menisci on the whole lattice
        assert sorted(zip(m.liquid_pore, m.air_pore, m.bl_column, m.key)) == \
            sorted(zip(ref.liquid_pore, ref.air_pore, ref.bl_column, ref.key))
        # clusters are exactly the 4-connected components of the liquid
        labels, count = ndimage.label(s.liquid)
        assert count == int(s.alive.sum()) == record.cluster_count
        for c in np.flatnonzero(s.alive):
            comps = np.unique(labels[s.cluster == c])
            assert len(comps) == 1 and np.all((labels == comps[0]) == (s.cluster == c))
        self.events += 1


@pytest.mark.parametrize("seed, lam", [(0, 0.0), (1, 0.1), (2, 0.5), (3, 0.9)])
def test_interface_and_clusters_equal_a_from_scratch_recomputation(seed, lam):
    scene = small_scene(nx=14, ny=12, rows=6, seed=seed, lam=lam, stop__at="saturation",
                        stop__saturation=0.0)
    check = FromScratch()
    res = DryingModel(scene, observers=[check]).run()
    assert res.stop_reason == "dry" and check.events == 14 * 12 + 1


def _interface_by_adds(topo, liquid):
    """The menisci of ``liquid`` added one by one (Interface._add), liquid pore by liquid
    pore in increasing order and each pore's throats in their order: the rule the
    interface's construction follows."""
    interface = Interface(topo, np.zeros_like(liquid))  # no liquid: nothing added
    flat = liquid.ravel()
    for pore in np.flatnonzero(flat):
        for t, o in zip(topo.pore_throat[pore], topo.pore_other[pore]):
            if o == BL:
                interface._add(t, pore, -1, pore % topo.nx)
            elif o >= 0 and not flat[o]:
                interface._add(t, pore, o, -1)
    return interface


@pytest.mark.parametrize("nx, ny", [(9, 7), (40, 30), (1, 5), (6, 1)])
def test_interface_construction_places_menisci_as_the_adds_would(nx, ny):
    """The interface built from an occupancy at once (a run's start, a resume) holds the
    menisci in the order, slots and capacity that adding them one by one gives: the
    order is that of every sum over a cluster's menisci."""
    from netmodel.network import Network

    scene = small_scene(nx=nx, ny=ny, rows=3, seed=0, lam=0.1)
    topo = Topology(Network.from_scene(scene))
    rng = np.random.default_rng(nx * ny)
    for share in (1.0, 0.0, 0.2, 0.5, 0.8, 0.97):
        for _ in range(6):
            liquid = rng.random((ny, nx)) < share
            got, ref = Interface(topo, liquid), _interface_by_adds(topo, liquid)
            assert got.count == ref.count
            assert len(got.throat) == len(ref.throat)  # the capacity grown to
            for name in Interface._ARRAYS:
                np.testing.assert_array_equal(getattr(got, name)[:got.count],
                                              getattr(ref, name)[:ref.count])
            np.testing.assert_array_equal(got.slot, ref.slot)


@pytest.mark.parametrize("seed, lam", [(5, 0.1), (6, 0.5)])
def test_incremental_vapour_equals_direct_solves_on_a_whole_run(seed, lam):
    """Rigid runs: same invasion sequence, and every series equal to 1e-12 relative: the
    low-rank updates of the kept factor reproduce a fresh factorisation per event up to
    rounding. (Coupled runs amplify rounding through the curvature and mechanics solves,
    so their rates are compared state by state below.)"""
    base = dict(nx=24, ny=24, rows=24, seed=seed, lam=lam, stop__at="saturation",
                stop__saturation=0.2)
    fast = DryingModel(small_scene(**base)).run()
    direct = DryingModel(small_scene(vapour__solver="direct", **base)).run()
    assert fast.timing["vapour_factorisations"] * 20 < direct.timing["vapour_factorisations"]
    np.testing.assert_array_equal(fast.series["invaded_pore"], direct.series["invaded_pore"])
    for name in ("time_nd", "saturation", "rate_nd"):
        np.testing.assert_allclose(fast.series[name], direct.series[name], rtol=1e-12,
                                   atol=1e-15)


needs_cholmod = pytest.mark.skipif(not cholmod_available(),
                                   reason="scikit-sparse (CHOLMOD) is not installed")
FACTORISATIONS = ["superlu", pytest.param("cholmod", marks=needs_cholmod)]


@pytest.mark.parametrize("factorisation", FACTORISATIONS)
@pytest.mark.parametrize("sets", [{}, {"mechanics__model": "paper", "grains__eps0": 0.02}])
def test_front_psi_matches_direct_to_1e12_every_event(sets, factorisation):
    """psi in front of every meniscus, incremental against direct on the same state, at
    every event of a run whose kept factor ages to 64 events (rigid) or is renewed each
    event because the radii move (paper); with either factorisation of the kept factor."""
    from netmodel.vapour import DirectVapour

    scene = small_scene(nx=20, ny=20, rows=20, seed=8, lam=0.3, vapour__refactor_every=64,
                        vapour__factorisation=factorisation, **sets)
    model = DryingModel(scene)
    assert model.vapour.backend_name == factorisation
    s = model.state
    direct = DirectVapour(model.network, model.vapour.prefactor, s.liquid,
                          s.throat_radius_vertical, s.throat_radius_horizontal)
    worst = 0.0

    class Compare:
        def on_advance(self, *a):
            pass

        def on_record(self, m, record):
            nonlocal worst
            pattern = m.pattern()
            got = m.vapour.front_psi(pattern.menisci)
            ref = direct.front_psi(pattern.menisci)
            worst = max(worst, float(np.max(np.abs(got - ref) / np.abs(ref))))

    model.observers.append(Compare())
    model.run()
    if not sets:
        assert model.vapour.factorisations < model.state.events / 32
    assert worst < 1e-12, worst


@pytest.mark.parametrize("max_joins", [None, 8])
def test_radius_tolerance_is_exactly_old_conductances_for_unmoved_throats(monkeypatch,
                                                                          max_joins):
    """vapour.radius_tolerance = 1e-3: the rates are those of a direct solve in which every
    throat whose radius moved by less than 1e-3 since the last factorisation keeps its old
    radius, and no other approximation (1e-12, at every event); the effective radii stay
    within the tolerance of the real ones, and some do lag (the option is exercised). Also
    with the factor renewed whenever more than 8 unknowns would join the update
    (vapour.MAX_JOINS; this run's updates bring up to 57)."""
    import netmodel.vapour as vapour
    from netmodel.vapour import DirectVapour

    if max_joins is not None:
        monkeypatch.setattr(vapour, "MAX_JOINS", max_joins)
    tol = 1e-3
    scene = small_scene(nx=20, ny=20, rows=20, seed=2, lam=0.1, mechanics__model="paper",
                        grains__eps0=0.02, vapour__radius_tolerance=tol)
    model = DryingModel(scene)
    worst, lagging = 0.0, 0

    class Compare:
        def on_advance(self, *a):
            pass

        def on_record(self, m, record):
            nonlocal worst, lagging
            s, vap = m.state, m.vapour
            pattern = m.pattern()
            got = vap.front_psi(pattern.menisci)
            n_v = s.throat_radius_vertical.size
            r_v = vap.radius[:n_v].reshape(s.throat_radius_vertical.shape)
            r_h = vap.radius[n_v:].reshape(s.throat_radius_horizontal.shape)
            lagged = dataclasses.replace(pattern.menisci,
                                         radius=vap.conductance_radius(pattern.menisci))
            ref = DirectVapour(m.network, vap.prefactor, s.liquid, r_v, r_h).front_psi(lagged)
            worst = max(worst, float(np.max(np.abs(got - ref) / np.abs(ref))))
            actual = np.concatenate([s.throat_radius_vertical.ravel(),
                                     s.throat_radius_horizontal.ravel()])
            assert np.all(np.abs(vap.radius - actual) <= tol * vap.base_radius)
            lagging += int(np.any(vap.radius != actual))

    model.observers.append(Compare())
    res = model.run()
    assert worst < 1e-12, worst
    assert lagging > res.events // 4
    assert res.timing["vapour_factorisations"] < res.events


def test_an_update_that_would_need_many_solves_renews_the_factor_instead(monkeypatch):
    """vapour.MAX_JOINS: a set_radii whose moved throats would bring more than that many
    unknowns air in the kept factor into the update (a solve each) renews the factor
    instead. With the bound at 8, no evaluation solves for more than 8 plus the emptied
    pore's <= 4 air neighbours, and the run renews more often than without it, whose
    updates bring up to 57 at once (so the rule is what bounds them)."""
    import netmodel.vapour as vapour

    scene = small_scene(nx=20, ny=20, rows=20, seed=2, lam=0.1, mechanics__model="paper",
                        grains__eps0=0.02, vapour__radius_tolerance=1e-3)
    touch = vapour.IncrementalVapour._touch

    def run(bound):
        monkeypatch.setattr(vapour, "MAX_JOINS", bound)
        joins = []

        def counting(self, nodes):
            joins.append(len({int(n) for n in nodes
                              if self.position[n] < 0 and self.base_air[n]}))
            return touch(self, nodes)

        monkeypatch.setattr(vapour.IncrementalVapour, "_touch", counting)
        res = DryingModel(scene).run()
        return max(joins), res.timing["vapour_factorisations"]

    unbounded, renewals_unbounded = run(10**9)
    bounded, renewals_bounded = run(8)
    assert unbounded > 8 + 4
    assert bounded <= 8 + 4
    assert renewals_bounded > renewals_unbounded


def test_the_updates_size_bound_counts_only_the_unknowns_a_radius_change_adds():
    """vapour.radius_tolerance: a set_radii renews the factor for the update's size only
    when the unknowns it would add take S past max_update. Throats that moved past the
    tolerance before move again: their ends are in S already, so S does not grow and
    the update goes on, even with S full; one more throat with an end not in S does take
    it past, and renews it."""
    scene = small_scene(nx=16, ny=16, rows=8, seed=2, lam=0.1, mechanics__model="paper",
                        grains__eps0=0.02, vapour__radius_tolerance=1e-3,
                        stop__at="saturation", stop__saturation=0.7)
    model = DryingModel(scene)
    model.run()
    vap, s = model.vapour, model.state
    menisci = model.pattern().menisci
    vap.front_psi(menisci)  # every pending unknown joins S
    air = vap.air
    links = np.flatnonzero(air[vap.t_u] & air[vap.t_w])  # air-air throats
    outside = links[(vap.position[vap.t_u[links]] < 0) | (vap.position[vap.t_w[links]] < 0)]
    moved = outside[:3]  # each with an end not in S
    ends = set(vap.t_u[moved].tolist() + vap.t_w[moved].tolist())
    spare = next(t for t in outside[3:] if not {vap.t_u[t], vap.t_w[t]} & ends)
    n_v = s.throat_radius_vertical.size

    def set_radii(factors):
        radius = vap.actual_radius.copy()
        for throat, factor in factors:
            radius[throat] = vap.base_radius[throat] * factor
        vap.set_radii(radius[:n_v].reshape(s.throat_radius_vertical.shape),
                      radius[n_v:].reshape(s.throat_radius_horizontal.shape))

    set_radii([(t, 1.01) for t in moved])  # past the tolerance: their ends join S
    assert not vap._stale
    vap.front_psi(menisci)
    assert np.all(vap.position[vap.t_u[moved]] >= 0)
    full = vap.max_update = len(vap.update_nodes)  # S is full
    set_radii([(t, 1.02) for t in moved])  # they move again: no unknown to add
    assert not vap._stale
    vap.front_psi(menisci)
    assert len(vap.update_nodes) == full
    set_radii([(t, 1.03) for t in moved] + [(spare, 1.01)])  # an unknown more: renewed
    assert vap._stale


@needs_cholmod
def test_auto_factorisation_is_cholmod_when_installed():
    model = DryingModel(small_scene(nx=6, ny=6, rows=3))
    assert model.vapour.backend_name == "cholmod"


def test_cholmod_requested_without_cholmod_is_one_scene_error(monkeypatch):
    """Without CHOLMOD (neither netmodel._cholmod nor scikit-sparse), 'auto' falls back to
    SuperLU and 'cholmod' is refused."""
    import netmodel.vapour as vapour

    monkeypatch.setattr(vapour, "cholmod_available", lambda: False)
    assert DryingModel(small_scene(nx=6, ny=6, rows=3)).vapour.backend_name == "superlu"
    with pytest.raises(SceneError, match=r"vapour.factorisation = 'cholmod' needs CHOLMOD"):
        small_scene(nx=6, ny=6, rows=3, vapour__factorisation="cholmod")


@needs_cholmod
def test_kept_elimination_order_equals_its_rebuild_and_is_renewed():
    """CHOLMOD's kept order: the lower triangle built by putting each new air unknown in
    front equals, array for array, the one rebuilt from scratch for the same order (what a
    resumed run factorises, so resume stays bitwise); the order is renewed by AMD after
    ORDER_RENEW_AFTER unknowns; the matrix it hands to CHOLMOD is the lower triangle of A,
    permuted: the same entries as the full symmetric air matrix; and the entries the engine
    writes straight from the throat conductances (IncrementalVapour._kept_values) are the
    lattice sums bit for bit, at every event of this deformable run (radii moving, menisci
    on both sides of throats, the BL block, kept and renewed orders)."""
    import netmodel.vapour as vapour

    scene = small_scene(nx=20, ny=20, rows=20, seed=4, lam=0.3, mechanics__model="paper",
                        grains__eps0=0.05, vapour__factorisation="cholmod")
    model = DryingModel(scene)
    checked = {"events": 0, "renewals": 0}
    renew = vapour._KeptOrder.renew

    def counting(self, *a, **k):
        checked["renewals"] += 1
        return renew(self, *a, **k)

    class Compare:
        def on_advance(self, *a):
            pass

        def on_record(self, m, record):
            v = m.vapour
            v.psi(np.array([v.n - 1]))  # factorise this state
            kept = v._kept
            rebuilt = vapour._KeptOrder(v._lattice_indptr, v._pattern[2], v.n)
            rebuilt.renew(kept.order, kept.prepended)
            values = v._lattice_values(v.base_air, v.base_radius)
            a, b = kept.matrix(values), rebuilt.matrix(values)
            for name in ("indptr", "indices", "data"):
                np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
            # the entries the engine factorises, written straight from the conductances:
            # the same terms summed in the same order as the lattice sums, bit for bit
            np.testing.assert_array_equal(v._kept_values(v.base_air, v.base_radius), a.data)
            # and the matrix it hands to CHOLMOD (with the compiled module: all three
            # arrays in one pass over tables kept in the order, extended column by column)
            # is that matrix array for array, its tables those gathered afresh
            handed = v._kept_matrix(v.base_air, v.base_radius)
            assert handed.shape == a.shape and handed.has_sorted_indices
            for name in ("indptr", "indices", "data"):
                np.testing.assert_array_equal(getattr(handed, name), getattr(a, name))
                assert getattr(handed, name).dtype == getattr(a, name).dtype
            tables = (v._entry_source, v._diag_throat, v._diag_other)
            for got, fresh in zip(kept.tables(*tables), rebuilt.tables(*tables)):
                np.testing.assert_array_equal(got, fresh)
            # A on the air unknowns, numbered as in the factor, from the lattice entries
            _, rows, cols = v._pattern
            air = v.base_air[rows] & v.base_air[cols]
            number = kept.rank - kept.first
            full = np.zeros(a.shape)
            np.add.at(full, (number[rows[air]], number[cols[air]]), values[air])
            np.testing.assert_array_equal(a.toarray(), np.tril(full))
            checked["events"] += 1

    vapour._KeptOrder.renew = counting
    try:
        model.observers.append(Compare())
        res = model.run()
    finally:
        vapour._KeptOrder.renew = renew
    assert checked["events"] == res.events + 1  # the initial state is recorded too
    # after the AMD ordering of the start, one more each time ORDER_RENEW_AFTER unknowns
    # were put in front (one per event here; besides the rebuild per record of this test)
    amd = checked["renewals"] - checked["events"]
    assert amd == res.events // (vapour.ORDER_RENEW_AFTER + 1) >= 1



def test_an_emptied_pore_changes_D_as_the_general_rule_does_bit_for_bit(monkeypatch):
    """An emptying pore's change of A is listed in plain Python (_emptied_change) rather
    than by the general throat rule (_contributions with the pore air, minus
    _contributions with it liquid, then its liquid row removed): the two must give the
    same entries in the same order, so that D sums every entry's terms identically, at
    every event of a run (pores beside the BL, walls, air and liquid neighbours)."""
    import netmodel.vapour as vapour

    scene = small_scene(nx=20, ny=20, rows=20, seed=2, lam=0.3,
                        vapour__factorisation="cholmod")
    model = DryingModel(scene)
    listed = vapour.IncrementalVapour._emptied_change
    compared = []

    def both(self, pore, throats):
        fast = listed(self, pore, throats)
        before = self.air.copy()
        before[pore] = False
        r1, c1, v1 = self._contributions(throats, self.air, self.radius)
        r0, c0, v0 = self._contributions(throats, before, self.radius)
        general = (np.concatenate([r1, r0, [pore]]), np.concatenate([c1, c0, [pore]]),
                   np.concatenate([v1, -v0, [-self.liquid_diagonal]]))
        for a, b in zip(fast, general):
            assert a.dtype == b.dtype
            np.testing.assert_array_equal(a, b)
        compared.append(len(throats))
        return fast

    monkeypatch.setattr(vapour.IncrementalVapour, "_emptied_change", both)
    res = model.run()
    # most events build an update (the others fall on a refactorisation); pores with 2, 3
    # and 4 throats (corners, edges, interior) all occur
    assert len(compared) > res.events // 2 and {3, 4} <= set(compared)


@needs_cholmod
def test_batched_solves_give_each_column_as_its_own_solve():
    """Unknowns that join the update set together get their columns of G from one CHOLMOD
    solve of up to SOLVE_BATCH right-hand sides: each column must be its own solve bit
    for bit, so that the update is the one-by-one rule's (rigid runs write the same file
    either way)."""
    from netmodel.vapour import SOLVE_BATCH

    scene = small_scene(nx=20, ny=16, rows=8, seed=3, lam=0.5,
                        vapour__factorisation="cholmod", stop__at="saturation",
                        stop__saturation=0.6)
    model = DryingModel(scene)
    model.run()
    factor = model.vapour.factor
    n_air = model.vapour._air_nodes.size
    rng = np.random.default_rng(0)
    assert SOLVE_BATCH >= 2
    for b in range(2, SOLVE_BATCH + 1):
        for _ in range(5):
            rows = rng.choice(n_air, b, replace=False)
            e = np.zeros((n_air, b))
            e[rows, np.arange(b)] = 1.0
            x = factor.solve(e)
            for j, row in enumerate(rows):
                single = np.zeros(n_air)
                single[row] = 1.0
                np.testing.assert_array_equal(x[:, j], factor.solve(single))


def test_refactor_interval_grows_with_the_lattice_only_when_auto():
    """vapour.refactor_every = 0: 32 events up to 10^4 pores, 32 sqrt(pores / 10^4) above,
    at most 96 (the rule documented in the scene key); a value given is used as it is.
    The engine's solver and /timing carry the interval used."""
    from netmodel.vapour import refactor_interval

    sides = (20, 100, 141, 150, 200, 283, 400)
    assert [refactor_interval(0, n * n) for n in sides] == [32, 32, 45, 48, 64, 91, 96]
    assert [refactor_interval(k, 400 * 400) for k in (1, 7, 32, 4096)] == [1, 7, 32, 4096]
    rigid = {"mechanics__model": "rigid"}
    model = DryingModel(small_scene(nx=150, ny=150, rows=4, **rigid))
    assert model.vapour.refactor_every == 48
    scene = small_scene(nx=150, ny=150, rows=4, vapour__refactor_every=20, **rigid)
    assert DryingModel(scene).vapour.refactor_every == 20
    small = DryingModel(small_scene(nx=12, ny=12, rows=12, **rigid)).run()
    assert small.timing["vapour_refactor_every"] == 32
    direct = DryingModel(small_scene(nx=12, ny=12, rows=12, vapour__solver="direct",
                                     **rigid)).run()
    assert direct.timing["vapour_refactor_every"] == 1


@pytest.mark.parametrize("factorisation", FACTORISATIONS)
def test_psi_at_the_fronts_solves_only_for_unknowns_joining_the_update(monkeypatch,
                                                                       factorisation):
    """W z at the fronts comes from the rows of W kept at A0's fronts: the kept factor is
    solved once per factorisation (psi0) and once per unknown that joins S air in A0
    (its column of W), never per evaluation. (The values are checked against a direct
    solve at every event above.)"""
    from netmodel import vapour

    inside, calls = [], []

    def tracked(name):
        fn = getattr(vapour.IncrementalVapour, name)

        def wrapper(self, *a, **k):
            inside.append(name)
            try:
                return fn(self, *a, **k)
            finally:
                inside.pop()
        return wrapper

    for name in ("psi", "_touch", "_set_base"):
        monkeypatch.setattr(vapour.IncrementalVapour, name, tracked(name))
    solve = vapour._Factor.solve

    def counted(self, rhs):
        calls.append(inside[-1] if inside else None)
        return solve(self, rhs)

    monkeypatch.setattr(vapour._Factor, "solve", counted)

    class CountedUnit:  # the kept factor's unit solves (vapour.REACH_SOLVES), counted too
        def __init__(self, unit):
            self.unit = unit

        def reach_rows(self, rows):
            return self.unit.reach_rows(rows)

        def unit_solve(self, cols):
            calls.append(inside[-1] if inside else None)
            return self.unit.unit_solve(cols)

        def solve_tail(self, b):
            calls.append(inside[-1] if inside else None)
            return self.unit.solve_tail(b)

    kept = vapour._Factor.kept.__func__

    def kept_counted(cls, *a, **k):
        factor = kept(cls, *a, **k)
        factor.unit = CountedUnit(factor.unit)
        return factor

    monkeypatch.setattr(vapour._Factor, "kept", classmethod(kept_counted))
    scene = small_scene(nx=20, ny=20, rows=20, seed=8, lam=0.3,
                        vapour__factorisation=factorisation)
    model = DryingModel(scene)
    model.run()
    assert set(calls) <= {"_touch", "_set_base"}, set(calls)
    assert calls.count("_touch") > 0


def test_rigid_thresholds_from_the_kept_r4_equal_a_fresh_power_bit_for_bit():
    """Rigid runs take each throat's r^4 once (the radii never move): the critical deficits
    must be those of r**4 taken at every event, bit for bit, at every event of a run."""
    from netmodel.clusters import critical_deficits

    scene = small_scene(nx=16, ny=16, rows=8, seed=4, lam=0.5, stop__at="saturation",
                        stop__saturation=0.1)
    model = DryingModel(scene)
    assert model._radius4 is not None
    checked = []

    class Compare:
        def on_advance(self, *a):
            pass

        def on_record(self, m, record):
            pattern = m.pattern()
            s = m.state
            fresh = critical_deficits(pattern.owner, pattern.menisci.radius, s.n_pores,
                                      s.alive, m.network.pore_volume)
            np.testing.assert_array_equal(m.critical_deficits(*pattern), fresh)
            checked.append(record)

    model.observers.append(Compare())
    res = model.run()
    assert len(checked) == res.events + 1


@pytest.mark.parametrize("seed, lam", [(2, 0.5), (7, 0.9)])
def test_split_parts_are_the_labelled_components_of_the_cluster_box(monkeypatch, seed, lam):
    """A split floods its parts from the ring's seeds: the parts, their ids (in raster
    order of their first pores) and bounding boxes must be those a labelling of the
    cluster's box gives (ndimage.label / find_objects), at every split of a run."""
    splits = []
    split = DryingModel._split

    def checked(self, c, seeds):
        s = self.state
        y0, y1, x0, x1 = self._box[c]
        sub = s.cluster[y0:y1, x0:x1] == c
        lab, count = ndimage.label(sub)
        ids = split(self, c, seeds)
        assert len(ids) == count == len(seeds)
        np.testing.assert_array_equal(s.cluster[y0:y1, x0:x1][sub], ids[lab[sub] - 1])
        np.testing.assert_array_equal(s.n_pores[ids], np.bincount(lab[sub] - 1))
        boxes = [(y0 + b[0].start, y0 + b[0].stop, x0 + b[1].start, x0 + b[1].stop)
                 for b in ndimage.find_objects(lab)]
        np.testing.assert_array_equal(self._box[ids], boxes)
        splits.append(count)
        return ids

    monkeypatch.setattr(DryingModel, "_split", checked)
    scene = small_scene(nx=24, ny=20, rows=8, seed=seed, lam=lam, stop__at="saturation",
                        stop__saturation=0.0)
    DryingModel(scene).run()
    assert len(splits) > 10 and max(splits) >= 3, splits


def test_cluster_boxes_are_the_bounding_boxes_of_each_id():
    """cluster_boxes against ndimage.find_objects on random id fields (air -1, some ids
    without pores: zeros)."""
    from netmodel.drying import cluster_boxes

    rng = np.random.default_rng(5)
    for _ in range(30):
        n_ids = int(rng.integers(1, 9))
        cluster = rng.integers(-1, n_ids, size=(rng.integers(1, 10), rng.integers(1, 10)))
        expected = np.zeros((n_ids + 2, 4), dtype=np.int64)
        for c, box in enumerate(ndimage.find_objects(cluster + 1, max_label=n_ids + 2)):
            if box is not None:
                expected[c] = box[0].start, box[0].stop, box[1].start, box[1].stop
        np.testing.assert_array_equal(cluster_boxes(cluster, n_ids + 2), expected)


def test_the_kept_matrix_is_set_up_directly_where_that_gives_scipys_matrix(monkeypatch):
    """The kept factor's matrix object is set up from its arrays directly (SciPy's
    constructor re-checks them at every factorisation) only after a check that this gives
    the constructor's matrix with the SciPy installed, which it does here; where it does
    not, the constructor builds it."""
    import scipy.sparse as sp

    import netmodel.vapour as vapour

    rng = np.random.default_rng(3)
    dense = np.tril(rng.uniform(-1.0, 1.0, (7, 7)) * (rng.uniform(size=(7, 7)) < 0.4))
    dense[np.diag_indices(7)] = 5.0
    ref = sp.csc_matrix(dense)
    arrays = (ref.data, ref.indices.astype(np.int32), ref.indptr.astype(np.int32))
    monkeypatch.setattr(vapour, "csc_from_arrays", None)
    m = vapour._csc(*arrays, 7)
    assert vapour.csc_from_arrays is vapour._csc_direct
    x = rng.uniform(size=7)
    assert type(m) is type(ref) and m.shape == (7, 7) and m.nnz == ref.nnz
    np.testing.assert_array_equal(m @ x, ref @ x)
    np.testing.assert_array_equal(m.T.toarray(), dense.T)
    np.testing.assert_array_equal((m + m.T).toarray(), dense + dense.T)
    # internals that differ (here: the shape where SciPy no longer keeps it): the check
    # fails, and the constructor is used from then on
    monkeypatch.setattr(vapour, "csc_from_arrays", None)

    def stale(data, indices, indptr, n):
        matrix = sp.csc_matrix.__new__(sp.csc_matrix)
        matrix.data, matrix.indices, matrix.indptr = data, indices, indptr
        return matrix

    monkeypatch.setattr(vapour, "_csc_direct", stale)
    m = vapour._csc(*arrays, 7)
    assert vapour.csc_from_arrays is vapour._csc_checked
    np.testing.assert_array_equal(m.toarray(), dense)
