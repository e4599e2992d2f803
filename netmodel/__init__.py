"""netmodel: pore-network drying of deformable granular media (Borgman & Holtzman 2020).

The Python API, for notebooks and scripts::

    import netmodel
    result = netmodel.run("scenes/small.toml", disorder__lambda=0.3)   # or a Scene, or None
    result.breakthrough.saturation, result.series.time_nd
    result = netmodel.load("run.h5")
    scene = netmodel.Scene.load("scenes/small.toml").override({"grains.eps0": 0.02})

``run``, ``load``, ``Scene``, ``Result`` and ``Medium`` are imported on first use, so
``import netmodel`` stays light.
"""

from importlib import import_module

__all__ = ["run", "load", "Scene", "Result", "Medium", "DryingModel", "__version__"]

#: the thread-pool sizes of the numerical libraries (OpenBLAS, OpenMP, MKL), read once when
#: each loads: the command line and every run of a sweep set them to 1 unless the
#: environment already sets them (the engine runs BLAS on one thread anyway, see
#: :func:`netmodel.drying.one_blas_thread`; set before NumPy loads, its OpenBLAS starts no
#: worker threads, which otherwise spin on the other cores at start-up)
THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")

_LAZY = {"run": ".api", "load": ".results", "Scene": ".scene", "Result": ".result",
         "Medium": ".medium", "DryingModel": ".drying"}


def __getattr__(name):
    if name == "__version__":  # read on first use (netmodel/_version.py)
        from ._version import __version__

        globals()["__version__"] = __version__
        return __version__
    if name in _LAZY:
        return getattr(import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module 'netmodel' has no attribute {name!r}")
