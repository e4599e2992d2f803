"""Block-spring lattice geometry, boundary conditions and pressure loads (spec §1, §4).

Conventions (SI units):

- Pores (i, j), i = 0..nx-1 columns, j = 0..ny-1 rows, j = 0 the open top face.
  x to the right, y DOWN. Pore centre ((2i+1)a, (2j+1)a) in the unstressed frame.
- Particles (I, J), I = 0..nx, J = 0..ny, at the pore corners. Every particle
  array has shape (ny+1, nx+1, 2) with particle (I, J) at [J, I, :], component
  0 = x, 1 = y.
- The unstressed lattice spacing is 2a (a contact's zero-force centre distance,
  = 2R for the paper's R = a). Initially every contact is compressed by
  h0 = eps0 * 2a: particle (I, J) sits at (I (2a - h0), J (2a - h0)).
- Horizontal contacts (I,J)-(I+1,J): shape (ny+1, nx), entry [J, I].
  Vertical contacts (I,J)-(I,J+1): shape (ny, nx+1), entry [J, I].
  Overlap h > 0 is compression, h <= 0 an open contact.
- Walls are rigid and frictionless: particles with I = 0 or nx are fixed in x,
  J = 0 or ny fixed in y (corners in both).
- Pore k pushes each of its 4 corner particles with p_k A_p (A_p = R^2) along
  the unit diagonal from the pore centre to the particle. The directions are
  the lattice diagonals and do not rotate with the deformation (dead load).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .aperture import horizontal_throat_overlap, vertical_throat_overlap
from .hertz import hertz_force, hertz_stiffness

__all__ = ["Lattice"]


def _readonly(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


#: the refusal of a pressure field with a value that is not finite
NON_FINITE_PRESSURE = "pore pressure must be finite everywhere"


@dataclass(frozen=True)
class Lattice:
    """Square block-spring lattice of nx x ny pores.

    nx, ny: pore columns and rows (>= 1). a: half the lattice spacing (m).
    R: particle radius (m), sets the Hertz law and A_p = pressure_area_factor R^2.
    E: constrained modulus (Pa). eps0: initial contact strain h0 / 2a (0 < eps0 < 1).
    pressure_area_factor: A_p / R^2 (-), 1 by default (the paper's "A_p ~ R^2").
    """

    nx: int
    ny: int
    a: float
    R: float
    E: float
    eps0: float
    pressure_area_factor: float = 1.0

    def __post_init__(self) -> None:
        for name in ("nx", "ny"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"Lattice.{name} must be an integer >= 1, got {value!r}")
        for name in ("a", "R", "E", "pressure_area_factor"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"Lattice.{name} must be a finite number > 0, got {value!r}")
        if not (0.0 < self.eps0 < 1.0):
            raise ValueError(f"Lattice.eps0 must be in (0, 1), got {self.eps0!r}")

    # ---- scalars -------------------------------------------------------------
    @property
    def lattice_spacing(self) -> float:
        """Unstressed particle spacing 2a (m): the zero-force contact distance."""
        return 2.0 * self.a

    @property
    def h0(self) -> float:
        """Initial contact overlap h0 = eps0 * 2a (m)."""
        return self.eps0 * 2.0 * self.a

    @property
    def initial_spacing(self) -> float:
        """Initial particle centre spacing 2a - h0 (m)."""
        return 2.0 * self.a - self.h0

    @property
    def pressure_area(self) -> float:
        """Area A_p = pressure_area_factor R^2 (m^2) on which a pore pressure pushes one
        corner particle."""
        return self.pressure_area_factor * self.R * self.R

    @cached_property  # read at every event (the residual's normalisation)
    def initial_contact_force(self) -> float:
        """Hertz force at h0 (N); the normalisation of all force residuals."""
        return float(hertz_force(self.h0, self.R, self.E))

    @cached_property
    def initial_contact_stiffness(self) -> float:
        """Hertz tangent stiffness K(h0) (N/m); the normalisation of eigenvalues."""
        return float(hertz_stiffness(self.h0, self.R, self.E))

    @property
    def particle_shape(self) -> tuple[int, int, int]:
        """Shape (ny+1, nx+1, 2) of every particle vector array."""
        return (self.ny + 1, self.nx + 1, 2)

    @property
    def pore_shape(self) -> tuple[int, int]:
        """Shape (ny, nx) of pore arrays (pressure)."""
        return (self.ny, self.nx)

    @property
    def horizontal_contact_shape(self) -> tuple[int, int]:
        """Shape (ny+1, nx) of horizontal-contact arrays."""
        return (self.ny + 1, self.nx)

    @property
    def vertical_contact_shape(self) -> tuple[int, int]:
        """Shape (ny, nx+1) of vertical-contact arrays."""
        return (self.ny, self.nx + 1)

    # ---- arrays (cached, read-only) -----------------------------------------
    @cached_property
    def initial_positions(self) -> np.ndarray:
        """Initial particle centres (m), shape (ny+1, nx+1, 2): (I (2a-h0), J (2a-h0))."""
        spacing = self.initial_spacing
        x = np.arange(self.nx + 1, dtype=float) * spacing
        y = np.arange(self.ny + 1, dtype=float) * spacing
        positions = np.empty(self.particle_shape)
        positions[..., 0] = x[None, :]
        positions[..., 1] = y[:, None]
        return _readonly(positions)

    @cached_property
    def free_dof_mask(self) -> np.ndarray:
        """True where a particle displacement component is free, shape (ny+1, nx+1, 2)."""
        free = np.ones(self.particle_shape, dtype=bool)
        free[:, 0, 0] = False
        free[:, -1, 0] = False
        free[0, :, 1] = False
        free[-1, :, 1] = False
        return _readonly(free)

    def initial_overlaps(self) -> tuple[np.ndarray, np.ndarray]:
        """New arrays (overlap_horizontal (ny+1, nx), overlap_vertical (ny, nx+1)) = h0 (m)."""
        return (np.full(self.horizontal_contact_shape, self.h0),
                np.full(self.vertical_contact_shape, self.h0))

    # ---- loads ---------------------------------------------------------------
    def validate_pressure(self, pressure, finite: bool = True) -> np.ndarray:
        """Return pressure as a float array of shape (ny, nx); ValueError otherwise (also
        where a value is not finite, unless ``finite`` is False: the caller checks that)."""
        p = np.asarray(pressure, dtype=float)
        if p.shape != self.pore_shape:
            raise ValueError(f"pore pressure must have shape (ny, nx) = {self.pore_shape}, "
                             f"got {p.shape}")
        if finite and not np.all(np.isfinite(p)):
            raise ValueError(NON_FINITE_PRESSURE)
        return p

    def pressure_forces(self, pressure) -> np.ndarray:
        """Forces (N) of the pore gauge pressures on the particles, shape (ny+1, nx+1, 2).

        pressure: (ny, nx) gauge pressure (Pa); liquid pores negative, air 0.
        Pore (i, j) pushes corner particle (I, J) with p A_p (I - i - 1/2, J - j - 1/2)
        * sqrt(2), i.e. along the unit diagonal away from the pore centre; p < 0 pulls
        the particle toward the pore. A pressure that is uniform over the four pores
        around a particle gives that particle exactly zero force (the terms cancel
        pairwise in floating point).
        """
        padded = self._padded(pressure)
        scale = self.pressure_area / np.sqrt(2.0)
        # padded[J, I] is the pore up-left of particle (I, J); horizontal and vertical
        # differences of neighbouring pores, then the pairwise sums
        #   F_x = s ((UL - UR) + (LL - LR)),   F_y = s ((UL - LL) + (UR - LR)),
        # with UL = pore (I-1, J-1), UR = (I, J-1), LL = (I-1, J), LR = (I, J).
        across = padded[:, :-1] - padded[:, 1:]          # (ny+2, nx+1)
        down = padded[:-1, :] - padded[1:, :]            # (ny+1, nx+2)
        forces = np.empty(self.particle_shape)
        forces[..., 0] = scale * (across[:-1] + across[1:])
        forces[..., 1] = scale * (down[:, :-1] + down[:, 1:])
        return forces

    def chain_loads(self, pressure) -> tuple[np.ndarray, np.ndarray]:
        """Pressure loads (N) along the decoupled chains, as contiguous arrays.

        Returns (x-chain loads (ny+1, nx-1): F_x of the interior particles I = 1..nx-1
        of every row J, and y-chain loads (nx+1, ny-1): F_y of the interior particles
        J = 1..ny-1 of every column I, indexed [I, J-1]). Equal to the matching
        components of :meth:`pressure_forces`, term by term.
        """
        padded = self._padded(pressure)
        scale = self.pressure_area / np.sqrt(2.0)
        across = padded[:, :-1] - padded[:, 1:]
        load_x = scale * (across[:-1, 1:-1] + across[1:, 1:-1])
        padded_t = np.ascontiguousarray(padded.T)       # [I, J]
        down_t = padded_t[:, :-1] - padded_t[:, 1:]     # (nx+2, ny+1), UL - LL at [I, J]
        load_y = scale * (down_t[:-1, 1:-1] + down_t[1:, 1:-1])
        return load_x, load_y

    def chain_cumulative_loads(self, pressure) -> tuple[np.ndarray, np.ndarray]:
        """Cumulative chain loads C_b = sum_{I=1..b} F_I (N) in closed form.

        Returns (x-chains (ny+1, nx) indexed [J, b], y-chains (nx+1, ny) indexed
        [I, b]), contiguous; C_0 = 0. The sum of the diagonal pressure forces over a
        chain segment telescopes: for row J,
        C_b = A_p / sqrt2 * ((P[J, 1] - P[J, b+1]) + (P[J+1, 1] - P[J+1, b+1]))
        with P the zero-padded pressure (P[J, I] = pore (I-1, J-1)), i.e. the pressure
        jump across the segment in the two pore rows beside the chain; the y-chains
        likewise. Equal to the cumulative sum of :meth:`chain_loads` up to rounding,
        and exactly zero wherever the pressure is uniform.
        """
        padded = self._padded(pressure)
        scale = self.pressure_area / np.sqrt(2.0)
        rows = padded[:, 1:-1]                          # (ny+2, nx): pores of each row
        jump = rows[:, :1] - rows                       # P[J, 1] - P[J, b+1]
        cumulative_x = scale * (jump[:-1] + jump[1:])
        columns = np.ascontiguousarray(padded.T)[:, 1:-1]   # (nx+2, ny): [I, J]
        jump = columns[:, :1] - columns
        cumulative_y = scale * (jump[:-1] + jump[1:])
        return cumulative_x, cumulative_y

    def _padded(self, pressure) -> np.ndarray:
        p = self.validate_pressure(pressure)
        padded = np.zeros((self.ny + 2, self.nx + 2))
        padded[1:-1, 1:-1] = p
        return padded

    # ---- linearised kinematics -----------------------------------------------
    def linearised_overlaps(self, displacement) -> tuple[np.ndarray, np.ndarray]:
        """Contact overlaps (m) of the chain (axis-aligned) kinematics.

        displacement: (ny+1, nx+1, 2) from the initial positions (m).
        Returns (overlap_horizontal = h0 - (u_x[I+1] - u_x[I]),
        overlap_vertical = h0 - (u_y[J+1] - u_y[J])).
        """
        u = np.asarray(displacement, dtype=float)
        return (self.h0 - (u[:, 1:, 0] - u[:, :-1, 0]),
                self.h0 - (u[1:, :, 1] - u[:-1, :, 1]))

    # ---- contacts -> throats ---------------------------------------------------
    @staticmethod
    def vertical_throat_overlap(overlap_horizontal) -> np.ndarray:
        """Overlap (m) of the contact crossed by each vertical throat (i, j): (ny, nx)."""
        return vertical_throat_overlap(overlap_horizontal)

    @staticmethod
    def horizontal_throat_overlap(overlap_vertical) -> np.ndarray:
        """Overlap (m) of the contact crossed by each horizontal throat (i, j): (ny, nx-1)."""
        return horizontal_throat_overlap(overlap_vertical)
