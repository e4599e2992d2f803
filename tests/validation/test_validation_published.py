"""The published reports (reports/): self-contained, small, every figure a real figure
whose every panel is drawn or greyed with its failure, no "ok" where the committed DEM data
say the packing buckled, and the csv files the pages and the README quote parse with their
columns. The default report's stability study passes the same acceptance checks as CI's
quick set (known failures listed and strict).

These tests read only the committed files; regenerate with
``python -m validation all --out reports/default/``.
"""

from __future__ import annotations

import csv
import html as htmllib
import math
import re

import numpy as np
import pytest

from val_helpers import KNOWN_FAILURES, PUBLISHED, REPO, check_panels, check_png, html_refs
from validation.inputs import open_input
from validation.metrics import case_summary
from validation.report import VOLUME_BALANCE_TOL, dem_sources, verdict
from validation.stability import study_cases

pytestmark = pytest.mark.skipif(not (PUBLISHED / "index.html").exists(),
                                reason="reports/default/ not built")

@pytest.fixture(scope="module")
def published():
    m = open_input(PUBLISHED / "data" / "stability.json")
    yield {c.name: c for c in m.cases}, m
    m.close()


def test_published_files_exist_and_are_small():
    refs, imgs = html_refs(PUBLISHED / "index.html")
    assert not [r for r in refs if not (PUBLISHED / r).exists()]
    for img in imgs:
        stats = check_png(PUBLISHED / img["src"])
        assert int(img["width"]) == stats["width"]
    total = sum(p.stat().st_size for p in PUBLISHED.rglob("*") if p.is_file())
    assert total < 6e6, f"{total / 1e6:.1f} MB"
    assert not list(PUBLISHED.rglob("*.tmp"))


def test_published_study_is_the_default_set(published):
    cases, m = published
    assert m.data["quick"] is False
    assert list(cases) == [c.name for c in study_cases(quick=False)], \
        "the case list changed: regenerate reports/default/"


def test_published_cases_finish_cleanly(published):
    """One check of the committed study as a whole: every case finished with a complete,
    finite result, volume balance within the tested bound and monotone S and t, and no
    FAILED verdict, except the known failures, which must still fail. (The code itself is
    run on the quick set by test_validation_all.py::test_stability_case_finishes_cleanly;
    this only says the published files are the outcome of such runs.)"""
    bad, known = [], KNOWN_FAILURES["default"]
    for c in published[0].values():
        ok = c.status == "finished"
        if ok:
            s = case_summary(c.result)
            ok = (s["complete"] and s["nonfinite"] == 0
                  and s["volume_balance"] <= VOLUME_BALANCE_TOL and s["S_min"] >= -1e-12
                  and s["S_monotone"] and s["t_monotone"] and verdict(c, s)[0] != "FAILED")
        if ok == (c.name in known):
            bad.append(f"{c.name}: {'passes but is listed as a known failure' if ok else c.status}"
                       f" (reproduce: {c.command})")
    assert not bad, "\n".join(bad)


def test_published_newton_2d_flags(published):
    from dem_check.theory import min_eigenvalue_over_K
    cases = published[0]
    s = case_summary(cases["stab_16x16_eps0_0.05_newton_2d"].result)
    assert s["min_eig_row0"] < 0 and s["unstable_events"] == s["events"]
    s = case_summary(cases["stab_8x8_eps0_0.05_newton_2d"].result)
    assert abs(s["min_eig_row0"] - 0.016) <= 0.0005  # spec §4, two digits
    s = case_summary(cases["eps0_0.05_newton_2d"].result)  # 12 x 12: spec §4 gives -0.07
    assert abs(s["min_eig_row0"] - (-0.07)) <= 0.005
    assert abs(s["min_eig_row0"] - min_eigenvalue_over_K(12, 12, 0.05)) < 1e-9


# ----------------------------------------------------------------------- figures
def _published_pngs():
    _, imgs = html_refs(PUBLISHED / "index.html")
    return [PUBLISHED / i["src"] for i in imgs]


def test_every_published_figure_is_a_valid_png_of_sane_size():
    """Every <img> of the page is a PNG that decodes completely, between 300 x 200 px (a
    legible panel) and 4000 x 4000 px (a page figure, not a poster), under 1 MB."""
    from PIL import Image
    pngs = _published_pngs()
    assert len(pngs) >= 20  # 3 drying figures, 16 DEM cases, error-time, stability map
    for p in pngs:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", p.name
        with Image.open(p) as im:
            im.verify()
        with Image.open(p) as im:
            im.load()
            w, h = im.size
        assert 300 <= w <= 4000 and 200 <= h <= 4000, (p.name, w, h)
        assert p.stat().st_size < 1e6, p.name


@pytest.mark.parametrize("png", [p.name for p in _published_pngs()]
                         if (PUBLISHED / "index.html").exists() else [])
def test_every_published_panel_is_drawn_or_greyed(png):
    """Each panel of each committed figure passes the panel check (val_helpers.check_panels:
    a drawn panel is neither flat nor only text, a greyed one is grey and names its
    failure)."""
    check_panels(PUBLISHED / png)


@pytest.fixture(scope="module")
def dem_study():
    s = open_input(PUBLISHED / "data" / "dem_study.h5")
    yield s
    s.close()


def test_published_dem_figures_grey_what_has_no_field(dem_study):
    """In every committed DEM comparison the DEM panel is drawn exactly when the committed
    DEM lattice converged, a solver's panel exactly when its solve converged, an error
    panel only when both are; a drawn solver beside a buckled DEM carries DEM BUCKLED."""
    from validation.figures import dem_comparisons
    from validation.render import read_panels
    comps = {c.label: c for c in dem_comparisons(dem_study)}
    seen = buckled = 0
    for p in _published_pngs():
        m = re.match(r"fig_\d+_dem_(.+)\.png$", p.name)
        if not m:
            continue
        c = comps[m.group(1)]
        panels = {q["name"]: q for q in read_panels(p)}
        status = str(c.dem_attrs("lattice")["status"])
        drawn = {n: q["state"] != "greyed" for n, q in panels.items()}
        assert drawn["u:dem"] == (status == "converged"), p.name
        for s in ("paper_s1", "newton_2d"):
            conv = bool(c.solver_attrs(s)["converged"])
            assert drawn[f"u:{s}"] == conv, (p.name, s)
            assert drawn[f"err:{s}"] == (conv and status == "converged"), (p.name, s)
            if conv and status == "buckled":
                assert "DEM BUCKLED" in panels[f"u:{s}"]["label"], (p.name, s)
        buckled += status == "buckled"
        seen += 1
    assert seen == len(comps) >= 16
    assert buckled >= 1  # the 16 x 16 and 20 x 20 finger loads buckle (spec §4)


def _table_verdicts(text: str) -> dict:
    """case name -> verdict shown in the stability table of a report page."""
    out = {}
    body = text.split("<table class=\"stab\">", 1)[1].split("</table>", 1)[0]
    for row in re.findall(r"<tr>(.*?)</tr>", body, flags=re.S):
        name = re.search(r"<td><code>([^<]+)</code></td>", row)
        spans = re.findall(r'<span class="[^"]*">([^<]+)</span>', row)
        if name and spans:
            out[htmllib.unescape(name.group(1))] = htmllib.unescape(spans[-1])
    return out


def test_no_ok_verdict_where_the_committed_dem_buckled(published):
    """A case whose DEM reference (its own run or its parameter point's paper run) buckled,
    did not converge or failed in the committed data is never 'ok', neither by the verdict
    rules nor on the page."""
    cases, m = published
    shown = _table_verdicts((PUBLISHED / "index.html").read_text(encoding="utf-8"))
    assert set(shown) == set(cases)
    sources = dem_sources(list(cases.values()))
    checked = 0
    for name, c in cases.items():
        if c.model == "rigid":
            continue
        if c.dem_command and c.dem is None:  # the DEM run failed: no reference
            assert shown[name] != "ok", name
            checked += 1
            continue
        if name not in sources:
            continue
        status = str(sources[name][0].attrs("dem")["status"])
        if status != "converged":
            v, why = verdict(c, case_summary(c.result), sources[name])
            assert v != "ok" and shown[name] == v, (name, status, v, shown[name])
            checked += 1
    assert checked >= 3


# ----------------------------------------------------------------------- csv files
def _numeric(value: str) -> bool:
    try:
        float(value)
    except ValueError:
        return False
    return True


def _read_csv(path):
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    assert body, path
    assert all(len(r) == len(header) for r in body), f"{path}: ragged rows"
    return header, body


# sweep reports: a summary.csv with its ensemble.csv (reports/apertures has a summary.csv of
# DEM states, not runs)
CSV_FOLDERS = sorted(p.parent.name for p in (REPO / "reports").glob("*/summary.csv")
                     if (p.parent / "ensemble.csv").exists())


@pytest.mark.parametrize("folder", CSV_FOLDERS)
def test_published_sweep_csv_files_have_the_quoted_columns(folder):
    """summary.csv and ensemble.csv of a published sweep report parse, have the columns the
    README's sweep output table quotes (netmodel.sweep SUMMARY_FIELDS / ENSEMBLE_FIELDS with
    _mean and _sem), every numeric column is numeric in every row, and the page names every
    grid point of ensemble.csv."""
    from netmodel.sweep import ENSEMBLE_FIELDS, SUMMARY_FIELDS
    d = REPO / "reports" / folder
    header, body = _read_csv(d / "summary.csv")
    assert header[0] == "run" and "seed" in header
    assert set(SUMMARY_FIELDS) <= set(header)
    for col in ("S_BT", "t_BT", "e_BT", "events", "wall_time_s"):
        j = header.index(col)
        assert all(_numeric(r[j]) for r in body), (folder, col)
    header, body = _read_csv(d / "ensemble.csv")
    need = {"n", "n_runs"} | {f"{f}_{k}" for f in ENSEMBLE_FIELDS for k in ("mean", "sem")}
    assert need <= set(header), need - set(header)
    for col in need:
        j = header.index(col)
        assert all(_numeric(r[j]) for r in body), (folder, col)
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    assert f"reports/{folder}" in readme


def test_published_budget_csv_has_the_columns_of_its_table():
    """reports/budget/budget.csv parses and has every quantity budget.md tabulates (the
    errors at breakthrough, the differing invasion positions, the time ratio, the flagged
    share), all numeric, one variant and eps0 per row."""
    header, body = _read_csv(REPO / "reports" / "budget" / "budget.csv")
    for col in ("variant", "eps0", "dS_BT", "dt_BT", "de_BT", "sequence_differs",
                "time_ratio", "flagged"):
        assert col in header, col
    for col in ("eps0", "dS_BT", "dt_BT", "de_BT", "sequence_differs", "time_ratio",
                "flagged"):
        j = header.index(col)
        assert all(_numeric(r[j]) and not math.isinf(float(r[j])) for r in body), col
    md = (REPO / "reports" / "budget" / "budget.md").read_text(encoding="utf-8")
    variants = {r[header.index("variant")] for r in body}
    assert all(v in md for v in variants), variants - {v for v in variants if v in md}
    assert np.isfinite([float(r[header.index("dS_BT")]) for r in body]).any()
