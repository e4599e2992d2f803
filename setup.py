"""Build hook for the compiled modules: netmodel._events (per-event loops of the engine),
netmodel._chains / _chains_avx2 (the ``paper`` model's per-event arithmetic) and
netmodel._cholmod (the vapour solver's CHOLMOD factorisations through CHOLMOD's C
interface; needs libsuitesparse-dev; without it scikit-sparse factorises where installed,
the same numbers, else SuperLU).

Everything else is in pyproject.toml. The extensions are optional: where they cannot be
compiled the package installs without them and the engine runs the same arithmetic in
NumPy (bit for bit the same numbers; tests/test_event_kernels.py) or, for ``paper``, in
numba (tests/mechanics/test_chain_kernels.py). ``-ffp-contract=off``: no fused
multiply-adds, so that each operation rounds as NumPy's (and numba's) does.
"""

import numpy
from Cython.Build import cythonize
from setuptools import Extension, setup

STRICT = ["-ffp-contract=off"]
#: (module, flags): _chains twice, for the baseline and for AVX2 (netmodel.compiled picks
#: the second where the CPU has AVX2; where the compiler cannot target it, it is skipped);
#: -fno-math-errno lets sqrt vectorise (errno is never read; the values are the same);
#: -fno-trapping-math lets a loop with a min or max in it vectorise (the compiler may then
#: evaluate a comparison whose floating-point exception flag nothing reads; the values
#: are the same: the cluster curvatures' terms, tests/mechanics/test_chain_kernels.py)
FAST = ["-O3", "-fno-math-errno", "-fno-trapping-math"]
MODULES = [("_events", ["-O2"]), ("_chains", FAST), ("_chains_avx2", FAST + ["-mavx2"])]

#: netmodel._cholmod: CHOLMOD's C interface (its headers and library come with
#: libsuitesparse-dev; where they are missing the module is skipped)
CHOLMOD = Extension("netmodel._cholmod", ["netmodel/_cholmod.pyx"],
                    include_dirs=["/usr/include/suitesparse"], libraries=["cholmod", "pthread"],
                    extra_compile_args=["-O2"] + STRICT, optional=True)

#: netmodel._events takes its arrays through NumPy's C API (_arrays.pxi)
NUMPY = {"include_dirs": [numpy.get_include()],
         "define_macros": [("NPY_NO_DEPRECATED_API", "NPY_1_7_API_VERSION")]}

setup(ext_modules=cythonize(
    [Extension(f"netmodel.{name}", [f"netmodel/{name}.pyx"], extra_compile_args=flags + STRICT,
               optional=True, **(NUMPY if name == "_events" else {}))
     for name, flags in MODULES] + [CHOLMOD],
    compiler_directives={"language_level": "3"}))
