"""Writing one output file atomically, and naming the output when the write fails.

A file is written to a temporary sibling and moved in with :func:`os.replace`, so a failure (a
full disk, Ctrl-C) leaves the previous file, or none, never half a file. A failed write is
raised as one :class:`~snapcheck.errors.OutputWriteError` naming the option and the file the
user gave (never the temporary name) with the system's reason.

HDF5 cannot recover from a write that fails halfway (a full disk): the library is left in a
state that crashes the interpreter later (a segfault at exit). :func:`run_isolated` therefore
runs such a write in a forked child process, which reports the failure and exits without
tearing the library down (:func:`snapcheck.synth.run.write_snapshot` uses it).

Examples
--------
>>> import tempfile
>>> from pathlib import Path
>>> d = Path(tempfile.mkdtemp())
>>> atomic_write(d / "a.txt", lambda tmp: Path(tmp).write_text("one")).read_text()
'one'
>>> def full(tmp):
...     raise OSError(28, "No space left on device")
>>> atomic_write(d / "a.txt", full, option="--json")
Traceback (most recent call last):
...
snapcheck.errors.OutputWriteError: --json = '...a.txt': writing failed (No space left on device); the file is unchanged
>>> (d / "a.txt").read_text(), sorted(p.name for p in d.iterdir())
('one', ['a.txt'])
"""

from __future__ import annotations

import errno as errno_codes
import json
import os
import re
import signal
import stat
import sys
import tempfile
from pathlib import Path

from ..errors import OutputWriteError, SnapcheckError
from ..interrupts import SIGNALS, Interrupted
from .recognise import TMP_PREFIX

__all__ = ["ChildWriteError", "atomic_write", "free_bytes", "run_isolated"]


def writable_in_place(path: str) -> bool:
    """A character device or named pipe (``/dev/null``): written as it is, never replaced."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return False
    return stat.S_ISCHR(mode) or stat.S_ISFIFO(mode)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def reason(exc: BaseException) -> str:
    """The system's reason for a failed write, e.g. ``"No space left on device"``."""
    number = getattr(exc, "errno", None)
    if isinstance(number, int) and number > 0:
        return getattr(exc, "strerror", None) or os.strerror(number)
    found = re.search(r"errno = (\d+)", str(exc))  # HDF5 errors carry the C errno in their text
    if found:
        return os.strerror(int(found.group(1)))
    return " ".join(str(exc).split())[:200] or type(exc).__name__


def _errno_of(exc: BaseException) -> int | None:
    number = getattr(exc, "errno", None)
    if isinstance(number, int) and number > 0:
        return number
    found = re.search(r"errno = (\d+)", str(exc))
    return int(found.group(1)) if found else None


def atomic_write(path, write, *, option: str = "output") -> Path:
    """Write one file atomically: ``write(tmp_path)`` fills a temporary sibling, then it is moved in.

    Parameters
    ----------
    path : str or os.PathLike
        The output file. A character device or named pipe (``/dev/null``) is written in place.
    write : callable
        ``write(tmp_path)`` writes the whole file.
    option : str
        The option that named ``path``, for the message.

    Raises
    ------
    OutputWriteError
        The write failed (full disk, quota, permissions changed since the checks); the
        temporary file is removed and the previous file is left as it was.
    """
    text = os.fspath(path)
    if writable_in_place(text):
        try:
            write(text)
        except (OSError, RuntimeError) as exc:
            if not is_io_failure(exc):
                raise
            raise OutputWriteError(text, f"writing failed ({reason(exc)})", option=option,
                                   errno=_errno_of(exc)) from exc
        return Path(text)
    parent = os.path.dirname(os.path.abspath(text))
    try:
        fd, tmp = tempfile.mkstemp(prefix=TMP_PREFIX, suffix=os.path.splitext(text)[1], dir=parent)
    except OSError as exc:
        raise OutputWriteError(text, f"cannot create a file in {parent} ({reason(exc)})", option=option,
                               errno=_errno_of(exc)) from exc
    os.close(fd)
    try:
        write(tmp)
        try:
            mode = stat.S_IMODE(os.stat(text).st_mode) if os.path.isfile(text) else 0o666 & ~_umask()
            os.chmod(tmp, mode)
        except OSError:
            pass
        os.replace(tmp, text)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if is_io_failure(exc):
            raise OutputWriteError(text, f"writing failed ({reason(exc)}); the file is unchanged", option=option,
                                   errno=_errno_of(exc)) from exc
        raise
    return Path(text)


def is_io_failure(exc: BaseException) -> bool:
    """An OSError (not one of snapcheck's own errors), or a library error that carries an errno (HDF5)."""
    if isinstance(exc, SnapcheckError):
        return False
    return isinstance(exc, OSError) or (isinstance(exc, RuntimeError) and _errno_of(exc) is not None)


class ChildWriteError(OSError):
    """The isolated write of :func:`run_isolated` failed in the child process with an I/O error."""


def run_isolated(write, target) -> None:
    """``write(target)`` in a forked child process; its failure is raised here as an error with its errno.

    The child exits with :func:`os._exit` (no interpreter teardown, so a library left broken by
    a failed write cannot crash anything). Where ``os.fork`` does not exist, ``write`` runs here.
    Call it with no other threads doing I/O: only the calling thread exists in the child.

    Raises
    ------
    ChildWriteError
        An I/O failure in the child (an OSError, or a library error carrying an errno; a crash
        on a nearly full file system counts as ENOSPC).
    RuntimeError
        Any other failure of the child (a bug).
    """
    if not hasattr(os, "fork"):  # pragma: no cover - Windows
        write(target)
        return
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError, AttributeError):
            pass
    read_end, write_end = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: write, report, leave without tearing anything down
        status = 0
        try:
            os.close(read_end)
            for signum in SIGNALS:  # a signal ends the child at once; the parent handles it
                signal.signal(signum, signal.SIG_DFL)
            write(target)
        except BaseException as exc:  # noqa: BLE001 - everything is reported to the parent
            status = 1
            try:
                os.write(write_end, json.dumps({"type": type(exc).__name__, "message": " ".join(str(exc).split())[:2000],
                                                "errno": _errno_of(exc)}).encode())
            except BaseException:  # noqa: BLE001
                pass
        finally:
            os._exit(status)
    os.close(write_end)
    try:
        chunks = []
        while True:
            chunk = os.read(read_end, 65536)
            if not chunk:
                break
            chunks.append(chunk)
        _, status = os.waitpid(pid, 0)
    except BaseException:  # interrupted while the child writes: stop it first
        try:
            os.kill(pid, 9)
            os.waitpid(pid, 0)
        except OSError:
            pass
        raise
    finally:
        os.close(read_end)
    if os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0:
        return
    report = {}
    try:
        report = json.loads(b"".join(chunks).decode() or "{}")
    except ValueError:
        pass
    number = report.get("errno")
    if os.WIFSIGNALED(status) and os.WTERMSIG(status) in SIGNALS:  # the child alone was stopped
        raise Interrupted(os.WTERMSIG(status))
    if os.WIFSIGNALED(status):  # the library crashed: a full file system is the usual cause
        free = free_bytes(os.path.dirname(os.path.abspath(os.fspath(target))))
        if number is None and free is not None and free < 1 << 20:
            number = errno_codes.ENOSPC
        if number is None:
            raise RuntimeError(f"the writer crashed (signal {os.WTERMSIG(status)})")
    if number is None:  # not an I/O failure: a bug, reported as such
        raise RuntimeError(f"{report.get('type', 'error')} in the writer: {report.get('message', '')}")
    raise ChildWriteError(number, os.strerror(number), os.fspath(target))


def free_bytes(directory) -> int | None:
    """Bytes an unprivileged process may still write in ``directory``'s file system (None: unknown)."""
    try:
        st = os.statvfs(os.fspath(directory))
    except (OSError, AttributeError, ValueError):
        return None
    return int(st.f_bavail) * int(st.f_frsize)
