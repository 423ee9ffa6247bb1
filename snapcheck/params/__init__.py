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

Examples
--------
A SWIFT run with m_B = 1e6 Msun, comoving softening 2.7 ckpc capped at 0.7 pkpc (EAGLE's) and
``h_min_ratio`` 0.1: h_min = 0.1 x 3 x 700 pc / 1.9365 = 108 pc from z = 2.86 on, and eq. (11)
at 1e4 cm^-3 needs h(1e4) = 17.89 pc, i.e. ``h_min_ratio`` <= 17.89 x 1.9365 / 2100 = 0.01650, printed
rounded down to 3 figures:

>>> import os, pathlib, tempfile, unyt
>>> path = os.path.join(tempfile.mkdtemp(), "run.yml")
>>> _ = pathlib.Path(path).write_text('''
... InternalUnitSystem:
...   UnitMass_in_cgs:     1.98841e43
...   UnitLength_in_cgs:   3.08567758149e24
...   UnitVelocity_in_cgs: 1e5
... Cosmology:
...   a_begin: 0.0078125
...   a_end:   1.0
... Gravity:
...   comoving_baryon_softening:     0.0026994
...   max_physical_baryon_softening: 0.0007
... SPH:
...   resolution_eta: 1.2348
...   h_min_ratio:    0.1
... ''')
>>> check = check_parameters(path, particle_mass=1e6 * unyt.Msun, kernel="wendland_c2")
>>> print(check.headline)
set `SPH:h_min_ratio` <= 0.0164 (h_min <= 17.9 pc at z <= 2.86)
"""

from __future__ import annotations

from .check import ParameterCheck, check_parameters
from .detect import FORMATS, read_parameters
from .snapshot import run_parameters_of

__all__ = ["read_parameters", "check_parameters", "ParameterCheck", "run_parameters_of", "FORMATS"]
