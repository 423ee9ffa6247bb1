"""Ghost layers: the particles outside a chunk that its owned particles can reach, and the chunk's reads.

A cell c of type T is a ghost cell of a chunk for a width w when the bounding box of c's T
particles comes within w of the bounding box of the chunk's owned T particles (minimum image in a
periodic box; :func:`snapcheck.scale.cells.ghost_cells`). Every particle closer than w to an owned
particle then lies in the chunk or in a ghost cell, whatever the cells' particles drifted since the
cell table was made (the boxes are those of the particles, not of the nominal cells).

* density: w = the largest kernel support an owned particle can have. It is set from the stored
  supports (x a margin) and checked after the solve (:mod:`snapcheck.scale.density`): an owned
  particle whose solved support reaches w is solved again with a wider layer. The ghosts the cells
  reach are then narrowed particle by particle (:func:`near_owned_particles`): a ghost is kept only
  within some owned particle's own stored support x the margin, which the solve checks particle by
  particle (on the 3e6-gas galaxy in a box at 500 MB: 0.64 of the 1.54 million ghosts the cells kept).
* FoF: w = the linking length.

Every row is read through the snapshot's row reader (checked as in memory), and rows read from
SWIFT cells are checked against the cells' own particle bounds. Lengths are physical pc.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from .._threads import parallel_ranges
from ..geometry import box_distance, point_box_distance
from ..sph._tree import build_tree
from ..validation import worker_count
from .cells import GAP_ROWS, CellTable, ghost_cells, near_cell_pairs, owned_box, read_arrays
from .plan import Chunk, ChunkPlan
from .refine import MAX_LEVELS, _grid_of, fine_boxes
from .specs import SpecTooNarrow

__all__ = ["FINE_GHOSTS", "GHOST_GAP_ROWS", "ChunkData", "ghost_lists", "near_owned_cells", "near_owned_fine", "near_kernel",
           "near_owned_particles", "tree_kernel",
           "outside_kernel", "load_check", "read_chunk", "owned_rows", "owned_set", "rows_outside_compiled"]

FINE_GHOSTS = True
"""Read the ghost positions of sub-cells' rows only where their fine-grid box can reach the chunk (:func:`near_owned_fine`)."""

GHOST_GAP_ROWS = 64
"""The kept ghosts' other columns (masses) are read across gaps of fewer rows than this, else apart: the
kept rows of a ghost sub-cell are scattered through it (those near the chunk), and on the 3e6-gas galaxy
in a box of benchmarks/bench_scale.py (11 chunks, ghosts kept by the cells' widths) they read 1.52 times
the kept rows in 2,750 reads, where the default gap of :meth:`~snapcheck.io.rows.Rows.select` (4096)
read 2.47 times in 1,031 (64: 1.29 times in 5,323; an h5py read call costs about as much as a few
hundred rows). With the ghosts kept particle by particle (fewer, as scattered), 64 against 256 read the
masses 1.40 against 1.49 times at 500 MB there (12 chunks, 11.8 against 12.0 s) and 1.70 against 1.88
times on the tiled 1e6 gas in 2 chunks (4.6 against 4.8 s); 16 read fewer bytes again but took 4-13 %
longer."""


@dataclass
class ChunkData:
    """The particles one chunk reads: its own first (``n_owned`` rows), then the ghosts.

    ``columns`` maps a column name to an array over owned + ghost rows (pc, Msun, SWIFT's h);
    ``owned_cells`` is the cell of each owned row. ``width`` is the ghost width the layer was
    selected for [pc]; ``ghost_cells`` the cells read for it.
    """

    ptype: str
    n_owned: int
    columns: dict
    width: float
    ghost_cells: np.ndarray
    owned_cells: np.ndarray

    @property
    def n_read(self) -> int:
        """Particles read for this chunk: owned plus ghosts."""
        return int(next(iter(self.columns.values())).shape[0]) if self.columns else 0


def near_owned_cells(table: CellTable, ptype: str, cells, widths, row_cells, x, box=None, lists=None) -> np.ndarray:
    """Mask of the ghost rows ``x`` (in cells ``row_cells``) within ``widths[k]`` of the particles of owned cell ``cells[k]``.

    The test is against the bounding box of each owned cell's particles, so it keeps every ghost
    an owned particle of that cell can reach within the cell's width (a superset of the needed
    ones); a ghost far from the cells with wide layers is dropped even when another owned cell's
    width would reach it from the chunk's bounding box. Per ghost cell, only the owned cells whose
    boxes come within their width of the ghost cell's box are tested (numba kernel
    :func:`near_kernel`). Lengths in pc.
    """
    tc = table.types[ptype]
    cells = np.asarray(cells, dtype=np.int64)
    has = tc.counts[cells] > 0
    own, w = cells[has], np.asarray(widths, dtype=np.float64)[has]
    if own.size == 0 or len(x) == 0:
        return np.zeros(len(x), bool)
    order = np.argsort(row_cells, kind="stable")
    sorted_cells = row_cells[order]
    cuts = np.flatnonzero(np.diff(sorted_cells)) + 1
    starts = np.concatenate([[0], cuts]).astype(np.int64)
    stops = np.concatenate([cuts, [len(order)]]).astype(np.int64)
    near_idx, offsets = _lists_of(table, tc, own, w, sorted_cells[starts], box, lists)
    periodic = box is not None
    box_arr = np.asarray(box, dtype=np.float64) if periodic else np.ones(3)
    return near_kernel(np.ascontiguousarray(x[order], dtype=np.float64), starts, stops,
                       np.asarray(offsets, np.int64), near_idx, np.ascontiguousarray(tc.lo[own]),
                       np.ascontiguousarray(tc.hi[own]), w * w, periodic, box_arr)[np.argsort(order)]


def ghost_lists(table: CellTable, ptype: str, cells, widths, ghosts, box=None) -> tuple:
    """(ghosts, near lists, offsets): :func:`_near_lists` of every ghost cell of one chunk, searched once.

    For :func:`near_owned_fine` and :func:`near_owned_cells` (``lists=``), which then take each
    ghost cell's list from it instead of searching the cell pairs again (the same lists).
    """
    tc = table.types[ptype]
    cells = np.asarray(cells, dtype=np.int64)
    has = tc.counts[cells] > 0
    ghosts = np.asarray(ghosts, np.int64)
    return (ghosts,) + _near_lists(table, tc, cells[has], np.asarray(widths, dtype=np.float64)[has], ghosts, box)


def _lists_of(table, tc, own, w, ghost, box, lists) -> tuple:
    """:func:`_near_lists` of ``ghost`` (sorted cells), taken from ``lists`` (:func:`ghost_lists`) when given."""
    if lists is None:
        return _near_lists(table, tc, own, w, ghost, box)
    every, idx, off = lists
    pos = np.searchsorted(every, ghost)
    n = off[pos + 1] - off[pos]
    new_off = np.concatenate([[0], np.cumsum(n)]).astype(np.int64)
    at = np.repeat(off[pos] - new_off[:-1], n) + np.arange(int(new_off[-1]))
    return idx[at], new_off


def near_owned_fine(table: CellTable, ptype: str, cells, widths, row_cells, codes, box=None,
                    lists=None) -> np.ndarray:
    """Mask of the ghost rows (in cells ``row_cells``, fine-grid ``codes``) whose code's box may hold a row :func:`near_owned_cells` keeps.

    The rows of sub-cells carry their fine-grid code (:meth:`~snapcheck.scale.cells.TypeCells.rows_and_cells`,
    -1 for rows of whole top-level cells, always kept): a row of a sub-cell coarser than the fine
    grid is dropped before its position is read when the box of its code
    (:func:`~snapcheck.scale.refine.fine_boxes`) is not within ``widths[k]`` of owned cell
    ``cells[k]``'s particles for any owned cell near its own cell. The box's distance is taken as
    its centre's to the owned box grown by the largest half sides of the boxes tested together
    (:func:`near_kernel`), at most the distance of any point in the box; the boxes are a little
    wider than the grid cells (1e-9 of the cell side, far above the rounding), so every row the
    exact test keeps is kept here. ``lists``: :func:`ghost_lists` of the chunk. Lengths in pc.
    """
    tc = table.types[ptype]
    cells = np.asarray(cells, dtype=np.int64)
    has = tc.counts[cells] > 0
    own, w = cells[has], np.asarray(widths, dtype=np.float64)[has]
    codes = np.asarray(codes)
    keep = np.ones(codes.size, bool)
    # rows of sub-cells coarser than the fine grid (a finest sub-cell is one fine box: its own test is done)
    level = table.level if table.level is not None else np.zeros(table.ncells, np.int64)
    sub = np.flatnonzero((codes >= 0) & (level[np.asarray(row_cells, np.int64)] < MAX_LEVELS))
    if own.size == 0 or sub.size == 0:
        return keep if own.size else np.zeros(codes.size, bool)
    span = np.int64(2 ** (3 * MAX_LEVELS))
    key = np.asarray(row_cells, np.int64)[sub] * span + codes[sub].astype(np.int64)  # (cell, code): sorted by cell
    u, inv = np.unique(key, return_inverse=True)
    u_cell, u_code = u // span, u % span
    lo, hi = fine_boxes(table, ptype, table.top_of(u_cell), u_code)
    cuts = np.flatnonzero(np.diff(u_cell)) + 1
    starts = np.concatenate([[0], cuts]).astype(np.int64)
    stops = np.concatenate([cuts, [u.size]]).astype(np.int64)
    near_idx, offsets = _lists_of(table, tc, own, w, u_cell[starts], box, lists)
    # a box's distance to an owned box is its centre's to the owned box grown by its half sides: the
    # boxes by :func:`near_kernel` on their centres, against the owned boxes grown by the largest half
    # sides, once for the boxes inside their cell (all of one size) and once for those on its faces
    # (grown to its particles' bounds)
    n = 2 ** MAX_LEVELS
    q = _grid_of(u_code, MAX_LEVELS)
    inner = np.all((q > 0) & (q < n - 1), axis=1)
    half = 0.5 * (hi - lo)
    centres = np.ascontiguousarray(0.5 * (lo + hi))
    periodic = box is not None
    box_arr = np.asarray(box, dtype=np.float64) if periodic else np.ones(3)
    near = np.zeros(u.size, bool)
    for part in (inner, ~inner):
        if part.any():
            grow = half[part].max(axis=0)
            got = near_kernel(centres, starts, stops, np.asarray(offsets, np.int64), near_idx,
                              np.ascontiguousarray(tc.lo[own] - grow), np.ascontiguousarray(tc.hi[own] + grow), w * w,
                              periodic, box_arr)
            near[part] = got[part]
    keep[sub] = near[inv.ravel()]
    return keep


def _near_lists(table: CellTable, tc, own, w, ghost, box) -> tuple:
    """(owned-cell indices, offsets): for each cell of ``ghost``, the entries k of ``own`` whose box is within ``w[k]`` of its box.

    The candidate pairs come from :func:`~snapcheck.scale.cells.near_cell_pairs` with widths a
    little wider (a superset); each is then tested with :func:`~snapcheck.geometry.box_distance`,
    the same arithmetic as one call per ghost cell over every owned cell, so the lists are those
    of that scan, each ascending.
    """
    i, j = near_cell_pairs(table, tc.lo, tc.hi, own, w * (1.0 + 1e-9) + 1e-9, ghost, box)
    i, j = i.astype(np.int64), j.astype(np.int64)
    d = box_distance(tc.lo[own[j]], tc.hi[own[j]], tc.lo[ghost[i]], tc.hi[ghost[i]], box)
    keep = d < w[j]
    i, j = i[keep], j[keep]
    order = np.lexsort((j, i))
    offsets = np.concatenate([[0], np.cumsum(np.bincount(i, minlength=ghost.size))]).astype(np.int64)
    return j[order], offsets


def near_owned_particles(x_owned, w_owned, x, box=None, workers: int | None = 1) -> np.ndarray:
    """Mask of the ghost candidates ``x`` within ``w_owned[i]`` of some owned particle ``x_owned[i]`` (pc).

    The per-particle test behind a density layer (:func:`read_chunk`'s ``particle_widths``): a ghost
    is needed only inside the support of an owned particle, and an owned cell's width is its widest
    particle's. Each owned particle's ball walks a kd-tree of the candidates (numba kernel
    :func:`tree_kernel`); in a periodic box every position is wrapped into it and a ball that
    crosses a face walks the tree again from the images of its centre (minimum-image distances).
    ``workers``: threads over the owned particles (None: every core); the kept set is the same.
    """
    keep = np.zeros(len(x), bool)
    if len(x) == 0 or len(x_owned) == 0:
        return keep
    x, xo = np.asarray(x, np.float64), np.asarray(x_owned, np.float64)
    w = np.asarray(w_owned, np.float64)
    L = np.ones(3) if box is None else np.array(np.broadcast_to(np.asarray(box, np.float64), 3))
    if box is not None:
        x, xo = np.mod(x, L), np.mod(xo, L)
    perm, start, end, left, lo, hi = build_tree(x, TREE_LEAF)
    # the threads share ``keep`` and the nodes' "kept whole" flags: each only ever sets them, so the kept
    # set is the union of the balls' whatever the order
    parallel_ranges(tree_kernel, len(xo), worker_count(workers), TREE_BALLS, np.ascontiguousarray(x[perm]), perm,
                    start, end, left, lo, hi, np.ascontiguousarray(xo), w * w, keep, np.zeros(start.size, bool),
                    box is not None, L)
    return keep


TREE_BALLS = 8192
"""Owned particles per work item of :func:`near_owned_particles`'s threads."""


TREE_LEAF = 16
"""Candidates per leaf of the kd-tree :func:`near_owned_particles` walks."""


def _tree_kernel(first, stop, tpos, perm, start, end, left, lo, hi, xo, w2, keep, full, periodic, box):
    # numba kernel: each owned ball (and, periodic, each image of it that reaches into the box) walks the
    # candidates' kd-tree (root 0): a node outside the ball is skipped, one inside it kept whole (and flagged,
    # so later balls skip it), a leaf tested particle by particle
    stack = np.empty(2 * 512 + 2, np.int64)
    c = np.empty(3)
    s0 = np.zeros(3, np.int64)
    s1 = np.zeros(3, np.int64)
    for i in range(first, stop):
        r2 = w2[i]
        r = np.sqrt(r2)
        if periodic:
            if r >= box[0] and r >= box[1] and r >= box[2]:
                for s in range(perm.size):  # reaches every minimum image (at most half the diagonal away)
                    keep[s] = True
                return
            for d in range(3):  # a ball across the upper face reaches the candidates near the lower one from
                s0[d] = -1 if xo[i, d] + r > box[d] else 0  # its image a box below, and the other way round
                s1[d] = 1 if xo[i, d] - r < 0.0 else 0
        for ia in range(s0[0], s1[0] + 1):
            for ib in range(s0[1], s1[1] + 1):
                for ic in range(s0[2], s1[2] + 1):
                    c[0] = xo[i, 0] + ia * box[0]
                    c[1] = xo[i, 1] + ib * box[1]
                    c[2] = xo[i, 2] + ic * box[2]
                    _walk(c, r2, tpos, perm, start, end, left, lo, hi, keep, full, stack)


def _walk_kernel(c, r2, tpos, perm, start, end, left, lo, hi, keep, full, stack):
    stack[0] = 0
    sp = 1
    while sp > 0:
        sp -= 1
        node = stack[sp]
        if full[node]:
            continue
        gap2 = 0.0
        far2 = 0.0
        for d in range(3):
            gap = max(0.0, max(lo[node, d] - c[d], c[d] - hi[node, d]))
            far = max(abs(c[d] - lo[node, d]), abs(hi[node, d] - c[d]))
            gap2 += gap * gap
            far2 += far * far
        if gap2 >= r2:
            continue
        if far2 < r2:
            for s in range(start[node], end[node]):
                keep[perm[s]] = True
            full[node] = True
            continue
        ch = left[node]
        if ch < 0:
            for s in range(start[node], end[node]):
                g = perm[s]
                if keep[g]:
                    continue
                d2 = 0.0
                for d in range(3):
                    v = tpos[s, d] - c[d]
                    d2 += v * v
                if d2 < r2:
                    keep[g] = True
        elif sp + 2 <= stack.size:
            stack[sp] = ch + 1
            stack[sp + 1] = ch
            sp += 2


_walk = numba.njit(cache=True, nogil=True)(_walk_kernel)
tree_kernel = numba.njit(cache=True, nogil=True)(_tree_kernel)


def _near_kernel(x, starts, stops, offsets, near_idx, lo, hi, w2, periodic, box):
    # numba kernel: per ghost particle, the first owned cell box within that cell's width (early exit)
    n = x.shape[0]
    keep = np.zeros(n, np.bool_)
    for g in range(starts.shape[0]):
        for i in range(starts[g], stops[g]):
            for m in range(offsets[g], offsets[g + 1]):
                k = near_idx[m]
                d2 = 0.0
                for a in range(3):
                    v = x[i, a]
                    gap = max(0.0, max(lo[k, a] - v, v - hi[k, a]))
                    if periodic:
                        for s in (-box[a], box[a]):
                            gap = min(gap, max(0.0, max(lo[k, a] - v - s, v + s - hi[k, a])))
                    d2 += gap * gap
                if d2 < w2[k]:
                    keep[i] = True
                    break
    return keep


near_kernel = numba.njit(cache=True, nogil=True)(_near_kernel)


def _outside_kernel(x, of, centres, lo, hi, periodic, box):
    # numba kernel: io.cells.rows_outside's test row by row, without temporaries (the same arithmetic:
    # the minimum image nearest the cell's centre, the bounds' relative margin); (count, first cell or -1)
    n_out = 0
    first = -1
    for i in range(x.shape[0]):
        c = of[i]
        out = False
        for a in range(3):
            cc = centres[c, a]
            d = x[i, a] - cc
            if periodic:
                d -= box[a] * np.rint(d / box[a])
            v = cc + d
            lo_a, hi_a = lo[c, a], hi[c, a]
            tol = 1e-6 * (abs(lo_a) + abs(hi_a) + (hi_a - lo_a)) + 1e-9
            if v < lo_a - tol or v > hi_a + tol:
                out = True
        if out:
            n_out += 1
            if first < 0:
                first = c
    return n_out, first


outside_kernel = numba.njit(cache=True, nogil=True)(_outside_kernel)


def load_check() -> None:
    """Compile (or load from numba's cache) :func:`outside_kernel` and :func:`tree_kernel` now, outside any measured work (tiny calls)."""
    x = np.zeros((1, 3))
    outside_kernel(x, np.zeros(1, np.int64), x, x, x, True, np.ones(3))
    near_owned_particles(x, np.ones(1), x)
    near_owned_particles(x, np.ones(1), x, np.ones(3))


def rows_outside_compiled(table, centres: np.ndarray, of: np.ndarray, x_pc: np.ndarray, box_pc=None) -> tuple:
    """:func:`snapcheck.io.cells.rows_outside` by the numba kernel :func:`outside_kernel`: the same count and first cell.

    (rows outside their cell's particle bounds, the cell of the first or None) for rows ``x_pc``
    [pc] of cells ``of`` (``centres`` [pc] of every cell, ``table.lo``/``table.hi`` the bounds).
    The test is the same row by row, with no per-row temporaries (the numpy form gathers a cell's
    centre and bounds for every row: ~200 bytes a row, 0.1 s per 1e6 rows).
    """
    if len(x_pc) == 0:
        return 0, None
    periodic = box_pc is not None
    box = np.array(np.broadcast_to(np.asarray(box_pc, dtype=np.float64), 3)) if periodic else np.ones(3)
    # C-ordered writable arrays (copied only if not): the one signature load_check compiles (numba
    # types a read-only array apart, and would compile it again on first use)
    n_out, first = outside_kernel(*(np.require(v, dtype, ["C", "W"]) for v, dtype in
                                    ((x_pc, np.float64), (of, np.int64), (centres, np.float64),
                                     (table.lo, np.float64), (table.hi, np.float64))), periodic, box)
    return int(n_out), (int(first) if n_out else None)


def _read_cells(plan: ChunkPlan, ptype: str, keys, cells: np.ndarray, layout=None) -> dict:
    """Columns of the rows of ``cells``, in the table's row order; positions checked against SWIFT's cell bounds.

    ``layout``: :meth:`~snapcheck.scale.cells.TypeCells.rows_and_cells` of ``cells``, when the caller has it.
    """
    if layout is None:  # the rows (their picks: 8 bytes a row) only for the read, not held through the check
        got, row_cells = read_arrays(plan.snapshot, ptype, keys, plan.table.types[ptype].rows(cells)), None
    else:
        got, row_cells = read_arrays(plan.snapshot, ptype, keys, layout[0]), layout[1]
    if "coordinates" in got:  # a ghost layer's rows (``layout``) by the compiled check, the owned rows as measured
        plan.table.check_rows(plan.snapshot, ptype, cells, got["coordinates"], plan.box, row_cells=row_cells,
                              outside=None if layout is None else rows_outside_compiled)
    return got


def read_chunk(plan: ChunkPlan, chunk: Chunk, ptype: str, keys, width, *, owned: dict | None = None,
               owned_only=(), particle_widths=None, workers: int | None = 1) -> ChunkData:
    """Read ``keys`` of ``ptype`` for the chunk's own cells and its ghost layer of ``width`` [pc].

    ``width``: one length, or one per cell of ``chunk.cells`` (see :func:`~snapcheck.scale.cells.ghost_cells`).
    ``owned``: the owned rows already read (a re-read with a wider layer reads only ghosts again).
    ``owned_only``: keys read for the owned rows alone (their columns hold ``n_owned`` rows), e.g.
    the density's IDs and starting h, which its ghosts do not use. The first key must not be one.
    ``particle_widths``: ``f(stored h, cells) -> a width [pc]`` of owned rows, each at most its cell's
    ``width``: a ghost is then kept only within its own width of some owned particle
    (:func:`near_owned_particles`, on ``workers`` threads; the density's stored supports), not of an
    owned cell's box.
    """
    cells = np.asarray(chunk.cells, dtype=np.int64)
    tc = plan.table.types[ptype]
    if not plan.table.covers(ptype, cells, width):  # a chunk's spec made for narrower layers: ask for more
        raise SpecTooNarrow(ptype, width)
    # the owned rows as before (their cells at the end): what the plan's bytes-per-particle sample, a
    # chunk without ghosts, measures is this read's peak, so its temporaries stay what they were
    own = owned if owned is not None else _read_cells(plan, ptype, keys, cells)
    owned_cells = tc.cells_of_rows(cells)
    ghosts = ghost_cells(plan.table, cells, ptype, width, plan.box)
    gh = None
    if ghosts.size and "coordinates" in keys:
        # the ghost cells' positions first; the other columns only for the ghosts kept: those within
        # the width of the owned particles' bounding box (or of an owned cell that reaches them)
        w = np.broadcast_to(np.asarray(width, dtype=np.float64), cells.shape)
        if np.ndim(width) == 0 or not FINE_GHOSTS:
            g_rows, g_cells = tc.rows_and_cells(ghosts)  # the ghost cells' rows and cells, worked out once
            x = _read_cells(plan, ptype, ["coordinates"], ghosts, (g_rows, g_cells))["coordinates"]
            if np.ndim(width) == 0:
                lo, hi = owned_box(plan.table, cells, ptype)
                keep = point_box_distance(x, lo, hi, plan.box) < float(np.max(width))
            else:
                keep = near_owned_cells(plan.table, ptype, cells, w, g_cells, x, plan.box)
                if particle_widths is not None and keep.any():
                    lists = ghost_lists(plan.table, ptype, cells, w, ghosts, plan.box)
                    keep = _near_particles(plan, ptype, cells, owned_cells, own, particle_widths, lists, x, keep,
                                           workers)
        else:
            # the positions of the rows of sub-cells whose fine-grid box can reach an owned cell only
            g_rows, g_cells, codes = tc.rows_and_cells(ghosts, with_codes=True)
            lists = ghost_lists(plan.table, ptype, cells, w, ghosts, plan.box)
            near = near_owned_fine(plan.table, ptype, cells, w, g_cells, codes, plan.box, lists)
            del codes
            if not near.all():
                g_rows, g_cells = g_rows.select(near, gap=GAP_ROWS), g_cells[near]
            x = _read_cells(plan, ptype, ["coordinates"], ghosts, (g_rows, g_cells))["coordinates"]
            keep = near_owned_cells(plan.table, ptype, cells, w, g_cells, x, plan.box, lists)
            if particle_widths is not None and keep.any():
                keep = _near_particles(plan, ptype, cells, owned_cells, own, particle_widths, lists, x, keep, workers)
        rest = [k for k in keys if k != "coordinates" and k not in owned_only]
        gh = read_arrays(plan.snapshot, ptype, rest, g_rows.select(keep, gap=GHOST_GAP_ROWS)) if rest else {}
        gh["coordinates"] = x[keep]
        del x
    elif ghosts.size:
        gh = _read_cells(plan, ptype, [k for k in keys if k not in owned_only], ghosts)
    n_owned = int(own[keys[0]].shape[0])
    cols = {k: (np.concatenate([own[k], gh[k]]) if gh is not None and k in gh else own[k]) for k in keys}
    return ChunkData(ptype=ptype, n_owned=n_owned, columns=cols, width=float(np.max(width, initial=0.0)),
                     ghost_cells=ghosts, owned_cells=owned_cells)


def _near_particles(plan, ptype, cells, of, own, particle_widths, lists, x, keep, workers=1) -> np.ndarray:
    """``keep`` (the cell test's) narrowed to the candidates within an owned particle's own width (:func:`near_owned_particles`).

    ``of``: the cell of each owned row. Only the owned particles of the cells some ghost cell's list
    names (those whose box and width reach a ghost cell) are tested; the candidates the cell test
    dropped stay dropped.
    """
    tc = plan.table.types[ptype]
    has = cells[tc.counts[cells] > 0]
    involved = has[np.unique(lists[1])] if lists[1].size else has[:0]
    rows_in = np.isin(of, involved)
    if not rows_in.any():
        return np.zeros_like(keep)
    w = np.asarray(particle_widths(own["smoothing_lengths"][rows_in], of[rows_in]), np.float64)
    idx = np.flatnonzero(keep)
    near = near_owned_particles(own["coordinates"][rows_in], w, x[idx], plan.box, workers)
    out = np.zeros_like(keep)
    out[idx[near]] = True
    return out


def owned_rows(plan: ChunkPlan, chunk: Chunk, ptype: str):
    """The chunk's own rows of ``ptype`` (:class:`snapcheck.io.rows.Rows`), in :func:`read_chunk`'s order."""
    return plan.table.types[ptype].rows(np.asarray(chunk.cells, dtype=np.int64))


def owned_set(plan: ChunkPlan, chunk: Chunk, ptype: str, mask=None, columns: dict | None = None):
    """The chunk's own particles of ``ptype`` as a lazy :class:`~snapcheck.io.ParticleSet` (stored and derived columns).

    ``mask`` keeps some of them; ``columns`` (unyt arrays of the kept particles) are already read.
    Columns follow the snapshot's own rules and checks, exactly as ``snap.gas`` does in memory.
    """
    return plan.snapshot[ptype].select_rows(owned_rows(plan, chunk, ptype), mask, columns)
