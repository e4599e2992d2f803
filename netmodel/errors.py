"""Errors a user can cause. Each carries one line that names the field and what is allowed."""


class NetmodelError(Exception):
    """Base class for user-facing errors: the CLI prints ``error: <message>`` and exits 2."""


class SceneError(NetmodelError):
    """A scene file or ``--set`` override is malformed, unknown, mistyped or out of range."""


class OutputError(NetmodelError):
    """The result file cannot be written where asked (exists without --overwrite, no folder)."""


class InputFileError(NetmodelError):
    """An input data file named by the scene (for example a pressure field) is unusable."""


class ResumeError(NetmodelError):
    """``run --resume`` was given a file it cannot continue (other scene or version, a
    failed run, no saved state)."""
