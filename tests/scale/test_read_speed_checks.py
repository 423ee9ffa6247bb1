"""The chunked read path's faster forms give exactly what the numpy forms they replace gave.

* :func:`snapcheck.scale.ghosts.rows_outside_compiled` (the ghost layers' bounds check) against
  :func:`snapcheck.io.cells.rows_outside`, row by row and run by run, on random rows of random
  cells in a periodic and an open box, with rows placed exactly at, just inside and just outside
  the bounds' margin, across the periodic boundary, and displaced (a damaged cell table).
* :func:`snapcheck.scale.cells._wanted_rows` (a split cell's rows in wanted sub-cells) against the
  binary search a row it replaces, on sorted and unsorted 16-bit codes and on wider codes.
* :func:`snapcheck.scale.cells.near_cell_pairs` (its prefilter on the nominal centres) against a
  scan of every pair, in a periodic and an open box, with particle boxes beyond their cells.
"""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from snapcheck.geometry import box_distance
from snapcheck.io.cells import CellTypeTable, rows_outside
from snapcheck.scale.cells import CellTable, TypeCells, _query_blocks, _wanted_rows, near_cell_pairs
from snapcheck.scale.ghosts import rows_outside_compiled


def _table(rng, ncells, side):
    centres = rng.uniform(0.0, side, (ncells, 3))
    half = rng.uniform(50.0, 400.0, (ncells, 3))
    lo, hi = centres - half, centres + half  # bounds across the periodic faces extend beyond the box
    one = np.ones(ncells, np.int64)
    return centres, CellTypeTable(counts=one, files=0 * one, offsets=0 * one, lo=lo, hi=hi)


def _rows(rng, centres, table, n, side, periodic):
    of = np.sort(rng.integers(0, centres.shape[0], n))
    lo, hi = table.lo[of], table.hi[of]
    x = rng.uniform(lo, hi)
    tol = 1e-6 * (np.abs(lo) + np.abs(hi) + (hi - lo)) + 1e-9
    edge = rng.integers(0, 6, n)  # some rows at the margin's edges, exactly and one ulp either side
    axis = rng.integers(0, 3, n)
    k = np.arange(n)
    for e, value in enumerate([lo - tol, hi + tol, np.nextafter(lo - tol, -np.inf), np.nextafter(hi + tol, np.inf)]):
        pick = edge == e
        x[k[pick], axis[pick]] = value[k[pick], axis[pick]]
    moved = rng.random(n) < 0.01  # a damaged table: rows far outside their cells
    x[moved] += rng.uniform(1e3, 3e3, (int(moved.sum()), 3))
    if periodic:
        x = np.mod(x, side)  # stored inside the box: the check takes the image nearest the cell's centre
    return of, x


@pytest.mark.parametrize("periodic", [True, False])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_compiled_bounds_check_equals_numpy(periodic, seed):
    rng = np.random.default_rng(seed)
    side = 5000.0
    centres, table = _table(rng, 40, side)
    box = np.full(3, side) if periodic else None
    of, x = _rows(rng, centres, table, 20_000, side, periodic)
    want = rows_outside(table, centres, of, x, box)
    assert want == rows_outside(table, centres, of, x, box, runs=True)
    assert want[0] > 100  # the displaced rows and the rows one ulp outside the margin
    assert rows_outside_compiled(table, centres, of, x, box) == want
    inside = np.flatnonzero(~np.isin(np.arange(len(x)), np.flatnonzero(_outside_mask(table, centres, of, x, box))))
    assert rows_outside_compiled(table, centres, of[inside], x[inside], box) == (0, None)
    assert rows_outside(table, centres, of[inside], x[inside], box) == (0, None)


def _outside_mask(table, centres, of, x, box):
    out = np.zeros(len(x), bool)
    for k in range(len(x)):
        out[k] = rows_outside(table, centres, of[k:k + 1], x[k:k + 1], box)[0] == 1
    return out


def test_compiled_bounds_check_first_cell_and_empty():
    rng = np.random.default_rng(5)
    centres, table = _table(rng, 8, 2000.0)
    of = np.array([3, 3, 5, 6, 6], np.int64)
    x = centres[of].copy()
    x[2, 1] = table.hi[5, 1] + 10.0  # the first row outside is cell 5's
    x[4, 0] = table.lo[6, 0] - 10.0
    assert rows_outside_compiled(table, centres, of, x, np.full(3, 2000.0)) == (2, 5)
    assert rows_outside(table, centres, of, x, np.full(3, 2000.0)) == (2, 5)
    assert rows_outside_compiled(table, centres, of[:0], x[:0], None) == (0, None)


@pytest.mark.parametrize("sort", [True, False])
@pytest.mark.parametrize("dtype", [np.uint16, np.uint32, np.int64])
@pytest.mark.parametrize("n, first", [(50_000, 0), (1_000, 0), (20_000, 700)])
def test_wanted_rows_equals_a_search_a_row(sort, dtype, n, first):
    """Sorted codes (a search per sub-cell), unsorted ones with more rows than code values (a table), others (a search a row)."""
    rng = np.random.default_rng(7)
    span = 1 << 15
    starts = np.sort(rng.choice(np.arange(first + 1, span), 300, replace=False))
    starts[0] = first  # codes below the first start: the search's entry -1, as the search a row gives
    ids = 1000 + np.arange(starts.size)
    codes = rng.integers(0, span, n).astype(dtype)
    if dtype == np.uint32:
        codes[:10] = 5 * span  # wider than the lookup table is made for: the search a row
    if sort:
        codes = np.sort(codes)
    wanted = np.zeros(ids[-1] + 2, bool)
    wanted[rng.choice(ids, 120, replace=False)] = True
    cell_of = ids[np.searchsorted(starts, codes, side="right") - 1]
    mask, cells = _wanted_rows(starts, ids, codes, wanted)
    assert np.array_equal(mask, wanted[cell_of])
    assert np.array_equal(cells, cell_of[wanted[cell_of]]) and cells.dtype == ids.dtype
    assert 0 < mask.sum() < mask.size
    empty = _wanted_rows(starts, ids, codes[:0], wanted)
    assert empty[0].size == 0 and empty[1].size == 0


def _grid_table(rng, n_side, size):
    ijk = np.indices((n_side,) * 3).reshape(3, -1).T.astype(np.int64)
    ncells = ijk.shape[0]
    centre = (ijk + 0.5) * size
    half = 0.5 * size * rng.uniform(0.2, 1.0, (ncells, 3))
    drift = rng.uniform(0.0, 0.15 * size, (ncells, 3)) * (rng.random((ncells, 1)) < 0.3)  # particles beyond the cell
    lo, hi = centre - half - drift, centre + half + drift
    one = np.ones(ncells, np.int64)
    tc = TypeCells(group="PartType0", counts=one, lo=lo, hi=hi, files=0 * one, offsets=0 * one)
    table = CellTable(dims=np.full(3, n_side), origin=np.zeros(3), size=np.full(3, size), ijk=ijk, types={"gas": tc},
                      source="cells")
    return table, lo, hi


@pytest.mark.parametrize("periodic", [True, False])
def test_near_cell_pairs_is_every_near_pair(periodic):
    """The pair search (its prefilter on the nominal centres included) finds exactly the pairs a scan of every pair finds."""
    rng = np.random.default_rng(11)
    size = 100.0
    table, lo, hi = _grid_table(rng, 9, size)
    box = np.full(3, 9 * size) if periodic else None
    a = np.sort(rng.choice(table.ncells, 300, replace=False))
    b = np.sort(rng.choice(table.ncells, 500, replace=False))
    widths = size * rng.choice([0.05, 0.3, 0.9, 2.5], a.size) * rng.uniform(0.7, 1.3, a.size)
    widths[::37] = 0.0  # no layer
    i, j = near_cell_pairs(table, lo, hi, a, widths, b, box)
    got = set(zip(i.tolist(), j.tolist(), strict=True))
    assert len(got) == i.size
    want = set()
    for k in range(a.size):
        d = box_distance(lo[b], hi[b], lo[a[k]], hi[a[k]], box)
        want |= {(int(m), k) for m in np.flatnonzero(d < widths[k])}
    assert got == want and len(want) > 1000


def test_query_blocks_one_block_when_every_pair_fits():
    rng = np.random.default_rng(3)
    pos = rng.uniform(0, 10, (400, 3))
    tree = cKDTree(pos)
    sel = np.arange(300)
    blocks = list(_query_blocks(tree, lambda c: pos[c], np.arange(400), sel, 1.0, n_b=400))
    assert len(blocks) == 1 and np.array_equal(blocks[0], sel)
    small = list(_query_blocks(tree, lambda c: pos[c], np.arange(400), sel, 1.0))
    assert np.array_equal(np.concatenate(small), sel)
