"""SIGINT, SIGTERM and SIGHUP end a command the same way, and never halfway through moving a report in.

The command line calls :func:`install` once. Each of the three signals then raises
:class:`Interrupted`, a :class:`KeyboardInterrupt`, so every ``finally`` block and every rollback
runs exactly as it does for Ctrl-C (a batch system's stop, a plain ``kill`` and a closed terminal
are Ctrl-C to snapcheck), with two exceptions:

* Inside :func:`deferred` (a report being moved into place or rolled back,
  :class:`snapcheck.outputs.ReportWriter`), the signal is held and raised when the block ends:
  the directory is then the old report or the new one, never a mix.
* While numba compiles (or loads its cache) in the main thread, an exception raised from a
  signal handler lands inside LLVM's callbacks and leaves numba broken (a segfault, or
  ``RuntimeError: no compiled object yet`` on the next call). The process then ends at once,
  with the same message and exit status, after the cleanups registered with
  :func:`on_hard_exit` have run (a report transaction's rollback). The command line tells this
  module when numba holds its compiler lock (:func:`compilation_started`, through numba's
  event API).

The exit status is 128 + the signal number (130 for SIGINT, 143 for SIGTERM, 129 for SIGHUP),
as a shell reports a process killed by that signal. Without :func:`install` (the Python API),
:func:`deferred` still holds a Ctrl-C (Python's own SIGINT handler) until the block ends.

Examples
--------
>>> import os
>>> exit_status(Interrupted(signal.SIGTERM)), signal_name(signal.SIGHUP)
(143, 'SIGHUP')
>>> try:
...     with deferred():
...         os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C now...
...         step = "the block ran to its end"
... except KeyboardInterrupt:
...     print(step, "and was interrupted after it")
the block ran to its end and was interrupted after it
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from contextlib import contextmanager

__all__ = ["Interrupted", "SIGNALS", "deferred", "exit_status", "install", "message", "on_hard_exit", "signal_name",
           "compilation_started", "compilation_ended"]

SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name))
"""The signals handled like Ctrl-C (SIGHUP does not exist on Windows)."""


class Interrupted(KeyboardInterrupt):
    """A KeyboardInterrupt raised by SIGINT, SIGTERM or SIGHUP; ``signum`` says which."""

    def __init__(self, signum: int = signal.SIGINT):
        self.signum = int(signum)
        super().__init__(signal_name(self.signum))


def signal_name(signum: int) -> str:
    """``"SIGTERM"`` for 15."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def exit_status(exc: BaseException) -> int:
    """128 + the signal number of an :class:`Interrupted` (130 for a plain KeyboardInterrupt)."""
    return 128 + int(getattr(exc, "signum", signal.SIGINT))


_state = threading.local()
_cleanups: list = []
_compiling = [0]  # numba compiler-lock depth of the main thread


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def message(exc_or_signum) -> str:
    """``"snapcheck: interrupted"``, with the signal's name unless it was Ctrl-C (SIGINT)."""
    signum = int(getattr(exc_or_signum, "signum", exc_or_signum if isinstance(exc_or_signum, int) else signal.SIGINT))
    return "snapcheck: interrupted" + ("" if signum == signal.SIGINT else f" ({signal_name(signum)})")


def _hard_exit(signum: int) -> None:
    """End the process now (numba is compiling): run the registered cleanups, one line, the status."""
    for cleanup in reversed(list(_cleanups)):
        try:
            cleanup()
        except BaseException:  # noqa: BLE001 - we are exiting; one cleanup must not stop the others
            pass
    try:
        sys.stdout.flush()
    except (OSError, ValueError):
        pass
    try:
        os.write(2, (message(signum) + "\n").encode())
    except OSError:
        pass
    os._exit(128 + signum)


def _handler(signum, frame):
    if _compiling[0] > 0:
        _hard_exit(signum)
    raise Interrupted(signum)


def compilation_started() -> None:
    """A compilation began in the main thread (the CLI's numba listener calls this)."""
    if _in_main_thread():
        _compiling[0] += 1


def compilation_ended() -> None:
    """A compilation of :func:`compilation_started` ended."""
    if _in_main_thread():
        _compiling[0] = max(0, _compiling[0] - 1)


def install():
    """Handle SIGINT, SIGTERM and SIGHUP as described in the module docstring; returns ``restore()``.

    Signals that are ignored when snapcheck starts (``nohup``, a background job) stay ignored.
    Outside the main thread nothing is installed. ``restore()`` puts the previous handlers back
    (``snapcheck.cli.main`` called from Python leaves the caller's handlers as they were).
    """
    previous = {}
    if _in_main_thread():
        for signum in SIGNALS:
            try:
                handler = signal.getsignal(signum)
                if handler is signal.SIG_IGN:
                    continue
                signal.signal(signum, _handler)
                previous[signum] = handler
            except (OSError, ValueError, RuntimeError):
                pass

    def restore() -> None:
        for signum, handler in previous.items():
            try:
                signal.signal(signum, handler if handler is not None else signal.SIG_DFL)
            except (OSError, ValueError, RuntimeError):
                pass

    return restore


def on_hard_exit(cleanup):
    """Register ``cleanup()`` to run if the process must end during a compilation; returns a remover."""
    _cleanups.append(cleanup)

    def remove():
        try:
            _cleanups.remove(cleanup)
        except ValueError:
            pass

    return remove


@contextmanager
def deferred():
    """Hold SIGINT, SIGTERM and SIGHUP until the block ends, then deliver the first one that came.

    For short sections that must not be cut in two (moving files into place, rolling back).
    Signals whose handler is not a Python function (the default action, ignored) are left alone;
    outside the main thread, nothing is held (signals are delivered to the main thread only).
    """
    if not _in_main_thread():
        yield
        return
    if getattr(_state, "depth", 0):  # nested: the outermost block holds the signals
        _state.depth += 1
        try:
            yield
        finally:
            _state.depth -= 1
        return
    pending: list = []
    previous = {}
    holding = [True]

    def recorder(signum):
        # a signal can come while the three handlers are swapped one by one, and its own handler then
        # raises between two swaps: a recorder left behind must not swallow later signals, so once the
        # block has ended it hands them to the handler it replaced
        def record(s, f):
            if holding[0]:
                pending.append((s, f))
            else:
                previous[signum](s, f)
        return record

    _state.depth = 1
    try:
        for signum in SIGNALS:
            handler = signal.getsignal(signum)
            if callable(handler):
                previous[signum] = handler
                signal.signal(signum, recorder(signum))
        yield
    finally:
        _state.depth = 0
        holding[0] = False
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        if pending:
            signum, frame = pending[0]
            previous[signum](signum, frame)
