"""Build the HTML report from result files: ``python -m validation report``.

:func:`build_report` opens every input (:mod:`validation.inputs`), renders the figures
(:mod:`validation.figures`), writes ``index.html`` with the PNGs next to it, and copies what
it read into ``data/`` (one small HDF5 extract per input, plus the stability manifest with
its cases), so the folder is self-contained and can be rebuilt from its own ``data/``.
Every number on the page is read from those files; the page only formats them.
"""

from __future__ import annotations

import datetime
import html
import json
import math
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from .errors import InputFileError
from .inputs import STABILITY_FORMAT, H5Input, StabilityManifest, open_input, sha256
from .metrics import LEFT_LATTICE_OVER_R, case_summary

__all__ = ["build_report", "verdict", "dem_assessment", "dem_sources", "VERDICTS",
           "VERDICT_RULES", "NEWTON_DEM_TOL", "VOLUME_BALANCE_TOL", "ReportResult"]

#: :mod:`validation.figures`, imported (with pyvista) only once the inputs are known good,
#: so that a bad input fails fast
F = None


def _load_figures():
    global F
    if F is None:
        from . import figures
        F = figures
    return F

#: volume-balance error a finished case must stay below: the README's tested bound (the
#: balance holds to rounding: e~ is piecewise constant and S is updated from the same rates)
VOLUME_BALANCE_TOL = 1e-10


@dataclass
class ReportResult:
    index: Path
    figures: list
    skipped: list
    data_files: list
    seconds: float
    notes: list = field(default_factory=list)


#: newton_2d solves the lattice DEM's own equations (Hertz law, contact list, loads), so
#: where both converged to one equilibrium they differ only by their residuals over the
#: tangent stiffness: (1e-10 f(h0) + 1e-11 f) / (lambda_min K0) ~ 1e-8 h0 for lambda_min ~
#: 0.01 K0; measured 2e-12 to 2.2e-8 of max |u_DEM| (the largest at E = 1e12 Pa, where
#: max |u| is only 1.4e-6 R). Two equilibria with different sets of open contacts differ by
#: O(1) (1.1 at the 12 x 12, eps0 0.001 case). max |u - u_DEM| / max |u_DEM| above this
#: means "not the same equilibrium", with two decades of margin on either side.
NEWTON_DEM_TOL = 1e-6
#: a converged DEM state is an equilibrium of netmodel's lattice equations when netmodel's
#: force residual there, / f(h0), is below this: 100 x the DEM's own tolerance (1e-12 of the
#: mean contact force, raised to <= 7e-12 at the round-off floor; measured 1.1e-11)
DEM_MODEL_RESIDUAL_TOL = 1e-9
#: two energies (J) are "equal" within this relative difference: the energy of a state
#: converged to 1e-10 f(h0) is known to ~(residual)^2 / K, and its sum of ~500 Hertz terms to
#: ~1e-14 relative; the branches seen differ by 1.8e-4 relative
ENERGY_RTOL = 1e-9

#: verdicts, most severe first; a case shows the most severe one that applies, with the
#: reasons of every rule that fired
VERDICTS = ("FAILED", "DISAGREES", "DEM BUCKLED", "FLAGGED", "NON-UNIQUE", "UNFLAGGED",
            "UNCHECKED", "ok")

#: stability-case model -> the dem_check solver that is that model
_DEM_SOLVER = {"paper": "paper_s1", "chain_exact": "chain_exact", "newton_2d": "newton_2d"}

VERDICT_RULES = (
    ("FAILED", "the case did not finish, stored NaN/inf, its volume balance exceeds "
     f"{VOLUME_BALANCE_TOL:g}, or S leaves [0, 1] / rises."),
    ("DISAGREES", "a converged YADE lattice equilibrium under this case's load (or, for a "
     "case without its own DEM run, under the load of its parameter point's paper run) and "
     "the case's model differ by more than the model can explain: newton_2d (the DEM's own "
     f"equations) by more than max |u - u_DEM| / max |u_DEM| = {NEWTON_DEM_TOL:g} without a "
     "second stable equilibrium to account for it; the chain models (paper, chain_exact) by "
     "more than the first-order bound of their kinematic error, ||u - u_DEM||_2 / ||u_c||_2 > "
     "a_max + ||u - u_c||_2 / ||u_c||_2 (u_c: exact chains; a_max = rho t_max / (d_1 - rho "
     "t_max), the worst amplification of the transverse stiffness they omit, dem_check.theory)."),
    ("DEM BUCKLED", "YADE's packing under that load left the lattice (from the quasi-static "
     "ramp: the full-load equilibrium more than 0.5 R off, a particle running past 2 R, or a "
     "small kick growing; the criterion is named): the frictionless packing has no "
     "equilibrium the lattice model describes, whatever the model computed."),
    ("FLAGGED", "netmodel's own flags: events not converged, a tangent that is not positive "
     "definite, a particle moved more than 0.5 R, or open contacts (outside the "
     "closed-contact lattice the model assumes; there the equilibrium need not be unique)."),
    ("NON-UNIQUE", "newton_2d and a converged DEM differ by more than "
     f"{NEWTON_DEM_TOL:g} although both are stable equilibria of the same equations (the "
     f"DEM state's netmodel residual <= {DEM_MODEL_RESIDUAL_TOL:g} f(h0) and its tangent "
     "positive definite): two branches, whose potential energies (elastic Hertz energy minus "
     "the work of the loads) are reported; or newton_2d's own run found several stable "
     "equilibria at some events (it keeps the lowest-energy one)."),
    ("UNFLAGGED", "particles moved more than 0.5 R and no solver said so."),
    ("UNCHECKED", "a DEM run was asked for but gave no reference (not converged, failed or "
     "timed out)."),
    ("ok", "none of the above."),
)


def _scalar(a: dict, key: str, default=float("nan")):
    v = a.get(key, default)
    if isinstance(v, bytes):
        v = v.decode()
    return v


def dem_assessment(model: str, dem, own: bool) -> list[tuple[str, str]]:
    """(verdict, reason) pairs the DEM file ``dem`` (an H5Input of kind dem_run) gives
    the model ``model``: DEM BUCKLED, UNCHECKED, DISAGREES or NON-UNIQUE (empty if it
    agrees). own: the DEM was run on this case's own load (else: its paper sibling's)."""
    if dem is None or model not in _DEM_SOLVER:
        return []
    where = "" if own else " (on the paper run's load at this parameter point)"
    a = dem.attrs("dem")
    status = str(_scalar(a, "status", "?"))
    if status == "buckled":
        crit = str(_scalar(a, "buckling_criterion", "")) or "max |u| > 0.5 R while stepping"
        return [("DEM BUCKLED", f"YADE's lattice buckled{where}: {crit}, max |u|/R = "
                                f"{float(_scalar(a, 'max_disp_over_R')):.3g}")]
    if status != "converged":
        return [("UNCHECKED", f"YADE's lattice {status}{where}")]
    name = _DEM_SOLVER[model]
    if model != "newton_2d" and own and dem.has("netmodel/stored") and \
            "lattice_kinematic_bound" in dem.attrs("netmodel/stored"):
        name = "stored"
    if not dem.has(f"netmodel/{name}"):
        return [("UNCHECKED", f"the DEM file has no {name} solve")]
    s = dem.attrs(f"netmodel/{name}")
    err = float(_scalar(s, "lattice_displacement_max"))
    if model == "newton_2d":
        if err <= NEWTON_DEM_TOL:
            return []
        e_n, e_d = float(_scalar(s, "energy")), float(_scalar(a, "energy"))
        both = (bool(_scalar(s, "converged", False)) and bool(_scalar(s, "stable", False))
                and float(_scalar(a, "model_residual")) <= DEM_MODEL_RESIDUAL_TOL
                and float(_scalar(a, "model_min_eigenvalue_over_K")) > 0
                and np.isfinite(e_n) and np.isfinite(e_d))
        text = f"newton_2d is {err:.3g} of max |u_DEM| off the converged YADE lattice{where}"
        if not both:
            return [("DISAGREES", text + " and no second stable equilibrium accounts for it")]
        if abs(e_n - e_d) <= ENERGY_RTOL * max(abs(e_n), abs(e_d)):
            rel = "equal energies"
        else:
            rel = "newton_2d's is the lower" if e_n < e_d else "YADE's is the lower"
        other = float(_scalar(s, "other_branch_energy"))
        known = (np.isfinite(other)
                 and abs(other - e_d) <= ENERGY_RTOL * max(abs(other), abs(e_d)))
        return [("NON-UNIQUE", text + f": two stable equilibria of the same equations, "
                 f"energies {e_n:.6e} J (newton_2d) and {e_d:.6e} J (YADE), {rel}"
                 + ("; YADE's is the other branch newton_2d's search found" if known else ""))]
    l2 = float(_scalar(s, "lattice_displacement_l2"))
    bound = float(_scalar(s, "lattice_kinematic_bound"))
    if not (np.isfinite(l2) and np.isfinite(bound)):
        return [("UNCHECKED", f"{name}: no first-order kinematic bound (pre-stressed lattice "
                              f"unstable, or an old DEM file); max error {err:.3g}")]
    if l2 > bound:
        return [("DISAGREES", f"{name} is {l2:.3g} (2-norm, of ||u_c||) off the converged "
                 f"YADE lattice{where}, beyond the first-order kinematic bound {bound:.3g} "
                 f"(max error {err:.3g} of max |u_DEM|)")]
    return []


def dem_sources(cases) -> dict:
    """case name -> (DEM file, own) for every case with a DEM reference: its own DEM run,
    else the DEM run of a case of the same group and description (its parameter point)."""
    by_point = {}
    for c in cases:
        if c.dem is not None:
            by_point.setdefault((c.group, c.description), c.dem)
    out = {}
    for c in cases:
        if c.dem is not None:
            out[c.name] = (c.dem, True)
        elif (c.group, c.description) in by_point:
            out[c.name] = (by_point[(c.group, c.description)], False)
    return out


def verdict(case, s: dict | None, dem_source=None) -> tuple[str, str]:
    """(verdict, reasons) of one stability case; the rules are :data:`VERDICT_RULES`.

    dem_source: (DEM file, own) from :func:`dem_sources`; default: the case's own DEM run,
    if any. The verdict is the most severe of :data:`VERDICTS` that applies; the reasons of
    every rule that fired are joined with "; ".
    """
    if case.status != "finished" or s is None:
        return "FAILED", f"{case.status}: {case.error}"
    why = []
    if not s["complete"]:
        why.append("result not complete")
    if s["nonfinite"]:
        why.append(f"{s['nonfinite']} NaN/inf values in {', '.join(s['nonfinite_where'])}")
    if not (s["volume_balance"] <= VOLUME_BALANCE_TOL):
        why.append(f"volume balance {s['volume_balance']:.2e} > {VOLUME_BALANCE_TOL:g}")
    if s["S_min"] < -1e-12 or not s["S_monotone"] or not s["t_monotone"]:
        why.append(f"S leaves [0, 1] or t~ runs back (min S = {s['S_min']:.3g})")
    if why:
        return "FAILED", "; ".join(why)
    found: list[tuple[str, str]] = []
    if dem_source is None and getattr(case, "dem", None) is not None:
        dem_source = (case.dem, True)
    if dem_source is not None:
        found += dem_assessment(case.model, *dem_source)
    elif getattr(case, "dem_command", "") and case.model in _DEM_SOLVER:
        found.append(("UNCHECKED", f"DEM {case.dem_status or 'not run'}"
                      + (f": {case.dem_error}" if case.dem_error else "")))
    if s["unconverged"]:
        found.append(("FLAGGED", f"{s['unconverged']} events not converged"))
    if s["unstable_events"]:
        found.append(("FLAGGED", f"{s['unstable_events']} events with a tangent that is not "
                                 f"positive definite"))
    if s.get("large_displacement_events"):
        found.append(("FLAGGED", f"{s['large_displacement_events']} events with a particle "
                                 f"moved more than 0.5 R (netmodel's own flag)"))
    if s.get("open_contact_events"):
        found.append(("FLAGGED", f"{s['open_contact_events']} events with open contacts (max "
                                 f"{s['open_contacts_max']:.0f})"))
    if s.get("non_unique_events"):
        found.append(("NON-UNIQUE", f"after {s['non_unique_events']} events newton_2d found "
                                    f"two or more stable equilibria (kept the lowest energy)"))
    if (not any(v == "FLAGGED" for v, _ in found) and np.isfinite(s["max_u_over_R"])
            and s["max_u_over_R"] > LEFT_LATTICE_OVER_R):
        found.append(("UNFLAGGED", f"max |u|/R = {s['max_u_over_R']:.3g} > "
                                   f"{LEFT_LATTICE_OVER_R:g} with no solver flag"))
    if not found:
        return "ok", ""
    worst = min(found, key=lambda f: VERDICTS.index(f[0]))[0]
    order = sorted(found, key=lambda f: VERDICTS.index(f[0]))
    return worst, "; ".join(r for _, r in order)


# ----------------------------------------------------------------------- formatting
def _e(x) -> str:
    return html.escape(str(x), quote=True)


def _num(x, fmt: str = ".3g", dash: str = "–") -> str:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return _e(x)
    if math.isnan(v):
        return dash
    return format(v, fmt)


def _sci(x) -> str:
    return _num(x, ".2e")


def _table(headers: list[str], rows: list[list[str]], cls: str = "") -> str:
    head = "".join(f"<th>{h}</th>" for h in headers)
    body = "\n".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    return f'<table class="{cls}"><thead><tr>{head}</tr></thead><tbody>\n{body}\n</tbody></table>'


# ----------------------------------------------------------------------- sections
def _stability_rows(man: StabilityManifest):
    rows, records = [], []
    sources = dem_sources(man.cases)
    for c in man.cases:
        s = case_summary(c.result) if c.result is not None else None
        v, why = verdict(c, s, sources.get(c.name))
        records.append((c, s, v, why))
        if s is None:
            cells = ["no"] + ["–"] * 6 + [_num(c.wall_time_s, ".2f"), "–", "–"]
        else:
            cells = ["yes" if s["complete"] else "no", str(s["events"]), _num(s["S_BT"], ".3f"),
                     _sci(s["volume_balance"]), _sci(s["residual_max"]),
                     _num(s["open_contacts_max"], ".0f"), str(s["nonfinite"]),
                     _num(s["wall_time_s"], ".2f"), _flags(c.model, s),
                     _num(s["max_u_over_R"], ".3g")]
        vcls = {"FAILED": "bad", "DISAGREES": "bad", "DEM BUCKLED": "bad", "FLAGGED": "warn",
                "NON-UNIQUE": "warn", "UNFLAGGED": "warn2", "UNCHECKED": "warn2"}.get(v, "ok")
        rows.append([f"<code>{_e(c.name)}</code>", _e(c.group), _e(c.model)] + cells
                    + [_dem_cell(c, sources.get(c.name)), f'<span class="{vcls}">{_e(v)}</span>'
                       + (f"<br><small>{_e(why)}</small>" if why else "")])
    return rows, records


def _flags(model: str, s: dict) -> str:
    if model == "rigid":
        return "–"
    if model == "newton_2d":
        return (f"unstable {s['unstable_events']}/{s['events']}, not conv. {s['unconverged']}; "
                f"λ<sub>min</sub>/K row 0 {_num(s['min_eig_row0'], '+.3g')}, min "
                f"{_num(s['min_eig_min'], '+.3g')}")
    if model == "paper":
        return f"fallbacks {s['fallbacks']}, not conv. {s['unconverged']}"
    return f"not conv. {s['unconverged']}"


def _dem_cell(c, source=None) -> str:
    if source is not None and not source[1]:
        a = source[0].attrs("dem")
        return (f"<small>the paper run's ({_e(a.get('status', '?'))})</small>")
    if not c.dem_command:
        return "–"
    if c.dem is None:
        return f'<span class="warn">{_e(c.dem_status or "not run")}</span>' + (
            f"<br><small>{_e(c.dem_error)}</small>" if c.dem_error else "")
    a = c.dem.attrs("dem")
    st = str(a.get("status", "?"))
    crit = str(_scalar(a, "buckling_criterion", ""))
    parts = [f"{_e(st)}{f' ({_e(crit)})' if crit else ''}, max ‖u‖/R "
             f"{_num(a.get('max_disp_over_R'), '.3g')}"]
    snap = c.dem.attrs("/")
    inp = c.dem.attrs("input/pressure") if c.dem.has("input/pressure") else {}
    kind = inp.get("snapshot_kind", "")
    if kind:
        parts.append(f"load: snapshot {int(snap.get('snapshot', -1))} ({_e(kind)}, S = "
                     f"{_num(inp.get('saturation'), '.3f')})")
    if st == "converged":
        for s in ("newton_2d", "paper_s1", "chain_exact"):
            if c.dem.has(f"netmodel/{s}"):
                e = c.dem.attrs(f"netmodel/{s}").get("lattice_displacement_max", np.nan)
                parts.append(f"{s} err {_sci(e)}")
    return "<br>".join(parts)


def _dem_case_rows(comps: list):
    rows = []
    for c in comps:
        med = c.medium()
        st = c.src.attrs(f"{c.prefix}/stability") if c.src.has(f"{c.prefix}/stability") else {}
        cells = [f"<code>{_e(c.label)}</code>", _e(c.origin()), _e(c.load()),
                 f"{int(med['nx'])} x {int(med['ny'])}", _num(med["eps0"], "g"),
                 _num(st.get("min_eigenvalue_over_K"), "+.3g"),
                 " / ".join(str(int(c.solver_attrs(s).get("open_contacts", 0)))
                            if s in c.solvers else "–" for s in ("newton_2d", "chain_exact"))]
        for kind in ("lattice", "chains"):
            a = c.dem_attrs(kind)
            cells.append(f"{_e(a.get('status', '–'))}<br><small>{_num(a.get('total_time_s'), '.1f')}"
                         f" s</small>" if a else "–")
        for s, kind in (("paper_s1", "lattice"), ("chain_exact", "lattice"),
                        ("newton_2d", "lattice"), ("paper_s1", "chains"),
                        ("chain_exact", "chains"), ("stored", "lattice")):
            if s in c.solvers and kind in c.dem:
                cells.append(_sci(c.solver_attrs(s).get(f"{kind}_displacement_max", np.nan)))
            else:
                cells.append("–")
        cells.append(_dem_verdict_cell(c))
        rows.append(cells)
    return rows


def _dem_verdict_cell(c) -> str:
    """The verdict of each solver drawn in the case's figure (figures.panel_plan: the DEM's
    assessment and the solve's own flags), with its reasons."""
    solvers = [s for s in ("paper_s1", "newton_2d") if s in c.solvers]
    if "lattice" not in c.dem or not solvers:
        return "–"
    plan = F.panel_plan(c, solvers)
    out = []
    for s in solvers:
        p = plan[f"u:{s}"]
        v = p.verdict or "ok"
        cls = {"FAILED": "bad", "DISAGREES": "bad", "DEM BUCKLED": "bad", "FLAGGED": "warn",
               "NON-UNIQUE": "warn", "UNCHECKED": "warn2"}.get(v, "ok")
        out.append(f'{_e(s)}: <span class="{cls}">{_e(v)}</span>'
                   + (f"<br><small>{_e(p.reasons)}</small>" if p.reasons and v != "ok" else ""))
    return "<br>".join(out)


def _range_text(values) -> str:
    v = [x for x in values if np.isfinite(x)]
    if not v:
        return "none available"
    return f"{min(v):.2e} to {max(v):.2e} over {len(v)} cases"


def _summary(comps, records, runs) -> str:
    items = []
    conv = [c for c in comps if str(c.dem_attrs("lattice").get("status")) == "converged"]
    if comps:
        def errs(s, kind):
            return [float(c.solver_attrs(s).get(f"{kind}_displacement_max", np.nan))
                    for c in conv if s in c.solvers]
        chains_ok = [c for c in comps if str(c.dem_attrs("chains").get("status")) == "converged"]
        items.append(
            f"DEM cross-check: {len(conv)} of {len(comps)} DEM lattice runs reached equilibrium "
            f"(the others buckled or did not converge; no error is quoted for them). Largest "
            f"displacement error against the YADE lattice, max ‖u − u_DEM‖ / max ‖u_DEM‖: "
            f"newton_2d {_range_text(errs('newton_2d', 'lattice'))}; the paper's decoupled "
            f"chains (paper, one Taylor step) {_range_text(errs('paper_s1', 'lattice'))}; "
            f"exact chains {_range_text(errs('chain_exact', 'lattice'))}.")
        def closed(c):
            return int(c.solver_attrs("chain_exact").get("open_contacts", 0)) == 0
        shut = [c for c in chains_ok if "chain_exact" in c.solvers and closed(c)]
        opened = [c for c in chains_ok if "chain_exact" in c.solvers and not closed(c)]
        floating = [c for c in opened
                    if int(c.dem_attrs("chains").get("undetermined_components", 0)) > 0]
        undetermined = sum(int(c.dem_attrs("chains")["undetermined_components"])
                           for c in floating)

        def chains_err(cases, s):
            return [float(c.solver_attrs(s).get("chains_displacement_max", np.nan))
                    for c in cases if s in c.solvers]
        items.append(
            f"Against YADE's isolated rows and columns (the chains' own kinematics), cases "
            f"where chain_exact keeps every contact closed: chain_exact "
            f"{_range_text(chains_err(shut, 'chain_exact'))}, paper with one Taylor step (its "
            f"linearisation error alone) {_range_text(chains_err(shut, 'paper_s1'))}. Cases "
            f"with open contacts: chain_exact {_range_text(chains_err(opened, 'chain_exact'))}, "
            f"measured on what the chain equations determine: in {len(floating)} of them "
            f"({undetermined} displacement components in all) particles float between two or "
            f"more tied open bonds of their chain, carrying no net load, and any split of the "
            f"gap among those bonds is an equilibrium of equal energy (chain_exact centres "
            f"the segments, YADE leaves them where its dynamics stopped); those components "
            f"are left out of this error (dem_check.compare.field_errors).")
    if records:
        n = len(records)
        by = {}
        for c, s, v, why in records:
            by.setdefault(v, []).append(c.name)
        vb = [s["volume_balance"] for c, s, v, w in records if v != "FAILED"]
        items.append(
            f"Stability study: {n} cases, {n - len(by.get('FAILED', []))} finished with finite "
            f"results, a volume balance within {VOLUME_BALANCE_TOL:g} and S in [0, 1] (largest "
            f"volume-balance error among them {max(vb) if vb else float('nan'):.1e}); "
            f"FAILED: {len(by.get('FAILED', []))}"
            + (f" ({', '.join(by['FAILED'])})" if by.get("FAILED") else "")
            + "; " + "; ".join(f"{v}: {len(by[v])}"
                               + (f" ({', '.join(by[v])})" if v in ("DISAGREES", "DEM BUCKLED",
                                                                   "NON-UNIQUE", "UNFLAGGED")
                                  else "")
                               for v in VERDICTS[1:] if by.get(v))
            + " (verdict rules: see the stability study).")
    if runs:
        bt = [(r.label(), float(r.res.attrs("breakthrough").get("saturation", np.nan)))
              for r in sorted(runs, key=F.RunInfo.sort_key) if r.res.has("breakthrough")]
        items.append("Saturation at breakthrough of the pattern runs: "
                     + "; ".join(f"{lab}: {s:.3f}" for lab, s in bt) + ".")
    return "<ul>" + "".join(f"<li>{_e(x)}</li>" for x in items) + "</ul>" if items else ""


CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,Arial,sans-serif;max-width:1500px;
margin:1.5em auto;padding:0 1em;color:#111;line-height:1.45}
h1{font-size:1.6em}h2{margin-top:2em;border-bottom:1px solid #ccc}
figure{margin:1.5em 0}figure img{max-width:100%;height:auto;border:1px solid #ddd}
figcaption{max-width:1100px;margin-top:.4em}
table{border-collapse:collapse;font-size:.82em;margin:1em 0}
th,td{border:1px solid #ccc;padding:3px 6px;vertical-align:top;text-align:left}
th{background:#f0f0f0;position:sticky;top:0}
code{font-size:.95em}.bad{color:#b00;font-weight:bold}.warn{color:#a60;font-weight:bold}
.warn2{color:#c50;font-weight:bold}.ok{color:#070}.note{background:#fff6e0;padding:.5em 1em;
border-left:4px solid #e69f00}small{color:#444}pre{background:#f6f6f6;padding:.6em;
overflow-x:auto;font-size:.85em}
"""


#: how every page :func:`build_report` writes begins (to recognise one it may replace)
PAGE_START = "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>netmodel " \
             "validation report</title>"


def _is_extract(path: Path) -> bool:
    """An HDF5 extract this module wrote (attribute ``validation_source_sha256``)."""
    try:
        with h5py.File(path, "r") as h5:
            return "validation_source_sha256" in h5.attrs
    except (OSError, ValueError):
        return False


def _is_manifest(path: Path) -> bool:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and data.get("format") == STABILITY_FORMAT


def _foreign_data(data: Path) -> list[str]:
    """What in ``data/`` a report did not write: anything but its HDF5 extracts, the
    stability manifest ``stability.json`` and the ``stability/`` folder of extracts."""
    foreign = []
    for p in sorted(data.iterdir()):
        if p.is_symlink():
            foreign.append(p.name)
        elif p.is_dir() and p.name == "stability":
            foreign += [f"stability/{q.name}" for q in sorted(p.iterdir())
                        if q.is_symlink() or not q.is_file() or q.suffix != ".h5"
                        or not _is_extract(q)]
        elif p.name == "stability.json" and p.is_file():
            if not _is_manifest(p):
                foreign.append(p.name)
        elif not (p.is_file() and p.suffix == ".h5" and _is_extract(p)):
            foreign.append(p.name)
    return foreign


def check_out_folder(out: str | Path) -> None:
    """Refuse (one line) a report folder whose ``index.html`` or ``data/`` this module did
    not write: a build replaces both, and must not delete someone else's files."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputFileError(f"--out {str(out)!r} is a file; give a folder")
    index, data = out / "index.html", out / "data"
    if index.is_symlink() or (index.exists() and not _starts_with(index, PAGE_START)):
        raise InputFileError(f"--out {str(out)!r} holds an index.html that is not a "
                             f"validation report; it is not replaced: choose another --out "
                             f"or move it away")
    if data.is_symlink() or (data.exists() and not data.is_dir()):
        raise InputFileError(f"--out {str(out)!r}: 'data' there is not a folder this report "
                             f"wrote; it is not replaced: choose another --out or move it "
                             f"away")
    if data.is_dir():
        foreign = _foreign_data(data)
        if foreign:
            shown = ", ".join(repr(f) for f in foreign[:3]) + (", ..." if len(foreign) > 3
                                                               else "")
            raise InputFileError(f"--out {str(out)!r}: its data/ folder holds files a "
                                 f"validation report did not write ({shown}); data/ is "
                                 f"rebuilt on every build, so it is not deleted: choose "
                                 f"another --out or move them away")


def _starts_with(path: Path, text: str) -> bool:
    try:
        with open(path, "rb") as fh:
            return fh.read(len(text.encode())) == text.encode()
    except OSError:
        return False


def _clean(out: Path) -> None:
    """Remove what a previous build wrote (only our own files; see
    :func:`check_out_folder`, which refuses a folder holding anything else)."""
    check_out_folder(out)
    for p in out.glob("fig_*.png"):
        p.unlink()
    for name in ("index.html",):
        if (out / name).exists():
            (out / name).unlink()
    if (out / "data").is_dir():
        shutil.rmtree(out / "data")


def _unique(label: str, used: set) -> str:
    base, k = label, 2
    while label in used:
        label = f"{base}_{k}"
        k += 1
    used.add(label)
    return label


def build_report(out: str | Path, inputs: list[str], command: str = "",
                 notes: list[str] | None = None, jobs_info: dict | None = None,
                 log=None) -> ReportResult:
    """Build ``out/index.html`` (+ PNGs, ``data/``) from ``inputs``; see the module docstring.

    notes: lines shown in a box at the top (for instance a job of ``validation all`` that
    could not run); jobs_info: {stage: seconds} of the jobs that produced the inputs.
    Raises :class:`InputFileError` (one line) for a missing, unreadable or unusable input.
    """
    t0 = time.perf_counter()
    say = log or (lambda s: None)
    out = Path(out)
    check_out_folder(out)
    if not inputs:
        raise InputFileError("no input files given")
    opened = []
    try:
        for p in inputs:
            opened.append(open_input(p))
        _load_figures()
        return _build(out, opened, command, list(notes or []), jobs_info or {}, t0, say)
    finally:
        for o in opened:
            o.close()


def _build(out, opened, command, notes, jobs_info, t0, say) -> ReportResult:
    used: set = set()
    runs, mech_only, dem_files, studies, manifests = [], [], [], [], []
    for o in opened:
        if isinstance(o, StabilityManifest):
            manifests.append(o)
            continue
        o.label = _unique(o.label, used)
        if o.kind == "netmodel":
            runs.append(F.run_info(o))
        elif o.kind == "netmodel_mechanics":
            mech_only.append(o)
        elif o.kind == "dem_study":
            studies.append(o)
        elif o.kind == "dem_run":
            dem_files.append(o)
    if len(manifests) > 1:
        raise InputFileError("more than one stability manifest given; pass one")
    out.mkdir(parents=True, exist_ok=True)
    _clean(out)
    (out / "data").mkdir()

    rendered, skipped = [], []

    def add(result):
        (rendered if isinstance(result, F.Rendered) else skipped).append(result)
        say(f"  figure: {result.title}" + ("" if isinstance(result, F.Rendered)
                                           else f" (skipped: {result.reason})"))

    k = [0]

    def png(stem: str) -> Path:
        k[0] += 1
        return out / f"fig_{k[0]:02d}_{stem}.png"

    add(F.fig_patterns(runs, png("patterns")))
    add(F.fig_deformation(runs, png("deformation")))
    add(F.fig_drying_curves(runs, png("drying_curves")))
    comps = []
    for src in studies + dem_files:
        comps += F.dem_comparisons(src)

    def _order(c):
        m = c.medium()
        return (c.origin() != "drying_run", c.load(), int(m["nx"]), -float(m["eps0"]), c.label)
    comps.sort(key=_order)
    dem_figs = []
    for c in comps:
        r = F.fig_dem_side_by_side(c, png(f"dem_{_slug(c.label)}"))
        (dem_figs if isinstance(r, F.Rendered) else skipped).append(r)
    if not comps:
        skipped.append(F.Skipped("DEM and netmodel displacements", "no dem_check input"))
    add(F.fig_error_vs_time(comps, png("error_vs_time")) if comps
        else F.Skipped("Error against run time", "no dem_check input"))
    if studies:
        add(F.fig_stability_map(studies[0], png("stability_map")))
    else:
        add(F.Skipped("Stability map", "no dem_check study input"))

    man = manifests[0] if manifests else None
    stab_rows, records = (_stability_rows(man) if man else ([], []))
    dem_rows = _dem_case_rows(comps)

    # ---- every section that reads a file, before the extracts are written
    summary_html = _summary(comps, records, runs)
    dem_table = _dem_table_html(dem_rows) if dem_rows else ""
    stab_html = _stability_html(man, stab_rows, records) if man is not None else ""

    # ---- data extracts (everything read above, and nothing else)
    data_files = []
    for o in opened:
        if isinstance(o, StabilityManifest):
            continue
        dst = out / "data" / f"{_slug(o.label)}.h5"
        o.write_extract(dst)
        data_files.append((o, dst))
    if man is not None:
        (out / "data" / "stability").mkdir()
        cases = []
        for c, raw in zip(man.cases, man.data["cases"]):
            rec = dict(raw)
            for key, f in (("result", c.result), ("dem_result", c.dem)):
                if f is not None:
                    dst = out / "data" / "stability" / f"{_slug(f.label)}.h5"
                    f.write_extract(dst)
                    rec[key] = f"stability/{dst.name}"
                    data_files.append((f, dst))
            cases.append(rec)
        mdata = dict(man.data, cases=cases)
        (out / "data" / "stability.json").write_text(json.dumps(mdata, indent=1),
                                                    encoding="utf-8")
        data_files.append((man, out / "data" / "stability.json"))

    html_text = _page(out, command, notes, jobs_info, man, rendered, dem_figs, skipped,
                      summary_html, dem_table, stab_html, mech_only, data_files, t0)
    index = out / "index.html"
    index.write_text(html_text, encoding="utf-8")
    return ReportResult(index, rendered + dem_figs, skipped, [p for _, p in data_files],
                        time.perf_counter() - t0, notes)


def _slug(text: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "._-+" else "_" for ch in text)


def _fig_html(num: int, r, out: Path) -> str:
    rel = r.path.relative_to(out).as_posix()
    w = f' width="{r.width}"' if r.width else ""
    return (f'<figure id="fig{num}"><img src="{_e(rel)}" alt="{_e(r.title)}"{w}>'
            f"<figcaption><b>Figure {num}. {_e(r.title)}.</b> {_e(r.caption)}</figcaption>"
            f"</figure>")


def _versions(opened_files) -> str:
    seen = {}
    for f in opened_files:
        if isinstance(f, H5Input):
            a = f.root_attrs
            for k in ("netmodel_version", "dem_check_version", "yade_version"):
                if k in a:
                    v = a[k].decode() if isinstance(a[k], bytes) else str(a[k])
                    seen.setdefault(k, set()).add(v)
    return ", ".join(f"{k.replace('_version', '')} {'/'.join(sorted(v))}"
                     for k, v in sorted(seen.items()))


def _page(out, command, notes, jobs_info, man, rendered, dem_figs, skipped, summary_html,
          dem_table, stab_html, mech_only, data_files, t0) -> str:
    now = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
             f"<title>netmodel validation report</title><style>{CSS}</style></head><body>"]
    parts.append("<h1>netmodel validation report</h1>")
    opened = [f for f, _ in data_files]
    parts.append(
        f"<p>Pore-network drying model (Borgman &amp; Holtzman 2020) coupled to Hertz "
        f"block-spring mechanics, checked against itself (volume balance, extreme inputs) and "
        f"against YADE DEM packings. Every number and figure below is read from the result "
        f"files listed under <a href='#inputs'>Inputs</a>; extracts of exactly what was read "
        f"are in <code>data/</code>, so this folder rebuilds with "
        f"<code>python -m validation report --out DIR data/*.h5"
        f"{' data/stability.json' if man else ''}</code>.</p>")
    parts.append(f"<p><small>Built {now} by <code>{_e(command or 'python -m validation report')}"
                 f"</code>; versions: {_e(_versions(opened))}; {os.cpu_count()} CPUs."
                 + (" Job times: " + ", ".join(f"{_e(k)} {v:.1f} s" for k, v in
                                              jobs_info.items()) if jobs_info else "")
                 + "</small></p>")
    for n in notes:
        parts.append(f"<p class='note'>{_e(n)}</p>")
    parts.append("<h2>Summary</h2>")
    parts.append(summary_html)
    # sections: (id, heading, intro, [figures or html blocks])
    by_title = {r.title: r for r in rendered}
    drying = [by_title[t] for t in ("Drying patterns at breakthrough",
                                    "Particle displacement and aperture change at breakthrough",
                                    "Drying curves") if t in by_title]
    dem_blocks = list(dem_figs) + ([dem_table] if dem_table else [])
    if "Error against run time" in by_title:
        dem_blocks.append(by_title["Error against run time"])
    sections = [
        ("drying", "Drying patterns, deformation and drying curves",
         "The pattern runs of this report: one throat realisation, rigid and deformable "
         "(paper mechanics), dried to the end.", drying),
        ("dem", "DEM cross-check",
         "Each figure: the load (pore pressures), the YADE lattice equilibrium, netmodel's "
         "paper model (decoupled chains, one Taylor step: what the drying runs use) and "
         "newton_2d (full 2-D Hertz equilibrium) on one displacement scale, each with its "
         "per-particle error against YADE on one log scale. A DEM that left the lattice "
         "(buckled) or did not converge, and a solve that did not converge, are greyed panels "
         "naming the failure, never drawn as fields; each drawn solver shows its verdict. "
         "Then every case in one table, and error against run time.", dem_blocks),
        ("lattice", "Stability of the frictionless square lattice", "",
         [by_title["Stability map"]] if "Stability map" in by_title else []),
    ]
    parts.append("<h2>Contents</h2><ol>")
    num, body = 0, []
    for sid, heading, intro, blocks in sections:
        if not blocks:
            continue
        parts.append(f"<li><a href='#{sid}'>{_e(heading)}</a><ul>")
        body.append(f"<h2 id='{sid}'>{_e(heading)}</h2>" + (f"<p>{_e(intro)}</p>" if intro else ""))
        for b in blocks:
            if isinstance(b, str):
                body.append(b)
                continue
            num += 1
            parts.append(f"<li><a href='#fig{num}'>Figure {num}. {_e(b.title)}</a></li>")
            body.append(_fig_html(num, b, out))
        parts.append("</ul></li>")
    if stab_html:
        parts.append("<li><a href='#stability'>Numerical stability study (table)</a></li>")
    parts.append("<li><a href='#inputs'>Inputs and data files</a></li></ol>")
    parts += body
    for s in skipped:
        parts.append(f"<p class='note'>Not shown: <b>{_e(s.title)}</b>: {_e(s.reason)}.</p>")
    parts.append(stab_html)
    parts.append(_inputs_html(out, data_files, mech_only))
    parts.append(f"<p><small>Report built in {time.perf_counter() - t0:.1f} s.</small></p>")
    parts.append("</body></html>")
    return "\n".join(parts)


def _dem_table_html(rows) -> str:
    heads = ["case", "origin", "load", "pores", "ε₀", "λ<sub>min</sub>/K (pre-stressed)",
             "open contacts (newton_2d / chain_exact)", "YADE lattice", "YADE rows/columns", "paper vs lattice", "chain_exact vs lattice",
             "newton_2d vs lattice", "paper vs rows/cols", "chain_exact vs rows/cols",
             "stored (coupled run) vs lattice", "verdict (as in the figure)"]
    return ("<h3>DEM cases</h3><p>Largest displacement error max ‖u − u_DEM‖ / max ‖u_DEM‖ "
            "of each netmodel solver (one solve of the whole load from the pre-stressed "
            "state; 'stored' is the state the coupled drying run stored for that pressure, "
            "after its whole event path; dem_check pairs it only with breakthrough "
            "snapshots) "
            "against the YADE lattice and against YADE's isolated rows and columns; – where "
            "the DEM did not converge. Where contacts are open the equilibrium need not be "
            "unique (a segment between two open contacts floats), so large errors there can "
            "compare two valid equilibria.</p>" + _table(heads, rows))


def _stability_html(man, rows, records) -> str:
    d = man.data
    heads = ["case", "group", "model", "finished", "events", "S<sub>BT</sub>",
             "volume-balance error", "max equilibrium residual", "max open contacts",
             "NaN/inf", "run time (s)", "solver failure flags", "max ‖u‖/R", "DEM (lattice)",
             "verdict"]
    fails = [(c, why) for c, s, v, why in records if v == "FAILED"]
    txt = [f"<h2 id='stability'>Numerical stability study</h2>"
           f"<p>{len(records)} netmodel runs of stiff and extreme scenes "
           f"({'quick set' if d.get('quick') else 'default set'}, netmodel "
           f"{_e(d.get('netmodel_version', '?'))}, {d.get('jobs', '?')} worker processes, "
           f"{_num(d.get('wall_time_s'), '.1f')} s in all, per-case limit "
           f"{_num(d.get('timeout_s'), 'g')} s). Volume-balance error: max over events of "
           f"|1 − S − ∫ẽ dt̃| / (1 − S) from /series; equilibrium residual: max of "
           f"/series/mechanics_residual (force residual / f(h0); for paper its accumulated "
           f"Taylor error); open contacts: max over events of /series/open_contacts; NaN/inf: "
           f"count over every stored array; run time: /timing wall_time_s. Solver failure "
           f"flags: newton_2d events whose tangent has a negative smallest eigenvalue "
           f"(unstable) or that missed the tolerance, paper's hand-overs to the exact chain "
           f"solver (fallbacks: its stated remedy where contacts open), events not converged. "
           f"DEM: <code>python -m dem_check run</code> on the case's result (lattice), with "
           f"each solver's largest displacement error against it.</p>"]
    if fails:
        txt.append("<p class='note'><b>Failed cases</b> (reproduce with the command shown):"
                   "</p><ul>" + "".join(
                       f"<li><code>{_e(c.name)}</code>: {_e(why)}<pre>{_e(c.command)}</pre>"
                       f"</li>" for c, why in fails) + "</ul>")
    caps = [c for c, *_ in records if "ratio" in c.info]
    if caps:
        i = caps[0].info
        txt.append(f"<p>Capillary-dominated case ({_e(caps[0].group)}): ε₀ was chosen by the "
                   f"study so that the capillary force of the mean throat, 2γ/r̄ · R² = "
                   f"{_num(i.get('capillary_force_N'), '.3e')} N, is "
                   f"{_num(i.get('ratio'), 'g')} times the contact pre-load f(h0) = "
                   f"{_num(i.get('preload_N'), '.3e')} N (h0 = {_num(i.get('h0_m'), '.3e')} m; "
                   f"the scene's γ, r̄, R and E).</p>")
    unfl = [(c, why) for c, s, v, why in records if v == "UNFLAGGED"]
    if unfl:
        txt.append("<p class='note'><b>Unflagged</b>: these runs finished cleanly but moved "
                   "particles by more than half a radius, where the lattice model (fixed "
                   "contact list, linearised geometry) no longer describes the packing, and no "
                   "solver reported it:</p><ul>" + "".join(
                       f"<li><code>{_e(c.name)}</code>: {_e(why)}</li>" for c, why in unfl)
                   + "</ul>")
    txt.append("<p><b>Verdicts</b> (a case shows the most severe that applies, with the "
               "reasons of every rule that fired):</p><ul>"
               + "".join(f"<li><b>{_e(v)}</b>: {_e(rule)}</li>" for v, rule in VERDICT_RULES)
               + "</ul>")
    txt.append(_table(heads, rows, "stab"))
    txt.append("<details><summary>Commands of every case</summary><pre>"
               + "\n".join(_e(c.command) for c, *_ in records) + "</pre></details>")
    return "\n".join(txt)


def _inputs_html(out, data_files, mech_only) -> str:
    rows = []
    for f, dst in data_files:
        if isinstance(f, StabilityManifest):
            src, kind, sha = f.path, "stability manifest", sha256(f.path)
        else:
            # an extract names its original; the hash is always the original file's
            src, kind = f.path, f.kind
            sha = str(f.root_attrs.get("validation_source_sha256", "")) or sha256(f.path)
        rel = dst.relative_to(out).as_posix()
        rows.append([f"<code>{_e(src)}</code>", _e(kind), f"<code>{sha[:16]}</code>",
                     _num(os.path.getsize(src) / 1024, ".0f"),
                     f"<a href='{_e(rel)}'>{_e(rel)}</a>", _num(dst.stat().st_size / 1024, ".0f")])
    notes = ""
    if mech_only:
        notes = ("<p>Mechanics-only netmodel results (not used by any figure): "
                 + ", ".join(f"<code>{_e(m.path)}</code>" for m in mech_only) + "</p>")
    return ("<h2 id='inputs'>Inputs and data files</h2><p>Each input, the SHA-256 (first 16 "
            "hex digits) of the original result file (for an extract: of the file it was "
            "extracted from), and the extract of what this report read from it.</p>"
            + _table(["input", "kind", "sha256", "size (KiB)", "extract", "extract (KiB)"],
                     rows) + notes)
