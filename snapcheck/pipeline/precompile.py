"""Compile snapcheck's numba kernels on several processes at once, before a first audit.

numba compiles on one thread, and an audit's kernels take 14-20 s to compile on one core of
the 2-core development machine (docs/density.md, sec. 8), most of it numba's own typing and
lowering rather than LLVM (14.1 s at ``NUMBA_OPT=3``, 12.3 s at 0). They fall into families
with no compiled code in common (:mod:`snapcheck.kernel_families`): the h-rho solve with the
kernel sums at given h, the tree build, the exact mass sums, FoF and the chunked path's ghost
filter. :func:`precompile` compiles each family by calling its Python entry points on a few
hundred synthetic particles (the solve on a one-leaf tree, so that it need not wait for the
build): this process takes the group with the longest compile, and one child process each of the
other groups, up to the number of cores; a child writes numba's on-disk cache, which the audit
then loads.

Nothing depends on it for correctness: a kernel a child did not cache (a child that failed, was
killed, or ran with other argument types) is compiled by the audit itself, as without it.

Examples
--------
>>> split(("solve", "tree", "exact", "fof"), 2)
[('solve',), ('fof', 'tree', 'exact')]
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from ..clumps.fof import fof
from ..kernel_families import FAMILY_MODULES, FAMILY_SECONDS
from ..scale.ghosts import load_check, near_kernel
from ..sph import _tree, get_kernel
from ..sph._density import _LEAFSIZE, solve_on_tree, sums_on_tree
from ..stages.exact_sum import ExactMass

__all__ = ["precompile", "split", "compile_families"]

_PACKAGE_PARENT = str(Path(__file__).resolve().parents[2])
_TIMEOUT_S = 600.0  # a child compiling for longer than this is stopped (the audit compiles what is missing)


def split(families, processes: int) -> list:
    """``families`` in at most ``processes`` groups of about equal compile time, the longest first.

    Each family goes to the group with the least time so far, the longest families first
    (:data:`FAMILY_SECONDS`); the first group is the one this process compiles.
    """
    order = sorted(dict.fromkeys(families), key=lambda f: -FAMILY_SECONDS.get(f, 1.0))
    n = max(1, min(int(processes), len(order)))
    groups, load = [[] for _ in range(n)], [0.0] * n
    for family in order:
        i = load.index(min(load))
        groups[i].append(family)
        load[i] += FAMILY_SECONDS.get(family, 1.0)
    return [tuple(g) for g in sorted(groups, key=lambda g: -sum(FAMILY_SECONDS.get(f, 1.0) for f in g)) if g]


def precompile(families=None, processes: int | None = None) -> None:
    """Compile the kernels of ``families`` into numba's cache, on ``processes`` processes at once.

    ``families``: names of :data:`snapcheck.kernel_families.FAMILY_MODULES` (default: every
    family, what any audit may run; :func:`snapcheck.kernel_families.audit_families` gives one
    audit's).
    ``processes``: this one and up to ``processes - 1`` children (default: the number of cores).
    Returns when every family is compiled (or its child has failed: the audit then compiles what
    is missing itself). A child is stopped if this process is interrupted.
    """
    processes = (os.cpu_count() or 1) if processes is None else int(processes)
    groups = split(tuple(FAMILY_MODULES) if families is None else families, processes)
    if not groups:
        return
    children = [_start(group) for group in groups[1:]]
    try:
        compile_families(groups[0])
        for child in children:
            if child is not None:
                try:
                    child.wait(timeout=_TIMEOUT_S)
                except subprocess.TimeoutExpired:
                    child.kill()
    finally:
        for child in children:
            if child is not None and child.poll() is None:
                child.kill()
                child.wait()


def _start(group):
    # started beside this snapcheck's package, so that the child imports the same snapcheck (``-m``
    # puts the working directory first on the path: another checkout there would be imported)
    try:
        return subprocess.Popen([sys.executable, "-m", __name__, *group], cwd=_PACKAGE_PARENT, stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    except OSError:  # no interpreter to start (an embedded Python): this process compiles them in the audit
        return None


def compile_families(families) -> None:
    """Compile the kernels of ``families`` in this process (each entry point called once on a few particles)."""
    for family in families:
        _EXERCISES[family]()


def _points(n: int, seed: int = 0) -> np.ndarray:
    """``n`` positions [pc] in a 100 pc box, half of them in a tight clump (FoF groups, dense solves)."""
    rng = np.random.default_rng(seed)
    x = rng.random((n, 3)) * 100.0
    x[: n // 2] = 50.0 + rng.normal(0.0, 2.0, (n // 2, 3))
    return np.ascontiguousarray(x)


def _one_leaf_tree(pos: np.ndarray) -> tuple:
    """The tree of :func:`snapcheck.sph._tree.build_tree_sorted`'s form with a single node, a leaf of every particle."""
    n = pos.shape[0]
    return (np.arange(n, dtype=np.int64), pos, np.zeros(1, np.int64), np.full(1, n, np.int64),
            np.full(1, -1, np.int64), np.ascontiguousarray(pos.min(axis=0)[None]),
            np.ascontiguousarray(pos.max(axis=0)[None]))


def _solve() -> None:
    pos = _points(200)
    mass = np.ones(pos.shape[0])
    kernel = get_kernel("wendland_c2")
    box = np.full(3, 100.0)
    half = np.arange(0, pos.shape[0], 2, dtype=np.int64)
    for targets, guess in ((np.arange(pos.shape[0], dtype=np.int64), None), (half, np.full(half.shape[0], 10.0))):
        inputs = {"tree": _one_leaf_tree(pos.copy()), "targets": targets, "mass": mass, "guess": guess}
        solve_on_tree(inputs, kernel, 57.27, False, 0.0, math.inf, box, 1e-6, 1)
    sums_on_tree(_one_leaf_tree(pos.copy()), mass, np.full(pos.shape[0], 10.0), half, kernel, box, 1)


def _build() -> None:
    pos = _points(3 * _tree.TOP_COUNT)
    perm, *_ = _tree.build_tree_sorted(pos, _LEAFSIZE, 2)
    _tree.scatter_in_order(_tree.gather_in_order(np.ones(perm.shape[0]), perm, 1), perm, 1)


def _exact() -> None:
    m = np.ones(8)
    ExactMass.of_bins(np.arange(8) % 3, m, 3, -20)
    ExactMass.of_bins(None, m, 1, -20)


def _fof() -> None:
    x = _points(400)
    fof(x, 1.0, boxsize=100.0, min_members=2)
    fof(x, 1.0, boxsize=None, min_members=2, masses=np.ones(x.shape[0]))
    fof(x, 1.0, boxsize=None, workers=1)


def _ghosts() -> None:
    x = _points(4)
    one = np.zeros(1, np.int64)
    near_kernel(x, one, one + 1, np.array([0, 1]), one, x[:1], x[:1], np.ones(1), True, np.ones(3))
    load_check()  # the ghost rows' bounds check (outside_kernel)


_EXERCISES = {"solve": _solve, "tree": _build, "exact": _exact, "fof": _fof, "ghosts": _ghosts}


if __name__ == "__main__":
    compile_families(sys.argv[1:])
