"""The same numbers for any chunk count and worker count (issue 29): exact combine of the gas partials.

Zone masses and counts, the sec. 3.2 zone table, the phase and cumulative histograms (masses and
counts), the density-ratio histogram, the clump catalogue and its IDs must be *identical* (not
close) in memory, on the serial loop with 1, 8 and 27 chunks and 1 or 2 threads, and on Dask with
1, 2 and 4 workers. Gas masses are summed as fixed-point integers (stages/exact_sum.py), so the
order and grouping of the chunks cannot change them; the per-particle densities of a chunk agree
with the in-memory solve to ~1e-13 (tests/scale/test_density.py), far from any bin edge here.
The highest recomputed density and the extreme density ratios are a max (min) over those
densities: equal to 1e-12.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from snapcheck_testing.zones import OPTIONS, write_zone_snapshot

import snapcheck
from snapcheck.criteria import Resolution
from snapcheck.criteria.zones import runaway_zone
from snapcheck.stages import GasPartials, gas_partials


@pytest.fixture(scope="module")
def snap_path(tmp_path_factory):
    return write_zone_snapshot(tmp_path_factory.mktemp("determinism") / "snap_0000.hdf5")


@pytest.fixture(scope="module")
def in_memory(snap_path):
    return snapcheck.audit(str(snap_path), **OPTIONS)


def assert_identical(a, b):
    sa, sb = a.snapshots[0], b.snapshots[0]
    ga, gb = sa.gas, sb.gas
    for source in ("stored", "recomputed"):
        assert ga.zone_mass_Msun(source) == gb.zone_mass_Msun(source)
        assert ga.zone_count(source) == gb.zone_count(source)
    assert sa.gas.zone_table().equals(sb.gas.zone_table())
    assert (ga.count, ga.mass_Msun, ga.at_h_min_count, ga.at_h_min_mass_Msun) == \
        (gb.count, gb.mass_Msun, gb.at_h_min_count, gb.at_h_min_mass_Msun)
    for k in ("stored", "recomputed"):
        np.testing.assert_array_equal(ga.phase[k].mass_Msun, gb.phase[k].mass_Msun)
        np.testing.assert_array_equal(ga.phase[k].count, gb.phase[k].count)
        assert ga.phase[k].mass_outside_Msun == gb.phase[k].mass_outside_Msun
        np.testing.assert_array_equal(ga.cumulative[k].mass_Msun, gb.cumulative[k].mass_Msun)
    np.testing.assert_array_equal(ga.ratio.counts, gb.ratio.counts)
    for key in ("count", "median", "p90", "p99"):  # read from the histogram's counts
        assert sa.gas.ratio.summary()[key] == sb.gas.ratio.summary()[key], key
    for key in ("min", "max"):  # extremes of the per-particle densities: their last bits depend on the chunk
        assert abs(sa.gas.ratio.summary()[key] - sb.gas.ratio.summary()[key]) <= 1e-12 * sa.gas.ratio.summary()[key], key
    assert abs(ga.nH_max_recomputed - gb.nH_max_recomputed) <= 1e-12 * ga.nH_max_recomputed
    assert sa.clumps.table.equals(sb.clumps.table)  # catalogue, IDs, members, masses, centres: bit for bit
    assert sa.verdict == sb.verdict  # status, sentence, reasons


@pytest.mark.parametrize(("chunks", "workers"), [(1, None), (8, 1), (8, 2), (27, 1), (27, 2)])
def test_serial_any_chunk_and_thread_count_is_identical_to_in_memory(snap_path, in_memory, chunks, workers):
    res = snapcheck.audit(str(snap_path), memory_limit="4GB", min_chunks=chunks, **{**OPTIONS, "workers": workers})
    assert res.snapshots[0].engine["chunks"] >= chunks
    assert in_memory.snapshots[0].gas.zone_mass_Msun("recomputed") > 1e6  # not vacuous
    assert_identical(in_memory, res)


@pytest.mark.slow
def test_dask_four_two_one_workers_identical_to_in_memory(snap_path, in_memory):
    """A LocalCluster of 4, then 2, then 1 worker (8+ chunks each): the in-memory numbers every time.

    One cluster per worker count (scaling a LocalCluster down races in distributed's bookkeeping).
    """
    pytest.importorskip("distributed")
    from snapcheck.scale import make_client

    for n_workers in (4, 2, 1):
        client = make_client(f"local:{n_workers}", memory_limit="1GB", quiet=True)
        cluster = client.cluster
        try:
            client.wait_for_workers(n_workers)
            res = snapcheck.audit(str(snap_path), client=client, memory_limit="1GB", min_chunks=8, **OPTIONS)
        finally:
            client.close()
            cluster.close()
        assert res.snapshots[0].engine["workers"] == n_workers
        assert_identical(in_memory, res)


def test_chunked_star_stage_gives_the_identical_catalogue(snap_path, in_memory):
    """The FoF across 27 chunks (forced) gives the in-memory catalogue and IDs exactly (members gathered in file order)."""
    import snapcheck.scale.gathered as gathered

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(gathered, "GATHER_BYTES_PER_STAR", float("inf"))
        res = snapcheck.audit(str(snap_path), memory_limit="4GB", min_chunks=27, **{**OPTIONS, "workers": 1})
    sa, sb = in_memory.snapshots[0], res.snapshots[0]
    assert sb.engine["star_stage"] == "chunked" and len(sa.clumps.table) >= 10
    cols = ["id", "members", "mass_Msun"]
    assert sa.clumps.table[cols].equals(sb.clumps.table[cols])
    for c in ("x_pc", "y_pc", "z_pc"):  # the centre of mass of the same members in the same order
        np.testing.assert_array_equal(sa.clumps.table[c], sb.clumps.table[c])


_RES = Resolution(1e5 * snapcheck.units.unyt.Msun, 200 * snapcheck.units.unyt.pc,
                  h_min=50 * snapcheck.units.unyt.pc)
_ZONE = runaway_zone(_RES)


def _partials(m, nH, nH_rec, T, idx):
    return gas_partials(m[idx], nH[idx], nH_rec[idx], T[idx], nH[idx] > 5, np.ones(idx.size, bool), zone=_ZONE,
                        resolution=_RES, zone_method="fit", X_H=0.74)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n_parts=st.integers(1, 12), spread=st.floats(0.0, 6.0))
def test_any_split_in_any_order_gives_identical_floats(seed, n_parts, spread):
    """Masses spread over up to 6 dex around m_B, split at random, combined in a random order: bit for bit."""
    rng = np.random.default_rng(seed)
    n = 3000
    m = 1e5 * 10 ** rng.uniform(-spread / 2, spread / 2, n)
    nH = 10 ** rng.normal(0, 2, n)
    nH_rec = nH * 10 ** rng.uniform(0, 2, n)
    T = 10 ** rng.uniform(1, 5, n)
    whole = _partials(m, nH, nH_rec, T, np.arange(n))
    part = rng.integers(0, n_parts, n)
    parts = [_partials(m, nH, nH_rec, T, np.flatnonzero(part == k)) for k in range(n_parts)]
    comb = GasPartials.combine([parts[i] for i in rng.permutation(n_parts)])
    assert comb.zones.mass_Msun.tobytes() == whole.zones.mass_Msun.tobytes()
    for k in ("stored", "recomputed"):
        assert comb.phase[k].mass_Msun.tobytes() == whole.phase[k].mass_Msun.tobytes()
        assert comb.cumulative[k].mass_Msun.tobytes() == whole.cumulative[k].mass_Msun.tobytes()
    assert (comb.mass_Msun, comb.at_h_min_mass_Msun) == (whole.mass_Msun, whole.at_h_min_mass_Msun)
    # and within float rounding of the plain float sums
    assert abs(whole.mass_Msun - m.sum()) <= 1e-13 * m.sum()
    np.testing.assert_allclose(whole.cumulative["stored"].mass_Msun.sum(), m.sum(), rtol=1e-13)
