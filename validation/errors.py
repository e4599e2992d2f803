"""Errors a user can cause; the CLI prints them as one ``error: ...`` line and exits 2."""


class ValidationError(Exception):
    """Base class of every error the ``validation`` CLI reports as one line."""


class InputFileError(ValidationError):
    """An input file is missing, unreadable, of an unknown kind, or lacks a needed field."""


class JobError(ValidationError):
    """A netmodel or dem_check job needed by ``validation all`` could not run at all."""
