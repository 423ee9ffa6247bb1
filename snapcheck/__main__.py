"""``python -m snapcheck``: the same as the ``snapcheck`` command.

Examples
--------
>>> from snapcheck.cli import main
>>> main(["criteria", "--preset", "EAGLE", "-q"])   # what `python -m snapcheck criteria --preset EAGLE -q` runs
0
"""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
