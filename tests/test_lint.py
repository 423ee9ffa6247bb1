"""ruff (pyflakes, import order, bugbear, numpydoc-style docstrings; rules in pyproject.toml) passes.

ruff is installed by the ``test`` extra, so the README's test command, and CI with it, lints the
package, the tests, the benchmarks and the tools.
"""

import shutil
import subprocess
import sys
from pathlib import Path

from snapcheck_testing import REPOSITORY


def test_ruff_finds_nothing():
    ruff = shutil.which("ruff") or str(Path(sys.executable).with_name("ruff"))
    result = subprocess.run([ruff, "check", "snapcheck", "tests", "benchmarks", "tools"], cwd=REPOSITORY,
                            capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
