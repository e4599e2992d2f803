"""Errors of the DEM cross-check. Each carries one line saying what failed and what to do.

Errors raised after a run attach the partial :class:`dem_check.runner.DemResult` as
``.result`` (None when the worker wrote nothing), so a caller can still report it.
"""


class DemError(Exception):
    """Base class: the DEM cross-check could not produce a converged equilibrium."""

    def __init__(self, message: str, result=None):
        super().__init__(message)
        self.result = result


class YadeMissing(DemError):
    """The system interpreter or the YADE module for the chosen precision is absent."""


class DemTimeout(DemError):
    """The run exceeded its wall-time budget (worker cap or hard subprocess timeout)."""


class DemNotConverged(DemError):
    """The step cap was reached before the residual fell below the tolerance."""


class DemCrashed(DemError):
    """The worker failed: an exception in YADE, a signal, or no/invalid output file."""


class DemBuckled(DemError):
    """The packing left the lattice: a particle moved farther than the buckling threshold."""


class InputError(Exception):
    """A user-supplied input is unusable: a missing or unreadable scene or result file, a bad
    snapshot index or option value, an existing output without --overwrite. The CLI prints
    ``error: <message>`` and exits 2."""
