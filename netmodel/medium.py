"""The medium of a scene: one description shared by netmodel, dem_check and validation.

A :class:`Medium` holds every scene value that describes the material and its geometry
(SI units): the pore lattice, the boundary layer, the throat-size disorder, the grains and
the liquid's surface tension. The components take their views from it and never re-read
the scene dict themselves:

- the drying engine's pore-network geometry, :attr:`Medium.network`
  (:class:`netmodel.network.Network`);
- the mechanics lattice, :meth:`Medium.lattice` (:class:`netmodel.mechanics.Lattice`,
  imported only when asked for, so rigid runs never load the mechanics code);
- dem_check's YADE packings and validation's figure labels.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from .network import Network


@dataclass(frozen=True)
class Medium:
    """A granular medium and its pore lattice (SI units).

    nx, ny: pore columns and rows; a: half the lattice spacing (m); R: particle radius (m);
    E: constrained Hertz modulus (Pa); eps0: pre-compression strain (h0 = eps0 2a);
    surface_tension: gamma (N/m); mean_throat_radius: r_bar (m); bl_rows: boundary-layer
    rows; disorder: lambda; seed: the realisation's seed.
    """

    nx: int
    ny: int
    a: float
    R: float
    E: float
    eps0: float
    surface_tension: float = 0.07
    mean_throat_radius: float = 0.4e-6
    bl_rows: int = 1
    disorder: float = 0.0
    seed: int = 0
    pressure_area_factor: float = 1.0  #: A_p / R^2 (scene grains.pressure_area_factor)
    pore_volume: float = 0.0  #: V_p (m^3), 0 = the cubic-cell void (scene network.pore_volume)

    @classmethod
    def from_scene(cls, scene: dict) -> "Medium":
        """The medium of a resolved scene dict (see :mod:`netmodel.scene`)."""
        net, grains = scene["network"], scene["grains"]
        return cls(nx=int(net["nx"]), ny=int(net["ny"]), a=net["lattice_spacing"] / 2.0,
                   R=grains["radius"], E=grains["young_modulus"], eps0=grains["eps0"],
                   surface_tension=scene["fluid"]["surface_tension"],
                   mean_throat_radius=net["mean_throat_radius"],
                   bl_rows=int(scene["boundary_layer"]["rows"]),
                   disorder=scene["disorder"]["lambda"], seed=int(scene["disorder"]["seed"]),
                   pressure_area_factor=grains["pressure_area_factor"],
                   pore_volume=net["pore_volume"])

    @property
    def lattice_spacing(self) -> float:
        """Pore-centre spacing 2a of the unstressed lattice (m)."""
        return 2.0 * self.a

    @property
    def h0(self) -> float:
        """Initial contact overlap eps0 2a (m)."""
        return self.eps0 * 2.0 * self.a

    @property
    def capillary_pressure(self) -> float:
        """2 gamma / r_bar (Pa, > 0): the critical capillary pressure of the mean throat."""
        return 2.0 * self.surface_tension / self.mean_throat_radius

    @property
    def network(self) -> Network:
        """The pore-network geometry the drying engine and the vapour solver use."""
        return Network(self.nx, self.ny, self.lattice_spacing, self.bl_rows, self.pore_volume)

    def lattice(self):
        """The mechanics :class:`~netmodel.mechanics.Lattice` of this medium."""
        from .mechanics import Lattice

        return Lattice(self.nx, self.ny, self.a, self.R, self.E, self.eps0,
                       self.pressure_area_factor)

    def attrs(self) -> dict:
        """The medium as flat HDF5 attributes (SI units), h0 included."""
        return {**asdict(self), "h0": self.h0}
