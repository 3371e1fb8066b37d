"""``python -m piezoloop``: the same as the ``piezoloop`` console script."""

import sys

from .cli import main

sys.exit(main())
