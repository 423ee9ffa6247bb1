"""Sub-cells (issue 29): top-level cells too heavy for one chunk are split by position, and nothing else changes.

A budget of a few thousand particles per chunk makes the Plummer clumps' cells of ``swift_multi``
(6000 particles each in 1.25 kpc cells, with ghosts) and of ``gadget_multi``'s binning pass too
heavy for a chunk: the plan splits them (SWIFT's own cells and binned cells alike), every chunk then
fits the budget, every particle is owned by exactly one chunk, and the chunked density and FoF
equal the in-memory ones (tolerance 1e-13: to rounding, docs/scale.md).
"""

import re

import numpy as np
import pytest
import unyt
from snapcheck_testing.scale import LINK_KPC, LINK_PC, TIGHT, by_id, canonical_partition

import snapcheck
from snapcheck.errors import InvalidParameterError
from snapcheck.geometry import box_distance
from snapcheck.scale import chunked_density, chunked_fof, plan_chunks
from snapcheck.scale.cells import cells_within, ghost_cells, read_arrays
from snapcheck.scale.refine import MAX_LEVELS, cell_estimates, ghost_counts
from snapcheck.units import parse_memory

BPP = 300.0  # bytes per particle of the plans below (given, not measured: the same plan on any machine)
BUDGET = int(20_000 * BPP)  # room for 20,000 particles read per chunk: 23 of the 512 top-level cells need more


@pytest.fixture(scope="module")
def split_plan(swift_multi):
    return plan_chunks(swift_multi, BUDGET, bytes_per_particle=BPP, linking_length=LINK_PC)


@pytest.fixture(scope="module")
def binned_plan(gadget_multi, tmp_path_factory):
    return plan_chunks(gadget_multi, int(3000 * BPP), bytes_per_particle=BPP, linking_length=LINK_PC,
                       scratch=str(tmp_path_factory.mktemp("cells")))


def _owned_ids(plan, ptype):
    return np.concatenate([read_arrays(plan.snapshot, ptype, ["particle_ids"],
                                       plan.table.types[ptype].rows(c.cells))["particle_ids"] for c in plan.chunks])


def test_audit_with_the_split_positions_held_gives_the_in_memory_numbers(zone_path, zone_in_memory, monkeypatch):
    """4 MB: 3 chunks of sub-cells whether the split cells' positions are held or read again, so they are held."""
    from snapcheck_testing.zones import OPTIONS

    import snapcheck.scale.plan as plan_mod

    s = snapcheck.audit(zone_path, memory_limit="4MB", **OPTIONS).snapshots[0]
    monkeypatch.setattr(plan_mod, "HELD_FRACTION", 0.0)
    again = snapcheck.audit(zone_path, memory_limit="4MB", **OPTIONS).snapshots[0]
    assert s.engine["split_cells"] >= 5 and s.engine["positions_held_bytes"] > 0
    assert again.engine["positions_held_bytes"] == 0
    x = "/PartType0/Coordinates"
    saved = again.engine["reads"]["datasets"][x]["read_bytes"] - s.engine["reads"]["datasets"][x]["read_bytes"]
    assert saved >= s.engine["positions_held_bytes"]  # each held row's position read once, by the split
    _same_numbers(s, zone_in_memory)
    _same_numbers(again, zone_in_memory)


@pytest.mark.parametrize("which", ["split_plan", "binned_plan"])
def test_heavy_cells_are_split_until_every_chunk_fits(which, request):
    plan = request.getfixturevalue(which)
    table = plan.table
    assert table.levels >= 1 and np.count_nonzero(table.level > 0) > 8  # some cells were split
    est = cell_estimates(plan)
    assert est.max() * BPP <= plan.chunk_budget  # every cell alone fits
    for c in plan.chunks:  # and so does every chunk, owned + ghost particles as planned
        read = sum(c.estimate.values()) + sum(v for k, v in c.counts.items() if k not in c.estimate)
        assert read * BPP <= plan.chunk_budget
    # a split top-level cell keeps no particle of its own; each sub-cell lies in its top-level cell
    split_tops = np.unique(table.top[table.level > 0])
    for tc in table.types.values():
        assert np.all(tc.counts[split_tops] == 0)
    span = 2 ** (table.levels - table.level)
    top_span = 2 ** table.levels
    inside = (table.ijk >= table.ijk[table.top]) & (table.ijk + span[:, None] <= table.ijk[table.top] + top_span)
    assert inside.all()


@pytest.mark.parametrize("which", ["split_plan", "binned_plan"])
def test_every_particle_is_owned_by_exactly_one_chunk(which, request):
    plan = request.getfixturevalue(which)
    snap = plan.snapshot
    for ptype in ("gas", "stars"):
        owned = _owned_ids(plan, ptype)
        assert owned.size == len(snap[ptype]) and np.unique(owned).size == owned.size
        assert sum(c.counts[ptype] for c in plan.chunks) == owned.size


def test_sub_cell_rows_are_in_the_snapshot_order_and_inside_their_cells(split_plan):
    """Rows of any cell set come in file order, and each row lies in its (sub-)cell's particle box."""
    table, tc = split_plan.table, split_plan.table.types["gas"]
    rng = np.random.default_rng(3)
    cells = np.sort(rng.choice(table.ncells, 200, replace=False))
    cells = np.union1d(cells, np.flatnonzero(table.level > 0)[::5])
    rows = tc.rows(cells).file_rows()
    assert np.all(np.diff(rows[:, 0] * 10**9 + rows[:, 1]) > 0)
    of = tc.cells_of_rows(cells)
    x = read_arrays(split_plan.snapshot, "gas", ["coordinates"], tc.rows(cells))["coordinates"]
    assert of.size == x.shape[0] == int(tc.counts[cells].sum())
    box = split_plan.box
    centre = 0.5 * (tc.lo[of] + tc.hi[of])
    d = x - centre
    d -= box * np.round(d / box)
    xu = centre + d
    assert np.all((xu >= tc.lo[of] - 1e-6) & (xu <= tc.hi[of] + 1e-6))


def test_chunked_density_on_sub_cells_equals_in_memory(split_plan, swift_reference):
    parts = chunked_density(split_plan, tolerance=TIGHT)
    ids = np.concatenate([p.particle_ids for p in parts])
    rho = np.concatenate([p.densities for p in parts])
    ids, rho = by_id(ids, rho)
    ref_ids, ref_rho = by_id(swift_reference["ids"], swift_reference["tight"].densities.to_value("Msun/pc**3"))
    assert np.array_equal(ids, ref_ids)
    np.testing.assert_allclose(rho, ref_rho, rtol=1e-12)
    # the chunks read what was planned at most (ghost particles are a subset of the ghost cells)
    for p, c in zip(parts, split_plan.chunks, strict=True):
        assert p.n_read <= c.estimate.get("gas", 0) + (p.redone > 0) * 10**9


def test_fof_across_sub_cells_equals_in_memory(split_plan, swift_reference):
    groups, results = chunked_fof(split_plan, min_members=1, members=True)
    ids, labels = groups.membership(results)
    a = canonical_partition(swift_reference["star_ids"], swift_reference["star_labels"])
    b = canonical_partition(ids, labels)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    # groups merged across chunks: some have members owned by several chunks
    owner = np.concatenate([np.full(r.owned_ids.size, r.chunk) for r in results])
    spread = [np.unique(owner[labels == g]).size for g in np.unique(labels)]
    assert max(spread) >= 2
    assert LINK_KPC * 1000 == LINK_PC


def test_binned_chunked_density_on_sub_cells_equals_in_memory(binned_plan, gadget_multi):
    snap = snapcheck.open(gadget_multi)
    g = snap.gas
    from snapcheck.sph import density, density_settings

    ref = density(g.coordinates, g.masses, h_guess=g.smoothing_lengths, h_min=0 * unyt.pc, tolerance=TIGHT,
                  **density_settings(snap))
    parts = chunked_density(binned_plan, tolerance=TIGHT)
    ids, rho = by_id(np.concatenate([p.particle_ids for p in parts]), np.concatenate([p.densities for p in parts]))
    ref_ids, ref_rho = by_id(g.particle_ids.d.astype(np.int64), ref.densities.to_value("Msun/pc**3"))
    assert np.array_equal(ids, ref_ids)
    np.testing.assert_allclose(rho, ref_rho, rtol=1e-12)


@pytest.mark.slow
def test_a_limit_no_split_can_meet_is_refused_with_the_smallest_that_works(swift_multi):
    """Below what the densest leaf needs, plan_chunks refuses before any chunk and names a limit that plans."""
    with pytest.raises(InvalidParameterError) as err:
        plan_chunks(swift_multi, int(2000 * BPP), bytes_per_particle=BPP, linking_length=LINK_PC)
    message = str(err.value)
    assert "densest cell" in message and f"{2 ** MAX_LEVELS}-fold" in message
    smallest = parse_memory(re.search(r"smallest limit that works is (\S+)", message).group(1))
    plan = plan_chunks(swift_multi, smallest, bytes_per_particle=BPP, linking_length=LINK_PC)
    assert max(sum(c.estimate.values()) for c in plan.chunks) * BPP <= smallest


def test_the_top_level_plan_would_not_fit(swift_multi, split_plan):
    """Without sub-cells some cells alone exceed the budget: the split is what keeps the limit."""
    whole = plan_chunks(swift_multi, "1GB", bytes_per_particle=BPP, linking_length=LINK_PC, grid=1)
    assert (cell_estimates(whole) * BPP > BUDGET).sum() >= 10
    assert split_plan.summary()["split_cells"] >= 10 and split_plan.summary()["planned_read_ratio"] < 3.5


# ----------------------------------------------------------------------------------------------
# the whole audit on sub-cells: the in-memory numbers
@pytest.fixture(scope="module")
def zone_path(tmp_path_factory):
    from snapcheck_testing.zones import write_zone_snapshot

    return str(write_zone_snapshot(tmp_path_factory.mktemp("sub_cells_zone") / "snap_0000.hdf5"))


@pytest.fixture(scope="module")
def zone_in_memory(zone_path):
    from snapcheck_testing.zones import OPTIONS

    return snapcheck.audit(zone_path, **OPTIONS).snapshots[0]


def _same_numbers(chunked, ref):
    assert chunked.gas.zone_mass_Msun("recomputed") == ref.gas.zone_mass_Msun("recomputed") > 0
    assert chunked.gas.zone_mass_Msun("stored") == ref.gas.zone_mass_Msun("stored")
    assert chunked.gas.count == ref.gas.count
    a, b = chunked.summary(), ref.summary()
    assert a["runaway_zone"] == b["runaway_zone"] and a["gas"] == b["gas"]
    for q in ("median", "p90", "p99"):
        assert a["density_ratio"][q] == pytest.approx(b["density_ratio"][q], rel=2.5e-4)
    assert a["density_ratio"]["max"] == pytest.approx(b["density_ratio"]["max"], rel=1e-12)
    assert a["clumps"] == b["clumps"]


@pytest.mark.parametrize("limit", ["2MB", pytest.param("1MB", marks=pytest.mark.slow)])
def test_audit_on_sub_cells_gives_the_in_memory_numbers(zone_path, zone_in_memory, limit):
    """2 MB: 11 chunks, 28 top-level cells split, the stars gathered; 1 MB: ~46 chunks and the stars' FoF across them."""
    from snapcheck_testing.zones import OPTIONS

    s = snapcheck.audit(zone_path, memory_limit=limit, **OPTIONS).snapshots[0]
    e = s.engine
    assert e["split_cells"] >= 5 and e["sub_cells"] > 100 and e["chunks"] >= 8
    assert e["star_stage"] == ("gathered" if limit == "2MB" else "chunked")
    _same_numbers(s, zone_in_memory)


@pytest.mark.parametrize("which", ["split_plan", "binned_plan"])
def test_the_estimates_of_some_cells_equal_those_of_the_whole_table(which, request):
    """The refinement counts the ghosts of its new sub-cells only: the same numbers as over the whole table."""
    plan = request.getfixturevalue(which)
    table = plan.table
    rng = np.random.default_rng(29)
    cells = np.union1d(np.sort(rng.choice(table.ncells, 150, replace=False)), np.flatnonzero(table.level > 0)[::3])
    full = cell_estimates(plan)
    assert np.array_equal(cell_estimates(plan, cells=cells), full[cells])
    gas = table.types["gas"]
    widths = plan.ghost_margin * gas.hmax
    assert np.array_equal(ghost_counts(table, "gas", widths, plan.box, cells),
                          ghost_counts(table, "gas", widths, plan.box)[cells])
    assert ghost_counts(table, "gas", widths, plan.box, cells).sum() > 0


def _ghost_cells_by_scan(table, cells, ptype, width, box):
    """:func:`ghost_cells` as it was written first: a scan of every occupied cell."""
    tc = table.types[ptype]
    w = np.broadcast_to(np.asarray(width, dtype=np.float64), cells.shape)
    has = tc.counts[cells] > 0
    own, w = cells[has], w[has]
    lo, hi = tc.lo[own].min(axis=0), tc.hi[own].max(axis=0)
    cand = np.flatnonzero(tc.counts > 0)
    cand = np.setdiff1d(cand[box_distance(tc.lo[cand], tc.hi[cand], lo, hi, box) < w.max()], cells)
    if np.ndim(width) == 0 or cand.size == 0:
        return cand
    return cand[cells_within(tc.lo, tc.hi, cand, own, w, box, table)]


def test_ghost_cells_from_the_cell_tree_equal_a_scan_of_every_cell(split_plan):
    """The ghost candidates come from a k-d tree of the occupied cells: the same cells as scanning them all."""
    table, rng = split_plan.table, np.random.default_rng(7)
    found = 0
    for trial in range(120):
        k = int(rng.integers(1, 60))
        start = int(rng.integers(0, table.ncells - k))
        cells = np.arange(start, start + k) if trial % 2 else np.sort(rng.choice(table.ncells, k, replace=False))
        if not (table.types["gas"].counts[cells] > 0).any() or not (table.types["stars"].counts[cells] > 0).any():
            continue
        for ptype, width in (("stars", float(rng.uniform(1, 400))), ("gas", rng.uniform(1, 300, k))):
            for box in (split_plan.box, None):
                got = ghost_cells(table, cells, ptype, width, box, indexed=True)
                assert np.array_equal(got, _ghost_cells_by_scan(table, cells, ptype, width, box))
                found += got.size
    assert found > 1000


def test_gathered_stars_positions_are_read_once(zone_path, zone_in_memory, monkeypatch):
    """Held before the plan (the stage will gather): the split's star positions and the gathered stage's are one read."""
    from snapcheck_testing.zones import OPTIONS

    import snapcheck.scale.runner as runner_mod

    s = snapcheck.audit(zone_path, memory_limit="4MB", **OPTIONS).snapshots[0]
    monkeypatch.setattr(runner_mod, "hold_star_positions", lambda snap, budget, region=None: (snap, 0))
    again = snapcheck.audit(zone_path, memory_limit="4MB", **OPTIONS).snapshots[0]
    x = "/PartType4/Coordinates"
    assert s.engine["star_stage"] == again.engine["star_stage"] == "gathered" and s.engine["split_cells"] >= 5
    once, twice = s.engine["reads"]["datasets"][x], again.engine["reads"]["datasets"][x]
    assert once["read_bytes"] == once["needed_bytes"] < twice["read_bytes"]  # the split read them too, before
    assert s.engine["chunks"] == again.engine["chunks"]
    _same_numbers(s, zone_in_memory)
    _same_numbers(again, zone_in_memory)


@pytest.mark.parametrize("limit", ["3MB", "4MB", "8MB"])
def test_held_star_positions_cost_no_chunk_and_keep_the_stage(zone_path, monkeypatch, limit):
    """The chunks are planned without the held star positions; they stay only where they cost nothing."""
    from snapcheck_testing.zones import OPTIONS

    import snapcheck.scale.runner as runner_mod

    s = snapcheck.audit(zone_path, memory_limit=limit, **OPTIONS).snapshots[0]
    monkeypatch.setattr(runner_mod, "hold_star_positions", lambda snap, budget, region=None: (snap, 0))
    again = snapcheck.audit(zone_path, memory_limit=limit, **OPTIONS).snapshots[0]
    assert s.engine["chunks"] == again.engine["chunks"] and s.engine["star_stage"] == again.engine["star_stage"]
    assert again.engine["star_positions_held_bytes"] == 0
    if s.engine["star_positions_held_bytes"]:
        assert s.engine["star_stage"] == "gathered"
    assert s.clumps.counts == again.clumps.counts


def test_a_region_view_is_planned_without_holding(swift_multi):
    """A snapshot that is a region's view has no whole star set to hold: planned as before, nothing held."""
    import unyt

    from snapcheck.options import AuditOptions
    from snapcheck.scale.runner import plan_audit

    view = snapcheck.open(swift_multi).region(unyt.unyt_array([5.0, 5.0, 5.0], "kpc"), 3 * unyt.kpc)
    plan = plan_audit(view, AuditOptions.create(memory_limit="1GB"))
    assert len(plan.chunks) >= 1 and plan.snapshot.stars.held_bytes == 0
