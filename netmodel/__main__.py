"""``python -m netmodel``: the command line (:mod:`netmodel.cli`).

Until the command line takes over its signals, SIGINT and SIGTERM end the process with one
line and the usual exit code (130, 143) instead of a traceback: nothing has been written.
The numerical libraries are told to start one thread each (``netmodel.THREAD_VARIABLES``,
unless the environment sets them). NumPy's ``f2py`` and ``testing``, which SciPy's import
probes, are loaded lazily (:mod:`netmodel._startup`).
"""

import os
import signal
import sys


def _early(signum, frame):
    sys.stderr.write("interrupted before the run started; nothing was written\n")
    sys.stderr.flush()
    os._exit(128 + signum)


for _sig in (signal.SIGINT, signal.SIGTERM):
    signal.signal(_sig, _early)

from . import THREAD_VARIABLES  # noqa: E402

for _name in THREAD_VARIABLES:  # before NumPy loads (a value the user set is kept)
    os.environ.setdefault(_name, "1")

from ._startup import defer_unused_imports  # noqa: E402

defer_unused_imports()  # before SciPy is imported (see netmodel._startup)

from .cli import main  # noqa: E402  (after the handlers and the thread counts, on purpose)

sys.exit(main())
