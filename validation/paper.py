"""``python -m validation paper --sweep DIR --out REPORT/``: the paper's Figs. 2 and 4-7 from
a ``netmodel sweep`` folder, each with the statement it tests and a verdict.

Everything is computed from the sweep's result files (``DIR/runs/*.h5``, read through
``netmodel.load``), never from its CSV tables. Trends are tested with paired statistics:
for a statement "lower X gives higher Y" the difference Y(low X) - Y(high X) is taken per
seed (the same seed is the same throat-size field U at every lambda and eps0), and its mean
and standard error over the seeds present at both points are reported.

Verdicts (the thresholds are this report's conventions, stated on the page):

- ``reproduced``: the mean paired difference has the paper's sign and is more than
  ``SIGNIFICANCE`` = 2 standard errors from zero (a two-sided ~95 % level);
- ``not reproduced``: otherwise (``opposite`` is added when it is significant with the
  other sign);
- ``outside validity``: a point the statement rests on has more than ``FLAGGED_SHARE`` = 5 %
  of its events in states the model flags (a particle moved > 0.5 R, or a contact opened),
  so the numbers are shown but no trend is claimed from them;
- a plateau ("no change between a and b") is ``reproduced`` when the whole 2-SE interval of
  the paired difference lies within +-``PLATEAU_MARGIN`` = 0.05 in S_BT (half the smallest
  change the paper draws as a trend, ~0.1).
"""

from __future__ import annotations

import html
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from netmodel.results import atomic_text
from netmodel.sweep import mean_sem

from .errors import ValidationError

SIGNIFICANCE = 2.0
FLAGGED_SHARE = 0.05
PLATEAU_MARGIN = 0.05
#: saturations at which the drying curves are sampled (Fig. 6), from 1 down to 0.05
S_GRID = np.linspace(0.98, 0.05, 94)


@dataclass
class Run:
    """What the report needs from one result file."""

    model: str
    lam: float
    eps0: float
    seed: int
    S_BT: float
    t_BT: float
    e_BT: float
    flagged_share: float  #: share of events with a particle > 0.5 R or an open contact
    large_share: float
    open_share: float
    saturation: np.ndarray
    time_nd: np.ndarray
    rate_nd: np.ndarray
    bt_liquid: np.ndarray | None
    bt_front: np.ndarray | None
    bt_dx_over_R: np.ndarray | None  #: (ny+1, nx+1) horizontal particle displacement / R
    bt_dr_over_R: np.ndarray | None  #: (ny, nx) change of the vertical throat radii / R
    #: the scene's values of the paper's open choices (:data:`OPTIONS`)
    options: dict[str, Any] = field(default_factory=dict)
    size: tuple[int, int, int] = (0, 0, 0)  #: (nx, ny, boundary-layer rows)
    wall_time_s: float = math.nan  #: the run's own wall clock (/timing), s
    spacing_over_R: float = 2.0  #: lattice spacing 2a over the grain radius R (-)

    @property
    def point(self) -> tuple[str, float, float]:
        return (self.model, self.lam, self.eps0 if self.model != "rigid" else math.nan)


#: the scene keys of the paper's open choices (README, "Where the paper leaves a choice
#: open"): a run's variant in a sensitivity study is its values of these
OPTIONS = ("grains.pressure_area_factor", "mechanics.coupling", "drying.redistribution",
           "network.pore_volume")


def scene_options(scene: dict) -> dict[str, Any]:
    """``{"section.key": value}`` of :data:`OPTIONS` in a resolved scene."""
    return {path: scene[path.split(".")[0]][path.split(".")[1]] for path in OPTIONS}


def _factor_words(factor: float) -> str:
    """A_p's factor as written before "R^2": "" for 1, "pi " for pi, else the number."""
    if factor == 1.0:
        return ""
    return "pi " if abs(factor - math.pi) < 1e-12 else f"{factor:g} "


def describe_options(options: dict[str, Any]) -> str:
    """The open choices of a run in words, e.g. "A_p = pi R^2, mechanics after each event"."""
    factor = float(options["grains.pressure_area_factor"])
    words = [f"A_p = {_factor_words(factor)}R^2"]
    words.append("mechanics after each event (paper step v)"
                 if options["mechanics.coupling"] == "after_event"
                 else f"mechanics.coupling = {options['mechanics.coupling']}")
    if not options["drying.redistribution"]:
        words.append("no redistribution (classic invasion percolation)")
    if float(options["network.pore_volume"]) != 0.0:
        words.append(f"V_p = {float(options['network.pore_volume']):g} m^3")
    return ", ".join(words)


def read_run(path: Path) -> Run | None:
    """A complete drying result as a :class:`Run` (None if incomplete)."""
    import netmodel

    r = netmodel.load(path)
    if not r.complete or r.breakthrough is None:
        return None
    sc = r.scene
    model, n = sc["mechanics"]["model"], r.events
    large = open_ = flagged = 0.0
    dx = dr = liquid = front = None
    bt = next((s for s in r.snapshots if s.kind == "breakthrough"), None)
    if bt is not None:
        liquid, front = np.asarray(bt.liquid, bool), np.asarray(bt.front_depth)
    if model != "rigid":
        limit = float(r.mechanics_flags["large_displacement_over_R"])
        big = np.asarray(r.series["max_displacement_over_R"][1:]) > limit
        opened = np.asarray(r.series["open_contacts"][1:]) > 0
        large, open_ = float(big.mean()) if n else 0.0, float(opened.mean()) if n else 0.0
        flagged = float((big | opened).mean()) if n else 0.0
        if bt is not None:
            radius = sc["grains"]["radius"]
            dx = np.asarray(bt.extra["mechanics/displacement"])[..., 0] / radius
            dr = (np.asarray(bt.extra["throat_radius_vertical"])
                  - np.asarray(r.network["throat_radius_initial_vertical"])) / radius
    return Run(model, float(sc["disorder"]["lambda"]), float(sc["grains"]["eps0"]),
               int(sc["disorder"]["seed"]), float(r.breakthrough["saturation"]),
               float(r.breakthrough["time_nd"]), float(r.breakthrough["rate_nd"]),
               flagged, large, open_, np.asarray(r.series["saturation"]),
               np.asarray(r.series["time_nd"]), np.asarray(r.series["rate_nd"]),
               liquid, front, dx, dr, scene_options(sc),
               (int(sc["network"]["nx"]), int(sc["network"]["ny"]),
                int(sc["boundary_layer"]["rows"])),
               float(r.timing.get("wall_time_s", math.nan)),
               float(sc["network"]["lattice_spacing"]) / float(sc["grains"]["radius"]))


def read_sweep(sweep_dir: str | Path) -> tuple[list[Run], dict[str, Any], list[str]]:
    """(complete runs, manifest, notes) of a sweep folder."""
    folder = Path(sweep_dir)
    manifest_path = folder / "sweep.json"
    if not manifest_path.is_file():
        raise ValidationError(f"--sweep {str(folder)!r} is not a netmodel sweep folder "
                              "(no sweep.json); make one with python -m netmodel sweep")
    try:
        manifest = json.loads(manifest_path.read_text())
        names = manifest["runs"]
    except (OSError, ValueError, KeyError) as exc:
        raise ValidationError(f"{str(manifest_path)!r} cannot be read: {exc}") from None
    from netmodel.errors import NetmodelError

    runs, notes, missing = [], [], 0
    for name in names:
        path = folder / "runs" / f"{name}.h5"
        if not path.exists():
            missing += 1
            continue
        try:
            run = read_run(path)
        except NetmodelError as exc:
            raise ValidationError(str(exc)) from None
        if run is None:
            missing += 1
        else:
            runs.append(run)
    if missing:
        notes.append(f"{missing} of {len(names)} runs of the sweep are missing or incomplete; "
                     "the statistics use the complete ones")
    if not runs:
        raise ValidationError(f"--sweep {str(folder)!r} has no complete run yet")
    return runs, manifest, notes


# ------------------------------------------------------------------ statistics
class Ensemble:
    """Runs grouped by point and seed."""

    def __init__(self, runs: list[Run]):
        self.by_point: dict[tuple, dict[int, Run]] = {}
        for r in runs:
            self.by_point.setdefault(_key(r.point), {})[r.seed] = r

    def get(self, model, lam, eps0=math.nan) -> dict[int, Run]:
        return self.by_point.get(_key((model, lam, eps0 if model != "rigid" else math.nan)), {})

    def values(self, model, lam, eps0, attr) -> list[float]:
        return [getattr(r, attr) for r in self.get(model, lam, eps0).values()]

    def points(self, model: str) -> list[tuple]:
        return sorted(p for p in self.by_point if p[0] == model)


def _key(point) -> tuple:
    model, lam, eps0 = point
    return (model, round(lam, 12), -1.0 if (eps0 is None or math.isnan(eps0)) else round(eps0, 12))


@dataclass
class Verdict:
    """One statement of the paper, tested."""

    figure: str
    statement: str
    quantity: str
    low: str  #: the point where the paper expects the larger value (or the first of a plateau)
    high: str
    mean: float
    sem: float
    pairs: int
    expected: int  #: +1: low - high > 0 expected; -1: < 0; 0: a plateau
    flagged: float  #: the largest flagged share of the points involved
    verdict: str = ""
    detail: str = field(default="")

    def decide(self) -> Verdict:
        if self.pairs < 2 or not np.isfinite(self.sem):
            self.verdict = "not enough pairs"
        elif self.flagged > FLAGGED_SHARE:
            self.verdict = "outside validity"
        elif self.expected == 0:
            inside = abs(self.mean) + SIGNIFICANCE * self.sem < PLATEAU_MARGIN
            self.verdict = "reproduced" if inside else "not reproduced"
        else:
            # no spread: the sign alone decides (a zero difference is no trend)
            z = self.mean / self.sem if self.sem > 0 else \
                (math.inf * np.sign(self.mean) if self.mean != 0 else 0.0)
            if z * self.expected > SIGNIFICANCE:
                self.verdict = "reproduced"
            elif z * self.expected < -SIGNIFICANCE:
                self.verdict = "not reproduced (opposite)"
            else:
                self.verdict = "not reproduced"
        self.detail = (f"paired difference {self.mean:+.3f} +- {self.sem:.3f}, {self.pairs} pairs"
                       if np.isfinite(self.mean) else "no pairs")
        if self.flagged > 0:
            self.detail += f"; flagged events up to {100 * self.flagged:.0f} %"
        return self


def paired(a: dict[int, Run], b: dict[int, Run], fn) -> tuple[float, float, int]:
    """mean +- SE of fn(a[seed]) - fn(b[seed]) over the seeds both have."""
    seeds = sorted(set(a) & set(b))
    return mean_sem([fn(a[s]) - fn(b[s]) for s in seeds])


def _label(model, lam, eps0=None) -> str:
    return f"rigid, lambda {lam:g}" if model == "rigid" else f"lambda {lam:g}, eps0 {eps0:g}"


def time_at(run: Run, s_grid: np.ndarray = S_GRID) -> np.ndarray:
    """t~ at which the run's saturation first reaches each S of ``s_grid`` (NaN past its
    end). S is non-increasing in the series, so this is an interpolation in reverse."""
    s, t = run.saturation[::-1], run.time_nd[::-1]
    out = np.interp(s_grid, s, t, left=np.nan, right=np.nan)
    return np.where(s_grid < run.saturation[-1], np.nan, out)


def rate_at(run: Run, s_grid: np.ndarray = S_GRID) -> np.ndarray:
    """e~ at each S of ``s_grid``: the rate of the interval the run is in at that S (the
    rate is constant between events), NaN past the run's end."""
    s = run.saturation
    idx = np.searchsorted(-s, -s_grid, side="left")  # first row with S <= s_grid
    idx = np.clip(idx - 1, 0, len(s) - 1)
    out = run.rate_nd[idx]
    return np.where(s_grid < s[-1], np.nan, out)


def flagged(ens: Ensemble, pts) -> float:
    """The largest mean flagged share among the points ``pts`` present in ``ens``."""
    return max((mean_sem(ens.values(*p, "flagged_share"))[0] for p in pts if ens.get(*p)),
               default=0.0)


def trend(ens: Ensemble, fig, statement, attr, qty, low, high, expected,
          alternatives=()) -> list[Verdict]:
    """The statement between points ``low`` and ``high`` (paired over their seeds); when that
    rests on flagged states, also over the widest span of the series low, *alternatives,
    high (``alternatives``: the points between them, in order from ``low``) whose two ends
    both stay within validity: either end moves inwards, the span that keeps more of the
    series first and, between spans of equal width, the one nearer ``low``. ``attr``: the
    Run attribute compared, or a function of a Run giving the value."""
    value = attr if callable(attr) else (lambda r: getattr(r, attr))
    m, se, n = paired(ens.get(*low), ens.get(*high), value)
    v = Verdict(fig, statement, qty, _label(*low), _label(*high), m, se, n, expected,
                flagged(ens, [low, high])).decide()
    out = [v]
    if v.verdict != "outside validity" or expected == 0:
        return out
    series = [low, *alternatives, high]
    spans = sorted(((i, j) for i in range(len(series)) for j in range(i + 1, len(series))
                    if (i, j) != (0, len(series) - 1)), key=lambda ij: (ij[0] - ij[1], ij[0]))
    for i, j in spans:
        a, b = series[i], series[j]
        if ens.get(*a) and ens.get(*b) and flagged(ens, [a, b]) <= FLAGGED_SHARE:
            m, se, n = paired(ens.get(*a), ens.get(*b), value)
            out.append(Verdict(fig, statement + " (within validity)", qty, _label(*a),
                               _label(*b), m, se, n, expected, flagged(ens, [a, b])).decide())
            break
    return out


def verdicts(ens: Ensemble) -> list[Verdict]:
    """Every statement of the paper this sweep can test."""
    out: list[Verdict] = []

    paper_pts = ens.points("paper")
    eps_at_01 = sorted({p[2] for p in paper_pts if abs(p[1] - 0.1) < 1e-12})
    lam_at = {e: sorted({p[1] for p in paper_pts if abs(p[2] - e) < 1e-12}) for e in (0.01, 0.05)}

    def trend_(*args):
        out.extend(trend(ens, *args))

    if len(eps_at_01) >= 2:
        lo, hi = ("paper", 0.1, eps_at_01[0]), ("paper", 0.1, eps_at_01[-1])
        alts = [("paper", 0.1, e) for e in eps_at_01[1:-1]]
        trend_("4g", "lower eps0 gives higher saturation at breakthrough", "S_BT", "S_BT",
               lo, hi, +1, alts)
        trend_("4f", "lower eps0 gives a shorter time to breakthrough", "t_BT", "t~_BT",
               lo, hi, -1, alts)
        trend_("4e", "lower eps0 gives a higher drying rate at breakthrough", "e_BT", "e~_BT",
               lo, hi, +1, alts)
    lams = lam_at[0.05]
    if len(lams) >= 2:
        lo, hi = ("paper", lams[0], 0.05), ("paper", lams[-1], 0.05)
        alts = [("paper", lam, 0.05) for lam in lams[1:-1]]
        trend_("5g", "lower lambda gives higher saturation at breakthrough (eps0 0.05)",
               "S_BT", "S_BT", lo, hi, +1, alts)
        trend_("5f", "lower lambda gives a shorter time to breakthrough (eps0 0.05)",
               "t_BT", "t~_BT", lo, hi, -1, alts)
        trend_("5e", "lower lambda gives a higher drying rate at breakthrough (eps0 0.05)",
               "e_BT", "e~_BT", lo, hi, +1, alts)
    if {0.01, 0.1} <= set(np.round(lam_at[0.01], 12)):
        lo, hi = ("paper", 0.01, 0.01), ("paper", 0.1, 0.01)
        trend_("5g", "at eps0 0.01, S_BT has a plateau between lambda 0.01 and 0.1",
               "S_BT", "S_BT", lo, hi, 0)
    if len(eps_at_01) >= 2:
        lo, hi = ("paper", 0.1, eps_at_01[0]), ("paper", 0.1, eps_at_01[-1])
        alts = [("paper", 0.1, e) for e in eps_at_01[1:-1]]
        s_early = 0.8
        trend_("6a", f"lower eps0: the drying rate decreases more gradually (e~ at S = "
               f"{s_early})", lambda r: float(rate_at(r, np.array([s_early]))[0]),
               f"e~(S={s_early})", lo, hi, +1, alts)
    if len(lams) >= 2:
        lo, hi = ("paper", lams[0], 0.05), ("paper", lams[-1], 0.05)
        alts = [("paper", lam, 0.05) for lam in lams[1:-1]]
        s_end = float(S_GRID[-1])
        trend_("6d", f"lower lambda gives a shorter drying time (t~ to S = {s_end:g}, eps0 "
               f"0.05)", lambda r: float(time_at(r, np.array([s_end]))[0]),
               f"t~(S={s_end:g})", lo, hi, -1, alts)
    a, b = ("paper", 0.1, 0.01), ("paper", 0.01, 0.05)
    if ens.get(*a) and ens.get(*b):
        m, se, n = paired(ens.get(*a), ens.get(*b),
                          lambda r: float(np.max(np.abs(r.bt_dx_over_R))))
        out.append(Verdict("7b", "|dx/R| at breakthrough is larger for low eps0 (0.01, "
                           "lambda 0.1) than for low lambda (0.01, eps0 0.05)", "max |dx/R|",
                           _label(*a), _label(*b), m, se, n, +1, flagged(ens, [a, b])).decide())
    return out


def representative(runs: dict[int, Run]) -> Run | None:
    """The realisation whose row-wise liquid profile at breakthrough is closest (L2) to the
    ensemble-mean profile (the paper's choice for Figs. 4a-d and 5a-d)."""
    have = [r for r in runs.values() if r.bt_liquid is not None]
    if not have:
        return None
    profiles = np.array([r.bt_liquid.mean(axis=1) for r in have])
    mean = profiles.mean(axis=0)
    best = int(np.argmin(((profiles - mean) ** 2).sum(axis=1)))
    return have[best]


# --------------------------------------------------------------------- figures
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"font.size": 9, "figure.dpi": 110, "axes.grid": True,
                         "grid.alpha": 0.3})
    return plt


def _finish(fig, path: Path, title: str) -> Path:
    """Title, save and close a figure."""
    import matplotlib.pyplot as plt

    fig.suptitle(title, fontsize=9)
    fig.savefig(path)
    plt.close(fig)
    return path


COLOURS = ["#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000"]


def _errorbar(ax, x, runs_by_x, attr, colour, label):
    xs, ms, ss, hollow = [], [], [], []
    for xv, runs in zip(x, runs_by_x):
        m, s, n = mean_sem([getattr(r, attr) for r in runs.values()])
        if n == 0:
            continue
        xs.append(xv)
        ms.append(m)
        ss.append(s if np.isfinite(s) else 0.0)
        hollow.append(mean_sem([r.flagged_share for r in runs.values()])[0] > FLAGGED_SHARE)
    if not xs:
        return
    ax.errorbar(xs, ms, yerr=ss, color=colour, marker="none", capsize=3, lw=1.2, label=label)
    for xv, m, h in zip(xs, ms, hollow):
        ax.plot([xv], [m], marker="o", ms=6, color=colour, mfc="white" if h else colour)


def _rigid_band(ax, ens, lam, attr):
    runs = ens.get("rigid", lam)
    m, s, n = mean_sem([getattr(r, attr) for r in runs.values()])
    if n:
        ax.axhline(m, color="0.3", ls="--", lw=1, label=f"rigid, $\\lambda$ = {lam:g}")
        if np.isfinite(s):
            ax.axhspan(m - s, m + s, color="0.3", alpha=0.12, lw=0)


QTY = (("S_BT", "saturation at breakthrough $S_{BT}$ (–)"),
       ("t_BT", "time to breakthrough $\\tilde t_{BT} = t_{BT}/t_0$ (–)"),
       ("e_BT", "drying rate at breakthrough $\\tilde e_{BT} = e_{BT}/e_0$ (–)"))


def fig4(ens: Ensemble, path: Path) -> Path | None:
    plt = _plt()
    pts = [p for p in ens.points("paper") if abs(p[1] - 0.1) < 1e-12]
    if not pts:
        return None
    eps = [p[2] for p in pts]
    fig, axes = plt.subplots(1, 3, figsize=(10.5, 3.2), constrained_layout=True)
    for ax, (attr, name) in zip(axes, QTY):
        _rigid_band(ax, ens, 0.1, attr)
        _errorbar(ax, eps, [ens.get("paper", 0.1, e) for e in eps], attr, COLOURS[0],
                  "paper model, $\\lambda$ = 0.1")
        ax.set_xscale("log")
        ax.set_xlabel("pre-compression strain $\\varepsilon_0$ (–)")
        ax.set_ylabel(name, fontsize=8)
    axes[0].legend(fontsize=7, loc="best")
    fig.suptitle(f"Fig. 4e-g: breakthrough against $\\varepsilon_0$ at $\\lambda$ = 0.1, "
                 f"{_lattice(ens)} (mean ± SE over the realisations; hollow: > 5 % flagged "
                 f"events)", fontsize=9)
    fig.savefig(path)
    plt.close(fig)
    return path


def fig5(ens: Ensemble, path: Path) -> Path | None:
    plt = _plt()
    pts = ens.points("paper")
    fig, axes = plt.subplots(1, 3, figsize=(10.5, 3.2), constrained_layout=True)
    drawn = False
    for ax, (attr, name) in zip(axes, QTY):
        rig = ens.points("rigid")
        lam_r = [p[1] for p in rig]
        _errorbar(ax, lam_r, [ens.get("rigid", lam) for lam in lam_r], attr, "0.3", "rigid")
        for c, e in zip(COLOURS, (0.01, 0.05)):
            lams = [p[1] for p in pts if abs(p[2] - e) < 1e-12]
            if len(lams) >= 2:
                drawn = True
                _errorbar(ax, lams, [ens.get("paper", lam, e) for lam in lams], attr, c,
                          f"paper, $\\varepsilon_0$ = {e:g}")
        ax.set_xscale("log")
        ax.set_xlabel("disorder $\\lambda$ (–)")
        ax.set_ylabel(name, fontsize=8)
    if not drawn:
        plt.close(fig)
        return None
    axes[0].legend(fontsize=7, loc="best")
    fig.suptitle(f"Fig. 5e-g: breakthrough against $\\lambda$, {_lattice(ens)} (mean ± SE over "
                 f"the realisations; hollow: > 5 % flagged events)", fontsize=9)
    fig.savefig(path)
    plt.close(fig)
    return path


def _curves(ax_rate, ax_time, groups, title):
    if not any(runs for _, runs in groups):
        for ax in (ax_rate, ax_time):
            ax.text(0.5, 0.5, "no complete runs at these points", ha="center",
                    transform=ax.transAxes)
            ax.set_title(title, fontsize=9)
        return
    for c, (label, runs) in zip(COLOURS, groups):
        if not runs:
            continue
        share = mean_sem([r.flagged_share for r in runs.values()])[0]
        style = "--" if share > FLAGGED_SHARE else "-"
        if share > FLAGGED_SHARE:
            label += f" (flagged: {100 * share:.0f} % of events)"
        rates = np.array([rate_at(r) for r in runs.values()])
        times = np.array([time_at(r) for r in runs.values()])
        n = np.sum(np.isfinite(rates), axis=0)
        ok = n >= 2
        with np.errstate(invalid="ignore"):
            m = np.nanmean(rates, axis=0)
            se = np.nanstd(rates, axis=0, ddof=1) / np.sqrt(n)
            tm = np.nanmean(times, axis=0)
            tse = np.nanstd(times, axis=0, ddof=1) / np.sqrt(n)
        ax_rate.plot(S_GRID[ok], m[ok], color=c, lw=1.2, ls=style, label=label)
        ax_rate.fill_between(S_GRID[ok], (m - se)[ok], (m + se)[ok], color=c, alpha=0.2, lw=0)
        ax_time.plot(tm[ok], S_GRID[ok], color=c, lw=1.2, ls=style, label=label)
        ax_time.fill_betweenx(S_GRID[ok], (tm - tse)[ok], (tm + tse)[ok], color=c, alpha=0.2,
                              lw=0)
    ax_rate.set_xlabel("saturation $S$ (–)")
    ax_rate.set_ylabel("drying rate $\\tilde e = e/e_0$ (–)")
    ax_rate.invert_xaxis()
    ax_rate.set_title(title + ": $\\tilde e(S)$", fontsize=9)
    ax_time.set_xlabel("time $\\tilde t = t/t_0$ (–)")
    ax_time.set_ylabel("saturation $S$ (–)")
    ax_time.set_title(title + ": $S(\\tilde t)$", fontsize=9)
    ax_rate.legend(fontsize=7)


def fig6(ens: Ensemble, path: Path) -> Path | None:
    plt = _plt()
    pts = ens.points("paper")
    eps = [p[2] for p in pts if abs(p[1] - 0.1) < 1e-12]
    lams = [p[1] for p in pts if abs(p[2] - 0.05) < 1e-12]
    if not eps and not lams:
        return None
    fig, axes = plt.subplots(1, 4, figsize=(13, 3.3), constrained_layout=True)
    _curves(axes[0], axes[1], [(f"$\\varepsilon_0$ = {e:g}", ens.get("paper", 0.1, e))
                               for e in eps] + [("rigid", ens.get("rigid", 0.1))],
            "(a-b) $\\lambda$ = 0.1")
    _curves(axes[2], axes[3], [(f"$\\lambda$ = {lam:g}", ens.get("paper", lam, 0.05))
                               for lam in lams], "(c-d) $\\varepsilon_0$ = 0.05")
    return _finish(fig, path, f"Fig. 6: drying curves, {_lattice(ens)}, mean with a ± SE band "
                   "over the realisations (dashed: > 5 % of the events flagged)")


def _pattern(ax, run: Run, title: str):
    from matplotlib.colors import ListedColormap

    ny, nx = run.bt_liquid.shape
    ax.imshow(run.bt_liquid.astype(float), cmap=ListedColormap(["#ffffff", "#2b6cb0"]),
              vmin=0, vmax=1, interpolation="nearest", aspect="equal",
              extent=_extent(run.bt_liquid.shape, nx, ny))
    front = run.bt_front
    if front is not None:   # the bottom edge of each column's deepest connected air pore
        ax.step(np.arange(len(front)) + 0.5, front + 1.0, where="mid", color="#D55E00",
                lw=0.8)
    ax.set_title(title, fontsize=8)
    _map_axes(ax, run)


def _map_axes(ax, run: Run):
    """Axes in pores (ticks at 0, half and the full size) and a scale bar in grain radii
    R on a map of ``run``'s lattice (pore (i, j) drawn at x = i, depth j)."""
    from .figures import scale_bar
    from .render import draw_scale_bar

    nx, ny = run.size[0], run.size[1]
    x0, x1, y1, y0 = ax.images[0].get_extent() if ax.images else (0, nx, ny, 0)
    ax.set_xticks([0, nx // 2, nx])
    ax.set_yticks([0, ny // 2, ny])
    ax.set_xlim(x0, x1)
    ax.set_ylim(y1, y0)
    ax.tick_params(labelsize=7, length=2, pad=1)
    ax.grid(False)
    draw_scale_bar(ax, (0.0, 0.0, nx, ny), *scale_bar(nx, run.spacing_over_R / 2.0, 1.0))


def _extent(shape, nx: int, ny: int) -> tuple[float, float, float, float]:
    """imshow extent in pore units: a pore array (ny, nx) fills [0, nx] x [0, ny], pore
    (i, j) the unit square from (i, j); a particle array (ny + 1, nx + 1) puts particle
    (I, J) at the pore corner (I, J)."""
    if tuple(shape) == (ny + 1, nx + 1):
        return (-0.5, nx + 0.5, ny + 0.5, -0.5)
    return (0.0, float(nx), float(ny), 0.0)


def _math(label: str) -> str:
    """A point's label typeset: "lambda 0.1, eps0 0.01" -> "$\\lambda$ = 0.1, ..."."""
    return label.replace("lambda ", "$\\lambda$ = ").replace("eps0 ", "$\\varepsilon_0$ = ")


def _lattice(ens: Ensemble) -> str:
    """e.g. "100 x 100 pores" (the lattice of the ensemble's runs)."""
    sizes = {r.size[:2] for runs in ens.by_point.values() for r in runs.values()}
    return ", ".join(f"{nx} x {ny} pores" for nx, ny in sorted(sizes))


def fig_patterns(ens: Ensemble, path: Path) -> tuple[Path | None, list[str]]:
    plt = _plt()
    rows = []
    pts = ens.points("paper")
    rows.append(("Fig. 4a-d: lambda 0.1", [("paper", 0.1, p[2]) for p in pts
                                          if abs(p[1] - 0.1) < 1e-12]))
    for e in (0.01, 0.05):
        rows.append((f"Fig. 5a-d: eps0 {e:g}", [("paper", p[1], e) for p in pts
                                               if abs(p[2] - e) < 1e-12]))
    rows.append(("rigid", [("rigid", p[1], math.nan) for p in ens.points("rigid")]))
    rows = [(t, ps) for t, ps in rows if ps]
    if not rows:
        return None, []
    ncol = max(len(ps) for _, ps in rows)
    fig, axes = plt.subplots(len(rows), ncol, figsize=(max(1.9 * ncol, 8.0), 2.1 * len(rows)),
                             constrained_layout=True, squeeze=False)
    chosen = []
    for i, (title, ps) in enumerate(rows):
        for j in range(ncol):
            ax = axes[i][j]
            if j >= len(ps):
                ax.axis("off")
                continue
            rep = representative(ens.get(*ps[j]))
            if rep is None:
                ax.axis("off")
                continue
            label = _label(*ps[j])
            _pattern(ax, rep, f"{_math(label)}\nseed {rep.seed}, $S_{{BT}}$ = {rep.S_BT:.2f}")
            chosen.append(f"{label}: seed {rep.seed}")
        axes[i][0].set_ylabel(_math(title), fontsize=8)
    fig.suptitle(f"Figs. 2, 4a-d, 5a-d: representative patterns at breakthrough, "
                 f"{_lattice(ens)} (liquid blue, air white, drying front orange)\n"
                 f"axes in pores, scale bar in grain radii R", fontsize=9)
    fig.savefig(path)
    plt.close(fig)
    return path, chosen


def fig7(ens: Ensemble, path: Path) -> Path | None:
    plt = _plt()
    cases = [("low $\\varepsilon_0$: " + _math("lambda 0.1, eps0 0.01"), ("paper", 0.1, 0.01)),
             ("low $\\lambda$: " + _math("lambda 0.01, eps0 0.05"), ("paper", 0.01, 0.05))]
    reps = [(t, representative(ens.get(*p))) for t, p in cases]
    reps = [(t, r) for t, r in reps if r is not None and r.bt_dx_over_R is not None]
    if not reps:
        return None
    fig, axes = plt.subplots(len(reps), 3, figsize=(10, 3.2 * len(reps)),
                             constrained_layout=True, squeeze=False)
    for i, (title, r) in enumerate(reps):
        _pattern(axes[i][0], r, f"{title}\n(a) pattern, seed {r.seed}; flagged events "
                                f"{100 * r.flagged_share:.0f} %")
        dx = np.abs(r.bt_dx_over_R)
        nx, ny = r.size[0], r.size[1]
        im = axes[i][1].imshow(dx, cmap="viridis", interpolation="nearest",
                               extent=_extent(dx.shape, nx, ny))
        axes[i][1].set_title(f"(b) $|\\Delta x|/R$ (max {dx.max():.3f})", fontsize=8)
        fig.colorbar(im, ax=axes[i][1], shrink=0.8)
        lim = float(np.max(np.abs(r.bt_dr_over_R))) or 1.0
        im = axes[i][2].imshow(r.bt_dr_over_R, cmap="RdBu_r", vmin=-lim, vmax=lim,
                               interpolation="nearest",
                               extent=_extent(r.bt_dr_over_R.shape, nx, ny))
        axes[i][2].set_title(f"(c) $\\Delta r/R$, vertical throats (max {lim:.3f})", fontsize=8)
        fig.colorbar(im, ax=axes[i][2], shrink=0.8)
        for ax in axes[i][1:]:
            _map_axes(ax, r)
    return _finish(fig, path, f"Fig. 7: deformation at breakthrough, {_lattice(ens)}, "
                   "representative realisations (titles give the share of flagged events)\n"
                   "each panel its own colour scale, dimensionless; axes in pores, scale bar "
                   "in grain radii R")


# ------------------------------------------------------------------------ page
@dataclass
class PaperReport:
    index: Path
    figures: list[Path]
    data_files: list[Path]
    verdicts: list[Verdict]
    notes: list[str]


def point_table(ens: Ensemble) -> list[dict[str, Any]]:
    rows = []
    for key in sorted(ens.by_point):
        runs = ens.by_point[key]
        any_run = next(iter(runs.values()))
        row = {"model": any_run.model, "lambda": any_run.lam,
               "eps0": any_run.eps0 if any_run.model != "rigid" else None, "n": len(runs)}
        for attr in ("S_BT", "t_BT", "e_BT", "large_share", "open_share", "flagged_share"):
            m, s, _ = mean_sem([getattr(r, attr) for r in runs.values()])
            row[attr], row[attr + "_sem"] = m, s
        if any_run.model != "rigid":
            rig = ens.get("rigid", any_run.lam)
            m, s, n = paired(runs, rig, lambda r: r.S_BT)
            row["dS_BT_vs_rigid"], row["dS_BT_vs_rigid_sem"], row["pairs_vs_rigid"] = m, s, n
        rows.append(row)
    return rows


def _f(x, digits=3) -> str:
    return "" if x is None or (isinstance(x, float) and not np.isfinite(x)) else f"{x:.{digits}f}"


def build_paper(sweep_dir: str | Path, out_dir: str | Path, command: str = "",
                sensitivity: list[str | Path] | None = None) -> PaperReport:
    """Read the sweep's files, draw the figures, decide the verdicts, write the page.

    ``sensitivity``: further sweep folders whose runs, pooled with the main sweep's, make
    the section on the paper's open choices (:mod:`validation.sensitivity`)."""
    runs, manifest, notes = read_sweep(sweep_dir)
    pooled = list(runs)
    for folder in sensitivity or []:
        more, _, more_notes = read_sweep(folder)
        pooled += more
        notes += [f"{folder}: {n}" for n in more_notes]
        notes.append(f"--sensitivity {folder}: {len(more)} complete runs"
                     + run_time_text(run_times(more)))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ens = Ensemble(runs)
    f4 = fig4(ens, out / "fig4_eps0.png")
    f5 = fig5(ens, out / "fig5_lambda.png")
    fp, chosen = fig_patterns(ens, out / "fig2_4_5_patterns.png")
    f6 = fig6(ens, out / "fig6_drying_curves.png")
    f7 = fig7(ens, out / "fig7_deformation.png")
    study = None
    if sensitivity:
        from .sensitivity import build_study, to_json

        study = build_study(pooled, out)
        notes += study.notes
    figures = [f for f in (f4, f5, fp, f6, f7, study and study.figure) if f is not None]
    vs = verdicts(ens)
    table = point_table(ens)
    blob = {"sweep": str(sweep_dir), "runs": len(runs), "run_time_s": run_times(runs),
            "verdicts": [v.__dict__ for v in vs],
            "points": table, "representatives": chosen,
            **({} if study is None else
               {"sensitivity": {"sweeps": [str(f) for f in sensitivity], **to_json(study)}}),
            "conventions": {"significance_se": SIGNIFICANCE, "flagged_share": FLAGGED_SHARE,
                            "plateau_margin": PLATEAU_MARGIN}}
    data_path = out / "paper.json"
    atomic_text(data_path, json.dumps(blob, indent=1, default=_json_default) + "\n")
    from netmodel.scene import resolve_scene_text

    base = resolve_scene_text(manifest["base_scene"], "the sweep's base scene")
    conditions = (f"{base['network']['nx']} x {base['network']['ny']} pores, "
                  f"{base['boundary_layer']['rows']} boundary-layer rows, "
                  f"{describe_options(scene_options(base))}, stop at "
                  f"{base['stop']['at']}"
                  + (f" S = {base['stop']['saturation']:g}" if base['stop']['at'] == 'saturation'
                     else "") + f"; {len(runs)} complete runs"
                  + run_time_text(run_times(runs)))
    page = _page(vs, table, figures, conditions, notes, command, chosen, study)
    index = out / "index.html"
    atomic_text(index, page)
    return PaperReport(index, figures, [data_path], vs, notes)


def run_times(runs: list[Run]) -> dict[str, Any]:
    """The runs' own wall clocks (/timing, s): {"total": sum, "runs": how many had one,
    "median": {model: median}}."""
    times: dict[str, list[float]] = {}
    for r in runs:
        if np.isfinite(r.wall_time_s):
            times.setdefault(r.model, []).append(r.wall_time_s)
    return {"total": float(sum(sum(v) for v in times.values())),
            "runs": sum(len(v) for v in times.values()),
            "median": {m: float(np.median(v)) for m, v in sorted(times.items())}}


def _duration(seconds: float) -> str:
    if seconds >= 3600:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 60:.1f} min" if seconds >= 60 else f"{seconds:.1f} s"


def run_time_text(times: dict[str, Any]) -> str:
    """e.g. "; run time 7.9 h summed over the runs (median paper run 97 s, rigid 19 s)";
    "" when no run recorded its time."""
    if not times["runs"]:
        return ""
    medians = ", ".join(f"{model} {_duration(t)}" for model, t in
                        sorted(times["median"].items(), key=lambda kv: kv[0] != "paper"))
    return (f"; run time {_duration(times['total'])} summed over the {times['runs']} runs "
            f"(median per run: {medians})")


def verdict_markdown(verdicts: list[dict[str, Any]]) -> str:
    """The verdicts of a ``paper.json`` as the README's Markdown table (one row each)."""
    lines = ["| Fig. | the paper says | compared | paired difference (pairs) | flagged | verdict |",
             "|---|---|---|---|---|---|"]
    for v in verdicts:
        lines.append(f"| {v['figure']} | {v['statement']} | {v['quantity']}: {v['low']} minus "
                     f"{v['high']} | {v['mean']:+.3f} +- {v['sem']:.3f} ({v['pairs']}) | "
                     f"{100 * v['flagged']:.0f} % | {v['verdict']} |")
    return "\n".join(lines)


def _json_default(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    raise TypeError(type(x))


def _page(vs, table, figures, conditions, notes, command, chosen, study=None) -> str:
    e = html.escape
    css = ("body{font-family:sans-serif;max-width:1250px;margin:2em auto;color:#222}"
           "table{border-collapse:collapse;font-size:13px;margin:0.5em 0}"
           "td,th{border:1px solid #ccc;padding:3px 7px;text-align:left}"
           ".reproduced{background:#e3f4e3}.not{background:#fbe3e3}.outside{background:#fff3cd}"
           "img{max-width:100%;border:1px solid #ddd}.fig{margin:1.5em 0}")
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>netmodel: the paper's "
             f"figures</title><style>{css}</style></head><body>",
             "<h1>Borgman &amp; Holtzman 2020, Figs. 2 and 4-7, reproduced from a netmodel "
             "sweep</h1>", f"<p><b>Conditions:</b> {e(conditions)}.</p>"]
    if command:
        parts.append(f"<p><b>Built by:</b> <code>{e(command)}</code></p>")
    parts.append("<p>Verdicts use paired differences over the same seeds (mean +- standard "
                 f"error): <i>reproduced</i> = the paper's sign at more than {SIGNIFICANCE:g} SE; "
                 f"<i>outside validity</i> = a point involved has more than "
                 f"{100 * FLAGGED_SHARE:.0f} % of its events flagged by the model (a particle "
                 "moved more than 0.5 R, or a contact opened); a plateau is reproduced when "
                 f"the 2-SE interval lies within +-{PLATEAU_MARGIN:g}. The paper gives no "
                 "numbers for these figures, so a verdict is about the sign and significance "
                 "only.</p>")
    for n in notes:
        parts.append(f"<p><b>Note:</b> {e(n)}</p>")
    parts.append("<h2>Verdicts</h2>" + _verdict_table(vs))
    names = {f.name for f in figures}
    for title, fname, figs in (
            ("Fig. 4e-g: confinement eps0 at lambda = 0.1", "fig4_eps0.png", ("4",)),
            ("Fig. 5e-g: disorder lambda at eps0 = 0.01 and 0.05", "fig5_lambda.png", ("5",)),
            ("Figs. 2, 4a-d, 5a-d: representative patterns", "fig2_4_5_patterns.png", ()),
            ("Fig. 6: drying curves", "fig6_drying_curves.png", ("6",)),
            ("Fig. 7: deformation maps", "fig7_deformation.png", ("7",))):
        if fname not in names:
            continue
        parts.append(f"<div class='fig'><h2>{e(title)}</h2><img src='{fname}' alt='{e(title)}'>")
        own = [v for v in vs if v.figure[0] in figs]
        if own:
            parts.append(_verdict_table(own))
        if fname.startswith("fig2"):
            parts.append("<p>The realisation shown per point is the one whose row-wise liquid "
                         "profile at breakthrough is closest to the ensemble mean (the paper's "
                         "choice): " + e("; ".join(chosen)) + ".</p>")
        parts.append("</div>")
    parts.append("<h2>Every point</h2><table><tr><th>model</th><th>lambda</th><th>eps0</th>"
                 "<th>n</th><th>S_BT</th><th>t~_BT</th><th>e~_BT</th><th>dS_BT vs rigid "
                 "(paired)</th><th>events with a particle &gt; 0.5 R</th><th>events with an "
                 "open contact</th></tr>")
    for r in table:
        d = (f"{_f(r.get('dS_BT_vs_rigid'))} +- {_f(r.get('dS_BT_vs_rigid_sem'))} "
             f"({r.get('pairs_vs_rigid')})" if r["model"] != "rigid" else "")
        parts.append(
            f"<tr><td>{e(r['model'])}</td><td>{r['lambda']:g}</td>"
            f"<td>{'' if r['eps0'] is None else format(r['eps0'], 'g')}</td><td>{r['n']}</td>"
            + "".join(f"<td>{_f(r[a])} +- {_f(r[a + '_sem'])}</td>" for a in ("S_BT", "t_BT", "e_BT"))
            + f"<td>{d}</td><td>{100 * r['large_share']:.1f} %</td>"
            f"<td>{100 * r['open_share']:.1f} %</td></tr>")
    parts.append("</table>")
    if study is not None:
        from .sensitivity import section

        parts.append(section(study))
    parts.append("<p>Numbers: <a href='paper.json'>paper.json</a>.</p></body></html>")
    return "\n".join(parts)


def verdict_class(verdict: str) -> str:
    """The page's CSS class of a verdict (green, amber, red)."""
    return ("reproduced" if verdict == "reproduced" else
            "outside" if verdict == "outside validity" else "not")


def _verdict_table(vs) -> str:
    e = html.escape
    rows = ["<table><tr><th>Fig.</th><th>the paper says</th><th>compared</th>"
            "<th>measured</th><th>verdict</th></tr>"]
    for v in vs:
        rows.append(f"<tr class='{verdict_class(v.verdict)}'><td>{e(v.figure)}</td><td>{e(v.statement)}</td>"
                    f"<td>{e(v.quantity)}: {e(v.low)} minus {e(v.high)}</td>"
                    f"<td>{e(v.detail)}</td><td><b>{e(v.verdict)}</b></td></tr>")
    rows.append("</table>")
    return "\n".join(rows)
