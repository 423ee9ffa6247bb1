"""Gas partials add up: chunks of a snapshot combine to exactly the numbers of the whole (issue 13).

The split is random (not spatial): combine must not care how particles are grouped.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import unyt

import snapcheck
from snapcheck.criteria import Resolution
from snapcheck.criteria.zones import runaway_zone
from snapcheck.stages import (
    GasPartials,
    PhaseHistogram,
    RatioHistogram,
    gas_partials,
    read_gas,
    read_info,
    recompute,
)
from snapcheck.stages.gas import ZONE_BLOCK, chunk_partials
from snapcheck.stages.partials import LOG_NH_EDGES, LOG_RATIO_STEP, LOG_T_EDGES


def _partials(cols, nH_rec, converged, idx, zone, res, x_h):
    return gas_partials(cols.masses[idx], cols.nH_stored[idx], nH_rec[idx], cols.temperatures[idx],
                        cols.at_h_min[idx], converged[idx], zone=zone, resolution=res, zone_method="fit", X_H=x_h)


def _assert_same(whole: GasPartials, comb: GasPartials):
    assert comb.count == whole.count and comb.at_h_min_count == whole.at_h_min_count
    assert comb.nonconverged_count == whole.nonconverged_count
    np.testing.assert_array_equal(comb.zones.count, whole.zones.count)
    np.testing.assert_allclose(comb.zones.mass_Msun, whole.zones.mass_Msun, rtol=1e-12, atol=0)
    assert comb.nH_max_recomputed_cm3 == whole.nH_max_recomputed_cm3
    for key in ("stored", "recomputed"):
        a, b = comb.phase[key].mass_Msun, whole.phase[key].mass_Msun
        np.testing.assert_array_equal(comb.phase[key].count, whole.phase[key].count)  # counts: exactly
        assert comb.phase[key].count_outside == whole.phase[key].count_outside
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=0)  # masses: up to float rounding
        np.testing.assert_array_equal(a > 0, b > 0)
        np.testing.assert_allclose(comb.cumulative[key].mass_Msun, whole.cumulative[key].mass_Msun, rtol=1e-12,
                                   atol=0)
    for r_c, r_w in ((comb.ratio, whole.ratio), (comb.ratio_at_h_min, whole.ratio_at_h_min)):
        np.testing.assert_array_equal(r_c.counts, r_w.counts)
        assert (r_c.count, r_c.min, r_c.max) == (r_w.count, r_w.min, r_w.max)
        assert r_c.summary() == r_w.summary()


@pytest.fixture(scope="module")
def large(fixture_file):
    snap = snapcheck.open(fixture_file("swift/coldbox_hmin_large_0004.hdf5"))
    res = snap.resolution
    cols = read_gas(snap.gas, float(res.h_min.v))
    x_h = snap.hydrogen_mass_fraction
    dens = recompute(snap, cols, h_min_recompute_pc=0.0, X_H=x_h)
    return snap, res, cols, dens, runaway_zone(res, X_H=x_h), x_h


@pytest.mark.parametrize("n_parts", [2, 7, 64])
def test_random_chunks_of_a_real_snapshot_combine_to_the_whole(large, n_parts):
    snap, res, cols, dens, zone, x_h = large
    n = len(cols)
    whole = _partials(cols, dens.nH_recomputed, dens.converged, slice(None), zone, res, x_h)
    rng = np.random.default_rng(n_parts)
    part = rng.integers(0, n_parts, n)
    parts = [_partials(cols, dens.nH_recomputed, dens.converged, np.flatnonzero(part == k), zone, res, x_h)
             for k in range(n_parts)]
    comb = GasPartials.combine(rng.permutation(np.array(parts, dtype=object)).tolist())
    _assert_same(whole, comb)
    # and the whole is what the in-memory audit reports (it uses exactly these partials)
    s = snapcheck.audit(snap, quick=False).snapshots[0] if n_parts == 2 else None
    if s is not None:
        assert s.gas.zone_mass_Msun("recomputed") == whole.zone_mass_Msun("recomputed")
        assert s.gas.ratio.summary() == whole.ratio.summary()
        np.testing.assert_array_equal(s.gas.phase["recomputed"].mass_Msun, whole.phase["recomputed"].mass_Msun)


def test_unequal_masses_combine_to_1e12_and_counts_exactly():
    rng = np.random.default_rng(3)
    n = 20000
    m = 10 ** rng.uniform(4, 6, n)
    nH = 10 ** rng.normal(0, 2, n)
    nH_rec = nH * 10 ** rng.uniform(0, 2, n)
    T = 10 ** rng.uniform(1, 5, n)
    at = nH > 5
    conv = rng.random(n) > 0.01
    res = Resolution(1e5 * unyt.Msun, 200 * unyt.pc, h_min=50 * unyt.pc)
    zone = runaway_zone(res)

    def p(idx):
        return gas_partials(m[idx], nH[idx], nH_rec[idx], T[idx], at[idx], conv[idx], zone=zone, resolution=res,
                            zone_method="fit", X_H=0.74)

    whole = p(slice(None))
    part = rng.integers(0, 9, n)
    comb = GasPartials.combine([p(np.flatnonzero(part == k)) for k in range(9)])
    _assert_same(whole, comb)
    # totals are conserved: histogram inside + outside = all gas
    assert whole.phase["stored"].total_Msun == pytest.approx(m.sum(), rel=1e-12)
    assert whole.nonconverged_mass_Msun == pytest.approx(m[~conv].sum(), rel=1e-12)
    # zone masses equal the direct sums over the zone members
    inside = zone.contains(unyt.unyt_array(nH_rec, "cm**-3"), unyt.unyt_array(T, "K"))
    assert whole.zone_mass_Msun("recomputed") == pytest.approx(m[inside].sum(), rel=1e-12)


def test_ratio_quantiles_are_within_the_stated_accuracy_of_numpy():
    rng = np.random.default_rng(0)
    tol = 10 ** (LOG_RATIO_STEP / 2) - 1  # 1.15e-4, the docstring's bound
    for x in (10 ** rng.normal(0.3, 0.8, 100_001), np.ones(1000), 10 ** rng.uniform(-5, 9, 17), np.array([2.5])):
        h = RatioHistogram.from_values(x)
        for q in (0.0, 0.01, 0.5, 0.9, 0.99, 1.0):
            want = np.quantile(x, q)
            assert abs(h.quantile(q) / want - 1) <= tol * (1 + 1e-9), (x.size, q)
        assert h.min == x.min() and h.max == x.max()
    # the bound is tight enough to matter: 1e-3 would not have passed a ratio of exactly 1 to 1e-3 abs
    assert tol < 1.2e-4


def test_a_ratio_of_one_is_a_bins_centre_so_last_bit_differences_keep_its_bin():
    """A chunked solve returns a stored density to ~1e-13: the ratio's bin must not depend on which side of 1 it lands."""
    near_one = 1.0 + np.array([-3e-13, -1e-16, 0.0, 1e-16, 3e-13])
    h = RatioHistogram.from_values(near_one)
    (bins,) = np.nonzero(h.counts)
    assert bins.tolist() == [1 + 60_000]  # grid point k = 60,000 is log 0 (-6 + 60,000 x 1e-4), counts[0] the underflow
    assert h.quantile(0.5) == 1.0 and h.count == 5
    # a bin spans half a step either side of its grid point; the under- and overflow bins begin half a step out
    step = 10 ** LOG_RATIO_STEP
    edges = RatioHistogram.from_values(np.array([step ** 0.49, step ** 0.51, 1e-6, 10 ** (-6 - 0.6e-4), 1e10]))
    assert np.nonzero(edges.counts)[0].tolist() == [0, 1, 60_001, 60_002, edges.counts.size - 1]


def test_phase_histogram_has_the_contract_grid_and_bins_by_floor():
    assert LOG_NH_EDGES[0] == -8 and LOG_NH_EDGES[-1] == 14 and np.allclose(np.diff(LOG_NH_EDGES), 0.05)
    assert LOG_T_EDGES[0] == 0 and LOG_T_EDGES[-1] == 10 and np.allclose(np.diff(LOG_T_EDGES), 0.05)
    h = PhaseHistogram.from_particles(np.array([1.0, 1.0, 1e20, 0.0]), np.array([100.0, 100.0, 10.0, 10.0]),
                                      np.array([1.0, 2.0, 4.0, 8.0]))
    assert h.mass_Msun.shape == (440, 200)
    i, j = int(round((0 + 8) / 0.05)), int(round(2 / 0.05))
    assert h.mass_Msun[i, j] == 3.0 and h.mass_Msun.sum() == 3.0
    assert h.mass_outside_Msun == 12.0


def test_cumulative_mass_fraction_is_exact_at_the_grid_edges():
    rng = np.random.default_rng(1)
    nH = 10 ** rng.uniform(-3, 5, 5000)
    m = rng.uniform(1, 2, 5000)
    res = Resolution(1e5 * unyt.Msun, 200 * unyt.pc, h_min=50 * unyt.pc)
    g = gas_partials(m, nH, nH, np.full(5000, 100.0), nH > 1, np.ones(5000, bool), zone=runaway_zone(res),
                     resolution=res, zone_method="fit", X_H=0.74)
    x, above = g.cumulative_curves()["recomputed"]
    for k in (3, len(x) // 2, len(x) - 4):
        # an edge of the grid: the fraction of mass at or above it; particles exactly on an edge are
        # measure-zero here, so compare with a direct sum
        assert above[k] == pytest.approx(m[nH >= x[k]].sum() / m.sum(), abs=1e-12)
    assert math.isclose(above[0], 1.0) and above[-1] == pytest.approx(0.0, abs=1e-12)


def test_audit_from_combined_chunk_partials_equals_the_in_memory_audit(large):
    """What snapcheck.scale does: per-chunk partials -> combine -> finish_audit; same summary.json numbers."""
    import dataclasses

    from snapcheck.options import AuditOptions
    from snapcheck.pipeline import finish
    from snapcheck.stages import DensitySolve, GasColumns, RunResult, read_info
    from snapcheck.stages.gas import chunk_partials

    snap, res, cols, dens, zone, x_h = large
    in_memory = snapcheck.audit(snap).snapshots[0].summary()
    info = read_info(snap)
    part = np.random.default_rng(11).integers(0, 5, len(cols))
    parts = []
    for k in range(5):
        idx = np.flatnonzero(part == k)
        sub = GasColumns(*(getattr(cols, f.name)[idx] for f in dataclasses.fields(GasColumns)))
        parts.append(chunk_partials(info, sub, DensitySolve(dens.nH_recomputed[idx], dens.converged[idx]), "fit"))
    chunked = finish(snap, RunResult(info=info, partials=GasPartials.combine(parts)), AuditOptions()).summary()
    for entry in (in_memory, chunked):
        entry.pop("timings_s")
    assert chunked["runaway_zone"]["mass_recomputed_Msun"] == pytest.approx(
        in_memory["runaway_zone"]["mass_recomputed_Msun"], rel=1e-12)
    assert chunked["density_ratio"] == in_memory["density_ratio"]
    assert chunked["verdict"] == in_memory["verdict"] and chunked["status"] == in_memory["status"]
    assert chunked["recommendations"] == in_memory["recommendations"]
    assert len(chunked["zones"]) == len(in_memory["zones"]) == 5
    for a, b in zip(chunked["zones"], in_memory["zones"], strict=True):
        assert a["count_stored"] == b["count_stored"] and a["count_recomputed"] == b["count_recomputed"]
        assert a["mass_recomputed_Msun"] == pytest.approx(b["mass_recomputed_Msun"], rel=1e-12)


@pytest.mark.parametrize("block", [997, 4096, 10_000])
def test_zones_stage_in_blocks_gives_the_numbers_of_one_block(large, block):
    """chunk_partials bins ZONE_BLOCK particles at a time (peak memory); any block size gives the same floats."""
    snap, res, cols, dens, zone, x_h = large
    info = read_info(snap)
    one = chunk_partials(info, cols, dens, "fit", block=len(cols))
    blocks = chunk_partials(info, cols, dens, "fit", block=block)
    _assert_same(one, blocks)
    assert blocks.zones.mass_Msun.tolist() == one.zones.mass_Msun.tolist()  # exact sums: not only to 1e-12
    for key in ("stored", "recomputed"):
        np.testing.assert_array_equal(blocks.phase[key].mass_Msun, one.phase[key].mass_Msun)
        np.testing.assert_array_equal(blocks.cumulative[key].mass_Msun, one.cumulative[key].mass_Msun)
    assert (blocks.mass_Msun, blocks.at_h_min_mass_Msun) == (one.mass_Msun, one.at_h_min_mass_Msun)
    assert len(cols) > 3 * block and len(cols) < ZONE_BLOCK  # several blocks here, one in the audit


def test_read_gas_views_columns_already_in_internal_units():
    """Stage "read" copies no column that is float64 in Msun, cm^-3, K and pc already (peak memory)."""
    from snapcheck_testing.fakes import clumpy_disc_snapshot

    snap = clumpy_disc_snapshot(n_gas=3000, n_stars=300, n_gas_clumps=2, n_star_clumps=1)
    cols = read_gas(snap.gas, 77.5)
    for col, stored in ((cols.masses, snap.gas.masses), (cols.nH_stored, snap.gas.nH),
                        (cols.temperatures, snap.gas.temperatures), (cols.h_stored, snap.gas.smoothing_lengths)):
        assert col.dtype == np.float64 and np.shares_memory(col, stored.d)
    kpc = read_gas(type(snap.gas)("x", "/PartType0", masses=snap.gas.masses, nH=snap.gas.nH,
                                  temperatures=snap.gas.temperatures,
                                  smoothing_lengths=snap.gas.smoothing_lengths.to("kpc")), 77.5)
    assert not np.shares_memory(kpc.h_stored, snap.gas.smoothing_lengths.d)  # converted: its own array
    np.testing.assert_allclose(kpc.h_stored, cols.h_stored, rtol=1e-15)
