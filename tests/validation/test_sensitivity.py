"""The sensitivity section of ``python -m validation paper`` (the paper's open choices).

Unit tests on hand-made runs (paired statistics against rigid computed here from the
numbers put in, the grouping by variant, the validity retry), then one end to end: a
20 x 20 sweep over the pressure area pooled with a default-choice sweep, whose numbers must
be the paired differences of the result files themselves.
"""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from val_helpers import run_validation

DEFAULT = {"grains.pressure_area_factor": 1.0, "mechanics.coupling": "after_event",
           "drying.redistribution": True, "network.pore_volume": 0.0}


def _run(model, lam, eps0, seed, s_bt, t_bt=1.0, e_bt=1.0, flagged=0.0, factor=1.0,
         size=(20, 20, 20)):
    from validation.paper import Run

    empty = np.zeros(1)
    return Run(model, lam, eps0, seed, s_bt, t_bt, e_bt, flagged, flagged, 0.0, empty, empty,
               empty, None, None, None, None,
               {**DEFAULT, "grains.pressure_area_factor": factor}, size)


def _study(runs, tmp_path):
    from validation.sensitivity import build_study

    return build_study(runs, tmp_path)


#: per-seed S_BT gains over rigid put into the synthetic runs, and rigid's own S_BT
GAIN = {0: 0.30, 1: 0.10, 2: 0.20, 3: 0.40}
RIGID = {0: 0.5, 1: 0.4, 2: 0.45, 3: 0.55}


def _ensemble(factor, gain_01, flagged_01=0.0, gain_02=None):
    """Runs of one variant at lambda 0.1 (eps0 0.05, 0.01 and optionally 0.02)."""
    runs = []
    for s in GAIN:
        runs.append(_run("paper", 0.1, 0.05, s, RIGID[s], factor=factor))
        runs.append(_run("paper", 0.1, 0.01, s, RIGID[s] + gain_01 * GAIN[s],
                         flagged=flagged_01, factor=factor))
        if gain_02 is not None:
            runs.append(_run("paper", 0.1, 0.02, s, RIGID[s] + gain_02 * GAIN[s],
                             factor=factor))
    return runs


def test_paired_differences_against_rigid_and_variants(tmp_path):
    rigid = [_run("rigid", 0.1, math.nan, s, RIGID[s]) for s in GAIN]
    study = _study(rigid + _ensemble(1.0, 1.0) + _ensemble(math.pi, 2.0), tmp_path)
    assert [v.label.split(",")[0] for v in study.variants] == ["A_p = R^2", "A_p = pi R^2"]
    g = np.array(list(GAIN.values()))
    for label, scale in zip((v.label for v in study.variants), (1.0, 2.0)):
        row = next(r for r in study.rows[label] if r["eps0"] == 0.01)
        # the deformable run minus the rigid run of the same seed is scale * GAIN[seed]
        assert row["dS_BT"] == pytest.approx(scale * g.mean(), rel=1e-12, abs=0)
        assert row["dS_BT_sem"] == pytest.approx(scale * g.std(ddof=1) / 2.0, rel=1e-12, abs=0)
        assert row["pairs"] == 4
        at_005 = next(r for r in study.rows[label] if r["eps0"] == 0.05)
        assert at_005["dS_BT"] == 0.0  # the same S_BT as rigid, seed by seed
    assert study.figure is not None and study.figure.exists()


def test_trend_outside_validity_is_retried_within_it(tmp_path):
    rigid = [_run("rigid", 0.1, math.nan, s, RIGID[s]) for s in GAIN]
    # eps0 0.01 has 40 % flagged events: the eps0 trend is retried on eps0 0.02
    runs = rigid + _ensemble(2.0, 1.0, flagged_01=0.4, gain_02=0.5)
    study = _study(runs, tmp_path)
    (label,) = study.verdicts
    found = [v for v in study.verdicts[label] if v.figure == "4g"]
    assert [v.verdict for v in found] == ["outside validity", "reproduced"]
    g = np.array(list(GAIN.values()))
    assert found[1].low == "lambda 0.1, eps0 0.02"
    assert found[1].mean == pytest.approx(0.5 * g.mean(), rel=1e-12, abs=0)
    # 0.5 * mean / (0.5 * SE) = 0.25 / 0.0645 = 3.9 SE > 2: reproduced
    assert found[1].mean / found[1].sem > 2.0


def test_duplicates_counted_once_and_lattices_must_match(tmp_path):
    from validation.errors import ValidationError

    rigid = [_run("rigid", 0.1, math.nan, s, RIGID[s]) for s in GAIN]
    runs = rigid + _ensemble(1.0, 1.0)
    twice = runs + [_run("paper", 0.1, 0.01, 0, 0.99)]  # seed 0 again, another value
    study = _study(twice, tmp_path)
    assert any("counted once" in n for n in study.notes)
    row = next(r for r in study.rows[study.variants[0].label] if r["eps0"] == 0.01)
    assert row["dS_BT"] == pytest.approx(np.mean(list(GAIN.values())), rel=1e-12, abs=0)  # first wins
    with pytest.raises(ValidationError, match="different lattices"):
        _study(runs + [_run("paper", 0.1, 0.02, 0, 0.5, size=(30, 30, 30))], tmp_path)


BASE = """
[network]
nx = 20
ny = 20
[boundary_layer]
rows = 20
[stop]
at = "breakthrough"
[realisations]
seeds = 3
"""
MAIN = BASE + """
[[grid]]
"mechanics.model" = ["paper"]
"disorder.lambda" = [0.1]
"grains.eps0" = [0.05, 0.01]
[[grid]]
"mechanics.model" = ["rigid"]
"disorder.lambda" = [0.1]
"""
PI = BASE + """
[[grid]]
"mechanics.model" = ["paper"]
"grains.pressure_area_factor" = [3.141592653589793]
"disorder.lambda" = [0.1]
"grains.eps0" = [0.05, 0.01]
"""


def _sweep(tmp, name, text):
    (tmp / f"{name}.toml").write_text(text)
    proc = subprocess.run([sys.executable, "-m", "netmodel", "sweep", str(tmp / f"{name}.toml"),
                           "--out", str(tmp / name)], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    return tmp / name


def test_sensitivity_section_from_result_files(tmp_path):
    import matplotlib.image as mpimg

    import netmodel

    main, pi = _sweep(tmp_path, "main", MAIN), _sweep(tmp_path, "pi", PI)
    out = tmp_path / "report"
    proc = run_validation("paper", "--sweep", str(main), "--sensitivity", str(pi),
                          "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    html = (out / "index.html").read_text()
    assert "id='sensitivity'" in html and "A_p = pi R^2" in html
    img = mpimg.imread(out / "sensitivity.png")
    assert img[..., :3].std() > 0.05  # not a blank canvas
    blob = json.loads((out / "paper.json").read_text())["sensitivity"]
    (variant,) = [v for v in blob["variants"] if v["label"].startswith("A_p = pi")]
    row = next(p for p in variant["points"] if p["eps0"] == 0.01)

    def s_bt(name):
        return netmodel.load(pi.parent / name).breakthrough["saturation"]

    d = np.array([s_bt(f"pi/runs/disorder.lambda=0.1__grains.eps0=0.01__grains."
                       f"pressure_area_factor=3.141592653589793__mechanics.model=paper__seed={s}.h5")
                  - s_bt(f"main/runs/disorder.lambda=0.1__mechanics.model=rigid__seed={s}.h5")
                  for s in range(3)])
    assert row["dS_BT"] == pytest.approx(d.mean(), rel=1e-12, abs=1e-15)
    assert row["dS_BT_sem"] == pytest.approx(d.std(ddof=1) / np.sqrt(3), rel=1e-12, abs=1e-15)
    # the eps0 trend of each variant is decided (both of its points are present)
    for v in blob["variants"]:
        assert any(t["figure"] == "4g" for t in v["trends"])


def test_conditions_name_the_sweeps_own_choices(tmp_path):
    """The page's conditions come from the sweep's base scene (a sweep with A_p = pi R^2 in
    its base must not be described as A_p = R^2)."""
    text = BASE.replace("[stop]", "[grains]\npressure_area_factor = 3.141592653589793\n[stop]") \
        + '[[grid]]\n"mechanics.model" = ["paper"]\n"grains.eps0" = [0.05]\n'
    text = text.replace("seeds = 3", "seeds = 1")
    sweep = _sweep(tmp_path, "base_pi", text)
    out = tmp_path / "report"
    proc = run_validation("paper", "--sweep", str(sweep), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    html = (out / "index.html").read_text()
    assert "boundary-layer rows, A_p = pi R^2, mechanics after each event" in html
