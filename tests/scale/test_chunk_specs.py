"""Chunk specs (issue 29): a chunk task receives its own part of the plan, and gives the whole plan's numbers.

The plan here has many split cells (the sub-cell plan of test_sub_cells.py: 20,000 particles read
per chunk at 300 B each); each chunk's task payload (the shared header and its spec, pickled as
Dask sends them) must be far below the whole table's, and the numbers of the chunks run on their
specs (pickled and unpickled, as a worker receives them; and on a 2-worker LocalCluster) must equal
those of the chunks run on the whole plan, and the in-memory ones.
"""

from __future__ import annotations

import pickle
from functools import partial

import numpy as np
import pytest
from snapcheck_testing.scale import LINK_PC

import snapcheck
from snapcheck.scale import chunked_density, chunked_fof, plan_chunks
from snapcheck.scale.engines import SerialEngine
from snapcheck.scale.memory import array_bytes

BPP = 300.0
BUDGET = int(20_000 * BPP)


@pytest.fixture(scope="module")
def split_plan(swift_multi):
    # ghost_margin 1: the stale supports of the sparse region then need a wider layer (conftest)
    return plan_chunks(swift_multi, BUDGET, bytes_per_particle=BPP, linking_length=LINK_PC, ghost_margin=1.0)


def _task(plan):
    from snapcheck.scale import _density_task
    from snapcheck.scale.specs import PlanTask

    return PlanTask(partial(_density_task, plan, 0.0, 1, 1e-4))


def test_a_chunk_task_receives_its_own_part_of_the_plan_not_the_whole_table(split_plan):
    """Each payload (header + spec, pickled) is a small fraction of the table with sub-cells; its arrays too."""
    table = split_plan.table
    assert split_plan.summary()["split_cells"] >= 10 and len(split_plan) >= 8
    whole = len(pickle.dumps(table, protocol=5))
    task = _task(split_plan)
    common = len(pickle.dumps(task.common(), protocol=5))
    assert common < 0.05 * whole  # the header: settings and the snapshot's metadata (50 kB here), no cell array
    sizes = [len(pickle.dumps(task.payload(c), protocol=5)) for c in split_plan.chunks]
    assert max(sizes) < 0.3 * whole and np.median(sizes) < 0.2 * whole  # 26 % and 15 % here (8^3 top-level cells)
    # every array counted once (array_bytes), as the budget counts them
    shares = [array_bytes(task.payload(c)[0]) for c in split_plan.chunks]
    assert max(shares) < 0.3 * array_bytes(table)
    # the row codes of only the split cells a chunk reads: fewer than every split cell's
    spec = task.payload(split_plan.chunks[0])[0]
    split_here = {t for tc in spec.table.types.values() for t in (tc.split or {})}
    split_all = {t for tc in table.types.values() for t in (tc.split or {})}
    assert 0 < len(split_here) < len(split_all)


def test_a_dask_plan_reserves_the_largest_spec_instead_of_the_table(swift_multi):
    """With specs the budget leaves PLAN_COPIES x the largest chunk's spec (and the header), not x the table."""
    from snapcheck.scale.plan import PLAN_COPIES
    from snapcheck.scale.specs import spec_bytes

    plan = plan_chunks(swift_multi, BUDGET, bytes_per_particle=BPP, linking_length=LINK_PC, specs=True)
    share = max(spec_bytes(plan, c) for c in plan.chunks)
    assert plan.specs and PLAN_COPIES * share <= plan.table_bytes < 0.5 * PLAN_COPIES * array_bytes(plan.table)
    assert plan.chunk_budget == BUDGET - plan.table_bytes
    cost = max((sum(c.estimate.values()) + sum(v for k, v in c.counts.items() if k not in c.estimate)) * BPP
               for c in plan.chunks)
    assert cost <= plan.chunk_budget


def test_chunks_on_their_specs_equal_chunks_on_the_whole_plan(split_plan, swift_reference):
    """Density and FoF of every chunk on its spec alone (pickled as a worker gets it) are bit for bit the whole plan's."""
    whole = chunked_density(split_plan, "serial", workers=1)
    parts = chunked_density(split_plan, SerialEngine(specs=True), workers=1)
    assert len(whole) == len(parts) == len(split_plan)
    for a, b in zip(whole, parts, strict=True):
        assert np.array_equal(a.particle_ids, b.particle_ids)
        assert np.array_equal(a.densities, b.densities, equal_nan=True)
        assert np.array_equal(a.smoothing_lengths, b.smoothing_lengths) and a.n_read == b.n_read
        assert a.redone == b.redone
    assert sum(d.redone for d in whole) > 0  # the stale supports of the sparse region take the wider layer
    g1, _ = chunked_fof(split_plan, "serial", min_members=5)
    g2, _ = chunked_fof(split_plan, SerialEngine(specs=True), min_members=5)
    assert np.array_equal(g1.count, g2.count) and np.array_equal(g1.mass, g2.mass)
    assert np.array_equal(g1.centre, g2.centre) and np.array_equal(g1.min_id, g2.min_id)
    # and the in-memory density (tolerance 1e-4 here: the solver's path differs by up to that)
    ids = np.concatenate([d.particle_ids for d in parts])
    rho = np.concatenate([d.densities for d in parts])[np.argsort(ids)]
    tight = swift_reference["tight"].densities.to_value("Msun/pc**3")[np.argsort(swift_reference["ids"])]
    np.testing.assert_allclose(rho, tight, rtol=5e-4)


def _gas_reads(dataset: str) -> int:
    from snapcheck.io.rows import READS

    return sum(v for (_, d), v in READS.read.items() if d == f"/PartType0/{dataset}")


def test_chunks_on_specs_take_their_own_held_positions_from_the_spec(swift_multi, monkeypatch):
    """The planning process holds the split cells' positions; each spec carries its chunk's own: not read again."""
    import snapcheck.scale.plan as plan_mod
    from snapcheck.io.rows import reset_read_stats
    from snapcheck.scale.plan import PLAN_COPIES
    from snapcheck.scale.specs import spec_bytes

    def specs_plan(fraction):
        monkeypatch.setattr(plan_mod, "HELD_FRACTION", fraction)
        return plan_chunks(swift_multi, 4 * BUDGET, bytes_per_particle=BPP, linking_length=LINK_PC, specs=True)

    plain, held = specs_plan(0.0), specs_plan(0.9)
    assert plain.held_bytes == 0 and held.held_bytes > 0
    gas_held = held.snapshot.gas.held_bytes
    assert gas_held == held.held_bytes and held.snapshot.stars.held_bytes == 0  # only what the gas chunks read
    assert held.h_held_bytes == 8 * 200_000 and plain.h_held_bytes == 0  # every h (under the 0.9 share) and positions
    gas_held -= held.h_held_bytes  # the positions
    assert [c.cells.tolist() for c in held.chunks] == [c.cells.tolist() for c in plain.chunks]
    # the worker's budget reserves each spec with its positions; the held ones are not taken from it
    assert held.table_bytes >= PLAN_COPIES * max(spec_bytes(held, c) for c in held.chunks) > plain.table_bytes
    # the size counted without copying the held values is the size of the spec made with them
    assert [spec_bytes(held, c) for c in held.chunks] == [array_bytes(_task(held).payload(c)[0]) for c in held.chunks]
    assert held.chunk_budget == 4 * BUDGET - held.table_bytes
    spec = _task(held).payload(held.chunks[0])[0]
    (h_rows, h_values), (rows, values) = spec.held["gas"]  # the smoothing lengths' holding first, then the positions'
    assert values["coordinates"].shape == (len(rows), 3) and len(rows) > 0
    assert h_values["smoothing_lengths"].shape == (len(h_rows),) and len(h_rows) == held.chunks[0].counts["gas"]
    reset_read_stats()
    a = chunked_density(plain, SerialEngine(specs=True), workers=1)  # each task's common part and spec pickled
    x_plain, m_plain = _gas_reads("Coordinates"), _gas_reads("Masses")
    reset_read_stats()
    b = chunked_density(held, SerialEngine(specs=True), workers=1)
    x_held, m_held = _gas_reads("Coordinates"), _gas_reads("Masses")
    assert x_plain - x_held >= gas_held and m_plain == m_held  # every held row is some chunk's own
    for p, q in zip(a, b, strict=True):
        assert np.array_equal(p.particle_ids, q.particle_ids) and np.array_equal(p.densities, q.densities)
        assert p.n_read == q.n_read and p.redone == q.redone


@pytest.mark.parametrize("scale", [3.5, 5])
def test_specs_hold_no_positions_where_carrying_them_makes_more_chunks(swift_multi, monkeypatch, scale):
    """Held and carried in the specs, the positions here would make 13 and 8 chunks instead of 11 and 6: released.

    The smoothing lengths (held at the same share, 8 B a row) stay where the specs with them alone
    make no more chunks: the positions are released first.
    """
    import snapcheck.scale.plan as plan_mod

    plans = {}
    for fraction in (0.0, 0.9):
        monkeypatch.setattr(plan_mod, "HELD_FRACTION", fraction)
        plans[fraction] = plan_chunks(swift_multi, int(scale * BUDGET), bytes_per_particle=BPP,
                                      linking_length=LINK_PC, specs=True)
    plain, tried = plans[0.0], plans[0.9]
    assert tried.held_bytes == tried.h_held_bytes == tried.snapshot.gas.held_bytes  # no position held
    assert [c.cells.tolist() for c in tried.chunks] == [c.cells.tolist() for c in plain.chunks]
    held = _task(tried).payload(tried.chunks[0])[0].held
    assert all(list(values) == ["smoothing_lengths"] for parts in held.values() for _, values in parts)
    if not tried.h_held_bytes:
        assert (tried.chunk_budget, tried.table_bytes) == (plain.chunk_budget, plain.table_bytes) and not held


def test_a_layer_wider_than_the_spec_asks_for_a_wider_spec(split_plan, monkeypatch):
    """With specs holding the planned layers only, the re-solves ask for more; the results do not change."""
    import snapcheck.scale.specs as specs

    whole = chunked_density(split_plan, "serial", workers=1)
    asked = []
    real = specs.chunk_spec

    def spy(plan, chunk, wider=None):
        if wider:
            asked.append(chunk.index)
        return real(plan, chunk, wider)

    monkeypatch.setattr(specs, "SPEC_REACH", 1.0)
    monkeypatch.setattr(specs, "chunk_spec", spy)
    split_plan.__dict__.pop("_spec_cells", None)
    try:
        parts = chunked_density(split_plan, SerialEngine(specs=True), workers=1)
    finally:
        split_plan.__dict__.pop("_spec_cells", None)
    assert asked  # some chunk's layer grew beyond its planned one
    for a, b in zip(whole, parts, strict=True):
        assert np.array_equal(a.densities, b.densities, equal_nan=True) and a.n_read == b.n_read


# ----------------------------------------------------------------------------------------------
# the whole audit: serial, Dask's path (specs) and in memory
@pytest.fixture(scope="module")
def zone_path(tmp_path_factory):
    from snapcheck_testing.zones import write_zone_snapshot

    return str(write_zone_snapshot(tmp_path_factory.mktemp("specs_zone") / "snap_0000.hdf5"))


def _numbers(s):
    return (s.gas.zone_mass_Msun("recomputed"), s.gas.zone_mass_Msun("stored"), s.gas.count,
            s.summary()["runaway_zone"], s.summary()["clumps"])


def test_audit_on_specs_equals_serial_and_in_memory(zone_path):
    """A 1 MB audit with sub-cells on the serial loop and on its chunk specs; the in-memory numbers."""
    from snapcheck_testing.zones import OPTIONS

    ref = snapcheck.audit(zone_path, **OPTIONS).snapshots[0]
    serial = snapcheck.audit(zone_path, memory_limit="1MB", min_chunks=24, **OPTIONS).snapshots[0]
    on_specs = snapcheck.audit(zone_path, memory_limit="1MB", min_chunks=24, client=SerialEngine(specs=True),
                               **OPTIONS).snapshots[0]
    assert serial.engine["split_cells"] >= 5 and on_specs.engine["split_cells"] >= 5
    assert serial.engine["star_stage"] == on_specs.engine["star_stage"] == "chunked"
    assert _numbers(serial) == _numbers(on_specs) == _numbers(ref)
    assert ref.gas.zone_mass_Msun("recomputed") > 0


def test_dask_audit_on_specs_equals_in_memory(zone_path):
    """The same audit on a 2-worker LocalCluster: each task gets its spec; the in-memory numbers."""
    from snapcheck_testing.zones import OPTIONS

    from snapcheck.scale import make_client

    ref = snapcheck.audit(zone_path, **OPTIONS).snapshots[0]
    client = make_client("local:2", memory_limit="1GB", quiet=True)
    try:
        s = snapcheck.audit(zone_path, client=client, memory_limit="1GB", min_chunks=24, **OPTIONS).snapshots[0]
    finally:
        client.close()
    assert s.engine["chunks"] >= 24 and s.engine["chunk_specs"] is True
    assert 0 < s.engine["plan_bytes_reserved"] < 50e6
    assert _numbers(s) == _numbers(ref)
