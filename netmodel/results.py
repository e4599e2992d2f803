"""HDF5 result files: written through the schema, to a temporary file, renamed when whole.

The layout is :data:`netmodel.schema.FIELDS` (the README's tables are generated from it).
:func:`write_result` checks every field of a :class:`~netmodel.result.Result` against the
schema before it writes anything; :func:`load` reads a file back into a ``Result``.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

import h5py
import numpy as np

from . import schema
from .errors import InputFileError
from .result import Result


def _compress(value) -> dict:
    """gzip for the occupancy and cluster maps (bool/int, compressible), nothing else."""
    arr = np.asarray(value)
    if arr.ndim == 2 and arr.dtype.kind in "bi" and arr.size > 1:
        return {"compression": "gzip"}
    return {}


def write_fields(h5: h5py.File, fields: dict[str, object]) -> None:
    """Write ``{schema path: value}`` into an open file (groups created as needed)."""
    for path, value in fields.items():
        group, attr = schema.split_path(path)
        if attr is not None:
            target = h5.require_group(group) if group != "/" else h5
            target.attrs[attr] = value
        else:
            h5.create_dataset(path, data=value, **_compress(value))


def result_fields(result: Result) -> dict[str, object]:
    """The result's fields, checked against the schema (raises ``SchemaError``)."""
    fields = result.to_fields()
    scene = result.scene.values
    schema.check(fields, schema.run_kinds(scene), result.events,
                 scene["network"]["nx"], scene["network"]["ny"])
    return fields


def _default_mode() -> int:
    """The permissions a plain ``open()`` would give a new file under the current umask."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def atomic_text(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to a temporary file beside ``path`` and rename it into place,
    so ``path`` is never half-written; on any error the temporary file is removed."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.chmod(tmp, _default_mode())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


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


def write_result(path: str | Path, result: Result) -> Path:
    """Write ``result`` to ``path`` atomically (see :func:`atomic_h5`), schema-checked."""
    fields = result_fields(result)
    with atomic_h5(path) as h5:
        write_fields(h5, fields)
    return Path(path)


def read_fields(path: str | Path) -> dict[str, object]:
    """Every field of a result file as ``{schema path: value}``, validated by the schema."""
    try:
        h5 = h5py.File(path, "r")
    except (OSError, ValueError) as exc:
        raise InputFileError(f"result file {str(path)!r} cannot be read as HDF5: "
                             f"{' '.join(str(exc).split())}") from None
    with h5:
        try:
            schema.validate_file(h5, f"result file {str(path)!r}")
        except schema.SchemaError as exc:
            raise InputFileError(str(exc)) from None
        return schema.read_all(h5)


def load(path: str | Path) -> Result:
    """Read a result file (any run mode) into a :class:`~netmodel.result.Result`."""
    return Result.from_fields(read_fields(path))


def read_series(path: str | Path) -> dict[str, np.ndarray]:
    """All ``/series`` arrays of a result file."""
    return dict(load(path).series)
