"""The curves of the density-temperature plane of a Resolution, as plain arrays (Figs. 3-8).

:func:`criteria_plane` computes, for one set of resolution parameters, everything the paper draws
in its n_H-T diagrams: the softened Jeans mass on a grid (contours of Fig. 4), the runaway
collapse zone (sec. 3.1), the lines lambda_J,N = l_smooth and lambda_J,s = l_smooth (Figs. 5, 6),
the density where l_soft = l_smooth (Fig. 7), the lines M_J,s = N m_B for N = 1, 10, 100
(Fig. 8), the EAGLE effective equation of state (eq. 12) and the typical ISM phases. It draws
nothing: :func:`snapcheck.report.criteria_plane.draw_criteria_plane` turns the result into a
matplotlib figure.

Examples
--------
>>> from snapcheck.criteria import Resolution
>>> curves = criteria_plane(Resolution.preset("EAGLE"), n_nH=25, n_T=15)
>>> curves.log_M_Js.shape
(15, 25)
>>> round(curves.nH_hmin_cm3, 2)
79.83
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import unyt

from ..units import GAMMA, MU, X_H
from . import zones as _zones
from .jeans import (
    check_method,
    gravity_kernel_name,
    rho_from_nH,
    softened_jeans_length_pc,
)
from .resolution import Resolution

__all__ = ["PlaneCurves", "criteria_plane", "ISM_PHASES", "eagle_eos_temperature"]

ISM_PHASES = {
    "WNM": (0.1, 1.0, 5.0e3, 1.0e4),
    "CNM": (10.0, 100.0, 50.0, 100.0),
    "MC": (1.0e2, 1.0e6, 10.0, 30.0),
}
"""Typical (n_H min, n_H max [cm^-3], T min, T max [K]) of the warm and cold neutral medium and
molecular clouds, drawn as patches in the paper's Figs. 4-7. The paper does not tabulate them; the
values are textbook ranges (e.g. Draine 2011, Table 1.3), with the MC range of Appendix B
(10^2 <~ n_H <~ 10^6 cm^-3, T ~ 20 K)."""

EAGLE_EOS = {"T0_K": 8000.0, "nH0_cm3": 0.1, "gamma_eff": 4.0 / 3.0}
"""EAGLE's effective temperature floor (eq. 12): T_eff = 8000 K (n_H / 0.1 cm^-3)^(gamma_eff - 1)."""


def eagle_eos_temperature(nH_cm3):
    """EAGLE's effective temperature (eq. 12) in K for n_H in cm^-3 (defined for n_H > 0.1 cm^-3)."""
    n = np.asarray(nH_cm3, dtype=np.float64)
    return EAGLE_EOS["T0_K"] * (n / EAGLE_EOS["nH0_cm3"]) ** (EAGLE_EOS["gamma_eff"] - 1.0)


@dataclass
class PlaneCurves:
    """The criteria of one Resolution in the n_H-T plane; plain float64 arrays (n_H in cm^-3, T in K).

    Attributes
    ----------
    resolution : Resolution
    log_nH, log_T : numpy.ndarray
        The grid axes (log10 cm^-3, log10 K).
    log_M_Js : numpy.ndarray, shape (len(log_T), len(log_nH))
        log10 of the softened Jeans mass [Msun] on the grid.
    nH : numpy.ndarray
        10**log_nH, the abscissa of every line below.
    nH_hmin_cm3 : float
        n_H,hmin (eq. 8); inf when h_min = 0, nan when unknown.
    zone_T_boundary : numpy.ndarray
        Upper temperature edge of the runaway zone at ``nH`` (nan where n_H <= n_H,hmin).
    T_lambda_N_eq_l_smooth, T_lambda_s_eq_l_smooth : numpy.ndarray
        The lines lambda_J,N = l_smooth and lambda_J,s = l_smooth, l_smooth = gamma_k max(h, h_min).
    nH_l_soft_eq_l_smooth : float
        Density where l_soft = l_smooth (constant softening; nan for adaptive, inf if never).
    jeans_lines : dict
        {N: T at ``nH`` where M_J,s = N m_B} for N = 1, 10, 100.
    eagle_eos_T : numpy.ndarray
        EAGLE's effective temperature (eq. 12), nan for n_H < 0.1 cm^-3.
    ism_phases : dict
        :data:`ISM_PHASES`.
    condition_ii, kernel, method : str
    """

    resolution: Resolution
    log_nH: np.ndarray
    log_T: np.ndarray
    log_M_Js: np.ndarray
    nH: np.ndarray
    nH_hmin_cm3: float
    zone_T_boundary: np.ndarray
    T_lambda_N_eq_l_smooth: np.ndarray
    T_lambda_s_eq_l_smooth: np.ndarray
    nH_l_soft_eq_l_smooth: float
    jeans_lines: dict
    eagle_eos_T: np.ndarray
    ism_phases: dict = field(default_factory=lambda: dict(ISM_PHASES))
    condition_ii: str = "fit"
    kernel: str = "wendland_c2"
    method: str = "fit"


def criteria_plane(resolution: Resolution, log_nH_range=(-4.0, 8.0), log_T_range=(0.5, 8.0),
                   n_nH: int = 241, n_T: int = 151, kernel: str = "wendland_c2", method: str = "fit",
                   condition_ii: str = "fit", n_particles=(1, 10, 100),
                   mu: float = MU, gamma: float = GAMMA, X_H: float = X_H) -> PlaneCurves:
    """Compute the curves of the density-temperature plane for ``resolution``.

    Parameters
    ----------
    resolution : Resolution
        h_min unknown (None) leaves out the runaway zone and treats l_smooth,min as 0.
    log_nH_range, log_T_range : (float, float)
        Plane limits, log10 cm^-3 and log10 K.
    n_nH, n_T : int
        Grid points along each axis.
    kernel : {"wendland_c2", "plummer"}
        Gravity softening kernel for the softened Jeans scales.
    method : {"fit", "root", "exact"}
        How lambda_J,s and M_J,s are computed.
    condition_ii : str
        Condition (ii) of the runaway zone (see :func:`snapcheck.criteria.zones.runaway_zone`).
    n_particles : tuple of int
        N of the lines M_J,s = N m_B.
    mu, gamma, X_H : float

    Returns
    -------
    PlaneCurves
    """
    res = resolution
    kernel = gravity_kernel_name(kernel)
    method = check_method(method, ("exact", "root", "fit"))
    log_nH = np.linspace(float(log_nH_range[0]), float(log_nH_range[1]), int(n_nH))
    log_T = np.linspace(float(log_T_range[0]), float(log_T_range[1]), int(n_T))
    nH = 10.0**log_nH
    n_q = unyt.unyt_array(nH, "cm**-3")

    # softened Jeans mass on the grid (the softening may depend on n_H when adaptive)
    eps = _zones.eps_eff_pc(nH, res, X_H)
    NN, TT = np.meshgrid(nH, 10.0**log_T)
    lam_s = softened_jeans_length_pc(NN, TT, np.broadcast_to(eps, NN.shape), kernel, method, mu, gamma, X_H)
    log_M = np.log10(4.0 * np.pi / 3.0 * rho_from_nH(NN, X_H) * lam_s**3)

    # runaway collapse zone
    nan = np.full(nH.shape, np.nan)
    if res.h_min is None:
        n_hmin, zone_T = float("nan"), nan
    else:
        zone = _zones.runaway_zone(res, condition_ii, kernel, mu, gamma, X_H)
        n_hmin = float(zone.nH_min.v)
        zone_T = np.where(nH > n_hmin, zone.T_boundary(n_q).to_value("K"), np.nan)

    # lambda = l_smooth lines
    l_smooth = _zones.l_smooth_pc(nH, res, X_H)
    T_lamN = _zones.T_at_lambda_N(nH, l_smooth, mu, gamma, X_H)
    lam_N_at = _zones.lambda_N_at_lambda_s(l_smooth, eps, kernel, method)
    T_lams = _zones.T_at_lambda_N(nH, lam_N_at, mu, gamma, X_H)

    if res.softening_mode == "constant":
        n_cross = float(_zones.nH_at_l_soft_equals_l_smooth(res, X_H).v)
    else:
        n_cross = float("nan")

    lines = {}
    for n_p in n_particles:
        lines[n_p] = _zones.jeans_resolved_temperature(n_q, res, n_p, kernel, method, mu, gamma, X_H).to_value("K")

    eos = np.where(nH >= EAGLE_EOS["nH0_cm3"], eagle_eos_temperature(nH), np.nan)
    return PlaneCurves(res, log_nH, log_T, log_M, nH, n_hmin, zone_T, T_lamN, T_lams, n_cross, lines, eos,
                       dict(ISM_PHASES), condition_ii, kernel, method)
