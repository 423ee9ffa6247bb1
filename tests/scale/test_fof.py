"""FoF across chunks: merged partition == the in-memory FoF partition, by particle ID."""

import numpy as np
import pytest
import unyt
from snapcheck_testing.scale import LINK_KPC, LINK_PC, canonical_partition

from snapcheck.scale import chunked_fof, plan_chunks


@pytest.fixture(scope="module")
def merged(swift_plan):
    return chunked_fof(swift_plan, min_members=1, members=True)


def test_partition_equals_in_memory(merged, swift_reference):
    groups, results = merged
    ids, labels = groups.membership(results)
    a = canonical_partition(swift_reference["star_ids"], swift_reference["star_labels"])
    b = canonical_partition(ids, labels)
    assert np.array_equal(a[0], b[0])
    assert np.array_equal(a[1], b[1])
    assert len(groups) == swift_reference["star_labels"].max() + 1
    # group sizes and masses from the partials: same multiset as in memory
    sizes = np.sort(np.bincount(swift_reference["star_labels"]))
    assert np.array_equal(np.sort(groups.count), sizes)
    assert np.isclose(groups.mass.sum(), 1e4 * 20_000, rtol=1e-12)


def test_clumps_cut_by_chunk_and_periodic_boundaries(merged, swift_plan, swift_reference):
    groups, results = merged
    ids, labels = groups.membership(results)
    owner = np.concatenate([np.full(r.owned_ids.size, r.chunk) for r in results])
    # the cluster on the box corner: its members are owned by 8 chunks, across the periodic boundary
    pos = swift_reference["star_pos"]  # kpc
    sid = swift_reference["star_ids"]
    corner = sid[np.linalg.norm(np.minimum(pos, 10.0 - pos), axis=1) < 0.01]
    g = np.unique(labels[np.isin(ids, corner)])
    assert g.size == 1
    members = labels == g[0]
    assert np.unique(owner[members]).size == 8
    # its centre from the partials is on the corner (minimum image)
    c = groups.centre[g[0]] / 1000.0  # pc -> kpc
    assert np.all(np.minimum(c, 10.0 - c) < 0.01)
    # the central cluster at (5, 5, 5) sits on chunk faces: one group owned by several chunks
    centre = sid[np.linalg.norm(pos - 5.0, axis=1) < 0.01]
    g = np.unique(labels[np.isin(ids, centre)])
    assert g.size == 1 and np.unique(owner[labels == g[0]]).size >= 2
    # and a chunk with no stars at all returns no groups
    assert any(r.owned_ids.size == 0 and r.n_groups == 0 for r in results)


def test_min_members_and_ordering(swift_plan, swift_reference):
    from snapcheck.clumps import fof

    groups, results = chunked_fof(swift_plan, min_members=50, members=True)
    snap = swift_reference["snap"]
    ref = fof(snap.stars.coordinates, LINK_KPC * unyt.kpc, boxsize=snap.boxsize, min_members=50,
              masses=snap.stars.masses)
    ids, labels = groups.membership(results)
    assert len(groups) == ref.max() + 1
    assert np.all(np.diff(groups.mass) <= 0)
    keep = labels >= 0
    a = canonical_partition(snap.stars.particle_ids.d[ref >= 0], ref[ref >= 0])
    b = canonical_partition(ids[keep], labels[keep])
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_gadget_binned_fof(gadget_multi, tmp_path):
    import snapcheck
    from snapcheck.clumps import fof

    plan = plan_chunks(gadget_multi, "1GB", grid=3, linking_length=LINK_PC, bytes_per_particle=300,
                       scratch=str(tmp_path), cells_per_side=6)
    groups, results = chunked_fof(plan, members=True)
    snap = snapcheck.open(gadget_multi)
    ref = fof(snap.stars.coordinates, LINK_KPC * unyt.kpc, boxsize=snap.boxsize)
    a = canonical_partition(snap.stars.particle_ids.d, ref)
    b = canonical_partition(*groups.membership(results))
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def _even_ids(columns):
    return columns["particle_ids"] % 2 == 0


def test_selection_applies_to_owned_and_ghosts(swift_plan, swift_reference):
    """FoF of a subset (here even IDs, like "stars formed during the run") == in-memory FoF of it."""

    from snapcheck.clumps import fof
    from snapcheck.scale import boundary_cells, fof_chunk, map_chunks, merge_fof

    boundary = boundary_cells(swift_plan)
    results = map_chunks(lambda c: fof_chunk(swift_plan, c, boundary[c.index], members=True, select=_even_ids),
                         swift_plan.chunks)
    groups = merge_fof(results, boxsize=swift_plan.box)
    sid = swift_reference["star_ids"]
    keep = sid % 2 == 0
    ref = fof(swift_reference["star_pos"][keep] * unyt.kpc, LINK_KPC * unyt.kpc, boxsize=10 * unyt.kpc)
    a = canonical_partition(sid[keep], ref)
    b = canonical_partition(*groups.membership(results))
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_owned_set_matches_solve_order(swift_plan):
    """A chunk's owned particles as a lazy ParticleSet: the solve's order, the snapshot's units and derivations."""
    from snapcheck.scale import solve_chunk
    from snapcheck.scale.ghosts import owned_set

    chunk = max(swift_plan.chunks, key=lambda c: c.counts["gas"])
    owned = owned_set(swift_plan, chunk, "gas")
    r = solve_chunk(swift_plan, chunk)
    assert np.array_equal(np.asarray(owned.particle_ids), r.particle_ids)
    assert str(owned.masses.units) == "Msun" and np.allclose(owned.internal_energies.to_value("km**2/s**2"), 100.0)
    assert len(owned) == r.particle_ids.size and owned.temperatures.size == len(owned)
