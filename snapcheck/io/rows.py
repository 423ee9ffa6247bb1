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

import atexit
import os
import tempfile
import time
from collections import OrderedDict
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from ..errors import CorruptDataError, FieldNotFoundError, InvalidParameterError
from . import checks
from ._hdf5 import open_file
from .metadata import FieldSpec, ParticleTypeInfo

try:  # POSIX
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None
    import msvcrt

__all__ = ["Rows", "RowReader", "HeldReader", "SLICE_ROWS", "SELECT_GAP_ROWS", "check_files", "iter_slices", "FILES", "READS", "READERS",
           "close_files", "limit_readers", "read_stats", "reset_read_stats"]

SLICE_ROWS = 1 << 20
"""Rows per h5py read when a file is scanned or picked from (bounded temporary memory)."""

SELECT_GAP_ROWS = 4096
""":meth:`Rows.select` reads across a gap of fewer unselected rows than this (one h5py read instead
of two; the gap's bytes are read and dropped), and skips longer gaps."""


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

    def select(self, mask, gap: int = SELECT_GAP_ROWS) -> Rows:
        """The rows where ``mask`` (bool, one per row in read order) is true, in the same order.

        Runs of selected rows closer than ``gap`` rows are read as one span (picked from), farther
        ones apart, so a sparse selection reads about its own rows' bytes, not the span around them.

        >>> rows = Rows.from_ranges([(0, 0, 10_000)]).select(np.arange(10_000) % 5000 < 3)
        >>> len(rows), [(a, b) for _, a, b, _ in rows.segments]
        (6, [(0, 3), (5000, 5003)])
        """
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (len(self),):
            raise ValueError(f"a mask of {mask.size} for {len(self)} rows")
        segments, offset = [], 0
        for f, a, b, picks in self.segments:
            n = b - a if picks is None else picks.size
            sub = mask[offset:offset + n]
            offset += n
            if not sub.any():
                continue
            if picks is None and sub.all():
                segments.append((f, a, b, None))
                continue
            rows = (np.arange(a, b, dtype=np.int64) if picks is None else picks)[sub]
            cuts = np.flatnonzero(np.diff(rows) > gap) + 1
            for run in np.split(rows, cuts):
                r0, r1 = int(run[0]), int(run[-1]) + 1
                segments.append((f, r0, r1, None if run.size == r1 - r0 else run))
        return Rows(tuple(segments))

    def __len__(self) -> int:
        return int(sum(b - a if p is None else p.size for _, a, b, p in self.segments))

    def file_rows(self) -> np.ndarray:
        """(file index, row) of every selected row, in read order, shape (n, 2)."""
        parts = []
        for f, a, b, p in self.segments:
            rows = np.arange(a, b, dtype=np.int64) if p is None else p
            parts.append(np.stack([np.full(rows.size, f, np.int64), rows], axis=1))
        return np.concatenate(parts) if parts else np.zeros((0, 2), np.int64)


class OpenFiles:
    """Open read-only HDF5 files of this process, reused by every read (least recently used closed beyond ``capacity``).

    A file is opened once per process and kept open for the reads that follow (a chunked audit
    reads each member file many times: every column of every chunk). A file is known by its path,
    inode, size and modification time, so a file replaced or rewritten since it was opened is
    opened again. :func:`close_files` closes every one (the chunked runner calls it at the end of
    an audit, on the driver and on every Dask worker); so does the interpreter's exit. ``opens``
    counts the opens per path since :func:`reset_read_stats`.
    """

    capacity = 16

    def __init__(self):
        self._files: OrderedDict = OrderedDict()
        self._pid = os.getpid()
        self.opens: dict = {}

    @contextmanager
    def handle(self, path):
        """An open read-only h5py.File for ``path`` (the snapshot errors of :func:`open_file` if it cannot be)."""
        path = os.fspath(path)
        if self._pid != os.getpid():  # a forked child: its parent's handles are not its own
            self._files, self._pid = OrderedDict(), os.getpid()
        try:
            st = os.stat(path)
            key = (path, st.st_ino, st.st_size, st.st_mtime_ns)
        except OSError:
            key = None
        entry = self._files.get(path)
        if entry is not None and entry[0] != key:
            self._close(path)
            entry = None
        if entry is None:
            context = open_file(path)
            fh = context.__enter__()  # raises the snapshot error; kept open until closed here
            entry = (key, context, fh)
            self._files[path] = entry
            self.opens[path] = self.opens.get(path, 0) + 1
            while len(self._files) > self.capacity:
                self._close(next(iter(self._files)))
        self._files.move_to_end(path)
        yield entry[2]

    def _close(self, path) -> None:
        _, context, _ = self._files.pop(path)
        context.__exit__(None, None, None)

    def close(self) -> None:
        """Close every file this process holds open."""
        if self._pid != os.getpid():
            self._files, self._pid = OrderedDict(), os.getpid()
        while self._files:
            self._close(next(iter(self._files)))


class ReadCounts:
    """Bytes this process read through :class:`RowReader`, per member file and dataset, and the datasets' sizes.

    ``needed``: the size of every dataset read at least once (each needed column's bytes);
    ``read``: the bytes the reads asked HDF5 for (a picked row set reads the span of rows around its
    picks). Their ratio is how many times the audit read each needed byte.
    """

    def __init__(self):
        self.read: dict = {}
        self.needed: dict = {}

    def add(self, path: str, ds, nbytes: int) -> None:
        key = (path, ds.name)
        if key not in self.needed:
            self.needed[key] = int(ds.size * ds.dtype.itemsize)
        self.read[key] = self.read.get(key, 0) + int(nbytes)


class ReaderSlots:
    """At most ``n`` snapcheck processes of this machine read snapshot files at once (``--max-readers``).

    A reader holds one of ``n`` lock files (``snapcheck-readers/slot-<i>.lock`` in the system's
    temporary directory, ``fcntl.flock`` or ``msvcrt.locking``) while it reads a column; the
    operating system releases it if the process dies. Reads nested in a read (a check re-reading a
    whole member) use the slot already held. ``n = None``: no limit.
    """

    directory = os.path.join(tempfile.gettempdir(), "snapcheck-readers")
    poll_s = 0.01

    def __init__(self):
        self.n, self._held, self._depth = None, None, 0

    def configure(self, n) -> None:
        """Allow at most ``n`` concurrent readers (None: any number)."""
        if n is not None and (isinstance(n, bool) or int(n) != n or n < 1):
            raise InvalidParameterError("max_readers", n, "must be a positive integer")
        self.n = None if n is None else int(n)

    @contextmanager
    def slot(self):
        """Hold a reader slot for the duration of the block (waits for one; none without a limit)."""
        if self.n is None or self._depth:
            self._depth += 1
            try:
                yield
            finally:
                self._depth -= 1
            return
        os.makedirs(self.directory, exist_ok=True)
        fd = self._acquire()
        self._depth += 1
        try:
            yield
        finally:
            self._depth -= 1
            _unlock(fd)
            os.close(fd)

    def _acquire(self) -> int:
        start = os.getpid() % self.n
        while True:
            for k in range(self.n):
                path = os.path.join(self.directory, f"slot-{(start + k) % self.n}.lock")
                fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
                if _try_lock(fd):
                    return fd
                os.close(fd)
            time.sleep(self.poll_s)


def _try_lock(fd: int) -> bool:
    try:
        if fcntl is not None:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        else:  # pragma: no cover - Windows
            msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
        return True
    except OSError:
        return False


def _unlock(fd: int) -> None:
    if fcntl is not None:
        fcntl.flock(fd, fcntl.LOCK_UN)
    else:  # pragma: no cover - Windows
        msvcrt.locking(fd, msvcrt.LK_UNLCK, 1)


FILES = OpenFiles()
"""This process's open snapshot files (:class:`OpenFiles`)."""
READS = ReadCounts()
"""What this process read (:class:`ReadCounts`)."""
READERS = ReaderSlots()
"""This process's share of the machine's reader slots (:class:`ReaderSlots`)."""
atexit.register(FILES.close)


def close_files() -> None:
    """Close every snapshot file this process holds open (:data:`FILES`)."""
    FILES.close()


def limit_readers(n) -> None:
    """At most ``n`` processes of this machine read snapshot files at once (None: no limit); see :class:`ReaderSlots`."""
    READERS.configure(n)


def read_stats() -> dict:
    """What this process read since :func:`reset_read_stats`.

    ``bytes_read`` (asked of HDF5), ``bytes_needed`` (the datasets read at least once, whole),
    ``file_opens`` and ``files_opened`` (distinct member files), ``datasets`` ({"file:dataset": [read, size]}).
    """
    return {"bytes_read": int(sum(READS.read.values())), "bytes_needed": int(sum(READS.needed.values())),
            "file_opens": int(sum(FILES.opens.values())), "files_opened": len(FILES.opens),
            "datasets": {f"{os.path.basename(p)}:{d}": [READS.read[(p, d)], READS.needed[(p, d)]]
                         for p, d in READS.read}}


def reset_read_stats() -> None:
    """Start counting reads and file opens afresh (files already open stay open and are not counted again)."""
    READS.read.clear()
    READS.needed.clear()
    FILES.opens.clear()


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
            with READERS.slot(), FILES.handle(path) as fh:
                ds = self._dataset(fh, path, i, spec)
                if out is None:
                    out = np.empty((total,) + ds.shape[1:], dtype=dtype or ds.dtype)
                start_of_file = offset
                spanned = 0  # the rows the segments span (counted once a dataset: the same total)
                for _, a, b, picks in by_file[i]:
                    offset = self._read_segment(ds, path, spec, out, offset, a, b, picks, total)
                    spanned += b - a
                READS.add(path, ds, spanned * ds.dtype.itemsize * int(np.prod(ds.shape[1:], dtype=np.int64)))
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


class HeldReader:
    """A :class:`RowReader` whose reads of some columns come from memory: each read once, checked, then indexed.

    ``names``: the columns held; ``rows``: the rows they are held for (None: every row). Each
    held column is read once through ``reader`` over ``rows`` (its checks as for any read of
    those rows), or taken from ``values`` (column -> array in that read's order, read and
    checked elsewhere: :meth:`part` of another reader); a later read takes the rows among them from memory, in the order
    :meth:`RowReader.read` returns (member files in order, each file's segments in order), so it
    is the same array, bit for bit, as reading the files again. The rows of a read that are not
    held, and reads of other columns, go to ``reader`` (checked as any read is); a read of held
    and other rows takes each part from its place, in the read's order. :meth:`release` drops the
    held arrays (reads then go to the files again). The held rows are indexed as runs of
    consecutive rows (a few numbers per run, not per row).

    >>> from types import SimpleNamespace
    >>> x = SimpleNamespace(name="x")      # a column's spec
    >>> class Files:                       # a stand-in for the files: column "x" of file f, row r is 10 r + f
    ...     counts, ptype = (4, 3), SimpleNamespace(fields={"x": x})
    ...     def read(self, spec, rows=None, *, check=True):
    ...         return np.array([10.0 * r + f for f, r in rows.file_rows()])
    >>> held = HeldReader(Files(), ["x"], Rows.every((4, 3)))
    >>> held.read(x, Rows.from_picks(1, [0, 2]) + Rows.from_ranges([(0, 1, 3)])).tolist()  # file 0 first, as read
    [10.0, 20.0, 1.0, 21.0]
    >>> rows, values = held.part(Rows.from_picks(1, [0, 2]))   # what another process needs to hold these
    >>> HeldReader(Files(), ["x"], rows, values).read(x, Rows.from_picks(1, [2])).tolist()
    [21.0]
    >>> held.nbytes, held.hits, held.release(), held.nbytes
    (56, 1, None, 0)
    >>> part = HeldReader(Files(), ["x"], Rows.from_ranges([(0, 1, 3)]))   # rows 1 and 2 of file 0 held
    >>> part.read(x, Rows.from_ranges([(0, 0, 4), (1, 1, 2)])).tolist(), part.hits, part.rows_from_files
    ([0.0, 10.0, 20.0, 30.0, 11.0], 1, 3)
    """

    def __init__(self, reader, names, rows: Rows | None = None, values: dict | None = None):
        self.reader = reader
        self.counts = reader.counts
        rows = Rows.every(self.counts) if rows is None else rows
        self._runs = _held_runs(rows, self.counts)  # (first key, end key, place in the held arrays) per run, sorted
        self.held, self.specs, self.hits, self.rows_from_files = {}, {}, 0, 0
        for name in dict.fromkeys(names):
            spec = reader.ptype.fields[name]
            if values is not None:  # read and checked elsewhere (a Dask driver's held rows, sent with a chunk)
                if len(values[name]) != len(rows):
                    raise ValueError(f"{len(values[name])} held values of {name} for {len(rows)} rows")
                self.held[name] = values[name]
            else:
                self.held[name] = _read_in_pieces(reader, spec, rows)
            self.specs[name] = spec

    @property
    def ptype(self):
        """The particle type's description (the wrapped reader's)."""
        return self.reader.ptype

    @property
    def nbytes(self) -> int:
        """Bytes of the held arrays."""
        return int(sum(a.nbytes for a in self.held.values()))

    def release(self) -> None:
        """Drop the held arrays: every read goes to the files again."""
        self.held, self.specs = {}, {}

    def part(self, rows: Rows) -> tuple:
        """(the rows of ``rows`` held, {column: their held values}), in :meth:`RowReader.read`'s order.

        What another process needs to hold them too (``values=`` of a new reader over those rows)
        without reading them: a Dask driver's held positions of a chunk's own rows, sent with it.
        """
        at, found = self.lookup(rows)
        return _kept(rows, found), {name: a[at[found]] for name, a in self.held.items()}

    def part_bytes(self, rows: Rows) -> int:
        """Bytes of the arrays :meth:`part` of ``rows`` would make (the held values and the rows' picks), without making the values."""
        _, found = self.lookup(rows)
        kept = _kept(rows, found)
        picks = sum(p.nbytes for _, _, _, p in kept.segments if p is not None)
        n = int(found.sum())
        return int(picks + sum(n * a.itemsize * int(np.prod(a.shape[1:], dtype=np.int64)) for a in self.held.values()))

    def lookup(self, rows: Rows) -> tuple:
        """(index into the held arrays, held?) of each row of ``rows`` in :meth:`RowReader.read`'s order."""
        ordered = sorted(rows.segments, key=lambda seg: seg[0])  # stable: the read's order
        n = int(sum(b - a if p is None else p.size for _, a, b, p in ordered))
        at, found = np.zeros(n, np.int64), np.zeros(n, bool)
        first, stop, place = self._runs
        base = np.concatenate([[0], np.cumsum(np.asarray(self.counts, np.int64))])
        pos = 0
        for f, a, b, p in ordered:
            keys = base[f] + (np.arange(a, b, dtype=np.int64) if p is None else p)
            k = np.searchsorted(first, keys, side="right") - 1
            ok = k >= 0
            ok[ok] = keys[ok] < stop[k[ok]]
            at[pos:pos + keys.size] = np.where(ok, place[np.maximum(k, 0)] + keys - first[np.maximum(k, 0)], 0)
            found[pos:pos + keys.size] = ok
            pos += keys.size
        return at, found

    def read(self, spec, rows: Rows | None = None, *, check: bool = True) -> np.ndarray:
        """Column ``spec`` over ``rows`` (None: every row): the held rows from memory, the others from ``reader``."""
        held = self.held.get(spec.name)
        if held is None or self.specs[spec.name] != spec:
            return self.reader.read(spec, rows, check=check)
        rows = Rows.every(self.counts) if rows is None else rows
        at, found = self.lookup(rows)
        if found.all():
            self.hits += 1
            return held[at]
        if not found.any():
            return self.reader.read(spec, rows, check=check)
        # some held, some not: the others read from the files (exact runs), each part put in its place
        self.hits += 1
        rest = Rows(tuple(sorted(rows.segments, key=lambda seg: seg[0]))).select(~found, gap=1)
        self.rows_from_files += len(rest)
        out = np.empty((found.size,) + held.shape[1:], held.dtype)
        out[found] = held[at[found]]
        del at
        out[~found] = self.reader.read(spec, rest, check=check)
        return out


def _kept(rows: Rows, found: np.ndarray) -> Rows:
    """The rows of ``rows`` where ``found`` (in :meth:`RowReader.read`'s order), one segment per segment of ``rows``.

    Its kept picks, never cut into runs: these rows are held, not read from the files, so no spans.
    """
    return Rows(tuple(sorted(rows.segments, key=lambda seg: seg[0]))).select(found, gap=np.iinfo(np.int64).max)


def _read_in_pieces(reader, spec, rows: Rows) -> np.ndarray:
    """``reader.read(spec, rows)``, read segment by segment (at most :data:`SLICE_ROWS` rows each) into one array.

    The same array, in :meth:`RowReader.read`'s order, each piece checked as a read of those rows
    is; the temporaries of a read and its checks are then those of one slice, not of the whole
    selection (a held column of 3e6 positions: 72 MB held, not twice that while it is read).
    """
    ordered = sorted(rows.segments, key=lambda seg: seg[0])  # stable: the read's order
    pieces = []
    for f, a, b, p in ordered:
        if p is None:
            pieces.extend((f, lo, hi, None) for lo, hi in ((a + u, a + v) for u, v in iter_slices(b - a)))
        else:
            pieces.append((f, a, b, p))
    if len(pieces) <= 1:
        return reader.read(spec, Rows(tuple(pieces)))
    out = None
    pos = 0
    for piece in pieces:
        part = reader.read(spec, Rows((piece,)))
        if out is None:
            total = int(sum(hi - lo if q is None else q.size for _, lo, hi, q in pieces))
            out = np.empty((total,) + part.shape[1:], part.dtype)
        out[pos:pos + part.shape[0]] = part
        pos += part.shape[0]
    return out


def _held_runs(rows: Rows, counts) -> tuple:
    """(first key, end key, place in the held arrays) of each run of consecutive held rows, sorted by key.

    A row's key is its place in the type's rows over every file; the held arrays are in
    :meth:`RowReader.read`'s order of ``rows`` (member files in order, each file's segments in order).
    """
    base = np.concatenate([[0], np.cumsum(np.asarray(counts, np.int64))])
    firsts, stops, places = [], [], []
    pos = 0
    for f, a, b, p in sorted(rows.segments, key=lambda seg: seg[0]):  # stable: the read's order
        if p is None:
            if b > a:
                firsts.append(np.array([base[f] + a]))
                stops.append(np.array([base[f] + b]))
                places.append(np.array([pos]))
            pos += b - a
            continue
        p = np.asarray(p, np.int64)
        if p.size == 0:
            continue
        cuts = np.flatnonzero(np.diff(p) != 1) + 1
        starts = np.concatenate([[0], cuts])
        ends = np.concatenate([cuts, [p.size]])
        firsts.append(base[f] + p[starts])
        stops.append(base[f] + p[ends - 1] + 1)
        places.append(pos + starts)
        pos += p.size
    if not firsts:
        z = np.zeros(0, np.int64)
        return z, z, z
    first, stop, place = (np.concatenate(v).astype(np.int64) for v in (firsts, stops, places))
    order = np.argsort(first, kind="stable")
    return first[order], stop[order], place[order]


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
        with FILES.handle(path) as fh:
            for ptype in metadata.particle_types.values():
                if not ptype.counts[i]:
                    continue
                reader = RowReader(metadata.files, ptype)
                for spec in ptype.fields.values():
                    reader._dataset(fh, path, i, spec)
