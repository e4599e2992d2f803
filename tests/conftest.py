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


def run_cli(*args, timeout=120, **kw):
    """Run ``python -m netmodel`` in a subprocess; returns CompletedProcess (text)."""
    return subprocess.run([sys.executable, "-m", "netmodel", *args], capture_output=True,
                          text=True, timeout=timeout, **kw)


@pytest.fixture
def scene_factory():
    return small_scene
