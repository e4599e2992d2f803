"""Throat apertures measured on DEM packings against netmodel's Eq. 7 and its predictions.

For each stored DEM lattice state (a ``dem_check run`` file or a case of a ``dem_check
study`` file) this module measures every throat's aperture from the particle centres alone
(:func:`dem_check.window.throat_window_radii`: the largest sphere through the window of the
two in-plane neighbours and their out-of-plane images, transverse offsets included), and
compares its change from the pre-stressed state, dr_DEM, with

=================  ========================================================================
``eq7_dem``        netmodel's Eq. 7 ``eq7_increment(h0, h - h0)`` on the DEM overlaps
                   h = 2R - |p2 - p1| (centre distances of the same DEM state)
``exact_dem``      netmodel's ``window_radius(h) - window_radius(h0)`` on the same overlaps
``eq7_dem_axial``  Eq. 7 on the overlaps netmodel's chain kinematics read from the DEM
                   displacements, h0 - (u2 - u1) . e_bond (``Lattice.linearised_overlaps``:
                   transverse offsets ignored)
``paper_s1_eq7``,  netmodel's own prediction: the default model (``paper``, 1 substep, the
``paper_s1_exact`` whole load from the pre-stressed state) and its overlaps, through Eq. 7
                   (netmodel's default ``mechanics.aperture = "eq7"``) or the exact formula
``newton_2d_eq7``, the same with netmodel's full 2-D Newton solver (exact contact geometry)
``newton_2d_exact``
=================  ========================================================================

The netmodel displacements are read from the file (``netmodel/<solver>/displacement``) or,
where the file holds none, solved again from ``/input/pressure`` (column
``netmodel_source``). Errors are |dr_model - dr_DEM| (m), and relative: divided by the
largest |dr_DEM| of the state (as :mod:`dem_check.compare`). A state is ``valid`` when the
DEM converged on the lattice (status "converged", max |u| <= 0.5 R, spec §4); buckled
states are measured and flagged, never mixed into the valid statistics.

``python -m dem_check apertures --data DIR_OR_FILE ... --out DIR`` writes ``apertures.csv``
(one row per throat and state), ``summary.csv`` (one row per state), ``apertures.md``
(table) and ``apertures.png`` (error against overlap change, log-log).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import theory
from .compare import throat_radius_change
from .errors import InputError
from .window import largest_passing_sphere, throat_window_radii, window_ring

__all__ = ["PREDICTORS", "NETMODEL_SOLVERS", "DemState", "StateComparison", "read_states",
           "compare_state", "summary_row", "write_outputs", "run_apertures"]

#: predictor names, in column order (module docstring)
PREDICTORS = ("eq7_dem", "exact_dem", "eq7_dem_axial", "paper_s1_eq7", "paper_s1_exact",
              "newton_2d_eq7", "newton_2d_exact")
#: netmodel solvers whose own apertures are compared: name -> (model, options)
NETMODEL_SOLVERS = {"paper_s1": ("paper", {"substeps": 1}), "newton_2d": ("newton_2d", {})}
#: spec §4: a state whose particles move more than this (in R) is outside the model
VALID_DISPLACEMENT_OVER_R = 0.5
RUN_FORMAT = "dem_check.run/1"
STUDY_FORMAT = "dem_check.study/1"


@dataclass
class DemState:
    """One DEM lattice state and netmodel's solutions for the same load (SI units).

    name: "<file stem>" or "<file stem>/<case>"; medium: dem_check.scenes.Medium;
    displacement: (ny+1, nx+1, 2) DEM displacement from the pre-stressed lattice (m);
    status, max_disp_over_R: the DEM's; netmodel: solver name -> displacement (m);
    netmodel_source: solver name -> "stored" | "solved".
    """

    name: str
    source: str
    medium: object
    displacement: np.ndarray
    status: str
    max_disp_over_R: float
    netmodel: dict = field(default_factory=dict)
    netmodel_source: dict = field(default_factory=dict)

    @property
    def valid(self) -> bool:
        """DEM converged on the lattice (spec §4 validity: max |u| <= 0.5 R)."""
        return (self.status == "converged"
                and self.max_disp_over_R <= VALID_DISPLACEMENT_OVER_R)


# ------------------------------------------------------------------------ reading
def _medium(group, scene_text: str | None, origin: str):
    from .scenes import Medium, resolve_scene_text
    if scene_text:
        return Medium.from_scene(resolve_scene_text(scene_text, origin))
    m = group.attrs
    return Medium(nx=int(m["nx"]), ny=int(m["ny"]), a=float(m["a"]), R=float(m["R"]),
                  E=float(m["E"]), eps0=float(m["eps0"]),
                  surface_tension=float(m.get("surface_tension", 0.07)),
                  mean_throat_radius=float(m.get("mean_throat_radius", 0.4e-6)))


def _solve(medium, pressure, name: str) -> np.ndarray:
    from netmodel.mechanics import make_solver
    model, options = NETMODEL_SOLVERS[name]
    return np.array(make_solver(model, medium.lattice(), **options).solve(pressure).displacement)


def _state(root, dem_group: str, name: str, source: str, scene_text: str | None) -> DemState:
    origin = f"{source} ({name})"
    for need in ("medium", f"{dem_group}/displacement"):
        if need not in root:
            raise InputError(f"input {source!r}: {root.name.rstrip('/')}/{need} is missing")
    medium = _medium(root["medium"], scene_text, origin)
    dem = root[dem_group]
    u = np.array(dem["displacement"], dtype=float)
    if u.shape != (medium.ny + 1, medium.nx + 1, 2):
        raise InputError(f"input {source!r}: {dem.name}/displacement has shape {u.shape}, "
                         f"expected {(medium.ny + 1, medium.nx + 1, 2)}")
    state = DemState(name=name, source=source, medium=medium, displacement=u,
                     status=str(dem.attrs.get("status", "unknown")),
                     max_disp_over_R=float(dem.attrs.get("max_disp_over_R", float("nan"))))
    pressure = np.array(root["input/pressure"]) if "input/pressure" in root else None
    for solver in NETMODEL_SOLVERS:
        key = f"netmodel/{solver}/displacement"
        if key in root and root[key].shape == u.shape:
            state.netmodel[solver] = np.array(root[key], dtype=float)
            state.netmodel_source[solver] = "stored"
        elif pressure is not None:
            state.netmodel[solver] = _solve(medium, pressure, solver)
            state.netmodel_source[solver] = "solved"
    return state


def _files(paths) -> list[Path]:
    out = []
    for p in map(Path, paths):
        if p.is_dir():
            out.extend(sorted(q for q in p.rglob("*.h5") if q.is_file()))
        elif p.is_file():
            out.append(p)
        else:
            raise InputError(f"--data {str(p)!r}: no such file or folder")
    return out


def read_states(paths) -> tuple[list[DemState], list[str]]:
    """The DEM lattice states in the given files and folders (folders: every ``*.h5`` below).

    Files that are not dem_check run/study files are skipped; chain DEM states (no lattice
    positions) are skipped with a note. Returns (states, notes). Raises InputError if a
    path is missing or unreadable, or no lattice state is found.
    """
    import h5py

    states, notes = [], []
    files = _files(paths)
    for path in files:
        try:
            h5 = h5py.File(path, "r")
        except OSError as exc:
            raise InputError(f"--data {str(path)!r} is not a readable HDF5 file "
                             f"({exc.__class__.__name__})") from None
        with h5:
            fmt = h5.attrs.get("format", "")
            fmt = fmt.decode() if isinstance(fmt, bytes) else str(fmt)
            if fmt == RUN_FORMAT:
                if str(h5.attrs.get("kind", "")) != "lattice":
                    notes.append(f"{path.name}: chains DEM, no lattice positions; skipped")
                    continue
                states.append(_state(h5, "dem", path.stem, str(path),
                                     str(h5.attrs.get("scene", "")) or None))
            elif fmt == STUDY_FORMAT:
                for case in sorted(h5.get("cases", {})):
                    g = h5["cases"][case]
                    if "dem_lattice/displacement" not in g:
                        notes.append(f"{path.name}/{case}: no lattice DEM state; skipped")
                        continue
                    states.append(_state(g, "dem_lattice", f"{path.stem}/{case}", str(path),
                                         str(g.attrs.get("scene", "")) or None))
    if not states:
        raise InputError(f"--data: no dem_check lattice state in "
                         f"{', '.join(map(str, paths))} (looked at {len(files)} .h5 files)")
    return states, notes


# ---------------------------------------------------------------------- comparing
@dataclass
class StateComparison:
    """Per-throat apertures of one state, throats flattened (vertical, then horizontal).

    kind: "vertical" | "horizontal"; i, j: throat indices (spec §1); overlap: the DEM
    contact overlap h (m) the throat crosses, centre distance; dr_dem: DEM window radius
    change (m); radius_dem: the DEM window radius (m); predicted: predictor -> dr (m), NaN
    where the input has no netmodel solution (and dr_dem NaN for a degenerate window,
    see :func:`dem_check.window.throat_window_radii`); scale: max |dr_dem| (m).
    """

    state: DemState
    kind: np.ndarray
    i: np.ndarray
    j: np.ndarray
    overlap: np.ndarray
    radius_dem: np.ndarray
    dr_dem: np.ndarray
    predicted: dict
    scale: float

    def error(self, predictor: str) -> np.ndarray:
        """|dr_predictor - dr_DEM| (m)."""
        return np.abs(self.predicted[predictor] - self.dr_dem)


def _throats(vertical, horizontal) -> np.ndarray:
    return np.concatenate([np.ravel(vertical), np.ravel(horizontal)])


def _window_change(r_v, r_h, r0) -> np.ndarray:
    return _throats(r_v, r_h) - r0


def centre_overlaps(displacement, spacing: float, R: float):
    """DEM contact overlaps h = 2R - |p2 - p1| (m) from the centre distances, transverse
    offsets included: (horizontal (ny+1, nx), vertical (ny, nx+1)). Same as
    :func:`dem_check.packing.lattice_overlaps` of the positions, but from p2 - p1 = s e +
    u2 - u1 (no rounding of absolute coordinates)."""
    u = np.asarray(displacement, dtype=float)
    dh = u[:, 1:] - u[:, :-1]
    dh[..., 0] += spacing
    dv = u[1:, :] - u[:-1, :]
    dv[..., 1] += spacing
    return 2.0 * R - np.linalg.norm(dh, axis=-1), 2.0 * R - np.linalg.norm(dv, axis=-1)


def rounding_floor(a: float) -> float:
    """Rounding of a DEM window radius change (m): both radii (~0.4 a) come from ring
    coordinates ~a through ~100 flops, so each is within ~32 eps a; 64 eps a bounds the
    change."""
    return 64.0 * np.finfo(float).eps * a


def compare_state(state: DemState) -> StateComparison:
    """Measure every throat's DEM aperture and every predictor's (module docstring)."""
    from netmodel.mechanics.newton2d import contact_geometry, split_overlaps

    m = state.medium
    a, R = m.a, m.R
    period = 2.0 * a  # spec §4: the window is (2a - h) x 2a, images 2a out of plane
    # undeformed window: every throat's ring is the same rectangle
    spacing = 2.0 * a * (1.0 - m.eps0)
    r0 = largest_passing_sphere(window_ring([0.0, 0.0], [spacing, 0.0], period), R).radius
    r_v, r_h = throat_window_radii(state.displacement, spacing, R, period)
    dr_dem = _window_change(r_v, r_h, r0)
    overlaps = centre_overlaps(state.displacement, spacing, R)
    h = _throats(*theory.throat_overlaps(*overlaps))
    lattice = m.lattice()

    def change(contact_overlaps, mode):  # netmodel's rules (Eq. 7, exact) on the throats
        return _throats(*throat_radius_change(*contact_overlaps, m, mode))

    nan = np.full_like(dr_dem, np.nan)
    predicted = {"eq7_dem": change(overlaps, "eq7"), "exact_dem": change(overlaps, "exact"),
                 "eq7_dem_axial": change(lattice.linearised_overlaps(state.displacement),
                                         "eq7")}
    for solver in NETMODEL_SOLVERS:
        u = state.netmodel.get(solver)
        if u is None:
            predicted[f"{solver}_eq7"] = predicted[f"{solver}_exact"] = nan
            continue
        if NETMODEL_SOLVERS[solver][0] == "newton_2d":
            oh, ov = split_overlaps(lattice, contact_geometry(lattice, u).overlap)
        else:
            oh, ov = lattice.linearised_overlaps(u)
        predicted[f"{solver}_eq7"] = change((oh, ov), "eq7")
        predicted[f"{solver}_exact"] = change((oh, ov), "exact")
    nv, nh = m.ny * m.nx, m.ny * (m.nx - 1)
    jv, iv = np.divmod(np.arange(nv), m.nx)
    jh, ih = np.divmod(np.arange(nh), max(m.nx - 1, 1))
    return StateComparison(
        state=state, kind=np.array(["vertical"] * nv + ["horizontal"] * nh),
        i=np.concatenate([iv, ih]), j=np.concatenate([jv, jh]), overlap=h,
        radius_dem=_throats(r_v, r_h), dr_dem=dr_dem, predicted=predicted,
        scale=float(np.nanmax(np.abs(dr_dem))) if np.isfinite(dr_dem).any() else float("nan"))


def taylor_ratios(c: StateComparison) -> tuple[float, float]:
    """Eq. 7's error on the DEM overlaps against its Taylor bracket (dem_check.theory):
    (max (dr_DEM - eq7) / upper, min (dr_DEM - eq7) / lower) over throats with
    a lower bound above 1e3 x :func:`rounding_floor` (NaN if none). Taylor's theorem gives
    <= 1 and >= 1 if the DEM window radius is r_geo of the centre-distance overlap."""
    m = c.state.medium
    lower, upper = theory.eq7_remainder_bounds(m.h0, c.overlap, m.a)
    err = c.dr_dem - c.predicted["eq7_dem"]
    # where the DEM window's rounding is below 1e-3 of the remainder
    moving = (lower > 1e3 * rounding_floor(m.a)) & np.isfinite(err)
    if not moving.any():
        return float("nan"), float("nan")
    return (float(np.max(err[moving] / upper[moving])),
            float(np.min(err[moving] / lower[moving])))


def error_order(c: StateComparison, predictor: str = "eq7_dem") -> float:
    """Least-squares slope of log |error| against log |h - h0| over the state's throats
    with |h - h0| >= 1e-2 max |h - h0| and an error above 1e3 x :func:`rounding_floor`
    (Eq. 7's Taylor error: 2; NaN with fewer than 3 such throats)."""
    m = c.state.medium
    dh = np.abs(c.overlap - 2.0 * m.a * m.eps0)
    err = c.error(predictor)
    use = ((dh >= 1e-2 * np.max(dh)) & (err > 1e3 * rounding_floor(m.a))
           & np.isfinite(err))
    if use.sum() < 3:
        return float("nan")
    return float(np.polyfit(np.log(dh[use]), np.log(err[use]), 1)[0])


def summary_row(c: StateComparison) -> dict:
    """One state's summary: validity, scales and, per predictor, median / max of
    |error| / max |dr_DEM|."""
    s, m = c.state, c.state.medium
    up, low = taylor_ratios(c)
    row = dict(state=s.name, nx=m.nx, ny=m.ny, eps0=m.eps0, E=m.E, dem_status=s.status,
               max_disp_over_R=s.max_disp_over_R, valid=s.valid,
               open_contacts=int(np.count_nonzero(c.overlap <= 0)),
               max_overlap_change_m=float(np.max(np.abs(c.overlap - m.h0))),
               max_dr_dem_m=c.scale, eq7_taylor_ratio_to_upper=up,
               eq7_taylor_ratio_to_lower=low, eq7_error_order=error_order(c),
               netmodel_source=";".join(f"{k}:{v}" for k, v in s.netmodel_source.items()))
    for p in PREDICTORS:
        e = c.error(p) / c.scale if c.scale > 0 else np.full_like(c.dr_dem, np.nan)
        ok = np.isfinite(e)
        row[f"{p}_median"] = float(np.median(e[ok])) if ok.any() else float("nan")
        row[f"{p}_max"] = float(np.max(e[ok])) if ok.any() else float("nan")
    return row


# ------------------------------------------------------------------------ writing
def _fmt(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (float, np.floating)):
        return "nan" if not math.isfinite(v) else f"{v:.3g}"
    return str(v)


def _write_csv(path: Path, rows: list[dict]) -> None:
    import io

    from netmodel.results import atomic_text
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (repr(float(v)) if isinstance(v, (float, np.floating)) else v)
                    for k, v in r.items()})
    atomic_text(path, buf.getvalue())


def throat_rows(c: StateComparison) -> list[dict]:
    """The per-throat CSV rows of one state (m; relative errors / max |dr_DEM|)."""
    s = c.state
    rows = []
    for k in range(c.dr_dem.size):
        r = dict(state=s.name, valid=s.valid, kind=c.kind[k], i=int(c.i[k]), j=int(c.j[k]),
                 overlap_m=float(c.overlap[k]), radius_dem_m=float(c.radius_dem[k]),
                 dr_dem_m=float(c.dr_dem[k]))
        for p in PREDICTORS:
            r[f"dr_{p}_m"] = float(c.predicted[p][k])
        for p in PREDICTORS:
            r[f"rel_error_{p}"] = float(abs(c.predicted[p][k] - c.dr_dem[k]) / c.scale) \
                if c.scale > 0 else float("nan")
        rows.append(r)
    return rows


_SHORT = {"eq7_dem": "Eq. 7 (DEM h)", "exact_dem": "exact (DEM h)",
          "eq7_dem_axial": "Eq. 7 (DEM axial h)", "paper_s1_eq7": "paper_s1 + Eq. 7",
          "paper_s1_exact": "paper_s1 + exact", "newton_2d_eq7": "newton_2d + Eq. 7",
          "newton_2d_exact": "newton_2d + exact"}


def markdown(summaries: list[dict], command: str) -> str:
    """The summary table (median / max of |dr - dr_DEM| / max |dr_DEM| per state)."""
    head = ["state", "n", "eps0", "DEM", "max \\|u\\|/R", "max \\|dr_DEM\\| (m)",
            "Eq. 7 order"] + [_SHORT[p] for p in PREDICTORS]
    lines = [f"Command: `{command}`", "",
             "Throat aperture change dr from the DEM particle positions (largest sphere "
             "through the window of the two in-plane neighbours and their images 2a out of "
             "plane) against each predictor: median / max over throats of "
             "|dr - dr_DEM| / max |dr_DEM|. States with DEM status other than converged or "
             "max |u| > 0.5 R are outside the model (spec §4) and marked (invalid).", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s in summaries:
        dem = s["dem_status"] + ("" if s["valid"] else " (invalid)")
        cells = [s["state"], f"{s['nx']}x{s['ny']}", _fmt(s["eps0"]), dem,
                 _fmt(s["max_disp_over_R"]), _fmt(s["max_dr_dem_m"]),
                 _fmt(s["eq7_error_order"])]
        cells += [f"{_fmt(s[f'{p}_median'])} / {_fmt(s[f'{p}_max'])}" for p in PREDICTORS]
        lines.append("| " + " | ".join(cells) + " |")
    valid = [s for s in summaries if s["valid"]]
    lines += ["", f"{len(valid)} of {len(summaries)} states valid."]
    if valid:
        lines.append("Over the valid states, max of the per-state max: " + "; ".join(
            f"{_SHORT[p]} {_fmt(max(s[f'{p}_max'] for s in valid))}" for p in PREDICTORS
            if any(math.isfinite(s[f'{p}_max']) for s in valid)) + ".")
        ratios = [s["eq7_taylor_ratio_to_upper"] for s in valid]
        lowers = [s["eq7_taylor_ratio_to_lower"] for s in valid]
        ratios = [r for r in ratios if math.isfinite(r)]
        lowers = [r for r in lowers if math.isfinite(r)]
        if ratios:
            lines.append(
                f"Eq. 7 error on the DEM overlaps / its Taylor bracket [r''min, r''max] "
                f"dh^2/2 (dem_check.theory), over throats whose remainder is above 1e3 x the "
                f"rounding floor 64 eps a: max ratio to the upper bound {max(ratios):.6f} "
                f"(Taylor: <= 1), min ratio to the lower bound {min(lowers):.6f} (>= 1); "
                f"rounding allows 1e-3.")
    return "\n".join(lines) + "\n"


def figure(comparisons: list[StateComparison], path: Path) -> None:
    """|dr_model - dr_DEM| against |h - h0| per throat (valid states), log-log."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 5.0), dpi=120)
    # newton_2d's overlaps equal the DEM's to ~1e-11 where valid: its points would hide
    # those of Eq. 7 on the DEM overlaps, so it is left to the table
    styles = {"paper_s1_eq7": ("s", "C3"), "eq7_dem_axial": ("^", "C2"),
              "eq7_dem": ("o", "C0")}
    valid = [c for c in comparisons if c.state.valid]
    dh_all = []
    for p, (marker, colour) in styles.items():
        xs, ys = [], []
        for c in valid:
            m = c.state.medium
            dh = np.abs(c.overlap - 2.0 * m.a * m.eps0)
            e = c.error(p)
            keep = (dh > 0) & (e > 0) & np.isfinite(e)
            xs.append(dh[keep])
            ys.append(e[keep])
        x, y = np.concatenate(xs), np.concatenate(ys)
        if x.size:
            dh_all.append(x)
            ax.loglog(x, y, linestyle="none", marker=marker, markersize=3, alpha=0.5,
                      color=colour, label=_SHORT[p])
    if dh_all and valid:
        x = np.geomspace(max(np.min(np.concatenate(dh_all)), 1e-14),
                         np.max(np.concatenate(dh_all)), 50)
        eps = [c.state.medium.eps0 for c in valid]
        a = valid[0].state.medium.a
        c2 = theory.window_radius_second_derivative(2.0 * a * max(eps), a)
        ax.loglog(x, 0.5 * c2 * x * x, "k-", linewidth=1,
                  label=f"Taylor remainder r''(h0) Δh²/2 (ε0 = {max(eps):g})")
        ax.axhline(rounding_floor(a), color="0.4", linestyle=":", linewidth=1,
                   label="rounding floor 64 ε_mach a")
    ax.set_xlabel("overlap change |Δh| = |h_DEM − h0| (m)")
    ax.set_ylabel("aperture error |Δr − Δr_DEM| (m)")
    ax.set_title(f"Throat apertures vs DEM window ({len(valid)} valid DEM states)")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def write_outputs(out: Path, comparisons: list[StateComparison], command: str) -> dict:
    """Write apertures.csv, summary.csv, apertures.md and apertures.png into ``out``."""
    from netmodel.results import atomic_text
    out.mkdir(parents=True, exist_ok=True)
    summaries = [summary_row(c) for c in comparisons]
    rows = [r for c in comparisons for r in throat_rows(c)]
    paths = dict(throats=out / "apertures.csv", summary=out / "summary.csv",
                 table=out / "apertures.md", figure=out / "apertures.png")
    _write_csv(paths["throats"], rows)
    _write_csv(paths["summary"], summaries)
    atomic_text(paths["table"], markdown(summaries, command))
    figure(comparisons, paths["figure"])
    return dict(paths=paths, summaries=summaries)


def run_apertures(data, out, command: str = "") -> dict:
    """Read the DEM states under ``data`` (files or folders), compare, write into ``out``."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {str(out)!r} exists and is not a folder")
    if not out.parent.is_dir():
        raise InputError(f"--out {str(out)!r}: parent folder {str(out.parent)!r} does not exist")
    states, notes = read_states(data)
    comparisons = [compare_state(s) for s in states]
    res = write_outputs(out, comparisons, command)
    res["notes"] = notes
    res["comparisons"] = comparisons
    return res
