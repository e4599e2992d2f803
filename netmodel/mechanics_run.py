"""Mechanics-only scenes (``run.mode = "mechanics"``): equilibrium under given pore pressures.

No vapour and no drying are built. The pressures of ``run.pressure_file`` (a .npy array of
shape (ny, nx), Pa, gauge: liquid < 0, air 0) are applied to the pre-stressed lattice in one
solve; ``"paper"`` takes them as one load increment (or ``mechanics.substeps`` increments).

Result layout (same names as drying runs)::

    / attrs            scene, netmodel_version, complete, run_mode = "mechanics"
    /input/pressure    (ny, nx) Pa, the loads
    /mechanics/displacement        (ny+1, nx+1, 2) m, x right, y down, particle (I, J) at [J, I]
    /mechanics/overlap_horizontal  (ny+1, nx) m
    /mechanics/overlap_vertical    (ny, nx+1) m
    /mechanics attrs   converged, stable, residual, iterations, open_contacts,
                       max_displacement_over_R, fallbacks, clipped_throats,
                       min_tangent_eigenvalue_over_K
    /network/throat_radius_initial_vertical, ..._horizontal, throat_radius_vertical, ..._horizontal
    /timing attrs      wall_time_s
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import __version__
from .coupling import lattice_from_scene, solver_from_scene
from .errors import InputFileError
from .mechanics import updated_throat_radii
from .network import Network, initial_throat_radii
from .results import atomic_h5, write_group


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


@dataclass
class MechanicsOnlyResult:
    pressure: np.ndarray
    fields: dict[str, np.ndarray]
    attrs: dict[str, float | int | bool]
    network: dict[str, np.ndarray]
    wall_time_s: float


def run_mechanics(scene: dict, pressure: np.ndarray | None = None) -> MechanicsOnlyResult:
    """Equilibrium of the pre-stressed lattice under ``pressure`` (default: the file's)."""
    net = Network.from_scene(scene)
    if pressure is None:
        pressure = load_pressure(scene["run"]["pressure_file"], (net.ny, net.nx))
    t0 = time.perf_counter()
    lattice = lattice_from_scene(scene)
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
    attrs = {
        "converged": bool(res.converged), "stable": bool(res.stable),
        "residual": float(res.residual), "iterations": int(res.iterations),
        "open_contacts": int(res.open_contacts),
        "max_displacement_over_R": float(res.max_displacement_over_R),
        "fallbacks": int(res.fallbacks), "clipped_throats": int(update.clipped),
        "min_tangent_eigenvalue_over_K": float(res.min_tangent_eigenvalue_over_K),
    }
    fields = {"displacement": res.displacement, "overlap_horizontal": res.overlap_horizontal,
              "overlap_vertical": res.overlap_vertical}
    network = {"throat_radius_initial_vertical": r_v0, "throat_radius_initial_horizontal": r_h0,
               "throat_radius_vertical": update.vertical,
               "throat_radius_horizontal": update.horizontal}
    return MechanicsOnlyResult(pressure, fields, attrs, network, wall)


def write_mechanics_result(path: str | Path, result: MechanicsOnlyResult, scene_text: str) -> None:
    with atomic_h5(path) as h5:
        h5.attrs["scene"] = scene_text
        h5.attrs["netmodel_version"] = __version__
        h5.attrs["complete"] = True
        h5.attrs["run_mode"] = "mechanics"
        write_group(h5, "input", {"pressure": result.pressure})
        write_group(h5, "mechanics", result.fields, result.attrs)
        write_group(h5, "network", result.network)
        write_group(h5, "timing", attrs={"wall_time_s": result.wall_time_s})


def summary(result: MechanicsOnlyResult) -> str:
    a = result.attrs
    state = "converged" if a["converged"] else "NOT converged"
    stable = "" if a["stable"] else ", tangent NOT positive definite (unstable)"
    return (f"mechanics {state}{stable}: max |u|/R {a['max_displacement_over_R']:.4g}, "
            f"open contacts {a['open_contacts']}, residual {a['residual']:.3g}, "
            f"wall {result.wall_time_s:.2f} s")
