"""Chunk plan: the volume split into chunks of whole top-level cells, sized by a memory budget.

The cells are SWIFT's own (``/Cells``: centres, counts, files and offsets per particle type, and
the bounding box of each cell's particles) when the snapshot has them; otherwise a first pass over
the files bins the particles on a regular grid (:func:`bin_particles`), reading Coordinates in
slices of :data:`snapcheck.scale.read.SLICE_ROWS` rows, and records the cell of every row in a
scratch file per member (uint32, 4 bytes per particle on disk).

A chunk is a box of cell indices. The plan bisects the grid (largest chunk first, along its longest
side, at the particle-count median) until every chunk's estimated memory, (owned + ghost particles)
x bytes per particle, fits the budget, and there are at least ``min_chunks`` chunks. Bytes per
particle are measured (:func:`measure_bytes_per_particle`), not guessed.

Lengths are physical kpc throughout.
"""

from __future__ import annotations

import heapq
import math
import os
import tempfile
import tracemalloc
from dataclasses import dataclass, field, replace

import h5py
import numpy as np

from ..errors import InvalidParameterError
from .read import SnapshotSource, check_members, iter_slices, read_ranges

__all__ = [
    "CellTable",
    "Chunk",
    "ChunkPlan",
    "TypeCells",
    "bin_particles",
    "best_cut",
    "box_distance",
    "cell_table",
    "measure_bytes_per_particle",
    "measure_peak",
    "process_memory",
    "reset_peak_memory",
    "sample_solve",
    "BYTES_PER_PARTICLE_BOUND",
    "format_bytes",
    "parse_memory",
    "plan_chunks",
]


def parse_memory(value) -> int:
    """Bytes from ``2e9``, ``"2GB"``, ``"512MiB"``: a positive, finite amount of at most 1 PB."""
    problem = 'must look like "2GB" or "512MiB"'
    if isinstance(value, (bool, np.bool_)):
        raise InvalidParameterError("memory_limit", value, problem)
    if isinstance(value, (int, float, np.integer, np.floating)):
        number, factor = float(value), 1.0
    else:
        text = str(value).strip().replace(" ", "")
        units = {"KIB": 2**10, "MIB": 2**20, "GIB": 2**30, "TIB": 2**40, "KB": 1e3, "MB": 1e6, "GB": 1e9, "TB": 1e12,
                 "K": 1e3, "M": 1e6, "G": 1e9, "B": 1}
        suffix = next((u for u in units if text.upper().endswith(u)), "")
        factor = units.get(suffix, 1.0)
        try:
            number = float(text[: len(text) - len(suffix)])
        except ValueError:
            raise InvalidParameterError("memory_limit", value, problem) from None
    total = number * factor
    if not math.isfinite(total) or total > MAX_MEMORY_BYTES:
        raise InvalidParameterError("memory_limit", value, f"must be finite, at most {format_bytes(MAX_MEMORY_BYTES)}")
    if total < 1:
        raise InvalidParameterError("memory_limit", value, "must be positive")
    return int(total)


MAX_MEMORY_BYTES = 1e15
"""The largest memory limit accepted (1 PB): beyond any one process."""


def format_bytes(n: float) -> str:
    """``1.5GB``, ``380MB``: a byte count as the memory options take it (decimal units)."""
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= size:
            return f"{n / size:.3g}{unit}"
    return f"{int(n)}B"


def box_distance(lo, hi, blo, bhi, box=None):
    """Distance (kpc) between axis-aligned boxes [lo, hi] (shape (M, 3)) and [blo, bhi] (shape (3,)).

    Minimum image along each axis when ``box`` (shape (3,)) is given.
    """
    gap = np.maximum(0.0, np.maximum(blo - hi, lo - bhi))
    if box is not None:
        for shift in (-box, box):
            gap = np.minimum(gap, np.maximum(0.0, np.maximum(blo + shift - hi, lo - bhi - shift)))
    return np.sqrt(np.einsum("ij,ij->i", gap, gap))


@dataclass
class TypeCells:
    """One particle type's cell table.

    ``files``/``offsets`` (SWIFT: each cell's rows are ``offsets[c]:offsets[c] + counts[c]`` of file
    ``files[c]``) or ``cell_files`` (binned: per member, the scratch .npy with each row's cell and the
    bitmap of cells present in it). ``lo``/``hi`` bound the particles of each cell; ``hmax`` is the
    largest stored kernel support H = gamma_k h in each cell (gas only, else None).
    """

    counts: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    files: np.ndarray | None = None
    offsets: np.ndarray | None = None
    cell_files: tuple | None = None
    present: np.ndarray | None = None  # bool (nfiles, ncells) for binned tables
    hmax: np.ndarray | None = None

    def ranges(self, cells) -> list:
        """Row ranges [(file, start, stop)] of ``cells`` (SWIFT tables), merged and sorted."""
        cells = np.asarray(cells, dtype=np.int64)
        cells = cells[self.counts[cells] > 0]
        if cells.size == 0:
            return []
        f, o, n = self.files[cells], self.offsets[cells], self.counts[cells]
        order = np.lexsort((o, f))
        out = []
        for fi, oi, ni in zip(f[order], o[order], n[order], strict=True):
            if out and out[-1][0] == fi and out[-1][2] == oi:
                out[-1] = (int(fi), out[-1][1], int(oi + ni))
            else:
                out.append((int(fi), int(oi), int(oi + ni)))
        return out


@dataclass
class CellTable:
    """A regular grid of top-level cells (``dims`` per axis, side ``size`` kpc from ``origin``)."""

    dims: np.ndarray
    origin: np.ndarray
    size: np.ndarray
    ijk: np.ndarray  # (ncells, 3) grid index of each cell id
    types: dict
    source: str  # "cells" (the snapshot's own) or "binned"

    @property
    def ncells(self) -> int:
        """Number of top-level cells in the plan's grid."""
        return int(self.ijk.shape[0])


@dataclass(frozen=True)
class Chunk:
    """One chunk: a box of cell indices ``[lo, hi)`` and the cells inside it."""

    index: int
    lo: tuple
    hi: tuple
    cells: np.ndarray
    counts: dict = field(default_factory=dict)  # particle type -> owned particles
    estimate: dict = field(default_factory=dict)  # particle type -> owned + ghost particles (planned)


@dataclass
class ChunkPlan:
    """How a snapshot is cut into chunks, and what each chunk reads.

    Attributes
    ----------
    source : SnapshotSource
    table : CellTable
    chunks : list of Chunk
    bytes_per_particle : float
        Measured peak memory of the per-chunk work per particle read (owned + ghost).
    memory_limit : int
        Bytes per process; chunk_budget is what a chunk may use on top of the process baseline.
    ghost_margin : float
        Density ghost width = ghost_margin x the largest stored support of the chunk's gas.
    linking_length : float or None
        FoF ghost width (kpc) for ``fof_type``.
    """

    source: SnapshotSource
    table: CellTable
    chunks: list
    bytes_per_particle: float
    memory_limit: int
    chunk_budget: int
    ghost_margin: float
    linking_length: float | None
    density_type: str | None
    fof_type: str | None
    measured: bool = True

    def __len__(self) -> int:
        return len(self.chunks)

    def summary(self) -> dict:
        """Numbers for a report: chunks, cells, budget, bytes per particle, largest chunk."""
        est = [sum(c.estimate.values()) for c in self.chunks]
        return {"n_chunks": len(self.chunks), "cells": self.table.ncells, "cell_source": self.table.source,
                "memory_limit_bytes": self.memory_limit, "chunk_budget_bytes": self.chunk_budget,
                "bytes_per_particle": self.bytes_per_particle, "bytes_per_particle_measured": self.measured,
                "largest_chunk_particles": int(max(est, default=0)),
                "largest_chunk_bytes": int(max(est, default=0) * self.bytes_per_particle)}


# ----------------------------------------------------------------------------------------------
# cell tables


def _swift_cells(source: SnapshotSource) -> CellTable | None:
    if source.code != "SWIFT":
        return None
    with h5py.File(source.files[0], "r") as fh:
        cells = fh.get("Cells")
        if cells is None or "Counts" not in cells or "Meta-data" not in cells:
            return None
        meta = dict(cells["Meta-data"].attrs)
        dims = np.asarray(meta["dimension"], dtype=np.int64).reshape(3)
        centres = cells["Centres"][:].astype(np.float64)
        size_code = np.broadcast_to(np.asarray(meta["size"], dtype=np.float64), (3,))
        types = {}
        factor = None
        for name, t in source.types.items():
            if t.group not in cells["Counts"]:
                return None
            factor = t.columns["coordinates"].factor
            counts = cells["Counts"][t.group][:].astype(np.int64)
            files = cells["Files"][t.group][:].astype(np.int64) if "Files" in cells else np.zeros_like(counts)
            offsets = cells["OffsetsInFile"][t.group][:].astype(np.int64)
            if "MinPositions" in cells and t.group in cells["MinPositions"]:
                lo = cells["MinPositions"][t.group][:].astype(np.float64) * factor
                hi = cells["MaxPositions"][t.group][:].astype(np.float64) * factor
            else:
                lo = (centres - size_code / 2) * factor
                hi = (centres + size_code / 2) * factor
            if len(source.files) == 1 and files.max(initial=0) > 0:  # virtual file: offsets into it
                per_member = np.bincount(files, weights=counts, minlength=files.max() + 1).astype(np.int64)
                start_of = np.concatenate([[0], np.cumsum(per_member)[:-1]])
                offsets = offsets + start_of[files]
                files = np.zeros_like(files)
            if counts.sum() != t.count:
                return None  # a cell table that does not cover the particles: bin instead
            types[name] = TypeCells(counts=counts, lo=lo, hi=hi, files=files, offsets=offsets)
    if factor is None:
        return None
    size = size_code * factor
    ijk = np.clip(np.floor(centres * factor / size).astype(np.int64), 0, dims - 1)
    table = CellTable(dims=dims, origin=np.zeros(3), size=size, ijk=ijk, types=types, source="cells")
    _cell_hmax(source, table)
    return table


def _cell_hmax(source: SnapshotSource, table: CellTable) -> None:
    """Largest stored support per cell for gas, reading SmoothingLengths in slices (SWIFT tables)."""
    from ..sph import get_kernel

    if "gas" not in table.types or "gas" not in source.types:
        return
    gamma = get_kernel(source.kernel).gamma_k
    tc = table.types["gas"]
    hmax = np.zeros(table.ncells)
    for f in range(len(source.files)):
        in_f = np.flatnonzero((tc.files == f) & (tc.counts > 0))
        if in_f.size == 0:
            continue
        in_f = in_f[np.argsort(tc.offsets[in_f])]
        starts = tc.offsets[in_f]
        stops = starts + tc.counts[in_f]
        n = int(stops.max())
        for a, b in iter_slices(n):
            h = read_ranges(source, "gas", ["smoothing_lengths"], [(f, a, b)])["smoothing_lengths"]
            rows = np.arange(a, b)
            k = np.searchsorted(starts, rows, side="right") - 1
            ok = (k >= 0) & (rows < stops[np.maximum(k, 0)])
            if not ok.any():
                continue
            cell = in_f[k[ok]]
            hv = h[ok]
            cuts = np.concatenate([[0], np.flatnonzero(np.diff(cell)) + 1])
            seg = np.maximum.reduceat(hv, cuts)
            np.maximum.at(hmax, cell[cuts], seg)
    tc.hmax = hmax * gamma


def bin_particles(source: SnapshotSource, cells_per_side: int | None = None, scratch: str | None = None) -> CellTable:
    """A cell table from a pass over the files: particles binned on a regular grid by position.

    Coordinates (and gas smoothing lengths) are read in slices of SLICE_ROWS rows. The cell of
    every row is written to ``scratch/<type>.<file>.npy`` (uint32), which the chunk reads use.

    Parameters
    ----------
    cells_per_side : int, optional
        Grid dims; default about 2000 particles per cell, between 4 and 128 per side.
    scratch : str, optional
        Directory for the row-to-cell files (default: a new temporary directory). Workers of a
        distributed run must see it (a shared file system on a cluster).
    """
    from ..sph import get_kernel

    total = sum(t.count for t in source.types.values())
    if cells_per_side is None:
        cells_per_side = int(np.clip(round((total / 2000) ** (1 / 3)), 4, 128))
    dims = np.full(3, int(cells_per_side), dtype=np.int64)
    box = source.boxsize if source.boxsize is not None else None
    if box is not None and source.periodic:
        origin = np.zeros(3)
        extent = box.copy()
    else:  # open boundaries: a first pass for the bounds
        lo = np.full(3, np.inf)
        hi = np.full(3, -np.inf)
        for name, t in source.types.items():
            for f, n in enumerate(t.counts):
                for a, b in iter_slices(n):
                    x = read_ranges(source, name, ["coordinates"], [(f, a, b)])["coordinates"]
                    lo = np.minimum(lo, x.min(axis=0))
                    hi = np.maximum(hi, x.max(axis=0))
        origin = lo
        extent = np.maximum(hi - lo, 1e-30) * (1 + 1e-9)
    size = extent / dims
    ncells = int(np.prod(dims))
    scratch = scratch or tempfile.mkdtemp(prefix="snapcheck-cells-")
    os.makedirs(scratch, exist_ok=True)
    gamma = get_kernel(source.kernel).gamma_k
    types = {}
    for name, t in source.types.items():
        counts = np.zeros(ncells, np.int64)
        lo = np.full((ncells, 3), np.inf)
        hi = np.full((ncells, 3), -np.inf)
        hmax = np.zeros(ncells) if name == "gas" and "smoothing_lengths" in _readable(t) else None
        present = np.zeros((len(source.files), ncells), bool)
        paths = []
        for f, n in enumerate(t.counts):
            path = os.path.join(scratch, f"{name}.{f}.npy")
            paths.append(path)
            out = np.lib.format.open_memmap(path, mode="w+", dtype=np.uint32, shape=(n,))
            for a, b in iter_slices(n):
                keys = ["coordinates"] + (["smoothing_lengths"] if hmax is not None else [])
                d = read_ranges(source, name, keys, [(f, a, b)])
                x = d["coordinates"]
                if box is not None and source.periodic:
                    x = np.mod(x, box)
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
        types[name] = TypeCells(counts=counts, lo=lo, hi=hi, cell_files=tuple(paths), present=present, hmax=hmax)
    ijk = np.indices(tuple(dims)).reshape(3, -1).T.astype(np.int64)
    return CellTable(dims=dims, origin=origin, size=size, ijk=ijk, types=types, source="binned")


def _readable(t) -> set:
    keys = set(t.columns)
    if t.h_from_support is not None:
        keys.add("smoothing_lengths")
    return keys


def cell_table(source: SnapshotSource, *, cells_per_side=None, scratch=None) -> CellTable:
    """The snapshot's own cell table (SWIFT ``/Cells``), else :func:`bin_particles`."""
    table = _swift_cells(source)
    if table is None:
        table = bin_particles(source, cells_per_side, scratch)
    return table


# ----------------------------------------------------------------------------------------------
# memory measurement


def process_memory():
    """(resident bytes, peak resident bytes) of this process from Linux's /proc/self/status, or None."""
    try:
        with open("/proc/self/status") as fh:
            vals = dict(line.split(":", 1) for line in fh)
        return int(vals["VmRSS"].split()[0]) * 1024, int(vals["VmHWM"].split()[0]) * 1024
    except (OSError, KeyError, ValueError):
        return None


def reset_peak_memory() -> bool:
    """Reset this process's peak-resident mark (Linux >= 4.0, /proc/self/clear_refs); False where impossible."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def measure_peak(work, *args, **kwargs):
    """Run ``work(*args, **kwargs)`` and return (result, peak bytes above the starting memory).

    The larger of the RSS high-water mark increase (Linux: VmHWM after resetting it through
    /proc/self/clear_refs; includes numba's allocations) and tracemalloc's peak (numpy arrays).
    """
    before = process_memory()
    reset = before is not None and reset_peak_memory()
    tracemalloc.start()
    try:
        result = work(*args, **kwargs)
        _, traced = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    rss_peak = 0
    if reset:
        after = process_memory()
        if after is not None:
            rss_peak = max(0, after[1] - before[0])
    return result, max(int(traced), int(rss_peak))


BYTES_PER_PARTICLE_BOUND = 550.0
"""Upper bound [bytes per particle read] of the chunked density's peak memory: 2.2x the largest value
measured since the density core keeps only tree-order copies of its inputs (245 B on the SWIFT
cosmological fixture, 225 B on the Gadget-4 one, 229-234 B on the 1e6 and 3e6 benchmark snapshots;
before, 317 B at 3e6 against a bound of 700 B)."""


def warm_up(parallel: bool = True) -> None:
    """Load the numba kernels of the density solve and of FoF on a few hundred random points.

    ``parallel``: also the multi-threaded variants (the serial loop's); a Dask worker runs one thread.
    """
    import unyt

    from ..clumps import fof
    from ..sph import density
    from . import audit  # noqa: F401 - imports the chunk stages (criteria, io) too

    x = np.random.default_rng(0).random((300, 3))
    density(unyt.unyt_array(x, "kpc"), unyt.unyt_array(np.ones(300), "Msun"), boxsize=1.0 * unyt.kpc, workers=1)
    if parallel:
        density(unyt.unyt_array(x, "kpc"), unyt.unyt_array(np.ones(300), "Msun"), boxsize=1.0 * unyt.kpc)
    fof(x, 0.05, boxsize=1.0, workers=1)
    from .ghosts import near_kernel

    one = np.zeros(1, np.int64)
    near_kernel(x, one, one + 1, np.array([0, 1]), one, x[:1], x[:1], np.ones(1), True, np.ones(3))


def sample_solve(plan: ChunkPlan, chunk: Chunk, workers: int | None = None):
    """The chunked density of every particle of ``chunk`` without a ghost layer: the plan's default measured work.

    Every particle read is a target (each carries the solver's per-target arrays as well as the
    inputs and the tree, the most a particle read can cost), so its peak per particle read bounds
    a chunk's, whose ghosts are inputs only; without ghosts (a negligible layer, no wider retry)
    the sample costs only its own particles' solve (~0.4 s for the 86,000 particles of the densest
    cell of the 1e6 benchmark snapshot, instead of 1.5 s with its 290,000 ghosts).
    """
    from .density import solve_chunk

    return solve_chunk(replace(plan, ghost_margin=1e-9), chunk, h_min=0.0, max_rounds=0, workers=workers)


def measure_bytes_per_particle(plan: ChunkPlan, work, sample: int = 40_000, parallel: bool = True) -> float:
    """Peak memory of ``work(plan, chunk)`` per particle read, on a sample chunk of ~``sample`` particles.

    The sample chunk is grown cell by cell around the densest cell of ``plan.density_type``.
    ``parallel``: warm up the multi-threaded kernels too (False in a one-thread Dask worker).

    The sample must not be much smaller: the process's first read of the snapshot (opening its
    files, caches) adds a few MB that do not grow with the particles read. A 20,000-particle
    sample measured 415-510 B per particle as the first task of a Dask worker, and 238-267 B
    as a later one (1e6 benchmark snapshot); the densest cell (86,000 particles) 243 B.
    """
    t = plan.density_type or next(iter(plan.table.types))
    tc = plan.table.types[t]
    c0 = int(np.argmax(tc.counts))
    ijk = plan.table.ijk
    d = np.abs(ijk - ijk[c0])
    if plan.source.periodic:
        d = np.minimum(d, plan.table.dims - d)
    order = np.lexsort((np.arange(len(ijk)), d.max(axis=1)))
    total = np.cumsum(tc.counts[order])
    k = int(np.searchsorted(total, min(sample, total[-1]))) + 1
    cells = np.sort(order[:k])
    chunk = Chunk(index=-1, lo=tuple(ijk[cells].min(axis=0)), hi=tuple(ijk[cells].max(axis=0) + 1), cells=cells,
                  counts={name: int(tcs.counts[cells].sum()) for name, tcs in plan.table.types.items()})
    warm_up(parallel)  # numba compiles (or loads its cache) outside the measurement
    result, peak = measure_peak(work, plan, chunk)
    n_read = max(1, int(getattr(result, "n_read", 0)) or sum(chunk.counts.values()))
    return peak / n_read


# ----------------------------------------------------------------------------------------------
# planning


def _ghost_estimate(table: CellTable, cells: np.ndarray, ptype: str, width: float, box) -> int:
    from .ghosts import ghost_cells

    g = ghost_cells(table, cells, ptype, width, box)
    return int(table.types[ptype].counts[g].sum())


def _density_width(table: CellTable, cells, ptype, margin):
    """Per owned cell: ghost_margin x the cell's largest stored support (kpc)."""
    tc = table.types.get(ptype)
    if tc is None or tc.hmax is None or cells.size == 0:
        return 0.0
    return margin * tc.hmax[cells]


def chunk_estimate(plan_like, cells) -> dict:
    """Owned + ghost particles per type for a set of owned cells (what :func:`plan_chunks` sizes by)."""
    table, box = plan_like.table, plan_like.source.box
    out = {}
    for name, tc in table.types.items():
        n = int(tc.counts[cells].sum())
        if name == plan_like.density_type:
            n += _ghost_estimate(table, cells, name, _density_width(table, cells, name, plan_like.ghost_margin), box)
        elif name == plan_like.fof_type and plan_like.linking_length:
            n += _ghost_estimate(table, cells, name, plan_like.linking_length, box)
        else:
            continue
        out[name] = n
    return out


def plan_chunks(snap, memory_limit="2GB", *, min_chunks: int = 1, bytes_per_particle: float | None = None,
                work=None, linking_length=None, ghost_margin: float = 1.1, density_type: str | None = "gas",
                fof_type: str | None = "stars", cells_per_side: int | None = None, scratch: str | None = None,
                baseline: int = 0, check: bool = True, grid=None, client=None,
                while_measuring=None) -> ChunkPlan:
    """Split a snapshot into chunks of whole cells whose work fits ``memory_limit``.

    Parameters
    ----------
    snap : str, os.PathLike or snapcheck.io.Snapshot
    memory_limit : int or str
        Bytes (``"2GB"``); a chunk's work may use this minus ``baseline``.
    min_chunks : int
        Split further until there are at least this many chunks.
    bytes_per_particle : float, optional
        Peak bytes per particle read; default: measured by running ``work`` on a sample chunk,
        unless the snapshot fits in ``min_chunks`` chunks even at :data:`BYTES_PER_PARTICLE_BOUND`
        (then the measured value could not change the chunks: the plan is made at the bound,
        ``plan.measured`` is False, and the 3-10 s of the measurement are saved).
    work : callable(plan, chunk), optional
        The per-chunk work to measure; default :func:`sample_solve` (the chunked density, every particle a target).
    linking_length : unyt_quantity or float (kpc), optional
        FoF linking length: the ghost width of ``fof_type``.
    ghost_margin : float
        Density ghost width over the chunk's largest stored support.
    density_type, fof_type : str or None
        Particle types of the two steps ("gas", "stars").
    cells_per_side : int, optional
        Grid of the binning pass (files without a cell table).
    scratch : str, optional
        Directory of the binning pass's row-to-cell files.
    baseline : int
        Bytes of the process that count against the limit before any chunk: 0 (the default) when
        the limit bounds what the audit adds to the process; the resident memory of the process
        with snapcheck's kernels loaded when it bounds the whole process (the command line, a Dask
        worker; :func:`snapcheck.scale.engines.process_baseline`).
    check : bool
        Check every member file first (:func:`snapcheck.scale.read.check_members`).
    grid : int or tuple of 3 int, optional
        Cut the cell grid into this many equal blocks per axis instead of bisecting by the budget
        (uniform boxes; the memory check is then not applied).

    client : distributed.Client, optional
        The Dask engine the chunks will run on: the bytes-per-particle measurement runs as a task
        on one of its workers (the processes the budget is for, whose kernels are already
        loaded), not in this process.
    while_measuring : callable, optional
        With ``client``: ``while_measuring(plan)`` runs here while the worker measures (the plan
        has its cell table and budget, not yet its chunks), e.g. driver work that needs only
        the cells. Not called when nothing is measured.

    Returns
    -------
    ChunkPlan

    Raises
    ------
    MissingFileError, CorruptDataError
        A member file is missing or unreadable (one line naming it), before any work.
    """
    from ..io import open as open_snapshot
    from ..units import to_internal

    if not isinstance(snap, SnapshotSource):
        snap = open_snapshot(snap) if isinstance(snap, (str, os.PathLike)) else snap
        source = SnapshotSource.from_snapshot(snap)
    else:
        source = snap
    if check:
        check_members(source)
    limit = parse_memory(memory_limit)
    budget = limit - int(baseline)
    if budget < 0.1 * limit:
        smallest = math.ceil(int(baseline) * 1.05 / 0.9 / 1e7) * 1e7  # 5 % for the process's own variation
        raise InvalidParameterError("memory_limit", memory_limit,
                                    f"leaves {budget / 1e6:.0f} MB for a chunk after the process's own "
                                    f"{baseline / 1e6:.0f} MB; the smallest limit that works is "
                                    f"{format_bytes(smallest)}")
    if linking_length is not None and not isinstance(linking_length, (int, float)):
        linking_length = float(to_internal(linking_length, "length", "linking_length")) / 1000.0
    if density_type not in source.types:
        density_type = None
    if fof_type not in source.types:
        fof_type = None
    table = cell_table(source, cells_per_side=cells_per_side, scratch=scratch)
    plan = ChunkPlan(source=source, table=table, chunks=[], bytes_per_particle=0.0, memory_limit=limit,
                     chunk_budget=int(budget), ghost_margin=float(ghost_margin),
                     linking_length=None if linking_length is None else float(linking_length),
                     density_type=density_type, fof_type=fof_type)
    if bytes_per_particle is None and work is None and density_type and grid is None:
        plan.bytes_per_particle = BYTES_PER_PARTICLE_BOUND
        chunks = _bisect(plan, budget, int(min_chunks), max_chunks=max(1, int(min_chunks)))
        if chunks is not None and all(c.counts for c in chunks):
            # no chunk was split for the budget: a measured value (<= the bound) gives the same chunks
            plan.chunks, plan.measured = chunks, False
            return plan
    if bytes_per_particle is None:
        bytes_per_particle = _measure(plan, work, client, while_measuring) if density_type else 200.0
    plan.bytes_per_particle = float(bytes_per_particle)
    plan.chunks = _bisect(plan, budget, int(min_chunks)) if grid is None else _blocks(plan, grid)
    return plan


def _measure(plan: ChunkPlan, work, client, while_measuring=None) -> float:
    """Bytes per particle of ``work`` (default :func:`sample_solve`), here or as a task on one of ``client``'s workers."""
    work = work or sample_solve
    if client is None:
        return measure_bytes_per_particle(plan, work)
    from functools import partial

    on_worker = partial(sample_solve, workers=1) if work is sample_solve else work
    future = client.submit(measure_bytes_per_particle, plan, on_worker, parallel=False, pure=False)
    if while_measuring is not None:
        try:
            while_measuring(plan)
        except BaseException:
            future.cancel()
            raise
    return future.result()


def _blocks(plan: ChunkPlan, grid) -> list:
    table = plan.table
    g = np.broadcast_to(np.asarray(grid, dtype=np.int64), (3,))
    if np.any(g < 1) or np.any(g > table.dims):
        raise InvalidParameterError("grid", grid, f"needs 1 to {table.dims.tolist()} blocks per axis")
    edges = [np.linspace(0, table.dims[a], g[a] + 1).round().astype(np.int64) for a in range(3)]
    block = np.stack([np.searchsorted(edges[a], table.ijk[:, a], side="right") - 1 for a in range(3)], axis=1)
    chunks = []
    for i in range(g[0]):
        for j in range(g[1]):
            for k in range(g[2]):
                cells = np.flatnonzero(np.all(block == (i, j, k), axis=1))
                lo = (edges[0][i], edges[1][j], edges[2][k])
                hi = (edges[0][i + 1], edges[1][j + 1], edges[2][k + 1])
                counts = {n: int(tc.counts[cells].sum()) for n, tc in table.types.items()}
                chunks.append(Chunk(index=len(chunks), lo=tuple(int(v) for v in lo), hi=tuple(int(v) for v in hi),
                                    cells=cells, counts=counts, estimate=chunk_estimate(plan, cells)))
    return chunks


GHOST_WEIGHT = 0.5
"""A cut's score adds this fraction of the ghosts it creates to its larger half: between two cuts with
equally large halves, the one with fewer ghosts (less reading and tree building) wins."""


CUT_BALANCE = 0.25
"""A cut leaves at least this fraction of the box's particles on each side when some cut can."""


def best_cut(ijk, extent, counts, ghost_counts, reach) -> tuple:
    """(axis, cut) for splitting a box of cells [0, extent) at ``cut`` cells along ``axis``.

    Every axis longer than one cell and every cut position are scored by the larger of the two
    halves' estimated reads: owned particles (``counts`` per cell, every type) plus the ghosts
    the cut adds, the density type's particles (``ghost_counts``) in the slabs across the cut
    that the other side's cells reach (``reach``: each cell's ghost width in cells per axis; a
    slab reaches as far as its widest cell), plus :data:`GHOST_WEIGHT` x those ghosts. Among the
    cuts that leave at least :data:`CUT_BALANCE` of the particles on each side (when any does),
    the lowest score wins: a cut through empty or sparse space between dense regions where one
    exists, else a balanced cut with few ghosts. Ties: the more balanced
    cut, then the longer axis, then the cut nearer the middle. Cheap: O(extent^2) per axis.
    """
    best = None
    for axis in range(3):
        n = int(extent[axis])
        if n <= 1:
            continue
        along = ijk[:, axis]
        owned = np.bincount(along, weights=counts, minlength=n)
        slab = np.concatenate([[0.0], np.cumsum(np.bincount(along, weights=ghost_counts, minlength=n))])
        width = np.zeros(n, np.int64)
        np.maximum.at(width, along, reach[:, axis])
        s = np.arange(n)
        m = np.arange(1, n)
        # how many slabs across cut m the cells on each side reach (0 when none)
        gap_r = s[None, :] - m[:, None]  # slab s right of the cut: s >= m
        depth_r = np.where(gap_r >= 0, width[None, :] - gap_r, 0).max(axis=1).clip(0)
        gap_l = m[:, None] - 1 - s[None, :]
        depth_l = np.where(gap_l >= 0, width[None, :] - gap_l, 0).max(axis=1).clip(0)
        ghost_r = slab[m] - slab[np.maximum(m - depth_r, 0)]  # left slabs read by the right half
        ghost_l = slab[np.minimum(m + depth_l, n)] - slab[m]
        left = np.cumsum(owned)[:-1]
        right = owned.sum() - left
        score = np.maximum(left + ghost_l, right + ghost_r) + GHOST_WEIGHT * (ghost_l + ghost_r)
        # halves of at least CUT_BALANCE of the particles each, where the box allows it
        fair = np.minimum(left, right) >= CUT_BALANCE * owned.sum()
        score = np.where(fair, score, score + 2.0 * owned.sum() + 1.0)
        k = int(np.lexsort((np.abs(2 * m - n), np.abs(left - right), score))[0])
        cand = (float(score[k]), float(abs(left[k] - right[k])), -n, abs(2 * int(m[k]) - n), axis, int(m[k]))
        if best is None or cand < best:
            best = cand
    return best[4], best[5]


def _bisect(plan: ChunkPlan, budget: float, min_chunks: int, max_chunks: int | None = None) -> list | None:
    """Chunks by recursive bisection (largest estimated cost first) until every chunk fits ``budget``.

    ``max_chunks``: give up (None) as soon as more chunks than that would be needed.
    """
    table = plan.table
    ijk = table.ijk
    total_counts = sum(tc.counts for tc in table.types.values())
    dens = table.types.get(plan.density_type)
    ghost_counts = dens.counts if dens is not None else total_counts
    if dens is not None and dens.hmax is not None:  # each cell's density ghost width, in cells per axis
        reach = np.ceil(plan.ghost_margin * dens.hmax[:, None] / table.size[None, :]).astype(np.int64)
    else:
        reach = np.ones((table.ncells, 3), np.int64)

    def make(lo, hi):
        lo, hi = np.asarray(lo), np.asarray(hi)
        inside = np.all((ijk >= lo) & (ijk < hi), axis=1)
        cells = np.flatnonzero(inside)
        est = chunk_estimate(plan, cells)
        cost = (sum(est.values()) + sum(int(tc.counts[cells].sum()) for n, tc in table.types.items()
                                        if n not in est)) * plan.bytes_per_particle
        return cells, est, cost

    heap = []
    counter = 0
    lo0, hi0 = np.zeros(3, np.int64), table.dims.copy()
    cells, est, cost = make(lo0, hi0)
    heapq.heappush(heap, (-cost, counter, tuple(lo0), tuple(hi0), cells, est))
    done = []
    while heap:
        neg, _, lo, hi, cells, est = heapq.heappop(heap)
        lo_a, hi_a = np.asarray(lo), np.asarray(hi)
        extent = hi_a - lo_a
        need = -neg > budget or (len(heap) + len(done) + 1) < min_chunks
        if need and max_chunks is not None and len(heap) + len(done) + 2 > max_chunks:
            return None
        if not need or extent.max() <= 1:
            done.append((lo, hi, cells, est))
            continue
        axis, cut = best_cut(ijk[cells] - lo_a, extent, total_counts[cells], ghost_counts[cells], reach[cells])
        mid = lo_a[axis] + cut
        left_hi = hi_a.copy()
        left_hi[axis] = mid
        right_lo = lo_a.copy()
        right_lo[axis] = mid
        for a, b in ((lo_a, left_hi), (right_lo, hi_a)):
            c, e, k = make(a, b)
            counter += 1
            heapq.heappush(heap, (-k, counter, tuple(int(v) for v in a), tuple(int(v) for v in b), c, e))
    done.sort(key=lambda item: (item[0], item[1]))
    chunks = []
    for i, (lo, hi, cells, est) in enumerate(done):
        counts = {name: int(tc.counts[cells].sum()) for name, tc in table.types.items()}
        chunks.append(Chunk(index=i, lo=tuple(int(v) for v in lo), hi=tuple(int(v) for v in hi), cells=cells,
                            counts=counts, estimate=est))
    return chunks
