"""ParaView export of a netmodel HDF5 result file (VTK XML files and a ``.pvd`` time series).

:func:`export_vtk` writes, into one folder, a ``<stem>.pvd`` collection that ParaView opens
as a time series: one timestep per ``/snapshots/<k>`` (time ``time_nd``, in time order) and
one for the final state (time = last ``/series/time_nd``). Each timestep lists up to three
datasets, told apart by the ``part`` attribute and named by ``name``:

====  ===========  =====  ===========================================================
part  name         file   content
====  ===========  =====  ===========================================================
0     pores        .vts   nx * ny quads, cell index j * nx + i (the flat pore index of
                          ``/series/invaded_pore``); cell arrays ``liquid`` (uint8),
                          ``pressure`` (Pa), ``cluster`` (-1 in air), ``front`` (uint8,
                          1 on the drying front: j == front_depth[i]);
                          deformable runs add ``pressure_mechanics`` (Pa), the pressures
                          the grains are in equilibrium with
1     particles    .vtp   deformable runs only: (ny+1) * (nx+1) points, point index
                          J * (nx+1) + I, point arrays ``displacement`` (m, 3-vector)
                          and ``displacement_over_R`` (-)
2     throats      .vtp   one line per throat, vertical throats row-major then
                          horizontal row-major; cell arrays ``radius_initial`` (m),
                          ``radius`` (m), ``orientation`` (0 vertical, 1 horizontal)
====  ===========  =====  ===========================================================

Geometry (SI units, metres, z = 0). VTK's y axis points UP, the result file's y axis DOWN
(row j = 0 is the open top face at y = 0), so every y is negated on export:

- pore (i, j) is the square of side 2a centred at ((2i+1) a, -(2j+1) a), a = half the
  scene's ``network.lattice_spacing``: the unstressed lattice;
- particle (I, J) sits at its initial position (I (2a - h0), -J (2a - h0)), h0 =
  ``grains.eps0`` * 2a; ``displacement`` = (u_x, -u_y, 0) from the file's (u_x, u_y) with
  u_y positive downward, so ParaView's "Warp By Vector" on ``displacement`` gives the
  deformed packing; ``displacement_over_R`` = |u| / ``grains.radius``;
- vertical throat [j, i] joins the centres of pores (i, j-1) and (i, j); the top-face throat
  j = 0 runs from (x_i, 0) on the open face down to the centre of pore (i, 0); horizontal
  throat [j, i] joins pores (i, j) and (i+1, j).

Every dataset carries field data ``scene`` (the resolved scene TOML), ``kind``
(``saturation``, ``breakthrough``, ``final`` or ``mechanics``), ``time_nd`` (t~),
``saturation`` (S; absent for mechanics-only results), ``snapshot`` (k, -1 for the final
state) and on the pores ``pressure_source``: the HDF5 dataset the ``pressure`` array came
from. The final state of a rigid run stores no pressure; its ``pressure`` is then all zeros
and ``pressure_source`` says ``"none stored (zeros)"``.

A mechanics-only result (root attr ``run_mode = "mechanics"``) becomes one timestep at
t~ = 0: pores with ``pressure`` from ``/input/pressure`` (no occupancy is stored, so no
``liquid``, ``cluster`` or ``front``), the particles and the throats.

pyvista is imported only inside :func:`export_vtk`, so ``import netmodel`` never needs it.
"""

from __future__ import annotations

import os
import tempfile
import tomllib
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import InputFileError, NetmodelError, OutputError

__all__ = ["export_vtk"]

PART_PORES, PART_PARTICLES, PART_THROATS = 0, 1, 2
NO_PRESSURE = "none stored (zeros)"


@dataclass(frozen=True)
class Geometry:
    """Lattice sizes from the scene: pore counts, half spacing a (m), h0 (m), R (m)."""

    nx: int
    ny: int
    a: float
    h0: float
    R: float

    @classmethod
    def from_scene(cls, scene: dict) -> "Geometry":
        net, grains = scene["network"], scene["grains"]
        a = float(net["lattice_spacing"]) / 2.0
        return cls(int(net["nx"]), int(net["ny"]), a, float(grains["eps0"]) * 2.0 * a,
                   float(grains["radius"]))


@dataclass
class State:
    """One exported timestep, read from the result file (arrays in the file's layout).

    liquid, cluster, front_depth are None for mechanics-only results; displacement is None
    in rigid runs. Pressures in Pa, displacement (ny+1, nx+1, 2) in m with y DOWN, radii m.
    """

    label: str
    kind: str
    snapshot: int
    time_nd: float
    saturation: float | None
    pressure: np.ndarray
    pressure_source: str
    radius_vertical: np.ndarray
    radius_horizontal: np.ndarray
    liquid: np.ndarray | None = None
    cluster: np.ndarray | None = None
    front_depth: np.ndarray | None = None
    displacement: np.ndarray | None = None
    pressure_mechanics: np.ndarray | None = None


# ---- geometry (pure functions, VTK frame: y up) ---------------------------------------

def _points(x: np.ndarray, y_down: np.ndarray) -> np.ndarray:
    """(n, 3) VTK points (x, -y_down, 0) from file coordinates with y down (+ 0.0: no -0)."""
    x = np.asarray(x, dtype=float)
    return np.column_stack([x, 0.0 - np.asarray(y_down, dtype=float), np.zeros(x.size)])


def pore_corner_points(geo: Geometry) -> np.ndarray:
    """Corners of the pore squares (m), ((ny+1)(nx+1), 3), x fastest: (2a I, -2a J, 0)."""
    jj, ii = np.mgrid[0:geo.ny + 1, 0:geo.nx + 1]
    return _points(2.0 * geo.a * ii.ravel(), 2.0 * geo.a * jj.ravel())


def pore_centres(geo: Geometry) -> np.ndarray:
    """Pore centres (m), (ny nx, 3), row j*nx+i: ((2i+1) a, -(2j+1) a, 0)."""
    jj, ii = np.mgrid[0:geo.ny, 0:geo.nx]
    return _points((2 * ii.ravel() + 1) * geo.a, (2 * jj.ravel() + 1) * geo.a)


def particle_positions(geo: Geometry) -> np.ndarray:
    """Initial particle centres (m), ((ny+1)(nx+1), 3), row J*(nx+1)+I: (I s, -J s, 0),
    s = 2a - h0."""
    spacing = 2.0 * geo.a - geo.h0
    jj, ii = np.mgrid[0:geo.ny + 1, 0:geo.nx + 1]
    return _points(spacing * ii.ravel(), spacing * jj.ravel())


def displacement_vectors(displacement: np.ndarray) -> np.ndarray:
    """File displacements (ny+1, nx+1, 2), y down, to VTK 3-vectors (ux, -uy, 0) (m)."""
    u = np.asarray(displacement, dtype=float).reshape(-1, 2)
    return _points(u[:, 0], u[:, 1])


def throat_segments(geo: Geometry) -> tuple[np.ndarray, np.ndarray]:
    """Points (m) and (n_throats, 2) point-index pairs of every throat line.

    Points: the ny*nx pore centres (index j*nx+i), then the nx top-face points (x_i, 0)
    (index ny*nx + i). Lines: vertical throats [j, i] row-major (upper end first), then
    horizontal throats [j, i] row-major (left end first).
    """
    nx, ny = geo.nx, geo.ny
    top = _points((2 * np.arange(nx) + 1) * geo.a, np.zeros(nx))
    points = np.vstack([pore_centres(geo), top])
    pore = np.arange(ny * nx).reshape(ny, nx)
    upper = np.vstack([ny * nx + np.arange(nx)[None, :], pore[:-1]])
    vertical = np.column_stack([upper.ravel(), pore.ravel()])
    horizontal = np.column_stack([pore[:, :-1].ravel(), pore[:, 1:].ravel()])
    return points, np.vstack([vertical, horizontal]).astype(np.int64)


def front_mask(front_depth: np.ndarray, ny: int) -> np.ndarray:
    """(ny, nx) bool: True at pore (i, j) where j == front_depth[i] (-1: no front there)."""
    rows = np.arange(ny)[:, None]
    return rows == np.asarray(front_depth)[None, :]


# ---- reading ------------------------------------------------------------------------

def _fail(path: Path, what: str) -> InputFileError:
    return InputFileError(f"{path}: {what}")


def _array(h5, name: str, shape: tuple[int, ...], path: Path) -> np.ndarray:
    """Dataset ``name`` as an array of exactly ``shape``; InputFileError otherwise."""
    obj = h5.get(name)
    if obj is None or not hasattr(obj, "shape"):
        raise _fail(path, f"not a complete netmodel result: dataset /{name} is missing")
    if tuple(obj.shape) != tuple(shape):
        raise _fail(path, f"dataset /{name} has shape {tuple(obj.shape)}; expected {shape}")
    return obj[()]


def _optional(h5, name: str, shape: tuple[int, ...], path: Path) -> np.ndarray | None:
    return _array(h5, name, shape, path) if name in h5 else None


def _scene(h5, path: Path) -> tuple[str, dict]:
    text = h5.attrs.get("scene")
    if text is None:
        raise _fail(path, "not a netmodel result file (root attribute 'scene' is missing)")
    if isinstance(text, bytes):
        text = text.decode()
    try:
        scene = tomllib.loads(str(text))
        Geometry.from_scene(scene)
    except (tomllib.TOMLDecodeError, KeyError, TypeError, ValueError) as exc:
        raise _fail(path, f"root attribute 'scene' is not a resolved netmodel scene ({exc})")
    return str(text), scene


def _radii(h5, prefix: str, geo: Geometry, path: Path) -> tuple[np.ndarray, np.ndarray] | None:
    v = _optional(h5, f"{prefix}throat_radius_vertical", (geo.ny, geo.nx), path)
    h = _optional(h5, f"{prefix}throat_radius_horizontal", (geo.ny, geo.nx - 1), path)
    return None if v is None or h is None else (v, h)


def _snapshot_state(h5, key: str, geo: Geometry, initial, path: Path) -> State:
    base = f"snapshots/{key}/"
    pore, particles = (geo.ny, geo.nx), (geo.ny + 1, geo.nx + 1, 2)
    attrs = h5[base].attrs
    try:
        kind, time_nd, saturation = str(attrs["kind"]), float(attrs["time_nd"]), \
            float(attrs["saturation"])
    except KeyError as exc:
        raise _fail(path, f"snapshot /{base} lacks attribute {exc}") from None
    radii = _radii(h5, base, geo, path) or initial
    return State(
        label=f"s{int(key):03d}", kind=kind, snapshot=int(key), time_nd=time_nd,
        saturation=saturation, pressure=_array(h5, base + "pressure", pore, path),
        pressure_source=f"/{base}pressure", radius_vertical=radii[0],
        radius_horizontal=radii[1], liquid=_array(h5, base + "liquid", pore, path),
        cluster=_array(h5, base + "cluster", pore, path),
        front_depth=_array(h5, base + "front_depth", (geo.nx,), path),
        displacement=_optional(h5, base + "mechanics/displacement", particles, path),
        pressure_mechanics=_optional(h5, base + "mechanics/pressure", pore, path))


def _final_state(h5, geo: Geometry, initial, path: Path) -> State:
    from .drying import front_depth  # the engine module; only needed here

    pore, particles = (geo.ny, geo.nx), (geo.ny + 1, geo.nx + 1, 2)
    time_nd = h5.get("series/time_nd")
    saturation = h5.get("series/saturation")
    if time_nd is None or saturation is None or len(time_nd) == 0:
        raise _fail(path, "not a complete netmodel drying result: /series/time_nd or "
                          "/series/saturation is missing or empty")
    liquid = _array(h5, "final/liquid", pore, path).astype(bool)
    p_mech = _optional(h5, "mechanics/pressure", pore, path)
    radii = _radii(h5, "network/", geo, path) or initial
    return State(
        label="final", kind="final", snapshot=-1, time_nd=float(time_nd[-1]),
        saturation=float(saturation[-1]),
        pressure=np.zeros(pore) if p_mech is None else p_mech,
        pressure_source=NO_PRESSURE if p_mech is None else "/mechanics/pressure",
        radius_vertical=radii[0], radius_horizontal=radii[1], liquid=liquid,
        cluster=_array(h5, "final/cluster", pore, path), front_depth=front_depth(liquid),
        displacement=_optional(h5, "mechanics/displacement", particles, path),
        pressure_mechanics=p_mech)


def _mechanics_state(h5, geo: Geometry, initial, path: Path) -> State:
    radii = _radii(h5, "network/", geo, path) or initial
    return State(
        label="final", kind="mechanics", snapshot=-1, time_nd=0.0, saturation=None,
        pressure=_array(h5, "input/pressure", (geo.ny, geo.nx), path),
        pressure_source="/input/pressure", radius_vertical=radii[0],
        radius_horizontal=radii[1],
        displacement=_array(h5, "mechanics/displacement", (geo.ny + 1, geo.nx + 1, 2), path))


def read_states(path: Path) -> tuple[str, Geometry, tuple[np.ndarray, np.ndarray], list[State]]:
    """Scene text, geometry, initial radii (m) and the timesteps of a result file.

    Snapshots come in time order (``/snapshots/<k>`` by k), the final state last.
    Raises InputFileError naming the file when it is not a readable netmodel result.
    """
    import h5py

    if not path.is_file():
        raise _fail(path, "no such file")
    try:
        h5 = h5py.File(path, "r")
    except OSError as exc:
        raise _fail(path, f"not a readable HDF5 file ({exc})") from None
    with h5:
        text, scene = _scene(h5, path)
        geo = Geometry.from_scene(scene)
        initial = (
            _array(h5, "network/throat_radius_initial_vertical", (geo.ny, geo.nx), path),
            _array(h5, "network/throat_radius_initial_horizontal", (geo.ny, geo.nx - 1), path))
        run_mode = h5.attrs.get("run_mode", "drying")
        if isinstance(run_mode, bytes):
            run_mode = run_mode.decode()
        if run_mode == "mechanics":
            return text, geo, initial, [_mechanics_state(h5, geo, initial, path)]
        if "series" not in h5:
            raise _fail(path, "not a netmodel drying result: group /series is missing")
        keys = list(h5.get("snapshots", {}))
        if not all(k.isdigit() for k in keys):
            raise _fail(path, f"/snapshots holds groups {keys}; expected 0, 1, 2, ...")
        states = [_snapshot_state(h5, k, geo, initial, path) for k in sorted(keys, key=int)]
        states.append(_final_state(h5, geo, initial, path))
    return text, geo, initial, states


# ---- meshes -------------------------------------------------------------------------

def _field_data(mesh, scene_text: str, state: State) -> None:
    mesh.field_data["scene"] = np.array([scene_text])
    mesh.field_data["kind"] = np.array([state.kind])
    mesh.field_data["time_nd"] = np.array([state.time_nd])
    mesh.field_data["snapshot"] = np.array([state.snapshot])
    if state.saturation is not None:
        mesh.field_data["saturation"] = np.array([state.saturation])


def pores_mesh(pv, geo: Geometry, state: State, scene_text: str):
    """StructuredGrid of the nx*ny pore squares, cell j*nx+i = pore (i, j)."""
    grid = pv.StructuredGrid()
    grid.points = pore_corner_points(geo)
    grid.dimensions = (geo.nx + 1, geo.ny + 1, 1)
    cells = grid.cell_data
    if state.liquid is not None:
        cells["liquid"] = np.asarray(state.liquid, dtype=np.uint8).ravel()
    cells["pressure"] = np.asarray(state.pressure, dtype=float).ravel()
    if state.cluster is not None:
        cells["cluster"] = np.asarray(state.cluster, dtype=np.int64).ravel()
    if state.front_depth is not None:
        cells["front"] = front_mask(state.front_depth, geo.ny).astype(np.uint8).ravel()
    if state.pressure_mechanics is not None:
        cells["pressure_mechanics"] = np.asarray(state.pressure_mechanics, float).ravel()
    _field_data(grid, scene_text, state)
    grid.field_data["pressure_source"] = np.array([state.pressure_source])
    return grid


def particles_mesh(pv, geo: Geometry, state: State, scene_text: str):
    """PolyData of the particles at their initial positions, point J*(nx+1)+I."""
    cloud = pv.PolyData(particle_positions(geo))
    u = displacement_vectors(state.displacement)
    cloud.point_data["displacement"] = u
    cloud.point_data["displacement_over_R"] = np.linalg.norm(u, axis=1) / geo.R
    _field_data(cloud, scene_text, state)
    return cloud


def throats_mesh(pv, geo: Geometry, initial, state: State, scene_text: str):
    """PolyData of one line per throat: vertical row-major, then horizontal row-major."""
    points, pairs = throat_segments(geo)
    lines = np.column_stack([np.full(len(pairs), 2, dtype=np.int64), pairs]).ravel()
    mesh = pv.PolyData(points, lines=lines)
    n_v = geo.ny * geo.nx
    mesh.cell_data["radius_initial"] = np.concatenate([np.ravel(initial[0]),
                                                       np.ravel(initial[1])])
    mesh.cell_data["radius"] = np.concatenate([np.ravel(state.radius_vertical),
                                               np.ravel(state.radius_horizontal)])
    mesh.cell_data["orientation"] = (np.arange(len(pairs)) >= n_v).astype(np.uint8)
    _field_data(mesh, scene_text, state)
    return mesh


# ---- writing ------------------------------------------------------------------------

def _default_mode() -> int:
    """Permissions a plain ``open()`` gives a new file under the current umask."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def _atomic(target: Path, write) -> Path:
    """Call ``write(tmp)`` on a temporary file in target's folder, then rename to target."""
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=target.suffix,
                               dir=target.parent)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, _default_mode())
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return target


def pvd_tree(entries: list[tuple[float, str, int, str, str]]) -> ET.ElementTree:
    """A VTK ``Collection`` listing (time_nd, group, part, name, file) entries in order."""
    root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
    collection = ET.SubElement(root, "Collection")
    for time_nd, group, part, name, file in entries:
        ET.SubElement(collection, "DataSet", timestep=repr(float(time_nd)), group=group,
                      part=str(part), name=name, file=file)
    ET.indent(root)
    return ET.ElementTree(root)


def _output_dir(out_dir: str | Path) -> Path:
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise OutputError(f"--vtk {out}: exists and is not a folder") from None
    except OSError as exc:
        raise OutputError(f"--vtk {out}: cannot create the folder ({exc.strerror})") from None
    return out


def export_vtk(result_path: str | Path, out_dir: str | Path) -> list[Path]:
    """Write the ParaView export of ``result_path`` into ``out_dir``; see the module doc.

    Returns the files written, ``<stem>.pvd`` first, then the datasets in timestep order
    (pores, particles, throats). ``out_dir`` is created if missing; each file is written
    under a temporary name in ``out_dir`` and renamed when whole, the ``.pvd`` last.
    Raises InputFileError (one line naming the file) for an unreadable or non-netmodel
    file, OutputError if ``out_dir`` cannot be a folder, NetmodelError without pyvista.
    """
    try:
        import pyvista as pv
    except ImportError:
        raise NetmodelError("python -m netmodel export needs pyvista: pip install pyvista") \
            from None
    path = Path(result_path)
    scene_text, geo, initial, states = read_states(path)
    out = _output_dir(out_dir)
    written, entries = [], []
    for state in states:
        meshes = [(PART_PORES, "pores", pores_mesh(pv, geo, state, scene_text), ".vts")]
        if state.displacement is not None:
            meshes.append((PART_PARTICLES, "particles",
                           particles_mesh(pv, geo, state, scene_text), ".vtp"))
        meshes.append((PART_THROATS, "throats",
                       throats_mesh(pv, geo, initial, state, scene_text), ".vtp"))
        for part, name, mesh, ext in meshes:
            target = out / f"{path.stem}_{state.label}_{name}{ext}"
            written.append(_atomic(target, mesh.save))
            entries.append((state.time_nd, state.label, part, name, target.name))
    pvd = _atomic(out / f"{path.stem}.pvd",
                  lambda tmp: pvd_tree(entries).write(tmp, encoding="utf-8",
                                                      xml_declaration=True))
    return [pvd, *written]
