"""Temperatures from internal energy with each code's own mean molecular weight mu.

SWIFT (``src/hydro_properties.c``, ``hydro_props_init``; ``cooling_get_temperature`` in
``src/cooling/const_lambda/cooling.h`` and ``src/cooling/none/cooling.h``)::

    T/mu = (gamma - 1) u m_p / k_B
    T = mu_ionised T/mu   if T/mu > (T_tr + 1) / mu_ionised,   mu_ionised = 4 / (8 - 5 (1 - X_H))
    T = mu_neutral T/mu   if T/mu < (T_tr - 1) / mu_neutral,   mu_neutral = 4 / (1 + 3 X_H)
    T = T_tr              otherwise (T_tr: SPH:H_ionization_temperature, default 1e4 K)

with m_p and k_B from the file's ``/PhysicalConstants/CGS``. Gadget-family codes
(GADGET-4 ``src/cooling_sfr/cooling.cc``, ``convert_u_to_temp``): ``mu = (1 + 4 y) / (1 + y + n_e)``
with ``y = (1 - X_H) / (4 X_H)``, i.e. ``mu = 4 / (1 + 3 X_H + 4 X_H n_e)``, n_e the
``ElectronAbundance``; without it the neutral ``mu = 4 / (1 + 3 X_H)`` (n_e = 0), stated as such.
X_H defaults to GADGET's ``HYDROGEN_MASSFRAC`` = 0.76 and m_p, k_B to GADGET's ``PROTONMASS``
and ``BOLTZMANN`` (``src/data/constants.h``) when the file records none.
"""

from __future__ import annotations

import numpy as np

__all__ = ["GADGET_CONSTANTS", "gadget_mu_recipe", "temperature_from_internal_energy", "mu_description"]

GADGET_CONSTANTS = {"hydrogen_mass_fraction": 0.76, "proton_mass_g": 1.67262178e-24, "boltzmann_cgs": 1.38065e-16}
"""GADGET-4 ``src/data/constants.h``: ``HYDROGEN_MASSFRAC``, ``PROTONMASS``, ``BOLTZMANN`` (cgs)."""


def gadget_mu_recipe(code: str, x_h: float | None, x_h_source: str | None) -> dict:
    """The mean-molecular-weight recipe of a Gadget-family file (for ``metadata.derivations["mu"]``)."""
    x = GADGET_CONSTANTS["hydrogen_mass_fraction"] if x_h is None else float(x_h)
    src = x_h_source or "GADGET's HYDROGEN_MASSFRAC 0.76 (src/data/constants.h; the file records none)"
    return {"code": code, "hydrogen_mass_fraction": x, "hydrogen_mass_fraction_source": src,
            "proton_mass_g": GADGET_CONSTANTS["proton_mass_g"], "boltzmann_cgs": GADGET_CONSTANTS["boltzmann_cgs"],
            "neutral": 4.0 / (1.0 + 3.0 * x),
            "constants_source": "GADGET's PROTONMASS and BOLTZMANN (src/data/constants.h)"}


def mu_description(recipe: dict, electron_abundances: bool) -> str:
    """One line saying which mu a temperature derivation uses and where it comes from."""
    if recipe.get("code") == "SWIFT":
        return recipe["description"]
    x = recipe["hydrogen_mass_fraction"]
    if electron_abundances:
        return (f"mu = 4 / (1 + 3 X_H + 4 X_H n_e) from electron_abundances (GADGET-4 cooling.cc), "
                f"X_H = {x:g} ({recipe['hydrogen_mass_fraction_source']}); m_p, k_B: {recipe['constants_source']}")
    return (f"neutral mu = 4 / (1 + 3 X_H) = {recipe['neutral']:.4f} (no ElectronAbundance in the file: n_e = 0 "
            f"assumed), X_H = {x:g} ({recipe['hydrogen_mass_fraction_source']}); m_p, k_B: {recipe['constants_source']}")


def temperature_from_internal_energy(u_cgs, recipe: dict, *, gamma: float = 5.0 / 3.0, isothermal: bool = False,
                                     electron_abundances=None, x_h=None) -> np.ndarray:
    """Temperature (K) from the physical specific internal energy as the code that wrote the file does.

    Parameters
    ----------
    u_cgs : array_like
        Physical specific internal energy, erg/g (cm^2/s^2).
    recipe : dict
        ``metadata.derivations["mu"]`` (see the module docstring for each code's definition).
    gamma : float
        Adiabatic index.
    isothermal : bool
        Gadget's ``ISOTHERM_EQS``: T = mu m_p u / k_B (no gamma - 1).
    electron_abundances : array_like, optional
        Gadget's ``ElectronAbundance`` n_e per hydrogen atom.
    x_h : float or array_like, optional
        Gadget family: per-particle hydrogen mass fractions, instead of the recipe's.

    Returns
    -------
    numpy.ndarray
        Temperatures in K.
    """
    u = np.asarray(u_cgs, dtype=np.float64)
    factor = 1.0 if isothermal else gamma - 1.0
    t_over_mu = factor * u * recipe["proton_mass_g"] / recipe["boltzmann_cgs"]
    if recipe.get("code") == "SWIFT":
        t_tr, mu_n, mu_i = recipe["transition_K"], recipe["neutral"], recipe["ionised"]
        return np.where(t_over_mu > (t_tr + 1.0) / mu_i, t_over_mu * mu_i,
                        np.where(t_over_mu < (t_tr - 1.0) / mu_n, t_over_mu * mu_n, t_tr))
    x = recipe["hydrogen_mass_fraction"] if x_h is None else np.asarray(x_h, dtype=np.float64)
    n_e = 0.0 if electron_abundances is None else np.asarray(electron_abundances, dtype=np.float64)
    return t_over_mu * 4.0 / (1.0 + 3.0 * x + 4.0 * x * n_e)
