"""DEM cross-check of the block-spring mechanics with YADE (run in a subprocess).

YADE is optional: nothing here imports it. :func:`run_dem` runs
``dem_check/yade_worker.py`` under the system interpreter and raises
:class:`YadeMissing` when that is not possible.

Modules: :mod:`~dem_check.packing` (DEM problems as arrays), :mod:`~dem_check.runner`
(run YADE), :mod:`~dem_check.scenes` (media and loads from netmodel scenes and results),
:mod:`~dem_check.compare` (netmodel solvers against DEM), :mod:`~dem_check.theory`
(closed-form references), :mod:`~dem_check.study` (stability map, error against time),
:mod:`~dem_check.results` (HDF5 layout), :mod:`~dem_check.window` (largest sphere
through a throat's window from positions), :mod:`~dem_check.apertures` (DEM-measured
apertures against Eq. 7), :mod:`~dem_check.cli` (``python -m dem_check``).
See ``dem_check/README.md``.
"""

from .errors import (DemBuckled, DemCrashed, DemError, DemNotConverged, DemTimeout, InputError,
                     YadeMissing)
from .packing import DemProblem, chain_problems, lattice_problem
from .runner import (Checkpoint, DemResult, DemSettings, available_precisions, reachable_tolerance,
                     residual_floor, run_dem, yade_available)

__all__ = [
    "DemBuckled", "DemCrashed", "DemError", "DemNotConverged", "DemTimeout", "InputError",
    "YadeMissing", "DemProblem", "chain_problems", "lattice_problem", "Checkpoint",
    "DemResult", "DemSettings", "available_precisions", "reachable_tolerance",
    "residual_floor", "run_dem", "yade_available",
]
