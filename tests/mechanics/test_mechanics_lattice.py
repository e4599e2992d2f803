"""Lattice geometry, walls and pressure loads (spec §1, §4)."""

import numpy as np
import pytest

from mech_helpers import SEED, A, E, R, make_lattice
from netmodel.mechanics import Lattice
from netmodel.mechanics.chains import cumulative_load

EPS = np.finfo(float).eps


def test_initial_geometry():
    lat = make_lattice(4, 0.05, ny=3)
    assert lat.h0 == pytest.approx(0.05 * 2 * A, rel=EPS, abs=0)
    x = lat.initial_positions
    assert x.shape == (4, 5, 2)
    assert x[2, 3, 0] == pytest.approx(3 * (2 * A - lat.h0), rel=4 * EPS, abs=0)   # I = 3
    assert x[2, 3, 1] == pytest.approx(2 * (2 * A - lat.h0), rel=4 * EPS, abs=0)   # J = 2
    free = lat.free_dof_mask
    # x fixed on I = 0, nx; y fixed on J = 0, ny: (ny+1)(nx-1) free x, (nx+1)(ny-1) free y
    assert free[..., 0].sum() == 4 * 3 and free[..., 1].sum() == 5 * 2
    assert not free[0, 0].any() and not free[-1, -1].any()
    assert free[0, 2, 0] and not free[0, 2, 1]          # top wall: slides in x only


def test_a_liquid_pore_pulls_its_four_corners_toward_its_centre():
    lat = make_lattice(3, 0.05)
    p = np.zeros((3, 3))
    p[1, 1] = -2.0e5                                     # pore (i=1, j=1)
    f = lat.pressure_forces(p)
    magnitude = 2.0e5 * R ** 2 / np.sqrt(2)              # |p| A_p along each axis of the diagonal
    # corners (I, J) = (1,1), (2,1), (1,2), (2,2); y points down, the centre is at (+,+) of (1,1)
    np.testing.assert_allclose(f[1, 1], [+magnitude, +magnitude], rtol=4 * EPS)
    np.testing.assert_allclose(f[1, 2], [-magnitude, +magnitude], rtol=4 * EPS)
    np.testing.assert_allclose(f[2, 1], [+magnitude, -magnitude], rtol=4 * EPS)
    np.testing.assert_allclose(f[2, 2], [-magnitude, -magnitude], rtol=4 * EPS)
    others = np.ones((4, 4), dtype=bool)
    others[1:3, 1:3] = False
    assert np.all(f[others] == 0.0)


def test_uniform_pressure_in_a_cluster_puts_no_force_on_its_interior_particles():
    rng = np.random.default_rng(SEED)
    # the four diagonal pushes on a particle inside a uniform region cancel exactly
    lat = make_lattice(9, 0.05, ny=7)
    p = rng.uniform(-3e5, 0, (7, 9))
    p[1:6, 2:8] = -1.234567e5                            # a liquid cluster, pores j 1..5, i 2..7
    f = lat.pressure_forces(p)
    interior = f[2:6, 3:8]                               # particles with all 4 pores in the block
    assert np.all(interior == 0.0)
    lx, ly = lat.chain_loads(p)
    cx, cy = lat.chain_cumulative_loads(p)
    assert np.all(lx[2:6, 2:7] == 0.0)                   # x-chain loads of those particles
    # cumulative loads are constant (exactly) along a segment of zero loads
    assert np.all(cx[2:6, 3:8] == cx[2:6, 3:4])


def test_chain_loads_are_the_components_of_the_pressure_forces():
    rng = np.random.default_rng(SEED)
    lat = make_lattice(6, 0.05, ny=5)
    p = rng.uniform(-3e5, 0, (5, 6))
    f = lat.pressure_forces(p)
    lx, ly = lat.chain_loads(p)
    assert np.array_equal(lx, f[:, 1:6, 0])
    assert np.array_equal(ly, f[1:5, :, 1].T)
    cx, cy = lat.chain_cumulative_loads(p)
    # closed-form telescoped sums vs running sums: rounding of ~m terms of size |F|
    scale = np.abs(f).max()
    np.testing.assert_allclose(cx, cumulative_load(lx), rtol=0, atol=16 * EPS * scale)
    np.testing.assert_allclose(cy, cumulative_load(ly), rtol=0, atol=16 * EPS * scale)


@pytest.mark.parametrize("field, value", [("nx", 0), ("ny", 2.5), ("a", -1.0), ("R", 0.0),
                                          ("E", float("nan")), ("eps0", 1.0)])
def test_bad_lattice_is_one_clear_error(field, value):
    kwargs = dict(nx=3, ny=3, a=A, R=R, E=E, eps0=0.05)
    kwargs[field] = value
    with pytest.raises(ValueError, match=field):
        Lattice(**kwargs)


def test_bad_pressure_shape_is_one_clear_error():
    lat = make_lattice(3, 0.05)
    with pytest.raises(ValueError, match=r"\(ny, nx\)"):
        lat.pressure_forces(np.zeros((3, 4)))
