"""Find a snapshot's files and the reader that understands them, from file contents only.

A snapshot is opened by any member of a multi-file set (``snap_010.3.hdf5``), by its stem
(``snap_010``, ``snap_010.hdf5`` when only the numbered members exist) or, for SWIFT, by the
virtual meta-file. Members are concatenated in order; a missing member is an error that names it.
"""

from __future__ import annotations

import os
import re

from ..errors import CorruptDataError, FieldNotFoundError, MissingFileError, UnsupportedFormatError
from . import gadget, swift
from ._hdf5 import decode, open_file
from .cells import virtual_members
from .metadata import SnapshotMetadata

__all__ = ["resolve_files", "read_metadata", "detect_code"]

_MEMBER_RE = re.compile(r"^(?P<stem>.*)\.(?P<index>\d+)\.hdf5$")


def _members(stem: str, count: int) -> list[str]:
    files = [f"{stem}.{i}.hdf5" for i in range(count)]
    for i, path in enumerate(files):
        if not os.path.exists(path):
            raise MissingFileError(path, f"member {i} of the {count}-file snapshot {os.path.basename(stem)} "
                                   "is missing (Header/NumFilesPerSnapshot = {count})".replace("{count}", str(count)))
    return files


def _num_files(path: str) -> tuple[int, bool]:
    with open_file(path) as fh:
        header = fh.get("Header")
        if header is None:
            return 1, False
        n = decode(header.attrs.get("NumFilesPerSnapshot", 1))
        virtual = decode(header.attrs.get("Virtual", 0))
        try:
            return int(n if not isinstance(n, list) else n[0]), bool(int(virtual or 0))
        except (TypeError, ValueError):
            return 1, bool(int(virtual or 0))


def resolve_files(path) -> list[str]:
    """The ordered list of files that make up the snapshot named by ``path``.

    Parameters
    ----------
    path : str or os.PathLike
        A single file, a member ``stem.N.hdf5`` of a multi-file set, the stem itself, or a
        SWIFT virtual file.

    Raises
    ------
    MissingFileError
        Nothing matches ``path``, or a member of the set is missing.
    """
    path = os.fspath(path)
    if os.path.isdir(path):  # a Gadget "snapdir_NNN/" directory: its one multi-file set
        stems = sorted({m.group("stem") for m in (_MEMBER_RE.match(os.path.join(path, f)) for f in os.listdir(path))
                        if m and m.group("index") == "0"})
        if len(stems) == 1:
            return resolve_files(stems[0] + ".0.hdf5")
        raise UnsupportedFormatError(path, "is a directory; give one snapshot file or stem "
                                     f"({len(stems)} multi-file sets found inside)")
    if os.path.isfile(path):
        match = _MEMBER_RE.match(path)
        n, virtual = _num_files(path)
        if match and n > 1 and not virtual:
            return _members(match.group("stem"), n)
        return [path]
    stem = path[:-5] if path.endswith(".hdf5") else path
    for candidate in (f"{stem}.hdf5",):
        if os.path.isfile(candidate):
            return resolve_files(candidate)
    first = f"{stem}.0.hdf5"
    if os.path.isfile(first):
        n, _ = _num_files(first)
        return _members(stem, max(n, 1))
    raise MissingFileError(path, "no such file, and no multi-file snapshot with this stem "
                           f"({os.path.basename(stem)}.0.hdf5 not found)")


def detect_code(handle) -> str | None:
    """The code that wrote an open HDF5 file ("SWIFT", "Gadget-4", "EAGLE"...), or None."""
    if swift.is_swift(handle):
        return "SWIFT"
    return gadget.detect_flavour(handle)


def _virtual_members(path: str) -> list:
    """The members of a SWIFT virtual file, each checked to exist (empty for an ordinary file)."""
    members = virtual_members(path)
    for i, full in enumerate(members):
        if not os.path.exists(full):
            raise MissingFileError(full, f"member {i} of the SWIFT virtual snapshot {os.path.basename(path)} "
                                   "is missing")
    return members


def read_metadata(path, units: dict | None = None) -> SnapshotMetadata:
    """Detect the format of ``path`` and read its metadata (no particle data).

    Raises
    ------
    UnsupportedFormatError
        Not HDF5, or HDF5 but not a snapshot of a supported code.
    CorruptDataError
        A truncated or inconsistent file.
    MissingFileError
        The file, or a member of a multi-file set, does not exist.
    FieldNotFoundError
        The header counts gas particles but ``/PartType0`` is missing.
    """
    files = resolve_files(path)
    filename = os.fspath(path)
    with open_file(files[0]) as handle:
        output_type = decode(handle["Header"].attrs.get("OutputType", b"")) if "Header" in handle else ""
        if output_type == "FOF" or ("Group" in handle and "PartType0" not in handle and "PartType1" not in handle):
            raise UnsupportedFormatError(filename, "a group catalogue (FOF/SUBFIND), not a particle snapshot; "
                                         "open the snapshot it belongs to")
        code = detect_code(handle)
        if code is None:
            groups = ", ".join(sorted(handle.keys())[:8]) or "none"
            raise UnsupportedFormatError(filename, "HDF5 file but not a simulation snapshot: no /Header with "
                                         f"NumPart_ThisFile (top-level groups: {groups})")
        if code == "SWIFT":
            # a virtual file is read through its members: the same rows, faster, and the cell
            # table's offsets are the members'
            members = _virtual_members(files[0]) if len(files) == 1 else []
            metadata = swift.read_metadata(members or files, handle, filename)
        else:
            metadata = gadget.read_metadata(files, handle, filename, units=units)
    for ptype in metadata.particle_types.values():
        for i, n in enumerate(ptype.counts):
            if n > 0 and not ptype.fields:
                raise FieldNotFoundError(files[i], "/", ptype.group,
                                         hint=f"the header counts {n} {ptype.name} particles in this file")
        if ptype.count and "coordinates" not in ptype.fields:
            raise FieldNotFoundError(files[0], f"/{ptype.group}", "Coordinates")
        if ptype.count < 0:
            raise CorruptDataError(files[0], f"negative particle count for {ptype.group}")
    return metadata
