"""snapcheck.sph.kernels_cached: tells from numba's cache index whether an audit's kernels will compile."""

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import unyt

import snapcheck.clumps
import snapcheck.sph as sph
from snapcheck.sph import _cache_status

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _python(code, cache_dir, extra_path=()):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir), PYTHONPATH=os.pathsep.join((ROOT, *extra_path)))
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=env, capture_output=True, text=True,
                         check=True, timeout=300)
    return out.stdout.strip().splitlines()[-1]


def test_every_audit_kernel_is_registered_and_cached_once_used():
    names = {d.py_func.__name__ for d in _cache_status._KERNELS}
    assert {"solve_groups", "group_guesses", "link_slabs", "cell_keys"} <= names
    x = np.random.default_rng(0).uniform(0.0, 100.0, (500, 3))
    sph.density(x * unyt.pc, 1.0 * unyt.Msun, boxsize=100 * unyt.pc)
    assert sph.kernels_cached("density")
    snapcheck.clumps.fof(x, 5.0)
    assert sph.kernels_cached() and sph.kernels_cached("density", "fof")
    with pytest.raises(ValueError, match="unknown group"):
        sph.kernels_cached("no such stage")


def test_an_empty_cache_says_false_without_compiling(tmp_path):
    # importing registers the kernels; nothing is compiled or loaded, so this is quick
    code = """
        import snapcheck.clumps, snapcheck.sph as sph
        print(sph.kernels_cached(), sum(len(d.signatures) for d in sph._cache_status._KERNELS))
    """
    assert _python(code, tmp_path / "empty") == "False 0"


@pytest.mark.slow
def test_a_kernel_compiled_by_one_process_counts_as_cached_in_the_next(tmp_path):
    module = tmp_path / "one_kernel.py"
    module.write_text(textwrap.dedent("""
        import numba
        from snapcheck.sph import register_kernels

        @numba.njit(cache=True)
        def twice(x):
            return 2 * x

        register_kernels("test", twice)
    """))
    code = """
        import one_kernel, snapcheck.sph._cache_status as c
        c._KERNELS[:] = [one_kernel.twice]
        assert c.kernels_cached("test") == c.kernels_cached()
        before = c.kernels_cached()
        one_kernel.twice(1.0)
        print(before, c.kernels_cached())
    """
    cache = tmp_path / "cache"
    assert _python(code, cache, [str(tmp_path)]) == "False True"   # compiled here, saved to the cache
    assert _python(code, cache, [str(tmp_path)]) == "True True"    # the next process finds the index
    module.write_text(module.read_text() + "\n# edited\n")         # a changed source makes the index stale
    assert _python(code, cache, [str(tmp_path)]) == "False True"
