"""The plan's cost-aware bisection (scale.plan.best_cut): cuts through empty space, balanced halves, tests still cut clusters."""

import numpy as np
import pytest

from snapcheck.scale.plan import CUT_BALANCE, best_cut


def _grid(n):
    return np.indices((n, n, n)).reshape(3, -1).T.astype(np.int64)


def test_cut_goes_through_the_gap_between_two_dense_regions():
    # 16^3 cells; two blobs of 1000 particles per cell at x in [2, 6) and [9, 14): the empty slabs
    # x = 6..8 are the only cuts without ghosts; the median (x = 8.x by count) is not among them
    ijk = _grid(16)
    counts = np.where(((ijk[:, 0] >= 2) & (ijk[:, 0] < 6)) | ((ijk[:, 0] >= 9) & (ijk[:, 0] < 14)), 1000.0, 0.0)
    counts *= (ijk[:, 1] >= 4) & (ijk[:, 1] < 12) & (ijk[:, 2] >= 4) & (ijk[:, 2] < 12)
    reach = np.ones_like(ijk)  # every cell's ghost layer is one cell deep
    axis, cut = best_cut(ijk, np.array([16, 16, 16]), counts, counts, reach)
    assert axis == 0 and cut in (7, 8)  # a slab of empty cells on both sides of the plane: no ghosts
    left = counts[ijk[:, 0] < cut].sum()
    assert min(left, counts.sum() - left) >= CUT_BALANCE * counts.sum()


def test_uniform_box_is_cut_in_the_middle_of_its_longest_side():
    ijk = np.indices((12, 4, 6)).reshape(3, -1).T.astype(np.int64)
    counts = np.full(len(ijk), 50.0)
    axis, cut = best_cut(ijk, np.array([12, 4, 6]), counts, counts, np.ones_like(ijk))
    assert (axis, cut) == (0, 6)


def test_no_lopsided_cut_through_empty_cells_when_a_balanced_one_exists():
    # one dense blob in the middle of a box of empty cells: cutting off empty slabs costs no ghosts,
    # but the halves must each hold >= CUT_BALANCE of the particles, so the cut goes through the blob
    ijk = _grid(10)
    blob = np.all((ijk >= 3) & (ijk < 7), axis=1)
    counts = np.where(blob, 100.0, 0.0)
    axis, cut = best_cut(ijk, np.array([10, 10, 10]), counts, counts, np.ones_like(ijk))
    left = counts[ijk[:, axis] < cut].sum()
    assert 3 < cut < 7 and min(left, counts.sum() - left) >= CUT_BALANCE * counts.sum()


def test_deep_ghost_reach_moves_the_cut_away_from_a_dense_core():
    # a dense core in cells x = 7..8 and sparse gas with wide supports (3 cells deep) everywhere
    # else; cutting at x = 7 or 9 pulls the whole core in as ghosts of the sparse side; the cut
    # far from the core (outside the reach) reads fewer ghosts
    ijk = np.indices((24, 1, 1)).reshape(3, -1).T.astype(np.int64)
    counts = np.full(24, 100.0)
    counts[7:9] = 20_000.0
    counts[16:18] = 20_000.0
    reach = np.zeros_like(ijk)
    reach[:, 0] = np.where(counts > 1000, 0, 3)
    axis, cut = best_cut(ijk, np.array([24, 1, 1]), counts, counts, reach)
    assert axis == 0 and 12 <= cut <= 13  # 3+ cells from both cores: the sparse cells' layers miss them


@pytest.mark.parametrize("min_chunks", [8, 27])
def test_bisected_plans_of_the_test_snapshot_still_cut_its_clusters(swift_multi, min_chunks):
    """The audit-engine tests need chunk faces through the centre cluster and the periodic corner one."""
    from snapcheck.scale import plan_chunks

    plan = plan_chunks(swift_multi, "4GB", min_chunks=min_chunks, linking_length=25.0, bytes_per_particle=300,
                       baseline=0)
    owner = np.empty(plan.table.ncells, np.int64)
    for c in plan.chunks:
        owner[c.cells] = c.index
    ijk = plan.table.ijk
    centre = np.all(np.isin(ijk, (3, 4)), axis=1)  # the 8 cells around the box centre (5, 5, 5) kpc
    corner = np.all(np.isin(ijk, (0, 7)), axis=1)  # the 8 cells around the corner, across the boundary
    assert len(set(owner[centre])) >= 2
    assert len(set(owner[corner])) >= 2
