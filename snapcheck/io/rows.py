"""The one reader of particle rows: every read of a stored column, whole or in part, goes through here.

:class:`RowReader` reads one particle type's dataset over a :class:`Rows` selection of the
snapshot's files (every row, contiguous ranges such as SWIFT's cells, or sorted row indices such
as a binning pass's cell), scales it to physical units in place, and checks the values it read
with the rules of :mod:`snapcheck.io.checks`: the in-memory audit, a region view, a chunk of a
chunked audit and a Dask worker all refuse the same files with the same message. A check that
fails on part of a member file's rows is repeated over the whole dataset of that member (read in
slices), so the message (how many particles of the member, the first bad row) does not depend on
which rows a path happened to read.

Messages name the member file, the dataset and the rows:
``snap_0003.1.hdf5: /PartType0/Densities holds zero, negative, NaN or infinite values for 3 of
8343 particles (first at row 17)``.

Examples
--------
>>> rows = Rows.from_ranges([(0, 10, 20), (1, 0, 5)]) + Rows.from_picks(1, [7, 9])
>>> len(rows), rows.file_rows()[[0, -1]].tolist()
(17, [[0, 10], [1, 9]])
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import CorruptDataError, FieldNotFoundError
from . import checks
from ._hdf5 import open_file
from .metadata import FieldSpec, ParticleTypeInfo

__all__ = ["Rows", "RowReader", "SLICE_ROWS", "check_files", "iter_slices"]

SLICE_ROWS = 1 << 20
"""Rows per h5py read when a file is scanned or picked from (bounded temporary memory)."""


def iter_slices(n: int, step: int = SLICE_ROWS):
    """(start, stop) pairs covering range(n) in steps of ``step`` rows."""
    for a in range(0, n, step):
        yield a, min(n, a + step)


@dataclass(frozen=True)
class Rows:
    """Rows of one particle type's files, in read order.

    ``segments``: ``(file_index, start, stop, picks)`` each; ``picks`` None reads rows
    ``start:stop`` whole, else a sorted int64 array of rows in ``[start, stop)`` to keep.
    Build with :meth:`every`, :meth:`from_ranges` or :meth:`from_picks`.
    """

    segments: tuple = ()

    @classmethod
    def every(cls, counts) -> Rows:
        """Every row of every file (``counts``: rows per file)."""
        return cls(tuple((i, 0, int(n), None) for i, n in enumerate(counts) if n > 0))

    @classmethod
    def from_ranges(cls, ranges) -> Rows:
        """Contiguous ranges ``[(file_index, start, stop), ...]``."""
        return cls(tuple((int(f), int(a), int(b), None) for f, a, b in ranges if b > a))

    @classmethod
    def from_picks(cls, file_index: int, rows) -> Rows:
        """Sorted row indices of one file, read in spans of at most :data:`SLICE_ROWS` rows."""
        rows = np.asarray(rows, dtype=np.int64)
        if rows.size == 0:
            return cls()
        segments = []
        lo, hi = int(rows[0]), int(rows[-1]) + 1
        for a, b in iter_slices(hi - lo):
            i0, i1 = np.searchsorted(rows, [a + lo, b + lo])
            if i1 > i0:
                sel = rows[i0:i1]
                segments.append((int(file_index), int(sel[0]), int(sel[-1]) + 1, sel))
        return cls(tuple(segments))

    def __add__(self, other: Rows) -> Rows:
        return Rows(self.segments + other.segments)

    def __len__(self) -> int:
        return int(sum(b - a if p is None else p.size for _, a, b, p in self.segments))

    def file_rows(self) -> np.ndarray:
        """(file index, row) of every selected row, in read order, shape (n, 2)."""
        parts = []
        for f, a, b, p in self.segments:
            rows = np.arange(a, b, dtype=np.int64) if p is None else p
            parts.append(np.stack([np.full(rows.size, f, np.int64), rows], axis=1))
        return np.concatenate(parts) if parts else np.zeros((0, 2), np.int64)


class RowReader:
    """Reads (rows of) one particle type's stored datasets, scaled to physical units and checked.

    Parameters
    ----------
    files : sequence of str
        The snapshot's files (members of a multi-file set in order).
    ptype : ParticleTypeInfo
        The type's group, rows per file and fields.
    """

    def __init__(self, files, ptype: ParticleTypeInfo):
        self.files = tuple(files)
        self.ptype = ptype
        self.counts = ptype.counts

    def where(self, spec: FieldSpec) -> str:
        """The dataset path of ``spec`` (``/PartType0/Densities``)."""
        return f"/{self.ptype.group}/{spec.dataset}"

    def read(self, spec: FieldSpec, rows: Rows | None = None, *, check: bool = True) -> np.ndarray:
        """Column ``spec`` over ``rows`` (None: every row), float64 in ``spec.unit`` for floats.

        Raises
        ------
        FieldNotFoundError
            A file lacks the dataset.
        CorruptDataError
            A dataset whose row count is not the header's, a read that fails (truncated file), or
            values the checks refuse (with ``check``).
        """
        rows = Rows.every(self.counts) if rows is None else rows
        total = len(rows)
        dtype = np.float64 if spec.is_float else None
        out = None
        offset = 0
        by_file: dict[int, list] = {}
        for seg in rows.segments:
            by_file.setdefault(seg[0], []).append(seg)
        for i in sorted(by_file):
            path = self.files[i]
            with open_file(path) as fh:
                ds = self._dataset(fh, path, i, spec)
                if out is None:
                    out = np.empty((total,) + ds.shape[1:], dtype=dtype or ds.dtype)
                start_of_file = offset
                for _, a, b, picks in by_file[i]:
                    offset = self._read_segment(ds, path, spec, out, offset, a, b, picks, total)
            part = out[start_of_file:offset]
            if spec.column is not None:
                part = part[:, spec.column]
            if spec.is_float and spec.factor != 1.0 and spec.column is None:
                part *= spec.factor  # in place, in the output
            if check:
                scaled = part * spec.factor if spec.is_float and spec.column is not None else part
                self._check(path, i, spec, scaled, whole=len(part) == self.counts[i])
        if out is None:
            out = np.empty((0,) + spec.shape, dtype=dtype or np.float64)
        if spec.column is not None:
            out = np.ascontiguousarray(out[:, spec.column])
            if spec.is_float and spec.factor != 1.0:
                out *= spec.factor
        return out

    def _dataset(self, fh, path: str, i: int, spec: FieldSpec):
        group = fh.get(self.ptype.group)
        ds = None if group is None else group.get(spec.dataset)
        if ds is None:
            raise FieldNotFoundError(path, f"/{self.ptype.group}", spec.dataset)
        if ds.shape[0] != self.counts[i]:
            raise CorruptDataError(path, f"{self.where(spec)} has {ds.shape[0]} rows but the header counts "
                                   f"{self.counts[i]} particles")
        return ds

    def _read_segment(self, ds, path, spec, out, offset, a, b, picks, total) -> int:
        try:
            if picks is None:
                n = b - a
                if a == 0 and b == ds.shape[0] and n == total:
                    ds.read_direct(out)
                elif n > 0:
                    ds.read_direct(out, source_sel=np.s_[a:b], dest_sel=np.s_[offset:offset + n])
                return offset + n
            block = ds[a:b]
        except (OSError, RuntimeError) as exc:
            raise CorruptDataError(path, f"cannot read {self.where(spec)} rows {a}:{b} "
                                   f"({' '.join(str(exc).split())[:120]}); the file may be truncated") from None
        out[offset:offset + picks.size] = block[picks - a]
        return offset + picks.size

    def _check(self, path: str, i: int, spec: FieldSpec, data: np.ndarray, *, whole: bool) -> None:
        where = self.where(spec)
        if whole:
            checks.check_column(path, where, spec.name, data, spec.unit)
            return
        if checks.column_problem(spec.name, data, spec.unit) is not None or (
                spec.name == "coordinates" and checks.collapsed_positions(data, spec.unit)):
            self._check_whole_file(path, i, spec)  # raises, with the member's own count and first row

    def _check_whole_file(self, path: str, i: int, spec: FieldSpec) -> None:
        """Check every row of file ``i``'s dataset in slices; raise as a read of the whole dataset would."""
        where, n = self.where(spec), int(self.counts[i])
        n_bad, first, what, lo, hi = 0, None, None, np.inf, -np.inf
        for a, b in iter_slices(n):
            part = self.read(spec, Rows.from_ranges([(i, a, b)]), check=False)
            if spec.name == "coordinates" and part.size:
                lo, hi = min(lo, float(np.min(part))), max(hi, float(np.max(part)))
            problem = checks.column_problem(spec.name, part, spec.unit)
            if problem is None:
                continue
            what_here, bad = problem
            if bad is None:
                raise CorruptDataError(path, checks.column_message(where, what_here, 0, n, None))
            rows = np.flatnonzero(bad)
            if first is None:
                first, what = a + int(rows[0]), what_here
            n_bad += int(rows.size)
        if first is not None:
            raise CorruptDataError(path, checks.column_message(where, what, n_bad, n, first))
        if spec.name == "coordinates" and checks.collapsed_positions(np.array([lo, hi] * (n > 1)), spec.unit):
            raise CorruptDataError(path, f"{where}: all {n} positions within {checks.BOX_RANGE_PC[0]:.0e} pc of "
                                   "the origin (the length unit is damaged)")


def check_files(metadata) -> None:
    """Open every file of a snapshot read-only and check each dataset's row count against its header.

    What a chunked audit does before any chunk, so that a missing member, a file that is not HDF5
    or a truncated dataset is one line naming it before any work (the in-memory reader finds the
    same when it reads the column).

    Raises
    ------
    MissingFileError, UnsupportedFormatError, CorruptDataError, FieldNotFoundError
    """
    for i, path in enumerate(metadata.files):
        with open_file(path) as fh:
            for ptype in metadata.particle_types.values():
                if not ptype.counts[i]:
                    continue
                reader = RowReader(metadata.files, ptype)
                for spec in ptype.fields.values():
                    reader._dataset(fh, path, i, spec)
