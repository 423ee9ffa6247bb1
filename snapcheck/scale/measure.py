"""Bytes per particle, measured: the peak memory of a chunk's density solve on a sample of the snapshot.

A plan needs the peak memory of a chunk's work per particle it reads. The bound
:data:`~snapcheck.scale.memory.BYTES_PER_PARTICLE_BOUND` is safe; when it would split the snapshot
for the budget, the chunked audit measures the value instead (:func:`measurer`): on this process
for the serial loop, as a task on one worker for Dask (the processes the budget is for, whose
kernels are already loaded), while the driver does other work.
"""

from __future__ import annotations

from dataclasses import replace
from functools import partial

import numpy as np

from .density import solve_chunk
from .engines import warm_up
from .memory import BYTES_PER_PARTICLE_BOUND, measure_peak, release_freed_memory
from .plan import Chunk, ChunkPlan
from .specs import LocalChunk, chunk_spec, plan_header

__all__ = ["FIT_GROWTH", "FIT_SHARE", "TABLE_BYTES_PER_CELL", "sample_solve", "measure_bytes_per_particle",
           "measure_on", "per_particle", "fit_sample", "sample_chunks", "measurer"]


def sample_solve(plan: ChunkPlan, chunk: Chunk, workers: int | None = None):
    """The chunked density of every particle of ``chunk`` without a ghost layer: the plan's default measured work.

    Every particle read is a target (each carries the solver's per-target arrays as well as the
    inputs and the tree, the most a particle read can cost), so its peak per particle read bounds
    a chunk's, whose ghosts are inputs only; without ghosts (a negligible layer, no wider retry)
    the sample costs only its own particles' solve (~0.4 s for the 86,000 particles of the densest
    cell of the 1e6 benchmark snapshot, instead of 1.5 s with its 290,000 ghosts).
    """
    return solve_chunk(replace(plan, ghost_margin=1e-9), chunk, h_min=0.0, max_rounds=0, workers=workers)


def measure_bytes_per_particle(plan: ChunkPlan, work, sample: int = 40_000, parallel: bool = True) -> float:
    """Peak memory of ``work(plan, chunk)`` per particle read, on a sample chunk of ~``sample`` particles.

    The sample chunk is grown cell by cell around the densest cell of ``plan.density_type``.
    ``parallel``: warm up the multi-threaded kernels too (False in a one-thread Dask worker).

    The work runs once on the sample's smallest cell first, unmeasured, so that what the plan and
    the process build on first use (cell row tables, open files; a Dask worker receives the plan
    without them) is not counted as the sample's: that is what grows with the snapshot's cells,
    not with the particles read. The sample must still not be much smaller than ~40,000
    particles: the solve's own fixed costs are then amortised.
    """
    small, chunk = sample_chunks(plan, sample)
    return measure_on(plan, work, small, chunk, parallel, larger=fit_sample(plan, chunk))


def sample_chunks(plan: ChunkPlan, sample: int = 40_000) -> tuple:
    """(the sample's smallest cell, the sample) as chunks of ``plan`` (index -1): see :func:`measure_bytes_per_particle`."""
    t = plan.density_type or next(iter(plan.table.types))
    tc = plan.table.types[t]
    c0 = int(np.argmax(tc.counts))
    ijk = plan.table.ijk
    d = np.abs(ijk - ijk[c0])
    if plan.box is not None:
        d = np.minimum(d, plan.table.dims - d)
    order = np.lexsort((np.arange(len(ijk)), d.max(axis=1)))
    total = np.cumsum(tc.counts[order])
    k = int(np.searchsorted(total, min(sample, total[-1]))) + 1
    cells = np.sort(order[:k])
    held = cells[tc.counts[cells] > 0]
    small = np.asarray([held[np.argmin(tc.counts[held])] if held.size else cells[0]])
    if held.size == 1:  # the sample is one cell: warm up on the smallest cell of each member file it is in, not on it again
        small = _smallest_in_files(tc, held[0])
    return _chunk_of(plan, small), _chunk_of(plan, cells)


FIT_GROWTH = 4.0
"""The second sample of a large cell table holds about this many times the first one's particles."""

TABLE_BYTES_PER_CELL = 16.0
"""A chunk's work allocates temporaries over every cell of the table (masks and indices of the ghost
search and the row layout): 13 B a cell measured on the 1e8-gas benchmark's 512,000 cells (a fixed
8.4 MB of a one-cell sample's 24.5 MB peak), rounded up. Where that is more than :data:`FIT_SHARE` of a
sample's peak at the bound, a second sample tells the fixed part from the part per particle."""

FIT_SHARE = 0.05
"""The share of the first sample's peak (at the bound) above which the table's fixed part is fitted (:func:`fit_sample`)."""


def fit_sample(plan: ChunkPlan, chunk: Chunk) -> Chunk | None:
    """A second, larger sample for :func:`per_particle`, or None where the table's fixed part is negligible.

    ``chunk`` (the first sample, :func:`sample_chunks`) grown by the same rule to about
    :data:`FIT_GROWTH` times its particles of ``plan.density_type``, at most a third of the
    budget at the bound; None when the table is small (:data:`TABLE_BYTES_PER_CELL` x cells below
    :data:`FIT_SHARE` of the first sample at the bound) or the grown sample is not at least twice
    the first.
    """
    t = plan.density_type or next(iter(plan.table.types))
    n0 = int(chunk.counts.get(t, 0))
    if n0 == 0 or TABLE_BYTES_PER_CELL * plan.table.ncells < FIT_SHARE * n0 * BYTES_PER_PARTICLE_BOUND:
        return None
    want = min(FIT_GROWTH * n0, plan.chunk_budget / (3.0 * BYTES_PER_PARTICLE_BOUND))
    if want < 2 * n0:
        return None
    _, larger = sample_chunks(plan, int(want))
    return larger if larger.counts.get(t, 0) >= 2 * n0 else None


def _smallest_in_files(tc, cell: int) -> np.ndarray:
    """The smallest occupied cell of each member file holding rows of ``cell`` (sorted cell ids; ``cell`` if none smaller).

    The warm-up of a one-cell sample: the same files opened (and their first-use state built) at the
    cost of a few particles, where warming up on the sample itself solved the densest cell twice
    (246,549 particles, 0.8 s, on the 3e6-gas galaxy in a box of ``benchmarks/bench_scale.py``).
    """
    has = np.flatnonzero(tc.counts > 0)
    if tc.files is not None:  # SWIFT: a cell's rows are in one member
        groups = [has[tc.files[has] == tc.files[cell]]]
    elif tc.present is not None:  # a binning pass: the members holding the cell
        groups = [has[tc.present[f, has]] for f in np.flatnonzero(tc.present[:, cell])]
    else:
        groups = [np.asarray([cell])]
    out = {int(g[np.argmin(tc.counts[g])]) for g in groups if g.size}
    return np.asarray(sorted(out) or [cell], np.int64)


def measure_on(plan: ChunkPlan, work, small: Chunk, chunk: Chunk, parallel: bool = True,
               larger: Chunk | None = None) -> float:
    """Peak memory of ``work(plan, chunk)`` per particle read, after one unmeasured ``work(plan, small)``.

    ``larger`` (:func:`fit_sample`): also measured, and the two peaks give the fixed part of a
    chunk's peak apart from the part per particle (:func:`per_particle`).
    """
    warm_up(parallel)  # numba compiles (or loads its cache) outside the measurement, the ghost rows' check too
    # the plan's state built on first use (row tables of the cells, open files) outside it too: in a
    # Dask worker the plan arrives without it, and building it counted 446 B per particle on the
    # 1e7 benchmark snapshot instead of the 212 B of the same sample measured again (3e7: 723 B)
    work(plan, small)
    result, peak = measure_peak(work, plan, chunk)
    n_read = _n_read(result, chunk)
    if larger is None:
        return peak / n_read
    big_result, big_peak = measure_peak(work, plan, larger)
    return per_particle(peak, n_read, big_peak, _n_read(big_result, larger), plan.chunk_budget)


def _n_read(result, chunk) -> int:
    return max(1, int(getattr(result, "n_read", 0)) or sum(chunk.counts.values()))


def per_particle(peak: float, n: int, big_peak: float, n_big: int, budget: float) -> float:
    """Bytes per particle read for the plan, from the peaks [bytes] of samples of ``n`` and ``n_big`` particles read.

    A chunk's peak is a fixed part F (temporaries over every cell of the table,
    :data:`TABLE_BYTES_PER_CELL`) plus p per particle read. The two samples give both, and the
    plan's value is p (1 + F / ``budget``): a chunk whose estimate fits the budget then has room
    for its F too, within F^2 / budget. On the 1e8-gas benchmark's 512,000 cells a one-cell sample
    of 86,496 particles measured 283.8 B as peak / n, and 428,499 particles 206.0 B: F is 8.4 MB
    and p 186.5 B; counted per particle, F made the plan's chunks a third smaller than they need
    be. Never more than the smaller sample's own ratio; that ratio when the fit is not usable
    (p or F not positive: noise).

    >>> round(per_particle(8.4e6 + 186.5 * 86_496, 86_496, 8.4e6 + 186.5 * 428_499, 428_499, 386e6), 1)
    190.6
    >>> per_particle(200 * 1000, 1000, 210 * 4000, 4000, 1e8)  # F < 0 (noise): the sample's own ratio
    200.0
    """
    alone = peak / max(1, n)
    if n_big <= n:
        return alone
    p = (big_peak - peak) / (n_big - n)
    fixed = peak - p * n
    if p <= 0 or fixed <= 0:
        return alone
    return min(alone, p * (1.0 + fixed / max(float(budget), 1.0)))


def _chunk_of(plan, cells) -> Chunk:
    """A chunk of ``cells`` (sorted) of ``plan``, outside the plan's own chunks (index -1)."""
    ijk = plan.table.ijk
    return Chunk(index=-1, lo=tuple(ijk[cells].min(axis=0)), hi=tuple(ijk[cells].max(axis=0) + 1), cells=cells,
                 counts={name: int(tcs.counts[cells].sum()) for name, tcs in plan.table.types.items()})


def _local(table, chunk: Chunk) -> LocalChunk:
    """``chunk`` of the whole plan as a chunk of the spec ``table`` (its cells renumbered, its global ids kept)."""
    return LocalChunk(index=-1, lo=chunk.lo, hi=chunk.hi, cells=table.local(chunk.cells), counts=chunk.counts,
                      estimate=chunk.estimate, global_cells=np.asarray(chunk.cells, np.int64))


def _measure_and_release(header: ChunkPlan, spec, small: Chunk, work, larger=None) -> float:
    """:func:`measure_on` as a one-thread Dask task on the sample's spec, its freed heap given back after it."""
    try:
        plan = spec.plan(header)
        return measure_on(plan, work, small, spec.chunk, parallel=False, larger=larger)
    finally:
        release_freed_memory()


def measurer(engine, while_measuring=None):
    """``measure(plan) -> bytes per particle`` for :func:`snapcheck.scale.plan_chunks` on ``engine``.

    On Dask the sample runs as a task on one worker, with one thread, and ``while_measuring(plan)``
    runs on the driver meanwhile (driver work that needs only the cells, e.g. loading the clump
    stage's kernels); on the serial loop it runs here. The worker receives the sample's part of the
    plan (:mod:`snapcheck.scale.specs`), not the table: one spec that holds both the sample and its
    unmeasured warm-up cells (:func:`sample_chunks`; the warm-up of a one-cell sample is the
    smallest cell of each member file the sample is in, which the sample's own spec need not hold:
    its task failed with ``SpecTooNarrow`` on the 3e7 tiled benchmark).
    """
    def measure(plan: ChunkPlan) -> float:
        if not engine.distributed:
            return measure_bytes_per_particle(plan, sample_solve)
        small, chunk = sample_chunks(plan)
        larger = fit_sample(plan, chunk)
        every = np.union1d(chunk.cells, small.cells if larger is None else np.union1d(small.cells, larger.cells))
        spec = chunk_spec(plan, _chunk_of(plan, every))
        table = spec.table
        spec = replace(spec, chunk=_local(table, chunk))
        local_small = replace(small, cells=table.local(small.cells))
        future = engine.submit(_measure_and_release, plan_header(plan), spec, local_small,
                               partial(sample_solve, workers=1), None if larger is None else _local(table, larger))
        plan.__dict__.pop("_header", None)  # the plan's chunks are not made yet
        if while_measuring is not None:
            try:
                while_measuring(plan)
            except BaseException:
                future.cancel()
                raise
        return future.result()

    return measure
