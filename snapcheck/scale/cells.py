"""The cell table a chunk plan is cut from: SWIFT's own top-level cells, or a binning pass's regular grid.

A :class:`CellTable` is a regular grid of cells with, per particle type (:class:`TypeCells`), the
particle count of each cell, the bounding box of its particles, the largest stored kernel support
(gas) and where its rows are: SWIFT's ``/Cells`` (:func:`snapcheck.io.cells.read_cells`: each cell
one contiguous range of one member file) or, for every other file, a first pass over the files
(:func:`bin_particles`) that bins the positions on a regular grid and records the cell of every
row in a scratch file per member (uint32, 4 bytes per particle on disk).

Every read goes through the snapshot's own row reader (:meth:`snapcheck.io.ParticleSet.read_rows`),
so each chunk's rows are checked as the in-memory audit's are. Lengths are physical pc.
"""

from __future__ import annotations

import atexit
import functools
import os
import shutil
import tempfile
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from ..errors import CorruptDataError
from ..geometry import box_distance, wrap_into_box
from ..io.cells import cell_ranges, cells_of_rows, check_rows_in_cells, outside_message, rows_outside
from ..io.rows import SLICE_ROWS, Rows, iter_slices
from ..sph import density_settings, get_kernel
from ..units import to_internal

__all__ = ["CellTable", "TypeCells", "bin_particles", "cell_table", "cells_within", "clustered_rows", "ghost_cells",
           "kernel_gamma", "near_cell_pairs",
           "owned_box", "read_arrays", "remove_scratch", "ARRAY_KINDS"]

ARRAY_KINDS = {"coordinates": "length", "smoothing_lengths": "length", "kernel_support": "length", "masses": "mass",
               "birth_times": "time", "velocities": "velocity"}
"""Columns :func:`read_arrays` returns in snapcheck's internal units (pc, Msun, Myr, pc/Myr); others as stored."""


@dataclass
class TypeCells:
    """One particle type's cell table.

    ``files``/``offsets`` (SWIFT: each cell's rows are ``offsets[c]:offsets[c] + counts[c]`` of file
    ``files[c]``) or ``cell_files`` (binned: per member, the scratch .npy with each row's cell, and
    ``present``, the cells each member holds). ``lo``/``hi`` bound the particles of each cell [pc];
    ``hmax`` is the largest stored kernel support H = gamma_k h in each cell [pc] (gas only, else None).

    ``split`` (SWIFT tables with sub-cells, :mod:`snapcheck.scale.refine`): for each top-level cell
    split by position, ``(file, first row, Morton code of each of its rows, first code of each
    sub-cell, sub-cell ids)``; its own count is then 0 and its rows belong to its sub-cells, whose
    ``top`` entry is that top-level cell.
    """

    group: str
    counts: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    files: np.ndarray | None = None
    offsets: np.ndarray | None = None
    cell_files: tuple | None = None
    present: np.ndarray | None = None  # bool (nfiles, ncells) for binned tables
    hmax: np.ndarray | None = None
    checked_bounds: bool = False  # rows are checked against SWIFT's own per-cell particle bounds
    split: dict | None = None
    top: np.ndarray | None = None  # top-level cell of each cell (SWIFT tables with sub-cells)
    ids: np.ndarray | None = None  # a chunk's part of a table (snapcheck.scale.specs): the plan's id of each cell
    global_cells: int = 0  # with ids: the cells of the plan's whole table (a binning pass's row labels are its ids)

    def ranges(self, cells) -> list:
        """Row ranges [(file, start, stop)] of ``cells`` (SWIFT tables without sub-cells), merged and sorted."""
        return cell_ranges(self.counts, self.files, self.offsets, cells)

    def _wanted(self, ncells: int, cells) -> np.ndarray:
        # one entry more than the cells: a chunk's part of a table labels the sub-cells it does not
        # hold with ``ncells`` (snapcheck.scale.specs), never wanted
        wanted = np.zeros(ncells + 1, bool)
        wanted[np.asarray(cells, dtype=np.int64)] = True
        return wanted

    def _labels(self, cells) -> tuple:
        """(size, ids) of the row labels of a binning pass's scratch files for ``cells`` (the whole table's ids)."""
        cells = np.asarray(cells, dtype=np.int64)
        if self.ids is None:
            return self.counts.size, cells
        return int(self.global_cells), self.ids[cells]

    def _layout(self, cells, with_codes: bool = False) -> list:
        """(file, first row, rows or None, cells of those rows or the cell) per piece, in file order (SWIFT tables).

        A whole cell is one piece ``(file, offset, None, cell)``; the selected sub-cells of a split
        top-level cell are one piece of picked rows. ``with_codes``: each piece also carries the
        rows' fine-grid codes in their top-level cell (:mod:`snapcheck.scale.refine`; None for a
        whole cell).
        """
        cells = np.asarray(cells, dtype=np.int64)
        cells = cells[self.counts[cells] > 0]
        subs = self.top[cells] != cells if self.split else np.zeros(cells.size, bool)  # pieces of split cells
        pieces = [(int(self.files[c]), int(self.offsets[c]), None, int(c)) + ((None,) if with_codes else ())
                  for c in cells[~subs]]
        if subs.any():
            wanted = self._wanted(self.counts.size, cells[subs])
            for t in np.unique(self.top[cells[subs]]):
                f, start, codes, starts, ids = self.split[int(t)]
                mask, cell_of = _wanted_rows(starts, ids, codes, wanted)
                pieces.append((int(f), int(start), start + np.flatnonzero(mask), cell_of)
                              + ((codes[mask],) if with_codes else ()))
        pieces.sort(key=lambda p: (p[0], p[1]))
        return pieces

    def rows(self, cells) -> Rows:
        """The rows of ``cells`` in the snapshot's own order (member files in order, rows ascending)."""
        cells = np.asarray(cells, dtype=np.int64)
        if self.files is not None and not self.split:
            return Rows.from_ranges(self.ranges(cells))
        if self.files is not None:
            out, run = Rows(), []
            for f, start, picks, c in self._layout(cells):
                if picks is None:
                    if run and run[-1][0] == f and run[-1][2] == start:
                        run[-1] = (f, run[-1][1], start + int(self.counts[c]))
                    else:
                        run.append((f, start, start + int(self.counts[c])))
                    continue
                out, run = out + Rows.from_ranges(run) + clustered_rows(f, picks), []
            return out + Rows.from_ranges(run)
        wanted = self._wanted(*self._labels(cells))
        out = Rows()
        for f, path in enumerate(self.cell_files):
            if self.present[f, cells].any():
                out = out + Rows.from_picks(f, np.flatnonzero(wanted[np.load(path, mmap_mode="r")]))
        return out

    def rows_and_cells(self, cells, with_codes: bool = False) -> tuple:
        """(:meth:`rows`, :meth:`cells_of_rows`) of ``cells``, the split cells' layout worked out once for both.

        ``with_codes``: a third entry, each row's fine-grid code in its top-level cell
        (:mod:`snapcheck.scale.refine`, int32), -1 for the rows of cells that are not sub-cells.
        """
        cells = np.asarray(cells, dtype=np.int64)
        if self.files is None or not self.split:
            rows, of = self.rows(cells), self.cells_of_rows(cells)
            return (rows, of, np.full(of.size, -1, np.int32)) if with_codes else (rows, of)
        out, run, parts, code_parts = Rows(), [], [], []
        for piece in self._layout(cells, with_codes):
            f, start, picks, c = piece[:4]
            if picks is None:
                n = int(self.counts[c])
                parts.append(np.full(n, c, np.int64))
                code_parts.append(np.full(n, -1, np.int32))
                if run and run[-1][0] == f and run[-1][2] == start:
                    run[-1] = (f, run[-1][1], start + n)
                else:
                    run.append((f, start, start + n))
                continue
            parts.append(c)
            if with_codes:
                code_parts.append(piece[4].astype(np.int32))
            out, run = out + Rows.from_ranges(run) + clustered_rows(f, picks), []
        of = np.concatenate(parts) if parts else np.zeros(0, np.int64)
        if not with_codes:
            return out + Rows.from_ranges(run), of
        return out + Rows.from_ranges(run), of, (np.concatenate(code_parts) if code_parts else np.zeros(0, np.int32))

    def cells_of_rows(self, cells) -> np.ndarray:
        """The cell of each row of :meth:`rows` ``(cells)``, in the same order."""
        cells = np.asarray(cells, dtype=np.int64)
        if self.files is not None and not self.split:
            return cells_of_rows(self.counts, self.files, self.offsets, cells)
        if self.files is not None:
            parts = [np.full(int(self.counts[c]), c, np.int64) if picks is None else c
                     for _, _, picks, c in self._layout(cells)]
            return np.concatenate(parts) if parts else np.zeros(0, np.int64)
        wanted = self._wanted(*self._labels(cells))
        parts = []
        for f, path in enumerate(self.cell_files):
            if self.present[f, cells].any():
                cid = np.load(path, mmap_mode="r")
                parts.append(np.asarray(cid[wanted[cid]], dtype=np.int64))
        out = np.concatenate(parts) if parts else np.zeros(0, np.int64)
        return out if self.ids is None else np.searchsorted(self.ids, out)


def _wanted_rows(starts, ids, codes, wanted) -> tuple:
    """(mask of a split cell's rows in ``wanted`` sub-cells, the sub-cell of each of those rows).

    A row with fine-grid code v is in sub-cell ``ids[np.searchsorted(starts, v, side="right") - 1]``
    (``starts`` ascending). The same entries are found without a binary search a row: for codes
    in ascending order (rows stored in the order of the fine grid) each sub-cell's rows are the
    one run between the rows where its first code and the next one's are reached (a search per
    sub-cell); for other unsigned codes of fewer values than rows, through a table of the lookup
    of every code value (one gather a row); else by the search a row.
    tests/scale/test_read_speed_checks.py compares the three with the search a row.
    """
    n = codes.size
    if n > 1 and bool(np.all(codes[1:] >= codes[:-1])):
        # entry k of ``cell`` holds the rows of search result k - 1 (k = 0: codes below the first start)
        bounds = np.concatenate([[0], np.searchsorted(codes, starts, side="left"), [n]])
        lengths = np.diff(bounds)
        cell = ids[np.arange(-1, starts.size)]
        take = wanted[cell] & (lengths > 0)
        return np.repeat(take, lengths), np.repeat(cell[take], lengths[take])
    top = int(codes.max()) + 1 if n else 0
    if codes.dtype.kind == "u" and top <= min(n, _LOOKUP_CODES):
        cell_lut = ids[np.searchsorted(starts, np.arange(top), side="right") - 1]  # the sub-cell of each code value
        mask = wanted[cell_lut][codes]
        return mask, cell_lut[codes[mask]]
    cell_of = ids[np.searchsorted(starts, codes, side="right") - 1]
    mask = wanted[cell_of]
    return mask, cell_of[mask]


_LOOKUP_CODES = 1 << 16
"""The most code values :func:`_wanted_rows` makes a lookup table of (16-bit codes; the fine grid's are 15)."""


@dataclass
class CellTable:
    """A regular grid of cells (``dims`` per axis, side ``size`` pc from ``origin``).

    ``source``: ``"cells"`` (the snapshot's own) or ``"binned"``; ``centres`` [pc] of SWIFT's cells.
    A table with sub-cells (:mod:`snapcheck.scale.refine`) is ``levels`` times finer than its
    top-level cells: cell ``c`` is ``2**(levels - level[c])`` grid cells per axis from grid index
    ``ijk[c]``, and ``top[c]`` is the top-level cell it lies in (``ijk``, ``dims`` and ``size`` are
    those of the finest grid).
    """

    dims: np.ndarray
    origin: np.ndarray
    size: np.ndarray
    ijk: np.ndarray  # (ncells, 3) grid index of each cell id
    types: dict
    source: str
    centres: np.ndarray | None = None
    levels: int = 0
    level: np.ndarray | None = None  # refinement level of each cell (None: all 0)
    top: np.ndarray | None = None  # top-level cell of each cell (None: itself)
    # a chunk's part of a plan's table (snapcheck.scale.specs.subset_table): the plan's id of each
    # cell (sorted), the chunk's own cells and the ghost widths the part holds every cell for
    ids: np.ndarray | None = None
    owned: np.ndarray | None = None
    complete: dict | None = None
    # the temporary directory of a binning pass's row-to-cell files that :func:`bin_particles` made
    # (None: the caller's scratch, or a SWIFT table); removed by :func:`remove_scratch`, else at exit
    scratch_dir: str | None = None
    _nominal: tuple | None = field(default=None, init=False, repr=False, compare=False)
    _occupied: dict = field(default_factory=dict, init=False, repr=False, compare=False)
    # the gas smoothing lengths [pc] of every row (one array per member file) that :func:`cell_table`
    # read for the largest supports, kept for the planner's sub-cell split when asked (``keep_h``)
    stored_h: list | None = field(default=None, init=False, repr=False, compare=False)

    @property
    def ncells(self) -> int:
        """Number of cells in the plan's grid (top-level cells and sub-cells)."""
        return int(self.ijk.shape[0])

    def nominal(self) -> tuple:
        """(centres, sides) [pc] of every cell's nominal box on the grid, (ncells, 3) each (computed once)."""
        if self._nominal is None:
            level = self.level if self.level is not None else np.zeros(self.ncells, np.int64)
            side = (2 ** (self.levels - level))[:, None] * self.size[None, :]
            self._nominal = (self.origin + self.ijk * self.size + 0.5 * side, side)
        return self._nominal

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_nominal"] = None  # recomputed where needed
        state["_occupied"] = {}
        state["stored_h"] = None  # the planner's, never sent
        return state

    def occupied(self, ptype: str, box=None) -> tuple:
        """(cells holding ``ptype`` particles, k-d tree of their nominal centres, largest reach [pc]), made once.

        The reach of a cell is half its nominal side plus how far its particles lie outside it: a
        cell's particles are within that distance of its centre along every axis. A chunk's ghost
        candidates are then a ball query (Chebyshev) around its owned box instead of a scan of every
        cell, for each of the thousands of boxes a plan weighs (:func:`ghost_cells`). ``box``: the
        periodic box [pc] the tree wraps in (None: open).
        """
        key = (ptype, None if box is None else tuple(float(v) for v in np.broadcast_to(box, 3)))
        hit = self._occupied.get(key)
        if hit is None:
            tc = self.types[ptype]
            cells = np.flatnonzero(tc.counts > 0)
            centre, side = self.nominal()
            c, h = centre[cells], 0.5 * side[cells]
            drift = np.max(np.maximum(np.maximum(c - h - tc.lo[cells], tc.hi[cells] - c - h), 0.0), axis=1)
            reach = h.max(axis=1) + np.where(np.isfinite(drift), drift, 0.0)
            tree = cKDTree(c if box is None else wrap_into_box(c, box), boxsize=box) if cells.size else None
            hit = self._occupied[key] = (cells, tree, float(reach.max(initial=0.0)))
        return hit

    def local(self, cells) -> np.ndarray:
        """The ids in this table of the plan's cells ``cells`` (the same ids unless the table is a chunk's part)."""
        cells = np.asarray(cells, dtype=np.int64)
        return cells if self.ids is None else np.searchsorted(self.ids, cells)

    def covers(self, ptype: str, cells, width) -> bool:
        """Whether the ghost cells of ``ptype`` for ``cells`` and ``width`` (:func:`ghost_cells`) are all in this table.

        Always for a whole table; for a chunk's part (:mod:`snapcheck.scale.specs`) when ``cells``
        are its chunk's own and ``width`` is within the widths it was made for: per owned cell
        (``"cells"``) for per-cell widths, or one width around the owned particles' box
        (``"box"``), which holds every per-cell layer up to that width too.
        """
        if self.complete is None:
            return True
        cells = np.asarray(cells, dtype=np.int64)
        tc = self.types[ptype]
        relevant = tc.counts[cells] > 0
        w = np.broadcast_to(np.asarray(width, dtype=np.float64), cells.shape)[relevant]
        if w.size == 0 or not w.max() > 0:
            return True
        pos = np.searchsorted(self.owned, cells[relevant])
        if np.any(pos >= self.owned.size) or np.any(self.owned[np.minimum(pos, self.owned.size - 1)] != cells[relevant]):
            return False
        for kind, done in self.complete.get(ptype, ()):
            if kind == "box" and float(w.max()) <= float(done):
                return True
            if kind == "cells" and np.ndim(width) != 0 and np.all(w <= done[pos]):
                return True
        return False

    def top_of(self, cells) -> np.ndarray:
        """The top-level cell of each of ``cells``."""
        cells = np.asarray(cells, dtype=np.int64)
        return cells if self.top is None else self.top[cells]

    def check_rows(self, snap, ptype: str, cells, x_pc: np.ndarray, box_pc, row_cells=None, outside=None) -> None:
        """Refuse rows read for ``cells`` that lie outside SWIFT's own bounds of their cells (a damaged table).

        ``row_cells``: :meth:`TypeCells.cells_of_rows` of ``cells``, when the caller has it; then
        the rows are also tested run by run of one cell (``rows_outside(runs=True)``: the same test).
        A chunk's owned rows are checked row by row, as the plan's bytes-per-particle sample (a
        chunk without ghosts) was measured with: this check's temporaries are that sample's peak.
        ``outside``: a function with the answer of :func:`~snapcheck.io.cells.rows_outside`
        (``outside(table, centres, cells of the rows, x_pc, box_pc)``) that counts the rows
        outside instead, with ``row_cells`` (the ghost layers' compiled check,
        :func:`snapcheck.scale.ghosts.rows_outside_compiled`).
        """
        tc = self.types[ptype]
        if not tc.checked_bounds:
            return
        if outside is not None and row_cells is not None:
            test = outside
        else:
            test = functools.partial(rows_outside, runs=row_cells is not None)
        if self.ids is not None:  # a chunk's part: its top-level cells' bounds are SWIFT's, held here
            if len(x_pc) == 0:
                return
            of = tc.cells_of_rows(cells) if row_cells is None else row_cells
            n_out, first = test(tc, self.centres, self.top_of(of), x_pc, box_pc)
            if n_out:
                snap.check_cells(ptype)
                raise CorruptDataError(snap.files[0], outside_message(tc.group, n_out, len(x_pc), int(self.ids[first])))
            return
        table = snap.cells.types[ptype]
        if self.top is None:
            check_rows_in_cells(snap.files[0], tc.group, table, self.centres, cells, x_pc, box_pc,
                                whole_table=lambda: snap.check_cells(ptype))
            return
        if len(x_pc) == 0 or not table.bounds_are_particles:
            return
        of = self.top[tc.cells_of_rows(cells) if row_cells is None else row_cells]  # sub-cells: their top-level cell's
        n_out, first = test(table, self.centres, of, x_pc, box_pc)
        if n_out:
            snap.check_cells(ptype)
            raise CorruptDataError(snap.files[0], outside_message(tc.group, n_out, len(x_pc), first))


GAP_ROWS = 256
"""Picked rows less than this far apart are read in one span (reading the rows between costs less than
another HDF5 read call). Measured on the 3e6-gas galaxy in a box of benchmarks/bench_scale.py: an h5py
read call costs 17-80 us, a row of positions ~54 ns (445 MB/s), so a gap of a few hundred rows is where
the two meet; its 11-chunk plan's owned rows of sub-cells are then read as 1.00 times the rows (487 reads)
and its ghost cells' positions 1.00 times (2066 reads), where 2048 read 1.06 and 1.33 times (292, 887)."""


def clustered_rows(file_index: int, picks) -> Rows:
    """Sorted rows of one file read as few spans as possible: runs of rows read whole, picks within a span.

    SWIFT stores each top-level cell's particles in the order of its cell tree (``cell_split``
    sorts a cell's particles into its 8 progeny, recursively: SWIFT ``src/cell_split.c``), so the
    rows of a sub-cell are a few runs of its top-level cell's rows; each span starts and ends at
    a pick and holds no gap of :data:`GAP_ROWS` or more, and at most :data:`~snapcheck.io.rows.SLICE_ROWS`
    rows (bounded temporaries).
    """
    picks = np.asarray(picks, dtype=np.int64)
    if picks.size == 0:
        return Rows()
    cuts = np.flatnonzero(np.diff(picks) >= GAP_ROWS) + 1
    segments = []
    for group in np.split(picks, cuts):
        first = 0
        while first < group.size:
            last = int(np.searchsorted(group, group[first] + SLICE_ROWS)) - 1
            part = group[first:last + 1]
            a, b = int(part[0]), int(part[-1]) + 1
            segments.append((int(file_index), a, b, None if b - a == part.size else part))
            first = last + 1
    return Rows(tuple(segments))


def owned_box(table: CellTable, cells: np.ndarray, ptype: str):
    """(lo, hi) bounding box [pc] of the owned particles of ``ptype``, or None when there are none."""
    tc = table.types[ptype]
    cells = cells[tc.counts[cells] > 0]
    if cells.size == 0:
        return None
    return tc.lo[cells].min(axis=0), tc.hi[cells].max(axis=0)


def ghost_cells(table: CellTable, cells: np.ndarray, ptype: str, width, box=None, indexed: bool = False) -> np.ndarray:
    """Cells (not in ``cells``) holding ``ptype`` particles that may lie within ``width`` of an owned one.

    ``width`` is one length [pc] for every owned cell, or one per entry of ``cells`` (the density
    layer: each owned cell's own largest support, so that one large support in the chunk's
    outskirts does not widen the layer everywhere). With one width (a scalar), the cells within it
    of the bounding box of the owned particles; with one per cell (an array), the cells whose
    particles' box comes within some owned cell's width of that cell's particles' box
    (:func:`cells_within`). ``indexed``: take the candidates from the table's k-d tree of occupied
    cells (:meth:`CellTable.occupied`, made once and kept): for callers that ask for many cell sets
    of one table (the planner); one query costs less as a scan of every cell.
    """
    tc = table.types[ptype]
    cells = np.asarray(cells, dtype=np.int64)
    uniform = np.ndim(width) == 0
    w = np.broadcast_to(np.asarray(width, dtype=np.float64), cells.shape)
    has = tc.counts[cells] > 0
    own, w = cells[has], w[has]
    if own.size == 0 or not (w.max(initial=0.0) > 0):
        return np.zeros(0, np.int64)
    lo_o, hi_o = tc.lo[own].min(axis=0), tc.hi[own].max(axis=0)
    if indexed:
        cand = _candidates(table, ptype, lo_o, hi_o, float(w.max()), box)
    else:
        cand = np.flatnonzero(tc.counts > 0)
    cand = cand[box_distance(tc.lo[cand], tc.hi[cand], lo_o, hi_o, box) < w.max()]
    cand = np.setdiff1d(cand, cells)
    if uniform or cand.size == 0:
        return cand
    return cand[cells_within(tc.lo, tc.hi, cand, own, w, box, table)]


def _candidates(table: CellTable, ptype: str, lo, hi, width: float, box) -> np.ndarray:
    """Sorted cells holding ``ptype`` particles that may come within ``width`` of the box [lo, hi]: a superset.

    A k-d tree query around the box's centre (:meth:`CellTable.occupied`); every cell whose particles
    could be that close is among them (the exact test on the particle boxes follows in the caller).
    """
    cells, tree, reach = table.occupied(ptype, box)
    centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    radius = float(half.max()) + reach + width
    if tree is None or not np.isfinite(radius) or (box is not None and radius >= 0.5 * float(np.min(box))):
        return cells  # the query would cover the box anyway
    if box is not None:
        centre = wrap_into_box(centre[None, :], box)[0]
    found = tree.query_ball_point(centre, radius * (1.0 + 1e-12), p=np.inf, return_sorted=True)
    return cells[np.asarray(found, dtype=np.int64)]


def cells_within(lo, hi, cand, own, widths, box, table: CellTable) -> np.ndarray:
    """Mask over ``cand``: the cells whose box ``[lo, hi]`` comes within ``widths[k]`` of owned cell ``own[k]``'s.

    Exact at the level of the cells' particle boxes (minimum image in a periodic ``box``), with
    the pairs found by :func:`near_cell_pairs` (``table`` gives the cells' nominal boxes).
    """
    i, _ = near_cell_pairs(table, lo, hi, own, widths, cand, box)
    keep = np.zeros(cand.size, bool)
    keep[np.unique(i)] = True  # i indexes cand (the queries are the candidates' boxes against the owned)
    return keep


def near_cell_pairs(table: CellTable, lo, hi, a, widths, b, box=None) -> tuple:
    """(i, j): the pairs of cells ``b[i]``, ``a[j]`` whose particle boxes are closer than ``widths[j]``.

    ``lo``/``hi`` are the particle boxes of every cell (one type's), ``a`` the cells with widths
    [pc], ``b`` the cells tested against them. Candidates come from k-d trees (Chebyshev metric) of
    the cells' nominal boxes on the table's grid, one per refinement level and width octave, each
    queried with that group's largest reach, so the cost grows with the pairs that are near rather
    than with ``len(a) * len(b)``; every candidate is then tested exactly on the particle boxes.
    """
    a, b = np.asarray(a, dtype=np.int64), np.asarray(b, dtype=np.int64)
    widths = np.asarray(widths, dtype=np.float64)
    if a.size == 0 or b.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    level = table.level if table.level is not None else np.zeros(table.ncells, np.int64)
    centre, side = table.nominal()

    def reach(cells):  # half the nominal side plus how far the particles lie outside it (SWIFT's drift)
        c, h = centre[cells], 0.5 * side[cells]
        out = np.max(np.maximum(np.maximum(c - h - lo[cells], hi[cells] - c - h), 0.0), axis=1)
        return h.max(axis=1) + np.where(np.isfinite(out), out, 0.0)

    def positions(cells):
        return centre[cells] if box is None else wrap_into_box(centre[cells], box)

    reach_a, reach_b = reach(a), reach(b)
    level_a, level_b = level[a], level[b]
    octave = np.floor(np.log2(np.maximum(widths, 1e-300))).astype(np.int64)
    # the pairs kept in the smallest integers that hold the indices: at 1e8 gas (1.3e5 cells with gas,
    # ~300 candidates each) the candidates alone took 0.8 GB in one query
    itype = np.int32 if max(a.size, b.size) < 2**31 else np.int64
    # the query groups (refinement level, width octave) of ``a``, the same for every level of ``b``
    on = widths > 0
    groups = [np.flatnonzero((level_a == key[0]) & (octave == key[1]) & on)
              for key in np.unique(np.stack([level_a, octave], axis=1)[on], axis=0)]
    # a pair's nominal centres are within its width plus both reaches along every axis: a candidate
    # farther apart (the k-d tree's Chebyshev distance) cannot be near, and is dropped before the
    # exact test (a margin of 1e-9 for the rounding: every pair the exact test keeps is kept)
    reach_w = widths + reach_a
    out_i, out_j = [], []
    for lb in np.unique(level_b):
        ib = np.flatnonzero(level_b == lb)
        jb = b[ib]
        tree_b = cKDTree(positions(jb), boxsize=box)
        reach_ib = reach_b[ib]
        top_b = float(reach_ib.max())
        for sel in groups:
            r = float(widths[sel].max() + reach_a[sel].max() + top_b)
            for part in _query_blocks(tree_b, positions, a, sel, r, ib.size):
                pairs = tree_b.sparse_distance_matrix(cKDTree(positions(a[part]), boxsize=box), r, p=np.inf,
                                                      output_type="ndarray")
                i, j = pairs["i"].astype(np.int64), part[pairs["j"]]
                near = pairs["v"] <= (reach_w[j] + reach_ib[i]) * (1.0 + 1e-9)
                del pairs
                i, j = i[near], j[near]
                cb, ca = jb[i], a[j]
                ok = box_distance(np.take(lo, cb, axis=0), np.take(hi, cb, axis=0), np.take(lo, ca, axis=0),
                                  np.take(hi, ca, axis=0), box) < widths[j]
                out_i.append(ib[i[ok]].astype(itype))
                out_j.append(j[ok].astype(itype))
    if not out_i:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(out_i), np.concatenate(out_j)


_PAIR_BLOCK = 1 << 18
"""Candidate pairs per k-d tree query (bounded temporaries: ~40 bytes a candidate)."""


def _query_blocks(tree_b, positions, a, sel, r, n_b: int | None = None):
    """``sel`` in blocks whose queries give about :data:`_PAIR_BLOCK` candidate pairs each.

    The candidates per query cell are counted on a sample of the queries (the cells are in grid
    order, so a block is a region of the grid); at least 1 cell a block. ``n_b``: the cells in
    ``tree_b``; when ``sel`` times them is at most a block, every pair is one block (the sample
    would make it one too), unsampled.
    """
    if sel.size <= 256 or (n_b is not None and sel.size * n_b <= _PAIR_BLOCK):
        yield sel
        return
    sample = sel[np.linspace(0, sel.size - 1, 256).astype(np.int64)]
    per = float(np.mean(tree_b.query_ball_point(positions(a[sample]), r, p=np.inf, return_length=True)))
    step = max(1, int(_PAIR_BLOCK / max(per, 1.0)))
    for k in range(0, sel.size, step):
        yield sel[k:k + step]


def read_arrays(snap, ptype: str, keys, rows: Rows) -> dict:
    """Columns ``keys`` of ``ptype`` at ``rows`` as plain float64 arrays in internal units (:data:`ARRAY_KINDS`).

    Stored and derived columns alike (a Gadget smoothing length from its kernel support, masses
    from the mass table), each read once through the snapshot's row reader and checked.
    """
    view = snap[ptype].select_rows(rows)
    out = {}
    for key in keys:
        q = getattr(view, key)
        kind = ARRAY_KINDS.get(key)
        if kind is None:
            out[key] = np.asarray(q.d if hasattr(q, "d") else q)
            continue
        out[key] = np.asarray(to_internal(q, kind, key), dtype=np.float64)
        view.__delattr__(key)  # the converted copy is what is kept
    return out


def _swift_cells(snap, keep_h: float = 0.0) -> CellTable | None:
    cells = snap.cells
    if cells is None:
        return None
    types = {}
    for name, info in snap.metadata.particle_types.items():
        if info.count == 0 or "coordinates" not in info.fields:
            continue
        t = cells.types.get(name)
        if t is None:
            return None
        types[name] = TypeCells(group=info.group, counts=t.counts, lo=t.lo, hi=t.hi, files=t.files, offsets=t.offsets,
                                checked_bounds=t.bounds_are_particles)
    if not types:
        return None
    table = CellTable(dims=cells.dims, origin=np.zeros(3), size=cells.size, ijk=cells.ijk(), types=types,
                      source="cells", centres=cells.centres)
    _cell_hmax(snap, table, keep_h)
    return table


def _cell_hmax(snap, table: CellTable, keep_h: float = 0.0) -> None:
    """Largest stored support per cell for gas [pc], reading smoothing lengths in slices (SWIFT tables).

    ``keep_h``: when every gas row's h (8 bytes a row) fits these bytes, the h read is kept in
    ``table.stored_h`` (one array per member file, pc) for the planner's sub-cell split, which then
    does not read it again.
    """
    if "gas" not in table.types or "smoothing_lengths" not in snap.gas.field_names:
        return
    gamma = get_kernel(_kernel_name(snap)).gamma_k
    tc = table.types["gas"]
    hmax = np.zeros(table.ncells)
    counts = snap.metadata.particle_types["gas"].counts
    keep = 0 < 8 * int(np.sum(counts)) <= keep_h
    stored = [np.zeros(0) for _ in counts] if keep else None
    for f in range(len(snap.files)):
        in_f = np.flatnonzero((tc.files == f) & (tc.counts > 0))
        if in_f.size == 0:
            continue
        in_f = in_f[np.argsort(tc.offsets[in_f])]
        starts = tc.offsets[in_f]
        stops = starts + tc.counts[in_f]
        if keep:
            stored[f] = np.full(int(stops.max()), np.nan)
        for a, b in iter_slices(int(stops.max())):
            h = read_arrays(snap, "gas", ["smoothing_lengths"], Rows.from_ranges([(f, a, b)]))["smoothing_lengths"]
            if keep:
                stored[f][a:b] = h
            rows = np.arange(a, b)
            k = np.searchsorted(starts, rows, side="right") - 1
            ok = (k >= 0) & (rows < stops[np.maximum(k, 0)])
            if not ok.any():
                continue
            cell = in_f[k[ok]]
            cuts = np.concatenate([[0], np.flatnonzero(np.diff(cell)) + 1])
            np.maximum.at(hmax, cell[cuts], np.maximum.reduceat(h[ok], cuts))
    tc.hmax = hmax * gamma
    table.stored_h = stored


def _kernel_name(snap) -> str:
    return density_settings(snap)["kernel"].name


def kernel_gamma(snap) -> float:
    """gamma_k of the snapshot's kernel: the stored support H = gamma_k h."""
    return get_kernel(_kernel_name(snap)).gamma_k


def bin_particles(snap, cells_per_side: int | None = None, scratch: str | None = None) -> CellTable:
    """A cell table from a pass over the files: particles binned on a regular grid by position.

    Coordinates (and gas smoothing lengths) are read in slices of :data:`snapcheck.io.rows.SLICE_ROWS`
    rows. The cell of every row is written to ``scratch/<type>.<file>.npy`` (uint32), which the
    chunk reads use.

    Parameters
    ----------
    snap : Snapshot
    cells_per_side : int, optional
        Grid dims; default about 2000 particles per cell, between 4 and 128 per side.
    scratch : str, optional
        Directory for the row-to-cell files (default: a new temporary directory, ``TMPDIR``'s,
        removed by :func:`remove_scratch` or when the process exits). Workers of a distributed
        run must see it (a shared file system on a cluster).
    """
    kinds = {name: info for name, info in snap.metadata.particle_types.items()
             if info.count and "coordinates" in info.fields}
    total = sum(info.count for info in kinds.values())
    if cells_per_side is None:
        cells_per_side = int(np.clip(round((total / 2000) ** (1 / 3)), 4, 128))
    dims = np.full(3, int(cells_per_side), dtype=np.int64)
    box = snap.box_pc
    if box is not None:
        origin, extent = np.zeros(3), box.copy()
    else:  # open boundaries: a first pass for the bounds
        lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
        for name, info in kinds.items():
            for f, n in enumerate(info.counts):
                for a, b in iter_slices(n):
                    x = read_arrays(snap, name, ["coordinates"], Rows.from_ranges([(f, a, b)]))["coordinates"]
                    lo, hi = np.minimum(lo, x.min(axis=0)), np.maximum(hi, x.max(axis=0))
        origin = lo
        extent = np.maximum(hi - lo, 1e-27) * (1 + 1e-9)
    size = extent / dims
    ncells = int(np.prod(dims))
    made = None
    if not scratch:
        scratch = made = tempfile.mkdtemp(prefix="snapcheck-cells-")
        _MADE_SCRATCH.add(made)
    os.makedirs(scratch, exist_ok=True)
    gamma = get_kernel(_kernel_name(snap)).gamma_k
    types = {}
    for name, info in kinds.items():
        counts = np.zeros(ncells, np.int64)
        lo, hi = np.full((ncells, 3), np.inf), np.full((ncells, 3), -np.inf)
        hmax = np.zeros(ncells) if name == "gas" and "smoothing_lengths" in snap.gas.field_names else None
        present = np.zeros((len(snap.files), ncells), bool)
        paths = []
        for f, n in enumerate(info.counts):
            path = os.path.join(scratch, f"{name}.{f}.npy")
            paths.append(path)
            out = np.lib.format.open_memmap(path, mode="w+", dtype=np.uint32, shape=(n,))
            for a, b in iter_slices(n):
                keys = ["coordinates"] + (["smoothing_lengths"] if hmax is not None else [])
                d = read_arrays(snap, name, keys, Rows.from_ranges([(f, a, b)]))
                x = d["coordinates"] if box is None else np.mod(d["coordinates"], box)
                idx = np.clip(np.floor((x - origin) / size).astype(np.int64), 0, dims - 1)
                cid = (idx[:, 0] * dims[1] + idx[:, 1]) * dims[2] + idx[:, 2]
                out[a:b] = cid
                counts += np.bincount(cid, minlength=ncells)
                order = np.argsort(cid, kind="stable")
                cs = cid[order]
                cuts = np.concatenate([[0], np.flatnonzero(np.diff(cs)) + 1])
                u = cs[cuts]
                present[f, u] = True
                xs = x[order]
                lo[u] = np.minimum(lo[u], np.minimum.reduceat(xs, cuts, axis=0))
                hi[u] = np.maximum(hi[u], np.maximum.reduceat(xs, cuts, axis=0))
                if hmax is not None:
                    hmax[u] = np.maximum(hmax[u], np.maximum.reduceat(d["smoothing_lengths"][order], cuts) * gamma)
            out.flush()
            del out
        types[name] = TypeCells(group=info.group, counts=counts, lo=lo, hi=hi, cell_files=tuple(paths),
                                present=present, hmax=hmax)
    ijk = np.indices(tuple(dims)).reshape(3, -1).T.astype(np.int64)
    return CellTable(dims=dims, origin=origin, size=size, ijk=ijk, types=types, source="binned", scratch_dir=made)


_MADE_SCRATCH: set = set()
"""The temporary directories :func:`bin_particles` made in this process and not yet removed."""


def remove_scratch(table: CellTable) -> None:
    """Remove the temporary directory of ``table``'s row-to-cell files, if :func:`bin_particles` made it.

    Once nothing reads the table's cells any more (the end of a chunked audit). A directory the
    caller gave (``scratch``) is the caller's and stays. Any left are removed when the process exits.
    """
    made = table.scratch_dir
    if made is not None and made in _MADE_SCRATCH:
        shutil.rmtree(made, ignore_errors=True)
        _MADE_SCRATCH.discard(made)


@atexit.register
def _remove_made_scratch() -> None:
    for made in list(_MADE_SCRATCH):
        shutil.rmtree(made, ignore_errors=True)
    _MADE_SCRATCH.clear()


def cell_table(snap, *, cells_per_side=None, scratch=None, keep_h: float = 0.0) -> CellTable:
    """The snapshot's own cell table (SWIFT ``/Cells``, validated), else :func:`bin_particles`.

    ``keep_h`` [bytes]: a SWIFT table keeps the gas smoothing lengths it reads for the largest
    supports (``table.stored_h``, pc) when they fit these bytes (the planner's split reuses them).
    """
    table = _swift_cells(snap, keep_h)
    if table is None:
        table = bin_particles(snap, cells_per_side, scratch)
    return table
