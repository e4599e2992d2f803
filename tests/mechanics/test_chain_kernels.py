"""The compiled chain kernels (netmodel._chains, netmodel._chains_avx2 behind
netmodel.compiled.chains) against numba's (netmodel.kernels), which they stand for.

They are written operation by operation as numba's, so every result must be the same bit
for bit (the numba kernels are themselves tested against NumPy in
test_mechanics_kernels.py): on random states with the cases that take the other branches
(unchanged chains, open contacts, steps past the linear range, nan and inf), and on whole
drying runs, where every dataset of the result must be the same. Both builds (baseline
and AVX2) are compared where the CPU runs the second. ``NETMODEL_REQUIRE_COMPILED=1``
(set by .ci/run) turns a missing build into a failure instead of a skip.
"""

import importlib
import os
import subprocess
import sys

import numpy as np
import pytest

from mech_helpers import A, E, P_LIQUID, R, SEED, make_lattice

from netmodel import compiled
from netmodel.drying import DryingModel
from netmodel.mechanics.hertz import hertz_coefficient
from netmodel.scene import SceneError

kernels = pytest.importorskip("netmodel.kernels")

if compiled.chains is None and os.environ.get("NETMODEL_REQUIRE_COMPILED") == "1":
    raise RuntimeError("netmodel's compiled chain kernels are not built "
                       "(NETMODEL_REQUIRE_COMPILED=1)")
pytestmark = pytest.mark.skipif(compiled.chains is None,
                                reason="netmodel._chains is not built")


def _builds():
    """Every build of the chain module that this machine can run."""
    out = []
    for name in ("_chains", "_chains_avx2"):
        try:
            module = importlib.import_module(f"netmodel.{name}")
        except ImportError:
            continue
        if name.endswith("avx2") and not compiled._has_avx2():
            continue
        out.append(compiled.ChainKernels(module))
    return out


BUILDS = _builds() if compiled.chains is not None else []
BUILD_IDS = [b.module.__name__.split(".")[-1] for b in BUILDS]


def same(a, b):
    """The same values bit for bit (nan where nan), the same shape and dtype."""
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape and a.dtype == b.dtype
    assert a.tobytes() == b.tobytes()


def test_the_avx2_build_is_loaded_where_the_cpu_has_avx2():
    names = {b.module.__name__ for b in BUILDS}
    assert "netmodel._chains" in names
    if compiled._has_avx2() and "netmodel._chains_avx2" in names:
        assert compiled.chains.module.__name__ == "netmodel._chains_avx2"


def _states(rng, n, m, h0):
    """Overlaps (n, m) near h0 with the special cases in given rows: 1 unchanged, 2 an
    open contact (h = 0), 3 a negative overlap, 4 a nan, 5 a load step far past the
    linear range; loads now and before (N)."""
    h = h0 * rng.uniform(0.5, 1.5, (n, m))
    old = rng.normal(0.0, 1e-9, (n, m)).cumsum(axis=1)
    # steps dh of a few % of h (K ~ 50 N/m, dh ~ dC / K), within the linear range for
    # most chains: the rounding of dh reaches h + dh in a share ~ dh / h of the bonds
    new = old + rng.normal(0.0, 1e-7, (n, m))
    new[1] = old[1]
    h[2, 7] = 0.0
    h[3, 4] = -1e-12
    h[4, 9] = np.nan
    new[5] = old[5] + 1e-3 * np.arange(m)  # a uniform shift would go to the wall force
    return h, new, old


@pytest.mark.parametrize("build", BUILDS, ids=BUILD_IDS)
@pytest.mark.parametrize("substeps", [1, 4])
def test_paper_steps_are_numbas_bit_for_bit(build, substeps):
    lat = make_lattice(20, 0.05)
    h, new, old = _states(np.random.default_rng(SEED), 40, 21, lat.h0)
    got = build.paper_steps(h, new, old, substeps, 0.25, E, R)
    ref = kernels.paper_steps(h, new, old, substeps, 0.25, E, R)
    for a, b in zip(got, ref):
        same(a, b)
    changed, flagged = ref[1], ref[2]
    # the special rows take their branches (so the comparison covers them), and most
    # chains take every step
    assert not changed[1] and flagged[2] and flagged[4] and flagged[5]
    assert np.count_nonzero(changed & ~flagged) >= 20


@pytest.mark.parametrize("build", BUILDS, ids=BUILD_IDS)
def test_chain_state_and_publish_are_numbas_bit_for_bit(build):
    rng = np.random.default_rng(SEED + 1)
    lat = make_lattice(12, 0.05, ny=9)
    coefficient = hertz_coefficient(lat.R, lat.E)
    h, new, _ = _states(rng, 23, 12, lat.h0)
    for a, b in zip(build.chain_state(h, new, lat.h0, coefficient),
                    kernels.chain_state(h, new, lat.h0, coefficient)):
        same(a, b)
    nx, ny = 12, 9
    u_x, u_y = rng.normal(0, A, (ny + 1, nx - 1)), rng.normal(0, A, (nx + 1, ny - 1))
    h_x, h_y = lat.h0 * rng.uniform(-0.1, 1, (ny + 1, nx)), lat.h0 * rng.uniform(-0.1, 1, (nx + 1, ny))
    for case in ("finite", "nan", "inf"):
        if case != "finite":
            u_x[2, 3] = np.nan if case == "nan" else np.inf
        got = build.publish(u_x, u_y, h_x, h_y)
        ref = kernels.publish(u_x, u_y, h_x, h_y)
        for a, b in zip(got[:3], ref[:3]):
            same(a, b)
        assert got[3] == ref[3] and got[5] == ref[5]
        assert type(got[3]) is int and type(got[5]) is bool
        same(got[4], ref[4])  # the largest |u|^2, nan where a displacement is
        assert got[3] > 0 and got[5] == (case == "finite")
    # the largest |u| at the last particles (past the last full group of four)
    u_x[2, 3] = 0.0
    count = (ny + 1) * (nx + 1)
    assert count % 4 and count // (nx + 1) == ny + 1
    u_x[ny, nx - 2] = 10.0 * A  # particle (I, J) = (nx - 1, ny): the last but one
    got, ref = build.publish(u_x, u_y, h_x, h_y), kernels.publish(u_x, u_y, h_x, h_y)
    same(got[4], ref[4])
    assert got[4] == (10.0 * A) ** 2 + got[0][ny, nx - 1, 1] ** 2


@pytest.mark.parametrize("build", BUILDS, ids=BUILD_IDS)
def test_chain_commit_is_chain_state_then_publish_bit_for_bit(build):
    """The one-call commit of an n x n lattice's block (x-chains first, then y-chains)
    gives numba's chain_state and publish of the same block, array for array (its
    overlaps as views of the block), with the open contacts, the largest |u|^2 and the
    finite flag (also where a value is nan)."""
    rng = np.random.default_rng(SEED + 7)
    n = 10
    lat = make_lattice(n, 0.05)
    coefficient = hertz_coefficient(lat.R, lat.E)
    n_x = n + 1
    for case in ("finite", "nan"):
        h, new, _ = _states(rng, 2 * (n + 1), n, lat.h0)
        if case == "finite":
            h[4, 9] = lat.h0  # _states' nan away; its h <= 0 contacts kept
        got = build.chain_commit(h, new, lat.h0, coefficient, n_x)
        u, residual = kernels.chain_state(h, new, lat.h0, coefficient)
        ref = (u, residual) + tuple(kernels.publish(u[:n_x], u[n_x:], h[:n_x], h[n_x:]))
        assert len(got) == len(ref) == 8
        for a, b in zip(got[:5], ref[:5]):
            same(a, b)
        assert got[5] == ref[5] > 0 and type(got[5]) is int
        same(got[6], ref[6])
        assert got[7] is ref[7] is (case == "finite")
        # the published overlaps are the block's own rows (views, not copies)
        assert np.shares_memory(got[3], h) and np.shares_memory(got[4], h)


@pytest.mark.parametrize("build", BUILDS, ids=BUILD_IDS)
def test_chain_loads_and_eq7_are_numbas_bit_for_bit(build):
    rng = np.random.default_rng(SEED + 2)
    nx, ny = 11, 8
    lat = make_lattice(nx, 0.05, ny=ny)
    p = P_LIQUID * rng.uniform(0.5, 1.5, (ny, nx))
    p[rng.random((ny, nx)) < 0.3] = 0.0
    outs = [(np.empty((ny + 1, nx)), np.empty((nx + 1, ny))) for _ in range(2)]
    build.chain_loads(p, lat.pressure_area / np.sqrt(2.0), *outs[0])
    kernels.chain_loads(p, lat.pressure_area / np.sqrt(2.0), *outs[1])
    same(outs[0][0], outs[1][0])
    same(outs[0][1], outs[1][1])
    oh, ph = lat.h0 * rng.uniform(0.5, 1.5, (2, ny + 1, nx))
    ov, pv = lat.h0 * rng.uniform(0.5, 1.5, (2, ny, nx + 1))
    oh[0, 0] = 50 * lat.h0  # closes the throat past the minimum radius
    rv0, rh0 = 0.4 * A * rng.uniform(0.5, 1.5, (ny, nx)), 0.4 * A * rng.uniform(0.5, 1.5, (ny, nx - 1))
    results = []
    for k in (build, kernels):
        rv, rh = rv0.copy(), rh0.copy()
        clipped = k.eq7_update_throats(rv, oh, ph, rh, ov, pv, A, 1e-3 * A)
        results.append((rv, rh, clipped))
    same(results[0][0], results[1][0])
    same(results[0][1], results[1][1])
    assert results[0][2] == results[1][2] >= 1


@pytest.mark.parametrize("build", BUILDS, ids=BUILD_IDS)
def test_curvatures_and_critical_deficits_are_numbas_bit_for_bit(build):
    rng = np.random.default_rng(SEED + 3)
    n_ids, menisci = 30, 400
    owner = rng.integers(0, n_ids, menisci).astype(np.int64)
    radius = 0.4 * A * rng.uniform(0.3, 1.7, menisci)
    radius4 = radius ** 4
    rmax = np.zeros(n_ids)
    np.maximum.at(rmax, owner, radius)
    rmax[3] = 0.0  # a dead id
    vstar = kernels.critical_deficits(owner, radius, radius4, np.full(n_ids, 5, dtype=np.int64),
                                      np.ones(n_ids, dtype=bool), 1e-18)
    deficit = vstar * rng.uniform(-0.1, 1.2, n_ids)  # some past V*, some negative
    guess = np.where(rng.random(n_ids) < 0.5, 0.0, 1.0 / A)
    for args in ((deficit, owner, radius, radius4, rmax, guess, 1e-15, 60),
                 (deficit, owner, radius, radius4, rmax, np.zeros(n_ids), 1e-3, 2)):
        same(build.cluster_curvature(*args), kernels.cluster_curvature(*args))
    n_pores = rng.integers(1, 4, n_ids).astype(np.int64)
    alive = rng.random(n_ids) < 0.8
    same(build.critical_deficits(owner, radius, radius4, n_pores, alive, 1e-19),
         kernels.critical_deficits(owner, radius, radius4, n_pores, alive, 1e-19))


@pytest.mark.parametrize("build", BUILDS, ids=BUILD_IDS)
def test_cluster_pressures_is_the_engines_composition_bit_for_bit(build):
    """Stage (iv) in one call: the engine's NumPy steps around numba's curvature solve
    (largest radius per cluster, single-pore clusters pinned at 2 / r_max, dead ids 0,
    -gamma C per liquid pore, 0 in air)."""
    rng = np.random.default_rng(SEED + 4)
    n_ids, menisci, shape = 25, 300, (12, 10)
    owner = rng.integers(0, n_ids, menisci).astype(np.int64)
    radius = 0.4 * A * rng.uniform(0.3, 1.7, menisci)
    owner[owner == 7] = 8  # id 7 has no meniscus (r_max 0)
    n_pores = rng.integers(1, 4, n_ids).astype(np.int64)   # about a third single pores
    alive = rng.random(n_ids) < 0.8
    vstar = kernels.critical_deficits(owner, radius, radius ** 4, n_pores, alive, 1e-19)
    deficit = vstar * rng.uniform(-0.1, 1.2, n_ids)
    guess = np.where(rng.random(n_ids) < 0.5, 0.0, 1.0 / A)
    cluster = rng.integers(-1, n_ids, shape).astype(np.int64)  # -1: air
    gamma = 0.072
    rmax = np.zeros(n_ids)
    np.maximum.at(rmax, owner, radius)
    single = (n_pores == 1) & (rmax > 0)
    c = kernels.cluster_curvature(np.where(single, 0.0, deficit), owner, radius, radius ** 4,
                                  rmax, guess, 1e-13, 100)
    c = np.where(alive, np.where(single, 2.0 / np.where(rmax > 0, rmax, 1.0), c), 0.0)
    pressure = np.append(-gamma * c, 0.0)[cluster]
    assert single.any() and (~alive).any() and (cluster < 0).any()
    got_c, got_p = build.cluster_pressures(deficit, owner, radius, radius ** 4, n_pores,
                                           alive.view(np.uint8), guess, 1e-13, 100,
                                           cluster.reshape(-1), -gamma)
    same(got_c, c)
    same(got_p.reshape(shape), pressure)


def _exact_loads(rng, lat, n=120, m=12):
    """Chain loads (N) for the exact solves: most chains closed, strong loads (open
    chains) in the first 20, two tied weakest bonds in chain 0."""
    f0 = lat.initial_contact_force
    cumulative = rng.normal(0.0, 0.5, (n, m)) * f0
    cumulative[:20] *= 8.0
    cumulative[0, [3, 7]] = cumulative[0].min() - f0
    return cumulative


@pytest.mark.parametrize("build", BUILDS, ids=BUILD_IDS)
def test_exact_chain_solves_are_numbas_bit_for_bit(build):
    """chain_exact (with and without a wall-force guess, and stopped after 2 iterations:
    not converged) and chain_exact_step (unchanged chains kept, the others from the linear
    prediction and the last overlaps' cube roots; a nan prediction drops every guess):
    every output the same bit for bit, including the open chains' tied bonds."""
    assert build.chain_exact is build.module.chain_exact  # not numba's, through __getattr__
    assert build.chain_exact_step is build.module.chain_exact_step
    lat = make_lattice(12, 0.01)
    rng = np.random.default_rng(SEED + 5)
    f0, coefficient = lat.initial_contact_force, hertz_coefficient(lat.R, lat.E)
    cumulative = _exact_loads(rng, lat)
    guess = rng.normal(f0, 0.1 * f0, len(cumulative))
    for use_guess, iterations in ((False, 60), (True, 60), (False, 2)):
        got = build.chain_exact(cumulative, lat.h0, coefficient, guess, use_guess, 1e-14,
                                iterations, 1e-12)
        ref = kernels.chain_exact(cumulative, lat.h0, coefficient, guess, use_guess, 1e-14,
                                  iterations, 1e-12)
        for a, b in zip(got[:5], ref[:5]):
            same(a, b)
        assert (got[5], got[6]) == (ref[5], ref[6])
        assert type(got[5]) is int and type(got[6]) is bool
    assert ref[6] is False and ref[5] == 2  # the last call: not converged
    overlap, wall, compliance, open_chain, tied, _, converged = kernels.chain_exact(
        cumulative, lat.h0, coefficient, guess, False, 1e-14, 60, 1e-12)
    assert converged and open_chain[0] and tied[0].sum() == 2 and 0 < open_chain.sum() < 120
    new = cumulative + rng.normal(0.0, 1e-3, cumulative.shape) * f0
    new[30] = cumulative[30]  # unchanged
    new[40:60] += rng.normal(0.0, 0.3, (20, 12)) * f0  # far moves: Halley falls back to cbrt
    for case in ("finite", "nan"):
        if case == "nan":
            wall = wall.copy()
            wall[50] = np.nan
        args = (new, cumulative, overlap, compliance, wall, lat.h0, coefficient, 1e-14, 60,
                1e-12)
        got, ref = build.chain_exact_step(*args), kernels.chain_exact_step(*args)
        for a, b in zip(got[:4], ref[:4]):
            same(a, b)
        assert (got[4], got[5]) == (ref[4], ref[5]) and ref[5]
        assert not ref[3][30] and ref[3].sum() == len(new) - 1


def _datasets(path):
    import h5py

    out = {}
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and not name.startswith("timing"):
                out[name] = obj[()]
        f.visititems(visit)
    return out


@pytest.mark.parametrize("model, extra", [
    ("paper", dict(grains__eps0=0.005)),  # contacts open: the exact fallback runs
    ("chain_exact", dict(grains__eps0=0.05)),
])
def test_a_drying_run_with_compiled_kernels_writes_numbas_file(scene_factory, tmp_path,
                                                               model, extra):
    """Every dataset of the result (series, final fields, mechanics state) the same."""
    from netmodel.results import write_result

    base = dict(nx=20, ny=20, rows=20, seed=3, lam=0.1, mechanics__model=model, **extra)
    files = {}
    for kernel in ("compiled", "numba"):
        result = DryingModel(scene_factory(mechanics__kernels=kernel, **base)).run()
        assert result.timing["mechanics_kernels"] == kernel
        files[kernel] = tmp_path / f"{kernel}.h5"
        write_result(files[kernel], result)
    if model == "paper":
        assert result.series["mechanics_fallbacks"].sum() > 0
    a, b = _datasets(files["compiled"]), _datasets(files["numba"])
    assert a.keys() == b.keys() and len(a) > 10
    for name in a:
        assert np.asarray(a[name]).tobytes() == np.asarray(b[name]).tobytes(), name


@pytest.mark.parametrize("model, eps0, fallbacks", [
    ("paper", 0.05, False), ("paper", 0.002, True), ("chain_exact", 0.05, False)])
def test_auto_runs_the_compiled_kernels_without_loading_numba(tmp_path, model, eps0,
                                                              fallbacks):
    """A fresh process: a 64 x 64 run (auto) never imports numba, with `paper` chains
    falling back to the exact solve (a small eps0 opens contacts) or without, and with
    `chain_exact`."""
    code = ("import sys, netmodel; r = netmodel.run(None, network__nx=64, network__ny=64, "
            f"boundary_layer__rows=8, mechanics__model={model!r}, grains__eps0={eps0}, "
            "stop__at='saturation', stop__saturation=0.97); "
            "print(r.timing['mechanics_kernels'], 'numba' in sys.modules, "
            "int(r.series.mechanics_fallbacks.sum()) > 0)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["compiled", "False", str(fallbacks)]


def test_compiled_is_refused_where_it_is_not_built(scene_factory, monkeypatch):
    monkeypatch.setattr(compiled, "chains", None)
    with pytest.raises(SceneError, match=r"mechanics.kernels = 'compiled' needs"):
        scene_factory(mechanics__model="paper", mechanics__kernels="compiled")
    scene_factory(mechanics__model="rigid", mechanics__kernels="compiled")  # not used there
