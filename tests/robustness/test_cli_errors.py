"""No traceback from the command line: bad values, unexpected exceptions, broken pipes, --debug.

In-process through ``snapcheck.cli.main`` where possible, and through a real ``python -m snapcheck``
process for the exit statuses a shell sees and the broken pipe.
"""

from __future__ import annotations

import shutil
import subprocess

import pytest
from snapcheck_testing import SNAPCHECK, subprocess_env
from snapcheck_testing.files import tree_state
from snapcheck_testing.in_process import assert_one_error_line, run_main

SWIFT = "swift/coldbox_hmin_large_0004.hdf5"


# -- list 8 and friends: values are checked before any work, with a clear one-line message ------
@pytest.mark.parametrize("argv, needle", [
    (["criteria", "--particle-mass", "1e5Msun", "--softening", "1e-300pc", "--h-min", "0pc"], "--softening"),
    (["criteria", "--particle-mass", "1e300Msun", "--softening", "250pc", "--h-min", "0pc"], "--particle-mass"),
    (["criteria", "--particle-mass", "1e5Msun", "--softening", "250pc", "--h-min", "1e300pc"], "--h-min"),
    (["criteria", "--particle-mass", "nanMsun", "--softening", "250pc", "--h-min", "1pc"], "--particle-mass"),
    (["criteria", "--particle-mass", "infMsun", "--softening", "250pc", "--h-min", "1pc"], "--particle-mass"),
    (["criteria", "--particle-mass", "1e5Msun", "--softening", "-250pc", "--h-min", "1pc"], "must be positive"),
    (["criteria", "--particle-mass", "-1e5Msun", "--softening", "250pc", "--h-min", "1pc"], "must be positive"),
    (["criteria", "--preset", "EAGLE", "--h-min-ratio", "nan"], "--h-min-ratio"),
    (["criteria", "--preset", "EAGLE", "--h-min-ratio", "1e300"], "--h-min-ratio"),
    (["criteria", "--preset", "EAGLE", "--eta", "inf"], "--eta"),
    (["criteria", "--preset", "EAGLE", "--n-max", "1e-300"], "--n-max"),
    (["criteria", "--preset", "EAGLE", "--n-max", "nan"], "--n-max"),
    (["criteria", "--preset", "EAGLE", "--n-max-subk", "-1e3"], "--n-max-subk"),
    (["synth", "{tmp}/x.hdf5", "--seed", "-1"], "--seed"),
    (["synth", "{tmp}/x.hdf5", "--seed", "1.5"], "--seed"),
    (["synth", "{tmp}/x.hdf5", "--seed", "99999999999999999999999"], "--seed"),
    (["synth", "{tmp}/x.hdf5", "--softening", "1e-300pc"], "--softening"),
    (["synth", "{tmp}/x.hdf5", "--h-min-ratio", "nan"], "--h-min-ratio"),
    (["synth", "{tmp}/x.hdf5", "--h-min-ratio", "inf"], "--h-min-ratio"),
    (["synth", "{tmp}/x.hdf5", "--t-end", "1e300Myr"], "--t-end"),
    (["synth", "{tmp}/x.hdf5", "-n", "1000000000000"], "--n-particles"),
    (["demo", "-o", "{tmp}/d", "--seed", "-3"], "--seed"),
    (["demo", "-o", "{tmp}/d", "--large-ratio", "nan"], "--large-ratio"),
    (["audit", "{snap}", "--workers", "0"], "--workers"),
    (["audit", "{snap}", "--workers", "many"], "--workers"),
    (["audit", "{snap}", "--min-members", "1"], "--min-members"),
    (["audit", "{snap}", "--eta", "nan"], "--eta"),
    (["audit", "{snap}", "--h-min-ratio", "inf"], "--h-min-ratio"),
    (["audit", "{snap}", "--softening", "1e-300pc"], "--softening"),
    (["audit", "{snap}", "--softening", "-250pc"], "--softening"),
    (["audit", "{snap}", "--particle-mass", "nanMsun"], "--particle-mass"),
    (["info", "{snap}", "--h-min", "-1e3pc"], "--h-min"),
    (["info", "{snap}", "--softening", "1e40pc"], "--softening"),
])
def test_bad_values_are_one_line_and_exit_2_before_any_work(tmp_path, capsys, monkeypatch, fixture_file, argv,
                                                            needle):
    snap = tmp_path / "snap.hdf5"
    shutil.copyfile(fixture_file(SWIFT), snap)
    argv = [a.format(tmp=tmp_path, snap=snap) for a in argv]
    before = tree_state(tmp_path)
    status, _out, err = run_main(capsys, argv, probe=monkeypatch)
    assert status == 2, (status, err)
    line = assert_one_error_line(err)
    assert needle in line, line
    assert tree_state(tmp_path) == before


def test_usage_errors_are_one_line(capsys):
    for argv in (["audit"], ["criteria", "--nonsense"], ["synth"], ["info", "a", "b"], ["frobnicate"]):
        status, _out, err = run_main(capsys, argv)
        assert status == 2, argv
        line = assert_one_error_line(err)
        assert "error:" in line and "--help" in line


def test_an_unexpected_exception_is_one_line_exit_1_and_debug_shows_it(capsys, monkeypatch):
    import snapcheck.cli.criteria as crit

    def boom(*a, **k):
        raise RuntimeError("a bug\nover two lines")

    monkeypatch.setattr(crit, "criteria_summary", boom)
    status, _out, err = run_main(capsys, ["criteria", "--preset", "EAGLE"])
    assert status == 1
    line = assert_one_error_line(err, code_line="snapcheck: internal error")
    assert "RuntimeError: a bug over two lines" in line and "--debug" in line
    with pytest.raises(RuntimeError):
        run_main(capsys, ["--debug", "criteria", "--preset", "EAGLE"])


def test_an_os_error_while_writing_is_one_line_exit_2(tmp_path, capsys, monkeypatch):
    from snapcheck import outputs

    def full(path, write, option="output"):
        raise OSError(28, "No space left on device", str(path))

    monkeypatch.setattr(outputs, "atomic_write", full)
    status, _out, err = run_main(capsys, ["criteria", "--preset", "EAGLE", "--json", tmp_path / "c.json", "-q"])
    assert status == 2
    line = assert_one_error_line(err)
    assert "c.json" in line and "No space left" in line
    assert list(tmp_path.iterdir()) == []


def test_interrupt_is_one_line_exit_130(capsys, monkeypatch):
    import snapcheck.cli.criteria as crit

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(crit, "criteria_summary", interrupted)
    status, _out, err = run_main(capsys, ["criteria", "--preset", "EAGLE"])
    assert status == 130 and err.strip() == "snapcheck: interrupted"


# -- real processes ------------------------------------------------------------------------------
def run_process(args, **kw):
    return subprocess.run([*SNAPCHECK, *map(str, args)], capture_output=True, text=True, env=subprocess_env(),
                          timeout=300, check=False, **kw)


@pytest.mark.slow
def test_broken_pipe_ends_quietly():
    """``snapcheck criteria --preset EAGLE | head -0``: the reader is gone before the table is written."""
    proc = subprocess.Popen([*SNAPCHECK, "criteria", "--preset", "EAGLE"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=subprocess_env())
    proc.stdout.close()
    err = proc.stderr.read().decode()
    proc.stderr.close()
    assert proc.wait(timeout=300) == 0
    assert err == ""


@pytest.mark.slow
def test_head_minus_1_through_a_shell_pipe():
    proc = subprocess.run(" ".join([*SNAPCHECK, "criteria", "--preset", "EAGLE", "--list-presets"]) + " | head -1",
                          shell=True, capture_output=True, text=True, env=subprocess_env(), timeout=300, check=False)
    assert proc.stdout.startswith("name") and proc.stderr == ""


@pytest.mark.slow
def test_exit_statuses_seen_by_a_shell(tmp_path, fixture_file):
    snap = tmp_path / "snap.hdf5"
    shutil.copyfile(fixture_file(SWIFT), snap)
    before = tree_state(tmp_path)
    proc = run_process(["audit", snap, "-q", "--json", snap])
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert_one_error_line(proc.stderr, names=("snap.hdf5",))
    proc = run_process(["synth", tmp_path / "x.hdf5", "--seed", "-1"])
    assert proc.returncode == 2
    assert_one_error_line(proc.stderr, names=("--seed",))
    (tmp_path / "notes.hdf5").write_text("not a snapshot\n")
    proc = run_process(["info", tmp_path / "notes.hdf5"])
    assert proc.returncode == 2
    assert_one_error_line(proc.stderr, names=("notes.hdf5",))
    (tmp_path / "notes.hdf5").unlink()
    assert tree_state(tmp_path) == before


@pytest.mark.slow
def test_debug_shows_the_traceback(tmp_path):
    (tmp_path / "notes.hdf5").write_text("not a snapshot\n")
    proc = run_process(["--debug", "info", tmp_path / "notes.hdf5"])
    assert proc.returncode == 1 and "Traceback" in proc.stderr and "UnsupportedFormatError" in proc.stderr


@pytest.mark.slow
@pytest.mark.parametrize("argv", [["audit", "--help"], ["criteria", "--preset", "EAGLE", "--json", "-"],
                                  ["criteria", "--list-presets"]], ids=["help", "json-stdout", "list"])
def test_other_outputs_into_a_closed_pipe_end_quietly(argv):
    proc = subprocess.Popen([*SNAPCHECK, *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=subprocess_env())
    proc.stdout.close()
    err = proc.stderr.read().decode()
    proc.stderr.close()
    assert proc.wait(timeout=300) == 0
    assert err == ""


# -- issue 25: internal errors and unclear messages, one line each, nothing written -------------------
def _stars_only(tmp_path):
    from snapcheck_testing.files import write_tiny

    path = write_tiny(tmp_path / "stars.hdf5")
    import h5py

    with h5py.File(path, "r+") as fh:  # the gas becomes stars: a stars-only snapshot
        fh.move("PartType0", "PartType4")
        for key in ("NumPart_ThisFile", "NumPart_Total"):
            counts = fh["Header"].attrs[key].copy()
            counts[4], counts[0] = counts[0], 0
            fh["Header"].attrs[key] = counts
    return path


ISSUE_25_CASES = [
    (["--region", "sphere=0,0,0,1e300kpc"], "argument --region: 'sphere=0,0,0,1e300kpc': beyond any simulation"),
    (["--region", "box=0,0,0,1,1,1e300kpc"], "beyond any simulation"),
    (["--dask", "tcp://127.0.0.1"], "dask = 'tcp://127.0.0.1': needs a port, e.g. tcp://127.0.0.1:8786"),
    (["--dask", "tcp://"], "dask = 'tcp://': needs a host and a port"),
    (["--dask", "tcp://node:http"], "port 'http' is not a number"),
    (["--dask", "udp://node:8786"], "unknown scheme 'udp'"),
    (["--dask", "local:0"], "needs between 1 and 4096 workers"),
    (["--kernel", "banana"], "--kernel = 'banana': unknown kernel; known: wendland_c2"),
    (["--dask", "local:1", "--memory-limit", "1B"], "--memory-limit = '1B': is too small for a Dask worker"),
    (["--dask", "local:1", "--memory-limit", "200MB"], "--memory-limit = '200MB': is too small for a Dask worker, "
                                                        "which needs at least 550MB"),
    (["-o", "{tmp}/same", "--json", "{tmp}/same"], "--json = '{tmp}/same': is the report directory"),
    (["-o", "{tmp}/rep", "--json", "{tmp}/rep/index.html"], "is a file the report writes"),
]


@pytest.mark.parametrize("extra, needle", ISSUE_25_CASES, ids=[" ".join(c[0]) for c in ISSUE_25_CASES])
def test_issue_25_cases_are_one_line_and_exit_2(tmp_path, capsys, extra, needle):
    from snapcheck_testing.files import write_tiny

    snap = write_tiny(tmp_path / "tiny.hdf5")
    extra = [a.format(tmp=tmp_path) for a in extra]
    argv = ["audit", snap, *(extra if "-o" in extra else ["-o", tmp_path / "rep", *extra]), "-q"]
    before = tree_state(tmp_path)
    status, out, err = run_main(capsys, argv)
    assert status == 2, err
    line = assert_one_error_line(err)
    assert needle.format(tmp=tmp_path) in line, line
    assert out == "" and tree_state(tmp_path) == before


def test_a_stars_only_snapshot_is_refused_for_missing_gas(tmp_path, capsys):
    snap = _stars_only(tmp_path)
    before = tree_state(tmp_path)
    status, _out, err = run_main(capsys, ["audit", snap, "-o", tmp_path / "rep", "-q"])
    assert status == 2
    line = assert_one_error_line(err, names=("stars.hdf5",))
    assert "no gas particles (stars 300); the audit needs gas" in line
    assert tree_state(tmp_path) == before
    assert run_main(capsys, ["info", snap])[0] == 0  # info describes it
