"""Test-suite settings shared by every area."""

import os

from hypothesis import settings

# Numba compiles on first call and CI shares two cores, so example timings are meaningless:
# no per-example deadline. CI (CI=true) derandomizes so a run is reproducible from its log.
settings.register_profile("snapcheck", deadline=None)
settings.register_profile("ci", deadline=None, derandomize=True, print_blob=True)
settings.load_profile("ci" if os.environ.get("CI") else "snapcheck")
