"""A full file system: one line naming the option and the path, exit 2, nothing left behind.

Each test mounts a small tmpfs (root only; skipped where mounting is impossible) and fills it to a
few kB. Before, these gave "[Errno 28] No space left on device" with no path, and ``synth``
segfaulted (exit 139) after HDF5 failed halfway through a write.
"""

from __future__ import annotations

import os
import shutil
import subprocess

import pytest
from snapcheck_testing.files import tree_state, write_tiny
from snapcheck_testing.in_process import assert_one_error_line, run_main

from snapcheck.synth.run import snapshot_bytes_min


@pytest.fixture
def small_fs(tmp_path):
    """``small_fs(size, leave=None)``: a tmpfs of ``size`` mounted in tmp_path, filled to ``leave`` bytes free."""
    mounted = []

    def mount(size: str, leave: int | None = None):
        if os.geteuid() != 0 or shutil.which("mount") is None:
            pytest.skip("mounting a small file system needs root and mount(8)")
        where = tmp_path / f"fs{len(mounted)}"
        where.mkdir()
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                              capture_output=True, text=True)
        if done.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
        mounted.append(where)
        if leave is not None:
            st = os.statvfs(where)
            free = st.f_bavail * st.f_frsize
            if free > leave:
                (where / "filler").write_bytes(b"\0" * (free - leave))
        return where

    yield mount
    for where in reversed(mounted):
        subprocess.run(["umount", "-l", str(where)], capture_output=True)


def _contents(where):
    return sorted(p for p in os.listdir(where) if p != "filler")


def _refused(capsys, argv, where, *, names):
    status, _out, err = run_main(capsys, argv)
    assert status == 2, err
    line = assert_one_error_line(err, names=names)
    assert "No space left on device" in line or "not enough space" in line, line
    assert _contents(where) == [], _contents(where)  # nothing left behind, no temporary file
    return line


def test_synth_onto_a_full_file_system_is_refused_before_the_run(small_fs, capsys):
    where = small_fs("64k", leave=8000)
    line = _refused(capsys, ["synth", where / "s.hdf5", "-n", "3000", "--t-end", "0Myr", "-q"], where,
                    names=("OUT.hdf5",))
    assert f"needs at least {snapshot_bytes_min(3000) / 1e3:.0f} kB" in line


def test_synth_that_fills_the_file_system_while_writing_exits_2(small_fs, capsys):
    """Enough room for the lower bound, not for the file: the HDF5 write fails halfway (it segfaulted)."""
    where = small_fs("1m", leave=snapshot_bytes_min(3000) + 40_000)
    line = _refused(capsys, ["synth", where / "s.hdf5", "-n", "3000", "--t-end", "0Myr", "-q"], where,
                    names=("OUT.hdf5",))
    assert "s.hdf5" in line and "writing failed" in line


def test_a_report_onto_a_full_file_system_names_the_file(small_fs, capsys, tmp_path):
    snap = write_tiny(tmp_path / "tiny.hdf5")
    where = small_fs("256k", leave=12_000)
    line = _refused(capsys, ["audit", snap, "-o", where / "rep", "-q"], where, names=("-o",))
    assert "rep" in line and "writing figures/" in line  # the first figure no longer fits


def test_a_report_rewrite_that_fills_the_disk_keeps_the_old_report(small_fs, capsys, tmp_path):
    snap = write_tiny(tmp_path / "tiny.hdf5")
    where = small_fs("1m")
    assert run_main(capsys, ["audit", snap, "-o", where / "rep", "-q"])[0] == 0
    before = tree_state(where)
    st = os.statvfs(where)
    (where / "filler").write_bytes(b"\0" * (st.f_bavail * st.f_frsize - 8000))
    status, _out, err = run_main(capsys, ["audit", snap, "-o", where / "rep", "-q"])
    assert status == 2 and "No space left on device" in err
    after = tree_state(where)
    after.pop("filler")
    assert after == before


@pytest.mark.parametrize("command", [
    ["audit", "{snap}", "-o", "{tmp}/rep", "-q", "--json", "{fs}/s.json"],
    ["info", "{snap}", "--json", "{fs}/i.json"],
    ["criteria", "--preset", "EAGLE", "-q", "--json", "{fs}/c.json"],
    ["criteria", "--preset", "EAGLE", "-q", "--plot", "{fs}/c.png"],
], ids=["audit-json", "info-json", "criteria-json", "criteria-plot"])
def test_a_single_output_file_onto_a_full_file_system(small_fs, capsys, tmp_path, command):
    snap = write_tiny(tmp_path / "tiny.hdf5")
    where = small_fs("64k", leave=0)
    argv = [str(a).format(snap=snap, tmp=tmp_path, fs=where) for a in command]
    option = next(a for a in command if a in ("--json", "--plot"))
    _refused(capsys, argv, where, names=(option,))


@pytest.mark.slow
@pytest.mark.parametrize("leave, named", [(4000, "writing the report failed"),
                                          (40_000, "writing snapshots/cloud_hmin_large.hdf5 failed")])
def test_the_demo_onto_a_full_file_system_leaves_nothing(small_fs, capsys, leave, named):
    """No room for the staging journal, or for the first snapshot (400 particles: about 50 kB)."""
    where = small_fs("256k", leave=leave)
    line = _refused(capsys, ["demo", "-o", where / "demo", "-n", "400", "--t-end", "1Myr", "--outputs", "1", "-q",
                             "--no-audit"], where, names=("-o",))
    assert named in line, line
