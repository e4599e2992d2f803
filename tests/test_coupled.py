"""Two-way coupling of drying and mechanics (step v), and mechanics-only scenes."""

import subprocess
import sys

import h5py
import numpy as np
import pytest

from netmodel.drying import DryingModel

from conftest import run_cli, small_scene

CHAIN_SOLVERS = ("paper", "chain_exact")


def coupled(model, lam, eps0, n=30, seed=0, **sets):
    return small_scene(nx=n, ny=n, rows=n, lam=lam, seed=seed, mechanics__model=model,
                       grains__eps0=eps0, **sets)


def integrated_rate(s):
    return np.concatenate([[0.0], np.cumsum(s["rate_nd"][:-1] * np.diff(s["time_nd"]))])


def test_rigid_scene_builds_no_mechanics():
    assert DryingModel(small_scene()).coupling is None
    code = ("import sys; sys.path.insert(0, 'tests'); from conftest import small_scene;"
            "from netmodel.drying import DryingModel; DryingModel(small_scene()).run();"
            "print(any(m.startswith('netmodel.mechanics') or m == 'netmodel.coupling'"
            " for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "False"


SEEDS = (0, 1, 2, 3)


@pytest.fixture(scope="module")
def low_disorder_runs():
    return {(m, seed): DryingModel(coupled(m, 0.01, 0.01, seed=seed)).run()
            for m in ("rigid", "paper") for seed in SEEDS}


def _paired(a, b):
    """mean and standard error of the per-seed differences a - b."""
    d = np.subtract(a, b)
    return d.mean(), d.std(ddof=1) / np.sqrt(d.size)


#: two-sided 95 % quantile of Student's t with 3 degrees of freedom (4 paired seeds)
T95_DF3 = 3.182
#: two-sided 95 % quantile of Student's t with 7 degrees of freedom (8 paired seeds)
T95_DF7 = 2.365


def test_low_disorder_low_confinement_gives_a_dominant_finger(low_disorder_runs):
    """Paper Fig. 2 / spec §7: at lambda = 0.01, eps0 = 0.01 a thin finger reaches the
    bottom while most of the medium is wet.

    The saturation gain over rigid (paired by seed) must be significant at the 95 % level
    over the four seeds (t-test, mean > t(0.975, 3) SE) and positive for every seed (the
    paper shows the finger in each realisation). The finger: in the lower half of the
    medium the air occupies at most 4 pores per row on average (a finger a few pores wide,
    under 15 % of the 30-pore width; the paper's Fig. 2 finger is 1-3 pores wide), and the
    rigid run's front there is at least twice as wide (a broad invasion-percolation front).
    """
    gains = []
    for seed in SEEDS:
        rigid, paper = low_disorder_runs["rigid", seed], low_disorder_runs["paper", seed]
        gains.append(paper.breakthrough["saturation"] - rigid.breakthrough["saturation"])
        width_paper = (~paper.snapshots[-1].liquid[15:]).sum(axis=1).mean()
        width_rigid = (~rigid.snapshots[-1].liquid[15:]).sum(axis=1).mean()
        assert width_paper <= 4.0, (seed, width_paper)
        assert width_rigid >= 2 * width_paper, (seed, width_rigid, width_paper)
        assert paper.series["open_contacts"].max() > 0  # eps0 = 0.01: contacts do open
    mean, sem = _paired(gains, np.zeros(len(gains)))
    assert mean > T95_DF3 * sem, gains
    assert min(gains) > 0.0, gains


def test_moderate_disorder_stays_close_to_rigid():
    """lambda = 0.1, eps0 = 0.05: deformations too small to beat the disorder (Fig. 4).

    Over 8 seeds the paired difference paper - rigid in S_BT is no effect: its 95 %
    interval (t with 7 degrees of freedom) lies within +-0.05, half the smallest change the
    paper draws as a trend (the report's plateau margin, validation.paper.PLATEAU_MARGIN).
    A single seed cannot show this: the per-seed spread of the difference is ~0.1 at lambda
    0.1 (../shared/docs/paper-trends.md)."""
    from validation.paper import PLATEAU_MARGIN

    seeds = range(8)
    rigid = [DryingModel(coupled("rigid", 0.1, 0.05, seed=s)).run().breakthrough["saturation"]
             for s in seeds]
    paper = [DryingModel(coupled("paper", 0.1, 0.05, seed=s)).run().breakthrough["saturation"]
             for s in seeds]
    mean, sem = _paired(paper, rigid)
    assert abs(mean) + T95_DF7 * sem < PLATEAU_MARGIN, (mean, sem, paper, rigid)


@pytest.mark.parametrize("model", CHAIN_SOLVERS)
def test_very_low_confinement_finishes_with_open_contacts(model):
    """eps0 = 0.005: capillary forces far exceed the pre-load, many contacts open."""
    res = DryingModel(coupled(model, 0.05, 0.005, n=20)).run()
    s = res.series
    assert res.complete and res.breakthrough is not None
    assert s["open_contacts"].max() > 0
    for name, values in s.items():
        assert np.all(np.isfinite(values.astype(float))), name
    assert np.all((s["saturation"] >= 0) & (s["saturation"] <= 1))
    assert np.all(s["mechanics_converged"])
    for name in ("displacement", "overlap_horizontal", "overlap_vertical"):
        assert np.all(np.isfinite(res.mechanics[name]))
    assert np.all(res.network["throat_radius_vertical"] > 0)
    # deformation never breaks the volume balance
    np.testing.assert_allclose(integrated_rate(s)[1:], 1 - s["saturation"][1:], rtol=1e-10)


def test_paper_counts_fallbacks_where_contacts_open():
    res = DryingModel(coupled("paper", 0.01, 0.01, n=20)).run()
    s = res.series
    assert s["mechanics_fallbacks"].sum() > 0
    assert s["mechanics_fallbacks"][0] == 0 and s["open_contacts"][0] == 0


def test_result_file_names_for_deformable_runs(tmp_path):
    out = tmp_path / "d.h5"
    proc = run_cli("run", "--out", str(out), "--set", "network.nx=12", "--set", "network.ny=12",
                   "--set", "boundary_layer.rows=6", "--set", "mechanics.model=newton_2d",
                   "--set", "grains.eps0=0.05", "--set", "output.snapshots=[0.9]")
    assert proc.returncode == 0, proc.stderr
    with h5py.File(out) as h5:
        n = len(h5["series/time_nd"])
        for name in ("open_contacts", "max_displacement_over_R", "mechanics_fallbacks",
                     "min_tangent_eigenvalue_over_K"):
            assert h5["series"][name].shape == (n,), name
        assert h5["mechanics/displacement"].shape == (13, 13, 2)
        assert h5["mechanics/overlap_horizontal"].shape == (13, 12)
        assert h5["mechanics/overlap_vertical"].shape == (12, 13)
        assert h5["network/throat_radius_vertical"].shape == (12, 12)
        assert h5["network/throat_radius_horizontal"].shape == (12, 11)
        for k in h5["snapshots"]:
            g = h5["snapshots"][k]
            assert g["mechanics/displacement"].shape == (13, 13, 2)
            assert g["throat_radius_vertical"].shape == (12, 12)
        # 12 x 12 at eps0 = 0.05 is past the lattice's buckling size (spec §4: -0.07)
        lam = h5["series/min_tangent_eigenvalue_over_K"][()]
        assert np.all(np.isfinite(lam)) and lam[0] < 0
    assert "not positive definite" in proc.stderr


def mechanics_scene(tmp_path, pressure, model="chain_exact", name="p.npy"):
    np.save(tmp_path / name, pressure)
    scene = tmp_path / "m.toml"
    scene.write_text(f'[network]\nnx = 8\nny = 8\n[mechanics]\nmodel = "{model}"\n'
                     f'[run]\nmode = "mechanics"\npressure_file = "{name}"\n')
    return scene


def test_mechanics_only_scene(tmp_path):
    p = np.full((8, 8), -0.07 * 2 / 0.4e-6)
    p[:3, 4] = 0.0  # an air finger: the tip particles are pulled apart
    scene = mechanics_scene(tmp_path, p)
    out = tmp_path / "m.h5"
    proc = run_cli("run", str(scene), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    with h5py.File(out) as h5:
        assert h5.attrs["run_mode"] == "mechanics" and h5.attrs["complete"]
        assert "series" not in h5 and "snapshots" not in h5  # no drying was built
        u = h5["mechanics/displacement"][()]
        assert u.shape == (9, 9, 2)
        np.testing.assert_array_equal(h5["input/pressure"][()], p)
        assert h5["mechanics"].attrs["converged"]
        r0 = h5["network/throat_radius_initial_vertical"][()]
        r = h5["network/throat_radius_vertical"][()]
        assert r[3, 4] > r0[3, 4]  # the throat ahead of the finger tip opens
    # particles (4, 3) and (5, 3) at the tip move apart in x
    assert u[3, 5, 0] - u[3, 4, 0] > 0


@pytest.mark.parametrize("bad, fragment", [
    (np.zeros((3, 3)), "shape"),
    (np.full((8, 8), np.nan), "NaN"),
    (np.array(["a"] * 64).reshape(8, 8), "dtype"),
])
def test_bad_pressure_files(tmp_path, bad, fragment):
    scene = mechanics_scene(tmp_path, bad)
    proc = run_cli("run", str(scene), "--out", str(tmp_path / "m.h5"))
    assert proc.returncode == 2 and proc.stderr.startswith("error: ")
    assert fragment in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "m.h5").exists()


def test_missing_pressure_file_and_rigid_mechanics_scene(tmp_path):
    scene = tmp_path / "m.toml"
    scene.write_text('[mechanics]\nmodel = "paper"\n[run]\nmode = "mechanics"\n'
                     'pressure_file = "none.npy"\n')
    proc = run_cli("run", str(scene), "--out", str(tmp_path / "m.h5"))
    assert proc.returncode == 2 and "does not exist" in proc.stderr
    proc = run_cli("run", "--out", str(tmp_path / "m.h5"), "--set", "run.mode=mechanics",
                   "--set", "run.pressure_file=x.npy")
    assert proc.returncode == 2 and "mechanics.model = 'rigid'" in proc.stderr
    proc = run_cli("run", "--out", str(tmp_path / "m.h5"), "--set", "run.mode=mechanics",
                   "--set", "mechanics.model=paper")
    assert proc.returncode == 2 and "run.pressure_file is required" in proc.stderr


def test_stored_mechanics_is_the_equilibrium_of_its_stored_pressure():
    """Every stored mechanics state names the loads it balances: an exact chain solve of
    /mechanics/pressure reproduces the stored chain_exact state to round-off."""
    from netmodel.coupling import lattice_from_scene
    from netmodel.mechanics import make_solver

    scene = coupled("chain_exact", 0.1, 0.02, n=12, output__snapshots="[0.9, 0.8]")
    res = DryingModel(scene).run()
    lattice = lattice_from_scene(scene)
    for snap in res.snapshots:
        fresh = make_solver("chain_exact", lattice).solve(snap.extra["mechanics/pressure"])
        np.testing.assert_allclose(fresh.displacement, snap.extra["mechanics/displacement"],
                                   rtol=0, atol=1e-12 * lattice.R)
    assert any(not np.array_equal(s.pressure, s.extra["mechanics/pressure"])
               for s in res.snapshots if s.kind == "saturation")


def test_unconverged_newton_keeps_the_last_equilibrium():
    """16 x 16 at eps0 = 0.01 under drying loads: the lattice buckles where contacts open
    (dem_check confirms with YADE), newton_2d reports those events as not converged, and
    the run must stay physical: the grains keep their last converged state, S never rises,
    the volume balance holds, and the flags say what happened."""
    res = DryingModel(coupled("newton_2d", 0.1, 0.01, n=16)).run()
    s = res.series
    assert not s["mechanics_converged"].all()
    assert np.all(np.diff(s["saturation"]) <= 1e-15)
    np.testing.assert_allclose(integrated_rate(s)[1:], 1 - s["saturation"][1:], rtol=1e-10)
    assert s["max_displacement_over_R"].max() < 0.5
    assert np.all(np.isfinite(s["mechanics_residual"]))


def test_critical_deficit_never_exceeds_the_liquid_held():
    """A 2-pore cluster with six menisci as wide as the pores: six hemispheres of 0.99 a
    (12.2 a^3) exceed the 2 V_p = 7.6 a^3 of liquid, so V* is capped at 2 V_p."""
    from netmodel.drying import DryingModel as DM

    model = DM(small_scene(nx=5, ny=5, rows=3))
    model.liquid[:] = False
    model.liquid[2, 2] = model.liquid[3, 2] = True
    model.cluster[:] = -1
    model.cluster[model.liquid] = 0
    model.n_pores[0] = 2
    model.throat_radius_vertical[:] = 0.99e-6  # a = 1e-6 m
    model.throat_radius_horizontal[:] = 0.99e-6
    m, owner = model.menisci()
    assert len(m) == 6
    uncapped = 6 * 2 / 3 * np.pi * 0.99e-6**3
    assert uncapped > 2 * model.network.pore_volume
    assert model.critical_deficits(m, owner)[0] == 2 * model.network.pore_volume


@pytest.mark.parametrize("model", CHAIN_SOLVERS)
def test_coupling_moves_each_throat_by_eq7_of_its_own_contact(model):
    """One coupling step against Eq. 7 derived here from the window geometry: the throat
    crossing a contact of overlap h (before the step) changes by
    dr = -dh (1 - eps) / (2 sqrt(1 + (1 - eps)^2)), eps = h / (2a), with dh the overlap
    change the solver reports (d r_geo / dh of r_geo = sqrt(a^2 + (a - h/2)^2) - R). A
    flipped sign, a wrong contact-to-throat map or a skipped update fails at round-off
    (rtol 1e-12: one product and a square root). Physically: the throat ahead of an air
    finger's tip opens."""
    scene = coupled(model, 0.1, 0.02, n=8)
    m = DryingModel(scene)
    c = m.coupling
    a = c.lattice.a
    p = np.full((8, 8), -2 * 0.07 / 0.4e-6)
    p[:3, 4] = 0.0  # an air finger from the open face
    r_v0, r_h0 = m.throat_radius_vertical.copy(), m.throat_radius_horizontal.copy()
    h_before, v_before = c.overlap_horizontal.copy(), c.overlap_vertical.copy()
    m.deform(p)

    def eq7(h, dh):
        eps = h / (2 * a)
        return -dh * (1 - eps) / (2 * np.sqrt(1 + (1 - eps) ** 2))

    # vertical throat (i, j) crosses horizontal contact [j, i]; horizontal throat (i, j)
    # crosses vertical contact [j, i + 1]
    dr_v = eq7(h_before[:8, :], (c.overlap_horizontal - h_before)[:8, :])
    dr_h = eq7(v_before[:, 1:8], (c.overlap_vertical - v_before)[:, 1:8])
    np.testing.assert_allclose(m.throat_radius_vertical - r_v0, dr_v, rtol=1e-12,
                               atol=1e-12 * np.abs(dr_v).max())
    np.testing.assert_allclose(m.throat_radius_horizontal - r_h0, dr_h, rtol=1e-12,
                               atol=1e-12 * np.abs(dr_h).max())
    assert m.throat_radius_vertical[3, 4] > r_v0[3, 4]  # ahead of the tip: opens
    assert np.abs(dr_v).max() > 1e-4 * a  # the loads did move the grains


@pytest.mark.parametrize("kernels", ["numpy", "compiled"])
@pytest.mark.parametrize("model", CHAIN_SOLVERS)
def test_the_coupling_takes_a_chain_solvers_finite_flag_only_for_its_own_state(
        model, kernels, monkeypatch):
    """A chain solver says whether its published state is finite (found while building it,
    MechanicsResult.finite); the coupling takes that instead of checking every value again,
    but only for a result that still holds the solver's own arrays: one whose arrays were
    replaced (by a wrapper, say) is checked value by value, whatever its flag says."""
    from dataclasses import replace

    import netmodel.coupling as coupling

    from netmodel import compiled

    if kernels == "compiled" and compiled.chains is None:
        pytest.skip("netmodel._chains is not built")
    dm = DryingModel(coupled(model, 0.1, 0.05, n=8, mechanics__kernels=kernels))
    c = dm.coupling
    assert c.solver.kernel == kernels
    res = c.solver.solve(-1e4 * np.ones(c.lattice.pore_shape))
    assert res.finite is True and res.displacement is c.solver.state.displacement

    def no_check(*arrays):
        raise AssertionError("checked value by value")

    with monkeypatch.context() as m:  # the solver's own state: its flag is taken
        m.setattr(coupling, "finite_state", no_check)
        assert c._finite(res) is True
        assert c._finite(replace(res, finite=False)) is False
    bad = res.overlap_vertical.copy()
    bad[0, 0] = np.nan
    assert not c._finite(replace(res, overlap_vertical=bad))  # flag True, arrays replaced
    assert c._finite(replace(res, finite=None))  # no flag: checked, and finite
    # a non-finite solve stops the run with the coupling's error, the flag says so
    monkeypatch.setattr(c.solver, "solve", lambda p: replace(res, finite=False))
    with pytest.raises(coupling.MechanicsFailure, match="non-finite"):
        c.deform(dm, np.zeros(c.lattice.pore_shape))


def test_a_deformable_event_takes_the_next_pattern_from_the_last_with_new_radii():
    """The loop builds the pattern once per deformable event (for the pressures) and hands
    the next event the same menisci with the radii the grains left: at every event the
    rates see exactly the pattern built afresh from the state."""
    dm = DryingModel(coupled("paper", 0.3, 0.05, n=12))
    rates = dm.rates
    seen = {"events": 0}

    def checked(m, owner):
        fresh, fresh_owner = dm.pattern()
        for name in ("liquid_pore", "air_pore", "bl_column", "radius", "key", "throat"):
            np.testing.assert_array_equal(getattr(m, name), getattr(fresh, name))
        np.testing.assert_array_equal(owner, fresh_owner)
        seen["events"] += 1
        return rates(m, owner)

    dm.rates = checked
    res = dm.run()
    assert seen["events"] == res.events + 1 and res.events > 20
    assert np.ptp(res.network["throat_radius_vertical"]
                  - res.network["throat_radius_initial_vertical"]) > 0  # the radii moved
