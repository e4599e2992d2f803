"""Bad inputs give one ``error:`` line and exit 2; the figures of merit on known series."""

from __future__ import annotations

import json
import subprocess
import sys

import h5py
import numpy as np
import pytest

from val_helpers import REPO, run_validation
from validation.cli import main
from validation.inputs import H5Input, open_input
from validation.metrics import volume_balance_error


@pytest.fixture(scope="module")
def small_result(tmp_path_factory):
    """A real netmodel result (4 x 4 pores, paper mechanics, to breakthrough)."""
    out = tmp_path_factory.mktemp("small") / "small.h5"
    proc = subprocess.run([sys.executable, "-m", "netmodel", "run", "--out", str(out),
                           "--set", "network.nx=4", "--set", "network.ny=4",
                           "--set", "boundary_layer.rows=4", "--set", "mechanics.model=paper"],
                          capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    return out


def _one_error_line(proc):
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: ")
    assert "Traceback" not in proc.stderr
    return lines[0]


def test_missing_input_subprocess(tmp_path):
    line = _one_error_line(run_validation("report", "--out", str(tmp_path / "r"),
                                          str(tmp_path / "nope.h5")))
    assert "does not exist" in line
    assert not (tmp_path / "r" / "index.html").exists()


def test_truncated_result_subprocess(tmp_path, small_result):
    bad = tmp_path / "truncated.h5"
    bad.write_bytes(small_result.read_bytes()[:4000])
    line = _one_error_line(run_validation("report", "--out", str(tmp_path / "r"), str(bad)))
    assert "truncated.h5" in line


def _make(tmp_path, kind, small_result):
    p = tmp_path / f"{kind}.h5"
    if kind == "garbage":
        p.write_bytes(np.random.default_rng(0).bytes(500))
    elif kind == "empty":
        p.write_bytes(b"")
    elif kind == "foreign":
        with h5py.File(p, "w") as f:
            f["x"] = np.arange(3)
    elif kind == "no_series":
        with h5py.File(small_result, "r") as src, h5py.File(p, "w") as f:
            f.attrs["scene"] = src.attrs["scene"]
    elif kind == "short_series":
        with h5py.File(small_result, "r") as src, h5py.File(p, "w") as f:
            f.attrs["scene"] = src.attrs["scene"]
            f["series/time_nd"] = np.zeros(3)
            f["series/saturation"] = np.zeros(2)
            f["series/rate_nd"] = np.zeros(3)
    elif kind == "bad_scene":
        with h5py.File(p, "w") as f:
            f.attrs["scene"] = "[network\nnx = "
            f.create_group("series")
    elif kind == "unknown_format":
        with h5py.File(p, "w") as f:
            f.attrs["format"] = "something/9"
    elif kind == "dem_without_medium":
        with h5py.File(p, "w") as f:
            f.attrs["format"] = "dem_check.run/1"
    elif kind == "json":
        p = tmp_path / "manifest.json"
        p.write_text(json.dumps({"format": "other"}))
    elif kind == "bad_json":
        p = tmp_path / "manifest.json"
        p.write_text("{oops")
    elif kind == "manifest_missing_case":
        p = tmp_path / "manifest.json"
        p.write_text(json.dumps({"format": "validation.stability/1", "cases": [
            {"name": "a", "status": "finished", "result": "cases/a.h5"}]}))
    elif kind == "folder":
        p = tmp_path / "folder"
        p.mkdir()
    return p


@pytest.mark.parametrize("kind", ["garbage", "empty", "foreign", "no_series", "short_series",
                                  "bad_scene", "unknown_format", "dem_without_medium", "json",
                                  "bad_json", "manifest_missing_case", "folder"])
def test_bad_input_is_one_line(tmp_path, capsys, kind, small_result):
    bad = _make(tmp_path, kind, small_result)
    rc = main(["report", "--out", str(tmp_path / "r"), str(small_result), str(bad)])
    err = capsys.readouterr().err
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert bad.name in lines[0]


def test_out_is_a_file(tmp_path, capsys, small_result):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["report", "--out", str(f), str(small_result)]) == 2
    assert capsys.readouterr().err.startswith("error: ")


def test_no_inputs_and_bad_options(capsys):
    with pytest.raises(SystemExit) as e:
        main(["report", "--out", "x"])
    assert e.value.code == 2
    with pytest.raises(SystemExit) as e:
        main(["all", "--out", "x", "--jobs", "0"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert all(line.startswith("error: ") for line in err)


def test_classification_and_extract_roundtrip(tmp_path, small_result):
    res = open_input(small_result)
    assert isinstance(res, H5Input) and res.kind == "netmodel"
    s = res.ds("series/saturation")
    res.attrs("breakthrough")
    ext = res.write_extract(tmp_path / "x.h5")
    res.close()
    again = open_input(ext)
    assert again.kind == "netmodel"
    np.testing.assert_array_equal(again.ds("series/saturation"), s)
    assert again.attrs("breakthrough") and again.root_attrs["validation_source_sha256"]
    assert not again.has("network/throat_radius_vertical")  # not read, not copied
    again.close()


def _series_file(path, t, s, e):
    with h5py.File(path, "w") as f:
        f.attrs["scene"] = open_scene_text()
        f["series/time_nd"] = np.asarray(t, float)
        f["series/saturation"] = np.asarray(s, float)
        f["series/rate_nd"] = np.asarray(e, float)
    return path


def open_scene_text():
    from netmodel.scene import resolve_scene, scene_to_toml
    return scene_to_toml(resolve_scene(None, ["network.nx=2", "network.ny=2"]))


def test_volume_balance_error_on_known_series(tmp_path):
    # e~ = 0.1 from t~ 0 to 1, then 0.05 to t~ 3: 1 - S must be 0.1 and 0.2
    ok = _series_file(tmp_path / "ok.h5", [0, 1, 3], [1.0, 0.9, 0.8], [0.1, 0.05, 0.0])
    r = H5Input(ok)
    assert volume_balance_error(r) < 1e-15
    r.close()
    # S off by 1e-3 at the last event: relative error 1e-3 / 0.2
    bad = _series_file(tmp_path / "bad.h5", [0, 1, 3], [1.0, 0.9, 0.799], [0.1, 0.05, 0.0])
    r = H5Input(bad)
    assert volume_balance_error(r) == pytest.approx(1e-3 / 0.201, rel=1e-9, abs=0)
    r.close()


def test_real_result_balances(small_result):
    r = open_input(small_result)
    assert volume_balance_error(r) <= 1e-10
    r.close()
