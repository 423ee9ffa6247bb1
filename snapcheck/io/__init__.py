"""Reading and writing simulation snapshots.

:func:`open` detects the format from the file's contents (SWIFT, Gadget-2/3, Gadget-4, EAGLE,
GIZMO, Arepo/IllustrisTNG; single files, multi-file sets, SWIFT virtual files) and returns a
:class:`Snapshot` whose particle sets read their columns lazily, in physical units.
Writers for test and synthetic files are in :mod:`snapcheck.io.write`.
"""

from __future__ import annotations

import numbers
import os
from collections.abc import Mapping

from ..errors import InvalidParameterError
from ..sph.kernels import get_kernel
from .detect import read_metadata, resolve_files
from .run_files import RunFiles
from .snapshot import ColumnNotFoundError, ParticleSet, Snapshot

__all__ = ["open", "Snapshot", "ParticleSet", "ColumnNotFoundError", "resolve_files", "check_resolution_overrides",
           "reader_notes", "RESOLUTION_KEYS"]

RESOLUTION_KEYS = ("particle_mass", "softening", "h_min", "h_min_ratio", "eta", "kernel", "softening_mode")
"""The resolution values a caller may give instead of (or in addition to) the file's."""


def check_resolution_overrides(overrides, *, name: str = "resolution_overrides") -> dict:
    """``overrides`` as a dict after checking its shape: a mapping of known keys, a known kernel.

    The values themselves (a length, a mass...) are checked by
    :class:`~snapcheck.criteria.Resolution`, which names the parameter.

    Examples
    --------
    >>> check_resolution_overrides({"kernel": "Wendland C2"})
    {'kernel': 'Wendland C2'}
    >>> check_resolution_overrides([1, 2])
    Traceback (most recent call last):
    ...
    snapcheck.errors.InvalidParameterError: resolution_overrides = [1, 2]: must be a dict such as {'h_min': 77.5 * unyt.pc}
    >>> check_resolution_overrides({"kernel": "banana"})
    Traceback (most recent call last):
    ...
    snapcheck.errors.InvalidParameterError: kernel = 'banana': unknown kernel; known: wendland_c2, cubic_spline, quintic_spline, wendland_c4, wendland_c6
    """
    if overrides is None:
        return {}
    if not isinstance(overrides, Mapping):
        raise InvalidParameterError(name, overrides, "must be a dict such as {'h_min': 77.5 * unyt.pc}")
    unknown = [k for k in overrides if k not in RESOLUTION_KEYS]
    if unknown:
        raise InvalidParameterError(name, dict(overrides), f"unknown key {unknown[0]!r}; known: {', '.join(RESOLUTION_KEYS)}")
    for key, value in overrides.items():
        if value is None:
            continue
        if key in _QUANTITY_KEYS and not hasattr(value, "units") and not _is_number(value):
            raise InvalidParameterError(key, value, f"must be a quantity with its unit, e.g. {_QUANTITY_KEYS[key]}")
        if key in ("h_min_ratio", "eta") and not _is_number(value):
            raise InvalidParameterError(key, value, "must be a number")
    if overrides.get("kernel") is not None:
        get_kernel(overrides["kernel"])
    return dict(overrides)


def reader_notes(snap) -> tuple:
    """What the reader noted about an unusual snapshot it still reads (a scale factor > 1...).

    The readers record each such note in the metadata's sources under a key ending in
    ``_note``; ``snapcheck info``, the report and summary.json show them.
    """
    sources = getattr(getattr(snap, "metadata", None), "sources", None) or {}
    return tuple(str(v) for k, v in sources.items() if str(k).endswith("_note"))


_QUANTITY_KEYS = {"particle_mass": "1e5 * unyt.Msun", "softening": "250 * unyt.pc", "h_min": "77.5 * unyt.pc"}


def _is_number(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def open(path, *, resolution_overrides: dict | None = None, units: dict | None = None,  # noqa: A001
         parameter_file=None, config_file=None) -> Snapshot:
    """Open a snapshot of any supported format, read-only.

    Parameters
    ----------
    path : str or os.PathLike
        A snapshot file, any member of a multi-file set (``snap_010.0.hdf5``), the set's stem
        (``snap_010``), or a SWIFT virtual file.
    resolution_overrides : dict, optional
        Resolution values that replace or fill in the file's: ``particle_mass``, ``softening``,
        ``h_min`` (unyt quantities), ``h_min_ratio``, ``eta``, ``neighbours`` (N_ngb), ``kernel``,
        ``softening_mode``.
    units : dict, optional
        Code units for files that do not record them (plain Gadget-2/3, GIZMO): ``{"length":
        3.085678e21, "mass": 1.989e43, "velocity": 1e5}`` in CGS, or unyt quantities.
    parameter_file, config_file : str or os.PathLike, optional
        The run's parameter file and ``Config.sh`` (Gadget-2, GIZMO, AREPO), for what the
        snapshot does not record: GIZMO's ``MinGasHsmlFractional`` and ``BOX_PERIODIC``, Gadget-2's
        softening, ``DesNumNgb`` and units (:mod:`snapcheck.io.run_files`). The snapshot's own
        ``/Parameters`` and ``/Config`` win where both say something.

    Returns
    -------
    Snapshot
        Metadata is read now; particle data only when a column is first used.

    Raises
    ------
    MissingFileError, UnsupportedFormatError, CorruptDataError, FieldNotFoundError
        All subclasses of :class:`snapcheck.errors.SnapshotError`; the message is one line naming
        the file, the dataset or attribute and what is wrong (the rules: :mod:`snapcheck.io.checks`).
    InvalidParameterError
        ``path`` is not a path (None, a number...), ``resolution_overrides`` is not a dict of
        the keys in :data:`RESOLUTION_KEYS` (or names an unknown kernel), ``units`` not a dict.
    """
    if not isinstance(path, (str, os.PathLike)) or isinstance(path, bool):
        raise InvalidParameterError("path", path, "must be a snapshot file path (str or os.PathLike)")
    overrides = check_resolution_overrides(resolution_overrides)
    if units is not None and not isinstance(units, Mapping):
        raise InvalidParameterError("units", units, "must be a dict such as {'length': 3.085678e21} (CGS)")
    run_files = RunFiles(parameter_file, config_file) if parameter_file is not None or config_file is not None else None
    metadata = read_metadata(os.fspath(path), units=units, run_files=run_files)
    return Snapshot(metadata, overrides or None)
