"""Run parameter files, read without any snapshot: the pre-flight check of a run's resolution.

One module per format, as :mod:`snapcheck.io` has one per snapshot layout:

:mod:`.swift`
    SWIFT ``*.yml`` (and SWIFT's ``used_parameters.yml``), in SWIFT's own line format.
:mod:`.gadget`
    GADGET-2/3, GADGET-4 and GIZMO ``param.txt``, with the ``Config.sh`` beside it or given; an
    AREPO file is recognised and refused with the reason.
:mod:`.ics`
    The particle mass from the initial conditions a file names.
:mod:`.check`
    :func:`check_parameters`: the file's softening and h_min over the run's outputs, the runaway
    zone at each, and the one recommendation in the code's own parameter.
:mod:`.snapshot`
    The same description of the run from a snapshot's own metadata (for the audit's recommendation).

Every problem with a file raises :class:`snapcheck.errors.ParameterFileError`, one line naming the
file (and line). Files are only read.
"""

from __future__ import annotations

from .check import ParameterCheck, check_parameters
from .detect import FORMATS, read_parameters
from .snapshot import run_parameters_of

__all__ = ["read_parameters", "check_parameters", "ParameterCheck", "run_parameters_of", "FORMATS"]
