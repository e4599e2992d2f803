"""Mechanics-only scenes (``run.mode = "mechanics"``): equilibrium under given pore pressures.

No vapour and no drying are built. The pressures of ``run.pressure_file`` (a .npy array of
shape (ny, nx), Pa, gauge: liquid < 0, air 0) are applied to the pre-stressed lattice in one
solve; ``"paper"`` takes them as one load increment (or ``mechanics.substeps`` increments).
The result is an ordinary :class:`~netmodel.result.Result` with ``run_mode = "mechanics"``;
its fields are the schema's ``mechanics`` rows (:mod:`netmodel.schema`).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .coupling import solver_from_scene
from .errors import InputFileError
from .mechanics import updated_throat_radii
from .medium import Medium
from .network import initial_throat_radii
from .result import Record, Result
from .scene import Scene


def load_pressure(path: str | Path, shape: tuple[int, int]) -> np.ndarray:
    """Read and check a pore-pressure file: (ny, nx) finite floats in Pa."""
    try:
        p = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise InputFileError(f"run.pressure_file {str(path)!r} does not exist") from None
    except (OSError, ValueError) as exc:
        raise InputFileError(
            f"run.pressure_file {str(path)!r} is not a readable .npy array: {exc}") from None
    if p.shape != shape:
        raise InputFileError(
            f"run.pressure_file {str(path)!r} has shape {p.shape}; allowed: (ny, nx) = {shape}")
    if not np.issubdtype(p.dtype, np.number) or np.iscomplexobj(p):
        raise InputFileError(
            f"run.pressure_file {str(path)!r} has dtype {p.dtype}; allowed: real numbers (Pa)")
    p = p.astype(float)
    if not np.all(np.isfinite(p)):
        raise InputFileError(
            f"run.pressure_file {str(path)!r} holds {int(np.sum(~np.isfinite(p)))} NaN/inf "
            f"values; allowed: finite pressures in Pa")
    return p


def run_mechanics(scene: dict, pressure: np.ndarray | None = None) -> Result:
    """Equilibrium of the pre-stressed lattice under ``pressure`` (default: the file's)."""
    medium = Medium.from_scene(scene)
    net = medium.network
    if pressure is None:
        pressure = load_pressure(scene["run"]["pressure_file"], (net.ny, net.nx))
    t0 = time.perf_counter()
    lattice = medium.lattice()
    solver = solver_from_scene(scene, lattice)
    res = solver.solve(pressure)
    r_v0, r_h0 = initial_throat_radii(net, scene["network"]["mean_throat_radius"],
                                      scene["disorder"]["lambda"], scene["disorder"]["seed"])
    h_init, v_init = lattice.initial_overlaps()
    update = updated_throat_radii(
        r_v0, r_h0, res.overlap_horizontal, res.overlap_vertical,
        mode=scene["mechanics"]["aperture"], a=lattice.a, R=lattice.R,
        previous_overlap_horizontal=h_init, previous_overlap_vertical=v_init,
        initial_radius_vertical=r_v0, initial_radius_horizontal=r_h0,
        initial_overlap=lattice.h0, min_radius=scene["mechanics"]["min_throat_radius"])
    wall = time.perf_counter() - t0
    flags = Record(
        converged=bool(res.converged), stable=bool(res.stable),
        residual=float(res.residual), iterations=int(res.iterations),
        open_contacts=int(res.open_contacts),
        max_displacement_over_R=float(res.max_displacement_over_R),
        fallbacks=int(res.fallbacks), clipped_throats=int(update.clipped),
        min_tangent_eigenvalue_over_K=float(res.min_tangent_eigenvalue_over_K),
        energy=float(res.energy), branches=int(res.branches),
        other_branch_energy=float(res.other_branch_energy))
    return Result(
        scene=Scene(scene), run_mode="mechanics", complete=True, stop_reason="solved",
        network=Record(throat_radius_initial_vertical=r_v0, throat_radius_initial_horizontal=r_h0,
                       throat_radius_vertical=update.vertical,
                       throat_radius_horizontal=update.horizontal),
        mechanics=Record(displacement=res.displacement, overlap_horizontal=res.overlap_horizontal,
                         overlap_vertical=res.overlap_vertical),
        mechanics_flags=flags, input_pressure=np.asarray(pressure, dtype=float),
        timing=Record(wall_time_s=wall))


def summary(result: Result) -> str:
    """One line: converged or not, stability, max |u|/R, open contacts, residual, wall time."""
    a = result.mechanics_flags
    state = "converged" if a["converged"] else "NOT converged"
    stable = "" if a["stable"] else ", tangent NOT positive definite (unstable)"
    if int(a.get("branches", 0)) >= 2:
        stable += (f", NOT unique: {int(a['branches'])} stable equilibria found, kept the "
                   f"lowest energy ({a['energy']:.6g} J; next {a['other_branch_energy']:.6g} J)")
    return (f"mechanics {state}{stable}: max |u|/R {a['max_displacement_over_R']:.4g}, "
            f"open contacts {a['open_contacts']}, residual {a['residual']:.3g}, "
            f"wall {result.timing['wall_time_s']:.2f} s")
