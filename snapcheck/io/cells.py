"""SWIFT's top-level cell table (``/Cells``) and a virtual file's members: read once, checked against the datasets.

SWIFT writes, per top-level cell and particle type, the particle count, the member file and the
offset of the cell's first particle in it, and the bounding box of the cell's particles
(``/Cells/Counts``, ``Files``, ``OffsetsInFile``, ``MinPositions``, ``MaxPositions``; SWIFT
``src/serial_io.c`` / ``src/distributed_io.c``, ``io_write_cell_offsets``). The particles of each
member file are stored sorted by cell, so a cell's rows are one contiguous range of one member.
:func:`read_cells` reads the table once per snapshot, in physical pc, and refuses (one line naming
the dataset) a table that does not describe the datasets: negative or non-integer counts, counts that do not add
up to the header's, files or offsets outside the members, ranges that overlap or leave rows of a
member uncovered, non-finite or inverted bounds. Whether each cell's rows really lie inside its
bounds is checked when the rows are read (:func:`check_rows_in_cells`), at no extra I/O.

A SWIFT virtual file (``snap_0003.hdf5`` beside ``snap_0003.0.hdf5``, ``snap_0003.1.hdf5``) maps
each dataset onto the members in order; :func:`virtual_members` lists them, and snapcheck reads the
members themselves (faster than virtual-dataset reads, and the cell table's offsets are theirs).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import h5py
import numpy as np

from ..errors import CorruptDataError
from ..geometry import offsets
from ._hdf5 import open_file, read_attrs

__all__ = ["CellTypeTable", "SwiftCells", "cell_ranges", "cells_of_rows", "read_cells", "virtual_members", "check_rows_in_cells", "rows_outside",
           "outside_message"]


@dataclass(frozen=True)
class CellTypeTable:
    """One particle type's columns of ``/Cells``: per cell, its rows and the bounds of its particles.

    Attributes
    ----------
    counts, files, offsets : numpy.ndarray of int64, shape (ncells,)
        The cell's rows are ``offsets[c]:offsets[c] + counts[c]`` of snapshot file ``files[c]``.
    lo, hi : numpy.ndarray, shape (ncells, 3), physical pc
        Bounding box of the cell's particles (the nominal cell where SWIFT wrote no bounds).
    bounds_are_particles : bool
        Whether ``lo``/``hi`` are SWIFT's particle bounds (MinPositions/MaxPositions), which rows
        are checked against.
    """

    counts: np.ndarray
    files: np.ndarray
    offsets: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    bounds_are_particles: bool = True

    def ranges(self, cells) -> list:
        """Row ranges ``[(file, start, stop)]`` of ``cells``, in file order, adjacent ranges merged."""
        return cell_ranges(self.counts, self.files, self.offsets, cells)

    def cells_of_rows(self, cells) -> np.ndarray:
        """The cell of each row of :meth:`ranges` ``(cells)``, in the same order."""
        return cells_of_rows(self.counts, self.files, self.offsets, cells)


def cell_ranges(counts, files, offsets, cells) -> list:
    """Row ranges ``[(file, start, stop)]`` of ``cells`` of a cell table, in file order, adjacent ranges merged."""
    cells = np.asarray(cells, dtype=np.int64)
    cells = cells[counts[cells] > 0]
    if cells.size == 0:
        return []
    f, o, n = files[cells], offsets[cells], counts[cells]
    order = np.lexsort((o, f))
    out = []
    for fi, oi, ni in zip(f[order], o[order], n[order], strict=True):
        if out and out[-1][0] == fi and out[-1][2] == oi:
            out[-1] = (int(fi), out[-1][1], int(oi + ni))
        else:
            out.append((int(fi), int(oi), int(oi + ni)))
    return out


def cells_of_rows(counts, files, offsets, cells) -> np.ndarray:
    """The cell of each row of :func:`cell_ranges` ``(cells)``, in the same order."""
    cells = np.asarray(cells, dtype=np.int64)
    cells = cells[counts[cells] > 0]
    order = np.lexsort((offsets[cells], files[cells]))
    return np.repeat(cells[order], counts[cells[order]])


@dataclass(frozen=True)
class SwiftCells:
    """SWIFT's top-level cell grid: ``dims`` cells per axis of side ``size`` [pc], centres [pc], one table per type."""

    dims: np.ndarray
    size: np.ndarray
    centres: np.ndarray
    types: dict

    @property
    def ncells(self) -> int:
        """Number of top-level cells."""
        return int(self.centres.shape[0])

    def ijk(self) -> np.ndarray:
        """(ncells, 3) grid index of each cell, from its centre."""
        return np.clip(np.floor(self.centres / self.size).astype(np.int64), 0, self.dims - 1)


def virtual_members(path) -> list:
    """The member files a SWIFT virtual file's datasets map to, in the order of its rows (absolute paths).

    Empty for a file without virtual datasets. Member names are resolved next to the virtual file,
    as HDF5 does.
    """
    path = os.fspath(path)
    base = os.path.dirname(os.path.abspath(path))
    with h5py.File(path, "r") as fh:
        n_files = fh["Header"].attrs.get("NumFilesPerSnapshot") if "Header" in fh else None
        for gname in sorted(g for g in fh if g.startswith("PartType")):
            for ds in fh[gname].values():
                if isinstance(ds, h5py.Dataset) and ds.is_virtual:
                    maps = sorted(ds.virtual_sources(), key=lambda m: m.vspace.get_select_bounds()[0][0])
                    names = [m.file_name for m in maps if m.file_name != "."]
                    found = list(dict.fromkeys(n if os.path.isabs(n) else os.path.join(base, n) for n in names))
                    return _with_empty_members(path, found, n_files)
    return []


def _with_empty_members(path: str, found: list, n_files) -> list:
    """Every member of the run, also those without particles (a virtual dataset maps none of their rows).

    SWIFT writes ``<base>.<rank>.hdf5`` for each rank beside the virtual ``<base>.hdf5`` and records
    their number in ``Header/NumFilesPerSnapshot``; ``/Cells/Files`` counts in that numbering.
    """
    try:
        n = int(np.asarray(n_files).reshape(-1)[0])
    except (TypeError, ValueError, IndexError):
        return found
    stem = os.path.abspath(path)[:-5] if path.endswith(".hdf5") else None
    if stem is None or n <= len(found):
        return found
    every = [f"{stem}.{rank}.hdf5" for rank in range(n)]
    return every if set(found) <= set(every) else found


def _integers(path: str, where: str, values) -> np.ndarray:
    arr = np.asarray(values)
    if arr.dtype.kind not in "iu":
        if arr.dtype.kind != "f" or not np.all(np.isfinite(arr) & (arr == np.round(arr))):
            raise CorruptDataError(path, f"{where}: not whole numbers")
    arr = arr.astype(np.int64).reshape(-1)
    if arr.size and arr.min() < 0:
        raise CorruptDataError(path, f"{where}: negative values (first at cell {int(np.flatnonzero(arr < 0)[0])})")
    return arr


def _check_tiling(path: str, group: str, counts, files, offsets, member_counts) -> None:
    """Each member's rows are covered by its cells' ranges exactly once."""
    nfiles = len(member_counts)
    if files.size and files.max() >= nfiles:
        raise CorruptDataError(path, f"/Cells/Files/{group}: file index {int(files.max())}, the snapshot has "
                               f"{nfiles} member file(s)")
    has = counts > 0
    end = offsets + counts
    for f in range(nfiles):
        sel = np.flatnonzero(has & (files == f))
        n_file = int(member_counts[f])
        if int(counts[sel].sum()) != n_file:
            raise CorruptDataError(path, f"/Cells/Counts/{group}: {int(counts[sel].sum())} particles in the cells of "
                                   f"member {f}, its header counts {n_file}")
        if sel.size == 0:
            continue
        order = sel[np.argsort(offsets[sel], kind="stable")]
        starts, stops = offsets[order], end[order]
        if starts[0] != 0 or stops[-1] != n_file or np.any(starts[1:] != stops[:-1]):
            bad = int(order[0] if starts[0] != 0 else order[1:][starts[1:] != stops[:-1]][0]
                      if np.any(starts[1:] != stops[:-1]) else order[-1])
            raise CorruptDataError(path, f"/Cells/OffsetsInFile/{group}: the cells' row ranges of member {f} overlap "
                                   f"or leave rows out (first at cell {bad})")


def read_cells(metadata) -> SwiftCells | None:
    """SWIFT's ``/Cells`` of a snapshot in physical pc, validated against its datasets; None when it has none.

    Parameters
    ----------
    metadata : SnapshotMetadata
        The snapshot's (its ``files`` are the member files the offsets refer to).

    Raises
    ------
    CorruptDataError
        One line naming the ``/Cells`` dataset that does not describe the snapshot's particles.
    """
    if metadata.code != "SWIFT":
        return None
    path = metadata.files[0]
    with open_file(path) as fh:
        cells = fh.get("Cells")
        if cells is None or "Counts" not in cells or "Meta-data" not in cells or "OffsetsInFile" not in cells:
            return None
        meta = read_attrs(cells["Meta-data"])
        try:
            dims = np.asarray(meta["dimension"], dtype=np.int64).reshape(3)
            size_code = np.broadcast_to(np.asarray(meta["size"], dtype=np.float64), (3,)).copy()
            centres = np.asarray(cells["Centres"][:], dtype=np.float64).reshape(-1, 3)
        except (KeyError, ValueError, TypeError):
            raise CorruptDataError(path, "/Cells/Meta-data: dimension, size or Centres missing or malformed") from None
        ncells = centres.shape[0]
        if np.any(dims < 1) or int(np.prod(dims)) != ncells or not np.all(np.isfinite(size_code) & (size_code > 0)):
            raise CorruptDataError(path, f"/Cells/Meta-data: dimension {dims.tolist()} and size {size_code.tolist()} "
                                   f"do not describe the {ncells} cell centres")
        types, factor = {}, None
        for name, info in metadata.particle_types.items():
            if info.count == 0 or "coordinates" not in info.fields:
                continue
            group = info.group
            if group not in cells["Counts"] or group not in cells["OffsetsInFile"]:
                return None
            factor = info.fields["coordinates"].factor * 1000.0  # stored -> physical pc
            counts = _integers(path, f"/Cells/Counts/{group}", cells["Counts"][group][:])
            offsets = _integers(path, f"/Cells/OffsetsInFile/{group}", cells["OffsetsInFile"][group][:])
            files = (_integers(path, f"/Cells/Files/{group}", cells["Files"][group][:]) if "Files" in cells
                     and group in cells["Files"] else np.zeros(ncells, np.int64))
            if not counts.size == offsets.size == files.size == ncells:
                raise CorruptDataError(path, f"/Cells/Counts/{group}: {counts.size} cells, /Cells/Centres has {ncells}")
            _check_tiling(path, group, counts, files, offsets, info.counts)
            bounded = "MinPositions" in cells and group in cells["MinPositions"] and "MaxPositions" in cells
            if bounded:
                lo = np.asarray(cells["MinPositions"][group][:], dtype=np.float64).reshape(-1, 3) * factor
                hi = np.asarray(cells["MaxPositions"][group][:], dtype=np.float64).reshape(-1, 3) * factor
                filled = counts > 0
                if lo.shape != (ncells, 3) or hi.shape != (ncells, 3) or not (
                        np.all(np.isfinite(lo[filled]) & np.isfinite(hi[filled])) and np.all(lo[filled] <= hi[filled])):
                    raise CorruptDataError(path, f"/Cells/MinPositions/{group}, MaxPositions: not finite bounds with "
                                           "min <= max for every cell with particles")
            else:
                lo = (centres - size_code / 2) * factor
                hi = (centres + size_code / 2) * factor
            types[name] = CellTypeTable(counts=counts, files=files, offsets=offsets, lo=lo, hi=hi,
                                        bounds_are_particles=bounded)
    if factor is None:
        return None
    return SwiftCells(dims=dims, size=size_code * factor, centres=centres * factor, types=types)


def rows_outside(table: CellTypeTable, centres: np.ndarray, of: np.ndarray, x_pc: np.ndarray, box_pc=None, *,
                 runs: bool = False) -> tuple:
    """(how many rows lie outside their cell's particle bounds, the cell of the first), for rows of cells ``of``.

    SWIFT's bounds of a cell across a periodic boundary extend beyond the box (a particle stored
    at y = L - 28 pc in a cell at the y = 0 face is bounded at y = -28 pc), so each row is taken in
    the minimum image nearest its cell's centre (``centres``, pc) first. ``runs``: test each run
    of rows of one cell against that cell's bounds at once (the same test and answer, fewer and
    smaller temporaries than a cell's bounds gathered per row; for rows stored cell by cell).
    """
    n_out, first = 0, None
    blocks = [(a, min(a + _CHECK_ROWS, len(x_pc)), None) for a in range(0, len(x_pc), _CHECK_ROWS)]
    if runs and len(of):
        of = np.asarray(of)
        edges = np.concatenate([[0], np.flatnonzero(of[1:] != of[:-1]) + 1, [len(of)]]).tolist()
        blocks = [(a, min(a + _CHECK_ROWS, b), int(of[e])) for e, b in zip(edges[:-1], edges[1:], strict=True)
                  for a in range(e, b, _CHECK_ROWS)]
    for a, b, one in blocks:  # bounded temporaries
        cell = of[a:b] if one is None else one  # a run: its cell's bounds, broadcast
        # each row's cell's centre and bounds (np.take: the arrays of fancy indexing, made in half the time)
        c = centres[cell] if one is not None else np.take(centres, cell, axis=0)
        x = c + offsets(x_pc[a:b], c, box_pc)
        lo, hi = (table.lo[cell], table.hi[cell]) if one is not None else (np.take(table.lo, cell, axis=0),
                                                                           np.take(table.hi, cell, axis=0))
        # a relative margin for the bounds' float storage and the unit conversion
        tol = 1e-6 * (np.abs(lo) + np.abs(hi) + (hi - lo)) + 1e-9
        outside = np.any((x < lo - tol) | (x > hi + tol), axis=1)
        if outside.any():
            n_out += int(outside.sum())
            if first is None:
                first = int(cell) if one is not None else int(cell[np.flatnonzero(outside)[0]])
    return n_out, first


def outside_message(group: str, n_out: int, n: int, first: int) -> str:
    """The one line of a cell table whose rows lie outside their cells (naming ``/Cells/OffsetsInFile``)."""
    return (f"/Cells/OffsetsInFile/{group}: {n_out} of {n} particles lie outside their cells' bounds (first: cell "
            f"{first}); the cell table does not match the particles")


def check_rows_in_cells(path: str, group: str, table: CellTypeTable, centres: np.ndarray, cells, x_pc: np.ndarray,
                        box_pc=None, whole_table=None) -> None:
    """Rows read for ``cells`` (in :meth:`CellTypeTable.ranges` order) lie inside their cells' particle bounds.

    ``whole_table``: called when some rows do not, to check every row of the type and raise with
    the whole table's count (so the message does not depend on which rows a path read).

    Raises
    ------
    CorruptDataError
        Naming ``/Cells/OffsetsInFile``: the table assigns rows to the wrong cells (the bounds
        are SWIFT's own, so a row outside its cell's box was not written for that cell).
    """
    if not table.bounds_are_particles or len(x_pc) == 0:
        return
    n_out, first = rows_outside(table, centres, table.cells_of_rows(cells), x_pc, box_pc)
    if n_out:
        if whole_table is not None:
            whole_table()
        raise CorruptDataError(path, outside_message(group, n_out, len(x_pc), first))


_CHECK_ROWS = 1 << 20
