"""The gas particle mass m_B from the initial conditions a parameter file names (read by :mod:`snapcheck.io`).

The ICs are opened with :func:`snapcheck.io.open` (metadata only, read-only) and at most
:data:`MAX_MASSES_READ` gas masses are read through :class:`snapcheck.io.rows.RowReader`, so a
pre-flight of a 1e10-particle run stays fast. m_B is the median of those masses (or the header's
``MassTable`` entry). When snapcheck cannot read the ICs, the reason says so and the caller asks
for ``--particle-mass``.

Examples
--------
>>> import numpy as np, unyt, tempfile, os
>>> from pathlib import Path
>>> from snapcheck.io.write import write_swift
>>> from snapcheck.params._text import Parameters, Value
>>> rng = np.random.default_rng(1)
>>> directory = Path(tempfile.mkdtemp())
>>> write_swift(directory / "ics.hdf5", boxsize=1 * unyt.kpc, softening=200 * unyt.pc,
...             gas={"coordinates": unyt.unyt_array(rng.random((64, 3)), "kpc"),
...                  "masses": unyt.unyt_array(np.full(64, 1e5), "Msun"),
...                  "smoothing_lengths": unyt.unyt_array(np.full(64, 0.1), "kpc")})
>>> params = Parameters(directory / "run.yml", {"InitialConditions:file_name": Value("ics.hdf5", 9)})
>>> mass, how = swift_gas_mass(params, directory)
>>> print(f"{mass:.6g} Msun |", how)
100000 Msun | median gas mass of the ICs ics.hdf5
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import ParameterFileError, SnapcheckError
from ..io import open as open_snapshot
from ..io.rows import RowReader, Rows

__all__ = ["swift_gas_mass", "gadget_gas_mass", "MAX_MASSES_READ"]

MAX_MASSES_READ = 1_000_000
"""At most this many gas masses are read from the ICs for the median."""


def _median_mass(path: Path, units: dict | None, ptype: str) -> tuple[float | None, object, str]:
    """(median mass [Msun] of ``ptype`` or None, the ICs' metadata, why not)."""
    try:
        meta = open_snapshot(path, units=units).metadata
    except SnapcheckError as exc:
        return None, None, f"the initial conditions cannot be read ({exc})"
    info = meta.particle_types.get(ptype)
    if info is None or info.count == 0:
        return None, meta, f"no {ptype.replace('_', ' ')} particles in the initial conditions {path.name}"
    if info.mass_table:
        return float(info.mass_table), meta, ""
    spec = info.fields.get("masses")
    if spec is None:
        return None, meta, f"no {ptype.replace('_', ' ')} masses in the initial conditions {path.name}"
    first = info.counts[0] if info.counts[0] > 0 else 0
    rows = (Rows.from_ranges([(0, 0, min(first, MAX_MASSES_READ))]) if first else
            Rows.from_ranges([(i, 0, min(n, MAX_MASSES_READ)) for i, n in enumerate(info.counts) if n][:1]))
    try:
        masses = RowReader(meta.files, info).read(spec, rows)
    except SnapcheckError as exc:
        return None, meta, f"the initial conditions' masses cannot be read ({exc})"
    masses = np.asarray(masses, dtype=np.float64)
    return float(np.median(masses)), meta, ""


def swift_gas_mass(params, directory: Path) -> tuple[float | None, str]:
    """m_B [Msun] from SWIFT's ``InitialConditions:file_name``, and where it came from.

    As SWIFT reads its ICs (in their ``/Units``): masses divided by h with
    ``InitialConditions:cleanup_h_factors``; with ``generate_gas_in_ics`` each dark-matter particle
    is split into gas of mass m_DM Omega_b / Omega_m (SWIFT src/space.c:1974-1975, ``space_generate_gas``).
    """
    name = params.text("InitialConditions:file_name")
    if name is None:
        return None, "not known (no InitialConditions:file_name)"
    path = (Path(directory) / name) if not Path(name).is_absolute() else Path(name)
    if not path.exists():
        return None, f"not known: the initial conditions {name} are not next to {Path(params.filename).name}"
    generate = params.flag("InitialConditions:generate_gas_in_ics")
    mass, _, why = _median_mass(path, None, "dark_matter" if generate else "gas")
    if mass is None:
        return None, f"not known: {why}"
    how = f"median gas mass of the ICs {name}"
    if params.flag("InitialConditions:cleanup_h_factors"):
        h = params.number("Cosmology:h", positive=True)
        if h is None:
            raise ParameterFileError(params.filename, "InitialConditions:cleanup_h_factors needs Cosmology:h",
                                     params.line("InitialConditions:cleanup_h_factors"))
        mass /= h
        how += ", / h (cleanup_h_factors)"
    if generate:
        omega_b = params.number("Cosmology:Omega_b", positive=True)
        omega_m = params.number("Cosmology:Omega_cdm", 0.0, non_negative=True) + (omega_b or 0.0)
        if not omega_b or not math.isfinite(omega_m) or omega_m <= 0:
            raise ParameterFileError(params.filename, "generate_gas_in_ics needs Cosmology:Omega_b and Omega_cdm",
                                     params.line("InitialConditions:generate_gas_in_ics"))
        mass *= omega_b / omega_m
        how = how.replace("median gas mass", "median dark-matter mass") + " x Omega_b / Omega_m (generate_gas_in_ics)"
    return mass, how


def gadget_gas_mass(path: Path, units: dict, little_h: float | None) -> tuple[float | None, str]:
    """m_B [Msun] from GADGET/GIZMO HDF5 initial conditions in the run's code units (``units``: CGS).

    Masses are per h in a comoving run: divided by ``little_h`` unless the reader already did.
    """
    if not path.exists():
        return None, f"not known: the initial conditions {path.name} are not next to the parameter file"
    mass, meta, why = _median_mass(path, units, "gas")
    if mass is None:
        return None, f"not known: {why}"
    how = f"median gas mass of the ICs {path.name} in UnitMass_in_g"
    if little_h is not None and not meta.units.get("little_h_applied"):
        mass /= little_h
        how += " / HubbleParam"
    return mass, how
