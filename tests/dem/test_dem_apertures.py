"""Eq. 7 against throat apertures measured from DEM particle positions (dem_check.apertures).

The DEM aperture is the largest sphere through the window ring of the actual particle
positions (dem_check.window, tested on its own in test_dem_window.py), not netmodel's
window formula fed with DEM overlaps. References: Taylor's theorem for Eq. 7
(r_geo(h0 + dh) - r_geo(h0) - r_geo'(h0) dh = r_geo''(xi) dh^2 / 2, bracketed by
dem_check.theory.eq7_remainder_bounds) and the rounding floor of the window radius
(dem_check.apertures.rounding_floor, 64 eps a).
"""

import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import assert_error_line

from dem_check import theory, yade_available
from dem_check.apertures import (DemState, compare_state, error_order, read_states,
                                 rounding_floor, taylor_ratios)
from dem_check.runner import INSTALL_HINT
from dem_check.scenes import Medium, synthetic_load

needs_yade = pytest.mark.skipif(not yade_available("double"),
                                reason=f"YADE (double build) not installed; {INSTALL_HINT}")

A = 1e-6  # m
E = 1e8   # Pa
STUDY = Path(__file__).resolve().parents[2] / "reports" / "default" / "data" / "dem_study.h5"
#: Taylor ratios are taken where the remainder exceeds 1e3 x the rounding floor, so
#: rounding moves them by < 1e-3
RATIO_SLACK = 1e-3


def check_taylor(c):
    """Eq. 7 on the DEM overlaps lies in its Taylor bracket against the DEM window, and
    netmodel's exact window formula on the same overlaps is the DEM window (same geometry:
    the images' offset is perpendicular to every in-plane bond, so the window stays a
    rectangle of the centre distance)."""
    up, low = taylor_ratios(c)
    assert up <= 1 + RATIO_SLACK and low >= 1 - RATIO_SLACK, (up, low)
    floor = rounding_floor(c.state.medium.a)
    assert np.max(np.abs(c.predicted["exact_dem"] - c.dr_dem)) <= 2 * floor


def slope_bound(c):
    """|fitted slope - 2| of log err against log dh (error_order's throats): with
    err_k = r''(xi_k) dh_k^2 / 2 the slope is 2 + cov(log r'', log dh) / var(log dh), and by
    Cauchy-Schwarz |cov| / var <= std(log r'') / std(log dh) <= (range(log r'') / 2) /
    std(log dh); the range of r'' over the throats comes from the bracket."""
    m = c.state.medium
    h0 = 2 * A * m.eps0
    dh = np.abs(c.overlap - h0)
    err = c.error("eq7_dem")
    use = (dh >= 1e-2 * dh.max()) & (err > 1e3 * rounding_floor(A))
    c0 = theory.window_radius_second_derivative(h0, A)
    c1 = theory.window_radius_second_derivative(c.overlap[use], A)
    lo, hi = np.minimum(c0, c1).min(), np.maximum(c0, c1).max()
    return 0.5 * np.log(hi / lo) / np.std(np.log(dh[use]))


@pytest.mark.skipif(not STUDY.is_file(), reason="reports/default/ not built")
@pytest.mark.parametrize("case", ["finger_8x8_eps0.05", "random_8x8_eps0.02"])
def test_stored_dem_state(case):
    # A stored, converged 8 x 8 DEM lattice state at full capillary load (stable lattice).
    states, _ = read_states([STUDY])
    state = next((s for s in states if s.name.endswith("/" + case)), None)
    if state is None:
        pytest.skip(f"{case} not in {STUDY}")
    assert state.valid
    c = compare_state(state)
    check_taylor(c)
    # the order within one state: every throat's error ~ dh^2
    assert abs(error_order(c) - 2) <= slope_bound(c)
    # netmodel's 2-D solver (stored, converged to 1e-12 of its residual; test_dem_vs_netmodel
    # puts it within 1e-8 max |u| of the DEM) with the exact window: two particles' error
    # moves an overlap by <= 2e-8 max |u| and r' < 1/2, so dr is within 1e-8 max |u|
    max_u = np.max(np.linalg.norm(state.displacement, axis=-1))
    assert np.max(c.error("newton_2d_exact")) <= 1e-8 * max_u + 2 * rounding_floor(A)


def write_run_file(path, m, displacement, pressure, status="converged"):
    """A minimal dem_check run file (the names dem_check.apertures reads)."""
    with h5py.File(path, "w") as h5:
        h5.attrs["format"] = "dem_check.run/1"
        h5.attrs["kind"] = "lattice"
        g = h5.create_group("medium")
        for k in ("nx", "ny", "a", "R", "E", "eps0"):
            g.attrs[k] = getattr(m, k)
        d = h5.create_group("dem")
        d.create_dataset("displacement", data=displacement)
        d.attrs["status"] = status
        d.attrs["max_disp_over_R"] = float(np.max(np.linalg.norm(displacement, axis=-1)) / m.R)
        h5.create_group("input").create_dataset("pressure", data=pressure)


def test_cli_on_a_run_file(tmp_path):
    # No YADE: netmodel's newton_2d equilibrium stands in for a DEM state (any lattice
    # state is a valid input to the geometry). The command reads the folder, solves
    # paper_s1 and newton_2d again from /input/pressure, and writes four files.
    from netmodel.mechanics import make_solver

    m = Medium(6, 6, A, A, E, 0.05)
    p = synthetic_load(m, "finger").pressure
    u = make_solver("newton_2d", m.lattice()).solve(p).displacement
    data = tmp_path / "data"
    data.mkdir()
    write_run_file(data / "state_dem.h5", m, u, p)
    with h5py.File(data / "other.h5", "w") as h5:   # not a dem_check file: skipped
        h5.attrs["format"] = "netmodel"
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "dem_check", "apertures", "--data", str(data),
                           "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    for name in ("apertures.csv", "summary.csv", "apertures.md", "apertures.png"):
        assert (out / name).is_file()
    rows = (out / "apertures.csv").read_text().splitlines()
    assert len(rows) == 1 + 6 * 6 + 6 * 5   # header + vertical + horizontal throats
    summary = (out / "summary.csv").read_text()
    assert "paper_s1:solved;newton_2d:solved" in summary
    # the stand-in state is newton_2d itself: its own apertures are the window's
    states, _ = read_states([data])
    c = compare_state(states[0])
    check_taylor(c)
    assert np.max(c.error("newton_2d_exact")) <= 2 * rounding_floor(A) + 1e-12 * np.max(
        np.abs(c.dr_dem))


@pytest.mark.parametrize("args, fragment", [
    (["--data", "/nonexistent/x"], "no such file or folder"),
    (["--data", "EMPTY"], "no dem_check lattice state"),
    (["--data", "EMPTY", "--out", "/nonexistent/a/b"], "does not exist"),
])
def test_cli_input_errors(tmp_path, args, fragment):
    empty = tmp_path / "empty"
    empty.mkdir()
    args = [str(empty) if a == "EMPTY" else a for a in args]
    if "--out" not in args:
        args += ["--out", str(tmp_path / "out")]
    proc = subprocess.run([sys.executable, "-m", "dem_check", "apertures", *args],
                          capture_output=True, text=True, timeout=120)
    assert_error_line(proc, 2, fragment)


@needs_yade
def test_eq7_order_against_dem_window_at_two_loads():
    # 8 x 8 pores, eps0 0.05 (pre-stressed eigenvalue +0.016 K: stable), finger load at full
    # capillary pressure and at a quarter of it; YADE to 1e-12.
    from dem_check.compare import dem_equilibrium

    m = Medium(8, 8, A, A, E, 0.05)
    lattice = m.lattice()
    h0 = 2 * A * m.eps0
    comps = []
    for scale in (1.0, 0.25):
        p = synthetic_load(m, "finger", scale=scale).pressure
        dem = dem_equilibrium(m, lattice.pressure_forces(p), "lattice", timeout_s=120)
        assert dem.converged, dem.message
        state = DemState(name=f"finger x{scale}", source="test", medium=m,
                         displacement=dem.displacement, status=dem.status,
                         max_disp_over_R=dem.max_displacement / m.R)
        assert state.valid
        c = compare_state(state)
        check_taylor(c)
        comps.append(c)
    # Order between the load levels at the throat that moves most: err_i = c_i dh_i^2 / 2
    # with c_i in [r''min, r''max] over [h0, h_i], so
    # ln(e1/e2) / ln(dh1/dh2) = 2 + ln(c1/c2) / ln(dh1/dh2) lies in the interval below.
    full, quarter = comps
    k = int(np.argmax(np.abs(full.overlap - h0)))
    dh = [abs(c.overlap[k] - h0) for c in comps]
    err = [c.error("eq7_dem")[k] for c in comps]
    assert dh[0] > 2 * dh[1]                      # the two levels are apart
    assert err[1] > 1e3 * rounding_floor(A)       # the small one is not rounding
    order = np.log(err[0] / err[1]) / np.log(dh[0] / dh[1])
    brackets = []
    for c in comps:
        c0 = theory.window_radius_second_derivative(h0, A)
        c1 = theory.window_radius_second_derivative(c.overlap[k], A)
        brackets.append((min(c0, c1), max(c0, c1)))
    span = np.log(dh[0] / dh[1])
    lo = 2 + np.log(brackets[0][0] / brackets[1][1]) / span
    hi = 2 + np.log(brackets[0][1] / brackets[1][0]) / span
    assert lo - 1e-3 <= order <= hi + 1e-3, (order, lo, hi)   # 1e-3: rounding (check_taylor)
    assert hi - lo < 0.05                        # the bracket is tight: this is order 2
