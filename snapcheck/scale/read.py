"""Every read the chunked engine does, in one module: a picklable snapshot description and row reads.

:class:`SnapshotSource` is built once on the driver from :func:`snapcheck.open` (the format
detection, unit factors and derived-column rules are snapcheck.io's) and shipped to the workers,
which read only the rows they need with h5py slices: contiguous row ranges ``(file, start, stop)``
(SWIFT cells, whose particles are stored sorted by cell) or row masks (the binning pass's cell of
every row, for files without a cell table). Columns come back as float64 in physical kpc and Msun.

This is the only module of :mod:`snapcheck.scale` that knows the layout of ``Snapshot.metadata``;
if snapcheck.io changes, this is the module to adapt.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import h5py
import numpy as np

from ..errors import (
    CorruptDataError,
    FieldNotFoundError,
    MissingFileError,
    SnapcheckError,
)

__all__ = [
    "SLICE_ROWS",
    "SnapshotSource",
    "TypeSource",
    "check_members",
    "column_unit",
    "iter_slices",
    "read_ranges",
    "read_rows_masked",
]

SLICE_ROWS = 1 << 20
"""Rows per h5py read when a whole file is scanned (the binning pass, per-cell maxima)."""

_LENGTH_UNITS = {"kpc": 1.0, "pc": 1e-3, "Mpc": 1e3}
_MASS_UNITS = {"Msun": 1.0}


@dataclass(frozen=True)
class ColumnSource:
    """Where one column is: dataset inside the group, column of a 2-D dataset, factor, unit.

    The factor turns stored values into ``unit``: kpc for coordinates, smoothing lengths and
    supports, Msun for masses, the column's snapcheck.io unit for every other column.
    """

    dataset: str
    factor: float
    column: int | None = None
    unit: str = ""
    is_float: bool = True


@dataclass(frozen=True)
class TypeSource:
    """One particle type: its HDF5 group, rows per file, and the columns the engine reads."""

    name: str
    group: str
    counts: tuple
    columns: dict = field(default_factory=dict)  # coordinates, masses, smoothing_lengths, particle_ids
    mass_table: float | None = None  # Msun, when masses are not stored
    h_from_support: float | None = None  # smoothing length = stored support / gamma_k (Gadget)

    @property
    def count(self) -> int:
        """Number of particles of this type in the snapshot, over every member file."""
        return int(sum(self.counts))


@dataclass(frozen=True)
class SnapshotSource:
    """What a worker needs to read a snapshot without opening it through snapcheck.io again.

    Attributes
    ----------
    path : str
        What was opened.
    files : tuple of str
        The HDF5 files rows are read from (one virtual file, or the members in order).
    members : tuple of str
        Every file the snapshot depends on (a virtual file's sources included).
    code : str
    boxsize : numpy.ndarray, shape (3,), physical kpc, or None
    periodic : bool
    kernel : str
    types : dict of str to TypeSource
    """

    path: str
    files: tuple
    members: tuple
    code: str
    boxsize: np.ndarray | None
    periodic: bool
    kernel: str
    types: dict
    virtual: bool = False
    eta: float = 1.2348
    definition: str = "swift"
    n_ngb: float | None = None
    hydrogen_mass_fraction: float | None = None

    @property
    def box(self) -> np.ndarray | None:
        """Periodic box side (kpc), or None for open boundaries."""
        return self.boxsize if self.periodic and self.boxsize is not None else None

    @classmethod
    def from_snapshot(cls, snap) -> SnapshotSource:
        """Describe an opened :class:`snapcheck.io.Snapshot` (its metadata; no particle data is read)."""
        from ..sph import definition_for_code, get_kernel

        md = snap.metadata
        definition, default_ngb = definition_for_code(str(md.code))
        kernel = md.kernel or ("wendland_c2" if definition == "swift" else "cubic_spline")
        solve = getattr(snap, "density_definition", None)  # snapcheck.io's, with the overrides (issue 24)
        if solve is not None and solve.recompute:
            kernel, definition = solve.kernel, solve.definition
        gamma = get_kernel(kernel).gamma_k
        types = {}
        for name, info in md.particle_types.items():
            if info.count == 0 or "coordinates" not in info.fields:
                continue
            cols = {}
            for key in ("coordinates", "masses", "smoothing_lengths", "particle_ids", "kernel_support"):
                spec = info.fields.get(key)
                if spec is None:
                    continue
                if spec.is_float:
                    scale = _LENGTH_UNITS.get(spec.unit) if key != "masses" else _MASS_UNITS.get(spec.unit)
                    if scale is None:
                        raise SnapcheckError(f"{md.filename}: {info.group}/{spec.dataset}: unexpected unit {spec.unit}")
                    cols[key] = ColumnSource(spec.dataset, float(spec.factor) * scale, spec.column,
                                             "Msun" if key == "masses" else "kpc")
                else:
                    cols[key] = ColumnSource(spec.dataset, 1.0, spec.column, "", False)
            for key, spec in info.fields.items():  # every other stored column, in its snapcheck.io unit
                if key not in cols:
                    cols[key] = ColumnSource(spec.dataset, float(spec.factor) if spec.is_float else 1.0, spec.column,
                                             spec.unit if spec.is_float else "", bool(spec.is_float))
            h_from_support = None
            if "smoothing_lengths" not in cols and "kernel_support" in cols:
                h_from_support = gamma
            types[name] = TypeSource(name=name, group=info.group, counts=tuple(int(c) for c in info.counts),
                                     columns=cols, mass_table=info.mass_table, h_from_support=h_from_support)
        box = None if md.boxsize is None else np.asarray(md.boxsize.to_value("kpc"), dtype=np.float64)
        files = tuple(os.fspath(f) for f in md.files)
        members = list(files)
        virtual = bool(md.virtual)
        if virtual:
            sources = _virtual_sources(files[0])
            members += sources
            direct = _members_of_virtual(files[0], sources)
            if direct is not None:  # read the member files themselves (virtual-dataset reads are slower)
                files, types = direct
                virtual = False
        n_ngb = float((md.parameters or {}).get("DesNumNgb", default_ngb)) if definition == "gadget" else None
        eta = float(md.eta or 1.2348)
        if solve is not None and solve.recompute:
            eta, n_ngb = solve.eta, solve.n_ngb
        return cls(path=os.fspath(md.filename), files=files,
                   members=tuple(dict.fromkeys(os.path.abspath(m) for m in members)), code=md.code,
                   boxsize=box, periodic=bool(md.periodic), kernel=kernel, types=types, virtual=virtual,
                   eta=eta, definition=definition, n_ngb=n_ngb,
                   hydrogen_mass_fraction=md.hydrogen_mass_fraction)


def _members_of_virtual(path: str, sources: list):
    """(member files in order, TypeSource per type) of a SWIFT virtual file, or None."""
    from ..io import open as open_snapshot

    stem = path.removesuffix(".hdf5")
    first = f"{stem}.0.hdf5"
    if not sources or not os.path.exists(first):
        return None
    try:
        snap = open_snapshot(first)
    except SnapcheckError:
        return None
    if snap.metadata.virtual or len(snap.metadata.files) < 2:
        return None
    inner = SnapshotSource.from_snapshot(snap)
    return inner.files, inner.types


def _virtual_sources(path: str) -> list:
    """The member files a SWIFT virtual file's datasets map to (absolute paths)."""
    out = []
    base = os.path.dirname(os.path.abspath(path))
    with h5py.File(path, "r") as fh:
        for gname in fh:
            if not gname.startswith("PartType"):
                continue
            for dname in fh[gname]:
                ds = fh[gname][dname]
                if isinstance(ds, h5py.Dataset) and ds.is_virtual:
                    for vs in ds.virtual_sources():
                        name = vs.file_name
                        out.append(name if os.path.isabs(name) else os.path.join(base, name))
                    break
    return list(dict.fromkeys(out))


def check_members(source: SnapshotSource) -> None:
    """Open every member file read-only and check the row counts of what the engine reads.

    Raises
    ------
    MissingFileError, CorruptDataError
        One line naming the file: it is missing, not HDF5/unreadable, or a dataset has the
        wrong number of rows. Called before any chunk is processed.
    """
    for path in source.members:
        if not os.path.exists(path):
            raise MissingFileError(path, "member file of the snapshot is missing")
        try:
            with h5py.File(path, "r"):
                pass
        except OSError as exc:
            raise CorruptDataError(path, f"cannot be opened as HDF5 ({' '.join(str(exc).split())[:100]})") from None
    for i, path in enumerate(source.files):
        with h5py.File(path, "r") as fh:
            for t in source.types.values():
                n = t.counts[i]
                if n == 0:
                    continue
                for col in t.columns.values():
                    ds = fh.get(f"{t.group}/{col.dataset}")
                    if ds is None:
                        raise FieldNotFoundError(path, f"/{t.group}", col.dataset)
                    if ds.shape[0] != n:
                        raise CorruptDataError(path, f"/{t.group}/{col.dataset}: {ds.shape[0]} rows, the header "
                                               f"counts {n}")


def column_unit(source: SnapshotSource, ptype: str, key: str) -> str:
    """The unit :func:`read_ranges` returns column ``key`` in ("" for integers)."""
    if key in ("coordinates", "smoothing_lengths", "kernel_support"):
        return "kpc"
    if key == "masses":
        return "Msun"
    return source.types[ptype].columns[key].unit


def iter_slices(n: int, step: int = SLICE_ROWS):
    """(start, stop) pairs covering range(n) in steps of ``step`` rows."""
    for a in range(0, n, step):
        yield a, min(n, a + step)


def _read_slice(ds, col: ColumnSource, start: int, stop: int, path: str, group: str):
    try:
        data = ds[start:stop]
    except (OSError, RuntimeError) as exc:
        raise CorruptDataError(path, f"cannot read /{group}/{col.dataset} rows {start}:{stop} "
                               f"({' '.join(str(exc).split())[:100]})") from None
    if col.column is not None:
        data = data[:, col.column]
    return data


def _finish(t: TypeSource, key: str, parts: list, n: int):
    if key == "masses" and "masses" not in t.columns:
        return np.full(n, float(t.mass_table or np.nan))
    if key == "smoothing_lengths" and t.h_from_support is not None:
        key_parts = parts
        out = np.concatenate(key_parts) if key_parts else np.empty(0)
        return np.asarray(out, dtype=np.float64) / t.h_from_support
    if not parts:
        shape = (0, 3) if key == "coordinates" else (0,)
        return np.empty(shape, dtype=np.int64 if key == "particle_ids" else np.float64)
    return np.concatenate(parts)


def _dataset_key(t: TypeSource, key: str, path: str = "snapshot") -> str | None:
    if key == "masses" and "masses" not in t.columns:
        return None
    if key == "smoothing_lengths" and t.h_from_support is not None:
        return "kernel_support"
    if key not in t.columns:
        raise FieldNotFoundError(path, f"/{t.group}", key)
    return key


def read_ranges(source: SnapshotSource, ptype: str, keys, ranges) -> dict:
    """Read columns ``keys`` of ``ptype`` over row ranges ``[(file_index, start, stop), ...]``.

    Each file is opened once. Returns a dict of float64 arrays in kpc (coordinates,
    smoothing_lengths, SWIFT's h) and Msun (masses); particle_ids as stored. Rows in the order of
    ``ranges``.
    """
    t = source.types[ptype]
    n = int(sum(b - a for _, a, b in ranges))
    parts = {k: [] for k in keys}
    i = 0
    ranges = [(int(f), int(a), int(b)) for f, a, b in ranges if b > a]
    while i < len(ranges):
        f = ranges[i][0]
        j = i
        while j < len(ranges) and ranges[j][0] == f:
            j += 1
        path = source.files[f]
        with h5py.File(path, "r") as fh:
            for key in keys:
                dkey = _dataset_key(t, key, source.path)
                if dkey is None:
                    continue
                col = t.columns[dkey]
                ds = fh[f"{t.group}/{col.dataset}"]
                for _, a, b in ranges[i:j]:
                    data = _read_slice(ds, col, a, b, path, t.group)
                    parts[key].append(data.astype(np.float64) * col.factor if col.is_float else data)
        i = j
    return {key: _finish(t, key, parts[key], n) for key in keys}


def read_rows_masked(source: SnapshotSource, ptype: str, keys, file_index: int, rows: np.ndarray) -> dict:
    """Read columns ``keys`` at sorted row indices ``rows`` of one file, in slices of :data:`SLICE_ROWS`."""
    t = source.types[ptype]
    path = source.files[file_index]
    out = {}
    rows = np.asarray(rows, dtype=np.int64)
    with h5py.File(path, "r") as fh:
        for key in keys:
            dkey = _dataset_key(t, key, source.path)
            parts = []
            if dkey is not None and rows.size:
                col = t.columns[dkey]
                ds = fh[f"{t.group}/{col.dataset}"]
                lo, hi = int(rows[0]), int(rows[-1]) + 1
                for a, b in iter_slices(hi - lo):
                    a += lo
                    b += lo
                    i0, i1 = np.searchsorted(rows, [a, b])
                    if i1 <= i0:
                        continue
                    sel = rows[i0:i1]
                    data = _read_slice(ds, col, int(sel[0]), int(sel[-1]) + 1, path, t.group)[sel - sel[0]]
                    parts.append(data.astype(np.float64) * col.factor if col.is_float else data)
            out[key] = _finish(t, key, parts, int(rows.size))
    return out
