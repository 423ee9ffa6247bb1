"""The group walk that lists leaves, and the per-particle ball read from them, against brute force."""

import numpy as np
import pytest

from snapcheck.sph import _solve
from snapcheck.sph._tree import LEAF_ROWS, build_tree, gather_leaves_growing, group_nodes

BOX = 100.0  # pc


def _brute_ball(pos, centre, radius):
    """Sorted minimum-image distances (pc) of every particle closer than ``radius`` to ``centre``."""
    d = pos - centre
    d -= BOX * np.round(d / BOX)
    r = np.sqrt((d * d).sum(axis=1))
    return np.sort(r[r < radius])


def _tree(pos):
    perm, start, end, left, lo, hi = build_tree(pos, 16)
    return perm, np.ascontiguousarray(pos[perm]), start, end, left, lo, hi


@pytest.mark.parametrize("n, clumped", [(40, False), (3000, True)])
def test_ball_from_the_group_leaves_is_the_brute_force_ball(n, clumped):
    # 40 particles: leaves half a box wide, whose particles need their own minimum image
    # (exact flag 0); 3000 with a knot at the corner: periodic shifts of small leaves
    rng = np.random.default_rng(7)
    pos = rng.uniform(0.0, BOX, (n, 3))
    if clumped:
        pos[: n // 2] = (rng.normal(0.0, 3.0, (n // 2, 3))) % BOX
    perm, tpos, start, end, left, lo, hi = _tree(pos)
    tmass = np.ones(n)
    box = np.full(3, BOX)
    lbox = np.empty((LEAF_ROWS, 4))
    lrange = np.empty((4, 3), np.int64)
    inexact = 0
    for _ in range(60):
        centre = rng.uniform(0.0, BOX, 3)
        half = rng.uniform(0.0, 3.0, 3)
        radius = rng.uniform(1.0, 30.0)
        nl, total, lbox, lrange = gather_leaves_growing(*centre, *half, radius, start, end, left, lo, hi, True, box,
                                                        lbox, lrange)
        inexact += int(np.sum(lrange[:nl, 2] == 0))
        assert total == int(np.sum(lrange[:nl, 1] - lrange[:nl, 0]))
        buf_r = np.empty(total + 1)
        buf_m = np.empty(total + 1)
        for _ in range(5):  # particles' balls inside the group box, up to the group radius
            p = rng.uniform(-1.0, 1.0, 3) * half
            R = rng.uniform(0.3, 1.0) * radius
            count = _solve._ball_from_leaves(nl, lbox, lrange, tpos, tmass, *centre, *p, R * R, True, box,
                                             buf_r, buf_m, np.empty(nl, np.int64))
            expected = _brute_ball(pos, (centre + p) % BOX, R)
            np.testing.assert_allclose(np.sort(buf_r[:count]), expected, rtol=1e-12, atol=1e-9)
    if not clumped:
        assert inexact > 0  # the per-particle minimum-image path was exercised


def test_group_nodes_tile_the_tree_with_at_most_32_particles():
    rng = np.random.default_rng(3)
    pos = np.concatenate([rng.uniform(0.0, BOX, (5000, 3)), np.full((50, 3), 12.5)])  # 50 duplicates: one leaf
    perm, tpos, start, end, left, lo, hi = _tree(pos)
    nodes = group_nodes(start, end, left, 32)
    np.testing.assert_array_equal(start[nodes][1:], end[nodes][:-1])
    assert start[nodes][0] == 0 and end[nodes][-1] == len(pos)
    sizes = end[nodes] - start[nodes]
    assert np.all((sizes <= 32) | (left[nodes] < 0))
    assert sizes.max() == 50  # the unsplittable duplicates
    assert 16 < sizes.mean() <= 32  # groups are larger than leaves (1 to 16 particles)
