"""Chunk plan: the volume split into chunks of whole top-level cells, sized by a memory budget.

A chunk is a box of cell indices of a :class:`~snapcheck.scale.cells.CellTable`. The plan bisects
the grid (largest chunk first, along its longest side, at the best cut of :func:`best_cut`) until
every chunk's estimated memory, (owned + ghost particles) x bytes per particle, fits the budget,
and there are at least ``min_chunks`` chunks. Bytes per particle are the bound
:data:`~snapcheck.scale.memory.BYTES_PER_PARTICLE_BOUND` unless the caller measures them
(:mod:`snapcheck.scale.measure`, which the chunked audit's planner uses when the bound would split
the snapshot for the budget).

Lengths are physical pc.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import replace

import numpy as np

from ..errors import InvalidParameterError
from ..io import open as open_snapshot
from ..io.rows import check_files
from ..units import format_bytes, parse_memory
from .cells import CellTable, cell_table, ghost_cells, remove_scratch
from .memory import BYTES_PER_PARTICLE_BOUND, array_bytes
from .plan_types import Chunk, ChunkPlan, plan_record, read_ratio
from .refine import MAX_LEVELS, Refinement, cell_estimates, density_neighbours, view_keeping_held
from .specs import plan_header, spec_bytes

__all__ = ["Chunk", "ChunkPlan", "plan_chunks", "plan_record", "region_chunks", "release_positions", "best_cut",
           "chunk_estimate", "smallest_limit", "hold_smoothing_lengths", "room_beside_chunks"]


def _ghost_estimate(table: CellTable, cells: np.ndarray, ptype: str, width: float, box) -> int:
    g = ghost_cells(table, cells, ptype, width, box, indexed=True)  # the planner weighs thousands of cell sets
    return int(table.types[ptype].counts[g].sum())


def _density_width(table: CellTable, cells, ptype, margin):
    """Per owned cell: ghost_margin x the cell's largest stored support [pc]."""
    tc = table.types.get(ptype)
    if tc is None or tc.hmax is None or cells.size == 0:
        return 0.0
    return margin * tc.hmax[cells]


def _layer_of(neighbours, cells, ncells: int) -> np.ndarray:
    """The cells of ``neighbours`` (:func:`density_neighbours`) of any of ``cells``, less ``cells``."""
    indptr, indices = neighbours
    starts, stops = indptr[cells], indptr[cells + 1]
    n = stops - starts
    if n.sum() == 0:
        return np.zeros(0, np.int64)
    at = np.repeat(starts - np.concatenate([[0], np.cumsum(n)[:-1]]), n) + np.arange(int(n.sum()))
    if at.size < ncells // 16:  # a small chunk: sort its few neighbours rather than mark a table-sized mask
        return np.setdiff1d(np.unique(indices[at]), cells, assume_unique=True).astype(np.int64, copy=False)
    mark = np.zeros(ncells, bool)
    mark[indices[at]] = True
    mark[cells] = False
    return np.flatnonzero(mark)


def chunk_estimate(plan_like, cells, neighbours=None) -> dict:
    """Owned + ghost particles per type for a set of owned cells (what :func:`plan_chunks` sizes by).

    ``neighbours``: the density layers of :func:`density_neighbours`, computed once for many calls.
    """
    table, box = plan_like.table, plan_like.box
    cells = np.asarray(cells, dtype=np.int64)
    out = {}
    for name, tc in table.types.items():
        n = int(tc.counts[cells].sum())
        if name == plan_like.density_type and neighbours is not None:
            n += int(tc.counts[_layer_of(neighbours, cells, table.ncells)].sum())
        elif name == plan_like.density_type:
            n += _ghost_estimate(table, cells, name, _density_width(table, cells, name, plan_like.ghost_margin), box)
        elif name == plan_like.fof_type and plan_like.linking_length:
            n += _ghost_estimate(table, cells, name, plan_like.linking_length, box)
        else:
            continue
        out[name] = n
    return out


def plan_chunks(snap, memory_limit="2GB", *, min_chunks: int = 1, bytes_per_particle: float | None = None,
                measure=None, linking_length: float | None = None, ghost_margin: float = 1.1,
                density_type: str | None = "gas", fof_type: str | None = "stars", cells_per_side: int | None = None,
                scratch: str | None = None, baseline: int = 0, check: bool = True, grid=None, table=None,
                specs: bool = False, min_chunks_if_fits: int | None = None) -> ChunkPlan:
    """Split a snapshot into chunks of whole cells whose work fits ``memory_limit``.

    Parameters
    ----------
    snap : str, os.PathLike or snapcheck.io.Snapshot
    memory_limit : int or str
        Bytes (``"2GB"``); a chunk's work may use this minus ``baseline``.
    min_chunks : int
        Split further until there are at least this many chunks.
    min_chunks_if_fits : int, optional
        At least this many chunks instead of ``min_chunks`` where the whole snapshot, at the bytes
        per particle the plan uses (the bound, else measured), fits one chunk's budget: a Dask
        audit asks for 2 chunks per worker to balance their load, and 1 per worker when the
        snapshot is this small (each cut adds its ghost layers' reads, and on a snapshot that fits
        one worker they cost more than the balance saves: docs/scale.md, "Fewer chunks when the
        snapshot fits one worker").
    bytes_per_particle : float, optional
        Peak bytes per particle read; default :data:`~snapcheck.scale.memory.BYTES_PER_PARTICLE_BOUND`,
        or ``measure(plan)`` when the bound would split the snapshot for the budget (a measured value,
        below the bound, can then give fewer chunks; where the bound fits in ``min_chunks`` chunks a
        measurement could not change them and is saved).
    measure : callable, optional
        ``measure(plan) -> bytes per particle`` (:func:`snapcheck.scale.measure.measure_bytes_per_particle`);
        the plan has its cell table and budget, not yet its chunks.
    linking_length : float, optional
        FoF linking length [pc]: the ghost width of ``fof_type``.
    ghost_margin : float
        Density ghost width over each owned cell's largest stored support.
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
        Check every member file's datasets first (:func:`snapcheck.io.rows.check_files`).
    grid : int or tuple of 3 int, optional
        Cut the cell grid into this many equal blocks per axis instead of bisecting by the budget
        (uniform boxes; the memory check is then not applied).
    table : CellTable, optional
        A cell table already made for this snapshot (default: :func:`~snapcheck.scale.cells.cell_table`).
    specs : bool
        The chunks run where each task receives its own part of the plan (:mod:`snapcheck.scale.specs`,
        Dask): the budget leaves room for the largest chunk's part instead of the whole table.

    Returns
    -------
    ChunkPlan

    Raises
    ------
    MissingFileError, CorruptDataError
        A member file is missing or unreadable, or ``/Cells`` does not describe the datasets (one
        line naming it), before any work.
    InvalidParameterError
        A limit below what the process holds already (the message gives the smallest that works).
    """
    if isinstance(snap, (str, bytes)) or hasattr(snap, "__fspath__"):
        snap = open_snapshot(snap)
    if check:
        check_files(snap.metadata)
    limit = parse_memory(memory_limit)
    budget = limit - int(baseline)
    _check_room(memory_limit, limit, budget, baseline)  # before the cell table is made (a binning pass)
    types = {name for name, info in snap.metadata.particle_types.items() if info.count and "coordinates" in info.fields}
    if density_type not in types:
        density_type = None
    if fof_type not in types:
        fof_type = None
    h_held = 0
    if table is None:
        # every gas smoothing length held for the chunks' owned rows where they fit (the table reads them
        # for its largest supports and the chunks for their starting h: read once instead of twice)
        snap, h_held = hold_smoothing_lengths(snap, (HELD_FRACTION if specs else H_HELD_FRACTION) * budget)
        # the smoothing lengths the table reads are kept for the sub-cell split (not read twice) while
        # planning, when they fit STORED_H_FRACTION of the budget (held ones are read from memory anyway)
        table = cell_table(snap, cells_per_side=cells_per_side, scratch=scratch,
                           keep_h=0.0 if h_held else STORED_H_FRACTION * budget)
        made = table
    else:
        made = None
    try:
        return _plan_table(snap, table, limit, budget, memory_limit, (min_chunks, min_chunks_if_fits),
                           bytes_per_particle, measure, linking_length, ghost_margin, density_type, fof_type,
                           baseline, grid, specs, h_held)
    except BaseException:
        if made is not None:  # a binning pass's files of a table nobody gets
            remove_scratch(made)
        raise
    finally:
        table.stored_h = None  # the plan's tables never carry them


def hold_smoothing_lengths(snap, most: float) -> tuple:
    """(``snap`` or a view of it whose gas set holds every stored smoothing length, bytes held).

    Held (read once, checked, :meth:`~snapcheck.io.ParticleSet.holding`) when they take at most
    ``most`` bytes (8 a row): the cell table reads every h for its cells' largest supports, and
    the chunks read their own rows' h as the density's starting guess; held, both take them from
    memory, the same values bit for bit, and each h is read once instead of twice.
    """
    info = snap.metadata.particle_types.get("gas")
    if info is None or not info.count or "smoothing_lengths" not in info.fields:
        return snap, 0
    gas = snap.gas
    try:
        if int(info.count) * gas.row_bytes(["smoothing_lengths"]) > most:
            return snap, 0
        held = gas.holding(["smoothing_lengths"])
    except (InvalidParameterError, KeyError):  # derived, not stored (a Gadget support): read as before
        return snap, 0
    return view_keeping_held(snap, {"gas": held}), held.held_bytes


def _plan_table(snap, table, limit, budget, memory_limit, min_chunks, bytes_per_particle, measure, linking_length,
                ghost_margin, density_type, fof_type, baseline, grid, specs, h_held=0) -> ChunkPlan:
    # where the chunks run on the whole plan, each process running them holds the cell table beside
    # its baseline (PLAN_COPIES x its arrays); with specs, a task holds its own part of it only
    # (reserved once the chunks are known: _fit_specs)
    held = 0 if specs else PLAN_COPIES * array_bytes(table)
    budget -= held
    _check_room(memory_limit, limit, budget, baseline, held)
    plan = ChunkPlan(snapshot=snap, table=table, chunks=[], bytes_per_particle=BYTES_PER_PARTICLE_BOUND,
                     memory_limit=limit, chunk_budget=int(budget), ghost_margin=float(ghost_margin),
                     linking_length=None if linking_length is None else float(linking_length),
                     density_type=density_type, fof_type=fof_type, table_bytes=int(held), specs=bool(specs),
                     held_bytes=int(h_held), h_held_bytes=int(h_held))
    if specs:
        plan = _plan(plan, budget, min_chunks, bytes_per_particle, measure, grid, memory_limit, baseline, held)
        return _fit_specs_held(plan, plan.min_chunks, grid)
    plan = _plan(plan, budget, min_chunks, bytes_per_particle, measure, grid, memory_limit, baseline, held)
    _keep_h_if_free(plan)
    return plan


def _keep_h_if_free(plan: ChunkPlan) -> None:
    """Keep a plan's held smoothing lengths (its chunks run in this process) only where every chunk has room beside them.

    The chunks were made for the whole budget (less any held positions); the h stay held, and the
    budget is less them, only when the largest chunk still fits: the same chunks either way, so
    holding them never adds a chunk (its ghost layers would read more than the h saved) nor turns a
    limit down. Otherwise they are released, and the chunks read their own rows' h.
    """
    if not plan.h_held_bytes:
        return
    if room_beside_chunks(plan, plan.h_held_bytes):
        plan.chunk_budget = int(plan.chunk_budget - plan.h_held_bytes)
    else:
        _release_h(plan)


def _release_h(plan: ChunkPlan) -> None:
    """Drop the held smoothing lengths only (the innermost holding of the density type's set); positions stay."""
    plan.snapshot[plan.density_type].release_held(innermost=True)
    plan.held_bytes, plan.h_held_bytes = plan.held_bytes - plan.h_held_bytes, 0


def _fewest_chunks(plan: ChunkPlan, budget: float, min_chunks: tuple) -> int:
    """``plan_chunks``'s ``min_chunks``, or its ``min_chunks_if_fits`` where the whole snapshot fits ``budget``."""
    many, if_fits = int(min_chunks[0]), min_chunks[1]
    if if_fits is None:
        return many
    whole = sum(int(tc.counts.sum()) for tc in plan.table.types.values()) * float(plan.bytes_per_particle)
    return int(if_fits) if whole <= budget else many


def _plan(plan, budget, min_chunks, bytes_per_particle, measure, grid, memory_limit, baseline, held) -> ChunkPlan:
    """The chunks of ``plan`` for ``budget``; ``min_chunks``: (min_chunks, min_chunks_if_fits) of :func:`plan_chunks`."""
    density_type = plan.density_type
    counts = min_chunks
    if bytes_per_particle is None and grid is None and density_type and measure is not None:
        min_chunks = plan.min_chunks = _fewest_chunks(plan, budget, counts)  # at the bound
        chunks = _bisect(plan, budget, min_chunks, max_chunks=max(1, min_chunks))
        if chunks is not None and all(c.counts for c in chunks):
            # no chunk was split for the budget: a measured value (<= the bound) gives the same chunks
            plan.chunks = chunks
            return plan
        bytes_per_particle = float(measure(plan))
        plan.measured = True
    if bytes_per_particle is not None:
        plan.bytes_per_particle = float(bytes_per_particle)
    elif not density_type:
        plan.bytes_per_particle = 200.0
    min_chunks = plan.min_chunks = _fewest_chunks(plan, budget, counts)
    if grid is not None:
        plan.chunks = _blocks(plan, grid)
        return plan
    neighbours = density_neighbours(plan)  # the density layers' cell pairs: for the estimates and the cuts
    estimates = cell_estimates(plan, neighbours=neighbours)
    heavy = estimates * plan.bytes_per_particle > budget
    if not heavy.any():
        plan.chunks = _bisect(plan, budget, min_chunks, neighbours=neighbours)
        if read_ratio(plan.chunks) <= READ_RATIO_TARGET:
            return plan
    del neighbours
    # cells too heavy for a chunk, or so coarse that whole ghost cells make chunks read much more
    # than they own: split them (one read of their positions) and plan again
    coarse = estimates * plan.bytes_per_particle > budget / COARSE_CELLS
    unsplit = (plan.table, plan.chunks)
    # the split cells' positions the split reads are kept for the chunks when they fit HELD_FRACTION of
    # the budget: where the chunks run on this process, the chunks' budget is then the rest; with specs
    # (Dask) this process holds them and each chunk's spec carries its own rows' (reserved by _fit_specs)
    refinement = Refinement(plan, np.flatnonzero(heavy | coarse), hold=HELD_FRACTION * budget)
    plan.table.stored_h = None  # the split has read what it needed of them: the rest of the plan runs without
    room = budget - (0 if plan.specs else refinement.held_bytes)
    table, estimates = refinement.grow(room)
    need = float(estimates.max(initial=0)) * plan.bytes_per_particle
    if need > room and refinement.held_bytes and not plan.specs:  # they leave a cell too little: read them instead
        refinement.release()
        room = budget
        table, estimates = refinement.grow(room)
        need = float(estimates.max(initial=0)) * plan.bytes_per_particle
    plan.table = table
    if need > budget:
        raise InvalidParameterError("memory_limit", memory_limit,
                                    _too_small(refinement.smallest_budget(need), baseline + held, plan.table))
    plan.chunks = _bisect(plan, room, min_chunks, neighbours=refinement.neighbours(plan.table))
    if refinement.held_bytes and not plan.specs:
        _hold_if_free(plan, refinement, budget, min_chunks)
    if not heavy.any() and read_ratio(plan.chunks) >= read_ratio(unsplit[1]):
        refinement.release()
        plan.table, plan.chunks = unsplit
        return plan
    positions = refinement.held_bytes  # (counted against the plan's own snapshot: taken before it is replaced)
    plan.snapshot, plan.held_bytes = refinement.snapshot, plan.h_held_bytes + positions
    if not plan.specs:  # (the smoothing lengths' share is taken by _keep_h_if_free, if they stay)
        plan.chunk_budget = int(plan.chunk_budget - positions)
    return plan


def _hold_if_free(plan: ChunkPlan, refinement: Refinement, budget: float, min_chunks: int) -> None:
    """Keep ``plan``'s held split positions only if the chunks they leave room for are no more than without them.

    ``plan`` has the table and chunks grown and bisected for the budget less the held bytes. The
    plan for the whole budget is made too; when it has fewer chunks, the held positions are
    released and it is taken: each chunk more adds its ghost layers' reads and its fixed time,
    which costs more than reading the split rows' positions again.
    """
    held_table, held_chunks = plan.table, plan.chunks
    table, _ = refinement.grow(budget)
    plan.table = table
    chunks = _bisect(plan, budget, min_chunks, neighbours=refinement.neighbours(table))
    if len(chunks) < len(held_chunks):
        refinement.release()
        plan.chunks = chunks
    else:
        plan.table, plan.chunks = held_table, held_chunks


def release_positions(plan: ChunkPlan) -> None:
    """Drop the columns ``plan``'s snapshot holds for its chunks: the split cells' positions (:data:`HELD_FRACTION`), the smoothing lengths.

    Later reads of them go to the files; the numbers do not change (the held values are the
    files', bit for bit). For a caller whose chunks are done (the gas chunks of an audit) before
    other work that is sized by the chunk budget.
    """
    if plan.held_bytes:
        plan.snapshot[plan.density_type].release_held()  # (the gathered stars' positions are the star stage's)
        if not plan.specs:  # the chunk budget was less them: later work sized by it has the room again
            plan.chunk_budget = int(plan.chunk_budget + plan.held_bytes)
        plan.held_bytes = plan.h_held_bytes = 0


def _chunk_cost(plan: ChunkPlan, chunk: Chunk) -> float:
    return (sum(chunk.estimate.values()) + sum(v for k, v in chunk.counts.items() if k not in chunk.estimate)) \
        * plan.bytes_per_particle


def room_beside_chunks(plan: ChunkPlan, nbytes: float) -> bool:
    """Whether ``nbytes`` held in the process fit beside the largest of ``plan``'s chunks within its chunk budget.

    For columns held for the chunks once the chunks are made: where they fit, the budget can be
    less them and every chunk still fits it (the same chunks, never one more).
    """
    largest = max((_chunk_cost(plan, c) for c in plan.chunks), default=0.0)
    return largest + float(nbytes) <= plan.chunk_budget


def _fit_specs(plan: ChunkPlan, min_chunks: int, grid) -> ChunkPlan:
    """Reserve the largest chunk's spec (and the shared header) in the budget; bisect again if a chunk then exceeds it.

    A task holds :data:`PLAN_COPIES` x its spec's arrays (received and unpickled) beside its work.
    Smaller chunks have smaller specs, so a few rounds settle.
    """
    budget = float(plan.chunk_budget)
    header = PLAN_COPIES * array_bytes(plan_header(plan))
    plan.__dict__.pop("_header", None)  # made again with the final chunks
    for _ in range(4):
        share = header + PLAN_COPIES * max((spec_bytes(plan, c) for c in plan.chunks), default=0)
        plan.table_bytes, plan.chunk_budget = int(share), int(budget - share)
        if grid is not None or all(_chunk_cost(plan, c) <= plan.chunk_budget for c in plan.chunks):
            break
        plan.chunks = _bisect(plan, plan.chunk_budget, min_chunks)
    return plan


def _fit_specs_held(plan: ChunkPlan, min_chunks: int, grid) -> ChunkPlan:
    """:func:`_fit_specs`, keeping the held columns only if the specs that carry them make no more chunks.

    Each spec carries its chunk's own held positions and smoothing lengths, and the held positions of
    its ghost layer's rows (:attr:`ChunkPlan.ghost_positions_held`), so the reserve for the largest
    spec grows with them and a chunk may then be cut again; where that gives more chunks than the
    specs without them, the ghost layers' positions are left out first, then the positions are
    released (the smoothing lengths, 8 B a row against 24, kept if the specs with them alone make no
    more chunks), then both, and the chunks read them (a chunk more costs its ghost layers' reads).
    """
    if not plan.held_bytes:
        return _fit_specs(plan, min_chunks, grid)
    chunks, budget = plan.chunks, plan.chunk_budget
    held_bytes = plan.held_bytes
    plan.held_bytes = 0  # the specs without held columns (chunk_spec sends them only when held_bytes)
    _fit_specs(plan, min_chunks, grid)
    without = (plan.chunks, plan.chunk_budget, plan.table_bytes)
    for ghosts in (True, False):  # each spec with its ghost layer's held positions too, then its own rows' alone
        plan.chunks, plan.chunk_budget, plan.held_bytes, plan.ghost_positions_held = chunks, budget, held_bytes, ghosts
        _fit_specs(plan, min_chunks, grid)
        if len(without[0]) >= len(plan.chunks):
            return plan
    if plan.h_held_bytes and plan.held_bytes > plan.h_held_bytes:  # the positions (the outermost holding) first
        plan.snapshot[plan.density_type].release_held(outermost=True)
        plan.chunks, plan.chunk_budget, plan.held_bytes = chunks, budget, plan.h_held_bytes
        _fit_specs(plan, min_chunks, grid)
        if len(without[0]) >= len(plan.chunks):
            return plan
    release_positions(plan)
    plan.chunks, plan.chunk_budget, plan.table_bytes = without
    plan.__dict__.pop("_header", None)
    return plan


PLAN_COPIES = 2.0
"""Resident memory a process running chunks holds for the plan, in units of its cell table's arrays
(:attr:`ChunkPlan.table_bytes` is this times them; with specs, this times a chunk's spec and the
shared header). Measured on a Dask worker with the 1e8-gas
benchmark snapshot's plan (102 MB of table arrays, 107 MB pickled): +169 MB when the plan was
scattered to it (the received frames and the unpickled arrays), +38 MB more once its cells'
nominal boxes were computed; 207 MB in all, 2.0x."""

STORED_H_FRACTION = 0.5
"""While planning, the gas smoothing lengths the cell table reads (8 bytes a row) are kept for the sub-cell
split when they take at most this share of the chunk budget (the plan runs before any chunk, so the
process then holds no chunk's work); the split then reads positions only."""

H_HELD_FRACTION = 0.05
"""Every gas smoothing length (8 bytes a row) is held while planning when they take at most this share of
the chunk budget, where the chunks run in this process, and kept for the chunks where the largest
chunk planned for the whole budget still fits beside them (the budget is then less them;
:func:`_keep_h_if_free`); with specs (Dask) the planning process holds them when they fit
:data:`HELD_FRACTION` of a worker's budget, each spec carries its own rows', and they are kept where
those specs make no more chunks (:func:`_fit_specs_held`). Read once instead of twice (the cell
table's largest supports, the chunks' starting h; :func:`hold_smoothing_lengths`). Above the share
(the 3e6-gas galaxy in a box at 500 MB: 24 MB of a 176 MB budget, 14 %) they are read twice."""

HELD_FRACTION = 0.2
"""The split cells' positions (24 bytes a row; the split reads them) are held for the chunks when they take at
most this share of the chunk budget. On a plan whose chunks run in this process (no specs) they are kept
only where the plan for the budget less them has no more chunks than the plan for the whole budget
(:func:`_hold_if_free`); the chunks then read no position of those rows again (owned or ghost). With
specs (Dask) the planning process holds them and each chunk's spec carries its own rows' positions
(:class:`~snapcheck.scale.specs.ChunkSpec`, reserved in the worker's budget with the spec), so a worker
reads again only its ghosts' positions, kept only where those specs make no more chunks
(:func:`_fit_specs_held`). Only the density type's positions are held (the gas chunks read them). On
the 3e6-gas galaxy in a box of benchmarks/bench_scale.py at 1 GB: held, the same 2 chunks, 1.27x the needed column bytes read instead of 1.65x, peak 0.82-0.84 GB. At
500 MB they would take 75 MB of a 176 MB budget (above this share): held at a share of 0.5 they made 25-31
chunks instead of 12, 1.47x read instead of 1.94x but 1.4x the time and a peak above the limit (the plan's
own temporaries beside them; docs/scale.md, eighth pass), so they are read again there."""

READ_RATIO_TARGET = 1.3
"""A plan of whole top-level cells whose chunks read more than this times the particles they own
(ghost cells) has its coarse cells split (:data:`COARSE_CELLS`) and is made again."""

COARSE_CELLS = 8
"""A top-level cell whose one-cell chunk needs more than 1/COARSE_CELLS of the budget is coarse: chunks
of such cells carry ghost layers of whole neighbouring cells as large as themselves."""


LIMIT_HEADROOM = 1.05
"""A refused limit's message names the smallest limit that works with this margin (the process's own
memory and a measured bytes per particle vary by a few per cent between runs)."""


def _check_room(memory_limit, limit: int, budget: float, baseline: float, held: float = 0.0) -> None:
    """Refuse a limit that leaves a chunk less than 10 % of it beside the process and the plan's table."""
    if budget >= 0.1 * limit:
        return
    table = f" and the plan's cell table ({held / 1e6:.0f} MB)" if held else ""
    raise InvalidParameterError("memory_limit", memory_limit,
                                f"leaves {budget / 1e6:.0f} MB for a chunk after the process's own "
                                f"{baseline / 1e6:.0f} MB{table}; the smallest limit that works is "
                                f"{format_bytes(smallest_limit(baseline + held))}")


def smallest_limit(baseline: float, chunk_bytes: float = 0.0) -> int:
    """The smallest memory limit [bytes] that leaves ``chunk_bytes`` for a chunk beside ``baseline``.

    At least what leaves 10 % of the limit for the chunks, with :data:`LIMIT_HEADROOM`, rounded up
    to 3 significant digits (as :func:`snapcheck.units.format_bytes` prints it).

    >>> smallest_limit(1_172_000_000)
    1370000000
    """
    need = max(float(baseline) / 0.9, float(baseline) + float(chunk_bytes), 1.0) * LIMIT_HEADROOM
    step = 10.0 ** (math.floor(math.log10(need)) - 2)
    return int(math.ceil(need / step) * step)


def _too_small(need: float, baseline: float, table) -> str:
    return (f"too small for this snapshot: its densest cell needs {format_bytes(need)} for a chunk, even split "
            f"up to {2 ** MAX_LEVELS}-fold per axis, beside the process's own {format_bytes(baseline)} (with the cell "
            "table); the smallest "
            f"limit that works is {format_bytes(smallest_limit(baseline, need))}")


def region_chunks(plan: ChunkPlan, region) -> ChunkPlan:
    """The plan restricted to the cells that overlap ``region`` (a :class:`~snapcheck.geometry.Region`; chunks renumbered from 0).

    Ghost layers are still taken from the whole cell table, so densities and FoF groups near the
    region's edge are those of the whole snapshot. Owned particles of a kept cell can lie outside
    the region: select them exactly with :meth:`Region.contains` on their positions.
    """
    table = plan.table
    keep = np.zeros(table.ncells, bool)
    for tc in table.types.values():
        has = tc.counts > 0
        keep[has] |= region.overlaps(tc.lo[has], tc.hi[has], plan.box)
    chunks = []
    for c in plan.chunks:
        cells = np.asarray(c.cells)[keep[c.cells]]
        if cells.size == 0:
            continue
        counts = {n: int(tc.counts[cells].sum()) for n, tc in table.types.items()}
        chunks.append(Chunk(index=len(chunks), lo=c.lo, hi=c.hi, cells=cells, counts=counts, estimate=c.estimate))
    return replace(plan, chunks=chunks)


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


def _bisect(plan: ChunkPlan, budget: float, min_chunks: int, max_chunks: int | None = None,
            neighbours=None) -> list | None:
    """Chunks by recursive bisection (largest estimated cost first) until every chunk fits ``budget``.

    ``max_chunks``: give up (None) as soon as more chunks than that would be needed. ``neighbours``:
    :func:`~snapcheck.scale.refine.density_neighbours` of ``plan``, when the caller has them.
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

    neighbours = density_neighbours(plan) if neighbours is None else neighbours

    def make(lo, hi, among):
        """The cells of ``among`` (sorted indices, a box's parent's cells) inside [lo, hi), their estimate and cost."""
        lo, hi = np.asarray(lo), np.asarray(hi)
        sub = ijk[among]
        cells = among[np.all((sub >= lo) & (sub < hi), axis=1)]
        est = chunk_estimate(plan, cells, neighbours)
        cost = (sum(est.values()) + sum(int(tc.counts[cells].sum()) for n, tc in table.types.items()
                                        if n not in est)) * plan.bytes_per_particle
        return cells, est, cost

    heap = []
    counter = 0
    lo0, hi0 = np.zeros(3, np.int64), table.dims.copy()
    cells, est, cost = make(lo0, hi0, np.arange(table.ncells))
    heapq.heappush(heap, (-cost, counter, tuple(lo0), tuple(hi0), cells, est))
    done = []
    while heap:
        neg, _, lo, hi, cells, est = heapq.heappop(heap)
        lo_a, hi_a = np.asarray(lo), np.asarray(hi)
        extent = hi_a - lo_a
        need = -neg > budget or (len(heap) + len(done) + 1) < min_chunks
        if need and max_chunks is not None and len(heap) + len(done) + 2 > max_chunks:
            return None
        if not need or extent.max() <= 1 or np.count_nonzero(total_counts[cells]) <= 1:
            done.append((lo, hi, cells, est))
            continue
        axis, cut = best_cut(ijk[cells] - lo_a, extent, total_counts[cells], ghost_counts[cells], reach[cells])
        mid = lo_a[axis] + cut
        left_hi = hi_a.copy()
        left_hi[axis] = mid
        right_lo = lo_a.copy()
        right_lo[axis] = mid
        for a, b in ((lo_a, left_hi), (right_lo, hi_a)):
            c, e, k = make(a, b, cells)  # a half's cells are among its parent's: no scan of the whole table
            if c.size == 0:  # a grid with sub-cells has boxes without cells
                continue
            counter += 1
            heapq.heappush(heap, (-k, counter, tuple(int(v) for v in a), tuple(int(v) for v in b), c, e))
    done.sort(key=lambda item: (item[0], item[1]))
    chunks = []
    for i, (lo, hi, cells, est) in enumerate(done):
        counts = {name: int(tc.counts[cells].sum()) for name, tc in table.types.items()}
        chunks.append(Chunk(index=i, lo=tuple(int(v) for v in lo), hi=tuple(int(v) for v in hi), cells=cells,
                            counts=counts, estimate=est))
    return chunks
