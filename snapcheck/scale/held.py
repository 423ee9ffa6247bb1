"""The star columns of a chunked audit's star passes, read once per process when they are few.

The chunked star side (:mod:`snapcheck.scale.stars`: counts, the ID-keyed subsample and the
shrinking-sphere steps of the centre, the face-on sums and images of the map) and the clump stage
(:func:`snapcheck.scale.runner.clump_members`: the FoF pass, the members passes, the per-halo star
pass) each read the stars of the chunks again: on the 3e6-gas galaxy in a box at 500 MB (3e5
stars, 12 chunks) the star positions were read 13.6 times, their masses 12.5 and IDs 8.7 times.
When the columns those passes read (:func:`held_columns`: positions, masses, IDs and the stored
birth time or scale factor of the formed-star rule) of the rows they can read (:func:`held_rows`)
fit :data:`HELD_FRACTION` of the plan's chunk budget, :func:`hold_stars` reads them once and
gives the passes a plan whose snapshot's stars take them from memory
(:meth:`snapcheck.io.ParticleSet.holding`): every pass gets the same arrays, bit for bit, in the same
order, so every number is the one of the passes over the files. Other columns (velocities, birth
densities...) are read from the files as before. Otherwise, or where the passes run as tasks on
other processes (Dask with at least :data:`~snapcheck.scale.stars.DRIVER_ROWS` stars), nothing is
held and the passes read chunk by chunk. In either case the FoF pass also gives the counts and the
centre's subsample (:func:`snapcheck.scale.stars.side_partials`); read from the files, the members
passes read only the member rows the FoF pass recorded (:func:`snapcheck.scale.runner.candidate_caps`),
and the image pass maps the face-on pass's stars (at 1e8 gas serially, 1e7 stars: 2.0x their
bytes, 5.3x before).

With the stars held, the FoF pass also keeps each chunk's owned IDs and local labels (16 bytes a
star) for the members passes, which then do not run the chunks' FoF again (the same labels).

**On Dask workers** (:class:`WorkerHeld`, where the passes run as tasks: at least
:data:`~snapcheck.scale.stars.DRIVER_ROWS` stars): each chunk's star passes run on one worker
(:meth:`~snapcheck.scale.engines.DaskEngine.pinned`), which reads that chunk's held columns over its
own cells and its FoF ghost layer (:func:`chunk_rows`) on the chunk's first pass and keeps them for
its later passes (:func:`worker_held`), when every worker's share fits :data:`WORKER_HELD_FRACTION` of
the chunk budget (the star passes run after the gas chunks, each on one chunk's stars). A worker
that dies loses what it held; its chunks' tasks run elsewhere and read the files, the same arrays.

Memory: the held columns live only during the star stage and the star map, after the gas chunks,
and the clump stage's batches (:func:`snapcheck.scale.batches.batch_rows`, up to the whole chunk
budget) are cut smaller by what is held and by those labels (:func:`batch_budget`), so the stage
stays within the budget the gas chunks had. :func:`release` drops the columns once the map is drawn.

>>> import os, tempfile
>>> import numpy as np, unyt
>>> import snapcheck
>>> from snapcheck.io.write import write_swift
>>> from snapcheck.scale import plan_chunks
>>> from snapcheck.scale.batches import batch_rows
>>> rng = np.random.default_rng(1)
>>> path = os.path.join(tempfile.mkdtemp(), "snap_0000.hdf5")
>>> gas = {"coordinates": unyt.unyt_array(rng.uniform(0, 10, (2000, 3)), "kpc"),
...        "masses": unyt.unyt_array(np.full(2000, 1e5), "Msun"),
...        "smoothing_lengths": unyt.unyt_array(np.full(2000, 0.9), "kpc"), "particle_ids": np.arange(2000) + 1}
>>> stars = {"coordinates": unyt.unyt_array(rng.uniform(0, 10, (300, 3)), "kpc"),
...          "masses": unyt.unyt_array(np.full(300, 1e5), "Msun"), "particle_ids": np.arange(300) + 5000}
>>> _ = write_swift(path, boxsize=10 * unyt.kpc, gas=gas, stars=stars, cells=4, nfiles=2)
>>> snap = snapcheck.open(path)
>>> plan = plan_chunks(snap, "1GB", grid=2, linking_length=25.0, bytes_per_particle=300.0)
>>> held_columns(snap.stars), held_bytes(plan, snap.stars)     # 40 bytes a star
(['coordinates', 'masses', 'particle_ids'], 12000)
>>> held = hold_stars(plan, snap.stars)
>>> held.snapshot.stars.held_bytes, batch_rows(plan) - batch_rows(batch_budget(held))   # 12000 B + 300 labels
(12000, 28)
>>> release(held); held.snapshot.stars.held_bytes
0
"""

from __future__ import annotations

import dataclasses
import uuid
from functools import partial

import numpy as np

from ..stages.clumps import has_birth_times
from .cells import ghost_cells
from .memory import release_freed_memory
from .specs import PlanTask, bound_plan, swap_plan

__all__ = ["HELD_FRACTION", "HELD_COLUMNS", "INDEX_BYTES", "LABEL_BYTES", "WORKER_HELD_FRACTION", "WorkerHeld", "batch_budget",
           "chunk_rows", "drop_worker_held", "held_bytes", "held_columns", "held_rows", "hold_stars", "release",
           "stars_are_held", "worker_held", "worker_held_bytes"]

HELD_FRACTION = 0.4
"""The share of the plan's chunk budget the held star columns may take (40 bytes a star without birth
times, 48 with: 1.5e6-1.8e6 stars at a 177 MB budget, 4.5e6 at 446 MB). They are held after the gas
chunks, whose budget is then free; the clump batches take the rest (:func:`batch_budget`). On the
tiled 3e7-gas benchmark serially at 1 GB (3e6 stars, 120 MB of a ~570 MB budget): the needed column
bytes read 1.128x instead of 1.36x (the star columns once instead of 4-5 times), the same 57 s, the
clump stage's peak 0.83 GB instead of 0.77 (docs/scale.md, ninth pass); 0.1 before."""

HELD_COLUMNS = ("coordinates", "masses", "particle_ids")
"""The stored star columns every star pass reads (with the stored birth key of :func:`held_columns`)."""


def held_columns(stars) -> list:
    """The stored columns of ``stars`` the star passes read: :data:`HELD_COLUMNS` and the formed-star rule's birth key."""
    stored = [n for n in stars.field_names if n not in stars.derived]
    names = [n for n in HELD_COLUMNS if n in stored]
    if has_birth_times(stars):
        names += [k for k in ("birth_times", "birth_scale_factors") if k in stored][:1]
    return names


def held_rows(plan, region=None):
    """The star rows the passes can read (:class:`~snapcheck.io.rows.Rows`; None: every row).

    Without a region, every star; with one, the stars of the plan's (region) cells and of the cells
    within a linking length of them (the FoF ghost layers read from the whole table).
    """
    if region is None:
        return None
    tc = plan.table.types["stars"]
    cells = np.unique(np.concatenate([np.asarray(c.cells, np.int64) for c in plan.chunks] or [np.zeros(0, np.int64)]))
    cells = cells[tc.counts[cells] > 0]
    if plan.linking_length:
        cells = np.union1d(cells, ghost_cells(plan.table, cells, "stars", float(plan.linking_length), plan.box))
    return tc.rows(cells)


def held_bytes(plan, stars, region=None) -> int:
    """Bytes :func:`hold_stars` would hold for ``plan`` (0: no star cells in the plan)."""
    if "stars" not in plan.table.types:
        return 0
    rows = held_rows(plan, region)
    n = len(stars) if rows is None else len(rows)
    return n * stars.row_bytes(held_columns(stars))


def hold_stars(plan, stars, region=None):
    """``plan`` with its snapshot's stars held (:func:`held_columns` of :func:`held_rows`), or None when they do not fit.

    They fit when :func:`held_bytes` is at most :data:`HELD_FRACTION` of the chunk budget. The
    plan returned shares the cells and chunks; only its snapshot differs (a view whose ``stars``
    read the held columns from memory; it pickles as the plain snapshot).
    """
    need = held_bytes(plan, stars, region)
    if need == 0 or need > HELD_FRACTION * plan.chunk_budget or not held_columns(stars):
        return None
    snap = plan.snapshot
    held = snap.stars.holding(held_columns(stars), held_rows(plan, region))
    return dataclasses.replace(plan, snapshot=snap.view(particle_sets={"stars": held}))


LABEL_BYTES = 16
"""Bytes a held star costs the clump stage beside its columns: its ID and local FoF label, kept from the
FoF pass for the members passes (:func:`snapcheck.scale.runner.clump_members`)."""


def stars_are_held(plan) -> bool:
    """Whether ``plan``'s snapshot holds star columns (:func:`hold_stars`)."""
    return "stars" in plan.table.types and plan.snapshot.stars.held_bytes > 0


def batch_budget(plan):
    """``plan`` with the chunk budget less what its held stars take (:func:`hold_stars`): what the clump batches are sized by.

    What is held: the columns, and :data:`LABEL_BYTES` a star of FoF labels kept for the members
    passes. :func:`snapcheck.scale.batches.batch_rows` of it is the member stars per batch: the held
    stars and one batch's catalogue then fit the budget together.
    """
    if not stars_are_held(plan):
        return plan
    stars = plan.snapshot.stars
    held = stars.held_bytes
    held += LABEL_BYTES * (held // max(1, stars.row_bytes(held_columns(stars))))
    return dataclasses.replace(plan, chunk_budget=max(0, int(plan.chunk_budget) - held))


def release(plan) -> None:
    """Drop the star columns ``plan``'s snapshot holds (:func:`hold_stars`); nothing for another plan."""
    if plan is not None and "stars" in plan.table.types:
        plan.snapshot.stars.release_held()


# ----------------------------------------------------------------------------------------------
# on Dask workers: each chunk's stars held by the worker its star passes run on
WORKER_HELD_FRACTION = 0.8
"""The share of the chunk budget a Dask worker may hold of its chunks' star columns (:class:`WorkerHeld`):
the star passes run after the gas chunks, one chunk's stars at a time, and peaked at most 40 MB above
their start at 1e8 gas (1e7 stars on 2 workers of 1 GB: 5.5e6 held rows, 310 MB each of a 446 MB
budget with the index, :data:`INDEX_BYTES`; docs/scale.md, "Seventh pass (Dask)")."""

INDEX_BYTES = 16
"""Bytes a held row costs beside its columns: :class:`~snapcheck.io.rows.HeldReader`'s sorted row key and
its place in the held arrays (two int64)."""

_WORKER: dict = {"token": None, "sets": {}, "bytes": 0}  # this process's held chunks: (token, index) -> ParticleSet


def chunk_rows(plan, chunk):
    """The star rows a chunk's passes read (:class:`~snapcheck.io.rows.Rows`): its own cells and the cells of its FoF ghost layer."""
    tc = plan.table.types["stars"]
    cells = np.asarray(chunk.cells, np.int64)
    if plan.linking_length and plan.fof_type == "stars":
        cells = np.union1d(cells, ghost_cells(plan.table, cells, "stars", float(plan.linking_length), plan.box))
    return tc.rows(cells[tc.counts[cells] > 0])


def worker_held(plan, chunk, token: str, budget: int):
    """``plan`` whose snapshot's stars hold the chunk's :func:`chunk_rows` (read on this process's first call), or ``plan``.

    Kept in this process under (``token``, chunk index) for the chunk's later passes, while this
    process holds at most ``budget`` bytes of them (beyond that the chunk reads the files, as
    without holding); a new ``token`` drops the earlier one's.
    """
    if "stars" not in plan.table.types or not len(plan.snapshot.stars):
        return plan
    if _WORKER["token"] != token:
        drop_worker_held()
        _WORKER["token"] = token
    key = (token, int(chunk.index))
    got = _WORKER["sets"].get(key)
    if got is None:
        stars = plan.snapshot.stars
        rows = chunk_rows(plan, chunk)
        if not len(rows) or _WORKER["bytes"] + len(rows) * (stars.row_bytes(held_columns(stars)) + INDEX_BYTES) > budget:
            return plan
        held = stars.holding(held_columns(stars), rows)
        got = _WORKER["sets"][key] = plan.snapshot.view(particle_sets={"stars": held})
        _WORKER["bytes"] += held.held_bytes + INDEX_BYTES * len(rows)
    return dataclasses.replace(plan, snapshot=got)


def worker_held_bytes() -> int:
    """Bytes of star columns this process holds for chunks (:func:`worker_held`), with their rows' index (:data:`INDEX_BYTES`)."""
    return int(_WORKER["bytes"])


def drop_worker_held(token: str | None = None) -> int:
    """Drop the chunks' star columns this process holds (of ``token`` only, if given); the bytes dropped."""
    if token is not None and _WORKER["token"] != token:
        return 0
    n = int(_WORKER["bytes"])
    for snap in _WORKER["sets"].values():
        snap.stars.release_held()
    _WORKER.update(token=None, sets={}, bytes=0)
    release_freed_memory()
    return n


def _held_call(token: str, budget: int, fn, item):
    """``fn(item)`` on its plan with the chunk's stars held in this process (:func:`worker_held`)."""
    plan = bound_plan(fn)
    chunk = item[0] if isinstance(item, tuple) else item
    held = worker_held(plan, chunk, token, budget)
    return fn(item) if held is plan else swap_plan(fn, plan, held)(item)


class WorkerHeld:
    """A Dask engine for a plan's star passes: each chunk's passes on one worker, which holds its stars between them.

    ``engine``: a :class:`~snapcheck.scale.engines.DaskEngine`; ``plan``: the plan of the passes.
    :meth:`fits` says whether the heaviest worker's share of the chunks' star columns
    (:func:`chunk_rows`, chunks placed largest first on the least loaded worker) fits
    :data:`WORKER_HELD_FRACTION` of the chunk budget. :meth:`map` runs a chunk function as
    :meth:`DaskEngine.map` does, each task pinned to its chunk's worker and run on the held
    columns; other attributes are the engine's. :meth:`release` drops the columns on every worker.
    """

    def __init__(self, engine, plan):
        self.engine, self.plan, self.token = engine, plan, uuid.uuid4().hex
        self.budget = int(WORKER_HELD_FRACTION * plan.chunk_budget)
        stars = plan.snapshot.stars
        row = stars.row_bytes(held_columns(stars)) + INDEX_BYTES if held_columns(stars) else 0
        need = {c.index: len(chunk_rows(plan, c)) * row for c in plan.chunks}
        workers = engine.worker_addresses()
        load = {w: 0 for w in workers}
        self.placement = {}
        for index in sorted(need, key=lambda i: (-need[i], i)):
            if not workers:
                break
            w = min(workers, key=lambda a: (load[a], a))
            self.placement[index] = w
            load[w] += need[index]
        self.largest = max(load.values(), default=0)
        self.pinned = engine.pinned(self.placement)

    @property
    def gas_engine(self):
        """The engine itself, for passes over the gas (no star held for them)."""
        return self.engine

    def fits(self) -> bool:
        """Whether the heaviest worker's held share fits the budget (and there are workers and star columns)."""
        return bool(self.placement) and 0 < self.largest <= self.budget

    def __getattr__(self, name):
        return getattr(self.engine, name)

    def map(self, fn, items, **kw) -> list:
        """``engine.map`` with chunk functions over the plan run on each chunk's held stars, on its worker."""
        if isinstance(fn, PlanTask) and fn.plan is self.plan:
            return self.pinned.map(PlanTask(partial(_held_call, self.token, self.budget, fn.fn)), items, **kw)
        return self.engine.map(fn, items, **kw)

    def release(self) -> dict:
        """Drop the held columns in every process of the engine (``{"driver": bytes, "workers": [bytes...]}``)."""
        return self.engine.everywhere(drop_worker_held, self.token)
