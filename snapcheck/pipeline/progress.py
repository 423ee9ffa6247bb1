"""What an audit says while it runs: a stage done, chunks done.

:func:`snapcheck.audit` takes ``progress=``: nothing (None, False), bars on a terminal or lines on a
log (True), a function called with each stage's name, or a :class:`Progress`. A chunked run hands
the same object to its engine (:mod:`snapcheck.scale.engines`), which asks it for a
:meth:`Progress.chunk_counter` per pass over the chunks.

* :class:`TerminalProgress`: tqdm bars on stderr, for an interactive terminal.
* :class:`LogProgress`: one line per stage and per ~10 % of the chunks of a pass, for a batch
  job's log (stderr redirected to a file)::

      snapcheck: coldbox_hmin_large_0004.hdf5 (1 of 2): density done (9.8 s)
      snapcheck: gas chunks 3 of 27 (11 %)

Write your own by subclassing :class:`Progress` (every method does nothing there).

Examples
--------
>>> import io
>>> log = LogProgress(io.StringIO())
>>> log.stage_done("snap_0004.hdf5", "density", 9.81)
>>> counter = log.chunk_counter(20, "gas chunks")
>>> for _ in range(3):
...     counter.update()
>>> print(log.stream.getvalue(), end="")
snapcheck: snap_0004.hdf5: density done (9.8 s)
snapcheck: gas chunks: 20 to do
snapcheck: gas chunks 2 of 20 (10 %)
"""

from __future__ import annotations

import sys
import time
from typing import Callable

from ..errors import InvalidParameterError

__all__ = ["Progress", "LogProgress", "TerminalProgress", "StageCallback", "as_progress"]


class _NoCounter:
    def update(self, n: int = 1) -> None:
        """Nothing to count."""

    def close(self) -> None:
        """Nothing to close."""


class Progress:
    """Receives what an audit does while it runs; the base class ignores everything.

    Methods
    -------
    start(snapshots, stages)
        The audit starts: the snapshots' names and the stage names each goes through.
    stage_done(snapshot, stage, seconds)
        ``stage`` of snapshot ``snapshot`` (its name) finished after ``seconds`` (None: a stage
        with no time of its own).
    chunk_counter(total, desc)
        A pass over ``total`` chunks starts (``desc``: "gas chunks", "FoF chunks"...): returns an
        object whose ``update(n=1)`` is called as chunks finish and ``close()`` at the end.
    close()
        The audit is over (also after an error).
    """

    def start(self, snapshots, stages) -> None:
        """The audit starts."""

    def stage_done(self, snapshot: str, stage: str, seconds: float | None) -> None:
        """A stage of one snapshot is done."""

    def chunk_counter(self, total: int, desc: str):
        """A pass over ``total`` chunks starts; returns its counter (``update(n=1)``, ``close()``)."""
        return _NoCounter()

    def close(self) -> None:
        """The audit is over."""


class StageCallback(Progress):
    """Calls ``fn(stage)`` with each stage's name as it finishes (the simplest progress)."""

    def __init__(self, fn: Callable):
        self.fn = fn

    def stage_done(self, snapshot: str, stage: str, seconds: float | None) -> None:
        """Call the function with the stage's name."""
        self.fn(stage)


class _LogCounter:
    """Writes a line at every ~10 % of a pass (and at its end)."""

    def __init__(self, log: LogProgress, total: int, desc: str):
        self.log, self.total, self.desc, self.done, self.tenths = log, max(int(total), 0), desc, 0, 0

    def update(self, n: int = 1) -> None:
        self.done += int(n)
        if not self.total:
            return
        tenths = (10 * self.done) // self.total
        if tenths > self.tenths or self.done == self.total:
            self.tenths = tenths
            self.log.line(f"{self.desc} {self.done} of {self.total} ({100 * self.done // self.total} %)")

    def close(self) -> None:
        """Nothing left to write (the last chunk wrote its line)."""


class LogProgress(Progress):
    """One line per stage and per ~10 % of each pass over chunks, on ``stream`` (default stderr).

    For a run without a terminal (a batch job): the log shows where the audit is and how long each
    stage took, without a progress bar's control characters.
    """

    def __init__(self, stream=None):
        self.stream = stream
        self.names, self.stages, self._t0 = [], (), time.perf_counter()

    def line(self, text: str) -> None:
        """Write one line ``snapcheck: text`` and flush it."""
        stream = self.stream if self.stream is not None else sys.stderr
        print(f"snapcheck: {text}", file=stream, flush=True)

    def start(self, snapshots, stages) -> None:
        """Say what the audit will do."""
        self.names, self.stages = list(snapshots), tuple(stages)
        n = len(self.names)
        self.line(f"auditing {n} snapshot{'s' if n != 1 else ''}: stages {', '.join(self.stages)}")

    def stage_done(self, snapshot: str, stage: str, seconds: float | None) -> None:
        """One line: the snapshot (its place among them), the stage and its time."""
        where = snapshot
        if snapshot in self.names and len(self.names) > 1:
            where += f" ({self.names.index(snapshot) + 1} of {len(self.names)})"
        took = "" if seconds is None else f" ({seconds:.2g} s)" if seconds < 10 else f" ({seconds:.0f} s)"
        self.line(f"{where}: {stage} done{took}")

    def chunk_counter(self, total: int, desc: str):
        """A counter that writes a line per ~10 % of the chunks."""
        self.line(f"{desc}: {total} to do")
        return _LogCounter(self, total, desc)

    def close(self) -> None:
        """The total time."""
        if self.names:
            self.line(f"audit done in {time.perf_counter() - self._t0:.0f} s")


class _BarCounter:
    def __init__(self, total: int, desc: str):
        from tqdm.auto import tqdm

        self.bar = tqdm(total=total, unit="chunk", desc=desc, file=sys.stderr, leave=False)

    def update(self, n: int = 1) -> None:
        self.bar.update(n)

    def close(self) -> None:
        self.bar.close()


class TerminalProgress(Progress):
    """tqdm bars on stderr: one over the stages of all snapshots, one per pass over chunks."""

    def __init__(self):
        self.bar = None

    def start(self, snapshots, stages) -> None:
        """Open the stage bar."""
        from tqdm.auto import tqdm

        self.bar = tqdm(total=len(snapshots) * len(stages), desc="audit", unit="stage", leave=False, file=sys.stderr)

    def stage_done(self, snapshot: str, stage: str, seconds: float | None) -> None:
        """Advance the stage bar."""
        if self.bar is not None:
            self.bar.set_postfix_str(f"{snapshot}: {stage}")
            self.bar.update(1)

    def chunk_counter(self, total: int, desc: str):
        """A bar over the chunks."""
        return _BarCounter(total, desc)

    def close(self) -> None:
        """Close the stage bar."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _stderr_is_terminal() -> bool:
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def as_progress(progress) -> Progress:
    """The :class:`Progress` of :func:`snapcheck.audit`'s ``progress=`` argument.

    None or False: silent; True: :class:`TerminalProgress` when stderr is a terminal, else
    :class:`LogProgress` (lines on stderr); a callable: :class:`StageCallback`; a Progress: itself.
    """
    if isinstance(progress, Progress):
        return progress
    if progress is None or progress is False:
        return Progress()
    if progress is True:
        return TerminalProgress() if _stderr_is_terminal() else LogProgress()
    if callable(progress):
        return StageCallback(progress)
    raise InvalidParameterError("progress", progress, "must be None, True, False, a function of the stage name "
                                "or a snapcheck.pipeline.progress.Progress")
