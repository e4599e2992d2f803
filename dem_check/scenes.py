"""DEM scenes from netmodel scenes and result files: the medium, the loads, the YADE problems.

A netmodel scene (TOML) or result file (HDF5) fixes the medium: nx x ny pores, a (half the
lattice spacing, m), R (m, must equal a, as in netmodel's deformable scenes), E (Pa),
eps0, gamma (N/m) and r_bar (m). Two kinds of YADE scene are built from it, both
frictionless Hertz (``young = 2E``, ``poisson = 0``: exactly f = (4/3) sqrt(R/2) E h^{3/2}),
with every contact pre-compressed by h0 = eps0 2a and loaded by exactly the particle forces
netmodel computes from the same pore pressures (``Lattice.pressure_forces``):

* ``"lattice"``: the spec §1 lattice in one layer, the outer ring of particles blocked
  wall-normal (:func:`dem_check.packing.lattice_problem`);
* ``"chains"``: every particle row alone (an x-chain, blocked in y) and every column alone
  (a y-chain, blocked in x), i.e. exactly the decoupled-chain kinematics of the paper's
  model (:func:`dem_check.packing.chain_problems`, one YADE scene per direction).

Loads (pore gauge pressures, (ny, nx) Pa, liquid < 0, air 0):

* ``"finger"``: liquid everywhere at p = -gamma 2 / r_bar except an air finger from the top
  (column nx // 2, rows 0 .. ny//2 - 1); the two particles at its tip are pulled apart;
* ``"random"``: every pore liquid, p uniform in [-gamma 2 / r_bar, 0] (flat to critical
  menisci of the mean throat), seeded;
* ``"pressure_file"``: a mechanics scene's ``run.pressure_file``;
* ``"snapshot"``: ``/snapshots/<k>/pressure`` of a netmodel drying result (or
  ``/input/pressure`` of a mechanics result).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from netmodel.medium import Medium as NetmodelMedium

from .errors import InputError
from .packing import DemProblem, chain_problems, lattice_problem

__all__ = [
    "SCENE_KINDS", "SYNTHETIC_LOADS", "Medium", "Load", "Source", "finger_pressure",
    "random_pressure", "synthetic_load", "load_source", "dem_problems", "resolve_scene_text",
]

SCENE_KINDS = ("lattice", "chains")
SYNTHETIC_LOADS = ("finger", "random")


@dataclass(frozen=True)
class Medium(NetmodelMedium):
    """netmodel's :class:`~netmodel.medium.Medium`, checked for the DEM cross-check.

    The YADE packing needs touching spheres at the lattice spacing (R = a) and a
    pre-strain in (0, 1); anything else is an :class:`InputError` naming the key.
    """

    def __post_init__(self):
        if abs(self.R - self.a) > 1e-9 * self.a:
            raise InputError(
                f"grains.radius = {self.R!r} must equal lattice_spacing / 2 = {self.a!r} m for "
                f"the DEM cross-check (netmodel's contacts touch at the lattice spacing 2a)")
        if not (0.0 < self.eps0 < 1.0):
            raise InputError(f"grains.eps0 = {self.eps0!r} must be in (0, 1)")


@dataclass
class Load:
    """Pore gauge pressures (ny, nx) Pa and where they came from (``attrs`` for HDF5)."""

    name: str
    pressure: np.ndarray
    attrs: dict = field(default_factory=dict)


@dataclass
class Source:
    """A medium and a load, read from a scene or result file.

    stored: the netmodel mechanics stored in a result file for this load (``model``,
    ``displacement`` (ny+1, nx+1, 2) m, ``overlap_horizontal``, ``overlap_vertical``), or
    None. For a drying run it is the state the coupled run reached along its event path;
    only breakthrough snapshots (taken right after the event's mechanics solve) and
    mechanics-only results pair it with the stored pressure.
    """

    path: str | None
    source_type: str  # "scene" | "result"
    scene: dict
    scene_text: str
    medium: Medium
    load: Load
    stored: dict | None = None


def finger_pressure(nx: int, ny: int, pressure: float, column: int | None = None,
                    depth: int | None = None) -> np.ndarray:
    """(ny, nx) Pa: liquid at ``pressure`` (< 0) except an air finger (p = 0) in ``column``
    (default nx // 2) from the top down to row ``depth - 1`` (default depth ny // 2, >= 1)."""
    column = nx // 2 if column is None else int(column)
    depth = max(1, ny // 2) if depth is None else int(depth)
    if not 0 <= column < nx:
        raise ValueError(f"finger column {column} must be in 0..{nx - 1}")
    if not 1 <= depth <= ny:
        raise ValueError(f"finger depth {depth} must be in 1..{ny}")
    p = np.full((ny, nx), float(pressure))
    p[:depth, column] = 0.0
    return p


def random_pressure(nx: int, ny: int, low: float, high: float = 0.0,
                    seed: int = 0) -> np.ndarray:
    """(ny, nx) Pa, uniform in [low, high] (low < high <= 0), numpy default_rng(seed)."""
    if not low < high <= 0:
        raise ValueError(f"random pressure range [{low}, {high}] must satisfy low < high <= 0 Pa")
    return np.random.default_rng(seed).uniform(low, high, size=(ny, nx))


def synthetic_load(medium: Medium, name: str, seed: int = 0, scale: float = 1.0) -> Load:
    """The ``finger`` or ``random`` load of ``medium`` at ``scale`` x 2 gamma / r_bar."""
    pc = scale * medium.capillary_pressure
    if name == "finger":
        p = finger_pressure(medium.nx, medium.ny, -pc)
        attrs = dict(pressure_liquid=-pc, finger_column=medium.nx // 2,
                     finger_depth=max(1, medium.ny // 2))
    elif name == "random":
        p = random_pressure(medium.nx, medium.ny, -pc, 0.0, seed)
        attrs = dict(pressure_low=-pc, pressure_high=0.0, seed=seed)
    else:
        raise InputError(f"--load {name!r} is not a synthetic load; allowed: "
                         f"{', '.join(SYNTHETIC_LOADS)}")
    attrs["scale"] = scale
    return Load(name=name, pressure=p, attrs=attrs)


# ----------------------------------------------------------------------- sources
def _netmodel_error():
    from netmodel.errors import NetmodelError
    return NetmodelError


def _resolve(path: str | None, overrides=()) -> dict:
    from netmodel.scene import resolve_scene
    try:
        return resolve_scene(path, list(overrides))
    except _netmodel_error() as exc:
        raise InputError(str(exc)) from None


def resolve_scene_text(text: str, origin: str) -> dict:
    """Resolve the TOML text stored in a result file (attr ``scene``) as netmodel would."""
    from netmodel.scene import resolve_scene_text as resolve

    try:
        return resolve(text, f"{origin}: its 'scene' attribute")
    except _netmodel_error() as exc:
        raise InputError(f"{origin}: stored scene is invalid: {exc}") from None


def _scene_text(scene: dict) -> str:
    from netmodel.scene import scene_to_toml
    return scene_to_toml(scene)


def _snapshot_label(group) -> str:
    kind = group.attrs.get("kind", "?")
    s = group.attrs.get("saturation", float("nan"))
    return f"{kind}, S = {float(s):.4f}"


def _read_result(path: str, snapshot: int | None):
    import h5py
    try:
        h5 = h5py.File(path, "r")
    except OSError as exc:
        raise InputError(f"{path!r} cannot be read as HDF5: {exc}") from None
    with h5:
        if "scene" not in h5.attrs:
            raise InputError(f"{path!r} is HDF5 but not a netmodel result file "
                             f"(no 'scene' attribute)")
        text = h5.attrs["scene"]
        text = text.decode() if isinstance(text, bytes) else str(text)
        scene = resolve_scene_text(text, repr(path))
        nx, ny = scene["network"]["nx"], scene["network"]["ny"]
        stored = None
        if "snapshots" in h5 and len(h5["snapshots"]):
            snaps = h5["snapshots"]
            keys = sorted(snaps.keys(), key=lambda k: int(k) if k.isdigit() else 1 << 30)
            loaded = [k for k in keys if "pressure" in snaps[k]
                      and np.any(snaps[k]["pressure"][()] != 0)]
            listing = "; ".join(f"{k} ({_snapshot_label(snaps[k])})" for k in keys)
            if snapshot is None:
                # The breakthrough snapshot, unless its pressures are all zero (right after
                # the BT burst a cluster's deficit can go negative: flat menisci, spec §3);
                # then the latest snapshot that loads the lattice.
                kinds = {k: snaps[k].attrs.get("kind", "") for k in keys}
                bt = [k for k in loaded if kinds[k] == "breakthrough"]
                if bt:
                    pick = bt[0]
                elif loaded:
                    pick = loaded[-1]
                else:
                    raise InputError(f"{path!r}: every snapshot has zero pressure everywhere "
                                     f"(nothing loads the lattice); snapshots: {listing}")
            else:
                pick = str(snapshot)
                if pick not in snaps:
                    raise InputError(f"--snapshot {snapshot} does not exist in {path!r}; "
                                     f"snapshots: {listing}")
                if pick not in loaded and "pressure" in snaps[pick]:
                    raise InputError(f"--snapshot {snapshot} of {path!r} has zero pressure "
                                     f"everywhere (flat menisci): nothing loads the lattice; "
                                     f"snapshots with loads: {', '.join(loaded) or 'none'}")
            g = snaps[pick]
            if "pressure" not in g:
                raise InputError(f"{path!r}: snapshot {pick} has no 'pressure' dataset")
            pressure = g["pressure"][()]
            attrs = dict(snapshot=int(pick), snapshot_kind=str(g.attrs.get("kind", "")),
                         saturation=float(g.attrs.get("saturation", np.nan)),
                         time_nd=float(g.attrs.get("time_nd", np.nan)))
            has_mechanics = "mechanics" in g and "displacement" in g["mechanics"]
            if has_mechanics and attrs["snapshot_kind"] == "breakthrough":
                stored = {name: g["mechanics"][name][()] for name in
                          ("displacement", "overlap_horizontal", "overlap_vertical")
                          if name in g["mechanics"]}
                attrs["stored_mechanics"] = "compared"
            elif has_mechanics:
                # netmodel solves the mechanics after each event; a saturation snapshot's
                # pressure is that of the snapshot time (the curvature keeps changing as the
                # cluster evaporates), its mechanics that of the last event: not a pair.
                attrs["stored_mechanics"] = ("skipped: a saturation snapshot holds the "
                                             "mechanics of the last event, not of its pressure")
            else:
                attrs["stored_mechanics"] = "none"
        elif "input" in h5 and "pressure" in h5["input"]:
            if snapshot is not None:
                raise InputError(f"--snapshot {snapshot}: {path!r} is a mechanics result "
                                 f"(run.mode = 'mechanics') and has no snapshots; omit "
                                 f"--snapshot")
            pressure = h5["input"]["pressure"][()]
            attrs = dict(snapshot=-1, snapshot_kind="mechanics_input", stored_mechanics="none")
            if "mechanics" in h5 and "displacement" in h5["mechanics"]:
                stored = {name: h5["mechanics"][name][()] for name in
                          ("displacement", "overlap_horizontal", "overlap_vertical")
                          if name in h5["mechanics"]}
                attrs["stored_mechanics"] = "compared"
        else:
            raise InputError(f"{path!r} has no pressure snapshots (/snapshots/<k>/pressure) "
                             f"and no /input/pressure")
    pressure = np.asarray(pressure, dtype=float)
    if pressure.shape != (ny, nx):
        raise InputError(f"{path!r}: pressure has shape {pressure.shape}, the scene says "
                         f"(ny, nx) = {(ny, nx)}")
    if not np.all(np.isfinite(pressure)):
        raise InputError(f"{path!r}: pressure holds NaN/inf values")
    if stored is not None:
        stored["model"] = scene["mechanics"]["model"]
    return scene, text, Load("snapshot", pressure, attrs), stored


def load_source(path: str, snapshot: int | None = None, load: str | None = None,
                seed: int = 0) -> Source:
    """Read a netmodel scene (TOML) or result file (HDF5) and pick the load.

    Result files: the pressure of ``snapshot`` (default: the breakthrough snapshot, or the
    latest snapshot with non-zero pressure when the breakthrough one has none); ``load``
    must be None. Scenes: ``load`` is "finger" (default), "random"
    (with ``seed``) or "pressure_file" (default for run.mode = 'mechanics'); ``snapshot``
    must be None. Raises :class:`InputError` with one line for every bad input.
    """
    import h5py

    p = Path(path)
    if not p.exists():
        raise InputError(f"{path!r} does not exist")
    if p.is_dir():
        raise InputError(f"{path!r} is a folder; give a scene (.toml) or result (.h5) file")
    if snapshot is not None and (isinstance(snapshot, bool) or int(snapshot) != snapshot
                                 or snapshot < 0):
        raise InputError(f"--snapshot {snapshot!r} must be an integer >= 0")
    try:
        is_h5 = h5py.is_hdf5(str(p))
    except OSError as exc:
        raise InputError(f"{path!r} cannot be read: {exc}") from None
    if is_h5:
        if load is not None:
            raise InputError(f"--load {load!r} applies to scene files; {path!r} is a result "
                             f"file whose loads are its pressure snapshots (use --snapshot)")
        scene, text, chosen, stored = _read_result(str(p), snapshot)
        return Source(str(p), "result", scene, text, Medium.from_scene(scene), chosen, stored)
    if snapshot is not None:
        raise InputError(f"--snapshot applies to result files; {path!r} is not HDF5 "
                         f"(read as a scene file)")
    try:
        tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InputError(f"{path!r} is neither a netmodel result file (HDF5) nor a scene "
                         f"file (TOML): {exc}") from None
    scene = _resolve(str(p))
    medium = Medium.from_scene(scene)
    if load is None:
        load = "pressure_file" if scene["run"]["mode"] == "mechanics" else "finger"
    if load == "pressure_file":
        if not scene["run"]["pressure_file"]:
            raise InputError(f"--load pressure_file: {path!r} sets no run.pressure_file")
        from netmodel.mechanics_run import load_pressure
        try:
            pressure = load_pressure(scene["run"]["pressure_file"], (medium.ny, medium.nx))
        except _netmodel_error() as exc:
            raise InputError(str(exc)) from None
        chosen = Load("pressure_file", pressure, dict(pressure_file=scene["run"]["pressure_file"]))
    elif load in SYNTHETIC_LOADS:
        chosen = synthetic_load(medium, load, seed=seed)
    else:
        raise InputError(f"--load {load!r} is not allowed; allowed: finger, random, "
                         f"pressure_file")
    return Source(str(p), "scene", scene, _scene_text(scene), medium, chosen)


def dem_problems(medium: Medium, forces: np.ndarray, kind: str) -> dict[str, DemProblem]:
    """YADE problems of one scene kind: {"lattice": ...} or {"chain_x": ..., "chain_y": ...}.

    forces: (ny+1, nx+1, 2) particle forces (N) from ``Lattice.pressure_forces``.
    """
    m = medium
    try:
        if kind == "lattice":
            return {"lattice": lattice_problem(m.nx, m.ny, m.a, m.R, m.E, m.eps0, forces)}
        if kind == "chains":
            return {f"chain_{d}": chain_problems(m.nx, m.ny, m.a, m.R, m.E, m.eps0, forces,
                                                 direction=d) for d in ("x", "y")}
    except ValueError as exc:
        raise InputError(f"cannot build the DEM scene: {exc}") from None
    raise InputError(f"--kind {kind!r} is not allowed; allowed: {', '.join(SCENE_KINDS)}")
