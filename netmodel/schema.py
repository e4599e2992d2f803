"""The result-file contract: one declarative table of every field a run writes.

Each :class:`Field` names an HDF5 dataset or attribute, its shape in terms of the event
count ``n`` and the lattice ``nx``, ``ny``, its type, unit and meaning, and which runs write
it (in the spirit of landlab's component ``_info``). Everything that touches result files
goes through this table:

- the writer (:func:`netmodel.results.write_result`) checks every field against it
  (:func:`check`) before anything is written;
- the reader (:func:`netmodel.results.read_fields`, :func:`netmodel.load`) reads what it lists;
- ``validation`` validates its inputs with :func:`validate_file`;
- the README's result tables are generated from it (:func:`markdown_tables`; a test keeps
  them equal).

Paths: ``/series/time_nd`` is a dataset, ``/breakthrough@saturation`` is the attribute
``saturation`` of group ``/breakthrough``, ``/@scene`` a root attribute. ``<k>`` stands for a
snapshot number (0, 1, ... in time order).

Run kinds (``runs``): ``drying`` (every drying run), ``deformable`` (drying runs with
``mechanics.model`` other than ``rigid``), ``newton_2d`` (drying runs with that model) and
``mechanics`` (``run.mode = "mechanics"``, no drying). A field listed for ``drying`` is
written by deformable runs too.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

RUN_KINDS = ("drying", "deformable", "newton_2d", "mechanics")

#: type name -> predicate on a numpy dtype (datasets) or python value (attributes)
_TYPES = {
    "float": lambda d: np.issubdtype(d, np.floating),
    "int": lambda d: np.issubdtype(d, np.integer),
    "bool": lambda d: np.issubdtype(d, np.bool_),
    "str": lambda d: d.kind in "OUS",
}


@dataclass(frozen=True)
class Field:
    """One dataset or attribute of a result file.

    path: ``/group/name`` (dataset) or ``/group@name`` (attribute); shape: e.g. ``(n+1,)``,
    ``(ny, nx-1)``, or ``""`` for attributes; type: float, int, bool or str; unit: SI unit
    or ``-``; meaning: one line; runs: the run kinds that write it; optional: written only
    when it exists (breakthrough, snapshots).
    """

    path: str
    shape: str
    type: str
    unit: str
    meaning: str
    runs: tuple[str, ...]
    optional: bool = False

    @property
    def is_attr(self) -> bool:
        return "@" in self.path

    @property
    def pattern(self) -> re.Pattern:
        return re.compile("^" + re.escape(self.path).replace(re.escape("<k>"), r"\d+") + "$")

    def expected_shape(self, n: int, nx: int, ny: int) -> tuple[int, ...]:
        """The concrete shape for ``n`` events on an nx x ny lattice."""
        names = {"n": n, "nx": nx, "ny": ny}
        inner = self.shape.strip("()").strip()
        if not inner:
            return ()
        return tuple(int(eval(part, {"__builtins__": {}}, names))  # noqa: S307 - own table
                     for part in inner.split(",") if part.strip())


D, DEF, N2, M = ("drying",), ("deformable",), ("newton_2d",), ("mechanics",)
BOTH = ("drying", "mechanics")
_NET = "row j is the throat above pore (i, j); j = 0 the top-face throat to the boundary layer"

FIELDS: tuple[Field, ...] = (
    # ---- every result file
    Field("/@scene", "", "str", "-", "the resolved scene, TOML text", BOTH),
    Field("/@netmodel_version", "", "str", "-", "version of the code that wrote the file", BOTH),
    Field("/@run_mode", "", "str", "-", "`drying` or `mechanics` (run.mode)", BOTH),
    Field("/@complete", "", "bool", "-", "true only when the run finished", BOTH),
    Field("/@stop_reason", "", "str", "-",
          "`breakthrough`, `saturation`, `dry`, `interrupted` or `failed` (mechanics-only "
          "runs: `solved`)", BOTH),
    Field("/network/throat_radius_initial_vertical", "(ny, nx)", "float", "m",
          f"initial throat radii; {_NET}", BOTH),
    Field("/network/throat_radius_initial_horizontal", "(ny, nx-1)", "float", "m",
          "initial radius of the throat between pores (i, j) and (i+1, j)", BOTH),
    Field("/network/throat_radius_vertical", "(ny, nx)", "float", "m",
          "vertical throat radii at the end of the run", BOTH),
    Field("/network/throat_radius_horizontal", "(ny, nx-1)", "float", "m",
          "horizontal throat radii at the end of the run", BOTH),
    Field("/timing@wall_time_s", "", "float", "s",
          "wall time of the run; `/timing` is the only part that differs between two runs "
          "of the same scene", BOTH),
    # ---- drying runs
    Field("/series/time_nd", "(n+1,)", "float", "-",
          "t~ = t / t0 at each event; row 0 is the saturated state", D),
    Field("/series/saturation", "(n+1,)", "float", "-", "S just after each event", D),
    Field("/series/rate_nd", "(n+1,)", "float", "-",
          "e~ of the pattern just after each event (constant until the next)", D),
    Field("/series/invaded_pore", "(n+1,)", "int", "-",
          "flat index j*nx+i of the pore emptied; -1 in row 0", D),
    Field("/series/cluster_count", "(n+1,)", "int", "-",
          "number of liquid clusters just after each event", D),
    Field("/resume/state", "(*,)", "int", "-",
          "interrupted runs only: the engine state after the last event that the other "
          "fields do not hold (an uncompressed `.npz` archive as bytes), read by `run "
          "--resume`; tied to the version that wrote it", D, optional=True),
    Field("/resume@events", "", "int", "-", "events recorded when the state was saved",
          D, optional=True),
    Field("/breakthrough@saturation", "", "float", "-",
          "S just after the first bottom-row invasion (group absent without breakthrough)",
          D, optional=True),
    Field("/breakthrough@time_nd", "", "float", "-", "t~ of breakthrough", D, optional=True),
    Field("/breakthrough@rate_nd", "", "float", "-",
          "e~ of the pattern just after breakthrough", D, optional=True),
    Field("/snapshots/<k>@kind", "", "str", "-",
          "`saturation` (a requested S) or `breakthrough`; snapshots are numbered in time order",
          D, optional=True),
    Field("/snapshots/<k>@saturation", "", "float", "-", "S of the snapshot", D, optional=True),
    Field("/snapshots/<k>@time_nd", "", "float", "-",
          "t~ of the snapshot (a saturation snapshot's is interpolated exactly inside its "
          "event interval)", D, optional=True),
    Field("/snapshots/<k>/liquid", "(ny, nx)", "bool", "-", "occupancy, true in liquid pores",
          D, optional=True),
    Field("/snapshots/<k>/pressure", "(ny, nx)", "float", "Pa",
          "liquid gauge pressure -gamma C of the pore's cluster; 0 in air", D, optional=True),
    Field("/snapshots/<k>/cluster", "(ny, nx)", "int", "-", "cluster id, -1 in air",
          D, optional=True),
    Field("/snapshots/<k>/front_depth", "(nx,)", "int", "-",
          "per column, the deepest air row connected to the open face (-1: none)",
          D, optional=True),
    Field("/final/liquid", "(ny, nx)", "bool", "-", "occupancy after the last recorded event", D),
    Field("/final/cluster", "(ny, nx)", "int", "-", "cluster id after the last recorded event", D),
    Field("/timing@vapour_solve_s", "", "float", "s", "wall time of the vapour solves", D),
    Field("/timing@events", "", "float", "-", "events recorded", D),
    Field("/timing@vapour_backend", "", "str", "-",
          "the sparse factorisation that ran: `cholmod` (CHOLMOD; how: vapour_cholmod), `superlu` "
          "(SciPy, the fallback) or `direct (superlu)` (`vapour.solver = \"direct\"`)", D),
    Field("/timing@vapour_cholmod", "", "str", "-",
          "how the kept factor's last factorisation reached CHOLMOD: `netmodel._cholmod` "
          "(its C interface, an optional extension built by `pip install` where "
          "libsuitesparse-dev's headers are found), `netmodel._cholmod, early analysis` "
          "(the symbolic analysis begun on a thread of its own when the event's pore "
          "emptied: every factorisation of an exact deformable run, and on the other "
          "paths those due by the update's age or size when the pore empties; "
          "`NETMODEL_WORK_AHEAD=0` turns that off), "
          "`scikit-sparse`, or `-` (SuperLU, or `vapour.solver = \"direct\"`); the same "
          "numbers bit for bit", D),
    Field("/timing@vapour_factorisations", "", "int", "-", "vapour factorisations", D),
    Field("/timing@event_kernels", "", "str", "-",
          "where the per-event loops of the engine ran (the next event, the invasion "
          "throat, rigid runs' critical deficits, the cluster rates, the interface and "
          "vapour updates of an emptied pore, the low-rank update's bookkeeping): "
          "`compiled` (the optional extension "
          "`netmodel._events`, built by `pip install`) or `numpy` (where it is not built; "
          "the same numbers bit for bit)", D),
    Field("/timing@vapour_refactor_every", "", "int", "-",
          "events between refactorisations of the kept factor that the run used "
          "(`vapour.refactor_every`, or its value by lattice size for 0); 1 for "
          "`vapour.solver = \"direct\"`", D),
    Field("/timing@vapour_solves", "", "int", "-",
          "solves with a factorisation (kept-factor columns and right-hand sides)", D),
    Field("/timing@events_per_s", "", "float", "1/s", "events per second of wall time", D),
    # ---- deformable drying runs
    Field("/series/open_contacts", "(n+1,)", "int", "-", "contacts with h <= 0 after each event",
          DEF),
    Field("/series/max_displacement_over_R", "(n+1,)", "float", "-", "max particle \\|u\\| / R",
          DEF),
    Field("/series/open_contacts_at_invasion", "(n+1,)", "int", "-",
          "`mechanics.coupling = \"quasi_static\"` only: open contacts of the grain state "
          "that decided the event (in equilibrium at the invasion; the post-event state is "
          "`open_contacts`); row 0 the pre-stressed state", DEF, optional=True),
    Field("/series/max_displacement_over_R_at_invasion", "(n+1,)", "float", "-",
          "`mechanics.coupling = \"quasi_static\"` only: max particle \\|u\\| / R of that "
          "state", DEF, optional=True),
    Field("/series/mechanics_fallbacks", "(n+1,)", "int", "-",
          "`paper`: chains handed to the exact chain solver in that event", DEF),
    Field("/series/clipped_throats", "(n+1,)", "int", "-",
          "throats raised to `mechanics.min_throat_radius` in that event", DEF),
    Field("/series/mechanics_converged", "(n+1,)", "bool", "-", "the solver met its tolerance",
          DEF),
    Field("/series/mechanics_residual", "(n+1,)", "float", "-",
          "exact-Hertz force residual on free DOFs / f(h0) (for `paper`: its accumulated "
          "Taylor error)", DEF),
    Field("/series/min_tangent_eigenvalue_over_K", "(n+1,)", "float", "-",
          "smallest eigenvalue of the 2-D tangent / K(h0); row 0 is the pre-stressed state; "
          "< 0 means the lattice is unstable", N2),
    Field("/series/mechanics_branches", "(n+1,)", "int", "-",
          "stable equilibria the branch search (`mechanics.branches = \"lowest\"`) found "
          "after that event, the kept one included: >= 2 means the equilibrium is not unique "
          "(the lowest-energy one is kept); 0: no search ran (open contacts unchanged, none "
          "open, not converged, or `\"continue\"`)", N2, optional=True),
    Field("/series/mechanics_energy", "(n+1,)", "float", "J",
          "potential energy of the grains' state after each event: elastic Hertz energy minus "
          "the work of the pressure loads; row 0 the pre-stressed state", N2, optional=True),
    Field("/mechanics/displacement", "(ny+1, nx+1, 2)", "float", "m",
          "particle displacement, x to the right, y down; particle (I, J) at [J, I, :]",
          DEF + M),
    Field("/mechanics/overlap_horizontal", "(ny+1, nx)", "float", "m",
          "overlap of contacts (I, J)-(I+1, J)", DEF + M),
    Field("/mechanics/overlap_vertical", "(ny, nx+1)", "float", "m",
          "overlap of contacts (I, J)-(I, J+1)", DEF + M),
    Field("/mechanics/pressure", "(ny, nx)", "float", "Pa",
          "the pore pressures this state is the equilibrium of (computed right after the "
          "last event; in a saturation snapshot the liquid pressure has moved on since, the "
          "grains have not)", DEF),
    Field("/mechanics@unconverged_events", "", "int", "-",
          "events whose solve missed its tolerance (their grains kept the last converged "
          "state)", DEF),
    Field("/mechanics@unstable_events", "", "int", "-",
          "events whose tangent was not positive definite", DEF),
    Field("/mechanics@large_displacement_events", "", "int", "-",
          "events that moved a particle more than `large_displacement_over_R` R, off the "
          "lattice the model assumes", DEF),
    Field("/mechanics@large_displacement_over_R", "", "float", "-",
          "the validity limit of the small-displacement lattice, 0.5", DEF),
    Field("/mechanics@non_unique_events", "", "int", "-",
          "events after which the branch search found two or more stable equilibria",
          N2, optional=True),
    Field("/snapshots/<k>/mechanics/displacement", "(ny+1, nx+1, 2)", "float", "m",
          "`/mechanics/displacement` at the snapshot", DEF, optional=True),
    Field("/snapshots/<k>/mechanics/overlap_horizontal", "(ny+1, nx)", "float", "m",
          "`/mechanics/overlap_horizontal` at the snapshot", DEF, optional=True),
    Field("/snapshots/<k>/mechanics/overlap_vertical", "(ny, nx+1)", "float", "m",
          "`/mechanics/overlap_vertical` at the snapshot", DEF, optional=True),
    Field("/snapshots/<k>/mechanics/pressure", "(ny, nx)", "float", "Pa",
          "`/mechanics/pressure` at the snapshot", DEF, optional=True),
    Field("/snapshots/<k>/throat_radius_vertical", "(ny, nx)", "float", "m",
          "vertical throat radii at the snapshot", DEF, optional=True),
    Field("/snapshots/<k>/throat_radius_horizontal", "(ny, nx-1)", "float", "m",
          "horizontal throat radii at the snapshot", DEF, optional=True),
    Field("/timing@mechanics_solve_s", "", "float", "s",
          "wall time of steps (iv)-(v): pressures, mechanics, radius update", DEF),
    Field("/timing@mechanics_kernels", "", "str", "-",
          "where the deformable per-event arithmetic ran (`mechanics.kernels`): `compiled` "
          "(netmodel's compiled module), `numba` (numba's kernels) or `numpy`", DEF),
    # ---- mechanics-only runs
    Field("/input/pressure", "(ny, nx)", "float", "Pa", "the pore gauge pressures applied", M),
    Field("/mechanics@converged", "", "bool", "-", "the solver met its tolerance", M),
    Field("/mechanics@stable", "", "bool", "-",
          "the 2-D tangent is positive definite (always true for the chain models)", M),
    Field("/mechanics@residual", "", "float", "-", "force residual on free DOFs / f(h0)", M),
    Field("/mechanics@iterations", "", "int", "-", "solver iterations (or Taylor substeps)", M),
    Field("/mechanics@open_contacts", "", "int", "-", "contacts with h <= 0", M),
    Field("/mechanics@max_displacement_over_R", "", "float", "-", "max particle \\|u\\| / R", M),
    Field("/mechanics@fallbacks", "", "int", "-", "`paper`: chains solved exactly instead", M),
    Field("/mechanics@clipped_throats", "", "int", "-",
          "throats raised to `mechanics.min_throat_radius`", M),
    Field("/mechanics@min_tangent_eigenvalue_over_K", "", "float", "-",
          "`newton_2d`: smallest tangent eigenvalue / K(h0); NaN for the chain models", M),
    Field("/mechanics@energy", "", "float", "J",
          "`newton_2d`: potential energy of the state (elastic Hertz energy minus the work of "
          "the pressure loads); NaN for the chain models", M, optional=True),
    Field("/mechanics@branches", "", "int", "-",
          "`newton_2d`: stable equilibria the branch search found (>= 2: not unique, the "
          "lowest-energy one is returned; 0: no search ran)", M, optional=True),
    Field("/mechanics@other_branch_energy", "", "float", "J",
          "`newton_2d`: lowest energy of the other stable equilibria found (NaN if none)",
          M, optional=True),
)

FIELD_INDEX: dict[str, Field] = {f.path: f for f in FIELDS}


class SchemaError(ValueError):
    """A result does not match the contract: a missing, unknown or mis-shaped field."""


def run_kinds(scene: dict) -> tuple[str, ...]:
    """The run kinds a resolved scene's result belongs to."""
    if scene.get("run", {}).get("mode", "drying") == "mechanics":
        return M
    model = scene["mechanics"]["model"]
    if model == "rigid":
        return D
    return D + DEF + (N2 if model == "newton_2d" else ())


def field_for(path: str) -> Field | None:
    """The table entry a concrete path (snapshot numbers filled in) belongs to."""
    if path in FIELD_INDEX:
        return FIELD_INDEX[path]
    for f in FIELDS:
        if "<k>" in f.path and f.pattern.match(path):
            return f
    return None


def _type_ok(field: Field, value) -> bool:
    if field.is_attr:
        if field.type == "str":
            return isinstance(value, (str, bytes))
        if field.type == "bool":
            return isinstance(value, (bool, np.bool_))
        if field.type == "int":
            return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
        return isinstance(value, (float, int, np.floating, np.integer)) \
            and not isinstance(value, (bool, np.bool_))
    return _TYPES[field.type](np.asarray(value).dtype)


def _listed(path: str, kinds: tuple[str, ...], origin: str = "result field") -> Field:
    """The table entry of ``path`` for a run of ``kinds``; SchemaError if it has none."""
    f = field_for(path)
    if f is None or not set(f.runs) & set(kinds):
        raise SchemaError(f"{origin} {path!r} is not in the result schema for a "
                          f"{'/'.join(kinds)} run")
    return f


def _check_dataset(f: Field, path: str, dtype, shape, n: int, nx: int, ny: int) -> None:
    """A dataset's type and shape against its table entry."""
    if not _TYPES[f.type](dtype):
        raise SchemaError(f"result field {path!r} must be {f.type}, got {dtype}")
    if "*" in f.shape:  # a length the table does not fix (one dimension)
        want = (shape[0],) if len(shape) == 1 else ("any",)
    else:
        want = f.expected_shape(n, nx, ny)
    if tuple(shape) != want:
        raise SchemaError(f"result field {path!r} has shape {tuple(shape)}, the schema says "
                          f"{f.shape} = {want}")


def check(fields: dict[str, object], kinds: tuple[str, ...], n: int, nx: int, ny: int) -> None:
    """Check concrete fields ``{path: value}`` of one result against the table.

    Every path must be listed for one of ``kinds``, have the listed type and shape, and
    every non-optional field of those kinds must be present. Raises :class:`SchemaError`
    naming the first offending field.
    """
    for path, value in fields.items():
        f = _listed(path, kinds)
        if f.is_attr:
            if not _type_ok(f, value):
                raise SchemaError(f"result field {path!r} must be {f.type}, got "
                                  f"{type(value).__name__}")
        else:
            _check_dataset(f, path, np.asarray(value).dtype, np.shape(value), n, nx, ny)
    for f in FIELDS:
        if f.optional or not set(f.runs) & set(kinds):
            continue
        if f.path not in fields:
            raise SchemaError(f"result field {f.path!r} is missing")


def split_path(path: str) -> tuple[str, str | None]:
    """``/g/name`` -> (``/g/name``, None); ``/g@name`` -> (``/g``, ``name``)."""
    if "@" in path:
        group, name = path.split("@", 1)
        return group or "/", name
    return path, None


def validate_file(h5, origin: str = "result") -> tuple[tuple[str, ...], int]:
    """Validate an open h5py file against the table; return (run kinds, events n).

    The kinds are derived from the stored scene and run mode; the shapes from its nx, ny
    and the length of ``/series/time_nd``. Raises :class:`SchemaError` naming the file and
    the field.
    """
    import tomllib

    from .scene import resolve_scene_text

    if "scene" not in h5.attrs:
        raise SchemaError(f"{origin}: no root attribute 'scene' (not a netmodel result)")
    scene_text = h5.attrs["scene"]
    if isinstance(scene_text, bytes):
        scene_text = scene_text.decode()
    try:
        scene = resolve_scene_text(scene_text, origin)
    except tomllib.TOMLDecodeError as exc:  # pragma: no cover - resolve_scene_text wraps it
        raise SchemaError(f"{origin}: stored scene is not TOML: {exc}") from None
    except Exception as exc:  # a scene this version cannot resolve
        raise SchemaError(f"{origin}: stored scene: {exc}") from None
    kinds = run_kinds(scene)
    fields = read_all(h5)
    n = len(fields["/series/time_nd"]) - 1 if "/series/time_nd" in fields else 0
    try:
        check(fields, kinds, n, scene["network"]["nx"], scene["network"]["ny"])
    except SchemaError as exc:
        raise SchemaError(f"{origin}: {exc}") from None
    return kinds, n


def read_all(h5) -> dict[str, object]:
    """Every dataset and attribute of an open h5py file, as ``{path: value}``."""
    out: dict[str, object] = {}

    def attrs(group, prefix):
        for name, value in group.attrs.items():
            out[f"{prefix}@{name}"] = value.decode() if isinstance(value, bytes) else value

    attrs(h5, "/")

    def visit(name, obj):
        path = "/" + name
        if hasattr(obj, "shape"):
            out[path] = obj[()]
        else:
            attrs(obj, path)

    h5.visititems(visit)
    return out


def markdown_table(kind: str) -> str:
    """The fields written by run kind ``kind`` (deformable: those added to drying runs)."""
    rows = ["| name | shape | type | unit | meaning |", "|---|---|---|---|---|"]
    for f in FIELDS:
        if kind == "deformable":
            if not ({"deformable", "newton_2d"} & set(f.runs)) or "drying" in f.runs:
                continue
        elif kind not in f.runs:
            continue
        group, attr = split_path(f.path)
        name = f"`{f.path}`" if attr is None else f"`{group}` attr `{attr}`"
        meaning = f.meaning + (" (`newton_2d` only)" if f.runs == N2 else "")
        rows.append(f"| {name} | {f.shape} | {f.type} | {f.unit} | {meaning} |")
    return "\n".join(rows)


def markdown_tables() -> str:
    """The README's three result tables: every drying run, deformable additions, mechanics-only."""
    return "\n\n".join([
        "Every drying run:", markdown_table("drying"),
        "Deformable runs (`mechanics.model` other than `rigid`) add:",
        markdown_table("deformable"),
        "A mechanics-only run (`run.mode = \"mechanics\"`) writes:", markdown_table("mechanics"),
    ])


def check_layout(h5, kinds: tuple[str, ...], n: int, nx: int, ny: int,
                 required: tuple[str, ...] = ()) -> None:
    """Check the fields an open h5py file holds against the table, without reading data.

    For files that hold a subset of a result (a report's extract): every dataset and
    attribute present must be listed for ``kinds`` with the listed type and shape, and the
    ``required`` paths must be there. Raises :class:`SchemaError` naming the field.
    """
    def probe(path, dtype, shape):
        f = _listed(path, kinds, "field")
        if not f.is_attr:
            _check_dataset(f, path, dtype, shape, n, nx, ny)

    seen = set()

    def visit(name, obj):
        path = "/" + name
        if hasattr(obj, "shape"):
            probe(path, obj.dtype, obj.shape)
            seen.add(path)
        else:
            for attr in obj.attrs:
                probe(f"{path}@{attr}", None, ())
                seen.add(f"{path}@{attr}")

    for attr in h5.attrs:
        if field_for(f"/@{attr}") is not None:
            seen.add(f"/@{attr}")
    h5.visititems(visit)
    for path in required:
        if path not in seen:
            raise SchemaError(f"field {path!r} is missing")
