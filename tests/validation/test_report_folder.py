"""``validation report --out DIR`` rebuilds only what it wrote: a data/ folder or an
index.html that it did not write is refused (one line, exit 2), never deleted."""

from __future__ import annotations

import subprocess
import sys

import h5py
import numpy as np
import pytest

from val_helpers import REPO
from validation.cli import main


@pytest.fixture(scope="module")
def small_result(tmp_path_factory):
    """A real netmodel result (4 x 4 pores, rigid, to breakthrough)."""
    out = tmp_path_factory.mktemp("small") / "small.h5"
    proc = subprocess.run([sys.executable, "-m", "netmodel", "run", "--out", str(out),
                           "--set", "network.nx=4", "--set", "network.ny=4",
                           "--set", "boundary_layer.rows=4"],
                          capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    return out


def one_error_line(capsys, *fragments) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    for f in fragments:
        assert f in lines[0], (f, lines[0])
    return lines[0]


def test_a_data_folder_it_did_not_write_is_not_deleted(tmp_path, capsys, small_result):
    out = tmp_path / "r"
    (out / "data").mkdir(parents=True)
    precious = out / "data" / "measurements.csv"
    precious.write_text("t,S\n0,1\n")
    assert main(["report", "--out", str(out), str(small_result)]) == 2
    one_error_line(capsys, "data/", "measurements.csv")
    assert precious.read_text() == "t,S\n0,1\n"
    assert not (out / "index.html").exists()


def test_an_hdf5_file_that_is_no_extract_is_not_deleted(tmp_path, capsys, small_result):
    out = tmp_path / "r"
    (out / "data" / "stability").mkdir(parents=True)
    with h5py.File(out / "data" / "stability" / "mine.h5", "w") as h5:
        h5["x"] = np.arange(3)
    assert main(["report", "--out", str(out), str(small_result)]) == 2
    one_error_line(capsys, "stability/mine.h5")
    assert (out / "data" / "stability" / "mine.h5").exists()


def test_an_index_html_it_did_not_write_is_not_replaced(tmp_path, capsys, small_result):
    out = tmp_path / "r"
    out.mkdir()
    (out / "index.html").write_text("<html>my homepage</html>")
    assert main(["report", "--out", str(out), str(small_result)]) == 2
    one_error_line(capsys, "index.html")
    assert (out / "index.html").read_text() == "<html>my homepage</html>"


def test_all_refuses_such_a_folder_before_any_job(tmp_path, capsys):
    out = tmp_path / "r"
    (out / "data").mkdir(parents=True)
    (out / "data" / "notes.txt").write_text("keep")
    work = tmp_path / "work"
    assert main(["all", "--out", str(out), "--quick", "--no-dem", "--work", str(work)]) == 2
    one_error_line(capsys, "notes.txt")
    assert not work.exists() or not any(work.iterdir())
    assert (out / "data" / "notes.txt").read_text() == "keep"


def test_its_own_folder_is_rebuilt(tmp_path, capsys, small_result):
    out = tmp_path / "r"
    assert main(["report", "--out", str(out), str(small_result)]) == 0
    first = sorted(p.name for p in (out / "data").iterdir())
    assert first  # the extract
    assert main(["report", "--out", str(out), str(small_result)]) == 0
    assert sorted(p.name for p in (out / "data").iterdir()) == first
