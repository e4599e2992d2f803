"""Mechanics of the block-spring lattice: Hertz contacts, Eq. 7 apertures, three solvers.

Pure numpy/scipy. Units SI throughout (m, N, Pa). The drying loop uses::

    lattice = Lattice(nx, ny, a, R, E, eps0)
    solver = make_solver("paper", lattice, substeps=1)     # or "chain_exact", "newton_2d"
    result = solver.solve(pore_pressure)                   # (ny, nx) Pa -> MechanicsResult
    clipped = update_throat_radii(r_vertical, r_horizontal,
                                  result.overlap_horizontal, result.overlap_vertical,
                                  mode="eq7", a=a, R=R,
                                  previous_overlap_horizontal=..., previous_overlap_vertical=...)

"rigid" mechanics is not a model here: the drying code builds no solver for it.

Models and options (anything else raises ValueError naming the option):

==============  ==============================================================
"paper"         substeps (int >= 1, default 1), linear_range (0 < x <= 1, 0.25)
"chain_exact"   tolerance (default 1e-14), max_iterations (default 60)
"newton_2d"     tolerance (default 1e-10, residual / f(h0)), max_iterations (50),
                stability ("eigenvalue" default, or "inertia"), branches ("lowest"
                default: search other equilibria where contacts open, or "continue")
==============  ==============================================================
"""

from __future__ import annotations

from .aperture import (DEFAULT_MIN_RADIUS_FRACTION, RADIUS_UPDATE_MODES, ThroatRadiusUpdate,
                       eq7_increment, horizontal_throat_overlap, update_throat_radii,
                       updated_throat_radii, vertical_throat_overlap, window_radius)
from .hertz import (hertz_coefficient, hertz_energy, hertz_force, hertz_overlap,
                    hertz_stiffness)
from .lattice import Lattice
from .newton2d import tangent_min_eigenvalue_over_K
from .solvers import (ChainExactSolver, ChainIndeterminacy, MechanicsResult, MechanicsState,
                      Newton2DSolver, PaperSolver, chain_indeterminacy)

__all__ = [
    "MODELS",
    "make_solver",
    "Lattice",
    "MechanicsResult",
    "MechanicsState",
    "PaperSolver",
    "ChainExactSolver",
    "ChainIndeterminacy",
    "chain_indeterminacy",
    "Newton2DSolver",
    "tangent_min_eigenvalue_over_K",
    "hertz_coefficient",
    "hertz_force",
    "hertz_stiffness",
    "hertz_overlap",
    "hertz_energy",
    "window_radius",
    "eq7_increment",
    "vertical_throat_overlap",
    "horizontal_throat_overlap",
    "updated_throat_radii",
    "update_throat_radii",
    "ThroatRadiusUpdate",
    "DEFAULT_MIN_RADIUS_FRACTION",
    "RADIUS_UPDATE_MODES",
]

#: model name -> solver class
MODELS = {
    "paper": PaperSolver,
    "chain_exact": ChainExactSolver,
    "newton_2d": Newton2DSolver,
}

_OPTIONS = {
    "paper": ("substeps", "linear_range", "kernel"),
    "chain_exact": ("tolerance", "max_iterations", "kernel"),
    "newton_2d": ("tolerance", "max_iterations", "stability", "branches"),
}


def make_solver(model: str, lattice: Lattice, **options):
    """Build the mechanics solver ``model`` for ``lattice``.

    model: "paper", "chain_exact" or "newton_2d". options: see the module table.
    Raises ValueError (one line naming the model or option and what is allowed).
    """
    if model not in MODELS:
        raise ValueError(f"mechanics model must be one of {tuple(MODELS)}, got {model!r}")
    unknown = sorted(set(options) - set(_OPTIONS[model]))
    if unknown:
        raise ValueError(f"mechanics model {model!r} accepts options {_OPTIONS[model]}, "
                         f"got unknown {tuple(unknown)}")
    return MODELS[model](lattice, **options)
