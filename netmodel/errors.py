"""Errors a user can cause. Each carries one line that names the field and what is allowed.

``exit_code`` is what the command line exits with after printing ``error: <message>``:
2 for bad input (the default), 1 for a failure of the run or of writing its result.
"""


class NetmodelError(Exception):
    """Base class for user-facing errors: the CLI prints ``error: <message>`` and exits 2."""

    exit_code = 2


class SceneError(NetmodelError):
    """A scene file or ``--set`` override is malformed, unknown, mistyped or out of range."""


class OutputError(NetmodelError):
    """The result file cannot be written where asked (exists without --overwrite, no folder,
    an unwritable folder, a name too long, a target that is not a result file)."""


class WriteError(OutputError):
    """Writing the result failed on the way (disk full, an I/O error): exit 1. The
    temporary file is removed and any previous file under the final name is kept."""

    exit_code = 1


class SolverError(NetmodelError):
    """A solver failed during the run (a mechanics state that is not finite, a vapour
    system that cannot be factorised): the run stops, its partial result is kept, exit 1."""

    exit_code = 1


class InputFileError(NetmodelError):
    """An input data file named by the scene (for example a pressure field) is unusable."""


class ResumeError(NetmodelError):
    """``run --resume`` was given a file it cannot continue (other scene or version, a
    failed run, no saved state)."""
