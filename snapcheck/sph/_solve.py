"""The per-particle h-rho solve on cached ball gathers (private numba core).

For particle i with kernel support H, both neighbour definitions snapcheck knows reduce to one
equation in H (``f`` is the kernel shape on the support, ``norm`` its 3D normalisation):

    g(H) = sum_j w_j f(r_ij / H) = T,    T = N_ngb / ((4 pi / 3) norm)

* SWIFT (``w_j = 1``, unweighted): h^3 sum_j W(r_ij, h) = eta^3 with H = gamma_k h, i.e.
  N_ngb = (4 pi / 3) (gamma_k eta)^3 (57.27 for Wendland C2 and eta = 1.2348).
* Gadget-2/3/4 (``w_j = m_j / m_i``, the particle's own mass): (4 pi / 3) H^3 rho_i / m_i = N_ngb.

g increases with H. One ball gather of radius R, a little above the current guess of H, caches
every candidate distance; the root is then bracketed in (0, R] as soon as g(R) >= T, and found
by a safeguarded Newton iteration in ln H (exact in one step for a uniform medium, where
g is proportional to H^3) that re-uses the cached distances. Only when g(R) < T is the ball
gathered again, with a radius grown from the shortfall. The density is then the kernel sum at
the final H: rho_i = norm / H^3 sum_j m_j f(r_ij / H), the particle itself included.

Particles are processed in blocks of consecutive tree order; the first particle of a block starts
from a leaf-volume estimate and the next ones from the previous particle's H. Blocks are fixed by
index, not by thread, so results do not depend on the number of threads.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ._kernel_core import shape, shape_and_dq
from ._tree import gather_ball

__all__ = ["solve_blocks", "MAX_ITERATIONS", "MAX_GATHERS"]

MAX_ITERATIONS = 100
"""Newton/bisection steps per particle before it is flagged as not converged."""
MAX_GATHERS = 60
"""Ball gathers per particle before it is flagged as not converged."""

FOUR_PI_3 = 4.0 * math.pi / 3.0


@njit(cache=True)
def _sums(count, r, m, inv_h, kernel_id):
    s = 0.0
    ds = 0.0
    for j in range(count):
        q = r[j] * inv_h
        if q < 1.0:
            f, df = shape_and_dq(kernel_id, q)
            s += m[j] * f
            ds -= m[j] * df * q
    return s, ds


@njit(cache=True)
def _sum(count, r, m, inv_h, kernel_id):
    s = 0.0
    for j in range(count):
        q = r[j] * inv_h
        if q < 1.0:
            s += m[j] * shape(kernel_id, q)
    return s


@njit(cache=True)
def _count_sum(count, r, inv_h, kernel_id):
    s = 0.0
    for j in range(count):
        q = r[j] * inv_h
        if q < 1.0:
            s += shape(kernel_id, q)
    return s


@njit(cache=True, parallel=True)
def solve_blocks(targets, tpos, tmass, start, end, left, lo, hi, leaf_of, periodic, box,
                 kernel_id, norm, n_ngb, mass_weighted, H_min, H_max, H_guess, tol, block_size,
                 out_H, out_rho, out_ngb, out_iter, out_conv, out_hmin, out_hmax):
    """Solve g(H) = T and sum the density for the particles ``targets`` (tree-order indices).

    Parameters
    ----------
    targets : int64 (K,)
        Tree-order indices of the particles to solve, ascending.
    tpos, tmass : float64 (N, 3), (N,)
        Every particle's position (pc) and mass (Msun) in tree order.
    start, end, left, lo, hi, leaf_of : tree arrays (``leaf_of[k]`` is the leaf of tree slot k).
    periodic : bool
    box : float64 (3,)
        Box side lengths in pc (ignored for open boundaries).
    kernel_id : int
        :attr:`Kernel.kernel_id`.
    norm : float
        3D kernel normalisation.
    n_ngb : float
        Target (weighted) neighbour number N_ngb.
    mass_weighted : bool
        Gadget's definition (w_j = m_j / m_i) when true, SWIFT's (w_j = 1) when false.
    H_min, H_max : float
        Clamps on the support in pc; 0 for H_min and inf for H_max mean none.
    H_guess : float64 (K,)
        Starting supports in pc (<= 0: none).
    tol : float
        Relative tolerance on H.
    block_size : int
        Particles per block (fixed, so results do not depend on the thread count).
    out_H, out_rho, out_ngb : float64 (K,)
        Support (pc), density (Msun/pc^3) and weighted neighbour number, written here.
    out_iter : int64 (K,)
        Newton/bisection steps.
    out_conv, out_hmin, out_hmax : bool (K,)
        Converged; clamped at H_min; clamped at H_max.
    """
    K = targets.shape[0]
    n_total = tpos.shape[0]
    nblocks = (K + block_size - 1) // block_size
    T = n_ngb / (FOUR_PI_3 * norm)
    cap_r = np.inf
    if periodic:
        cap_r = 0.5 * min(box[0], min(box[1], box[2])) * (1.0 - 1e-12)
    cap_r = min(cap_r, H_max)
    for b in prange(nblocks):
        buf_r = np.empty(512)
        buf_m = np.empty(512)
        H_prev = -1.0
        for t in range(b * block_size, min(K, (b + 1) * block_size)):
            i = targets[t]
            x = tpos[i, 0]
            y = tpos[i, 1]
            z = tpos[i, 2]
            m_i = tmass[i]
            # --- starting guess
            if H_guess[t] > 0.0:
                Hg = H_guess[t]
            elif H_prev > 0.0:
                Hg = H_prev
            else:
                leaf = leaf_of[i]
                npl = end[leaf] - start[leaf]
                ext = 0.0
                for d in range(3):
                    ext = max(ext, hi[leaf, d] - lo[leaf, d])
                vol = 1.0
                for d in range(3):
                    vol *= max(hi[leaf, d] - lo[leaf, d], ext / max(npl, 1) ** (1.0 / 3.0))
                if vol <= 0.0:
                    vol = 1.0
                    for d in range(3):
                        vol *= max(hi[0, d] - lo[0, d], 1e-300)
                    npl = n_total
                Hg = (n_ngb * vol / (FOUR_PI_3 * npl)) ** (1.0 / 3.0)
            if not (Hg > 0.0 and Hg < np.inf):
                Hg = 1.0
            R = max(1.1 * Hg, H_min)
            capped = False
            if R >= cap_r:
                R = cap_r
                capped = True
            # --- gather until the root is bracketed in (0, R]
            converged = True
            at_max = False
            count = 0
            gR = 0.0
            for _ in range(MAX_GATHERS):
                count, buf_r, buf_m = gather_ball(x, y, z, R, tpos, tmass, start, end, left, lo, hi,
                                                  periodic, box, buf_r, buf_m)
                for j in range(count):
                    buf_r[j] = math.sqrt(buf_r[j])
                if mass_weighted:
                    gR = _sum(count, buf_r, buf_m, 1.0 / R, kernel_id) / m_i
                else:
                    gR = _count_sum(count, buf_r, 1.0 / R, kernel_id)
                if gR >= T:
                    break
                if capped:
                    break
                if count >= n_total:
                    # every particle is inside already: g can still grow towards sum_j w_j
                    g_inf = 0.0
                    for j in range(count):
                        g_inf += buf_m[j] / m_i if mass_weighted else 1.0
                    if g_inf <= T:
                        break
                grow = (T / gR) ** (1.0 / 3.0) * 1.1 if gR > 0.0 else 2.0
                R *= min(max(grow, 1.25), 4.0)
                if R >= cap_r:
                    R = cap_r
                    capped = True
            iters = 0
            if gR < T:
                # no root below the cap: H_max clamp, or too few particles / box too small
                H = R
                if R >= H_max:
                    at_max = True
                else:
                    converged = False
            elif H_min > 0.0 and _weighted(count, buf_r, buf_m, 1.0 / H_min, kernel_id,
                                           mass_weighted, m_i) >= T:
                H = H_min
                out_hmin[t] = True
            else:
                # zero-distance weight (the particle itself and exact duplicates)
                g0 = 0.0
                rpos = np.inf
                for j in range(count):
                    if buf_r[j] == 0.0:
                        g0 += buf_m[j] / m_i if mass_weighted else 1.0
                    elif buf_r[j] < rpos:
                        rpos = buf_r[j]
                if g0 >= T:
                    H = rpos if rpos < np.inf else R
                    converged = False
                else:
                    lo_h = H_min
                    hi_h = R
                    H = min(Hg, R)
                    if H <= lo_h:
                        H = math.sqrt(lo_h * hi_h) if lo_h > 0.0 else 0.5 * hi_h
                    lnT = math.log(T)
                    converged = False
                    for it in range(MAX_ITERATIONS):
                        iters = it + 1
                        if mass_weighted:
                            s, ds = _sums(count, buf_r, buf_m, 1.0 / H, kernel_id)
                            s /= m_i
                            ds /= m_i
                        else:
                            s, ds = _sums_unweighted(count, buf_r, 1.0 / H, kernel_id)
                        if s == T:
                            converged = True
                            break
                        if s > T:
                            hi_h = H
                        else:
                            lo_h = H
                        if ds > 0.0 and s > 0.0:
                            Hn = H * math.exp(-(math.log(s) - lnT) * s / ds)
                        else:
                            Hn = -1.0
                        if not (Hn > lo_h and Hn < hi_h):
                            Hn = math.sqrt(lo_h * hi_h) if lo_h > 0.0 else 0.5 * hi_h
                        done = abs(Hn - H) <= tol * H
                        H = Hn
                        if done:
                            converged = True
                            break
            inv_h = 1.0 / H
            rho_sum = _sum(count, buf_r, buf_m, inv_h, kernel_id)
            out_rho[t] = norm * rho_sum * inv_h * inv_h * inv_h
            if mass_weighted:
                out_ngb[t] = FOUR_PI_3 * norm * rho_sum / m_i
            else:
                out_ngb[t] = FOUR_PI_3 * norm * _count_sum(count, buf_r, inv_h, kernel_id)
            out_H[t] = H
            out_iter[t] = iters
            out_conv[t] = converged
            out_hmax[t] = at_max
            H_prev = H


@njit(cache=True)
def _sums_unweighted(count, r, inv_h, kernel_id):
    s = 0.0
    ds = 0.0
    for j in range(count):
        q = r[j] * inv_h
        if q < 1.0:
            f, df = shape_and_dq(kernel_id, q)
            s += f
            ds -= df * q
    return s, ds


@njit(cache=True)
def _weighted(count, r, m, inv_h, kernel_id, mass_weighted, m_i):
    if mass_weighted:
        return _sum(count, r, m, inv_h, kernel_id) / m_i
    return _count_sum(count, r, inv_h, kernel_id)
