"""One family of exceptions for snapcheck.

Every error raised on purpose by snapcheck derives from :class:`SnapcheckError` and, where it
resembles one, from the matching built-in (``FieldNotFoundError`` is also a ``KeyError``), so
callers can catch either. Each class keeps what went wrong as attributes (the file, the group,
the field) and builds its message from them: what is wrong, where, and what to try.

The command line turns any ``SnapcheckError`` into one line on stderr and exit status 2.

Examples
--------
>>> err = FieldNotFoundError("snap.hdf5", "/PartType0", "Masses",
...                          hint="pass --particle-mass 1e5Msun")
>>> str(err)
'snap.hdf5: /PartType0/Masses not found; pass --particle-mass 1e5Msun'
>>> isinstance(err, KeyError)
True
"""

from __future__ import annotations

import os

__all__ = [
    "SnapcheckError",
    "InvalidParameterError",
    "UnitError",
    "SnapshotError",
    "UnsupportedFormatError",
    "FieldNotFoundError",
    "MissingFileError",
    "CorruptDataError",
    "MissingResolutionError",
    "OutputWriteError",
    "ParameterFileError",
]


class SnapcheckError(Exception):
    """Base class of every error that snapcheck raises on purpose."""


class InvalidParameterError(SnapcheckError, ValueError):
    """A parameter has a value that makes no physical sense (negative mass, unknown preset...).

    Parameters
    ----------
    name : str
        The parameter's name as the user gave it (``"softening"``, ``"--h-min"``).
    value : object
        The offending value.
    problem : str
        What is wrong with it, in plain words ("must be positive").
    """

    def __init__(self, name: str, value: object, problem: str):
        self.name = name
        self.value = value
        self.problem = problem
        super().__init__(name, value, problem)

    def __str__(self) -> str:
        return f"{self.name} = {self.value!r}: {self.problem}"


class UnitError(InvalidParameterError):
    """A quantity has the wrong physical dimension, or a bare number was given where a unit is needed."""


class SnapshotError(SnapcheckError):
    """Something is wrong with a snapshot file; the message starts with the file's path.

    Parameters
    ----------
    filename : str or os.PathLike
        The file at fault.
    problem : str
        What is wrong, and if possible what to try.
    """

    def __init__(self, filename, problem: str):
        self.filename = str(filename)
        self.problem = problem
        super().__init__(self.filename, problem)

    def __str__(self) -> str:
        return f"{self.filename}: {self.problem}"


class UnsupportedFormatError(SnapshotError, ValueError):
    """The file is not HDF5, or is HDF5 but not a snapshot of a format snapcheck reads."""


class MissingFileError(SnapshotError, FileNotFoundError):
    """A file, or a member of a multi-file snapshot, does not exist."""

    def __str__(self) -> str:  # FileNotFoundError would otherwise format errno-style
        return f"{self.filename}: {self.problem}"


class CorruptDataError(SnapshotError, ValueError):
    """A dataset exists but holds unusable values (NaN positions, a truncated dataset...)."""


class FieldNotFoundError(SnapshotError, KeyError):
    """A dataset or attribute that is needed is not in the file.

    Parameters
    ----------
    filename : str or os.PathLike
        The file that was searched.
    group : str
        The HDF5 group (``"/PartType0"``).
    field : str
        The dataset or attribute name (``"Masses"``).
    hint : str, optional
        What the user can do instead ("pass --particle-mass 1e5Msun").
    """

    def __init__(self, filename, group: str, field: str, hint: str | None = None):
        self.group = group
        self.field = field
        self.hint = hint
        where = f"{group.rstrip('/')}/{field}"
        problem = f"{where} not found" + (f"; {hint}" if hint else "")
        super().__init__(filename, problem)

    def __str__(self) -> str:  # KeyError would otherwise quote the message
        return f"{self.filename}: {self.problem}"


class MissingResolutionError(SnapcheckError, ValueError):
    """A resolution parameter (softening, h_min, particle mass) is needed but unknown.

    Parameters
    ----------
    parameter : str
        The missing parameter (``"h_min"``).
    hint : str
        How to supply it ("pass --h-min 77.5pc").
    """

    def __init__(self, parameter: str, hint: str):
        self.parameter = parameter
        self.hint = hint
        super().__init__(parameter, hint)

    def __str__(self) -> str:
        return f"{self.parameter} is not known: {self.hint}"


class OutputWriteError(SnapcheckError, OSError):
    """An output could not be written (full disk, quota, I/O error); nothing half-written is left.

    Parameters
    ----------
    path : str or os.PathLike
        The file or directory the user named (never a temporary name).
    problem : str
        What failed, in plain words ("writing figures/00_snap_stars.png: No space left on device").
    option : str, optional
        The option or argument that named ``path`` (``"-o"``, ``"--json"``), for the message.
    errno : int, optional
        The operating system's error number.

    Examples
    --------
    >>> str(OutputWriteError("out/", "writing index.html: No space left on device", option="-o", errno=28))
    "-o = 'out/': writing index.html: No space left on device"
    """

    def __init__(self, path, problem: str, *, option: str | None = None, errno: int | None = None):
        self.path = str(path)
        self.problem = problem
        self.option = option
        super().__init__(errno, os.strerror(errno) if errno else problem)  # strerror: the system's reason alone
        self.filename = self.path

    def __reduce__(self):
        return _rebuild_output_error, (self.path, self.problem, self.option, self.errno)

    def __str__(self) -> str:
        where = f"{self.option} = {self.path!r}" if self.option else self.path
        return f"{where}: {self.problem}"


def _rebuild_output_error(path, problem, option, errno):
    return OutputWriteError(path, problem, option=option, errno=errno)


class ParameterFileError(SnapcheckError, ValueError):
    """A run's parameter file (SWIFT ``.yml``, GADGET or GIZMO ``param.txt``, ``Config.sh``) cannot be used.

    Parameters
    ----------
    filename : str or os.PathLike
        The file at fault.
    problem : str
        What is wrong, and if possible what to try.
    line : int, optional
        The line (1-based) the problem is on.

    Examples
    --------
    >>> print(ParameterFileError("run.yml", "SPH:h_min_ratio = 'abc' is not a number", line=12))
    run.yml:12: SPH:h_min_ratio = 'abc' is not a number
    """

    def __init__(self, filename, problem: str, line: int | None = None):
        self.filename = str(filename)
        self.problem = problem
        self.line = line
        super().__init__(self.filename, problem, line)

    def __str__(self) -> str:
        where = self.filename if self.line is None else f"{self.filename}:{self.line}"
        return f"{where}: {self.problem}"
