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

Particles are processed in groups that share a tree leaf (in the spirit of SWIFT's cells): one
tree walk per group collects the candidates around the group's box, and each particle filters its
own ball from that short, contiguous list. The first particle of a group starts from the tree's
local density estimate (or the given guess), the next ones from the previous particle's H. Groups
are fixed by the tree, not by the threads, so results do not depend on the number of threads.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ._kernel_core import shape, shape_and_dq
from ._tree import STACK_SIZE, gather_ball

__all__ = ["solve_groups", "group_guesses", "MAX_ITERATIONS", "MAX_GATHERS"]

MAX_ITERATIONS = 100
"""Newton/bisection steps per particle before it is flagged as not converged."""
MAX_GATHERS = 60
"""Ball gathers per particle before it is flagged as not converged."""

FOUR_PI_3 = 4.0 * math.pi / 3.0
GROUP_MARGIN = 1.15  # group gather radius over the largest starting support in the group
GROUP_ATTEMPTS = 3  # group gathers before the remaining particles gather alone
GUESS_MIN_COUNT = 16  # particles of the node whose density sets the starting support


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


@njit(cache=True)
def _g(count, r, m, inv_h, kernel_id, mass_weighted, m_i):
    if mass_weighted:
        return _sum(count, r, m, inv_h, kernel_id) / m_i
    return _count_sum(count, r, inv_h, kernel_id)


@njit(cache=True)
def _solve_buffer(count, r, m, m_i, R, Hg, kernel_id, T, mass_weighted, H_min, tol):
    """Root of g(H) = T in (0, R] from the cached distances (g(R) >= T is known).

    Returns (H, iterations, converged, at_h_min).
    """
    if H_min > 0.0 and _g(count, r, m, 1.0 / H_min, kernel_id, mass_weighted, m_i) >= T:
        return H_min, 0, True, True
    # weight at zero distance: the particle itself and exact duplicates
    g0 = 0.0
    rpos = np.inf
    f0 = shape(kernel_id, 0.0)
    for j in range(count):
        if r[j] == 0.0:
            g0 += f0 * (m[j] / m_i if mass_weighted else 1.0)
        elif r[j] < rpos:
            rpos = r[j]
    if g0 >= T:  # no root: more duplicates than neighbours wanted
        return (rpos if rpos < np.inf else R), 0, False, False
    lo_h = H_min
    hi_h = R
    H = min(Hg, R)
    if H <= lo_h:
        H = math.sqrt(lo_h * hi_h) if lo_h > 0.0 else 0.5 * hi_h
    lnT = math.log(T)
    for it in range(MAX_ITERATIONS):
        if mass_weighted:
            s, ds = _sums(count, r, m, 1.0 / H, kernel_id)
            s /= m_i
            ds /= m_i
        else:
            s, ds = _sums_unweighted(count, r, 1.0 / H, kernel_id)
        if s == T:
            return H, it + 1, True, False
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
            return H, it + 1, True, False
    return H, MAX_ITERATIONS, False, False


@njit(cache=True)
def _finish(count, r, m, m_i, H, kernel_id, norm, mass_weighted):
    """Density (Msun/pc^3) and weighted neighbour number at support H."""
    inv_h = 1.0 / H
    rho_sum = 0.0
    count_sum = 0.0
    for j in range(count):
        q = r[j] * inv_h
        if q < 1.0:
            f = shape(kernel_id, q)
            rho_sum += m[j] * f
            count_sum += f
    rho = norm * rho_sum * inv_h * inv_h * inv_h
    if mass_weighted:
        ngb = FOUR_PI_3 * norm * rho_sum / m_i
    else:
        ngb = FOUR_PI_3 * norm * count_sum
    return rho, ngb


@njit(cache=True)
def _solve_alone(i, Hg, R, tpos, tmass, start, end, left, lo, hi, periodic, box, kernel_id, norm, T,
                 mass_weighted, H_min, H_max, cap_r, tol, buf_r, buf_m):
    """Solve particle i with its own ball gathers (grown until the root is bracketed).

    Returns (H, rho, ngb, iterations, converged, at_h_min, at_h_max, buf_r, buf_m).
    """
    n_total = tpos.shape[0]
    x = tpos[i, 0]
    y = tpos[i, 1]
    z = tpos[i, 2]
    m_i = tmass[i]
    capped = False
    if R >= cap_r:
        R = cap_r
        capped = True
    count = 0
    gR = 0.0
    for _ in range(MAX_GATHERS):
        count, buf_r, buf_m = gather_ball(x, y, z, R, tpos, tmass, start, end, left, lo, hi,
                                          periodic, box, buf_r, buf_m)
        for j in range(count):
            buf_r[j] = math.sqrt(buf_r[j])
        gR = _g(count, buf_r, buf_m, 1.0 / R, kernel_id, mass_weighted, m_i)
        if gR >= T or capped:
            break
        if count >= n_total:
            # every particle is inside already: g can still grow towards sum_j w_j
            g_inf = 0.0
            for j in range(count):
                g_inf += buf_m[j] / m_i if mass_weighted else 1.0
            g_inf *= shape(kernel_id, 0.0)
            if g_inf <= T:
                break
        grow = (T / gR) ** (1.0 / 3.0) * 1.1 if gR > 0.0 else 2.0
        R *= min(max(grow, 1.25), 4.0)
        if R >= cap_r:
            R = cap_r
            capped = True
    if gR < T:
        # no root below the cap: the H_max clamp, or too few particles / a box too small
        rho, ngb = _finish(count, buf_r, buf_m, m_i, R, kernel_id, norm, mass_weighted)
        at_max = R >= H_max
        return R, rho, ngb, 0, at_max, False, at_max, buf_r, buf_m
    H, iters, conv, at_min = _solve_buffer(count, buf_r, buf_m, m_i, R, Hg, kernel_id, T,
                                           mass_weighted, H_min, tol)
    rho, ngb = _finish(count, buf_r, buf_m, m_i, H, kernel_id, norm, mass_weighted)
    return H, rho, ngb, iters, conv, at_min, False, buf_r, buf_m


@njit(cache=True)
def _gather_group(cx, cy, cz, wx, wy, wz, R, tpos, tmass, start, end, left, lo, hi, periodic, box,
                  gx, gy, gz, gm):
    """Candidates within R of the box centred on (cx, cy, cz) with half-widths (wx, wy, wz).

    Positions are stored relative to the centre (minimum image). Returns the count, or -1 if the
    buffers are too small.
    """
    R2 = R * R
    stack = np.empty(STACK_SIZE + 4, np.int64)
    stack[0] = 0
    sp = 1
    count = 0
    cap = gx.shape[0]
    bx = box[0]
    by = box[1]
    bz = box[2]
    while sp > 0:
        sp -= 1
        node = stack[sp]
        # box-box gap, per dimension, on the circle for periodic boxes
        g2 = 0.0
        for d in range(3):
            c = cx if d == 0 else (cy if d == 1 else cz)
            w = wx if d == 0 else (wy if d == 1 else wz)
            dc = 0.5 * (lo[node, d] + hi[node, d]) - c
            if periodic:
                L = box[d]
                if dc > 0.5 * L:
                    dc -= L
                elif dc < -0.5 * L:
                    dc += L
            gap = abs(dc) - 0.5 * (hi[node, d] - lo[node, d]) - w
            if gap > 0.0:
                g2 += gap * gap
        if g2 >= R2:
            continue
        ch = left[node]
        if ch >= 0:
            stack[sp] = ch + 1
            stack[sp + 1] = ch
            sp += 2
            continue
        for k in range(start[node], end[node]):
            dx = tpos[k, 0] - cx
            dy = tpos[k, 1] - cy
            dz = tpos[k, 2] - cz
            if periodic:
                if dx > 0.5 * bx:
                    dx -= bx
                elif dx < -0.5 * bx:
                    dx += bx
                if dy > 0.5 * by:
                    dy -= by
                elif dy < -0.5 * by:
                    dy += by
                if dz > 0.5 * bz:
                    dz -= bz
                elif dz < -0.5 * bz:
                    dz += bz
            ex = max(abs(dx) - wx, 0.0)
            ey = max(abs(dy) - wy, 0.0)
            ez = max(abs(dz) - wz, 0.0)
            if ex * ex + ey * ey + ez * ez < R2:
                if count == cap:
                    return -1
                gx[count] = dx
                gy[count] = dy
                gz[count] = dz
                gm[count] = tmass[k]
                count += 1
    return count


@njit(cache=True, parallel=True)
def solve_groups(targets, group_start, group_guess, tpos, tmass, start, end, left, lo, hi, periodic, box,
                 kernel_id, norm, n_ngb, mass_weighted, H_min, H_max, H_guess, tol,
                 out_H, out_rho, out_ngb, out_iter, out_conv, out_hmin, out_hmax):
    """Solve g(H) = T and sum the density for the particles ``targets`` (tree-order indices).

    Targets come in groups that share a tree leaf (``targets[group_start[g]:group_start[g + 1]]``).
    One tree walk per group collects the candidates around the group's bounding box; each
    particle then filters its own ball from them. A particle whose ball outgrows the group's
    radius falls back to its own gathers.

    Parameters
    ----------
    targets : int64 (K,)
        Tree-order indices of the particles to solve, ascending.
    group_start : int64 (G + 1,)
        Group boundaries in ``targets``.
    group_guess : float64 (G,)
        Starting support of each group (pc), from the tree's local density.
    tpos, tmass : float64 (N, 3), (N,)
        Every particle's position (pc) and mass (Msun) in tree order.
    start, end, left, lo, hi : tree arrays of :func:`snapcheck.sph._tree.build_tree`.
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
    out_H, out_rho, out_ngb : float64 (K,)
        Support (pc), density (Msun/pc^3) and weighted neighbour number, written here.
    out_iter : int64 (K,)
        Newton/bisection steps.
    out_conv, out_hmin, out_hmax : bool (K,)
        Converged; clamped at H_min; clamped at H_max.
    """
    G = group_start.shape[0] - 1
    T = n_ngb / (FOUR_PI_3 * norm)
    cap_r = np.inf
    half_box = np.inf
    if periodic:
        half_box = 0.5 * min(box[0], min(box[1], box[2]))
        cap_r = half_box * (1.0 - 1e-12)
    cap_r = min(cap_r, H_max)
    for g in prange(G):
        _solve_group(g, targets, group_start, group_guess, tpos, tmass, start, end, left, lo, hi, periodic, box,
                     kernel_id, norm, T, mass_weighted, H_min, H_max, H_guess, tol, cap_r, half_box,
                     out_H, out_rho, out_ngb, out_iter, out_conv, out_hmin, out_hmax)


@njit(cache=True)
def _solve_group(g, targets, group_start, group_guess, tpos, tmass, start, end, left, lo, hi, periodic, box,
                 kernel_id, norm, T, mass_weighted, H_min, H_max, H_guess, tol, cap_r, half_box,
                 out_H, out_rho, out_ngb, out_iter, out_conv, out_hmin, out_hmax):
    # One group of solve_groups (kept out of the parallel loop: parfor lowering of a large body
    # is slow to compile).
    a = group_start[g]
    b = group_start[g + 1]
    buf_r = np.empty(256)
    buf_m = np.empty(256)
    # group box and first radius
    blo0 = np.inf
    blo1 = np.inf
    blo2 = np.inf
    bhi0 = -np.inf
    bhi1 = -np.inf
    bhi2 = -np.inf
    Rg = 0.0
    for t in range(a, b):
        i = targets[t]
        blo0 = min(blo0, tpos[i, 0])
        blo1 = min(blo1, tpos[i, 1])
        blo2 = min(blo2, tpos[i, 2])
        bhi0 = max(bhi0, tpos[i, 0])
        bhi1 = max(bhi1, tpos[i, 1])
        bhi2 = max(bhi2, tpos[i, 2])
        hg = H_guess[t] if H_guess[t] > 0.0 else group_guess[g]
        Rg = max(Rg, GROUP_MARGIN * hg)
    Rg = min(max(Rg, H_min), cap_r)
    cx = 0.5 * (blo0 + bhi0)
    cy = 0.5 * (blo1 + bhi1)
    cz = 0.5 * (blo2 + bhi2)
    wx = 0.5 * (bhi0 - blo0)
    wy = 0.5 * (bhi1 - blo1)
    wz = 0.5 * (bhi2 - blo2)
    half_diag = math.sqrt(wx * wx + wy * wy + wz * wz)
    todo = np.arange(a, b)
    ntodo = b - a
    r_need = np.zeros(b - a)
    capg = 1024
    gx = np.empty(capg)
    gy = np.empty(capg)
    gz = np.empty(capg)
    gm = np.empty(capg)
    for attempt in range(GROUP_ATTEMPTS):
        if periodic and half_diag + Rg >= 0.9 * half_box:
            break  # too close to half the box for a shared minimum image: solve alone
        while True:
            nc = _gather_group(cx, cy, cz, wx, wy, wz, Rg, tpos, tmass, start, end, left, lo, hi,
                               periodic, box, gx, gy, gz, gm)
            if nc >= 0:
                break
            capg *= 4
            gx = np.empty(capg)
            gy = np.empty(capg)
            gz = np.empty(capg)
            gm = np.empty(capg)
        if buf_r.shape[0] < nc:
            buf_r = np.empty(nc)
            buf_m = np.empty(nc)
        npend = 0
        H_prev = -1.0
        for idx in range(ntodo):
            t = todo[idx]
            i = targets[t]
            m_i = tmass[i]
            if attempt > 0:
                Hg = r_need[t - a] / 1.1
            elif H_guess[t] > 0.0:
                Hg = H_guess[t]
            elif H_prev > 0.0:
                Hg = H_prev
            else:
                Hg = group_guess[g]
            R = min(max(1.1 * Hg, H_min), Rg)
            px = tpos[i, 0] - cx
            py = tpos[i, 1] - cy
            pz = tpos[i, 2] - cz
            done = False
            gR = 0.0
            for _ in range(MAX_GATHERS):
                R2 = R * R
                count = 0
                for j in range(nc):
                    dx = gx[j] - px
                    dy = gy[j] - py
                    dz = gz[j] - pz
                    r2 = dx * dx + dy * dy + dz * dz
                    if r2 < R2:
                        buf_r[count] = math.sqrt(r2)
                        buf_m[count] = gm[j]
                        count += 1
                if mass_weighted:
                    gR, dgR = _sums(count, buf_r, buf_m, 1.0 / R, kernel_id)
                    gR /= m_i
                    dgR /= m_i
                else:
                    gR, dgR = _sums_unweighted(count, buf_r, 1.0 / R, kernel_id)
                if gR >= T:
                    # without a given guess, a Newton step in ln H from R itself gives the start
                    if not (attempt == 0 and H_guess[t] > 0.0) and dgR > 0.0 and gR > T:
                        Hg = R * math.exp(-(math.log(gR) - math.log(T)) * gR / dgR)
                    H, iters, conv, at_min = _solve_buffer(count, buf_r, buf_m, m_i, R, Hg, kernel_id,
                                                           T, mass_weighted, H_min, tol)
                    rho, ngb = _finish(count, buf_r, buf_m, m_i, H, kernel_id, norm, mass_weighted)
                    out_H[t] = H
                    out_rho[t] = rho
                    out_ngb[t] = ngb
                    out_iter[t] = iters
                    out_conv[t] = conv
                    out_hmin[t] = at_min
                    out_hmax[t] = False
                    H_prev = H
                    done = True
                    break
                if R >= Rg:
                    break
                grow = (T / gR) ** (1.0 / 3.0) * 1.1 if gR > 0.0 else 2.0
                R = min(R * min(max(grow, 1.25), 4.0), Rg)
            if not done:
                grow = (T / gR) ** (1.0 / 3.0) * 1.1 if gR > 0.0 else 2.0
                r_need[t - a] = min(R * min(max(grow, 1.25), 4.0), cap_r)
                todo[npend] = t
                npend += 1
        ntodo = npend
        if ntodo == 0 or Rg >= cap_r:
            break
        Rg = 0.0
        for idx in range(ntodo):
            Rg = max(Rg, r_need[todo[idx] - a])
    # whatever is left: each particle with its own gathers
    for idx in range(ntodo):
        t = todo[idx]
        i = targets[t]
        Hg = r_need[t - a] / 1.1 if r_need[t - a] > 0.0 else \
            (H_guess[t] if H_guess[t] > 0.0 else group_guess[g])
        R = min(max(1.1 * Hg, H_min), cap_r)
        H, rho, ngb, iters, conv, at_min, at_max, buf_r, buf_m = _solve_alone(
            i, Hg, R, tpos, tmass, start, end, left, lo, hi, periodic, box, kernel_id, norm, T,
            mass_weighted, H_min, H_max, cap_r, tol, buf_r, buf_m)
        out_H[t] = H
        out_rho[t] = rho
        out_ngb[t] = ngb
        out_iter[t] = iters
        out_conv[t] = conv
        out_hmin[t] = at_min
        out_hmax[t] = at_max


@njit(cache=True)
def group_guesses(start, end, left, lo, hi, n_ngb):
    """Starting support of every node: from the smallest ancestor (or itself) of >= 16 particles.

    The local density estimate is the node's particle count over its (padded) box volume;
    H = (3 N_ngb V / (4 pi n))^(1/3) is then the support that would hold N_ngb such particles.
    """
    M = start.shape[0]
    parent = np.full(M, -1, np.int64)
    for node in range(M):
        c = left[node]
        if c >= 0:
            parent[c] = node
            parent[c + 1] = node
    guess = np.empty(M)
    for node in range(M):
        a = node
        while parent[a] >= 0 and end[a] - start[a] < GUESS_MIN_COUNT:
            a = parent[a]
        n = end[a] - start[a]
        ext = 0.0
        for d in range(3):
            ext = max(ext, hi[a, d] - lo[a, d])
        pad = 0.25 * ext / max(n, 1) ** (1.0 / 3.0)
        vol = 1.0
        for d in range(3):
            vol *= hi[a, d] - lo[a, d] + pad
        if vol <= 0.0:
            vol = 1.0
        guess[node] = (n_ngb * vol / (FOUR_PI_3 * max(n, 1))) ** (1.0 / 3.0)
    return guess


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
