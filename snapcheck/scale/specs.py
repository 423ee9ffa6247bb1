"""Chunk specs: each chunk task gets its own part of the plan, not the whole cell table.

A Dask audit sends every chunk task the plan it works on. The whole plan holds the cell table:
with sub-cells (:mod:`snapcheck.scale.refine`) the split cells' arrays and a Morton code for every
row of each split cell, 413 MB of arrays for the 1e8-gas benchmark snapshot, more than a worker's
share of a 1 GB limit. A chunk reads only its own cells and the ghost cells near them, so a task
needs only those rows of the table:

* :func:`subset_table` is the table of some cells (their own ids ``0..n-1``, the plan's ids in
  ``ids``), with the split entries (row codes) of the split cells they lie in, and SWIFT's bounds
  of their top-level cells (the reads' checks);
* :func:`chunk_spec` is a chunk's :class:`ChunkSpec`: its own cells and every cell its ghost layers
  can reach, for :data:`SPEC_REACH` x the planned density layers and the FoF linking length;
* :class:`PlanTask` is a chunk function over the plan (``fn(item)``, the plan bound inside it):
  :meth:`PlanTask.common` is the function with the plan's header only (settings, the snapshot's
  metadata, no cell array), what every task shares; :meth:`PlanTask.payload` one item's spec.
  :func:`run_payload` runs the function on the spec's plan.

The ghost cells a task finds in its part are those it would find in the whole table
(:meth:`~snapcheck.scale.cells.CellTable.covers`), so every number is the same. A layer wider than
the part holds (a density re-solve whose supports grew beyond twice the planned layer) raises
:class:`SpecTooNarrow`; the engine makes that chunk's spec again for the wider layer and runs it
again (:func:`map_specs`).

Examples
--------
>>> import numpy as np
>>> compact_ints(np.array([0, 5, 70_000], np.int64)).dtype, compact_ints(np.array([2**40])).dtype
(dtype('int32'), dtype('int64'))
"""

from __future__ import annotations

import dataclasses
import functools
import pickle
import uuid
from dataclasses import dataclass

import numpy as np

from .cells import CellTable, TypeCells, ghost_cells
from .digests import chunks_digest, table_digest
from .memory import array_bytes
from .plan_types import Chunk, ChunkPlan

__all__ = ["SPEC_REACH", "ChunkSpec", "LocalChunk", "PlanTask", "SpecTooNarrow", "chunk_spec", "compact_ints",
           "map_specs", "run_payload", "spec_bytes", "subset_table", "plan_header", "bound_plan", "swap_plan"]

SPEC_REACH = 2.0
"""A chunk's spec holds every cell within this many times its planned density layers (``ghost_margin``
x each owned cell's largest stored support): a re-solve whose layer grows up to that finds its
ghosts in the spec; a wider one asks for a new spec (:class:`SpecTooNarrow`)."""

MAX_RESPECS = 8
"""How many times one chunk's spec is made again for a wider layer before the task fails."""


def compact_ints(a, floor=np.int32) -> np.ndarray:
    """``a`` in the smallest of ``floor``, int32, int64 that holds its values (a copy only when narrowed)."""
    a = np.asarray(a)
    if a.dtype.kind not in "iu" or a.size == 0:
        return a.astype(floor) if a.dtype.kind in "iu" else a
    lo, hi = int(a.min()), int(a.max())
    for t in (floor, np.int32, np.int64):
        info = np.iinfo(t)
        if info.min <= lo and hi <= info.max and np.dtype(t).itemsize <= a.dtype.itemsize:
            return a.astype(t, copy=False)
    return a


class SpecTooNarrow(Exception):
    """A chunk task asked for ghost cells beyond its spec: ``ptype``'s layer of ``width`` around its own cells.

    ``width``: one length [pc], or one per cell of the chunk (in the order of its cells).
    """

    def __init__(self, ptype: str, width):
        super().__init__(ptype, width)
        self.ptype, self.width = ptype, width

    def __str__(self) -> str:
        return f"the chunk's spec does not hold the {self.ptype} ghost layer of up to {np.max(self.width):.6g} pc"


@dataclass(frozen=True)
class LocalChunk(Chunk):
    """A chunk whose ``cells`` are ids of its spec's table; ``global_cells`` are the plan's (checkpoint digests)."""

    global_cells: np.ndarray | None = None


def subset_table(table: CellTable, cells) -> CellTable:
    """The table of ``cells`` of ``table`` (ids ``0..n-1`` in the order of the plan's ids, kept in ``ids``).

    With sub-cells, the top-level cell of every sub-cell is added, and each split cell's entry
    (its rows' codes) is kept with the sub-cells of it that are not in the part labelled ``n``
    (never read). Integers in the smallest dtype that holds them.
    """
    ids = np.unique(np.asarray(cells, dtype=np.int64))
    if table.top is not None:
        ids = np.union1d(ids, np.asarray(table.top, np.int64)[ids])
    n = ids.size
    top = None if table.top is None else compact_ints(np.searchsorted(ids, table.top[ids]))
    centres = None
    if table.centres is not None:  # SWIFT's centre of each cell's top-level cell (the reads' checks)
        centres = table.centres[ids if table.top is None else table.top[ids]]
    types = {}
    for name, tc in table.types.items():
        split = None
        if tc.split:
            split = {}
            for t in np.unique(np.asarray(table.top, np.int64)[ids]):
                entry = tc.split.get(int(t))
                if entry is None:
                    continue
                f, start, codes, starts, leaves = entry
                pos = np.minimum(np.searchsorted(ids, leaves), n - 1)
                mine = ids[pos] == leaves
                split[int(np.searchsorted(ids, t))] = (f, start, codes, starts, compact_ints(np.where(mine, pos, n)))
        types[name] = TypeCells(group=tc.group, counts=compact_ints(tc.counts[ids]), lo=tc.lo[ids], hi=tc.hi[ids],
                                files=None if tc.files is None else compact_ints(tc.files[ids]),
                                offsets=None if tc.offsets is None else compact_ints(tc.offsets[ids]),
                                cell_files=tc.cell_files, present=None if tc.present is None else tc.present[:, ids],
                                hmax=None if tc.hmax is None else tc.hmax[ids], checked_bounds=tc.checked_bounds,
                                split=split, top=top, ids=compact_ints(ids), global_cells=table.ncells)
    part = CellTable(dims=table.dims, origin=table.origin, size=table.size, ijk=compact_ints(table.ijk[ids]),
                     types=types, source=table.source, centres=centres, levels=table.levels,
                     level=None if table.level is None else compact_ints(table.level[ids], np.int16), top=top,
                     ids=types[next(iter(types))].ids if types else compact_ints(ids))
    digest = getattr(table, "_snapcheck_digest", None)
    if digest is not None:  # checkpoint records carry the whole table's digest
        object.__setattr__(part, "_snapcheck_digest", digest)
    return part


def _reach(plan: ChunkPlan, cells: np.ndarray, wider: dict | None) -> dict:
    """The widths a chunk's spec is made for, ptype -> [(kind, width)]: is made for: the density layers x SPEC_REACH, the linking length."""
    table, out = plan.table, {}
    d = plan.density_type
    if d in table.types and table.types[d].hmax is not None:
        out.setdefault(d, []).append(("cells", SPEC_REACH * plan.ghost_margin * table.types[d].hmax[cells]))
    if plan.fof_type in table.types and plan.linking_length:
        out.setdefault(plan.fof_type, []).append(("box", float(plan.linking_length)))
    for ptype, width in (wider or {}).items():
        if np.ndim(width) == 0:
            out.setdefault(ptype, []).append(("box", SPEC_REACH * float(width)))
        else:
            w = SPEC_REACH * np.asarray(width, dtype=np.float64)
            kinds = out.setdefault(ptype, [])
            old = [k for k in kinds if k[0] == "cells"]
            if old:
                kinds.remove(old[0])
                w = np.maximum(w, old[0][1])
            kinds.append(("cells", w))
    return out


def _spec_cells(plan: ChunkPlan, cells: np.ndarray, reach: dict) -> np.ndarray:
    parts = [cells]
    for ptype, kinds in reach.items():
        for kind, width in kinds:
            w = width if kind == "box" else np.maximum(width, 1e-9)
            parts.append(ghost_cells(plan.table, cells, ptype, w, plan.box, indexed=True))
    return np.unique(np.concatenate(parts))


@dataclass
class ChunkSpec:
    """One chunk's part of a plan: its cells in its own table (:func:`subset_table`), what its task receives.

    ``held``: ptype -> [(rows, {column: values}), ...], the columns of the chunk's own rows that the
    driver's plan holds (the split cells' positions, :data:`snapcheck.scale.plan.HELD_FRACTION`;
    the smoothing lengths, :data:`snapcheck.scale.plan.H_HELD_FRACTION`), and the held positions of
    its density ghost cells' rows (:attr:`~snapcheck.scale.plan_types.ChunkPlan.ghost_positions_held`),
    one pair per holding, read and checked there once: the task takes them from here instead of
    reading them again.
    """

    chunk: LocalChunk
    table: CellTable
    held: dict = dataclasses.field(default_factory=dict)

    def plan(self, header: ChunkPlan) -> ChunkPlan:
        """The plan the chunk's task works on: ``header`` (:func:`plan_header`) with this part of the table."""
        plan = dataclasses.replace(_process_header(header), table=self.table, chunks=[])
        if self.held:
            snap = plan.snapshot
            sets = {}
            for name, parts in self.held.items():
                held = snap[name]
                for rows, values in parts:  # one holding per column set of the driver's (positions, h)
                    held = held.holding(list(values), rows, values)
                sets[name] = held
            plan = dataclasses.replace(plan, snapshot=snap.view(particle_sets=sets))
        return plan


def _held_rows(plan: ChunkPlan, cells: np.ndarray):
    """(the density type's set in the plan's snapshot, its rows in ``cells``), or None where the plan holds nothing.

    Only the density type's: what the gas chunks read (another type's holding is the driver's own).
    """
    name = plan.density_type
    if not plan.held_bytes or name not in plan.table.types:
        return None
    return plan.snapshot[name], plan.table.types[name].rows(cells)


def _ghost_positions(plan: ChunkPlan, cells: np.ndarray, spec_cells: np.ndarray):
    """(``"coordinates"``, the density type's rows of the chunk's density ghost cells): the ghost rows whose held positions a spec carries.

    The ghost cells of the chunk's first layer (``ghost_margin`` x each owned cell's largest stored
    support, :func:`~snapcheck.scale.density.solve_chunk`'s), within the spec's cells: their rows'
    positions are read (the candidates of :func:`~snapcheck.scale.ghosts.read_chunk`), their
    smoothing lengths not (the owned rows' only). A wider layer asked again reads the rest from the
    files. None without such cells.
    """
    name = plan.density_type
    tc = plan.table.types.get(name) if name else None
    if tc is None or tc.hmax is None:
        return None
    widths = np.maximum(tc.hmax[cells] * plan.ghost_margin, 1e-9)
    ghosts = np.intersect1d(ghost_cells(plan.table, cells, name, widths, plan.box, indexed=True),
                            np.asarray(spec_cells, np.int64))
    ghosts = np.setdiff1d(ghosts, cells)
    if ghosts.size == 0:
        return None
    return "coordinates", tc.rows(ghosts)


def _held_args(plan: ChunkPlan, cells: np.ndarray, spec_cells):
    """(the held set, the rows of ``cells``, the ghost rows' ``more``) of :meth:`~snapcheck.io.ParticleSet.held_part`, or None."""
    got = _held_rows(plan, cells)
    if got is None:
        return None
    more = None if spec_cells is None or not plan.ghost_positions_held else _ghost_positions(plan, cells, spec_cells)
    return (*got, more)


def _held_part(plan: ChunkPlan, cells: np.ndarray, spec_cells=None) -> dict:
    """Per particle type, [(rows, values), ...] of the columns the plan's snapshot holds at the rows of ``cells`` (none: {}).

    ``spec_cells``: the spec's cells (:func:`_spec_cells`); the held positions of their other rows (the
    ghost layer's) are carried too.
    """
    got = _held_args(plan, cells, spec_cells)
    parts = got[0].held_part(*got[1:]) if got is not None else []
    return {plan.density_type: parts} if parts else {}


def _held_part_bytes(plan: ChunkPlan, cells: np.ndarray, spec_cells=None) -> int:
    """Bytes of :func:`_held_part` of ``cells`` (its arrays: values and rows), without copying the values."""
    got = _held_args(plan, cells, spec_cells)
    return 0 if got is None else int(got[0].held_part_bytes(*got[1:]))


def chunk_spec(plan: ChunkPlan, chunk: Chunk, wider: dict | None = None, held: bool = True) -> ChunkSpec:
    """The spec of ``chunk`` of ``plan``: its cells, the cells its layers reach and their split cells' codes.

    ``wider``: ptype -> a width (one, or one per cell of the chunk) the spec must hold as well
    (:class:`SpecTooNarrow`). Specs without ``wider`` are kept with the plan (made once).
    ``held``: with the held columns of the chunk's rows (:attr:`ChunkSpec.held`); False leaves them out.
    """
    cells, reach, hit = _spec_hit(plan, chunk, wider)
    table = subset_table(plan.table, hit)
    local = np.searchsorted(table.ids, cells)
    table.owned = local
    table.complete = reach
    ch = LocalChunk(index=chunk.index, lo=chunk.lo, hi=chunk.hi, cells=local, counts=chunk.counts,
                    estimate=chunk.estimate, global_cells=cells)
    return ChunkSpec(chunk=ch, table=table, held=_held_part(plan, cells, hit) if held else {})


def _spec_hit(plan: ChunkPlan, chunk: Chunk, wider=None) -> tuple:
    """(the chunk's cells, the widths its spec covers, the plan's cells of its spec: :func:`_spec_cells`), kept with the plan."""
    cache = plan.__dict__.setdefault("_spec_cells", {})
    cells = np.asarray(chunk.cells, dtype=np.int64)
    key = (id(plan.table), chunk.index, cells.size, int(cells[0]) if cells.size else -1)
    reach = _reach(plan, cells, wider)
    hit = None if wider else cache.get(key)
    if hit is None:
        hit = _spec_cells(plan, cells, reach)
        if not wider:
            cache[key] = hit
    return cells, reach, hit


def spec_bytes(plan: ChunkPlan, chunk: Chunk) -> int:
    """Bytes of the arrays of ``chunk``'s spec (:func:`~snapcheck.scale.memory.array_bytes`): a task's share of the plan.

    Its held values counted, not copied (the plan sizes every chunk's spec, in several rounds).
    """
    cells, _, hit = _spec_hit(plan, chunk)
    return array_bytes(chunk_spec(plan, chunk, held=False)) + _held_part_bytes(plan, cells, hit)


def plan_header(plan: ChunkPlan) -> ChunkPlan:
    """``plan`` without its cell table and chunks: what every chunk task shares (made once per plan)."""
    hit = plan.__dict__.get("_header")
    if hit is None:
        if plan.table is not None:
            table_digest(plan)  # cached on the table: a part's records carry it
        hit = dataclasses.replace(plan, table=None, chunks=[], chunks_digest=chunks_digest(plan))
        hit.__dict__["_token"] = uuid.uuid4().hex  # which header a task's process has unpickled already
        plan.__dict__["_header"] = hit
    return hit


_HEADERS: dict = {}  # token -> the first copy of a plan header this process unpickled
_KEEP_HEADERS = 4


def _process_header(header: ChunkPlan) -> ChunkPlan:
    """The copy of ``header`` this process received first: its snapshot's caches (units, box) are kept across tasks.

    Every task unpickles its own copy of the header (a few kB); a fresh copy's unit registry makes
    each unit conversion cost milliseconds until it has cached them (measured: 39 ms a call of
    the snapshot's box).
    """
    token = header.__dict__.get("_token")
    if token is None:
        return header
    hit = _HEADERS.get(token)
    if hit is None:
        while len(_HEADERS) >= _KEEP_HEADERS:
            _HEADERS.pop(next(iter(_HEADERS)))
        hit = _HEADERS[token] = header
    return hit


def _find_plan(obj, found: list) -> None:
    if isinstance(obj, ChunkPlan):
        if not any(p is obj for p in found):
            found.append(obj)
    elif isinstance(obj, functools.partial):
        _find_plan(obj.func, found)
        for a in (*obj.args, *obj.keywords.values()):
            _find_plan(a, found)
    elif isinstance(obj, PlanTask):
        _find_plan(obj.fn, found)
    elif isinstance(obj, (tuple, list)):
        for a in obj:
            _find_plan(a, found)


def _swap(obj, old, new):
    """``obj`` with ``old`` (a plan) replaced by ``new`` inside partials, tuples and lists."""
    if obj is old:
        return new
    if isinstance(obj, functools.partial):
        return functools.partial(_swap(obj.func, old, new), *(_swap(a, old, new) for a in obj.args),
                                 **{k: _swap(v, old, new) for k, v in obj.keywords.items()})
    if isinstance(obj, PlanTask):
        return _swap(obj.fn, old, new)
    if isinstance(obj, tuple):
        return tuple(_swap(a, old, new) for a in obj)
    if isinstance(obj, list):
        return [_swap(a, old, new) for a in obj]
    return obj


def bound_plan(fn) -> ChunkPlan:
    """The one plan bound inside ``fn`` (partials, tuples, lists, a :class:`PlanTask`)."""
    found: list = []
    _find_plan(fn, found)
    if len(found) != 1:
        raise ValueError(f"a chunk function over a plan binds one plan, not {len(found)}")
    return found[0]


def swap_plan(fn, old: ChunkPlan, new: ChunkPlan):
    """``fn`` with the plan ``old`` bound inside it replaced by ``new``."""
    return _swap(fn, old, new)


class PlanTask:
    """A chunk function ``fn(item)`` over a plan bound inside it (``functools.partial``), sent as header + specs.

    ``item``: a :class:`~snapcheck.scale.plan.Chunk` of the plan, or a tuple whose first entry is one.
    Called here, it runs on the whole plan; on an engine that ships chunks (Dask), each task gets
    :meth:`common` and its item's :meth:`payload`, and :func:`run_payload` runs it on the spec.
    """

    def __init__(self, fn):
        self.fn = fn.fn if isinstance(fn, PlanTask) else fn
        found: list = []
        _find_plan(self.fn, found)
        if len(found) != 1:
            raise ValueError(f"a PlanTask's function binds one plan, not {len(found)}")
        self.plan = found[0]

    def __call__(self, item):
        """``fn(item)`` on the whole plan."""
        return self.fn(item)

    def common(self) -> PlanTask:
        """The function with the plan's header (:func:`plan_header`) in place of the plan: what every task shares."""
        header = plan_header(self.plan)
        out = PlanTask.__new__(PlanTask)
        out.fn, out.plan = _swap(self.fn, self.plan, header), header
        return out

    def payload(self, item, wider: dict | None = None) -> tuple:
        """(spec, item with the spec's local chunk) of one item (``wider``: see :func:`chunk_spec`)."""
        chunk = item[0] if isinstance(item, tuple) else item
        spec = chunk_spec(self.plan, chunk, wider)
        local = (spec.chunk, *item[1:]) if isinstance(item, tuple) else spec.chunk
        return spec, local


def run_payload(common: PlanTask, payload: tuple):
    """``common``'s function on one item's spec (in the task's process)."""
    spec, item = payload
    return _swap(common.fn, common.plan, spec.plan(common.plan))(item)


def map_specs(task: PlanTask, items, *, roundtrip: bool = True) -> list:
    """``[task(item) for item in items]`` the way a Dask engine runs them, in this process (tests, checks).

    Each item runs on its spec alone (``roundtrip``: the common part and the payload pickled and
    unpickled first, as a worker receives them), with the same requests for wider specs.
    """
    common = task.common()
    out = []
    for item in items:
        wider: dict = {}
        for _ in range(MAX_RESPECS + 1):
            payload = task.payload(item, wider or None)
            c, p = (pickle.loads(pickle.dumps((common, payload), protocol=5)) if roundtrip else (common, payload))
            try:
                out.append(run_payload(c, p))
                break
            except SpecTooNarrow as exc:
                wider[exc.ptype] = exc.width
        else:
            raise RuntimeError("a chunk's spec kept being too narrow")
    return out
