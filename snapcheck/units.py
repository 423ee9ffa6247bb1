"""Units, constants and the conversions every part of snapcheck shares.

The public API takes and returns :mod:`unyt` quantities. Inside, arrays are plain float64 numpy
in one fixed system, :data:`INTERNAL` (pc, Msun, Myr, K, cm^-3 for number densities), converted
once at the edges with :func:`to_internal` and :func:`from_internal`.

Gas constants (Ploeckinger et al. 2023, sec. 2 and Appendix A): hydrogen mass fraction
``X_H = 0.74``, adiabatic index ``GAMMA = 5/3`` and mean molecular weight ``MU = 1.28`` (neutral
atomic gas). Every function that uses them takes them as keyword arguments, so a user with another
composition overrides them per call.

Examples
--------
>>> import unyt
>>> from snapcheck.units import nH_to_density, density_to_nH, sound_speed
>>> rho = nH_to_density(100 * unyt.cm**-3)
>>> print(f"{float(rho.to('g/cm**3')):.3e}")
2.262e-22
>>> print(f"{float(density_to_nH(rho).to('cm**-3')):.1f}")
100.0
>>> print(f"{float(sound_speed(10 * unyt.K).to('km/s')):.3f}")
0.328
"""

from __future__ import annotations

import math
import re
import sys
from dataclasses import dataclass

import numpy as np

from ._lazy import lazy_module
from .errors import InvalidParameterError, UnitError

unyt = lazy_module("unyt")  # imported on first use: ~0.5 s (sympy), which the readers and `snapcheck info` skip

__all__ = [
    "X_H",
    "GAMMA",
    "MU",
    "DEFAULT_ETA",
    "DEFAULT_LINKING_LENGTH_PC",
    "DEFAULT_DENSITY_TOLERANCE",
    "IN_MEMORY_BYTES_PER_GAS",
    "DEFAULT_MEMORY_BUDGET",
    "DEFAULT_WORKER_MEMORY",
    "AT_H_MIN_RTOL",
    "at_h_min_mask",
    "L_SOFT_PER_EPS",
    "WENDLAND_SUPPORT_PER_EPS",
    "PLAUSIBLE_RANGES",
    "CONSTANT_SOURCES",
    "G",  # noqa: F822 (G, m_H and k_B are made on first use, by the module's __getattr__)
    "m_H",  # noqa: F822
    "k_B",  # noqa: F822
    "INTERNAL",
    "to_internal",
    "internal_view",
    "from_internal",
    "parse_quantity",
    "nH_to_density",
    "density_to_nH",
    "sound_speed",
    "temperature_from_sound_speed",
    "format_number",
    "parse_memory",
    "format_bytes",
    "MAX_MEMORY_BYTES",
    "BASE_VALUES",
    "convert",
    "is_unyt",
]

# --- gas constants, each with where it comes from ----------------------------------------------
X_H = 0.74
"""Hydrogen mass fraction (Ploeckinger et al. 2023, sec. 2.1: rho = n_H m_H / X_H)."""
GAMMA = 5.0 / 3.0
"""Adiabatic index of a monatomic ideal gas (Ploeckinger et al. 2023, Appendix A)."""
MU = 1.28
"""Mean molecular weight of neutral atomic gas (Ploeckinger et al. 2023, Appendix A, eq. A12)."""

# --- numerical conventions shared by every layer (one home each) -------------------------------
DEFAULT_ETA = 1.2348
"""eta_res, smoothing length over mean interparticle separation: SWIFT's default
(``SPH:resolution_eta``), about 58 neighbours with Wendland C2 (Ploeckinger et al. 2023, sec. 2.2)."""
AT_H_MIN_RTOL = 1e-4
"""Relative tolerance for "stored h equals h_min" (SWIFT's default h tolerance ``SPH:h_tolerance``): float32
storage and SWIFT's drift of inactive particles' h. On the SWIFT fixture coldbox_hmin_large_0004 it counts
22,871 of 32,768 particles, of which 22,815 hold h_min exactly (fixtures/swift/README.md). The audit's at-h_min
mask and quick mode (``particles="at_h_min"``) must both use it."""


def at_h_min_mask(h_stored, h_min) -> np.ndarray:
    """Stored h equal to h_min within :data:`AT_H_MIN_RTOL` (float32 storage, SWIFT's drift), as a bool array.

    ``h_stored`` and ``h_min`` in the same unit; False everywhere when h_min is not positive and finite.
    """
    h_min = float(h_min)
    if not (h_min > 0 and np.isfinite(h_min)):
        return np.zeros(np.shape(h_stored), bool)
    return np.asarray(h_stored) <= h_min * (1.0 + AT_H_MIN_RTOL)


L_SOFT_PER_EPS = 1.5
"""Gravitational resolution scale over the Plummer-equivalent softening, l_soft = 1.5 epsilon
(Ploeckinger et al. 2023, sec. 3.2)."""
WENDLAND_SUPPORT_PER_EPS = 3.0
"""Support of the Wendland C2 gravity kernel in units of the Plummer-equivalent epsilon, H = 3 epsilon
(Ploeckinger et al. 2023, sec. 2; SWIFT's gravity softening)."""
DEFAULT_LINKING_LENGTH_PC = 25.0
"""FoF linking length of the clump finder on the star particles [pc] (Ploeckinger et al. 2023, sec. 4)."""
DEFAULT_DENSITY_TOLERANCE = 1e-10
"""Relative tolerance of the audit's h-rho solve, in memory and per chunk: tight enough that a chunked
audit equals the in-memory one to rounding (SWIFT's own ``SPH:h_tolerance`` is 1e-4; docs/scale.md)."""

# --- memory: when the audit runs in chunks, and with what --------------------------------------
IN_MEMORY_BYTES_PER_GAS = 370
"""Measured growth of the in-memory audit's peak memory per gas particle (snapcheck 0.1, 1e6-3e7 gas)."""
DEFAULT_MEMORY_BUDGET = 8_000_000_000
"""Bytes: snapshots whose estimated in-memory audit exceeds this (about 2e7 gas particles) run in chunks
within it."""
DEFAULT_WORKER_MEMORY = "2GB"
"""Memory limit per Dask worker when none is given (the LocalCluster of ``--dask local:N`` and the plan)."""

PLAUSIBLE_RANGES = {"length": (1e-10, 1e10, "pc"), "mass": (1e-10, 1e20, "Msun"), "time": (1e-10, 1e10, "Myr"),
                    "temperature": (1e-10, 1e12, "K"), "number_density": (1e-20, 1e30, "cm**-3")}
"""Magnitudes of a resolution quantity, per kind: (smallest positive, largest, unit). Far outside any
simulation, and inside what the criteria formulas can evaluate in double precision (a softening of
1e-300 pc overflows them). The command line refuses options outside them; the readers refuse file
values above them (a particle mass, a softening or h_min: a damaged attribute or unit)."""

CONSTANT_SOURCES = {
    "X_H": "Ploeckinger et al. (2023), sec. 2.1",
    "GAMMA": "Ploeckinger et al. (2023), Appendix A (monatomic ideal gas)",
    "MU": "Ploeckinger et al. (2023), Appendix A (neutral atomic gas)",
    "G, m_H, k_B": "unyt.physical_constants (CODATA)",
    "DEFAULT_ETA": "SWIFT default SPH:resolution_eta",
    "AT_H_MIN_RTOL": "SWIFT default SPH:h_tolerance",
    "L_SOFT_PER_EPS": "Ploeckinger et al. (2023), sec. 3.2",
    "WENDLAND_SUPPORT_PER_EPS": "Ploeckinger et al. (2023), sec. 2",
    "DEFAULT_LINKING_LENGTH_PC": "Ploeckinger et al. (2023), sec. 4",
}

_CONSTANTS = {"G": ("G", "Newton's constant"), "m_H": ("mass_hydrogen", "mass of a hydrogen atom"),
              "k_B": ("boltzmann_constant", "Boltzmann's constant")}


def __getattr__(name):
    # G, m_H and k_B are unyt quantities made on first use: importing unyt costs ~0.5 s (sympy), and
    # the readers and ``snapcheck info`` run without it
    if name in _CONSTANTS:
        value = getattr(unyt.physical_constants, _CONSTANTS[name][0])
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def is_unyt(value) -> bool:
    """Whether ``value`` is a unyt array or quantity (False without importing unyt when it is not loaded)."""
    loaded = sys.modules.get("unyt")
    return loaded is not None and isinstance(value, loaded.unyt_array)


BASE_VALUES = {"cm": 0.01, "m": 1.0, "km": 1000.0, "pc": 3.085677580962325e16, "kpc": 3.085677580962325e19,
               "Mpc": 3.085677580962325e22, "g": 0.001, "kg": 1.0, "Msun": 1.98841586e30, "s": 1.0,
               "yr": 31557600.0, "Myr": 31557600000000.0, "Gyr": 3.15576e16, "K": 1.0,
               "cm/s": 0.01, "km/s": 1000.0, "cm**2/s**2": 0.0001, "km**2/s**2": 1000000.0,
               "Msun*kpc**(-3)": 6.767925712378865e-29, "Msun/pc**3": 6.767925712378866e-20}
"""unyt's value of each unit in its base system (MKS), the numbers ``unyt.Unit(u).base_value`` gives
(a test holds them to unyt's): the units the readers convert between without importing unyt."""


def convert(value, unit: str, to: str):
    """``value`` in ``unit`` expressed in ``to``, the same floats as ``unyt_quantity(value, unit).to_value(to)``.

    unyt multiplies by ``base_value(unit) / base_value(to)``; so does this, with the units of
    :data:`BASE_VALUES`, without importing unyt (the readers' metadata, ``snapcheck info``). A unit
    outside the table asks unyt.

    Examples
    --------
    >>> convert(1.0, "kpc", "pc"), convert(3.15576e13, "s", "Myr")
    (1000.0, 1.0)
    """
    if unit in BASE_VALUES and to in BASE_VALUES:
        return value * (BASE_VALUES[unit] / BASE_VALUES[to])
    return value * float(unyt.Unit(unit).get_conversion_factor(unyt.Unit(to))[0])


# --- memory amounts, as the memory options take them -------------------------------------------
def parse_memory(value) -> int:
    """Bytes from ``2e9``, ``"2GB"``, ``"512MiB"``: a positive, finite amount of at most 1 PB."""
    problem = 'must look like "2GB" or "512MiB"'
    if isinstance(value, (bool, np.bool_)):
        raise InvalidParameterError("memory_limit", value, problem)
    if isinstance(value, (int, float, np.integer, np.floating)):
        number, factor = float(value), 1.0
    else:
        text = str(value).strip().replace(" ", "")
        units = {"KIB": 2**10, "MIB": 2**20, "GIB": 2**30, "TIB": 2**40, "KB": 1e3, "MB": 1e6, "GB": 1e9, "TB": 1e12,
                 "K": 1e3, "M": 1e6, "G": 1e9, "B": 1}
        suffix = next((u for u in units if text.upper().endswith(u)), "")
        factor = units.get(suffix, 1.0)
        try:
            number = float(text[: len(text) - len(suffix)])
        except ValueError:
            raise InvalidParameterError("memory_limit", value, problem) from None
    total = number * factor
    if not math.isfinite(total) or total > MAX_MEMORY_BYTES:
        raise InvalidParameterError("memory_limit", value, f"must be finite, at most {format_bytes(MAX_MEMORY_BYTES)}")
    if total < 1:
        raise InvalidParameterError("memory_limit", value, "must be positive")
    return int(total)


MAX_MEMORY_BYTES = 1e15
"""The largest memory limit accepted (1 PB): beyond any one process."""


def format_bytes(n: float) -> str:
    """``1.5GB``, ``380MB``: a byte count as the memory options take it (decimal units)."""
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= size:
            return f"{n / size:.3g}{unit}"
    return f"{int(n)}B"


@dataclass(frozen=True)
class _UnitSystem:
    """The fixed internal unit of each physical dimension used by snapcheck's numeric cores."""

    length: str = "pc"
    mass: str = "Msun"
    time: str = "Myr"
    temperature: str = "K"
    velocity: str = "pc/Myr"
    density: str = "Msun/pc**3"
    number_density: str = "cm**-3"
    specific_energy: str = "pc**2/Myr**2"

    def unit(self, kind: str) -> str:
        try:
            return getattr(self, kind)
        except AttributeError:
            raise KeyError(f"no internal unit for {kind!r}") from None


INTERNAL = _UnitSystem()
"""The internal unit system: pc, Msun, Myr, K; n_H in cm^-3."""

# unyt's own numbers as plain floats, for the numeric cores and the readers (a test holds each to
# unyt's: G.to("pc**3/(Msun*Myr**2)"), m_H.to("Msun"), m_H.to("g"), pc in cm, Myr in s, m_p and k_B in CGS)
G_INTERNAL = 0.004498367422513956
"""Newton's constant in pc^3 / (Msun Myr^2)."""
M_H_MSUN = 8.417430465502254e-58
"""Mass of a hydrogen atom in Msun."""
M_H_G = 1.6737352238051868e-24
"""Mass of a hydrogen atom in g."""
M_P_G = 1.6726231099999997e-24
"""Proton mass in g (unyt's ``mp``)."""
K_B_CGS = 1.3806488e-16
"""Boltzmann's constant in erg / K (unyt's ``kb``)."""
PC_CM = convert(1.0, "pc", "cm")
MYR_S = convert(1.0, "Myr", "s")


def _dimension_of_kind(kind: str):
    dims = unyt.dimensions
    return {"length": dims.length, "mass": dims.mass, "time": dims.time, "temperature": dims.temperature,
            "velocity": dims.velocity, "density": dims.density, "number_density": dims.number_density,
            "specific_energy": dims.velocity**2}[kind]


def to_internal(value, kind: str, name: str = "value") -> np.ndarray | float:
    """Convert a unyt quantity to a float64 value in the internal unit of ``kind``.

    Parameters
    ----------
    value : unyt_quantity or unyt_array
        The quantity; a bare number is refused (its unit would be a guess). A dimensionless
        zero is accepted for any kind, since zero is zero in every unit (``h_min=0``).
    kind : str
        ``"length"``, ``"mass"``, ``"time"``, ``"temperature"``, ``"velocity"``, ``"density"``,
        ``"number_density"`` or ``"specific_energy"``.
    name : str
        The argument's name, for the error message.

    Returns
    -------
    float or numpy.ndarray of float64
        The value in :data:`INTERNAL` units (a Python float for a scalar).

    Raises
    ------
    UnitError
        If ``value`` has no unit or the wrong dimension.
    """
    unit = INTERNAL.unit(kind)
    if not is_unyt(value):
        arr = np.asarray(value, dtype=float)
        if arr.size and np.all(arr == 0):
            return float(arr) if arr.ndim == 0 else arr.astype(np.float64)
        raise UnitError(name, value, f"needs a unit of {kind} (for example {unit})")
    if value.units.dimensions != _dimension_of_kind(kind):
        if value.units.is_dimensionless and np.all(value.d == 0):
            return float(value.d) if value.ndim == 0 else value.d.astype(np.float64)
        raise UnitError(name, value, f"is not a {kind.replace('_', ' ')} (unit {value.units})")
    out = value.to_value(unit).astype(np.float64, copy=False) if value.ndim else float(value.to_value(unit))
    return out


def internal_view(value, kind: str, name: str = "value") -> np.ndarray | float:
    """:func:`to_internal`, without a copy for an array already float64 in the internal unit of ``kind``.

    That array comes back as a view of ``value``'s data (a conversion factor of exactly 1 would only
    copy the same numbers); anything else as :func:`to_internal` converts it. For per-particle
    columns that the caller reads and never writes (the in-memory audit's peak memory). The view
    stays writeable: numba compiles its kernels once, for writeable arrays.
    """
    if is_unyt(value) and value.ndim and value.dtype == np.float64 \
            and value.units == unyt.Unit(INTERNAL.unit(kind)):
        return value.d
    return to_internal(value, kind, name)


def from_internal(value, kind: str) -> unyt.unyt_array | unyt.unyt_quantity:
    """Attach the internal unit of ``kind`` to a float or array (the inverse of :func:`to_internal`).

    Returns a unyt_quantity for a scalar, else a unyt_array.
    """
    unit = INTERNAL.unit(kind)
    if np.ndim(value) == 0:
        return unyt.unyt_quantity(float(value), unit)
    return unyt.unyt_array(np.asarray(value, dtype=np.float64), unit)


_QUANTITY_RE = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*\*?\s*([A-Za-z_][\w*/^() .-]*)?\s*$")


def parse_quantity(text: str, kind: str, name: str = "value") -> unyt.unyt_quantity:
    """Read a number with a unit, as typed on the command line (``"250pc"``, ``"1e5 Msun"``).

    Parameters
    ----------
    text : str
        A number followed by a unit, with or without a space or ``*`` between them.
    kind : str
        The dimension it must have (see :func:`to_internal`).
    name : str
        The option's name, for the error message.

    Returns
    -------
    unyt_quantity

    Raises
    ------
    UnitError
        If the text is not a number with a unit, the unit is unknown, or has the wrong dimension.

    Examples
    --------
    >>> parse_quantity("250pc", "length")
    unyt_quantity(250., 'pc')
    >>> parse_quantity("1e5 Msun", "mass")
    unyt_quantity(100000., 'Msun')
    """
    match = _QUANTITY_RE.match(str(text))
    if not match or not match.group(2):
        raise UnitError(name, text, f"expected a number with a unit of {kind}, e.g. "
                        f"{'250pc' if kind == 'length' else '1e5Msun' if kind == 'mass' else '10' + INTERNAL.unit(kind)}")
    number, unit = float(match.group(1)), match.group(2).strip().replace("^", "**")
    try:
        quantity = unyt.unyt_quantity(number, unit)
    except Exception:  # unyt raises several types for unknown symbols
        raise UnitError(name, text, f"unknown unit {unit!r}") from None
    if quantity.units.dimensions != _dimension_of_kind(kind):
        raise UnitError(name, text, f"{unit!r} is not a unit of {kind.replace('_', ' ')}")
    return quantity


def nH_to_density(nH, X_H: float = X_H) -> unyt.unyt_array:
    """Mass density of gas with hydrogen number density ``nH``: rho = n_H m_H / X_H (sec. 2.1).

    Parameters
    ----------
    nH : unyt_array or unyt_quantity, number density
    X_H : float
        Hydrogen mass fraction (default :data:`X_H`, 0.74 as in the paper).

    Returns
    -------
    unyt_array, mass density in g/cm^3
        A unyt_quantity for a scalar ``nH``. :func:`density_to_nH` is the inverse.
    """
    n = to_internal(nH, "number_density", "nH")
    return unyt.unyt_array(np.asarray(n) * M_H_G / X_H, "g/cm**3") if np.ndim(n) else \
        unyt.unyt_quantity(n * M_H_G / X_H, "g/cm**3")


def density_to_nH(density, X_H: float = X_H) -> unyt.unyt_array:
    """Hydrogen number density of gas of mass density ``density``: n_H = X_H rho / m_H.

    The inverse of :func:`nH_to_density`, with the same ``X_H`` (hydrogen mass fraction).

    Returns
    -------
    unyt_array, number density in cm^-3
        A unyt_quantity for a scalar ``density`` (any unit of mass density).
    """
    rho = np.asarray(to_internal(density, "density", "density"))
    n = rho * X_H / M_H_MSUN / PC_CM**3
    return from_internal(n, "number_density")


def sound_speed(T, mu: float = MU, gamma: float = GAMMA) -> unyt.unyt_array:
    """Adiabatic sound speed c_s = sqrt(gamma k_B T / (mu m_H)) (Ploeckinger et al. 2023, eq. A12).

    Parameters
    ----------
    T : unyt_array, temperature
    mu, gamma : float
        Mean molecular weight and adiabatic index.

    Returns
    -------
    unyt_array, velocity in km/s
    """
    temp = np.asarray(to_internal(T, "temperature", "T"))
    cs2 = gamma * K_B_CGS * temp / (mu * M_H_G)  # cm^2/s^2
    out = np.sqrt(cs2) / 1e5
    return unyt.unyt_quantity(float(out), "km/s") if out.ndim == 0 else unyt.unyt_array(out, "km/s")


def temperature_from_sound_speed(c_s, mu: float = MU, gamma: float = GAMMA) -> unyt.unyt_array:
    """Temperature whose adiabatic sound speed is ``c_s`` (inverse of :func:`sound_speed`).

    Returns
    -------
    unyt_array, temperature in K
    """
    v = np.asarray(to_internal(c_s, "velocity", "c_s")) * (PC_CM / 1e5) * 1e5 / MYR_S
    temp = mu * M_H_G * v**2 / (gamma * K_B_CGS)
    return unyt.unyt_quantity(float(temp), "K") if temp.ndim == 0 else unyt.unyt_array(temp, "K")


# --- numbers in sentences ---------------------------------------------------------------------
def format_number(x, digits: int = 3, unit: str | None = None) -> str:
    """``x`` to ``digits`` significant figures as a person writes it, with its unit: the one number format.

    The verdict, the recommendations, the report page and the CLI tables all print numbers with
    it, so "1050" and "2.41e5" never stand beside "1.05e+03" and "2.41e+05". Plain notation from
    0.01 up to 10^max(4, digits) (trailing zeros dropped: 77.5, 0.031, 1050), otherwise a mantissa
    with ``digits`` figures and a short exponent (2.41e5, 1.00e4, 3.10e-5); Python and numpy
    integers in full (a particle count). None, NaN and infinity print as "n/a", without the unit.

    Parameters
    ----------
    x : float, int or None
    digits : int
        Significant figures (>= 1).
    unit : str, optional
        Appended after a space ("Msun", "pc", "cm^-3").

    Examples
    --------
    >>> format_number(2.1e9, unit="Msun"), format_number(1050), format_number(0.031), format_number(None)
    ('2.10e9 Msun', '1050', '0.031', 'n/a')
    >>> format_number(9.3222, 4), format_number(32768), format_number(-3.1e-5), format_number(9999.7)
    ('9.322', '32768', '-3.10e-5', '1.00e4')
    """
    if isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_)):
        text = str(int(x))
    else:
        value = float("nan") if x is None else float(x)
        if not np.isfinite(value):
            return "n/a"
        rounded = float(f"{value:.{digits}g}")
        if rounded == 0:
            text = "0"
        elif 1e-2 <= abs(rounded) < 10.0 ** max(4, digits):
            text = np.format_float_positional(rounded, precision=digits, unique=False, fractional=False, trim="-")
        else:
            mantissa, exponent = f"{value:.{digits - 1}e}".split("e")
            text = f"{mantissa}e{int(exponent)}"
    return f"{text} {unit}" if unit else text
