"""Newtonian and softened free-fall times, Jeans lengths and Jeans masses (Appendix A).

The Jeans length is the radius R at which the free-fall time of a uniform sphere equals its
sound-crossing time, ``t_ff(R) = R / c_s`` (eq. A1-A6). With Newtonian gravity this gives the
textbook expressions (A9-A14)::

    t_ff,N     = (3 pi / (32 G rho))^1/2             = 4.4 Myr (n_H/100 cm^-3)^-1/2
    lambda_J,N = t_ff,N c_s                          = 1.5 pc (T/10 K)^1/2 (n_H/100 cm^-3)^-1/2
    M_J,N      = (4 pi / 3) rho lambda_J,N^3         = 46 Msun (T/10 K)^3/2 (n_H/100 cm^-3)^-1/2

With softened gravity the free fall is slower by a factor that depends only on the softening
over the radius, ``t_ff,s = t_ff,N r(f)``:

- Plummer (A18): ``f = epsilon / R`` and
  ``r(f) = (2/pi) Int_0^1 ([x^2+f^2]^-1/2 - [1+f^2]^-1/2)^-1/2 dx``; fit (A19)
  ``r = (1 + 2^(2/3) f^2)^(3/4)``.
- Wendland C2 (A29, A33): ``f = H / R`` with the support ``H = 3 epsilon``;
  ``r(f) = (2/pi) f^1/2 Int_0^1 [W(x/f) - W(1/f)]^-1/2 dx`` for ``f >= 1`` and
  ``r(f) = (2/pi) [f C + atan C + f^3/2 Int_0^1 (W(u) - f)^-1/2 du]``, ``C = (1/f - 1)^1/2``, for
  ``f < 1``; fit (A34) ``r = (1 + f^3/7)^(1/2)``.

Since ``t_ff,N`` does not depend on R at fixed density, the softened Jeans length solves
``y = r(s / y)`` for ``y = lambda_J,s / lambda_J,N`` with ``s = epsilon / lambda_J,N`` (Plummer) or
``s = H / lambda_J,N`` (Wendland C2). snapcheck offers three ways:

``method="exact"``
    the root of the exact free-fall time. The map ``f -> (s, y) = (f r(f), r(f))`` gives it
    without any root finding, so it is tabulated once together with ``r(f)``.
``method="root"``
    the root of the paper's equations built on the free-fall fits, (A20)
    ``y^(10/3) - y^2 - 2^(2/3) s^2 = 0`` and (A35) ``y^5 - y^3 - s^3/7 = 0``.
``method="fit"``
    the paper's closed forms (A21, A22) ``y = (1 + 1.42 s^1.5)^0.4`` and (A36, A37)
    ``y = (1 + 0.27 (H/lambda_J,N)^2)^(3/10) = (1 + 2.43 (epsilon/lambda_J,N)^2)^(3/10)``. Table 1 of
    the paper prints the exponent of the second form as 9/10, a typo: it is 3/10 (eq. 4).

The softened Jeans mass is always ``M_J,s = (4 pi / 3) rho lambda_J,s^3 = M_J,N y^3``.

Numerics of the exact integrals
-------------------------------
The integrands diverge like ``(1 - x)^-1/2`` at the starting radius. They are rewritten without
the singularity or the cancellation: with ``x = sin^2(theta)`` the Plummer integrand becomes
``2 sin(theta) [(x^2+f^2)(1+f^2)(A+B)/(1+x)]^1/2`` (A, B the two inverse square roots), the
Wendland ``f >= 1`` integrand ``2 sin(theta) / G(x)^1/2`` with the polynomial
``G = (W(x/f) - W(1/f)) / (1 - x)`` written out exactly; the ``f < 1`` inner integral becomes,
with ``u = 1 - t^2``, ``2 t / (t^2 G_1 + 1 - f)^1/2``. Each is integrated with composite
Gauss-Legendre quadrature on geometrically refined panels (where the integrand changes on the
scale sqrt(f) or sqrt(1 - f)). Agreement with adaptive quadrature (scipy.integrate.quad) of the
paper's own form is better than 1e-10 over f = 1e-4 .. 1e5 (tests/criteria).

The ratio is tabulated once per kernel on a log grid in f (1e-6 .. 1e6, 0.003 dex) and
interpolated with a cubic spline in log-log; outside the grid the quadrature is used directly.
The interpolation error is below 1e-9 (tested against direct quadrature between grid points).

References
----------
Ploeckinger S., Nobels F. S. J., Schaller M., Schaye J., 2023, MNRAS, 528, 2930 (Appendix A,
Table 1).

Examples
--------
>>> import unyt
>>> n, T = 100 * unyt.cm**-3, 10 * unyt.K
>>> print(f"{float(free_fall_time(n, method='newtonian')):.1f} Myr")     # eq. (A10): 4.4 Myr
4.4 Myr
>>> print(f"{float(jeans_length(n, T)):.2f} pc")                          # eq. (A13): 1.5 pc
1.48 pc
>>> print(f"{float(jeans_mass(n, T)):.0f} Msun")                          # eq. (A14): 46 Msun
46 Msun
>>> round(float(free_fall_ratio(1.0, "plummer", "fit")), 2)             # sec. A2: "~2.0"
2.04
>>> round(float(free_fall_ratio(10.0, "plummer")), 1)                    # sec. A2: "~45"
45.0
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.interpolate import CubicSpline
from unyt import unyt_array, unyt_quantity

from ..errors import InvalidParameterError
from ..units import (
    G_INTERNAL,
    GAMMA,
    M_H_MSUN,
    MU,
    MYR_S,
    PC_CM,
    WENDLAND_SUPPORT_PER_EPS,
    X_H,
    k_B,
    m_H,
    to_internal,
)

__all__ = [
    "GRAVITY_KERNELS",
    "METHODS",
    "free_fall_time",
    "free_fall_ratio",
    "jeans_length",
    "jeans_mass",
    "softened_jeans_length",
    "softened_jeans_mass",
    "softened_jeans_ratio",
]

GRAVITY_KERNELS = ("wendland_c2", "plummer")
"""Softening kernels of the gravitational potential: Wendland C2 (SWIFT) and Plummer."""

METHODS = ("exact", "root", "fit")
"""Ways to compute the softened Jeans length; see the module docstring."""


_GRAVITY_ALIASES = {
    "wendland_c2": "wendland_c2", "wendland": "wendland_c2", "wendland c2": "wendland_c2",
    "wendland-c2": "wendland_c2", "c2": "wendland_c2", "wendlandc2": "wendland_c2",
    "plummer": "plummer",
}

# Wendland C2 potential polynomial W(u) = sum_k c_k u^k (eq. A24): -3u^7+15u^6-28u^5+21u^4-7u^2+3
_W_COEFFS = {0: 3.0, 2: -7.0, 4: 21.0, 5: -28.0, 6: 15.0, 7: -3.0}

# Quadrature: composite Gauss-Legendre, _PANELS geometric panels of _NODES nodes each.
_NODES = 24
_PANELS = 12
_GL_X, _GL_W = np.polynomial.legendre.leggauss(_NODES)

# Table of the free-fall ratio: log10 f grid.
_TABLE_LOG_F = np.linspace(-6.0, 6.0, 4001)  # 0.003 dex, has a node at f = 1 exactly


# ----------------------------------------------------------------------------------------------
# argument handling
# ----------------------------------------------------------------------------------------------
# The plain-array helpers below (gravity_kernel_name, check_method, rho_from_nH, jeans_length_pc,
# jeans_ratio_*, ratio_tables, softened_jeans_length_pc) have public names because zones.py and plane.py
# of this subpackage use them; they are not in __all__ and not part of the documented API.
def gravity_kernel_name(kernel: str) -> str:
    key = str(kernel).strip().lower()
    try:
        return _GRAVITY_ALIASES[key]
    except KeyError:
        raise InvalidParameterError("kernel", kernel, f"unknown softening kernel; known: "
                                    f"{', '.join(GRAVITY_KERNELS)}") from None


def check_method(method: str, allowed: tuple[str, ...]) -> str:
    key = str(method).strip().lower()
    if key not in allowed:
        raise InvalidParameterError("method", method, f"unknown method; known: {', '.join(allowed)}")
    return key


def _as_array(value, kind: str, name: str, positive: bool = False) -> np.ndarray:
    """Convert to internal float64 and check: finite, >= 0 (or > 0 if ``positive``)."""
    arr = np.asarray(to_internal(value, kind, name), dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise InvalidParameterError(name, value, "must be finite")
    if positive and np.any(arr <= 0):
        raise InvalidParameterError(name, value, "must be positive")
    if np.any(arr < 0):
        raise InvalidParameterError(name, value, "must be >= 0")
    return arr



def _gas_state(nH, T) -> tuple[np.ndarray, np.ndarray]:
    """Checked n_H [cm^-3] (> 0) and T [K] (>= 0) as float64 arrays."""
    return _as_array(nH, "number_density", "nH", positive=True), _as_array(T, "temperature", "T")


def _softened_inputs(nH, T, softening, kernel: str, method: str):
    """Checked inputs of the softened Jeans scales: n_H [cm^-3], T [K], epsilon [pc], kernel and method names."""
    kernel = gravity_kernel_name(kernel)
    method = check_method(method, METHODS)
    n, temp = _gas_state(nH, T)
    return n, temp, _as_array(softening, "length", "softening"), kernel, method

def _wrap(values: np.ndarray, unit: str):
    values = np.asarray(values, dtype=np.float64)
    if values.ndim == 0:
        return unyt_quantity(float(values), unit)
    return unyt_array(values, unit)


# ----------------------------------------------------------------------------------------------
# Newtonian scales in the internal system (pc, Msun, Myr, K, cm^-3)
# ----------------------------------------------------------------------------------------------
def rho_from_nH(nH_cm3, X_H: float = X_H):
    """Mass density in Msun/pc^3 of gas with n_H in cm^-3: rho = n_H m_H / X_H."""
    return np.asarray(nH_cm3, dtype=np.float64) * M_H_MSUN / X_H * PC_CM**3


def _t_ff_newton_Myr(nH_cm3, X_H: float = X_H):
    """Newtonian free-fall time (A9) in Myr."""
    return np.sqrt(3.0 * np.pi / (32.0 * G_INTERNAL * rho_from_nH(nH_cm3, X_H)))


_KB_OVER_MH = float(k_B.to("erg/K")) / float(m_H.to("g"))  # cm^2 s^-2 K^-1


def _c_s_pc_Myr(T_K, mu: float = MU, gamma: float = GAMMA):
    """Adiabatic sound speed (A2) in pc/Myr."""
    return np.sqrt(gamma * _KB_OVER_MH * np.asarray(T_K, dtype=np.float64) / mu) * MYR_S / PC_CM


def jeans_length_pc(nH_cm3, T_K, mu: float = MU, gamma: float = GAMMA, X_H: float = X_H):
    """Newtonian Jeans length (A11-A12) in pc."""
    return _t_ff_newton_Myr(nH_cm3, X_H) * _c_s_pc_Myr(T_K, mu, gamma)


def _jeans_mass_Msun(nH_cm3, T_K, mu: float = MU, gamma: float = GAMMA, X_H: float = X_H):
    """Newtonian Jeans mass (A14) in Msun."""
    return 4.0 * np.pi / 3.0 * rho_from_nH(nH_cm3, X_H) * jeans_length_pc(nH_cm3, T_K, mu, gamma, X_H) ** 3


# ----------------------------------------------------------------------------------------------
# exact free-fall ratio by quadrature
# ----------------------------------------------------------------------------------------------
def _composite_gl(integrand, lower, upper, refine_at, *args):
    """Integrate ``integrand(t, *args)`` from ``lower`` to ``upper`` for many problems at once.

    Each problem i has its own panel edges: 0-width first panel [lower, lower + d_i q_i], then
    panels growing geometrically to ``upper``, where q_i = ``refine_at`` (as a fraction of the
    interval, clipped to [1e-12, 0.5]). ``args`` broadcast against the problems (shape (m,)).
    """
    refine_at = np.clip(np.asarray(refine_at, dtype=np.float64), 1e-12, 0.5)
    span = upper - lower
    # panel edges, shape (m, P+1): lower, then lower + span * geomspace(q, 1, P)
    fractions = refine_at[:, None] ** np.linspace(1.0, 0.0, _PANELS)[None, :]
    edges = np.concatenate([np.full((refine_at.size, 1), lower), lower + span * fractions], axis=1)
    a, b = edges[:, :-1], edges[:, 1:]
    half = 0.5 * (b - a)
    nodes = (a + half)[..., None] + half[..., None] * _GL_X  # (m, P, n)
    weights = half[..., None] * _GL_W
    expanded = [np.asarray(arg, dtype=np.float64)[:, None, None] for arg in args]
    return np.sum(integrand(nodes, *expanded) * weights, axis=(1, 2))


def _plummer_integrand(theta, f):
    # x = sin^2 theta removes the (1-x)^-1/2 end-point singularity of A18 and the cancellation
    # in [x^2+f^2]^-1/2 - [1+f^2]^-1/2 = (1-x^2) / ((x^2+f^2)(1+f^2)(A+B)).
    s = np.sin(theta)
    x = s * s
    a2 = x * x + f * f
    b2 = 1.0 + f * f
    return 2.0 * s * np.sqrt(a2 * b2 * (1.0 / np.sqrt(a2) + 1.0 / np.sqrt(b2)) / (1.0 + x))


def _wendland_g(x, u0):
    """(W(x u0) - W(u0)) / (1 - x) as a polynomial, without cancellation at x -> 1."""
    total = np.zeros(np.broadcast(x, u0).shape)
    partial = np.zeros_like(total)  # 1 + x + ... + x^(k-1)
    power = np.ones_like(total)
    for k in range(1, 8):
        partial = partial + power
        power = power * x
        c = _W_COEFFS.get(k)
        if c is not None:
            total = total - c * u0**k * partial
    return total


def _wendland_outer_integrand(theta, u0):
    # f >= 1 (A29): x = sin^2 theta; W(x/f) - W(1/f) = (1 - x) G(x)
    s = np.sin(theta)
    return 2.0 * s / np.sqrt(_wendland_g(s * s, u0))


def _wendland_inner_integrand(t, f):
    # f < 1 (A33), inner integral: u = 1 - t^2; W(u) - f = t^2 G_1(u) + (1 - f)
    u = 1.0 - t * t
    return 2.0 * t / np.sqrt(t * t * _wendland_g(u, 1.0) + (1.0 - f))


def _ratio_quadrature(f, kernel: str) -> np.ndarray:
    """Exact t_ff,s / t_ff,N by quadrature (A18, A29, A33) for an array of f > 0."""
    f = np.atleast_1d(np.asarray(f, dtype=np.float64)).ravel()
    out = np.ones_like(f)
    positive = f > 0
    if kernel == "plummer":
        fp = f[positive]
        integral = _composite_gl(_plummer_integrand, 0.0, 0.5 * np.pi, np.sqrt(fp) / 8.0, fp)
        out[positive] = 2.0 / np.pi * integral
        return out
    outer = f >= 1.0
    if np.any(outer):
        fo = f[outer]
        integral = _composite_gl(_wendland_outer_integrand, 0.0, 0.5 * np.pi, np.full(fo.size, 0.5), 1.0 / fo)
        out[outer] = 2.0 / np.pi * np.sqrt(fo) * integral
    inner = positive & ~outer
    if np.any(inner):
        fi = f[inner]
        c = np.sqrt(1.0 / fi - 1.0)
        integral = _composite_gl(_wendland_inner_integrand, 0.0, 1.0, np.sqrt(1.0 - fi) / 8.0, fi)
        out[inner] = 2.0 / np.pi * (fi * c + np.arctan(c) + fi**1.5 * integral)
    return out


@lru_cache(maxsize=None)
def ratio_tables(kernel: str):
    """Splines for one kernel, built once on first use from the exact free-fall ratio r(f).

    Returns ``(ratio, jeans, jeans_range, inverse, inverse_range)``: log r(log f);
    log y(log s) with s = f r(f), y = r(f); and the inverse of lambda_J,s(lambda_J,N) at fixed
    epsilon, log(lambda_J,N / eps) as a function of log(lambda_J,s / eps).
    """
    f = 10.0**_TABLE_LOG_F
    r = _ratio_quadrature(f, kernel)
    log_r = np.log10(r)
    ratio_spline = CubicSpline(_TABLE_LOG_F, log_r)
    log_s = _TABLE_LOG_F + log_r  # s = f r(f) (strictly increasing), y = r(f)
    jeans_spline = CubicSpline(log_s, log_r)
    # lambda_J,N / eps = k / s and lambda_J,s / eps = k y / s with k = 1 (Plummer) or 3 (H = 3 eps)
    log_k = 0.0 if kernel == "plummer" else np.log10(WENDLAND_SUPPORT_PER_EPS)
    log_L = (log_k - log_s)[::-1]
    log_phi = (log_k + log_r - log_s)[::-1]  # strictly increasing in log_L
    inverse_spline = CubicSpline(log_phi, log_L)
    return ratio_spline, jeans_spline, (log_s[0], log_s[-1]), inverse_spline, (log_phi[0], log_phi[-1])


def _ratio_exact(f, kernel: str) -> np.ndarray:
    f = np.asarray(f, dtype=np.float64)
    out = np.ones(f.shape)
    with np.errstate(divide="ignore"):
        log_f = np.log10(f)
    inside = (log_f >= _TABLE_LOG_F[0]) & (log_f <= _TABLE_LOG_F[-1])
    spline = ratio_tables(kernel)[0]
    out[inside] = 10.0 ** spline(log_f[inside])
    outside = ~inside & (f > 0)
    if np.any(outside):
        out[outside] = _ratio_quadrature(f[outside], kernel)
    return out


def _ratio_fit(f, kernel: str) -> np.ndarray:
    f = np.asarray(f, dtype=np.float64)
    if kernel == "plummer":
        return (1.0 + 2.0 ** (2.0 / 3.0) * f**2) ** 0.75  # (A19)
    return np.sqrt(1.0 + f**3 / 7.0)  # (A34)


def free_fall_ratio(f, kernel: str = "wendland_c2", method: str = "exact"):
    """Slow-down of the softened free fall, ``t_ff,s / t_ff,N``, as a function of f.

    Parameters
    ----------
    f : float or array_like, dimensionless, >= 0
        Softening over radius. For ``kernel="plummer"`` this is ``f_P = epsilon / R`` (A18); for
        ``kernel="wendland_c2"`` it is ``f_W = H / R`` with the support ``H = 3 epsilon`` of the
        Wendland C2 gravity kernel (A29, A33), as in the paper.
    kernel : {"wendland_c2", "plummer"}
    method : {"exact", "fit", "quadrature"}
        ``"exact"``: the exact integrals through the cached table (direct quadrature outside
        f = 1e-6 .. 1e6); ``"quadrature"``: always direct quadrature (slower; the table's
        reference); ``"fit"``: (A19) or (A34).

    Returns
    -------
    numpy.ndarray or float
        ``t_ff,s / t_ff,N`` (>= 1, equal to 1 at f = 0), same shape as ``f``.

    Notes
    -----
    Ploeckinger et al. (2023), eqs. (A18), (A19), (A29), (A33), (A34). For f >> 1 the ratio
    grows like f^1.5 (eq. 3): doubling the softening slows the collapse by 2^1.5 = 2.8.

    Examples
    --------
    >>> round(float(free_fall_ratio(0.0)), 6)
    1.0
    >>> r = free_fall_ratio([100.0, 200.0], "plummer")
    >>> round(float(r[1] / r[0]), 2)                        # sec. 2: "a factor of 2.8"
    2.83
    """
    kernel = gravity_kernel_name(kernel)
    method = check_method(method, ("exact", "fit", "quadrature"))
    f_arr = np.asarray(f, dtype=np.float64)
    if np.any(~np.isfinite(f_arr)) or np.any(f_arr < 0):
        raise InvalidParameterError("f", f, "must be finite and >= 0")
    if method == "fit":
        out = _ratio_fit(f_arr, kernel)
    elif method == "quadrature":
        out = _ratio_quadrature(f_arr, kernel).reshape(f_arr.shape)
    else:
        out = _ratio_exact(f_arr, kernel)
    return float(out) if out.ndim == 0 else out


# ----------------------------------------------------------------------------------------------
# softened Jeans length ratio y(s)
# ----------------------------------------------------------------------------------------------
def jeans_ratio_root(s, kernel: str) -> np.ndarray:
    """Root y >= 1 of (A20) or (A35) by Newton's method.

    F(y) is convex and increasing for y >= 1 and F(1) <= 0, so Newton started to the right of the
    root converges monotonically. The start is min(upper bound, 1.25 x the fit A21/A36), which is
    to the right of the root (the fits are within 10 per cent of it) and needs ~5 steps.
    """
    s = np.asarray(s, dtype=np.float64)
    if kernel == "plummer":
        c = 2.0 ** (2.0 / 3.0) * s**2
        upper = (1.0 + c) ** 0.75  # F(upper) >= 0

        def step(y, c):
            F = y ** (10.0 / 3.0) - y**2 - c
            dF = 10.0 / 3.0 * y ** (7.0 / 3.0) - 2.0 * y
            return F / dF
    else:
        c = s**3 / 7.0  # s = H / lambda_J,N
        upper = np.sqrt(1.0 + c)  # F(upper) >= 0

        def step(y, c):
            F = y**5 - y**3 - c
            dF = 5.0 * y**4 - 3.0 * y**2
            return F / dF
    y = np.minimum(upper, 1.25 * jeans_ratio_fit(s, kernel))
    y, c = np.array(y, dtype=np.float64, ndmin=1), np.array(np.broadcast_to(c, np.shape(y)), ndmin=1)
    active = np.ones(y.shape, dtype=bool)
    for _ in range(100):
        dy = step(y[active], c[active])
        y[active] = np.maximum(y[active] - dy, 1.0)
        done = np.abs(dy) <= 1e-14 * y[active]
        active[np.flatnonzero(active)[done]] = False
        if not active.any():
            break
    return y.reshape(np.shape(s)) if np.ndim(s) else y[0]


def jeans_ratio_fit(s, kernel: str) -> np.ndarray:
    s = np.asarray(s, dtype=np.float64)
    if kernel == "plummer":
        return (1.0 + 1.42 * s**1.5) ** 0.4  # (A21)
    return (1.0 + 0.27 * s**2) ** 0.3  # (A36), s = H / lambda_J,N; exponent 3/10 (Table 1 typo: 9/10)


def jeans_ratio_exact(s, kernel: str) -> np.ndarray:
    s = np.asarray(s, dtype=np.float64)
    out = np.ones(s.shape)
    _, spline, (lo, hi), _, _ = ratio_tables(kernel)
    with np.errstate(divide="ignore"):
        log_s = np.log10(s)
    inside = (log_s >= lo) & (log_s <= hi)
    out[inside] = 10.0 ** spline(log_s[inside])
    outside = ~inside & (s > 0)
    if np.any(outside):
        # bisection in log y on y = r(s / y); y in [1, y_root_upper]
        so = s[outside]
        lo_y = np.zeros(so.size)
        hi_y = np.log10(np.maximum(jeans_ratio_root(so, kernel), 1.0)) + 1.0
        for _ in range(60):
            mid = 0.5 * (lo_y + hi_y)
            y = 10.0**mid
            too_small = y < _ratio_quadrature(so / y, kernel)
            lo_y = np.where(too_small, mid, lo_y)
            hi_y = np.where(too_small, hi_y, mid)
        out[outside] = 10.0 ** (0.5 * (lo_y + hi_y))
    return out


def softened_jeans_ratio(eps_over_lambda, kernel: str = "wendland_c2", method: str = "exact"):
    """Softened over Newtonian Jeans length, ``y = lambda_J,s / lambda_J,N``.

    Parameters
    ----------
    eps_over_lambda : float or array_like, dimensionless, >= 0
        Plummer-equivalent softening over the Newtonian Jeans length, ``epsilon / lambda_J,N``,
        for both kernels (the Wendland C2 support is H = 3 epsilon).
    kernel : {"wendland_c2", "plummer"}
    method : {"exact", "root", "fit"}
        See the module docstring: exact free fall (tabulated), (A20)/(A35), or (A21)/(A36).

    Returns
    -------
    numpy.ndarray or float
        y >= 1; the Jeans mass ratio is y^3.

    Examples
    --------
    >>> round(float(softened_jeans_ratio(1.0, "wendland_c2", "fit")), 4)   # (1 + 2.43)^0.3
    1.4474
    """
    kernel = gravity_kernel_name(kernel)
    method = check_method(method, METHODS)
    x = np.asarray(eps_over_lambda, dtype=np.float64)
    if np.any(~np.isfinite(x)) or np.any(x < 0):
        raise InvalidParameterError("eps_over_lambda", eps_over_lambda, "must be finite and >= 0")
    s = x if kernel == "plummer" else WENDLAND_SUPPORT_PER_EPS * x
    out = {"exact": jeans_ratio_exact, "root": jeans_ratio_root, "fit": jeans_ratio_fit}[method](s, kernel)
    out = np.asarray(out)
    return float(out) if out.ndim == 0 else out


def softened_jeans_length_pc(nH_cm3, T_K, eps_pc, kernel: str, method: str,
                              mu: float = MU, gamma: float = GAMMA, X_H: float = X_H):
    """Softened Jeans length in pc (internal core; kernel and method already checked)."""
    lam = jeans_length_pc(nH_cm3, T_K, mu, gamma, X_H)
    with np.errstate(divide="ignore", invalid="ignore"):
        x = np.where(lam > 0, np.asarray(eps_pc, dtype=np.float64) / lam, np.inf)
    x = np.broadcast_to(x, np.broadcast(lam, x).shape)
    finite = np.isfinite(x)
    y = np.full(x.shape, np.inf)
    s = x[finite] if kernel == "plummer" else WENDLAND_SUPPORT_PER_EPS * x[finite]
    y[finite] = {"exact": jeans_ratio_exact, "root": jeans_ratio_root, "fit": jeans_ratio_fit}[method](s, kernel)
    with np.errstate(invalid="ignore"):
        out = lam * y
    # lambda_J,N = 0 (T = 0): y grows like s^(3/5) (both kernels), so lambda_J,s ~ lambda_J,N^(2/5) -> 0
    return np.where(finite, out, 0.0)


# ----------------------------------------------------------------------------------------------
# public functions with units
# ----------------------------------------------------------------------------------------------
def free_fall_time(nH, radius=None, softening=None, kernel: str = "wendland_c2", method: str = "exact",
                   X_H: float = X_H):
    """Free-fall time of a uniform sphere of density ``nH`` and radius ``radius``.

    Parameters
    ----------
    nH : unyt_array, number density
        Hydrogen number density.
    radius : unyt_array, length, optional
        Initial radius R (not needed for ``method="newtonian"``).
    softening : unyt_array, length, optional
        Plummer-equivalent softening epsilon (Wendland C2 support H = 3 epsilon); not needed for
        ``method="newtonian"``; 0 gives the Newtonian time.
    kernel : {"wendland_c2", "plummer"}
    method : {"exact", "fit", "newtonian"}
        Exact integrals (A18, A29, A33), the fits (A19, A34), or Newtonian (A9).
    X_H : float
        Hydrogen mass fraction (rho = n_H m_H / X_H).

    Returns
    -------
    unyt_array, time in Myr
        Broadcast over ``nH``, ``radius`` and ``softening``.

    Examples
    --------
    >>> import unyt
    >>> n = 100 * unyt.cm**-3
    >>> t = free_fall_time(n, 10 * unyt.pc, 100 * unyt.pc, kernel="plummer")    # f_P = 10
    >>> print(f"{float(t / free_fall_time(n, method='newtonian')):.1f}")        # sec. A2: ~45
    45.0
    """
    method = check_method(method, ("exact", "fit", "newtonian"))
    n = _as_array(nH, "number_density", "nH", positive=True)
    t_n = _t_ff_newton_Myr(n, X_H)
    if method == "newtonian":
        return _wrap(t_n, "Myr")
    kernel = gravity_kernel_name(kernel)
    if radius is None or softening is None:
        raise InvalidParameterError("radius/softening", None, f"needed for method={method!r}")
    R = _as_array(radius, "length", "radius", positive=True)
    eps = _as_array(softening, "length", "softening")
    f = eps / R if kernel == "plummer" else WENDLAND_SUPPORT_PER_EPS * eps / R
    ratio = _ratio_fit(f, kernel) if method == "fit" else _ratio_exact(f, kernel)
    return _wrap(t_n * ratio, "Myr")


def jeans_length(nH, T, mu: float = MU, gamma: float = GAMMA, X_H: float = X_H):
    """Newtonian Jeans length lambda_J,N = t_ff,N c_s (eqs. A11-A13).

    Parameters
    ----------
    nH : unyt_array, number density
    T : unyt_array, temperature
    mu, gamma, X_H : float
        Mean molecular weight, adiabatic index, hydrogen mass fraction.

    Returns
    -------
    unyt_array, length in pc
        ``1.5 pc (T/10 K)^1/2 (n_H/100 cm^-3)^-1/2`` with the default constants.

    Examples
    --------
    >>> import unyt
    >>> print(f"{float(jeans_length(1 * unyt.cm**-3, 1e4 * unyt.K)):.0f} pc")
    469 pc
    """
    n, temp = _gas_state(nH, T)
    return _wrap(jeans_length_pc(n, temp, mu, gamma, X_H), "pc")


def jeans_mass(nH, T, mu: float = MU, gamma: float = GAMMA, X_H: float = X_H):
    """Newtonian Jeans mass M_J,N = (4 pi / 3) rho lambda_J,N^3 (eq. A14).

    Parameters
    ----------
    nH, T, mu, gamma, X_H
        As for :func:`jeans_length`: n_H and T as unyt arrays (broadcast), the mean molecular
        weight, adiabatic index and hydrogen mass fraction.

    Returns
    -------
    unyt_array, mass in Msun
        ``46 Msun (T/10 K)^3/2 (n_H/100 cm^-3)^-1/2`` with the default constants: the mass of a
        sphere of radius lambda_J,N at rho = n_H m_H / X_H.

    Examples
    --------
    >>> import unyt
    >>> print(f"{float(jeans_mass(100 * unyt.cm**-3, 30 * unyt.K)):.0f} Msun")   # Fig. 1: ~1e2
    238 Msun
    """
    n, temp = _gas_state(nH, T)
    return _wrap(_jeans_mass_Msun(n, temp, mu, gamma, X_H), "Msun")


def softened_jeans_length(nH, T, softening, kernel: str = "wendland_c2", method: str = "exact",
                          mu: float = MU, gamma: float = GAMMA, X_H: float = X_H):
    """Jeans length for softened gravity, lambda_J,s (Appendix A; eqs. 4, A20-A21, A35-A36).

    Parameters
    ----------
    nH : unyt_array, number density
    T : unyt_array, temperature
    softening : unyt_array, length
        Plummer-equivalent softening epsilon (>= 0; 0 gives the Newtonian Jeans length).
    kernel : {"wendland_c2", "plummer"}
    method : {"exact", "root", "fit"}
        Root of the exact free fall, of (A20)/(A35), or the fits (A21)/(A36).
    mu, gamma, X_H : float

    Returns
    -------
    unyt_array, length in pc
        Broadcast over ``nH``, ``T``, ``softening``; always >= lambda_J,N.

    Examples
    --------
    >>> import unyt
    >>> n, T = 100 * unyt.cm**-3, 30 * unyt.K
    >>> print(f"{float(jeans_length(n, T)):.2f} pc")
    2.57 pc
    >>> print(f"{float(softened_jeans_length(n, T, 100 * unyt.pc)):.1f} pc")   # Wendland C2, exact
    30.5 pc
    """
    n, temp, eps, kernel, method = _softened_inputs(nH, T, softening, kernel, method)
    return _wrap(softened_jeans_length_pc(n, temp, eps, kernel, method, mu, gamma, X_H), "pc")


def softened_jeans_mass(nH, T, softening, kernel: str = "wendland_c2", method: str = "exact",
                        mu: float = MU, gamma: float = GAMMA, X_H: float = X_H):
    """Jeans mass for softened gravity, M_J,s = (4 pi / 3) rho lambda_J,s^3 (eqs. 6, A22, A37).

    Parameters
    ----------
    nH, T, softening, kernel, method, mu, gamma, X_H
        As for :func:`softened_jeans_length`: n_H, T and the Plummer-equivalent epsilon as unyt
        arrays (broadcast), the gravity kernel and the way lambda_J,s is computed.

    Returns
    -------
    unyt_array, mass in Msun

    Notes
    -----
    Fig. 1 of the paper: at a few tens of K and n_H = 100 cm^-3, M_J,N ~ 1e2 Msun while
    M_J,s ~ 1e5 Msun for epsilon = 100 pc and ~ 1e7 Msun for epsilon = 1000 pc.

    Examples
    --------
    >>> import unyt
    >>> n, T = 100 * unyt.cm**-3, 30 * unyt.K
    >>> m = softened_jeans_mass(n, T, [100, 1000] * unyt.pc, kernel="plummer", method="fit")
    >>> print(" ".join(f"{v:.1e}" for v in m.to_value("Msun")))     # Fig. 1: ~1e5, ~1e7
    2.6e+05 1.7e+07
    """
    n, temp, eps, kernel, method = _softened_inputs(nH, T, softening, kernel, method)
    lam = softened_jeans_length_pc(n, temp, eps, kernel, method, mu, gamma, X_H)
    return _wrap(4.0 * np.pi / 3.0 * rho_from_nH(n, X_H) * lam**3, "Msun")
