"""Smoothing lengths, the runaway collapse zone, the sec. 3.2 zones and the recommendations.

Everything here follows Ploeckinger et al. (2023), sections 3.1 and 3.2:

- eq. (7): SWIFT's smoothing length ``h = eta_res (X_H m_B / (m_H n_H))^1/3``
  = 38.3 pc (m_B/1e5 Msun)^1/3 (n_H/100 cm^-3)^-1/3;
- eq. (8): the density above which ``h`` is held at ``h_min``,
  ``n_H,hmin = (X_H/m_H) eta_res^3 m_B / h_min^3`` = 5.6 cm^-3 (m_B/1e5 Msun)(h_min/100 pc)^-3;
- the runaway collapse zone ("zone C"): (i) n_H > n_H,hmin (eq. 9) and (ii) fragmentation below
  h_min, i.e. ``lambda_J,s < h_min`` (eq. 10 is the paper's deep-softening approximation of (ii));
- sec. 3.2: the zones of gravitational (in)stability at and below the hydro resolution limit
  ``l_smooth = gamma_k max(h, h_min)`` for constant and adaptive softening, with
  ``l_soft = 1.5 epsilon``;
- eqs. (11)/(15) and (13): the largest safe h_min and the smallest constant softening that keeps
  sub-kernel collapse (zone D) below a density.

Condition (ii) of the runaway zone
----------------------------------
The paper writes (ii) as ``lambda_J,s < h_min`` and compares the softened Jeans *length* with the
minimum smoothing length ``h_min`` itself (SWIFT's h, not the kernel support gamma_k h_min).
snapcheck keeps exactly that comparison. ``condition_ii`` chooses how lambda_J,s is evaluated:

``"fit"`` (default)
    the Wendland C2 fit (A36) (or the Plummer fit A21 with ``kernel="plummer"``);
``"root"``
    the root of (A35) / (A20);
``"exact"``
    the root of the exact free-fall time;
``"paper_eq10"``
    the paper's printed eq. (10), ``T < 27 K (h_min/100 pc)^5 (epsilon/700 pc)^-3 (n_H/100 cm^-3)``.

Eq. (10) comes from the approximation ``lambda_J,s ~ 0.27^0.3 lambda_J,N^0.4 H^0.6`` (valid for
H >> lambda_J,N). Evaluated with the constants of this package (X_H = 0.74, mu = 1.28,
gamma = 5/3), that approximation gives 35.0 K at the reference point (m_B irrelevant,
epsilon = 700 pc, h_min = 100 pc, n_H = 100 cm^-3), not 27 K; the full fit (A36) also gives 35.0 K
there, the root of (A35) 34.3 K and the exact free fall 34.0 K (tests/criteria pin these numbers). snapcheck therefore uses the softened Jeans length
itself and offers ``"paper_eq10"`` only for comparison with the paper's figures.

With adaptive softening, the softening at density n_H is ``l_soft = max(l_soft,min, l_smooth)``
(sec. 3.2.1.2), so the effective Plummer-equivalent softening is
``max(epsilon_min, l_smooth / 1.5)``; inside the runaway zone ``l_smooth = gamma_k h_min``.

References
----------
Ploeckinger S., Nobels F. S. J., Schaller M., Schaye J., 2023, MNRAS, 528, 2930.

Examples
--------
>>> import unyt
>>> from snapcheck.criteria import Resolution
>>> print(f"{float(smoothing_length(100 * unyt.cm**-3, 1e5 * unyt.Msun)):.1f} pc")   # eq. (7)
38.3 pc
>>> res = Resolution(1e5 * unyt.Msun, 700 * unyt.pc, h_min=100 * unyt.pc)
>>> print(f"{float(nH_at_h_min(res)):.1f} cm**-3")                                 # eq. (8)
5.6 cm**-3
>>> zone = runaway_zone(res, condition_ii="paper_eq10")
>>> print(f"{float(zone.T_boundary(100 * unyt.cm**-3)):.0f} K")                   # eq. (10)
27 K
>>> print(f"{float(runaway_zone(res).T_boundary(100 * unyt.cm**-3)):.0f} K")      # from A36
35 K
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from unyt import unyt_array, unyt_quantity

from ..errors import InvalidParameterError, MissingResolutionError
from ..sph.kernels import get_kernel
from ..units import (
    DEFAULT_ETA,
    GAMMA,
    L_SOFT_PER_EPS,
    M_H_MSUN,
    MU,
    PC_CM,
    WENDLAND_SUPPORT_PER_EPS,
    X_H,
    to_internal,
)
from .jeans import (
    METHODS,
    check_method,
    gravity_kernel_name,
    jeans_length_pc,
    jeans_ratio_exact,
    jeans_ratio_fit,
    jeans_ratio_root,
    ratio_tables,
    rho_from_nH,
    softened_jeans_length_pc,
)
from .resolution import Resolution

__all__ = [
    "CONDITION_II",
    "ZONE_NAMES",
    "RUNAWAY_FLAG",
    "RunawayZone",
    "smoothing_length",
    "nH_at_h_min",
    "runaway_zone",
    "classify",
    "zone_name",
    "smoothing_scale",
    "effective_softening",
    "temperature_at_jeans_length",
    "temperature_at_softened_jeans_length",
    "jeans_resolved_temperature",
    "jeans_resolved_lines",
    "nH_at_l_soft_equals_l_smooth",
    "max_h_min",
    "min_softening_subk",
    "min_l_soft_subk",
    "DEFAULT_N_SIM_MAX_CM3",
]

DEFAULT_N_SIM_MAX_CM3 = 1e4
"""Default n_sim,max [cm^-3], the highest density a run is meant to resolve: the reference density of
the paper's eq. (11), h_min < 8.3 pc (m_B / 1e5 Msun)^1/3 (n_sim,max / 1e4 cm^-3)^-1/3 (Ploeckinger et al.
2023, sec. 3.1)."""

CONDITION_II = ("fit", "root", "exact", "paper_eq10")
"""How condition (ii) of the runaway zone (lambda_J,s < h_min) is evaluated; see the module notes."""

ZONE_NAMES = {
    0: "resolved",
    1: "unresolved_stable",
    2: "subkernel_induced",
    3: "subkernel_suppressed",
}
"""Codes returned by :func:`classify` (sec. 3.2 of the paper):

0 ``resolved``
    lambda_J,N > l_smooth: instabilities at the kernel scale are modelled correctly.
1 ``unresolved_stable``
    lambda_J,N < l_smooth < lambda_J,s: unstable in nature, but softening stabilises the kernel scale.
2 ``subkernel_induced`` (zone D, purple in Fig. 7)
    lambda_J,s < l_smooth and l_soft < l_smooth: sub-kernel fragmentation may be numerically induced.
3 ``subkernel_suppressed``
    lambda_J,s < l_smooth and l_soft >= l_smooth: further fragmentation within a kernel is suppressed.

:data:`RUNAWAY_FLAG` is added (bitwise or) when the point lies in the runaway collapse zone.
"""

RUNAWAY_FLAG = 4
"""Bit set in :func:`classify` codes for points inside the runaway collapse zone (sec. 3.1)."""

_T_REF_K = 10.0  # reference temperature for lambda_J,N scalings (lambda_J,N ~ T^1/2)
_EQ10_T_K, _EQ10_HMIN_PC, _EQ10_EPS_PC, _EQ10_NH = 27.0, 100.0, 700.0, 100.0  # eq. (10)


# ----------------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------------
# l_smooth_pc, eps_eff_pc, T_at_lambda_N and lambda_N_at_lambda_s are also used by plane.py (same
# subpackage, hence public names); they are not in __all__.
def _nH(nH, name: str = "nH") -> np.ndarray:
    arr = np.asarray(to_internal(nH, "number_density", name), dtype=np.float64)
    if np.any(~np.isfinite(arr)) or np.any(arr <= 0):
        raise InvalidParameterError(name, nH, "must be finite and positive")
    return arr


def _T(T) -> np.ndarray:
    arr = np.asarray(to_internal(T, "temperature", "T"), dtype=np.float64)
    if np.any(np.isnan(arr)) or np.any(arr < 0):
        raise InvalidParameterError("T", T, "must be >= 0 (and not NaN)")
    return arr


def _wrap(values, unit: str):
    values = np.asarray(values, dtype=np.float64)
    return unyt_quantity(float(values), unit) if values.ndim == 0 else unyt_array(values, unit)


def _require(resolution: Resolution) -> Resolution:
    if not isinstance(resolution, Resolution):
        raise InvalidParameterError("resolution", resolution, "must be a snapcheck.Resolution")
    return resolution


def _h_min_pc(resolution: Resolution, needed_for: str) -> float:
    if resolution.h_min is None:
        raise MissingResolutionError("h_min", f"needed for {needed_for}; pass h_min (e.g. --h-min 77.5pc) "
                                     "or h_min_ratio")
    return float(resolution.h_min.v)


def _h_pc(nH_cm3, m_B_Msun: float, eta: float, X_H: float = X_H):
    """Eq. (7) in pc: h = eta (X_H m_B / (m_H n_H))^1/3."""
    volume_pc3 = X_H * m_B_Msun / (M_H_MSUN * np.asarray(nH_cm3, dtype=np.float64) * PC_CM**3)
    return eta * np.cbrt(volume_pc3)


def _nH_at_h_pc(h_pc, m_B_Msun: float, eta: float, X_H: float = X_H):
    """Inverse of eq. (7): the n_H (cm^-3) at which h equals ``h_pc``."""
    with np.errstate(divide="ignore"):
        return X_H * m_B_Msun * eta**3 / (M_H_MSUN * PC_CM**3 * np.asarray(h_pc, dtype=np.float64) ** 3)


def _y(s, kernel: str, method: str):
    return {"exact": jeans_ratio_exact, "root": jeans_ratio_root, "fit": jeans_ratio_fit}[method](s, kernel)


def _phi(log_L, kernel: str, method: str):
    """lambda_J,s / epsilon as a function of L = lambda_J,N / epsilon (increasing in L)."""
    L = 10.0**log_L
    s = 1.0 / L if kernel == "plummer" else WENDLAND_SUPPORT_PER_EPS / L
    return L * _y(s, kernel, method)


def _newton_from_above(g, dg, x0, iterations: int = 100) -> np.ndarray:
    """Root of a convex increasing g, from a start x0 >= root (converges monotonically)."""
    x = np.array(x0, dtype=np.float64, ndmin=1)
    active = np.ones(x.shape, dtype=bool)
    for _ in range(iterations):
        xa = x[active]
        dx = g(xa, active) / dg(xa, active)
        x[active] = xa - dx
        done = np.abs(dx) <= 1e-14 * np.abs(x[active])
        active[np.flatnonzero(active)[done]] = False
        if not active.any():
            break
    return x


def _log_L_closed_form(tau: np.ndarray, kernel: str, method: str) -> np.ndarray:
    """log10(lambda_J,N / eps) at which lambda_J,s / eps = tau, for the "root" and "fit" methods.

    With y = tau / L and s = 1/L (Plummer) or 3/L (Wendland C2):
    (A20) gives L^(4/3) = tau^(10/3) / (tau^2 + 2^(2/3)); (A35) gives L^2 = tau^5 / (tau^3 + 27/7);
    (A21) L^2.5 + 1.42 L = tau^2.5 and (A36) L^(10/3) + 2.43 L^(4/3) = tau^(10/3) are solved by Newton.
    """
    if method == "root":
        if kernel == "plummer":
            return 0.75 * (10.0 / 3.0 * np.log10(tau) - np.log10(tau**2 + 2.0 ** (2.0 / 3.0)))
        return 0.5 * (5.0 * np.log10(tau) - np.log10(tau**3 + 27.0 / 7.0))
    if kernel == "plummer":
        rhs = tau**2.5
        x0 = np.minimum(tau, rhs / 1.42)
        L = _newton_from_above(lambda L, a: L**2.5 + 1.42 * L - rhs[a], lambda L, a: 2.5 * L**1.5 + 1.42, x0)
    else:
        rhs = tau ** (10.0 / 3.0)
        x0 = np.minimum(tau, (rhs / 2.43) ** 0.75)
        L = _newton_from_above(lambda L, a: L ** (10.0 / 3.0) + 2.43 * L ** (4.0 / 3.0) - rhs[a],
                               lambda L, a: 10.0 / 3.0 * L ** (7.0 / 3.0) + 3.24 * L ** (1.0 / 3.0), x0)
    return np.log10(L)


def lambda_N_at_lambda_s(lam_s_pc, eps_pc, kernel: str, method: str) -> np.ndarray:
    """The Newtonian Jeans length (pc) whose softened Jeans length is ``lam_s_pc`` (vectorised).

    Inverts lambda_J,s = lambda_J,N y(epsilon / lambda_J,N): in closed form for "root", by Newton's
    method for "fit", and through the tabulated exact free fall for "exact" (bisection in
    log(lambda_J,N / epsilon) outside the table).
    """
    lam_s, eps = np.broadcast_arrays(np.asarray(lam_s_pc, dtype=np.float64), np.asarray(eps_pc, dtype=np.float64))
    out = np.where(eps > 0, 0.0, lam_s).astype(np.float64)  # epsilon = 0: Newtonian
    todo = (eps > 0) & (lam_s > 0) & np.isfinite(lam_s)
    out = np.where(np.isinf(lam_s), np.inf, out)
    if not np.any(todo):
        return out
    tau = lam_s[todo] / eps[todo]
    if method in ("root", "fit"):
        out[todo] = 10.0 ** _log_L_closed_form(tau, kernel, method) * eps[todo]
        return out
    log_tau = np.log10(tau)
    _, _, _, inverse, (lo_phi, hi_phi) = ratio_tables(kernel)
    result = np.full(tau.shape, np.nan)
    tabulated = (log_tau >= lo_phi) & (log_tau <= hi_phi)
    result[tabulated] = inverse(log_tau[tabulated])
    rest = ~tabulated
    if np.any(rest):  # bisection on phi(L) = L y(1/L), bracketed around the fit's solution
        t = tau[rest]
        guess = _log_L_closed_form(t, kernel, "fit")
        lo, hi = guess - 0.5, np.minimum(guess + 0.5, np.log10(t) + 1e-12)
        for _ in range(20):
            bad_lo = _phi(lo, kernel, method) > t
            bad_hi = _phi(hi, kernel, method) < t
            if not (np.any(bad_lo) or np.any(bad_hi)):
                break
            lo = np.where(bad_lo, lo - 1.0, lo)
            hi = np.where(bad_hi, hi + 1.0, hi)
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            below = _phi(mid, kernel, method) < t
            lo = np.where(below, mid, lo)
            hi = np.where(below, hi, mid)
        result[rest] = 0.5 * (lo + hi)
    out[todo] = 10.0**result * eps[todo]
    return out


def T_at_lambda_N(nH_cm3, lam_N_pc, mu: float, gamma: float, X_H: float):
    """Temperature (K) at which the Newtonian Jeans length at n_H equals ``lam_N_pc`` (lambda ~ T^1/2)."""
    ref = jeans_length_pc(nH_cm3, _T_REF_K, mu, gamma, X_H)
    return _T_REF_K * (np.asarray(lam_N_pc, dtype=np.float64) / ref) ** 2


def l_smooth_pc(nH_cm3, resolution: Resolution, X_H: float = X_H):
    """Hydro resolution scale max(l_smooth, l_smooth,min) = gamma_k max(h, h_min) in pc (sec. 3.2)."""
    h = _h_pc(nH_cm3, float(resolution.particle_mass.v), resolution.eta, X_H)
    h_min = 0.0 if resolution.h_min is None else float(resolution.h_min.v)
    return resolution.gamma_k * np.maximum(h, h_min)


def eps_eff_pc(nH_cm3, resolution: Resolution, X_H: float = X_H):
    """Effective Plummer-equivalent softening at n_H: epsilon (constant) or max(eps_min, l_smooth/1.5)."""
    eps = float(resolution.softening.v)
    if resolution.softening_mode == "constant":
        return np.full(np.shape(nH_cm3), eps)
    return np.maximum(eps, l_smooth_pc(nH_cm3, resolution, X_H) / L_SOFT_PER_EPS)


# ----------------------------------------------------------------------------------------------
# eq. (7), (8)
# ----------------------------------------------------------------------------------------------
def smoothing_length(nH, particle_mass, eta: float = DEFAULT_ETA, X_H: float = X_H):
    """SWIFT's smoothing length of gas at density ``nH`` (eq. 7).

    Parameters
    ----------
    nH : unyt_array, number density
    particle_mass : unyt_quantity, mass
        Gas particle mass m_B.
    eta : float
        eta_res (1.2348: about 58 neighbours with Wendland C2).
    X_H : float

    Returns
    -------
    unyt_array, length in pc
        ``h = eta (X_H m_B / (m_H n_H))^1/3``; the kernel support is gamma_k h.

    Examples
    --------
    >>> import unyt
    >>> print(f"{float(smoothing_length(1e4 * unyt.cm**-3, 1e5 * unyt.Msun)):.2f} pc")   # eq. (11)
    8.26 pc
    """
    n = _nH(nH)
    m = float(to_internal(particle_mass, "mass", "particle_mass"))
    if not m > 0:
        raise InvalidParameterError("particle_mass", particle_mass, "must be positive")
    return _wrap(_h_pc(n, m, float(eta), X_H), "pc")


def nH_at_h_min(resolution: Resolution, X_H: float = X_H):
    """Density above which the smoothing length is held at h_min, n_H,hmin (eq. 8).

    Parameters
    ----------
    resolution : Resolution
        Needs ``h_min``; ``h_min = 0`` gives an infinite density.
    X_H : float

    Returns
    -------
    unyt_quantity, number density in cm^-3
        ``(X_H/m_H) eta^3 m_B / h_min^3`` = 5.6 cm^-3 (m_B/1e5 Msun)(h_min/100 pc)^-3.

    Raises
    ------
    MissingResolutionError
        If ``resolution.h_min`` is None.

    Examples
    --------
    >>> print(f"{float(nH_at_h_min(Resolution.preset('FIREBOX'))):.1e}")   # sec. 3.2.1.2: ~2e6
    2.2e+06
    """
    res = _require(resolution)
    h_min = _h_min_pc(res, "n_H,hmin (eq. 8)")
    return unyt_quantity(float(_nH_at_h_pc(h_min, float(res.particle_mass.v), res.eta, X_H)), "cm**-3")


# ----------------------------------------------------------------------------------------------
# the runaway collapse zone (sec. 3.1)
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RunawayZone:
    """The runaway collapse zone of a Resolution (sec. 3.1, eqs. 8-10).

    Build it with :func:`runaway_zone`. A point (n_H, T) is inside when (i) n_H > n_H,hmin and
    (ii) the softened Jeans length is below h_min, which for fixed n_H means T < T_boundary(n_H).

    Attributes
    ----------
    resolution : Resolution
    condition_ii : str
        One of :data:`CONDITION_II`.
    kernel : str
        Gravity softening kernel used for lambda_J,s ("wendland_c2" or "plummer").
    mu, gamma, X_H : float
    """

    resolution: Resolution
    condition_ii: str = "fit"
    kernel: str = "wendland_c2"
    mu: float = MU
    gamma: float = GAMMA
    X_H: float = X_H

    @property
    def h_min(self) -> unyt_quantity:
        """The minimum smoothing length h_min (SWIFT's h) the zone is built on, in pc."""
        return unyt_quantity(_h_min_pc(self.resolution, "the runaway collapse zone"), "pc")

    @property
    def nH_min(self) -> unyt_quantity:
        """Condition (i): n_H,hmin of eq. (8), in cm^-3 (infinite when h_min = 0)."""
        return nH_at_h_min(self.resolution, self.X_H)

    @property
    def softening(self) -> unyt_quantity:
        """Plummer-equivalent softening used for lambda_J,s inside the zone, in pc.

        For constant softening this is epsilon; for adaptive softening
        ``max(epsilon_min, gamma_k h_min / 1.5)`` (l_soft = l_smooth,min inside the zone).
        """
        res = self.resolution
        eps = float(res.softening.v)
        if res.softening_mode == "adaptive":
            eps = max(eps, res.gamma_k * float(self.h_min.v) / L_SOFT_PER_EPS)
        return unyt_quantity(eps, "pc")

    def _lambda_N_crit_pc(self) -> float:
        """Newtonian Jeans length (pc) at which lambda_J,s = h_min (independent of n_H)."""
        h_min = float(self.h_min.v)
        if h_min == 0.0:
            return 0.0
        return float(lambda_N_at_lambda_s(h_min, float(self.softening.v), self.kernel, self.condition_ii))

    def _T_boundary_K(self, n: np.ndarray) -> np.ndarray:
        h_min = float(self.h_min.v)
        if self.condition_ii == "paper_eq10":
            eps = float(self.softening.v)
            return (_EQ10_T_K * (h_min / _EQ10_HMIN_PC) ** 5 * (eps / _EQ10_EPS_PC) ** -3
                    * (n / _EQ10_NH))
        return T_at_lambda_N(n, self._lambda_N_crit_pc(), self.mu, self.gamma, self.X_H)

    def T_boundary(self, nH):
        """Temperature below which condition (ii) holds at ``nH`` (the zone's sloped edge).

        Parameters
        ----------
        nH : unyt_array, number density

        Returns
        -------
        unyt_array, temperature in K
            Proportional to n_H (lambda_J,s = h_min at fixed epsilon means fixed lambda_J,N);
            0 when h_min = 0. Condition (i) is not applied here.

        Examples
        --------
        >>> import unyt
        >>> z = runaway_zone(Resolution.preset("EAGLE"))
        >>> print(f"{float(z.T_boundary(100 * unyt.cm**-3)):.1f} K")
        52.6 K
        """
        n = _nH(nH)
        return _wrap(self._T_boundary_K(n), "K")

    def condition_i(self, nH) -> np.ndarray:
        """Boolean array: n_H > n_H,hmin (eq. 9)."""
        return _nH(nH) > float(self.nH_min.v)

    def contains(self, nH, T) -> np.ndarray:
        """Boolean array: (n_H, T) is inside the runaway collapse zone (conditions i and ii).

        Parameters
        ----------
        nH : unyt_array, number density
        T : unyt_array, temperature
            Broadcast against ``nH``.

        Returns
        -------
        numpy.ndarray of bool

        Examples
        --------
        >>> import unyt
        >>> z = runaway_zone(Resolution.preset("EAGLE"))
        >>> z.contains([1, 100, 100] * unyt.cm**-3, [10, 10, 100] * unyt.K).tolist()
        [False, True, False]
        """
        n = _nH(nH)
        temp = _T(T)
        n, temp = np.broadcast_arrays(n, temp)
        return (n > float(self.nH_min.v)) & (temp < self._T_boundary_K(n))

    def mass(self, nH, T, masses):
        """Total mass of the particles inside the zone, M_zoneC (sec. 4).

        Parameters
        ----------
        nH : unyt_array, shape (N,), number density
        T : unyt_array, shape (N,), temperature
        masses : unyt_array, shape (N,) or scalar, mass

        Returns
        -------
        unyt_quantity, mass in Msun
        """
        inside = self.contains(nH, T)
        m = np.asarray(to_internal(masses, "mass", "masses"), dtype=np.float64)
        m = np.broadcast_to(m, inside.shape)
        return unyt_quantity(float(np.sum(m[inside])), "Msun")

    def to_dict(self) -> dict:
        """JSON-ready summary: condition_ii, kernel, n_H_hmin_cm3, h_min_pc, T_boundary_at_nH100_K."""
        n_min = float(self.nH_min.v)
        return {
            "condition_ii": self.condition_ii,
            "kernel": self.kernel,
            "n_H_hmin_cm3": n_min if np.isfinite(n_min) else None,
            "h_min_pc": float(self.h_min.v),
            "softening_pc": float(self.softening.v),
            "T_boundary_at_nH100_K": float(self._T_boundary_K(np.asarray(100.0))),
        }


def runaway_zone(resolution: Resolution, condition_ii: str = "fit", kernel: str = "wendland_c2",
                 mu: float = MU, gamma: float = GAMMA, X_H: float = X_H) -> RunawayZone:
    """The runaway collapse zone of ``resolution`` (sec. 3.1).

    Parameters
    ----------
    resolution : Resolution
        Needs ``h_min`` (raises :class:`~snapcheck.errors.MissingResolutionError` on use otherwise).
    condition_ii : {"fit", "root", "exact", "paper_eq10"}
        How lambda_J,s < h_min is evaluated (see the module notes; eq. 10 is the paper's
        approximation with its 27 K).
    kernel : {"wendland_c2", "plummer"}
        Gravity softening kernel for lambda_J,s (SWIFT: Wendland C2).
    mu, gamma, X_H : float

    Returns
    -------
    RunawayZone

    Examples
    --------
    >>> import unyt
    >>> z = runaway_zone(Resolution.preset("ISOLATED-FIDUCIAL"))
    >>> print(f"{float(z.nH_min):.1f} {float(z.T_boundary(1e3 * unyt.cm**-3)):.0f}")
    12.1 2145
    """
    res = _require(resolution)
    cond = str(condition_ii).strip().lower()
    if cond not in CONDITION_II:
        raise InvalidParameterError("condition_ii", condition_ii, f"unknown; known: {', '.join(CONDITION_II)}")
    return RunawayZone(res, cond, gravity_kernel_name(kernel), float(mu), float(gamma), float(X_H))


# ----------------------------------------------------------------------------------------------
# sec. 3.2 zones
# ----------------------------------------------------------------------------------------------
def smoothing_scale(nH, resolution: Resolution, X_H: float = X_H):
    """The hydro resolution scale max(l_smooth, l_smooth,min) = gamma_k max(h, h_min) (sec. 3.2).

    Returns
    -------
    unyt_array, length in pc (h_min unknown is treated as 0)
    """
    return _wrap(l_smooth_pc(_nH(nH), _require(resolution), X_H), "pc")


def effective_softening(nH, resolution: Resolution, X_H: float = X_H):
    """Plummer-equivalent softening at ``nH``: epsilon, or max(epsilon_min, l_smooth/1.5) if adaptive.

    Returns
    -------
    unyt_array, length in pc
    """
    return _wrap(eps_eff_pc(_nH(nH), _require(resolution), X_H), "pc")


def classify(nH, T, resolution: Resolution, kernel: str = "wendland_c2", method: str = "fit",
             runaway: bool = True, condition_ii: str | None = None,
             mu: float = MU, gamma: float = GAMMA, X_H: float = X_H) -> np.ndarray:
    """Classify points of the density-temperature plane into the zones of sec. 3.2.

    Parameters
    ----------
    nH : unyt_array, number density
    T : unyt_array, temperature
        Broadcast against ``nH``.
    resolution : Resolution
        Constant softening uses epsilon everywhere; adaptive softening uses
        l_soft = max(l_soft,min, l_smooth).
    kernel : {"wendland_c2", "plummer"}
        Gravity softening kernel for lambda_J,s.
    method : {"fit", "root", "exact"}
        How lambda_J,s is computed.
    runaway : bool
        Add :data:`RUNAWAY_FLAG` for points in the runaway collapse zone (needs h_min; skipped
        when h_min is unknown).
    condition_ii : str, optional
        Condition (ii) for the runaway zone; defaults to ``method``.
    mu, gamma, X_H : float

    Returns
    -------
    numpy.ndarray of int8
        Codes of :data:`ZONE_NAMES`, plus :data:`RUNAWAY_FLAG`; ``code & 3`` is the sec. 3.2 zone.

    Examples
    --------
    >>> import unyt
    >>> res = Resolution.preset("ISOLATED-FIDUCIAL")
    >>> codes = classify([0.1, 0.1, 1, 1e3] * unyt.cm**-3, [1e4, 100, 3000, 10] * unyt.K, res)
    >>> [zone_name(c) for c in codes]
    ['resolved', 'subkernel_induced', 'unresolved_stable', 'subkernel_suppressed+runaway']
    """
    res = _require(resolution)
    kernel = gravity_kernel_name(kernel)
    method = check_method(method, METHODS)
    n, temp = np.broadcast_arrays(_nH(nH), _T(T))
    l_smooth = l_smooth_pc(n, res, X_H)
    eps = eps_eff_pc(n, res, X_H)
    lam_N = jeans_length_pc(n, temp, mu, gamma, X_H)
    lam_s = softened_jeans_length_pc(n, temp, eps, kernel, method, mu, gamma, X_H)
    if res.softening_mode == "adaptive":  # l_soft = max(l_soft,min, l_smooth), exactly
        l_soft = np.maximum(L_SOFT_PER_EPS * float(res.softening.v), l_smooth)
    else:
        l_soft = L_SOFT_PER_EPS * eps
    codes = np.zeros(n.shape, dtype=np.int8)
    unresolved = lam_N <= l_smooth
    sub = lam_s < l_smooth
    codes[unresolved & ~sub] = 1
    codes[sub & (l_soft < l_smooth)] = 2
    codes[sub & (l_soft >= l_smooth)] = 3
    if runaway and res.h_min is not None:
        zone = runaway_zone(res, condition_ii or method, kernel, mu, gamma, X_H)
        codes[zone.contains(unyt_array(n, "cm**-3"), unyt_array(temp, "K"))] |= RUNAWAY_FLAG
    return codes


def zone_name(code: int) -> str:
    """Name of a :func:`classify` code, e.g. ``"subkernel_suppressed+runaway"``."""
    code = int(code)
    name = ZONE_NAMES[code & 3]
    return name + "+runaway" if code & RUNAWAY_FLAG else name


# ----------------------------------------------------------------------------------------------
# lines of the plane
# ----------------------------------------------------------------------------------------------
def temperature_at_jeans_length(nH, length, mu: float = MU, gamma: float = GAMMA, X_H: float = X_H):
    """Temperature at which the Newtonian Jeans length at ``nH`` equals ``length``.

    Returns
    -------
    unyt_array, temperature in K (``T ~ length^2 n_H``)
    """
    n = _nH(nH)
    lam = np.asarray(to_internal(length, "length", "length"), dtype=np.float64)
    return _wrap(T_at_lambda_N(n, lam, mu, gamma, X_H), "K")


def temperature_at_softened_jeans_length(nH, length, softening, kernel: str = "wendland_c2",
                                         method: str = "fit", mu: float = MU, gamma: float = GAMMA,
                                         X_H: float = X_H):
    """Temperature at which the softened Jeans length at ``nH`` equals ``length``.

    Parameters
    ----------
    nH : unyt_array, number density
    length : unyt_array, length
        Target lambda_J,s (broadcast against ``nH``).
    softening : unyt_array, length
        Plummer-equivalent epsilon (broadcast against ``nH``).
    kernel, method : str
    mu, gamma, X_H : float

    Returns
    -------
    unyt_array, temperature in K
    """
    kernel = gravity_kernel_name(kernel)
    method = check_method(method, METHODS)
    n = _nH(nH)
    lam_s = np.asarray(to_internal(length, "length", "length"), dtype=np.float64)
    eps = np.asarray(to_internal(softening, "length", "softening"), dtype=np.float64)
    n, lam_s, eps = np.broadcast_arrays(n, lam_s, eps)
    lam_N = lambda_N_at_lambda_s(lam_s, eps, kernel, method)
    return _wrap(T_at_lambda_N(n, lam_N, mu, gamma, X_H), "K")


def jeans_resolved_temperature(nH, resolution: Resolution, n_particles: float = 1.0,
                               kernel: str = "wendland_c2", method: str = "fit",
                               mu: float = MU, gamma: float = GAMMA, X_H: float = X_H):
    """Temperature at which the softened Jeans mass equals ``n_particles`` particle masses.

    Above this temperature (at fixed n_H) M_J,s > N m_B: the softened Jeans mass is resolved by
    more than N particles (the dotted/dashed/solid lines of Fig. 8 for N = 1, 10, 100).

    Returns
    -------
    unyt_array, temperature in K

    Examples
    --------
    >>> import unyt
    >>> res = Resolution.preset("ISOLATED-FIDUCIAL")
    >>> T = jeans_resolved_temperature(100 * unyt.cm**-3, res, 100)
    >>> from snapcheck.criteria import softened_jeans_mass
    >>> m = softened_jeans_mass(100 * unyt.cm**-3, T, res.softening, method="fit")
    >>> print(f"{float(m):.3e}")
    1.000e+07
    """
    res = _require(resolution)
    kernel = gravity_kernel_name(kernel)
    method = check_method(method, METHODS)
    if not (np.isfinite(n_particles) and n_particles > 0):
        raise InvalidParameterError("n_particles", n_particles, "must be positive")
    n = _nH(nH)
    mass = float(n_particles) * float(res.particle_mass.v)
    lam_s = np.cbrt(3.0 * mass / (4.0 * np.pi * rho_from_nH(n, X_H)))
    eps = eps_eff_pc(n, res, X_H)
    lam_N = lambda_N_at_lambda_s(lam_s, eps, kernel, method)
    return _wrap(T_at_lambda_N(n, lam_N, mu, gamma, X_H), "K")


def jeans_resolved_lines(nH, resolution: Resolution, n_particles=(1, 10, 100), **kw) -> dict:
    """The lines M_J,s = N m_B for several N: {N: temperatures (unyt K) at ``nH``}.

    ``**kw`` is passed to :func:`jeans_resolved_temperature`.
    """
    return {n: jeans_resolved_temperature(nH, resolution, n, **kw) for n in n_particles}


def nH_at_l_soft_equals_l_smooth(resolution: Resolution, X_H: float = X_H):
    """Density at which l_soft = 1.5 epsilon equals l_smooth = gamma_k h (the vertical line of Fig. 7).

    Below it, l_soft < l_smooth (zone D possible for constant softening).

    Returns
    -------
    unyt_quantity, number density in cm^-3
        ``inf`` when gamma_k h_min > l_soft (l_smooth never drops below l_soft).
    """
    res = _require(resolution)
    h_cross = L_SOFT_PER_EPS * float(res.softening.v) / res.gamma_k
    h_min = 0.0 if res.h_min is None else float(res.h_min.v)
    if h_cross < h_min:
        return unyt_quantity(np.inf, "cm**-3")
    return unyt_quantity(float(_nH_at_h_pc(h_cross, float(res.particle_mass.v), res.eta, X_H)), "cm**-3")


# ----------------------------------------------------------------------------------------------
# recommendations, eqs. (11)/(15) and (13)
# ----------------------------------------------------------------------------------------------
def _mass_and_eta(resolution_or_mass, eta):
    if isinstance(resolution_or_mass, Resolution):
        return float(resolution_or_mass.particle_mass.v), resolution_or_mass.eta, resolution_or_mass.gamma_k
    m = float(to_internal(resolution_or_mass, "mass", "particle_mass"))
    if not m > 0:
        raise InvalidParameterError("particle_mass", resolution_or_mass, "must be positive")
    return m, float(eta), get_kernel("wendland_c2").gamma_k  # a bare mass: SWIFT's default SPH kernel


def _h_at_density(resolution, nH, default_cm3: float, name: str, eta: float, X_H: float):
    """Eq. (7) h [pc] at ``nH`` (``default_cm3`` [cm^-3] when None), and the SPH kernel's gamma_k."""
    m, eta_, gamma_k = _mass_and_eta(resolution, eta)
    n = _nH(unyt_quantity(default_cm3, "cm**-3") if nH is None else nH, name)
    return _h_pc(n, m, eta_, X_H), gamma_k


def max_h_min(resolution, nH_max=None, eta: float = DEFAULT_ETA, X_H: float = X_H):
    """Largest safe minimum smoothing length, h(n_sim,max) >= h_min (eqs. 11 and 15).

    Parameters
    ----------
    resolution : Resolution or unyt_quantity (particle mass)
    nH_max : unyt_quantity, number density
        Highest density expected in the run, n_sim,max (default 1e4 cm^-3).
    eta : float
        eta_res when a bare particle mass is given.
    X_H : float

    Returns
    -------
    unyt_quantity, length in pc (SWIFT's h convention)
        ``8.3 pc (m_B/1e5 Msun)^1/3 (n_sim,max/1e4 cm^-3)^-1/3``.

    Examples
    --------
    >>> import unyt
    >>> print(f"{float(max_h_min(1e5 * unyt.Msun, 1e4 * unyt.cm**-3)):.1f} pc")   # eq. (11)
    8.3 pc
    """
    return _wrap(_h_at_density(resolution, nH_max, DEFAULT_N_SIM_MAX_CM3, "nH_max", eta, X_H)[0], "pc")


def min_l_soft_subk(resolution, nH_max_subk=None, eta: float = DEFAULT_ETA, X_H: float = X_H):
    """Smallest constant l_soft = 1.5 epsilon that keeps zone D below ``nH_max_subk`` (eq. 13).

    Returns
    -------
    unyt_quantity, length in pc
        ``l_min,subk = gamma_k h(n_max,subk)`` = 160 pc (n_max,subk/10 cm^-3)^-1/3 (m_B/1e5 Msun)^1/3.

    Examples
    --------
    >>> import unyt
    >>> print(f"{float(min_l_soft_subk(1e5 * unyt.Msun, 10 * unyt.cm**-3)):.0f} pc")   # eq. (13)
    160 pc
    """
    h_pc, gamma_k = _h_at_density(resolution, nH_max_subk, 10.0, "nH_max_subk", eta, X_H)
    return _wrap(gamma_k * h_pc, "pc")


def min_softening_subk(resolution, nH_max_subk=None, eta: float = DEFAULT_ETA, X_H: float = X_H):
    """Smallest constant Plummer-equivalent softening that keeps zone D below ``nH_max_subk`` (eq. 13).

    Parameters
    ----------
    resolution : Resolution or unyt_quantity (particle mass)
    nH_max_subk : unyt_quantity, number density
        n_max,subk: below this density l_soft < l_smooth is allowed (default 10 cm^-3).
    eta : float
    X_H : float

    Returns
    -------
    unyt_quantity, length in pc
        epsilon_min,subk = l_min,subk / 1.5 = gamma_k h(n_max,subk) / 1.5. The paper's eq. (13)
        quotes the corresponding softening *scale* l_min,subk = 1.5 epsilon = 160 pc at
        n_max,subk = 10 cm^-3 and m_B = 1e5 Msun (:func:`min_l_soft_subk`); epsilon itself is
        then 106.6 pc.

    Examples
    --------
    >>> import unyt
    >>> print(f"{float(min_softening_subk(1e5 * unyt.Msun, 10 * unyt.cm**-3)):.1f} pc")
    106.6 pc
    """
    return min_l_soft_subk(resolution, nH_max_subk, eta, X_H) / L_SOFT_PER_EPS
