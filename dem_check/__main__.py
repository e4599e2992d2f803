"""``python -m dem_check``: see :mod:`dem_check.cli`."""

import sys

from .cli import main

sys.exit(main())
