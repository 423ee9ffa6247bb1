"""Synthetic multi-file snapshots for the chunked engine (written once per session).

``swift_multi``: SWIFT, 8 member files + virtual file, 8^3 top-level cells, 2e5 gas and 2e4 stars
in a periodic 10 kpc box. Gas: a smooth background, Plummer clumps (one centred on the box corner,
so cut by the periodic boundary; one at the centre, where the first bisection cuts), a sparse
region (large supports spanning several chunks) and an empty block of cells (a chunk without
gas or stars on a 4^3 grid of chunks). Stored h: the SPH solve with h_min = 20 pc (dense gas clamped, as in the paper's
runs), except in the sparse region where it is stale (x 0.95), so that a first ghost layer of
ghost_margin = 1 is too thin there and the redo path runs. Stars: field stars and Plummer clusters, again one on the
corner and one at the centre.
``gadget_multi``: Gadget-4, 4 member files, no cell table, 3e4 gas and 4e3 stars.
"""

from __future__ import annotations

import numpy as np
import pytest
import unyt
from snapcheck_testing.scale import (  # noqa: F401  (re-exported for the fixtures below)
    BOX,
    LINK_KPC,
    LINK_PC,
    N_GAS,
    N_STARS,
    SPARSE_LO,
    STALE,
    TIGHT,
    by_id,
    canonical_partition,
    in_empty,
    in_sparse,
    make_gas,
    make_stars,
    particle_columns,
    plummer,
    stored_h,
)


@pytest.fixture(scope="session")
def swift_multi(tmp_path_factory):
    from snapcheck.io.write import write_swift

    rng = np.random.default_rng(13)
    gpos, sparse = make_gas(rng, N_GAS)
    spos = make_stars(rng, N_STARS)
    gm = np.full(len(gpos), 1e4)
    h = stored_h(gpos, gm, 20.0, "wendland_c2")
    h[sparse] *= STALE
    out = tmp_path_factory.mktemp("swift_multi") / "snap_0000.hdf5"
    gas, stars = particle_columns(gpos, gm, h, spos, 1e4)
    write_swift(out, boxsize=BOX * unyt.kpc, time=500 * unyt.Myr, gas=gas, stars=stars, softening=20 * unyt.pc,
                h_min_ratio=0.1, cells=8, nfiles=8, virtual=True)
    return out


@pytest.fixture(scope="session")
def gadget_multi(tmp_path_factory):
    from snapcheck.io.write import write_gadget4

    rng = np.random.default_rng(7)
    gpos, _ = make_gas(rng, 30_000)
    spos = make_stars(rng, 4000)
    gm = np.full(len(gpos), 1e5)
    h = stored_h(gpos, gm, 0.0, "cubic_spline", definition="gadget", n_ngb=64)
    out = tmp_path_factory.mktemp("gadget_multi") / "snapshot_000.hdf5"
    gas, stars = particle_columns(gpos, gm, h, spos, 1e5)
    write_gadget4(out, boxsize=BOX * unyt.kpc, time=500 * unyt.Myr, gas=gas, stars=stars, softening=50 * unyt.pc,
                  nfiles=4)
    return out


@pytest.fixture(scope="session")
def swift_plan(swift_multi):
    from snapcheck.scale import plan_chunks

    return plan_chunks(swift_multi, "1GB", grid=4, linking_length=LINK_PC, ghost_margin=1.0)


@pytest.fixture(scope="session")
def swift_reference(swift_multi):
    """In-memory density (tolerance TIGHT and the default 1e-4) and FoF of the whole snapshot."""
    import snapcheck
    from snapcheck.clumps import fof
    from snapcheck.sph import density

    snap = snapcheck.open(swift_multi)
    g = snap.gas
    kw = {"kernel": snap.kernel, "eta": snap.eta, "boxsize": snap.boxsize, "h_guess": g.smoothing_lengths,
          "h_min": 0 * unyt.pc}
    tight = density(g.coordinates, g.masses, tolerance=TIGHT, **kw)
    labels = fof(snap.stars.coordinates, LINK_KPC * unyt.kpc, boxsize=snap.boxsize, min_members=1)
    return {"ids": g.particle_ids.d.astype(np.int64), "tight": tight, "star_ids": snap.stars.particle_ids.d,
            "star_labels": labels, "star_pos": snap.stars.coordinates.to_value("kpc"), "snap": snap}


@pytest.fixture(scope="module")
def client():
    """A local Dask cluster of 2 workers x 1 GB for one test module (closed after it)."""
    from snapcheck.scale import make_client

    c = make_client("local:2", memory_limit="1GB", quiet=True)
    yield c
    cluster = c.cluster
    c.close()
    cluster.close()
