"""Each gas smoothing length read once, and fewer Dask chunks when the snapshot fits one worker (issue 29's reads).

On ``swift_multi`` (8 SWIFT members, 8^3 top-level cells, 2e5 gas):

* where every h fits ``plan.H_HELD_FRACTION`` of the budget (``plan.HELD_FRACTION`` with specs), the
  planner holds them: the cell table's largest supports and the chunks' starting h take them from
  memory, so the audit reads each h once instead of twice, for the same chunks and densities bit
  for bit; they stay held only where the largest chunk has room beside them (never a chunk more),
  and their release gives the room back; a spec carries its chunk's own rows' h;
* ``min_chunks_if_fits`` replaces ``min_chunks`` exactly where the whole snapshot fits one chunk's
  budget, and a Dask audit asks for one chunk per worker there (two elsewhere).
"""

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest
from snapcheck_testing.scale import LINK_PC, TIGHT

import snapcheck
import snapcheck.scale.plan as plan_mod
import snapcheck.scale.runner as runner_mod
from snapcheck.io.rows import READS, reset_read_stats
from snapcheck.options import AuditOptions
from snapcheck.scale import chunked_density, plan_chunks
from snapcheck.scale.engines import SerialEngine

BPP = 300.0
N_GAS = 200_000


def _h_reads() -> tuple:
    """(bytes of SmoothingLengths read in this process since the reset, bytes of the dataset)."""
    read = sum(v for (_, d), v in READS.read.items() if d == "/PartType0/SmoothingLengths")
    size = sum(v for (_, d), v in READS.needed.items() if d == "/PartType0/SmoothingLengths")
    return read, size


def _plan_and_densities(path, budget, engine=None, specs=False, min_chunks=1):
    reset_read_stats()
    plan = plan_chunks(snapcheck.open(path), budget, bytes_per_particle=BPP, linking_length=LINK_PC, specs=specs,
                       min_chunks=min_chunks)
    parts = chunked_density(plan, engine, tolerance=TIGHT, workers=1)
    return plan, parts, _h_reads()


def _same(a, b) -> None:
    assert len(a) == len(b)
    for p, q in zip(a, b, strict=True):
        assert np.array_equal(p.particle_ids, q.particle_ids) and np.array_equal(p.densities, q.densities)
        assert np.array_equal(p.stored_h, q.stored_h)


def test_held_smoothing_lengths_are_read_once_for_the_same_densities(swift_multi, monkeypatch):
    budget = 1_000_000_000  # 1.6 MB of h: held, and every chunk has room beside them
    held, parts, (read, size) = _plan_and_densities(swift_multi, budget, min_chunks=8)
    assert held.h_held_bytes == 8 * N_GAS and held.snapshot.gas.held_bytes >= held.h_held_bytes
    assert size == 8 * N_GAS and read == size  # the table's and the chunks' reads: one
    monkeypatch.setattr(plan_mod, "H_HELD_FRACTION", 0.0)
    plain, plain_parts, (plain_read, _) = _plan_and_densities(swift_multi, budget, min_chunks=8)
    assert plain.h_held_bytes == 0 and plain_read >= 2 * size  # the table's, then the chunks' (in spans)
    # the same chunks; the chunks run beside the h in this process: their budget is less them
    assert [c.cells.tolist() for c in held.chunks] == [c.cells.tolist() for c in plain.chunks]
    assert held.chunk_budget == plain.chunk_budget - held.h_held_bytes
    _same(parts, plain_parts)
    plan_mod.release_positions(held)  # the audit's release after the gas chunks: every held column dropped
    assert held.held_bytes == held.h_held_bytes == 0 and held.snapshot.gas.held_bytes == 0
    assert held.chunk_budget == plain.chunk_budget  # and the room given back to the passes after them


@pytest.mark.parametrize("megabytes", [33, 40, 48, 60, 67, 75])
def test_holding_smoothing_lengths_never_adds_a_chunk(swift_multi, monkeypatch, megabytes):
    """The chunks are made for the whole budget; the h stay held only where the largest chunk fits beside them."""
    held = plan_chunks(swift_multi, megabytes * 1_000_000, bytes_per_particle=BPP, linking_length=LINK_PC)
    monkeypatch.setattr(plan_mod, "H_HELD_FRACTION", 0.0)
    plain = plan_chunks(swift_multi, megabytes * 1_000_000, bytes_per_particle=BPP, linking_length=LINK_PC)
    assert [c.cells.tolist() for c in held.chunks] == [c.cells.tolist() for c in plain.chunks]
    if plan_mod.room_beside_chunks(plain, 8 * N_GAS):  # room beside the largest chunk: held
        assert held.h_held_bytes == 8 * N_GAS and held.chunk_budget == plain.chunk_budget - 8 * N_GAS
    else:  # none (40 and 67 MB here: 4 and 1 chunks, 6 and 2 with the budget less them): read again
        assert held.h_held_bytes == 0 and held.snapshot.gas.held_bytes == 0
        assert held.chunk_budget == plain.chunk_budget


def test_smoothing_lengths_above_their_share_are_read_twice(swift_multi, monkeypatch):
    monkeypatch.setattr(plan_mod, "H_HELD_FRACTION", 0.05)
    plan, _, (read, size) = _plan_and_densities(swift_multi, 20 * 8 * N_GAS - 1)  # 5 % is just below 1.6 MB
    assert plan.h_held_bytes == 0 and read >= 2 * size


def test_specs_carry_their_own_rows_smoothing_lengths(swift_multi):
    engine = SerialEngine(specs=True)  # each task's part of the plan pickled, as on Dask
    budget = 40_000 * BPP
    held, parts, (read, size) = _plan_and_densities(swift_multi, budget, engine, specs=True)
    assert held.h_held_bytes == 8 * N_GAS  # within HELD_FRACTION of the worker's budget: the driver holds them
    assert read == size
    with_h = plan_mod.plan_record(held)
    assert with_h["smoothing_lengths_held_bytes"] == 8 * N_GAS
    assert with_h["positions_held_bytes"] == held.held_bytes - held.h_held_bytes
    plan_mod.release_positions(held)
    reset_read_stats()
    again = chunked_density(held, engine, tolerance=TIGHT, workers=1)  # the same chunks, every h from the files
    assert _h_reads()[0] >= size  # (in spans: more than the dataset here)
    _same(parts, again)


def test_fewer_chunks_only_where_the_whole_snapshot_fits(swift_multi):
    whole = N_GAS * 1.1 * BPP  # the gas and its 10 % stars

    def chunks(budget, if_fits):
        plan = plan_chunks(swift_multi, int(budget), min_chunks=4, min_chunks_if_fits=if_fits, bytes_per_particle=BPP,
                           linking_length=LINK_PC)
        return len(plan.chunks), plan.min_chunks

    assert chunks(2 * whole, None) == (4, 4)
    assert chunks(2 * whole, 2) == (2, 2)
    assert chunks(0.9 * whole, 2)[1] == 4 and chunks(0.9 * whole, 2)[0] >= 4


def test_a_dask_audit_asks_one_chunk_per_worker_where_the_snapshot_fits(swift_multi, monkeypatch):
    asked = {}

    def plan_chunks_spy(snap, limit, **kwargs):
        asked.update(kwargs)
        return SimpleNamespace(memory_limit=0)

    monkeypatch.setattr(runner_mod, "plan_chunks", plan_chunks_spy)
    monkeypatch.setattr(runner_mod, "hold_star_positions", lambda snap, budget, region=None: (snap, 0))
    dask_like = SimpleNamespace(distributed=True, n_workers=3, plan_limit=lambda limit: limit,
                                baseline=lambda scope: 0)
    options = dataclasses.replace(AuditOptions(), min_chunks=1)
    runner_mod.plan_audit(snapcheck.open(swift_multi), options, dask_like)
    assert asked["min_chunks"] == 2 * 3 and asked["min_chunks_if_fits"] == 3
    runner_mod.plan_audit(snapcheck.open(swift_multi), options, SerialEngine())
    assert asked["min_chunks"] == 1 and asked["min_chunks_if_fits"] is None
