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

import os
import tempfile
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import maximum_filter

from ..geometry import box_distance
from ..io.cells import cell_ranges, cells_of_rows, check_rows_in_cells
from ..io.rows import Rows, iter_slices
from ..sph import density_settings, get_kernel
from ..units import to_internal

__all__ = ["CellTable", "TypeCells", "bin_particles", "cell_table", "ghost_cells", "owned_box", "read_arrays",
           "ARRAY_KINDS"]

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

    def ranges(self, cells) -> list:
        """Row ranges [(file, start, stop)] of ``cells`` (SWIFT tables), merged and sorted."""
        return cell_ranges(self.counts, self.files, self.offsets, cells)

    def _wanted(self, ncells: int, cells) -> np.ndarray:
        wanted = np.zeros(ncells, bool)
        wanted[np.asarray(cells, dtype=np.int64)] = True
        return wanted

    def rows(self, cells) -> Rows:
        """The rows of ``cells`` in the snapshot's own order (member files in order, rows ascending)."""
        cells = np.asarray(cells, dtype=np.int64)
        if self.files is not None:
            return Rows.from_ranges(self.ranges(cells))
        wanted = self._wanted(self.counts.size, cells)
        out = Rows()
        for f, path in enumerate(self.cell_files):
            if self.present[f, cells].any():
                out = out + Rows.from_picks(f, np.flatnonzero(wanted[np.load(path, mmap_mode="r")]))
        return out

    def cells_of_rows(self, cells) -> np.ndarray:
        """The cell of each row of :meth:`rows` ``(cells)``, in the same order."""
        cells = np.asarray(cells, dtype=np.int64)
        if self.files is not None:
            return cells_of_rows(self.counts, self.files, self.offsets, cells)
        wanted = self._wanted(self.counts.size, cells)
        parts = []
        for f, path in enumerate(self.cell_files):
            if self.present[f, cells].any():
                cid = np.load(path, mmap_mode="r")
                parts.append(np.asarray(cid[wanted[cid]], dtype=np.int64))
        return np.concatenate(parts) if parts else np.zeros(0, np.int64)


@dataclass
class CellTable:
    """A regular grid of top-level cells (``dims`` per axis, side ``size`` pc from ``origin``).

    ``source``: ``"cells"`` (the snapshot's own) or ``"binned"``; ``centres`` [pc] of SWIFT's cells.
    """

    dims: np.ndarray
    origin: np.ndarray
    size: np.ndarray
    ijk: np.ndarray  # (ncells, 3) grid index of each cell id
    types: dict
    source: str
    centres: np.ndarray | None = None

    @property
    def ncells(self) -> int:
        """Number of top-level cells in the plan's grid."""
        return int(self.ijk.shape[0])

    def check_rows(self, snap, ptype: str, cells, x_pc: np.ndarray, box_pc) -> None:
        """Refuse rows read for ``cells`` that lie outside SWIFT's own bounds of their cells (a damaged table)."""
        tc = self.types[ptype]
        if tc.checked_bounds:
            table = snap.cells.types[ptype]
            check_rows_in_cells(snap.files[0], tc.group, table, self.centres, cells, x_pc, box_pc,
                                whole_table=lambda: snap.check_cells(ptype))


def owned_box(table: CellTable, cells: np.ndarray, ptype: str):
    """(lo, hi) bounding box [pc] of the owned particles of ``ptype``, or None when there are none."""
    tc = table.types[ptype]
    cells = cells[tc.counts[cells] > 0]
    if cells.size == 0:
        return None
    return tc.lo[cells].min(axis=0), tc.hi[cells].max(axis=0)


def ghost_cells(table: CellTable, cells: np.ndarray, ptype: str, width, box=None) -> np.ndarray:
    """Cells (not in ``cells``) holding ``ptype`` particles that may lie within ``width`` of an owned one.

    ``width`` is one length [pc] for every owned cell, or one per entry of ``cells`` (the density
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


def _swift_cells(snap) -> CellTable | None:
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
    _cell_hmax(snap, table)
    return table


def _cell_hmax(snap, table: CellTable) -> None:
    """Largest stored support per cell for gas [pc], reading smoothing lengths in slices (SWIFT tables)."""
    if "gas" not in table.types or "smoothing_lengths" not in snap.gas.field_names:
        return
    gamma = get_kernel(_kernel_name(snap)).gamma_k
    tc = table.types["gas"]
    hmax = np.zeros(table.ncells)
    for f in range(len(snap.files)):
        in_f = np.flatnonzero((tc.files == f) & (tc.counts > 0))
        if in_f.size == 0:
            continue
        in_f = in_f[np.argsort(tc.offsets[in_f])]
        starts = tc.offsets[in_f]
        stops = starts + tc.counts[in_f]
        for a, b in iter_slices(int(stops.max())):
            h = read_arrays(snap, "gas", ["smoothing_lengths"], Rows.from_ranges([(f, a, b)]))["smoothing_lengths"]
            rows = np.arange(a, b)
            k = np.searchsorted(starts, rows, side="right") - 1
            ok = (k >= 0) & (rows < stops[np.maximum(k, 0)])
            if not ok.any():
                continue
            cell = in_f[k[ok]]
            cuts = np.concatenate([[0], np.flatnonzero(np.diff(cell)) + 1])
            np.maximum.at(hmax, cell[cuts], np.maximum.reduceat(h[ok], cuts))
    tc.hmax = hmax * gamma


def _kernel_name(snap) -> str:
    return density_settings(snap)["kernel"].name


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
        Directory for the row-to-cell files (default: a new temporary directory). Workers of a
        distributed run must see it (a shared file system on a cluster).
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
    scratch = scratch or tempfile.mkdtemp(prefix="snapcheck-cells-")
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
    return CellTable(dims=dims, origin=origin, size=size, ijk=ijk, types=types, source="binned")


def cell_table(snap, *, cells_per_side=None, scratch=None) -> CellTable:
    """The snapshot's own cell table (SWIFT ``/Cells``, validated), else :func:`bin_particles`."""
    table = _swift_cells(snap)
    if table is None:
        table = bin_particles(snap, cells_per_side, scratch)
    return table
