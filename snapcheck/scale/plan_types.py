"""The chunk plan's types: a :class:`Chunk` (a box of cells) and the :class:`ChunkPlan` that cuts a snapshot.

Kept apart from :mod:`snapcheck.scale.plan`, which makes plans, so that the modules a plan's
chunk tasks run (:mod:`snapcheck.scale.specs`, the ghost reads) need not import the planner.

Examples
--------
>>> import numpy as np
>>> c = Chunk(index=0, lo=(0, 0, 0), hi=(1, 1, 1), cells=np.array([0]), counts={"gas": 10}, estimate={"gas": 15})
>>> read_ratio([c])
1.5
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .cells import CellTable

__all__ = ["Chunk", "ChunkPlan", "plan_record", "read_ratio"]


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
    snapshot : Snapshot
        The snapshot (it pickles as its metadata: workers read their own rows).
    table : CellTable
    chunks : list of Chunk
    bytes_per_particle : float
        Peak memory of the per-chunk work per particle read (owned + ghost): measured, or the bound.
    memory_limit : int
        Bytes; ``chunk_budget`` is what a chunk may use (the limit minus the process baseline).
    ghost_margin : float
        Density ghost width = ghost_margin x each owned cell's largest stored support.
    linking_length : float or None
        FoF ghost width [pc] for ``fof_type``.
    measured : bool
        Whether ``bytes_per_particle`` was measured (False: the bound, or given).
    table_bytes : int
        Memory [bytes] every process running chunks holds for the plan, which the chunk budget
        leaves room for: :data:`snapcheck.scale.plan.PLAN_COPIES` times the cell table's arrays where the chunks run on
        the whole plan (this process); with ``specs`` (Dask), :data:`snapcheck.scale.plan.PLAN_COPIES` times the largest
        chunk's spec (:mod:`snapcheck.scale.specs`: its own cells and those its ghost layers reach)
        and the header every task shares.
    specs : bool
        Whether each chunk task receives its own spec instead of the whole plan (Dask).
    chunks_digest : str or None
        A chunk task's plan, which holds no chunks: the digest of the plan's chunks (checkpoints).
    min_chunks : int
        The fewest chunks the plan was cut into (``plan_chunks``'s ``min_chunks``, or its
        ``min_chunks_if_fits`` where the whole snapshot fits one chunk's budget).
    held_bytes : int
        Bytes of the gas columns the plan's snapshot holds for the chunks: the split cells' positions
        (:data:`snapcheck.scale.plan.HELD_FRACTION`) and every smoothing length
        (``h_held_bytes``, :data:`snapcheck.scale.plan.H_HELD_FRACTION`). Without specs
        ``chunk_budget`` is already less them (the chunks run in this process); with specs this
        process holds them and each chunk's spec carries its own rows' (reserved in ``table_bytes``).
    h_held_bytes : int
        The smoothing lengths' part of ``held_bytes``.
    ghost_positions_held : bool
        With specs: each spec also carries the held positions of its ghost layer's rows (read by its
        ghost candidates), not only of its own rows, where that makes no more chunks.
    """

    snapshot: object
    table: CellTable
    chunks: list
    bytes_per_particle: float
    memory_limit: int
    chunk_budget: int
    ghost_margin: float
    linking_length: float | None
    density_type: str | None
    fof_type: str | None
    measured: bool = False
    table_bytes: int = 0
    specs: bool = False
    chunks_digest: str | None = None
    held_bytes: int = 0
    min_chunks: int = 1
    h_held_bytes: int = 0
    ghost_positions_held: bool = True

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        for key in ("_spec_cells", "_header"):  # the driver's caches (snapcheck.scale.specs)
            state.pop(key, None)
        return state

    def __len__(self) -> int:
        return len(self.chunks)

    @property
    def box(self):
        """Periodic box sides [pc] (3,), or None for open boundaries."""
        return self.snapshot.box_pc

    def summary(self) -> dict:
        """Numbers for a report: chunks, cells, budget, bytes per particle, largest chunk, sub-cells."""
        est = [sum(c.estimate.values()) for c in self.chunks]
        return {"n_chunks": len(self.chunks), "cells": self.table.ncells, "cell_source": self.table.source,
                "memory_limit_bytes": self.memory_limit, "chunk_budget_bytes": self.chunk_budget,
                "bytes_per_particle": self.bytes_per_particle, "bytes_per_particle_measured": self.measured,
                "largest_chunk_particles": int(max(est, default=0)),
                "largest_chunk_bytes": int(max(est, default=0) * self.bytes_per_particle), **plan_record(self)}


def plan_record(plan: ChunkPlan) -> dict:
    """summary.json's engine entries about the plan: budget, bytes per particle, sub-cells, planned reads.

    ``split_cells``: top-level cells split into sub-cells (:mod:`snapcheck.scale.refine`),
    ``sub_cells``: how many; ``planned_read_ratio``: particles the chunks read (owned + ghosts, as
    planned at cell granularity) over the particles they own; ``chunk_specs``: whether each chunk
    task receives its own part of the plan (:mod:`snapcheck.scale.specs`, Dask);
    ``plan_bytes_reserved``: what the budget leaves for the plan in each process running chunks
    (:attr:`ChunkPlan.table_bytes`); ``positions_held_bytes``: the split cells' positions held for
    the chunks, ``smoothing_lengths_held_bytes`` the gas smoothing lengths (:attr:`ChunkPlan.held_bytes`).
    """
    table = plan.table
    level = table.level if table.level is not None else np.zeros(table.ncells, np.int64)
    return {"chunk_budget_bytes": int(plan.chunk_budget), "bytes_per_particle": round(float(plan.bytes_per_particle), 1),
            "bytes_per_particle_measured": bool(plan.measured),
            "split_cells": int(np.unique(table.top_of(np.flatnonzero(level > 0))).size),
            "sub_cells": int(np.count_nonzero(level > 0)), "planned_read_ratio": round(read_ratio(plan.chunks), 3),
            "chunk_specs": bool(plan.specs), "plan_bytes_reserved": int(plan.table_bytes),
            "positions_held_bytes": int(plan.held_bytes - plan.h_held_bytes),
            "smoothing_lengths_held_bytes": int(plan.h_held_bytes)}


def read_ratio(chunks) -> float:
    """Particles the chunks read as planned (owned + ghosts) over the particles they own (1 for no chunks)."""
    owned = sum(sum(c.counts.values()) for c in chunks)
    read = sum(sum(c.estimate.values()) + sum(v for k, v in c.counts.items() if k not in c.estimate) for c in chunks)
    return read / owned if owned else 1.0
