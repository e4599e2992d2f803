"""The result of a run, in memory: what the engine returns, the writer writes, ``load`` reads.

Its parts are named as in the result file (:mod:`netmodel.schema`): ``result.series`` is
``/series``, ``result.mechanics`` is ``/mechanics``, and so on. Mappings allow both
``result.series["time_nd"]`` and ``result.series.time_nd``.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field

import numpy as np

from .drying import Snapshot
from .scene import Scene


def pack_state(state: dict[str, np.ndarray]) -> np.ndarray:
    """Named arrays as one uint8 array (an uncompressed ``.npz`` archive, no pickles)."""
    buffer = io.BytesIO()
    np.savez(buffer, **state)
    return np.frombuffer(buffer.getvalue(), dtype=np.uint8)


def unpack_state(data: np.ndarray) -> dict[str, np.ndarray]:
    """The inverse of :func:`pack_state` (object arrays refused)."""
    with np.load(io.BytesIO(np.asarray(data, dtype=np.uint8).tobytes()),
                 allow_pickle=False) as archive:
        return {name: archive[name] for name in archive.files}


def nest(prefix: str, state: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """A part's named arrays under ``prefix.`` in a larger state (see :func:`part`)."""
    return {f"{prefix}.{name}": value for name, value in state.items()}


def part(prefix: str, state: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The arrays :func:`nest` put under ``prefix.``, with their own names."""
    start = len(prefix) + 1
    return {name[start:]: value for name, value in state.items()
            if name.startswith(prefix + ".")}


class Record(dict):
    """A dict of named fields that also reads them as attributes (``r.time_nd``)."""

    def __getattr__(self, name):
        try:
            return self[name]
        except KeyError:
            raise AttributeError(f"no field {name!r}; fields: {', '.join(self)}") from None


@dataclass
class Result:
    """One run's result (SI units; dimensionless outputs carry ``_nd``).

    scene: the :class:`~netmodel.scene.Scene` that was run; run_mode: ``drying`` or
    ``mechanics``; complete: the run finished; stop_reason: see the schema.
    series: ``/series`` (n+1 rows); breakthrough: ``/breakthrough`` attributes or None;
    snapshots: in time order; network: ``/network`` radii; final: ``/final`` pattern;
    mechanics: ``/mechanics`` fields; mechanics_flags: ``/mechanics`` attributes;
    input_pressure: the loads of a mechanics-only run; timing: ``/timing`` (wall clock).
    """

    scene: Scene
    run_mode: str = "drying"
    complete: bool = False
    stop_reason: str = "interrupted"
    series: Record = field(default_factory=Record)
    breakthrough: Record | None = None
    snapshots: list[Snapshot] = field(default_factory=list)
    network: Record = field(default_factory=Record)
    final: Record = field(default_factory=Record)
    mechanics: Record = field(default_factory=Record)
    mechanics_flags: Record = field(default_factory=Record)
    input_pressure: np.ndarray | None = None
    timing: Record = field(default_factory=Record)
    version: str = ""
    #: an interrupted drying run's engine state after its last event (``/resume``), else None
    resume_state: dict[str, np.ndarray] | None = None

    @property
    def events(self) -> int:
        """Events recorded (0 for a mechanics-only run)."""
        return max(len(self.series.get("time_nd", ())) - 1, 0)

    def snapshot(self, kind: str = "breakthrough") -> Snapshot | None:
        """The first snapshot of ``kind`` (``breakthrough`` or ``saturation``), or None."""
        return next((s for s in self.snapshots if s.kind == kind), None)

    # ------------------------------------------------------------- schema paths
    def to_fields(self) -> dict[str, object]:
        """Every field as ``{schema path: value}`` (see :mod:`netmodel.schema`)."""
        from . import __version__

        out: dict[str, object] = {
            "/@scene": self.scene.to_toml(), "/@netmodel_version": self.version or __version__,
            "/@run_mode": self.run_mode, "/@complete": bool(self.complete),
            "/@stop_reason": self.stop_reason,
        }
        for group, values in (("series", self.series), ("network", self.network),
                              ("final", self.final), ("mechanics", self.mechanics)):
            for name, value in values.items():
                out[f"/{group}/{name}"] = value
        for group, values in (("breakthrough", self.breakthrough or {}),
                              ("mechanics", self.mechanics_flags), ("timing", self.timing)):
            for name, value in values.items():
                out[f"/{group}@{name}"] = value
        if self.input_pressure is not None:
            out["/input/pressure"] = self.input_pressure
        if self.resume_state is not None:
            out["/resume/state"] = pack_state(self.resume_state)
            out["/resume@events"] = self.events
        for k, snap in enumerate(self.snapshots):
            g = f"/snapshots/{k}"
            out.update({f"{g}@kind": snap.kind, f"{g}@saturation": float(snap.saturation),
                        f"{g}@time_nd": float(snap.time_nd), f"{g}/liquid": snap.liquid,
                        f"{g}/pressure": snap.pressure, f"{g}/cluster": snap.cluster,
                        f"{g}/front_depth": snap.front_depth})
            for name, value in snap.extra.items():
                out[f"{g}/{name}"] = value
        return out

    @classmethod
    def from_fields(cls, fields: dict[str, object]) -> "Result":
        """The inverse of :meth:`to_fields` (fields as read from a file)."""
        res = cls(scene=Scene.from_toml(str(fields["/@scene"]), "result file"),
                  run_mode=str(fields.get("/@run_mode", "drying")),
                  complete=bool(fields.get("/@complete", False)),
                  stop_reason=str(fields.get("/@stop_reason", "")),
                  version=str(fields.get("/@netmodel_version", "")))
        snaps: dict[int, dict] = {}
        for path, value in fields.items():
            if path.startswith("/snapshots/"):
                rest = path[len("/snapshots/"):]
                k, _, name = rest.partition("/") if "/" in rest.split("@")[0] \
                    else rest.partition("@")
                snaps.setdefault(int(k), {})[name] = value
                continue
            group, attr = (path.split("@", 1) + [None])[:2] if "@" in path else (path, None)
            if attr is not None:
                target = {"/breakthrough": "breakthrough", "/mechanics": "mechanics_flags",
                          "/timing": "timing"}.get(group)
                if target == "breakthrough" and res.breakthrough is None:
                    res.breakthrough = Record()
                if target is not None:
                    getattr(res, target)[attr] = value.item() if hasattr(value, "item") \
                        else value
                continue
            parts = path.strip("/").split("/", 1)
            if path == "/resume/state":
                res.resume_state = unpack_state(value)
            elif parts[0] == "input" and parts[1] == "pressure":
                res.input_pressure = value
            elif parts[0] in ("series", "network", "final", "mechanics"):
                getattr(res, parts[0])[parts[1]] = value
        for k in sorted(snaps):
            d = snaps[k]
            base = {"kind", "saturation", "time_nd", "liquid", "pressure", "cluster",
                    "front_depth"}
            res.snapshots.append(Snapshot(
                str(d["kind"]), float(d["saturation"]), float(d["time_nd"]), d["liquid"],
                d["pressure"], d["cluster"], d["front_depth"],
                {n: v for n, v in d.items() if n not in base}))
        return res
