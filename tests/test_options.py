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
