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
from .ghosts import load_check
from .memory import measure_peak, release_freed_memory
from .plan import Chunk, ChunkPlan
from .specs import LocalChunk, chunk_spec, plan_header

__all__ = ["sample_solve", "measure_bytes_per_particle", "measure_on", "sample_chunks", "measurer"]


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
    return measure_on(plan, work, small, chunk, parallel)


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


def measure_on(plan: ChunkPlan, work, small: Chunk, chunk: Chunk, parallel: bool = True) -> float:
    """Peak memory of ``work(plan, chunk)`` per particle read, after one unmeasured ``work(plan, small)``."""
    warm_up(parallel)  # numba compiles (or loads its cache) outside the measurement
    load_check()  # the ghost layers' bounds check too
    # the plan's state built on first use (row tables of the cells, open files) outside it too: in a
    # Dask worker the plan arrives without it, and building it counted 446 B per particle on the
    # 1e7 benchmark snapshot instead of the 212 B of the same sample measured again (3e7: 723 B)
    work(plan, small)
    result, peak = measure_peak(work, plan, chunk)
    n_read = max(1, int(getattr(result, "n_read", 0)) or sum(chunk.counts.values()))
    return peak / n_read


def _chunk_of(plan, cells) -> Chunk:
    """A chunk of ``cells`` (sorted) of ``plan``, outside the plan's own chunks (index -1)."""
    ijk = plan.table.ijk
    return Chunk(index=-1, lo=tuple(ijk[cells].min(axis=0)), hi=tuple(ijk[cells].max(axis=0) + 1), cells=cells,
                 counts={name: int(tcs.counts[cells].sum()) for name, tcs in plan.table.types.items()})


def _measure_and_release(header: ChunkPlan, spec, small: Chunk, work) -> float:
    """:func:`measure_on` as a one-thread Dask task on the sample's spec, its freed heap given back after it."""
    try:
        plan = spec.plan(header)
        return measure_on(plan, work, small, spec.chunk, parallel=False)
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
        spec = chunk_spec(plan, _chunk_of(plan, np.union1d(chunk.cells, small.cells)))
        table = spec.table
        sample = LocalChunk(index=-1, lo=chunk.lo, hi=chunk.hi, cells=table.local(chunk.cells), counts=chunk.counts,
                            estimate=chunk.estimate, global_cells=np.asarray(chunk.cells, np.int64))
        spec = replace(spec, chunk=sample)
        local_small = replace(small, cells=table.local(small.cells))
        future = engine.submit(_measure_and_release, plan_header(plan), spec, local_small,
                               partial(sample_solve, workers=1))
        plan.__dict__.pop("_header", None)  # the plan's chunks are not made yet
        if while_measuring is not None:
            try:
                while_measuring(plan)
            except BaseException:
                future.cancel()
                raise
        return future.result()

    return measure
