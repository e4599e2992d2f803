"""The README's DEM figures against the committed study data they were measured from.

The README section "The DEM cross-check" quotes numbers from three committed sources:

* ``reports/default/data/dem_study.h5``: ``python -m dem_check study`` (run by
  ``python -m validation all``), 8 x 8 to 20 x 20 pores, E = 1e8 Pa, full capillary loads;
* ``reports/default/data/stability/*_dem.h5``: the stability study's DEM runs (12 x 12,
  eps0 0.01, E = 1e6 ... 1e12 Pa and the eps0 sweep);
* ``reports/apertures/summary.csv``: ``python -m dem_check apertures --data
  reports/default/data``.

Each test reads one of them and checks the README's figure at the precision the README
prints it (a quoted "2.7e-12" must round to 2.7e-12; a range "7-50 %" must contain every
value and its ends must be the rounded extremes). The thresholds are therefore the README's
own numbers, not values taken from a fresh run: if the data are regenerated and move, these
tests fail and the README must be updated with them. No YADE is needed.
"""

import csv
import functools
import math
from pathlib import Path

import h5py
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "reports" / "default" / "data"
STUDY = DATA / "dem_study.h5"
STABILITY = DATA / "stability"
SUMMARY = ROOT / "reports" / "apertures" / "summary.csv"

needs_study = pytest.mark.skipif(not STUDY.is_file(), reason="reports/default/ not built")


def rounds_to(value, printed):
    """True when value, rounded to the significant digits of the string printed, is
    printed (e.g. 2.74e-12 rounds to '2.7e-12', 0.0713 to '0.07')."""
    mantissa = printed.lower().split("e")[0].lstrip("-")
    digits = len(mantissa.replace(".", "").lstrip("0"))
    target = float(printed)
    if value == 0 or target == 0:
        return value == target
    exponent = math.floor(math.log10(abs(value)))
    return round(value, -exponent + digits - 1) == pytest.approx(target, rel=1e-12, abs=0)


def check_range(values, low, high):
    """The README range 'low-high' (strings as printed) covers values: every value lies
    within the rounding interval of the range, and the extremes round to its ends."""
    values = np.asarray(values, dtype=float)
    assert values.size > 0
    assert rounds_to(values.min(), low), (values.min(), low)
    assert rounds_to(values.max(), high), (values.max(), high)


@functools.lru_cache(maxsize=None)
def study_cases():
    """{case name: (lattice DEM status, chain DEM attrs, lattice DEM attrs,
    {solver: attrs})} of the committed study, read once."""
    out = {}
    with h5py.File(STUDY, "r") as h5:
        for name, g in h5["cases"].items():
            solvers = {s: dict(g["netmodel"][s].attrs) for s in g["netmodel"]}
            out[name] = (str(g["dem_lattice"].attrs["status"]), dict(g["dem_chains"].attrs),
                         dict(g["dem_lattice"].attrs), solvers)
    return out


# ------------------------------------------------------------------ dem_study.h5
@needs_study
def test_chain_models_against_the_lattice_dem():
    # README: "their max displacement error is 7-50 % of the largest DEM displacement"
    # (every study case whose lattice DEM converged).
    cases = study_cases()
    errs = [s["chain_exact"]["lattice_displacement_max"]
            for lat, _, _, s in cases.values() if lat == "converged"]
    assert len(errs) == 11
    check_range(errs, "0.07", "0.5")


@needs_study
def test_one_taylor_increment_against_chain_dem():
    # README: "One Taylor increment adds 0.8-3.8 % ... falling at order 0.98-1.03 with
    # mechanics.substeps (1, 4, 16) in the six study cases where no chain falls back".
    cases = study_cases()
    one, orders = [], []
    for _, chains, _, s in cases.values():
        keys = ("paper_s1", "paper_s4", "paper_s16")
        if str(chains["status"]) != "converged" or not all(k in s for k in keys):
            continue
        if any(s[k]["fallbacks"] for k in keys):
            continue
        e = [s[k]["chains_displacement_max"] for k in keys]
        one.append(e[0])
        orders.append(-np.polyfit(np.log([1, 4, 16]), np.log(e), 1)[0])
    assert len(one) == 6
    check_range(one, "0.008", "0.038")
    check_range(orders, "0.98", "1.03")


@needs_study
def test_chain_exact_against_chain_dem():
    # README: chain_exact is within 1e-10 of max |u| of the isolated-chain DEM on what the
    # chain equations determine (measured 3e-13 to 1.1e-11) in all 16 study cases; the
    # particles floating between tied open bonds are counted, 8, 20 and 69 components in
    # the three drying snapshots whose lattice buckles, none elsewhere.
    # 1e-10 is the bound derived in test_isolated_chains_match_chain_exact (a DEM residual
    # <= 1e-12 f over <= n bonds of compliance h / (1.5 f)).
    cases = study_cases()
    errs = []
    floating = {}
    for name, (_, chains, _, s) in cases.items():
        assert str(chains["status"]) == "converged", name
        errs.append(s["chain_exact"]["chains_displacement_max"])
        if int(chains["undetermined_components"]):
            floating[name] = int(chains["undetermined_components"])
    assert len(errs) == 16 and max(errs) < 1e-10
    check_range(errs, "3e-13", "1.1e-11")
    assert floating == {"drying_16x16_lambda0.01_eps0.01_seed0": 8,
                        "drying_16x16_lambda0.1_eps0.01_seed0": 20,
                        "drying_20x20_lambda0.01_eps0.005_seed0": 69}
    for name in floating:
        assert cases[name][0] == "buckled"


@needs_study
def test_newton_2d_against_the_lattice_dem_in_the_study():
    # README: every converged lattice case of the study is within 2e-10 of max |u|
    # (measured 5e-13 to 1.6e-10).
    cases = study_cases()
    errs = [s["newton_2d"]["lattice_displacement_max"]
            for lat, _, _, s in cases.values() if lat == "converged"]
    assert len(errs) == 11
    assert max(errs) < 2e-10
    check_range(errs, "5e-13", "1.6e-10")


@needs_study
def test_eq7_on_the_dem_overlaps_in_the_study():
    # README: "Eq. 7 is within 0.07-0.24 % of the largest DEM window change where the
    # lattice is stable and always underestimates the opening, inside its second-order
    # Taylor bracket" (ratio to the upper bound <= 1, to the lower >= 1; 1e-6 slack is the
    # rounding of the ratios, see test_eq7_against_dem_apertures).
    rel = []
    for lat, _, dem, _ in study_cases().values():
        if lat != "converged":
            continue
        rel.append(dem["eq7_error_max"] / dem["max_aperture_change"])
        assert dem["eq7_worst_ratio_to_upper"] <= 1 + 1e-6
        assert dem["eq7_worst_ratio_to_lower"] >= 1 - 1e-6
    assert len(rel) == 11
    check_range(rel, "0.0008", "0.0024")


@needs_study
def test_yade_stability_points():
    # README: "YADE confirms it (converges at 8 x 8 / 0.05, 16 x 16 / 0.01; buckles at
    # 12 x 12 / 0.05, 24 x 24 / 0.01)" (3 % finger load, /stability/dem of the study).
    with h5py.File(STUDY, "r") as h5:
        points = {(int(g.attrs["n"]), float(g.attrs["eps0"])): str(g.attrs["status"])
                  for g in h5["stability/dem"].values()}
    assert points[(8, 0.05)] == "converged"
    assert points[(16, 0.01)] == "converged"
    assert points[(12, 0.05)] == "buckled"
    assert points[(24, 0.01)] == "buckled"


# --------------------------------------------------------- stability/*_dem.h5
@pytest.mark.skipif(not (STABILITY / "E_1e+12_paper_dem.h5").is_file(),
                    reason="reports/default/ not built")
@pytest.mark.parametrize("young, printed", [("1e+08", "1.6e-12"), ("1e+10", "1.8e-9"),
                                            ("1e+12", "2.2e-8")])
def test_newton_2d_against_the_lattice_dem_over_stiffness(young, printed):
    # README: "in the stability study (12 x 12, eps0 0.01) 1.6e-12 at E = 1e8 Pa, 1.8e-9 at
    # 1e10 Pa and 2.2e-8 at 1e12 Pa, where max |u| is only 1.4e-6 R".
    with h5py.File(STABILITY / f"E_{young}_paper_dem.h5", "r") as h5:
        assert h5["dem"].attrs["status"] == "converged"
        assert int(h5["medium"].attrs["nx"]) == 12 and h5["medium"].attrs["eps0"] == 0.01
        err = h5["netmodel/newton_2d"].attrs["lattice_displacement_max"]
        max_u = h5["dem"].attrs["max_disp_over_R"]
    assert rounds_to(err, printed), (err, printed)
    if young == "1e+12":
        assert rounds_to(max_u, "1.4e-6")


def stability_dem(name):
    """{solver: attrs} and the /dem attrs of one stability-study DEM file."""
    with h5py.File(STABILITY / f"{name}_dem.h5", "r") as h5:
        return ({s: dict(h5["netmodel"][s].attrs) for s in h5["netmodel"]},
                dict(h5["dem"].attrs))


@pytest.mark.skipif(not (STABILITY / "eps0_0.001_paper_dem.h5").is_file(),
                    reason="reports/default/ not built")
def test_stability_study_figures():
    # README (DEM cross-check and Validation report): newton_2d and a converged DEM agree
    # to "2e-12 to 2.2e-8" where the equilibrium is unique, and are "1.1 of max |u| apart"
    # at 12 x 12, eps0 0.001 (two stable branches); there paper and chain_exact have a
    # "2-norm error 1.22 against the bound 0.040", and at E 1e10 / 1e12 Pa "chain error 0.11
    # of ||u_c|| against a bound of 0.64".
    names = sorted(p.name[:-len("_dem.h5")] for p in STABILITY.glob("*_dem.h5"))
    unique = []
    for name in names:
        solvers, dem = stability_dem(name)
        if dem["status"] == "converged" and name != "eps0_0.001_paper":
            unique.append(solvers["newton_2d"]["lattice_displacement_max"])
    assert len(unique) == 6
    check_range(unique, "2e-12", "2.2e-8")
    solvers, _ = stability_dem("eps0_0.001_paper")
    assert rounds_to(solvers["newton_2d"]["lattice_displacement_max"], "1.1")
    for model in ("paper_s1", "chain_exact"):
        assert rounds_to(solvers[model]["lattice_displacement_l2"], "1.22")
        assert rounds_to(solvers[model]["lattice_kinematic_bound"], "0.040")
    for young in ("1e+10", "1e+12"):
        solvers, _ = stability_dem(f"E_{young}_paper")
        for model in ("paper_s1", "chain_exact"):
            assert rounds_to(solvers[model]["lattice_displacement_l2"], "0.11")
            assert rounds_to(solvers[model]["lattice_kinematic_bound"], "0.64")


# ------------------------------------------------------- reports/apertures/summary.csv
def summary_rows():
    with open(SUMMARY, newline="") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        for k, v in r.items():
            try:
                r[k] = float(v)
            except ValueError:
                pass
    return rows


@pytest.mark.skipif(not SUMMARY.is_file(), reason="reports/apertures/ not built")
def test_aperture_figures():
    rows = summary_rows()
    valid = [r for r in rows if r["valid"] == "True"]
    # "Over the 18 valid stored states ... (8 x 8 to 20 x 20, eps0 0.001-0.05, DEM
    # converged, max |u| <= 0.043 R; 10 buckled states are listed and flagged)"
    assert len(valid) == 18 and len(rows) - len(valid) == 10
    assert all(r["dem_status"] == "buckled" for r in rows if r not in valid)
    assert all(r["dem_status"] == "converged" for r in valid)
    assert min(r["nx"] for r in valid) == 8 and max(r["nx"] for r in valid) == 20
    assert min(r["eps0"] for r in valid) == 0.001 and max(r["eps0"] for r in valid) == 0.05
    assert max(r["max_disp_over_R"] for r in valid) <= 0.043
    # exact window formula on the DEM overlaps = measured window "to 6e-22 m"
    exact_m = [r["exact_dem_max"] * r["max_dr_dem_m"] for r in valid]
    assert rounds_to(max(exact_m), "6e-22")
    # Eq. 7 on the DEM overlaps "at most 0.42 % (median of the per-state maxima 0.14 %)"
    eq7 = [r["eq7_dem_max"] for r in valid]
    assert max(eq7) <= 0.0042 + 0.00005 and rounds_to(max(eq7), "0.0042")
    assert rounds_to(float(np.median(eq7)), "0.0014")
    # "always inside its Taylor bracket" (where the remainder is above 1e3 x the rounding
    # floor; the E = 1e12 Pa state has no such throat and its ratios are NaN), and "slope
    # across a state's throats 1.9995-2.0015"
    up = np.array([r["eq7_taylor_ratio_to_upper"] for r in valid])
    low = np.array([r["eq7_taylor_ratio_to_lower"] for r in valid])
    slope = np.array([r["eq7_error_order"] for r in valid])
    finite = np.isfinite(slope)
    assert finite.sum() == 17
    assert np.all(up[finite] <= 1 + 1e-3) and np.all(low[finite] >= 1 - 1e-3)
    check_range(slope[finite], "1.9995", "2.0015")
    # axial overlaps: "errs by up to 3.1 %"
    assert rounds_to(max(r["eq7_dem_axial_max"] for r in valid), "0.031")
    # netmodel's default prediction: "per-state max of 1.4-90 %"
    check_range([r["paper_s1_eq7_max"] for r in valid], "0.014", "0.9")
    # newton_2d + exact: "<= 1.2e-8 on 17 of the 18 states", 113 % on the 12 x 12,
    # eps0 0.001 state
    nw = {r["state"]: r["newton_2d_exact_max"] for r in valid}
    other = nw.pop("eps0_0.001_paper_dem")
    assert len(nw) == 17 and max(nw.values()) <= 1.2e-8
    assert rounds_to(other, "1.13")
