"""The frozen description of a snapshot that every reader returns, and the unit arithmetic.

A reader touches only attributes, unit groups and dataset names, and returns a
:class:`SnapshotMetadata`. Each column is described by a :class:`FieldSpec` that says where it
is (the dataset inside ``PartTypeN``) and how to turn the stored numbers into physical units: one
float ``factor`` (the file's own CGS factor, times a^a_exp h^h_exp, divided by the CGS value of
the display unit) and the unyt unit it lands in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, Mapping

from .._lazy import lazy_module

unyt = lazy_module("unyt")  # only for a column unit outside CGS_VALUES: the readers need no unyt

__all__ = ["FieldSpec", "ParticleTypeInfo", "SnapshotMetadata", "FrozenMapping", "Cosmology", "unit_and_factor",
           "freeze"]


@dataclass(frozen=True)
class FieldSpec:
    """How to read one column.

    Attributes
    ----------
    name : str
        snapcheck's attribute name (``"coordinates"``).
    dataset : str
        The dataset path inside the particle group (``"Coordinates"``, ``"ElementAbundance/Hydrogen"``).
    unit : str
        The unyt unit of the returned (physical) column.
    factor : float
        ``stored * factor`` is the physical value in ``unit``.
    is_float : bool
        Floats come back as float64; integers (IDs) as stored.
    shape : tuple of int
        Trailing shape (``(3,)`` for vectors, ``()`` for scalars).
    conversion : str
        How ``factor`` was made, for ``snapcheck info`` and the docs.
    description : str
        The file's description of the field, when it has one.
    column : int or None
        Take this column of a 2-D dataset (a named column, e.g. hydrogen in ``GFM_Metals``).
    a_exponent, h_exponent : float or None
        The file's own cosmological scaling: physical = comoving x a^a_exponent x h^h_exponent
        (SWIFT ``a-scale exponent``/``h-scale exponent``, Gadget-4 ``a_scaling``/``h_scaling``,
        EAGLE ``aexp-scale-exponent``/``h-scale-exponent``); None when the file does not say.
    """

    name: str
    dataset: str
    unit: str
    factor: float
    is_float: bool = True
    shape: tuple = ()
    conversion: str = ""
    description: str = ""
    column: int | None = None
    a_exponent: float | None = None
    h_exponent: float | None = None


@dataclass(frozen=True)
class ParticleTypeInfo:
    """One particle type of a snapshot: its group, counts per file and fields."""

    name: str
    group: str
    counts: tuple
    fields: Mapping[str, FieldSpec]
    mass_table: float | None = None  # Msun, Gadget MassTable entry when > 0

    @property
    def count(self) -> int:
        """Total number of particles over all files."""
        return int(sum(self.counts))


@dataclass(frozen=True)
class SnapshotMetadata:
    """Everything a reader learns about a snapshot without reading particle data.

    Numbers are plain floats in fixed physical units, so that a reader needs no unyt (whose import
    alone costs ~0.5 s): ``time_Myr``, ``boxsize_kpc`` (three sides, or None), and in
    ``resolution_inputs`` a particle mass in Msun and a softening and h_min in pc;
    :class:`~snapcheck.io.Snapshot` gives them as unyt quantities. Mappings are read-only. It
    pickles, so that a :class:`~snapcheck.io.Snapshot` (which pickles as its metadata and
    overrides) can be sent to the workers of a distributed audit without reopening the file.
    ``resolution_inputs`` maps each resolution field to ``(value, source)``, where ``value`` is
    None when the file does not say (never a guess); ``particle_mass`` may instead be the string
    ``"median"``, meaning "the median of the gas ``masses`` column". ``hydrogen_mass_fraction``
    is the snapshot's one X_H (the file's, else its code's convention, :mod:`snapcheck.io.mu`),
    with its source in ``sources["hydrogen_mass_fraction"]``; ``derivations["mu"]`` is the
    code's :class:`~snapcheck.io.mu.MeanMolecularWeight`.
    """

    filename: str
    files: tuple
    code: str
    time_Myr: float
    redshift: float | None
    scale_factor: float
    little_h: float | None
    boxsize_kpc: tuple | None
    periodic: bool
    cosmology: Cosmology | None
    units: Mapping[str, Any]
    kernel: str | None
    eta: float | None
    hydrogen_mass_fraction: float
    parameters: Mapping[str, Any]
    hydro_scheme: Mapping[str, Any]
    particle_types: Mapping[str, ParticleTypeInfo]
    stored_h_convention: str
    resolution_inputs: Mapping[str, tuple]
    derivations: Mapping[str, Any] = field(default_factory=dict)
    sources: Mapping[str, str] = field(default_factory=dict)
    virtual: bool = False


MPC_KM = 149597870.7 * 648000.0 / math.pi * 1e6
"""One megaparsec in km (IAU 2012 au of 149,597,870.7 km, pc = 648000 au / pi: astropy's value)."""
_MYR_S = 3.15576e13  # one Myr of Julian years [s]


@dataclass(frozen=True)
class Cosmology:
    """A run's cosmology as its file states it: an astropy class and its arguments, built on first use.

    Reading a snapshot's metadata (and ``snapcheck info``) then needs no astropy, whose cosmology
    module costs ~0.5 s to import; :meth:`build` gives the astropy object (one per distinct
    cosmology, cached).

    Attributes
    ----------
    kind : str
        ``"LambdaCDM"`` or ``"w0waCDM"`` (:mod:`astropy.cosmology`).
    parameters : tuple of (str, value)
        The class's keyword arguments: ``H0`` in km/s/Mpc, ``Om0``, ``Ode0``, ``Ob0``, ``Tcmb0``
        in K, ``w0``, ``wa``, ``name``.

    Examples
    --------
    >>> c = Cosmology("LambdaCDM", (("H0", 67.77), ("Om0", 0.307), ("Ode0", 0.693), ("name", "test")))
    >>> c.describe()
    'LambdaCDM(H0=67.77 km/s/Mpc, Om0=0.307, Ode0=0.693; test)'
    >>> round(float(c.build().age(0).to("Gyr").value), 2)
    13.82
    """

    kind: str
    parameters: tuple

    def build(self):
        """The astropy cosmology (imports astropy.cosmology on the first call)."""
        return _astropy_cosmology(self)

    def age_Myr(self, z: float) -> float:
        """Cosmic time at redshift ``z`` [Myr]: closed form for a flat LambdaCDM without radiation, else astropy's.

        The closed form, t(z) = 2 / (3 H0 sqrt(Omega_L)) asinh(sqrt(Omega_L / Omega_m) (1 + z)^-1.5)
        (the Friedmann equation with matter and a cosmological constant integrated exactly), needs
        no astropy, whose cosmology module takes ~1 s to import (``snapcheck info`` of a GADGET-type
        cosmological snapshot, whose header has only the redshift). It holds when the file gives
        no CMB temperature and Omega_m + Omega_L = 1 to rounding; it agrees with astropy's
        numerical age to 1e-13 at z <= 10 (tests/io/test_metadata_without_unyt.py).

        Examples
        --------
        >>> c = Cosmology("LambdaCDM", (("H0", 67.77), ("Om0", 0.307), ("Ode0", 0.693)))
        >>> round(c.age_Myr(0.0), 3)
        13820.53
        """
        p = dict(self.parameters)
        om, ode = float(p.get("Om0", 0.0)), float(p.get("Ode0", 0.0))
        if self.kind == "LambdaCDM" and not p.get("Tcmb0") and om > 0 and ode > 0 and abs(1.0 - om - ode) <= 1e-12:
            hubble_time = MPC_KM / float(p["H0"]) / _MYR_S
            return hubble_time * 2.0 / (3.0 * math.sqrt(ode)) * math.asinh(math.sqrt(ode / om) / (1.0 + z) ** 1.5)
        return float(self.build().age(z).to("Myr").value)

    def describe(self) -> str:
        """One line: the class, H0 in km/s/Mpc, the density parameters, w0/wa and Tcmb0 when set, and the name."""
        units = {"H0": " km/s/Mpc", "Tcmb0": " K"}
        args = ", ".join(f"{k}={v:.6g}{units.get(k, '')}" for k, v in self.parameters if k != "name")
        name = dict(self.parameters).get("name")
        return f"{self.kind}({args}" + (f"; {name})" if name else ")")


@lru_cache(maxsize=16)
def _astropy_cosmology(spec: Cosmology):
    import astropy.cosmology

    return getattr(astropy.cosmology, spec.kind)(**dict(spec.parameters))


class FrozenMapping(Mapping):
    """A read-only mapping that pickles (unlike ``types.MappingProxyType``): metadata travels to Dask workers."""

    __slots__ = ("_data",)

    def __init__(self, data=None):
        object.__setattr__(self, "_data", dict(data or {}))

    def __getitem__(self, key):
        return self._data[key]

    def __iter__(self):
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __repr__(self) -> str:
        return f"FrozenMapping({self._data!r})"

    def __reduce__(self):
        return FrozenMapping, (self._data,)


def freeze(mapping: Mapping | None) -> Mapping:
    """A read-only, picklable copy of ``mapping``."""
    return FrozenMapping(mapping)


CGS_VALUES = {
    "kpc": 3.085677580962325e+21,
    "Msun": 1.98841586e+33,
    "km/s": 100000.0,
    "K": 1.0,
    "Myr": 31557600000000.0,
    "(km/s)**2": 10000000000.0,
    "Msun*(km/s)**2": 1.9884158600000001e+43,
    "Msun*kpc**(-3)": 6.767925712378866e-32,
    "Msun*kpc**(-3)*(km/s)**2": 6.767925712378865e-22,
    "kpc**(-1)*km/s": 3.24077929e-17,
    "kpc**(-2)*(km/s)**2": 1.0502650406492902e-33,
    "Msun**(-0.666667)*kpc**2*(km/s)**2": 6.021229468701116e+30,
    "kpc**2": 9.521406133653505e+42,
    "kpc**3": 2.9379989445851784e+64,
    "Msun/yr": 6.300909638248788e+25,
    "kpc*km/s": 3.085677580962325e+26,
    "Msun*kpc*km/s": 6.135610240831921e+59,
    "kpc**(-3)": 3.4036771927472283e-65,
    "Msun*kpc**2*(km/s)**2": 1.8932514965657908e+86,
}
"""unyt's CGS value of the display units the readers meet (``unyt_quantity(1, u).in_cgs()``, a test holds
each to unyt's): these columns' factors need no unyt, whose import costs ~0.5 s; other units ask unyt."""


@lru_cache(maxsize=512)
def _cgs_value(unit: str) -> float:
    if unit in CGS_VALUES:
        return CGS_VALUES[unit]
    return float(unyt.unyt_quantity(1.0, unit).in_cgs().v)


def _power(symbol: str, exponent: float) -> str:
    if exponent == 0:
        return ""
    if exponent == 1:
        return symbol
    text = f"{exponent:g}"
    return f"{symbol}**({text})" if "." in text or exponent < 0 else f"{symbol}**{text}"


def display_unit(length: float, mass: float, time: float, temperature: float = 0.0,
                 current: float = 0.0) -> str:
    """The unyt unit snapcheck shows a quantity of dimension L^l M^m t^s T^k in.

    Lengths in kpc, masses in Msun, velocities in km/s, temperatures in K, pure times in Myr;
    other combinations are built from kpc, Msun, km/s and K (t = L / V).

    Examples
    --------
    >>> display_unit(1, 0, -1), display_unit(-3, 1, 0), display_unit(2, 0, -2), display_unit(0, 0, 1)
    ('km/s', 'Msun*kpc**(-3)', '(km/s)**2', 'Myr')
    """
    if (length, mass, time, temperature, current) == (0, 0, 1, 0, 0):
        return "Myr"
    if (length, mass, time, temperature, current) == (0, 1, -1, 0, 0):
        return "Msun/yr"
    parts = [_power("Msun", mass), _power("kpc", length + time),
             _power("(km/s)", -time) if -time not in (0, 1) else ("km/s" if -time == 1 else ""),
             _power("K", temperature), _power("A", current)]
    parts = [p for p in parts if p]
    return "*".join(parts) if parts else "dimensionless"


def unit_and_factor(cgs_factor: float, length: float, mass: float, time: float,
                    temperature: float = 0.0, current: float = 0.0) -> tuple[str, float]:
    """The display unit of a field and the factor from its physical CGS value to that unit.

    Parameters
    ----------
    cgs_factor : float
        Stored value times ``cgs_factor`` is the physical value in CGS.
    length, mass, time, temperature, current : float
        Dimension exponents.

    Returns
    -------
    unit : str
    factor : float
        ``stored * factor`` is the value in ``unit``.
    """
    unit = display_unit(length, mass, time, temperature, current)
    if unit == "dimensionless":
        return unit, float(cgs_factor)
    factor = float(cgs_factor) / _cgs_value(unit)
    if not math.isfinite(factor):
        factor = float("nan")
    return unit, factor
