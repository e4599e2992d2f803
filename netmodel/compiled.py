"""The optional compiled modules (``setup.py``), or None where they were not built.

``events``: :mod:`netmodel._events`, the engine's per-event loops. The engine looks it up at
each use, so setting it to None (as the tests do) runs the NumPy rules everywhere.

``cholmod``: :mod:`netmodel._cholmod`, the vapour solver's CHOLMOD factorisations and
orders through CHOLMOD's C interface (the same numbers as scikit-sparse's, with the kept
factor's symbolic analysis free to run on a thread of its own), or None where CHOLMOD's
headers were not found at the build; the engine then factorises through scikit-sparse, or
SuperLU where that is missing too.

``chains``: the ``paper`` model's per-event arithmetic (:mod:`netmodel._chains`, or its
AVX2 build :mod:`netmodel._chains_avx2` where the CPU has AVX2: the same numbers, with the
critical deficits and the vapour factor's entries from :mod:`netmodel._events`) behind the
interface of the numba kernels (:mod:`netmodel.kernels`), which ``mechanics.kernels``
selects ("compiled", or "auto" where built); None where either module is not built.
"""

from __future__ import annotations

import numpy as np

from .meniscus import CURVATURE_MAX_ITERATIONS, CURVATURE_RTOL

try:
    from . import _events as events
except ImportError:  # pragma: no cover - a build without a C compiler
    events = None

try:
    from . import _cholmod as cholmod
except ImportError:  # pragma: no cover - built without CHOLMOD's headers
    cholmod = None


def _has_avx2() -> bool:
    """Does this CPU run AVX2 (as NumPy's dispatcher found at its start)?"""
    try:
        from numpy._core._multiarray_umath import __cpu_features__
    except ImportError:  # NumPy 1.x
        try:
            from numpy.core._multiarray_umath import __cpu_features__
        except ImportError:  # pragma: no cover
            return False
    return bool(__cpu_features__.get("AVX2", False))


_chains = None
if _has_avx2():
    try:
        from . import _chains_avx2 as _chains
    except ImportError:  # pragma: no cover - built without it
        pass
if _chains is None:
    try:
        from . import _chains
    except ImportError:  # pragma: no cover - a build without a C compiler
        _chains = None


def kept_values(radius, prefactor_pi, length, bl_values, entry_source, stored_entries,
                diag_throat, diag_other, air, bl_diagonal, column_first, order):
    """The kept vapour factor's stored entries from :mod:`netmodel._events`, with the
    arguments and result of :func:`netmodel.kernels.kept_values` (``air``: bool per
    unknown)."""
    out = np.empty(stored_entries.size)
    _EVENTS.kept_values(radius, prefactor_pi, length, bl_values, entry_source,
                        stored_entries, diag_throat, diag_other, air,
                        bl_diagonal, column_first, order, out)
    return out


def common_curvature(deficit, radius):
    """:func:`netmodel.meniscus.cluster_curvature` of one cluster holding ``deficit``
    (m^3) behind menisci of radii ``radius`` (m), from :mod:`netmodel._events`: the same
    number bit for bit (NumPy's sin, cos and arcsin; the split rule's common curvature,
    :func:`netmodel.clusters.split_deficit`), 1/m."""
    radius = np.ascontiguousarray(radius, dtype=float)
    return _EVENTS.common_curvature(float(deficit), radius, radius ** 4, CURVATURE_RTOL,
                                    CURVATURE_MAX_ITERATIONS, np.sin, np.cos, np.arcsin)


class ChainKernels:
    """:mod:`netmodel.kernels`' functions, compiled without numba: the same arguments, the
    same results bit for bit (tests/mechanics/test_chain_kernels.py), the exact chain
    solves of ``chain_exact`` and of ``paper``'s fallback included. A function this module
    lacks is numba's, which is then loaded at its first use."""

    name = "compiled"

    def __init__(self, module) -> None:
        #: the build this object runs (netmodel._chains or netmodel._chains_avx2)
        self.module = module
        for function in ("chain_loads", "paper_steps", "chain_state", "publish",
                         "eq7_update_throats", "cluster_curvature", "chain_exact",
                         "chain_exact_step"):
            setattr(self, function, getattr(module, function))
        #: this module's own: chain_state and publish of an n x n lattice's one block in
        #: one call (the solvers compose the two where a kernel set lacks it)
        self.chain_commit = module.chain_commit
        #: this module's own: the engine's stage (iv), curvatures and pressures in one call
        #: (the numba kernels have no such function; the engine composes it there)
        self.cluster_pressures = module.cluster_pressures

    @staticmethod
    def critical_deficits(owner, radius, radius4, n_pores, alive, pore_volume):
        """V*_c (m^3) per cluster id, as :func:`netmodel.kernels.critical_deficits`
        (``radius4`` = radius**4 per meniscus, m^4)."""
        out = np.empty(n_pores.size)
        _EVENTS.critical_deficits(owner, radius, None, radius4, n_pores, alive, pore_volume,
                                 np.pi / 6.0, out)  # None: radius4 is per meniscus
        return out

    kept_values = staticmethod(kept_values)

    def __getattr__(self, name: str):
        if name.startswith("__"):
            raise AttributeError(name)
        from . import kernels  # numba, for what is not compiled here

        return getattr(kernels, name)


def kernels_name(kernels) -> str:
    """"compiled", "numba" or "numpy": which chain kernels ``kernels`` are (None: NumPy)."""
    return "numpy" if kernels is None else getattr(kernels, "name", "numba")


#: the events module as built (the tests set ``events`` to None for the NumPy rules; the
#: chain kernels keep theirs, as the numba kernels they stand for keep theirs)
_EVENTS = events
chains = ChainKernels(_chains) if _chains is not None and events is not None else None

__all__ = ["chains", "cholmod", "events", "ChainKernels", "kept_values", "kernels_name"]
