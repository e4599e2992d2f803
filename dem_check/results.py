"""HDF5 files of the DEM cross-check. The names below are a stable contract for reports.

Conventions: SI units (m, N, Pa, s); particle arrays (ny+1, nx+1, 2) with particle (I, J) at
[J, I, :], component 0 = x (right), 1 = y (down), exactly as netmodel's
``/mechanics/displacement``; horizontal contacts (ny+1, nx), vertical contacts (ny, nx+1)
([J, I]); vertical throats (ny, nx), horizontal throats (ny, nx-1) (spec §1). Errors are
dimensionless (see :mod:`dem_check.compare`); an error is NaN when its DEM reference did not
converge (for instance a buckled lattice). Files are written to a temporary file in the
target folder and renamed when complete.

``python -m dem_check run`` -> one case::

    /                     attrs format = "dem_check.run/1", dem_check_version,
                          netmodel_version, yade_version, created (UTC, ISO 8601),
                          wall_time_s, source (path), source_type ("scene" | "result"),
                          snapshot (-1 = none), load ("finger" | "random" |
                          "pressure_file" | "snapshot"), kind ("lattice" | "chains"),
                          scene (the resolved netmodel scene, TOML), tolerance, timeout_s
    /input/pressure       (ny, nx) Pa, pore gauge pressures; attrs: the load's parameters
                          (snapshot, snapshot_kind, saturation, time_nd, pressure_liquid, ...)
    /input/forces         (ny+1, nx+1, 2) N, netmodel Lattice.pressure_forces(pressure)
    /medium               attrs nx, ny, a, R, E, eps0, h0, surface_tension,
                          mean_throat_radius
    /stability            attrs min_eigenvalue_over_K (netmodel, pre-stressed),
                          min_eigenvalue_over_K_closed_form, stable, geometric_ratio
                          (F0/(K0 L0)), kinematic_amplification_max (a_max)
    /dem/displacement     (ny+1, nx+1, 2) m   DEM equilibrium of the chosen kind (chains:
                                              x from the x-chains, y from the y-chains)
    /dem/overlap_horizontal (ny+1, nx) m, /dem/overlap_vertical (ny, nx+1) m,
                          from the DEM positions, > 0 compressed
    /dem/throat_radius_change_vertical   (ny, nx) m    r_geo(h_DEM) - r_geo(h0)
    /dem/throat_radius_change_horizontal (ny, nx-1) m
    /dem                  attrs kind, status ("converged" | "buckled" | "not_converged"),
                          buckling_criterion (for buckled: "converged_off_lattice" |
                          "runaway" | "perturbation_grew", else ""), perturbation_growth
                          (how far the packing moved after the stability kick, in kicks),
                          ramp_stages (load increments), energy (J, netmodel's potential
                          energy at the DEM state), model_residual (netmodel's force residual
                          there / f(h0)), model_min_eigenvalue_over_K (netmodel's tangent
                          there), the last three for a converged lattice only,
                          message, tolerance (requested), residual, residual_hertz, steps,
                          wall_time_s (stepping), total_time_s (subprocesses), max_disp_over_R,
                          n_contacts, n_extra_contacts, n_missing_contacts, yade_version,
                          precision; max_displacement, max_overlap_change,
                          max_aperture_change (m: the error scales); eq7_error_max,
                          eq7_bound_max (m), eq7_worst_ratio_to_upper (<= 1),
                          eq7_worst_ratio_to_lower (>= 1): Eq. 7 on the DEM overlaps
    /dem/runs/<run>       attrs of each YADE run (<run> = lattice | chain_x | chain_y):
                          status, message, tolerance (used), residual, residual_hertz, steps,
                          wall_time_s, total_time_s, setup_time_s, dt, max_disp_over_R,
                          n_contacts, n_extra_contacts, n_missing_contacts, n_bodies,
                          buckling_criterion, perturbation_growth, ramp_stages
    /netmodel/<solver>/displacement, overlap_horizontal, overlap_vertical   (as /dem)
    /netmodel/<solver>    attrs model, option_<name>, wall_time_s (median solve), repeats,
                          converged, stable, residual, open_contacts, fallbacks,
                          max_displacement_over_R, min_tangent_eigenvalue_over_K, energy,
                          branches, other_branch_energy, branch_switched (newton_2d's branch
                          search; NaN / 0 for the chain models), for the chain models and
                          a chain-model stored state lattice_displacement_l2 and
                          lattice_kinematic_bound (compare.kinematic_check), and the
                          errors <kind>_<error> against /dem, <error> one of
                          displacement_max, displacement_rms, overlap_max, overlap_rms,
                          aperture_eq7_max, aperture_eq7_rms, aperture_exact_max,
                          aperture_exact_rms (e.g. lattice_displacement_max)
                          <solver> = paper_s1 | paper_s4 | paper_s16 | chain_exact |
                          newton_2d, and stored: the mechanics a result file holds for this
                          pressure (a drying run's breakthrough snapshot: the coupled run's
                          state along its event path; a mechanics-only result), attrs model
                          and errors. Saturation snapshots are not paired with their
                          mechanics (netmodel solves mechanics after events, the snapshot
                          pressure is later): /input/pressure attr stored_mechanics says so
    /yade_tolerance       (kind lattice, converged) YADE's own error-against-time curve:
                          tolerance, steps, stepping_time_s, run_time_s, residual,
                          displacement_error_max, displacement_error_rms (against its
                          final state), error_vs_newton_2d_max, all (k,);
                          attrs reference_tolerance

``python -m dem_check study`` -> the stability map and the error-against-time study::

    /                     attrs format = "dem_check.study/1", quick, dem_check_version,
                          netmodel_version, yade_version, created, wall_time_s, cpu_count,
                          tolerance, timeout_s
    /stability/n          (k,) pores per side (n x n lattices)
    /stability/eps0       (m,)
    /stability/min_eigenvalue_over_K             (m, k) netmodel, pre-stressed state
    /stability/min_eigenvalue_over_K_closed_form (m, k) dem_check.theory
    /stability/eigenvalue_time_s                 (m, k) s per netmodel eigenvalue
    /stability/critical_n (m,) smallest unstable n (closed form), /stability/geometric_ratio
    /stability/dem/<j>    attrs n, eps0, min_eigenvalue_over_K, predicted ("stable" |
                          "unstable"), pressure_liquid (Pa, finger load), status (DEM),
                          confirmed (converged where stable, buckled where unstable),
                          max_disp_over_R, steps, wall_time_s, total_time_s, residual,
                          newton_2d_displacement_error_max (stable points)
    /cases/<name>         one group per load, laid out like a run file's root except that
                          both DEM kinds are present, as dem_lattice/ and dem_chains/ (each
                          laid out like /dem), and netmodel errors carry both prefixes
                          (lattice_..., chains_...; the chains_ errors leave out what the
                          chain equations do not determine: particles floating between
                          tied open bonds, counted in dem_chains attrs
                          undetermined_components and tied_open_bonds, see
                          compare.field_errors); attrs name, load, origin ("synthetic"
                          or "drying_run") and, for drying runs, lambda, seed, the drying
                          run's mechanics model and snapshot
    /error_vs_time/case, method, reference          (r,) str
    /error_vs_time/displacement_error_max, displacement_error_rms, time_s   (r,)
                          one row per (case, netmodel solver, DEM kind) with the solver's
                          median solve time, and per (case, YADE tolerance) with
                          method "yade_tol_1e-06" etc., reference "yade_tightest" and the
                          run time of a YADE run stopped at that tolerance
"""

from __future__ import annotations

import datetime
from pathlib import Path

import h5py
import numpy as np

from netmodel.results import atomic_h5

from .compare import Case, DemEquilibrium, ERROR_NAMES, run_attrs, throat_radius_change

__all__ = ["RUN_FORMAT", "STUDY_FORMAT", "atomic_h5", "write_case", "write_run",
           "common_attrs"]

RUN_FORMAT = "dem_check.run/1"
STUDY_FORMAT = "dem_check.study/1"
VERSION = "0.1.0"


def _attrs(obj, values: dict) -> None:
    for k, v in values.items():
        if v is None:
            continue
        obj.attrs[k] = v


def common_attrs() -> dict:
    """Versions and creation time shared by every file."""
    import netmodel
    return dict(dem_check_version=VERSION,
                netmodel_version=getattr(netmodel, "__version__", "unknown"),
                created=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"))


def _write_dem(g: h5py.Group, dem: DemEquilibrium, case: Case) -> None:
    g.create_dataset("displacement", data=dem.displacement)
    g.create_dataset("overlap_horizontal", data=dem.overlap_horizontal)
    g.create_dataset("overlap_vertical", data=dem.overlap_vertical)
    dv, dh = throat_radius_change(dem.overlap_horizontal, dem.overlap_vertical, case.medium)
    g.create_dataset("throat_radius_change_vertical", data=dv)
    g.create_dataset("throat_radius_change_horizontal", data=dh)
    _attrs(g, dem.attrs())
    _attrs(g, case.scales.get(dem.kind, {}))
    _attrs(g, {f"eq7_{k}": v for k, v in case.eq7_dem.get(dem.kind, {}).items()})
    _attrs(g, case.dem_model.get(dem.kind, {}))
    if dem.kind == "chains" and case.undetermined is not None:
        _attrs(g, dict(undetermined_components=case.undetermined.components,
                       tied_open_bonds=case.undetermined.tied_bonds))
    runs = g.create_group("runs")
    for name, run in dem.runs.items():
        _attrs(runs.create_group(name), run_attrs(run, dem.tolerances[name]))


def write_case(g: h5py.Group, case: Case, dem_groups: dict) -> None:
    """Write one case into group ``g``; dem_groups maps DEM kind -> group name."""
    inp = g.create_group("input")
    _attrs(inp.create_dataset("pressure", data=case.load.pressure), case.load.attrs)
    inp.attrs["load"] = case.load.name
    inp.create_dataset("forces", data=case.forces)
    _attrs(g.create_group("medium"), case.medium.attrs())
    _attrs(g.create_group("stability"), case.stability)
    for kind, dem in case.dem.items():
        _write_dem(g.create_group(dem_groups[kind]), dem, case)
    net = g.create_group("netmodel")
    for name, run in case.solvers.items():
        s = net.create_group(name)
        s.create_dataset("displacement", data=run.displacement)
        s.create_dataset("overlap_horizontal", data=run.overlap_horizontal)
        s.create_dataset("overlap_vertical", data=run.overlap_vertical)
        _attrs(s, run.attrs())
        for kind, errs in case.errors[name].items():
            _attrs(s, {f"{kind}_{k}": errs[k] for k in ERROR_NAMES})
        _attrs(s, case.kinematic.get(name, {}))
    if case.stored is not None and "stored" in case.errors:
        s = net.create_group("stored")
        for k in ("displacement", "overlap_horizontal", "overlap_vertical"):
            if k in case.stored:
                s.create_dataset(k, data=case.stored[k])
        s.attrs["model"] = str(case.stored.get("model", ""))
        for kind, errs in case.errors["stored"].items():
            _attrs(s, {f"{kind}_{k}": errs[k] for k in ERROR_NAMES})
        _attrs(s, case.kinematic.get("stored", {}))
    c = case.yade_curve
    if c is not None:
        y = g.create_group("yade_tolerance")
        for k in ("tolerance", "steps", "stepping_time_s", "run_time_s", "residual",
                  "displacement_error_max", "displacement_error_rms", "error_vs_newton_2d_max"):
            y.create_dataset(k, data=getattr(c, k))
        y.attrs["reference_tolerance"] = c.reference_tolerance


def write_run(path: str | Path, case: Case, source, kind: str, tolerance: float,
              timeout_s: float, wall_time_s: float) -> None:
    """Write a ``dem_check run`` result (layout in the module docstring), atomically."""
    with atomic_h5(path) as h5:
        _attrs(h5, common_attrs())
        dem = case.dem[kind]
        _attrs(h5, dict(format=RUN_FORMAT, yade_version=next(iter(dem.runs.values())).yade_version,
                        source=str(source.path), source_type=source.source_type,
                        snapshot=int(case.load.attrs.get("snapshot", -1)),
                        load=case.load.name, kind=kind, scene=source.scene_text,
                        tolerance=tolerance, timeout_s=timeout_s, wall_time_s=wall_time_s))
        write_case(h5, case, {kind: "dem"})


def string_array(values) -> np.ndarray:
    """A list of str as an HDF5 variable-length UTF-8 string array."""
    return np.array(list(values), dtype=h5py.string_dtype())
