"""``python -m quadsim``: the same as the ``quadsim`` command."""

import sys

from .cli import main

sys.exit(main())
