"""Build SnapshotAudit objects from hand-made arrays, to test the report without real snapshots.

The numbers are chosen by hand (not computed by snapcheck), so report tests check that the
report shows exactly what it is given.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from snapcheck.pipeline import AuditResult, SnapshotAudit
from snapcheck.stages import (
    ClumpResult,
    FigureData,
    GasArrays,
    Recommendation,
    Recommendations,
    SnapshotInfo,
    Verdict,
    ZoneTally,
    gas_partials,
)


def _fake_gas(nH, nH_rec, T, m, res, zone_mass, zone_mass_stored):
    """Gas partials of the arrays, with the hand-made zone tally (row 0 "resolved", row 4 the runaway zone)."""
    import dataclasses

    from snapcheck.criteria.zones import runaway_zone

    partials = gas_partials(m, nH, nH_rec, T, nH > 12, np.ones(m.size, bool), zone=runaway_zone(res),
                            resolution=res, zone_method="fit", X_H=0.74)
    mass = np.zeros((5, 2))
    count = np.zeros((5, 2), dtype=np.int64)
    mass[0], count[0] = (1e8, 1e8), (1000, 1000)
    mass[4], count[4] = (zone_mass_stored, zone_mass), (int(zone_mass_stored / 1e5), int(zone_mass / 1e5))
    return dataclasses.replace(partials, zones=ZoneTally(mass, count))


def _fake_zone_map(rng, zone_mass, spread_pc=6000.0):
    """A zone-gas map of ``zone_mass`` Msun in 20 gas clumps within ``spread_pc``, with the audit's map entries."""
    from snapcheck.stages.figure_data import map_entries, map_partial, map_radii

    centres = rng.uniform(-spread_pc, spread_pc, (20, 3))
    x = (centres[:, None, :] + rng.normal(0, spread_pc / 75, (20, 50, 3))).reshape(-1, 3)
    m = np.full(len(x), zone_mass / len(x))
    return {"radius_pc": 25e3, "projection": "face-on", "mass_total_Msun": float(zone_mass),
            **map_entries(map_partial(x, m, map_radii(25e3)))}


def fake_snapshot_audit(name="fake_0001.hdf5", *, time_Myr=100.0, zone_mass=2.1e9, seed=0, n_gas=5000,
                        n_stars=3000, h_min_pc=77.5, n_clumps=3, zone_mass_stored=None,
                        nH_hmin_cm3=12.0, zone_spread_pc=6000.0) -> SnapshotAudit:
    import unyt

    from snapcheck.criteria.resolution import Resolution

    zone_mass_stored = zone_mass / 3 if zone_mass_stored is None else zone_mass_stored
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
    res = Resolution(1e5 * unyt.Msun, 250.0 * unyt.pc, h_min=h_min_pc * unyt.pc,
                     sources={"particle_mass": "file metadata", "softening": "file metadata", "h_min": "command line"})
    info = SnapshotInfo(filename=f"/data/{name}", name=name, code="SWIFT", time_Myr=time_Myr, redshift=None,
                        resolution=res)
    star_map = {"x_pc": xs[:, 0], "y_pc": xs[:, 1], "masses_Msun": np.full(n_stars, 1e5), "radius_pc": 25e3,
                "clump_x_pc": clumps["x_pc"].to_numpy(), "clump_y_pc": clumps["y_pc"].to_numpy(),
                "clump_massive": clumps["massive"].to_numpy(), "clump_mass_Msun": clumps["mass_Msun"].to_numpy(),
                "projection": "face-on"}
    advice = Recommendations(Recommendation(1e4, 8.3, 10.7, "the default, the reference density of eq. 11"),
                             Recommendation(2.4e5, 4.2, 5.5, "highest recomputed density of the snapshot"),
                             ("use h_min < 4.2 pc (eq. 11/15)",))
    flagged = zone_mass > 1e6
    sentence = (f"h_min is too large for this run: {zone_mass:.2g} Msun of gas is in the runaway collapse zone; "
                "recommended h_min < 4.2 pc.") if flagged else "No significant gas mass is in the runaway collapse zone."
    zone_map = _fake_zone_map(rng, zone_mass, zone_spread_pc) if zone_mass > 0 else {"mass_Msun": 0.0, "mass_total_Msun": 0.0}
    return SnapshotAudit(
        info=info, gas=_fake_gas(nH, nH_rec, T, m, res, zone_mass, zone_mass_stored),
        clumps=ClumpResult(clumps, (0.0, 0.0, 0.0), 25.0, 50, n_stars),
        recommendations=advice, figure_data=FigureData((nb, Tb), nH_hmin_cm3, jeans, star_map, zone_map),
        verdict=Verdict("flagged" if flagged else "ok", sentence), condition_ii="fit",
        arrays=GasArrays(m, nH, nH_rec, T, nH > 12), notes=("a note <with> markup & ampersand",),
        timings={"read": 0.1},
    )


def fake_result(n=1, same_run=False) -> AuditResult:
    snaps = []
    for i in range(n):
        snaps.append(fake_snapshot_audit(name=f"run_{i:04d}.hdf5", time_Myr=100.0 * (i + 1), seed=i,
                                         zone_mass=2.1e9 / (i + 1), h_min_pc=77.5 if same_run else 77.5 / 10 ** i))
    return AuditResult(snaps)


# ------------------------------------------------------------------------------------------
# an in-memory snapshot (duck-typed like snapcheck.io.Snapshot) of a clumpy rotating disc
# ------------------------------------------------------------------------------------------
class MemoryParticles:
    """Columns as unyt arrays; ``len()``; missing columns raise FieldNotFoundError like the reader's."""

    def __init__(self, filename, group, **columns):
        self._filename, self._group = filename, group
        self._columns = columns
        for k, v in columns.items():
            setattr(self, k, v)

    def __len__(self):
        return len(next(iter(self._columns.values())))

    @property
    def field_names(self):
        return tuple(self._columns)

    def __getattr__(self, item):
        from snapcheck.errors import FieldNotFoundError

        if item.startswith("_"):
            raise AttributeError(item)
        raise FieldNotFoundError(self._filename, self._group, item)


class MemorySnapshot:
    """Enough of snapcheck.io.Snapshot for recompute_density and audit."""

    def __init__(self, filename, gas, stars, resolution, boxsize=None, time_Myr=1000.0):
        import unyt

        self.filename = filename
        self.code = "SWIFT"
        self.time = unyt.unyt_quantity(time_Myr, "Myr")
        self.redshift = None
        self.boxsize = boxsize
        self.periodic = boxsize is not None
        self.resolution = resolution
        self.gas = gas
        self._stars = stars
        self.kernel = resolution.kernel
        self.eta = resolution.eta
        self.hydrogen_mass_fraction = 0.74
        self.parameters = {}
        self.particle_counts = {"gas": len(gas), "stars": len(stars) if stars is not None else 0}

    @property
    def stars(self):
        from snapcheck.errors import FieldNotFoundError

        if self._stars is None:
            raise FieldNotFoundError(self.filename, "/", "PartType4")
        return self._stars

    def with_resolution(self, source="user override", **kw):
        import copy

        clone = copy.copy(self)
        clone.resolution = self.resolution.replace(source=source, **kw)
        return clone


def clumpy_disc_snapshot(n_gas=20000, n_stars=4000, *, n_gas_clumps=40, n_star_clumps=8, stars_per_clump=120,
                         h_min_pc=77.5, softening_pc=250.0, particle_mass=1e5, seed=1, tilt_axis="x",
                         stored_h_min=True, workers=None, filename="memory_disc.hdf5"):
    """A rotating exponential disc of gas and stars with dense gas and star clumps.

    Stored densities are computed with the snapshot's h_min (like the simulation did), so a
    recomputation with h_min -> 0 finds the dense clumps. The disc's angular momentum points
    along ``tilt_axis`` so that a face-on projection has to rotate it.
    """
    import unyt

    from snapcheck.criteria.resolution import Resolution
    from snapcheck.sph import density

    rng = np.random.default_rng(seed)

    def disc(n, scale_pc=3000.0, height_pc=150.0, rmax_pc=20000.0):
        r = np.minimum(rng.gamma(2.0, scale_pc, n), rmax_pc)
        phi = rng.uniform(0, 2 * np.pi, n)
        z = rng.laplace(0, height_pc, n)
        pos = np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
        v = 200.0 * 1.0227  # 200 km/s in pc/Myr
        vel = np.column_stack([-v * np.sin(phi), v * np.cos(phi), np.zeros(n)])
        return pos, vel

    def clumps(n_clumps, members, radius_pc, rmin_pc=4000.0):
        r = rng.uniform(rmin_pc, 12000.0, n_clumps)
        phi = rng.uniform(0, 2 * np.pi, n_clumps)
        centres = np.column_stack([r * np.cos(phi), r * np.sin(phi), np.zeros(n_clumps)])
        pos = (centres[:, None, :] + rng.normal(0, radius_pc, (n_clumps, members, 3))).reshape(-1, 3)
        vel = np.zeros_like(pos)
        return pos, vel, centres

    n_clumped = n_gas_clumps * 100
    gpos, gvel = disc(n_gas - n_clumped)
    cpos, cvel, _ = clumps(n_gas_clumps, 100, 8.0)
    gpos, gvel = np.vstack([gpos, cpos]), np.vstack([gvel, cvel])
    n_cl_stars = n_star_clumps * stars_per_clump
    spos, svel = disc(n_stars - n_cl_stars)
    scpos, scvel, star_centres = clumps(n_star_clumps, stars_per_clump, 5.0)
    spos, svel = np.vstack([spos, scpos]), np.vstack([svel, scvel])
    if tilt_axis == "x":  # rotate the disc so that its spin is along x
        rot = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
        gpos, gvel, spos, svel = gpos @ rot.T, gvel @ rot.T, spos @ rot.T, svel @ rot.T
        star_centres = star_centres @ rot.T
    offset = np.array([50000.0, 50000.0, 50000.0])
    gpos, spos, star_centres = gpos + offset, spos + offset, star_centres + offset
    gm = np.full(len(gpos), particle_mass)
    res = Resolution(particle_mass * unyt.Msun, softening_pc * unyt.pc, h_min=h_min_pc * unyt.pc,
                     sources={"particle_mass": "test", "softening": "test", "h_min": "test"})
    stored = density(unyt.unyt_array(gpos, "pc"), unyt.unyt_array(gm, "Msun"), kernel="wendland_c2",
                     eta=1.2348, h_min=(h_min_pc if stored_h_min else 0.0) * unyt.pc, workers=workers)
    rho = stored.densities.to_value("Msun/pc**3")
    from snapcheck.units import density_to_nH

    nH = density_to_nH(unyt.unyt_array(rho, "Msun/pc**3")).to_value("cm**-3")
    T = np.clip(8000.0 * (nH / 0.1) ** -0.8, 20.0, 1e4)
    gas = MemoryParticles(filename, "/PartType0",
                          coordinates=unyt.unyt_array(gpos, "pc"), velocities=unyt.unyt_array(gvel, "pc/Myr"),
                          masses=unyt.unyt_array(gm, "Msun"), densities=unyt.unyt_array(rho, "Msun/pc**3"),
                          nH=unyt.unyt_array(nH, "cm**-3"),
                          smoothing_lengths=stored.smoothing_lengths.to("pc"), temperatures=unyt.unyt_array(T, "K"))
    born = np.concatenate([rng.uniform(0, 1000.0, n_stars - n_cl_stars), rng.uniform(800.0, 1000.0, n_cl_stars)])
    stars = MemoryParticles(filename, "/PartType4",
                            coordinates=unyt.unyt_array(spos, "pc"), velocities=unyt.unyt_array(svel, "pc/Myr"),
                            masses=unyt.unyt_array(np.full(len(spos), particle_mass), "Msun"),
                            birth_times=unyt.unyt_array(born, "Myr"),
                            particle_ids=np.arange(len(spos)))
    snap = MemorySnapshot(filename, gas, stars, res)
    snap.star_clump_centres_pc = star_centres
    return snap
