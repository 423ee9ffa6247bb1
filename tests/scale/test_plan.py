"""Chunk plans: whole cells, every particle owned once, memory sizing, the binning pass, file checks."""

import os
import shutil

import h5py
import numpy as np
import pytest

import snapcheck
from snapcheck.errors import CorruptDataError, InvalidParameterError, MissingFileError
from snapcheck.io.rows import check_files
from snapcheck.scale import plan_chunks
from snapcheck.scale.cells import ghost_cells, read_arrays
from snapcheck.scale.engines import SERIAL
from snapcheck.scale.ghosts import read_chunk
from snapcheck.scale.measure import measurer
from snapcheck.scale.memory import BYTES_PER_PARTICLE_BOUND
from snapcheck.units import parse_memory


def test_parse_memory():
    assert parse_memory("2GB") == 2_000_000_000
    assert parse_memory("512MiB") == 512 * 2**20
    assert parse_memory(1e9) == 1_000_000_000
    with pytest.raises(InvalidParameterError):
        parse_memory("lots")


def test_swift_plan_cells_partition(swift_plan, swift_multi):
    plan = swift_plan
    assert plan.table.source == "cells" and plan.table.ncells == 512
    assert len(plan) >= 27
    owner = np.concatenate([c.cells for c in plan.chunks])
    assert np.array_equal(np.sort(owner), np.arange(512))  # every cell in exactly one chunk
    assert sum(c.counts["gas"] for c in plan.chunks) == 200_000
    assert sum(c.counts["stars"] for c in plan.chunks) == 20_000
    # the empty corner octant: at least one chunk owns no gas and no stars
    assert any(c.counts["gas"] == 0 and c.counts["stars"] == 0 for c in plan.chunks)
    # no measurement asked for: the bound
    assert plan.bytes_per_particle == BYTES_PER_PARTICLE_BOUND and not plan.measured
    # the member files are read, not the virtual file
    assert len(plan.snapshot.files) == 8 and all(".hdf5" in f for f in plan.snapshot.files)


def test_budget_drives_chunk_count(swift_multi, swift_plan):
    bpp = 300.0
    big = plan_chunks(swift_multi, "4GB", bytes_per_particle=bpp, baseline=0, linking_length=25.0)
    assert len(big) == 1
    bisected = plan_chunks(swift_multi, "4GB", bytes_per_particle=bpp, baseline=0, linking_length=25.0,
                           min_chunks=27)
    assert len(bisected) >= 27
    assert np.array_equal(np.sort(np.concatenate([c.cells for c in bisected.chunks])), np.arange(512))
    budget = int(60_000 * bpp)  # room for ~60000 particles with ghosts
    small = plan_chunks(swift_multi, budget, bytes_per_particle=bpp, baseline=0, linking_length=25.0)
    assert len(small) > 4
    assert max(sum(c.estimate.values()) for c in small.chunks) * bpp <= budget or \
        any(np.prod(np.subtract(c.hi, c.lo)) == 1 for c in small.chunks)


def test_ghost_layer_holds_every_near_particle(swift_plan, swift_reference):
    """Read ghosts == brute force: every gas particle within w of an owned one, no more needed."""
    plan = swift_plan
    snap = swift_reference["snap"]
    pos = snap.gas.coordinates.to_value("pc")
    ids = swift_reference["ids"]
    box = plan.box
    for chunk in plan.chunks[::9]:
        w = 300.0
        data = read_chunk(plan, chunk, "gas", ["coordinates", "particle_ids"], w)
        own = data.columns["coordinates"][: data.n_owned]
        if own.shape[0] == 0:
            continue
        got = set(data.columns["particle_ids"].tolist())
        # brute force on a sample of the owned particles
        for x in own[:: max(1, len(own) // 20)]:
            d = pos - x
            d -= box * np.round(d / box)
            near = ids[np.einsum("ij,ij->i", d, d) < w * w]
            assert set(near.tolist()) <= got


def test_gadget_binning_pass(gadget_multi, tmp_path):
    plan = plan_chunks(gadget_multi, "1GB", min_chunks=8, linking_length=25.0, bytes_per_particle=300,
                       scratch=str(tmp_path / "cells"), cells_per_side=6)
    assert plan.table.source == "binned"
    assert len(plan.snapshot.files) == 4 and len(plan) >= 8
    t = plan.table.types["gas"]
    assert t.counts.sum() == 30_000 and t.hmax is not None
    # the row-to-cell files agree with the positions
    from snapcheck.io.rows import Rows

    for f, path in enumerate(t.cell_files):
        cid = np.load(path)
        x = read_arrays(plan.snapshot, "gas", ["coordinates"], Rows.from_ranges([(f, 0, len(cid))]))["coordinates"]
        ijk = plan.table.ijk[cid]
        lo = ijk * plan.table.size
        assert np.all((x >= lo - 1e-6) & (x < lo + plan.table.size + 1e-6))
    assert sum(len(read_chunk(plan, c, "gas", ["particle_ids"], 0.0).columns["particle_ids"])
               for c in plan.chunks) == 30_000


def test_missing_member_is_one_line_error_before_work(swift_multi, tmp_path):
    d = tmp_path / "copy"
    shutil.copytree(os.path.dirname(swift_multi), d)
    os.remove(d / "snap_0000.3.hdf5")
    with pytest.raises(MissingFileError) as info:
        plan_chunks(d / "snap_0000.hdf5", "1GB", bytes_per_particle=300)
    text = str(info.value)
    assert "\n" not in text and "snap_0000.3.hdf5" in text


def test_unreadable_member_is_one_line_error(swift_multi, tmp_path):
    d = tmp_path / "copy"
    shutil.copytree(os.path.dirname(swift_multi), d)
    metadata = snapcheck.open(d / "snap_0000.hdf5").metadata
    with open(d / "snap_0000.5.hdf5", "r+b") as fh:
        fh.truncate(1000)
    with pytest.raises(CorruptDataError) as info:
        check_files(metadata)
    assert "\n" not in str(info.value) and str(info.value).startswith(str(d / "snap_0000.5.hdf5"))
    # a dataset with the wrong number of rows
    shutil.copy(os.path.dirname(swift_multi) + "/snap_0000.5.hdf5", d / "snap_0000.5.hdf5")
    with h5py.File(d / "snap_0000.6.hdf5", "r+") as fh:
        data = fh["PartType0/Masses"][:-1]
        del fh["PartType0/Masses"]
        fh["PartType0/Masses"] = data
    with pytest.raises(CorruptDataError, match=r"snap_0000.6.hdf5: /PartType0/Masses has .* rows"):
        check_files(metadata)


def test_ghost_cells_wrap_periodic_boundary(swift_plan):
    plan = swift_plan
    corner = int(np.flatnonzero(np.all(plan.table.ijk == 0, axis=1))[0])
    g = ghost_cells(plan.table, np.array([corner]), "stars", 25.0, plan.box)
    far = plan.table.ijk[g]
    assert (far == 7).any()  # cells across the periodic boundary are ghosts of the corner cell


def test_measurement_skipped_only_when_it_cannot_change_the_chunks(swift_multi):
    """At BYTES_PER_PARTICLE_BOUND the snapshot fits in min_chunks chunks: the plan is the measured one's."""
    measure = measurer(SERIAL)
    quick = plan_chunks(swift_multi, "4GB", min_chunks=8, linking_length=25.0, measure=measure)
    assert not quick.measured and quick.bytes_per_particle == BYTES_PER_PARTICLE_BOUND
    assert quick.summary()["bytes_per_particle_measured"] is False
    # a budget that needs more chunks than min_chunks at the bound: measured
    tight = plan_chunks(swift_multi, int(150_000 * BYTES_PER_PARTICLE_BOUND), linking_length=25.0, measure=measure)
    assert tight.measured and 100 < tight.bytes_per_particle < BYTES_PER_PARTICLE_BOUND  # the bound holds here
    bpp = tight.bytes_per_particle
    measured = plan_chunks(swift_multi, "4GB", min_chunks=8, linking_length=25.0, bytes_per_particle=bpp)
    assert [c.cells.tolist() for c in quick.chunks] == [c.cells.tolist() for c in measured.chunks]
