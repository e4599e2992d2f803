"""Scene files: the schema of every key, loading, ``--set`` overrides, validation, TOML output.

A scene is a TOML document of sections and keys named after the model (see ``KEYS``).
Anything not given takes its default, which together form the paper's default scene
(Borgman & Holtzman 2020, §2.3). ``resolve_scene`` returns a plain nested dict of
checked values; ``scene_to_toml`` writes it back so that a result file records exactly
what was run.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import tomli_w

from .errors import SceneError


@dataclass(frozen=True)
class Key:
    """One scene key: its section, name, type, default, unit, allowed range and meaning."""

    section: str
    name: str
    kind: str  # "int" | "float" | "str" | "bool" | "float_list"
    default: Any
    unit: str
    allowed: str
    description: str
    check: Callable[[Any], bool] | None = None
    choices: tuple[str, ...] = ()

    @property
    def path(self) -> str:
        return f"{self.section}.{self.name}"


#: dimensional inputs (SI units) must lie within [SCALE_MIN, SCALE_MAX]: the model raises
#: lengths to the 4th power and multiplies several such scales (t0, rates, Hertz forces),
#: which must stay representable doubles (about 1e-308 .. 1e308)
SCALE_MIN, SCALE_MAX = 1e-30, 1e30
SCALE = "> 0, within 1e-30 .. 1e30"
#: volumes (m^3): the cube of the length range
VOLUME_MIN, VOLUME_MAX = 1e-90, 1e90

#: largest lattice side and boundary-layer height (cells); the memory estimate
#: (netmodel.resources) refuses far smaller scenes on an ordinary machine
MAX_SIDE = 1_000_000_000
MAX_BL_ROWS = 1_000_000


def _scale(v: float) -> bool:
    return SCALE_MIN <= v <= SCALE_MAX


def _unit_interval_list(v: list[float]) -> bool:
    return all(0.0 < s < 1.0 for s in v)


KEYS: tuple[Key, ...] = (
    Key("network", "nx", "int", 100, "-", ">= 1 and <= 1000000000",
        "pores across the medium (columns)", lambda v: 1 <= v <= MAX_SIDE),
    Key("network", "ny", "int", 100, "-", ">= 1 and <= 1000000000",
        "pores in depth (rows); row 0 is the open top face", lambda v: 1 <= v <= MAX_SIDE),
    Key("network", "lattice_spacing", "float", 2e-6, "m", SCALE,
        "pore-centre spacing 2a of the unstressed square lattice", _scale),
    Key("network", "mean_throat_radius", "float", 0.4e-6, "m",
        f"{SCALE}, and mean_throat_radius * (1 + lambda) < lattice_spacing / 2",
        "mean initial throat radius r_bar", _scale),
    Key("network", "pore_volume", "float", 0.0, "m^3", "0, or > 0 within 1e-90 .. 1e90",
        "pore volume V_p; 0 = the void of a cubic cell around a sphere of radius a, "
        "(8 - 4 pi / 3) a^3 (the paper gives no value); it sets the liquid per pore, the "
        "porosity and so t0", lambda v: v == 0.0 or VOLUME_MIN <= v <= VOLUME_MAX),
    Key("boundary_layer", "rows", "int", 100, "-", ">= 1 and <= 1000000",
        "rows of air cells above the open face; BL height delta = rows * lattice_spacing",
        lambda v: 1 <= v <= MAX_BL_ROWS),
    Key("disorder", "lambda", "float", 0.1, "-", "0 <= lambda < 1",
        "throat-size disorder: r = r_bar (1 + lambda U), U ~ Uniform(-1, 1) per throat",
        lambda v: 0.0 <= v < 1.0),
    Key("disorder", "seed", "int", 0, "-", ">= 0",
        "seed of the realisation; the same seed gives the same U for every lambda",
        lambda v: v >= 0),
    Key("fluid", "surface_tension", "float", 0.07, "N/m", SCALE,
        "liquid-air surface tension gamma", _scale),
    Key("fluid", "vapour_diffusivity", "float", 2.07e-5, "m^2/s", SCALE,
        "binary diffusion coefficient D of vapour in air", _scale),
    Key("fluid", "saturated_vapour_density", "float", 0.0279, "kg/m^3", SCALE,
        "saturated vapour density rho_v_sat", _scale),
    Key("fluid", "liquid_density", "float", 1000.0, "kg/m^3", SCALE,
        "liquid density rho_l", _scale),
    Key("drying", "redistribution", "bool", True, "-", "true, false",
        "after a pore empties: true = its liquid stays in the cluster and refills the "
        "other menisci, dV_c -> dV_c - V_p (the paper: 'redistributing the liquid volume "
        "associated with an invaded pore to all other interfacial pores in the same "
        "cluster, which decreases the cluster's curvature'); false = classic "
        "invasion-percolation drying: the cluster's curvature stays pinned at its critical "
        "value C* = 2 / r_max while the pore empties by evaporation, so the pore is empty "
        "(the event) when dV_c reaches V_p plus the volume of the cluster's menisci at C* "
        "after the invasion, and the cluster leaves the event still at C*"),
    Key("grains", "radius", "float", 1e-6, "m", SCALE,
        "particle radius R (used by mechanics)", _scale),
    Key("grains", "young_modulus", "float", 1e8, "Pa", SCALE,
        "constrained Young modulus E of the Hertz law (used by mechanics)", _scale),
    Key("grains", "eps0", "float", 0.05, "-", "0 < eps0 < 0.5",
        "pre-compression strain: every contact starts overlapped by h0 = eps0 * lattice_spacing",
        lambda v: 0.0 < v < 0.5),
    Key("grains", "pressure_area_factor", "float", 1.0, "-", SCALE,
        "A_p / R^2: a pore's pressure p pushes each of its 4 corner particles with p A_p, "
        "A_p = factor R^2 (the paper: 'A_p ~ R^2'; pi = the sphere's cross-section)",
        _scale),
    Key("mechanics", "model", "str", "rigid", "-", "rigid, paper, chain_exact, newton_2d",
        "mechanics solver: 'rigid' builds no mechanics at all; 'paper' = decoupled chains, "
        "one Taylor increment per event (Eqs. 5-6), the paper's model and the default for "
        "deformable scenes; 'chain_exact' = exact Hertz equilibrium of every chain; "
        "'newton_2d' = full 2-D Hertz equilibrium with real contact directions",
        choices=("rigid", "paper", "chain_exact", "newton_2d")),
    Key("mechanics", "coupling", "str", "after_event", "-", "after_event, quasi_static",
        "which deformation decides the next invasion: 'after_event' = the grains move once "
        "per event, under the pressures just after it (the paper's step v: 'the updated "
        "pore network is then used to determine the critical invasion pressure and "
        "location at the next time step'); 'quasi_static' = the grains follow the rising "
        "suction between events, and a cluster invades when its largest throat reaches "
        "C = 2 / r(C) with r(C) the radius in mechanical equilibrium at that curvature "
        "(a root on the time step around a fixed point on the curvatures, mechanics "
        "re-solved per trial, about 10-16 solves per event; 'paper' and 'chain_exact' "
        "only)",
        choices=("after_event", "quasi_static")),
    Key("mechanics", "kernels", "str", "auto", "-", "auto, compiled, numba, numpy",
        "'paper' and 'chain_exact': where their per-event arithmetic runs (the chain steps, "
        "the Eq. 7 aperture rule, the critical deficits and cluster curvatures, the vapour "
        "factor's entries); "
        "'compiled' = netmodel's compiled module (built by pip install; numba's numbers bit "
        "for bit without loading numba, which only the exact chain solves of 'chain_exact' "
        "and of a flagged 'paper' chain still load), "
        "'numba' = numba's kernels (compiled at a machine's first deformable run, about 5 s "
        "here, and cached), 'numpy' = the same arithmetic in NumPy (it agrees with the "
        "kernels to rounding, tested), 'auto' = from 64 x 64 pores up the compiled module "
        "where built, else numba where installed (NumPy below: loading numba costs more than "
        "it saves there); /timing@mechanics_kernels records which ran",
        choices=("auto", "compiled", "numba", "numpy")),
    Key("mechanics", "substeps", "int", 1, "-", ">= 1 and <= 1024",
        "'paper' only: split each event's load increment into this many Taylor steps",
        lambda v: 1 <= v <= 1024),
    Key("mechanics", "linear_range", "float", 0.25, "-", "0 < linear_range <= 1",
        "'paper' only: a chain leaves the Taylor step for the exact chain solver (counted in "
        "/series/mechanics_fallbacks) when a step would change a contact overlap h by "
        "abs(dh) >= linear_range * h; the Taylor force error of a step is about abs(dh) / (4 h) "
        "of the force change, so 0.25 keeps it to about 6 %; 1 = only where a contact would "
        "open (h + dh <= 0) or is open", lambda v: 0.0 < v <= 1.0),
    Key("mechanics", "aperture", "str", "eq7", "-", "eq7, exact",
        "throat radius update: 'eq7' = the paper's linearised increment; 'exact' = "
        "r_init + r_geo(h) - r_geo(h0) from the window geometry", choices=("eq7", "exact")),
    Key("mechanics", "tolerance", "float", 1e-10, "-", "0 < tolerance < 1e-2",
        "'newton_2d' only: force residual on free DOFs over the initial contact force",
        lambda v: 0.0 < v < 1e-2),
    Key("mechanics", "max_iterations", "int", 50, "-", ">= 1 and <= 10000",
        "'newton_2d' only: Newton iterations per event before it reports non-convergence",
        lambda v: 1 <= v <= 10000),
    Key("mechanics", "branches", "str", "lowest", "-", "lowest, continue",
        "'newton_2d' only, where contacts open and the equilibrium need not be unique: "
        "'lowest' = after a solve whose set of open contacts changed, search other stable "
        "equilibria (perturbations along the 3 softest tangent modes, each descended in "
        "energy) and keep the one of lowest potential energy (elastic Hertz energy minus "
        "the work of the pressure loads); 'continue' = keep the branch Newton reaches from "
        "the previous event's state (quasi-static continuation), no search",
        choices=("lowest", "continue")),
    Key("mechanics", "min_throat_radius", "float", 1e-9, "m", SCALE,
        "throat radii are clipped at this floor (clips are counted per event)", _scale),
    Key("vapour", "solver", "str", "incremental", "-", "incremental, direct",
        "'incremental': one kept factorisation per refactor_every events, each event a "
        "low-rank (Woodbury) update; equal to a direct solve up to rounding (1e-12 tested); "
        "'direct': a fresh factorisation every event (the reference)",
        choices=("incremental", "direct")),
    Key("vapour", "refactor_every", "int", 0, "-", "0 (auto) or 1 <= refactor_every <= 4096",
        "'incremental' only: events between refactorisations of the kept factor (the cost, "
        "not the answer, depends on it); 0 = by lattice size: 32 up to 100 x 100 pores, "
        "32 sqrt(pores / 10^4) above, at most 96 (measured, README Benchmarks; the value "
        "used is /timing@vapour_refactor_every)", lambda v: 0 <= v <= 4096),
    Key("vapour", "radius_tolerance", "float", 0.0, "-", "0 <= radius_tolerance < 0.1",
        "'incremental' only, an approximation for deformable runs: a throat keeps the "
        "conductance of the last factorisation until its radius has moved by more than this "
        "fraction (0 = exact: refactorise whenever radii move); its error is measured by "
        "benchmarks/vapour_tolerance.py", lambda v: 0.0 <= v < 0.1),
    Key("vapour", "factorisation", "str", "auto", "-", "auto, cholmod, superlu",
        "'incremental' only: the sparse factorisation of the kept factor; 'cholmod' = "
        "CHOLMOD's simplicial Cholesky (through netmodel._cholmod, built where "
        "libsuitesparse-dev is installed, see the README, or scikit-sparse; "
        "/timing@vapour_cholmod), "
        "'superlu' = scipy's LU, 'auto' = CHOLMOD when importable, else SuperLU; the answer "
        "is the same up to rounding, /timing@vapour_backend records which one ran",
        choices=("auto", "cholmod", "superlu")),
    Key("run", "mode", "str", "drying", "-", "drying, mechanics",
        "'drying': the coupled drying run; 'mechanics': only the mechanical equilibrium "
        "under the pore pressures of run.pressure_file (no vapour, no drying)",
        choices=("drying", "mechanics")),
    Key("run", "pressure_file", "str", "", "-", "path to a .npy file, (ny, nx) Pa",
        "pore gauge pressures for run.mode = 'mechanics' (relative paths are taken from "
        "the scene file's folder)"),
    Key("stop", "at", "str", "breakthrough", "-", "breakthrough, saturation",
        "stop at the first invasion of a bottom-row pore, or once S <= stop.saturation",
        choices=("breakthrough", "saturation")),
    Key("stop", "saturation", "float", 0.0, "-", "0 <= saturation < 1",
        "target saturation when stop.at = 'saturation'", lambda v: 0.0 <= v < 1.0),
    Key("output", "snapshots", "float_list", [], "-", "each 0 < S < 1",
        "saturations at which to store the occupancy (breakthrough is always stored)",
        _unit_interval_list),
)

KEY_INDEX: dict[str, Key] = {k.path: k for k in KEYS}
SECTIONS: tuple[str, ...] = tuple(dict.fromkeys(k.section for k in KEYS))


def default_scene() -> dict[str, dict[str, Any]]:
    """The paper's default scene (§2.3) as a nested dict of fresh values."""
    scene: dict[str, dict[str, Any]] = {s: {} for s in SECTIONS}
    for k in KEYS:
        scene[k.section][k.name] = list(k.default) if isinstance(k.default, list) else k.default
    return scene


def _suggest(name: str, candidates: list[str]) -> str:
    close = difflib.get_close_matches(name, candidates, n=1, cutoff=0.5)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _section_name(section: str) -> str:
    """``[name]`` for a plain TOML name, else ``[<repr>]``: a message stays one line."""
    plain = section and all(c.isascii() and (c.isalnum() or c in "_-") for c in section)
    return f"[{section}]" if plain else f"[{section!r}]"


def _type_name(kind: str, key: Key) -> str:
    return {
        "int": "an integer",
        "float": "a number",
        "str": "one of " + ", ".join(repr(c) for c in key.choices),
        "bool": "true or false",
        "float_list": "a list of numbers",
    }[kind]


def _coerce(key: Key, value: Any) -> Any:
    """Check the type of ``value`` for ``key`` and return it in canonical form."""
    bad = SceneError(
        f"{key.path} must be {_type_name(key.kind, key)}, got {value!r}"
    )
    if key.kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad
        return int(value)
    if key.kind == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad
        value = float(value)
        if not math.isfinite(value):
            raise SceneError(f"{key.path} must be finite, got {value!r}; allowed: {key.allowed}")
        return value
    if key.kind == "str":
        if not isinstance(value, str):
            raise bad
        if key.choices and value not in key.choices:
            raise SceneError(
                f"{key.path} = {value!r} is not allowed; allowed: "
                + ", ".join(repr(c) for c in key.choices)
                + _suggest(value, list(key.choices))
            )
        return value
    if key.kind == "bool":
        if not isinstance(value, bool):
            raise bad
        return value
    if key.kind == "float_list":
        if not isinstance(value, list) or any(
            isinstance(v, bool) or not isinstance(v, (int, float)) for v in value
        ):
            raise bad
        return [float(v) for v in value]
    raise AssertionError(key.kind)


def _merge(scene: dict[str, dict[str, Any]], doc: dict[str, Any], origin: str) -> None:
    for section, body in doc.items():
        if section not in SECTIONS:
            raise SceneError(
                f"unknown section {_section_name(section)} in {origin}"
                f"{_suggest(section, list(SECTIONS))}; sections are: {', '.join(SECTIONS)}"
            )
        if not isinstance(body, dict):
            raise SceneError(f"[{section}] in {origin} must be a table of keys, got {body!r}")
        for name, value in body.items():
            path = f"{section}.{name}"
            key = KEY_INDEX.get(path)
            if key is None:
                raise SceneError(
                    f"unknown key {path!r} in {origin}{_suggest(path, list(KEY_INDEX))}"
                )
            scene[section][name] = _coerce(key, value)


def parse_override(text: str) -> tuple[str, Any]:
    """Parse one ``--set section.key=value``. Strings may be given without quotes.

    One key, one value, on one line: a line break (which would let the value carry more
    TOML, silently dropped) is refused.
    """
    if any(c in text for c in "\n\r\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029"):
        raise SceneError(f"--set {text!r} holds a line break; allowed: one "
                         f"section.key=value on one line")
    if "=" not in text:
        raise SceneError(f"--set {text!r} must have the form section.key=value")
    path, raw = (s.strip() for s in text.split("=", 1))
    key = KEY_INDEX.get(path)
    if key is None:
        raise SceneError(f"unknown key {path!r} in --set{_suggest(path, list(KEY_INDEX))}")
    if key.kind == "str" and not (raw.startswith('"') or raw.startswith("'")):
        return path, raw
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        raise SceneError(
            f"{path} must be {_type_name(key.kind, key)}, got {raw!r}"
        ) from None
    return path, value


def _check_ranges(scene: dict[str, dict[str, Any]]) -> None:
    for key in KEYS:
        value = scene[key.section][key.name]
        if key.check is not None and not key.check(value):
            raise SceneError(f"{key.path} = {value!r} is out of range; allowed: {key.allowed}")
    net, dis = scene["network"], scene["disorder"]
    r_max = net["mean_throat_radius"] * (1.0 + dis["lambda"])
    if r_max >= net["lattice_spacing"] / 2:
        raise SceneError(
            f"network.mean_throat_radius = {net['mean_throat_radius']!r} is out of range; "
            f"allowed: mean_throat_radius * (1 + lambda) < lattice_spacing / 2 "
            f"= {net['lattice_spacing'] / 2!r} m"
        )
    mech, run = scene["mechanics"], scene["run"]
    if mech["model"] != "rigid":
        a = net["lattice_spacing"] / 2
        if abs(scene["grains"]["radius"] - a) > 1e-9 * a:
            raise SceneError(
                f"grains.radius = {scene['grains']['radius']!r} is out of range for a "
                f"deformable scene; allowed: lattice_spacing / 2 = {a!r} m (particles touch "
                f"at the unstressed lattice spacing)"
            )
    if mech["coupling"] == "quasi_static" and mech["model"] == "newton_2d" \
            and run["mode"] == "drying":
        raise SceneError(
            "mechanics.coupling = 'quasi_static' is not available with mechanics.model = "
            "'newton_2d' (its equilibrium need not be unique where contacts open, so the "
            "radius r(C) the invasion curvature is solved with is not a function of C); "
            "allowed: mechanics.model = 'paper', 'chain_exact' or 'rigid', or "
            "mechanics.coupling = 'after_event'"
        )
    if scene["vapour"]["factorisation"] == "cholmod":
        from .vapour import cholmod_available

        if not cholmod_available():
            raise SceneError(
                "vapour.factorisation = 'cholmod' needs CHOLMOD (netmodel._cholmod, built "
                "by pip install where libsuitesparse-dev is installed, or scikit-sparse), "
                "which is not available here; allowed: 'auto', 'superlu'"
            )
    if mech["kernels"] == "compiled" and mech["model"] in ("paper", "chain_exact"):
        from . import compiled

        if compiled.chains is None:
            raise SceneError(
                "mechanics.kernels = 'compiled' needs netmodel's compiled modules, which are "
                "not built here; allowed: 'auto', 'numba', 'numpy' (or reinstall with a C "
                "compiler)"
            )
    if mech["kernels"] == "numba" and mech["model"] in ("paper", "chain_exact"):
        from .mechanics.solvers import numba_available

        if not numba_available():
            raise SceneError(
                "mechanics.kernels = 'numba' needs numba, which is not importable here; "
                "allowed: 'auto', 'numpy' (or install numba)"
            )
    if run["mode"] == "mechanics":
        if mech["model"] == "rigid":
            raise SceneError(
                "mechanics.model = 'rigid' has nothing to solve with run.mode = 'mechanics'; "
                "allowed: 'paper', 'chain_exact', 'newton_2d'"
            )
        if not run["pressure_file"]:
            raise SceneError(
                "run.pressure_file is required with run.mode = 'mechanics'; "
                "allowed: a .npy file of pore pressures, shape (ny, nx), Pa"
            )


def _resolve(doc: dict, origin: str, overrides, base: Path | None) -> dict:
    """Defaults, then ``doc`` (from ``origin``), then ``--set`` overrides; checked.

    A relative ``run.pressure_file`` given in ``doc`` is taken from folder ``base``.
    """
    scene = default_scene()
    _merge(scene, doc, origin)
    pressure_file = scene["run"]["pressure_file"]
    if base is not None and pressure_file and not Path(pressure_file).is_absolute():
        scene["run"]["pressure_file"] = str((base / pressure_file).resolve())
    for text in overrides:
        dotted, value = parse_override(text)
        section, name = dotted.split(".", 1)
        _merge(scene, {section: {name: value}}, "--set")
    _check_ranges(scene)
    return scene


def _parse(text: str, origin: str) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{origin} is not valid TOML: {exc}") from None


def resolve_scene(path: str | Path | None = None, overrides: list[str] = ()) -> dict:
    """Defaults, then the scene file (if any), then ``--set`` overrides; checked.

    Raises :class:`SceneError` with a one-line message for every kind of bad input.
    """
    if path is None:
        return _resolve({}, "defaults", overrides, None)
    path = Path(path)
    origin = f"scene file {str(path)!r}"
    text = read_text(path, origin)
    return _resolve(_parse(text, origin), repr(str(path)), overrides, path.parent)


def read_text(path: Path, origin: str, error: type[SceneError] = SceneError) -> str:
    """A UTF-8 text file, or one ``error`` line naming ``origin`` (missing, unreadable)."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{origin} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"{origin} cannot be read: {exc}") from None


def resolve_scene_text(text: str, origin: str = "scene text", overrides: list[str] = ()) -> dict:
    """Resolve a scene given as TOML text (e.g. the one stored in a result file)."""
    return _resolve(_parse(text, origin), origin, overrides, None)


def _toml_value(value: Any) -> str:
    """One value as TOML text (for the keys table)."""
    return tomli_w.dumps({"v": value})[len("v = "):].strip()


def scene_to_toml(scene: dict[str, dict[str, Any]]) -> str:
    """The resolved scene as TOML text (written by ``tomli-w``); floats read back exactly."""
    ordered = {section: {k.name: scene[section][k.name] for k in KEYS if k.section == section}
               for section in SECTIONS}
    return tomli_w.dumps(ordered)


class Scene:
    """A resolved, checked scene: the Python face of a scene file.

    >>> s = Scene.load(overrides=["network.nx=20"])
    >>> s["network"]["nx"], s.override({"disorder.lambda": 0.3})["disorder"]["lambda"]
    (20, 0.3)

    ``Scene.load(path, overrides)`` reads a file (or the defaults); ``override`` returns a
    new scene with some keys changed (dotted names, Python values); ``to_toml`` gives the
    text a result file stores. Indexing returns the section dicts; treat them as read-only.
    """

    def __init__(self, values: dict[str, dict[str, Any]]):
        self.values = values

    @classmethod
    def load(cls, path: str | Path | None = None, overrides: list[str] = ()) -> "Scene":
        """Defaults, then the file (if any), then ``section.key=value`` overrides."""
        return cls(resolve_scene(path, list(overrides)))

    @classmethod
    def from_toml(cls, text: str, origin: str = "scene text") -> "Scene":
        """A scene from TOML text."""
        return cls(resolve_scene_text(text, origin))

    def override(self, changes: dict[str, Any] | None = None, **keys: Any) -> "Scene":
        """A new scene with ``{"section.key": value}`` (or ``section__key=value``) changed."""
        changes = dict(changes or {})
        changes.update({k.replace("__", "."): v for k, v in keys.items()})
        values = {sec: dict(body) for sec, body in self.values.items()}
        for dotted, value in changes.items():
            if dotted not in KEY_INDEX:
                raise SceneError(f"unknown key {dotted!r}{_suggest(dotted, list(KEY_INDEX))}")
            section, name = dotted.split(".", 1)
            _merge(values, {section: {name: value}}, "override")
        _check_ranges(values)
        return Scene(values)

    def to_toml(self) -> str:
        """The scene as TOML text (see :func:`scene_to_toml`)."""
        return scene_to_toml(self.values)

    def __getitem__(self, section: str) -> dict[str, Any]:
        return self.values[section]

    def __eq__(self, other) -> bool:
        return isinstance(other, Scene) and self.values == other.values

    def __repr__(self) -> str:
        changed = [f"{k.path}={self.values[k.section][k.name]!r}" for k in KEYS
                   if self.values[k.section][k.name] != k.default]
        return f"Scene({', '.join(changed)})"


def keys_table() -> str:
    """Markdown table of every key: name, unit, default, allowed range, meaning."""
    rows = ["| key | unit | default | allowed | meaning |", "|---|---|---|---|---|"]
    for k in KEYS:
        rows.append(
            f"| `{k.path}` | {k.unit} | `{_toml_value(k.default)}` | {k.allowed} | {k.description} |"
        )
    return "\n".join(rows)


def same_scene(stored_text: str, scene_text: str) -> bool:
    """Do two scene texts resolve to the same scene? A text written before a key existed
    resolves with that key at its default, so it still matches a scene at the default."""
    if stored_text == scene_text:
        return True
    try:
        return resolve_scene_text(stored_text) == resolve_scene_text(scene_text)
    except SceneError:
        return False


def scene_differences(a: dict, b: dict) -> list[str]:
    """``section.key`` of every value that differs between two resolved scenes."""
    keys = sorted({f"{s}.{k}" for part in (a, b) for s, sec in part.items() for k in sec})
    return [key for key in keys
            if a.get(key.split(".")[0], {}).get(key.split(".", 1)[1])
            != b.get(key.split(".")[0], {}).get(key.split(".", 1)[1])]

