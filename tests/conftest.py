"""Shared helpers for the netmodel tests."""

import subprocess
import sys

import pytest

from netmodel.scene import resolve_scene


def small_scene(nx=20, ny=20, rows=20, lam=0.1, seed=0, **sets):
    """A resolved scene with the paper's constants on a smaller lattice."""
    overrides = [f"network.nx={nx}", f"network.ny={ny}", f"boundary_layer.rows={rows}",
                 f"disorder.lambda={lam}", f"disorder.seed={seed}"]
    overrides += [f"{k.replace('__', '.')}={v}" for k, v in sets.items()]
    return resolve_scene(None, overrides)


#: ``--set`` options of a 10 x 10 scene with 5 boundary-layer rows (runs in well under 1 s)
SMALL_ARGS = ["--set", "network.nx=10", "--set", "network.ny=10", "--set",
              "boundary_layer.rows=5"]


def assert_error_line(proc, code, *fragments):
    """``proc`` exited with ``code`` after exactly one ``error: ...`` line on stderr (no
    traceback) that contains every fragment; returns the line."""
    assert proc.returncode == code, (proc.returncode, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: ") and "Traceback" not in proc.stderr
    for f in fragments:
        assert f in lines[0], (f, lines[0])
    return lines[0]


def run_cli(*args, timeout=120, **kw):
    """Run ``python -m netmodel`` in a subprocess; returns CompletedProcess (text)."""
    return subprocess.run([sys.executable, "-m", "netmodel", *args], capture_output=True,
                          text=True, timeout=timeout, **kw)


@pytest.fixture
def scene_factory():
    return small_scene
