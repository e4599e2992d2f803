"""benchmarks/drying_budget.py end to end on a tiny set: every variant is compared with the
reference of its point, once per seed, and the table and the four-row figure are written
(the published budget is this script at full size)."""

import csv
import runpy
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "drying_budget.py"


def test_budget_script_compares_every_variant_with_its_reference(tmp_path):
    import matplotlib.image as mpimg

    mod = runpy.run_path(str(SCRIPT))
    out = tmp_path / "budget"
    assert mod["main"](["--sizes", "8", "--lambdas", "0.1", "--eps0", "0.05", "--seeds", "2",
                        "--newton-size", "0", "--out", str(out)]) == 0
    with open(out / "budget.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    variants = set(mod["VARIANTS"])
    assert {r["variant"] for r in rows} == variants
    assert len(rows) == 2 * len(variants)  # one row per variant and seed
    assert {r["reference"] for r in rows} == {"chain_exact + exact aperture"}
    for r in rows:
        assert 0.0 <= float(r["sequence_differs"]) <= 1.0
        assert float(r["time_ratio"]) > 0.0
        assert np.isfinite([float(r[k]) for k in ("dS_BT", "dt_BT", "de_BT")]).all()
    assert "| paper (substeps 1) | 0.05 | 2 |" in (out / "budget.md").read_text()
    img = mpimg.imread(out / "budget.png")
    assert img.shape[0] > 800 and img[..., :3].std() > 0.05  # four rows of panels, drawn


TOLERANCE = Path(__file__).resolve().parents[1] / "benchmarks" / "vapour_tolerance.py"


def test_tolerance_script_compares_each_tolerance_with_the_exact_run_of_its_seed(tmp_path):
    """benchmarks/vapour_tolerance.py on a tiny lattice: one row per tolerance and seed,
    the exact run's own row all zeros at ratio 1, a tolerance that skips factorisations
    (fewer per event than the exact path's one per event), the table and the figure."""
    import matplotlib.image as mpimg

    mod = runpy.run_path(str(TOLERANCE))
    out = tmp_path / "tolerance"
    assert mod["main"](["--n", "10", "--seeds", "0", "1", "--tolerances", "0", "1e-2",
                        "--saturation", "0.5", "--out", str(out)]) == 0
    with open(out / "tolerance.csv", newline="") as fh:
        rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(fh)]
    assert sorted((r["seed"], r["tolerance"]) for r in rows) == \
        [(0.0, 0.0), (0.0, 1e-2), (1.0, 0.0), (1.0, 1e-2)]
    for r in rows:
        if r["tolerance"] == 0.0:  # compared with itself
            assert r["time_ratio"] == 1.0 and r["sequence_differs"] == 0.0
            assert r["dS_BT"] == r["dt_BT"] == r["de_BT"] == 0.0
            assert r["factorisations_per_event"] >= 1.0  # exact: one per event, and the first
        else:
            assert r["factorisations_per_event"] < 0.5
    table = (out / "tolerance.md").read_text()
    assert "| 0.01 |" in table and "seeds 0 1" in table
    img = mpimg.imread(out / "tolerance.png")
    assert img.shape[0] > 600 and img[..., :3].std() > 0.05  # four panels, drawn


TARGETS = Path(__file__).resolve().parents[1] / "benchmarks" / "targets.py"


def test_targets_verdict_reads_the_slowest_run_then_the_median():
    """'met' needs every run within the limit; a median within it alone is 'met at the
    median'; otherwise the factor by which the median is above."""
    verdict = runpy.run_path(str(TARGETS))["verdict"]
    assert verdict([1.0, 2.0, 2.5], 2.5) == "met"
    assert verdict([1.0, 2.0, 2.6], 2.5) == "met at the median"
    assert verdict([3.0, 5.0, 9.0], 2.5) == "not met (x 2.00)"


def test_targets_script_runs_each_target_and_judges_only_at_the_limits_size(tmp_path):
    """At a lattice other than the one the limits are for (100 x 100) the table has no
    verdicts; each target's row names its events from the run it timed."""
    mod = runpy.run_path(str(TARGETS))
    out = tmp_path / "targets.md"
    mod["main"](["--n", "6", "--repeat", "1", "--only", "rigid_bt", "paper_tol_bt",
                 "--out", str(out)])
    rows = [r for r in out.read_text().splitlines() if r.startswith("| ")]
    assert len(rows) == 3  # the header and the two targets
    assert rows[1].startswith("| rigid, to breakthrough | ")
    assert rows[2].startswith("| paper, radius_tolerance 3e-3, to breakthrough | ")
    assert all(r.endswith("| - | - |") for r in rows[1:])
    assert all(int(r.split("|")[2]) > 0 for r in rows[1:])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["targets.md"]  # no temporary left


FRONT = Path(__file__).resolve().parents[1] / "benchmarks" / "front_size.py"


def test_front_size_counts_the_menisci_a_run_reads_at_every_event():
    """The count per event is the interface the engine keeps: at the end of a run it equals
    a from-scratch search of the final pattern's menisci."""
    from netmodel.drying import DryingModel
    from netmodel.scene import resolve_scene

    mod = runpy.run_path(str(FRONT))
    events, mean = mod["count"](10, "rigid")
    model = DryingModel(resolve_scene(None, ["network.nx=10", "network.ny=10",
                                             "boundary_layer.rows=10"]))
    result = model.run()
    assert events == result.events > 0
    assert model.interface.count == len(model.menisci()[0])
    assert 1.0 <= mean <= 4 * 10 * 10 + 10  # at most every throat of the lattice


SAME = Path(__file__).resolve().parents[1] / "benchmarks" / "same_result.py"


def test_same_result_script_tells_equal_files_from_one_changed_bit(tmp_path):
    """benchmarks/same_result.py, the check behind the speed tables' "identical files": two
    runs of one scene (their /timing differs) are the same; one value moved by one ulp, a
    -0.0 for a 0.0 and a dataset missing are each found, with exit code 1."""
    import shutil
    import subprocess
    import sys

    import h5py

    first, second = tmp_path / "a.h5", tmp_path / "b.h5"
    for path in (first, second):
        subprocess.run([sys.executable, "-m", "netmodel", "run", "-q", "--out", str(path),
                        "--set", "network.nx=6", "--set", "network.ny=5",
                        "--set", "boundary_layer.rows=3"], check=True)
    mod = runpy.run_path(str(SAME))
    assert mod["differences"](mod["datasets"](str(first)), mod["datasets"](str(second))) == []
    done = subprocess.run([sys.executable, str(SAME), str(first), str(second)],
                          capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout.startswith("same (")
    changed = tmp_path / "c.h5"
    shutil.copy(first, changed)
    with h5py.File(changed, "r+") as h5:
        time = h5["series/time_nd"]
        time[-1] = np.nextafter(time[-1], np.inf)
        pressure = h5["snapshots/0/pressure"]
        flat = pressure[()].ravel()
        air = np.flatnonzero(flat == 0.0)[0]  # an air pore's 0 Pa, its sign flipped
        flat[air] = np.copysign(0.0, -np.copysign(1.0, flat[air]))
        pressure[...] = flat.reshape(pressure.shape)
        del h5["final/liquid"]
    lines = mod["differences"](mod["datasets"](str(first)), mod["datasets"](str(changed)))
    assert lines == ["only in the first: final/liquid", "series/time_nd: 1 values differ",
                     "snapshots/0/pressure: 1 values differ"]
    done = subprocess.run([sys.executable, str(SAME), str(first), str(changed)],
                          capture_output=True, text=True)
    assert done.returncode == 1 and done.stdout.splitlines() == lines


COMPARE = Path(__file__).resolve().parents[1] / "benchmarks" / "compare_sweeps.py"


def test_compare_sweeps_pairs_runs_by_name_and_gives_the_paired_statistics(tmp_path):
    """benchmarks/compare_sweeps.py on two summary.csv files written by hand: runs are
    paired by name (a run missing or incomplete on one side drops out of its point), the
    paired mean difference and its standard error are those of the differences (here
    +0.01, +0.02, +0.03: mean 0.02, SE = their standard deviation 0.01 / sqrt 3), the largest
    |difference| is the largest one, the flagged share is the worse side's mean, and the
    wall times are summed per side."""
    import pytest

    fields = ["run", "mechanics.model", "grains.eps0", "seed", "complete", "stop_reason",
              "events", "S_BT", "t_BT", "e_BT", "S_end", "t_end", "wall_time_s",
              "large_displacement_share", "open_contact_share", "unstable_events",
              "unconverged_events"]

    def write(folder, rows):
        folder.mkdir()
        with open(folder / "summary.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(fields)
            for seed, s_bt, complete, flagged, wall in rows:
                w.writerow([f"grains.eps0=0.05__mechanics.model=paper__seed={seed}", "paper",
                            0.05, seed, "true" if complete else "false", "saturation", 10,
                            s_bt, 1.0, 0.5, 0.05, 2.0, wall, flagged, 0.0, 0, 0])

    write(tmp_path / "ref", [(0, 0.50, True, 0.0, 10.0), (1, 0.60, True, 0.0, 20.0),
                             (2, 0.70, True, 0.1, 30.0), (3, 0.80, True, 0.0, 40.0),
                             (4, 0.90, True, 0.0, 50.0)])
    write(tmp_path / "approx", [(0, 0.51, True, 0.0, 1.0), (1, 0.62, True, 0.0, 2.0),
                                (2, 0.73, True, 0.4, 3.0), (3, 0.00, False, 0.0, 4.0)])
    mod = runpy.run_path(str(COMPARE))
    rows = mod["compare"](mod["read_runs"](str(tmp_path / "ref" / "summary.csv")),
                          mod["read_runs"](str(tmp_path / "approx" / "summary.csv")))
    assert len(rows) == 1
    row = rows[0]
    assert row["pairs"] == 3  # seed 3 incomplete on one side, seed 4 missing there
    mean, sem, worst = row["S_BT"]
    assert mean == pytest.approx(0.02, abs=1e-15)
    assert sem == pytest.approx(0.01 / np.sqrt(3.0), rel=1e-12, abs=0)  # std 0.01 / sqrt 3
    assert worst == pytest.approx(0.03, abs=1e-15)
    assert row["t_BT"][:2] == (0.0, 0.0)
    assert row["flagged"] == pytest.approx(0.4 / 3, rel=1e-12, abs=0)  # the worse side
    assert row["wall"] == (60.0, 6.0)
    text = mod["markdown"](rows)
    assert "| paper, eps0 0.05 | 3 | +2.00e-02 +- 5.8e-03 (3.0e-02) |" in text
    assert "ratio 0.10." in text
    # a CSV path is read as itself, whatever its name and whatever lies beside it
    renamed = tmp_path / "ref" / "approx_copy.csv"
    renamed.write_text((tmp_path / "approx" / "summary.csv").read_text())
    assert mod["read_runs"](str(renamed)) == mod["read_runs"](str(tmp_path / "approx"))
    # a summary that is not there: one error line, exit code 2
    assert mod["main"]([str(tmp_path / "ref"), str(tmp_path / "missing.csv")]) == 2


def test_readme_tolerance_ensemble_table_is_compare_sweeps_of_the_published_summaries():
    """README "Reproducing the paper": the paired differences of the radius-tolerance
    ensemble against the published exact one are benchmarks/compare_sweeps.py's table of
    reports/paper/summary.csv and reports/paper_tolerance/summary.csv, row for row."""
    root = Path(__file__).resolve().parents[1]
    mod = runpy.run_path(str(COMPARE))
    table = mod["markdown"](mod["compare"](
        mod["read_runs"](str(root / "reports" / "paper" / "summary.csv")),
        mod["read_runs"](str(root / "reports" / "paper_tolerance" / "summary.csv"))))
    assert table in (root / "README.md").read_text()


PROFILE = Path(__file__).resolve().parents[1] / "benchmarks" / "profile_event.py"


def _native_profile(*args: str) -> tuple[dict[str, tuple[float, float]], str]:
    """benchmarks/profile_event.py --native in its own process (it wraps the modules of
    the process it runs in): per stage (compiled, Python-level) ms an event, and its text."""
    text = subprocess.run([sys.executable, str(PROFILE), "--native", *args], check=True,
                          capture_output=True, text=True).stdout
    table = text.split("and the rest (Python level)\n", 1)[1].splitlines()[1:10]
    return {line[:16].strip(): tuple(map(float, line[16:].split())) for line in table}, text


def test_profile_native_times_each_stages_compiled_calls_and_leaves_the_run_as_it_is():
    """profile_event.py --native, behind the README's floor of an event: a `paper` run
    (exact path: CHOLMOD at every event, the compiled chain kernels) has compiled time in
    the refactorisation and the mechanics, a rigid one none in the mechanics or the
    curvatures; no stage's compiled time exceeds the stage's (Python-level >= 0); the
    floor is the column's sum; the wrapped run gives the unwrapped run's answer, bit for
    bit; --startup adds the whole command's set-up to the floor."""
    from netmodel.drying import DryingModel
    from netmodel.scene import resolve_scene

    stages, text = _native_profile("--n", "16", "--models", "paper", "--kernels", "compiled",
                                   "--startup")
    assert stages["refactorisation"][0] > 0 and stages["mechanics"][0] > 0
    assert all(python >= 0.0 for _, python in stages.values())
    assert sum(c for name, (c, _) in stages.items() if name != "total") == \
        pytest.approx(stages["total"][0], abs=5e-3)  # nine values printed to 1e-3 each
    scene = resolve_scene(None, ["network.nx=16", "network.ny=16", "boundary_layer.rows=16",
                                 "mechanics.model=paper", "mechanics.kernels=compiled"])
    bt = DryingModel(scene).run().breakthrough
    assert f"the run: S_BT {bt['saturation']!r}, t~_BT {bt['time_nd']!r}\n" in text
    loop = float(text.split("loop floor (compiled code only): ")[1].split(" s")[0])
    first, whole = (float(v.split(" s")[0]) for v in
                    text.split("min of 3: ")[1].split("; floor of the whole command: "))
    assert loop > 5e-3  # so that the sum below tells it from the set-up alone
    assert whole == pytest.approx(first + loop, abs=1.5e-3)  # three values printed to 1e-3

    stages, text = _native_profile("--n", "8", "--models", "rigid")
    assert stages["mechanics"][0] == 0.0 and stages["curvatures"][0] == 0.0
    assert stages["vapour update"][0] > 0  # the kept factor's solves, LAPACK's


def test_profile_native_times_the_kept_factor_through_netmodels_cholmod():
    """With netmodel._cholmod built, the kept factor's analysis, factorisation, solves,
    unit solves and psi0 solves go through it: --native must time each (in its own
    process: it wraps the modules)."""
    from netmodel import compiled

    if compiled.cholmod is None:
        pytest.skip("netmodel._cholmod is not built")
    snippet = f"""
import sys
import numpy as np
sys.path.insert(0, {str(PROFILE.parent)!r})
import profile_event
from netmodel import compiled, vapour
native, stage = {{"x": 0.0}}, ["x"]
profile_event._wrap_native(native, stage)
indptr, indices = np.array([0, 2, 3], np.int32), np.array([0, 1, 1], np.int32)
data = np.array([4.0, -1.0, 4.0])
seen = [native["x"]]
symbolic = compiled.cholmod.analyse(indptr, indices, 2)
seen.append(native["x"])
factor = vapour._Factor.kept(symbolic, data, lambda: None)
seen.append(native["x"])
x = factor.solve(np.array([3.0, 3.0]))
seen.append(native["x"])
factor.unit.reach_rows(np.array([1], np.int64))
seen.append(native["x"])
w = factor.unit.unit_solve(np.array([0], np.int64))
seen.append(native["x"])
y = factor.unit.solve_tail(np.array([0.0, 3.0]))
seen.append(native["x"])
print(all(b > a for a, b in zip(seen, seen[1:])),
      np.allclose(x, [1.0, 1.0]) and np.allclose(w[:, 0], [4 / 15, 1 / 15])
      and np.allclose(y, [0.2, 0.8]))
"""
    out = subprocess.run([sys.executable, "-c", snippet], check=True, capture_output=True,
                         text=True).stdout
    assert out.split() == ["True", "True"]


def test_kept_factor_benchmark_runs_every_route_and_checks_they_agree():
    """benchmarks/kept_factor.py, behind the README's table of routes to CHOLMOD: at a
    small size, both ways (whole runs, and interleaved with a control mode named twice)
    finish, print a row per mode and find every run's series equal bit for bit."""
    from netmodel import compiled

    if compiled.cholmod is None:
        pytest.skip("netmodel._cholmod is not built")
    script = PROFILE.parent / "kept_factor.py"
    for extra, modes in (([], 4),
                         (["--interleave", "--modes", "sksparse", "binding", "binding",
                           "background"], 4),
                         # unit and whole solves event by event (radius tolerance: updates
                         # that bring unknowns that are no front of the kept factor, whose
                         # rows the unit solves must give too; at 10 x 10, or with the
                         # modes named in other orders, none fell outside them in tries)
                         (["--interleave", "--modes", "binding", "whole",
                           "--set", "vapour.radius_tolerance=1e-3", "--n", "30"], 2)):
        proc = subprocess.run([sys.executable, str(script), "--n", "10", "--rounds", "1",
                               *extra], capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr
        rows = [line for line in proc.stdout.splitlines() if line.startswith("| ")
                and not line.startswith("| mode")]
        assert len(rows) == modes
        assert "series identical in every run: True" in proc.stdout
    # each mode runs its route, and the module's settings are put back
    import importlib.util

    from netmodel import vapour

    spec = importlib.util.spec_from_file_location("kept_factor", script)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    module, work_ahead, reach = compiled.cholmod, vapour.WORK_AHEAD, vapour.REACH_SOLVES
    touch, reach_at_touch = vapour.IncrementalVapour._touch, {}

    def recorded(self, nodes):  # which solves the update's unknowns get in this mode
        reach_at_touch.setdefault(mode, set()).add(vapour.REACH_SOLVES)
        return touch(self, nodes)

    routes = {mode: bench.run(10, mode, [])[0].timing["vapour_cholmod"] for mode in bench.MODES}
    assert routes == {"sksparse": "scikit-sparse", "binding": "netmodel._cholmod",
                      "background": "netmodel._cholmod, early analysis",
                      "whole": "netmodel._cholmod"}
    vapour.IncrementalVapour._touch = recorded
    try:  # rigid: the low-rank update's solves
        for mode in bench.MODES:
            bench.run(10, mode, ["mechanics.model=rigid"])
    finally:
        vapour.IncrementalVapour._touch = touch
    assert reach_at_touch == {"sksparse": {True}, "binding": {True}, "background": {True},
                              "whole": {False}}
    assert compiled.cholmod is module and vapour.WORK_AHEAD == work_ahead
    assert vapour.REACH_SOLVES == reach


TREES = Path(__file__).resolve().parents[1] / "benchmarks" / "trees.py"


def test_trees_runs_two_trees_event_by_event_and_refuses_runs_that_differ(tmp_path):
    """benchmarks/trees.py: the repository against itself gives the same results and a
    ratio per round; against a copy whose kept vapour factor is renewed every 7 events
    instead of 32 (the same run up to rounding, so not bit for bit) it stops, exit 1."""
    import shutil

    root = TREES.parents[1]
    args = [sys.executable, str(TREES), str(root), "--tree", str(root), "--n", "10",
            "--rounds", "2", "--model", "rigid"]
    done = subprocess.run(args, capture_output=True, text=True, check=True)
    lines = done.stdout.splitlines()
    assert [line.split(":")[0] for line in lines[1:3]] == ["round 1 (tree first)",
                                                          "round 2 (baseline first)"]
    assert all(line.endswith("results the same") for line in lines[1:3])
    assert lines[3].startswith("tree / baseline: median ")
    copy = tmp_path / "copy"
    shutil.copytree(root / "netmodel", copy / "netmodel",
                    ignore=shutil.ignore_patterns("__pycache__", "*.c"))
    vapour = copy / "netmodel" / "vapour.py"
    text = vapour.read_text()
    assert "\nREFACTOR_EVERY = 32\n" in text
    vapour.write_text(text.replace("\nREFACTOR_EVERY = 32\n", "\nREFACTOR_EVERY = 7\n"))
    args[2] = str(copy)
    done = subprocess.run(args, capture_output=True, text=True)
    assert done.returncode == 1 and "results DIFFER" in done.stdout
    assert "the two trees' runs differ" in done.stderr
    # --allow-differences: the same pair timed, and how the runs differ said per round
    # (another schedule of factorisations is the same rigid run up to rounding: the
    # same invasion sequence, its series within the low-rank update's 1e-12)
    done = subprocess.run(args + ["--allow-differences"], capture_output=True, text=True,
                          check=True)
    told = [line for line in done.stdout.splitlines() if "invasion sequence" in line]
    assert len(told) == 2 and all("the same invasion sequence" in line for line in told)
    for line in told:
        for name in ("time_nd", "saturation"):
            within = float(line.split(f"{name} within ")[1].split()[0].rstrip(","))
            assert 0 < within < 1e-12 if name == "time_nd" else within < 1e-12, line
