"""Checks, before any work, that an output location may be written; one line naming option and path.

Every location is checked for: a parent that exists and is writable, name lengths, a directory
where a file is expected (or the reverse), /proc, /sys and /dev, a symlinked ``figures/``, the
inputs of the command, files that are not snapcheck's own (unless ``force``), and a file system
with too little room for what will be written. A report directory left half written by a killed
snapcheck is repaired first (:func:`snapcheck.outputs.transaction.repair_report_dir`).

Examples
--------
>>> import tempfile
>>> from pathlib import Path
>>> d = Path(tempfile.mkdtemp())
>>> check_file(d / "new.json", option="--json", kind="audit").name
'new.json'
>>> check_file(d, option="--json", kind="audit")
Traceback (most recent call last):
...
snapcheck.errors.InvalidParameterError: --json = '...': is a directory
>>> check_json_beside_report(d / "r", d / "r", json_option="--json")
Traceback (most recent call last):
...
snapcheck.errors.InvalidParameterError: --json = '...r': is the report directory; give a file name for the summary
"""

from __future__ import annotations

import os
import stat
import tempfile
from pathlib import Path

from ..units import format_number
from .atomic import free_bytes, writable_in_place
from .recognise import (
    CHECKPOINTS,
    MANIFEST,
    PARTICLES,
    TMP_PREFIX,
    is_checkpoint_dir,
    is_input,
    read_manifest,
    recognised,
    refuse,
    same_file,
)
from .transaction import repair_report_dir

__all__ = ["check_file", "check_free_space", "check_json_beside_report", "check_report_dir"]

_SYSTEM_ROOTS = ("/proc", "/sys", "/dev")


def _name_max(directory: str) -> int:
    try:
        return int(os.pathconf(directory, "PC_NAME_MAX"))
    except (OSError, ValueError, AttributeError):
        return 255


def check_names(option: str, path: str, parent: str) -> None:
    limit = _name_max(parent)
    for part in Path(path).parts:
        if len(os.fsencode(part)) > limit:
            raise refuse(option, path, f"name too long ({len(os.fsencode(part))} bytes, the limit is {limit})")
    if len(os.fsencode(os.path.abspath(path))) > 4000:
        raise refuse(option, path, "path too long")


def system_path(path: str) -> bool:
    """Whether ``path`` (as given, or resolved) lies under /proc, /sys or /dev."""
    for p in (os.path.abspath(path), os.path.realpath(path)):
        if any(p == root or p.startswith(root + os.sep) for root in _SYSTEM_ROOTS):
            return True
    return False


def probe_directory(option: str, target, directory: str) -> None:
    """Create and remove a temporary file in ``directory``: the real test that it can be written."""
    try:
        fd, name = tempfile.mkstemp(prefix=TMP_PREFIX, dir=directory)
    except OSError as exc:
        raise refuse(option, target, f"cannot write in {directory} ({exc.strerror or exc})") from None
    os.close(fd)
    try:
        os.unlink(name)
    except OSError:
        pass


def existing_parent(option: str, path: str) -> str:
    parent = os.path.dirname(os.path.abspath(path)) or os.sep
    if not os.path.exists(parent):
        raise refuse(option, path, f"directory {parent} does not exist")
    if not os.path.isdir(parent):
        raise refuse(option, path, f"{parent} is not a directory")
    return parent


def check_directory_path(option: str, text: str) -> str:
    """The checks every output directory passes first; returns its nearest existing parent.

    Refused: an empty name, a missing or unwritable parent, a name the file system cannot hold,
    and anything under /proc, /sys or /dev.
    """
    if not text.strip():
        raise refuse(option, text, "empty directory name")
    parent = existing_parent(option, text.rstrip(os.sep) or os.sep)
    check_names(option, text, parent)
    if system_path(text):
        raise refuse(option, text, "is under /proc, /sys or /dev; choose a directory elsewhere")
    return parent


def check_free_space(path, needed_bytes: float, *, option: str, what: str = "the output") -> None:
    """Refuse ``path`` when its file system has less room than ``needed_bytes`` (a lower bound of the output).

    Unknown free space (no ``statvfs``) passes: the write itself then reports a full disk.

    Raises
    ------
    InvalidParameterError
        ``<option> = '<path>': not enough space in <dir>: <what> needs at least N, M are free``.
    """
    text = os.fspath(path)
    directory = text if os.path.isdir(text) else os.path.dirname(os.path.abspath(text))
    free = free_bytes(directory)
    if free is not None and free < needed_bytes:
        raise refuse(option, text, f"not enough space in {directory}: {what} needs at least "
                     f"{_bytes(needed_bytes)}, {_bytes(free)} free")


def _bytes(n: float) -> str:
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= size:
            return format_number(n / size, 3, unit)
    return f"{int(n)} B"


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
        output of this kind (a figure by the mark of :func:`snapcheck.outputs.figure_metadata`).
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
        raise refuse(option, text, "empty file name")
    if text.endswith(os.sep) or os.path.basename(text) in ("", ".", ".."):
        raise refuse(option, text, "is a directory name, a file name is needed")
    parent = existing_parent(option, text)
    check_names(option, text, parent)
    clash = is_input(text, inputs)
    if clash is not None:
        raise refuse(option, text, f"is an input of this command ({clash}); choose another file")
    if system_path(text) and not (os.path.exists(text) and writable_in_place(text)):
        raise refuse(option, text, "is under /proc, /sys or /dev; choose a file elsewhere")
    if os.path.lexists(text):
        try:
            st = os.stat(text)
        except OSError as exc:  # a dangling symlink
            raise refuse(option, text, f"cannot be read ({exc.strerror or exc})") from None
        if stat.S_ISDIR(st.st_mode):
            raise refuse(option, text, "is a directory")
        if writable_in_place(text):  # /dev/null, a named pipe: written as it is, never replaced
            return Path(text)
        if not stat.S_ISREG(st.st_mode):
            raise refuse(option, text, "exists and is not a regular file")
        if not force and not recognised(kind, text):
            what = {"audit": "an audit summary", "info": "an info JSON", "criteria": "a criteria JSON",
                    "snapshot": "a snapshot", "figure": "a figure"}[kind]
            mine = f"exists and is not {what} written by snapcheck"
            raise refuse(option, text, f"{mine}; choose another file or pass --force to replace it")
    probe_directory(option, text, parent)
    return Path(text)


def check_json_beside_report(json_target, directory, *, json_option: str = "--json") -> None:
    """Refuse a summary file that is the report directory itself or one of the report's other files.

    ``--json DIR/summary.json`` is allowed (the same text as the report's own summary.json).
    """
    if json_target is None or directory is None or os.fspath(json_target) == "-":
        return
    target, out = os.path.abspath(os.fspath(json_target)), os.path.abspath(os.fspath(directory))
    if target == out or same_file(target, out):
        raise refuse(json_option, os.fspath(json_target), "is the report directory; give a file name for the summary")
    if os.path.dirname(target) == out and os.path.basename(target) != "summary.json" and \
            (os.path.basename(target) == MANIFEST or os.path.basename(target).endswith((".html", ".csv"))):
        raise refuse(json_option, os.fspath(json_target), "is a file the report writes; give another file name")


def check_report_dir(directory, *, option: str = "-o", force: bool = False, inputs=(),
                     files=("index.html", "summary.json", "clumps.csv", "zones.csv", "snapshots.csv"),
                     subdirs=("figures",)) -> Path:
    """Check that the report directory ``directory`` may be written, before any work; return it.

    The directory must be new, empty, or a snapcheck report (it holds :data:`MANIFEST`); in a
    report, a fixed file name snapcheck writes (``files``) that exists but is not in the manifest
    is someone else's and is refused. ``force`` lifts both rules, but never lets snapcheck replace
    an input, a directory by a file, or write through a symlinked subdirectory (``subdirs``). What
    a killed snapcheck left half done in the directory is repaired first.

    Raises
    ------
    InvalidParameterError
        One line naming the option, the path and what is wrong.
    """
    text = os.fspath(directory)
    parent = check_directory_path(option, text)
    if not os.path.lexists(text):
        probe_directory(option, text, parent)
        return Path(text)
    if not os.path.isdir(text):
        raise refuse(option, text, "exists and is not a directory")
    if os.access(text, os.W_OK):
        repair_report_dir(text, option=option)
    manifest = read_manifest(text)
    entries = [e for e in os.listdir(text) if not e.startswith(TMP_PREFIX)
               and not (e == CHECKPOINTS and is_checkpoint_dir(os.path.join(text, e)))
               and not (e == PARTICLES and is_checkpoint_dir(os.path.join(text, e), kind="particles"))]
    if entries and manifest is None and not force:
        raise refuse(option, text, f"exists, is not empty and is not a snapcheck report (no {MANIFEST}); "
                     "choose a new directory or pass --force to write into it (nothing of yours is deleted)")
    owned = set(manifest["files"]) if manifest else set()
    for name in subdirs:
        sub = os.path.join(text, name)
        if os.path.islink(sub):
            raise refuse(option, text, f"{name}/ is a symbolic link; snapcheck writes {name}/ itself, "
                         "remove the link or choose a new directory")
        if os.path.lexists(sub) and not os.path.isdir(sub):
            raise refuse(option, text, f"{name} exists and is not a directory")
    for name in files:
        target = os.path.join(text, name)
        clash = is_input(target, inputs)
        if clash is not None:
            raise refuse(option, text, f"{name} would replace an input of this command ({clash})")
        if not os.path.lexists(target):
            continue
        if os.path.islink(target) or not os.path.isfile(target):
            raise refuse(option, text, f"{name} exists and is not a regular file; snapcheck will not replace it")
        if name not in owned and not force:
            raise refuse(option, text, f"{name} exists and was not written by snapcheck; "
                         "choose a new directory or pass --force to replace it")
    for name in owned:  # files snapcheck wrote before and will replace or remove
        clash = is_input(os.path.join(text, name), inputs)
        if clash is not None:
            raise refuse(option, text, f"{name} would be replaced, and is an input of this command ({clash})")
    probe_directory(option, text, text)
    return Path(text)
