r"""Which format a parameter file is in, and reading it into a run description.

Examples
--------
GIZMO's own parameter names (``Softening_Type0``, ``Minimum_Gas_KernelSize_RelativetoSoftening``)
say which code the file is for; GIZMO's MinHsml is the fraction times the cubic-spline support
2.8 epsilon: 0.5 x 2.8 x 50 pc, h_min = 70 pc / 1.8257 = 38.3 pc:

>>> import os, pathlib, tempfile
>>> path = os.path.join(tempfile.mkdtemp(), "gizmo.params")
>>> _ = pathlib.Path(path).write_text("UnitLength_in_cm 3.085678e21\nUnitMass_in_g 1.989e43\n"
...                                   "ComovingIntegrationOn 0\nSoftening_Type0 0.05\nDesNumNgb 32\n"
...                                   "Minimum_Gas_KernelSize_RelativetoSoftening 0.5\n")
>>> run = read_parameters(path)
>>> run.code, run.h_min.parameter, f"{run.h_min_pc():.1f} pc"
('GIZMO', 'MinGasHsmlFractional', '38.3 pc')
"""

from __future__ import annotations

from pathlib import Path

from ..criteria.run_parameters import RunParameters
from ..errors import ParameterFileError
from . import gadget, swift
from ._text import read_text

__all__ = ["read_parameters", "FORMATS"]

FORMATS = ("swift", "gadget")
"""Parameter file formats: SWIFT's ``.yml``; GADGET-2/3, GADGET-4, GIZMO (and AREPO, refused) ``Name value``."""


def _is_swift(path: Path) -> bool:
    if path.suffix.lower() in (".yml", ".yaml"):
        return True
    for raw in read_text(path, "parameter file"):
        line = raw.split("#", 1)[0].strip()
        if line:
            return line.endswith(":") or ": " in line or line.split()[0].endswith(":")
    return False


def read_parameters(path, *, code: str | None = None, config=None, kernel: str | None = None) -> RunParameters:
    """Read a run's parameter file into a :class:`~snapcheck.criteria.run_parameters.RunParameters`.

    Parameters
    ----------
    path : str or os.PathLike
        A SWIFT ``.yml`` or a GADGET/GIZMO parameter file.
    code : {"SWIFT", "Gadget-2", "Gadget-4", "GIZMO"}, optional
        Which code the file is for, when its names do not say (GADGET-2 and GIZMO share most).
    config : str or os.PathLike, optional
        GADGET-4 / GIZMO ``Config.sh``; default the one next to the file, if any.
    kernel : str, optional
        The SPH kernel, for a SWIFT file (a configure option no parameter file records).

    Raises
    ------
    ParameterFileError
        The file is missing, unreadable, of no known format, or lacks what the criteria need.
    """
    path = Path(path)
    known = {c.lower(): c for c in gadget.CODES}
    if code is not None and code.lower() not in known and code.lower() != "swift":
        raise ParameterFileError(path, f"code {code!r}: one of SWIFT, {', '.join(gadget.CODES)}")
    if code is not None and code.lower() == "swift" or code is None and _is_swift(path):
        params = swift.parse(path)
        if not swift.looks_like_swift(params):
            raise ParameterFileError(path, "no InternalUnitSystem section: not a SWIFT run's parameter file (SWIFT "
                                     "requires it; an output selection or list?)")
        return swift.run_parameters(params, kernel=kernel)
    params = gadget.parse(path)
    if config is not None:
        options = gadget.parse_config(config)
    else:
        options, _ = gadget.read_config_beside(path)
    return gadget.run_parameters(params, config=options, code=None if code is None else known[code.lower()],
                                 kernel=kernel)
