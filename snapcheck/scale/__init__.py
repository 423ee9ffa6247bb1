"""Bounded-memory and distributed runs: spatial chunks with ghost layers, on a serial loop or Dask.

Plan
    :func:`plan_chunks` (chunks of whole cells sized by a memory budget), :class:`ChunkPlan`,
    :class:`Chunk`, :func:`region_chunks`, :func:`cell_table`
Per-chunk work
    :func:`solve_chunk` (chunked SPH density of the owned gas), :func:`fof_chunk` and
    :func:`merge_fof` (FoF across chunks), :func:`boundary_cells`, :func:`read_chunk`
Engines
    :class:`SerialEngine`, :class:`DaskEngine`, :func:`map_chunks`, :func:`make_client`
    (``"local:4"``, ``"tcp://host:8786"``)
Drivers
    :func:`chunked_density`, :func:`chunked_fof`; the audit's :func:`snapcheck.scale.runner.run_chunked`

Lengths are physical pc. See docs/scale.md.
"""

from __future__ import annotations

from functools import partial

from .cells import CellTable, cell_table, ghost_cells
from .density import ChunkDensity, solve_chunk
from .engines import SERIAL, DaskEngine, SerialEngine, as_engine, make_client, map_chunks
from .fof import ChunkFoF, FoFGroups, boundary_cells, fof_chunk, merge_fof
from .ghosts import ChunkData, read_chunk
from .plan import Chunk, ChunkPlan, plan_chunks, region_chunks
from .specs import PlanTask

__all__ = [
    "CellTable", "Chunk", "ChunkData", "ChunkDensity", "ChunkFoF", "ChunkPlan", "DaskEngine", "FoFGroups",
    "SERIAL", "SerialEngine", "as_engine", "boundary_cells", "cell_table", "chunked_density", "chunked_fof",
    "fof_chunk", "ghost_cells", "make_client", "map_chunks", "merge_fof",
    "plan_chunks", "read_chunk", "region_chunks", "solve_chunk",
]


def _density_task(plan, h_min, workers, tolerance, chunk):
    return solve_chunk(plan, chunk, h_min=h_min, workers=workers, tolerance=tolerance)


def chunked_density(plan: ChunkPlan, engine=None, *, h_min=0.0, workers=None, tolerance=1e-4, progress=None) -> list:
    """:func:`solve_chunk` on every chunk; a list of :class:`ChunkDensity` in chunk order.

    Each holds the chunk's owned particles only; reduce them to partials inside your own chunk
    function (as the audit does) rather than keeping them all for a production-size snapshot.
    """
    eng = as_engine(engine)
    threads = workers if eng.threads is None else eng.threads
    try:
        return eng.map(PlanTask(partial(_density_task, plan, h_min, threads, tolerance)), plan.chunks, progress=progress,
                       desc="density")
    finally:
        if eng is not engine:
            eng.close()


def _fof_task(plan, boundary, members, workers, chunk):
    return fof_chunk(plan, chunk, boundary[chunk.index], members=members, workers=workers)


def chunked_fof(plan: ChunkPlan, engine=None, *, min_members: int = 1, members: bool = False, workers=None,
                progress=None):
    """FoF of ``plan.fof_type`` across all chunks: (:class:`FoFGroups`, list of :class:`ChunkFoF`)."""
    eng = as_engine(engine)
    threads = workers if eng.threads is None else eng.threads
    boundary = boundary_cells(plan)
    try:
        results = eng.map(PlanTask(partial(_fof_task, plan, boundary, members, threads)), plan.chunks, progress=progress,
                          desc="FoF")
    finally:
        if eng is not engine:
            eng.close()
    return merge_fof(results, min_members=min_members, boxsize=plan.box), results
