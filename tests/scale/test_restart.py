"""Restartable chunked audits (issue 29): chunk records, resume, and a SIGKILL half way.

A chunked audit with ``checkpoint_dir`` writes each chunk's record as it finishes; a resumed audit
reuses every valid record and computes the rest, with the numbers of an uninterrupted run (the
partials combine exactly). Records of other inputs, options or chunks, and damaged ones, are never
used. The kill test runs the audit in a subprocess, kills it with SIGKILL once about half of the
27 gas records exist, resumes, and counts what was computed again.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from snapcheck_testing import run_cli
from snapcheck_testing.zones import OPTIONS, comparable, write_zone_snapshot

import snapcheck
from snapcheck.outputs import CHECKPOINTS, is_checkpoint_dir

CHUNKS = 27
RUN = {"memory_limit": "4GB", "min_chunks": CHUNKS, "workers": 1, **OPTIONS}


@pytest.fixture(scope="module")
def snap_path(tmp_path_factory):
    return write_zone_snapshot(tmp_path_factory.mktemp("restart") / "snap_0000.hdf5")


@pytest.fixture(scope="module")
def uninterrupted(snap_path):
    """The chunked audit without checkpoints: the numbers every resumed run must give."""
    return snapcheck.audit(str(snap_path), **RUN)


@pytest.fixture(scope="module")
def first(snap_path, tmp_path_factory):
    """(the first checkpointed audit, its checkpoint directory): tests copy the directory before changing it."""
    ck = tmp_path_factory.mktemp("records") / "ck"
    return snapcheck.audit(str(snap_path), checkpoint_dir=ck, **RUN), ck


def _copy(first, tmp_path) -> Path:
    ck = tmp_path / "ck"
    shutil.copytree(first[1], ck)
    return ck


def _gas_records(directory) -> list:
    return sorted(p.name for p in Path(directory).glob("*-gas-*.sccr"))


def _same(a, b):
    assert comparable(a.summary) == comparable(b.summary)
    sa, sb = a.snapshots[0], b.snapshots[0]
    for k in ("stored", "recomputed"):
        np.testing.assert_array_equal(sa.gas.phase[k].mass_Msun, sb.gas.phase[k].mass_Msun)
        np.testing.assert_array_equal(sa.gas.cumulative[k].mass_Msun, sb.gas.cumulative[k].mass_Msun)
    assert sa.clumps.table.equals(sb.clumps.table)


def test_records_are_written_and_a_resumed_audit_computes_nothing(snap_path, uninterrupted, first, tmp_path):
    res, ck = first
    assert is_checkpoint_dir(ck) and len(_gas_records(ck)) == CHUNKS
    assert len(list(ck.glob("*-fof-*.sccr"))) == 0  # 2e3 stars: gathered, no FoF across chunks
    e = res.snapshots[0].engine
    assert (e["chunks"], e["chunks_computed"], e["chunks_resumed"]) == (CHUNKS, CHUNKS, 0)
    again = snapcheck.audit(str(snap_path), checkpoint_dir=_copy(first, tmp_path), resume=True, **RUN)
    e = again.snapshots[0].engine
    assert (e["chunks_computed"], e["chunks_resumed"]) == (0, CHUNKS)
    _same(uninterrupted, res)
    _same(uninterrupted, again)
    assert res.snapshots[0].gas.zone_mass_Msun("recomputed") > 1e6  # the comparison is not vacuous


def test_digests_change_with_every_input_and_option_that_changes_a_chunk(snap_path, tmp_path):
    from snapcheck.options import AuditOptions
    from snapcheck.scale.checkpoint import input_digest, options_digest
    from snapcheck.stages import read_info

    snap = snapcheck.open(snap_path)
    info = read_info(snap)
    base = dict(memory_limit="4GB", min_members=20)
    ref = options_digest(AuditOptions.create(**base), info)
    changed = [{"density_tolerance": 1e-6}, {"h_min_recompute": 1 * snapcheck.units.unyt.pc}, {"quick": True},
               {"condition_ii": "root"}, {"linking_length": 30 * snapcheck.units.unyt.pc}, {"min_members": 30},
               {"region": "sphere=5,5,5,2kpc"}]
    digests = [options_digest(AuditOptions.create(**{**base, **c}), info) for c in changed]
    other = read_info(snap.with_resolution(h_min_ratio=0.5))
    digests.append(options_digest(AuditOptions.create(**base), other))
    assert len(set(digests)) == len(digests) and ref not in digests
    # what only changes how the chunks run does not change the digest: they are reused
    for same in ({"memory_limit": "2GB"}, {"min_chunks": 8}, {"workers": 1}, {"memory_scope": "process"}):
        assert options_digest(AuditOptions.create(**{**base, **same}), info) == ref, same
    copy = tmp_path / "copy"
    shutil.copytree(snap_path.parent, copy)
    before = input_digest(snapcheck.open(copy / snap_path.name))
    member = sorted(copy.glob("snap_0000.*.hdf5"))[1]
    st = member.stat()
    os.utime(member, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    assert input_digest(snapcheck.open(copy / snap_path.name)) != before


def test_records_of_other_options_or_plans_are_never_used(snap_path, first, tmp_path):
    ck = _copy(first, tmp_path)
    other = snapcheck.audit(str(snap_path), checkpoint_dir=ck, resume=True, density_tolerance=1e-6, **RUN)
    assert other.snapshots[0].engine["chunks_computed"] == CHUNKS
    # a different plan (8 chunks of other cells): no chunk has the same cells
    eight = snapcheck.audit(str(snap_path), checkpoint_dir=_copy(first, tmp_path / "b"), resume=True,
                            memory_limit="4GB", min_chunks=8, **OPTIONS)
    e = eight.snapshots[0].engine
    assert e["chunks_computed"] == e["chunks"] >= 8


def test_damaged_or_misplaced_records_are_computed_again(snap_path, uninterrupted, first, tmp_path):
    ck = _copy(first, tmp_path)
    names = _gas_records(ck)
    data = (ck / names[0]).read_bytes()
    (ck / names[0]).write_bytes(data[: len(data) // 2])  # truncated
    raw = bytearray((ck / names[1]).read_bytes())
    raw[-10] ^= 0xFF  # one byte flipped
    (ck / names[1]).write_bytes(bytes(raw))
    shutil.copyfile(ck / names[3], ck / names[2])  # chunk 3's record under chunk 2's name: another digest
    res = snapcheck.audit(str(snap_path), checkpoint_dir=ck, resume=True, **RUN)
    assert res.snapshots[0].engine["chunks_computed"] == 3
    _same(uninterrupted, res)


def test_fresh_run_replaces_its_records_and_refuses_foreign_directories(snap_path, first, tmp_path):
    from snapcheck.scale.checkpoint import ChunkStore
    from snapcheck.stages import read_info

    ck = _copy(first, tmp_path)
    snap = snapcheck.open(snap_path)
    from snapcheck.options import AuditOptions

    store = ChunkStore.for_run(ck, snap, AuditOptions.create(**RUN), read_info(snap))
    assert store.clear() == CHUNKS and _gas_records(ck) == []  # what a fresh (not resumed) audit does first
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    with pytest.raises(snapcheck.SnapcheckError, match="not a snapcheck checkpoint directory"):
        snapcheck.audit(str(snap_path), checkpoint_dir=mine, **RUN)
    assert (mine / "notes.txt").read_text() == "mine" and sorted(os.listdir(mine)) == ["notes.txt"]
    with pytest.raises(snapcheck.SnapcheckError, match="resume.*needs checkpoint_dir"):
        snapcheck.audit(str(snap_path), resume=True, **RUN)


_KILLED_RUN = textwrap.dedent("""
    import sys
    import snapcheck
    snapcheck.audit(sys.argv[1], checkpoint_dir=sys.argv[2], memory_limit="4GB", min_chunks={chunks}, min_members=20,
                    workers=1)
    print("finished")
""")


@pytest.mark.slow
def test_sigkill_half_way_then_resume_redoes_only_the_unfinished(snap_path, uninterrupted, tmp_path):
    """SIGKILL once about half of the 27 gas records exist; the resumed audit computes at most 5 % more than were missing."""
    ck = tmp_path / "ck"
    script = tmp_path / "run.py"
    script.write_text(_KILLED_RUN.format(chunks=CHUNKS))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(snapcheck.__file__).parents[1]),
                                                        os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen([sys.executable, str(script), str(snap_path), str(ck)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 600
    try:
        while len(_gas_records(ck)) < CHUNKS // 2:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the audit did not write half of its records in 10 minutes"
            time.sleep(0.02)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
    assert proc.returncode == -signal.SIGKILL and b"finished" not in out
    written = len(_gas_records(ck))
    assert CHUNKS // 2 <= written < CHUNKS  # killed about half way, not at the end
    unfinished = CHUNKS - written
    res = snapcheck.audit(str(snap_path), checkpoint_dir=ck, resume=True, **RUN)
    e = res.snapshots[0].engine
    assert e["chunks_computed"] <= unfinished + math.ceil(0.05 * CHUNKS), (e, written)
    assert e["chunks_resumed"] >= written - math.ceil(0.05 * CHUNKS)
    _same(uninterrupted, res)


def test_cli_resume_writes_and_removes_its_checkpoints(snap_path, tmp_path):
    out = tmp_path / "report"
    args = ["audit", str(snap_path), "-o", str(out), "--memory-limit", "4GB", "--min-members", "20", "-q"]
    # a stopped run's records, as --resume finds them (written by the API into the report's checkpoint directory)
    out.mkdir()
    ref = snapcheck.audit(str(snap_path), checkpoint_dir=out / CHECKPOINTS, memory_limit="4GB", min_members=20)
    r = run_cli([*args, "--resume"])
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    e = summary["snapshots"][0]["engine"]
    assert e["chunks_computed"] == 0 and e["chunks_resumed"] == e["chunks"] >= 1
    assert not (out / CHECKPOINTS).exists()  # the audit is complete: its records are removed
    assert summary["snapshots"][0]["runaway_zone"] == json.loads(json.dumps(ref.summary))["snapshots"][0][
        "runaway_zone"]
    r = run_cli(["audit", str(snap_path), "--json", str(tmp_path / "s.json"), "--resume"])
    assert r.returncode == 2 and r.stderr.strip().startswith("snapcheck: error: --resume") and "-o DIR" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "s.json").exists()
