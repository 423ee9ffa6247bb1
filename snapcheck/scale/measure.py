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
from .memory import measure_peak
from .plan import Chunk, ChunkPlan

__all__ = ["sample_solve", "measure_bytes_per_particle", "measurer"]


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
    if plan.box is not None:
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


def measurer(engine, while_measuring=None):
    """``measure(plan) -> bytes per particle`` for :func:`snapcheck.scale.plan_chunks` on ``engine``.

    On Dask the sample runs as a task on one worker, with one thread, and ``while_measuring(plan)``
    runs on the driver meanwhile (driver work that needs only the cells, e.g. loading the clump
    stage's kernels); on the serial loop it runs here.
    """
    def measure(plan: ChunkPlan) -> float:
        if not engine.distributed:
            return measure_bytes_per_particle(plan, sample_solve)
        future = engine.submit(measure_bytes_per_particle, plan, partial(sample_solve, workers=1), parallel=False)
        if while_measuring is not None:
            try:
                while_measuring(plan)
            except BaseException:
                future.cancel()
                raise
        return future.result()

    return measure
