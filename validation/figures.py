"""The report's figures: each function reads stored fields and renders one PNG.

Every function returns a :class:`Rendered` (PNG path, title, one-sentence caption) or a
:class:`Skipped` (why the figure is absent). Captions are built from the files' own values.
Units: lengths are shown over the particle radius R (stored in the scene, m); times in s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from netmodel.medium import Medium

from .inputs import H5Input
from .render import PALETTE, Figure, particle_mesh, pore_mesh

__all__ = ["Rendered", "Skipped", "RunInfo", "DemComparison", "run_info", "dem_comparisons",
           "fig_patterns", "fig_deformation", "fig_drying_curves", "fig_dem_side_by_side",
           "fig_error_vs_time", "fig_stability_map", "SOLVER_LABELS"]

SOLVER_LABELS = {"paper_s1": "paper (1 Taylor step)", "paper_s4": "paper, 4 substeps",
                 "paper_s16": "paper, 16 substeps", "chain_exact": "chain_exact",
                 "newton_2d": "newton_2d", "stored": "stored (the coupled run's state)"}


@dataclass
class Rendered:
    path: Path
    title: str
    caption: str
    width: int = 0
    height: int = 0


@dataclass
class Skipped:
    title: str
    reason: str


# ----------------------------------------------------------------------- netmodel runs
@dataclass
class RunInfo:
    """A netmodel drying result with its medium (SI units), as the figures need them."""

    res: H5Input
    model: str
    medium: Medium
    bt: str | None  # snapshot key of the breakthrough

    lam = property(lambda self: self.medium.disorder)
    eps0 = property(lambda self: self.medium.eps0)
    E = property(lambda self: self.medium.E)
    nx = property(lambda self: self.medium.nx)
    ny = property(lambda self: self.medium.ny)
    rows = property(lambda self: self.medium.bl_rows)
    seed = property(lambda self: self.medium.seed)
    R = property(lambda self: self.medium.R)

    @property
    def deformable(self) -> bool:
        return self.model != "rigid"

    def label(self, lam: bool = True, unicode: bool = True) -> str:
        l_, e_ = ("λ", "ε₀") if unicode else ("lambda", "eps0")
        parts = [self.model]
        if self.deformable:
            parts.append(f"{e_} = {self.eps0:g}")
        if lam:
            parts.append(f"{l_} = {self.lam:g}")
        return ", ".join(parts)

    def sort_key(self):
        return (-self.lam, self.model != "rigid", self.model, -self.eps0, self.E)


def run_info(res: H5Input) -> RunInfo:
    sc = res.scene
    return RunInfo(res=res, model=str(sc["mechanics"]["model"]), medium=Medium.from_scene(sc),
                   bt=res.snapshot_key("breakthrough"))


def _media(runs) -> str:
    sizes = sorted({(r.nx, r.ny, r.rows, r.seed) for r in runs})
    return "; ".join(f"{nx} x {ny} pores, boundary layer {rows} rows, seed {seed}"
                     for nx, ny, rows, seed in sizes)


def _grid(runs):
    """rows = lambda (descending), columns = (model, eps0) configurations."""
    lams = sorted({r.lam for r in runs}, reverse=True)
    cols = sorted({(r.model != "rigid", r.model, -r.eps0 if r.deformable else 0.0)
                   for r in runs})
    cell = {}
    for r in runs:
        cell[(lams.index(r.lam), cols.index((r.model != "rigid", r.model,
                                             -r.eps0 if r.deformable else 0.0)))] = r
    return lams, cols, cell


def fig_patterns(runs: list[RunInfo], out: Path) -> Rendered | Skipped:
    """Drying patterns at breakthrough (paper Fig. 2)."""
    title = "Drying patterns at breakthrough"
    runs = [r for r in runs if r.bt is not None]
    if not runs:
        return Skipped(title, "no netmodel drying result with a breakthrough snapshot")
    lams, cols, cell = _grid(runs)
    fig = Figure((len(lams), len(cols)), panel=(300, 340))
    for (i, j), r in sorted(cell.items()):
        g = f"snapshots/{r.bt}"
        liquid = np.asarray(r.res.ds(f"{g}/liquid"), dtype=bool)
        front = np.asarray(r.res.ds(f"{g}/front_depth"))
        s_bt = float(r.res.attrs(g)["saturation"])
        fig.pattern(i, j, liquid, front, f"{r.label(unicode=False)}\nS_BT = {s_bt:.3f}")
    for i in range(len(lams)):
        for j in range(len(cols)):
            if (i, j) not in cell:
                fig.note(i, j, "(no run)")
    png = fig.save(out)
    cfg = ", ".join(("rigid" if not d else f"{m} at ε₀ = {-e:g}") for d, m, e in cols)
    cap = (f"Air (black) and liquid (white) pores at breakthrough with the drying front (red "
           f"line: per column the deepest air pore connected to the open top face), for "
           f"{cfg} (columns) and λ = {', '.join(f'{x:g}' for x in lams)} (rows), one throat "
           f"realisation for all panels ({_media(runs)}).")
    return Rendered(png, title, cap, *fig.shape_px)


def fig_deformation(runs: list[RunInfo], out: Path) -> Rendered | Skipped:
    """Horizontal displacement |dx|/R and vertical-throat aperture change dr/R at BT
    (paper Fig. 3b, Fig. 7)."""
    title = "Particle displacement and aperture change at breakthrough"
    runs = [r for r in runs if r.deformable and r.bt is not None
            and r.res.has(f"snapshots/{r.bt}/mechanics/displacement")]
    if not runs:
        return Skipped(title, "no deformable netmodel drying result with mechanics fields in "
                              "its breakthrough snapshot")
    runs = sorted(runs, key=RunInfo.sort_key)
    fig = Figure((len(runs), 3), panel=(300, 340))
    for i, r in enumerate(runs):
        g = f"snapshots/{r.bt}"
        liquid = np.asarray(r.res.ds(f"{g}/liquid"), dtype=bool)
        fig.pattern(i, 0, liquid, np.asarray(r.res.ds(f"{g}/front_depth")),
                    f"{r.label(unicode=False)}\npattern at BT")
        u = np.asarray(r.res.ds(f"{g}/mechanics/displacement"), dtype=float)
        dx = np.abs(u[..., 0]) / r.R
        fig.field(i, 1, particle_mesh(dx), f"abs(dx)/R, max {dx.max():.3g}", "abs(dx)/R (-)",
                  clim=(0.0, float(dx.max()) or 1.0), cmap="viridis")
        dr = (np.asarray(r.res.ds(f"{g}/throat_radius_vertical"), dtype=float)
              - np.asarray(r.res.ds("network/throat_radius_initial_vertical"), dtype=float)) / r.R
        m = float(np.abs(dr).max()) or 1.0
        fig.field(i, 2, pore_mesh(dr), f"dr/R of vertical throats\nrange [{dr.min():.3g}, "
                  f"{dr.max():.3g}]", "dr/R (-)", clim=(-m, m), cmap="RdBu_r")
    png = fig.save(out)
    cap = (f"Each row is one deformable run at breakthrough: its pattern, the horizontal "
           f"particle displacement ∣Δx∣/R from /snapshots/k/mechanics/displacement, and the "
           f"change of every vertical throat radius Δr/R (throat radius at breakthrough minus "
           f"/network/throat_radius_initial_vertical, drawn on the pore below the throat; red "
           f"= opened), each panel on its own colour scale ({_media(runs)}).")
    return Rendered(png, title, cap, *fig.shape_px)


def _staircase(s: np.ndarray, e: np.ndarray):
    """e~ is constant from event k to k+1: points (S_k, e_k), (S_k+1, e_k)."""
    x = np.empty(2 * s.size - 1)
    y = np.empty_like(x)
    x[0::2], y[0::2] = s, e
    x[1::2], y[1::2] = s[1:], e[:-1]
    return x, y


def fig_drying_curves(runs: list[RunInfo], out: Path) -> Rendered | Skipped:
    """e~(S) and S(t~) from /series (paper Fig. 6)."""
    title = "Drying curves"
    runs = sorted([r for r in runs if r.res.has("series/rate_nd")], key=RunInfo.sort_key)
    if not runs:
        return Skipped(title, "no netmodel drying result")
    lams = sorted({r.lam for r in runs}, reverse=True)
    fig = Figure((2, len(lams)), panel=(620, 430))
    styles = ["-", "--", "-.", ":"]
    for j, lam in enumerate(lams):
        group = [r for r in runs if r.lam == lam]
        ch_e = fig.chart(0, j)
        ch_s = fig.chart(1, j)
        for k, r in enumerate(group):
            s = np.asarray(r.res.ds("series/saturation"), dtype=float)
            e = np.asarray(r.res.ds("series/rate_nd"), dtype=float)
            t = np.asarray(r.res.ds("series/time_nd"), dtype=float)
            x, y = _staircase(s, e)
            colour = PALETTE[k % len(PALETTE)]
            label = r.label(lam=False, unicode=False)
            ch_e.line(x, y, color=colour, width=2.5, style=styles[k % 4], label=label)
            ch_s.line(t, s, color=colour, width=2.5, style=styles[k % 4], label=label)
            if r.res.has("breakthrough"):
                bt = r.res.attrs("breakthrough")
                tag = "breakthrough" if k == 0 else ""
                ch_e.scatter([bt["saturation"]], [bt["rate_nd"]], color=colour, size=12,
                             style="d", label=tag)
                ch_s.scatter([bt["time_nd"]], [bt["saturation"]], color=colour, size=12,
                             style="d", label=tag)
        ch_e.legend.SetHorizontalAlignment(ch_e.legend.RIGHT)
        ch_e.legend.SetVerticalAlignment(ch_e.legend.BOTTOM)
        ch_e.title = f"(a{j + 1}) drying rate vs saturation, lambda = {lam:g}"
        ch_e.x_label = "saturation S (-)"
        ch_e.y_label = "drying rate e~ = e / e0 (-)"
        ch_e.x_range = [0.0, 1.0]
        ch_s.title = f"(b{j + 1}) saturation vs time, lambda = {lam:g}"
        ch_s.x_label = "time t~ = t / t0 (-)"
        ch_s.y_label = "saturation S (-)"
        ch_s.y_range = [0.0, 1.0]
    png = fig.save(out)
    stops = sorted({str(r.res.attrs("/").get("stop_reason", "")) for r in runs})
    cap = (f"Drying rate ẽ = e/e0 (piecewise constant between events) against saturation S "
           f"(top) and S against time t̃ = t/t0 (bottom) from /series, diamonds at "
           f"breakthrough, one panel per λ, runs ending by "
           f"{' / '.join(stops)} ({_media(runs)}).")
    return Rendered(png, title, cap, *fig.shape_px)


# ----------------------------------------------------------------------- DEM comparisons
@dataclass
class DemComparison:
    """One DEM case: in a study file (``/cases/<name>``) or a run file (root)."""

    label: str
    src: H5Input
    prefix: str  # "" or "/cases/<name>"
    dem: dict  # kind ("lattice"/"chains") -> group path
    solvers: list = field(default_factory=list)

    def medium(self) -> dict:
        return self.src.attrs(f"{self.prefix}/medium")

    def dem_attrs(self, kind: str) -> dict:
        return self.src.attrs(self.dem[kind]) if kind in self.dem else {}

    def solver_attrs(self, name: str) -> dict:
        return self.src.attrs(f"{self.prefix}/netmodel/{name}")

    def load(self) -> str:
        a = self.src.attrs(self.prefix or "/")
        return str(a.get("load", ""))

    def origin(self) -> str:
        a = self.src.attrs(self.prefix or "/")
        return str(a.get("origin", "synthetic" if a.get("load") in ("finger", "random")
                         else "drying_run"))


def dem_comparisons(src: H5Input) -> list[DemComparison]:
    """Every DEM case of a dem_check study or run file."""
    out = []
    if src.kind == "dem_study":
        for name in src.keys("cases"):
            p = f"/cases/{name}"
            dem = {k: f"{p}/dem_{k}" for k in ("lattice", "chains") if src.has(f"{p}/dem_{k}")}
            solvers = src.keys(f"{p}/netmodel") if src.has(f"{p}/netmodel") else []
            out.append(DemComparison(name, src, p, dem, solvers))
    elif src.kind == "dem_run":
        kind = str(src.attrs("/").get("kind", "lattice"))
        solvers = src.keys("netmodel") if src.has("netmodel") else []
        out.append(DemComparison(src.label, src, "", {kind: "/dem"}, solvers))
    return out


def _u_norm(u: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.asarray(u, dtype=float), axis=-1)


def fig_dem_side_by_side(c: DemComparison, out: Path,
                         solvers=("paper_s1", "newton_2d")) -> Rendered | Skipped:
    """DEM lattice displacement next to netmodel's, with the per-particle error fields."""
    title = f"DEM and netmodel displacements: {c.label}"
    if "lattice" not in c.dem:
        return Skipped(title, "no DEM lattice equilibrium in this case (chains only)")
    med = c.medium()
    R = float(med["R"])
    nx, ny = int(med["nx"]), int(med["ny"])
    da = c.dem_attrs("lattice")
    status = str(da.get("status", "?"))
    u_dem = np.asarray(c.src.ds(f"{c.dem['lattice']}/displacement"), dtype=float)
    solvers = [s for s in solvers if s in c.solvers]
    mags = [_u_norm(u_dem) / R]
    us = {}
    for s in solvers:
        us[s] = np.asarray(c.src.ds(f"{c.prefix}/netmodel/{s}/displacement"), dtype=float)
        mags.append(_u_norm(us[s]) / R)
    converged = status == "converged"
    ok = {s: bool(c.solver_attrs(s).get("converged", True)) for s in solvers}
    # one colour scale for the DEM and every converged solver; a solver that did not
    # converge gets its own (its state can be far off, e.g. 7 R on a buckling lattice)
    vmax = float(max([mags[0].max()] + [m.max() for s, m in zip(solvers, mags[1:])
                                          if ok[s]])) or 1.0
    ncols = 1 + 2 * len(solvers)
    fig = Figure((1, ncols), panel=(300, 350))
    extent = (-0.5, 0.5, nx + 1.0, ny + 1.0)

    def arrows(u):
        mag = _u_norm(u)
        top = mag.max()
        if not top > 0:
            return None
        J, I = np.mgrid[0:ny + 1, 0:nx + 1]
        centres = np.stack([I.ravel(), -J.ravel(), np.full(I.size, 0.1)], axis=1).astype(float)
        vec = np.stack([u[..., 0].ravel(), -u[..., 1].ravel(), np.zeros(I.size)], axis=1)
        return centres, vec / top * 1.6

    dem_title = (f"DEM lattice (YADE), {status}" + (" (stopped)" if not converged else "")
                 + f"\nmax norm(u)/R = {mags[0].max():.3g}")
    fig.field(0, 0, particle_mesh(mags[0]), dem_title, "norm(u)/R (-)", clim=(0.0, vmax),
              extent=extent, arrows=arrows(u_dem))
    for k, s in enumerate(solvers):
        a = c.solver_attrs(s)
        flag = "" if ok[s] else ", NOT converged"
        if not bool(a.get("stable", True)):
            flag += ", unstable"
        fig.field(0, 1 + 2 * k, particle_mesh(mags[1 + k]),
                  f"{SOLVER_LABELS.get(s, s)}{flag}\nmax norm(u)/R = {mags[1 + k].max():.3g}",
                  "norm(u)/R (-)", clim=(0.0, vmax if ok[s] else float(mags[1 + k].max())),
                  extent=extent, arrows=arrows(us[s]))
        if converged:
            err = _u_norm(us[s] - u_dem) / float(_u_norm(u_dem).max())
            stored = float(a.get("lattice_displacement_max", np.nan))
            fig.field(0, 2 + 2 * k, particle_mesh(err),
                      f"{s} error vs DEM\nmax {err.max():.2e} (dem_check: {stored:.2e})",
                      "error (-)", cmap="magma")
        else:
            fig.note(0, 2 + 2 * k, f"{s} error vs DEM:\nnone, the DEM did not\nconverge "
                                   f"({status}):\n{_wrap(str(da.get('message', '')), 30)}")
    png = fig.save(out)
    load = f"{c.load()} load"
    ca = c.src.attrs(c.prefix or "/")
    if c.origin() == "drying_run" and "saturation" in ca:
        load = (f"pressures of a paper-mechanics drying run (λ = {float(ca.get('lambda', np.nan)):g}"
                f", seed {int(ca.get('seed', 0))}) at S = {float(ca['saturation']):.3f} "
                f"(snapshot {int(ca.get('snapshot', -1))})")
    own = [s for s in solvers if not ok[s]]
    cap = (f"Particle displacement magnitude ‖u‖/R (colour, one scale for the DEM and the "
           f"converged solvers" + (f", own scale for {', '.join(own)}, which did not converge"
                                   if own else "")
           + f"; red arrows show u, the longest 1.6 lattice units in each panel) of the YADE "
           f"lattice ({status}" + ("" if converged else ": the state where YADE stopped, not "
                                   "an equilibrium") + f", residual "
           f"{float(da.get('residual', np.nan)):.1e}) and of netmodel's "
           f"{' and '.join(solvers)} under the {load} on the {nx} x {ny}, ε₀ = "
           f"{float(med['eps0']):g}, E = {float(med['E']):.3g} Pa medium, with each solver's "
           f"per-particle error ‖u − u_DEM‖ divided by the largest DEM displacement"
           + ("." if converged else " (not computed: no DEM equilibrium)."))
    return Rendered(png, title, cap, *fig.shape_px)


def _wrap(text: str, width: int) -> str:
    words, lines, cur = text.split(), [], ""
    for w in words:
        if len(cur) + len(w) + 1 > width and cur:
            lines.append(cur)
            cur = w
        else:
            cur = f"{cur} {w}".strip()
    if cur:
        lines.append(cur)
    return "\n".join(lines[:6])


def _decades(values, pad: float = 0.3):
    v = np.asarray([x for x in values if np.isfinite(x) and x > 0])
    if not v.size:
        return [1e-3, 1.0]
    return [10 ** math.floor(math.log10(v.min()) - pad), 10 ** math.ceil(math.log10(v.max()) + pad)]


def fig_error_vs_time(comps: list[DemComparison], out: Path) -> Rendered | Skipped:
    """Displacement error against run time, log-log: netmodel solvers (points) and YADE's
    tolerance sweep (lines), one chart per DEM case with a converged lattice."""
    title = "Error against run time"
    usable = [c for c in comps if "lattice" in c.dem
              and str(c.dem_attrs("lattice").get("status")) == "converged"]
    skipped = [c.label for c in comps if c not in usable]
    if not usable:
        return Skipped(title, "no DEM case with a converged lattice equilibrium")
    ncols = 4 if len(usable) >= 4 else len(usable) + 1
    nrows = math.ceil((len(usable) + 1) / ncols)
    fig = Figure((nrows, ncols), panel=(480, 400))
    order = ["paper_s1", "paper_s4", "paper_s16", "chain_exact", "newton_2d"]
    zero_omitted = 0
    kinds = (("lattice", "o", "vs YADE lattice"), ("chains", "x", "vs YADE rows/columns"))
    legend_entries = []

    def draw(ch, c, legend_only=False):
        nonlocal zero_omitted
        xs, ys = [], []
        present = [s for s in order if s in c.solvers]
        for j, s in enumerate(present):
            a = c.solver_attrs(s)
            t = float(a.get("wall_time_s", np.nan))
            colour = PALETTE[order.index(s) % len(PALETTE)]
            for kind, style, tag in kinds:
                e = float(a.get(f"{kind}_displacement_max", np.nan))
                if kind not in c.dem or not (np.isfinite(e) and e > 0):
                    continue
                ch.scatter([t], [e], color=colour, size=11 if style == "o" else 13,
                           style=style, label=f"{s} {tag}")
                xs.append(t)
                ys.append(e)
        ypath = f"{c.prefix}/yade_tolerance" if c.prefix else "/yade_tolerance"
        if c.src.has(ypath):
            rt = np.asarray(c.src.ds(f"{ypath}/run_time_s"), dtype=float)
            st = np.asarray(c.src.ds(f"{ypath}/stepping_time_s"), dtype=float)
            er = np.asarray(c.src.ds(f"{ypath}/displacement_error_max"), dtype=float)
            keep = np.isfinite(rt) & np.isfinite(er) & (er > 0)
            if not legend_only:
                zero_omitted += int(np.count_nonzero(er == 0))
            if keep.sum() >= 1:
                ch.line(rt[keep], er[keep], color="#555555", width=2.5, style="-",
                        label="YADE to each tolerance: total run time")
                ch.line(st[keep], er[keep], color="#999999", width=2.5, style="--",
                        label="YADE: stepping time only")
                xs += list(rt[keep]) + list(st[keep])
                ys += list(er[keep])
        return xs, ys

    for k, c in enumerate(usable):
        ch = fig.chart(k // ncols, k % ncols)
        xs, ys = draw(ch, c)
        ch.legend_visible = False
        ch.x_axis.log_scale = True
        ch.y_axis.log_scale = True
        ch.x_range = _decades(xs)
        ch.y_range = _decades(ys)
        med = c.medium()
        ch.title = f"{c.label}\n{int(med['nx'])} x {int(med['ny'])}, eps0 {float(med['eps0']):g}"
        ch.x_label = "run time (s)"
        ch.y_label = "max displacement error (-)"
    # the key: the same plots as the richest case, drawn outside a hidden chart's range
    k = len(usable)
    key = fig.chart(k // ncols, k % ncols)
    richest = max(usable, key=lambda c: len(c.solvers) + len(c.dem))
    draw(key, richest, legend_only=True)
    key.x_range = [1e30, 1e31]
    key.y_range = [1e30, 1e31]
    key.x_axis.log_scale = True
    key.y_axis.log_scale = True
    key.hide_axes()
    key.title = "key"
    key.legend.SetLabelSize(14)
    key.legend.SetHorizontalAlignment(key.legend.CENTER)
    key.legend.SetVerticalAlignment(key.legend.CENTER)
    for j in range(k + 1, nrows * ncols):
        fig.note(j // ncols, j % ncols, "")
    png = fig.save(out)
    cap = (f"Largest particle-displacement error (max ‖u − u_DEM‖ / max ‖u_DEM‖) against run "
           f"time on log-log axes for {len(usable)} DEM cases: one point per netmodel solver "
           f"(median solve time; circles against the YADE lattice, crosses against YADE's "
           f"isolated rows and columns) and YADE stopped at each convergence tolerance (error "
           f"against its tightest run; solid: total run time including setup, dashed: stepping "
           f"only; its {zero_omitted} zero-error reference points cannot be drawn on log axes)"
           + (f"; {len(skipped)} cases without a converged DEM lattice "
              f"({', '.join(skipped)}) have no error and are left out." if skipped else "."))
    return Rendered(png, title, cap, *fig.shape_px)


def fig_stability_map(study: H5Input, out: Path) -> Rendered | Skipped:
    """Smallest tangent eigenvalue / K over (n, eps0) with the DEM confirmations."""
    from .render import pv
    title = "Stability map"
    if not study.has("stability/min_eigenvalue_over_K"):
        return Skipped(title, "the dem_check study has no /stability map")
    ns = [int(x) for x in study.ds("stability/n")]
    eps = [float(x) for x in study.ds("stability/eps0")]
    lam = np.asarray(study.ds("stability/min_eigenvalue_over_K"), dtype=float)
    closed = np.asarray(study.ds("stability/min_eigenvalue_over_K_closed_form"), dtype=float)
    dem = {}
    if study.has("stability/dem"):
        for key in study.keys("stability/dem"):
            a = study.attrs(f"stability/dem/{key}")
            dem[(int(a["n"]), float(a["eps0"]))] = a
    m, k = lam.shape
    cw = 1.6  # cell width in world units (cell height 1)
    fig = Figure((1, 1), panel=(int(90 * k + 200), int(62 * m + 170)))
    pl = fig.pl
    g = pv.ImageData(dimensions=(k + 1, m + 1, 1), origin=(0.0, 0.0, 0.0), spacing=(cw, 1, 1))
    g.cell_data["v"] = lam.ravel()  # row i = eps0[i] (ascending upwards), column j = n[j]
    neg = lam[lam < 0]
    c = float(np.abs(neg).max()) if neg.size else float(np.abs(lam).max())
    args = fig._bar_args("", "%+.2g")
    args.update(position_x=0.3, position_y=0.03, width=0.4, height=0.08, n_labels=5)
    pl.add_mesh(g, scalars="v", cmap="RdBu", clim=(-c, c), show_edges=False, lighting=False,
                scalar_bar_args=args)
    grid = []
    for j in range(k + 1):
        grid.append(pv.Line((j * cw, 0, 0.1), (j * cw, m, 0.1)))
    for i in range(m + 1):
        grid.append(pv.Line((0, i, 0.1), (k * cw, i, 0.1)))
    for ln in grid:
        pl.add_mesh(ln, color="white", line_width=2)
    for i in range(m):
        for j in range(k):
            v = lam[i, j]
            txt = f"{v:+.2g}"
            key = (ns[j], eps[i])
            if key in dem:
                st = str(dem[key]["status"])
                txt += "\nDEM " + {"converged": "conv.", "buckled": "buckled"}.get(st, st)
            fig.text3d(txt, ((j + 0.5) * cw, i + 0.5), 0.2 if key not in dem else 0.17,
                       colour="white" if abs(v) > 0.55 * c else "black")
    for (n_, e_), a in dem.items():
        if n_ in ns and e_ in eps:
            j, i = ns.index(n_), eps.index(e_)
            box = np.array([(j * cw, i, 0.3), ((j + 1) * cw, i, 0.3), ((j + 1) * cw, i + 1, 0.3),
                            (j * cw, i + 1, 0.3), (j * cw, i, 0.3)], dtype=float)
            colour = "#009E73" if bool(a.get("confirmed", False)) else "#E69F00"
            pl.add_mesh(pv.lines_from_points(box), color=colour, line_width=5)
    for j, n_ in enumerate(ns):
        fig.text3d(str(n_), ((j + 0.5) * cw, m + 0.35), 0.26)
    fig.text3d("lattice size n (n x n pores)", (k * cw / 2.0, m + 0.9), 0.3)
    for i, e_ in enumerate(eps):
        fig.text3d(f"{e_:g}", (-0.2, i + 0.5), 0.26, align="right")
    fig.text3d("eps0 (-)", (-0.9, m + 0.35), 0.26)
    fig.text3d("smallest tangent eigenvalue / K (-), colours clipped at +/-%.2g" % c,
               (k * cw / 2.0, -0.45), 0.24)
    fig._frame(k * cw + 2.0, m + 1.3, x0=-1.8, y0=m + 1.2, bottom=0.2, top=0.02)
    png = fig.save(out)
    diff = float(np.nanmax(np.abs(lam - closed)))
    n_conf = sum(bool(a.get("confirmed", False)) for a in dem.values())
    cap = (f"Smallest eigenvalue of netmodel's full 2-D tangent divided by the contact "
           f"stiffness K in the pre-stressed n x n lattice, over n and ε₀ (blue: stable, red: "
           f"unstable; it differs from dem_check's closed form by at most {diff:.1e}), with "
           f"the {len(dem)} YADE runs under a small finger load outlined ({n_conf} behaving as "
           f"the sign predicts, green; otherwise orange).")
    return Rendered(png, title, cap, *fig.shape_px)
