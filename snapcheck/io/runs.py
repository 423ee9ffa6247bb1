"""A run's outputs: the snapshots of a run directory, and what identifies the run an output belongs to.

:func:`run_outputs` lists the outputs of a directory as ``snapcheck audit RUN_DIR/`` audits them:
the snapshot files and multi-file sets in it and in its subdirectories one level down (SWIFT's
``snap_NNNN/`` of distributed snapshots or ``Snapshots:subdir``, GADGET's ``snapdir_NNN/``), one
entry per output (a SWIFT virtual file in place of its members), never the halo catalogues or
SOAP membership files beside them (:func:`snapcheck.io.haloes.is_catalogue`). A directory that is
itself one multi-file set (``snapdir_003/``) is one output, as :func:`snapcheck.open` reads it.

:func:`run_identity` reads what names the run in an output's own header (SWIFT ``Header/RunName``
and ``Code/Git Revision``; GADGET-4 ``Header/Git_commit``); the series grouping of
:mod:`snapcheck.stages.series` adds the run-time parameters that define the run.
"""

from __future__ import annotations

import os
import re

from ..errors import SnapcheckError, UnsupportedFormatError
from ._hdf5 import decode, open_file, read_attrs
from .detect import read_metadata
from .haloes import is_catalogue

__all__ = ["run_outputs", "is_run_directory", "run_identity"]

_MEMBER = re.compile(r"^(?P<stem>.*)\.(?P<index>\d+)\.hdf5$")


def _candidates(directory: str) -> list[str]:
    """One path per snapshot-like entry of ``directory``: a single file, a virtual file, or member 0 of a set."""
    names = sorted(f for f in os.listdir(directory) if f.endswith(".hdf5") and os.path.isfile(os.path.join(directory, f)))
    stems = {m.group("stem") for m in map(_MEMBER.match, names) if m}
    out, taken = [], set()
    for stem in sorted(stems):
        if f"{stem}.hdf5" in names:  # a SWIFT virtual file names the set
            out.append(f"{stem}.hdf5")
        elif f"{stem}.0.hdf5" in names:
            out.append(f"{stem}.0.hdf5")
        taken.update(n for n in names if (m := _MEMBER.match(n)) and m.group("stem") == stem)
        taken.add(f"{stem}.hdf5")
    out += [n for n in names if n not in taken]
    return [os.path.join(directory, n) for n in sorted(out)]


def _snapshots_in(directory: str, skipped: list) -> list[str]:
    found = []
    for path in _candidates(directory):
        if is_catalogue(path):
            continue
        try:
            read_metadata(path)
        except SnapcheckError as err:
            skipped.append(f"{path}: {err}")
            continue
        found.append(path)
    return found


def is_run_directory(path) -> bool:
    """Whether ``path`` is a directory of several outputs (not a single multi-file set such as ``snapdir_003/``).

    Examples
    --------
    >>> is_run_directory("no/such/directory"), is_run_directory(__file__)
    (False, False)
    """
    path = os.fspath(path)
    if not os.path.isdir(path):
        return False
    outputs, _ = run_outputs(path)
    return outputs != [path]


def run_outputs(directory) -> tuple[list[str], list[str]]:
    """(the outputs of a run directory, the entries skipped with why), sorted by path.

    Raises
    ------
    UnsupportedFormatError
        No snapshot in the directory or its subdirectories.
    """
    directory = os.fspath(directory)
    skipped: list[str] = []
    here = _snapshots_in(directory, skipped)
    below = []
    for sub in sorted(os.listdir(directory)):
        full = os.path.join(directory, sub)
        if os.path.isdir(full):
            below += _snapshots_in(full, skipped)
    files_here = [f for f in os.listdir(directory) if f.endswith(".hdf5")]
    if not below and len(here) == 1 and _MEMBER.match(os.path.basename(here[0])) and \
            all(_MEMBER.match(f) for f in files_here):
        return [directory], skipped  # the directory is one multi-file set (GADGET's snapdir_NNN/)
    outputs = here + below
    if not outputs:
        why = f"; skipped: {'; '.join(skipped[:3])}" if skipped else ""
        raise UnsupportedFormatError(directory, f"a directory with no snapshot in it or in its subdirectories{why}")
    return outputs, skipped


def run_identity(metadata) -> dict:
    """What names the run in an output's first file: SWIFT ``Header/RunName``, ``Code/Git Revision``; GADGET-4 ``Header/Git_commit``."""
    out = {}
    try:
        with open_file(metadata.files[0]) as fh:
            header, code = read_attrs(fh.get("Header")), read_attrs(fh.get("Code"))
    except SnapcheckError:
        return out
    for key, value in (("RunName", header.get("RunName")), ("Git Revision", code.get("Git Revision")),
                       ("Git_commit", header.get("Git_commit"))):
        if value is not None:
            out[key] = str(decode(value))
    return out
