"""The gas particle mass m_B from the initial conditions a parameter file names (HDF5, opened read-only).

Only the header and at most :data:`MAX_MASSES_READ` values of the gas ``Masses`` are read, so a
pre-flight of a 1e10-particle run stays fast. m_B is the median of those values (or the header's
``MassTable`` entry when it is set), converted with the file's own ``/Units`` when it has them,
else with the run's internal (code) units, as the codes read their ICs.

Examples
--------
>>> import os, tempfile, h5py, numpy as np
>>> from pathlib import Path
>>> path = Path(tempfile.mkdtemp()) / "ics.hdf5"
>>> with h5py.File(path, "w") as f:
...     _ = f.create_dataset("PartType0/Masses", data=np.full(64, 1e-5))    # 1e-5 x 1e10 Msun/h
>>> mass, how = gadget_gas_mass(path, 1.989e43, little_h=0.7)
>>> print(f"{mass:.4g} Msun", "|", how)
1.429e+05 Msun | median gas mass of the ICs ics.hdf5 x UnitMass_in_g / HubbleParam
"""

from __future__ import annotations

import math
from pathlib import Path

import h5py
import numpy as np
import unyt

from ..errors import ParameterFileError

__all__ = ["swift_gas_mass", "gadget_gas_mass", "MAX_MASSES_READ"]

MAX_MASSES_READ = 1_000_000
"""At most this many gas masses are read from the ICs for the median."""

_MSUN_G = float(unyt.unyt_quantity(1.0, "Msun").to("g"))


def _open(path: Path):
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        raise ParameterFileError(path, f"the initial conditions cannot be opened as HDF5 ({exc})") from None


def _code_mass(path: Path, handle, gas_type: int = 0) -> float | None:
    """Median gas mass in the file's mass unit, from MassTable or Masses; None when there is no gas."""
    header = handle.get("Header")
    table = None if header is None else header.attrs.get("MassTable")
    if table is not None and len(np.atleast_1d(table)) > gas_type and float(np.atleast_1d(table)[gas_type]) > 0:
        return float(np.atleast_1d(table)[gas_type])
    ds = handle.get(f"PartType{gas_type}/Masses")
    if ds is None or ds.shape[0] == 0:
        return None
    values = np.asarray(ds[: min(ds.shape[0], MAX_MASSES_READ)], dtype=np.float64)
    values = values[np.isfinite(values) & (values > 0)]
    if values.size == 0:
        raise ParameterFileError(path, f"/PartType{gas_type}/Masses: no positive, finite mass")
    return float(np.median(values))


def _units_mass_g(handle) -> float | None:
    units = handle.get("Units")
    if units is None:
        return None
    value = units.attrs.get("Unit mass in cgs (U_M)")
    return None if value is None else float(np.atleast_1d(value)[0])


def swift_gas_mass(params, directory: Path, internal_mass_g: float) -> tuple[float | None, str]:
    """m_B [Msun] from SWIFT's ``InitialConditions:file_name``, and where it came from.

    SWIFT converts the ICs from their ``/Units`` to internal units when the file has them, divides
    masses by h with ``InitialConditions:cleanup_h_factors``, and with ``generate_gas_in_ics``
    splits each dark-matter particle into gas of mass m_DM Omega_b / Omega_m (SWIFT
    src/space.c:1974-1975, ``space_generate_gas``).
    """
    name = params.text("InitialConditions:file_name")
    if name is None:
        return None, "not known (no InitialConditions:file_name)"
    path = (Path(directory) / name) if not Path(name).is_absolute() else Path(name)
    if not path.exists():
        return None, f"not known: the initial conditions {name} are not next to {Path(params.filename).name}"
    generate = params.flag("InitialConditions:generate_gas_in_ics")
    with _open(path) as handle:
        code_mass = _code_mass(path, handle, 1 if generate else 0)
        unit_g = _units_mass_g(handle) or internal_mass_g
    if code_mass is None:
        return None, f"not known: no {'dark matter' if generate else 'gas'} masses in {name}"
    mass = code_mass * unit_g / _MSUN_G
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
        how = f"dark-matter mass of the ICs {name} x Omega_b / Omega_m (generate_gas_in_ics)" + how[len(
            f"median gas mass of the ICs {name}"):]
    return mass, how


def gadget_gas_mass(path: Path, unit_mass_g: float, little_h: float | None) -> tuple[float | None, str]:
    """m_B [Msun] from GADGET/GIZMO HDF5 initial conditions (MassTable[0] or PartType0/Masses in code units)."""
    if not path.exists():
        return None, f"not known: the initial conditions {path.name} are not next to the parameter file"
    with _open(path) as handle:
        code_mass = _code_mass(path, handle, 0)
    if code_mass is None:
        return None, f"not known: no gas masses in {path.name}"
    mass = code_mass * unit_mass_g / _MSUN_G
    how = f"median gas mass of the ICs {path.name} x UnitMass_in_g"
    if little_h is not None:
        mass /= little_h
        how += " / HubbleParam"
    return mass, how
