"""Stage "read": the snapshot's metadata and the gas columns the audit uses, in pc, Msun, K, cm^-3."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..criteria.resolution import Resolution
from ..errors import CorruptDataError, SnapshotError
from ..io import ParticleSet
from ..units import PLAUSIBLE_RANGES, X_H, at_h_min_mask, format_number, internal_view, to_internal

_MAX_PARTICLE_MASS_MSUN = PLAUSIBLE_RANGES["mass"][1]  # above it: damaged masses or units (PLAUSIBLE_RANGES is in Msun)

__all__ = ["SnapshotInfo", "GasColumns", "GasArrays", "read_info", "read_gas"]


@dataclass(frozen=True)
class SnapshotInfo:
    """What the audit knows about a snapshot before it looks at a particle.

    Attributes
    ----------
    filename, name, code : str
        Path as given, its base name, and the simulation code ("SWIFT", "Gadget-4", ...).
    time_Myr, redshift : float or None
    resolution : Resolution
        The run's resolution parameters with their sources (after any overrides).
    X_H : float
        Hydrogen mass fraction used for n_H and every criterion: the snapshot's
        (``Snapshot.hydrogen_mass_fraction``, decided by its reader); the paper's 0.74 only for
        an info built by hand without one.
    X_H_from_file : bool
        Whether the file records it (otherwise its code's convention).
    X_H_source : str
        Where X_H comes from (``Snapshot.hydrogen_mass_fraction_source``); "" when not known.
    hydro_method : str
        ``"sph"``, ``"meshless"`` or ``"moving_mesh"`` (``Snapshot.hydro_method``).
    """

    filename: str
    name: str
    code: str
    time_Myr: float | None
    redshift: float | None
    resolution: Resolution = field(repr=False)
    X_H: float = X_H
    X_H_from_file: bool = False
    X_H_source: str = ""
    hydro_method: str = "sph"

    @property
    def h_min_pc(self) -> float:
        """The minimum smoothing length h_min [pc] (SWIFT's h convention)."""
        return float(self.resolution.h_min.v) if self.resolution.h_min is not None else 0.0

    @property
    def particle_mass_Msun(self) -> float:
        """The baryonic particle mass m_B [Msun]."""
        return float(self.resolution.particle_mass.v)

    def x_h_note(self) -> str:
        """The note saying where the hydrogen mass fraction X_H comes from."""
        if self.X_H_source:
            return (f"hydrogen mass fraction X_H = {self.X_H:g} ({self.X_H_source}) for the temperatures, n_H and "
                    "every criterion")
        where = "(from the file)" if self.X_H_from_file else "(the paper's value; the file has none)"
        return f"hydrogen mass fraction X_H = {self.X_H:g} {where} for n_H and every criterion"


def temperature_note(snap) -> str:
    """Where the audit's gas temperatures come from: the file's column, or how they were derived.

    The derivation (the code's own mean molecular weight, an isothermal equation of state...) is the
    reader's record in ``snap.gas.derived``; in-memory snapshots built by hand may have none.
    """
    how = snap.gas.derived.get("temperatures") if isinstance(snap.gas, ParticleSet) else None
    return f"gas temperatures: {how}" if how else "gas temperatures: as stored (not derived by snapcheck)"


@dataclass(frozen=True)
class GasParticles:
    """The per-particle gas arrays every per-particle record starts with: masses [Msun], stored n_H [cm^-3].

    :class:`GasColumns` (what "read" returns) and :class:`snapcheck.stages.GasArrays` (what an
    in-memory audit keeps) add their own columns after these.
    """

    masses: np.ndarray = field(repr=False)
    nH_stored: np.ndarray = field(repr=False)


@dataclass(frozen=True)
class GasColumns(GasParticles):
    """Per-particle gas columns (float64): masses [Msun], stored n_H [cm^-3], T [K], stored h [pc], at-h_min mask."""

    temperatures: np.ndarray = field(repr=False)
    h_stored: np.ndarray = field(repr=False)
    at_h_min: np.ndarray = field(repr=False)

    def __len__(self) -> int:
        return int(self.masses.size)


@dataclass(frozen=True)
class GasArrays(GasParticles):
    """Per-particle gas arrays of an in-memory audit (a chunked audit has none): Msun, cm^-3, K.

    ``GasArrays(masses, nH_stored, nH_recomputed, temperatures, at_h_min)``.
    """

    nH_recomputed: np.ndarray = field(repr=False)
    temperatures: np.ndarray = field(repr=False)
    at_h_min: np.ndarray = field(repr=False)


def read_info(snap) -> SnapshotInfo:
    """Metadata of an opened snapshot (a :class:`snapcheck.io.Snapshot` or a duck-typed one)."""
    time = getattr(snap, "time", None)
    redshift = getattr(snap, "redshift", None)
    x_h = float(snap.hydrogen_mass_fraction)  # the reader's one X_H (the file's, else its code's convention)
    x_src = str(getattr(snap, "hydrogen_mass_fraction_source", "") or "")
    return SnapshotInfo(
        filename=str(snap.filename), name=Path(str(snap.filename)).name, code=str(snap.code),
        time_Myr=None if time is None else float(to_internal(time, "time", "snapshot time")),
        redshift=None if redshift is None else float(redshift), resolution=snap.resolution,
        X_H=x_h, X_H_from_file="records none" not in x_src, X_H_source=x_src,
        hydro_method=str(getattr(snap, "hydro_method", "sph") or "sph"),
    )


def read_gas(gas, h_min_pc: float, *, filename: str = "snapshot") -> GasColumns:
    """The gas columns of a particle set (``snap.gas``, or one chunk of it).

    Columns already float64 in pc, Msun, K and cm^-3 are views of the set's arrays (never written)
    (:func:`snapcheck.units.internal_view`), not copies.

    Raises
    ------
    SnapshotError
        When there are no gas particles: the audit needs gas.
    """
    n_gas = len(gas) if gas is not None else 0
    if n_gas == 0:
        raise SnapshotError(filename, "no gas particles; the audit needs gas")
    masses = np.asarray(internal_view(gas.masses, "mass", "gas masses"), dtype=np.float64)
    bad = np.flatnonzero(~((masses > 0) & (masses <= _MAX_PARTICLE_MASS_MSUN)))
    if bad.size:
        raise CorruptDataError(filename, f"gas masses: {bad.size} outside (0, {format_number(_MAX_PARTICLE_MASS_MSUN, 1)}] "
                               f"Msun (first {format_number(float(masses[bad[0]]), unit='Msun')} at row {bad[0]}): "
                               f"the masses or the mass unit are damaged")
    nH = np.asarray(internal_view(gas.nH, "number_density", "gas nH"), dtype=np.float64)
    T = np.asarray(internal_view(gas.temperatures, "temperature", "gas temperatures"), dtype=np.float64)
    if T.shape != masses.shape:  # a single temperature for all (e.g. an isothermal run)
        T = np.broadcast_to(T, masses.shape).astype(np.float64)
    h = np.asarray(internal_view(gas.smoothing_lengths, "length", "smoothing lengths"), dtype=np.float64)
    return GasColumns(masses, nH, T, h, at_h_min_mask(h, h_min_pc))
