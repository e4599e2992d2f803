"""The optional compiled per-event loops, :mod:`netmodel._events` (``setup.py``), or None.

The engine looks ``events`` up at each use, so setting it to None (as the tests do) runs
the NumPy rules everywhere; where the extension was not built it is None from the start.
"""

try:
    from . import _events as events
except ImportError:  # pragma: no cover - a build without a C compiler
    events = None

__all__ = ["events"]
