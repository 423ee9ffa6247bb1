"""The resolution parameters of a run: particle mass, softening, minimum smoothing length.

:class:`Resolution` gathers the numbers the criteria of Ploeckinger et al. (2023) depend on: the
baryon particle mass m_B, the Plummer-equivalent gravitational softening epsilon, the minimum
smoothing length h_min (SWIFT's convention), the SPH resolution parameter eta_res, the kernel and
whether the softening is constant or adaptive. Every field records where its value came from
(``sources``), so a report can say "file metadata", "preset EAGLE (Table 2)" or "command line".

Conventions (Ploeckinger et al. 2023, sec. 2 and 3.2):

- ``h`` is SWIFT's smoothing length (Dehnen & Aly 2012); the kernel support is ``gamma_k h``.
  Codes that store the support (Gadget, EAGLE, GIZMO) must be converted by the reader.
- SWIFT sets ``h_min = h_min_ratio * H_grav / gamma_k`` with the Wendland C2 gravity support
  ``H_grav = 3 epsilon``, i.e. ``h_min = 1.5492 epsilon h_min_ratio`` for Wendland C2.
- The code-agnostic scales of sec. 3.2 are ``l_soft = 1.5 epsilon`` and
  ``l_smooth = gamma_k h``.

Examples
--------
>>> import unyt
>>> res = Resolution.preset("EAGLE")
>>> print(res.particle_mass, res.softening, res.h_min)
1810000.0 Msun 700.0 pc 108.5 pc
>>> round(res.h_min_ratio, 4)          # Table 2 rounds 3 / gamma_k = 1.5492 to 1.55
0.1001
>>> r = Resolution.from_h_min_ratio(1e5 * unyt.Msun, 250 * unyt.pc, 0.2)
>>> print(f"{float(r.h_min):.2f}")     # sec. 4 quotes 77.5 pc
77.46

References
----------
Ploeckinger S., Nobels F. S. J., Schaller M., Schaye J., 2023, MNRAS, 528, 2930.
Dehnen W., Aly H., 2012, MNRAS, 425, 1068.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from typing import Any, Mapping

from .._lazy import lazy_module
from ..errors import InvalidParameterError, UnitError
from ..sph.kernels import get_kernel
from ..units import DEFAULT_ETA, INTERNAL, L_SOFT_PER_EPS, WENDLAND_SUPPORT_PER_EPS, is_unyt, to_internal

__all__ = ["Resolution", "SOFTENING_MODES", "DEFAULT_ETA", "load_presets"]

unyt = lazy_module("unyt")  # imported on the first quantity asked for: the readers build a Resolution without it
# DEFAULT_ETA (SWIFT's default eta_res) is defined in snapcheck.units and re-exported here.

SOFTENING_MODES = ("constant", "adaptive")
"""``constant``: epsilon fixed; ``adaptive``: l_soft follows l_smooth down to the floor epsilon."""


_ARGUMENTS = ("particle_mass", "softening", "h_min", "eta", "kernel", "softening_mode", "name", "sources")
"""The constructor's arguments: what :meth:`Resolution.replace` takes."""

_FIELD_DEFAULTS = {"h_min": None, "eta": DEFAULT_ETA, "kernel": "wendland_c2", "softening_mode": "constant"}


def _number(value: Any, kind: str, name: str) -> float:
    """A scalar quantity as a float in snapcheck's internal unit (pc, Msun); refuse bare numbers (except 0) and arrays."""
    if is_unyt(value) and value.ndim != 0 and value.size != 1:
        raise InvalidParameterError(name, value, "must be a single value, not an array")
    number = to_internal(value, kind, name)  # raises UnitError for bare numbers / wrong dimension
    number = float(number.reshape(())) if hasattr(number, "reshape") else float(number)
    if not math.isfinite(number):
        raise InvalidParameterError(name, value, "must be finite")
    return number


def _quantity(value: float | None, unit: str):
    return None if value is None else unyt.unyt_quantity(value, unit)


class _Internal(float):
    """A number already in snapcheck's internal unit (pc, Msun): how the readers build a Resolution without unyt."""

    __slots__ = ()


def _check_h_min_ratio(value) -> float:
    """SWIFT's ``SPH:h_min_ratio`` as a float; a non-number, NaN or a negative value raises."""
    try:
        ratio = float(value)
    except (TypeError, ValueError):
        raise InvalidParameterError("h_min_ratio", value, "must be a number") from None
    if not (math.isfinite(ratio) and ratio >= 0):
        raise InvalidParameterError("h_min_ratio", value, "must be >= 0")
    return ratio


def _h_min_of_ratio(ratio: float, eps_pc: float, kernel: str) -> float:
    """SWIFT's rule h_min = h_min_ratio x 3 epsilon / gamma_k [pc] (Wendland C2 gravity support 3 epsilon, sec. 3.1)."""
    return ratio * WENDLAND_SUPPORT_PER_EPS * eps_pc / get_kernel(kernel).gamma_k


def _internal(value: Any, kind: str, name: str) -> float:
    if not isinstance(value, _Internal):
        return _number(value, kind, name)
    if not math.isfinite(value):
        raise InvalidParameterError(name, _quantity(float(value), INTERNAL.unit(kind)), "must be finite")
    return float(value)


@dataclass(frozen=True, init=False)
class Resolution:
    """Resolution parameters of a simulation, with the source of each value.

    Parameters
    ----------
    particle_mass : unyt_quantity, mass
        Baryon (gas) particle mass m_B; stored in Msun. Must be positive.
    softening : unyt_quantity, length
        Plummer-equivalent gravitational softening epsilon; stored in pc. For adaptive softening
        this is the floor epsilon_min. Must be positive.
    h_min : unyt_quantity, length, or None
        Minimum smoothing length in SWIFT's convention (h, not the kernel support
        ``gamma_k h``); stored in pc. ``None`` means unknown, 0 means no minimum.
    eta : float
        eta_res, the smoothing length in units of the mean particle separation (eq. 7).
    kernel : str
        SPH kernel, a name accepted by :func:`snapcheck.sph.kernels.get_kernel`; stored under its
        canonical name.
    softening_mode : {"constant", "adaptive"}
        Constant softening, or adaptive (l_soft = l_smooth) down to the floor ``softening``.
    name : str or None
        A label, e.g. the preset's name.
    sources : mapping of str to str
        Where each field's value came from. Fields missing from it are filled in as
        ``"default"`` (value equal to the field's default) or ``"argument"``.

    Attributes
    ----------
    particle_mass_Msun, softening_pc, h_min_pc : float (h_min_pc None when unknown)
        The values as plain numbers, as stored; ``particle_mass``, ``softening`` and ``h_min`` give
        them as unyt quantities.

    Raises
    ------
    UnitError
        A bare number (other than 0 for ``h_min``) or a quantity of the wrong dimension.
    InvalidParameterError
        A non-positive mass or softening, a negative h_min, eta <= 0, an unknown kernel or
        softening mode.

    Examples
    --------
    >>> import unyt
    >>> res = Resolution(1e5 * unyt.Msun, 0.25 * unyt.kpc, h_min=77.5 * unyt.pc)
    >>> res.softening
    unyt_quantity(250., 'pc')
    >>> print(f"{float(res.l_soft):.0f} {float(res.l_smooth_min):.1f}")
    375 150.1
    >>> res.sources["eta"]
    'default'
    >>> Resolution(-1 * unyt.Msun, 250 * unyt.pc)
    Traceback (most recent call last):
    ...
    snapcheck.errors.InvalidParameterError: particle_mass = unyt_quantity(-1., 'Msun'): must be positive
    """

    particle_mass_Msun: float
    softening_pc: float
    h_min_pc: float | None
    eta: float
    kernel: str
    softening_mode: str
    name: str | None
    sources: Mapping[str, str]

    def __init__(self, particle_mass: unyt.unyt_quantity, softening: unyt.unyt_quantity,
                 h_min: unyt.unyt_quantity | None = None, eta: float = DEFAULT_ETA, kernel: str = "wendland_c2",
                 softening_mode: str = "constant", name: str | None = None, sources: Mapping[str, str] | None = None):
        set_ = object.__setattr__
        mass = _internal(particle_mass, "mass", "particle_mass")
        if not mass > 0:
            raise InvalidParameterError("particle_mass", _quantity(mass, "Msun"), "must be positive")
        eps = _internal(softening, "length", "softening")
        if not eps > 0:
            raise InvalidParameterError("softening", _quantity(eps, "pc"), "must be positive")
        h = None
        if h_min is not None:
            h = _internal(h_min, "length", "h_min")
            if h < 0:
                raise InvalidParameterError("h_min", _quantity(h, "pc"), "must be >= 0 (0 means no minimum)")
        if is_unyt(eta) and not eta.units.is_dimensionless:
            raise UnitError("eta", eta, "must be a plain number (eta_res is dimensionless)")
        try:
            eta_value = float(eta)
        except (TypeError, ValueError):
            raise InvalidParameterError("eta", eta, "must be a number") from None
        if not (math.isfinite(eta_value) and eta_value > 0):
            raise InvalidParameterError("eta", eta, "must be positive")
        kernel_name = get_kernel(kernel).name
        mode = str(softening_mode).strip().lower()
        if mode not in SOFTENING_MODES:
            raise InvalidParameterError("softening_mode", softening_mode,
                                        f"unknown softening mode; known: {', '.join(SOFTENING_MODES)}")
        set_(self, "particle_mass_Msun", mass)
        set_(self, "softening_pc", eps)
        set_(self, "h_min_pc", h)
        set_(self, "eta", eta_value)
        set_(self, "kernel", kernel_name)
        set_(self, "softening_mode", mode)
        set_(self, "name", name)
        given = {str(k): str(v) for k, v in dict(sources or {}).items()}
        values = {"h_min": h, "eta": eta_value, "kernel": kernel_name, "softening_mode": mode}
        for key in ("particle_mass", "softening", "h_min", "eta", "kernel", "softening_mode"):
            if key not in given:
                default = _FIELD_DEFAULTS.get(key, dataclasses.MISSING)
                given[key] = "default" if key in values and values[key] == default else "argument"
        set_(self, "sources", given)

    @classmethod
    def from_values(cls, particle_mass_Msun: float, softening_pc: float, h_min_pc: float | None = None,
                    **kw) -> "Resolution":
        """A Resolution from plain numbers in Msun and pc (what a reader knows), checked as the constructor checks.

        Examples
        --------
        >>> r = Resolution.from_values(1e5, 250.0, 77.5)
        >>> r.particle_mass_Msun, r.softening_pc, r.h_min_pc
        (100000.0, 250.0, 77.5)
        """
        h = None if h_min_pc is None else _Internal(h_min_pc)
        return cls(_Internal(particle_mass_Msun), _Internal(softening_pc), h, **kw)

    @property
    def particle_mass(self) -> unyt.unyt_quantity:
        """Baryon particle mass m_B, unyt_quantity in Msun."""
        return _quantity(self.particle_mass_Msun, "Msun")

    @property
    def softening(self) -> unyt.unyt_quantity:
        """Plummer-equivalent softening epsilon (the floor for adaptive softening), unyt_quantity in pc."""
        return _quantity(self.softening_pc, "pc")

    @property
    def h_min(self) -> unyt.unyt_quantity | None:
        """Minimum smoothing length (SWIFT's h), unyt_quantity in pc; None when unknown, 0 for no minimum."""
        return _quantity(self.h_min_pc, "pc")

    # -- alternative constructors -------------------------------------------------------------
    @classmethod
    def from_h_min_ratio(cls, particle_mass, softening, h_min_ratio: float, **kw) -> "Resolution":
        """Build a Resolution from SWIFT's ``h_min_ratio`` parameter.

        SWIFT sets ``h_min = h_min_ratio * 3 epsilon / gamma_k``: the ratio is taken of the
        Wendland C2 gravity support ``H = 3 epsilon`` and converted to the SPH kernel's h
        (Ploeckinger et al. 2023, sec. 3.1; ``h_min = 1.5492 epsilon h_min_ratio`` for C2).

        Parameters
        ----------
        particle_mass : unyt_quantity, mass
        softening : unyt_quantity, length
            Plummer-equivalent epsilon.
        h_min_ratio : float
            SWIFT's ``SPH:h_min_ratio``, >= 0.
        **kw
            Other :class:`Resolution` fields (``kernel``, ``eta``, ``sources``...).

        Returns
        -------
        Resolution
            With ``h_min`` [pc] from the ratio; ``sources["h_min"]`` is ``"h_min_ratio = <ratio>"``
            unless ``sources`` gives one.

        Examples
        --------
        >>> import unyt
        >>> r = Resolution.from_h_min_ratio(1.81e6 * unyt.Msun, 700 * unyt.pc, 0.1)
        >>> print(f"{float(r.h_min):.2f} pc")   # Table 2: 108.50 pc (with 1.55 for 3/gamma_k)
        108.44 pc
        """
        ratio = _check_h_min_ratio(h_min_ratio)
        eps = _internal(softening, "length", "softening")
        if not eps > 0:
            raise InvalidParameterError("softening", softening, "must be positive")
        h_min = _h_min_of_ratio(ratio, eps, kw.get("kernel", "wendland_c2"))
        sources = dict(kw.pop("sources", {}) or {})
        sources.setdefault("h_min", f"h_min_ratio = {ratio:g}")
        return cls(particle_mass, _Internal(eps), h_min=_Internal(h_min), sources=sources, **kw)

    @classmethod
    def preset(cls, name: str) -> "Resolution":
        """The resolution parameters of a run from the paper's literature table.

        Parameters
        ----------
        name : str
            A preset name, case-insensitive (see :meth:`presets`).

        Returns
        -------
        Resolution
            With ``name`` set and every source naming the preset and the paper's table/section.

        Raises
        ------
        InvalidParameterError
            For an unknown name; the message lists the known ones.

        Examples
        --------
        >>> r = Resolution.preset("tng50")
        >>> r.softening_mode, float(r.l_soft)     # l_soft,min = 108 pc (sec. 3.2.1.2)
        ('adaptive', 108.0)
        >>> r.sources["softening"]
        'preset TNG50 (sec. 3.2.1.2, Fig. 6)'
        """
        table = load_presets()
        key = str(name).strip().upper().replace("_", "-").replace(" ", "-")
        if key not in table:
            raise InvalidParameterError("preset", name, f"unknown preset; known: {', '.join(table)}")
        row = table[key]
        source = f"preset {key} ({row['reference']})"
        h_min_text = row["h_min_pc"].strip()
        if h_min_text:
            h_min = float(h_min_text)
        else:
            gamma_k = get_kernel(row["kernel"]).gamma_k
            h_min = float(row["h_min_ratio"]) * WENDLAND_SUPPORT_PER_EPS * float(row["softening_pc"]) / gamma_k
        fields = ("particle_mass", "softening", "h_min", "eta", "kernel", "softening_mode")
        return cls(
            particle_mass=_Internal(float(row["particle_mass_Msun"])),
            softening=_Internal(float(row["softening_pc"])),
            h_min=_Internal(h_min),
            eta=float(row["eta"]),
            kernel=row["kernel"],
            softening_mode=row["softening_mode"],
            name=key,
            sources={f: source for f in fields},
        )

    @staticmethod
    def presets() -> tuple[str, ...]:
        """The names of the packaged presets, in table order.

        Examples
        --------
        >>> Resolution.presets()[:3]
        ('EAGLE', 'EAGLE-HIGH-RES', 'APOSTLE-L1')
        """
        return tuple(load_presets())

    # -- derived scales ------------------------------------------------------------------------
    @property
    def gamma_k(self) -> float:
        """Kernel support over SWIFT's h for the SPH kernel (1.936492 for Wendland C2)."""
        return get_kernel(self.kernel).gamma_k

    @property
    def h_min_ratio(self) -> float | None:
        """SWIFT's ``h_min_ratio = gamma_k h_min / (3 epsilon)``; None when h_min is unknown."""
        if self.h_min_pc is None:
            return None
        return self.h_min_pc * self.gamma_k / (WENDLAND_SUPPORT_PER_EPS * self.softening_pc)

    @property
    def l_soft(self) -> unyt.unyt_quantity:
        """Gravitational softening scale l_soft = 1.5 epsilon, in pc (sec. 3.2).

        For adaptive softening this is the floor l_soft,min.
        """
        return _quantity(L_SOFT_PER_EPS * self.softening_pc, "pc")

    @property
    def l_smooth_min(self) -> unyt.unyt_quantity | None:
        """Minimum kernel support l_smooth,min = gamma_k h_min, in pc (sec. 3.2); None if unknown."""
        if self.h_min_pc is None:
            return None
        return _quantity(self.gamma_k * self.h_min_pc, "pc")

    @property
    def H_grav(self) -> unyt.unyt_quantity:
        """Support of the Wendland C2 gravity kernel, H = 3 epsilon, in pc (Appendix A.2)."""
        return _quantity(WENDLAND_SUPPORT_PER_EPS * self.softening_pc, "pc")

    # -- copies and serialisation -------------------------------------------------------------
    def replace(self, source: str = "command line", **changes) -> "Resolution":
        """Return a copy with some fields changed, recording ``source`` for each changed field.

        Parameters
        ----------
        source : str
            Where the new values come from (``"command line"``, ``"file: ..."``).
        **changes
            New field values; ``h_min_ratio=`` is accepted too and converted to ``h_min``
            (SWIFT's rule, with the new or current softening and kernel).

        Returns
        -------
        Resolution
            A new object (a Resolution is frozen); the fields not in ``changes`` keep their values and sources.

        Examples
        --------
        >>> import unyt
        >>> r = Resolution.preset("EAGLE").replace(h_min=0 * unyt.pc)
        >>> float(r.h_min), r.sources["h_min"], r.name
        (0.0, 'command line', 'EAGLE')
        """
        unknown = set(changes) - set(_ARGUMENTS) - {"h_min_ratio"}
        if unknown:
            raise InvalidParameterError("replace", sorted(unknown), "unknown Resolution field(s)")
        if "h_min_ratio" in changes:
            if "h_min" in changes:
                raise InvalidParameterError("h_min_ratio", changes["h_min_ratio"],
                                            "give h_min or h_min_ratio, not both")
            ratio = changes.pop("h_min_ratio")
            if ratio is None:
                changes["h_min"] = None
            else:
                ratio = _check_h_min_ratio(ratio)
                eps = _internal(changes.get("softening", _Internal(self.softening_pc)), "length", "softening")
                changes["h_min"] = _Internal(_h_min_of_ratio(ratio, eps, changes.get("kernel", self.kernel)))
        sources = dict(self.sources)
        for key in changes:
            if key not in ("sources", "name"):
                sources[key] = source
        if "sources" in changes:
            sources.update(changes.pop("sources") or {})
        current = {"particle_mass": _Internal(self.particle_mass_Msun), "softening": _Internal(self.softening_pc),
                   "h_min": None if self.h_min_pc is None else _Internal(self.h_min_pc), "eta": self.eta,
                   "kernel": self.kernel, "softening_mode": self.softening_mode, "name": self.name}
        return Resolution(**{**current, **changes, "sources": sources})

    def to_dict(self) -> dict:
        """A JSON-ready dict (the ``resolution`` entry of summary.json).

        Returns
        -------
        dict
            Keys ``particle_mass_Msun``, ``softening_pc``, ``h_min_pc`` (None if unknown),
            ``h_min_ratio`` (None if unknown), ``eta``, ``kernel``, ``softening_mode``, ``source``
            (field -> where it came from) and ``name``.

        Examples
        --------
        >>> d = Resolution.preset("EAGLE").to_dict()
        >>> d["particle_mass_Msun"], d["softening_pc"], d["h_min_pc"], d["kernel"]
        (1810000.0, 700.0, 108.5, 'wendland_c2')
        """
        return {
            "particle_mass_Msun": self.particle_mass_Msun,
            "softening_pc": self.softening_pc,
            "h_min_pc": self.h_min_pc,
            "h_min_ratio": self.h_min_ratio,
            "eta": self.eta,
            "kernel": self.kernel,
            "softening_mode": self.softening_mode,
            "source": dict(self.sources),
            "name": self.name,
        }

    def __hash__(self) -> int:
        return hash((self.particle_mass_Msun, self.softening_pc, self.h_min_pc, self.eta, self.kernel,
                     self.softening_mode, self.name))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Resolution):
            return NotImplemented
        return self.to_dict() == other.to_dict()


@lru_cache(maxsize=1)
def load_presets() -> dict[str, dict[str, str]]:
    """Read the packaged preset table ``snapcheck/data/presets.csv`` once (cached).

    Returns
    -------
    dict
        Upper-case preset name -> the table's row (strings, units in the column names:
        particle_mass_Msun, softening_pc, h_min_pc, h_min_ratio, eta, kernel, softening_mode,
        reference, note).
    """
    text = resources.files("snapcheck").joinpath("data", "presets.csv").read_text(encoding="utf-8")
    lines = [line for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")]
    rows = csv.DictReader(lines)
    return {row["name"].strip().upper(): row for row in rows}
