"""A small SWIFT snapshot with gas in the runaway zone, for the restart, determinism and per-particle tests.

The layout of ``conftest.swift_multi`` (periodic 10 kpc box, 8^3 top-level cells, 4 member files and
a virtual file; clumps on the box corner and at the centre, a sparse region, an empty block)
with 2e4 gas and 2e3 stars, h_min = 20 pc (stored h clamped there), stored densities of that
clamped solve and temperatures from 5 K to 1e4 K, so that the recomputed densities (h_min -> 0)
put gas in the runaway zone. Gas masses vary by +-30 % (the fixed-point sums are then not
trivially exact, as they are for equal masses). The stored densities carry a relative scatter of
1e-3, as a code's own solve at its tolerance (SWIFT: 1e-4) does: recomputed by the same solver to
1e-13, a density ratio would sit on the ratio histogram's bin edge at exactly 1, where the
chunk-dependent last bits of a solve (tests/scale/test_density.py) decide the bin.
"""

from __future__ import annotations

import numpy as np
import unyt

from .scale import BOX, STALE, make_gas, make_stars, particle_columns

OPTIONS = {"min_members": 20}


def write_zone_snapshot(path, n_gas: int = 20_000, n_stars: int = 2_000, seed: int = 13, nfiles: int = 4):
    """Write the snapshot (virtual file ``path`` and its members); return ``path``."""
    from snapcheck.io.write import write_swift
    from snapcheck.sph import density

    rng = np.random.default_rng(seed)
    gpos, sparse = make_gas(rng, n_gas)
    spos = make_stars(rng, n_stars)
    gm = 1e4 * rng.uniform(0.7, 1.3, len(gpos))
    res = density(unyt.unyt_array(gpos, "kpc"), unyt.unyt_array(gm, "Msun"), kernel="wendland_c2",
                  h_min=20 * unyt.pc, boxsize=BOX * unyt.kpc)
    h = res.smoothing_lengths.to_value("kpc")
    h[sparse] *= STALE
    u = 10 ** rng.uniform(-2.3, 1.9, len(gpos))  # km^2/s^2: T from ~5 K to ~1e4 K
    gas, stars = particle_columns(gpos, gm, h, spos, 1e4)
    scatter = 1.0 + rng.uniform(-1e-3, 1e-3, len(gpos))
    gas.update(densities=res.densities.to("Msun/kpc**3") * scatter, internal_energies=unyt.unyt_array(u, "km**2/s**2"))
    write_swift(path, boxsize=BOX * unyt.kpc, time=500 * unyt.Myr, gas=gas, stars=stars, softening=20 * unyt.pc,
                h_min_ratio=1.0, cells=8, nfiles=nfiles, virtual=True)
    return path


def comparable(summary: dict) -> dict:
    """summary.json of an audit without what differs between runs: times, the engine's run description, the path."""
    out = {k: v for k, v in summary.items() if k not in ("timings_s", "engine", "snapshot")}
    for key in ("snapshots",):
        if key in out:
            out[key] = [comparable(s) for s in out[key]]
    return out
