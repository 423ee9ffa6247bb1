"""Reading and writing simulation snapshots.

:func:`open` detects the format from the file's contents (SWIFT, Gadget-2/3, Gadget-4, EAGLE,
GIZMO, Arepo/IllustrisTNG; single files, multi-file sets, SWIFT virtual files) and returns a
:class:`Snapshot` whose particle sets read their columns lazily, in physical units.
Writers for test and synthetic files are in :mod:`snapcheck.io.write`.
"""

from __future__ import annotations

import os

from ..errors import InvalidParameterError
from .detect import read_metadata, resolve_files
from .run_files import RunFiles
from .snapshot import ColumnNotFoundError, ParticleSet, Snapshot

__all__ = ["open", "Snapshot", "ParticleSet", "ColumnNotFoundError", "resolve_files"]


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
        ``path`` is not a path (None, a number...).
    """
    if not isinstance(path, (str, os.PathLike)) or isinstance(path, bool):
        raise InvalidParameterError("path", path, "must be a snapshot file path (str or os.PathLike)")
    run_files = RunFiles(parameter_file, config_file) if parameter_file is not None or config_file is not None else None
    metadata = read_metadata(os.fspath(path), units=units, run_files=run_files)
    return Snapshot(metadata, resolution_overrides)
