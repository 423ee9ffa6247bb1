"""What is snapcheck's own: the inputs of a command, and the outputs snapcheck recognises as its own.

An output file is replaced without ``--force`` only if it is a snapcheck output of the same kind
(a summary JSON by its keys, a snapshot of :mod:`snapcheck.io.write` by a header attribute, a
figure by the mark of :func:`figure_metadata`); a report directory is snapcheck's if it holds
the manifest :data:`MANIFEST`. The inputs of a command (every member of a multi-file set, and
the files a SWIFT virtual file points to) are never replaced.

Examples
--------
>>> import json, tempfile
>>> from pathlib import Path
>>> d = Path(tempfile.mkdtemp())
>>> _ = (d / "c.json").write_text(json.dumps({"snapcheck_output": "criteria", "snapcheck_version": "0.1.0"}))
>>> json_kind(d / "c.json"), json_kind(d / "missing.json")
('criteria', None)
>>> same_file(d / "c.json", d / "." / "c.json")
True
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from .. import __version__
from ..errors import InvalidParameterError, SnapcheckError
from ..io.cells import virtual_members
from ..io.detect import resolve_files
from ..io.write import is_snapcheck_snapshot

__all__ = ["CHECKPOINTS", "MANIFEST", "PARTICLES", "FIGURE_MARK", "figure_metadata", "input_files",
           "is_checkpoint_dir", "is_snapcheck_figure", "json_kind", "read_manifest", "same_file"]

MANIFEST = ".snapcheck-report.json"
"""Name of the manifest snapcheck writes into every report directory it writes."""

TMP_PREFIX = ".snapcheck-tmp-"
"""Prefix of every temporary file and staging directory snapcheck makes beside its outputs."""

MAX_JSON_BYTES = 256 * 2**20
"""JSON files larger than this are never parsed to recognise them (not ours)."""

CHECKPOINTS = ".snapcheck-checkpoints"
"""The subdirectory of a report directory that holds a chunked audit's checkpoints (``--resume``)."""

PARTICLES = "particles"
"""The subdirectory of a report directory that holds the per-particle audit files (``--particles``)."""

CHECKPOINT_MARK = ".snapcheck-checkpoints.json"
"""The mark file snapcheck writes into each checkpoint or particles directory it makes."""

FIGURE_MARK = "snapcheck criteria --plot"
"""Text that ``criteria --plot`` puts in a figure's metadata (PNG Software, PDF/SVG Creator)."""


def refuse(option: str, path, problem: str) -> InvalidParameterError:
    """The one-line refusal ``<option> = '<path>': <problem>``."""
    return InvalidParameterError(option, str(path), problem)


def input_files(items) -> list[str]:
    """Every file behind ``items`` (paths or opened snapshots), each once.

    Every member of a multi-file set (also when ``items`` names one member or the stem), and the
    files that a SWIFT virtual file's datasets point to.
    """
    files = []
    for item in items or ():
        if isinstance(item, (str, os.PathLike)):
            names = [os.fspath(item), *_members(os.fspath(item))]
        else:  # the path given (a virtual file), then the files read (its members)
            names = [os.fspath(n) for n in (getattr(item, "filename", None), *(getattr(item, "files", None) or ())) if n]
        for name in names:
            files.append(name)
            files.extend(_virtual_sources(name))
    return list(dict.fromkeys(files))


def _members(path: str) -> list[str]:
    try:
        return resolve_files(path)
    except (SnapcheckError, OSError, ValueError):  # not a snapshot (any more): the path alone
        return []


def _virtual_sources(path: str) -> list[str]:
    """The member files of a SWIFT virtual file (none if it is not one, or not HDF5)."""
    try:
        return virtual_members(path)
    except (OSError, KeyError, ValueError, TypeError, RuntimeError):
        return []


def same_file(a, b) -> bool:
    """Whether paths ``a`` and ``b`` are one file (same real path, or a hard link to it)."""
    try:
        a, b = os.fspath(a), os.fspath(b)
        if os.path.realpath(a) == os.path.realpath(b):
            return True
        return os.path.exists(a) and os.path.exists(b) and os.path.samefile(a, b)
    except (OSError, ValueError, TypeError):
        return False


def is_input(path, inputs) -> str | None:
    """The member of ``inputs`` that ``path`` is (by :func:`same_file`), or None."""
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
        if os.path.getsize(path) > MAX_JSON_BYTES:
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


def figure_metadata(fmt: str) -> dict:
    """The ``savefig(metadata=...)`` that marks a figure as written by snapcheck (empty if unsupported)."""
    key = {"png": "Software", "pdf": "Creator", "svg": "Creator", "ps": "Creator", "eps": "Creator"}.get(fmt.lower())
    return {key: f"{FIGURE_MARK} {__version__}"} if key else {}


def is_snapcheck_figure(path) -> bool:
    """Whether the figure at ``path`` carries the snapcheck mark of :func:`figure_metadata`."""
    try:
        if os.path.getsize(path) > 64 * 2**20:
            return False
        with open(path, "rb") as fh:
            return FIGURE_MARK.encode() in fh.read()
    except OSError:
        return False


def recognised(kind: str, path) -> bool:
    """Whether ``path`` is a snapcheck output of ``kind`` (``"snapshot"``, ``"figure"`` or a JSON kind)."""
    if kind == "snapshot":
        return is_snapcheck_snapshot(path)
    if kind == "figure":
        return is_snapcheck_figure(path)
    return json_kind(path) == kind


def is_checkpoint_dir(path, *, kind: str = "checkpoints") -> bool:
    """Whether ``path`` is a directory snapcheck made for ``kind`` ("checkpoints", "particles"): a real one with its mark."""
    p = os.fspath(path)
    if os.path.islink(p) or not os.path.isdir(p):
        return False
    try:
        with open(os.path.join(p, CHECKPOINT_MARK), encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, ValueError, UnicodeDecodeError):
        return False
    return isinstance(data, dict) and data.get("snapcheck_output") == kind


def read_manifest(directory) -> dict | None:
    """The manifest of the report directory ``directory``, or None if it is not a snapcheck report."""
    path = os.path.join(os.fspath(directory), MANIFEST)
    try:
        if not os.path.isfile(path) or os.path.islink(path) or os.path.getsize(path) > MAX_JSON_BYTES:
            return None
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, ValueError, UnicodeDecodeError, RecursionError):
        return None
    if not isinstance(data, dict) or "snapcheck_version" not in data or not isinstance(data.get("files"), list):
        return None
    files = [f for f in data["files"] if isinstance(f, str) and safe_relative(f)]
    return {**data, "files": files}


def safe_relative(name: str) -> bool:
    """A relative name inside a report directory: no absolute path, no ``..``, not the manifest."""
    p = Path(name)
    return (not p.is_absolute() and ".." not in p.parts and name not in ("", ".") and p.name != MANIFEST
            and not name.startswith(TMP_PREFIX))


def through_symlink(directory, rel: str) -> str | None:
    """The first component of ``directory/rel`` below ``directory`` that is a symbolic link, or None.

    A report's own files are never reached through a link: a manifest that lists
    ``figures/sub/x.png`` while ``figures/sub`` links elsewhere must not make snapcheck replace
    or delete a file outside the directory.
    """
    path = Path(directory)
    for part in Path(rel).parts:
        path = path / part
        if os.path.islink(path):
            return str(path.relative_to(directory))
    return None
