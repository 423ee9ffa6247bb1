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

from ..errors import CorruptDataError, FieldNotFoundError
from ..units import convert

__all__ = ["future_note", "number", "positive_number", "unit_factor", "header_counts", "check_vector_dataset", "check_boxsize", "check_column",
           "column_problem", "collapsed_positions", "column_message", "POSITIVE_COLUMNS"]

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


UNIT_FACTOR_RANGE_CGS = (1e-30, 1e60)
"""CGS factors a base unit can have: from below an electron's mass (9e-28 g) to beyond any box (1e28 cm)
or mass (1e54 g, 1e21 Msun); outside, the unit attribute is damaged (1e-300 makes every mass 0 in Msun)."""


def unit_factor(filename, where: str, value) -> float:
    """A base unit's CGS factor (``/Units U_M``): positive, finite, within :data:`UNIT_FACTOR_RANGE_CGS`.

    Examples
    --------
    >>> unit_factor("snap.hdf5", "/Units 'Unit mass in cgs (U_M)'", [1.98841e43])
    1.98841e+43
    >>> unit_factor("snap.hdf5", "/Units 'Unit mass in cgs (U_M)'", [1e-300])
    Traceback (most recent call last):
    ...
    snapcheck.errors.CorruptDataError: snap.hdf5: /Units 'Unit mass in cgs (U_M)': 1e-300 is not a unit (a CGS factor between 1e-30 and 1e+60)
    """
    out = positive_number(filename, where, value)
    lo, hi = UNIT_FACTOR_RANGE_CGS
    if not lo <= out <= hi:
        raise CorruptDataError(filename, f"{where}: {out:g} is not a unit (a CGS factor between {lo:g} and {hi:g})")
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


def future_note(where: str, a: float, z) -> str:
    """The note for a comoving output past today: scale factor a > 1, a negative redshift.

    Runs into the future exist (the fate of structures); the audit reads them as any other output,
    with physical values at this a, and says so in ``info``, the report and summary.json.

    Examples
    --------
    >>> future_note("Header/Scale-factor", 2.0, -0.5)
    'Header/Scale-factor = 2 > 1: an output past today (redshift -0.5); read as any other, physical values at this scale factor'
    """
    redshift = 1.0 / a - 1.0 if z is None else float(z)
    return (f"{where} = {a:g} > 1: an output past today (redshift {redshift:g}); read as any other, "
            "physical values at this scale factor")


BOX_RANGE_PC = (1e-10, 1e12)
"""Box sides (pc) a file can hold; outside, the box or the length unit is damaged (the largest runs are ~1e10 pc)."""


def box_in_range(filename, where: str, boxsize_kpc) -> None:
    """Refuse a box (sides in kpc, after the unit conversion) whose sides are not within :data:`BOX_RANGE_PC`."""
    with np.errstate(over="ignore", invalid="ignore"):
        side_pc = np.atleast_1d(np.asarray(convert(np.asarray(boxsize_kpc, dtype=np.float64), "kpc", "pc")))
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


def column_problem(name: str, data: np.ndarray, unit: str | None = None):
    """What is wrong with the values of column ``name``: ``(what, bad rows mask)``, or None.

    Coordinates must be finite and, with their ``unit``, within the largest box side
    (:data:`BOX_RANGE_PC`) of the origin (a damaged length unit: without the check, such positions
    make the shrinking-sphere centre and the FoF grid run without end); densities, smoothing
    lengths and masses positive and finite. ``what`` says it in words. The set-wide rule (two or
    more positions all within the smallest box side of the origin) is :func:`collapsed_positions`.
    """
    if name in POSITIVE_COLUMNS + ("coordinates",) and np.asarray(data).dtype.kind not in "fiu":
        return f"dtype {np.asarray(data).dtype}, expected numbers", None
    if name == "coordinates":
        if data.size == 0:
            return None
        lo, hi = float(np.min(data)), float(np.max(data))  # no temporary array on every read of the positions
        if not (math.isfinite(lo) and math.isfinite(hi)):
            bad = ~np.isfinite(data)
            return "NaN or infinite values", bad.any(axis=-1) if bad.ndim > 1 else bad
        if unit is not None:
            limit = float(convert(BOX_RANGE_PC[1], "pc", unit))
            if max(-lo, hi) > limit:
                bad = np.abs(data) > limit
                return (f"positions beyond {BOX_RANGE_PC[1]:.0e} pc (the length unit is damaged)",
                        bad.any(axis=-1) if bad.ndim > 1 else bad)
        return None
    if name in POSITIVE_COLUMNS:
        bad = ~(np.isfinite(data) & (data > 0))
        if bad.any():
            return "zero, negative, NaN or infinite values", bad.any(axis=-1) if bad.ndim > 1 else bad
    return None


def collapsed_positions(data: np.ndarray, unit: str | None) -> bool:
    """Two or more positions all within the smallest box side of the origin: a length unit of ~1e-300 cm."""
    if unit is None or len(data) < 2:
        return False
    reach = max(-float(np.min(data)), float(np.max(data)))
    return reach < float(convert(BOX_RANGE_PC[0], "pc", unit))



def column_message(where: str, what: str, n_bad: int, n: int, first_row: int | None) -> str:
    """The one line of a bad column: ``/PartType0/Densities holds ... for 3 of 2272 particles (first at row 17)``."""
    if first_row is None:
        return f"{where}: {what}"
    return f"{where} holds {what} for {n_bad} of {n} particles (first at row {first_row})"


def check_column(filename, where: str, name: str, data: np.ndarray, unit: str | None = None) -> None:
    """Refuse a column read whole with :func:`column_problem` or :func:`collapsed_positions` (CorruptDataError).

    Parameters
    ----------
    filename : str
        The file the values come from, for the message.
    where : str
        The dataset path (``"/PartType0/Densities"``).
    name : str
        snapcheck's column name.
    data : numpy.ndarray
        The values as read (every row of the dataset).
    unit : str, optional
        Their unit (for the coordinate ranges).
    """
    problem = column_problem(name, data, unit)
    if problem is not None:
        what, bad = problem
        if bad is None:
            raise CorruptDataError(filename, column_message(where, what, 0, len(data), None))
        rows = np.flatnonzero(bad)
        raise CorruptDataError(filename, column_message(where, what, int(rows.size), len(data), int(rows[0])))
    if name == "coordinates" and collapsed_positions(data, unit):
        raise CorruptDataError(filename, f"{where}: all {len(data)} positions within {BOX_RANGE_PC[0]:.0e} pc of "
                               "the origin (the length unit is damaged)")
