"""A run's minimum smoothing length in the code's own parameter, and the one recommendation for it.

The criteria of Ploeckinger et al. (2023) are written in physical lengths: h_min must stay below
the smoothing length at the highest density the run should resolve, ``h_min <= h(n_sim,max)``
(eqs. 11/15). A user sets something else: a number in the parameter file that each code turns
into a minimum kernel support, proportional to the gravitational softening in effect at that time.
This module holds those conventions and turns eq. (11) into a bound on the parameter itself. No I/O.

The codes' rules (h is SWIFT's smoothing length, the kernel support is ``gamma_k h``; epsilon the
Plummer-equivalent softening; a the scale factor)
----------------------------------------------------------------------------------------------
SWIFT (``SPH:h_min_ratio``, default 0)
    ``h_min = h_min_ratio x epsilon_baryon_cur / kernel_gamma`` (``hydro_props_update``,
    src/hydro_properties.c:405 of SWIFTSIM/SWIFT 8a8f0d7), where ``epsilon_baryon_cur`` is the
    gravity kernel support, 3 x the Plummer-equivalent softening (src/gravity_properties.c:291-305,
    ``kernel_gravity_softening_plummer_equivalent`` = 3 for Wendland C2 in src/kernel_gravity.h:36),
    and the softening is ``min(a eps_comoving, eps_max_physical)`` (the same lines). Physical:
    ``h_min = h_min_ratio x 3 epsilon(a) / gamma_k`` = 1.5492 epsilon h_min_ratio for Wendland C2.
GADGET-2 (``MinGasHsmlFractional``)
    ``MinGasHsml = MinGasHsmlFractional x ForceSoftening[0]`` with ``ForceSoftening = 2.8 x
    SofteningTable``, the softening again ``min(SofteningGas, SofteningGasMaxPhys / a)`` comoving
    (``set_softenings``, Gadget2/gravtree.c:454-504 of sfebruary/Gadget-2.0.7 bddc4a8); the support
    is clamped at it (Gadget2/density.c:385). Physical: ``h_min = frac x 2.8 epsilon(a) / gamma_k``.
GIZMO (``MinGasHsmlFractional``, alias ``Minimum_Gas_KernelSize_RelativetoSoftening``)
    ``MinHsml = MinGasHsmlFractional x ForceSoftening[0]`` (gravity/gravtree.c:775 of
    pfhopkins/gizmo-public c70c760), ``ForceSoftening = epsilon / KERNEL_FAC_FROM_FORCESOFT_TO_PLUMMER``
    (2.8 for the cubic spline, 3 for Wendland C2: kernel.h:709 and ``kernel_gravity``), never below
    ``5e-4 ForceSoftening`` with self-gravity (gravtree.c:777); the kernel length is clamped at it
    (predict.c:157, hydro/density.c:619). ``MinHsml`` is derived, not a parameter. GIZMO's default
    is 0 with fixed softening and 1 with adaptive gas softening (begrun.c:2195-2199).
GADGET-4
    no minimum smoothing length: the neighbour iteration of src/sph/density.cc (557-647 of
    weiguangcui/Gadget4 226f62e) brackets Hsml until the neighbour number is within
    ``DesNumNgb +- MaxNumNgbDeviation``, with no lower bound, and src/data/allvars.cc registers no
    such parameter. h_min = 0: the runaway collapse zone of sec. 3.1 cannot occur; nothing to set.
AREPO
    a moving mesh: no smoothing length, no h_min.
writer-made or unknown codes
    the physical h_min itself.

Over a cosmological run the physical softening grows with a until it reaches its maximal physical
value, so h_min(a) is largest at the last output: the parameter that keeps ``h_min(a) <=
h(n_sim,max)`` at every output is the bound at the largest softening of the run's output range.

Adaptive softening (SWIFT since 2024, ``--with-adaptive-softening``, Wendland C2 only)
    the gravity kernel support follows the SPH one, ``H = gamma_k h`` (``gravity_update_softening``,
    src/adaptive_softening.h:59-77), i.e. ``epsilon = gamma_k h / 3``, clamped to
    ``[Gravity:min_adaptive_softening, Gravity:max_adaptive_softening]`` (comoving Plummer-equivalent
    values, src/gravity_properties.c:248-257). h_min still follows ``SPH:h_min_ratio`` and the fixed
    softening parameters. What changes: condition (ii) of the runaway zone uses the softening at
    ``h = h_min``, ``epsilon = clamp(gamma_k h_min / 3)``; eqs. (8)/(9) and (11)/(15) do not depend on
    the softening (sec. 3.1: "Equation 11 does not depend on epsilon") and stay; eq. (13), a minimum
    *constant* softening, does not apply while the softening follows h (sub-kernel collapse is
    suppressed by design, sec. 3.2.2.2), only where it sits at its floor.

References
----------
Ploeckinger S., Nobels F. S. J., Schaller M., Schaye J., 2023, MNRAS, 528, 2930.
Springel V., 2005, MNRAS, 364, 1105 (GADGET-2). Hopkins P. F., 2015, MNRAS, 450, 53 (GIZMO).

Examples
--------
The cold box of fixtures/swift (SWIFT, Wendland C2, m_B = 1e5 Msun, epsilon = 200 pc, h_min_ratio
0.25): h_min = 77.5 pc, and eq. (11) at 1e4 cm^-3 (8.30 pc with the file's X_H = 0.752) needs
h_min_ratio <= 8.30 x 1.9365 / (3 x 200) = 0.02680, printed rounded down:

>>> rule = HMinRule.swift(0.25, kernel="wendland_c2")
>>> run = RunParameters("SWIFT", rule, SofteningRule(max_physical_pc=200.0), particle_mass_Msun=1e5,
...                     kernel="wendland_c2", X_H=0.752)
>>> print(f"{run.h_min_pc():.2f} pc")
77.46 pc
>>> advice = advise(run)
>>> print(advice.headline)
set `SPH:h_min_ratio` <= 0.0267 (h_min <= 8.3 pc)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Mapping

import numpy as np
import unyt

from ..errors import InvalidParameterError
from ..sph.kernels import get_kernel
from ..units import DEFAULT_ETA, X_H, format_number
from . import zones as _zones
from .jeans import WENDLAND_SUPPORT_PER_EPS
from .resolution import Resolution
from .zones import DEFAULT_N_SIM_MAX_CM3

__all__ = [
    "SofteningRule", "AdaptiveSoftening", "HMinRule", "RunParameters", "ParameterAdvice", "advise",
    "zone_rows", "GADGET_SUPPORT_PER_EPS", "GIZMO_KERNEL_FUNCTIONS", "GIZMO_MIN_HSML_FLOOR",
    "DEFAULT_N_SIM_MAX_CM3", "DEFAULT_N_MAX_SUBK_CM3",
]

DEFAULT_N_MAX_SUBK_CM3 = 10.0
"""n_max,subk [cm^-3] of eq. (13) when the user gives none: the paper's reference density."""

GADGET_SUPPORT_PER_EPS = 2.8
"""GADGET-2's (and GIZMO's cubic-spline) gravity kernel support per Plummer epsilon (Gadget2/gravtree.c:500)."""

GIZMO_KERNEL_FUNCTIONS = {
    3: ("cubic_spline", 2.8),
    5: ("quintic_spline", 956.0 / 280.0),
    6: ("wendland_c2", 3.0),
    7: ("wendland_c4", 55.0 / 16.0),
}
"""GIZMO ``KERNEL_FUNCTION`` -> (snapcheck kernel, gravity support per Plummer epsilon).

From kernel.h of pfhopkins/gizmo-public c70c760: the ``KERNEL_FUNCTION == n`` blocks (3 cubic spline,
the default at line 11; 5 quintic spline; 6 Wendland C2; 7 Wendland C4) and
``KERNEL_FAC_FROM_FORCESOFT_TO_PLUMMER = -1 / kernel_gravity(0, 1, 1, -1)`` (line 709), whose u = 0
potential is -2.8, -956/280, -3 and -55/16. The other kernels (1, 2, 4, 8, 9) have no snapcheck kernel."""

GIZMO_MIN_HSML_FLOOR = 5.0e-4
"""GIZMO never lets MinHsml fall below 5 x EPSILON_FOR_TREERND_SUBNODE_SPLITTING (1e-4) x ForceSoftening[0]
with self-gravity (gravity/gravtree.c:777, allvars.h:1047)."""


def _z(a: float) -> float:
    return 1.0 / a - 1.0


def _pc(x: float, digits: int = 3) -> str:
    return format_number(x, digits, "pc")


@dataclass(frozen=True)
class SofteningRule:
    """The physical Plummer-equivalent baryon softening as a function of the scale factor.

    ``epsilon(a) = min(a eps_comoving, eps_max_physical)`` in a cosmological run (SWIFT
    src/gravity_properties.c:291-294, GADGET-2 Gadget2/gravtree.c:458-462, GIZMO gravity/gravtree.c:762,
    GADGET-4 src/gravtree/gravtree_build.cc ``set_softenings``); ``eps_max_physical`` (or the only value
    given) in a non-cosmological one.

    Parameters
    ----------
    comoving_pc : float or None
        Comoving softening [pc]; None in a non-cosmological run.
    max_physical_pc : float or None
        Maximal physical softening [pc].
    source : str
        Where the values come from.

    Examples
    --------
    >>> rule = SofteningRule(comoving_pc=15000.0, max_physical_pc=3000.0)   # fixtures/swift_cosmo
    >>> rule.at(0.1), rule.at(0.25), rule.switch_scale_factor
    (1500.0, 3000.0, 0.2)
    """

    comoving_pc: float | None = None
    max_physical_pc: float | None = None
    source: str = ""

    def __post_init__(self) -> None:
        for name in ("comoving_pc", "max_physical_pc"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise InvalidParameterError(name, value, "must be a positive, finite softening")
        if self.comoving_pc is None and self.max_physical_pc is None:
            raise InvalidParameterError("softening", None, "a comoving or a maximal physical softening is needed")

    @property
    def cosmological(self) -> bool:
        """Whether the softening is comoving (changes with the scale factor)."""
        return self.comoving_pc is not None

    def at(self, a: float = 1.0) -> float:
        """Physical Plummer-equivalent softening [pc] at scale factor ``a``."""
        if self.comoving_pc is None:
            return float(self.max_physical_pc)
        if self.max_physical_pc is None:
            return float(a * self.comoving_pc)
        return float(min(a * self.comoving_pc, self.max_physical_pc))

    @property
    def switch_scale_factor(self) -> float | None:
        """Scale factor where a eps_comoving reaches eps_max_physical (None if not cosmological)."""
        if self.comoving_pc is None or self.max_physical_pc is None:
            return None
        return self.max_physical_pc / self.comoving_pc


@dataclass(frozen=True)
class AdaptiveSoftening:
    """Adaptive gas softening: the gravity kernel support follows the SPH kernel support, within limits.

    SWIFT (``--with-adaptive-softening``): ``H = gamma_k h`` (src/adaptive_softening.h:66), i.e. the
    Plummer-equivalent epsilon = gamma_k h / 3, clamped to ``Gravity:min_adaptive_softening`` and
    ``max_adaptive_softening`` (comoving Plummer-equivalent, src/gravity_properties.c:248-257).
    GIZMO (``ADAPTIVE_GRAVSOFT_FORGAS``): the softening is the kernel length, the fixed softening
    its minimum (gizmo_documentation.md, "MaxHsml").

    Parameters
    ----------
    min_pc : float or None
        Comoving Plummer floor [pc]; None: the run's fixed softening is the floor.
    max_pc : float
        Comoving Plummer ceiling [pc] (SWIFT's default FLT_MAX: infinite).
    source : str
    support_per_eps : float
        Gravity kernel support per Plummer epsilon (3 for Wendland C2).

    Examples
    --------
    >>> ad = AdaptiveSoftening(min_pc=1.0)
    >>> round(ad.softening_at_h(10.0, "wendland_c2"), 4)        # gamma_k h / 3 = 1.9365 x 10 / 3
    6.455
    """

    min_pc: float | None = 0.0
    max_pc: float = math.inf
    source: str = ""
    support_per_eps: float = WENDLAND_SUPPORT_PER_EPS

    def softening_at_h(self, h_pc: float, kernel: str, a: float = 1.0, floor_pc: float = 0.0) -> float:
        """Physical Plummer epsilon [pc] of gas with physical smoothing length ``h_pc`` at scale factor ``a``.

        ``floor_pc`` [pc, physical] is the floor when ``min_pc`` is None.
        """
        eps = get_kernel(kernel).gamma_k * h_pc / self.support_per_eps
        low = floor_pc if self.min_pc is None else a * self.min_pc
        return float(min(max(eps, low), a * self.max_pc))


_KINDS = ("ratio", "physical", "none")


@dataclass(frozen=True)
class HMinRule:
    """How a code turns its parameter into h_min (SWIFT's h convention), proportional to the softening.

    Build it with :meth:`swift`, :meth:`gadget2`, :meth:`gizmo`, :meth:`gadget4` or :meth:`physical`.

    Parameters
    ----------
    code : str
        The code ("SWIFT", "Gadget-2", "GIZMO", "Gadget-4", ...).
    parameter : str or None
        The user's parameter (``"SPH:h_min_ratio"``); None when the code has none.
    value : float or None
        The run's value; for ``kind="physical"`` h_min itself [pc]; None when unknown.
    kind : {"ratio", "physical", "none"}
        ``ratio``: h_min = max(value, floor) x support_per_eps x epsilon / gamma_k; ``physical``:
        h_min = value; ``none``: the code applies no minimum (h_min = 0).
    support_per_eps : float
        Minimum kernel support per unit parameter and per Plummer epsilon (SWIFT 3, GADGET-2 2.8).
    kernel : str
        The SPH kernel (gamma_k converts the support to SWIFT's h).
    floor : float
        Smallest value the code uses whatever the parameter (GIZMO: 5e-4 with self-gravity).
    source : str
        The convention, with the code's file and line.
    """

    code: str
    parameter: str | None
    value: float | None
    kind: str = "ratio"
    support_per_eps: float = WENDLAND_SUPPORT_PER_EPS
    kernel: str = "wendland_c2"
    floor: float = 0.0
    source: str = ""

    def __post_init__(self) -> None:
        if self.kind not in _KINDS:
            raise InvalidParameterError("kind", self.kind, f"must be one of {', '.join(_KINDS)}")
        if self.value is not None and not (math.isfinite(self.value) and self.value >= 0):
            raise InvalidParameterError(self.parameter or "h_min", self.value, "must be >= 0")
        object.__setattr__(self, "kernel", get_kernel(self.kernel).name)

    # -- the codes ------------------------------------------------------------------------------
    @classmethod
    def swift(cls, h_min_ratio: float | None, kernel: str = "wendland_c2") -> "HMinRule":
        """SWIFT's ``SPH:h_min_ratio``: h_min = ratio x 3 epsilon / gamma_k (src/hydro_properties.c:405)."""
        return cls("SWIFT", "SPH:h_min_ratio", h_min_ratio, "ratio", WENDLAND_SUPPORT_PER_EPS, kernel, 0.0,
                   "h_min = h_min_ratio x 3 eps / gamma_k (SWIFT src/hydro_properties.c:405, "
                   "src/gravity_properties.c:303, src/kernel_gravity.h:36)")

    @classmethod
    def gadget2(cls, fraction: float | None, kernel: str = "cubic_spline") -> "HMinRule":
        """GADGET-2's ``MinGasHsmlFractional``: support >= frac x 2.8 epsilon (Gadget2/gravtree.c:503)."""
        return cls("Gadget-2", "MinGasHsmlFractional", fraction, "ratio", GADGET_SUPPORT_PER_EPS, kernel, 0.0,
                   "support >= MinGasHsmlFractional x 2.8 eps (GADGET-2 Gadget2/gravtree.c:500-503, "
                   "Gadget2/density.c:385)")

    @classmethod
    def gizmo(cls, fraction: float | None, kernel_function: int = 3, self_gravity: bool = True) -> "HMinRule":
        """GIZMO's ``MinGasHsmlFractional``: MinHsml = frac x ForceSoftening (gravity/gravtree.c:775-777)."""
        if kernel_function not in GIZMO_KERNEL_FUNCTIONS:
            raise InvalidParameterError("KERNEL_FUNCTION", kernel_function,
                                        f"no snapcheck kernel for GIZMO kernel {kernel_function}; known: "
                                        f"{', '.join(str(k) for k in GIZMO_KERNEL_FUNCTIONS)}")
        kernel, per_eps = GIZMO_KERNEL_FUNCTIONS[kernel_function]
        return cls("GIZMO", "MinGasHsmlFractional", fraction, "ratio", per_eps, kernel,
                   GIZMO_MIN_HSML_FLOOR if self_gravity else 0.0,
                   f"MinHsml = max(MinGasHsmlFractional, {GIZMO_MIN_HSML_FLOOR:g}) x {per_eps:.4g} eps "
                   "(GIZMO gravity/gravtree.c:775-777, kernel.h:709)")

    @classmethod
    def gadget4(cls, kernel: str = "cubic_spline") -> "HMinRule":
        """GADGET-4: no minimum smoothing length (src/sph/density.cc:557-647)."""
        return cls("Gadget-4", None, 0.0, "none", GADGET_SUPPORT_PER_EPS, kernel, 0.0,
                   "GADGET-4 applies no minimum smoothing length (src/sph/density.cc:557-647: the neighbour "
                   "iteration has no lower bound; no such parameter in src/data/allvars.cc)")

    @classmethod
    def physical(cls, h_min_pc: float | None, code: str = "unknown", kernel: str = "wendland_c2") -> "HMinRule":
        """A physical h_min [pc] (SWIFT's h), for writer-made files and codes without a known rule."""
        return cls(code, "h_min", h_min_pc, "physical", WENDLAND_SUPPORT_PER_EPS, kernel, 0.0,
                   "the physical h_min (SWIFT's h convention)")

    # -- evaluation ----------------------------------------------------------------------------
    @property
    def gamma_k(self) -> float:
        """Support over h of the SPH kernel."""
        return get_kernel(self.kernel).gamma_k

    def h_min_pc(self, eps_pc: float, value: float | None = None) -> float:
        """Physical h_min [pc] (SWIFT's h) for softening ``eps_pc`` [pc] and parameter ``value`` (the run's by default)."""
        v = self.value if value is None else value
        if self.kind == "none":
            return 0.0
        if v is None:
            return math.nan
        if self.kind == "physical":
            return float(v)
        return max(float(v), self.floor) * self.support_per_eps * float(eps_pc) / self.gamma_k

    def value_for(self, h_min_pc: float, eps_pc: float) -> float:
        """The parameter that gives h_min = ``h_min_pc`` [pc] at softening ``eps_pc`` (inverse of :meth:`h_min_pc`)."""
        if self.kind == "physical":
            return float(h_min_pc)
        if self.kind == "none":
            return math.nan
        return float(h_min_pc) * self.gamma_k / (self.support_per_eps * float(eps_pc))


@dataclass(frozen=True)
class RunParameters:
    """What a run's parameters say about its resolution over its outputs (a pre-flight, or a snapshot's run).

    Parameters
    ----------
    code : str
    h_min : HMinRule
    softening : SofteningRule
    particle_mass_Msun : float or None
        Baryon particle mass m_B [Msun]; None when unknown (the criteria then cannot be evaluated).
    kernel : str
        SPH kernel.
    eta : float
        eta_res (SWIFT's ``SPH:resolution_eta``; from the neighbour number for GADGET and GIZMO).
    scale_factors : tuple of float
        The run's output scale factors, increasing (cosmological runs); empty otherwise.
    adaptive : AdaptiveSoftening or None
        Adaptive gas softening.
    X_H : float
        Hydrogen mass fraction for n_H.
    sources : mapping
        Where each value comes from (``particle_mass``, ``softening``, ``h_min``, ``kernel``, ``eta``,
        ``outputs``, ``adaptive``).
    notes : tuple of str
    name : str
        The parameter file or snapshot.
    """

    code: str
    h_min: HMinRule
    softening: SofteningRule
    particle_mass_Msun: float | None = None
    kernel: str = "wendland_c2"
    eta: float = DEFAULT_ETA
    scale_factors: tuple = ()
    adaptive: AdaptiveSoftening | None = None
    X_H: float = X_H
    sources: Mapping[str, str] = field(default_factory=dict)
    notes: tuple = ()
    name: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "kernel", get_kernel(self.kernel).name)
        a = tuple(float(x) for x in self.scale_factors)
        if any(not (math.isfinite(x) and 0 < x <= 1.0 + 1e-12) for x in a):
            raise InvalidParameterError("scale_factors", self.scale_factors, "must lie in (0, 1]")
        object.__setattr__(self, "scale_factors", tuple(sorted(a)))
        if self.particle_mass_Msun is not None and not (math.isfinite(self.particle_mass_Msun)
                                                        and self.particle_mass_Msun > 0):
            raise InvalidParameterError("particle_mass", self.particle_mass_Msun, "must be positive")
        object.__setattr__(self, "sources", dict(self.sources or {}))

    @property
    def cosmological(self) -> bool:
        """Whether the softening changes over the run's outputs."""
        return self.softening.cosmological and bool(self.scale_factors)

    @property
    def binding_scale_factor(self) -> float | None:
        """The scale factor from which on the physical softening, hence h_min, is at its largest over the outputs.

        The comoving-to-physical switch when it lies inside the output range, the first output when
        the softening is already at its maximal physical value there, else the last output. None for
        a non-cosmological run.
        """
        if not self.cosmological:
            return None
        first, last = self.scale_factors[0], self.scale_factors[-1]
        switch = self.softening.switch_scale_factor
        if switch is None or switch > last:
            return last
        return max(switch, first)

    @property
    def constant_from_binding(self) -> bool:
        """Whether the softening stays at its largest value from :attr:`binding_scale_factor` to the last output."""
        a = self.binding_scale_factor
        return a is not None and (a < self.scale_factors[-1] or self.softening.switch_scale_factor == a)

    def softening_pc(self, a: float | None = None) -> float:
        """Physical Plummer softening [pc] at ``a`` (default: where it is largest over the outputs)."""
        if a is None:
            a = self.binding_scale_factor or 1.0
        return self.softening.at(a)

    def h_min_pc(self, a: float | None = None) -> float:
        """Physical h_min [pc] in effect at ``a`` (default: where it is largest over the outputs)."""
        return self.h_min.h_min_pc(self.softening_pc(a))

    def zone_softening_pc(self, a: float | None = None) -> float:
        """Plummer softening [pc] inside the runaway zone (h = h_min): the fixed one, or the adaptive at h_min."""
        eps = self.softening_pc(a)
        if self.adaptive is None:
            return eps
        return self.adaptive.softening_at_h(self.h_min_pc(a), self.kernel, 1.0 if a is None else a, eps)

    def resolution(self, a: float | None = None) -> Resolution:
        """The :class:`Resolution` in effect at ``a`` (for the zone: the softening inside it).

        Raises
        ------
        InvalidParameterError
            When the particle mass is unknown.
        """
        if self.particle_mass_Msun is None:
            raise InvalidParameterError("particle_mass", None, "unknown: give it (--particle-mass 1e5Msun)")
        h_min = self.h_min_pc(a)
        where = "" if a is None else f" at z = {format_number(_z(a), 3)}"
        src = dict(self.sources)
        src["softening"] = src.get("softening", "run parameters") + where
        src["h_min"] = self.h_min.source + where
        return Resolution(unyt.unyt_quantity(self.particle_mass_Msun, "Msun"),
                          unyt.unyt_quantity(self.zone_softening_pc(a), "pc"),
                          h_min=unyt.unyt_quantity(h_min if math.isfinite(h_min) else 0.0, "pc"),
                          eta=self.eta, kernel=self.kernel, name=self.name or None,
                          sources={k: v for k, v in src.items() if k in ("particle_mass", "softening", "h_min",
                                                                         "eta", "kernel")})

    def with_particle_mass(self, particle_mass_Msun: float, source: str) -> "RunParameters":
        """A copy with the particle mass set."""
        return replace(self, particle_mass_Msun=float(particle_mass_Msun),
                       sources={**self.sources, "particle_mass": source})


# ----------------------------------------------------------------------------------------------
# the recommendation
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ParameterAdvice:
    """Eq. (11)/(15) as a bound on the code's own parameter, and the eq. (13) softening check.

    Attributes
    ----------
    code, parameter : str
        The code and its parameter (None when it has none: GADGET-4).
    value, max_value : float or None
        The run's parameter and the largest value with h_min <= h(n_sim,max) at every output.
    h_min_pc, h_min_max_pc : float
        The run's largest h_min over its outputs, and h(n_sim,max) of eq. (7)/(11) [pc].
    n_sim_max_cm3 : float
    at_scale_factor, at_redshift : float or None
        Where h_min is largest (the bound binds), for cosmological runs.
    ok : bool
        ``h_min_pc <= h_min_max_pc``.
    headline : str
        "set `SPH:h_min_ratio` <= 0.0267 (h_min <= 8.3 pc)"; for a code without an h_min, what that means.
    softening_pc, softening_min_subk_pc, n_max_subk_cm3 : float
        The softening where h_min binds, eq. (13)'s minimum constant softening up to n_max,subk.
    softening_ok : bool or None
        None when eq. (13) does not apply (adaptive softening).
    sentences : tuple of str
        The headline's explanation and the softening check, one sentence each.
    """

    code: str
    parameter: str | None
    value: float | None
    max_value: float | None
    h_min_pc: float
    h_min_max_pc: float
    n_sim_max_cm3: float
    at_scale_factor: float | None
    at_redshift: float | None
    ok: bool
    headline: str
    softening_pc: float
    softening_min_subk_pc: float
    n_max_subk_cm3: float
    softening_ok: bool | None
    sentences: tuple = ()

    @property
    def bound(self) -> str:
        """The bound alone: "SPH:h_min_ratio <= 0.0267", "h_min <= 8.3 pc", or "" when there is nothing to set."""
        if self.max_value is None:
            return ""
        if self.parameter == "h_min":
            return f"h_min <= {_pc(self.h_min_max_pc)}"
        return f"{self.parameter} <= {_value_text(self.max_value)}"

    def to_dict(self) -> dict:
        """JSON-ready (None for non-finite numbers)."""
        def clean(x):
            return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else x

        return {"code": self.code, "name": self.parameter, "value": clean(self.value),
                "max_value": clean(self.max_value), "h_min_pc": clean(self.h_min_pc),
                "h_min_max_pc": clean(self.h_min_max_pc), "n_sim_max_cm3": self.n_sim_max_cm3,
                "at_scale_factor": clean(self.at_scale_factor), "at_redshift": clean(self.at_redshift),
                "ok": bool(self.ok), "headline": self.headline, "bound": self.bound,
                "softening_pc": clean(self.softening_pc),
                "softening_min_subk_pc": clean(self.softening_min_subk_pc), "n_max_subk_cm3": self.n_max_subk_cm3,
                "softening_ok": self.softening_ok, "sentences": list(self.sentences)}


def _value_text(x: float) -> str:
    """A parameter bound, rounded down to 3 figures so that the value printed is itself safe."""
    if not math.isfinite(x) or x <= 0:
        return format_number(x)
    exponent = math.floor(math.log10(x)) - 2
    return format_number(math.floor(x / 10.0**exponent * (1 + 1e-12)) * 10.0**exponent)


def _where(a: float | None, from_on: bool = False) -> str:
    """" at z = 3", " at z <= 4" (the softening constant from there on), or "" (not cosmological)."""
    if a is None:
        return ""
    return f" at z {'<=' if from_on else '='} {format_number(_z(a), 3)}"


def _softening_check(run: RunParameters, a, eps: float, n_subk: float, X_H: float, where: str):
    """(eps_min,subk [pc], ok or None, sentence) of eq. (13) at the softening where h_min binds."""
    eps_min = float(_zones.min_softening_subk(run.resolution(a), unyt.unyt_quantity(n_subk, "cm**-3"),
                                              X_H=X_H).to_value("pc"))
    n_text = format_number(n_subk, unit="cm^-3")
    if run.adaptive is not None:
        return eps_min, None, (f"adaptive softening: eq. 13 (a minimum constant softening, {_pc(eps_min)} up to "
                               f"{n_text}) applies only where the softening sits at its floor; while it follows h "
                               "sub-kernel collapse is suppressed (sec. 3.2.2.2)")
    if eps >= eps_min:
        return eps_min, True, (f"softening epsilon = {_pc(eps)}{where} >= {_pc(eps_min)}: l_soft = 1.5 epsilon "
                               f"stays above l_smooth for n_H > {n_text}, no sub-kernel fragmentation is induced "
                               "there (eq. 13)")
    return eps_min, False, (f"the softening itself must change: epsilon = {_pc(eps)}{where} < {_pc(eps_min)}, "
                            f"so l_soft < l_smooth and sub-kernel fragmentation (zone D) is possible above "
                            f"{n_text}; eq. 13 needs epsilon >= {_pc(eps_min)}")


def advise(run: RunParameters, n_sim_max_cm3: float = DEFAULT_N_SIM_MAX_CM3,
           n_max_subk_cm3: float = DEFAULT_N_MAX_SUBK_CM3, X_H: float | None = None) -> ParameterAdvice:
    """The one recommendation: the largest value of the code's parameter with h_min <= h(n_sim,max) at every output.

    Parameters
    ----------
    run : RunParameters
        Needs the particle mass.
    n_sim_max_cm3 : float
        n_sim,max of eq. (11) [cm^-3] (default 1e4).
    n_max_subk_cm3 : float
        n_max,subk of eq. (13) [cm^-3] (default 10).
    X_H : float, optional
        Default ``run.X_H``.

    Returns
    -------
    ParameterAdvice

    Raises
    ------
    InvalidParameterError
        When the particle mass is unknown or a density is not positive.

    Notes
    -----
    h(n_sim,max) = eta (X_H m_B / (m_H n_sim,max))^1/3 (eqs. 7, 11, 15) does not depend on the
    softening or the redshift (n_sim,max is a physical density); h_min(a) is proportional to the
    physical softening, largest at :attr:`RunParameters.binding_scale_factor`. The bound on the
    parameter is therefore ``h(n_sim,max) / h_min_per_unit_parameter`` there; the printed value
    is rounded *down* to 3 figures. GIZMO cannot go below its floor (5e-4): when the bound is
    smaller, the softening has to change.
    """
    if run.particle_mass_Msun is None:
        raise InvalidParameterError("particle_mass", None, "unknown: give it (--particle-mass 1e5Msun)")
    for name, n in (("n_sim_max", n_sim_max_cm3), ("n_max_subk", n_max_subk_cm3)):
        if not (math.isfinite(n) and n > 0):
            raise InvalidParameterError(name, n, "must be a positive, finite density")
    x_h = run.X_H if X_H is None else float(X_H)
    a = run.binding_scale_factor
    eps = run.softening_pc(a)
    h_max = float(_zones.max_h_min(unyt.unyt_quantity(run.particle_mass_Msun, "Msun"),
                                   unyt.unyt_quantity(n_sim_max_cm3, "cm**-3"), eta=run.eta, X_H=x_h).to_value("pc"))
    h_now = run.h_min_pc(a)
    rule = run.h_min
    n_text = format_number(n_sim_max_cm3, unit="cm^-3")
    where = _where(a, run.constant_from_binding)
    eps_min, eps_ok, eps_sentence = _softening_check(run, a, eps, n_max_subk_cm3, x_h, where)
    sentences = []
    if rule.kind == "none":
        max_value, ok = None, True
        headline = f"nothing to set: {run.code} applies no minimum smoothing length (h_min = 0)"
        sentences.append(f"{rule.source}: the smoothing length follows the density at any n_H, so the runaway "
                         "collapse zone of sec. 3.1 (n_H > n_H,hmin) cannot occur")
    else:
        max_value = rule.value_for(h_max, eps)
        ok = bool(h_now <= h_max * (1 + 1e-9)) if math.isfinite(h_now) else False
        verb = "keep" if ok else "set"
        if rule.kind == "physical":
            headline = f"{verb} h_min <= {_pc(h_max)}{where}"
        else:
            headline = f"{verb} `{rule.parameter}` <= {_value_text(max_value)} (h_min <= {_pc(h_max)}{where})"
        now = ("unknown" if not math.isfinite(h_now) else
               f"{rule.parameter} = {format_number(rule.value, 4)} gives h_min = {_pc(h_now)}{where}"
               if rule.kind == "ratio" else f"h_min = {_pc(h_now)}")
        verdict = ("small enough" if ok else "too large") if math.isfinite(h_now) else "not known"
        sentences.append(f"{now}: {verdict} for gas up to n_sim,max = {n_text}, where h = {_pc(h_max)} "
                         f"(eqs. 11/15, m_B = {format_number(run.particle_mass_Msun, unit='Msun')})")
        if run.cosmological and rule.kind == "ratio":
            sentences.append(f"h_min grows with the physical softening and is largest{where} (epsilon = {_pc(eps)}), "
                             f"so the bound holds at every output, z = {format_number(_z(run.scale_factors[0]), 3)} "
                             f"to {format_number(_z(run.scale_factors[-1]), 3)}")
        if rule.floor and math.isfinite(max_value) and max_value < rule.floor:
            sentences.append(f"the softening itself must change: {run.code} never lets {rule.parameter} act below "
                             f"{rule.floor:g} ({rule.source}), which gives h_min = "
                             f"{_pc(rule.h_min_pc(eps, rule.floor))} > {_pc(h_max)}; a smaller softening lowers it")
    sentences.append(eps_sentence)
    return ParameterAdvice(run.code, rule.parameter, rule.value, max_value, h_now, h_max, float(n_sim_max_cm3), a,
                           None if a is None else _z(a), ok, headline, eps, eps_min, float(n_max_subk_cm3), eps_ok,
                           tuple(sentences))


def zone_rows(run: RunParameters, scale_factors=None, condition_ii: str = "fit", X_H: float | None = None,
              max_rows: int = 12) -> list:
    """Softening, h_min and the runaway zone at each output (or at a few scale factors of the run).

    Parameters
    ----------
    run : RunParameters
        Needs the particle mass.
    scale_factors : sequence of float, optional
        Default: the run's outputs (at most ``max_rows``: the first, the last, the softening switch
        and log-spaced ones between); one row for a non-cosmological run.
    condition_ii : str
        As for :func:`snapcheck.criteria.runaway_zone`.
    X_H : float, optional

    Returns
    -------
    list of dict
        ``a`` and ``z`` (None when not cosmological), ``softening_pc`` (fixed), ``zone_softening_pc``
        (inside the zone: differs with adaptive softening), ``h_min_pc``, ``n_H_hmin_cm3`` (eq. 8;
        None when infinite), ``T_boundary_at_nH100_K`` (condition ii at 100 cm^-3; 0 when h_min = 0).
    """
    x_h = run.X_H if X_H is None else float(X_H)
    if not run.cosmological:
        points = [None]
    elif scale_factors is not None:
        points = sorted(float(a) for a in scale_factors)
    else:
        a = np.asarray(run.scale_factors)
        if a.size > max_rows:
            grid = np.geomspace(a[0], a[-1], max_rows - 1)
            a = np.unique(np.concatenate([grid, [a[-1]]]))
        points = list(a)
        switch = run.softening.switch_scale_factor
        if switch is not None and points[0] < switch < points[-1]:
            points = sorted({*points, switch})
    rows = []
    for a in points:
        res = run.resolution(a)
        zone = _zones.runaway_zone(res, condition_ii=condition_ii, X_H=x_h)
        n_min = float(zone.nH_min.to_value("cm**-3"))
        rows.append({"a": a, "z": None if a is None else _z(a), "softening_pc": run.softening_pc(a),
                     "zone_softening_pc": float(res.softening.v), "h_min_pc": float(res.h_min.v),
                     "n_H_hmin_cm3": n_min if math.isfinite(n_min) else None,
                     "T_boundary_at_nH100_K": float(zone.T_boundary(unyt.unyt_quantity(100.0, "cm**-3")).v)})
    return rows
