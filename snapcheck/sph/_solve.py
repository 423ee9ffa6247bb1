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

Particles are processed in groups, the largest tree nodes of at most 64 particles (in the spirit
of SWIFT's cells): one tree walk per group lists the leaves around the group's box, and each
particle tests those leaves' boxes against its own ball and reads only the particles of the leaves
it overlaps (contiguous in tree order, no copy). The first particle of a group starts from the
tree's local density estimate (or the given guess), the next ones from the previous particle's H.
Groups are fixed by the tree, not by the threads, so results do not depend on the number of threads.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..geometry import minimum_image
from ._kernel_core import kernel_sum, mass_and_count_sums, shape
from ._tree import LEAF_ROWS, gather_leaves_growing

__all__ = ["solve_groups", "group_guesses", "own_ball", "MAX_ITERATIONS", "MAX_GATHERS", "GUESS_TRUST", "CONVERGED", "AT_H_MIN",
           "AT_H_MAX", "STALLED"]

MAX_ITERATIONS = 100
"""Newton/bisection steps per particle before it is flagged as not converged."""
MAX_GATHERS = 60
"""Ball gathers per particle before it is flagged as not converged."""

FOUR_PI_3 = 4.0 * math.pi / 3.0
GROUP_MARGIN = 1.15  # group gather radius over the largest starting support in the group
BALL_MARGIN = 1.1  # a particle's first ball radius over its starting support
# A given (trusted) starting support is often the answer to within the solver's tolerance (a stored
# h): a ball just above it brackets the root with 1.33 / 1.06 fewer candidates to sum. A guess too
# small costs one more filter of the group's leaves, so after the first such guess in a group its
# remaining particles take BALL_MARGIN (guesses a few per cent off are as cheap as without them)
GIVEN_GROUP_MARGIN = 1.1
GIVEN_BALL_MARGIN = 1.02
GROUP_ATTEMPTS = 3  # group gathers before the remaining particles gather alone
GUESS_MIN_COUNT = 16  # particles of the node whose density sets the starting support
GUESS_TRUST = 2.0  # a given starting support is used only within this factor of the tree's estimate
GROW_MIN = 1.25  # bounds on the growth of a ball radius that did not bracket the root
GROW_MAX = 4.0
NEWTON_SHRINK = 0.5  # a Newton step must be below this fraction of the step two iterations back
FIRST_CAPACITY = 4096  # starting size of the candidate buffers (grown when too small; kept across groups)
FIRST_LEAVES = 512  # starting size of a group's leaf list (x4 when too small; kept across groups): ~130 at 1e6


@njit(cache=True, nogil=True)
def _g(count, r, m, inv_h, kernel_id, mass_weighted, m_i):
    s, _ = kernel_sum(count, r, m, inv_h, kernel_id, mass_weighted)
    return s / m_i if mass_weighted else s


@njit(cache=True, nogil=True)
def _grow(R, gR, T):
    """Next ball radius after a gather of radius R that holds g(R) = gR < T."""
    grow = (T / gR) ** (1.0 / 3.0) * BALL_MARGIN if gR > 0.0 else 2.0
    return R * min(max(grow, GROW_MIN), GROW_MAX)


@njit(cache=True, nogil=True, fastmath={"reassoc"})
def _weight_at_zero(count, r, m, m_i, mass_weighted):
    """Sum of the weights w_j at zero distance (the particle itself and exact duplicates), branch-free."""
    w0 = 0.0
    if mass_weighted:
        for j in range(count):
            w0 += m[j] * (r[j] == 0.0)
        return w0 / m_i
    for j in range(count):
        w0 += 1.0 * (r[j] == 0.0)
    return w0


@njit(cache=True, nogil=True)
def _solve_buffer(count, r, m, m_i, R, Hg, kernel_id, T, mass_weighted, H_min, tol, max_iter):
    """Root of g(H) = T in (0, R] from the cached distances (g(R) >= T is known).

    A safeguarded Newton iteration in ln H (Press et al.'s ``rtsafe``): the root stays bracketed
    in (lo, hi]; a Newton step that leaves the bracket, or that is not below half the step of two
    iterations back (Newton oscillating between the two sides, as for an isolated particle far
    from a clump), is replaced by a bisection (geometric once lo > 0). The bracket at least halves
    every second step, so from any start in (0, R] the iteration converges in
    O(log2(ln(R / H) / tol)) steps.

    Returns (H, iterations, converged, at_h_min, stalled); ``stalled`` is true only when
    ``max_iter`` steps were not enough (``converged`` is then false), not when no root exists.
    """
    if H_min > 0.0 and _g(count, r, m, 1.0 / H_min, kernel_id, mass_weighted, m_i) >= T:
        return H_min, 0, True, True, False
    if shape(kernel_id, 0.0) * _weight_at_zero(count, r, m, m_i, mass_weighted) >= T:
        # no root: more duplicates than neighbours wanted; H is the nearest positive distance
        rpos = np.inf
        for j in range(count):
            if r[j] > 0.0 and r[j] < rpos:
                rpos = r[j]
        return (rpos if rpos < np.inf else R), 0, False, False, False
    lo_h = H_min
    hi_h = R
    H = min(Hg, R)
    if H <= lo_h:
        H = math.sqrt(lo_h * hi_h) if lo_h > 0.0 else 0.5 * hi_h
    lnT = math.log(T)
    scale = 1.0 / m_i if mass_weighted else 1.0
    step = np.inf  # |ln| of the last step and of the one before
    step_old = np.inf
    for it in range(max_iter):
        s, ds = kernel_sum(count, r, m, 1.0 / H, kernel_id, mass_weighted)
        s *= scale
        ds *= scale
        if s == T:
            return H, it + 1, True, False, False
        if s > T:
            hi_h = H
        else:
            lo_h = H
        Hn = -1.0
        if ds > 0.0 and s > 0.0:
            dln = -(math.log(s) - lnT) * s / ds
            if abs(dln) < NEWTON_SHRINK * step_old:
                Hn = H * math.exp(dln)
        bisected = not (Hn > lo_h and Hn < hi_h)
        if bisected:
            Hn = math.sqrt(lo_h * hi_h) if lo_h > 0.0 else 0.5 * hi_h
        step_old = step
        step = abs(math.log(Hn / H))
        done = abs(Hn - H) <= tol * H
        H = Hn
        if done:
            if bisected:
                H = _polish(count, r, m, H, kernel_id, scale, lnT, mass_weighted, tol)
            return H, it + 1, True, False, False
    return H, max_iter, False, False, True


@njit(cache=True, nogil=True)
def _polish(count, r, m, H, kernel_id, scale, lnT, mass_weighted, tol):
    """One Newton step from a root found by bisection to ``tol``: to the root in float64.

    A Newton step that meets the tolerance leaves H within ~tol^2 of the root, whatever the
    path; a bisection step leaves it anywhere within tol. The solve of a particle starts where
    its tree group puts it, so an in-memory and a chunked solve (other trees) of one particle
    would otherwise end up to tol apart, and a density stored in float32 one step apart.
    """
    s, ds = kernel_sum(count, r, m, 1.0 / H, kernel_id, mass_weighted)
    s *= scale
    ds *= scale
    if ds > 0.0 and s > 0.0:
        dln = -(math.log(s) - lnT) * s / ds
        if abs(dln) <= 2.0 * tol:
            H *= math.exp(dln)
    return H


@njit(cache=True, nogil=True)
def _finish(count, r, m, m_i, H, kernel_id, norm, mass_weighted):
    """Density (Msun/pc^3) and weighted neighbour number at support H."""
    inv_h = 1.0 / H
    rho_sum, count_sum = mass_and_count_sums(count, r, m, inv_h, kernel_id)
    rho = norm * rho_sum * inv_h * inv_h * inv_h
    ngb = FOUR_PI_3 * norm * (rho_sum / m_i if mass_weighted else count_sum)
    return rho, ngb


@njit(cache=True, nogil=True)
def own_ball(px, py, pz, R, tpos, tmass, start, end, left, lo, hi, periodic, box, lbox, lrange, buf_r, buf_m, sel):
    """Distances and masses of the particles within ``R`` of the point ``p``, gathered as a group gathers.

    A leaf walk around the point itself (:func:`gather_leaves_growing` with a query box of zero
    width), then :func:`_ball_from_leaves`: the same candidates in the same order as a particle
    of a group, with the code the group solve compiles anyway. The work arrays are grown when too
    small. Returns ``(count, lbox, lrange, buf_r, buf_m, sel)``: ``buf_r[:count]``, ``buf_m[:count]``.
    """
    nl, total, lbox, lrange = gather_leaves_growing(px, py, pz, 0.0, 0.0, 0.0, R, start, end, left, lo, hi,
                                                    periodic, box, lbox, lrange)
    if sel.shape[0] < nl:
        sel = np.empty(lbox.shape[1], np.int64)
    if buf_r.shape[0] < total:
        buf_r = np.empty(2 * total)
        buf_m = np.empty(2 * total)
    count = _ball_from_leaves(nl, lbox, lrange, tpos, tmass, px, py, pz, 0.0, 0.0, 0.0, R * R, periodic, box,
                              buf_r, buf_m, sel)
    return count, lbox, lrange, buf_r, buf_m, sel


@njit(cache=True, nogil=True)
def _solve_alone(i, Hg, R, tpos, tmass, start, end, left, lo, hi, periodic, box, kernel_id, norm, T,
                 mass_weighted, H_min, H_max, cap_r, tol, max_iter, lbox, lrange, buf_r, buf_m, sel):
    """Solve particle i with its own ball gathers (grown until the root is bracketed).

    Each gather is :func:`own_ball` around the particle.

    Returns (H, rho, ngb, iterations, converged, at_h_min, at_h_max, stalled) and the (possibly
    grown) work arrays lbox, lrange, buf_r, buf_m, sel.
    """
    n_total = tpos.shape[0]
    m_i = tmass[i]
    px = tpos[i, 0]
    py = tpos[i, 1]
    pz = tpos[i, 2]
    capped = False
    if R >= cap_r:
        R = cap_r
        capped = True
    count = 0
    gR = 0.0
    gathers = 0
    for gathers in range(MAX_GATHERS):  # noqa: B007  (the last value is read after the loop)
        count, lbox, lrange, buf_r, buf_m, sel = own_ball(px, py, pz, R, tpos, tmass, start, end, left, lo, hi,
                                                          periodic, box, lbox, lrange, buf_r, buf_m, sel)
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
        R = _grow(R, gR, T)
        if R >= cap_r:
            R = cap_r
            capped = True
    if gR < T:
        # no root below the cap: the H_max clamp, or too few particles / a box too small
        rho, ngb = _finish(count, buf_r, buf_m, m_i, R, kernel_id, norm, mass_weighted)
        at_max = R >= H_max
        stalled = gathers == MAX_GATHERS - 1 and not capped
        return R, rho, ngb, 0, at_max, capped and not capped, at_max, stalled, lbox, lrange, buf_r, buf_m, sel
    H, iters, conv, at_min, stalled = _solve_buffer(count, buf_r, buf_m, m_i, R, Hg, kernel_id, T,
                                                    mass_weighted, H_min, tol, max_iter)
    rho, ngb = _finish(count, buf_r, buf_m, m_i, H, kernel_id, norm, mass_weighted)
    return H, rho, ngb, iters, conv, at_min, at_min and not at_min, stalled, lbox, lrange, buf_r, buf_m, sel


CONVERGED = 1
"""Bit of the solver's ``out_flags``: converged."""
AT_H_MIN = 2
"""Bit of ``out_flags``: clamped at H_min."""
AT_H_MAX = 4
"""Bit of ``out_flags``: clamped at H_max."""
STALLED = 8
"""Bit of ``out_flags``: not converged within the step or gather limits although a root exists."""


@njit(cache=True, nogil=True)
def solve_groups(g0, g1, targets, group_start, group_guess, tpos, tmass, start, end, left, lo, hi, periodic, box,
                 kernel_id, norm, n_ngb, mass_weighted, H_min, H_max, H_guess, tol, max_iter, trust,
                 out_H, out_rho, out_ngb, out_iter, out_flags):
    """Solve g(H) = T and sum the density for the particles of groups ``g0:g1`` (tree-order indices).

    Targets come in groups that share a tree node (``targets[group_start[g]:group_start[g + 1]]``).
    One tree walk per group lists the leaves around the group's bounding box; each particle then
    reads its own ball from the leaves it overlaps. A particle whose ball outgrows the group's
    radius waits for the next (wider) group walk, after GROUP_ATTEMPTS for its own gathers.
    A ``nogil`` kernel: :func:`snapcheck._threads.parallel_ranges` runs ranges of groups on threads
    (each group writes only its own particles' slots).

    Parameters
    ----------
    g0, g1 : int
        The groups to solve.
    targets : int64 (K,) or (0,)
        Tree-order indices of the particles to solve, ascending; empty when every particle is
        solved (target t is tree slot t).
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
    H_guess : float64 (K,) or (0,)
        Starting supports in pc (<= 0: none; an empty array: none for any target). A guess farther than a factor ``trust`` from the
        group's tree estimate is ignored (the particle starts as without a guess).
    tol : float
        Relative tolerance on H.
    max_iter : int
        Newton/bisection steps per particle before it is flagged (:data:`MAX_ITERATIONS`, < 256).
    trust : float
        A given starting support is used only within this factor of the group's tree estimate
        (:data:`GUESS_TRUST`; ``inf`` uses every guess).
    out_H, out_rho, out_ngb : float64 (K,)
        Support (pc), density (Msun/pc^3) and weighted neighbour number, written here.
    out_iter : uint8 (K,)
        Newton/bisection steps.
    out_flags : uint8 (K,)
        Bits :data:`CONVERGED`, :data:`AT_H_MIN`, :data:`AT_H_MAX` and :data:`STALLED` (not
        converged within the step or gather limits although a root exists: a bug to report,
        unlike the cases without a root).
    """
    T = n_ngb / (FOUR_PI_3 * norm)
    cap_r = np.inf
    half_box = np.inf
    if periodic:
        half_box = 0.5 * min(box[0], min(box[1], box[2]))
        cap_r = half_box * (1.0 - 1e-12)
    cap_r = min(cap_r, H_max)
    # work arrays shared by the range's groups (grown when a group needs more): a walk that
    # overflows its leaf list is walked again, so they start large enough for most groups
    lbox = np.empty((LEAF_ROWS, FIRST_LEAVES))
    lrange = np.empty((FIRST_LEAVES, 3), np.int64)
    buf_r = np.empty(FIRST_CAPACITY)
    buf_m = np.empty(FIRST_CAPACITY)
    sel = np.empty(FIRST_LEAVES, np.int64)
    todo = np.empty(64, np.int64)
    r_need = np.empty(64)
    for g in range(g0, g1):
        lbox, lrange, buf_r, buf_m, sel, todo, r_need = _solve_group(
            g, targets, group_start, group_guess, tpos, tmass, start, end, left, lo, hi, periodic, box, kernel_id,
            norm, T, mass_weighted, H_min, H_max, H_guess, tol, max_iter, trust, cap_r, half_box, out_H, out_rho,
            out_ngb, out_iter, out_flags, lbox, lrange, buf_r, buf_m, sel, todo, r_need)


@njit(cache=True, nogil=True, inline="always")
def _slot(targets, t):
    """Tree slot of target t: ``targets[t]``, or t itself when ``targets`` is empty (every particle)."""
    return t if targets.shape[0] == 0 else targets[t]


@njit(cache=True, nogil=True, inline="always")
def _guess_of(H_guess, t):
    """Starting support given for target t, 0 (none) when ``H_guess`` is empty (no guesses at all)."""
    return 0.0 if H_guess.shape[0] == 0 else H_guess[t]


@njit(cache=True, nogil=True)
def _trusted(h_guess, estimate, trust):
    """The given starting support if it agrees with the tree's estimate within ``trust``, else 0."""
    if h_guess > 0.0 and estimate <= trust * h_guess and h_guess <= trust * estimate:
        return h_guess
    return 0.0


@njit(cache=True, nogil=True, fastmath={"contract"})
def _ball_from_leaves(nl, lbox, lrange, tpos, tmass, cx, cy, cz, px, py, pz, R2, periodic, box, buf_r, buf_m, sel):
    """Distances (< sqrt(R2)) and masses of the particles around ``c + p`` from a group's leaves.

    ``(px, py, pz)`` is the particle's offset from the group centre ``(cx, cy, cz)``; ``lbox`` and
    ``lrange`` come from :func:`snapcheck.sph._tree.gather_leaves` around that centre. A leaf is
    read only if its box overlaps the ball, so a particle tests its ~20 overlapping leaves' particles
    instead of all of the group's candidates. The leaves' box distances are computed in one loop
    over the rows of ``lbox`` (vectorised), the leaves within reach selected into ``sel`` (int64,
    capacity at least ``nl``) without a branch per leaf, then read in their listed order, leaves
    that follow each other in tree order with the same periodic shift as one run: each separation
    is ``x_k + ((shift - c) - p)``, written and kept or overwritten in the same loop (branch-free;
    a separate vectorised distance loop per leaf, then a compaction, was ~10 % slower in total on
    leaves of <= 16 particles). The candidates and their order depend only on the particle, its
    ball and the listed leaves, so the sums do not depend on the thread count. Returns the count in
    ``buf_r[:count]``, ``buf_m[:count]`` (their capacity must exceed the number of particles in the
    leaves).
    """
    R2box = R2 * (1.0 + 1e-9)  # a leaf is skipped only when clearly outside (rounding)
    # squared distances from p to the leaves' boxes, one row of lbox each (a loop LLVM vectorises;
    # a leaf that needs per-particle images has an infinite box), then the leaves within reach
    for leaf in range(nl):
        gx = max(abs(lbox[0, leaf] - px) - lbox[3, leaf], 0.0)
        gy = max(abs(lbox[1, leaf] - py) - lbox[4, leaf], 0.0)
        gz = max(abs(lbox[2, leaf] - pz) - lbox[5, leaf], 0.0)
        lbox[9, leaf] = gx * gx + gy * gy + gz * gz
    ns = 0
    for leaf in range(nl):
        sel[ns] = leaf  # branch-free selection: always write, advance when the box is within reach
        ns += lbox[9, leaf] < R2box
    n = 0
    s = 0
    while s < ns:
        leaf = sel[s]
        s += 1
        k0 = lrange[leaf, 0]
        k1 = lrange[leaf, 1]
        if lrange[leaf, 2] == 1:
            # one offset per axis, (shift - centre) - particle offset, added to each position
            ox = (lbox[6, leaf] - cx) - px
            oy = (lbox[7, leaf] - cy) - py
            oz = (lbox[8, leaf] - cz) - pz
            while s < ns:  # the next leaves while they follow in tree order with the same shift: one run
                nxt = sel[s]
                if (lrange[nxt, 0] != k1 or lrange[nxt, 2] != 1 or lbox[6, nxt] != lbox[6, leaf]
                        or lbox[7, nxt] != lbox[7, leaf] or lbox[8, nxt] != lbox[8, leaf]):
                    break
                k1 = lrange[nxt, 1]
                s += 1
            for k in range(k0, k1):  # branch-free compaction: always write, advance when inside
                dx = tpos[k, 0] + ox
                dy = tpos[k, 1] + oy
                dz = tpos[k, 2] + oz
                r2 = dx * dx + dy * dy + dz * dz
                buf_r[n] = r2
                buf_m[n] = tmass[k]
                n += r2 < R2
        else:
            for k in range(k0, k1):
                dx = minimum_image(tpos[k, 0] - cx, box[0], periodic) - px
                dy = minimum_image(tpos[k, 1] - cy, box[1], periodic) - py
                dz = minimum_image(tpos[k, 2] - cz, box[2], periodic) - pz
                r2 = dx * dx + dy * dy + dz * dz
                buf_r[n] = r2
                buf_m[n] = tmass[k]
                n += r2 < R2
    for j in range(n):
        buf_r[j] = math.sqrt(buf_r[j])
    return n


@njit(cache=True, nogil=True)
def _group_box(a, b, targets, tpos, H_guess, est, trust, H_min, cap_r):
    """Centre, half-widths (pc) and first gather radius of the group ``targets[a:b]``."""
    x0 = y0 = z0 = np.inf
    x1 = y1 = z1 = -np.inf
    Rg = 0.0
    for t in range(a, b):
        i = _slot(targets, t)
        x0 = min(x0, tpos[i, 0])
        x1 = max(x1, tpos[i, 0])
        y0 = min(y0, tpos[i, 1])
        y1 = max(y1, tpos[i, 1])
        z0 = min(z0, tpos[i, 2])
        z1 = max(z1, tpos[i, 2])
        hg = _trusted(_guess_of(H_guess, t), est, trust)
        Rg = max(Rg, GIVEN_GROUP_MARGIN * hg if hg > 0.0 else GROUP_MARGIN * est)
    Rg = min(max(Rg, H_min), cap_r)
    return (0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * (z0 + z1), 0.5 * (x1 - x0), 0.5 * (y1 - y0), 0.5 * (z1 - z0), Rg)


@njit(cache=True, nogil=True)
def _solve_in_group(i, Hg, given, margin, Rg, nl, lbox, lrange, tpos, tmass, cx, cy, cz, periodic, box, kernel_id,
                    norm, T, mass_weighted, H_min, tol, max_iter, buf_r, buf_m, sel):
    """Solve particle i from its group's leaves, its first ball ``margin`` x Hg, grown up to the group radius Rg.

    Returns (done, H, rho, ngb, iterations, converged, at_h_min, stalled, R, g(R), first); when
    ``done`` is false the root lies beyond Rg and (R, g(R)) say how far the particle got; ``first``
    is true when the first ball bracketed the root.
    """
    m_i = tmass[i]
    R = min(max(margin * Hg, H_min), Rg)
    px = tpos[i, 0] - cx
    py = tpos[i, 1] - cy
    pz = tpos[i, 2] - cz
    gR = 0.0
    for gather in range(MAX_GATHERS):
        count = _ball_from_leaves(nl, lbox, lrange, tpos, tmass, cx, cy, cz, px, py, pz, R * R, periodic, box,
                                  buf_r, buf_m, sel)
        gR, dgR = kernel_sum(count, buf_r, buf_m, 1.0 / R, kernel_id, mass_weighted)
        if mass_weighted:
            gR /= m_i
            dgR /= m_i
        if gR >= T:
            # without a given guess, a Newton step in ln H from R itself gives the start
            if given <= 0.0 and dgR > 0.0 and gR > T:
                Hg = R * math.exp(-(math.log(gR) - math.log(T)) * gR / dgR)
            H, iters, conv, at_min, stalled = _solve_buffer(count, buf_r, buf_m, m_i, R, Hg, kernel_id, T,
                                                            mass_weighted, H_min, tol, max_iter)
            rho, ngb = _finish(count, buf_r, buf_m, m_i, H, kernel_id, norm, mass_weighted)
            return True, H, rho, ngb, iters, conv, at_min, stalled, R, gR, gather == 0
        if R >= Rg:
            break
        R = min(_grow(R, gR, T), Rg)
    return False, 0.0, 0.0, 0.0, 0, False, False, False, R, gR, False


@njit(cache=True, nogil=True)
def _store(t, H, rho, ngb, iters, conv, at_min, at_max, stalled, out_H, out_rho, out_ngb, out_iter, out_flags):
    """Write one particle's solution into the output arrays at slot t."""
    out_H[t] = H
    out_rho[t] = rho
    out_ngb[t] = ngb
    out_iter[t] = iters
    out_flags[t] = (CONVERGED if conv else 0) | (AT_H_MIN if at_min else 0) | (AT_H_MAX if at_max else 0) \
        | (STALLED if stalled else 0)


@njit(cache=True, nogil=True)
def _solve_group(g, targets, group_start, group_guess, tpos, tmass, start, end, left, lo, hi, periodic, box,
                 kernel_id, norm, T, mass_weighted, H_min, H_max, H_guess, tol, max_iter, trust, cap_r, half_box,
                 out_H, out_rho, out_ngb, out_iter, out_flags, lbox, lrange, buf_r, buf_m, sel, todo, r_need):
    """One group of :func:`solve_groups`.

    Up to GROUP_ATTEMPTS walks list the leaves around the group's box (radius grown for the
    particles whose root lay beyond it); what is left is solved with the particle's own gathers.
    The work arrays (leaf lists, candidate buffers, the group's pending list) come from the
    caller and go back to it, grown if this group needed more.
    """
    a = group_start[g]
    b = group_start[g + 1]
    est = group_guess[g]
    cx, cy, cz, wx, wy, wz, Rg = _group_box(a, b, targets, tpos, H_guess, est, trust, H_min, cap_r)
    half_diag = math.sqrt(wx * wx + wy * wy + wz * wz)
    ntodo = b - a
    if todo.shape[0] < ntodo:
        todo = np.empty(2 * ntodo, np.int64)
        r_need = np.empty(2 * ntodo)
    for idx in range(ntodo):
        todo[idx] = a + idx
        r_need[idx] = 0.0
    for attempt in range(GROUP_ATTEMPTS):
        if periodic and half_diag + Rg >= 0.9 * half_box:
            break  # too close to half the box for a shared minimum image: solve alone
        nl, total, lbox, lrange = gather_leaves_growing(cx, cy, cz, wx, wy, wz, Rg, start, end, left, lo, hi,
                                                        periodic, box, lbox, lrange)
        if sel.shape[0] < nl:
            sel = np.empty(lbox.shape[1], np.int64)
        if buf_r.shape[0] < total:
            buf_r = np.empty(2 * total)
            buf_m = np.empty(2 * total)
        npend = 0
        H_prev = -1.0
        tight = True  # given guesses take GIVEN_BALL_MARGIN until one of them is too small
        for idx in range(ntodo):
            t = todo[idx]
            given = _trusted(_guess_of(H_guess, t), est, trust) if attempt == 0 else 0.0
            if attempt > 0:
                Hg = r_need[t - a] / BALL_MARGIN
            else:
                Hg = given if given > 0.0 else (H_prev if H_prev > 0.0 else est)
            margin = GIVEN_BALL_MARGIN if given > 0.0 and tight else BALL_MARGIN
            done, H, rho, ngb, iters, conv, at_min, stalled, R, gR, first = _solve_in_group(
                _slot(targets, t), Hg, given, margin, Rg, nl, lbox, lrange, tpos, tmass, cx, cy, cz, periodic, box,
                kernel_id, norm, T, mass_weighted, H_min, tol, max_iter, buf_r, buf_m, sel)
            if given > 0.0 and not first:
                tight = False
            if done:
                # ``at_min and not at_min``: False typed as a plain bool, not as a literal, so that
                # numba compiles one version of the helper for both call sites
                _store(t, H, rho, ngb, iters, conv, at_min, at_min and not at_min, stalled, out_H, out_rho, out_ngb,
                       out_iter, out_flags)
                H_prev = H
            else:
                r_need[t - a] = min(_grow(R, gR, T), cap_r)
                todo[npend] = t
                npend += 1
        ntodo = npend
        if ntodo == 0 or Rg >= cap_r:
            break
        Rg = 0.0
        for idx in range(ntodo):
            Rg = max(Rg, r_need[todo[idx] - a])
    if ntodo == 0:
        return lbox, lrange, buf_r, buf_m, sel, todo, r_need
    # whatever is left: each particle with its own gathers
    for idx in range(ntodo):
        t = todo[idx]
        if r_need[t - a] > 0.0:
            Hg = r_need[t - a] / BALL_MARGIN
        else:
            hg = _trusted(_guess_of(H_guess, t), est, trust)
            Hg = hg if hg > 0.0 else est
        R = min(max(BALL_MARGIN * Hg, H_min), cap_r)
        H, rho, ngb, iters, conv, at_min, at_max, stalled, lbox, lrange, buf_r, buf_m, sel = _solve_alone(
            _slot(targets, t), Hg, R, tpos, tmass, start, end, left, lo, hi, periodic, box, kernel_id, norm, T,
            mass_weighted, H_min, H_max, cap_r, tol, max_iter, lbox, lrange, buf_r, buf_m, sel)
        _store(t, H, rho, ngb, iters, conv, at_min, at_max, stalled, out_H, out_rho, out_ngb, out_iter, out_flags)
    return lbox, lrange, buf_r, buf_m, sel, todo, r_need


@njit(cache=True, nogil=True)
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
