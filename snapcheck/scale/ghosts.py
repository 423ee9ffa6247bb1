"""Ghost layers: the particles outside a chunk that its owned particles can reach.

A cell c of type T is a ghost cell of a chunk for a width w when the bounding box of c's T
particles comes within w of the bounding box of the chunk's owned T particles (minimum image in a
periodic box). Every particle closer than w to an owned particle then lies in the chunk or in a
ghost cell, whatever the cells' particles drifted since the cell table was made (the boxes are
those of the particles, not of the nominal cells).

* density: w = the largest kernel support an owned particle can have. It is set from the stored
  supports (x a margin) and checked after the solve (:mod:`snapcheck.scale.density`): an owned
  particle whose solved support reaches w is solved again with a wider layer.
* FoF: w = the linking length.

Lengths are physical kpc.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .plan import CellTable, Chunk, ChunkPlan, box_distance
from .read import read_ranges, read_rows_masked

__all__ = ["ChunkData", "ghost_cells", "near_owned_cells", "owned_box", "point_box_distance", "read_chunk",
           "read_owned", "near_kernel"]


def owned_box(table: CellTable, cells: np.ndarray, ptype: str):
    """(lo, hi) bounding box (kpc) of the owned particles of ``ptype``, or None when there are none."""
    tc = table.types[ptype]
    cells = cells[tc.counts[cells] > 0]
    if cells.size == 0:
        return None
    return tc.lo[cells].min(axis=0), tc.hi[cells].max(axis=0)


def point_box_distance(x, lo, hi, box=None):
    """Distance (kpc) from points ``x`` (N, 3) to the box [lo, hi], minimum image when ``box`` is given."""
    gap = np.maximum(0.0, np.maximum(lo - x, x - hi))
    if box is not None:
        for shift in (-box, box):
            gap = np.minimum(gap, np.maximum(0.0, np.maximum(lo - x - shift, x + shift - hi)))
    return np.sqrt(np.einsum("ij,ij->i", gap, gap))


def ghost_cells(table: CellTable, cells: np.ndarray, ptype: str, width, box=None) -> np.ndarray:
    """Cells (not in ``cells``) holding ``ptype`` particles that may lie within ``width`` of an owned one.

    ``width`` is one length (kpc) for every owned cell, or one per entry of ``cells`` (the density
    layer: each owned cell's own largest support, so that one large support in the chunk's
    outskirts does not widen the layer everywhere).
    """
    tc = table.types[ptype]
    cells = np.asarray(cells, dtype=np.int64)
    w = np.broadcast_to(np.asarray(width, dtype=np.float64), cells.shape)
    has = tc.counts[cells] > 0
    own, w = cells[has], w[has]
    if own.size == 0 or not (w.max(initial=0.0) > 0):
        return np.zeros(0, np.int64)
    lo_o, hi_o = tc.lo[own].min(axis=0), tc.hi[own].max(axis=0)
    cand = np.flatnonzero(tc.counts > 0)
    cand = cand[box_distance(tc.lo[cand], tc.hi[cand], lo_o, hi_o, box) < w.max()]
    if np.all(w == w[0]) or cand.size == 0:
        return np.setdiff1d(cand, cells)
    # per-cell widths: dilate each owned cell on the cell grid by its width in cells (plus how far
    # any cell's particles reach beyond its nominal box), grouped by radius; a superset of the
    # cells within each owned cell's width, found in O(cells) per distinct radius
    from scipy.ndimage import maximum_filter

    nominal_lo = table.origin + table.ijk * table.size
    filled = tc.counts > 0
    over = np.maximum(np.max(np.maximum(nominal_lo[filled] - tc.lo[filled], 0.0), axis=0, initial=0.0),
                      np.max(np.maximum(tc.hi[filled] - nominal_lo[filled] - table.size, 0.0), axis=0, initial=0.0))
    radius = np.ceil((w[:, None] + 2.0 * over[None, :]) / table.size).astype(np.int64)
    radius = np.minimum(radius, table.dims // 2 + 1)
    dims = tuple(int(v) for v in table.dims)
    flat = (table.ijk[:, 0] * dims[1] + table.ijk[:, 1]) * dims[2] + table.ijk[:, 2]
    reach = np.zeros(dims, bool)
    for r in np.unique(radius, axis=0):
        sel = own[np.all(radius == r, axis=1)]
        grid = np.zeros(dims, bool)
        grid.flat[flat[sel]] = True
        grid = maximum_filter(grid, size=tuple(int(2 * v + 1) for v in r), mode="wrap" if box is not None else "constant")
        reach |= grid
    keep = reach.flat[flat[cand]]
    return np.setdiff1d(cand[keep], cells)


@dataclass
class ChunkData:
    """The particles one chunk reads: its own first (``n_owned`` rows), then the ghosts.

    ``columns`` maps a column name to an array over owned + ghost rows (kpc, Msun, SWIFT's h).
    ``width`` is the ghost width the layer was selected for; ``ghost_cells`` the cells read for it.
    """

    ptype: str
    n_owned: int
    columns: dict
    width: float
    ghost_cells: np.ndarray

    @property
    def n_read(self) -> int:
        """Particles read for this chunk: owned plus ghosts."""
        return int(next(iter(self.columns.values())).shape[0]) if self.columns else 0

    @property
    def owned(self) -> np.ndarray:
        """Boolean mask of the owned rows."""
        m = np.zeros(self.n_read, bool)
        m[: self.n_owned] = True
        return m


def _read_cells(plan: ChunkPlan, ptype: str, keys, cells: np.ndarray) -> dict:
    tc = plan.table.types[ptype]
    if tc.files is not None:
        return read_ranges(plan.source, ptype, keys, tc.ranges(cells))
    # binned: the scratch row-to-cell file of every member that holds one of the cells
    wanted = np.zeros(plan.table.ncells, bool)
    wanted[cells] = True
    parts = {k: [] for k in keys}
    for f, path in enumerate(tc.cell_files):
        if not tc.present[f, cells].any():
            continue
        cid = np.load(path, mmap_mode="r")
        rows = np.flatnonzero(wanted[cid])
        if rows.size == 0:
            continue
        got = read_rows_masked(plan.source, ptype, keys, f, rows)
        for k in keys:
            parts[k].append(got[k])
    out = {}
    for k in keys:
        if parts[k]:
            out[k] = np.concatenate(parts[k])
        else:
            out[k] = read_ranges(plan.source, ptype, [k], [])[k]
    return out


@dataclass(frozen=True)
class _Cells:
    cells: np.ndarray


def near_owned_cells(table: CellTable, ptype: str, cells, widths, row_cells, x, box=None) -> np.ndarray:
    """Mask of the ghost rows ``x`` (in cells ``row_cells``) within ``widths[k]`` of the particles of owned cell ``cells[k]``.

    The test is against the bounding box of each owned cell's particles, so it keeps every ghost
    an owned particle of that cell can reach within the cell's width (a superset of the needed
    ones); a ghost far from the cells with wide layers is dropped even when another owned cell's
    width would reach it from the chunk's bounding box. Per ghost cell, only the owned cells whose
    boxes come within their width of the ghost cell's box are tested (numba kernel
    :func:`near_kernel`). Lengths in kpc.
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
    lists, offsets = [], [0]
    for a in starts:  # per ghost cell: the owned cells whose layer reaches its box
        g = int(sorted_cells[a])
        near = np.flatnonzero(box_distance(tc.lo[own], tc.hi[own], tc.lo[g], tc.hi[g], box) < w)
        lists.append(near)
        offsets.append(offsets[-1] + near.size)
    near_idx = np.concatenate(lists).astype(np.int64) if lists else np.zeros(0, np.int64)
    periodic = box is not None
    box_arr = np.asarray(box, dtype=np.float64) if periodic else np.ones(3)
    return near_kernel(np.ascontiguousarray(x[order], dtype=np.float64), starts, stops,
                       np.asarray(offsets, np.int64), near_idx, np.ascontiguousarray(tc.lo[own]),
                       np.ascontiguousarray(tc.hi[own]), w * w, periodic, box_arr)[np.argsort(order)]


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


def _jit(fn):
    import numba

    return numba.njit(cache=True, nogil=True)(fn)


near_kernel = _jit(_near_kernel)


def read_chunk(plan: ChunkPlan, chunk: Chunk, ptype: str, keys, width, *, owned: dict | None = None) -> ChunkData:
    """Read ``keys`` of ``ptype`` for the chunk's own cells and its ghost layer of ``width`` kpc.

    ``width``: one length, or one per cell of ``chunk.cells`` (see :func:`ghost_cells`).

    ``owned``: the owned rows already read (a re-read with a wider layer reads only ghosts again).
    """
    cells = np.asarray(chunk.cells, dtype=np.int64)
    own = owned if owned is not None else _read_cells(plan, ptype, keys, cells)
    ghosts = ghost_cells(plan.table, cells, ptype, width, plan.source.box)
    gh = _read_cells(plan, ptype, keys, ghosts) if ghosts.size else None
    if gh is not None and "coordinates" in gh:
        # keep only the ghosts within the width of the owned particles' bounding box
        x = gh["coordinates"]
        w = np.broadcast_to(np.asarray(width, dtype=np.float64), cells.shape)
        if np.all(w == w[0]):
            lo, hi = owned_box(plan.table, cells, ptype)
            keep = point_box_distance(x, lo, hi, plan.source.box) < float(np.max(width))
        else:  # per-cell widths: each ghost within the width of an owned cell that reaches it
            from .fof import owned_cells_of_rows

            ghost_of = owned_cells_of_rows(plan, _Cells(ghosts), ptype, x.shape[0])
            keep = near_owned_cells(plan.table, ptype, cells, w, ghost_of, x, plan.source.box)
        gh = {k: v[keep] for k, v in gh.items()}
    n_owned = int(own[keys[0]].shape[0])
    cols = {k: (np.concatenate([own[k], gh[k]]) if gh is not None else own[k]) for k in keys}
    return ChunkData(ptype=ptype, n_owned=n_owned, columns=cols, width=float(np.max(width, initial=0.0)),
                     ghost_cells=ghosts)


def read_owned(plan: ChunkPlan, chunk: Chunk, ptype: str, keys) -> dict:
    """Stored columns of the chunk's own particles, as unyt arrays.

    In the row order of :func:`read_chunk` (and so of :func:`snapcheck.scale.density.solve_chunk`'s
    results).

    ``keys`` are snapcheck.io column names (``"densities"``, ``"internal_energies"``,
    ``"birth_scale_factors"``...); derived columns (``temperatures``, ``nH``) are not available
    here: derive them from the stored ones.
    """
    import unyt

    from .read import column_unit

    got = _read_cells(plan, ptype, list(keys), np.asarray(chunk.cells, dtype=np.int64))
    out = {}
    for k, v in got.items():
        unit = column_unit(plan.source, ptype, k)
        out[k] = unyt.unyt_array(v, unit) if unit else v
    return out
