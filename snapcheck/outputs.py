"""Where snapcheck may write, and writing there without ever leaving a half-written state.

One rule for every command that writes (``audit -o/--json``, ``info --json``, ``criteria
--json/--plot``, ``synth OUT``, ``demo -o``): **outputs are owned**.

* A report directory is written only if it is new, empty, or a previous snapcheck report,
  recognised by the manifest :data:`MANIFEST` that snapcheck writes there (the files it wrote and
  the snapcheck version). Only the files snapcheck wrote are replaced or removed; anything else in
  the directory (``figures/my_plot.png``) is left alone.
* A single output file (``--json FILE``, ``--plot FILE``, ``synth OUT``) replaces an existing file
  only if that file is a snapcheck output of the same kind (a summary JSON recognised by its keys,
  a snapshot written by :mod:`snapcheck.io.write`, recognised by an attribute in its header).
* ``force=True`` (the commands' ``--force``) lifts these two rules, and nothing else: an input of
  the same command (compared by resolved path and :func:`os.path.samefile`, every member of a
  multi-file set included) is never overwritten, a directory is never replaced by a file (nor a
  file by a directory), and devices are never replaced.
* Every location is checked (parent exists and is writable, name length, not a directory where a
  file is expected, symlinked ``figures/``...) by :func:`check_file` / :func:`check_report_dir`
  **before** any work starts; the problem is raised as one
  :class:`~snapcheck.errors.InvalidParameterError` line naming the option and the path.
* Writes are atomic: a file is written to a temporary sibling and moved in with
  :func:`os.replace`; a report is written to a temporary directory and moved in file by file, the
  replaced files kept aside until the end, so that a failure (or Ctrl-C) rolls back to the
  previous state.

Examples
--------
>>> import json, tempfile
>>> from pathlib import Path
>>> from snapcheck.outputs import check_file, check_report_dir, json_kind
>>> d = Path(tempfile.mkdtemp())
>>> mine = d / "notes.json"
>>> _ = mine.write_text('{"mine": 1}')
>>> check_file(mine, option="--json", kind="criteria")
Traceback (most recent call last):
...
snapcheck.errors.InvalidParameterError: --json = '...notes.json': exists and is not a criteria JSON written by snapcheck; choose another file or pass --force to replace it
>>> ours = d / "c.json"
>>> _ = ours.write_text(json.dumps({"snapcheck_output": "criteria", "snapcheck_version": "0.1.0"}))
>>> json_kind(ours), check_file(ours, option="--json", kind="criteria").name
('criteria', 'c.json')
>>> check_report_dir(d, option="-o")
Traceback (most recent call last):
...
snapcheck.errors.InvalidParameterError: -o = '...': exists, is not empty and is not a snapcheck report (no .snapcheck-report.json); choose a new directory or pass --force to write into it (nothing of yours is deleted)
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import stat
import tempfile
from pathlib import Path

from . import __version__
from .errors import InvalidParameterError
from .io.cells import virtual_members
from .io.write import is_snapcheck_snapshot

__all__ = [
    "CHECKPOINTS",
    "MANIFEST",
    "PARTICLES",
    "ReportWriter",
    "atomic_write",
    "checkpoint_dir",
    "clear_checkpoints",
    "is_checkpoint_dir",
    "remove_checkpoint_dir",
    "check_file",
    "check_report_dir",
    "figure_metadata",
    "input_files",
    "is_snapcheck_figure",
    "is_snapcheck_snapshot",
    "json_kind",
    "read_manifest",
    "same_file",
]

MANIFEST = ".snapcheck-report.json"
"""Name of the manifest snapcheck writes into every report directory it writes."""

_MANIFEST_FORMAT = 1
_TMP_PREFIX = ".snapcheck-tmp-"
_SYSTEM_ROOTS = ("/proc", "/sys", "/dev")
_MAX_JSON_BYTES = 256 * 2**20


def _version() -> str:
    return __version__


def _refuse(option: str, path, problem: str):
    return InvalidParameterError(option, str(path), problem)


# ----------------------------------------------------------------------------------------------
# inputs and recognition of snapcheck's own outputs
# ----------------------------------------------------------------------------------------------
def input_files(items) -> list[str]:
    """Every file behind ``items`` (paths or opened snapshots).

    All members of a multi-file set, and the files a SWIFT virtual file's datasets point to.
    """
    files = []
    for item in items or ():
        if isinstance(item, (str, os.PathLike)):
            names = [os.fspath(item)]
        else:  # the path given (a virtual file), then the files read (its members)
            names = [os.fspath(n) for n in (getattr(item, "filename", None), *(getattr(item, "files", None) or ())) if n]
        for name in names:
            files.append(name)
            files.extend(_virtual_sources(name))
    return list(dict.fromkeys(files))


def _virtual_sources(path: str) -> list[str]:
    """The member files of a SWIFT virtual file (none if it is not one, or not HDF5)."""
    try:
        return virtual_members(path)
    except (OSError, KeyError, ValueError, TypeError, RuntimeError):
        return []


def same_file(a: str, b: str) -> bool:
    """Whether paths ``a`` and ``b`` are one file (same real path, or a hard link to it)."""
    try:
        if os.path.realpath(a) == os.path.realpath(b):
            return True
        return os.path.exists(a) and os.path.exists(b) and os.path.samefile(a, b)
    except (OSError, ValueError):
        return False


def _is_input(path, inputs) -> str | None:
    for name in inputs or ():
        if same_file(os.fspath(path), name):
            return name
    return None


def json_kind(path) -> str | None:
    """The kind of snapcheck JSON output at ``path`` (``"audit"``, ``"info"``, ``"criteria"``), or None.

    Recognised by its keys: an audit summary holds ``snapcheck_version``, ``verdict`` and
    ``snapshots``; ``info --json`` and ``criteria --json`` write ``snapcheck_output`` (files from
    snapcheck 0.1.0, before that key, are recognised by their other keys).
    """
    try:
        if os.path.getsize(path) > _MAX_JSON_BYTES:
            return None
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, ValueError, UnicodeDecodeError, RecursionError):
        return None
    if not isinstance(data, dict):
        return None
    kind = data.get("snapcheck_output")
    if kind in ("audit", "info", "criteria"):
        return kind
    if {"snapcheck_version", "verdict", "snapshots"} <= data.keys():
        return "audit"
    if {"snapshot", "files", "code", "particle_counts", "resolution"} <= data.keys():
        return "info"
    if {"particle_mass_Msun", "runaway_zone", "scales", "recommendations"} <= data.keys():
        return "criteria"
    return None


FIGURE_MARK = "snapcheck criteria --plot"
"""Text that ``criteria --plot`` puts in a figure's metadata (PNG Software, PDF/SVG Creator)."""


def figure_metadata(fmt: str) -> dict:
    """The ``savefig(metadata=...)`` that marks a figure as written by snapcheck (empty if unsupported)."""
    key = {"png": "Software", "pdf": "Creator", "svg": "Creator", "ps": "Creator", "eps": "Creator"}.get(fmt.lower())
    return {key: f"{FIGURE_MARK} {_version()}"} if key else {}


def is_snapcheck_figure(path) -> bool:
    """Whether the figure at ``path`` carries the snapcheck mark of :func:`figure_metadata`."""
    try:
        if os.path.getsize(path) > 64 * 2**20:
            return False
        with open(path, "rb") as fh:
            return FIGURE_MARK.encode() in fh.read()
    except OSError:
        return False


def _recognised(kind: str, path) -> bool:
    if kind == "snapshot":
        return is_snapcheck_snapshot(path)
    if kind == "figure":
        return is_snapcheck_figure(path)
    return json_kind(path) == kind


# ----------------------------------------------------------------------------------------------
# location checks
# ----------------------------------------------------------------------------------------------
def _name_max(directory: str) -> int:
    try:
        return int(os.pathconf(directory, "PC_NAME_MAX"))
    except (OSError, ValueError, AttributeError):
        return 255


def _check_names(option: str, path: str, parent: str) -> None:
    limit = _name_max(parent)
    for part in Path(path).parts:
        if len(os.fsencode(part)) > limit:
            raise _refuse(option, path, f"name too long ({len(os.fsencode(part))} bytes, the limit is {limit})")
    if len(os.fsencode(os.path.abspath(path))) > 4000:
        raise _refuse(option, path, "path too long")


def _system_path(path: str) -> bool:
    """Whether ``path`` (as given, or resolved) lies under /proc, /sys or /dev."""
    for p in (os.path.abspath(path), os.path.realpath(path)):
        if any(p == root or p.startswith(root + os.sep) for root in _SYSTEM_ROOTS):
            return True
    return False


def _probe_directory(option: str, target, directory: str) -> None:
    """Create and remove a temporary file in ``directory``: the real test that it can be written."""
    try:
        fd, name = tempfile.mkstemp(prefix=_TMP_PREFIX, dir=directory)
    except OSError as exc:
        raise _refuse(option, target, f"cannot write in {directory} ({exc.strerror or exc})") from None
    os.close(fd)
    try:
        os.unlink(name)
    except OSError:
        pass


def _existing_parent(option: str, path: str) -> str:
    parent = os.path.dirname(os.path.abspath(path)) or os.sep
    if not os.path.exists(parent):
        raise _refuse(option, path, f"directory {parent} does not exist")
    if not os.path.isdir(parent):
        raise _refuse(option, path, f"{parent} is not a directory")
    return parent


def check_file(path, *, option: str, kind: str, force: bool = False, inputs=()) -> Path | None:
    """Check that the output file ``path`` may be written, before any work; return it.

    Parameters
    ----------
    path : str or os.PathLike
        The output file; ``"-"`` (stdout) needs no check and gives None.
    option : str
        The option or argument that named it (``"--json"``), for the message.
    kind : {"audit", "info", "criteria", "snapshot", "figure"}
        What snapcheck writes there; an existing file is replaced only if it is a snapcheck
        output of this kind (a figure by the mark of :func:`figure_metadata`).
    force : bool
        Replace an existing regular file that is not a snapcheck output of this kind.
    inputs : iterable of str
        The input files of the command (every member): never overwritten, even with ``force``.

    Raises
    ------
    InvalidParameterError
        One line: the option, the path and what is wrong.
    """
    if path is None or os.fspath(path) == "-":
        return None
    text = os.fspath(path)
    if not text.strip():
        raise _refuse(option, text, "empty file name")
    if text.endswith(os.sep) or os.path.basename(text) in ("", ".", ".."):
        raise _refuse(option, text, "is a directory name, a file name is needed")
    parent = _existing_parent(option, text)
    _check_names(option, text, parent)
    clash = _is_input(text, inputs)
    if clash is not None:
        raise _refuse(option, text, f"is an input of this command ({clash}); choose another file")
    if _system_path(text) and not (os.path.exists(text) and _writable_in_place(text)):
        raise _refuse(option, text, "is under /proc, /sys or /dev; choose a file elsewhere")
    if os.path.lexists(text):
        try:
            st = os.stat(text)
        except OSError as exc:  # a dangling symlink
            raise _refuse(option, text, f"cannot be read ({exc.strerror or exc})") from None
        if stat.S_ISDIR(st.st_mode):
            raise _refuse(option, text, "is a directory")
        if _writable_in_place(text):  # /dev/null, a named pipe: written as it is, never replaced
            return Path(text)
        if not stat.S_ISREG(st.st_mode):
            raise _refuse(option, text, "exists and is not a regular file")
        if not force and not _recognised(kind, text):
            what = {"audit": "an audit summary", "info": "an info JSON", "criteria": "a criteria JSON",
                    "snapshot": "a snapshot", "figure": "a figure"}[kind]
            mine = f"exists and is not {what} written by snapcheck"
            raise _refuse(option, text, f"{mine}; choose another file or pass --force to replace it")
    _probe_directory(option, text, parent)
    return Path(text)


def _writable_in_place(path: str) -> bool:
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return False
    return stat.S_ISCHR(mode) or stat.S_ISFIFO(mode)


def read_manifest(directory) -> dict | None:
    """The manifest of the report directory ``directory``, or None if it is not a snapcheck report."""
    path = os.path.join(os.fspath(directory), MANIFEST)
    try:
        if not os.path.isfile(path) or os.path.getsize(path) > _MAX_JSON_BYTES:
            return None
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, ValueError, UnicodeDecodeError, RecursionError):
        return None
    if not isinstance(data, dict) or "snapcheck_version" not in data or not isinstance(data.get("files"), list):
        return None
    files = [f for f in data["files"] if isinstance(f, str) and _safe_relative(f)]
    return {**data, "files": files}


def _safe_relative(name: str) -> bool:
    p = Path(name)
    return not p.is_absolute() and ".." not in p.parts and name not in ("", ".") and p.name != MANIFEST


def check_report_dir(directory, *, option: str = "-o", force: bool = False, inputs=(),
                     files=("index.html", "summary.json", "clumps.csv", "zones.csv", "snapshots.csv"),
                     subdirs=("figures",)) -> Path:
    """Check that the report directory ``directory`` may be written, before any work; return it.

    The directory must be new, empty, or a snapcheck report (it holds :data:`MANIFEST`); in a
    report, a fixed file name snapcheck writes (``files``) that exists but is not in the manifest
    is someone else's and is refused. ``force`` lifts both rules, but never lets snapcheck replace
    an input, a directory by a file, or write through a symlinked subdirectory (``subdirs``).

    Raises
    ------
    InvalidParameterError
        One line naming the option, the path and what is wrong.
    """
    text = os.fspath(directory)
    if not text.strip():
        raise _refuse(option, text, "empty directory name")
    parent = _existing_parent(option, text.rstrip(os.sep) or os.sep)
    _check_names(option, text, parent)
    if _system_path(text):
        raise _refuse(option, text, "is under /proc, /sys or /dev; choose a directory elsewhere")
    if not os.path.lexists(text):
        _probe_directory(option, text, parent)
        return Path(text)
    if not os.path.isdir(text):
        raise _refuse(option, text, "exists and is not a directory")
    manifest = read_manifest(text)
    entries = [e for e in os.listdir(text) if not e.startswith(_TMP_PREFIX)
               and not (e == CHECKPOINTS and is_checkpoint_dir(os.path.join(text, e)))
               and not (e == PARTICLES and is_checkpoint_dir(os.path.join(text, e), kind="particles"))]
    if entries and manifest is None and not force:
        raise _refuse(option, text, f"exists, is not empty and is not a snapcheck report (no {MANIFEST}); "
                      "choose a new directory or pass --force to write into it (nothing of yours is deleted)")
    owned = set(manifest["files"]) if manifest else set()
    for name in subdirs:
        sub = os.path.join(text, name)
        if os.path.islink(sub):
            raise _refuse(option, text, f"{name}/ is a symbolic link; snapcheck writes {name}/ itself, "
                          "remove the link or choose a new directory")
        if os.path.lexists(sub) and not os.path.isdir(sub):
            raise _refuse(option, text, f"{name} exists and is not a directory")
    for name in files:
        target = os.path.join(text, name)
        clash = _is_input(target, inputs)
        if clash is not None:
            raise _refuse(option, text, f"{name} would replace an input of this command ({clash})")
        if not os.path.lexists(target):
            continue
        if os.path.islink(target) or not os.path.isfile(target):
            raise _refuse(option, text, f"{name} exists and is not a regular file; snapcheck will not replace it")
        if name not in owned and not force:
            raise _refuse(option, text, f"{name} exists and was not written by snapcheck; "
                          "choose a new directory or pass --force to replace it")
    for name in owned:  # files snapcheck wrote before and will replace or remove
        clash = _is_input(os.path.join(text, name), inputs)
        if clash is not None:
            raise _refuse(option, text, f"{name} would be replaced, and is an input of this command ({clash})")
    _probe_directory(option, text, text)
    return Path(text)


# ----------------------------------------------------------------------------------------------
# writing
# ----------------------------------------------------------------------------------------------
def atomic_write(path, write, *, option: str = "output") -> Path:
    """Write one file atomically: ``write(tmp_path)`` fills a temporary sibling, then it is moved in.

    A character device or named pipe (``/dev/null``) is written in place. On any failure the
    temporary file is removed and the previous file is left as it was.
    """
    text = os.fspath(path)
    if _writable_in_place(text):
        write(text)
        return Path(text)
    parent = os.path.dirname(os.path.abspath(text))
    fd, tmp = tempfile.mkstemp(prefix=_TMP_PREFIX, suffix=os.path.splitext(text)[1], dir=parent)
    os.close(fd)
    try:
        write(tmp)
        try:
            mode = stat.S_IMODE(os.stat(text).st_mode) if os.path.isfile(text) else 0o666 & ~_umask()
            os.chmod(tmp, mode)
        except OSError:
            pass
        os.replace(tmp, text)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return Path(text)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


class ReportWriter:
    """Write files into an owned directory as one transaction (a report, the demo's snapshots).

    Use as a context manager. Files are created under :meth:`path` (a staging directory), and
    :meth:`commit` moves everything staged so far into place, keeping each file it replaces
    aside. Leaving the ``with`` block normally removes the previous report's figures that were not
    drawn again and writes the manifest; leaving it with an exception (or Ctrl-C) restores
    the previous state. Call :func:`check_report_dir` first.

    Parameters
    ----------
    directory : str or os.PathLike
    kind : str
        What the directory is (``"audit-report"``, ``"demo"``), recorded in the manifest.
    force : bool
        Replace regular files that snapcheck did not write (never directories, never inputs).
    inputs : iterable of str
        The command's input files: never replaced.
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
        self._aside = None
        self._moved: list[tuple[Path, Path | None]] = []  # (target, where the old file is kept)
        self._made_dirs: list[Path] = []
        self._written: list[str] = []
        self._old = None

    # -- context manager --------------------------------------------------------------------
    def __enter__(self):
        out = self.directory
        if not out.exists():
            out.mkdir()
            self._created = True
        self._old = read_manifest(out)
        self._stage = Path(tempfile.mkdtemp(prefix=_TMP_PREFIX, dir=out))
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        try:
            if exc_type is None:
                try:
                    self._finish()
                except BaseException:
                    self._rollback()
                    raise
            else:
                self._rollback()
        finally:
            shutil.rmtree(self._stage, ignore_errors=True)
            if self._created and exc_type is not None:
                try:
                    self.directory.rmdir()
                except OSError:
                    pass
        return False

    # -- staging and committing ---------------------------------------------------------------
    def path(self, relative: str) -> Path:
        """Where to create the file ``relative`` (e.g. ``"figures/00_x_stars.png"``) before commit."""
        if not _safe_relative(relative) or relative.startswith(_TMP_PREFIX):
            raise ValueError(f"not a report file name: {relative!r}")
        p = self._stage / "new" / relative
        p.parent.mkdir(parents=True, exist_ok=True)
        return p

    def commit(self) -> list[str]:
        """Move every staged file into the directory; return their relative names."""
        new = self._stage / "new"
        if not new.exists():
            return []
        staged = sorted(str(p.relative_to(new)) for p in new.rglob("*") if p.is_file())
        owned = set(self._old["files"]) if self._old else set()
        for rel in staged:  # check everything before moving anything
            target = self.directory / rel
            if _is_input(target, self.inputs):
                raise _refuse(self.option, self.directory, f"{rel} would replace an input of this command")
            if os.path.lexists(target):
                if os.path.islink(target) or not target.is_file():
                    raise _refuse(self.option, self.directory, f"{rel} exists and is not a regular file; "
                                  "snapcheck will not replace it")
                if rel not in owned and rel not in self._written and not self.force:
                    raise _refuse(self.option, self.directory, f"{rel} exists and was not written by snapcheck; "
                                  "pass --force to replace it")
            for sub in Path(rel).parents:
                if str(sub) != "." and os.path.islink(self.directory / sub):
                    raise _refuse(self.option, self.directory, f"{sub}/ is a symbolic link")
        for rel in staged:
            target = self.directory / rel
            self._make_parents(target.parent)
            kept = None
            if os.path.lexists(target):
                kept = self._keep_aside(rel)
            self._moved.append((target, kept))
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
            d.mkdir()
            self._made_dirs.append(d)

    def _keep_aside(self, rel: str) -> Path:
        if self._aside is None:
            self._aside = self._stage / "old"
        kept = self._aside / rel
        kept.parent.mkdir(parents=True, exist_ok=True)
        os.replace(self.directory / rel, kept)
        return kept

    def _finish(self) -> None:
        self.commit()
        # files of the previous report under ``prune`` (figures/) that this one did not draw again are
        # removed (they were ours); its other files (the demo's snapshots...) stay, and stay listed
        carried = []
        if self._old:
            for rel in self._old["files"]:
                target = self.directory / rel
                if rel in self._written or not os.path.lexists(target) or not target.is_file() \
                        or os.path.islink(target):
                    continue
                if not rel.startswith(self.prune) or _is_input(target, self.inputs):
                    carried.append(rel)
                    continue
                self._moved.append((target, self._keep_aside(rel)))
        manifest = {"snapcheck_version": _version(), "manifest_format": _MANIFEST_FORMAT, "kind": self.kind,
                    "files": sorted({*self._written, *carried})}
        atomic_write(self.directory / MANIFEST,
                     lambda p: Path(p).write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8"))
        for d in self._stale_dirs():
            try:
                d.rmdir()
            except OSError:
                pass

    def _stale_dirs(self):
        """Directories left empty by removing old figures (deepest first); only ones snapcheck made."""
        if not self._old:
            return []
        dirs = {(self.directory / rel).parent for rel in self._old["files"]}
        dirs.discard(self.directory)
        return sorted((d for d in dirs if d.is_dir() and not any(d.iterdir())), key=lambda d: -len(d.parts))

    def _rollback(self) -> None:
        for target, kept in reversed(self._moved):
            try:
                if os.path.lexists(target):
                    os.unlink(target)
                if kept is not None:
                    os.replace(kept, target)
            except OSError:
                pass
        for d in reversed(self._made_dirs):
            try:
                d.rmdir()
            except OSError:
                pass
        self._moved.clear()


def describe_os_error(exc: OSError) -> str:
    """One line for an OSError: ``path: reason``."""
    reason = exc.strerror or errno.errorcode.get(exc.errno or 0, "") or str(exc)
    name = exc.filename
    if name is not None:
        extra = f" -> {exc.filename2}" if getattr(exc, "filename2", None) else ""
        return f"{os.fsdecode(name)}{extra}: {reason}"
    return " ".join(str(exc).split())


# ----------------------------------------------------------------------------------------------
# checkpoint directories: a chunked audit's per-chunk records (snapcheck.scale.checkpoint)
# ----------------------------------------------------------------------------------------------
CHECKPOINTS = ".snapcheck-checkpoints"
"""The subdirectory of a report directory that holds a chunked audit's checkpoints (``--resume``)."""

PARTICLES = "particles"
"""The subdirectory of a report directory that holds the per-particle audit files (``--particles``)."""

_CHECKPOINT_MARK = ".snapcheck-checkpoints.json"
_RECORD_SUFFIX = ".sccr"


def is_checkpoint_dir(path, *, kind: str = "checkpoints") -> bool:
    """Whether ``path`` is a directory snapcheck made for ``kind`` ("checkpoints", "particles"): a real one with its mark."""
    p = os.fspath(path)
    if os.path.islink(p) or not os.path.isdir(p):
        return False
    try:
        with open(os.path.join(p, _CHECKPOINT_MARK), encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, ValueError, UnicodeDecodeError):
        return False
    return isinstance(data, dict) and data.get("snapcheck_output") == kind


def checkpoint_dir(path, *, option: str = "checkpoint_dir", kind: str = "checkpoints") -> Path:
    """Check, and create if new, the checkpoint directory ``path``; return it.

    It must be new, empty, or one snapcheck made (its mark file); its parent must exist. Records
    written there are snapcheck's own: :func:`clear_checkpoints` and :func:`remove_checkpoint_dir`
    remove those and nothing else.

    Raises
    ------
    InvalidParameterError
        One line naming ``option``, the path and what is wrong.
    """
    text = os.fspath(path)
    if not text.strip():
        raise _refuse(option, text, "empty directory name")
    parent = _existing_parent(option, text.rstrip(os.sep) or os.sep)
    _check_names(option, text, parent)
    if _system_path(text):
        raise _refuse(option, text, "is under /proc, /sys or /dev; choose a directory elsewhere")
    if os.path.islink(text):
        raise _refuse(option, text, "is a symbolic link; snapcheck writes its checkpoints into a directory it makes")
    if os.path.lexists(text):
        if not os.path.isdir(text):
            raise _refuse(option, text, "exists and is not a directory")
        if not is_checkpoint_dir(text, kind=kind) and any(not e.startswith(_TMP_PREFIX) for e in os.listdir(text)):
            what = "checkpoint directory" if kind == "checkpoints" else f"{kind} directory"
            raise _refuse(option, text, f"exists, is not empty and is not a snapcheck {what} (no "
                          f"{_CHECKPOINT_MARK}); choose a new directory")
    else:
        try:
            os.mkdir(text)
        except OSError as exc:
            raise _refuse(option, text, f"cannot be created ({exc.strerror or exc})") from None
    if not is_checkpoint_dir(text, kind=kind):
        mark = {"snapcheck_output": kind, "snapcheck_version": _version()}
        atomic_write(os.path.join(text, _CHECKPOINT_MARK),
                     lambda p: Path(p).write_text(json.dumps(mark) + "\n", encoding="utf-8"))
    _probe_directory(option, text, text)
    return Path(text)


def _records(path) -> list:
    p = os.fspath(path)
    return [os.path.join(p, e) for e in os.listdir(p)
            if e.endswith(_RECORD_SUFFIX) and os.path.isfile(os.path.join(p, e))
            and not os.path.islink(os.path.join(p, e))]


def clear_checkpoints(path) -> int:
    """Remove the chunk records of the checkpoint directory ``path`` (a fresh, non-resumed audit); how many."""
    if not is_checkpoint_dir(path):
        return 0
    n = 0
    for f in _records(path):
        try:
            os.unlink(f)
            n += 1
        except OSError:
            pass
    return n


def remove_checkpoint_dir(path) -> None:
    """Remove the checkpoint directory ``path`` after a completed audit: its records, its mark, then the directory.

    Anything else in it (not snapcheck's) is left, and then so is the directory.
    """
    if not is_checkpoint_dir(path):
        return
    clear_checkpoints(path)
    p = os.fspath(path)
    for e in os.listdir(p):
        if e.startswith(_TMP_PREFIX) and e.endswith(_RECORD_SUFFIX):  # left by a killed writer
            try:
                os.unlink(os.path.join(p, e))
            except OSError:
                pass
    try:
        os.unlink(os.path.join(p, _CHECKPOINT_MARK))
        os.rmdir(p)
    except OSError:
        pass
