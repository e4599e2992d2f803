"""Build hook for the one compiled module, netmodel._events (per-event loops of the engine).

Everything else is in pyproject.toml. The extension is optional: where it cannot be
compiled the package installs without it and the engine runs the same arithmetic in
NumPy (bit for bit the same numbers; tests/test_event_kernels.py). ``-ffp-contract=off``:
no fused multiply-adds, so that each operation rounds as NumPy's does.
"""

from Cython.Build import cythonize
from setuptools import Extension, setup

setup(ext_modules=cythonize(
    [Extension("netmodel._events", ["netmodel/_events.pyx"],
               extra_compile_args=["-O2", "-ffp-contract=off"], optional=True)],
    compiler_directives={"language_level": "3"}))
