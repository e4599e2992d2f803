"""The sweep files shipped in ``sweeps/`` load through the sweep checker and hold the
ensembles the README and the reports say they hold (the points are the paper's Figs. 4-6
series and the sensitivity study's five points, as the issues that define them list)."""

import math
from pathlib import Path

import pytest

SWEEPS = Path(__file__).resolve().parents[1] / "sweeps"


def _points(sweep):
    """{(model, lambda, eps0 or None, A_p factor): [seeds]} of a loaded sweep."""
    out = {}
    for run in sweep.runs:
        sc = run.scene
        model = sc["mechanics"]["model"]
        key = (model, sc["disorder"]["lambda"],
               None if model == "rigid" else sc["grains"]["eps0"],
               sc["grains"]["pressure_area_factor"])
        out.setdefault(key, []).append(run.seed)
    return out


@pytest.mark.parametrize("path", sorted(SWEEPS.glob("*.toml")), ids=lambda p: p.name)
def test_every_shipped_sweep_loads(path):
    from netmodel.sweep import load_sweep

    sweep = load_sweep(path)
    assert sweep.runs


def test_paper_sweep_is_the_papers_ensemble_at_100():
    from netmodel.sweep import load_sweep

    sweep = load_sweep(SWEEPS / "paper.toml")
    base = sweep.base
    assert (base["network"]["nx"], base["network"]["ny"], base["boundary_layer"]["rows"]) \
        == (100, 100, 100)
    assert base["stop"]["at"] == "saturation" and base["stop"]["saturation"] == 0.05
    points = _points(sweep)
    eps_01 = {0.005, 0.01, 0.02, 0.05, 0.1, 0.2}
    lams = {0.01, 0.03, 0.1, 0.3, 0.5}
    expected = {("paper", 0.1, e, 1.0) for e in eps_01} \
        | {("paper", lam, e, 1.0) for lam in lams for e in (0.01, 0.05)} \
        | {("rigid", lam, None, 1.0) for lam in lams}
    assert set(points) == expected
    assert all(sorted(s) == list(range(20)) for s in points.values())


def test_sensitivity_sweep_covers_the_study_points():
    from netmodel.sweep import load_sweep
    from validation.sensitivity import POINTS

    sweep = load_sweep(SWEEPS / "sensitivity.toml")
    base = sweep.base
    assert (base["network"]["nx"], base["boundary_layer"]["rows"]) == (100, 100)
    assert base["stop"]["at"] == "breakthrough"
    points = _points(sweep)
    # factor 1 and the rigid references come from sweeps/paper.toml, pooled by the report
    factors = {1.5, 2.0, math.pi}
    assert set(points) == {("paper", lam, e, f) for lam, e in POINTS for f in factors}
    assert all(sorted(s) == list(range(20)) for s in points.values())
    paper = _points(load_sweep(SWEEPS / "paper.toml"))
    for lam, e in POINTS:
        assert ("paper", lam, e, 1.0) in paper and ("rigid", lam, None, 1.0) in paper
