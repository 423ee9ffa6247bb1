"""Small HDF5 helpers shared by the readers: open read-only, decode attributes and parameters.

Particle columns are read by :class:`snapcheck.io.snapshot._Loader`, one ``read_direct`` call per
file (or contiguous cell range) straight into a float64 array that is then scaled in place.
"""

from __future__ import annotations

import os
import re
from contextlib import contextmanager

import h5py
import numpy as np

from ..errors import CorruptDataError, MissingFileError, SnapshotError, UnsupportedFormatError

__all__ = ["open_file", "decode", "read_attrs", "get_attr", "parse_parameter", "HDF5_SIGNATURE"]

HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
"""The 8 bytes an HDF5 superblock starts with (at offset 0, 512, 1024, ... of the file)."""


def _looks_like_hdf5(path: str) -> bool:
    """Whether the file has an HDF5 signature at one of the offsets HDF5 allows (0, 512, 1024...)."""
    size = os.path.getsize(path)
    with open(path, "rb") as fh:
        offset = 0
        while offset + 8 <= size:
            fh.seek(offset)
            if fh.read(8) == HDF5_SIGNATURE:
                return True
            offset = 512 if offset == 0 else offset * 2
    return False


@contextmanager
def open_file(path):
    """Open ``path`` read-only with h5py, turning low-level failures into snapcheck errors.

    Raises
    ------
    MissingFileError
        The file does not exist.
    UnsupportedFormatError
        The file is not HDF5.
    CorruptDataError
        HDF5 refuses it (truncated or damaged).
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise MissingFileError(path, "no such file")
    if os.path.isdir(path):
        raise UnsupportedFormatError(path, "is a directory, not a snapshot file")
    if not os.access(path, os.R_OK):
        raise SnapshotError(path, "cannot be read (permission denied)")
    try:
        handle = h5py.File(path, "r")
    except OSError as exc:
        if not _looks_like_hdf5(path):
            raise UnsupportedFormatError(path, "not an HDF5 file (no HDF5 signature); snapcheck reads "
                                         "HDF5 snapshots of SWIFT, Gadget-2/3/4, EAGLE, GIZMO and Arepo") from None
        raise CorruptDataError(path, f"truncated or damaged HDF5 file ({_short(exc)})") from None
    try:
        yield handle
    finally:
        handle.close()


def _short(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text if len(text) < 160 else text[:157] + "..."


def decode(value):
    """Turn an HDF5 attribute value into plain Python: str for bytes, scalars for 1-element arrays."""
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "SO":
            items = [decode(v) for v in value.ravel().tolist()]
            return items[0] if len(items) == 1 else items
        if value.size == 1:
            return value.reshape(()).item()
        return value
    if isinstance(value, np.generic):
        return value.item()
    return value


def _norm_key(key: str) -> str:
    return " ".join(str(key).split()).lower()


def read_attrs(obj) -> dict:
    """All attributes of an HDF5 group or dataset, decoded (see :func:`decode`)."""
    if obj is None:
        return {}
    return {str(k): decode(v) for k, v in obj.attrs.items()}


def get_attr(attrs: dict, *names, default=None):
    """The first of ``names`` present in ``attrs``, compared with case and runs of spaces forgiven."""
    lookup = {_norm_key(k): v for k, v in attrs.items()}
    for name in names:
        key = _norm_key(name)
        if key in lookup:
            return lookup[key]
    return default


_INT_RE = re.compile(r"^[-+]?\d+$")


def parse_parameter(value):
    """Decode a run-time parameter to int, float or str (SWIFT stores every parameter as text).

    Examples
    --------
    >>> parse_parameter(b"0.25"), parse_parameter(b"64"), parse_parameter(b" [0, 0, 0]")
    (0.25, 64, '[0, 0, 0]')
    """
    value = decode(value)
    if isinstance(value, str):
        text = value.strip()
        if _INT_RE.match(text):
            return int(text)
        try:
            return float(text)
        except ValueError:
            return text
    return value
