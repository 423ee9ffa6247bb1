"""Writing a report directory as one transaction, which a signal or a kill cannot leave half done.

:class:`ReportWriter` stages every file in a temporary directory inside the report
(``.snapcheck-tmp-*/new/``), then moves the files in one by one, keeping each file it replaces
aside (``old/``), and finally writes the manifest: the manifest is the commit point. Before each
step it appends the step to a journal in the staging directory, so that:

* an error, Ctrl-C, SIGTERM or SIGHUP rolls the directory back to the previous report (the move-in
  and the rollback themselves run with the signals held, :func:`snapcheck.interrupts.deferred`);
* a process killed outright (``kill -9``, a node failure) leaves a staging directory with its
  journal, which the next snapcheck run on that directory recognises as its own and repairs
  (:func:`repair_report_dir`): rolled back to the previous report, or, if the manifest of that
  transaction was already written, completed.

A running transaction holds an exclusive lock on its journal; a directory that another snapcheck
is writing is never repaired (and refused: two runs must not write one report).

Examples
--------
>>> import tempfile
>>> from pathlib import Path
>>> out = Path(tempfile.mkdtemp()) / "report"
>>> with ReportWriter(out) as w:
...     _ = w.path("index.html").write_text("first")
>>> try:
...     with ReportWriter(out) as w:
...         _ = w.path("index.html").write_text("second")
...         _ = w.commit()  # moved in...
...         raise KeyboardInterrupt  # ...and Ctrl-C before the manifest
... except KeyboardInterrupt:
...     pass
>>> (out / "index.html").read_text(), sorted(p.name for p in out.iterdir())
('first', ['.snapcheck-report.json', 'index.html'])
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import socket
import tempfile
import time
import uuid
from pathlib import Path

from .. import __version__
from ..errors import OutputWriteError
from ..interrupts import deferred, on_hard_exit
from .atomic import atomic_write, is_io_failure, reason
from .recognise import MANIFEST, TMP_PREFIX, is_input, read_manifest, refuse, safe_relative, through_symlink

__all__ = ["ReportWriter", "repair_report_dir"]

MANIFEST_FORMAT = 2
"""Version of the manifest layout (2: with the ``transaction`` that wrote it)."""

JOURNAL = "journal"
"""The journal's file name inside a staging directory."""

UNJOURNALLED_GRACE_S = 60.0
"""A staging directory without a journal younger than this may belong to a run that is starting."""


# ----------------------------------------------------------------------------------------------
# the journal
# ----------------------------------------------------------------------------------------------
class _Journal:
    """An append-only list of steps, one JSON object per line, locked while its transaction runs."""

    def __init__(self, path: Path, txid: str, kind: str):
        self.path = path
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_APPEND, 0o600)
        try:  # flock, not lockf: a lock per open file, which another open of the journal cannot release
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:  # a file system without locks: the pid and host below still tell who it was
            pass
        self.add(begin=txid, kind=kind, pid=os.getpid(), host=socket.gethostname(), time=time.time())

    def add(self, **step) -> None:
        """Record a step before it is taken (a partly written last line is ignored on replay)."""
        os.write(self.fd, (json.dumps(step) + "\n").encode())

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


def _read_journal(path: Path) -> tuple[dict, list]:
    """(the begin record, the steps) of a journal; lines cut short by a kill are dropped."""
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return {}, []
    records = []
    for line in text.splitlines():
        try:
            record = json.loads(line)
        except ValueError:
            continue
        if isinstance(record, dict):
            records.append(record)
    if not records or "begin" not in records[0]:
        return {}, []
    return records[0], records[1:]


def _locked_by_someone(path: Path) -> bool:
    """Whether another open transaction holds the journal's lock (this process included)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:
        return False
    finally:
        os.close(fd)
    return False


def _replay_rollback(directory: Path, stage: Path, steps: list) -> None:
    """Undo the journalled steps, newest first; safe to repeat (a second replay changes nothing)."""
    old = stage / "old"
    for step in reversed(steps):
        rel = step.get("put") or step.get("aside") or step.get("mkdir")
        if not isinstance(rel, str) or not safe_relative(rel) or through_symlink(directory, rel):
            continue
        target = directory / rel
        try:
            if "mkdir" in step:
                if target.is_dir() and not os.path.islink(target) and not any(target.iterdir()):
                    target.rmdir()
            elif os.path.lexists(old / rel):  # the file this step replaced or removed is kept aside
                os.replace(old / rel, target)
            elif "put" in step and not step.get("had_old") and os.path.lexists(target):
                os.unlink(target)  # a file that did not exist before and was moved in
        except OSError:
            continue


def _discard_stage(stage: Path) -> None:
    """Remove a staging directory: staged and kept-aside files first, the journal last."""
    for sub in ("new", "old"):
        shutil.rmtree(stage / sub, ignore_errors=True)
    try:
        os.unlink(stage / JOURNAL)
    except OSError:
        pass
    shutil.rmtree(stage, ignore_errors=True)


def repair_report_dir(directory, *, option: str = "-o") -> list[str]:
    """Finish or undo what a killed snapcheck left in the report directory ``directory``.

    Each staging directory (``.snapcheck-tmp-*``) with a journal whose transaction is not running
    is replayed: completed if the manifest that transaction wrote is in place, else rolled back
    to the previous report. Empty staging directories, and staging directories without a journal
    (nothing was moved in) or temporary files older than :data:`UNJOURNALLED_GRACE_S`, are removed.

    Returns
    -------
    list of str
        What was done, one line per staging directory (for tests and ``--debug``).

    Raises
    ------
    InvalidParameterError
        Another snapcheck run is writing this directory now.
    """
    directory = Path(directory)
    done = []
    try:
        entries = [e for e in os.listdir(directory) if e.startswith(TMP_PREFIX)]
    except OSError:
        return done
    now = time.time()
    for name in sorted(entries):
        path = directory / name
        if os.path.islink(path):
            continue
        journal = path / JOURNAL
        if path.is_dir() and journal.is_file():
            begin, steps = _read_journal(journal)
            if _locked_by_someone(journal):
                raise refuse(option, directory, f"is being written by another snapcheck run (pid {begin.get('pid')} "
                             f"on {begin.get('host')}); wait for it to finish or choose another directory")
            manifest = read_manifest(directory)
            committed = bool(begin) and manifest is not None and manifest.get("transaction") == begin.get("begin")
            with deferred():
                if not committed:
                    _replay_rollback(directory, path, steps)
                _discard_stage(path)
            done.append(f"{name}: {'completed' if committed else 'rolled back'} ({len(steps)} steps)")
            continue
        if path.is_dir() and not any(path.iterdir()):  # a stage cut down to nothing (or one not yet used)
            try:
                path.rmdir()
                done.append(f"{name}: removed (empty)")
            except OSError:
                pass
            continue
        try:
            age = now - os.lstat(path).st_mtime
        except OSError:
            continue
        if age < UNJOURNALLED_GRACE_S:
            continue
        if path.is_dir():
            _discard_stage(path)
        else:
            try:
                os.unlink(path)
            except OSError:
                pass
        done.append(f"{name}: removed (nothing moved in)")
    return done


# ----------------------------------------------------------------------------------------------
# the writer
# ----------------------------------------------------------------------------------------------
class ReportWriter:
    """Write files into an owned directory as one transaction (a report, the demo's snapshots).

    Use as a context manager. Files are created under :meth:`path` (a staging directory), and
    :meth:`commit` moves everything staged so far into place, keeping each file it replaces
    aside. Leaving the ``with`` block normally removes the previous report's figures that were not
    drawn again and writes the manifest; leaving it with an exception (or a signal) restores
    the previous state. Call :func:`snapcheck.outputs.check_report_dir` first.

    Parameters
    ----------
    directory : str or os.PathLike
    kind : str
        What the directory is (``"audit-report"``, ``"demo"``), recorded in the manifest.
    force : bool
        Replace regular files that snapcheck did not write (never directories, never inputs).
    inputs : iterable of str
        The command's input files: never replaced.
    option : str
        The option that named the directory, for messages.
    prune : tuple of str
        Prefixes of the previous report's files that are removed when this one does not write them
        again (stale figures); the previous report's other files are kept and stay in the manifest.
    """

    def __init__(self, directory, *, kind: str = "audit-report", force: bool = False, inputs=(),
                 option: str = "-o", prune=("figures/",)):
        self.directory = Path(directory)
        self.prune = tuple(prune)
        self.kind = kind
        self.force = force
        self.inputs = list(inputs)
        self.option = option
        self._created = False
        self._stage = None
        self._stage_path = None  # kept after the stage is removed, to name a file that failed
        self._journal = None
        self._txid = None
        self._written: list[str] = []
        self._steps: list[dict] = []
        self._old = None
        self._unhook = None

    # -- context manager --------------------------------------------------------------------
    def __enter__(self):
        out = self.directory
        if not out.exists():
            out.mkdir()
            self._created = True
        try:
            repair_report_dir(out, option=self.option)
            self._old = read_manifest(out)
            self._txid = uuid.uuid4().hex
            with deferred():  # a stage exists only with its journal (a signal here is raised at the block's end)
                self._stage = self._stage_path = Path(tempfile.mkdtemp(prefix=TMP_PREFIX, dir=out))
                self._journal = _Journal(self._stage / JOURNAL, self._txid, self.kind)
        except BaseException as exc:  # no ``with`` block runs, so no __exit__: clean up here
            self._close(committed=False)
            if self._created:
                try:
                    out.rmdir()
                except OSError:
                    pass
            translated = self._as_output_error(exc)
            if translated is not None:
                raise translated from exc
            raise
        self._unhook = on_hard_exit(self._abandon)
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        failure = exc
        try:
            with deferred():
                if exc_type is None:
                    try:
                        self._finish()
                    except BaseException as err:
                        failure = err
                        self._rollback()
                        raise
                else:
                    self._rollback()
        finally:
            self._close(committed=failure is None)
            if self._created and failure is not None:
                try:
                    self.directory.rmdir()
                except OSError:
                    pass
        translated = self._as_output_error(failure)
        if translated is not None:
            raise translated from failure
        return False

    def _as_output_error(self, exc) -> OutputWriteError | None:
        """An I/O failure while staging or moving in, as one line naming the report file (not the stage)."""
        if exc is None or not (is_io_failure(exc) or isinstance(exc, OutputWriteError)):
            return None
        name = getattr(exc, "filename", None) if not isinstance(exc, OutputWriteError) else exc.path
        rel = self.staged_name(name)
        what = f"writing {rel}" if rel else "writing the report"
        return OutputWriteError(self.directory, f"{what} failed ({reason(exc)}); the directory is as it was",
                                option=self.option, errno=getattr(exc, "errno", None))

    def _close(self, committed: bool) -> None:
        with deferred():
            if self._journal is not None:
                self._journal.close()
                self._journal = None
            if self._stage is not None:
                kept = self._stage / "old"
                if committed or not (kept.is_dir() and any(p.is_file() for p in kept.rglob("*"))):
                    _discard_stage(self._stage)
                # else a file could not be put back: the journal stays, and the next run repairs it
                self._stage = None
            if self._unhook is not None:
                self._unhook()
                self._unhook = None

    def _abandon(self) -> None:
        """The process must end now (a signal during a compilation): roll back and clean up."""
        self._rollback()
        self._close(committed=False)

    # -- staging and committing ---------------------------------------------------------------
    def path(self, relative: str) -> Path:
        """Where to create the file ``relative`` (e.g. ``"figures/00_x_stars.png"``) before commit."""
        if not safe_relative(relative):
            raise ValueError(f"not a report file name: {relative!r}")
        p = self._stage / "new" / relative
        p.parent.mkdir(parents=True, exist_ok=True)
        return p

    def staged_name(self, path) -> str | None:
        """The report-relative name of ``path`` if it lies in this writer's staging area, else None."""
        if self._stage_path is None or path is None:
            return None
        try:
            return str(Path(os.path.abspath(os.fspath(path))).relative_to(os.path.abspath(self._stage_path / "new")))
        except (ValueError, TypeError):
            return None

    def _step(self, **step) -> None:
        self._journal.add(**step)
        self._steps.append(step)

    def commit(self) -> list[str]:
        """Move every staged file into the directory; return their relative names."""
        new = self._stage / "new"
        if not new.exists():
            return []
        staged = sorted(str(p.relative_to(new)) for p in new.rglob("*") if p.is_file() and not p.is_symlink())
        owned = set(self._old["files"]) if self._old else set()
        for rel in staged:  # check everything before moving anything
            target = self.directory / rel
            link = through_symlink(self.directory, str(Path(rel).parent)) if str(Path(rel).parent) != "." else None
            if link is not None:
                raise refuse(self.option, self.directory, f"{link}/ is a symbolic link")
            if is_input(target, self.inputs):
                raise refuse(self.option, self.directory, f"{rel} would replace an input of this command")
            if os.path.lexists(target):
                if os.path.islink(target) or not target.is_file():
                    raise refuse(self.option, self.directory, f"{rel} exists and is not a regular file; "
                                 "snapcheck will not replace it")
                if rel not in owned and rel not in self._written and not self.force:
                    raise refuse(self.option, self.directory, f"{rel} exists and was not written by snapcheck; "
                                 "pass --force to replace it")
        with deferred():
            for rel in staged:
                target = self.directory / rel
                self._make_parents(target.parent)
                if rel in self._written:  # staged again in this transaction: the first step keeps the original
                    self._step(again=rel)
                    os.replace(new / rel, target)
                    continue
                had_old = os.path.lexists(target)
                self._step(put=rel, had_old=had_old)
                if had_old:
                    self._keep_aside(rel)
                os.replace(new / rel, target)
                self._written.append(rel)
        shutil.rmtree(new, ignore_errors=True)
        return staged

    def _make_parents(self, directory: Path) -> None:
        missing = []
        d = directory
        while d != self.directory and not d.exists():
            missing.append(d)
            d = d.parent
        for d in reversed(missing):
            self._step(mkdir=str(d.relative_to(self.directory)))
            d.mkdir()

    def _keep_aside(self, rel: str) -> None:
        kept = self._stage / "old" / rel
        kept.parent.mkdir(parents=True, exist_ok=True)
        os.replace(self.directory / rel, kept)

    def _finish(self) -> None:
        self.commit()
        # files of the previous report under ``prune`` (figures/) that this one did not draw again are
        # removed (they were ours); its other files (the demo's snapshots...) stay, and stay listed.
        # A file reached through a symbolic link is not ours, whatever the manifest says.
        carried = []
        if self._old:
            for rel in self._old["files"]:
                target = self.directory / rel
                if rel in self._written or through_symlink(self.directory, rel) or not os.path.lexists(target) \
                        or not target.is_file():
                    continue
                if not rel.startswith(self.prune) or is_input(target, self.inputs):
                    carried.append(rel)
                    continue
                self._step(aside=rel)
                self._keep_aside(rel)
        manifest = {"snapcheck_version": __version__, "manifest_format": MANIFEST_FORMAT, "kind": self.kind,
                    "transaction": self._txid, "files": sorted({*self._written, *carried})}
        self._step(manifest=self._txid)
        atomic_write(self.directory / MANIFEST,
                     lambda p: Path(p).write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8"),
                     option=self.option)
        for d in self._stale_dirs():
            try:
                d.rmdir()
            except OSError:
                pass

    def _stale_dirs(self):
        """Directories left empty by removing old figures (deepest first); never through a link."""
        if not self._old:
            return []
        dirs = {(self.directory / rel).parent for rel in self._old["files"]
                if not through_symlink(self.directory, str(Path(rel).parent))}
        dirs.discard(self.directory)
        return sorted((d for d in dirs if d.is_dir() and not d.is_symlink() and not any(d.iterdir())),
                      key=lambda d: -len(d.parts))

    def _rollback(self) -> None:
        if self._stage is not None:
            _replay_rollback(self.directory, self._stage, self._steps)
        self._steps.clear()

