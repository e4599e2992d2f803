"""DEM cross-check of the block-spring mechanics with YADE (run in a subprocess).

YADE is optional: nothing here imports it. :func:`run_dem` runs
``dem_check/yade_worker.py`` under the system interpreter and raises
:class:`YadeMissing` when that is not possible.
"""

from .errors import DemBuckled, DemCrashed, DemError, DemNotConverged, DemTimeout, YadeMissing
from .packing import DemProblem, chain_problems, lattice_problem
from .runner import DemResult, DemSettings, available_precisions, run_dem, yade_available

__all__ = [
    "DemBuckled", "DemCrashed", "DemError", "DemNotConverged", "DemTimeout", "YadeMissing",
    "DemProblem", "chain_problems", "lattice_problem",
    "DemResult", "DemSettings", "available_precisions", "run_dem", "yade_available",
]
