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

BOX = 10.0  # kpc
N_GAS = 200_000
N_STARS = 20_000
STALE = 0.95  # stored h of the sparse region, over its solved value


SPARSE_LO = np.array([5.0, 3.5, 5.5])  # kpc; the sparse region is this + [0, 3.5) per axis


def in_empty(x):
    """The region without gas or stars: x, y >= 7.3 kpc, 2.3 <= z < 5.2 kpc (holds cells 6-7, 6-7, 2-3 of 8)."""
    return (x[:, 0] >= 7.3) & (x[:, 1] >= 7.3) & (x[:, 2] >= 2.3) & (x[:, 2] < 5.2)


def in_sparse(x):
    return np.all((x >= SPARSE_LO) & (x < SPARSE_LO + 3.5), axis=1)


def plummer(rng, n, centre, a):
    u = rng.uniform(1e-6, 0.97, n)
    r = a / np.sqrt(u ** (-2.0 / 3.0) - 1.0)
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1)[:, None]
    return np.asarray(centre) + v * np.minimum(r, 10 * a)[:, None]


def make_gas(rng, n):
    n_clump = int(0.3 * n)
    n_sparse = 2000
    n_bg = n - n_clump - n_sparse
    bg = rng.uniform(0, BOX, (3 * n_bg, 3))
    keep = ~in_empty(bg) & ~in_sparse(bg)
    bg = bg[keep][:n_bg]
    assert len(bg) == n_bg
    centres = [(0.0, 0.0, 0.0), (5.0, 5.0, 5.0)] + [tuple(c) for c in rng.uniform(0.5, 6.5, (8, 3))]
    per = np.full(len(centres), n_clump // len(centres))
    per[0] += n_clump - per.sum()
    clumps = np.concatenate([plummer(rng, k, c, 0.08) for k, c in zip(per, centres)])
    sparse = rng.uniform(0, 0.35 * BOX, (n_sparse, 3)) + SPARSE_LO
    pos = np.mod(np.concatenate([bg, clumps, sparse]), BOX)
    is_sparse = np.zeros(len(pos), bool)
    is_sparse[-n_sparse:] = True
    return pos, is_sparse


def make_stars(rng, n):
    n_field = int(0.4 * n)
    field = rng.uniform(0, BOX, (n_field, 3))
    field = field[~in_empty(field)]
    centres = [(0.0, 0.0, 0.0), (5.0, 5.0, 5.0), (2.5, 0.02, 7.0)] + [tuple(c) for c in rng.uniform(0.5, 6.5, (37, 3))]
    n_cl = n - len(field)
    per = np.full(len(centres), n_cl // len(centres))
    per[0] += n_cl - per.sum()
    clusters = np.concatenate([plummer(rng, k, c, 0.02) for k, c in zip(per, centres)])
    return np.mod(np.concatenate([field, clusters]), BOX)


def stored_h(pos, mass, h_min_pc, kernel, definition="swift", n_ngb=None):
    from snapcheck.sph import density

    kw = {} if n_ngb is None else {"n_ngb": n_ngb}
    res = density(unyt.unyt_array(pos, "kpc"), unyt.unyt_array(mass, "Msun"), kernel=kernel,
                  h_min=h_min_pc * unyt.pc, boxsize=BOX * unyt.kpc, definition=definition, **kw)
    return res.smoothing_lengths.to_value("kpc")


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
    gas = {"coordinates": unyt.unyt_array(gpos, "kpc"), "masses": unyt.unyt_array(gm, "Msun"),
           "smoothing_lengths": unyt.unyt_array(h, "kpc"),
           "particle_ids": np.arange(len(gpos), dtype=np.int64) + 1,
           "densities": unyt.unyt_array(np.ones(len(gpos)), "Msun/kpc**3"),
           "internal_energies": unyt.unyt_array(np.full(len(gpos), 100.0), "km**2/s**2")}
    stars = {"coordinates": unyt.unyt_array(spos, "kpc"), "masses": unyt.unyt_array(np.full(len(spos), 1e4), "Msun"),
             "particle_ids": np.arange(len(spos), dtype=np.int64) + 10_000_001}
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
    gas = {"coordinates": unyt.unyt_array(gpos, "kpc"), "masses": unyt.unyt_array(gm, "Msun"),
           "smoothing_lengths": unyt.unyt_array(h, "kpc"),
           "particle_ids": np.arange(len(gpos), dtype=np.int64) + 1,
           "densities": unyt.unyt_array(np.ones(len(gpos)), "Msun/kpc**3"),
           "internal_energies": unyt.unyt_array(np.full(len(gpos), 100.0), "km**2/s**2")}
    stars = {"coordinates": unyt.unyt_array(spos, "kpc"), "masses": unyt.unyt_array(np.full(len(spos), 1e5), "Msun"),
             "particle_ids": np.arange(len(spos), dtype=np.int64) + 10_000_001}
    write_gadget4(out, boxsize=BOX * unyt.kpc, time=500 * unyt.Myr, gas=gas, stars=stars, softening=50 * unyt.pc,
                  nfiles=4)
    return out


TIGHT = 1e-13  # h-solve tolerance at which chunked and in-memory solves agree to rounding
LINK_KPC = 0.025  # 25 pc, the paper's FoF linking length


def by_id(ids, *arrays):
    """Arrays reordered by ascending particle ID."""
    o = np.argsort(ids, kind="stable")
    return (np.asarray(ids)[o],) + tuple(np.asarray(a)[o] for a in arrays)


def canonical_partition(ids, labels):
    """(sorted IDs, smallest ID of each particle's group): equal for equal partitions."""
    ids, labels = by_id(np.asarray(ids, np.int64), np.asarray(labels, np.int64))
    smallest = np.full(int(labels.max(initial=-1)) + 1, np.iinfo(np.int64).max, np.int64)
    np.minimum.at(smallest, labels, ids)
    return ids, smallest[labels]


@pytest.fixture(scope="session")
def swift_plan(swift_multi):
    from snapcheck.scale import plan_chunks

    return plan_chunks(swift_multi, "1GB", grid=4, linking_length=LINK_KPC, ghost_margin=1.0)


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
