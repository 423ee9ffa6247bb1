"""Per-halo tables in memory, chunked on the serial loop and on Dask: the same tables.

Counts (gas, zone, at h_min, stars, clumps) and masses are equal exactly (masses are fixed-point
sums, stages/exact_sum.py), density-ratio quantiles within the per-halo histogram's accuracy
(1 +- 1.15e-3): the chunked solve's densities agree with the in-memory ones to its 1e-10 tolerance,
so a particle's ratio may sit in the next bin. Real outputs: SWIFT (cells, virtual file),
GADGET-4 (binned chunks), and SWIFT's star-clump box (the chunked star pass and the clump votes).
"""

from __future__ import annotations

import numpy as np
import pytest
import unyt

import snapcheck
from snapcheck.stages.haloes import HALO_RATIO_STEP

INTEGER = ("halo_id", "members_catalogue", "gas_count", "zone_count_stored", "zone_count_recomputed", "at_h_min_count",
           "star_count", "clump_count")
MASSES = ("halo_mass_Msun", "x_pc", "y_pc", "z_pc", "radius_pc", "gas_mass_Msun", "zone_mass_stored_Msun",
          "zone_mass_recomputed_Msun", "at_h_min_mass_Msun", "star_mass_Msun", "clump_mass_Msun", "zone_fraction",
          "fraction_at_h_min", "redshift", "scale_factor")
QUANTILES = ("ratio_median", "ratio_p90", "ratio_p99", "ratio_max")
QUANTILE_RTOL = 2 * (10 ** (HALO_RATIO_STEP / 2) - 1)


def assert_same_tables(a, b):
    ta, tb = a.snapshots[0].haloes.table, b.snapshots[0].haloes.table
    assert list(ta.columns) == list(tb.columns) and len(ta) == len(tb)
    for c in INTEGER:
        assert ta[c].tolist() == tb[c].tolist(), c
    for c in MASSES:
        np.testing.assert_array_equal(tb[c].to_numpy(float), ta[c].to_numpy(float), err_msg=c)
    for c in QUANTILES:
        np.testing.assert_allclose(tb[c].to_numpy(float), ta[c].to_numpy(float), rtol=QUANTILE_RTOL, err_msg=c)
    assert a.snapshots[0].haloes.clump_halo_ids.tolist() == b.snapshots[0].haloes.clump_halo_ids.tolist()


CASES = {
    "swift_cosmo": ("swift_cosmo/snap_0003/snap_0003.hdf5", {}),
    "gadget4_cosmo": ("gadget4_cosmo/snapdir_003", {"quick": False}),  # no h_min: quick mode would solve nothing
    "swift_star_clumps": ("swift/clumps_stars_gas_0002.hdf5", {"linking_length": 50 * unyt.pc, "min_members": 10}),
}


@pytest.mark.parametrize("case", list(CASES))
def test_chunked_halo_tables_equal_the_in_memory_ones(fixture_file, case):
    relative, kwargs = CASES[case]
    kwargs = {"quick": True, **kwargs}
    path = fixture_file(relative)
    in_memory = snapcheck.audit(path, **kwargs)
    chunked = snapcheck.audit(path, memory_limit="2GB", min_chunks=8, **kwargs)
    assert chunked.snapshots[0].engine["chunks"] >= 8
    assert_same_tables(in_memory, chunked)
    if case == "swift_star_clumps":  # force the chunked star stage: FoF across chunks, then the star pass
        import snapcheck.scale.gathered as gathered

        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(gathered, "GATHER_BYTES_PER_STAR", float("inf"))
            star_chunked = snapcheck.audit(path, memory_limit="2GB", min_chunks=8, **kwargs)
        assert star_chunked.snapshots[0].engine["star_stage"] == "chunked"
        assert_same_tables(in_memory, star_chunked)


@pytest.mark.slow
def test_dask_halo_tables_equal_the_in_memory_ones(fixture_file):
    pytest.importorskip("distributed")
    paths = [fixture_file(CASES[c][0]) for c in ("swift_cosmo", "gadget4_cosmo")]
    in_memory = snapcheck.audit(paths, quick=True)
    on_dask = snapcheck.audit(paths, quick=True, client="local:2", memory_limit="1GB")
    for a, b in zip(in_memory.snapshots, on_dask.snapshots, strict=True):
        assert b.engine["engine"] == "dask"
        assert_same_tables(snapcheck.AuditResult([a]), snapcheck.AuditResult([b]))


def test_resumed_audit_reuses_halo_partials_only_of_the_same_catalogue(fixture_file, tmp_path):
    path = fixture_file(CASES["swift_cosmo"][0])
    kwargs = {"quick": True, "min_chunks": 8, "checkpoint_dir": tmp_path / "ck"}
    first = snapcheck.audit(path, **kwargs)
    again = snapcheck.audit(path, resume=True, **kwargs)
    e = again.snapshots[0].engine
    assert e["chunks_resumed"] == e["chunks"] and e["chunks_computed"] == 0
    assert_same_tables(first, again)
    # records with per-halo partials are not reused by an audit without the catalogue, and back
    without = snapcheck.audit(path, resume=True, haloes=False, **kwargs)
    assert without.snapshots[0].engine["chunks_computed"] == e["chunks"] and without.snapshots[0].haloes is None
    back = snapcheck.audit(path, resume=True, **kwargs)
    assert back.snapshots[0].engine["chunks_computed"] == e["chunks"]
    assert_same_tables(first, back)
