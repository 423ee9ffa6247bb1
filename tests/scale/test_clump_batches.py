"""The chunked clump stage in batches of whole clumps: the in-memory catalogue and star clump IDs.

A chunked audit's clump catalogue is computed batch by batch (snapcheck.scale.batches), so that no
process holds every member star (issue 29: the excess over the memory limit at 3e7 and 1e8 gas
grew with the number of member stars). The batches' tables, renumbered, must be the in-memory
catalogue, and the per-particle files' ``ClumpIDs`` (issue 27) the in-memory audit's, bit for bit.
"""

from __future__ import annotations

from types import SimpleNamespace

import h5py
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import snapcheck
from snapcheck.scale.batches import combine_batches, member_batches

OPTIONS = {"min_members": 20, "quick": True}
CAP = 150  # member stars per batch: the 40 clumps of swift_multi (20-700 members) in many batches


@pytest.fixture(scope="module")
def audits(swift_multi, tmp_path_factory):
    import snapcheck.scale.batches as batches
    import snapcheck.scale.gathered as gathered
    import snapcheck.scale.runner as runner

    seen = []
    a_dir, b_dir = tmp_path_factory.mktemp("in_memory") / "p", tmp_path_factory.mktemp("batched") / "p"
    in_memory = snapcheck.audit(str(swift_multi), particles_dir=a_dir, **OPTIONS).snapshots[0]

    def spy(groups, cap_rows):
        out = batches.member_batches(groups, cap_rows)
        seen.append((cap_rows, [int(groups.count[b].sum()) for b in out]))
        return out

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(gathered, "GATHER_BYTES_PER_STAR", float("inf"))  # the chunked star stage
        mp.setattr(runner, "batch_rows", lambda plan: CAP)
        mp.setattr(runner, "member_batches", spy)
        batched = snapcheck.audit(str(swift_multi), particles_dir=b_dir, memory_limit="4GB", min_chunks=8,
                                  **OPTIONS).snapshots[0]
    return in_memory, a_dir, batched, b_dir, seen


def test_the_batched_catalogue_is_the_in_memory_one(audits):
    in_memory, _, batched, _, seen = audits
    assert batched.engine["star_stage"] == "chunked"
    (cap, sizes), = seen
    assert cap == CAP and len(sizes) >= 10  # many batches, each within the cap or one clump alone
    ca, cb = in_memory.clumps.table, batched.clumps.table
    assert len(ca) == len(cb) >= 30 and list(ca.columns) == list(cb.columns)
    assert list(ca["id"]) == list(cb["id"]) == list(range(len(ca)))
    assert list(ca["members"]) == list(cb["members"])
    np.testing.assert_array_equal(cb["mass_Msun"], ca["mass_Msun"])
    for c in ("x_pc", "y_pc", "z_pc", "densest_x_pc", "densest_y_pc", "densest_z_pc"):
        np.testing.assert_allclose(cb[c], ca[c], rtol=0, atol=1e-6)
    for c in ("half_mass_radius_pc", "max_extent_pc", "distance_pc"):
        np.testing.assert_allclose(cb[c], ca[c], rtol=1e-9)
    assert list(ca["massive"]) == list(cb["massive"]) and list(ca["outside_centre"]) == list(cb["outside_centre"])


def _ids(directory):
    out = []
    for f in sorted(directory.glob("*.audit.hdf5")):
        with h5py.File(f, "r") as fh:
            out.append(fh["PartType4/ClumpIDs"][:])
    return np.concatenate(out)


def test_star_clump_ids_in_the_files_are_the_in_memory_ones(audits, swift_multi):
    in_memory, a_dir, _, b_dir, _ = audits
    ids_a, ids_b = _ids(a_dir), _ids(b_dir)
    assert ids_a.dtype == np.int64 and ids_a.size == len(snapcheck.open(swift_multi).stars)
    np.testing.assert_array_equal(ids_a, ids_b)
    # every clump's members carry its id: the counts are the catalogue's
    counts = np.bincount(ids_a[ids_a >= 0], minlength=len(in_memory.clumps.table))
    assert counts.tolist() == in_memory.clumps.table["members"].tolist()
    assert np.all(ids_a >= -1)


def test_the_overlay_carries_the_star_clump_ids(audits):
    _, a_dir, _, _, _ = audits
    (overlay,) = a_dir.glob("*.audit-overlay.hdf5")
    with h5py.File(overlay, "r") as fh:
        ids = fh["PartType4/ClumpIDs"][:]
        assert fh["PartType4/Coordinates"].shape[0] == ids.size  # the snapshot's stars beside them
    np.testing.assert_array_equal(ids, _ids(a_dir))


@settings(max_examples=40, deadline=None)
@given(counts=st.lists(st.integers(1, 300), min_size=1, max_size=40), cap=st.integers(1, 600),
       seed=st.integers(0, 2**16))
def test_batches_hold_every_group_once_within_the_cap(counts, cap, seed):
    rng = np.random.default_rng(seed)
    n = len(counts)
    # each chunk holds a few of the groups (local labels -> global ones, -1: below min_members)
    label_of = [np.where(rng.random(5) < 0.3, -1, rng.integers(0, n, 5)) for _ in range(6)]
    groups = SimpleNamespace(count=np.asarray(counts), label_of=label_of)
    batches = member_batches(groups, cap)
    every = np.concatenate(batches)
    assert sorted(every.tolist()) == list(range(n))
    for b in batches:
        assert len(b) == 1 or groups.count[b].sum() <= cap


def test_combined_ids_rank_by_mass_then_first_member():
    import pandas as pd

    t0 = pd.DataFrame({"id": [0, 1], "mass_Msun": [5.0, 2.0]})
    t1 = pd.DataFrame({"id": [0, 1], "mass_Msun": [5.0, 3.0]})
    # batch 1's heavy clump starts earlier in the snapshot: it ranks first among the equal masses
    firsts = [np.array([[0, 40], [1, 2]]), np.array([[0, 7], [2, 0]])]
    table, maps = combine_batches([t0, t1], firsts)
    assert table["mass_Msun"].tolist() == [5.0, 5.0, 3.0, 2.0] and table["id"].tolist() == [0, 1, 2, 3]
    assert maps[0].tolist() == [1, 3] and maps[1].tolist() == [0, 2]


def test_local_groups_too_small_and_unlinked_are_left_out_with_the_same_merge(swift_plan):
    from snapcheck.scale.fof import boundary_cells, fof_chunk, merge_fof

    boundary = boundary_cells(swift_plan)
    full = [fof_chunk(swift_plan, c, boundary[c.index]) for c in swift_plan.chunks]
    pruned = [fof_chunk(swift_plan, c, boundary[c.index], min_members=20) for c in swift_plan.chunks]
    kept, every = sum(r.count.size for r in pruned), sum(r.count.size for r in full)
    assert kept < 0.5 * every  # the field stars' singletons are gone
    a, b = merge_fof(full, min_members=20, boxsize=swift_plan.box), merge_fof(pruned, min_members=20,
                                                                              boxsize=swift_plan.box)
    assert a.count.size >= 30
    for f in ("count", "mass", "centre", "min_id"):
        np.testing.assert_array_equal(getattr(b, f), getattr(a, f), err_msg=f)
    for la, lb in zip(a.label_of, b.label_of, strict=True):
        np.testing.assert_array_equal(la, lb)
