"""``python -m validation``: see :mod:`validation.cli`."""

import sys

from .cli import main

sys.exit(main())
