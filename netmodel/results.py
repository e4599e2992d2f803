"""HDF5 result files: written through the schema, to a temporary file, renamed when whole.

The layout is :data:`netmodel.schema.FIELDS` (the README's tables are generated from it).
:func:`write_result` checks every field of a :class:`~netmodel.result.Result` against the
schema before it writes anything; :func:`load` reads a file back into a ``Result``.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import stat
import tempfile
from pathlib import Path

import h5py
import numpy as np

from . import schema
from .errors import InputFileError, OutputError, WriteError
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


#: the temporary file of a write is ``.<name>.<8 random characters>.tmp`` beside the target
TEMP_SUFFIX = ".tmp"
_TEMP_RANDOM = 8  # characters tempfile adds


def name_max(folder: str | Path) -> int:
    """The longest file name (bytes) the file system of ``folder`` allows (NAME_MAX)."""
    try:
        return int(os.pathconf(folder, "PC_NAME_MAX"))
    except (OSError, ValueError):
        return 255


def temp_prefix(path: str | Path) -> str:
    """``.<name>.``, the name shortened (on its encoded bytes) so that the whole temporary
    name, prefix + 8 random characters + ``.tmp``, fits the folder's NAME_MAX."""
    path = Path(path)
    budget = name_max(path.parent) - _TEMP_RANDOM - len(TEMP_SUFFIX) - 2
    name = path.name
    while name and len(os.fsencode(name)) > budget:
        name = name[:-1]
    return f".{name}."


def _mkstemp(path: Path) -> tuple[int, str]:
    return tempfile.mkstemp(prefix=temp_prefix(path), suffix=TEMP_SUFFIX, dir=path.parent)


def _write_failed(path: Path, exc: OSError, option: str = "") -> WriteError:
    what = f"{option} {str(path)!r}" if option else repr(str(path))
    reason = exc.strerror or " ".join(str(exc).split())
    return WriteError(f"writing {what} failed: {reason}; nothing was written under that name "
                      f"(a previous file there is kept)")


def _check_name_length(path: Path, option: str) -> None:
    limit = name_max(path.parent) if path.parent.is_dir() else 255
    if len(os.fsencode(path.name)) > limit:
        raise OutputError(f"{option} {str(path)!r}: the file name is "
                          f"{len(os.fsencode(path.name))} bytes long; allowed: at most "
                          f"{limit} (NAME_MAX of the folder)")


def probe_writable(path: str | Path, option: str = "--out") -> None:
    """Create and remove a temporary file beside ``path`` exactly as a write would; raise
    :class:`OutputError` (one line) if that fails: a folder the user may not write, a
    read-only file system, a name too long for the file system."""
    path = Path(path)
    _check_name_length(path, option)
    try:
        fd, tmp = _mkstemp(path)
    except OSError as exc:
        raise OutputError(f"{option} {str(path)!r}: cannot create a file in folder "
                          f"{str(path.parent)!r} ({exc.strerror or exc}); allowed: a folder "
                          f"this user can write on a writable file system") from None
    os.close(fd)
    os.unlink(tmp)


def _is_result_file(path: Path) -> bool:
    """An HDF5 file with a root attribute ``scene``: a netmodel or dem_check result."""
    try:
        if not h5py.is_hdf5(str(path)):
            return False
        with h5py.File(path, "r") as h5:
            return "scene" in h5.attrs
    except (OSError, ValueError):
        return False


def check_target(path: str | Path, overwrite: bool, option: str = "--out",
                 inputs=()) -> Path:
    """Check a result path before any work is done; raise :class:`OutputError` (one line).

    Refused, whatever ``overwrite`` says: a folder, a missing folder, one of ``inputs``
    (the files the command reads), anything that is not a regular file (a FIFO, a device
    such as /dev/null, a socket), and an existing file that is not a result (HDF5 with a
    ``scene`` attribute). An existing result needs ``overwrite``. Last, a temporary file is
    created and removed beside it (:func:`probe_writable`).
    """
    out = Path(path)
    text = str(path)
    _check_name_length(out, option)
    if out.is_dir():
        raise OutputError(f"{option} {text!r} is a folder; give a file name such as run.h5")
    if not out.parent.exists() or not out.parent.is_dir():
        raise OutputError(f"{option} {text!r}: folder {str(out.parent)!r} does not exist")
    for source in inputs:
        if source is None:
            continue
        try:
            same = out.exists() and os.path.samefile(out, source)
        except OSError:
            same = False
        if same or os.path.abspath(out) == os.path.abspath(source):
            raise OutputError(f"{option} {text!r} is the input file {str(source)!r}; allowed: "
                              f"a different file name")
    if out.exists() or out.is_symlink():
        try:
            mode = os.stat(out).st_mode
        except OSError as exc:  # a dangling link, say
            raise OutputError(f"{option} {text!r} exists but cannot be inspected "
                              f"({exc.strerror or exc}); allowed: a new name or a result "
                              f"file") from None
        if not stat.S_ISREG(mode):
            raise OutputError(f"{option} {text!r} exists and is not a regular file (a FIFO, a "
                              f"device or a socket); it is never replaced, even with "
                              f"--overwrite; allowed: a new name or a result file")
        if not _is_result_file(out):
            raise OutputError(f"{option} {text!r} exists and is not a result file (not HDF5 "
                              f"with a 'scene' attribute); it is never replaced, even with "
                              f"--overwrite; allowed: a new name, or remove it yourself")
        if not overwrite:
            raise OutputError(f"{option} {text!r} exists; pass --overwrite to replace it")
    probe_writable(out, option)
    return out


def _write_bytes(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]
    os.fsync(fd)


def atomic_text(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to a temporary file beside ``path`` and rename it into place,
    so ``path`` is never half-written; on any error the temporary file is removed (an
    ``OSError`` such as a full disk becomes :class:`~netmodel.errors.WriteError`)."""
    path = Path(path)
    _atomic_bytes(path, text.encode("utf-8"))


def _atomic_bytes(path: Path, data: bytes) -> None:
    try:
        fd, tmp = _mkstemp(path)
    except OSError as exc:
        raise _write_failed(path, exc) from None
    try:
        try:
            _write_bytes(fd, data)
        finally:
            os.close(fd)
        os.chmod(tmp, _default_mode())  # mkstemp makes 0600; results are for sharing
        os.replace(tmp, path)
    except BaseException as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise _write_failed(path, exc) from None
        raise


_IMAGES = itertools.count()  # distinct names for the in-memory files


@contextlib.contextmanager
def atomic_h5(path: str | Path):
    """An HDF5 file built in memory; on success its image is written to a temporary file
    beside ``path`` and renamed to ``path``; on any error nothing is left, so ``path`` is
    never a half-written file and a previous file there is kept.

    Building the file in memory keeps HDF5 away from a full disk (its own writes fail
    inside the library, which can crash the process): the bytes are written here, where
    a full disk is an ``OSError``, reported as :class:`~netmodel.errors.WriteError`.
    """
    path = Path(path)
    with h5py.File(f"{path.name}.{os.getpid()}.{next(_IMAGES)}", "w", driver="core",
                   backing_store=False) as h5:
        yield h5
        h5.flush()
        image = h5.id.get_file_image()
    _atomic_bytes(path, image)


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


def comparable_items(path: str | Path) -> dict[str, tuple]:
    """Every dataset and attribute of a result file except ``/timing``, as (dtype, shape,
    raw bytes): two files hold the same result bit for bit when these are equal (how
    determinism and ``run --resume`` are checked)."""
    out = {}
    with h5py.File(path, "r") as h5:
        for k, v in h5.attrs.items():
            out["/@" + k] = np.asarray(v)

        def visit(name, obj):
            if hasattr(obj, "shape"):
                out["/" + name] = np.asarray(obj[()])
            for k, v in obj.attrs.items():
                out[f"/{name}@{k}"] = np.asarray(v)

        h5.visititems(visit)
    return {k: (v.dtype.str, v.shape, v.tobytes()) for k, v in out.items()
            if not k.startswith("/timing")}

