"""``python -m validation paper``: a 3-seed 20 x 20 sweep end to end, figures and verdicts
computed from the result files (editing one file moves the verdict's numbers)."""

import json
import subprocess
import sys

import h5py
import numpy as np
import pytest

from val_helpers import run_validation

SWEEP = """
[network]
nx = 20
ny = 20
[boundary_layer]
rows = 20
[stop]
at = "saturation"
saturation = 0.05
[realisations]
seeds = 3
[[grid]]
"mechanics.model" = ["paper"]
"disorder.lambda" = [0.1]
"grains.eps0" = [0.01, 0.2]
[[grid]]
"mechanics.model" = ["paper"]
"disorder.lambda" = [0.01, 0.1, 0.5]
"grains.eps0" = [0.01, 0.05]
[[grid]]
"mechanics.model" = ["rigid"]
"disorder.lambda" = [0.01, 0.1, 0.5]
"""


@pytest.fixture(scope="module")
def paper_report(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("paper")
    (tmp / "s.toml").write_text(SWEEP)
    sweep = tmp / "sweep"
    proc = subprocess.run([sys.executable, "-m", "netmodel", "sweep", str(tmp / "s.toml"),
                           "--out", str(sweep)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    out = tmp / "report"
    proc = run_validation("paper", "--sweep", str(sweep), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    return sweep, out


def _verdicts(out):
    return {v["figure"] + ": " + v["statement"]: v
            for v in json.loads((out / "paper.json").read_text())["verdicts"]}


def _s_bt(path):
    import netmodel

    return netmodel.load(path).breakthrough["saturation"]


def test_every_figure_is_drawn_with_content(paper_report):
    import matplotlib.image as mpimg

    _, out = paper_report
    html = (out / "index.html").read_text()
    for name in ("fig4_eps0.png", "fig5_lambda.png", "fig2_4_5_patterns.png",
                 "fig6_drying_curves.png", "fig7_deformation.png"):
        assert f"src='{name}'" in html
        img = mpimg.imread(out / name)
        assert img.shape[0] > 200 and img.shape[1] > 400
        assert img[..., :3].std() > 0.05  # not a blank canvas
    # every statement the sweep can test has a verdict (it has all the points they need)
    verdicts = _verdicts(out)
    assert {v["figure"] for v in verdicts.values()} == {"4e", "4f", "4g", "5e", "5f", "5g",
                                                         "6a", "6d", "7b"}
    for v in verdicts.values():
        assert v["pairs"] == 3 and v["verdict"] in html


def test_verdict_numbers_are_paired_differences_of_the_files(paper_report):
    sweep, out = paper_report
    runs = sweep / "runs"
    low = [_s_bt(runs / f"disorder.lambda=0.1__grains.eps0=0.01__mechanics.model=paper__seed={s}.h5")
           for s in range(3)]
    high = [_s_bt(runs / f"disorder.lambda=0.1__grains.eps0=0.2__mechanics.model=paper__seed={s}.h5")
            for s in range(3)]
    d = np.subtract(low, high)
    v = _verdicts(out)["4g: lower eps0 gives higher saturation at breakthrough"]
    assert v["mean"] == pytest.approx(d.mean(), rel=1e-12, abs=1e-15)
    assert v["sem"] == pytest.approx(d.std(ddof=1) / np.sqrt(3), rel=1e-12, abs=1e-15)


def test_editing_one_file_changes_the_verdict(paper_report, tmp_path):
    """Raise S_BT of one eps0 = 0.01 run by 0.3: the paired mean moves by 0.3 / 3 and the
    report shows it. (The figures read the same values, so this also checks they are not
    drawn from a cache or the CSV tables.)"""
    import shutil

    sweep, out = paper_report
    copy = tmp_path / "sweep"
    shutil.copytree(sweep, copy)
    target = copy / "runs" / "disorder.lambda=0.1__grains.eps0=0.01__mechanics.model=paper__seed=1.h5"
    with h5py.File(target, "a") as h5:
        h5["breakthrough"].attrs["saturation"] = h5["breakthrough"].attrs["saturation"] + 0.3
    report = tmp_path / "report"
    proc = run_validation("paper", "--sweep", str(copy), "--out", str(report))
    assert proc.returncode == 0, proc.stderr
    key = "4g: lower eps0 gives higher saturation at breakthrough"
    before, after = _verdicts(out)[key], _verdicts(report)[key]
    assert after["mean"] == pytest.approx(before["mean"] + 0.1, rel=1e-9, abs=0)
    assert f"{after['mean']:+.3f}" in (report / "index.html").read_text()


def test_not_a_sweep_folder_is_one_error(tmp_path):
    proc = run_validation("paper", "--sweep", str(tmp_path), "--out", str(tmp_path / "r"))
    assert proc.returncode == 2
    assert proc.stderr.startswith("error: ") and "not a netmodel sweep folder" in proc.stderr


@pytest.mark.parametrize("mean, sem, expected, flagged, verdict", [
    (0.10, 0.04, +1, 0.0, "reproduced"),            # 2.5 SE with the paper's sign
    (0.07, 0.04, +1, 0.0, "not reproduced"),        # 1.75 SE: not significant
    (-0.10, 0.04, +1, 0.0, "not reproduced (opposite)"),
    (-0.10, 0.04, -1, 0.0, "reproduced"),
    (0.10, 0.04, +1, 0.06, "outside validity"),     # > 5 % flagged events
    (0.10, 0.04, +1, 0.05, "reproduced"),           # exactly 5 %: still inside
    (0.01, 0.015, 0, 0.0, "reproduced"),            # plateau: |0.01| + 2 * 0.015 < 0.05
    (0.01, 0.025, 0, 0.0, "not reproduced"),        # 0.06 > 0.05
])
def test_verdict_rules(mean, sem, expected, flagged, verdict):
    from validation.paper import Verdict

    v = Verdict("4g", "s", "S_BT", "a", "b", mean, sem, 10, expected, flagged).decide()
    assert v.verdict == verdict


@pytest.mark.parametrize("report", ["paper", "paper_50"])
def test_published_paper_report_matches_its_published_summary(report):
    """reports/paper (100 x 100) and reports/paper_50: every breakthrough verdict's paired
    mean and SE follow from the per-run rows of the summary.csv published beside it (the
    page and its data agree)."""
    import csv
    from pathlib import Path

    folder = Path(__file__).resolve().parents[2] / "reports" / report
    blob = json.loads((folder / "paper.json").read_text())
    with open(folder / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    # the published sweeps are complete: 380 runs (sweeps/paper*.toml), none missing
    assert len(rows) == 380 and all(r["complete"] == "true" for r in rows)
    assert blob["runs"] == 380

    def label(r):
        if r["mechanics.model"] == "rigid":
            return f"rigid, lambda {float(r['disorder.lambda']):g}"
        return f"lambda {float(r['disorder.lambda']):g}, eps0 {float(r['grains.eps0']):g}"

    values = {}
    for r in rows:
        values.setdefault(label(r), {})[int(r["seed"])] = r
    html = (folder / "index.html").read_text()
    checked = 0
    for v in blob["verdicts"]:
        column = {"S_BT": "S_BT", "t~_BT": "t_BT", "e~_BT": "e_BT"}.get(v["quantity"])
        if column is None:
            continue
        a, b = values[v["low"]], values[v["high"]]
        d = np.array([float(a[s][column]) - float(b[s][column]) for s in sorted(set(a) & set(b))])
        assert v["pairs"] == d.size == 20
        assert v["mean"] == pytest.approx(d.mean(), rel=1e-12, abs=0)
        assert v["sem"] == pytest.approx(d.std(ddof=1) / np.sqrt(d.size), rel=1e-12, abs=0)
        assert v["detail"] in html and v["verdict"] in html
        checked += 1
    assert checked >= 9


def test_run_time_is_the_sum_of_the_runs_own_clocks(paper_report):
    # the page's run time is read from the result files (/timing wall_time_s), not timed
    sweep, out = paper_report
    total, per_model = 0.0, {}
    for path in sorted((sweep / "runs").glob("*.h5")):
        with h5py.File(path, "r") as h5:
            t = float(h5["timing"].attrs["wall_time_s"])
        total += t
        per_model.setdefault("rigid" if "model=rigid" in path.name else "paper", []).append(t)
    blob = json.loads((out / "paper.json").read_text())["run_time_s"]
    assert blob["runs"] == 3 * 10
    assert blob["total"] == pytest.approx(total, rel=1e-12, abs=0)
    for model, times in per_model.items():
        assert blob["median"][model] == pytest.approx(float(np.median(times)), rel=1e-12, abs=0)
    from validation.paper import _duration
    assert f"run time {_duration(total)} summed over the 30 runs" in (out / "index.html").read_text()


def _hand_run(lam, eps0, seed, s_bt, flagged=0.0):
    from validation.paper import Run

    empty = np.zeros(1)
    options = {"grains.pressure_area_factor": 1.0, "mechanics.coupling": "after_event",
               "drying.redistribution": True, "network.pore_volume": 0.0}
    return Run("paper", lam, eps0, seed, s_bt, 1.0, 1.0, flagged, flagged, 0.0, empty, empty,
               empty, None, None, None, None, options, (20, 20, 20))


@pytest.mark.parametrize("flagged_end, expected_span", [
    ("high", ("lambda 0.01, eps0 0.05", "lambda 0.3, eps0 0.05")),   # the high end moves in
    ("low", ("lambda 0.03, eps0 0.05", "lambda 0.5, eps0 0.05")),    # the low end moves in
    ("both", ("lambda 0.03, eps0 0.05", "lambda 0.3, eps0 0.05")),
])
def test_a_trend_on_flagged_ends_is_retried_on_the_widest_valid_span(flagged_end, expected_span):
    # lambda series 0.01 .. 0.5 at eps0 0.05, S_BT falling with lambda in every seed; the
    # flagged point(s) carry 10 % flagged events (> the 5 % rule). The retry must take the
    # widest span whose ends are both valid, and compute its paired difference from the
    # runs of those two points.
    from validation.paper import Ensemble, trend

    lams = [0.01, 0.03, 0.1, 0.3, 0.5]
    bad = {"high": {0.5}, "low": {0.01}, "both": {0.01, 0.5}}[flagged_end]
    runs = [_hand_run(lam, 0.05, s, 0.9 - lam + 0.01 * s, 0.1 if lam in bad else 0.0)
            for lam in lams for s in range(4)]
    ens = Ensemble(runs)
    pts = [("paper", lam, 0.05) for lam in lams]
    out = trend(ens, "5g", "lower lambda gives higher S_BT", "S_BT", "S_BT", pts[0], pts[-1],
                +1, pts[1:-1])
    assert [v.verdict for v in out] == ["outside validity", "reproduced"]
    retry = out[1]
    assert (retry.low, retry.high) == expected_span
    lo, hi = (float(x.split(",")[0].split()[1]) for x in expected_span)
    assert retry.mean == pytest.approx(hi - lo, rel=1e-12, abs=0) and retry.pairs == 4
    # a plateau statement (expected 0) is never retried: its span is the paper's
    assert len(trend(ens, "5g", "plateau", "S_BT", "S_BT", pts[0], pts[-1], 0, pts[1:-1])) == 1


@pytest.mark.parametrize("report", ["paper", "paper_50", "paper_tolerance"])
def test_readme_verdict_tables_are_the_published_ones(report):
    # README "Reproducing the paper" prints each published report's verdicts; they must be
    # the report's paper.json as validation.paper.verdict_markdown renders it, row for row
    from pathlib import Path
    from validation.paper import verdict_markdown

    root = Path(__file__).resolve().parents[2]
    blob = json.loads((root / "reports" / report / "paper.json").read_text())
    assert verdict_markdown(blob["verdicts"]) in (root / "README.md").read_text()


def test_readme_sensitivity_table_is_the_published_one():
    # README "Sensitivity to the pressure area at 100 x 100" prints the trend table of
    # reports/paper's sensitivity section as validation.sensitivity.trends_markdown renders it
    from pathlib import Path
    from validation.sensitivity import trends_markdown

    root = Path(__file__).resolve().parents[2]
    blob = json.loads((root / "reports" / "paper" / "paper.json").read_text())
    labels = [v["label"].split(", ")[0] for v in blob["sensitivity"]["variants"]]
    assert labels == ["A_p = R^2", "A_p = 1.5 R^2", "A_p = 2 R^2", "A_p = pi R^2"]
    for v in blob["sensitivity"]["variants"]:       # 20 realisations at every study point
        assert [p["n"] for p in v["points"]] == [20] * 5
    assert trends_markdown(blob["sensitivity"]) in (root / "README.md").read_text()
