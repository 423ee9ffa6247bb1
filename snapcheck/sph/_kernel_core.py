"""Jitted kernel shapes keyed by ``Kernel.kernel_id``, for the numba density cores.

The shapes are the same functions as in :mod:`snapcheck.sph.kernels` (``f(q)`` on the support,
``q = r / H``, zero for ``q >= 1``), written as scalar numba functions so that the cores can switch
on a small integer instead of taking a Python callable (one compiled signature for all kernels).

Kernel ids (see :data:`snapcheck.sph.kernels.KERNELS`): 0 Wendland C2, 1 cubic spline,
2 quintic spline, 3 Wendland C4, 4 Wendland C6.
"""

from __future__ import annotations

from numba import njit

__all__ = ["shape", "shape_and_dq", "kernel_sum", "mass_and_count_sums"]


@njit(cache=True, nogil=True)
def shape(kernel_id: int, q: float) -> float:
    """Kernel shape f(q) for ``0 <= q``; zero for ``q >= 1``."""
    if q >= 1.0:
        return 0.0
    u = 1.0 - q
    if kernel_id == 0:
        u2 = u * u
        return u2 * u2 * (1.0 + 4.0 * q)
    if kernel_id == 1:
        if q < 0.5:
            return 1.0 - 6.0 * q * q + 6.0 * q * q * q
        return 2.0 * u * u * u
    if kernel_id == 2:
        f = u ** 5
        a = 2.0 / 3.0 - q
        if a > 0.0:
            f -= 6.0 * a ** 5
        b = 1.0 / 3.0 - q
        if b > 0.0:
            f += 15.0 * b ** 5
        return f
    if kernel_id == 3:
        u3 = u * u * u
        return u3 * u3 * (1.0 + 6.0 * q + 35.0 / 3.0 * q * q)
    u4 = u * u * u * u
    return u4 * u4 * (1.0 + 8.0 * q + 25.0 * q * q + 32.0 * q * q * q)


@njit(cache=True, nogil=True)
def shape_and_dq(kernel_id: int, q: float):
    """Kernel shape f(q) and its derivative df/dq; both zero for ``q >= 1``."""
    if q >= 1.0:
        return 0.0, 0.0
    u = 1.0 - q
    if kernel_id == 0:
        u3 = u * u * u
        return u3 * u * (1.0 + 4.0 * q), -20.0 * q * u3
    if kernel_id == 1:
        if q < 0.5:
            return 1.0 - 6.0 * q * q + 6.0 * q * q * q, -12.0 * q + 18.0 * q * q
        return 2.0 * u * u * u, -6.0 * u * u
    if kernel_id == 2:
        f = u ** 5
        d = -5.0 * u ** 4
        a = 2.0 / 3.0 - q
        if a > 0.0:
            f -= 6.0 * a ** 5
            d += 30.0 * a ** 4
        b = 1.0 / 3.0 - q
        if b > 0.0:
            f += 15.0 * b ** 5
            d -= 75.0 * b ** 4
        return f, d
    if kernel_id == 3:
        u5 = u ** 5
        return u5 * u * (1.0 + 6.0 * q + 35.0 / 3.0 * q * q), -56.0 / 3.0 * q * (1.0 + 5.0 * q) * u5
    u7 = u ** 7
    return (u7 * u * (1.0 + 8.0 * q + 25.0 * q * q + 32.0 * q * q * q),
            -22.0 * q * (1.0 + 7.0 * q + 16.0 * q * q) * u7)


# Reassociation lets LLVM vectorise the reductions (the sums then differ from a serial loop in the
# last bits only, the same way for any thread count); contraction allows fused multiply-adds.
_FAST = {"reassoc", "contract"}


@njit(cache=True, nogil=True, fastmath=_FAST)
def _wendland_c2_sums(count, r, m, inv_h, weighted):
    """Branch-free sum_j w_j f(q_j) and -sum_j w_j q_j f'(q_j) for Wendland C2 (``q`` clipped at 1)."""
    s = 0.0
    ds = 0.0
    if weighted:
        for j in range(count):
            q = min(r[j] * inv_h, 1.0)
            u = 1.0 - q
            u3 = u * u * u
            s += m[j] * (u3 * u * (1.0 + 4.0 * q))
            ds += m[j] * (20.0 * q * q * u3)
    else:
        for j in range(count):
            q = min(r[j] * inv_h, 1.0)
            u = 1.0 - q
            u3 = u * u * u
            s += u3 * u * (1.0 + 4.0 * q)
            ds += 20.0 * q * q * u3
    return s, ds


@njit(cache=True, nogil=True)
def kernel_sum(count, r, m, inv_h, kernel_id, mass_weighted):
    """The one kernel-sum loop of the numba core, over ``r[:count]`` (distances) and ``m[:count]``.

    Returns ``S = sum_j w_j f(q_j)`` and ``dS/dln H = -sum_j w_j q_j f'(q_j)`` with
    ``q_j = r_j inv_h`` (``inv_h = 1 / H``), ``w_j = m_j`` when ``mass_weighted`` and 1 otherwise;
    terms with ``q >= 1`` vanish. The density is ``norm / H^3`` times the mass-weighted ``S``; the
    h-rho solve takes its Newton step in ln H from the pair. Wendland C2 (SWIFT's default) has a
    branch-free, vectorised loop; the other kernels the generic one.
    """
    if kernel_id == 0:
        return _wendland_c2_sums(count, r, m, inv_h, mass_weighted)
    s = 0.0
    ds = 0.0
    for j in range(count):
        q = r[j] * inv_h
        if q < 1.0:
            f, df = shape_and_dq(kernel_id, q)
            w = m[j] if mass_weighted else 1.0
            s += w * f
            ds -= w * df * q
    return s, ds


@njit(cache=True, nogil=True, fastmath=_FAST)
def mass_and_count_sums(count, r, m, inv_h, kernel_id):
    """``sum_j m_j f(q_j)`` and ``sum_j f(q_j)`` in one pass (the density and SWIFT's neighbour number)."""
    sm = 0.0
    s1 = 0.0
    if kernel_id == 0:
        for j in range(count):
            q = min(r[j] * inv_h, 1.0)
            u = 1.0 - q
            f = u * u * u * u * (1.0 + 4.0 * q)
            sm += m[j] * f
            s1 += f
        return sm, s1
    for j in range(count):
        f = shape(kernel_id, r[j] * inv_h)
        sm += m[j] * f
        s1 += f
    return sm, s1
