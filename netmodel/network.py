"""Square-lattice pore network: geometry, pore volume, initial throat radii.

Layout (model spec §1). Pores (i, j), i = 0..nx-1 columns, j = 0..ny-1 rows, j = 0 at the
open top face; flat pore index j * nx + i. Throat arrays:

- vertical ``(ny, nx)``: entry [j, i] is the throat above pore (i, j); j = 0 is the
  top-face throat to boundary-layer cell i, j >= 1 joins pores (i, j-1) and (i, j);
- horizontal ``(ny, nx-1)``: entry [j, i] joins pores (i, j) and (i+1, j).

The left, right and bottom faces carry no throats.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np


@dataclass(frozen=True)
class Network:
    """Geometry of the medium and its boundary layer (lengths in m)."""

    nx: int
    ny: int
    lattice_spacing: float  #: 2a, m
    bl_rows: int
    #: pore volume V_p (m^3); 0 = the cubic-cell void (8 - 4 pi / 3) a^3 (scene network.pore_volume)
    void_volume: float = 0.0

    @property
    def a(self) -> float:
        """Half the lattice spacing (m)."""
        return self.lattice_spacing / 2.0

    @cached_property  # read at every event
    def pore_volume(self) -> float:
        """V_p (m^3): by default the void of a cubic cell around a sphere of radius a,
        (8 - 4 pi / 3) a^3 (the paper gives none); ``void_volume`` when set."""
        if self.void_volume > 0.0:
            return self.void_volume
        return (8.0 - 4.0 * math.pi / 3.0) * self.a**3

    @property
    def porosity(self) -> float:
        """Pore volume over cell volume (2a)^3: 1 - pi/6 (-)."""
        return self.pore_volume / self.lattice_spacing**3

    @property
    def bl_height(self) -> float:
        """Boundary-layer height delta = rows * 2a (m)."""
        return self.bl_rows * self.lattice_spacing

    @property
    def depth(self) -> float:
        """Medium depth L = ny * 2a (m)."""
        return self.ny * self.lattice_spacing

    @classmethod
    def from_scene(cls, scene: dict) -> "Network":
        net = scene["network"]
        return cls(net["nx"], net["ny"], net["lattice_spacing"], scene["boundary_layer"]["rows"],
                   net["pore_volume"])

    def throat_keys(self) -> tuple[np.ndarray, np.ndarray]:
        """Deterministic tie-break keys (smaller wins) for vertical and horizontal throats.

        Throats are ordered by the depth of their centre below the open face, then from
        left to right: vertical throat (i, j) sits at depth 2j a and x = (2i+1) a,
        horizontal throat (i, j) at depth (2j+1) a and x = (2i+2) a. The key is unique.
        """
        nx, ny = self.nx, self.ny
        width = 2 * nx + 2
        j, i = np.mgrid[0:ny, 0:nx]
        key_v = (2 * j) * width + (2 * i + 1)
        j, i = np.mgrid[0:ny, 0 : max(nx - 1, 0)]
        key_h = (2 * j + 1) * width + (2 * i + 2)
        return key_v.astype(np.int64), key_h.astype(np.int64)


#: ``other`` of a throat end that is a boundary-layer cell / that does not exist (a wall)
BL, WALL = -2, -1


class Topology:
    """The throat numbering of a lattice and what lies at each throat's ends (fixed).

    Vertical throat [j, i] is number ``j * nx + i`` (j = 0: the top-face throat to
    boundary-layer cell i), horizontal throat [j, i] is ``ny * nx + j * (nx-1) + i``.
    ``pore_throat`` / ``pore_other`` (n_pores, 4): each pore's throats (up, down, left,
    right; -1 where none) and the pore behind each (``BL`` or ``WALL`` codes).
    ``throat_upper`` / ``throat_lower``: the two ends of every throat as unknowns of the
    vapour system (pores by flat index, boundary-layer cell i as ``n_pores + i``); the
    first is the upper (vertical) or left (horizontal) one. ``key``: tie-break keys.
    """

    def __init__(self, network: "Network"):
        nx, ny = network.nx, network.ny
        self.nx, self.ny = nx, ny
        n = nx * ny
        self.n_throats = n + ny * (nx - 1)
        self.key_v, self.key_h = network.throat_keys()
        self.key = np.concatenate([self.key_v.ravel(), self.key_h.ravel()])
        flat = np.arange(n).reshape(ny, nx)
        upper = np.vstack([n + np.arange(nx)[None, :], flat[:-1]])
        self.throat_upper = np.concatenate([upper.ravel(), flat[:, :-1].ravel()])
        self.throat_lower = np.concatenate([flat.ravel(), flat[:, 1:].ravel()])
        throat = np.full((n, 4), -1, dtype=np.int64)
        other = np.full((n, 4), WALL, dtype=np.int64)
        j, i = np.divmod(np.arange(n), nx)
        # up: vertical throat [j, i]; down: vertical [j+1, i]; left/right: horizontal
        throat[:, 0] = j * nx + i
        other[:, 0] = np.where(j > 0, (j - 1) * nx + i, BL)
        down = j < ny - 1
        throat[down, 1] = (j[down] + 1) * nx + i[down]
        other[down, 1] = (j[down] + 1) * nx + i[down]
        left = i > 0
        throat[left, 2] = n + j[left] * (nx - 1) + i[left] - 1
        other[left, 2] = j[left] * nx + i[left] - 1
        right = i < nx - 1
        throat[right, 3] = n + j[right] * (nx - 1) + i[right]
        other[right, 3] = j[right] * nx + i[right] + 1
        self.pore_throat, self.pore_other = throat, other

    def radius(self, r_v: np.ndarray, r_h: np.ndarray) -> np.ndarray:
        """Radii (m) indexed by throat number."""
        return np.concatenate([r_v.ravel(), r_h.ravel()])


def initial_throat_radii(
    network: Network, mean_radius: float, disorder: float, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """Random initial radii r = r_bar (1 + lambda U), U ~ Uniform(-1, 1) per throat (m).

    U is drawn once per seed (vertical throats first, then horizontal), so the same seed
    gives the same spatial arrangement for every lambda (§2.3).
    """
    rng = np.random.default_rng(seed)
    u_v = rng.uniform(-1.0, 1.0, size=(network.ny, network.nx))
    u_h = rng.uniform(-1.0, 1.0, size=(network.ny, max(network.nx - 1, 0)))
    return mean_radius * (1.0 + disorder * u_v), mean_radius * (1.0 + disorder * u_h)
