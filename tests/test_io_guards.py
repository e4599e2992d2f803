"""Where results go: the target is checked before any work, nothing that is not a result is
ever replaced, and a write that fails (a full disk) is one line, exit 1, no temporary file,
the previous file kept."""

import contextlib
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from conftest import SMALL_ARGS, assert_error_line, run_cli

SMALL = SMALL_ARGS
ROOT = Path(__file__).resolve().parents[1]


@contextlib.contextmanager
def tmpfs(folder: Path, options: str):
    """A tmpfs mounted on ``folder`` (root only); the test is skipped where mount fails."""
    folder.mkdir(exist_ok=True)
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(folder)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {proc.stderr.strip()}")
    try:
        yield folder
    finally:
        subprocess.run(["umount", str(folder)], check=True)


# ------------------------------------------------------------------ disk full
def test_disk_full_during_the_write_keeps_the_previous_file(tmp_path):
    with tmpfs(tmp_path / "small", "size=48k") as disk:
        out = disk / "r.h5"
        first = run_cli("run", "--out", str(out), *SMALL)  # ~34 kB: fits
        assert first.returncode == 0, first.stderr
        before = out.read_bytes()
        # a 30 x 30 run with two snapshots is larger than what is left
        proc = run_cli("run", "--out", str(out), "--overwrite", "--set", "network.nx=30",
                       "--set", "network.ny=30", *SMALL[4:], "--set",
                       "output.snapshots=[0.9, 0.8]")
        assert_error_line(proc, 1, "No space left on device", str(out))
        assert os.listdir(disk) == ["r.h5"]  # no temporary file left
        assert out.read_bytes() == before


def test_atomic_text_on_a_full_disk_is_a_write_error(tmp_path):
    from netmodel.errors import WriteError
    from netmodel.results import atomic_text

    with tmpfs(tmp_path / "small", "size=8k") as disk:
        (disk / "t.txt").write_text("old")
        with pytest.raises(WriteError, match="No space left on device"):
            atomic_text(disk / "t.txt", "x" * 100_000)
        assert os.listdir(disk) == ["t.txt"]
        assert (disk / "t.txt").read_text() == "old"


# ------------------------------------------------------- checked before the run
def test_a_name_that_fits_gets_a_temporary_name_that_fits(tmp_path):
    limit = os.pathconf(tmp_path, "PC_NAME_MAX")
    name = "r" * (limit - 5) + ".h5"  # legal: NAME_MAX - 2 bytes
    out = tmp_path / name
    proc = run_cli("run", "--out", str(out), *SMALL)
    assert proc.returncode == 0, proc.stderr
    assert os.listdir(tmp_path) == [name]


def test_a_name_longer_than_name_max_is_refused_before_the_run(tmp_path):
    name = "r" * (os.pathconf(tmp_path, "PC_NAME_MAX") + 1)
    # -v would print an info line once the model is built: the error comes first
    proc = run_cli("-v", "run", "--out", str(tmp_path / name), *SMALL)
    assert_error_line(proc, 2, "--out", "NAME_MAX")
    assert os.listdir(tmp_path) == []


def test_a_read_only_mount_is_refused_before_the_run(tmp_path):
    with tmpfs(tmp_path / "ro", "ro,size=64k") as disk:
        proc = run_cli("-v", "run", "--out", str(disk / "r.h5"), *SMALL)
        assert_error_line(proc, 2, "--out", "Read-only file system")


def as_unprivileged(cmd):
    """``cmd`` without the capabilities that let root write anywhere (CAP_DAC_OVERRIDE,
    CAP_DAC_READ_SEARCH): file permissions then apply to it as to any user."""
    if os.geteuid() != 0:
        return cmd
    setpriv = shutil.which("setpriv")
    if setpriv is None:
        pytest.skip("setpriv (util-linux) is not installed")
    return [setpriv, "--bounding-set=-dac_override,-dac_read_search", *cmd]


def test_a_folder_the_user_cannot_write_is_refused_before_the_run(tmp_path):
    """--out in a 0555 folder, by a process that file permissions apply to: one line,
    exit 2, before the run (-v would print an info line once the model is built)."""
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    probe = subprocess.run(as_unprivileged([sys.executable, "-c",
                                            f"open({str(locked / 'x')!r}, 'w')"]),
                           capture_output=True, text=True)
    if probe.returncode == 0:
        (locked / "x").unlink()
        pytest.skip("file permissions do not apply to this process")
    proc = subprocess.run(as_unprivileged([sys.executable, "-m", "netmodel", "-v", "run",
                                           "--out", str(locked / "r.h5"), *SMALL]),
                          capture_output=True, text=True, timeout=120)
    assert_error_line(proc, 2, "--out", "Permission denied")
    assert os.listdir(locked) == []
    locked.chmod(0o755)


# ----------------------------------------------------------- never clobbered
def test_out_equal_to_the_scene_file_is_refused(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text("[network]\nnx = 10\nny = 10\n[boundary_layer]\nrows = 5\n")
    before = scene.read_bytes()
    proc = run_cli("run", str(scene), "--out", str(scene), "--overwrite")
    assert_error_line(proc, 2, "--out", "input file")
    assert scene.read_bytes() == before


def test_out_equal_to_the_pressure_file_is_refused(tmp_path):
    pressure = tmp_path / "p.npy"
    np.save(pressure, np.full((4, 4), -1e4))
    before = pressure.read_bytes()
    proc = run_cli("run", "--out", str(pressure), "--overwrite", "--set", "network.nx=4",
                   "--set", "network.ny=4", "--set", "run.mode=mechanics", "--set",
                   "mechanics.model=paper", "--set", f"run.pressure_file={pressure}")
    assert_error_line(proc, 2, "--out", "input file")
    assert pressure.read_bytes() == before


def test_a_fifo_is_never_replaced(tmp_path):
    fifo = tmp_path / "pipe.h5"
    os.mkfifo(fifo)
    proc = run_cli("run", "--out", str(fifo), "--overwrite", *SMALL)
    assert_error_line(proc, 2, "--out", "not a regular file")
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert os.listdir(tmp_path) == ["pipe.h5"]


def test_a_device_is_never_replaced(tmp_path):
    """A character device like /dev/null (made here: replacing the real one would break
    the machine when the check is missing)."""
    dev = tmp_path / "null"
    try:
        os.mknod(dev, 0o666 | stat.S_IFCHR, os.makedev(1, 3))
    except (PermissionError, OSError) as exc:
        pytest.skip(f"cannot make a device node here: {exc}")
    proc = run_cli("run", "--out", str(dev), "--overwrite", *SMALL)
    assert_error_line(proc, 2, "--out", "not a regular file")
    assert stat.S_ISCHR(os.lstat(dev).st_mode)
    from netmodel.errors import OutputError
    from netmodel.results import check_target

    with pytest.raises(OutputError, match="not a regular file"):
        check_target("/dev/null", overwrite=True)


@pytest.mark.parametrize("content", [b"precious notes", b""])
def test_a_file_that_is_not_a_result_is_never_replaced(tmp_path, content):
    out = tmp_path / "r.h5"
    out.write_bytes(content)
    proc = run_cli("run", "--out", str(out), "--overwrite", *SMALL)
    assert_error_line(proc, 2, "--out", "not a result file", "even with --overwrite")
    assert out.read_bytes() == content and os.listdir(tmp_path) == ["r.h5"]


def test_an_hdf5_file_that_is_not_a_result_is_never_replaced(tmp_path):
    out = tmp_path / "data.h5"
    with h5py.File(out, "w") as h5:
        h5["x"] = np.arange(3)
    before = out.read_bytes()
    proc = run_cli("run", "--out", str(out), "--overwrite", *SMALL)
    assert_error_line(proc, 2, "--out", "not a result file")
    assert out.read_bytes() == before


def test_a_result_is_replaced_with_overwrite(tmp_path):
    out = tmp_path / "r.h5"
    assert run_cli("run", "--out", str(out), *SMALL).returncode == 0
    proc = run_cli("run", "--out", str(out), "--overwrite", *SMALL, "--set", "disorder.seed=1")
    assert proc.returncode == 0, proc.stderr
    with h5py.File(out) as h5:
        assert "seed = 1" in h5.attrs["scene"]
    assert os.listdir(tmp_path) == ["r.h5"]


def test_dem_check_out_equal_to_its_source_is_refused(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text("[network]\nnx = 4\nny = 4\n")
    before = scene.read_bytes()
    proc = subprocess.run([sys.executable, "-m", "dem_check", "run", str(scene), "--out",
                           str(scene), "--overwrite"], capture_output=True, text=True,
                          timeout=120)
    assert_error_line(proc, 2, "--out", "input file")
    assert scene.read_bytes() == before
