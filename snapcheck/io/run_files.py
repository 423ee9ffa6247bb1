r"""A run's own text files, when the user gives them: the parameter file and the build options.

Gadget-2, GIZMO and AREPO read a plain-text parameter file of ``Tag value`` lines, where a line
whose first word starts with ``%`` is a comment (Gadget-2 ``begrun.c``, ``read_parameter_file``;
GIZMO ``begrun.c``; AREPO ``src/io/parameters.c``). Their compile options are listed in
``Config.sh``: one option per line, ``NAME`` or ``NAME=value``, with ``#`` starting a comment.
GIZMO and Gadget-2 write neither into their snapshots, so what only these files say (GIZMO's
``MinGasHsmlFractional``, Gadget-2's ``DesNumNgb`` and softening, ``BOX_PERIODIC``) is known
only when the user passes them (``snapcheck.open(..., parameter_file=..., config_file=...)``,
``--params`` and ``--config`` on the command line). Values are parsed as in the snapshot's own
``/Parameters`` group (:func:`snapcheck.io._hdf5.parse_parameter`).

Examples
--------
>>> import tempfile, pathlib
>>> with tempfile.TemporaryDirectory() as d:
...     path = pathlib.Path(d, "run.param")
...     _ = path.write_text("% a comment\nDesNumNgb   32\nSofteningGas 0.02  % inline\nOutputDir out/\n")
...     read_parameter_file(path)
{'DesNumNgb': 32, 'SofteningGas': 0.02, 'OutputDir': 'out/'}
"""

from __future__ import annotations

import os

from ..errors import MissingFileError, UnsupportedFormatError
from ._hdf5 import parse_parameter

__all__ = ["read_parameter_file", "read_config_file", "RunFiles"]

_MAX_BYTES = 16 * 1024**2  # a parameter file is a few kB; anything this large is not one


def _lines(path, what: str) -> list[str]:
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise MissingFileError(path, f"no such {what}")
    if os.path.getsize(path) > _MAX_BYTES:
        raise UnsupportedFormatError(path, f"larger than {_MAX_BYTES // 1024**2} MB: not a {what}")
    with open(path, "rb") as fh:
        data = fh.read()
    if b"\x00" in data:
        raise UnsupportedFormatError(path, f"a binary file, not a {what} (text)")
    return data.decode("utf-8", "replace").splitlines()


def read_parameter_file(path) -> dict:
    """The ``Tag value`` pairs of a Gadget-2 / GIZMO / AREPO parameter file.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    dict
        Tag -> int, float or str, in file order; a tag given twice keeps its last value, as the
        codes do not allow it anyway.

    Raises
    ------
    MissingFileError
        The file does not exist.
    UnsupportedFormatError
        A binary file, or one with no ``Tag value`` line at all.
    """
    out = {}
    for line in _lines(path, "parameter file"):
        words = line.split()
        if len(words) < 2 or words[0].startswith(("%", "#")):
            continue
        value = words[1]
        if value.startswith("%"):
            continue
        out[words[0]] = parse_parameter(value)
    if not out:
        raise UnsupportedFormatError(os.fspath(path), "no 'Tag value' line: not a Gadget/GIZMO/AREPO parameter file")
    return out


def read_config_file(path) -> dict:
    r"""The compile options of a ``Config.sh`` (one ``NAME`` or ``NAME=value`` per line, ``#`` comments).

    Returns
    -------
    dict
        Option -> its value (int, float or str), or ``""`` for an option without one (as AREPO
        and GADGET-4 record them in ``/Config``).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> with tempfile.TemporaryDirectory() as d:
    ...     path = pathlib.Path(d, "Config.sh")
    ...     _ = path.write_text("HYDRO_DENSITY_SPH\nKERNEL_FUNCTION=6  # Wendland C2\n#BOX_PERIODIC\n")
    ...     read_config_file(path)
    {'HYDRO_DENSITY_SPH': '', 'KERNEL_FUNCTION': 6}
    """
    out = {}
    for line in _lines(path, "Config.sh file"):
        text = line.split("#", 1)[0].strip()
        if not text or text.startswith("%"):
            continue
        name, _, value = text.partition("=")
        name = name.strip()
        if not name or " " in name:
            continue
        out[name] = parse_parameter(value.strip()) if value.strip() else ""
    return out


class RunFiles:
    """The run's parameter file and Config.sh given alongside a snapshot (either may be None).

    Attributes
    ----------
    parameters, config : dict
        What :func:`read_parameter_file` and :func:`read_config_file` returned ({} when not given).
    parameter_file, config_file : str or None
        Their paths, for the sources snapcheck records.
    """

    def __init__(self, parameter_file=None, config_file=None):
        self.parameter_file = None if parameter_file is None else os.fspath(parameter_file)
        self.config_file = None if config_file is None else os.fspath(config_file)
        self.parameters = read_parameter_file(parameter_file) if parameter_file is not None else {}
        self.config = read_config_file(config_file) if config_file is not None else {}

    def __bool__(self) -> bool:
        return bool(self.parameter_file or self.config_file)

    def parameter_source(self, key: str) -> str:
        """How a value from the parameter file is named in the sources."""
        return f"parameter file {os.path.basename(self.parameter_file or '?')} {key}"

    def config_source(self, key: str) -> str:
        """How an option from Config.sh is named in the sources."""
        return f"{os.path.basename(self.config_file or '?')} {key}"
