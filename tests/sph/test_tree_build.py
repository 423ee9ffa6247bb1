"""The parallel kd-tree build: a valid tree, the same for any thread count, through both slab paths."""

import numpy as np
import pytest

from snapcheck.sph._tree import TOP_COUNT, build_tree_sorted


def _clumpy(n, seed):
    """Uniform background plus three Gaussian knots and 40 exact duplicates (pc, in a 100 pc box)."""
    rng = np.random.default_rng(seed)
    parts = [rng.uniform(0.0, 100.0, (n // 2, 3))]
    for centre, sigma in (((20.0, 30.0, 40.0), 0.5), ((70.0, 70.0, 10.0), 2.0), ((50.0, 50.0, 50.0), 0.05)):
        parts.append(rng.normal(centre, sigma, (n // 6, 3)))
    parts.append(np.full((40, 3), 33.3))
    return np.ascontiguousarray(np.concatenate(parts))


def _check_tree(pos, leafsize, perm, tpos, start, end, left, lo, hi):
    n = pos.shape[0]
    np.testing.assert_array_equal(np.sort(perm), np.arange(n))
    np.testing.assert_array_equal(tpos, pos[perm])
    assert start[0] == 0 and end[0] == n
    inner = np.flatnonzero(left >= 0)
    c = left[inner]
    # children tile their parent, both non-empty
    np.testing.assert_array_equal(start[c], start[inner])
    np.testing.assert_array_equal(end[c], start[c + 1])
    np.testing.assert_array_equal(end[c + 1], end[inner])
    assert np.all(end[c] > start[c]) and np.all(end[c + 1] > start[c + 1])
    # every node but the root is somebody's child exactly once: nothing orphaned or shared
    children = np.concatenate((c, c + 1))
    assert np.array_equal(np.sort(children), np.arange(1, start.shape[0]))
    # tight boxes, leaves small unless their particles cannot be split
    for node in np.random.default_rng(0).choice(start.shape[0], 400):
        p = tpos[start[node]:end[node]]
        np.testing.assert_array_equal(lo[node], p.min(axis=0))
        np.testing.assert_array_equal(hi[node], p.max(axis=0))
    leaves = np.flatnonzero(left < 0)
    big = leaves[end[leaves] - start[leaves] > leafsize]
    assert np.all(lo[big] == hi[big])  # only the duplicates


@pytest.mark.parametrize("n, leafsize", [(3000, 16), (3 * TOP_COUNT, 16), (3 * TOP_COUNT, 1)])
def test_tree_is_valid_and_independent_of_the_thread_count(n, leafsize):
    # n above TOP_COUNT: a level-by-level top and many subtrees; leafsize 1 overflows every
    # subtree's first slab (2 m - 1 nodes > m / 3 + 32), so the exact-bound rebuild is exercised
    pos = _clumpy(n, seed=n + leafsize)
    # the build reorders the positions it is given (they become tpos): each build gets its own copy
    trees = [build_tree_sorted(pos.copy(), leafsize, workers) for workers in (1, 2, 3)]
    _check_tree(pos, leafsize, *trees[0])
    for other in trees[1:]:
        for a, b in zip(trees[0], other, strict=True):
            np.testing.assert_array_equal(a, b)
    if leafsize == 1:
        assert trees[0][2].shape[0] > 1.5 * n  # about 2 n - 1 nodes: the rebuild kept them all
