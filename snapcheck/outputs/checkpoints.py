"""Checkpoint directories: a chunked audit's per-chunk records (:mod:`snapcheck.scale.checkpoint`).

A checkpoint (or per-particle files) directory is snapcheck's own when it holds the mark
:data:`~snapcheck.outputs.recognise.CHECKPOINT_MARK`; only its records are ever removed.

Examples
--------
>>> import tempfile
>>> from pathlib import Path
>>> d = checkpoint_dir(Path(tempfile.mkdtemp()) / ".snapcheck-checkpoints")
>>> is_checkpoint_dir(d), clear_checkpoints(d)
(True, 0)
>>> remove_checkpoint_dir(d); d.exists()
False
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from .. import __version__
from .atomic import atomic_write
from .locations import check_directory_path, probe_directory
from .recognise import CHECKPOINT_MARK, TMP_PREFIX, is_checkpoint_dir, refuse

__all__ = ["checkpoint_dir", "clear_checkpoints", "remove_checkpoint_dir"]

RECORD_SUFFIX = ".sccr"
"""The file suffix of a chunk record."""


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
    check_directory_path(option, text)
    if os.path.islink(text):
        raise refuse(option, text, "is a symbolic link; snapcheck writes its checkpoints into a directory it makes")
    if os.path.lexists(text):
        if not os.path.isdir(text):
            raise refuse(option, text, "exists and is not a directory")
        if not is_checkpoint_dir(text, kind=kind) and any(not e.startswith(TMP_PREFIX) for e in os.listdir(text)):
            what = "checkpoint directory" if kind == "checkpoints" else f"{kind} directory"
            raise refuse(option, text, f"exists, is not empty and is not a snapcheck {what} (no "
                         f"{CHECKPOINT_MARK}); choose a new directory")
    else:
        try:
            os.mkdir(text)
        except OSError as exc:
            raise refuse(option, text, f"cannot be created ({exc.strerror or exc})") from None
    if not is_checkpoint_dir(text, kind=kind):
        mark = {"snapcheck_output": kind, "snapcheck_version": __version__}
        atomic_write(os.path.join(text, CHECKPOINT_MARK),
                     lambda p: Path(p).write_text(json.dumps(mark) + "\n", encoding="utf-8"), option=option)
    probe_directory(option, text, text)
    return Path(text)


def _records(path) -> list:
    p = os.fspath(path)
    return [os.path.join(p, e) for e in os.listdir(p)
            if e.endswith(RECORD_SUFFIX) and os.path.isfile(os.path.join(p, e))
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
        if e.startswith(TMP_PREFIX) and e.endswith(RECORD_SUFFIX):  # left by a killed writer
            try:
                os.unlink(os.path.join(p, e))
            except OSError:
                pass
    try:
        os.unlink(os.path.join(p, CHECKPOINT_MARK))
        os.rmdir(p)
    except OSError:
        pass
