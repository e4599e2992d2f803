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

from .coupling import MechanicsFailure, solve_or_fail, solver_from_scene
from .errors import InputFileError
from .mechanics import updated_throat_radii
from .medium import Medium
from .network import initial_throat_radii
from .result import Record, Result
from .scene import SCALE_MAX, Scene


def load_pressure(path: str | Path, shape: tuple[int, int]) -> np.ndarray:
    """Read and check a pore-pressure file: a .npy array (ny, nx) of finite reals in Pa.

    The header is read and checked (magic, dtype, shape) before any data, so a file that
    is not .npy (an .npz renamed, an empty or truncated file, a malformed header, a
    pickled object array) is one :class:`InputFileError` line, and a header announcing a
    huge array allocates nothing.
    """
    name = f"run.pressure_file {str(path)!r}"
    if Path(path).exists() and not Path(path).is_file():  # a folder, or a FIFO open() blocks on
        raise InputFileError(f"{name} is not a regular file; allowed: a .npy file")
    try:
        fh = open(path, "rb")
    except FileNotFoundError:
        raise InputFileError(f"{name} does not exist") from None
    except OSError as exc:
        raise InputFileError(f"{name} cannot be read: {exc.strerror or exc}") from None
    with fh:
        try:
            version = np.lib.format.read_magic(fh)
            read_header = {(1, 0): np.lib.format.read_array_header_1_0,
                           (2, 0): np.lib.format.read_array_header_2_0}.get(version)
            if read_header is None:
                raise ValueError(f"unsupported .npy format version {version}")
            file_shape, _, dtype = read_header(fh)
        except Exception as exc:  # noqa: BLE001 - numpy raises many kinds on a bad header
            raise InputFileError(
                f"{name} is not a readable .npy array ({_one_line(exc)}); allowed: a file "
                f"written by numpy.save, shape (ny, nx) = {shape}, Pa") from None
        if tuple(file_shape) != tuple(shape):
            raise InputFileError(
                f"{name} has shape {tuple(file_shape)}; allowed: (ny, nx) = {shape}")
        if dtype.hasobject or not np.issubdtype(dtype, np.number) \
                or np.issubdtype(dtype, np.complexfloating):
            raise InputFileError(
                f"{name} has dtype {dtype}; allowed: real numbers (Pa)")
        try:
            fh.seek(0)
            p = np.lib.format.read_array(fh, allow_pickle=False)
        except Exception as exc:  # noqa: BLE001 - a truncated body, say
            raise InputFileError(f"{name} is not a readable .npy array ({_one_line(exc)}); "
                                 f"allowed: a file written by numpy.save") from None
    p = p.astype(float)
    if not np.all(np.isfinite(p)):
        raise InputFileError(
            f"{name} holds {int(np.sum(~np.isfinite(p)))} NaN/inf "
            f"values; allowed: finite pressures in Pa")
    if p.size and np.max(np.abs(p)) > SCALE_MAX:
        raise InputFileError(
            f"{name} holds pressures up to {np.max(np.abs(p)):.3g} Pa in magnitude; allowed: "
            f"|p| <= {SCALE_MAX:g} Pa (the scale limit of every dimensional input)")
    return p


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def run_mechanics(scene: dict, pressure: np.ndarray | None = None) -> Result:
    """Equilibrium of the pre-stressed lattice under ``pressure`` (default: the file's).

    A solver that breaks down, or a state that is not finite (never "converged"), raises
    :class:`~netmodel.coupling.MechanicsFailure`; for a non-finite state its ``result`` is
    the run's result with ``complete = false``, ``stop_reason = "failed"``.
    """
    medium = Medium.from_scene(scene)
    net = medium.network
    if pressure is None:
        pressure = load_pressure(scene["run"]["pressure_file"], (net.ny, net.nx))
    t0 = time.perf_counter()
    lattice = medium.lattice()
    solver = solver_from_scene(scene, lattice)
    model = scene["mechanics"]["model"]
    res = solve_or_fail(solver, pressure, model, "under run.pressure_file")
    finite = np.isfinite(res.max_displacement_over_R) and np.all(np.isfinite(res.displacement)) \
        and np.all(np.isfinite(res.overlap_horizontal)) \
        and np.all(np.isfinite(res.overlap_vertical))
    r_v0, r_h0 = initial_throat_radii(net, scene["network"]["mean_throat_radius"],
                                      scene["disorder"]["lambda"], scene["disorder"]["seed"])
    h_init, v_init = lattice.initial_overlaps()
    with np.errstate(all="ignore"):  # a non-finite state gives non-finite radii: reported
        update = updated_throat_radii(
        r_v0, r_h0, res.overlap_horizontal, res.overlap_vertical,
        mode=scene["mechanics"]["aperture"], a=lattice.a, R=lattice.R,
        previous_overlap_horizontal=h_init, previous_overlap_vertical=v_init,
        initial_radius_vertical=r_v0, initial_radius_horizontal=r_h0,
            initial_overlap=lattice.h0, min_radius=scene["mechanics"]["min_throat_radius"])
    wall = time.perf_counter() - t0
    flags = Record(
        converged=bool(res.converged and finite), stable=bool(res.stable),
        residual=float(res.residual), iterations=int(res.iterations),
        open_contacts=int(res.open_contacts),
        max_displacement_over_R=float(res.max_displacement_over_R),
        fallbacks=int(res.fallbacks), clipped_throats=int(update.clipped),
        min_tangent_eigenvalue_over_K=float(res.min_tangent_eigenvalue_over_K),
        energy=float(res.energy), branches=int(res.branches),
        other_branch_energy=float(res.other_branch_energy))
    result = Result(
        scene=Scene(scene), run_mode="mechanics", complete=bool(finite),
        stop_reason="solved" if finite else "failed",
        network=Record(throat_radius_initial_vertical=r_v0, throat_radius_initial_horizontal=r_h0,
                       throat_radius_vertical=update.vertical,
                       throat_radius_horizontal=update.horizontal),
        mechanics=Record(displacement=res.displacement, overlap_horizontal=res.overlap_horizontal,
                         overlap_vertical=res.overlap_vertical),
        mechanics_flags=flags, input_pressure=np.asarray(pressure, dtype=float),
        timing=Record(wall_time_s=wall))
    if not finite:
        raise MechanicsFailure(
            f"mechanics.model = {model!r} produced a non-finite state under run.pressure_file "
            f"(max |u|/R {res.max_displacement_over_R:.3g}; pressures up to "
            f"{np.max(np.abs(pressure), initial=0.0):.3g} Pa against grains.young_modulus = "
            f"{scene['grains']['young_modulus']:.3g} Pa)", result)
    return result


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
