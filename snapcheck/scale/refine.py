"""Sub-cells: a cell whose chunk alone would exceed the budget is split by position, until every cell fits.

A chunk is a set of whole cells, so the smallest chunk is one cell with its ghost layer. SWIFT's
top-level cells are coarse (16^3 for a 100 kpc zoom box, a few per halo in a cosmological volume):
the central cells of a galaxy with their ghosts can hold a million particles, more than a chunk
budget of a few hundred MB allows. :func:`refine_table` splits each such top-level cell into an
octree of sub-cells by the particles' positions inside the cell's nominal box (minimum image),
so that the plan can keep every chunk within the budget for any distribution: a single dense
galaxy, a cosmological volume or a uniform box.

Each sub-cell is an ordinary cell of the :class:`~snapcheck.scale.cells.CellTable`: its own
count, particle bounding box and, for gas, largest stored support (the width of its own density
ghost layer: a dense sub-cell gets a thin layer, whatever the diffuse gas of its top-level cell
needs). Chunks, ghost layers, the FoF across chunks, the star passes and regions work on it
unchanged.

How (one read of the split cells' positions and smoothing lengths, through the snapshot's row
reader):

1. The estimate of every top-level cell alone (:func:`cell_estimates`: its particles plus those
   of the cells its ghost layers reach, times the bytes per particle) picks the cells that do not
   fit the budget.
2. Their rows are read once, in slices: each row gets its place on a 2^MAX_LEVELS grid inside its
   top-level cell (a Morton code, 3 bits per level), and each occupied grid cell its count, particle
   box and largest support.
3. The octree is grown level by level from those sums, without reading again: a node is split when
   its estimate alone exceeds the budget, or when it holds more than 1/:data:`FINE_CELLS` of a
   chunk's particles (so that chunks are made of many cells, and their ghost layers follow the
   particles' supports rather than whole neighbouring cells).
4. Each row's cell is its leaf: for SWIFT the codes are kept with the table (``TypeCells.split``,
   2 bytes per row of a split cell); a binning pass's scratch files are rewritten.

Splitting never raises a cell's estimate (a sub-cell's layer is at most its parent's, around a
smaller box). If a leaf of :data:`MAX_LEVELS` still needs more than the budget, the limit is too
small for this snapshot (the plan then says which limit works).

Lengths in pc.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace

import numpy as np

from ..geometry import offsets
from ..io.rows import Rows, iter_slices
from .cells import CellTable, TypeCells, kernel_gamma, near_cell_pairs, read_arrays

__all__ = ["FINE_CELLS", "MAX_LEVELS", "Refinement", "cell_estimates", "density_neighbours", "fine_boxes",
           "ghost_counts", "heavy_cells", "held_rows", "morton", "refine_table"]

MAX_LEVELS = 5
"""A top-level cell is split at most this many times (sub-cells of 1/32 of its side; codes fit 16 bits)."""

FINE_CELLS = 512
"""Inside a split top-level cell, a node holding more than 1/FINE_CELLS of a chunk's particles is split
further: chunks are then made of many small cells, each with the ghost layer of its own particles'
supports, and a chunk's layer of whole ghost cells overshoots what its particles reach by little
(the 3e6-gas galaxy of benchmarks/bench_scale.py in 150 MB chunks: the plan reads 3.0 times the
owned particles with 64, 2.3 with 512, 2.0 with 4096, in 7, 14 and 37 s)."""



def morton(q: np.ndarray, levels: int) -> np.ndarray:
    """Morton code of integer grid positions ``q`` (n, 3) in ``[0, 2**levels)``: 3 bits per level, x first.

    The node of level ``l`` holding a code is ``code >> 3 * (levels - l)``, and its octant at
    level ``l + 1`` is ``(code >> 3 * (levels - l - 1)) & 7`` = 4 i + 2 j + k.

    >>> morton(np.array([[1, 0, 0], [0, 0, 1], [3, 3, 3]]), 2).tolist()
    [4, 1, 63]
    """
    q = np.asarray(q, dtype=np.int64)
    code = np.zeros(q.shape[0], np.int64)
    for bit in range(levels):
        for axis, weight in enumerate((4, 2, 1)):
            code |= ((q[:, axis] >> bit) & 1) * (weight << (3 * bit))
    return code


def _grid_of(prefix: np.ndarray, level: int) -> np.ndarray:
    """Inverse of :func:`morton` at ``level``: (n, 3) grid positions of node prefixes."""
    prefix = np.asarray(prefix, dtype=np.int64)
    q = np.zeros((prefix.size, 3), np.int64)
    for bit in range(level):
        for axis, weight in enumerate((4, 2, 1)):
            q[:, axis] |= ((prefix >> (3 * bit)) & weight > 0).astype(np.int64) << bit
    return q


def fine_boxes(table: CellTable, ptype: str, top, codes) -> tuple:
    """(lo, hi) [pc], (n, 3) each: boxes that hold the ``ptype`` particles of fine-grid ``codes`` of top-level cells ``top``.

    A split cell's rows carry the code of their place on its 2^MAX_LEVELS grid (:class:`Refinement`,
    in the minimum image nearest the cell's centre); the box of a code is its nominal grid cell, a
    little wider (1e-9 of the cell's side, for rounding), and on the cell's faces out to its
    particles' bounds (a particle outside the nominal cell gets the code of the face's grid cell).
    """
    top = np.asarray(top, np.int64)
    centre, side = table.nominal()
    c, s = centre[top], side[top]
    n = 2 ** MAX_LEVELS
    q = _grid_of(codes, MAX_LEVELS)
    step = s / n
    lo = c - 0.5 * s + q * step
    hi = lo + step
    lo, hi = lo - 1e-9 * s, hi + 1e-9 * s
    tc = table.types[ptype]
    lo = np.where(q == 0, np.minimum(lo, tc.lo[top]), lo)
    hi = np.where(q == n - 1, np.maximum(hi, tc.hi[top]), hi)
    return lo, hi


def ghost_counts(table: CellTable, ptype: str, widths, box=None, targets=None) -> np.ndarray:
    """Per cell: the ``ptype`` particles of the other cells whose box comes within ``widths[c]`` of cell c's.

    What :func:`snapcheck.scale.cells.ghost_cells` selects for a chunk of one cell, counted.
    ``targets`` (sorted cell indices): count for these cells only (the result is aligned with
    them); the pair search then runs from these cells alone, not from the whole table.
    """
    tc = table.types[ptype]
    widths = np.broadcast_to(np.asarray(widths, dtype=np.float64), tc.counts.shape)
    has = np.flatnonzero(tc.counts > 0)
    if targets is None:
        out = np.zeros(tc.counts.size, np.int64)
        if has.size < 2:
            return out
        i, j = near_cell_pairs(table, tc.lo, tc.hi, has, widths[has], has, box)
        pair = i != j
        np.add.at(out, has[j[pair]], tc.counts[has[i[pair]]])
        return out
    targets = np.asarray(targets, dtype=np.int64)
    out = np.zeros(targets.size, np.int64)
    a = np.flatnonzero(tc.counts[targets] > 0)  # a cell without particles of the type has no box to be near
    if a.size == 0 or has.size < 2:
        return out
    i, j = near_cell_pairs(table, tc.lo, tc.hi, targets[a], widths[targets[a]], has, box)
    pair = has[i] != targets[a[j]]
    np.add.at(out, a[j[pair]], tc.counts[has[i[pair]]])
    return out


def cell_estimates(plan, table: CellTable | None = None, cells=None, neighbours=None) -> np.ndarray:
    """Per cell: the particles a chunk of that cell alone reads (owned, every type, plus its ghost layers).

    The density type's layer is ``plan.ghost_margin`` x the cell's largest stored support, the
    FoF type's the linking length, as :func:`snapcheck.scale.plan.chunk_estimate` counts a chunk.
    ``cells`` (sorted indices): the estimates of these cells only, aligned with them.
    ``neighbours``: :func:`density_neighbours` of the table, when the caller has them (every cell's
    density layer is then the counts of its neighbours, the same pairs, not searched again).
    """
    table = plan.table if table is None else table
    cells = None if cells is None else np.asarray(cells, dtype=np.int64)
    total = np.zeros(table.ncells if cells is None else cells.size, np.int64)
    for name, tc in table.types.items():
        total += tc.counts if cells is None else tc.counts[cells]
        if name == plan.density_type and tc.hmax is not None and neighbours is not None and cells is None:
            indptr, indices = neighbours
            per = np.concatenate([[0], np.cumsum(tc.counts[indices], dtype=np.int64)])
            total += per[indptr[1:]] - per[indptr[:-1]]
        elif name == plan.density_type and tc.hmax is not None:
            total += ghost_counts(table, name, plan.ghost_margin * tc.hmax, plan.box, cells)
        elif name == plan.fof_type and plan.linking_length:
            total += ghost_counts(table, name, plan.linking_length, plan.box, cells)
    return total


def density_neighbours(plan_like, table: CellTable | None = None) -> tuple | None:
    """For every cell, the cells of its density ghost layer: (indptr, indices) over cell ids, or None.

    ``table``: another table than ``plan_like.table`` (a split one being made).

    The cells whose particles' boxes come within ``ghost_margin`` x the cell's largest stored
    support of its own (:func:`snapcheck.scale.cells.near_cell_pairs`): the union over a chunk's
    cells, less the chunk's own, is what :func:`snapcheck.scale.cells.ghost_cells` reads for it.
    """
    table = plan_like.table if table is None else table
    tc = table.types.get(plan_like.density_type)
    if tc is None or tc.hmax is None:
        return None
    itype = np.int32 if table.ncells < 2**31 else np.int64  # ~1e7 pairs at 1e8 gas: 4 bytes each, not 8
    has = np.flatnonzero(tc.counts > 0).astype(itype)
    i, j = near_cell_pairs(table, tc.lo, tc.hi, has, plan_like.ghost_margin * tc.hmax[has], has, plan_like.box)
    owner, other = has[j], has[i]
    del i, j
    keep = owner != other
    owner, other = owner[keep], other[keep]
    del keep
    order = np.argsort(owner, kind="stable")
    indptr = np.concatenate([[0], np.cumsum(np.bincount(owner, minlength=table.ncells))])
    del owner
    return indptr, other[order]


# ----------------------------------------------------------------------------------------------
# the fine grid of the split cells: one read
@dataclass
class _Fine:
    """One particle type's occupied fine-grid cells of one split top-level cell (sorted codes and their sums)."""

    codes: np.ndarray
    counts: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    hmax: np.ndarray | None
    hsum: np.ndarray | None  # sum of the supports (their mean is a leaf's typical layer)


class _Accumulator:
    """Counts, particle boxes and largest supports per fine code of one top-level cell, slice by slice."""

    def __init__(self, with_h: bool):
        self.parts = []
        self.with_h = with_h

    def add(self, code, x, h):
        order = np.argsort(code, kind="stable")
        c = code[order]
        cuts = np.concatenate([[0], np.flatnonzero(np.diff(c)) + 1])
        xs = x[order]
        hs = h[order] if self.with_h else None
        self.parts.append((c[cuts], np.diff(np.append(cuts, c.size)), np.minimum.reduceat(xs, cuts, axis=0),
                           np.maximum.reduceat(xs, cuts, axis=0),
                           np.maximum.reduceat(hs, cuts) if self.with_h else None,
                           np.add.reduceat(hs, cuts) if self.with_h else None))

    def result(self) -> _Fine:
        if not self.parts:
            z = np.zeros(0, np.int64)
            none = np.zeros(0) if self.with_h else None
            return _Fine(z, z, np.zeros((0, 3)), np.zeros((0, 3)), none, none)
        codes = np.concatenate([p[0] for p in self.parts])
        u, inv = np.unique(codes, return_inverse=True)
        counts = np.bincount(inv, weights=np.concatenate([p[1] for p in self.parts]), minlength=u.size)
        lo = np.full((u.size, 3), np.inf)
        hi = np.full((u.size, 3), -np.inf)
        np.minimum.at(lo, inv, np.concatenate([p[2] for p in self.parts]))
        np.maximum.at(hi, inv, np.concatenate([p[3] for p in self.parts]))
        hmax = hsum = None
        if self.with_h:
            hmax = np.zeros(u.size)
            np.maximum.at(hmax, inv, np.concatenate([p[4] for p in self.parts]))
            hsum = np.bincount(inv, weights=np.concatenate([p[5] for p in self.parts]), minlength=u.size)
        self.parts = []
        return _Fine(u, counts.astype(np.int64), lo, hi, hmax, hsum)


class _Frame:
    """Where rows of the split top-level cells fall: the fine grid inside each cell's nominal box."""

    def __init__(self, table: CellTable, box):
        self.centres = table.origin + (table.ijk + 0.5) * table.size
        self.side = table.size
        self.box = box

    def codes(self, top: np.ndarray, x: np.ndarray):
        """(Morton code of each row in its top-level cell ``top``, its position nearest that cell's centre)."""
        c = self.centres[top]
        rel = offsets(x, c, self.box)
        n = 2 ** MAX_LEVELS
        q = np.clip(np.floor((rel / self.side + 0.5) * n), 0, n - 1).astype(np.int64)
        return morton(q, MAX_LEVELS), c + rel


def held_rows(table: CellTable, cells) -> dict:
    """Per particle type of a SWIFT table: the rows of top-level ``cells`` holding that type (whole cells, ranges)."""
    out = {}
    for name, tc in table.types.items():
        if tc.files is None:
            return {}
        has = np.asarray(cells, np.int64)[tc.counts[cells] > 0]
        if has.size:
            out[name] = tc.rows(has)
    return out


def _holding(snap, table: CellTable, cells, hold: float, types=()):
    """``snap``, or a view of it whose sets of ``types`` hold the positions of the rows of the split ``cells`` (SWIFT tables).

    They are held when they take at most ``hold`` bytes (24 a row): the split reads them once, and
    the chunks then take them from memory (:class:`~snapcheck.io.rows.HeldReader`, the same values
    bit for bit, checked when they were read) instead of reading them again, owned and ghost rows
    alike. ``types``: the particle types the held-for passes read (the gas chunks: the density
    type); the split reads the others' positions too, but nothing before the release reads them
    again. A binning pass's table holds nothing.
    """
    rows = {name: r for name, r in held_rows(table, cells).items() if name in types}
    need = sum(len(r) * snap[name].row_bytes(["coordinates"]) for name, r in rows.items())
    if not rows or hold <= 0 or need > hold:
        return snap
    return view_keeping_held(snap, {name: snap[name].holding(["coordinates"], r) for name, r in rows.items()})


def view_keeping_held(snap, sets: dict):
    """``snap.view(particle_sets=sets)`` that keeps every other type's set holding columns (a view's other sets are new).

    The planner's views stack holdings: the smoothing lengths, the split cells' positions, the
    gathered stars' positions (:func:`snapcheck.scale.gathered.hold_star_positions`).
    """
    kept = {name: snap[name] for name in snap.particle_types if name not in sets and snap[name].held_bytes}
    return snap.view(particle_sets={**kept, **sets})


def _keys(with_h: bool) -> list:
    return ["coordinates"] + (["smoothing_lengths"] if with_h else [])


def _fine_swift(snap, name, tc, heavy, frame, gamma, stored_h=None):
    """Per split cell: its rows' codes (uint16) and fine sums, reading its rows once in slices.

    ``stored_h``: the smoothing lengths [pc] of every row per member file, already read
    (:func:`snapcheck.scale.cells.cell_table`'s ``keep_h``): only the positions are read then.
    """
    with_h = tc.hmax is not None
    stored_h = stored_h if with_h else None
    codes, fine = {}, {}
    for t in heavy:
        t, n = int(t), int(tc.counts[t])
        f, start = int(tc.files[t]), int(tc.offsets[t])
        acc = _Accumulator(with_h)
        row_codes = np.zeros(n, np.uint16)
        for a, b in iter_slices(n):
            keys = _keys(with_h and stored_h is None)
            got = read_arrays(snap, name, keys, Rows.from_ranges([(f, start + a, start + b)]))
            if stored_h is not None:
                got["smoothing_lengths"] = stored_h[f][start + a:start + b]
            code, x = frame.codes(np.full(b - a, t), got["coordinates"])
            row_codes[a:b] = code
            acc.add(code, x, gamma * got["smoothing_lengths"] if with_h else None)
        codes[t], fine[t] = row_codes, acc.result()
    return codes, fine


def _fine_binned(snap, name, tc, heavy, frame, gamma):
    """Per member: the rows of split cells and their codes; per split cell its fine sums (one read)."""
    with_h = tc.hmax is not None
    splitting = np.zeros(tc.counts.size, bool)
    splitting[heavy] = True
    accs = {int(t): _Accumulator(with_h) for t in heavy}
    rows_codes = {}
    for f, path in enumerate(tc.cell_files):
        if not tc.present[f, heavy].any():
            continue
        labels = np.load(path, mmap_mode="r")
        rows = np.flatnonzero(splitting[labels])
        code_f = np.zeros(rows.size, np.uint16)
        for a, b in iter_slices(rows.size):
            picks = rows[a:b]
            top = np.asarray(labels[picks], dtype=np.int64)
            got = read_arrays(snap, name, _keys(with_h), Rows.from_picks(f, picks))
            code, x = frame.codes(top, got["coordinates"])
            code_f[a:b] = code
            h = gamma * got["smoothing_lengths"] if with_h else None
            for t in np.unique(top):
                m = top == t
                accs[int(t)].add(code[m], x[m], None if h is None else h[m])
        rows_codes[f] = (rows, code_f)
    return rows_codes, {t: acc.result() for t, acc in accs.items()}


# ----------------------------------------------------------------------------------------------
# the octree, grown from the fine sums
@dataclass
class _Leaves:
    """The current leaves of the split cells: top-level cell, level and prefix of each, in (top, code) order."""

    top: np.ndarray
    level: np.ndarray
    prefix: np.ndarray

    def code_range(self):
        shift = 3 * (MAX_LEVELS - self.level)
        return self.prefix << shift, (self.prefix + 1) << shift


def _leaf_sums(leaves: _Leaves, fine: dict, with_h: bool):
    """Counts, boxes, largest supports and sums of supports of the leaves from one type's fine sums.

    The leaves of a top-level cell partition its code space in code order, so the fine cells of
    consecutive non-empty leaves are consecutive runs of the sorted codes (``reduceat``).
    """
    n = leaves.top.size
    counts = np.zeros(n, np.int64)
    lo, hi = np.full((n, 3), np.inf), np.full((n, 3), -np.inf)
    hmax = np.zeros(n) if with_h else None
    hsum = np.zeros(n) if with_h else None
    start, stop = leaves.code_range()
    for t in np.unique(leaves.top):
        fc = fine.get(int(t))
        if fc is None or fc.codes.size == 0:
            continue
        sel = np.flatnonzero(leaves.top == t)
        a = np.searchsorted(fc.codes, start[sel])
        b = np.searchsorted(fc.codes, stop[sel])
        cum = np.concatenate([[0], np.cumsum(fc.counts)])
        counts[sel] = cum[b] - cum[a]
        full = b > a
        idx, first = sel[full], a[full]
        if idx.size:
            lo[idx] = np.minimum.reduceat(fc.lo, first, axis=0)
            hi[idx] = np.maximum.reduceat(fc.hi, first, axis=0)
            if with_h:
                hmax[idx] = np.maximum.reduceat(fc.hmax, first)
                hsum[idx] = np.add.reduceat(fc.hsum, first)
    return counts, lo, hi, hmax, hsum


def _with_leaves(table: CellTable, heavy, leaves: _Leaves, fines: dict) -> CellTable:
    """The table of the top-level cells (split ones emptied) and the leaves (ids from ``table.ncells``), no rows.

    The grid is that of the finest leaf; each leaf's counts, particle boxes and largest supports
    come from the fine sums.
    """
    n0 = table.ncells
    levels = int(leaves.level.max(initial=0))
    scale = 2 ** levels
    ijk_leaf = table.ijk[leaves.top] * scale + _grid_of_levels(leaves) * (2 ** (levels - leaves.level))[:, None]
    emptied = np.zeros(n0, bool)
    emptied[heavy] = True
    types = {}
    for name, tc in table.types.items():
        counts, lo, hi, hmax, _ = _leaf_sums(leaves, fines[name], tc.hmax is not None)
        h0 = None if tc.hmax is None else np.concatenate([np.where(emptied, 0.0, tc.hmax), hmax])
        types[name] = TypeCells(group=tc.group, counts=np.concatenate([np.where(emptied, 0, tc.counts), counts]),
                                lo=np.concatenate([tc.lo, lo]), hi=np.concatenate([tc.hi, hi]), hmax=h0)
    return replace(table, dims=table.dims * scale, size=table.size / scale,
                   ijk=np.concatenate([table.ijk * scale, ijk_leaf]), types=types, levels=levels,
                   level=np.concatenate([np.zeros(n0, np.int64), leaves.level]),
                   top=np.concatenate([np.arange(n0), leaves.top]))


def _children(leaves: _Leaves, split: np.ndarray) -> _Leaves:
    """The leaves with each ``split`` one replaced by its 8 children, in place (code order kept)."""
    reps = np.where(split, 8, 1)
    top, level, prefix = (np.repeat(v, reps) for v in (leaves.top, leaves.level, leaves.prefix))
    first = np.concatenate([[0], np.cumsum(reps)[:-1]])
    octant = np.arange(top.size) - np.repeat(first, reps)
    child = np.repeat(split, reps)
    prefix = np.where(child, prefix * 8 + octant, prefix)
    level = np.where(child, level + 1, level)
    return _Leaves(top, level, prefix)


def _occupied(table, heavy, leaves, fines) -> _Leaves:
    """The leaves holding particles of some type."""
    temp = _with_leaves(table, heavy, leaves, fines)
    n0 = table.ncells
    keep = sum(tc.counts[n0:] for tc in temp.types.values()) > 0
    return _Leaves(leaves.top[keep], leaves.level[keep], leaves.prefix[keep])


def heavy_cells(plan, budget: float, estimates=None) -> np.ndarray:
    """The cells whose one-cell chunk exceeds ``budget`` bytes at ``plan.bytes_per_particle``."""
    est = cell_estimates(plan) if estimates is None else estimates
    return np.flatnonzero(est * float(plan.bytes_per_particle) > budget)


def refine_table(plan, budget: float, cells=None) -> tuple:
    """(table, estimates): ``plan.table`` with top-level ``cells`` split into sub-cells (default: the heavy ones).

    ``budget`` in bytes, at ``plan.bytes_per_particle``; see :class:`Refinement`. A table without
    such cells (or already split) is returned as it is, with its :func:`cell_estimates`.
    """
    cells = heavy_cells(plan, budget) if cells is None else np.unique(np.asarray(cells, np.int64))
    if cells.size == 0 or plan.table.levels:
        return plan.table, cell_estimates(plan)
    return Refinement(plan, cells).grow(budget)


class Refinement:
    """The split of some top-level cells: their rows read once (fine grid codes and sums), octrees grown on demand.

    :meth:`grow` makes, for a budget [bytes], each split cell an octree whose leaves each fit the
    budget alone (up to :data:`MAX_LEVELS`) and hold at most 1/:data:`FINE_CELLS` of a chunk's
    particles unless they are already narrower than twice their particles' mean ghost layer; it
    reads nothing, so a plan can look for the smallest budget that works.
    """

    def __init__(self, plan, cells, hold: float = 0.0):
        self.plan, self.table = plan, plan.table
        self.cells = np.unique(np.asarray(cells, np.int64))
        frame = _Frame(self.table, plan.box)
        gamma = kernel_gamma(plan.snapshot)
        self.snapshot = _holding(plan.snapshot, self.table, self.cells, hold, (plan.density_type,))
        self.row_codes, self.fines = {}, {}
        for name, tc in self.table.types.items():
            if tc.files is not None:
                self.row_codes[name], self.fines[name] = _fine_swift(self.snapshot, name, tc, self.cells, frame, gamma,
                                                                     self.table.stored_h if name == "gas" else None)
            else:
                self.row_codes[name], self.fines[name] = _fine_binned(self.snapshot, name, tc, self.cells, frame,
                                                                      gamma)

    @property
    def held_bytes(self) -> int:
        """Bytes of the split cells' positions :attr:`snapshot` holds (0: none held)."""
        if self.snapshot is self.plan.snapshot:
            return 0
        return int(sum(self.snapshot[name].held_bytes - self.plan.snapshot[name].held_bytes
                       for name in self.table.types))  # not the plan's own (its smoothing lengths)

    def release(self) -> None:
        """Drop the held positions (the plan then reads them from the files)."""
        if self.snapshot is not self.plan.snapshot:
            for name in self.table.types:
                if self.snapshot[name] is not self.plan.snapshot[name]:  # the plan's own holding stays
                    self.snapshot[name].release_held(outermost=True)
        self.snapshot = self.plan.snapshot

    def grow(self, budget: float) -> tuple:
        """(table with the leaves as cells, its :func:`cell_estimates`) for ``budget`` bytes per chunk."""
        plan, table, cells, fines = self.plan, self.table, self.cells, self.fines
        bpp = float(plan.bytes_per_particle)
        leaves = _Leaves(cells.copy(), np.zeros(cells.size, np.int64), np.zeros(cells.size, np.int64))
        per_chunk = budget / bpp
        top_side = float(np.max(table.size))
        n0 = table.ncells
        for level in range(MAX_LEVELS):
            temp = _with_leaves(table, cells, leaves, fines)
            est_l = cell_estimates(plan, temp, np.arange(n0, temp.ncells))  # the leaves' only
            count_l = sum(tc.counts[n0:] for tc in temp.types.values())
            side = top_side / 2.0 ** leaves.level
            layer = _mean_layer(plan, leaves, fines)
            split = (leaves.level == level) & (count_l > 0) & (
                (est_l * bpp > budget) | ((count_l > per_chunk / FINE_CELLS) & (side > 2.0 * layer)))
            if not split.any():
                break
            leaves = _occupied(table, cells, _children(leaves, split), fines)
        refined, estimates, self._neighbours = _assemble(plan, table, cells, leaves, fines, self.row_codes)
        self._grown = refined
        return refined, estimates

    def neighbours(self, table: CellTable):
        """:func:`density_neighbours` of ``table`` if it is the one :meth:`grow` made last, else None."""
        return self._neighbours if table is getattr(self, "_grown", None) else None

    def smallest_budget(self, budget: float) -> float:
        """The smallest budget [bytes] from ``budget`` up whose own octrees fit it (5 % steps at least)."""
        for _ in range(40):
            _, est = self.grow(budget)
            need = float(est.max(initial=0)) * float(self.plan.bytes_per_particle)
            if need <= budget:
                return budget
            budget = max(need, 1.05 * budget)
        return budget


def _mean_layer(plan, leaves: _Leaves, fines: dict) -> np.ndarray:
    """Per leaf: the density type's mean ghost layer (margin x mean support), else the linking length."""
    name = plan.density_type
    if name in fines and any(f.hsum is not None for f in fines[name].values()):
        n, _, _, _, hsum = _leaf_sums(leaves, fines[name], True)
        return plan.ghost_margin * np.where(n > 0, hsum / np.maximum(n, 1), 0.0)
    return np.full(leaves.top.size, float(plan.linking_length or 0.0))


def _assemble(plan, table: CellTable, heavy, leaves: _Leaves, fines, row_codes) -> tuple:
    """The table with the leaves as cells (ids from ``table.ncells``) and where their rows are, and its estimates."""
    n0, nl = table.ncells, leaves.top.size
    stats = _with_leaves(table, heavy, leaves, fines)
    ids = n0 + np.arange(nl)
    start, _ = leaves.code_range()
    per_top = {int(t): (start[leaves.top == t], ids[leaves.top == t]) for t in heavy}
    types = {}
    for name, tc in table.types.items():
        st = stats.types[name]
        common = {"counts": st.counts, "lo": st.lo, "hi": st.hi, "hmax": st.hmax}
        if tc.files is not None:
            split = {t: (int(tc.files[t]), int(tc.offsets[t]), row_codes[name][t], *per_top[t]) for t in per_top}
            types[name] = replace(tc, files=np.concatenate([tc.files, tc.files[leaves.top]]),
                                  offsets=np.concatenate([tc.offsets, tc.offsets[leaves.top]]), split=split,
                                  top=stats.top, **common)
        else:
            paths, present = _relabel_binned(name, tc, row_codes[name], per_top, nl)
            types[name] = replace(tc, cell_files=paths, present=present, **common)
    refined = replace(stats, types=types)
    neighbours = density_neighbours(plan, refined)
    return refined, cell_estimates(plan, refined, neighbours=neighbours), neighbours


def _grid_of_levels(leaves: _Leaves) -> np.ndarray:
    """Grid position of each leaf inside its top-level cell, at the leaf's own level."""
    q = np.zeros((leaves.top.size, 3), np.int64)
    for lv in np.unique(leaves.level):
        sel = leaves.level == lv
        q[sel] = _grid_of(leaves.prefix[sel], int(lv))
    return q


def _relabel_binned(name, tc, rows_codes, per_top, n_leaves) -> tuple:
    """A binning pass's scratch files with the rows of split cells given their leaf (new files beside the old)."""
    present = np.concatenate([tc.present, np.zeros((tc.present.shape[0], n_leaves), bool)], axis=1)
    paths = list(tc.cell_files)
    for f, (rows, codes) in rows_codes.items():
        labels = np.load(tc.cell_files[f])
        top = labels[rows].astype(np.int64)
        for t in np.unique(top):
            starts, ids = per_top[int(t)]
            m = top == t
            leaf = ids[np.searchsorted(starts, codes[m], side="right") - 1]
            labels[rows[m]] = leaf
            present[f, np.unique(leaf)] = True
        present[f, np.unique(top)] = False
        paths[f] = os.path.join(os.path.dirname(tc.cell_files[f]), f"{name}.{f}.split.npy")
        np.save(paths[f], labels)
    return tuple(paths), present
