"""The chunked star stage over the files: the FoF pass gives the counts and the centre's subsample, the members
pass reads only its members' rows, the image pass maps the face-on pass's stars; the same numbers, bit for bit.

Issue 29: at 1e8 gas serially (1e7 stars, too many to hold) the star positions were read 5.3 times:
a count pass, the centre's subsample pass, the FoF pass, the members pass running each chunk's FoF
again and then reading every owned star, and the map's two passes. The FoF pass now also returns
each chunk's counts, centre sums and a superset of the subsample (:func:`snapcheck.scale.stars.side_partials`)
and which owned rows are in the groups it keeps (``fof_chunk(..., candidates=)``); the image pass
takes the stars the face-on pass read. Every fallback (a chunk above its share of the budget, a
subsample superset too small, records without the side) gives the same numbers.

Snapshot: :func:`snapcheck_testing.scale.write_star_stage_snapshot` (3e4 gas, 1e4 stars in 40
clusters, 20 % from the initial conditions), audited in galaxy mode in 27+ chunks with the chunked
star stage forced and nothing held, the centre's subsample (4,000 of the 8,000 formed stars) taken above 2,000.
"""

from __future__ import annotations

import numpy as np
import pytest
from snapcheck_testing.scale import star_read_ratios, write_star_stage_snapshot

import snapcheck

OPTIONS = {"min_members": 20, "memory_limit": "4GB", "min_chunks": 27, "mode": "galaxy"}


@pytest.fixture(scope="module")
def snapshot(tmp_path_factory):
    return write_star_stage_snapshot(tmp_path_factory.mktemp("star_passes") / "snap_0000.hdf5")


def _audit(path, *, chunked=True, forbid=(), patches=None):
    """The audit (chunked star stage forced, nothing held, a subsample above 2,000), its star reads, the passes run."""
    import snapcheck.clumps.centre as centre
    import snapcheck.scale.gathered as gathered
    import snapcheck.scale.held as held
    import snapcheck.scale.runner as runner
    import snapcheck.scale.stars as stars

    calls = {"fof_reruns": 0}
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(centre, "SUBSAMPLE_ABOVE", 2000)
        mp.setattr(centre, "SUBSAMPLE_SIZE", 4000)
        mp.setattr(gathered, "GATHER_BYTES_PER_STAR", float("inf"))
        mp.setattr(held, "HELD_FRACTION", 0.0)
        for name in forbid:  # passes that must not run
            mp.setattr(stars, name, _forbidden(name))
        for (module, name), value in (patches or {}).items():
            mp.setattr({"stars": stars, "runner": runner}[module], name, value)
        fof_chunk = runner.fof_chunk

        def counting(*a, **kw):
            if kw.get("owned_hook") is runner._owned_ids:
                calls["fof_reruns"] += 1
            return fof_chunk(*a, **kw)

        mp.setattr(runner, "fof_chunk", counting)
        member_columns = runner._member_columns
        calls["member_rows"] = 0

        def rows_read(stars, keep, file_rows, stored):
            calls["member_rows"] += len(file_rows)
            return member_columns(stars, keep, file_rows, stored)

        mp.setattr(runner, "_member_columns", rows_read)
        kw = OPTIONS if chunked else {"min_members": OPTIONS["min_members"], "mode": "galaxy"}
        res = snapcheck.audit(path, **kw).snapshots[0]
    return res, star_read_ratios(), calls


def _forbidden(name):
    def fail(*args, **kwargs):
        raise AssertionError(f"{name} ran")

    return fail


@pytest.fixture(scope="module")
def in_memory(snapshot):
    return _audit(snapshot, chunked=False)[0]


@pytest.fixture(scope="module")
def fused(snapshot):
    return _audit(snapshot, forbid=("_count_pass", "_sample_pass"))


def _same(a, b):
    for source in ("stored", "recomputed"):
        assert a.gas.zone_mass_Msun(source) == b.gas.zone_mass_Msun(source)
    assert a.clumps.n_stars == b.clumps.n_stars
    assert len(a.clumps.table) >= 20 and a.clumps.table.equals(b.clumps.table)
    ma, mb = a.figure_data.star_map, b.figure_data.star_map
    assert set(ma["images"]) == set(mb["images"])
    for r in ma["images"]:
        np.testing.assert_array_equal(ma["images"][r], mb["images"][r])
    assert ma["r99_pc"] == mb["r99_pc"] and ma["mass_Msun"] == mb["mass_Msun"]


def test_the_fof_pass_gives_counts_and_subsample_and_the_members_read_their_rows(fused, in_memory):
    res, reads, calls = fused
    assert res.engine["star_stage"] == "chunked" and res.engine["chunks"] >= 27
    assert calls["fof_reruns"] == 0  # every chunk kept its candidates
    assert res.clumps.n_stars == in_memory.clumps.n_stars == 10_000
    # the centre from the FoF pass's subsample: the in-memory one to rounding (the sums' order)
    np.testing.assert_allclose(np.asarray(res.clumps.centre_pc), np.asarray(in_memory.clumps.centre_pc), rtol=1e-12)
    assert res.clumps.table.equals(in_memory.clumps.table)
    # the members pass reads the members' rows alone: one row a member of the catalogue
    assert calls["member_rows"] == int(in_memory.clumps.table["members"].sum()) < 0.7 * 10_000
    # the FoF pass (1.23x, its ghost layers' positions 1.5x), the members' rows (0.6x), the map's one pass
    # (1x) and the first shrink steps on every star (0.4x); the IDs in the first two only. Before: 3.7-5x
    assert reads["ParticleIDs"] < 1.9 and reads["Masses"] < 3.4 and reads["Coordinates"] < 3.7, reads


def test_fallback_fof_again_where_candidates_exceed_their_share(snapshot, fused):
    res, reads, calls = _audit(snapshot, forbid=("_count_pass",), patches={("runner", "CANDIDATE_FRACTION"): 0.0})
    assert calls["fof_reruns"] > 0
    _same(res, fused[0])
    np.testing.assert_array_equal(np.asarray(res.clumps.centre_pc), np.asarray(fused[0].clumps.centre_pc))
    assert reads["ParticleIDs"] > fused[1]["ParticleIDs"]  # each rerun reads its chunk's owned and ghost stars again


def test_fallback_sample_pass_where_the_superset_is_too_small(snapshot, fused):
    """A subsample kept for a set larger than the selected one misses rows: the centre's own pass then runs."""
    import snapcheck.scale.stars as stars

    ran = []
    sample_pass = stars._sample_pass

    def counted(*a, **kw):
        ran.append(1)
        return sample_pass(*a, **kw)

    res, _, _ = _audit(snapshot, patches={("stars", "SAMPLE_OVERSAMPLE"): 1.0, ("stars", "_sample_pass"): counted})
    assert ran  # the selected stars (80 %) are fewer than the rows the superset was taken for
    _same(res, fused[0])
    np.testing.assert_array_equal(np.asarray(res.clumps.centre_pc), np.asarray(fused[0].clumps.centre_pc))


def test_side_partials_are_the_count_pass_of_the_same_rows(snapshot):
    """Per chunk, the FoF hook's counts and sums equal the count pass's, and its sample the sample pass's rows."""
    from snapcheck.clumps.centre import subsample_limit
    from snapcheck.scale import plan_chunks
    from snapcheck.scale.fof import boundary_cells, fof_chunk
    from snapcheck.scale.runner import formed_selection
    from snapcheck.scale.stars import _count_pass, _sample_pass, side_partials, star_selection

    snap = snapcheck.open(snapshot)
    plan = plan_chunks(snap, "4GB", grid=3, linking_length=25.0)
    sel = star_selection(snap.stars)
    select, keys = formed_selection(snap.stars, include_initial=False)  # the FoF pass's selection of them
    b = boundary_cells(plan)
    n_total = 3000
    for chunk in plan.chunks:
        r = fof_chunk(plan, chunk, b[chunk.index], select=select, select_keys=keys,
                      owned_hook=lambda c, s: side_partials(sel, plan.box, 1000, c, s))
        n_rows, n_sel, sums = _count_pass(plan, sel, chunk)
        assert tuple(r.side["counts"][:2]) == (n_rows, n_sel) and r.side["counts"][2] == -1
        np.testing.assert_array_equal(r.side["sums"], sums)
        x, m = _sample_pass(plan, sel, n_total, chunk)
        pick = r.side["sample_keys"] < subsample_limit(n_total)
        np.testing.assert_array_equal(r.side["sample_x"][pick], x)
        np.testing.assert_array_equal(r.side["sample_m"][pick], m)


def test_fof_records_keep_the_side_and_candidates():
    from snapcheck.scale.checkpoint import pack_fof, unpack_fof
    from snapcheck.scale.fof import ChunkFoF

    z = np.zeros(0, np.int64)
    side = {"counts": np.array([5, 3, -1]), "sums": np.arange(7.0), "sample_keys": np.array([1, 2], np.uint64),
            "sample_x": np.ones((2, 3)), "sample_m": np.ones(2)}
    r = ChunkFoF(3, 0, z, z, z, np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), z, None, None, 10, side=side,
                 candidate_bits=np.packbits([1, 0, 1]), candidate_labels=np.array([0, 0], np.uint16))
    back = unpack_fof(*pack_fof(r))
    assert set(back.side) == set(side)
    for k, v in side.items():
        np.testing.assert_array_equal(back.side[k], v)
    np.testing.assert_array_equal(back.candidate_bits, r.candidate_bits)
    assert back.candidate_labels.dtype == np.uint16
    # a record written before the side was kept: no side, so the star side runs its own count pass
    arrays, meta = pack_fof(r)
    meta.pop("side")
    assert unpack_fof(arrays, meta).side is None


def test_records_kept_for_another_sample_size_give_no_subsample():
    """A resumed run at another budget keeps another superset: mixed sizes are not used, one size is."""
    from snapcheck.scale.runner import fused_sides

    def side(n):
        return {"counts": np.array([1, 1, -1]), "sums": np.zeros(7), "sample_n": np.array([n])}

    assert fused_sides([side(400_000), side(400_000)])[0] == 400_000
    assert fused_sides([side(400_000), side(125_000)])[0] is None  # the centre's own pass
    assert fused_sides([side(-1), side(-1)])[0] is None
    assert fused_sides([side(10), None]) is None and fused_sides(None) is None
    assert fused_sides([{"counts": np.zeros(3)}]) is None  # a record from before the size was kept


def test_quick_mode_solves_only_its_targets_however_narrow_the_margin(snapshot):
    """Quick mode solves the particles at h_min; with no margin the others' stored supports reach their own
    widths, and must not be solved (the in-memory quick mode keeps their stored density)."""
    from snapcheck.scale import plan_chunks
    from snapcheck.scale.density import solve_chunk

    snap = snapcheck.open(snapshot)
    plan = plan_chunks(snap, "4GB", grid=3, linking_length=25.0, ghost_margin=1.0)
    for chunk in plan.chunks[:4]:
        d = solve_chunk(plan, chunk, h_min=0.0, select=lambda h: np.arange(h.size) % 3 == 0)
        solved = np.arange(d.particle_ids.size) % 3 == 0
        assert np.all(np.isnan(d.densities[~solved])) and np.all(np.isfinite(d.densities[solved]))
