"""Shared test data and helpers of tests/scale (imported by tests/scale/conftest.py and the tests)."""

from __future__ import annotations

import numpy as np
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
    clumps = np.concatenate([plummer(rng, k, c, 0.08) for k, c in zip(per, centres, strict=True)])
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
    clusters = np.concatenate([plummer(rng, k, c, 0.02) for k, c in zip(per, centres, strict=True)])
    return np.mod(np.concatenate([field, clusters]), BOX)


def stored_h(pos, mass, h_min_pc, kernel, definition="swift", n_ngb=None):
    from snapcheck.sph import density

    kw = {} if n_ngb is None else {"n_ngb": n_ngb}
    res = density(unyt.unyt_array(pos, "kpc"), unyt.unyt_array(mass, "Msun"), kernel=kernel,
                  h_min=h_min_pc * unyt.pc, boxsize=BOX * unyt.kpc, definition=definition, **kw)
    return res.smoothing_lengths.to_value("kpc")


TIGHT = 1e-13  # h-solve tolerance at which chunked and in-memory solves agree to rounding
LINK_KPC = 0.025  # 25 pc, the paper's FoF linking length
LINK_PC = 25.0  # the same, in the unit of snapcheck.scale (pc)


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


def particle_columns(gas_pos, gas_mass, h, star_pos, star_mass: float) -> tuple[dict, dict]:
    """The gas and star columns the test writers take (kpc, Msun, km/s; IDs from 1 and 10,000,001)."""
    gas = {"coordinates": unyt.unyt_array(gas_pos, "kpc"), "masses": unyt.unyt_array(gas_mass, "Msun"),
           "smoothing_lengths": unyt.unyt_array(h, "kpc"),
           "particle_ids": np.arange(len(gas_pos), dtype=np.int64) + 1,
           "densities": unyt.unyt_array(np.ones(len(gas_pos)), "Msun/kpc**3"),
           "internal_energies": unyt.unyt_array(np.full(len(gas_pos), 100.0), "km**2/s**2")}
    stars = {"coordinates": unyt.unyt_array(star_pos, "kpc"),
             "masses": unyt.unyt_array(np.full(len(star_pos), star_mass), "Msun"),
             "particle_ids": np.arange(len(star_pos), dtype=np.int64) + 10_000_001}
    return gas, stars


def write_star_stage_snapshot(path, n_gas: int = 30_000, n_stars: int = 10_000, seed: int = 29) -> str:
    """A SWIFT snapshot (8 files, 8^3 cells) for the chunked star stage's tests; returns its path.

    Gas and stars of :func:`make_gas` / :func:`make_stars` in the 10 kpc box, stored h solved
    without h_min, 20 % of the stars from the ICs (birth time -1), the others born at 1-400 Myr,
    and star velocities (km/s), so that every star column the passes read is in the files.
    """
    from snapcheck.io.write import write_swift

    rng = np.random.default_rng(seed)
    gpos, _ = make_gas(rng, n_gas)
    spos = make_stars(rng, n_stars)
    gm = np.full(len(gpos), 1e4)
    gas, stars = particle_columns(gpos, gm, stored_h(gpos, gm, 0.0, "wendland_c2"), spos, 1e4)
    birth = np.where(rng.uniform(size=len(spos)) < 0.2, -1.0, rng.uniform(1.0, 400.0, len(spos)))
    stars.update(birth_times=unyt.unyt_array(birth, "Myr"),
                 velocities=unyt.unyt_array(rng.normal(0, 50, (len(spos), 3)), "km/s"))
    write_swift(path, boxsize=BOX * unyt.kpc, time=500 * unyt.Myr, gas=gas, stars=stars, softening=20 * unyt.pc,
                h_min_ratio=1.0, cells=8, nfiles=8)
    return str(path)


def star_read_ratios() -> dict:
    """This process's bytes read / dataset size of each star dataset since the last read-stats reset (an audit resets them)."""
    from snapcheck.io.rows import READS

    read, size = {}, {}
    for (_, d), v in READS.read.items():
        read[d] = read.get(d, 0) + v
    for (_, d), v in READS.needed.items():
        size[d] = size.get(d, 0) + v
    return {d.split("/")[-1]: read[d] / size[d] for d in read if d.startswith("/PartType4/")}


class ShippingEngine:
    """A distributed engine's ``submit`` run in this process: the arguments pickled and unpickled, as a worker gets them."""

    distributed = True

    def submit(self, fn, *args):
        import pickle

        fn, args = pickle.loads(pickle.dumps((fn, args), protocol=5))
        value = fn(*args)

        class Done:
            def result(self):
                return value

            def cancel(self):
                pass

        return Done()
