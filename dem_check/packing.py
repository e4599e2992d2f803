"""DEM problems as plain arrays, in the project's axes (x to the right, y DOWN, SI units).

A :class:`DemProblem` is everything YADE needs for one static packing: sphere centres,
one radius, the model's Hertz modulus E, which in-plane degrees of freedom are blocked,
one external force per particle, and the list of lattice-neighbour pairs that are meant to
be the only contacts. Two builders make the two scene kinds of the cross-check:

* :func:`lattice_problem` - the model-spec §1 geometry in one layer (all particles, walls
  made of the outer ring of particles);
* :func:`chain_problems` - every particle row (``"x"``) or every column (``"y"``) as an
  isolated 1-D chain, all chains of one direction in one scene, far apart.

Grid conventions (identical to netmodel): particle (I, J), I = 0..nx, J = 0..ny, lives at
grid index ``[J, I]`` of arrays shaped (ny+1, nx+1, ...), component 0 = x, 1 = y.
Horizontal contacts (I,J)-(I+1,J) are ``[J, I]`` of an (ny+1, nx) array, vertical contacts
(I,J)-(I,J+1) are ``[J, I]`` of an (ny, nx+1) array. Overlap h = 2R - centre distance (m),
positive in compression. Particle body id = J*(nx+1) + I (row-major flattening).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

KINDS = ("lattice", "chain_x", "chain_y", "custom")

# Transverse pitch between isolated chains, in sphere diameters: a gap of two diameters, so
# not even YADE's enlarged bounding boxes (verlet distance R/2 each) of two chains overlap.
CHAIN_PITCH_DIAMETERS = 3.0


@dataclass(frozen=True)
class DemProblem:
    """One static DEM packing problem (all arrays in SI units, project axes).

    Attributes:
        nx, ny: pores per row / per column; the particle grid is (ny+1) x (nx+1).
        kind: one of ``KINDS``; says which contacts the scene models.
        radius: sphere radius R (m), the same for all particles.
        young: the model's Hertz modulus E (Pa): f = (4/3) sqrt(R/2) E h^{3/2}.
        positions: (n, 2) initial scene centres (m). For chains these are offset
            transversally so chains do not touch; use ``reference`` for lattice positions.
        reference: (n, 2) the same particles' initial lattice positions (m).
        grid_index: (n, 2) int, (J, I) of each body; body k is particle grid[J, I].
        blocked: (n, 2) bool, True where the x / y degree of freedom is blocked.
        forces: (n, 2) external force on each particle (N), held constant.
        pairs: (m, 2) int body ids of the lattice-neighbour pairs meant to be in contact.
        h0: initial overlap of every contact (m), 2R - 2a(1 - eps0) (= eps0 * 2a for R = a).
    """

    nx: int
    ny: int
    kind: str
    radius: float
    young: float
    positions: np.ndarray
    reference: np.ndarray
    grid_index: np.ndarray
    blocked: np.ndarray
    forces: np.ndarray
    pairs: np.ndarray
    h0: float

    def __post_init__(self):
        n = self.positions.shape[0]
        _check(self.kind in KINDS, f"kind {self.kind!r} must be one of {KINDS}")
        _check(self.radius > 0 and np.isfinite(self.radius), f"radius {self.radius} must be > 0 m")
        _check(self.young > 0 and np.isfinite(self.young), f"young {self.young} must be > 0 Pa")
        for name, arr, shape in (("positions", self.positions, (n, 2)),
                                 ("reference", self.reference, (n, 2)),
                                 ("grid_index", self.grid_index, (n, 2)),
                                 ("blocked", self.blocked, (n, 2)),
                                 ("forces", self.forces, (n, 2))):
            _check(arr.shape == shape, f"{name} has shape {arr.shape}, expected {shape}")
        _check(bool(np.all(np.isfinite(self.positions))), "positions must be finite")
        _check(bool(np.all(np.isfinite(self.forces))), "forces must be finite (N)")
        _check(self.pairs.ndim == 2 and self.pairs.shape[1] == 2,
               f"pairs has shape {self.pairs.shape}, expected (m, 2)")
        _check(self.pairs.size == 0 or (self.pairs.min() >= 0 and self.pairs.max() < n),
               f"pairs must hold body ids in 0..{n - 1}")

    @property
    def n_bodies(self) -> int:
        """Number of spheres in the scene."""
        return self.positions.shape[0]

    @property
    def grid_shape(self) -> tuple[int, int]:
        """(ny+1, nx+1): the particle grid."""
        return (self.ny + 1, self.nx + 1)


def _check(ok: bool, message: str) -> None:
    if not ok:
        raise ValueError(message)


def _validate_geometry(nx: int, ny: int, a: float, R: float, E: float, eps0: float) -> None:
    _check(int(nx) == nx and nx >= 1, f"nx {nx} must be an integer >= 1")
    _check(int(ny) == ny and ny >= 1, f"ny {ny} must be an integer >= 1")
    _check(a > 0, f"a {a} must be > 0 m")
    _check(R > 0, f"R {R} must be > 0 m")
    _check(E > 0, f"E {E} must be > 0 Pa")
    _check(0 <= eps0 < 1, f"eps0 {eps0} must be in [0, 1)")
    # Lattice neighbours must overlap (h > 0), diagonal neighbours must not touch.
    spacing = 2 * a * (1 - eps0)
    _check(spacing < 2 * R,
           f"centre spacing 2a(1-eps0) = {spacing:.3e} m must be < 2R = {2 * R:.3e} m")
    _check(np.sqrt(2) * spacing > 2 * R,
           f"diagonal neighbours would touch: sqrt(2) 2a(1-eps0) = "
           f"{np.sqrt(2) * spacing:.3e} m <= 2R")


def _grid_forces(forces, nx: int, ny: int) -> np.ndarray:
    f = np.asarray(forces, dtype=float)
    shape = (ny + 1, nx + 1, 2)
    _check(f.shape == shape, f"forces has shape {f.shape}, expected (ny+1, nx+1, 2) = {shape}")
    return f


def lattice_positions(nx: int, ny: int, a: float, eps0: float) -> np.ndarray:
    """Initial (pre-stressed) particle centres, shape (ny+1, nx+1, 2) (m).

    Particle (I, J) sits at (I, J) * (2a - h0) with h0 = eps0 * 2a.
    """
    s = 2 * a * (1 - eps0)
    J, I = np.meshgrid(np.arange(ny + 1), np.arange(nx + 1), indexing="ij")
    return np.stack([I * s, J * s], axis=-1).astype(float)


def _body_ids(nx: int, ny: int) -> np.ndarray:
    """Body id of each particle, shape (ny+1, nx+1): id = J*(nx+1) + I."""
    return np.arange((ny + 1) * (nx + 1)).reshape(ny + 1, nx + 1)


def _horizontal_pairs(ids: np.ndarray) -> np.ndarray:
    """(I,J)-(I+1,J) pairs in [J, I] order, shape ((ny+1)*nx, 2)."""
    return np.stack([ids[:, :-1].ravel(), ids[:, 1:].ravel()], axis=1)


def _vertical_pairs(ids: np.ndarray) -> np.ndarray:
    """(I,J)-(I,J+1) pairs in [J, I] order, shape (ny*(nx+1), 2)."""
    return np.stack([ids[:-1, :].ravel(), ids[1:, :].ravel()], axis=1)


def _grid_index(nx: int, ny: int) -> np.ndarray:
    J, I = np.meshgrid(np.arange(ny + 1), np.arange(nx + 1), indexing="ij")
    return np.stack([J.ravel(), I.ravel()], axis=1)


def lattice_problem(nx: int, ny: int, a: float, R: float, E: float, eps0: float,
                    forces) -> DemProblem:
    """The spec §1 lattice in one layer, walls made of the outer ring of particles.

    Args:
        nx, ny: pores per row / column.
        a: half the lattice spacing (m); R: sphere radius (m); E: Hertz modulus (Pa).
        eps0: pre-strain; every contact starts compressed by h0 = eps0 * 2a.
        forces: (ny+1, nx+1, 2) external force per particle (N), project axes.

    Particles with I = 0 or nx are blocked in x, J = 0 or ny blocked in y (corners in
    both). Forces on blocked components have no effect.
    """
    _validate_geometry(nx, ny, a, R, E, eps0)
    f = _grid_forces(forces, nx, ny)
    pos = lattice_positions(nx, ny, a, eps0)
    ids = _body_ids(nx, ny)
    blocked = np.zeros((ny + 1, nx + 1, 2), dtype=bool)
    blocked[:, [0, nx], 0] = True
    blocked[[0, ny], :, 1] = True
    pairs = np.concatenate([_horizontal_pairs(ids), _vertical_pairs(ids)])
    return DemProblem(nx=nx, ny=ny, kind="lattice", radius=float(R), young=float(E),
                      positions=pos.reshape(-1, 2), reference=pos.reshape(-1, 2).copy(),
                      grid_index=_grid_index(nx, ny), blocked=blocked.reshape(-1, 2),
                      forces=f.reshape(-1, 2).copy(), pairs=pairs,
                      h0=2 * R - 2 * a * (1 - eps0))


def chain_problems(nx: int, ny: int, a: float, R: float, E: float, eps0: float, forces,
                   direction: str = "x") -> DemProblem:
    """All isolated chains of one direction, in one scene, far apart.

    ``direction="x"``: each particle row J is an x-chain (I = 0 and nx blocked in x, all
    blocked in y), loaded by the x-component of the particle forces. ``"y"``: each column I
    is a y-chain (J = 0 and ny blocked in y, all blocked in x), loaded by the y-components.
    Chains are shifted transversally by ``CHAIN_PITCH_DIAMETERS`` diameters per chain so
    they do not interact; ``reference`` keeps the lattice positions. Arguments as in
    :func:`lattice_problem`.
    """
    _check(direction in ("x", "y"), f"direction {direction!r} must be 'x' or 'y'")
    _validate_geometry(nx, ny, a, R, E, eps0)
    f = _grid_forces(forces, nx, ny)
    ref = lattice_positions(nx, ny, a, eps0)
    ids = _body_ids(nx, ny)
    pitch = CHAIN_PITCH_DIAMETERS * 2 * R
    pos = ref.copy()
    blocked = np.zeros((ny + 1, nx + 1, 2), dtype=bool)
    load = np.zeros_like(f)
    if direction == "x":
        J = np.arange(ny + 1)[:, None]
        pos[..., 1] = J * pitch
        blocked[..., 1] = True
        blocked[:, [0, nx], 0] = True
        load[..., 0] = f[..., 0]
        pairs, kind = _horizontal_pairs(ids), "chain_x"
    else:
        I = np.arange(nx + 1)[None, :]
        pos[..., 0] = I * pitch
        blocked[..., 0] = True
        blocked[[0, ny], :, 1] = True
        load[..., 1] = f[..., 1]
        pairs, kind = _vertical_pairs(ids), "chain_y"
    return DemProblem(nx=nx, ny=ny, kind=kind, radius=float(R), young=float(E),
                      positions=pos.reshape(-1, 2), reference=ref.reshape(-1, 2),
                      grid_index=_grid_index(nx, ny), blocked=blocked.reshape(-1, 2),
                      forces=load.reshape(-1, 2), pairs=pairs,
                      h0=2 * R - 2 * a * (1 - eps0))


def grid_displacement(problem: DemProblem, final_positions: np.ndarray) -> np.ndarray:
    """Displacements from the initial state, shape (ny+1, nx+1, 2) (m), project axes.

    Args:
        final_positions: (n, 2) final scene centres (m), body order of ``problem``.
    """
    u = np.asarray(final_positions, dtype=float) - problem.positions
    out = np.zeros(problem.grid_shape + (2,))
    out[problem.grid_index[:, 0], problem.grid_index[:, 1]] = u
    return out


def lattice_overlaps(grid_positions: np.ndarray, R: float) -> tuple[np.ndarray, np.ndarray]:
    """Overlaps h = 2R - centre distance (m) of all lattice-neighbour pairs.

    Args:
        grid_positions: (ny+1, nx+1, 2) particle centres (m).
        R: sphere radius (m).
    Returns:
        (horizontal (ny+1, nx), vertical (ny, nx+1)); positive = compression.
    """
    p = np.asarray(grid_positions, dtype=float)
    dh = np.linalg.norm(p[:, 1:] - p[:, :-1], axis=-1)
    dv = np.linalg.norm(p[1:, :] - p[:-1, :], axis=-1)
    return 2 * R - dh, 2 * R - dv


def problem_overlaps(problem: DemProblem,
                     displacement: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lattice-neighbour overlaps (m) of the lattice displaced by ``displacement``.

    For chain problems only the chain direction is modelled: the other direction's
    array is NaN (x-chains give horizontal overlaps, y-chains vertical ones).
    """
    grid_ref = np.zeros(problem.grid_shape + (2,))
    grid_ref[problem.grid_index[:, 0], problem.grid_index[:, 1]] = problem.reference
    h_hor, h_ver = lattice_overlaps(grid_ref + displacement, problem.radius)
    if problem.kind == "chain_x":
        h_ver = np.full_like(h_ver, np.nan)
    elif problem.kind == "chain_y":
        h_hor = np.full_like(h_hor, np.nan)
    return h_hor, h_ver


def hertz_force(h, R: float, E: float):
    """Model Hertz law f = (4/3) sqrt(R/2) E h^{3/2} (N), zero for h <= 0 (no tension)."""
    h = np.asarray(h, dtype=float)
    return (4.0 / 3.0) * np.sqrt(R / 2.0) * E * np.where(h > 0, h, 0.0) ** 1.5


def hertz_residual(problem: DemProblem, final_positions: np.ndarray) -> float:
    """Equilibrium check of final positions under the model's Hertz law.

    Sums the Hertz forces of the neighbour pairs (computed from positions) and the
    external forces on every free degree of freedom; returns max |residual| divided by the
    mean force of the pairs in contact (dimensionless). NaN if no pair is in contact.
    """
    x = np.asarray(final_positions, dtype=float)
    i, j = problem.pairs[:, 0], problem.pairs[:, 1]
    d = x[j] - x[i]
    dist = np.linalg.norm(d, axis=1)
    f = hertz_force(2 * problem.radius - dist, problem.radius, problem.young)
    fvec = (f / dist)[:, None] * d  # force on j, pushing it away from i
    total = problem.forces.copy()
    np.add.at(total, j, fvec)
    np.add.at(total, i, -fvec)
    free = ~problem.blocked
    touching = f > 0
    if not touching.any():
        return float("nan")
    return float(np.max(np.abs(total[free]), initial=0.0) / np.mean(f[touching]))
