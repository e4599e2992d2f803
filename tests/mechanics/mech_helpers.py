"""Shared parameters of the mechanics tests: the paper's values (spec §6)."""

import numpy as np

from netmodel.mechanics import Lattice

A = 1e-6          # m, half lattice spacing (2a = 2e-6 m)
R = 1e-6          # m, particle radius (= a)
E = 1e8           # Pa, constrained modulus
GAMMA = 0.07      # N/m
R_BAR = 0.4 * A   # m, mean throat radius
#: capillary pressure of a liquid pore behind a mean throat (Pa)
P_LIQUID = -GAMMA * 2.0 / R_BAR


def make_lattice(n, eps0, ny=None):
    return Lattice(n, n if ny is None else ny, A, R, E, eps0)


def finger_pressure(nx, ny, column, depth, p_liquid=P_LIQUID):
    """Liquid everywhere at p_liquid except air pores (column, 0..depth)."""
    pressure = np.full((ny, nx), p_liquid)
    pressure[: depth + 1, column] = 0.0
    return pressure

#: seed of every random test case: the cases are the same at every run
SEED = 20200131
