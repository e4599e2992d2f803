"""``netmodel sweep``: grids, stable names, atomic per-run files, resume, tables, Dask."""

import csv
import json
import math
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from netmodel import sweep as sw
from netmodel.errors import SceneError

from conftest import run_cli

BASE = """
[network]
nx = 8
ny = 8
[boundary_layer]
rows = 4
"""


def write(path, text):
    path.write_text(text)
    return path


def sweep_file(tmp_path, grid='"disorder.lambda" = [0.1, 0.3]\n', seeds="2", extra=""):
    return write(tmp_path / "s.toml",
                 BASE + extra + "[grid]\n" + grid + f"[realisations]\nseeds = {seeds}\n")


def read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


# ------------------------------------------------------------------ the file
def test_grid_is_the_product_and_names_are_sorted_and_stable(tmp_path):
    path = sweep_file(tmp_path, grid='"mechanics.model" = ["rigid", "paper"]\n'
                                     '"disorder.lambda" = [0.1, 0.3]\n', seeds="[4, 9]")
    s = sw.load_sweep(path)
    assert s.keys == ["mechanics.model", "disorder.lambda"]
    assert len(s.runs) == 2 * 2 * 2 and len(s.points) == 4
    names = {r.name for r in s.runs}
    assert "disorder.lambda=0.1__mechanics.model=paper__seed=9" in names
    run = next(r for r in s.runs if r.name == "disorder.lambda=0.3__mechanics.model=rigid__seed=4")
    assert run.scene["disorder"]["lambda"] == 0.3 and run.scene["disorder"]["seed"] == 4
    assert run.scene["network"]["nx"] == 8  # the base scene
    # key order in the file does not change the names
    swapped = sweep_file(tmp_path, grid='"disorder.lambda" = [0.1, 0.3]\n'
                                        '"mechanics.model" = ["rigid", "paper"]\n', seeds="[4, 9]")
    assert {r.name for r in sw.load_sweep(swapped).runs} == names


def test_array_of_grids_is_a_union_without_duplicates(tmp_path):
    path = write(tmp_path / "s.toml", BASE + """
[[grid]]
"disorder.lambda" = [0.1]
"grains.eps0" = [0.01, 0.05]
[[grid]]
"disorder.lambda" = [0.01, 0.1]
"grains.eps0" = [0.05]
[realisations]
seeds = 1
""")
    s = sw.load_sweep(path)
    assert sorted(r.name for r in s.runs) == [
        "disorder.lambda=0.01__grains.eps0=0.05__seed=0",
        "disorder.lambda=0.1__grains.eps0=0.01__seed=0",
        "disorder.lambda=0.1__grains.eps0=0.05__seed=0"]


def test_runs_start_seed_by_seed_across_the_grid(tmp_path):
    """A sweep stopped early must leave its points at the same seeds (paired statistics):
    the start order is every point's first seed, then every point's second, ..."""
    s = sw.load_sweep(sweep_file(tmp_path, seeds="[7, 2, 5]"))
    order = [(r.seed, dict(r.point)["disorder.lambda"]) for r in sw.run_order(s.runs)]
    assert order == [(7, 0.1), (7, 0.3), (2, 0.1), (2, 0.3), (5, 0.1), (5, 0.3)]


def test_base_scene_file_with_overrides(tmp_path):
    write(tmp_path / "base.toml", "[network]\nnx = 30\nny = 9\n")
    path = write(tmp_path / "s.toml", 'scene = "base.toml"\n[network]\nnx = 7\n'
                                      '[realisations]\nseeds = 1\n')
    (run,) = sw.load_sweep(path).runs
    assert (run.scene["network"]["nx"], run.scene["network"]["ny"]) == (7, 9)
    assert run.name == "seed=0"


@pytest.mark.parametrize("grid, seeds, message", [
    ('"disorder.lambda" = [0.1, 1.5]\n', "2",
     r"\[grid\] 'disorder.lambda' = 1.5: disorder.lambda = 1.5 is out of range; allowed: 0 <= lambda < 1"),
    ('"disorder.lamda" = [0.1]\n', "2", r"unknown scene key 'disorder.lamda'.*disorder.lambda"),
    ('"disorder.seed" = [1, 2]\n', "2", r"'disorder.seed' is not a grid key"),
    ('"disorder.lambda" = 0.1\n', "2", r"allowed: a non-empty list"),
    ('"mechanics.model" = ["rigid", "stiff"]\n', "2", r"'mechanics.model' = 'stiff'"),
    ('"disorder.lambda" = [0.1]\n', "0", r"realisations.seeds = 0; allowed: >= 1"),
    ('"disorder.lambda" = [0.1]\n', "[1, 1]", r"distinct"),
    # a combination that only fails as a point: r_bar (1 + lambda) must stay below a
    ('"disorder.lambda" = [0.9]\n"network.mean_throat_radius" = [5e-7, 9e-7]\n', "1",
     r"\[grid\] point disorder.lambda = 0.9, network.mean_throat_radius = 9e-07"),
])
def test_bad_sweeps_are_one_line_errors_before_anything_runs(tmp_path, grid, seeds, message):
    path = sweep_file(tmp_path, grid=grid, seeds=seeds)
    with pytest.raises(SceneError, match=message):
        sw.load_sweep(path)
    out = tmp_path / "out"
    proc = run_cli("sweep", str(path), "--out", str(out))
    assert proc.returncode == 2
    assert proc.stderr.startswith("error: ") and proc.stderr.count("\n") == 1, proc.stderr
    assert not out.exists()


# ---------------------------------------------------------- running, tables
def _datasets(path):
    out = {}
    with h5py.File(path) as h5:
        out["attrs"] = dict(h5.attrs)

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and not name.startswith("timing"):
                out[name] = obj[()]
        h5.visititems(visit)
    return out


def _assert_same_files(a, b):
    da, db = _datasets(a), _datasets(b)
    assert da.keys() == db.keys()
    for k in da:
        if k == "attrs":
            assert {x: str(v) for x, v in da[k].items()} == {x: str(v) for x, v in db[k].items()}
        else:
            np.testing.assert_array_equal(da[k], db[k], err_msg=k)


@pytest.fixture(scope="module")
def done_sweep(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sweep")
    path = sweep_file(tmp, grid='"disorder.lambda" = [0.1, 0.5]\n'
                                '"mechanics.model" = ["rigid", "paper"]\n', seeds="3",
                      extra="[grains]\neps0 = 0.01\n")
    out = tmp / "out"
    proc = run_cli("sweep", str(path), "--out", str(out), "--workers", "2", timeout=300)
    assert proc.returncode == 0, proc.stderr
    return path, out, proc


def test_one_atomic_result_file_per_run_and_a_summary_line(done_sweep):
    path, out, proc = done_sweep
    runs = sorted(p.name for p in (out / "runs").iterdir())
    assert len(runs) == 12 and all(n.endswith(".h5") for n in runs)  # no temp files
    assert "sweep: 12 of 12 runs complete (12 run now, 0 already done, 0 failed)" in proc.stdout
    manifest = json.loads((out / "sweep.json").read_text())
    assert sorted(f"{n}.h5" for n in manifest["runs"]) == runs
    # each file is the ordinary result of its scene, as `netmodel run` would write it
    from netmodel.scene import resolve_scene

    name = "disorder.lambda=0.5__mechanics.model=paper__seed=2"
    with h5py.File(out / "runs" / f"{name}.h5") as h5:
        scene = resolve_scene(out / "scenes" / f"{name}.toml")
        assert scene["disorder"]["seed"] == 2 and scene["mechanics"]["model"] == "paper"
        assert h5.attrs["complete"] and h5.attrs["scene"] == (out / "scenes" / f"{name}.toml").read_text()


def test_summary_rows_are_the_files_and_ensemble_their_mean_and_sem(done_sweep):
    import netmodel

    _, out, _ = done_sweep
    summary = read_csv(out / "summary.csv")
    assert len(summary) == 12
    for row in summary:
        r = netmodel.load(out / "runs" / f"{row['run']}.h5")
        assert float(row["S_BT"]) == r.breakthrough["saturation"]
        assert float(row["t_BT"]) == r.breakthrough["time_nd"]
        assert int(row["events"]) == r.events
        assert row["disorder.lambda"] == repr(r.scene["disorder"]["lambda"])
        assert int(row["seed"]) == r.scene["disorder"]["seed"]
    ensemble = read_csv(out / "ensemble.csv")
    assert len(ensemble) == 4
    for point in ensemble:
        members = [float(r["S_BT"]) for r in summary
                   if r["disorder.lambda"] == point["disorder.lambda"]
                   and r["mechanics.model"] == point["mechanics.model"]]
        assert int(point["n"]) == len(members) == 3
        assert float(point["S_BT_mean"]) == pytest.approx(sum(members) / 3, rel=1e-14, abs=0)
        mean = sum(members) / 3
        sem = math.sqrt(sum((x - mean) ** 2 for x in members) / 2 / 3)
        assert float(point["S_BT_sem"]) == pytest.approx(sem, rel=1e-12, abs=0)


def test_rerun_skips_complete_files_and_redoes_missing_and_incomplete_ones(done_sweep):
    path, out, _ = done_sweep
    runs = sorted((out / "runs").iterdir())
    missing, partial, kept = runs[0], runs[1], runs[2]
    missing.unlink()
    with h5py.File(partial, "a") as h5:
        h5.attrs["complete"] = False
    kept_mtime = kept.stat().st_mtime_ns
    proc = run_cli("sweep", str(path), "--out", str(out), "--resume", timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "(2 run now, 10 already done, 0 failed)" in proc.stdout
    assert missing.exists() and kept.stat().st_mtime_ns == kept_mtime
    with h5py.File(partial) as h5:
        assert h5.attrs["complete"]


def test_a_changed_sweep_may_only_add_points(done_sweep, tmp_path):
    path, out, _ = done_sweep
    text = path.read_text()
    other = write(tmp_path / "other.toml", text.replace("nx = 8", "nx = 9"))
    proc = run_cli("sweep", str(other), "--out", str(out))
    assert proc.returncode == 2 and "another base scene (network.nx: 8 -> 9)" in proc.stderr
    fewer = write(tmp_path / "fewer.toml", text.replace("seeds = 3", "seeds = 2"))
    proc = run_cli("sweep", str(fewer), "--out", str(out))
    assert proc.returncode == 2 and "drops 4 of the folder's runs" in proc.stderr
    more = write(tmp_path / "more.toml", text.replace("seeds = 3", "seeds = 4"))
    proc = run_cli("sweep", str(more), "--out", str(out), timeout=300)
    assert proc.returncode == 0 and "(4 run now, 12 already done" in proc.stdout
    assert len(read_csv(out / "summary.csv")) == 16


def test_a_failing_run_loses_only_itself(tmp_path):
    path = sweep_file(tmp_path, seeds="2")
    sweep = sw.load_sweep(path)
    out = tmp_path / "out"
    sw.prepare_folder(sweep, out, resume=False)
    victim = sweep.runs[1].name

    class Crashing(sw.LocalPool):
        def run(self, tasks, on_done):
            tasks = [(n, [sys.executable, "-c", "import os; os.kill(os.getpid(), 9)"]
                      if n == victim else c) for n, c in tasks]
            super().run(tasks, on_done)

    done, skipped, failed = sw.execute(sweep, out, Crashing(2), echo=lambda s: None)
    assert (done, skipped, failed) == (3, 0, 1)
    assert not (out / "runs" / f"{victim}.h5").exists()
    assert (out / "logs" / f"{victim}.log").exists()
    sw.rebuild_tables(out)
    rows = {r["run"]: r for r in read_csv(out / "summary.csv")}
    assert rows[victim]["complete"] == "false" and rows[victim]["stop_reason"] == "not run"
    assert sum(r["complete"] == "true" for r in rows.values()) == 3


def test_sigint_stops_the_sweep_and_a_rerun_finishes_it(tmp_path):
    path = sweep_file(tmp_path, seeds="6", extra="")
    path.write_text(path.read_text().replace("nx = 8\nny = 8", "nx = 40\nny = 40")
                    .replace("rows = 4", "rows = 40"))
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "netmodel", "sweep", str(path), "--out",
                             str(out), "--workers", "1"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not list(out.glob("runs/*.h5")):  # the first run is written: the sweep is going
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "run the same command again to continue" in err and "Traceback" not in err
    assert not [p for p in (out / "runs").iterdir() if p.suffix != ".h5"]  # no temp files
    proc = run_cli("sweep", str(path), "--out", str(out), timeout=300)
    assert proc.returncode == 0 and "12 of 12 runs complete" in proc.stdout


# --------------------------------------------------------------------- Dask
def test_dask_cluster_gives_the_same_files_as_the_local_pool(done_sweep, tmp_path):
    distributed = pytest.importorskip("distributed")
    path, out, _ = done_sweep
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        dask_out = tmp_path / "dask"
        proc = run_cli("sweep", str(path), "--out", str(dask_out), "--dask",
                       cluster.scheduler_address, timeout=300)
    assert proc.returncode == 0, proc.stderr
    local = {p.name for p in (out / "runs").iterdir()}
    remote = {p.name for p in (dask_out / "runs").iterdir()}
    assert remote <= local and len(remote) == 12
    for name in remote:
        _assert_same_files(out / "runs" / name, dask_out / "runs" / name)


def test_dask_address_that_answers_nothing_is_one_error(tmp_path):
    pytest.importorskip("distributed")
    path = sweep_file(tmp_path, seeds="1")
    proc = run_cli("sweep", str(path), "--out", str(tmp_path / "o"), "--dask",
                   "tcp://127.0.0.1:9", timeout=120)
    assert proc.returncode == 2 and proc.stderr.startswith("error: --dask")
    assert proc.stderr.count("\n") == 1, proc.stderr


def test_a_file_written_before_a_key_existed_still_counts_as_complete(tmp_path):
    """A result whose stored scene lacks a key added since (here: one key removed from
    the text) resolves with that key at its default: the same run, not redone. A stored
    scene that differs in a value is redone."""
    path = sweep_file(tmp_path, seeds="2")
    out = tmp_path / "out"
    assert run_cli("sweep", str(path), "--out", str(out), timeout=300).returncode == 0
    runs = sorted((out / "runs").iterdir())
    with h5py.File(runs[0], "a") as h5:
        h5.attrs["scene"] = h5.attrs["scene"].replace("pressure_area_factor = 1.0\n", "")
    with h5py.File(runs[1], "a") as h5:
        h5.attrs["scene"] = h5.attrs["scene"].replace("pressure_area_factor = 1.0\n",
                                                      "pressure_area_factor = 2.0\n")
    proc = run_cli("sweep", str(path), "--out", str(out), timeout=300)
    assert proc.returncode == 0 and "(1 run now, 3 already done" in proc.stdout, proc.stdout


# ------------------------------------------------------------ run environment
_PRINT_THREADS = [sys.executable, "-c", "import os; print(' '.join(os.environ.get(n, '-') "
                  "for n in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS')))"]


def test_a_run_gets_single_threaded_libraries_unless_the_user_set_them(monkeypatch):
    """Runs of a sweep go in parallel, one per core: each run's environment pins the BLAS /
    OpenMP / MKL thread pools to 1 (their threads would compete with the other runs), but
    a value the user exported is passed on as it is. Both ways a run starts (the local
    pool and the Dask task) read it from the environment of the process that starts it."""
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    monkeypatch.delenv("MKL_NUM_THREADS", raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    outcomes = []
    sw.LocalPool(1).run([("probe", _PRINT_THREADS)], outcomes.append)
    assert [(o.code, o.stdout.split()) for o in outcomes] == [(0, ["1", "3", "1"])]
    code, out, _ = sw.run_task(_PRINT_THREADS)
    assert (code, out.split()) == (0, ["1", "3", "1"])
    assert sw.run_environment({"OPENBLAS_NUM_THREADS": "2"})["OPENBLAS_NUM_THREADS"] == "2"


def test_a_sweeps_runs_analyse_on_their_own_thread_unless_the_user_asks(monkeypatch):
    """The early symbolic analysis (a thread of its own per exact deformable run) is off in
    a sweep's runs where they fill the cores (a Dask task, whose worker count is the
    cluster's; a local pool of more than half the cores), on where a local pool leaves
    each run a spare core; a user's NETMODEL_WORK_AHEAD is kept."""
    probe = [sys.executable, "-c",
             "import netmodel.vapour as v; print(v.WORK_AHEAD)"]
    monkeypatch.delenv("NETMODEL_WORK_AHEAD", raising=False)
    assert subprocess.run(probe, capture_output=True, text=True).stdout.split() == ["True"]
    monkeypatch.setattr(sw.os, "cpu_count", lambda: 4)
    for user, full, spare in ((None, "False", "True"), ("1", "True", "True"),
                              ("0", "False", "False")):
        if user is not None:
            monkeypatch.setenv("NETMODEL_WORK_AHEAD", user)
        for workers, seen in ((3, full), (2, spare)):
            outcomes = []
            sw.LocalPool(workers).run([("probe", probe)], outcomes.append)
            assert [(o.code, o.stdout.split()) for o in outcomes] == [(0, [seen])]
        assert sw.run_task(probe)[1].split() == [full]
