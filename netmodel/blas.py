"""One BLAS thread while the engine runs.

The engine's dense linear algebra is small: capacitance systems of at most
``vapour.MAX_UPDATE`` unknowns, dot products and gathers over ~1e4 unknowns, 2x2 to
few-hundred-square mechanics blocks. OpenBLAS threads level-1 and level-2 calls from
about 1e4 elements, and the thread hand-off then costs more than the arithmetic, most of
all on a busy machine or under a sweep that already runs one process per core
(``benchmarks/blas_threads.py`` measures a whole run both ways in one process). The limit
is applied with threadpoolctl for the duration of a run and restored afterwards, so a
notebook's own BLAS settings are left as they were.
"""

from __future__ import annotations

from contextlib import contextmanager


@contextmanager
def single_threaded_blas():
    """Limit BLAS libraries loaded in this process to one thread inside the block."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # an install without it runs with the library's own threads
        yield
        return
    with threadpool_limits(limits=1, user_api="blas"):
        yield
