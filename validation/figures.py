"""The report's figures: each function reads stored fields and renders one PNG.

Every function returns a :class:`Rendered` (PNG path, title, one-sentence caption) or a
:class:`Skipped` (why the figure is absent). Captions are built from the files' own values.
Units: lengths are shown over the particle radius R (stored in the scene, m); times in s.
Every map has axes in pores and a scale bar in R; panels compared with each other share one
colour scale (one colour bar); a failed or unconverged solve, or a DEM that left the
lattice, is a greyed panel naming the failure, never a drawn field (:func:`panel_plan`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from netmodel.medium import Medium

from .inputs import H5Input
from .render import PALETTE, SYMLOG_LINEAR, Sheet, particle_mesh, pore_mesh

__all__ = ["Rendered", "Skipped", "RunInfo", "DemComparison", "run_info", "dem_comparisons",
           "fig_patterns", "fig_deformation", "fig_drying_curves", "fig_dem_side_by_side",
           "fig_error_vs_time", "fig_stability_map", "SOLVER_LABELS", "panel_plan",
           "scale_bar"]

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


def scale_bar(nx: int, a: float, R: float) -> tuple[float, str]:
    """(length in pores, text in R) of a scale bar about a quarter of ``nx`` pores long
    (1, 2 or 5 x 10^k pores; one pore = lattice spacing 2a)."""
    target = max(1.0, nx / 4.0)
    k = 10 ** math.floor(math.log10(target))
    length = max(m * k for m in (1, 2, 5) if m * k <= target)
    return float(length), f"{length * 2 * a / R:g} R"


def _symbols(model: str, eps0: float, lam: float | None = None) -> str:
    parts = [model] + ([f"$\\varepsilon_0$ = {eps0:g}"] if model != "rigid" else [])
    if lam is not None:
        parts.append(f"$\\lambda$ = {lam:g}")
    return ", ".join(parts)


def fig_patterns(runs: list[RunInfo], out: Path) -> Rendered | Skipped:
    """Drying patterns at breakthrough (paper Fig. 2)."""
    title = "Drying patterns at breakthrough"
    runs = [r for r in runs if r.bt is not None]
    if not runs:
        return Skipped(title, "no netmodel drying result with a breakthrough snapshot")
    lams, cols, cell = _grid(runs)
    sh = Sheet((len(lams), len(cols)), panel=(2.5, 2.75))
    for (i, j), r in sorted(cell.items()):
        g = f"snapshots/{r.bt}"
        liquid = np.asarray(r.res.ds(f"{g}/liquid"), dtype=bool)
        front = np.asarray(r.res.ds(f"{g}/front_depth"))
        s_bt = float(r.res.attrs(g)["saturation"])
        sh.pattern(i, j, liquid, front, f"{_symbols(r.model, r.eps0, r.lam)}\n"
                   f"$S_{{BT}}$ = {s_bt:.3f}", name=f"pattern {r.label(unicode=False)}",
                   scale=scale_bar(r.nx, r.medium.a, r.R))
    for i in range(len(lams)):
        for j in range(len(cols)):
            if (i, j) not in cell:
                sh.greyed(i, j, "", "no run at this point", name=f"missing {i},{j}")
    png = sh.save(out)
    cfg = ", ".join(("rigid" if not d else f"{m} at ε₀ = {-e:g}") for d, m, e in cols)
    cap = (f"Air (black) and liquid (white) pores at breakthrough with the drying front (red "
           f"line: per column the deepest air pore connected to the open top face), for "
           f"{cfg} (columns) and λ = {', '.join(f'{x:g}' for x in lams)} (rows), one throat "
           f"realisation for all panels ({_media(runs)}); axes in pores, scale bar in "
           f"particle radii R.")
    return Rendered(png, title, cap, *sh.shape_px)


def fig_deformation(runs: list[RunInfo], out: Path) -> Rendered | Skipped:
    """Horizontal displacement |dx|/R and vertical-throat aperture change dr/R at BT
    (paper Fig. 3b, Fig. 7); runs of one eps0 share each column's colour scale."""
    title = "Particle displacement and aperture change at breakthrough"
    runs = [r for r in runs if r.deformable and r.bt is not None
            and r.res.has(f"snapshots/{r.bt}/mechanics/displacement")]
    if not runs:
        return Skipped(title, "no deformable netmodel drying result with mechanics fields in "
                              "its breakthrough snapshot")
    runs = sorted(runs, key=lambda r: (-r.eps0, r.model, -r.lam, r.E))
    fields = []
    for r in runs:
        g = f"snapshots/{r.bt}"
        u = np.asarray(r.res.ds(f"{g}/mechanics/displacement"), dtype=float)
        dr = (np.asarray(r.res.ds(f"{g}/throat_radius_vertical"), dtype=float)
              - np.asarray(r.res.ds("network/throat_radius_initial_vertical"), dtype=float)) / r.R
        fields.append((np.abs(u[..., 0]) / r.R, dr))
    groups = {}
    for k, r in enumerate(runs):
        groups.setdefault((r.model, r.eps0), []).append(k)
    sh = Sheet((len(runs), 3), panel=(2.6, 2.75))
    for (model, eps0), ks in groups.items():
        dx_max = max(float(fields[k][0].max()) for k in ks) or 1.0
        dr_max = max(float(np.abs(fields[k][1]).max()) for k in ks) or 1.0
        tag = f"eps0 {eps0:g}"
        pu, pr = [], []
        for k in ks:
            r = runs[k]
            g = f"snapshots/{r.bt}"
            sb = scale_bar(r.nx, r.medium.a, r.R)
            liquid = np.asarray(r.res.ds(f"{g}/liquid"), dtype=bool)
            sh.pattern(k, 0, liquid, np.asarray(r.res.ds(f"{g}/front_depth")),
                       f"{_symbols(r.model, r.eps0, r.lam)}\npattern at BT",
                       name=f"pattern {r.label(unicode=False)}", scale=sb)
            dx, dr = fields[k]
            pu.append(sh.field(k, 1, particle_mesh(dx), f"$|\\Delta x|/R$, max {dx.max():.3g}",
                               f"dx {r.label(unicode=False)}", (0.0, dx_max),
                               group=f"dx {tag}", scale=sb,
                               extent=(-0.5, 0.5, r.nx + 1.0, r.ny + 1.0)))
            pr.append(sh.field(k, 2, pore_mesh(dr), f"$\\Delta r/R$ of vertical throats\n"
                               f"range [{dr.min():.3g}, {dr.max():.3g}]",
                               f"dr {r.label(unicode=False)}", (-dr_max, dr_max),
                               cmap="RdBu_r", log="symlog", group=f"dr {tag}", scale=sb))
        sh.colourbar(pu, f"$|\\Delta x|/R$ (–), $\\varepsilon_0$ = {eps0:g}")
        sh.colourbar(pr, f"$\\Delta r/R$ (–), $\\varepsilon_0$ = {eps0:g}, symlog\n"
                         f"(linear within ±{SYMLOG_LINEAR * dr_max:.1g})")
    png = sh.save(out)
    cap = (f"Each row is one deformable run at breakthrough: its pattern, the horizontal "
           f"particle displacement ∣Δx∣/R from /snapshots/k/mechanics/displacement, and the "
           f"change of every vertical throat radius Δr/R (throat radius at breakthrough minus "
           f"/network/throat_radius_initial_vertical, drawn on the pore below the throat; red "
           f"= opened); the runs of one ε₀ share one colour scale per column (one colour bar "
           f"each; Δr/R on a symmetric log scale, linear within 1 % of its limit, so that a run "
           f"with ten times smaller changes still shows); axes in pores, scale bar in R "
           f"({_media(runs)}).")
    return Rendered(png, title, cap, *sh.shape_px)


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
    sh = Sheet((2, len(lams)), panel=(4.6, 3.3))
    styles = ["-", "--", "-.", ":"]
    for j, lam in enumerate(lams):
        group = [r for r in runs if r.lam == lam]
        ax_e = sh.chart(0, j, f"e(S) lambda {lam:g}",
                        f"(a{j + 1}) drying rate against saturation, $\\lambda$ = {lam:g}")
        ax_s = sh.chart(1, j, f"S(t) lambda {lam:g}",
                        f"(b{j + 1}) saturation against time, $\\lambda$ = {lam:g}")
        for k, r in enumerate(group):
            s = np.asarray(r.res.ds("series/saturation"), dtype=float)
            e = np.asarray(r.res.ds("series/rate_nd"), dtype=float)
            t = np.asarray(r.res.ds("series/time_nd"), dtype=float)
            x, y = _staircase(s, e)
            colour = PALETTE[k % len(PALETTE)]
            label = _symbols(r.model, r.eps0)
            ax_e.plot(x, y, color=colour, lw=1.4, ls=styles[k % 4], label=label)
            ax_s.plot(t, s, color=colour, lw=1.4, ls=styles[k % 4], label=label)
            if r.res.has("breakthrough"):
                bt = r.res.attrs("breakthrough")
                tag = "breakthrough" if k == 0 else None
                ax_e.plot([bt["saturation"]], [bt["rate_nd"]], "D", color=colour, ms=5,
                          mec="black", mew=0.5, label=tag)
                ax_s.plot([bt["time_nd"]], [bt["saturation"]], "D", color=colour, ms=5,
                          mec="black", mew=0.5, label=tag)
        ax_e.set_xlabel("saturation $S$ (–)")
        ax_e.set_ylabel("drying rate $\\tilde e = e/e_0$ (–)")
        ax_e.set_xlim(0.0, 1.0)
        ax_e.set_ylim(bottom=0.0)
        ax_e.legend(loc="lower right")
        ax_s.set_xlabel("time $\\tilde t = t/t_0$ (–)")
        ax_s.set_ylabel("saturation $S$ (–)")
        ax_s.set_ylim(0.0, 1.0)
        ax_s.set_xlim(left=0.0)
        ax_s.legend(loc="upper right")
    png = sh.save(out)
    stops = sorted({str(r.res.attrs("/").get("stop_reason", "")) for r in runs})
    cap = (f"Drying rate ẽ = e/e0 (piecewise constant between events) against saturation S "
           f"(top) and S against time t̃ = t/t0 (bottom) from /series, diamonds at "
           f"breakthrough, one panel per λ, runs ending by "
           f"{' / '.join(stops)} ({_media(runs)}).")
    return Rendered(png, title, cap, *sh.shape_px)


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


#: dem_check solver -> the netmodel model whose verdict rules apply to it
_SOLVER_MODEL = {"paper_s1": "paper", "chain_exact": "chain_exact", "newton_2d": "newton_2d"}


class _CaseAsRun:
    """A study case seen as a dem_check run file (what report.dem_assessment reads):
    /dem is the lattice equilibrium, /netmodel/<solver> the solves; the coupled run's
    'stored' state is hidden, so the assessment is of the solver drawn."""

    def __init__(self, c: DemComparison):
        self.c = c

    def has(self, name: str) -> bool:
        name = name.strip("/")
        if name == "dem":
            return "lattice" in self.c.dem
        if name.startswith("netmodel/"):
            s = name.split("/", 1)[1]
            return s != "stored" and s in self.c.solvers
        return self.c.src.has(f"{self.c.prefix}/{name}")

    def attrs(self, name: str = "/") -> dict:
        name = name.strip("/")
        if name == "dem":
            return self.c.dem_attrs("lattice")
        if name.startswith("netmodel/"):
            return self.c.solver_attrs(name.split("/", 1)[1])
        return self.c.src.attrs(f"{self.c.prefix}/{name}" if name else (self.c.prefix or "/"))


@dataclass
class PanelPlan:
    """What one panel of a DEM comparison shows: state "field" or "greyed", the label
    (the failure, for a greyed panel) and, for a solver, its verdict with all reasons."""

    state: str
    label: str
    verdict: str = ""
    reasons: str = ""


def _solver_flags(a: dict) -> list[tuple[str, str]]:
    """FLAGGED reasons of one converged dem_check solve (report.VERDICT_RULES)."""
    out = []
    if not bool(a.get("stable", True)):
        out.append(("FLAGGED", f"unstable tangent (λ_min/K = "
                               f"{float(a.get('min_tangent_eigenvalue_over_K', np.nan)):+.3g})"))
    u = float(a.get("max_displacement_over_R", np.nan))
    if np.isfinite(u) and u > 0.5:
        out.append(("FLAGGED", f"max |u|/R = {u:.3g} > 0.5"))
    oc = int(a.get("open_contacts", 0))
    if oc:
        out.append(("FLAGGED", f"{oc} open contacts"))
    return out


def panel_plan(c: DemComparison, solvers) -> dict:
    """Which panels of :func:`fig_dem_side_by_side` are drawn and which are greyed, with
    their labels: "dem", and per solver s "u:s" (its field) and "err:s" (its error against
    the DEM). The DEM panel is greyed unless YADE's lattice converged (a buckled or stopped
    packing is not an equilibrium); a solver panel is greyed when the solve did not converge
    (its state can be anywhere, e.g. 2e5 R); an error panel is greyed when either is. A drawn
    solver carries its verdict: the DEM's (report.dem_assessment: DEM BUCKLED, DISAGREES,
    NON-UNIQUE, UNCHECKED) and its own flags (FLAGGED), the most severe first."""
    from .report import VERDICTS, dem_assessment
    da = c.dem_attrs("lattice")
    status = str(da.get("status", "?"))
    plan = {}
    if status == "converged":
        plan["dem"] = PanelPlan("field", "converged")
    else:
        crit = str(da.get("buckling_criterion", "") or "")
        msg = str(da.get("message", "") or "")
        plan["dem"] = PanelPlan("greyed", f"DEM {status.upper().replace('_', ' ')}"
                                + (f": {crit}" if crit else "")
                                + (f"\n{_wrap(msg, 34)}" if msg else "")
                                + "\nnot an equilibrium:\nfield not drawn")
    for s in solvers:
        a = c.solver_attrs(s)
        if not bool(a.get("converged", True)):
            why = [f"residual {float(a.get('residual', np.nan)):.2g} f(h0)"]
            if not bool(a.get("stable", True)):
                why.append("unstable tangent")
            u = float(a.get("max_displacement_over_R", np.nan))
            if np.isfinite(u):
                why.append(f"its state: max |u|/R = {u:.3g}")
            plan[f"u:{s}"] = PanelPlan("greyed", "NOT CONVERGED\n" + "\n".join(why)
                                       + "\nfield not drawn", "FAILED", "not converged")
        else:
            found = []
            if s in _SOLVER_MODEL and "lattice" in c.dem:
                found += dem_assessment(_SOLVER_MODEL[s], _CaseAsRun(c), True)
            found += _solver_flags(a)
            found.sort(key=lambda f: VERDICTS.index(f[0]))
            v = found[0][0] if found else "ok"
            plan[f"u:{s}"] = PanelPlan("field", v, v, "; ".join(r for _, r in found))
        if plan["dem"].state != "field":
            plan[f"err:{s}"] = PanelPlan("greyed", f"no error:\nDEM {status.replace('_', ' ')}")
        elif plan[f"u:{s}"].state != "field":
            plan[f"err:{s}"] = PanelPlan("greyed", f"no error:\n{s} not converged")
        else:
            plan[f"err:{s}"] = PanelPlan("field", "")
    return plan


def _u_norm(u: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.asarray(u, dtype=float), axis=-1)


def _arrows(u, top):
    """Glyph centres and vectors of u (particle (I, J) at (I, -J)); ``top`` (shared by the
    panels compared) is drawn 1.6 lattice units long."""
    if not top > 0:
        return None
    ny1, nx1 = u.shape[:2]
    J, I = np.mgrid[0:ny1, 0:nx1]
    centres = np.stack([I.ravel(), -J.ravel(), np.full(I.size, 0.1)], axis=1).astype(float)
    vec = np.stack([u[..., 0].ravel(), -u[..., 1].ravel(), np.zeros(I.size)], axis=1)
    return centres, vec / top * 1.6


def _log_limits(arrays) -> tuple[float, float]:
    """Shared log colour limits: whole decades around the positive values of ``arrays``."""
    pos = np.concatenate([a[np.isfinite(a) & (a > 0)].ravel() for a in arrays] or [np.ones(1)])
    if not pos.size:
        return 1e-3, 1.0
    hi = 10 ** math.ceil(math.log10(pos.max()))
    lo = 10 ** math.floor(math.log10(pos.min()))
    return max(lo, hi * 1e-14), hi


def fig_dem_side_by_side(c: DemComparison, out: Path,
                         solvers=("paper_s1", "newton_2d")) -> Rendered | Skipped:
    """The load, the DEM lattice displacement and netmodel's, with the per-particle error
    fields: displacements on one colour scale, errors on one log scale; greyed panels for
    what has no field (see :func:`panel_plan`)."""
    title = f"DEM and netmodel displacements: {c.label}"
    if "lattice" not in c.dem:
        return Skipped(title, "no DEM lattice equilibrium in this case (chains only)")
    med = c.medium()
    R, a_half = float(med["R"]), float(med.get("a", med["R"]))
    nx, ny = int(med["nx"]), int(med["ny"])
    da = c.dem_attrs("lattice")
    status = str(da.get("status", "?"))
    solvers = [s for s in solvers if s in c.solvers]
    plan = panel_plan(c, solvers)
    u = {"dem": np.asarray(c.src.ds(f"{c.dem['lattice']}/displacement"), dtype=float)}
    for s in solvers:
        u[s] = np.asarray(c.src.ds(f"{c.prefix}/netmodel/{s}/displacement"), dtype=float)
    drawn_u = [k for k in ["dem"] + solvers
               if plan["dem" if k == "dem" else f"u:{k}"].state == "field"]
    mag = {k: _u_norm(v) / R for k, v in u.items()}
    vmax = max([float(mag[k].max()) for k in drawn_u] or [1.0]) or 1.0
    top = max([float(_u_norm(u[k]).max()) for k in drawn_u] or [0.0])
    err = {}
    if plan["dem"].state == "field":
        scale = float(_u_norm(u["dem"]).max()) or 1.0
        for s in solvers:
            if plan[f"err:{s}"].state == "field":
                err[s] = _u_norm(u[s] - u["dem"]) / scale
    elim = _log_limits(list(err.values()))

    ncols = 2 + 2 * len(solvers)
    sh = Sheet((1, ncols), panel=(2.45, 3.7))
    sb = scale_bar(nx, a_half, R)
    extent = (-0.5, 0.5, nx + 1.0, ny + 1.0)
    # the load
    ppath = f"{c.prefix}/input/pressure"
    load_panel = []
    if c.src.has(ppath):
        p = np.asarray(c.src.ds(ppath), dtype=float) / 1e3
        lo, hi = float(np.nanmin(p)), float(np.nanmax(p))
        ca = c.src.attrs(c.prefix or "/")
        what = (f"drying run at $S$ = {float(ca['saturation']):.3f}"
                if c.origin() == "drying_run" and "saturation" in ca else f"{c.load()} load")
        load_panel.append(sh.field(0, 0, pore_mesh(p), f"pore pressure\n{what}",
                                   "load", (min(lo, 0.0), max(hi, 0.0)), cmap="cividis",
                                   group="load", scale=sb, extent=(0.0, 0.0, float(nx),
                                                                   float(ny))))
    else:
        sh.greyed(0, 0, "load", "pressure not stored\nin this file", "load",
                  extent=(0.0, 0.0, float(nx), float(ny)))
    upanels = []
    if plan["dem"].state == "field":
        upanels.append(sh.field(0, 1, particle_mesh(mag["dem"]),
                                f"DEM lattice (YADE), {status}\nmax $\\|u\\|/R$ = "
                                f"{mag['dem'].max():.3g}", "u:dem", (0.0, vmax), group="u",
                                extent=extent, arrows=_arrows(u["dem"], top), scale=sb))
    else:
        upanels.append(sh.greyed(0, 1, "DEM lattice (YADE)", plan["dem"].label, "u:dem",
                                 extent=extent))
    for k, s in enumerate(solvers):
        pl = plan[f"u:{s}"]
        name = SOLVER_LABELS.get(s, s)
        if pl.state == "field":
            upanels.append(sh.field(0, 2 + k, particle_mesh(mag[s]),
                                    f"{name}: {pl.verdict}\nmax $\\|u\\|/R$ = "
                                    f"{mag[s].max():.3g}", f"u:{s}", (0.0, vmax), group="u",
                                    extent=extent, arrows=_arrows(u[s], top), scale=sb))
        else:
            upanels.append(sh.greyed(0, 2 + k, name, pl.label, f"u:{s}", extent=extent))
    epanels = []
    for k, s in enumerate(solvers):
        pl = plan[f"err:{s}"]
        col = 2 + len(solvers) + k
        if pl.state == "field":
            epanels.append(sh.field(0, col, particle_mesh(np.maximum(err[s], elim[0])),
                                    f"error of {s}\nmax {err[s].max():.2e}", f"err:{s}", elim,
                                    cmap="magma", log=True, group="err", extent=extent,
                                    scale=sb))
        else:
            epanels.append(sh.greyed(0, col, f"error of {s}", pl.label, f"err:{s}",
                                     extent=extent))
    sh.colourbar(load_panel, "pore pressure $p$ (kPa)")
    sh.colourbar(upanels, "displacement $\\|u\\|/R$ (–), one scale")
    sh.colourbar(epanels, "$\\|u - u_{DEM}\\| / \\max\\|u_{DEM}\\|$ (–), one log scale")
    png = sh.save(out)
    load = f"{c.load()} load"
    ca = c.src.attrs(c.prefix or "/")
    if c.origin() == "drying_run" and "saturation" in ca:
        load = (f"pressures of a paper-mechanics drying run (λ = {float(ca.get('lambda', np.nan)):g}"
                f", seed {int(ca.get('seed', 0))}) at S = {float(ca['saturation']):.3f} "
                f"(snapshot {int(ca.get('snapshot', -1))})")
    grey = [k for k, p in plan.items() if p.state == "greyed"]
    verdicts = "; ".join(f"{s}: {plan[f'u:{s}'].verdict}"
                         + (f" ({plan[f'u:{s}'].reasons})" if plan[f'u:{s}'].reasons else "")
                         for s in solvers)
    cap = (f"The {load} on the {nx} x {ny}, ε₀ = {float(med['eps0']):g}, E = "
           f"{float(med['E']):.3g} Pa medium (left, pore pressure in kPa), the particle "
           f"displacement magnitude ‖u‖/R of the YADE lattice ({status}, residual "
           f"{float(da.get('residual', np.nan)):.1e}) and of netmodel's "
           f"{' and '.join(solvers)} on one colour scale (red arrows: u, the longest of them "
           f"1.6 pores), and each solver's per-particle error ‖u − u_DEM‖ / max ‖u_DEM‖ on "
           f"one log scale; axes in pores, scale bar in R. Verdicts: {verdicts}."
           + (f" Greyed (no field drawn): {', '.join(grey)}: a DEM that did not converge is "
              f"not an equilibrium and an unconverged solve has no meaningful state."
              if grey else ""))
    return Rendered(png, title, cap, *sh.shape_px)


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


def _sizes(comps: list[DemComparison]) -> str:
    """The lattices of some DEM cases, e.g. "8 x 8 and 12 x 12 pores"."""
    sizes = sorted({(int(c.medium()["nx"]), int(c.medium()["ny"])) for c in comps})
    words = [f"{nx} x {ny}" for nx, ny in sizes]
    return (", ".join(words[:-1]) + " and " + words[-1] if len(words) > 1 else words[0]) \
        + " pores"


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
    sh = Sheet((nrows, ncols), panel=(3.3, 2.9))
    order = ["paper_s1", "paper_s4", "paper_s16", "chain_exact", "newton_2d"]
    zero_omitted = 0
    kinds = (("lattice", "o", "against YADE lattice"), ("chains", "x", "against YADE rows/columns"))
    handles = {}
    xs_all, ys_all = [], []
    for k, c in enumerate(usable):
        med = c.medium()
        ax = sh.chart(k // ncols, k % ncols, f"error-time {c.label}",
                      f"{c.label}\n{int(med['nx'])} x {int(med['ny'])} pores, "
                      f"$\\varepsilon_0$ = {float(med['eps0']):g}")
        xs, ys = [], []
        for s in [s for s in order if s in c.solvers]:
            a = c.solver_attrs(s)
            t = float(a.get("wall_time_s", np.nan))
            colour = PALETTE[order.index(s) % len(PALETTE)]
            for kind, style, tag in kinds:
                e = float(a.get(f"{kind}_displacement_max", np.nan))
                if kind not in c.dem or not (np.isfinite(e) and e > 0 and np.isfinite(t)):
                    continue
                h, = ax.plot([t], [e], style, color=colour, ms=6 if style == "o" else 7,
                             mew=1.5, ls="none")
                handles.setdefault(f"{s} {tag}", h)
                xs.append(t)
                ys.append(e)
        ypath = f"{c.prefix}/yade_tolerance" if c.prefix else "/yade_tolerance"
        if c.src.has(ypath):
            rt = np.asarray(c.src.ds(f"{ypath}/run_time_s"), dtype=float)
            st = np.asarray(c.src.ds(f"{ypath}/stepping_time_s"), dtype=float)
            er = np.asarray(c.src.ds(f"{ypath}/displacement_error_max"), dtype=float)
            keep = np.isfinite(rt) & np.isfinite(er) & (er > 0)
            zero_omitted += int(np.count_nonzero(er == 0))
            if keep.sum() >= 1:
                h, = ax.plot(rt[keep], er[keep], "-", color="#555555", lw=1.6)
                handles.setdefault("YADE to each tolerance: total run time", h)
                h, = ax.plot(st[keep], er[keep], "--", color="#999999", lw=1.6)
                handles.setdefault("YADE: stepping time only", h)
                xs += list(rt[keep]) + list(st[keep])
                ys += list(er[keep])
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlim(*_decades(xs))
        ax.set_ylim(*_decades(ys))
        ax.set_xlabel("run time (s)")
        ax.set_ylabel("max $\\|u - u_{DEM}\\|$ / max $\\|u_{DEM}\\|$ (–)")
        xs_all += xs
        ys_all += ys
    k = len(usable)
    key = sh.blank(k // ncols, k % ncols)
    key.legend(list(handles.values()), list(handles.keys()), loc="center", frameon=True,
               title="key", fontsize=8)
    png = sh.save(out)
    cap = (f"Largest particle-displacement error (max ‖u − u_DEM‖ / max ‖u_DEM‖) against run "
           f"time on log-log axes for {len(usable)} DEM cases ({_sizes(usable)}; each "
           f"panel names its case): one point per netmodel solver "
           f"(median solve time; circles against the YADE lattice, crosses against YADE's "
           f"isolated rows and columns) and YADE stopped at each convergence tolerance (error "
           f"against its tightest run; solid: total run time including setup, dashed: stepping "
           f"only; its {zero_omitted} zero-error reference points cannot be drawn on log axes)"
           + (f"; {len(skipped)} cases without a converged DEM lattice "
              f"({', '.join(skipped)}) have no error and are left out." if skipped else "."))
    return Rendered(png, title, cap, *sh.shape_px)


def fig_stability_map(study: H5Input, out: Path) -> Rendered | Skipped:
    """Smallest tangent eigenvalue / K over (n, eps0) with the DEM confirmations."""
    from matplotlib.patches import Rectangle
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
    neg = lam[lam < 0]
    c = float(np.abs(neg).max()) if neg.size else float(np.abs(lam).max())
    sh = Sheet((1, 1), panel=(0.62 * k + 1.6, 0.42 * m + 1.6))
    ax = sh.chart(0, 0, "stability map")
    ax.grid(False)
    im = ax.imshow(lam, origin="lower", cmap="RdBu", vmin=-c, vmax=c, aspect="auto",
                   extent=(-0.5, k - 0.5, -0.5, m - 0.5))
    for i in range(m):
        for j in range(k):
            v = lam[i, j]
            txt = f"{v:+.2g}"
            key = (ns[j], eps[i])
            if key in dem:
                st = str(dem[key]["status"])
                txt += "\nDEM " + {"converged": "conv.", "buckled": "buckled"}.get(st, st)
            ax.text(j, i, txt, ha="center", va="center", fontsize=6.5 if key in dem else 7,
                    color="white" if abs(v) > 0.55 * c else "black")
    for (n_, e_), a in dem.items():
        if n_ in ns and e_ in eps:
            j, i = ns.index(n_), eps.index(e_)
            colour = "#009E73" if bool(a.get("confirmed", False)) else "#E69F00"
            ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, ec=colour, lw=2.5))
    ax.set_xticks(range(k), [str(n_) for n_ in ns])
    ax.set_yticks(range(m), [f"{e_:g}" for e_ in eps])
    ax.set_xlabel("lattice size $n$ ($n \\times n$ pores)")
    ax.set_ylabel("pre-compression strain $\\varepsilon_0$ (–)")
    cb = sh.fig.colorbar(im, ax=ax, location="right", shrink=0.9, extend="both")
    cb.set_label("smallest tangent eigenvalue $\\lambda_{min}/K$ (–)")
    png = sh.save(out)
    diff = float(np.nanmax(np.abs(lam - closed)))
    n_conf = sum(bool(a.get("confirmed", False)) for a in dem.values())
    cap = (f"Smallest eigenvalue of netmodel's full 2-D tangent divided by the contact "
           f"stiffness K in the pre-stressed n x n lattice, over n and ε₀ (blue: stable, red: "
           f"unstable, colours clipped at ±{c:.2g}; it differs from dem_check's closed form by "
           f"at most {diff:.1e}), with the {len(dem)} YADE runs under a small finger load "
           f"outlined ({n_conf} behaving as the sign predicts, green; otherwise orange).")
    return Rendered(png, title, cap, *sh.shape_px)
