"""A process the signal tests stop: it rewrites a report directory as ``snapcheck audit`` does.

The report directory is rewritten through :class:`snapcheck.outputs.ReportWriter`, with the
command line's signal handling (:func:`snapcheck.interrupts.install`). Every file operation of the
transaction (``os.replace``, ``os.unlink``, ``os.rmdir``, ``os.mkdir``) is counted; at operation
number PAUSE_AT (0: while staging, before any move) the process prints ``PAUSE <n>`` and waits for
a line on stdin, which the test writes once it has sent its signal: the signal's handler has then
run at exactly that moment, however loaded the machine is.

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
import shutil
import sys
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


def _pause_if(n: int) -> None:
    if _COUNTING[0] and n == _PAUSE_AT[0]:
        print(f"PAUSE {n}", flush=True)
        sys.stdin.readline()  # the handler runs while this waits (a held signal is recorded, then the wait goes on)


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
        restore()


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
