"""The memory a run needs, estimated from its scene before anything is built.

``python -m netmodel run`` refuses a scene whose estimate exceeds the machine's memory
(or ``--max-memory``) with one line that gives the estimate. The estimate is an upper
bound measured on this code (peak resident memory, Python 3.11, numpy 2, CHOLMOD):
1.2x the peak of whole 100 x 100 and 200 x 200 rigid runs, 1.1x that of a 100 x 100
`paper` run; its terms were fitted to model
builds and all-air factorisations of 10^4 .. 3.6 x 10^5 pores and of boundary layers up to
6000 cells wide.

Its terms (bytes), for n = nx * ny pores:

- :data:`BASE`: the interpreter and the imported libraries;
- :data:`PER_PORE`: the engine's arrays (topologies, radii, occupancy, clusters, interface);
- drying runs: the vapour solver's sparse Cholesky factor (~ 60 log2(n) bytes per unknown
  for the 2-D lattice; its low-rank update keeps only two 192 x 192 blocks), the
  dense condensed boundary layer (:data:`PER_BL_CELL_PAIR` x nx^2), the event records
  (:data:`PER_EVENT`, at most n events) and the snapshots;
- mechanics: :data:`MECHANICS_PER_PORE` per model (newton_2d keeps a sparse 2-D tangent
  and its factorisation);
- writing: the result arrays and the in-memory file image.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

from .errors import NetmodelError

KiB, MiB, GiB, TiB = 1 << 10, 1 << 20, 1 << 30, 1 << 40

BASE = 100 * MiB
PER_PORE = 420
#: bytes per unknown and log2(unknowns) of the sparse Cholesky factor
FACTOR_PER_UNKNOWN_LOG = 60
#: the condensed boundary layer: a dense nx x nx block, its index arrays, its factor
PER_BL_CELL_PAIR = 120
#: one row of /series (and of the mechanics series) kept as Python objects
PER_EVENT = 500
#: one snapshot, per pore (occupancy, pressure, cluster, front; mechanics fields extra)
SNAPSHOT_PER_PORE = 80
SNAPSHOT_MECHANICS_PER_PORE = 80
MECHANICS_PER_PORE = {"rigid": 0, "paper": 150, "chain_exact": 150, "newton_2d": 6000}
#: the result arrays and the file image while a result is written
WRITE_PER_PORE = 100


class ResourceError(NetmodelError):
    """A scene that cannot fit in the memory allowed (bad input: exit 2)."""


def format_size(n: float) -> str:
    """Bytes as ``12.3 GiB``."""
    for unit, size in (("TiB", TiB), ("GiB", GiB), ("MiB", MiB), ("KiB", KiB)):
        if n >= size:
            return f"{n / size:.1f} {unit}"
    return f"{int(n)} B"


_UNITS = {"": 1, "b": 1, "k": KiB, "kib": KiB, "kb": 1000, "m": MiB, "mib": MiB,
          "mb": 1000**2, "g": GiB, "gib": GiB, "gb": 1000**3, "t": TiB, "tib": TiB,
          "tb": 1000**4}


def parse_size(text: str) -> int:
    """``8GiB``, ``8G`` (binary), ``8GB`` (decimal), ``512 MiB``, ``2e9`` (bytes) -> bytes.

    Raises ValueError with a one-line message.
    """
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([A-Za-z]*)\s*", text)
    unit = m.group(2).lower() if m else None
    if m is None or unit not in _UNITS:
        raise ValueError(f"--max-memory {text!r} is not a size; allowed: a number of bytes "
                         f"with an optional unit, e.g. 8GiB, 512MiB, 16G, 2e9")
    value = float(m.group(1)) * _UNITS[unit]
    if not (math.isfinite(value) and value >= 1):
        raise ValueError(f"--max-memory {text!r}; allowed: a size of at least 1 byte")
    return int(value)


def machine_memory() -> int | None:
    """The memory this process may use: physical memory, or a smaller cgroup limit."""
    sizes = []
    try:
        sizes.append(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        pass
    for limit in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            text = Path(limit).read_text().strip()
        except OSError:
            continue
        if text.isdigit():
            sizes.append(int(text))
    sizes = [s for s in sizes if s > 0]
    return min(sizes) if sizes else None


def estimate_memory(scene: dict) -> int:
    """Peak memory (bytes) a run of the resolved ``scene`` is estimated to need."""
    net = scene["network"]
    nx, ny = int(net["nx"]), int(net["ny"])
    n = nx * ny
    model = scene["mechanics"]["model"]
    mechanics = MECHANICS_PER_PORE.get(model, max(MECHANICS_PER_PORE.values()))
    deformable = model != "rigid"
    if scene["run"]["mode"] == "mechanics":
        return BASE + n * (PER_PORE + mechanics + WRITE_PER_PORE)
    unknowns = n + nx
    snapshots = len(scene["output"]["snapshots"]) + 1  # and the breakthrough one
    per_snapshot = SNAPSHOT_PER_PORE + (SNAPSHOT_MECHANICS_PER_PORE if deformable else 0)
    per_pore = (PER_PORE + mechanics + PER_EVENT + WRITE_PER_PORE
                + snapshots * 2 * per_snapshot)  # kept, and again while written
    vapour = unknowns * FACTOR_PER_UNKNOWN_LOG * max(1.0, math.log2(unknowns))
    return int(BASE + n * per_pore + vapour + PER_BL_CELL_PAIR * nx * nx)


def check_memory(scene: dict, limit: int | None = None) -> int:
    """Refuse (``ResourceError``, one line with the estimate) a scene whose estimate
    exceeds ``limit`` bytes (default: :func:`machine_memory`); return the estimate."""
    need = estimate_memory(scene)
    explicit = limit is not None
    limit = limit if explicit else machine_memory()
    if limit is not None and need > limit:
        net = scene["network"]
        where = (f"--max-memory {format_size(limit)}" if explicit
                 else f"the {format_size(limit)} of this machine")
        raise ResourceError(
            f"the scene needs about {format_size(need)} of memory (estimated for "
            f"network.nx x network.ny = {net['nx']} x {net['ny']} pores, mechanics.model = "
            f"{scene['mechanics']['model']!r}, {len(scene['output']['snapshots'])} "
            f"output.snapshots), more than {where}; allowed: a smaller scene, or "
            f"--max-memory SIZE to run it anyway")
    return need
