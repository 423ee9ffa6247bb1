"""Metadata validation shared by every reader: one rule set, one-line errors naming file and field.

Every reader calls these while it builds a :class:`~snapcheck.io.metadata.SnapshotMetadata`, so
``snapcheck info``, ``snapcheck audit`` and the Python API refuse the same inputs with the same
message. Each failure raises a :class:`~snapcheck.errors.SnapshotError` subclass whose ``str()`` is
one line: ``<file>: <dataset or attribute>: <what is wrong>``, e.g.
``snap.hdf5: /PartType0/Coordinates: shape (100, 2), expected (N, 3)``.

Particle data are never read here; shapes and dtypes come from the datasets' metadata. Values that
are only known once a column is read (densities, smoothing lengths, masses) are checked by
:func:`check_column` when the column is read.
"""

from __future__ import annotations

import math

import numpy as np
import unyt

from ..errors import CorruptDataError, FieldNotFoundError

__all__ = ["number", "positive_number", "header_counts", "check_vector_dataset", "check_boxsize", "check_column",
           "POSITIVE_COLUMNS"]

POSITIVE_COLUMNS = ("densities", "smoothing_lengths", "kernel_support", "masses")
"""Columns that must be positive and finite wherever snapcheck uses them (checked on read)."""


def _short(value) -> str:
    text = " ".join(repr(value).split())
    return text if len(text) <= 60 else text[:57] + "..."


def number(filename, where: str, value, *, integer: bool = False, finite: bool = True):
    """``value`` as a float (or int), or a one-line CorruptDataError naming ``where``.

    Parameters
    ----------
    filename : str
        The file the value comes from.
    where : str
        The attribute, e.g. ``"/Header/Time"`` or ``"/Parameters SPH:h_min_ratio"``.
    value : object
        A decoded HDF5 attribute (number, 1-element array, str...).
    integer : bool
        Require an integer (particle counts).
    finite : bool
        Reject NaN and infinity.

    Examples
    --------
    >>> number("snap.hdf5", "/Header/Time", [0.5])
    0.5
    >>> number("snap.hdf5", "/Header/Time", "soon")
    Traceback (most recent call last):
    ...
    snapcheck.errors.CorruptDataError: snap.hdf5: /Header/Time: 'soon' is not a number
    """
    try:
        arr = np.asarray(value)
        if arr.dtype.kind not in "biuf" or arr.size != 1:
            raise TypeError
        out = arr.reshape(()).item()
    except (TypeError, ValueError):
        raise CorruptDataError(filename, f"{where}: {_short(value)} is not a number") from None
    if integer:
        if isinstance(out, float) and not out.is_integer():
            raise CorruptDataError(filename, f"{where}: {_short(value)} is not an integer")
        return int(out)
    out = float(out)
    if finite and not math.isfinite(out):
        raise CorruptDataError(filename, f"{where}: {out!r} is not finite")
    return out


def positive_number(filename, where: str, value) -> float:
    """A finite float > 0, else a one-line CorruptDataError (unit factors, box sizes)."""
    out = number(filename, where, value)
    if not out > 0:
        raise CorruptDataError(filename, f"{where}: {out!r}, must be positive")
    return out


def unit_exponent(filename, where: str, value) -> float:
    """A unit exponent of a dataset (``U_L exponent``...): a small multiple of 1/6, else a CorruptDataError.

    SWIFT writes integers and halves (h^-1, a^0.5); sixths cover every physical combination. A
    value like 1e-300 or 1e300 is damage, and would turn a length into a dimensionless number.
    """
    out = number(filename, where, value)
    if not (abs(out) <= 12 and abs(6 * out - round(6 * out)) <= 1e-6):
        raise CorruptDataError(filename, f"{where}: {out!r} is not a unit exponent (a small multiple of 1/6)")
    return out


BOX_RANGE_PC = (1e-10, 1e12)
"""Box sides (pc) a file can hold; outside, the box or the length unit is damaged (the largest runs are ~1e10 pc)."""


def box_in_range(filename, where: str, boxsize_kpc) -> None:
    """Refuse a box (unyt, after the unit conversion) whose sides are not within :data:`BOX_RANGE_PC`."""
    with np.errstate(over="ignore", invalid="ignore"):
        side_pc = np.atleast_1d(np.asarray(boxsize_kpc.to_value("pc"), dtype=np.float64))
    if not np.all((side_pc >= BOX_RANGE_PC[0]) & (side_pc <= BOX_RANGE_PC[1])):
        raise CorruptDataError(filename, f"{where}: sides {side_pc.tolist()} pc after the unit conversion, outside "
                               f"{BOX_RANGE_PC[0]:.0e} - {BOX_RANGE_PC[1]:.0e} pc")


def counts(filename, where: str, value) -> np.ndarray:
    """A 1-D int64 array of particle counts (``NumPart_ThisFile``), all >= 0."""
    arr = np.atleast_1d(np.asarray(value))
    if arr.ndim != 1 or arr.dtype.kind not in "biuf":
        raise CorruptDataError(filename, f"{where}: {_short(value)} is not a list of particle counts")
    if arr.dtype.kind == "f" and not np.all(np.isfinite(arr) & (arr == np.round(arr))):
        raise CorruptDataError(filename, f"{where}: {_short(value)} is not a list of integers")
    out = arr.astype(np.int64)
    if np.any(out < 0):
        raise CorruptDataError(filename, f"{where}: negative particle count {_short(value)}")
    return out


def header_counts(filename, attrs: dict, ntypes: int | None = None) -> np.ndarray:
    """One file's particle counts per type from its decoded ``/Header`` attributes, validated.

    ``NumPart_ThisFile`` (else ``NumPart_Total``) gives the counts; ``NumPart_Total`` and
    ``NumPart_Total_HighWord`` are checked too where present; with ``ntypes`` (SWIFT's
    ``NumPartTypes``) the counts must have one entry per type.
    """
    key = "NumPart_ThisFile" if "NumPart_ThisFile" in attrs else "NumPart_Total"
    if key not in attrs:
        raise FieldNotFoundError(filename, "/Header", "NumPart_ThisFile")
    out = counts(filename, f"/Header/{key}", attrs[key])
    for other in ("NumPart_Total", "NumPart_Total_HighWord"):
        if other != key and other in attrs:
            counts(filename, f"/Header/{other}", attrs[other])
    if ntypes is not None and len(out) != ntypes:
        raise CorruptDataError(filename, f"/Header/{key}: {len(out)} entries, expected {ntypes} (NumPartTypes)")
    return out


def check_vector_dataset(filename, dataset, count: int | None = None) -> None:
    """A coordinate-like dataset has shape (N, 3) and a float dtype (from its metadata only)."""
    name = dataset.name
    if dataset.ndim != 2 or dataset.shape[1] != 3:
        raise CorruptDataError(filename, f"{name}: shape {tuple(dataset.shape)}, expected (N, 3)")
    if dataset.dtype.kind != "f":
        raise CorruptDataError(filename, f"{name}: dtype {dataset.dtype}, expected a float type")
    if count is not None and dataset.shape[0] != count:
        raise CorruptDataError(filename, f"{name}: {dataset.shape[0]} rows but the header counts {count} particles")


def check_boxsize(filename, where: str, value) -> np.ndarray:
    """A box side (scalar or 3 values), each finite and > 0, as a float64 array of shape (3,)."""
    arr = np.asarray(value)
    if arr.dtype.kind not in "biuf" or arr.size not in (1, 3):
        raise CorruptDataError(filename, f"{where}: {_short(value)}, expected one or three numbers")
    arr = np.broadcast_to(arr.astype(np.float64).ravel(), (3,)).copy()
    if not np.all(np.isfinite(arr) & (arr > 0)):
        raise CorruptDataError(filename, f"{where}: {_short(value)}, must be positive and finite")
    return arr


def check_column(filename, where: str, name: str, data: np.ndarray, unit: str | None = None) -> None:
    """Coordinates finite (and within :data:`BOX_RANGE_PC` of the origin); densities, smoothing lengths and masses positive and finite.

    Parameters
    ----------
    filename : str
        The snapshot, for the message.
    where : str
        The dataset path (``"/PartType0/Densities"``).
    name : str
        snapcheck's column name.
    data : numpy.ndarray
        The values as read.
    unit : str, optional
        Their unit; with it, coordinates farther than the largest box side from the origin are
        refused (a damaged length unit: without the check, such positions make the shrinking-sphere
        centre and the FoF grid run without end), and so are two or more positions all within the
        smallest box side of the origin (a length unit of 1e-300 cm collapses the set to a point).
    """
    if name in POSITIVE_COLUMNS + ("coordinates",) and np.asarray(data).dtype.kind not in "fiu":
        raise CorruptDataError(filename, f"{where}: dtype {np.asarray(data).dtype}, expected numbers")
    if name == "coordinates":
        bad = ~np.isfinite(data)
        what = "NaN or infinite values"
        if unit is not None and data.size and not bad.any():
            # the largest |x| from min and max: no temporary array on every read of the positions
            reach = max(-float(data.min()), float(data.max()))
            limit = float(unyt.unyt_quantity(BOX_RANGE_PC[1], "pc").to_value(unit))
            if reach > limit:
                bad = np.abs(data) > limit
                what = f"positions beyond {BOX_RANGE_PC[1]:.0e} pc (the length unit is damaged)"
            elif len(data) > 1 and reach < float(unyt.unyt_quantity(BOX_RANGE_PC[0], "pc").to_value(unit)):
                raise CorruptDataError(filename, f"{where}: all {len(data)} positions within "
                                       f"{BOX_RANGE_PC[0]:.0e} pc of the origin (the length unit is damaged)")
    elif name in POSITIVE_COLUMNS:
        bad = ~(np.isfinite(data) & (data > 0))
        what = "zero, negative, NaN or infinite values"
    else:
        return
    if bad.any():
        n_bad = int(bad.any(axis=-1).sum()) if data.ndim > 1 else int(bad.sum())
        raise CorruptDataError(filename, f"{where} holds {what} for {n_bad} of {len(data)} particles")
