"""End-to-end audits of the real SWIFT and Gadget-4 outputs in fixtures/ (conftest ``fixture_file``).

Reference numbers come from the fixtures' READMEs (measured on the files with SWIFT's own
restart at h_min -> 0) and from the paper's criteria; each test says which.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import unyt

import snapcheck


@pytest.fixture(scope="module")
def large(fixture_file):
    return snapcheck.audit(fixture_file("swift/coldbox_hmin_large_0004.hdf5")).snapshots[0]


@pytest.fixture(scope="module")
def small(fixture_file):
    return snapcheck.audit(fixture_file("swift/coldbox_hmin_small_0004.hdf5")).snapshots[0]


def test_large_h_min_run_has_more_gas_in_the_zone_with_recomputed_densities(large):
    # stored: 2.094e9 Msun (20,937 particles); recomputed: 2.166e9 Msun (21,659 particles)
    assert large.gas.zone_mass_Msun("recomputed") > large.gas.zone_mass_Msun("stored") > 0
    assert math.log10(large.gas.zone_mass_Msun("stored")) == pytest.approx(9.321, abs=0.01)
    assert math.log10(large.gas.zone_mass_Msun("recomputed")) == pytest.approx(9.336, abs=0.01)
    assert large.verdict.flagged and large.verdict.sentence.startswith("h_min is too large for this run")
    # n_H,hmin of eq. (8) for m_B = 1e5 Msun, h_min = 77.46 pc: 5.6 (100/77.46)^3 = 12.1 cm^-3 with
    # the paper's X_H = 0.74; the file's X_H = 0.752 (README) raises it in proportion
    assert large.nH_hmin_cm3 == pytest.approx(5.6 * (0.752 / 0.74) * (100 / 77.46) ** 3, rel=0.01)


def test_large_h_min_density_ratio_matches_the_fixture_readme(large):
    # README: recomputed/stored median 1.416, p90 6.84, p99 28.9, max 173.7; at h_min median 2.10
    r = large.gas.ratio.summary()
    assert r["median"] == pytest.approx(1.416, rel=0.005)
    assert r["p90"] == pytest.approx(6.84, rel=0.01)
    assert r["p99"] == pytest.approx(28.9, rel=0.01)
    assert r["max"] == pytest.approx(173.7, rel=0.005)
    assert large.gas.ratio_at_h_min.summary()["median"] == pytest.approx(2.10, rel=0.01)
    # README: 22,871 of 32,768 particles at h_min
    assert round(large.gas.fraction_at_h_min_number * large.gas.count) == 22871
    # README: recomputed n_H max 241,500 cm^-3
    assert large.recommendations.to_dict()["n_H_max_recomputed_cm3"] == pytest.approx(241500, rel=0.005)


def test_recommended_h_min_is_eq_11_at_the_highest_recomputed_density(large):
    # eq. (11): 8.3 pc (m_B/1e5 Msun)^1/3 (n_max/1e4)^-1/3 for X_H = 0.74; h ~ X_H^1/3 at fixed n_H
    rec = large.recommendations.to_dict()
    expected = 8.3 * (0.752 / 0.74) ** (1 / 3) * (rec["n_H_max_recomputed_cm3"] / 1e4) ** (-1 / 3)
    assert rec["h_min_max_pc"] == pytest.approx(expected, rel=0.02)
    assert rec["h_min_max_pc"] < large.info.resolution.to_dict()["h_min_pc"]
    # issue 27: that density is the collapse itself, a diagnostic sentence, not the verdict's recommendation
    assert f"{rec['h_min_max_pc']:.3g}" not in large.verdict.sentence
    assert any(f"h_min would have to be < {rec['h_min_max_pc']:.3g} pc" in m for m in rec["messages"])


def test_tiny_h_min_run_has_equal_stored_and_recomputed_zone_masses(small):
    # h_min = 0.031 pc: n_H,hmin ~ 2e11 cm^-3, no gas can be in the zone with either density
    assert small.gas.zone_mass_Msun("stored") == small.gas.zone_mass_Msun("recomputed") == 0.0
    assert small.gas.fraction_at_h_min_mass == 0.0
    assert not small.verdict.flagged and "small enough" in small.verdict.sentence
    # no particle is held at h_min, so recomputing changes little: median ratio 1 within 0.2 %
    assert small.gas.ratio.summary()["median"] == pytest.approx(1.0, abs=2e-3)
    assert small.recommendations.to_dict()["h_min_max_pc"] > small.info.resolution.to_dict()["h_min_pc"]


def test_sec_3_2_zones_partition_the_gas_mass(large):
    z = large.gas.zone_table().set_index("zone")
    sec32 = z.drop(index="runaway_collapse")
    for column in ("mass_stored_Msun", "mass_recomputed_Msun"):
        assert sec32[column].sum() == pytest.approx(large.gas.mass_Msun, rel=1e-12)
    assert z.loc["runaway_collapse", "mass_recomputed_Msun"] == large.gas.zone_mass_Msun("recomputed")


def test_quick_audit_agrees_with_the_full_one(large, fixture_file):
    quick = snapcheck.audit(fixture_file("swift/coldbox_hmin_large_0004.hdf5"), quick=True).snapshots[0]
    # quick mode keeps the stored densities of the particles not at h_min; in this mid-run snapshot
    # those are SWIFT's drifted predictions (README: 0.87-1.23 of a fresh kernel sum), so the zone
    # mass differs slightly: 2.153e9 vs 2.166e9 Msun (0.6 %)
    assert quick.gas.zone_mass_Msun("recomputed") == pytest.approx(large.gas.zone_mass_Msun("recomputed"), rel=0.01)
    assert quick.gas.zone_mass_Msun("recomputed") > quick.gas.zone_mass_Msun("stored")
    assert quick.gas.ratio.summary()["p99"] == pytest.approx(large.gas.ratio.summary()["p99"], rel=0.02)


def test_star_clumps_of_the_swift_fixture_match_swifts_own_fof(fixture_file):
    # README: SWIFT's in-run FoF on the stars (0.05 kpc, >= 10 members) found 7 groups of
    # 392, 192, 99, 49, 28, 20, 10 particles; the stars have no birth times.
    path = fixture_file("swift/clumps_stars_gas_0002.hdf5")
    result = snapcheck.audit(path, linking_length=50 * unyt.pc, min_members=10)
    s = result.snapshots[0]
    assert sorted(s.clumps.table["members"], reverse=True) == [392, 192, 99, 49, 28, 20, 10]
    assert s.clumps.counts["count"] == 7
    assert any("no birth times" in n for n in s.notes)
    # a 4 kpc periodic box is smaller than the paper's 50 kpc map: the map is the whole box along z
    # (every star, every clump drawn where its stars are), labelled as all stars (no birth times)
    sm = s.figure_data.star_map
    assert sm["radius_pc"] == pytest.approx(2000.0, rel=1e-6) and sm["whole_box"] and sm["which"] == "all"
    snap = snapcheck.open(path)
    assert len(sm["x_pc"]) == len(snap.stars) == 2815
    assert np.all(np.abs(sm["x_pc"]) <= 2000.0 + 1e-6) and np.all(np.abs(sm["y_pc"]) <= 2000.0 + 1e-6)
    assert sm["clump_inside"].all() and sm["mass_Msun"] == pytest.approx(float(snap.stars.masses.sum().to_value("Msun")))
    # the stars of the ICs are at rest: no face-on direction, the box's own axes
    np.testing.assert_array_equal(sm["rotation"], np.eye(3))
    summary = result.summary["snapshots"][0]["clumps"]
    assert summary["linking_length_pc"] == 50.0 and summary["min_members"] == 10


def test_gadget4_run_without_h_min_has_no_runaway_zone(fixture_file):
    # Gadget-4 applies no minimum smoothing length: n_H,hmin is infinite, the zone is empty, and a
    # recomputation reproduces the stored densities to the +-0.1 neighbour spread (README: ~4e-3)
    s = snapcheck.audit(fixture_file("gadget4/runC_isothermal_gasfof/snapshot_008.hdf5")).snapshots[0]
    assert s.info.code == "Gadget-4" and s.info.resolution.to_dict()["h_min_pc"] == 0.0
    assert math.isinf(s.nH_hmin_cm3)
    assert s.gas.zone_mass_Msun("stored") == s.gas.zone_mass_Msun("recomputed") == 0.0
    assert s.gas.ratio.summary()["median"] == pytest.approx(1.0, abs=1e-3)
    assert max(abs(s.gas.ratio.summary()["max"] - 1), abs(s.gas.ratio.summary()["min"] - 1)) < 1e-2
    entry = snapcheck.AuditResult([s]).summary["snapshots"][0]
    assert entry["gas"]["n_H_hmin_cm3"] is None
    assert np.isfinite(s.recommendations.to_dict()["h_min_max_pc"])


def test_cooling_run_with_stored_temperatures_matches_its_readme(fixture_file):
    # run 5 (ideal gas, cooling, 100 K floor; README): recomputed/stored median 1.420, p99 29.1, max 170.9
    s = snapcheck.audit(fixture_file("swift/coldbox_cool_hmin_large_0004.hdf5")).snapshots[0]
    assert s.gas.ratio.summary()["median"] == pytest.approx(1.420, rel=0.005)
    assert s.gas.ratio.summary()["p99"] == pytest.approx(29.1, rel=0.01)
    assert s.gas.ratio.summary()["max"] == pytest.approx(170.9, rel=0.005)
    # temperatures come from the file (>= the 100 K floor), not from an isothermal constant
    assert s.arrays.temperatures.min() >= 99.0 and np.ptp(s.arrays.temperatures) > 1.0
    assert s.gas.zone_mass_Msun("recomputed") > s.gas.zone_mass_Msun("stored") > 0


def test_progress_callable_sees_every_stage_of_every_snapshot(fixture_file):
    stages = []
    snapcheck.audit([fixture_file("swift/coldbox_hmin_small_0004.hdf5")] * 2, progress=stages.append, quick=True)
    assert stages == ["read", "density", "zones", "clumps", "haloes", "recommendations", "figures"] * 2
