"""``python -m netmodel``: the command line (:mod:`netmodel.cli`).

Until the command line takes over its signals, SIGINT and SIGTERM end the process with one
line and the usual exit code (130, 143) instead of a traceback: nothing has been written.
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

from .cli import main  # after the handlers, on purpose

sys.exit(main())
