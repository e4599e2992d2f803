"""The paper's trends under each value of its open choices: a section of ``reports/paper/``.

    python -m validation paper --sweep sweeps/out/paper/ \\
        --sensitivity sweeps/out/sensitivity/ --out reports/paper/

The paper leaves choices open that its trends may hinge on (the pressure area "A_p ~ R^2"
above all, see ``grains.pressure_area_factor``). A *variant* is one set of values of those
choices (:data:`validation.paper.OPTIONS`); the runs of the main sweep and of every
``--sensitivity`` sweep are pooled and grouped by variant. For each variant:

- per (lambda, eps0) point, the paired differences of S_BT, t~_BT and e~_BT against the
  rigid run of the same seed and lambda (rigid runs feel no pressure, so one rigid ensemble
  serves every variant), with the share of events the model flags;
- the paper's seven breakthrough trends that the study's points can test (Figs. 4e-g: eps0
  at lambda 0.1; Figs. 5e-g: lambda at eps0 0.05; the Fig. 5 plateau at eps0 0.01), decided
  with the rules of :mod:`validation.paper` (paired over the same seeds, 2 SE, a trend
  resting on points with more than 5 % flagged events is "outside validity" and retried
  on the nearest point within validity).

Pooled runs must share the lattice (nx, ny, boundary-layer rows); a (variant, point, seed)
present in two sweeps is counted once (the first sweep given wins, and a note says so).
"""

from __future__ import annotations

import html
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from netmodel.sweep import mean_sem

from .errors import ValidationError
from .paper import (COLOURS, FLAGGED_SHARE, Ensemble, Run, Verdict, _f, _plt,
                    describe_options, paired, trend, verdict_class)

#: the study's (lambda, eps0) points: the paper's strong and weak regimes, each trend's two
#: ends and the point between them at lambda 0.1
POINTS = ((0.1, 0.05), (0.1, 0.02), (0.1, 0.01), (0.01, 0.05), (0.01, 0.01))
#: the seven trends: (figure, statement, attribute, quantity, low point, high point,
#: expected sign of low - high (0: a plateau), candidate low points within validity)
TRENDS = (
    ("4g", "lower eps0 gives higher S_BT (lambda 0.1)", "S_BT", "S_BT",
     (0.1, 0.01), (0.1, 0.05), +1, ((0.1, 0.02),)),
    ("4f", "lower eps0 gives a shorter t~_BT (lambda 0.1)", "t_BT", "t~_BT",
     (0.1, 0.01), (0.1, 0.05), -1, ((0.1, 0.02),)),
    ("4e", "lower eps0 gives a higher e~_BT (lambda 0.1)", "e_BT", "e~_BT",
     (0.1, 0.01), (0.1, 0.05), +1, ((0.1, 0.02),)),
    ("5g", "lower lambda gives higher S_BT (eps0 0.05)", "S_BT", "S_BT",
     (0.01, 0.05), (0.1, 0.05), +1, ()),
    ("5f", "lower lambda gives a shorter t~_BT (eps0 0.05)", "t_BT", "t~_BT",
     (0.01, 0.05), (0.1, 0.05), -1, ()),
    ("5e", "lower lambda gives a higher e~_BT (eps0 0.05)", "e_BT", "e~_BT",
     (0.01, 0.05), (0.1, 0.05), +1, ()),
    ("5g", "S_BT has a plateau between lambda 0.01 and 0.1 (eps0 0.01)", "S_BT", "S_BT",
     (0.01, 0.01), (0.1, 0.01), 0, ()),
)
QUANTITIES = (("S_BT", "dS_BT"), ("t_BT", "dt~_BT"), ("e_BT", "de~_BT"))


@dataclass
class Variant:
    """One set of values of the open choices, with its runs and the rigid reference."""

    options: dict[str, Any]
    ensemble: Ensemble  #: this variant's deformable runs plus every rigid run

    @property
    def label(self) -> str:
        return describe_options(self.options)


def _variant_key(options: dict[str, Any]) -> tuple:
    return tuple((k, round(v, 12) if isinstance(v, float) else v)
                 for k, v in sorted(options.items()))


def group(runs: list[Run]) -> tuple[list[Variant], list[str]]:
    """The variants of pooled runs (ordered by their values), and notes on duplicates."""
    notes: list[str] = []
    sizes = {r.size for r in runs}
    if len(sizes) > 1:
        raise ValidationError("the sweeps pooled for the sensitivity study have different "
                              f"lattices (nx, ny, boundary-layer rows): {sorted(sizes)}; "
                              "pool sweeps of one lattice")
    rigid = [r for r in runs if r.model == "rigid"]
    by_variant: dict[tuple, dict[tuple, Run]] = {}
    options: dict[tuple, dict[str, Any]] = {}
    duplicates = 0
    for r in runs:
        if r.model == "rigid":
            continue
        key = _variant_key(r.options)
        options.setdefault(key, r.options)
        seen = by_variant.setdefault(key, {})
        ident = (r.model, round(r.lam, 12), round(r.eps0, 12), r.seed)
        if ident in seen:
            duplicates += 1
            continue
        seen[ident] = r
    if duplicates:
        notes.append(f"{duplicates} runs appear in more than one of the pooled sweeps (same "
                     "choices, point and seed); each is counted once, from the first sweep")
    seen_rigid: dict[tuple, Run] = {}
    for r in rigid:
        seen_rigid.setdefault((round(r.lam, 12), r.seed), r)
    variants = [Variant(options[k], Ensemble(list(v.values()) + list(seen_rigid.values())))
                for k, v in sorted(by_variant.items(), key=lambda kv: _sort_key(kv[0]))]
    return variants, notes


def _sort_key(key: tuple) -> tuple:
    return tuple((k, v if isinstance(v, (int, float)) else str(v)) for k, v in key)


def point_rows(variant: Variant, model: str = "paper") -> list[dict[str, Any]]:
    """Per study point present: n, the paired differences against rigid (mean, SE,
    pairs) and the flagged shares."""
    ens, rows = variant.ensemble, []
    for lam, eps0 in POINTS:
        runs = ens.get(model, lam, eps0)
        if not runs:
            continue
        rig = ens.get("rigid", lam)
        row: dict[str, Any] = {"lambda": lam, "eps0": eps0, "n": len(runs)}
        for attr, name in QUANTITIES:
            m, s, n = paired(runs, rig, lambda r, a=attr: getattr(r, a))
            row[name], row[name + "_sem"], row["pairs"] = m, s, n
        for attr in ("flagged_share", "large_share", "open_share"):
            row[attr] = mean_sem([getattr(r, attr) for r in runs.values()])[0]
        rows.append(row)
    return rows


def trend_verdicts(variant: Variant, model: str = "paper") -> list[Verdict]:
    """The seven trends of :data:`TRENDS` for this variant (with a "within validity" retry
    where a trend rests on flagged points)."""
    out: list[Verdict] = []
    for fig, statement, attr, qty, low, high, expected, alts in TRENDS:
        lo, hi = (model, *low), (model, *high)
        if not (variant.ensemble.get(*lo) and variant.ensemble.get(*hi)):
            continue
        out.extend(trend(variant.ensemble, fig, statement, attr, qty, lo, hi, expected,
                         [(model, *a) for a in alts]))
    return out


@dataclass
class Study:
    variants: list[Variant]
    rows: dict[str, list[dict[str, Any]]]  #: variant label -> point rows
    verdicts: dict[str, list[Verdict]]  #: variant label -> trend verdicts
    notes: list[str]
    figure: Path | None


def build_study(runs: list[Run], out_dir: Path) -> Study:
    variants, notes = group(runs)
    if not variants:
        raise ValidationError("the sensitivity sweeps hold no complete deformable run")
    rows = {v.label: point_rows(v) for v in variants}
    vs = {v.label: trend_verdicts(v) for v in variants}
    figure = _figure(variants, rows, runs[0].size, out_dir / "sensitivity.png")
    return Study(variants, rows, vs, notes, figure)


def short_labels(variants: list[Variant]) -> list[str]:
    """Each variant's label reduced to the choices that differ between the variants."""
    parts = [v.label.split(", ") for v in variants]
    common = set.intersection(*(set(p) for p in parts)) if parts else set()
    return [", ".join(x for x in p if x not in common) or p[0] for p in parts]


def _math(label: str) -> str:
    """A label with its pressure area typeset for matplotlib ("A_p = pi R^2" -> mathtext)."""
    return re.sub(r"A_p = (pi |[0-9.e+-]+ )?R\^2",
                  lambda m: r"$A_p = " + (r"\pi " if m.group(1) == "pi " else m.group(1) or "")
                  + "R^2$", label)


def _figure(variants: list[Variant], rows: dict[str, list[dict]], size: tuple[int, int, int],
            path: Path) -> Path | None:
    """Paired differences against rigid per point, one series per variant; hollow markers
    where more than 5 % of the point's events are flagged."""
    if not any(rows.values()):
        return None
    plt = _plt()
    names = [f"$\\lambda$ = {lam:g}\n$\\varepsilon_0$ = {e:g}" for lam, e in POINTS]
    legend = short_labels(variants)
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.4), constrained_layout=True)
    width = 0.8 / max(len(variants), 1)
    for k, v in enumerate(variants):
        colour = COLOURS[k % len(COLOURS)]
        for ax, (_, name) in zip(axes, QUANTITIES):
            for row in rows[v.label]:
                x = POINTS.index((row["lambda"], row["eps0"])) - 0.4 + (k + 0.5) * width
                m, s = row[name], row[name + "_sem"]
                if not np.isfinite(m):
                    continue
                hollow = row["flagged_share"] > FLAGGED_SHARE
                ax.errorbar([x], [m], yerr=[s if np.isfinite(s) else 0.0], color=colour,
                            capsize=2, lw=1, marker="o", ms=5,
                            mfc="white" if hollow else colour)
        axes[0].plot([], [], "o", color=colour, label=_math(legend[k]))
    symbols = {"dS_BT": r"$\Delta S_{BT}$", "dt~_BT": r"$\Delta \tilde t_{BT}$",
               "de~_BT": r"$\Delta \tilde e_{BT}$"}
    for ax, (_, name) in zip(axes, QUANTITIES):
        ax.axhline(0.0, color="0.3", lw=0.8)
        ax.set_xticks(range(len(POINTS)), names, fontsize=7)
        ax.set_ylabel(symbols[name] + " (–), deformable minus rigid, same seed", fontsize=8)
    axes[0].legend(fontsize=7, loc="best")
    fig.suptitle(f"Sensitivity to the paper's open choices, {size[0]} x {size[1]} pores: paired "
                 "differences against rigid, mean ± SE (hollow: > 5 % of the events flagged; "
                 "$\\tilde t = t/t_0$, $\\tilde e = e/e_0$)",
                 fontsize=9)
    fig.savefig(path)
    plt.close(fig)
    return path


def section(study: Study) -> str:
    """The HTML section: the trend table (variants as columns), then per variant the
    per-point differences against rigid."""
    e = html.escape
    labels = [v.label for v in study.variants]
    parts = ["<h2 id='sensitivity'>Sensitivity to the paper's open choices</h2>",
             "<p>Each column is one set of values of the choices the paper leaves open "
             "(<code>grains.pressure_area_factor</code>, <code>mechanics.coupling</code>, "
             "<code>drying.redistribution</code>, <code>network.pore_volume</code>); runs "
             "are paired by seed with the rigid run at the same lambda. A cell gives the "
             "paired difference low minus high, its standard error and pairs, the largest "
             "flagged share of the two points, and the verdict (rules above).</p>"]
    for n in study.notes:
        parts.append(f"<p><b>Note:</b> {e(n)}</p>")
    parts.append("<table><tr><th>Fig.</th><th>the paper says</th>"
                 + "".join(f"<th>{e(lab)}</th>" for lab in labels) + "</tr>")
    for fig, statement, *_ in TRENDS:
        cells = []
        for lab in labels:
            found = [v for v in study.verdicts[lab] if v.figure == fig
                     and v.statement.startswith(statement)]
            if not found:
                cells.append("<td>not in this sweep</td>")
                continue
            txt = "<br>".join(
                f"{e(v.low)} minus {e(v.high)}: {e(v.detail)}: <b>{e(v.verdict)}</b>"
                for v in found)
            cells.append(f"<td class='{verdict_class(found[-1].verdict)}'>{txt}</td>")
        parts.append(f"<tr><td>{e(fig)}</td><td>{e(statement)}</td>{''.join(cells)}</tr>")
    parts.append("</table>")
    if study.figure is not None:
        parts.append(f"<div class='fig'><img src='{study.figure.name}' "
                     "alt='sensitivity: paired differences against rigid'></div>")
    parts.append("<table><tr><th>choices</th><th>lambda</th><th>eps0</th><th>n</th>"
                 "<th>dS_BT vs rigid</th><th>dt~_BT vs rigid</th><th>de~_BT vs rigid</th>"
                 "<th>events flagged (&gt; 0.5 R or open contact)</th></tr>")
    for lab in labels:
        for row in study.rows[lab]:
            parts.append(
                f"<tr><td>{e(lab)}</td><td>{row['lambda']:g}</td><td>{row['eps0']:g}</td>"
                f"<td>{row['n']}</td>"
                + "".join(f"<td>{_f(row[name])} +- {_f(row[name + '_sem'])} ({row['pairs']})"
                          "</td>" for _, name in QUANTITIES)
                + f"<td>{100 * row['flagged_share']:.1f} %</td></tr>")
    parts.append("</table>")
    return "\n".join(parts)


def to_json(study: Study) -> dict[str, Any]:
    return {"variants": [{"options": v.options, "label": v.label,
                          "points": study.rows[v.label],
                          "trends": [t.__dict__ for t in study.verdicts[v.label]]}
                         for v in study.variants],
            "notes": study.notes,
            "points": [list(p) for p in POINTS]}



def trends_markdown(sensitivity: dict[str, Any]) -> str:
    """The trend table of a ``paper.json`` sensitivity section as Markdown: one row per
    trend (a "within validity" retry in its own row), one column per variant; each cell the
    paired difference (mean +- SE), its verdict and, outside validity, the flagged share."""
    variants = sensitivity["variants"]
    heads = [v["label"].split(", ")[0] for v in variants]
    rows: dict[tuple[str, str], dict[int, str]] = {}
    for k, v in enumerate(variants):
        for t in v["trends"]:
            cell = f"{t['mean']:+.3f} +- {t['sem']:.3f}: {t['verdict']}"
            if t["verdict"] == "outside validity":
                cell += f" ({100 * t['flagged']:.0f} %)"
            rows.setdefault((t["figure"], t["statement"]), {})[k] = cell
    lines = ["| Fig. | trend | " + " | ".join(heads) + " |",
             "|---|---|" + "---|" * len(heads)]
    for (fig, statement), cells in rows.items():
        lines.append(f"| {fig} | {statement} | "
                     + " | ".join(cells.get(k, "") for k in range(len(heads))) + " |")
    return "\n".join(lines)
