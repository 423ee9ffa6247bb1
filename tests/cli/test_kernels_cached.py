"""The compile notice's view of numba's cache covers every cached kernel of the package."""

import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

from snapcheck.cli import notices

PACKAGE = Path(notices.__file__).resolve().parents[1]


def test_every_module_with_cached_kernels_is_listed():
    # a module missing here would compile while the notice said the kernels were cached
    cached = {str(p.relative_to(PACKAGE)) for p in PACKAGE.rglob("*.py")
              if re.search(r"cache\s*=\s*True", p.read_text(encoding="utf-8"))}
    assert cached == set(notices.KERNEL_MODULES) | set(notices.SYNTH_MODULES)


def test_an_empty_cache_is_not_cached_and_numba_is_not_imported(tmp_path):
    code = textwrap.dedent("""
        import sys
        from snapcheck.cli import notices
        print(notices.kernels_cached(), "numba" in sys.modules)
    """)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "empty"))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True,
                         timeout=120)
    assert out.stdout.split() == ["False", "False"]
