"""The per-halo audit on the codes' own outputs: per-halo rows add up to the whole-box numbers.

Truth: the whole-snapshot audit (its GasPartials), a brute-force per-halo recount from the
in-memory audit's per-particle arrays and the catalogue's membership, the codes' own catalogues
(SWIFT ``Sizes`` and ``Masses`` of the star FoF groups, GADGET-4 ``GroupLenType``/``GroupMassType``).
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest
import unyt

import snapcheck
from snapcheck.criteria import zones as crit_zones
from snapcheck.report.json_summary import validate_summary
from snapcheck.stages.gas import runaway_mask
from snapcheck.stages.haloes import HALO_RATIO_STEP, gas_labels

COUNTS = ("gas_count", "zone_count_stored", "zone_count_recomputed", "at_h_min_count", "star_count", "clump_count")
MASSES = ("gas_mass_Msun", "zone_mass_stored_Msun", "zone_mass_recomputed_Msun", "at_h_min_mass_Msun", "star_mass_Msun")


@pytest.fixture(scope="module")
def swift_audit(fixture_file):
    return snapcheck.audit(fixture_file("swift_cosmo/snap_0003/snap_0003.hdf5"))


def assert_rows_sum_to_the_snapshot(s):
    t = s.haloes.table
    assert int(t["gas_count"].sum()) == s.gas.count
    assert int(t["zone_count_stored"].sum()) == s.gas.zone_count("stored")
    assert int(t["zone_count_recomputed"].sum()) == s.gas.zone_count("recomputed")
    assert int(t["at_h_min_count"].sum()) == s.gas.at_h_min_count
    assert float(t["gas_mass_Msun"].sum()) == pytest.approx(s.gas.mass_Msun, rel=1e-12)
    assert float(t["zone_mass_stored_Msun"].sum()) == pytest.approx(s.gas.zone_mass_Msun("stored"), rel=1e-12, abs=1e-300)
    assert float(t["zone_mass_recomputed_Msun"].sum()) == pytest.approx(s.gas.zone_mass_Msun("recomputed"), rel=1e-12,
                                                                        abs=1e-300)
    assert float(t["at_h_min_mass_Msun"].sum()) == pytest.approx(s.gas.at_h_min_mass_Msun, rel=1e-12, abs=1e-300)
    assert int(t["clump_count"].sum()) == s.clumps.counts["count"]
    assert int(t["star_count"].sum()) == s.clumps.n_stars


def test_swift_halo_rows_sum_to_the_box_and_are_the_brute_force_recount(swift_audit, fixture_file):
    s = swift_audit.snapshots[0]
    t = s.haloes.table
    assert len(t) == 20 and t["halo_id"].tolist()[-1] == -1  # 19 FoF groups + the gas outside them
    assert s.gas.zone_mass_Msun("recomputed") > 1e11  # the 1.0e11 Msun of zone gas at z ~ 3
    assert_rows_sum_to_the_snapshot(s)
    # brute force: each halo's zone mass and quantiles from the particles themselves
    snap = snapcheck.open(fixture_file("swift_cosmo/snap_0003/snap_0003.hdf5"))
    cat = s.haloes.catalogue
    labels = gas_labels(snap, cat)
    rows = np.where(labels >= 0, labels, len(cat))
    a = s.arrays
    zone = crit_zones.runaway_zone(s.info.resolution, condition_ii="fit", X_H=s.info.X_H)
    for col, nH in (("zone_mass_stored_Msun", a.nH_stored), ("zone_mass_recomputed_Msun", a.nH_recomputed)):
        inside = runaway_mask(nH, a.temperatures, zone)
        np.testing.assert_allclose(t[col], np.bincount(rows[inside], weights=a.masses[inside], minlength=len(t)),
                                   rtol=1e-12, atol=0)
    np.testing.assert_array_equal(t["at_h_min_count"], np.bincount(rows[a.at_h_min], minlength=len(t)))
    ratio = a.nH_recomputed / a.nH_stored
    tol = 10 ** (HALO_RATIO_STEP / 2) - 1 + 1e-12
    for r in range(len(t)):
        mine = ratio[rows == r]
        for q, col in ((0.5, "ratio_median"), (0.9, "ratio_p90"), (0.99, "ratio_p99")):
            assert t[col].iloc[r] == pytest.approx(np.quantile(mine, q), rel=tol), (r, col)
        assert t["ratio_max"].iloc[r] == mine.max()
    # every halo's gas is its members: SWIFT's Sizes minus its DM
    assert t["gas_count"].iloc[:-1].tolist() == [207, 136, 89, 54, 48, 38, 32, 777, 103, 96, 97, 106, 78, 61, 60, 49, 58,
                                                 41, 35]
    assert (t["members_catalogue"].iloc[:-1] == cat.sizes).all()


def test_swift_summary_ranks_the_most_affected_haloes(swift_audit):
    summary = swift_audit.summary
    validate_summary(summary)
    h = summary["snapshots"][0]["haloes"]
    assert h["kind"] == "SWIFT FoF" and h["count"] == 19 and h["membership"] == "FOFGroupIDs"
    top = h["top_by_zone_mass"]
    masses = [r["zone_mass_recomputed_Msun"] for r in top]
    assert masses == sorted(masses, reverse=True) and top[0]["halo_id"] == 8  # the largest group holds most
    assert h["totals"]["all"]["zone_mass_recomputed_Msun"] == pytest.approx(
        summary["snapshots"][0]["runaway_zone"]["mass_recomputed_Msun"], rel=1e-12)
    assert h["totals"]["in_haloes"]["zone_mass_recomputed_Msun"] + h["outside"]["zone_mass_recomputed_Msun"] == \
        pytest.approx(h["totals"]["all"]["zone_mass_recomputed_Msun"], rel=1e-12)
    m_b = summary["snapshots"][0]["resolution"]["particle_mass_Msun"]
    assert h["mass_cut_Msun"] == pytest.approx(100 * m_b)
    fractions = [r["zone_fraction"] for r in h["top_by_zone_fraction"]]
    assert fractions == sorted(fractions, reverse=True)
    assert all(r["halo_mass_Msun"] >= h["mass_cut_Msun"] for r in h["top_by_zone_fraction"])
    assert summary["snapshots"][0]["mode"]["mode"] == "box"
    assert summary["snapshots"][0]["scale_factor"] == pytest.approx(2.0 / 7.0, rel=1e-12)


def test_gadget4_halo_rows_sum_to_the_box(fixture_file):
    s = snapcheck.audit(fixture_file("gadget4_cosmo/snapdir_003")).snapshots[0]
    assert s.haloes.catalogue.kind == "GADGET-4 FoF" and len(s.haloes.haloes) == 32
    assert_rows_sum_to_the_snapshot(s)
    assert s.haloes.table["gas_count"].iloc[:-1].sum() == 988  # README: sum of GroupLenType gas


def test_star_clumps_lie_in_swifts_own_star_groups(fixture_file):
    # README: SWIFT's star FoF (0.05 kpc, >= 10) of clumps_stars_gas_0002 has 7 groups of 392..10 stars;
    # snapcheck's clumps with the same linking are those groups, each in the halo it is
    path = fixture_file("swift/clumps_stars_gas_0002.hdf5")
    s = snapcheck.audit(path, linking_length=50 * unyt.pc, min_members=10).snapshots[0]
    t = s.haloes.table
    assert_rows_sum_to_the_snapshot(s)
    assert t["clump_count"].tolist() == [1] * 7 + [0]
    assert t["star_count"].tolist() == [392, 192, 99, 49, 28, 20, 10, 2815 - 790]
    with h5py.File(fixture_file("swift/fof_clumps_stars_gas_0002.hdf5"), "r") as fh:
        masses = fh["Groups/Masses"][...] * 1.98841e43 / 1.98841586e33
    np.testing.assert_allclose(t["clump_mass_Msun"].iloc[:7], masses, rtol=1e-6)
    np.testing.assert_allclose(t["star_mass_Msun"].iloc[:7], masses, rtol=1e-6)
    assert sorted(s.haloes.clump_halo_ids.tolist()) == list(range(1, 8))
    assert s.clumps.counts["count_outside_centre"] is None and s.mode == "box"  # a 4 kpc box the gas fills


def test_gadget4_star_mass_per_halo_is_groupmasstype(fixture_file):
    path = fixture_file("gadget4/runA_adiabatic_dmfof/snapshot_009.hdf5")
    s = snapcheck.audit(path).snapshots[0]
    with h5py.File(fixture_file("gadget4/runA_adiabatic_dmfof/fof_tab_009.hdf5"), "r") as fh:
        length_type, mass_type = fh["Group/GroupLenType"][...], fh["Group/GroupMassType"][...]
    t = s.haloes.table
    assert t["star_count"].iloc[:-1].tolist() == length_type[:, 4].tolist()
    assert t["gas_count"].iloc[:-1].tolist() == length_type[:, 0].tolist()
    np.testing.assert_allclose(t["star_mass_Msun"].iloc[:-1], mass_type[:, 4] * 1.989e43 / 1.98841586e33, rtol=1e-10)
    assert_rows_sum_to_the_snapshot(s)


def test_no_catalogue_and_haloes_none_give_no_halo_table(fixture_file):
    s = snapcheck.audit(fixture_file("swift/coldbox_hmin_small_0004.hdf5"), quick=True).snapshots[0]
    assert s.haloes is None and s.summary()["haloes"] is None
    t = snapcheck.audit(fixture_file("swift_cosmo/snap_0003/snap_0003.hdf5"), haloes=False, quick=True).snapshots[0]
    assert t.haloes is None and any("--haloes none" in n for n in t.notes)
