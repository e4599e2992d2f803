"""netmodel's version: written here only (pyproject.toml reads it, ``dynamic``), so that a
run reads it from this file instead of looking it up in the installed metadata
(``importlib.metadata.version``: ~7 ms of every process start, which searches every
folder of ``sys.path`` for the distribution)."""

__version__ = "0.1.0"
