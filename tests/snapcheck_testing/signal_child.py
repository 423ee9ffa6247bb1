"""A process the signal tests stop: it rewrites a report directory as ``snapcheck audit`` does.

The report directory is rewritten through :class:`snapcheck.outputs.ReportWriter`, with the
command line's signal handling (:func:`snapcheck.interrupts.install`). Every file operation of the
transaction (``os.replace``, ``os.unlink``, ``os.rmdir``, ``os.mkdir``) is counted; at operation
number PAUSE_AT (0: while staging, before any move) the process prints ``PAUSE <n>`` and waits for
the line ``go <n>`` on stdin, which the test writes once it has sent its signal, and then for the
signal itself: the signal's handler has then run at exactly that moment, however loaded the
machine is.

The pause is one handshake per step, which a handler that raises cannot put out of step:

* A handler that raises (outside :func:`snapcheck.interrupts.deferred`, while staging) ends the
  pause before its ``go <n>`` line is read, and that line stays on stdin. The next pause skips it
  (the lines are numbered) and waits for its own. (With an unnumbered ``go``, the next pause read
  the stale line at once and went on before its own signal came, which then landed at a later
  step, or after the transaction, or in the copy for the next step.)
* The pause returns only once the process has received the signal, which
  :func:`signal.set_wakeup_fd` reports whichever thread of the process the kernel delivered it
  to (numpy's BLAS starts one); its Python handler then runs in the main thread at the next
  bytecode, inside the pause.

``python -m snapcheck_testing.signal_child once DIR PAUSE_AT``
    Rewrite DIR (the "old" report) with the "new" one, pausing at PAUSE_AT (-1: never); print
    ``OPS <count>`` at the end. An interrupt ends the process as ``snapcheck.cli.main`` does: one
    line on stderr and 128 + the signal number.
``python -m snapcheck_testing.signal_child loop WORK``
    Write WORK/old and WORK/new (the two reports, undisturbed), then for every step k of the
    rewrite copy WORK/old to WORK/k and rewrite it pausing at k, print ``DONE k interrupted`` or
    ``DONE k completed``, and go on: one process for every moment (each interrupt is caught).

The two report versions share some files, differ in others, and the new one no longer draws one
old figure (pruned), so the move-in replaces, adds, creates a directory and removes a file.
The test runs it with :func:`snapcheck_testing.subprocess_env`, which puts tests/ on ``PYTHONPATH``.
"""

from __future__ import annotations

import os
import select
import shutil
import signal
import sys
import time
from pathlib import Path

from snapcheck import interrupts
from snapcheck.outputs import ReportWriter

REPORTS = {
    "old": {"index.html": "old page\n", "summary.json": '{"v": "old"}\n', "figures/00_a_stars.png": "old a\n",
            "figures/01_b_stars.png": "old b\n"},
    "new": {"index.html": "new page\n", "summary.json": '{"v": "new"}\n', "figures/00_a_stars.png": "new a\n",
            "figures/sub/02_c_phase.png": "new c\n", "zones.csv": "new zones\n"},
}

_COUNT = [0]
_PAUSE_AT = [-1]
_COUNTING = [False]


def write(directory: Path, version: str) -> None:
    """Write report ``version`` into ``directory`` in one transaction."""
    with ReportWriter(directory) as writer:
        for rel, text in REPORTS[version].items():
            writer.path(rel).write_text(text)
        _pause_if(0)


_WAKEUP = [-1]  # the read end of the pipe the interpreter writes each received signal's number to
SIGNAL_TIMEOUT_S = 120.0
"""How long a pause waits for its signal once the test said ``go``."""


def _pause_if(n: int) -> None:
    if _COUNTING[0] and n == _PAUSE_AT[0]:
        _drain_wakeup()  # an earlier pause's signal whose handler raised before its byte was read
        print(f"PAUSE {n}", flush=True)
        # the handler runs while these wait (a held signal is recorded, then the wait goes on); one that
        # raises ends the pause here, at step n, whichever of the two waits it comes in
        _read_go(n)
        _wait_for_signal(n)


def _read_go(n: int) -> None:
    """Read stdin up to the line ``go <n>``, skipping the lines of earlier pauses that a raising handler left unread."""
    while True:
        line = sys.stdin.readline()
        if not line:
            raise RuntimeError(f"stdin closed while paused at step {n}")
        word, _, step = line.strip().partition(" ")
        if word == "go" and step.isdigit() and int(step) > n:
            raise RuntimeError(f"paused at step {n}, read {line!r}: the test is ahead of this process")
        if word == "go" and step == str(n):
            return


def _wait_for_signal(n: int) -> None:
    """Wait until the signal the test sent before ``go <n>`` has been received by this process."""
    if _WAKEUP[0] < 0:  # not set up (main() sets it up): nothing to wait on
        return
    deadline = time.monotonic() + SIGNAL_TIMEOUT_S
    while True:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise RuntimeError(f"no signal came within {SIGNAL_TIMEOUT_S:.0f} s while paused at step {n}")
        ready, _, _ = select.select([_WAKEUP[0]], [], [], remaining)  # a signal here: its handler runs, select goes on
        if ready and _drain_wakeup():
            return


def _drain_wakeup() -> bytes:
    got = b""
    if _WAKEUP[0] < 0:
        return got
    while True:
        try:
            chunk = os.read(_WAKEUP[0], 64)
        except BlockingIOError:
            return got
        if not chunk:
            return got
        got += chunk


def _watch_signals():
    """Have the interpreter report each signal it receives through a pipe; returns ``undo()``."""
    read_end, write_end = os.pipe()
    os.set_blocking(read_end, False)
    os.set_blocking(write_end, False)
    previous = signal.set_wakeup_fd(write_end, warn_on_full_buffer=False)
    _WAKEUP[0] = read_end

    def undo() -> None:
        signal.set_wakeup_fd(previous)
        _WAKEUP[0] = -1
        os.close(read_end)
        os.close(write_end)

    return undo


def _counted(real):
    def op(*args, **kwargs):
        if _COUNTING[0]:
            _COUNT[0] += 1
            _pause_if(_COUNT[0])
        return real(*args, **kwargs)

    return op


def _rewrite(directory: Path, pause_at: int) -> None:
    _COUNT[0], _PAUSE_AT[0], _COUNTING[0] = 0, pause_at, True
    try:
        write(directory, "new")
    finally:
        _COUNTING[0] = False


def main(argv) -> int:
    for name in ("replace", "unlink", "rmdir", "mkdir"):
        setattr(os, name, _counted(getattr(os, name)))
    restore = interrupts.install()
    unwatch = _watch_signals()
    try:
        if argv[0] == "once":
            try:
                _rewrite(Path(argv[1]), int(argv[2]))
            except KeyboardInterrupt as exc:
                print(interrupts.message(exc), file=sys.stderr)
                return interrupts.exit_status(exc)
            print(f"OPS {_COUNT[0]}", flush=True)
            return 0
        work = Path(argv[1])
        write(work / "old", "old")
        shutil.copytree(work / "old", work / "new")
        _rewrite(work / "new", -1)
        steps = _COUNT[0]
        print(f"OPS {steps}", flush=True)
        for k in range(steps + 1):
            shutil.copytree(work / "old", work / str(k))
            try:
                _rewrite(work / str(k), k)
                print(f"DONE {k} completed", flush=True)
            except KeyboardInterrupt:
                print(f"DONE {k} interrupted", flush=True)
        return 0
    finally:
        unwatch()
        restore()


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
