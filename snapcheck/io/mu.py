"""Temperatures from internal energy with each code's own mean molecular weight mu: one class per code.

SWIFT (``src/hydro_properties.c``, ``hydro_props_init``; ``cooling_get_temperature`` in
``src/cooling/const_lambda/cooling.h`` and ``src/cooling/none/cooling.h``), :class:`SwiftMu`::

    T/mu = (gamma - 1) u m_p / k_B
    T = mu_ionised T/mu   if T/mu > (T_tr + 1) / mu_ionised,   mu_ionised = 4 / (8 - 5 (1 - X_H))
    T = mu_neutral T/mu   if T/mu < (T_tr - 1) / mu_neutral,   mu_neutral = 4 / (1 + 3 X_H)
    T = T_tr              otherwise (T_tr: SPH:H_ionization_temperature, default 1e4 K)

with m_p and k_B from the file's ``/PhysicalConstants/CGS``. Gadget-family codes
(GADGET-4 ``src/cooling_sfr/cooling.cc``, ``convert_u_to_temp``), :class:`GadgetMu`:
``mu = (1 + 4 y) / (1 + y + n_e)`` with ``y = (1 - X_H) / (4 X_H)``, i.e.
``mu = 4 / (1 + 3 X_H + 4 X_H n_e)``, n_e the ``ElectronAbundance``; without it the neutral
``mu = 4 / (1 + 3 X_H)`` (n_e = 0), stated as such. m_p and k_B are GADGET's ``PROTONMASS`` and
``BOLTZMANN`` (``src/data/constants.h``).

This module is also the one home of the codes' composition defaults: SWIFT's X_H = 1 - 0.248
and ionisation temperature, GADGET's ``HYDROGEN_MASSFRAC`` = 0.76. The readers decide each
snapshot's X_H from the file or these defaults (``Snapshot.hydrogen_mass_fraction`` and its
source); every other module takes that value. The objects are frozen and picklable: they travel
inside a snapshot's metadata to Dask workers.

Examples
--------
>>> mu = GadgetMu("Gadget-4", 0.76, "GADGET-4's HYDROGEN_MASSFRAC 0.76")
>>> round(mu.neutral, 4), round(float(mu.temperatures([1e12])[0]), 2)
(1.2195, 9849.38)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

__all__ = ["MeanMolecularWeight", "SwiftMu", "GadgetMu", "swift_mu", "SWIFT_PRIMORDIAL_HE_FRACTION",
           "SWIFT_DEFAULT_X_H", "SWIFT_DEFAULT_H_IONIZATION_K", "GADGET_X_H", "GADGET_PROTON_MASS_G",
           "GADGET_BOLTZMANN_CGS"]

SWIFT_PRIMORDIAL_HE_FRACTION = 0.248
"""SWIFT's ``const_primordial_He_fraction_cgs`` (``src/physical_constants_cgs.h`` L144)."""

SWIFT_DEFAULT_X_H = 1.0 - SWIFT_PRIMORDIAL_HE_FRACTION
"""SWIFT's default hydrogen mass fraction, ``1 - const_primordial_He_fraction`` (``src/hydro_properties.c`` L150-L153)."""

SWIFT_DEFAULT_H_IONIZATION_K = 1e4
"""SWIFT's ``hydro_props_default_H_ionization_temperature`` [K] (``src/hydro_properties.c``)."""

GADGET_X_H = 0.76
"""GADGET's ``HYDROGEN_MASSFRAC`` (Gadget2/allvars.h L57, GADGET-4 src/data/constants.h, GIZMO allvars.h L1101)."""

GADGET_PROTON_MASS_G = 1.67262178e-24
"""GADGET-4's ``PROTONMASS`` [g] (``src/data/constants.h``)."""

GADGET_BOLTZMANN_CGS = 1.38065e-16
"""GADGET-4's ``BOLTZMANN`` [erg/K] (``src/data/constants.h``)."""


def swift_mu(x_h: float) -> tuple[float, float]:
    """SWIFT's neutral and fully ionised mean molecular weights for hydrogen mass fraction ``x_h``.

    As ``hydro_props_init`` in SWIFT's ``src/hydro_properties.c``: ``mu_neutral = 4 / (1 + 3 X_H)``
    and ``mu_ionised = 4 / (8 - 5 (1 - X_H))``.

    Examples
    --------
    >>> [round(m, 4) for m in swift_mu(0.752)]
    [1.2285, 0.5917]
    """
    return 4.0 / (1.0 + 3.0 * x_h), 4.0 / (8.0 - 5.0 * (1.0 - x_h))


class MeanMolecularWeight:
    """What every code's mu offers: temperatures from internal energy and one line saying how.

    Attributes (of every subclass): ``code``, ``hydrogen_mass_fraction`` (the snapshot's one X_H),
    ``proton_mass_g`` [g] and ``boltzmann_cgs`` [erg/K] with their ``constants_source``, and
    ``per_particle`` (whether a particle's own ``ElectronAbundance`` and X_H enter its mu).
    """

    code: str
    hydrogen_mass_fraction: float
    proton_mass_g: float
    boltzmann_cgs: float
    constants_source: str
    per_particle: ClassVar[bool] = False

    def temperatures(self, u_cgs, *, gamma: float = 5.0 / 3.0, isothermal: bool = False,
                     electron_abundances=None, x_h=None) -> np.ndarray:
        """Temperature [K] from the physical specific internal energy as the code that wrote the file does.

        Parameters
        ----------
        u_cgs : array_like
            Physical specific internal energy, erg/g (cm^2/s^2).
        gamma : float
            Adiabatic index.
        isothermal : bool
            Gadget's ``ISOTHERM_EQS``: T = mu m_p u / k_B (no gamma - 1).
        electron_abundances : array_like, optional
            Gadget's ``ElectronAbundance`` n_e per hydrogen atom (used when :attr:`per_particle`).
        x_h : float or array_like, optional
            Per-particle hydrogen mass fractions instead of :attr:`hydrogen_mass_fraction` (used
            when :attr:`per_particle`).

        Returns
        -------
        numpy.ndarray
            Temperatures in K.
        """
        u = np.asarray(u_cgs, dtype=np.float64)
        factor = 1.0 if isothermal else gamma - 1.0
        return self._from_t_over_mu(factor * u * self.proton_mass_g / self.boltzmann_cgs, electron_abundances, x_h)

    def _from_t_over_mu(self, t_over_mu, electron_abundances, x_h) -> np.ndarray:
        raise NotImplementedError

    def description(self, electron_abundances: bool = False) -> str:
        """One line: which mu a temperature uses and where its X_H, m_p and k_B come from."""
        raise NotImplementedError


@dataclass(frozen=True)
class SwiftMu(MeanMolecularWeight):
    """SWIFT's mu: neutral below, ionised above the hydrogen ionisation temperature ``transition_K`` [K].

    The same mu for every particle (SWIFT's ``cooling_get_temperature`` of the ``none`` and
    ``const_lambda`` cooling); ``electron_abundances`` and per-particle ``x_h`` are ignored.
    """

    hydrogen_mass_fraction: float
    transition_K: float
    transition_source: str
    proton_mass_g: float
    boltzmann_cgs: float
    constants_source: str
    code: ClassVar[str] = "SWIFT"

    @property
    def neutral(self) -> float:
        """mu_neutral = 4 / (1 + 3 X_H)."""
        return swift_mu(self.hydrogen_mass_fraction)[0]

    @property
    def ionised(self) -> float:
        """mu_ionised = 4 / (8 - 5 (1 - X_H))."""
        return swift_mu(self.hydrogen_mass_fraction)[1]

    def _from_t_over_mu(self, t_over_mu, electron_abundances, x_h) -> np.ndarray:
        t_tr, mu_n, mu_i = self.transition_K, self.neutral, self.ionised
        return np.where(t_over_mu > (t_tr + 1.0) / mu_i, t_over_mu * mu_i,
                        np.where(t_over_mu < (t_tr - 1.0) / mu_n, t_over_mu * mu_n, t_tr))

    def description(self, electron_abundances: bool = False) -> str:
        """SWIFT's neutral and ionised mu, the transition temperature and the constants' source."""
        return (f"SWIFT's mu (src/hydro_properties.c, cooling_get_temperature): neutral 4/(1+3 X_H) = "
                f"{self.neutral:.4f}, ionised 4/(8-5(1-X_H)) = {self.ionised:.4f} with X_H = "
                f"{self.hydrogen_mass_fraction:g}; T = T_tr = {self.transition_K:g} K ({self.transition_source}) in "
                f"between; m_p from {self.constants_source}")


@dataclass(frozen=True)
class GadgetMu(MeanMolecularWeight):
    """The Gadget family's mu = 4 / (1 + 3 X_H + 4 X_H n_e), per particle (GADGET-4 ``cooling.cc``).

    ``code`` is the flavour (``"Gadget-2"``, ``"Gadget-4"``, ``"EAGLE"``, ``"GIZMO"``, ``"Arepo"``);
    ``hydrogen_mass_fraction_source`` says where the file's X_H comes from.
    """

    code: str
    hydrogen_mass_fraction: float
    hydrogen_mass_fraction_source: str
    proton_mass_g: float = GADGET_PROTON_MASS_G
    boltzmann_cgs: float = GADGET_BOLTZMANN_CGS
    constants_source: str = "GADGET's PROTONMASS and BOLTZMANN (src/data/constants.h)"
    per_particle: ClassVar[bool] = True

    @property
    def neutral(self) -> float:
        """The neutral mu = 4 / (1 + 3 X_H) (n_e = 0)."""
        return 4.0 / (1.0 + 3.0 * self.hydrogen_mass_fraction)

    def _from_t_over_mu(self, t_over_mu, electron_abundances, x_h) -> np.ndarray:
        x = self.hydrogen_mass_fraction if x_h is None else np.asarray(x_h, dtype=np.float64)
        n_e = 0.0 if electron_abundances is None else np.asarray(electron_abundances, dtype=np.float64)
        return t_over_mu * 4.0 / (1.0 + 3.0 * x + 4.0 * x * n_e)

    def description(self, electron_abundances: bool = False) -> str:
        """The mu from ``ElectronAbundance`` when the file has it, else the neutral mu (n_e = 0), with X_H's source."""
        x, src = self.hydrogen_mass_fraction, self.hydrogen_mass_fraction_source
        if electron_abundances:
            return (f"mu = 4 / (1 + 3 X_H + 4 X_H n_e) from electron_abundances (GADGET-4 cooling.cc), "
                    f"X_H = {x:g} ({src}); m_p, k_B: {self.constants_source}")
        return (f"neutral mu = 4 / (1 + 3 X_H) = {self.neutral:.4f} (no ElectronAbundance in the file: n_e = 0 "
                f"assumed), X_H = {x:g} ({src}); m_p, k_B: {self.constants_source}")
