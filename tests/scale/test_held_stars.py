"""The chunked star stage reads its star columns once (snapcheck.scale.held): the same numbers, bit for bit.

Issue 29: on the galaxy in a box at 500 MB the chunked star passes (counts, the shrinking-sphere
steps, the FoF and members passes, the map) read every star again, 8.5-13.4 times its columns'
bytes. With the columns held, each star dataset is read about once, and every number is the one
of the passes over the files (the same arrays in the same order) and of the in-memory audit.

Snapshot: 3e4 gas and 1e4 stars of ``snapcheck_testing.scale`` (40 star clusters, one cut by the
periodic boundary), 20 % of the stars from the initial conditions (birth time -1), velocities;
SWIFT, 8 members, 8^3 cells; audited in 27+ chunks with the chunked star stage forced.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import unyt
from snapcheck_testing.scale import star_read_ratios, write_star_stage_snapshot

import snapcheck
from snapcheck.io.rows import RowReader, Rows

N_GAS, N_STARS = 30_000, 10_000
OPTIONS = {"min_members": 20, "memory_limit": "4GB", "min_chunks": 27}
STAR_DATASETS = ("Coordinates", "Masses", "ParticleIDs", "BirthTimes", "Velocities")


@pytest.fixture(scope="module")
def snapshot(tmp_path_factory):
    return write_star_stage_snapshot(tmp_path_factory.mktemp("held_stars") / "snap_0000.hdf5", N_GAS, N_STARS)


def _chunked(path, *, hold: bool, **kw):
    """A chunked audit with the chunked star stage forced (no gathering); ``hold=False``: nothing held."""
    import snapcheck.scale.gathered as gathered

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(gathered, "GATHER_BYTES_PER_STAR", float("inf"))
        if not hold:
            import snapcheck.scale.held as held

            mp.setattr(held, "HELD_FRACTION", 0.0)
        res = snapcheck.audit(path, **{**OPTIONS, **kw})
    return res, star_read_ratios()


@pytest.fixture(scope="module")
def in_memory(snapshot):
    return snapcheck.audit(snapshot, min_members=OPTIONS["min_members"])


@pytest.fixture(scope="module")
def held(snapshot):
    return _chunked(snapshot, hold=True)


@pytest.fixture(scope="module")
def from_files(snapshot):
    return _chunked(snapshot, hold=False)


def test_each_star_dataset_is_read_about_once(held):
    res, reads = held
    s = res.snapshots[0]
    assert s.engine["star_stage"] == "chunked" and s.engine["chunks"] >= 27
    assert set(reads) == set(STAR_DATASETS)
    for name, ratio in reads.items():
        assert ratio <= 1.05, (name, ratio)  # once (velocities: by the map's one pass within its radius)
    # the engine block says so too, per dataset over the audit's processes (before the map)
    datasets = s.engine["reads"]["datasets"]
    assert datasets["/PartType4/Coordinates"]["read_ratio"] <= 1.05
    assert datasets["/PartType4/Coordinates"]["needed_bytes"] == N_STARS * 24


def test_the_passes_over_the_files_read_the_stars_again(from_files):
    """What the held columns save: the FoF pass with its ghost layers, the members' rows and the map read them (3.1x)."""
    _, again = from_files
    assert again["Coordinates"] > 2.5 and again["Masses"] > 2.5 and again["ParticleIDs"] > 1.5


def test_held_bytes_within_the_fraction_of_the_budget(held, from_files):
    from snapcheck.scale.held import HELD_FRACTION

    s = held[0].snapshots[0]
    # positions, masses, IDs and birth times: 48 bytes a star, every star of the snapshot
    assert s.engine["star_columns_held_bytes"] == N_STARS * 48
    assert s.engine["star_columns_held_bytes"] <= HELD_FRACTION * s.engine["chunk_budget_bytes"]
    assert from_files[0].snapshots[0].engine["star_columns_held_bytes"] == 0


def _assert_identical(sa, sb):
    """Every number of the two audits bit for bit: gas partials, clumps, centre, star map."""
    for source in ("stored", "recomputed"):
        assert sa.gas.zone_mass_Msun(source) == sb.gas.zone_mass_Msun(source)
        assert sa.gas.zone_count(source) == sb.gas.zone_count(source)
    assert sa.gas.zone_table().equals(sb.gas.zone_table())
    np.testing.assert_array_equal(sa.gas.ratio.counts, sb.gas.ratio.counts)
    assert sa.clumps.table.equals(sb.clumps.table)
    np.testing.assert_array_equal(np.asarray(sa.clumps.centre_pc), np.asarray(sb.clumps.centre_pc))
    assert sa.clumps.n_stars == sb.clumps.n_stars
    assert [n for n in sa.notes if n.startswith("stars used")] == [n for n in sb.notes if n.startswith("stars used")]
    ma, mb = sa.figure_data.star_map, sb.figure_data.star_map
    assert set(ma) == set(mb)
    for key, value in ma.items():
        if key == "images":
            assert set(value) == set(mb["images"])
            for R, H in value.items():
                np.testing.assert_array_equal(mb["images"][R], H)
        elif isinstance(value, np.ndarray):
            np.testing.assert_array_equal(mb[key], value)
        else:
            assert mb[key] == value, key


def test_held_equals_the_passes_over_the_files_bit_for_bit(held, from_files):
    sa, sb = held[0].snapshots[0], from_files[0].snapshots[0]
    assert len(sa.clumps.table) >= 20
    _assert_identical(sa, sb)


def test_held_equals_in_memory(held, in_memory):
    _assert_like_in_memory(held[0].snapshots[0], in_memory.snapshots[0])


def _assert_like_in_memory(sa, sb):
    """Zone masses and counts exactly (exact sums), clumps' members and masses, centre and map to 1e-12."""
    for source in ("stored", "recomputed"):
        assert sa.gas.zone_mass_Msun(source) == sb.gas.zone_mass_Msun(source)
        assert sa.gas.zone_count(source) == sb.gas.zone_count(source)
    ca, cb = sa.clumps.table, sb.clumps.table
    assert list(ca["members"]) == list(cb["members"]) and len(ca) >= 20
    np.testing.assert_array_equal(ca["mass_Msun"], cb["mass_Msun"])
    for c in ("x_pc", "y_pc", "z_pc"):
        np.testing.assert_allclose(ca[c], cb[c], rtol=0, atol=1e-6)
    a, b = np.asarray(sa.clumps.centre_pc), np.asarray(sb.clumps.centre_pc)
    assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(b))
    assert sa.clumps.n_stars == sb.clumps.n_stars == N_STARS
    ma, mb = sa.figure_data.star_map, sb.figure_data.star_map
    assert ma["projection"] == mb["projection"] and set(ma["images"]) == set(mb["images"])
    for R, H in mb["images"].items():
        np.testing.assert_allclose(ma["images"][R], H, rtol=1e-12, atol=1e-9 * max(float(H.max()), 1.0))
    assert ma["r99_pc"] == mb["r99_pc"] and math.isclose(ma["mass_Msun"], mb["mass_Msun"], rel_tol=1e-12)


def test_dask_holds_on_the_driver_and_equals_in_memory(snapshot, in_memory):
    """Below DRIVER_ROWS stars a Dask audit's star passes run on its driver: held there, the same numbers."""
    pytest.importorskip("distributed")
    from snapcheck.scale import make_client

    client = make_client("local:2", memory_limit="1GB", quiet=True)
    try:
        res, _ = _chunked(snapshot, hold=True, client=client, memory_limit="1GB", min_chunks=8)
    finally:
        cluster = client.cluster
        client.close()
        cluster.close()
    s = res.snapshots[0]
    assert s.engine["engine"] == "dask" and s.engine["star_stage"] == "chunked"
    assert s.engine["star_columns_held_bytes"] == N_STARS * 48
    assert s.engine["reads"]["datasets"]["/PartType4/Coordinates"]["read_ratio"] <= 1.05
    _assert_like_in_memory(s, in_memory.snapshots[0])


def test_summary_validates_against_schema(held):
    jsonschema = pytest.importorskip("jsonschema")
    import json
    from importlib import resources

    schema = json.loads(resources.files("snapcheck.report").joinpath("summary_schema.json").read_text())
    jsonschema.validate(json.loads(json.dumps(held[0].summary)), schema)


def test_region_holds_its_cells_only_and_equals_the_files(snapshot):
    region = {"centre": [2.5, 2.5, 2.5] * unyt.kpc, "radius": 2.0 * unyt.kpc}
    (a, reads), (b, _) = (_chunked(snapshot, hold=h, region=region) for h in (True, False))
    sa, sb = a.snapshots[0], b.snapshots[0]
    held_bytes = sa.engine["star_columns_held_bytes"]
    assert 0 < held_bytes < N_STARS * 48  # the region's cells and their FoF layer, not every star
    assert reads["Coordinates"] < 1.0  # the region's share, once
    _assert_identical(sa, sb)


def test_held_reader_equals_the_files(snapshot):
    """Any rows (ranges, picks, files out of order, rows outside the held ones) read as the files give them."""
    snap = snapcheck.open(snapshot)
    stars = snap.stars
    reader = RowReader(snap.files, snap.metadata.particle_types["stars"])
    counts = stars.counts_per_file
    rng = np.random.default_rng(3)
    inner = Rows.from_ranges([(f, 0, n // 2) for f, n in enumerate(counts)])  # half of each member held
    held = stars.holding(["coordinates", "particle_ids"], inner)
    assert held.held_bytes == len(inner) * 32
    spec = snap.metadata.particle_types["stars"].fields
    for _ in range(20):
        segs = []
        for f in rng.permutation(len(counts))[:3]:
            n = counts[f] // 2
            if rng.uniform() < 0.5:
                a = int(rng.integers(0, n))
                segs.append(Rows.from_ranges([(int(f), a, int(rng.integers(a, n + 1)))]))
            else:
                segs.append(Rows.from_picks(int(f), np.sort(rng.choice(n, int(rng.integers(1, n)), replace=False))))
        rows = sum(segs[1:], segs[0])
        for name in ("coordinates", "particle_ids"):
            got = held.read_rows(name, rows)
            want = reader.read(spec[name], rows)
            assert got.dtype == want.dtype
            np.testing.assert_array_equal(got, want)
    outside = Rows.from_ranges([(0, 0, counts[0])])  # beyond the held half: read from the file
    np.testing.assert_array_equal(held.read_rows("coordinates", outside), reader.read(spec["coordinates"], outside))
    view = held.select_rows(inner)
    np.testing.assert_array_equal(view.masses, snap.stars.select_rows(inner).masses)  # not held: files
    held.release_held()
    assert held.held_bytes == 0
