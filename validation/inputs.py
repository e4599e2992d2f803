"""Input files of a report: netmodel results, dem_check results, stability-study manifests.

Every input is opened read-only and classified by what it holds:

* ``netmodel``: a netmodel drying result (root attr ``scene``, ``/series``), README layout;
* ``netmodel_mechanics``: a mechanics-only netmodel result (``run_mode = "mechanics"``);
* ``dem_run`` / ``dem_study``: dem_check files (root attr ``format`` = ``dem_check.run/1`` or
  ``dem_check.study/1``, layout in :mod:`dem_check.results`);
* ``stability``: a JSON manifest written by :mod:`validation.stability` (``format`` =
  ``validation.stability/1``) naming one netmodel result (and optionally one dem_check run)
  per case.

Every dataset and attribute a report reads goes through :class:`H5Input`, which records it;
:meth:`H5Input.write_extract` then writes exactly those fields, at the same paths and with
the same root attributes, into a small HDF5 file that is itself a valid input of the same
kind. A report rebuilt from its own ``data/`` folder therefore shows the same numbers.

Nothing here computes physics: it reads stored fields.
"""

from __future__ import annotations

import hashlib
import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from .errors import InputFileError

__all__ = ["H5Input", "StabilityManifest", "StabilityCase", "open_input", "sha256",
           "STABILITY_FORMAT"]

STABILITY_FORMAT = "validation.stability/1"


def sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _text(value) -> str:
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, np.ndarray) and value.shape == ():
        return _text(value[()])
    return str(value)


class H5Input:
    """A read-only HDF5 input whose reads are recorded for the report's data extract.

    ``kind`` is one of ``netmodel``, ``netmodel_mechanics``, ``dem_run``, ``dem_study``.
    Missing fields raise :class:`InputFileError` naming the file and the field.
    """

    def __init__(self, path: str | Path, label: str | None = None):
        self.path = Path(path)
        self.label = label or self.path.stem
        try:
            self._h5 = h5py.File(self.path, "r")
        except OSError as exc:
            raise InputFileError(f"input {str(self.path)!r} cannot be read as HDF5: "
                                 f"{' '.join(str(exc).split())}") from None
        self._datasets: dict[str, np.ndarray] = {}
        self._attr_groups: set[str] = {"/"}
        #: extra root attributes written into the extract (provenance, summaries of fields
        #: the extract does not copy)
        self.extract_attrs: dict = {}
        try:
            self.kind = self._classify()
            self.root_attrs = {k: self._h5.attrs[k] for k in self._h5.attrs}
            self._scene = None
            self._validate()
        except BaseException:
            self._h5.close()
            raise

    # ------------------------------------------------------------------ classification
    def _classify(self) -> str:
        a = self._h5.attrs
        if "format" in a:
            fmt = _text(a["format"])
            if fmt.startswith("dem_check.run/"):
                return "dem_run"
            if fmt.startswith("dem_check.study/"):
                return "dem_study"
            raise InputFileError(f"input {str(self.path)!r} has format {fmt!r}; allowed: "
                                 f"dem_check.run/1, dem_check.study/1 or a netmodel result")
        if "scene" in a:
            if _text(a.get("run_mode", "drying")) == "mechanics":
                return "netmodel_mechanics"
            if "series" not in self._h5:
                raise InputFileError(f"input {str(self.path)!r} is a netmodel result without "
                                     f"/series (a truncated or foreign file)")
            return "netmodel"
        raise InputFileError(f"input {str(self.path)!r} is HDF5 but neither a netmodel result "
                             f"(root attr 'scene') nor a dem_check file (root attr 'format')")

    def _validate(self) -> None:
        """Check up front that the fields every figure relies on are there and consistent,
        so that a malformed file is one clear error instead of a failure mid-report."""
        if self.kind == "netmodel":
            sc = self.scene
            for section, key in (("network", "nx"), ("network", "ny"),
                                 ("boundary_layer", "rows"), ("disorder", "lambda"),
                                 ("disorder", "seed"), ("grains", "eps0"),
                                 ("grains", "young_modulus"), ("grains", "radius"),
                                 ("mechanics", "model")):
                if key not in sc.get(section, {}):
                    raise InputFileError(f"input {str(self.path)!r}: stored scene lacks "
                                         f"{section}.{key}")
            from netmodel import schema

            required = tuple(f"/series/{name}" for name in ("time_nd", "saturation", "rate_nd"))
            if "series/time_nd" not in self._h5:
                raise InputFileError(f"input {str(self.path)!r}: no /series/time_nd")
            n = self._h5["series/time_nd"].shape[0] - 1
            if self._h5["series/time_nd"].ndim != 1 or n < 0:
                raise InputFileError(f"input {str(self.path)!r}: /series/time_nd has shape "
                                     f"{self._h5['series/time_nd'].shape}; all series must be "
                                     f"(n+1,), n >= 0")
            try:
                schema.check_layout(self._h5, schema.run_kinds(sc), n, int(sc["network"]["nx"]),
                                    int(sc["network"]["ny"]), required)
            except schema.SchemaError as exc:
                raise InputFileError(f"input {str(self.path)!r}: {exc}") from None
            for path in required:
                self.ds(path.lstrip("/"))  # checked fields are part of every extract
        elif self.kind in ("dem_run", "dem_study"):
            cases = [""]
            if self.kind == "dem_study":
                for name in ("stability", "cases"):
                    if name not in self._h5:
                        raise InputFileError(f"input {str(self.path)!r} (dem_check study) has "
                                             f"no /{name}")
                cases = [f"/cases/{k}" for k in self._h5["cases"].keys()]
            for p in cases:
                med = f"{p}/medium"
                if med not in self._h5:
                    raise InputFileError(f"input {str(self.path)!r}: no {med}")
                a = self._h5[med].attrs
                for key in ("nx", "ny", "R", "E", "eps0"):
                    if key not in a:
                        raise InputFileError(f"input {str(self.path)!r}: {med} lacks "
                                             f"attribute {key!r}")
                shape = (int(a["ny"]) + 1, int(a["nx"]) + 1, 2)
                if self.kind == "dem_run":
                    dems = {"dem": _text(self._h5.attrs.get("kind", "lattice")) == "lattice"}
                else:
                    dems = {"dem_lattice": True, "dem_chains": False}
                for d, lattice in dems.items():
                    g = f"{p}/{d}"
                    if g not in self._h5:
                        continue
                    if "status" not in self._h5[g].attrs:
                        raise InputFileError(f"input {str(self.path)!r}: {g} lacks attribute "
                                             f"'status'")
                    # the report draws the lattice equilibrium (chains: status and errors)
                    self.attrs(g)
                    if lattice and (f"{g}/displacement" not in self._h5 or
                                    self._h5[f"{g}/displacement"].shape != shape):
                        raise InputFileError(f"input {str(self.path)!r}: {g}/displacement is "
                                             f"missing or not of shape {shape}")
                    if lattice:
                        self.ds(f"{g}/displacement")
                if f"{p}/netmodel" not in self._h5:
                    raise InputFileError(f"input {str(self.path)!r}: no {p}/netmodel")
                self.attrs(med)
                self.attrs(f"{p}/netmodel")

    # ------------------------------------------------------------------ reading
    def close(self) -> None:
        self._h5.close()

    def has(self, name: str) -> bool:
        return name in self._h5

    def keys(self, group: str) -> list[str]:
        """Member names of ``group`` (numeric names in numeric order)."""
        g = self._group(group)
        return sorted(g.keys(), key=lambda k: (0, int(k), "") if k.isdigit() else (1, 0, k))

    def _group(self, name: str) -> h5py.Group:
        if name not in self._h5:
            raise InputFileError(f"input {str(self.path)!r} has no {name!r}")
        obj = self._h5[name]
        if not isinstance(obj, h5py.Group):
            raise InputFileError(f"input {str(self.path)!r}: {name!r} is not a group")
        return obj

    def ds(self, name: str) -> np.ndarray:
        """The dataset ``name`` (absolute path) as an array; recorded for the extract."""
        name = "/" + name.strip("/")
        if name in self._datasets:
            return self._datasets[name]
        if name not in self._h5 or not isinstance(self._h5[name], h5py.Dataset):
            raise InputFileError(f"input {str(self.path)!r} ({self.kind}) has no dataset "
                                 f"{name!r}")
        try:
            value = self._h5[name][()]
        except OSError as exc:
            raise InputFileError(f"input {str(self.path)!r}: dataset {name!r} cannot be read: "
                                 f"{' '.join(str(exc).split())}") from None
        if isinstance(value, np.ndarray) and value.dtype.kind == "O":
            value = np.array([_text(v) for v in value.ravel()], dtype=object).reshape(value.shape)
        self._datasets[name] = value
        self._attr_groups.add(name)
        return value

    def peek(self, name: str) -> np.ndarray:
        """Read dataset ``name`` without recording it for the extract (for whole-file scans
        whose result is recorded in :attr:`extract_attrs` instead)."""
        name = "/" + name.strip("/")
        if name in self._datasets:
            return self._datasets[name]
        try:
            return self._h5[name][()]
        except (OSError, KeyError) as exc:
            raise InputFileError(f"input {str(self.path)!r}: dataset {name!r} cannot be "
                                 f"read: {' '.join(str(exc).split())}") from None

    def attrs(self, name: str = "/") -> dict:
        """Attributes of a group or dataset (``/`` = root), recorded for the extract."""
        name = "/" + name.strip("/") if name != "/" else "/"
        if name != "/" and name not in self._h5:
            raise InputFileError(f"input {str(self.path)!r} ({self.kind}) has no {name!r}")
        self._attr_groups.add(name)
        obj = self._h5[name]
        return {k: (_text(v) if isinstance(v, (bytes, str)) else v) for k, v in obj.attrs.items()}

    def attr(self, name: str, key: str):
        a = self.attrs(name)
        if key not in a:
            raise InputFileError(f"input {str(self.path)!r}: {name!r} has no attribute {key!r}")
        return a[key]

    def all_datasets(self) -> list[str]:
        """Absolute names of every dataset in the file."""
        out: list[str] = []
        self._h5.visititems(lambda n, o: out.append("/" + n) if isinstance(o, h5py.Dataset)
                            else None)
        return out

    # ------------------------------------------------------------------ netmodel helpers
    @property
    def scene(self) -> dict:
        """The resolved scene stored in a netmodel result (TOML attr ``scene``)."""
        if self._scene is None:
            try:
                self._scene = tomllib.loads(_text(self.attr("/", "scene")))
            except tomllib.TOMLDecodeError as exc:
                raise InputFileError(f"input {str(self.path)!r}: attribute 'scene' is not "
                                     f"valid TOML: {exc}") from None
            for section in ("network", "boundary_layer", "disorder", "grains", "mechanics"):
                if section not in self._scene:
                    raise InputFileError(f"input {str(self.path)!r}: stored scene has no "
                                         f"[{section}] table")
        return self._scene

    def snapshot_key(self, kind: str = "breakthrough") -> str | None:
        """The ``/snapshots/<k>`` key whose attr ``kind`` equals ``kind``, or None."""
        if not self.has("snapshots"):
            return None
        for k in self.keys("snapshots"):
            if _text(self.attrs(f"snapshots/{k}").get("kind", "")) == kind:
                return k
        return None

    # ------------------------------------------------------------------ extract
    def write_extract(self, out: str | Path) -> Path:
        """Write every recorded dataset and attribute set to ``out`` (HDF5, gzip)."""
        out = Path(out)
        with h5py.File(out, "w") as dst:
            for k, v in self._h5.attrs.items():
                dst.attrs[k] = v
            if "validation_source_sha256" not in self._h5.attrs:
                dst.attrs["validation_source"] = str(self.path)
                dst.attrs["validation_source_sha256"] = sha256(self.path)
            for k, v in self.extract_attrs.items():
                dst.attrs[k] = v
            # datasets whose attributes were read are copied whole (they are small: load
            # pressures), so that the extract holds the same attributes at the same path
            wanted = dict(self._datasets)
            for name in self._attr_groups:
                if name != "/" and isinstance(self._h5[name], h5py.Dataset) and name not in wanted:
                    wanted[name] = self._h5[name][()]
            for name, value in sorted(wanted.items()):
                src = self._h5[name]
                kw = {}
                if isinstance(value, np.ndarray) and value.size > 64 and value.dtype.kind != "O":
                    kw = dict(compression="gzip", compression_opts=9, shuffle=True)
                dst.create_dataset(name, data=src[()], dtype=src.dtype, **kw)
            for name in sorted(self._attr_groups):
                if name == "/":
                    continue
                src = self._h5[name]
                if name not in dst:
                    dst.require_group(name)
                for k, v in src.attrs.items():
                    dst[name].attrs[k] = v
        return out


@dataclass
class StabilityCase:
    """One case of a stability study, as the manifest records it."""

    name: str
    group: str
    description: str
    model: str
    sets: list
    command: str
    status: str  # "finished" | "failed" | "timeout"
    error: str
    wall_time_s: float
    result: H5Input | None
    dem_command: str = ""
    dem_status: str = ""  # "" (not run) | "ok" | "failed" | "timeout"
    dem_error: str = ""
    dem: H5Input | None = None
    info: dict = field(default_factory=dict)


@dataclass
class StabilityManifest:
    """A stability-study manifest (JSON) and the result files it names."""

    path: Path
    data: dict
    cases: list

    def close(self) -> None:
        for c in self.cases:
            for f in (c.result, c.dem):
                if f is not None:
                    f.close()


def _read_manifest(path: Path) -> StabilityManifest:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputFileError(f"input {str(path)!r} is not a readable JSON file: "
                             f"{' '.join(str(exc).split())}") from None
    if not isinstance(data, dict) or data.get("format") != STABILITY_FORMAT:
        raise InputFileError(f"input {str(path)!r} is JSON but not a stability manifest "
                             f"(format {STABILITY_FORMAT!r})")
    if not isinstance(data.get("cases"), list) or not data["cases"]:
        raise InputFileError(f"input {str(path)!r}: 'cases' must be a non-empty list")
    cases = []
    for k, c in enumerate(data["cases"]):
        try:
            name, status = str(c["name"]), str(c["status"])
        except (KeyError, TypeError):
            raise InputFileError(f"input {str(path)!r}: case {k} lacks 'name' or 'status'") \
                from None
        result = dem = None
        if c.get("result"):
            rp = (path.parent / c["result"])
            if not rp.exists():
                raise InputFileError(f"input {str(path)!r}: case {name!r} names result "
                                     f"{str(rp)!r}, which does not exist")
            result = H5Input(rp, label=name)
            if result.kind != "netmodel":
                raise InputFileError(f"input {str(path)!r}: case {name!r}: {str(rp)!r} is a "
                                     f"{result.kind} file, not a netmodel drying result")
        elif status == "finished":
            raise InputFileError(f"input {str(path)!r}: case {name!r} is 'finished' but names "
                                 f"no result file")
        if c.get("dem_result"):
            dp = path.parent / c["dem_result"]
            if not dp.exists():
                raise InputFileError(f"input {str(path)!r}: case {name!r} names DEM result "
                                     f"{str(dp)!r}, which does not exist")
            dem = H5Input(dp, label=f"{name}_dem")
            if dem.kind != "dem_run":
                raise InputFileError(f"input {str(path)!r}: case {name!r}: {str(dp)!r} is not "
                                     f"a dem_check run file")
        cases.append(StabilityCase(
            name=name, group=str(c.get("group", "")), description=str(c.get("description", "")),
            model=str(c.get("model", "")), sets=list(c.get("sets", [])),
            command=str(c.get("command", "")), status=status, error=str(c.get("error", "")),
            wall_time_s=float(c.get("wall_time_s", float("nan"))), result=result,
            dem_command=str(c.get("dem_command", "")), dem_status=str(c.get("dem_status", "")),
            dem_error=str(c.get("dem_error", "")), dem=dem, info=dict(c.get("info", {}))))
    return StabilityManifest(path=path, data=data, cases=cases)


def open_input(path: str | Path):
    """Open one input: an :class:`H5Input` or a :class:`StabilityManifest`.

    Raises :class:`InputFileError` (one line) for a missing, unreadable or unknown file.
    """
    p = Path(path)
    if not p.exists():
        raise InputFileError(f"input {str(p)!r} does not exist")
    if p.is_dir():
        raise InputFileError(f"input {str(p)!r} is a folder; give result files (.h5) or a "
                             f"stability manifest (.json)")
    try:
        is_h5 = h5py.is_hdf5(str(p))
    except OSError as exc:
        raise InputFileError(f"input {str(p)!r} cannot be read: {exc}") from None
    if is_h5:
        return H5Input(p)
    if p.suffix.lower() == ".json":
        return _read_manifest(p)
    raise InputFileError(f"input {str(p)!r} is neither HDF5 (a netmodel or dem_check result) "
                         f"nor a stability manifest (.json)")
