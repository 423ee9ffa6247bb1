"""summary.json's engine record covers the whole chunked audit, the passes after the clump stage included.

Issue 29: "summary.json records the measured peak per process and the limit". The record (peak
resident memory per process, bytes read, file opens) used to end with the clump stage, before
the star map's pass over the star chunks (and the stars-per-halo pass) that ``finish`` runs for
the figures: a peak there was in no number of summary.json, and its files were opened again
after the record had closed them. These tests make the star map's pass allocate a known amount
and check that the record holds it, that every byte read is in the record, and that the files
are closed when a later stage fails.

Snapshot: 2e4 gas and 5e3 stars of ``snapcheck_testing.scale`` (SWIFT, 8 members, 8^3 cells),
audited in 8+ chunks with the chunked star stage forced.
"""

from __future__ import annotations

import importlib

import numpy as np
import pytest
from snapcheck_testing.scale import write_star_stage_snapshot

import snapcheck
import snapcheck.scale.gathered as gathered
import snapcheck.scale.runner as runner
from snapcheck.io.rows import FILES, READS
from snapcheck.scale.memory import process_memory

OPTIONS = {"min_members": 20, "memory_limit": "4GB", "min_chunks": 8}
EXTRA = 300_000_000
"""Bytes the star map's pass allocates and touches in these tests (well above the audit's own ~0.1 GB)."""
SLACK = 1 << 20


@pytest.fixture(scope="module")
def snapshot(tmp_path_factory):
    return write_star_stage_snapshot(tmp_path_factory.mktemp("session") / "snap_0000.hdf5", 20_000, 5_000)


def _audit(path, mp, star_map):
    mp.setattr(gathered, "GATHER_BYTES_PER_STAR", float("inf"))  # the chunked star stage and its map pass
    mp.setattr(runner, "chunked_star_map", star_map)
    return snapcheck.audit(path, **OPTIONS).snapshots[0]


def test_the_peak_of_the_star_map_pass_is_recorded(snapshot):
    original = runner.chunked_star_map
    seen = {}

    def heavy_star_map(*args, **kwargs):
        block = np.ones(EXTRA // 8)  # every page written: resident
        seen["rss"] = process_memory()[0]  # whatever the process held before, this is now resident
        del block
        return original(*args, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        engine = _audit(snapshot, mp, heavy_star_map).engine
    stages = engine["driver_peak_rss_by_stage"]
    # Linux's counters lag by up to a few hundred kB (per-thread RSS caching): 1 MB of slack
    assert stages["star map and haloes"] >= seen["rss"] - SLACK
    assert engine["peak_rss_bytes"]["driver"] >= seen["rss"] - SLACK
    assert seen["rss"] - SLACK > engine["start_rss_bytes"]["driver"]
    assert set(stages) == {"plan", "gas chunks", "clumps", "star map and haloes"}


def test_every_read_is_in_the_record_and_each_file_opened_once(snapshot):
    with pytest.MonkeyPatch.context() as mp:
        engine = _audit(snapshot, mp, runner.chunked_star_map).engine
    reads = engine["reads"]
    # READS counts from the audit's start; nothing was read after the record ended
    assert reads["columns_read_bytes"] == sum(READS.read.values())
    star_xyz = reads["datasets"]["/PartType4/Coordinates"]
    assert star_xyz["read_bytes"] == sum(v for (_, d), v in READS.read.items() if d == "/PartType4/Coordinates")
    assert reads["max_opens_per_file_per_process"] == 1
    assert reads["file_opens"] == 8  # the 8 member files, once each, the map's pass included


def test_a_failing_later_stage_still_ends_the_record(snapshot):
    audit_module = importlib.import_module("snapcheck.pipeline.audit")  # the package exports the function

    def broken(*args, **kwargs):
        raise RuntimeError("figures failed")

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(audit_module, "figure_data", broken)
        with pytest.raises(RuntimeError, match="figures failed"):
            _audit(snapshot, mp, runner.chunked_star_map)
    assert len(FILES._files) == 0  # the record's end closed the member files
