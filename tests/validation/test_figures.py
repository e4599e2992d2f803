"""The DEM comparison figure on small synthetic cases: every drawn panel shows a field, a
failed or unconverged solve (and a DEM that left the lattice) is a greyed panel naming the
failure, and the panels compared share one colour scale.

The cases are stand-ins with exactly the groups and attributes dem_check writes for a study
case (/cases/<name>/medium, dem_lattice, netmodel/<solver>, input/pressure), 6 x 6 pores.
"""

from __future__ import annotations

import numpy as np
import pytest

from val_helpers import check_panels, panel_pixels
from validation.figures import DemComparison, fig_dem_side_by_side, panel_plan
from validation.render import GREY, read_panels

NX = NY = 6
R = 1e-6


class FakeStudy:
    """The part of an H5Input (kind dem_study) the figure reads."""

    def __init__(self, datasets: dict, attrs: dict):
        self.datasets, self.groups = datasets, attrs

    def has(self, name):
        name = "/" + name.strip("/")
        return name in self.datasets or name in self.groups

    def ds(self, name):
        return self.datasets["/" + name.strip("/")]

    def attrs(self, name="/"):
        return dict(self.groups.get("/" + name.strip("/") if name != "/" else "/", {}))


def _field(scale: float, phase: float = 0.0) -> np.ndarray:
    """A smooth (ny+1, nx+1, 2) displacement field (m) whose largest norm is ~scale."""
    J, I = np.mgrid[0:NY + 1, 0:NX + 1].astype(float)
    ux = np.sin(np.pi * I / NX + phase) * np.sin(np.pi * J / NY)
    uy = 0.5 * np.sin(2 * np.pi * I / NX) * np.sin(np.pi * J / NY + phase)
    return scale * np.stack([ux, uy], axis=-1)


def make_case(dem_status="converged", newton_converged=True, newton_scale=4e-9,
              paper_factor=1.0):
    p = "/cases/c"
    u_dem = _field(5e-9)
    rng = np.random.default_rng(0)
    u_paper = paper_factor * u_dem * (1.0 + 0.2 * rng.standard_normal(u_dem.shape))
    u_newton = u_dem + 1e-19 * rng.standard_normal(u_dem.shape) if newton_converged \
        else _field(newton_scale, phase=1.0)
    pressure = -1e5 * (1.0 + rng.random((NY, NX)))
    ds = {f"{p}/dem_lattice/displacement": u_dem, f"{p}/netmodel/paper_s1/displacement": u_paper,
          f"{p}/netmodel/newton_2d/displacement": u_newton, f"{p}/input/pressure": pressure}
    attrs = {"/": {}, p: {"load": "finger", "origin": "synthetic"},
             f"{p}/medium": dict(nx=NX, ny=NY, R=R, a=R, E=1e8, eps0=0.01),
             f"{p}/dem_lattice": dict(status=dem_status, residual=1e-13 if dem_status ==
                                      "converged" else 0.5, max_disp_over_R=0.005,
                                      buckling_criterion="" if dem_status == "converged"
                                      else "runaway (> 2 R while stepping)",
                                      message="" if dem_status == "converged" else
                                      "lattice: the packing left the lattice"),
             f"{p}/netmodel/paper_s1": dict(converged=True, stable=True, open_contacts=0,
                                            max_displacement_over_R=0.006),
             f"{p}/netmodel/newton_2d": dict(converged=newton_converged,
                                             stable=newton_converged, open_contacts=0,
                                             residual=1e-12 if newton_converged else 1.9,
                                             max_displacement_over_R=float(
                                                 np.linalg.norm(u_newton, axis=-1).max() / R))}
    for s in ("paper_s1", "newton_2d"):
        ds[f"{p}/netmodel/{s}/"] = None
    src = FakeStudy(ds, attrs)
    return DemComparison("c", src, p, {"lattice": f"{p}/dem_lattice"},
                         ["newton_2d", "paper_s1"]), dict(dem=u_dem, paper_s1=u_paper,
                                                          newton_2d=u_newton)


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    d = tmp_path_factory.mktemp("figs")
    out = {}
    for key, kw in (("agree", {}), ("diverged", dict(newton_converged=False, newton_scale=0.2)),
                    ("buckled", dict(dem_status="buckled", newton_converged=False,
                                     newton_scale=0.2))):
        c, u = make_case(**kw)
        r = fig_dem_side_by_side(c, d / f"{key}.png")
        out[key] = (r, {p["name"]: p for p in read_panels(r.path)}, u, c)
    return out


@pytest.mark.parametrize("key", ["agree", "diverged", "buckled"])
def test_every_drawn_panel_shows_a_field(rendered, key):
    """(a) every non-greyed panel of the comparison passes the panel check (not flat, not
    only text), and the figure has the six panels: load, DEM, two solvers, two errors."""
    r, panels, _, _ = rendered[key]
    checked = check_panels(r.path)
    assert set(panels) == {"load", "u:dem", "u:paper_s1", "u:newton_2d", "err:paper_s1",
                           "err:newton_2d"}
    assert len(checked) == 6
    assert panels["load"]["state"] == "field"  # the load is shown next to the comparison


def test_unconverged_solve_is_a_greyed_labelled_panel(rendered):
    """(b) newton_2d did not converge (its state 0.2 m = 2e5 R away, as the published 16 x 16
    case's diverged solve): its panel is greyed with the failure, not drawn as a field; its
    error panel too; the converged paper solve and the DEM are still drawn."""
    r, panels, _, _ = rendered["diverged"]
    p = panels["u:newton_2d"]
    assert p["state"] == "greyed" and "NOT CONVERGED" in p["label"]
    assert panels["err:newton_2d"]["state"] == "greyed"
    assert panels["u:dem"]["state"] == panels["u:paper_s1"]["state"] == "field"
    # the pixels: mostly the grey fill, and no colour of the viridis field
    px = panel_pixels(r.path, p["box"]).reshape(-1, 3).astype(int)
    grey = np.array([int(GREY[i:i + 2], 16) for i in (1, 3, 5)])
    assert np.mean(np.all(px == grey, axis=1)) > 0.6
    assert np.mean(px.max(axis=1) - px.min(axis=1) > 40) == 0.0  # no chromatic pixel
    assert "max |u|/R = 2.05e+05" in p["label"]  # the state it stopped in, stated


def test_buckled_dem_greys_the_dem_and_every_error(rendered):
    """A DEM that left the lattice is not an equilibrium: its panel is greyed with the
    buckling criterion, every error panel is greyed, and the drawn solver's title carries
    the case verdict DEM BUCKLED (validation.report.dem_assessment)."""
    r, panels, _, c = rendered["buckled"]
    assert panels["u:dem"]["state"] == "greyed"
    assert "BUCKLED" in panels["u:dem"]["label"] and "runaway" in panels["u:dem"]["label"]
    assert panels["err:paper_s1"]["state"] == panels["err:newton_2d"]["state"] == "greyed"
    assert panels["u:paper_s1"]["state"] == "field"
    assert "DEM BUCKLED" in panels["u:paper_s1"]["label"]
    plan = panel_plan(c, ["paper_s1", "newton_2d"])
    assert plan["u:paper_s1"].verdict == "DEM BUCKLED"


@pytest.mark.parametrize("key", ["agree", "diverged"])
def test_compared_panels_share_one_colour_scale(rendered, key):
    """(c) the displacement panels drawn (DEM and the converged solvers) have the same
    colour limits, [0, the largest ||u||/R among them] (computed here from the inputs), so
    an unconverged solve (2e5 R) cannot stretch it; the error panels share one log scale
    covering every drawn error."""
    r, panels, u, _ = rendered[key]
    drawn = [n for n in ("u:dem", "u:paper_s1", "u:newton_2d") if panels[n]["state"] == "field"]
    assert len(drawn) >= 2
    lims = {tuple(panels[n]["clim"]) for n in drawn}
    assert len(lims) == 1
    top = max(np.linalg.norm(u[n[2:]], axis=-1).max() / R for n in drawn)
    assert lims.pop() == pytest.approx((0.0, top), rel=1e-12, abs=0)
    errs = [n for n in ("err:paper_s1", "err:newton_2d") if panels[n]["state"] == "field"]
    elims = {tuple(panels[n]["clim"]) for n in errs}
    assert len(elims) == 1
    lo, hi = elims.pop()
    scale = np.linalg.norm(u["dem"], axis=-1).max()
    for n in errs:
        e = np.linalg.norm(u[n[4:]] - u["dem"], axis=-1).max() / scale
        assert lo < e <= hi


def test_a_field_of_one_colour_says_so(tmp_path):
    """A converged solve whose displacement is 1e-9 of the DEM's (a symmetric load can leave
    |dx| at rounding level) is one colour on the shared scale: its panel states "uniform on
    this scale" with the range instead of showing a flat square, and passes the panel check
    (which rejects the flat square)."""
    c, _ = make_case(paper_factor=1e-9)
    r = fig_dem_side_by_side(c, tmp_path / "uniform.png")
    panels = {p["name"]: p for p in check_panels(r.path)}
    assert panels["u:paper_s1"]["state"] == "uniform"
    assert "uniform on this scale" in panels["u:paper_s1"]["label"]
    assert panels["u:dem"]["state"] == "field"
