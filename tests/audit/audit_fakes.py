"""Build SnapshotAudit objects from hand-made arrays, to test the report without real snapshots.

The numbers are chosen by hand (not computed by snapcheck), so report tests check that the
report shows exactly what it is given.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from snapcheck.audit import AuditResult, SnapshotAudit, _cumulative


def fake_snapshot_audit(name="fake_0001.hdf5", *, time_Myr=100.0, zone_mass=2.1e9, seed=0, n_gas=5000,
                        n_stars=3000, h_min_pc=77.5, n_clumps=3) -> SnapshotAudit:
    rng = np.random.default_rng(seed)
    nH = 10 ** rng.normal(0.5, 1.2, n_gas)
    nH_rec = nH * np.where(nH > 10, 10 ** rng.uniform(0, 1.5, n_gas), 1.0)
    T = 10 ** rng.normal(3.0, 1.0, n_gas)
    m = np.full(n_gas, 1e5)
    nb = np.logspace(-6, 10, 161)
    Tb = 27.0 * (h_min_pc / 100) ** 5 * (250 / 700) ** -3 * (nb / 100)
    jeans = {n: (nb, 100.0 * n ** (2 / 3) * (nb / 100) ** (1 / 3)) for n in (1, 10, 100)}
    xs = rng.normal(0, 4000, (n_stars, 2))
    clumps = pd.DataFrame({"id": np.arange(1, n_clumps + 1), "members": 50 + 10 * np.arange(n_clumps)[::-1],
                           "mass_Msun": np.array([2e8, 5e7, 1e7, 8e6, 6e6, 5e6][:n_clumps]),
                           "x_pc": rng.uniform(-8000, 8000, n_clumps), "y_pc": rng.uniform(-8000, 8000, n_clumps),
                           "z_pc": np.zeros(n_clumps), "distance_pc": np.full(n_clumps, 5000.0),
                           "outside_centre": np.ones(n_clumps, bool),
                           "massive": np.array([True] + [False] * (n_clumps - 1))[:n_clumps]})
    zones = pd.DataFrame({"zone": ["resolved", "runaway collapse (sec. 3.1)"],
                          "mass_stored_Msun": [1e8, zone_mass / 3], "mass_recomputed_Msun": [1e8, zone_mass],
                          "count_stored": [1000, int(zone_mass / 3e5)], "count_recomputed": [1000, int(zone_mass / 1e5)]})
    return SnapshotAudit(
        filename=f"/data/{name}", name=name, code="SWIFT", time_Myr=time_Myr, redshift=None,
        resolution={"particle_mass_Msun": 1e5, "softening_pc": 250.0, "h_min_pc": h_min_pc, "h_min_ratio": 0.2,
                    "eta": 1.2348, "kernel": "wendland_c2", "softening_mode": "constant", "source": "file metadata",
                    "name": None},
        resolution_sources={"particle_mass": "file metadata", "softening": "file metadata", "h_min": "command line"},
        gas_count=n_gas, gas_mass_Msun=float(m.sum()), nH_hmin_cm3=12.0, fraction_at_h_min_mass=0.25,
        fraction_at_h_min_number=0.25, condition_ii="fit", zone_mass_stored_Msun=zone_mass / 3,
        zone_mass_recomputed_Msun=zone_mass, zone_count_stored=int(zone_mass / 3e5),
        zone_count_recomputed=int(zone_mass / 1e5), zones=zones,
        density_ratio={"count": n_gas, "median": 1.416, "p90": 6.84, "p99": 28.9, "max": 173.7, "min": 0.22},
        density_ratio_at_h_min={"count": 100, "median": 2.10, "p90": 9.0, "p99": 40.0, "max": 173.7, "min": 0.5},
        clumps=clumps, clump_counts={"count": n_clumps, "count_outside_centre": n_clumps, "count_massive": 1},
        linking_length_pc=25.0, min_members=50,
        recommendations={"h_min_max_pc": 4.2, "softening_min_subk_pc": 5.5, "n_H_max_recomputed_cm3": 2.4e5,
                         "messages": ["use h_min < 4.2 pc (eq. 11/15)"]},
        verdict=f"h_min is too large for this run: {zone_mass:.2g} Msun of gas is in the runaway collapse zone; "
                "recommended h_min < 4.2 pc.",
        flagged=zone_mass > 1e6, notes=["a note <with> markup & ampersand"], timings={"read": 0.1},
        nH_stored=nH, nH_recomputed=nH_rec, temperatures=T, masses=m, at_h_min=nH > 12,
        zone_nH_min_cm3=12.0, zone_boundary=(nb, Tb), jeans_lines=jeans,
        cumulative={"stored": _cumulative(nH, m), "recomputed": _cumulative(nH_rec, m)},
        star_map={"x_pc": xs[:, 0], "y_pc": xs[:, 1], "masses_Msun": np.full(n_stars, 1e5), "radius_pc": 25e3,
                  "clump_x_pc": clumps["x_pc"].to_numpy(), "clump_y_pc": clumps["y_pc"].to_numpy(),
                  "clump_massive": clumps["massive"].to_numpy(), "clump_mass_Msun": clumps["mass_Msun"].to_numpy(),
                  "projection": "face-on"},
    )


def fake_result(n=1, same_run=False) -> AuditResult:
    snaps = []
    for i in range(n):
        snaps.append(fake_snapshot_audit(name=f"run_{i:04d}.hdf5", time_Myr=100.0 * (i + 1), seed=i,
                                         zone_mass=2.1e9 / (i + 1), h_min_pc=77.5 if same_run else 77.5 / 10 ** i))
    return AuditResult(snaps)
