"""A Dask audit's star passes on the workers, each chunk's stars held by one worker (snapcheck.scale.held.WorkerHeld).

Issue 29: with at least ``DRIVER_ROWS`` (2e6) stars a Dask audit runs its star passes (counts, the
ID-keyed subsample and the shrinking-sphere steps, the face-on sums and the images, the FoF and
members passes) as tasks, and each read its chunks' stars from the files again. Now each chunk's
passes run on one worker, which reads the chunk's star columns (its cells and its FoF ghost layer)
on the first pass and keeps them for the others: every star dataset is read about once, and every
number is bit for bit the one of the passes over the files and, to rounding, the in-memory one.

Snapshot: the 3e4 gas and 1e4 stars of ``tests/scale/test_held_stars.py`` (40 star clusters, 20 %
initial stars); ``DRIVER_ROWS`` is lowered to 0 on the driver, so that the passes run as Dask tasks
as they do above 2e6 stars.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from snapcheck_testing.scale import write_star_stage_snapshot

import snapcheck
from snapcheck.scale.held import WORKER_HELD_FRACTION

pytest.importorskip("distributed")

N_GAS, N_STARS = 30_000, 10_000
OPTIONS = {"min_members": 20, "memory_limit": "1GB", "min_chunks": 8}


@pytest.fixture(scope="module")
def snapshot(tmp_path_factory):
    return write_star_stage_snapshot(tmp_path_factory.mktemp("dask_stars") / "snap_0000.hdf5", N_GAS, N_STARS)


def _on_workers(path, client, *, hold: bool):
    """A Dask audit whose star passes run as tasks (DRIVER_ROWS 0, no gathering); ``hold=False``: the workers hold nothing."""
    import snapcheck.scale.gathered as gathered
    import snapcheck.scale.held as held
    import snapcheck.scale.stars as stars

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(gathered, "GATHER_BYTES_PER_STAR", float("inf"))
        mp.setattr(stars, "DRIVER_ROWS", 0)
        if not hold:
            mp.setattr(held, "WORKER_HELD_FRACTION", 0.0)
        return snapcheck.audit(path, client=client, **OPTIONS).snapshots[0]


@pytest.fixture(scope="module")
def held(snapshot, client):
    return _on_workers(snapshot, client, hold=True)


@pytest.fixture(scope="module")
def from_files(snapshot, client):
    return _on_workers(snapshot, client, hold=False)


def test_workers_hold_their_chunks_stars(held, from_files):
    assert held.engine["engine"] == "dask" and held.engine["star_stage"] == "chunked"
    assert held.engine["star_columns_held_bytes"] == 0  # nothing on the driver
    on_workers = held.engine["star_columns_held_worker_bytes"]
    assert len(on_workers) == 2 and min(on_workers) > 0
    # positions, masses, IDs and birth times, 48 bytes a star, and 16 of index: every star once, and the whole
    # cells of each chunk's FoF ghost layer once more (8 chunks of 8^3 cells of 1.25 kpc here: 1.38x)
    assert N_STARS * 64 <= sum(on_workers) <= 1.5 * N_STARS * 64
    assert max(on_workers) <= WORKER_HELD_FRACTION * held.engine["chunk_budget_bytes"]
    assert "star_columns_held_worker_bytes" not in from_files.engine


def test_each_star_column_is_read_about_once(held, from_files):
    """The engine block's reads (the plan, gas chunks and clump stage over every process): once, against 1.8-3.9x."""
    now, before = held.engine["reads"]["datasets"], from_files.engine["reads"]["datasets"]
    for name in ("Coordinates", "Masses", "ParticleIDs", "BirthTimes"):
        key = f"/PartType4/{name}"
        assert now[key]["read_ratio"] <= 1.5, (name, now[key])  # the held rows (ghost cells included), once
        # from the files: the FoF pass and the members' rows (1.8x), the map's passes and the shrink steps
        assert before[key]["read_ratio"] >= (1.5 if name == "ParticleIDs" else 2.5), (name, before[key])
    assert before["/PartType4/Coordinates"]["read_ratio"] >= 2.5 * now["/PartType4/Coordinates"]["read_ratio"]


def test_held_equals_the_passes_over_the_files_bit_for_bit(held, from_files):
    sa, sb = held, from_files
    for source in ("stored", "recomputed"):
        assert sa.gas.zone_mass_Msun(source) == sb.gas.zone_mass_Msun(source)
        assert sa.gas.zone_count(source) == sb.gas.zone_count(source)
    np.testing.assert_array_equal(sa.gas.ratio.counts, sb.gas.ratio.counts)
    assert len(sa.clumps.table) >= 20 and sa.clumps.table.equals(sb.clumps.table)
    np.testing.assert_array_equal(np.asarray(sa.clumps.centre_pc), np.asarray(sb.clumps.centre_pc))
    assert sa.clumps.n_stars == sb.clumps.n_stars == N_STARS
    ma, mb = sa.figure_data.star_map, sb.figure_data.star_map
    assert set(ma) == set(mb) and set(ma["images"]) == set(mb["images"])
    for R, H in ma["images"].items():
        np.testing.assert_array_equal(mb["images"][R], H)
    assert ma["r99_pc"] == mb["r99_pc"] and ma["mass_Msun"] == mb["mass_Msun"]


def test_held_equals_in_memory(snapshot, held):
    ref = snapcheck.audit(snapshot, min_members=OPTIONS["min_members"]).snapshots[0]
    for source in ("stored", "recomputed"):
        assert held.gas.zone_mass_Msun(source) == ref.gas.zone_mass_Msun(source)
        assert held.gas.zone_count(source) == ref.gas.zone_count(source)
    ca, cb = held.clumps.table, ref.clumps.table
    assert list(ca["members"]) == list(cb["members"])
    np.testing.assert_array_equal(ca["mass_Msun"], cb["mass_Msun"])
    a, b = np.asarray(held.clumps.centre_pc), np.asarray(ref.clumps.centre_pc)
    assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(b))
    assert math.isclose(held.figure_data.star_map["mass_Msun"], ref.figure_data.star_map["mass_Msun"], rel_tol=1e-12)


def test_workers_drop_what_they_held(held, client):
    """After the star map every worker has dropped its chunks' star columns."""
    from snapcheck.scale.held import worker_held_bytes

    assert held.engine["star_columns_held_worker_bytes"]
    assert list(client.run(worker_held_bytes).values()) == [0, 0]
