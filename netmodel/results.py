"""HDF5 result files: written to a temporary file beside the target, renamed when whole.

Layout (documented in the README; names are a stable contract)::

    /                      attrs: scene (resolved TOML), netmodel_version, complete,
                                  stop_reason
    /series/time_nd        (n+1,)  t~ of each event; row 0 is the saturated state
    /series/saturation     (n+1,)  S just after each event
    /series/rate_nd        (n+1,)  e~ of the pattern just after each event
    /series/invaded_pore   (n+1,)  flat index j*nx+i of the pore emptied (-1 in row 0)
    /series/cluster_count  (n+1,)  liquid clusters just after each event
    /breakthrough          attrs: saturation, time_nd, rate_nd (absent without BT)
    /network/throat_radius_initial_vertical    (ny, nx)   m
    /network/throat_radius_initial_horizontal  (ny, nx-1) m
    /network/throat_radius_vertical            (ny, nx)   m, at the end of the run
    /network/throat_radius_horizontal          (ny, nx-1) m, at the end of the run
    /snapshots/<k>/liquid      (ny, nx) bool   attrs: kind, saturation, time_nd
    /snapshots/<k>/pressure    (ny, nx) Pa     liquid gauge pressure, 0 in air
    /snapshots/<k>/cluster     (ny, nx) int    cluster id, -1 in air
    /snapshots/<k>/front_depth (nx,)    int    deepest air row connected to the top, -1
    /final/liquid, /final/cluster              the pattern at the end of the run
    /timing                attrs: wall_time_s, vapour_solve_s, events, events_per_s
                           (wall-clock figures; the only non-deterministic part)
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

import h5py
import numpy as np

from . import __version__
from .drying import DryingResult


def write_group(parent, name: str, datasets: dict | None = None, attrs: dict | None = None,
                **dataset_options):
    """Create group ``name`` under ``parent`` holding ``datasets`` and ``attrs``."""
    group = parent.create_group(name)
    for key, values in (datasets or {}).items():
        group.create_dataset(key, data=values, **dataset_options)
    for key, value in (attrs or {}).items():
        group.attrs[key] = value
    return group


def _write(h5: h5py.File, result: DryingResult, scene_text: str) -> None:
    h5.attrs["scene"] = scene_text
    h5.attrs["netmodel_version"] = __version__
    h5.attrs["complete"] = bool(result.complete)
    h5.attrs["stop_reason"] = result.stop_reason
    write_group(h5, "series", result.series)
    if result.breakthrough is not None:
        write_group(h5, "breakthrough", attrs=result.breakthrough)
    write_group(h5, "network", result.network)
    snaps = h5.create_group("snapshots")
    for k, snap in enumerate(result.snapshots):
        g = write_group(snaps, str(k), attrs={"kind": snap.kind, "saturation": snap.saturation,
                                              "time_nd": snap.time_nd})
        g.create_dataset("liquid", data=snap.liquid, compression="gzip")
        g.create_dataset("pressure", data=snap.pressure)
        g.create_dataset("cluster", data=snap.cluster, compression="gzip")
        g.create_dataset("front_depth", data=snap.front_depth)
        for name, values in snap.extra.items():
            g.create_dataset(name, data=values)
    if result.mechanics:
        write_group(h5, "mechanics", result.mechanics, result.mechanics_flags)
    write_group(h5, "final", result.final, compression="gzip")
    write_group(h5, "timing", attrs=result.timing)


def _default_mode() -> int:
    """The permissions a plain ``open()`` would give a new file under the current umask."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


@contextlib.contextmanager
def atomic_h5(path: str | Path):
    """Open a temporary HDF5 file beside ``path``; on success it is closed and renamed to
    ``path``, on any error it is removed, so ``path`` is never a half-written file."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        with h5py.File(tmp, "w") as h5:
            yield h5
        os.chmod(tmp, _default_mode())  # mkstemp makes 0600; results are for sharing
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_result(path: str | Path, result: DryingResult, scene_text: str) -> Path:
    """Write a drying ``result`` to ``path`` atomically (see :func:`atomic_h5`)."""
    with atomic_h5(path) as h5:
        _write(h5, result, scene_text)
    return Path(path)


def read_series(path: str | Path) -> dict[str, np.ndarray]:
    """All ``/series`` arrays of a result file."""
    with h5py.File(path, "r") as h5:
        return {k: v[()] for k, v in h5["series"].items()}
