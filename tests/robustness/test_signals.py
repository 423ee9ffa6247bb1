"""SIGTERM, SIGHUP and Ctrl-C at any moment leave the old report or the new one; kill -9 is repaired.

Real signals are sent to a real process (``snapcheck_testing.signal_child``) at every file operation
of a report rewrite: the process pauses at operation k and the test signals it then. A kill -9 cannot be
handled, so after one the next run must recognise the half-staged directory as snapcheck's own and
repair it; that is checked with real SIGKILLs at a few moments and, in this process, at every
moment (a simulated death: the transaction stops without rolling back and releases its lock, as
the kernel does for a killed process), including a second death during the repair.

Ctrl-C while numba compiles used to segfault or leave "no compiled object yet"; it now exits 130
with one line. A signal while a Dask cluster starts no longer prints Dask's tracebacks.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading

import pytest
from snapcheck_testing import SNAPCHECK, subprocess_env
from snapcheck_testing.files import write_tiny
from snapcheck_testing.signal_child import REPORTS, write
from snapcheck_testing.transactions import Death, dying_at, report_state

from snapcheck import interrupts
from snapcheck.outputs import CHECKPOINTS, ReportWriter, check_report_dir, repair_report_dir
from snapcheck.report import REPORT_FILES

CHILD = [sys.executable, "-m", "snapcheck_testing.signal_child"]


def _watchdog(proc, seconds=300):
    timer = threading.Timer(seconds, proc.kill)
    timer.daemon = True
    timer.start()
    return timer


def _run_signalled(args, signum, *, env=None):
    """Run the child; when it prints PAUSE n, send ``signum``, then ``go n``; return (returncode, stdout lines, stderr).

    The child goes on only once it has read ``go n`` and received the signal (its handler has then run
    at step n); a step whose handler raised before ``go n`` was read skips that line at its next pause.
    """
    with subprocess.Popen([*CHILD, *map(str, args)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, text=True, env=env or subprocess_env()) as proc:
        timer = _watchdog(proc)
        lines = []
        try:
            for line in proc.stdout:
                lines.append(line.strip())
                if line.startswith("PAUSE"):
                    os.kill(proc.pid, signum)
                    try:
                        proc.stdin.write(f"go {line.split()[1]}\n")
                        proc.stdin.flush()
                    except BrokenPipeError:  # SIGKILL: it is gone
                        pass
            err = proc.stderr.read()
            proc.wait()
        finally:
            timer.cancel()
    return proc.returncode, lines, err


# -- every moment, each signal the CLI handles ---------------------------------------------------
@pytest.mark.parametrize("signum", [signal.SIGTERM, pytest.param(signal.SIGHUP, marks=pytest.mark.slow),
                                    pytest.param(signal.SIGINT, marks=pytest.mark.slow)],
                         ids=lambda s: signal.Signals(s).name)
def test_a_signal_at_every_step_leaves_the_old_or_the_new_report(tmp_path, signum):
    status, lines, err = _run_signalled(["loop", tmp_path], signum)
    assert status == 0, err
    steps = int(next(line for line in lines if line.startswith("OPS")).split()[1])
    assert steps >= 15  # staging, keeping aside, moving in, a new directory, a pruned figure, the manifest
    old, new = report_state(tmp_path / "old"), report_state(tmp_path / "new")
    assert old != new and set(REPORTS["new"]) <= set(new)
    done = dict(line.split()[1:] for line in lines if line.startswith("DONE"))
    assert len(done) == steps + 1 and set(done.values()) == {"interrupted"}  # the signal always came through
    outcomes = {}
    for k in range(steps + 1):
        state = report_state(tmp_path / str(k))
        assert state in (old, new), f"a signal at step {k} left a mixed directory: {sorted(state)}"
        outcomes[k] = "new" if state == new else "old"
    # a signal while staging gives the old report; one during the move-in is held until it is complete
    assert outcomes[0] == "old" and "new" in outcomes.values()


@pytest.mark.parametrize("signum, status", [(signal.SIGTERM, 143), pytest.param(signal.SIGHUP, 129, marks=pytest.mark.slow),
                                            pytest.param(signal.SIGINT, 130, marks=pytest.mark.slow)])
def test_the_process_ends_with_one_line_and_128_plus_the_signal(tmp_path, signum, status):
    d = tmp_path / "report"
    write(d, "old")
    before = report_state(d)
    code, _lines, err = _run_signalled(["once", d, 0], signum)  # while staging: the old report stays
    assert code == status
    assert err == interrupts.message(signum) + "\n"
    assert report_state(d) == before


# -- kill -9: repaired by the next run -----------------------------------------------------------
@pytest.mark.slow
def test_a_real_kill_9_during_the_move_in_is_repaired_by_the_next_run(tmp_path):
    reference = tmp_path / "reference"
    write(reference, "old")
    old = report_state(reference)
    code, lines, err = _run_signalled(["once", reference, -1], signal.SIGTERM)
    new = report_state(reference)
    steps = int(lines[-1].split()[1])
    for k in sorted({steps // 3, steps // 2, (3 * steps) // 4, steps}):
        d = tmp_path / f"k{k}"
        write(d, "old")
        code, _lines, err = _run_signalled(["once", d, k], signal.SIGKILL)
        assert code == -signal.SIGKILL
        assert report_state(d) not in (old, new) or k == steps  # half done: a staging directory is left
        check_report_dir(d)  # the next run's check repairs it first
        assert report_state(d) in (old, new), k
        write(d, "new")  # and the next write works
        assert report_state(d) == new


def _rewrite_dying(monkeypatch, d, step):
    with monkeypatch.context() as m:
        count = dying_at(m, step)
        try:
            write(d, "new")
            return False, count[0]
        except Death:
            return True, count[0]


def test_a_death_at_every_step_and_during_the_repair_is_repaired(tmp_path, monkeypatch):
    write(tmp_path / "old", "old")
    old = report_state(tmp_path / "old")
    shutil.copytree(tmp_path / "old", tmp_path / "new")
    died, steps = _rewrite_dying(monkeypatch, tmp_path / "new", 10**6)
    assert not died
    new = report_state(tmp_path / "new")
    outcomes = set()
    for k in range(1, steps + 1):
        d = tmp_path / f"k{k}"
        shutil.copytree(tmp_path / "old", d)
        assert _rewrite_dying(monkeypatch, d, k)[0]
        # a second death during the repair, at its first few operations, then a clean repair
        for j in (1, 2):
            with monkeypatch.context() as m:
                dying_at(m, j)
                try:
                    repair_report_dir(d)
                except Death:
                    pass
        done = repair_report_dir(d)
        state = report_state(d)
        assert state in (old, new), (k, done, sorted(state))
        outcomes.add("new" if state == new else "old")
    assert outcomes == {"old", "new"}  # deaths after the manifest was written complete the new report


def test_a_running_transaction_is_never_repaired_by_another_run(tmp_path):
    d = tmp_path / "report"
    write(d, "old")
    with ReportWriter(d) as writer:
        writer.path("index.html").write_text("in progress\n")
        writer.commit()
        from snapcheck.errors import InvalidParameterError

        with pytest.raises(InvalidParameterError, match="being written by another snapcheck run"):
            check_report_dir(d)
    assert (d / "index.html").read_text() == "in progress\n"
    assert not [p for p in os.listdir(d) if p.startswith(".snapcheck-tmp")]


# -- numba compiling -----------------------------------------------------------------------------
# The signal is sent from inside the callback LLVM makes when it has compiled a module (numba's
# CPUCodeLibrary._object_compiled_hook), where an exception is "ignored" by ctypes: before, the run
# then went on as if not interrupted (exit 0, a written file) or failed later with "no compiled
# object yet", or segfaulted. A second case sends it from a timer, 1 s into the first compilation.
_INSIDE_LLVM = """
import os, sys
from numba.core import codegen
hook = codegen.CPUCodeLibrary.__dict__.get("_object_compiled_hook")
if hook is None:
    sys.exit(99)  # numba changed: the test cannot place the signal
fired = []
def notify(cls, ll_module, buf):
    if not fired:
        fired.append(True)
        os.kill(os.getpid(), {signum})  # handled here, inside LLVM's callback
    return hook.__func__(cls, ll_module, buf)
codegen.CPUCodeLibrary._object_compiled_hook = classmethod(notify)
from snapcheck.cli import main
sys.exit(main(sys.argv[1:]))
"""

_ONE_SECOND_IN = """
import os, sys, threading
from numba.core import event
class Interrupt(event.Listener):
    fired = False
    def on_start(self, ev):
        if not Interrupt.fired:
            Interrupt.fired = True
            threading.Timer(1.0, os.kill, (os.getpid(), {signum})).start()
    def on_end(self, ev):
        pass
event.register("numba:compiler_lock", Interrupt())
from snapcheck.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.slow
@pytest.mark.parametrize("script, signum", [(_INSIDE_LLVM, signal.SIGINT), (_INSIDE_LLVM, signal.SIGTERM),
                                            (_ONE_SECOND_IN, signal.SIGINT)],
                         ids=["SIGINT-inside-llvm", "SIGTERM-inside-llvm", "SIGINT-1s-into-compiling"])
def test_a_signal_while_numba_compiles_exits_cleanly(tmp_path, script, signum):
    """A cold numba cache: synth compiles its kernels, and the signal lands inside the compilation."""
    out = tmp_path / "out"
    out.mkdir()
    env = {**subprocess_env(), "NUMBA_CACHE_DIR": str(tmp_path / "numba-cache")}
    proc = subprocess.run([sys.executable, "-c", script.format(signum=int(signum)), "synth", str(out / "s.hdf5"),
                           "-n", "200", "--t-end", "1Myr", "-q"], capture_output=True, text=True, env=env, timeout=600)
    if proc.returncode == 99:
        pytest.skip("numba has no CPUCodeLibrary._object_compiled_hook to place the signal in")
    assert proc.returncode == 128 + signum, proc.stderr
    assert proc.stderr == interrupts.message(signum) + "\n"
    assert os.listdir(out) == []


# -- Dask --------------------------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.5, 2.0, 4.0, 7.0])
def test_a_signal_while_a_dask_cluster_starts_prints_no_traceback(tmp_path, delay):
    pytest.importorskip("distributed")
    snap = write_tiny(tmp_path / "tiny.hdf5", ids=True)  # a Dask audit reads ParticleIDs
    with subprocess.Popen([*SNAPCHECK, "audit", str(snap), "-o", str(tmp_path / "rep"), "--dask", "local:1", "-q"],
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=subprocess_env()) as proc:
        timer = threading.Timer(delay, os.kill, (proc.pid, signal.SIGTERM))
        timer.start()
        try:
            _out, err = proc.communicate(timeout=300)
        finally:
            timer.cancel()
    lines = err.strip().splitlines()
    assert "Traceback" not in err and "WARNING" not in err and "Exception" not in err, err
    if proc.returncode == 0:  # finished before the signal (a fast machine)
        return
    if proc.returncode == -signal.SIGTERM:
        # the signal came after the command had finished and put back the handlers it found (the
        # default), while the interpreter exited: the whole report is in place, nothing was said
        assert set(REPORT_FILES) <= {p.name for p in (tmp_path / "rep").iterdir()}, err
        assert all(line.startswith("snapcheck: Dask dashboard at") for line in lines), lines
        return
    assert proc.returncode == 143, err
    assert lines[-1] == "snapcheck: interrupted (SIGTERM)"
    assert all(line.startswith("snapcheck: Dask dashboard at") for line in lines[:-1]), lines
    rep = tmp_path / "rep"
    if rep.exists():
        held = {p.name for p in rep.iterdir()}
        # stopped while auditing: only the chunk records --resume reuses; after the move-in: the whole new report
        assert held == {CHECKPOINTS} or set(REPORT_FILES) <= held, held
        assert sorted(p.name for p in tmp_path.iterdir()) == ["rep", "tiny.hdf5"]  # no staging left
