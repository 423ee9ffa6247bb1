"""A binning pass's row-to-cell files (snapshots without SWIFT's /Cells) are removed once the audit is done.

The pass writes 4 bytes a particle into a temporary directory (``TMPDIR``'s); before this test a
chunked audit of a Gadget-4 output left that directory behind, 400 MB for 1e8 particles per audit.
A directory the caller gives (``scratch=``) is the caller's and stays.
"""

import os
import tempfile

import pytest

import snapcheck
from snapcheck.errors import InvalidParameterError
from snapcheck.scale import plan_chunks
from snapcheck.scale.cells import remove_scratch

GADGET = "gadget4_cosmo/snapdir_003/snapshot_003.0.hdf5"


def _made(directory) -> list:
    return sorted(n for n in os.listdir(directory) if n.startswith("snapcheck-cells-"))


def test_a_chunked_audit_leaves_no_scratch_directory(fixture_file, tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    res = snapcheck.audit(str(fixture_file(GADGET)), memory_limit="4GB", min_chunks=4)
    e = res.snapshots[0].engine
    assert e["cell_source"] == "binned" and e["chunks"] >= 4  # the cells came from a binning pass
    assert _made(tmp_path) == []


def test_the_plans_own_scratch_goes_and_the_callers_stays(fixture_file, tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    path = str(fixture_file(GADGET))
    plan = plan_chunks(path, "1GB", bytes_per_particle=300.0, linking_length=25.0)
    made = _made(tmp_path)
    assert len(made) == 1 and plan.table.scratch_dir == str(tmp_path / made[0])
    assert all(os.path.exists(f) for tc in plan.table.types.values() for f in tc.cell_files)
    remove_scratch(plan.table)
    assert _made(tmp_path) == []
    mine = tmp_path / "mine"
    plan = plan_chunks(path, "1GB", bytes_per_particle=300.0, linking_length=25.0, scratch=str(mine))
    assert plan.table.scratch_dir is None
    remove_scratch(plan.table)
    assert len(os.listdir(mine)) > 0  # the caller's files, kept


def test_a_plan_refused_after_the_binning_pass_leaves_no_scratch(fixture_file, tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    with pytest.raises(InvalidParameterError, match="too small"):  # refused once the cells are known
        plan_chunks(str(fixture_file(GADGET)), "200kB", bytes_per_particle=300.0, linking_length=25.0)
    assert _made(tmp_path) == []
