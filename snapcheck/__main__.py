"""``python -m snapcheck``: the same as the ``snapcheck`` command."""

import sys

from .cli import main

sys.exit(main())
