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
