"""Bounded-memory and distributed runs: spatial chunks with ghost layers, on a serial loop or Dask.

Plan
    :func:`plan_chunks` (chunks of whole cells sized by a memory budget), :class:`ChunkPlan`,
    :class:`Chunk`, :func:`parse_memory`
Per-chunk work
    :func:`solve_chunk` (chunked SPH density of the owned gas), :func:`fof_chunk` and
    :func:`merge_fof` (FoF across chunks), :func:`boundary_cells`, :func:`read_chunk`
Engines
    :func:`map_chunks` (serial loop or Dask), :func:`make_client` (``"local:4"``, ``"tcp://host:8786"``)
Drivers
    :func:`chunked_density`, :func:`chunked_fof`
Region
    :func:`make_region`, :func:`region_chunks` (the chunks' cells overlapping a sphere or box)

See docs/scale.md.
"""

from __future__ import annotations

from functools import partial

from .density import ChunkDensity, solve_chunk
from .engines import engine_name, make_client, map_chunks
from .fof import ChunkFoF, FoFGroups, boundary_cells, fof_chunk, merge_fof
from .ghosts import ChunkData, ghost_cells, read_chunk
from .plan import Chunk, ChunkPlan, parse_memory, plan_chunks
from .read import SnapshotSource, check_members
from .region import Region, make_region, region_chunks

__all__ = [
    "Chunk",
    "ChunkData",
    "ChunkDensity",
    "ChunkFoF",
    "ChunkPlan",
    "FoFGroups",
    "Region",
    "SnapshotSource",
    "boundary_cells",
    "check_members",
    "chunked_density",
    "chunked_fof",
    "engine_name",
    "fof_chunk",
    "ghost_cells",
    "make_client",
    "make_region",
    "map_chunks",
    "merge_fof",
    "parse_memory",
    "plan_chunks",
    "read_chunk",
    "region_chunks",
    "solve_chunk",
]


def _density_task(plan, h_min, workers, tolerance, chunk):
    return solve_chunk(plan, chunk, h_min=h_min, workers=workers, tolerance=tolerance)


def chunked_density(plan: ChunkPlan, engine=None, *, h_min=0.0, workers=None, tolerance=1e-4, progress=None) -> list:
    """:func:`solve_chunk` on every chunk; a list of :class:`ChunkDensity` in chunk order.

    Each holds the chunk's owned particles only; reduce them to partials inside your own chunk
    function (as the audit does) rather than keeping them all for a production-size snapshot.
    """
    if engine is not None and engine != "serial" and workers is None:
        workers = 1
    return map_chunks(partial(_density_task, plan, h_min, workers, tolerance), plan.chunks, engine, progress=progress,
                      desc="density")


def _fof_task(plan, boundary, members, workers, chunk):
    return fof_chunk(plan, chunk, boundary[chunk.index], members=members, workers=workers)


def chunked_fof(plan: ChunkPlan, engine=None, *, min_members: int = 1, members: bool = False, workers=None,
                progress=None):
    """FoF of ``plan.fof_type`` across all chunks: (:class:`FoFGroups`, list of :class:`ChunkFoF`)."""
    if engine is not None and engine != "serial" and workers is None:
        workers = 1
    boundary = boundary_cells(plan)
    results = map_chunks(partial(_fof_task, plan, boundary, members, workers), plan.chunks, engine,
                         progress=progress, desc="FoF")
    return merge_fof(results, min_members=min_members, boxsize=plan.source.box), results
