"""The published report (reports/default/): self-contained, small, and its stability study
passes the same acceptance checks as CI's quick set (known failures listed and strict).

These tests read only the committed files; regenerate with
``python -m validation all --out reports/default/``.
"""

from __future__ import annotations

import pytest

from val_helpers import KNOWN_FAILURES, PUBLISHED, check_png, html_refs
from validation.inputs import open_input
from validation.metrics import case_summary
from validation.report import VOLUME_BALANCE_TOL, verdict
from validation.stability import study_cases

pytestmark = pytest.mark.skipif(not (PUBLISHED / "index.html").exists(),
                                reason="reports/default/ not built")

DEFAULT_CASES = [pytest.param(c.name, marks=pytest.mark.xfail(
                     strict=True, reason=KNOWN_FAILURES["default"][c.name]))
                 if c.name in KNOWN_FAILURES["default"] else c.name
                 for c in study_cases(quick=False)]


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


@pytest.mark.parametrize("name", DEFAULT_CASES)
def test_published_case_finishes_cleanly(published, name):
    c = published[0][name]
    assert c.status == "finished", f"{c.status}: {c.error}\nreproduce: {c.command}"
    s = case_summary(c.result)
    assert s["complete"] and s["nonfinite"] == 0
    assert s["volume_balance"] <= VOLUME_BALANCE_TOL, c.command
    assert s["S_min"] >= -1e-12 and s["S_monotone"] and s["t_monotone"], c.command
    assert verdict(c, s)[0] != "FAILED"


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
