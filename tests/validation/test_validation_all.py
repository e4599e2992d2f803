"""``python -m validation all --quick`` end to end: the report, its figures, its data, and
the numerical stability study (every case finishes cleanly; every solver's stated failure
mode is what it reports).

One ``all --quick`` run (module fixture) feeds every test here.
"""

from __future__ import annotations

import html as htmllib
import json
import math
import re
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

from val_helpers import (KNOWN_FAILURES, check_panels, check_png, html_refs,
                         run_validation, yade_available)
from validation.inputs import open_input
from validation.metrics import case_summary
from validation.report import VOLUME_BALANCE_TOL, verdict
from validation.stability import study_cases

QUICK_CASES = [pytest.param(c.name, marks=pytest.mark.xfail(
                   strict=True, reason=KNOWN_FAILURES["quick"][c.name]))
               if c.name in KNOWN_FAILURES["quick"] else c.name
               for c in study_cases(quick=True)]
HAVE_YADE = yade_available()
needs_yade = pytest.mark.skipif(not HAVE_YADE, reason="YADE (Debian package yade) not installed")


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    root = tmp_path_factory.mktemp("validation_all")
    out, work = root / "report", root / "work"
    proc = run_validation("all", "--out", str(out), "--quick", "--work", str(work))
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    return dict(out=out, work=work, proc=proc, manifest=work / "stability" / "stability.json")


@pytest.fixture(scope="module")
def manifest(quick):
    m = open_input(quick["manifest"])
    yield {c.name: c for c in m.cases}
    m.close()


# ----------------------------------------------------------------------- the page
def test_report_builds_and_says_where_it_is(quick):
    index = quick["out"] / "index.html"
    assert index.exists()
    assert f"wrote {index}" in quick["proc"].stdout
    text = index.read_text(encoding="utf-8")
    for section in ("Summary", "Numerical stability study", "Inputs and data files"):
        assert section in text


def test_every_referenced_file_exists(quick):
    out = quick["out"]
    refs, imgs = html_refs(out / "index.html")
    assert refs, "the page references no files"
    missing = [r for r in refs if not (out / r).exists()]
    assert not missing, missing
    # every PNG in the folder is on the page, and every data file is linked
    pngs = {p.name for p in out.glob("*.png")}
    assert pngs == {Path(i["src"]).name for i in imgs}
    for p in (out / "data").rglob("*"):
        if p.is_file() and p.parent == out / "data":
            assert f"data/{p.name}" in refs, p


def test_every_png_is_a_real_figure(quick):
    out = quick["out"]
    _, imgs = html_refs(out / "index.html")
    expected = 3 + (5 if HAVE_YADE else 0)  # patterns, deformation, curves (+ DEM figures)
    assert len(imgs) >= expected
    for img in imgs:
        stats = check_png(out / img["src"])
        # the page states each image's true width
        assert int(img["width"]) == stats["width"], img["src"]
        check_panels(out / img["src"])  # every panel drawn, or greyed with its failure


def test_each_figure_has_a_caption_with_units_or_definitions(quick):
    text = (quick["out"] / "index.html").read_text(encoding="utf-8")
    caps = re.findall(r"<figcaption><b>Figure (\d+)\. ([^<]*)</b> ([^<]+)</figcaption>", text)
    assert len(caps) == len(html_refs(quick["out"] / "index.html")[1])
    for num, title, cap in caps:
        cap, title = htmllib.unescape(cap), htmllib.unescape(title)
        assert cap.strip().endswith("."), num
        # the conditions: the lattice it was computed on
        assert re.search(r"\d+ ?x ?\d+|n x n", cap), (num, cap)
        # units or the dimensionless definition of what is plotted
        assert re.search(r"kPa|\bPa\b|/R\b|pores|t/t0|e/e0|divided by|/ max", cap), (num, cap)
        if title.startswith(("Drying patterns", "Particle displacement", "DEM and netmodel")):
            # a map: its axes and its length scale
            assert "axes in pores" in cap and "scale bar in" in cap, (num, cap)
        if title.startswith("DEM and netmodel"):
            # the DEM state each comparison rests on, with its force residual
            assert re.search(r"YADE lattice \((converged|buckled|unconverged)[^)]*residual "
                             r"[0-9.]+e[+-]\d+\)", cap), (num, cap)


def test_report_rebuilds_from_its_own_data(quick, tmp_path):
    """data/ holds exactly what the page read: rebuilding from it gives the same figures
    (byte-identical PNGs) and the same page apart from the build line and input paths."""
    out = quick["out"]
    data = sorted(str(p) for p in (out / "data").glob("*.h5"))
    args = ["report", "--out", str(tmp_path / "again"), *data]
    if (out / "data" / "stability.json").exists():
        args.append(str(out / "data" / "stability.json"))
    proc = run_validation(*args)
    assert proc.returncode == 0, proc.stderr
    again = tmp_path / "again"
    for png in out.glob("*.png"):
        assert png.read_bytes() == (again / png.name).read_bytes(), png.name

    def body(p):
        t = (p / "index.html").read_text(encoding="utf-8")
        t = re.sub(r"<p><small>Built .*?</small></p>", "", t, flags=re.S)
        t = re.sub(r"<p><small>Report built in .*?</small></p>", "", t)
        return t.split("<h2 id='inputs'>")[0]
    assert body(out) == body(again)


def test_published_size_budget_holds_for_quick(quick):
    total = sum(p.stat().st_size for p in quick["out"].rglob("*") if p.is_file())
    assert total < 5e6, total


# ----------------------------------------------------------------------- stability study
@pytest.mark.parametrize("name", QUICK_CASES)
def test_stability_case_finishes_cleanly(manifest, name):
    """Finished, no NaN/inf in any stored array, volume balance within 1e-10 (the README's
    tested bound: e~ is piecewise constant and S follows from the same rates, so the balance
    holds to rounding), S in [0, 1] and never rising."""
    c = manifest[name]
    assert c.status == "finished", f"{c.status}: {c.error}\nreproduce: {c.command}"
    s = case_summary(c.result)
    assert s["complete"]
    assert s["nonfinite"] == 0, s["nonfinite_where"]
    assert s["volume_balance"] <= VOLUME_BALANCE_TOL, c.command
    assert s["S_min"] >= -1e-12 and s["S_monotone"] and s["t_monotone"], c.command
    assert verdict(c, s)[0] != "FAILED"


@pytest.mark.parametrize("name", sorted(KNOWN_FAILURES["quick"]))
def test_known_failures_still_fail_as_described(manifest, name):
    """A known failure is shown as FAILED in the table (not hidden), with its command."""
    c = manifest[name]
    s = case_summary(c.result) if c.result is not None else None
    v, why = verdict(c, s)
    assert v == "FAILED", why
    assert c.command.startswith("python -m netmodel run")


def _eps_n(c):
    sets = dict(s.split("=", 1) for s in c.sets)
    return int(sets["network.nx"]), int(sets["network.ny"]), float(sets["grains.eps0"])


def test_newton_2d_flags_the_unstable_lattice(manifest):
    """16 x 16 at eps0 = 0.05 is past the stability limit (spec §4: -0.07 already at 12 x 12):
    the pre-stressed eigenvalue (row 0) is negative and every event is flagged unstable. The
    verdict says so; where the DEM ran, its buckling is the more severe verdict."""
    c = manifest["stab_16x16_eps0_0.05_newton_2d"]
    s = case_summary(c.result)
    assert s["min_eig_row0"] < 0
    assert s["unstable_events"] == s["events"] > 0
    v, why = verdict(c, s)
    assert v == ("DEM BUCKLED" if c.dem is not None else "FLAGGED")
    assert "tangent that is not positive definite" in why


def test_verdicts_use_the_dem(manifest, quick):
    """Every case whose DEM reference (its own run, or its parameter point's paper run)
    buckled is DEM BUCKLED or worse, never ok; a converged DEM newton_2d is more than
    NEWTON_DEM_TOL off is never ok; and the page prints the rules."""
    from validation.report import NEWTON_DEM_TOL, VERDICTS, dem_sources
    cases = list(manifest.values())
    sources = dem_sources(cases)
    checked = 0
    for c in cases:
        if c.name not in sources or c.model == "rigid":
            continue
        dem, _ = sources[c.name]
        v, why = verdict(c, case_summary(c.result), sources[c.name])
        a = dem.attrs("dem")
        if a["status"] == "buckled":
            assert VERDICTS.index(v) <= VERDICTS.index("DEM BUCKLED"), (c.name, v, why)
            assert a["buckling_criterion"] in why
            checked += 1
        elif a["status"] == "converged" and c.model == "newton_2d":
            err = dem.attrs("netmodel/newton_2d")["lattice_displacement_max"]
            if err > NEWTON_DEM_TOL:
                assert v != "ok", (c.name, why)
            checked += 1
    if HAVE_YADE:
        assert checked >= 2
    text = (quick["out"] / "index.html").read_text(encoding="utf-8")
    assert "<b>DISAGREES</b>" in text and "<b>DEM BUCKLED</b>" in text


def test_newton_2d_stable_lattice_matches_spec(manifest):
    """8 x 8 at eps0 = 0.05: spec §4 gives +0.016 (two significant digits, so +-0.0005)."""
    s = case_summary(manifest["stab_8x8_eps0_0.05_newton_2d"].result)
    assert abs(s["min_eig_row0"] - 0.016) <= 0.0005


def test_newton_2d_eigenvalue_sign_matches_closed_form_everywhere(manifest):
    """Every newton_2d case's pre-stressed eigenvalue equals dem_check's closed form
    4 sin^2(pi/2n) - rho 4 sin^2(n pi/2(n+1)) (independent of netmodel's code; to 1e-9,
    far above the 3e-14 the two agree to), so its stability flag is right by construction."""
    from dem_check.theory import min_eigenvalue_over_K
    checked = 0
    for c in manifest.values():
        if c.model != "newton_2d" or c.result is None:
            continue
        nx, ny, eps0 = _eps_n(c)
        ref = min_eigenvalue_over_K(nx, ny, eps0)
        s = case_summary(c.result)
        assert math.isclose(s["min_eig_row0"], ref, rel_tol=1e-9, abs_tol=1e-12), c.name
        if ref < 0:
            assert s["unstable_events"] > 0, c.name
        checked += 1
    assert checked >= 10


def test_paper_hands_open_contacts_to_the_exact_solver(manifest):
    """The paper scheme's stated remedy (README: a chain with an open contact is solved
    exactly for that event): every event with open contacts has fallbacks > 0."""
    seen = 0
    for c in manifest.values():
        if c.model != "paper" or c.result is None:
            continue
        oc = np.asarray(c.result.ds("series/open_contacts"))
        fb = np.asarray(c.result.ds("series/mechanics_fallbacks"))
        bad = np.nonzero((oc > 0) & (fb == 0))[0]
        assert bad.size == 0, f"{c.name}: events {bad[:10]} open contacts without fallback"
        seen += int(np.count_nonzero(oc > 0))
    assert seen > 0  # eps0 <= 0.01 cases do open contacts


def test_chain_models_flag_particles_leaving_the_lattice(manifest):
    """The chain solvers have no instability of their own: at E = 1e6 Pa their particles
    move by several R, and netmodel's large-displacement count (/mechanics attrs) is what
    flags it, so the table shows FLAGGED with that reason instead of calling it ok."""
    for name in ("E_1e+06_paper", "E_1e+06_chain_exact"):
        c = manifest[name]
        s = case_summary(c.result)
        assert s["unconverged"] == 0 and s["max_u_over_R"] > 0.5
        assert s["large_displacement_events"] > 0
        v, why = verdict(c, s)
        assert v == "FLAGGED" and "0.5 R" in why


@needs_yade
def test_stability_dem_runs_written(manifest):
    dem = [c for c in manifest.values() if c.dem_command]
    assert dem
    for c in dem:
        assert c.dem_status == "ok", f"{c.name}: {c.dem_error}"
        st = c.dem.attrs("dem")["status"]
        assert st in ("converged", "buckled", "not_converged")
    # the unstable 16 x 16 lattice buckles in YADE too (spec §4)
    assert manifest["stab_16x16_eps0_0.05_newton_2d"].dem.attrs("dem")["status"] == "buckled"
    assert manifest["stab_8x8_eps0_0.05_newton_2d"].dem.attrs("dem")["status"] == "converged"


# ----------------------------------------------------------------------- dem_check data
@needs_yade
def test_dem_error_fields_match_dem_checks_numbers(quick):
    """The per-particle error field the page draws (max ||u - u_DEM|| / max ||u_DEM||) has
    the maximum dem_check stored, and the study's error_vs_time table agrees with the cases
    (1e-12 relative: the same arithmetic on the same stored doubles)."""
    path = quick["work"] / "dem_study.h5"
    with h5py.File(path, "r") as f:
        table = {(c.decode() if isinstance(c, bytes) else c,
                  m.decode() if isinstance(m, bytes) else m,
                  r.decode() if isinstance(r, bytes) else r): (e, t)
                 for c, m, r, e, t in zip(f["error_vs_time/case"][()],
                                          f["error_vs_time/method"][()],
                                          f["error_vs_time/reference"][()],
                                          f["error_vs_time/displacement_error_max"][()],
                                          f["error_vs_time/time_s"][()])}
        n = 0
        for name, g in f["cases"].items():
            if g["dem_lattice"].attrs["status"] != "converged":
                continue
            u_dem = g["dem_lattice/displacement"][()]
            scale = np.linalg.norm(u_dem, axis=-1).max()
            for s in ("paper_s1", "newton_2d", "chain_exact"):
                u = g[f"netmodel/{s}/displacement"][()]
                err = np.linalg.norm(u - u_dem, axis=-1).max() / scale
                stored = g[f"netmodel/{s}"].attrs["lattice_displacement_max"]
                assert math.isclose(err, stored, rel_tol=1e-12), (name, s)
                e, t = table[(name, s, "lattice")]
                assert math.isclose(e, stored, rel_tol=1e-12)
                assert math.isclose(t, g[f"netmodel/{s}"].attrs["wall_time_s"], rel_tol=1e-12)
                n += 1
    assert n >= 3


# ----------------------------------------------------------------------- degraded inputs
def test_report_without_dem_inputs_says_what_is_missing(quick, tmp_path):
    runs = sorted(str(p) for p in quick["work"].glob("drying_*.h5"))
    proc = run_validation("report", "--out", str(tmp_path / "r"), *runs)
    assert proc.returncode == 0, proc.stderr
    text = (tmp_path / "r" / "index.html").read_text(encoding="utf-8")
    assert "Not shown: <b>Stability map</b>: no dem_check study input" in text
    assert len(list((tmp_path / "r").glob("*.png"))) == 3


def test_stability_manifest_names_missing_file(quick, tmp_path):
    """A manifest whose finished case lost its result file: one error line, exit 2."""
    work = tmp_path / "w"
    shutil.copytree(quick["work"] / "stability", work)
    data = json.loads((work / "stability.json").read_text())
    victim = data["cases"][0]["result"]
    (work / victim).unlink()
    proc = run_validation("report", "--out", str(tmp_path / "r"), str(work / "stability.json"))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "does not exist" in lines[0]
