"""The kept vapour factor through netmodel._cholmod (CHOLMOD's C interface) against
scikit-sparse's, and the symbolic analysis begun early on a thread of its own.

Both routes make the same CHOLMOD calls with the same parameters (simplicial LDL', the
given order, no postorder), so the factor must be the same numbers: every solve equal bit
for bit, every run writing the same series. The early analysis extends the kept order
when a pore empties instead of at the factorisation; whatever happens in between (another
pore, a checkpoint) must leave the answers and the saved state as they would be without
it.
"""

import os
from types import SimpleNamespace

import numpy as np
import pytest

from conftest import small_scene
from netmodel import compiled, vapour
from netmodel.drying import DryingModel

if compiled.cholmod is None and os.environ.get("NETMODEL_REQUIRE_COMPILED") == "1":
    raise RuntimeError("netmodel._cholmod is not built (setup.py), and this run requires it")
pytestmark = pytest.mark.skipif(compiled.cholmod is None or not vapour.cholmod_available(),
                                reason="netmodel._cholmod or scikit-sparse is not built")


class CountingCholmod:
    """netmodel._cholmod with its analyses counted (``background``: begun on a thread)."""

    def __init__(self):
        self.module, self.analyses, self.background = compiled.cholmod, 0, 0
        self.last_background = False  #: was the last analysis begun on a thread?

    def __getattr__(self, name):
        return getattr(self.module, name)

    def analyse(self, indptr, indices, n, background=False):
        self.analyses += 1
        self.background += bool(background)
        self.last_background = bool(background)
        return self.module.analyse(indptr, indices, n, background)


def _run(scene, route, monkeypatch):
    """The result of ``scene`` with the kept factor through ``route`` (sksparse, binding,
    background), and the counting module (None for sksparse)."""
    with monkeypatch.context() as m:
        counting = None
        if route == "sksparse":
            m.setattr(compiled, "cholmod", None)
        else:
            counting = CountingCholmod()
            m.setattr(compiled, "cholmod", counting)
        m.setattr(vapour, "WORK_AHEAD", route == "background")
        return DryingModel(scene).run(), counting


def _same_result(a, b):
    assert a.series.keys() == b.series.keys()
    for name in a.series:
        np.testing.assert_array_equal(a.series[name], b.series[name], err_msg=name)
    for name in ("liquid", "cluster"):
        np.testing.assert_array_equal(a.final[name], b.final[name])
    if a.mechanics is not None:
        for name in a.mechanics:
            np.testing.assert_array_equal(a.mechanics[name], b.mechanics[name], err_msg=name)


def test_the_binding_solves_as_scikit_sparses_factor_bit_for_bit():
    """The kept matrices of a deformable run (every 7th factorisation: kept orders, renewed
    ones, 100 to 400 air unknowns, the BL block): one right-hand side and three at once
    give the same numbers through both; the three columns of one solve are each their
    own solve (SOLVE_BATCH relies on it)."""
    from sksparse.cholmod import cholesky

    matrices = _kept_matrices()
    assert len(matrices) > 20
    rng = np.random.default_rng(1)
    for matrix in matrices:
        n = matrix.shape[0]
        theirs = cholesky(matrix, mode="simplicial", ordering_method="natural")
        ours = compiled.cholmod.analyse(matrix.indptr, matrix.indices, n)
        ours.factorise(matrix.data)
        b, B = rng.random(n), rng.random((n, 3))
        np.testing.assert_array_equal(ours.solve(b), theirs(b))
        np.testing.assert_array_equal(ours.solve(B), theirs(B))
        for j in range(3):
            np.testing.assert_array_equal(ours.solve(B)[:, j], ours.solve(B[:, j]))


def _kept_matrices(every: int = 7):
    """Every ``every``-th kept matrix of a 20 x 20 deformable run (kept orders, renewed
    ones, 100 to 400 air unknowns, the BL block), as scipy CSC lower triangles."""
    scene = small_scene(nx=20, ny=20, rows=20, seed=4, lam=0.3, mechanics__model="paper",
                        grains__eps0=0.05)
    model = DryingModel(scene)
    matrices = []
    kept_factor = vapour.IncrementalVapour._kept_factor

    def keep(self, air, radius, symbolic=None):
        if self.factorisations % every == 0:
            matrices.append(self._kept_matrix(air, radius).copy())
        return kept_factor(self, air, radius, symbolic)

    vapour.IncrementalVapour._kept_factor = keep
    try:
        model.run()
    finally:
        vapour.IncrementalVapour._kept_factor = kept_factor
    return matrices


def test_unit_solves_are_the_whole_solves_at_the_rows_they_give():
    """Factor.unit_solve (the forward solve on the columns' paths, the backward one on the
    ancestors of the rows asked for, in CHOLMOD's groups of columns): at every row asked
    for so far and every column solved so far, the numbers of a whole solve of the unit
    vectors, bit for bit, for one, two and three columns, over a sequence of calls whose
    rows grow (the workspace cleared in between); the factors take columns in groups of
    one, two and three both ways, so each group's arithmetic is compared."""
    rng = np.random.default_rng(5)
    sizes = np.zeros((2, 3), dtype=int)
    for matrix in _kept_matrices(every=11):
        n = matrix.shape[0]
        factor = compiled.cholmod.analyse(matrix.indptr, matrix.indices, n)
        factor.factorise(matrix.data)
        sizes += np.array(factor.groups())
        asked = rng.choice(n, size=n // 10, replace=False)
        factor.reach_rows(asked)
        given = set(asked.tolist())
        for call in range(12):
            m = call % 3 + 1
            cols = rng.choice(n, size=m, replace=False)
            if call % 4 == 3:  # later rows asked for: their ancestors join the backward set
                more = rng.choice(n, size=5, replace=False)
                factor.reach_rows(more)
                given.update(more.tolist())
            given.update(cols.tolist())
            x = factor.unit_solve(cols)
            e = np.zeros((n, m))
            e[cols, np.arange(m)] = 1.0
            whole = factor.solve(e)
            rows = np.array(sorted(given))
            np.testing.assert_array_equal(x[rows, :m], whole[rows], err_msg=f"call {call}")
    assert (sizes > 0).all(), sizes  # every group size, forward and backward, was met


def test_a_solve_begun_at_the_first_nonzero_is_the_whole_solve():
    """Factor.solve_tail (the forward solve begun at the group of b's first nonzero row,
    CHOLMOD's backward solve): the numbers of solve, bit for bit, for b zero but at the
    factor's last rows (psi0's BL cells), zero up to a row anywhere (its group found
    across chained columns: rows at every place in the factor's chains), and b with no
    leading zero or all zero."""
    rng = np.random.default_rng(7)
    for matrix in _kept_matrices(every=13):
        n = matrix.shape[0]
        factor = compiled.cholmod.analyse(matrix.indptr, matrix.indices, n)
        factor.factorise(matrix.data)
        for first in [0, n - 20, n - 1, *rng.integers(0, n, 6).tolist()]:
            b = rng.uniform(0.5, 2.0, n)
            b[:first] = 0.0
            np.testing.assert_array_equal(factor.solve_tail(b), factor.solve(b))
        np.testing.assert_array_equal(factor.solve_tail(np.zeros(n)), np.zeros(n))
    with pytest.raises(ValueError, match="rows for order"):
        factor.solve_tail(np.zeros(n + 1))


def test_unit_solves_refuse_what_they_cannot_give():
    """More than UNIT_SOLVES columns, none, a column or row outside the matrix, a factor
    in CHOLMOD's own order (its solves permute): a ValueError naming it."""
    matrix = _kept_matrices(every=50)[0]
    n = matrix.shape[0]
    factor = compiled.cholmod.analyse(matrix.indptr, matrix.indices, n)
    factor.factorise(matrix.data)
    with pytest.raises(ValueError, match="1 to 3 allowed"):
        factor.unit_solve(np.arange(4, dtype=np.int64))
    with pytest.raises(ValueError, match="1 to 3 allowed"):
        factor.unit_solve(np.zeros(0, dtype=np.int64))
    with pytest.raises(ValueError, match="outside"):
        factor.unit_solve(np.array([n], dtype=np.int64))
    with pytest.raises(ValueError, match="outside"):
        factor.reach_rows(np.array([-1], dtype=np.int64))
    reordered = compiled.cholmod.analyse(matrix.indptr, matrix.indices, n, reorder=True)
    reordered.factorise(matrix.data)
    with pytest.raises(ValueError, match="natural order"):
        reordered.unit_solve(np.array([0], dtype=np.int64))
    with pytest.raises(ValueError, match="natural order"):
        reordered.solve_tail(np.zeros(n))


@pytest.mark.parametrize("sets", [{"mechanics__model": "paper", "vapour__radius_tolerance": 1e-3},
                                  {}])
def test_runs_with_unit_solves_are_the_runs_with_whole_solves(monkeypatch, sets):
    """Radius tolerance and rigid runs (the low-rank update's solves), unit solves (the
    default: every solve but the factorisations' psi0) against CHOLMOD's whole solves
    through the same binding: the same series, final pattern and mechanics, bit for bit,
    with the same count of solves; the tolerance run has events whose update takes more
    than SOLVE_BATCH columns (several unit solves in one update)."""
    scene = small_scene(nx=24, ny=24, rows=12, seed=3, lam=0.2, **sets)
    calls = []
    touch = vapour.IncrementalVapour._touch

    def counted(self, nodes):
        before = self.solves
        touch(self, nodes)
        calls.append(self.solves - before)

    unit_calls = []
    kept = vapour._Factor.kept.__func__

    def kept_counted(cls, *a, **k):  # counts the unit solves of each kept factor
        factor = kept(cls, *a, **k)
        unit, factor.unit = factor.unit, SimpleNamespace(reach_rows=factor.unit.reach_rows,
                                                         solve_tail=factor.unit.solve_tail)
        factor.unit.unit_solve = lambda cols: unit_calls.append(len(cols)) or unit.unit_solve(cols)
        return factor

    monkeypatch.setattr(vapour.IncrementalVapour, "_touch", counted)
    monkeypatch.setattr(vapour._Factor, "kept", classmethod(kept_counted))
    unit = DryingModel(scene).run()  # the default: unit solves
    assert sum(unit_calls) == unit.timing["vapour_solves"] - unit.timing["vapour_factorisations"]
    monkeypatch.setattr(vapour, "REACH_SOLVES", False)
    whole = DryingModel(scene).run()
    assert unit.timing["vapour_solves"] == whole.timing["vapour_solves"] > 100
    _same_result(whole, unit)
    if sets:
        assert max(calls) > vapour.SOLVE_BATCH


@pytest.mark.parametrize("sets", [
    {"mechanics__model": "paper"},
    {"mechanics__model": "paper", "vapour__radius_tolerance": 1e-3},
    {}])
def test_every_route_to_cholmod_writes_the_same_run(monkeypatch, sets):
    """Exact deformable, radius tolerance, rigid: the same series, final pattern and
    mechanics fields bit for bit through scikit-sparse, the binding, and the binding with
    the analysis begun early; the early analysis runs at (nearly) every factorisation of
    the exact path (not where the kept order is renewed), and on the others at those due
    when a pore empties (by the update's age or size), not at those a radius change or the
    start brings; /timing names the last factorisation's route."""
    scene = small_scene(nx=24, ny=24, rows=12, seed=3, lam=0.2, **sets)
    reference, _ = _run(scene, "sksparse", monkeypatch)
    assert reference.timing["vapour_cholmod"] == "scikit-sparse"
    exact = sets == {"mechanics__model": "paper"}
    for route in ("binding", "background"):
        result, counting = _run(scene, route, monkeypatch)
        _same_result(reference, result)
        assert result.timing["vapour_cholmod"] == "netmodel._cholmod" + (
            ", early analysis" if counting.last_background else "")
        factorisations = result.timing["vapour_factorisations"]
        assert counting.analyses == factorisations
        renewals = result.timing["events"] // (vapour.ORDER_RENEW_AFTER + 1)
        if route == "binding":
            assert counting.background == 0
        elif exact:
            # analysed at the factorisation: the start's, the first event's (its pore
            # emptied before the first set_radii made the path exact) and the renewals'
            assert counting.background == factorisations - 2 - renewals
        elif sets:  # with the tolerance: at the factorisation also where radii brought it
            assert 0 < counting.background < factorisations - 1 - renewals
        else:  # rigid: every factorisation but the start's and the renewals' is due when a
            # pore empties (by the update's age or size)
            assert counting.background == factorisations - 1 - renewals > 0


def test_an_early_analysis_leaves_answers_and_saved_states_as_without(monkeypatch):
    """Two pores emptied before one factorisation (the early analysis of the first taken
    back, both put in front together), a checkpoint while an analysis runs: psi, the kept
    order and the saved state equal those of a solver that analyses at the factorisation."""
    rng = np.random.default_rng(5)
    solvers = []
    for background in (False, True):
        monkeypatch.setattr(vapour, "WORK_AHEAD", background)
        scene = small_scene(nx=12, ny=10, rows=6, seed=2, lam=0.3, mechanics__model="paper")
        solvers.append(DryingModel(scene).vapour)
    radius = solvers[0].base_radius
    moved = [radius * (1 + 1e-3 * rng.standard_normal(radius.size)) for _ in range(3)]
    nodes = np.arange(solvers[0].n)

    def set_radii(v, r):
        v.set_radii(r, r, r)  # the radii by throat number (the first two then unread)

    answers, states, orders = [], [], []
    for background, v in zip((False, True), solvers):
        monkeypatch.setattr(vapour, "WORK_AHEAD", background)
        out = []
        set_radii(v, moved[0])  # exact: from now on every set_radii renews the factor
        out.append(v.psi(nodes))
        v.empty(17)
        assert (v._analysis is not None) == background
        states.append(v.checkpoint())  # an analysis runs: saved as if it did not
        v.empty(5)  # a second pore before the factorisation (both go in front, sorted)
        set_radii(v, moved[1])
        out.append(v.psi(nodes))
        assert v._analysis is None
        v.empty(3)
        set_radii(v, moved[2])
        out.append(v.psi(nodes))
        answers.append(out)
        orders.append(v._kept.order.copy())
    for a, b in zip(*answers):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(*orders)
    assert states[0].keys() == states[1].keys()
    for name in states[0]:
        np.testing.assert_array_equal(states[0][name], states[1][name], err_msg=name)


def test_binding_failures_are_the_engines_vapour_failures(monkeypatch):
    """A singular matrix (a zero pivot: LDL' stops there, as scikit-sparse's does), or one
    holding a nan, through the binding: the VapourFailure messages of the scikit-sparse
    route (which the CLI prints as one line)."""
    import scipy.sparse as sp

    chm = compiled.cholmod
    lower = sp.csc_matrix(np.tril(np.array([[1.0, 1.0], [1.0, 1.0]])))
    lower.sort_indices()
    indices, indptr = lower.indices.astype(np.int32), lower.indptr.astype(np.int32)
    for data, message in ((lower.data, "cannot be factorised (cholmod: not positive"),
                          (np.array([1.0, np.nan, 1.0]), "holds non-finite values")):
        symbolic = chm.analyse(indptr, indices, 2, background=True)
        with pytest.raises(vapour.VapourFailure, match=message.replace("(", r"\(")):
            vapour._Factor.kept(symbolic, data, lambda: lower)
    with pytest.raises(ValueError, match="inconsistent CSC"):
        chm.analyse(indptr[:2], indices, 2)
    symbolic = chm.analyse(indptr, indices, 2)
    with pytest.raises(RuntimeError, match="solve before factorise"):
        symbolic.solve(np.ones(2))
    with pytest.raises(ValueError, match="3 values for 3 entries|values for"):
        symbolic.factorise(np.ones(2))


def test_superlu_runs_name_no_cholmod_route():
    scene = small_scene(nx=10, ny=10, rows=5, vapour__factorisation="superlu")
    assert DryingModel(scene).run().timing["vapour_cholmod"] == "-"


def _without_sksparse(monkeypatch):
    """scikit-sparse made unimportable (as where it is not installed)."""
    import sys

    monkeypatch.setitem(sys.modules, "sksparse", None)
    monkeypatch.setitem(sys.modules, "sksparse.cholmod", None)
    assert not vapour._sksparse_available() and vapour.cholmod_available()


def test_the_fill_reducing_order_is_scikit_sparses(monkeypatch):
    """The renewals' elimination order through the binding equals scikit-sparse's
    ``analyze(A, mode="simplicial").P()`` on the air matrix of every factorisation of a
    deformable run (every air set from the start to breakthrough, the BL block)."""
    from sksparse.cholmod import analyze

    scene = small_scene(nx=20, ny=20, rows=20, seed=4, lam=0.3, mechanics__model="paper")
    model = DryingModel(scene)
    compared = []
    kept_order = vapour.IncrementalVapour._kept_order

    def both(self, air, radius, emptied=None):
        nodes = np.flatnonzero(air)
        m = self._air_matrix(air, self._lattice_values(air, radius), self._numbering(nodes))
        ours = compiled.cholmod.fill_reducing_order(m.indptr.astype(np.int32),
                                                    m.indices.astype(np.int32), m.shape[0])
        np.testing.assert_array_equal(ours, analyze(m, mode="simplicial").P())
        compared.append(m.shape[0])
        return kept_order(self, air, radius, emptied)

    monkeypatch.setattr(vapour.IncrementalVapour, "_kept_order", both)
    model.run()
    assert len(compared) > 100 and max(compared) > 4 * min(compared)


@pytest.mark.parametrize("sets", [{"mechanics__model": "paper"},
                                  {"mechanics__model": "paper",
                                   "vapour__radius_tolerance": 1e-3}, {}])
def test_without_scikit_sparse_the_binding_runs_cholmod_alone(monkeypatch, sets):
    """Where scikit-sparse is not installed, netmodel._cholmod alone makes 'auto' CHOLMOD:
    the kept factor, its renewed orders (here at the start and after 128 new air pores)
    and the solves, the same run bit for bit as with scikit-sparse."""
    scene = small_scene(nx=24, ny=24, rows=12, seed=3, lam=0.2, **sets)
    reference = DryingModel(scene).run()
    _without_sksparse(monkeypatch)
    result = DryingModel(scene).run()
    assert result.timing["vapour_backend"] == "cholmod"
    assert result.timing["vapour_cholmod"].startswith("netmodel._cholmod")
    assert result.timing["events"] > vapour.ORDER_RENEW_AFTER
    _same_result(reference, result)


def test_without_scikit_sparse_a_factor_in_cholmods_order_solves_as_its(monkeypatch):
    """_Factor(A, "cholmod") (CHOLMOD's own fill-reducing order, the full symmetric matrix
    given) through the binding: the solves of scikit-sparse's factor, bit for bit; a
    singular or non-finite matrix is the same VapourFailure."""
    import scipy.sparse as sp
    from sksparse.cholmod import cholesky

    rng = np.random.default_rng(3)
    n = 60
    lattice = sp.diags([-np.ones(n - 1), 4.2 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1])
    noise = sp.random(n, n, density=0.05, random_state=3)
    matrix = sp.csc_matrix(lattice + 0.1 * (noise @ noise.T) + sp.eye(n))
    b = rng.random(n)
    theirs = cholesky(matrix, mode="simplicial")(b)
    _without_sksparse(monkeypatch)
    factor = vapour._Factor(matrix, "cholmod")
    assert factor.route == "netmodel._cholmod"
    np.testing.assert_array_equal(factor.solve(b), theirs)
    with pytest.raises(vapour.VapourFailure, match="cannot be factorised"):
        vapour._Factor(sp.csc_matrix(np.array([[1.0, 1.0], [1.0, 1.0]])), "cholmod")
    with pytest.raises(vapour.VapourFailure, match="non-finite"):
        vapour._Factor(sp.csc_matrix(np.array([[np.inf, 0.0], [0.0, 1.0]])), "cholmod")
