"""Start-up of the command line: NumPy submodules that a run never uses are loaded lazily.

SciPy (1.17) builds its array-API namespace for NumPy by probing every public name of
``numpy`` with ``hasattr``; that imports NumPy's lazily exposed submodules ``numpy.f2py``
(the Fortran wrapper generator, which compiles its regular expressions and imports
``charset_normalizer``) and ``numpy.testing`` (which imports ``unittest``), about 0.15 s
of every ``python -m netmodel`` process here (``python -X importtime``; the
benchmarks' start-up row). :func:`defer_unused_imports`, called by ``netmodel.__main__``
before anything imports SciPy, registers those two as lazy modules (the
``importlib.util.LazyLoader`` recipe of the Python documentation): the probe then finds a
module object without running it, and the module's code runs at the first access to one of
its attributes, so code that uses them works as before (tested). A module that is already
imported is left as it is; nothing else changes.
"""

from __future__ import annotations

import importlib.util
import sys

#: NumPy submodules that SciPy's import probes and that a run never uses (numpy.polynomial:
#: another ~8 ms)
DEFERRED = ("numpy.f2py", "numpy.testing", "numpy.polynomial")


def defer_unused_imports(names: tuple[str, ...] = DEFERRED) -> list[str]:
    """Register each module of ``names`` that is not imported yet as a lazy module (loaded
    at its first attribute access); return the names so registered."""
    deferred = []
    for name in names:
        if name in sys.modules:
            continue
        parent_name, _, child = name.rpartition(".")
        parent = importlib.import_module(parent_name)
        spec = importlib.util.find_spec(name)
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            continue
        loader = importlib.util.LazyLoader(spec.loader)
        spec.loader = loader
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        loader.exec_module(module)
        setattr(parent, child, module)  # as the import system binds a loaded submodule
        deferred.append(name)
    return deferred
