"""The audit on an in-memory rotating disc whose answers are known by construction."""

from __future__ import annotations

import numpy as np
import pytest
from snapcheck_testing.fakes import clumpy_disc_snapshot

import snapcheck


@pytest.fixture(scope="module")
def disc():
    snap = clumpy_disc_snapshot(n_gas=12000, n_stars=3000, n_gas_clumps=30, n_star_clumps=8, stars_per_clump=120,
                                tilt_axis="x")
    return snap, snapcheck.audit(snap).snapshots[0]


def test_every_planted_star_clump_is_found_where_it_was_put(disc):
    snap, s = disc
    # 8 clumps of 120 stars within ~5 pc, >= 50 members (the paper's N_min for 1e5 Msun)
    assert s.clumps.min_members == 50
    big = s.clumps.table[s.clumps.table["members"] >= 100]
    assert len(big) == 8
    found = big[["x_pc", "y_pc", "z_pc"]].to_numpy()
    for c in snap.star_clump_centres_pc:
        assert np.min(np.linalg.norm(found - c, axis=1)) < 5.0
    # planted 4-12 kpc from the galaxy centre: all outside the central 3 kpc
    assert big["outside_centre"].all()
    assert s.clumps.counts["count_massive"] == 0  # 120 x 1e5 Msun = 1.2e7 < 1e8 Msun


def test_tilted_disc_is_shown_face_on(disc):
    snap, s = disc
    # the disc spins along x; projected face-on, both map axes span the disc (scale length
    # 3 kpc), whereas the snapshot's own x-y projection would be edge-on (x spread ~150 pc)
    x, y = s.figure_data.star_map["x_pc"], s.figure_data.star_map["y_pc"]
    assert s.figure_data.star_map["projection"].startswith("face-on")
    assert 0.8 < np.std(x) / np.std(y) < 1.25
    assert np.std(x) > 3000.0
    raw = snap.stars.coordinates.to_value("pc")
    assert np.std(raw[:, 0]) < 500.0


def test_recomputation_finds_the_gas_clumps_hidden_below_h_min(disc):
    snap, s = disc
    # 30 clumps of 100 particles within 8 pc are far below h_min = 77.5 pc: the stored density
    # is held down, the recomputed one is not
    assert s.gas.ratio_at_h_min.summary()["max"] > 10.0
    # the cold (20 K) clump gas is the runaway zone: 30 x 100 x 1e5 Msun = 3e8 Msun
    assert s.gas.zone_mass_Msun("recomputed") == pytest.approx(3e8, rel=0.01)
    assert s.verdict.flagged
    assert s.recommendations.to_dict()["n_H_max_recomputed_cm3"] > 10 * snap.gas.nH.to_value("cm**-3").max()
