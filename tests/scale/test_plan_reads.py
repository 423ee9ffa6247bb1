"""What the planner and the chunks read (issue 29's reads): less, for the same plan, ghosts and densities.

On the sub-cell plan of ``swift_multi`` (8 SWIFT members, 8^3 top-level cells, 2e5 gas; a budget of
20,000 particles a chunk, 23 top-level cells split, as in test_sub_cells.py):

* the planner reads each gas smoothing length once (the cell table's largest supports and the
  sub-cell split share one read), and makes the same table and chunks as when the split reads them again;
* a chunk keeps the same ghosts, in the same order, bit for bit, when it reads the positions of
  only the ghost sub-cells' rows whose fine-grid box can reach it, and the kept ghosts' masses in
  short spans: the positions and masses read are fewer;
* the held positions of the split cells (``plan.HELD_FRACTION``) give the in-memory densities, and
  the chunks then read no position of those rows; they are held only where the budget less them makes
  no more chunks than the whole budget;
* a held column read with rows inside and outside what is held is the files' read, bit for bit.
"""

import numpy as np
import pytest
from snapcheck_testing.scale import LINK_PC, TIGHT, by_id

import snapcheck
import snapcheck.scale.cells as cells_mod
import snapcheck.scale.ghosts as ghosts_mod
import snapcheck.scale.plan as plan_mod
from snapcheck.io.rows import READS, RowReader, Rows, reset_read_stats
from snapcheck.scale import chunked_density, plan_chunks
from snapcheck.scale.cells import ghost_cells, read_arrays
from snapcheck.scale.ghosts import near_owned_cells, near_owned_fine, read_chunk

BPP = 300.0
BUDGET = int(20_000 * BPP)


def _reads(dataset: str) -> tuple:
    """(bytes read, bytes of the dataset over the member files) of a gas dataset in this process since the reset."""
    read = sum(v for (_, d), v in READS.read.items() if d == f"/PartType0/{dataset}")
    size = sum(v for (_, d), v in READS.needed.items() if d == f"/PartType0/{dataset}")
    return read, size


def _plan(path, **kw):
    return plan_chunks(snapcheck.open(path), BUDGET, bytes_per_particle=BPP, linking_length=LINK_PC, **kw)


def _same_plan(a, b) -> None:
    assert a.table.ncells == b.table.ncells and np.array_equal(a.table.level, b.table.level)
    for name, tc in a.table.types.items():
        other = b.table.types[name]
        assert np.array_equal(tc.counts, other.counts)
        assert (tc.hmax is None and other.hmax is None) or np.array_equal(tc.hmax, other.hmax)
        assert np.array_equal(tc.lo, other.lo) and np.array_equal(tc.hi, other.hi)
    assert [c.cells.tolist() for c in a.chunks] == [c.cells.tolist() for c in b.chunks]
    assert [c.estimate for c in a.chunks] == [c.estimate for c in b.chunks]


@pytest.fixture(scope="module")
def split_plan(swift_multi):
    return _plan(swift_multi)


def test_the_planner_reads_each_smoothing_length_once(swift_multi, monkeypatch):
    reset_read_stats()
    plan = _plan(swift_multi)
    read, size = _reads("SmoothingLengths")
    assert np.count_nonzero(plan.table.level > 0) > 8 and read == size  # split, and every h read once
    assert plan.table.stored_h is None  # not kept past the plan
    # the split reading h again makes the same plan; it then reads the split cells' h twice
    monkeypatch.setattr(plan_mod, "STORED_H_FRACTION", 0.0)
    reset_read_stats()
    again = _plan(swift_multi)
    read_again, _ = _reads("SmoothingLengths")
    assert read_again > 1.3 * size
    _same_plan(plan, again)


def _ghosts_by_whole_cells(plan, chunk, widths):
    """The ghosts as a chunk read them before: every ghost cell's positions, then the kept ones' masses."""
    tc = plan.table.types["gas"]
    cells = np.asarray(chunk.cells)
    ghosts = ghost_cells(plan.table, cells, "gas", widths, plan.box)
    rows, of = tc.rows_and_cells(ghosts)
    x = read_arrays(plan.snapshot, "gas", ["coordinates"], rows)["coordinates"]
    keep = near_owned_cells(plan.table, "gas", cells, widths, of, x, plan.box)
    m = read_arrays(plan.snapshot, "gas", ["masses"], rows.select(keep))["masses"]
    return x[keep], m, len(rows)


def test_chunks_keep_the_same_ghosts_reading_fewer_positions(split_plan):
    plan, tc = split_plan, split_plan.table.types["gas"]
    ghost_rows = dropped = 0
    for chunk in plan.chunks:
        widths = np.maximum(tc.hmax[chunk.cells] * plan.ghost_margin, 1e-9)
        ref_x, ref_m, n_ghost_rows = _ghosts_by_whole_cells(plan, chunk, widths)
        data = read_chunk(plan, chunk, "gas", ["coordinates", "masses"], widths)
        n = data.n_owned
        assert np.array_equal(data.columns["coordinates"][n:], ref_x)  # the same ghosts, in the same order
        assert np.array_equal(data.columns["masses"][n:], ref_m)
        ghost_rows += n_ghost_rows
        # the pre-selection keeps every ghost the exact test keeps (a superset), and drops some rows
        ghosts = ghost_cells(plan.table, np.asarray(chunk.cells), "gas", widths, plan.box)
        rows, of, codes = tc.rows_and_cells(ghosts, with_codes=True)
        pre = near_owned_fine(plan.table, "gas", chunk.cells, widths, of, codes, plan.box)
        x = read_arrays(plan.snapshot, "gas", ["coordinates"], rows)["coordinates"]
        exact = near_owned_cells(plan.table, "gas", chunk.cells, widths, of, x, plan.box)
        assert not np.any(exact & ~pre)
        dropped += int(np.count_nonzero(~pre))
    assert dropped > 0.05 * ghost_rows  # rows whose positions are not read


def test_short_spans_read_fewer_bytes_for_the_same_densities(swift_multi, split_plan, monkeypatch):
    """The densities do not depend on how the rows are read; the bytes do (GAP_ROWS, GHOST_GAP_ROWS, FINE_GHOSTS)."""
    reset_read_stats()
    new = chunked_density(split_plan, tolerance=TIGHT)
    new_bytes = sum(_reads(d)[0] for d in ("Coordinates", "Masses"))
    monkeypatch.setattr(cells_mod, "GAP_ROWS", 2048)
    monkeypatch.setattr(ghosts_mod, "GHOST_GAP_ROWS", 4096)
    monkeypatch.setattr(ghosts_mod, "FINE_GHOSTS", False)
    plan = _plan(swift_multi)
    reset_read_stats()
    old = chunked_density(plan, tolerance=TIGHT)
    old_bytes = sum(_reads(d)[0] for d in ("Coordinates", "Masses"))
    assert new_bytes < old_bytes  # 35.6 MB against 37.4 here (rows in random order inside a cell: long spans)
    for a, b in zip(new, old, strict=True):
        assert np.array_equal(a.particle_ids, b.particle_ids) and np.array_equal(a.densities, b.densities)
        assert np.array_equal(a.kernel_support, b.kernel_support) and a.n_read == b.n_read


def test_held_positions_give_the_in_memory_densities_and_are_not_read_again(swift_multi, swift_reference,
                                                                            monkeypatch):
    monkeypatch.setattr(plan_mod, "HELD_FRACTION", 0.9)
    budget = 4 * BUDGET  # 80,000 particles a chunk: held, the same 9 chunks as without
    plan = plan_chunks(snapcheck.open(swift_multi), budget, bytes_per_particle=BPP, linking_length=LINK_PC)
    assert plan.held_bytes > 0 and plan.chunk_budget == int(budget - plan.table_bytes - plan.held_bytes)
    assert len(plan.chunks) == len(_unheld_plan(swift_multi, budget, monkeypatch).chunks)  # held at no chunk's cost
    assert _plan(swift_multi).held_bytes == 0
    reset_read_stats()
    parts = chunked_density(plan, tolerance=TIGHT)
    x_held, _ = _reads("Coordinates")
    m_held, size = _reads("Masses")
    ids, rho = by_id(np.concatenate([p.particle_ids for p in parts]), np.concatenate([p.densities for p in parts]))
    ref_ids, ref_rho = by_id(swift_reference["ids"], swift_reference["tight"].densities.to_value("Msun/pc**3"))
    assert np.array_equal(ids, ref_ids)
    np.testing.assert_allclose(rho, ref_rho, rtol=1e-12)
    assert plan_mod.plan_record(plan)["positions_held_bytes"] == plan.held_bytes - plan.h_held_bytes
    held_bytes = plan.held_bytes - plan.h_held_bytes
    plan_mod.release_positions(plan)
    assert plan.held_bytes == 0 and plan.snapshot.gas.held_bytes == 0
    reset_read_stats()
    again = chunked_density(plan, tolerance=TIGHT)  # the same chunks, every position from the files
    x_files, _ = _reads("Coordinates")
    m_files, _ = _reads("Masses")
    # each held row is owned by one chunk (and a ghost of others): at least the held bytes are not read
    # again, where the masses (never held) are read the same
    assert x_files - x_held >= held_bytes and m_files == m_held > size
    for a, b in zip(parts, again, strict=True):
        assert np.array_equal(a.particle_ids, b.particle_ids) and np.array_equal(a.densities, b.densities)


def _unheld_plan(path, budget, monkeypatch):
    with monkeypatch.context() as mp:
        mp.setattr(plan_mod, "HELD_FRACTION", 0.0)
        return plan_chunks(snapcheck.open(path), budget, bytes_per_particle=BPP, linking_length=LINK_PC)


@pytest.mark.parametrize("scale", [1.5, 2, 3])
def test_positions_are_not_held_where_the_room_they_take_would_make_more_chunks(swift_multi, monkeypatch, scale):
    # held at a share of 0.9 of these budgets, the rest would make 111, 39 and 17 chunks instead of 26, 16 and 11
    monkeypatch.setattr(plan_mod, "HELD_FRACTION", 0.9)
    budget = int(scale * BUDGET)
    plan = plan_chunks(snapcheck.open(swift_multi), budget, bytes_per_particle=BPP, linking_length=LINK_PC)
    unheld = _unheld_plan(swift_multi, budget, monkeypatch)
    assert plan.held_bytes == 0 and plan.snapshot.gas.held_bytes == 0
    assert plan.chunk_budget == unheld.chunk_budget
    assert [c.cells.tolist() for c in plan.chunks] == [c.cells.tolist() for c in unheld.chunks]
    assert plan.table.ncells == unheld.table.ncells


def test_a_held_column_read_with_other_rows_is_the_files_read(swift_multi):
    snap = snapcheck.open(swift_multi)
    gas = snap.gas
    counts = snap.metadata.particle_types["gas"].counts
    nonempty = [f for f, n in enumerate(counts) if n > 10]
    f0, f1 = nonempty[0], nonempty[-1]
    held_rows = Rows.from_ranges([(f0, 2, counts[f0] // 2)]) + Rows.from_picks(f1, np.arange(0, counts[f1], 3))
    held = gas.holding(["coordinates"], held_rows)
    reader = RowReader(snap.metadata.files, snap.metadata.particle_types["gas"])
    spec = snap.metadata.particle_types["gas"].fields["coordinates"]
    want = Rows.from_picks(f1, np.arange(1, counts[f1], 2)) + Rows.from_ranges([(f0, 0, counts[f0])])
    loader = held._loader
    got = loader.read(spec, want)
    assert np.array_equal(got, reader.read(spec, want))
    assert loader.hits == 1 and 0 < loader.rows_from_files < len(want)
    assert loader._runs[0].size == 1 + len(np.arange(0, counts[f1], 3))  # a run per range (and per lone pick)
    view = snap.view(particle_sets={"gas": held})
    assert np.array_equal(read_arrays(view, "gas", ["coordinates"], want)["coordinates"],
                          read_arrays(snap, "gas", ["coordinates"], want)["coordinates"])
