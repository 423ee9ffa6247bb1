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
from zone_support import OPTIONS, comparable, write_zone_snapshot

import snapcheck
from snapcheck.outputs import CHECKPOINTS, is_checkpoint_dir

CHUNKS = 27
RUN = {"memory_limit": "4GB", "min_chunks": CHUNKS, **OPTIONS}


@pytest.fixture(scope="module")
def snap_path(tmp_path_factory):
    return write_zone_snapshot(tmp_path_factory.mktemp("restart") / "snap_0000.hdf5")


@pytest.fixture(scope="module")
def uninterrupted(snap_path):
    """The chunked audit without checkpoints: the numbers every resumed run must give."""
    return snapcheck.audit(str(snap_path), **RUN)


def _gas_records(directory) -> list:
    return sorted(p.name for p in Path(directory).glob("*-gas-*.sccr"))


def _same(a, b):
    assert comparable(a.summary) == comparable(b.summary)
    sa, sb = a.snapshots[0], b.snapshots[0]
    for k in ("stored", "recomputed"):
        np.testing.assert_array_equal(sa.gas.phase[k].mass_Msun, sb.gas.phase[k].mass_Msun)
        np.testing.assert_array_equal(sa.gas.cumulative[k].mass_Msun, sb.gas.cumulative[k].mass_Msun)
    assert sa.clumps.equals(sb.clumps)


def test_records_are_written_and_a_resumed_audit_computes_nothing(snap_path, uninterrupted, tmp_path):
    ck = tmp_path / "ck"
    first = snapcheck.audit(str(snap_path), checkpoint_dir=ck, **RUN)
    assert is_checkpoint_dir(ck) and len(_gas_records(ck)) == CHUNKS
    e = first.snapshots[0].engine
    assert (e["chunks"], e["chunks_computed"], e["chunks_resumed"]) == (CHUNKS, CHUNKS, 0)
    again = snapcheck.audit(str(snap_path), checkpoint_dir=ck, resume=True, **RUN)
    e = again.snapshots[0].engine
    assert (e["chunks_computed"], e["chunks_resumed"]) == (0, CHUNKS)
    _same(uninterrupted, first)
    _same(uninterrupted, again)
    assert first.snapshots[0].zone_mass_recomputed_Msun > 1e6  # the comparison is not vacuous


def test_records_of_other_options_or_inputs_are_never_used(snap_path, uninterrupted, tmp_path):
    ck = tmp_path / "ck"
    snapcheck.audit(str(snap_path), checkpoint_dir=ck, **RUN)
    # another density tolerance: every chunk again, and the numbers of a fresh run with it
    other = snapcheck.audit(str(snap_path), checkpoint_dir=ck, resume=True, density_tolerance=1e-6, **RUN)
    assert other.snapshots[0].engine["chunks_computed"] == CHUNKS
    _same(snapcheck.audit(str(snap_path), density_tolerance=1e-6, **RUN), other)
    # another resolution (h_min override): the zone, so every chunk again
    over = snapcheck.audit(str(snap_path), checkpoint_dir=ck, resume=True, resolution_overrides={"h_min_ratio": 0.5},
                           **RUN)
    assert over.snapshots[0].engine["chunks_computed"] == CHUNKS
    # a member file touched (a new modification time): its snapshot's records no longer match
    copy = tmp_path / "copy"
    shutil.copytree(snap_path.parent, copy)
    ck2 = tmp_path / "ck2"
    snapcheck.audit(str(copy / snap_path.name), checkpoint_dir=ck2, **RUN)
    member = sorted(copy.glob("snap_0000.*.hdf5"))[1]
    st = member.stat()
    os.utime(member, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    touched = snapcheck.audit(str(copy / snap_path.name), checkpoint_dir=ck2, resume=True, **RUN)
    assert touched.snapshots[0].engine["chunks_computed"] == CHUNKS
    _same(uninterrupted, touched)
    # a different plan (8 chunks of other cells): only chunks with the same cells could be reused
    eight = snapcheck.audit(str(snap_path), checkpoint_dir=ck, resume=True, memory_limit="4GB", min_chunks=8,
                            **OPTIONS)
    assert eight.snapshots[0].engine["chunks_computed"] == eight.snapshots[0].engine["chunks"]


def test_damaged_or_misplaced_records_are_computed_again(snap_path, uninterrupted, tmp_path):
    ck = tmp_path / "ck"
    snapcheck.audit(str(snap_path), checkpoint_dir=ck, **RUN)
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


def test_fresh_run_replaces_its_records_and_refuses_foreign_directories(snap_path, tmp_path):
    ck = tmp_path / "ck"
    snapcheck.audit(str(snap_path), checkpoint_dir=ck, **RUN)
    mtimes = {n: (ck / n).stat().st_mtime_ns for n in _gas_records(ck)}
    time.sleep(0.01)
    res = snapcheck.audit(str(snap_path), checkpoint_dir=ck, **RUN)  # not resumed: everything computed again
    assert res.snapshots[0].engine["chunks_computed"] == CHUNKS
    assert all((ck / n).stat().st_mtime_ns > t for n, t in mtimes.items())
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
    snapcheck.audit(str(snap_path), checkpoint_dir=out / CHECKPOINTS, memory_limit="4GB", min_members=20)
    r = run_cli([*args, "--resume"])
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    e = summary["snapshots"][0]["engine"]
    assert e["chunks_computed"] == 0 and e["chunks_resumed"] == e["chunks"] >= 1
    assert not (out / CHECKPOINTS).exists()  # the audit is complete: its records are removed
    r = run_cli([*args, "--resume"])  # nothing to resume: every chunk computed, the same numbers
    assert r.returncode == 0, r.stderr
    again = json.loads((out / "summary.json").read_text())
    assert again["snapshots"][0]["engine"]["chunks_computed"] == e["chunks"]
    assert comparable(again) == comparable(summary)
    r = run_cli(["audit", str(snap_path), "--json", str(tmp_path / "s.json"), "--resume"])
    assert r.returncode == 2 and r.stderr.strip().startswith("snapcheck: error: --resume") and "-o DIR" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "s.json").exists()
