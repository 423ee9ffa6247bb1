"""A numba kd-tree with tight node boxes and periodic ball gathers (private core).

The tree splits a node at the midpoint of its widest dimension (the "sliding midpoint" rule on
the tight bounding box of its particles) until a node holds at most ``leafsize`` particles, so
that dense clumps get deep, small nodes and sparse regions shallow, large ones: a particle's ball
gather touches only a few leaves whatever the local density. Identical positions that cannot be
split end in one leaf, however many there are.

Everything here works on float64 positions in one length unit and plain scalars; the Python
layer (:mod:`snapcheck.sph._density`, public through :mod:`snapcheck.sph`) checks inputs and handles units.

References
----------
Maneewongvatana S., Mount D. M., 1999, "It's okay to be skinny, if your friends are fat",
4th CGC Workshop on Computational Geometry (the sliding-midpoint kd-tree).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["build_tree", "gather_ball", "leaf_of_slots", "STACK_SIZE"]

STACK_SIZE = 512
"""Depth budget of a tree walk; the build refuses to go deeper (a leaf is made instead)."""


@njit(cache=True)
def build_tree(pos, leafsize):
    """Build the kd-tree of ``pos`` (float64, shape (N, 3)).

    Returns
    -------
    perm : int64 (N,)
        Tree order: ``pos[perm]`` lists the particles leaf by leaf.
    start, end : int64 (M,)
        Each node's particles are ``perm[start:end]``.
    left : int64 (M,)
        Index of the first child (the second is ``left + 1``), -1 for a leaf.
    lo, hi : float64 (M, 3)
        Tight bounding box of each node's particles.
    """
    n = pos.shape[0]
    perm = np.arange(n)
    cap = max(16, 4 * (n // max(leafsize, 1)) + 16)
    start = np.empty(cap, np.int64)
    end = np.empty(cap, np.int64)
    left = np.full(cap, -1, np.int64)
    depth = np.zeros(cap, np.int64)
    lo = np.empty((cap, 3))
    hi = np.empty((cap, 3))
    start[0] = 0
    end[0] = n
    nnodes = 1
    stack = np.empty(STACK_SIZE + 4, np.int64)
    stack[0] = 0
    sp = 1
    while sp > 0:
        sp -= 1
        node = stack[sp]
        s = start[node]
        e = end[node]
        for d in range(3):
            lo[node, d] = np.inf
            hi[node, d] = -np.inf
        for k in range(s, e):
            p = perm[k]
            for d in range(3):
                v = pos[p, d]
                if v < lo[node, d]:
                    lo[node, d] = v
                if v > hi[node, d]:
                    hi[node, d] = v
        if e - s <= leafsize or depth[node] >= STACK_SIZE - 2:
            continue
        dim = 0
        ext = hi[node, 0] - lo[node, 0]
        for d in range(1, 3):
            if hi[node, d] - lo[node, d] > ext:
                ext = hi[node, d] - lo[node, d]
                dim = d
        if ext <= 0.0:
            continue  # identical positions: one leaf
        mid = 0.5 * (lo[node, dim] + hi[node, dim])
        # partition perm[s:e] so that pos < mid comes first
        i = s
        j = e - 1
        while i <= j:
            if pos[perm[i], dim] < mid:
                i += 1
            else:
                t = perm[i]
                perm[i] = perm[j]
                perm[j] = t
                j -= 1
        if i == s or i == e:
            continue  # rounding left one side empty: keep as a leaf
        if nnodes + 2 > cap:
            newcap = 2 * cap
            start = _grow_int(start, newcap, 0)
            end = _grow_int(end, newcap, 0)
            left = _grow_int(left, newcap, -1)
            depth = _grow_int(depth, newcap, 0)
            lo = _grow_box(lo, newcap)
            hi = _grow_box(hi, newcap)
            cap = newcap
        c = nnodes
        nnodes += 2
        left[node] = c
        start[c] = s
        end[c] = i
        start[c + 1] = i
        end[c + 1] = e
        depth[c] = depth[node] + 1
        depth[c + 1] = depth[node] + 1
        stack[sp] = c + 1
        stack[sp + 1] = c
        sp += 2
    return perm, start[:nnodes].copy(), end[:nnodes].copy(), left[:nnodes].copy(), \
        lo[:nnodes].copy(), hi[:nnodes].copy()


@njit(cache=True)
def _grow_int(a, newcap, fill):
    out = np.full(newcap, fill, np.int64)
    out[: a.shape[0]] = a
    return out


@njit(cache=True)
def _grow_box(a, newcap):
    out = np.empty((newcap, 3))
    out[: a.shape[0]] = a
    return out


@njit(cache=True)
def _box_dist2(x, y, z, lo, hi, node, periodic, box):
    d2 = 0.0
    for d in range(3):
        v = x if d == 0 else (y if d == 1 else z)
        a = 0.0
        if v < lo[node, d]:
            a = lo[node, d] - v
            if periodic:
                b = v + box[d] - hi[node, d]
                if b < a:
                    a = b
        elif v > hi[node, d]:
            a = v - hi[node, d]
            if periodic:
                b = lo[node, d] + box[d] - v
                if b < a:
                    a = b
        d2 += a * a
    return d2


@njit(cache=True)
def _gather_into(x, y, z, r2max, tpos, tmass, start, end, left, lo, hi, periodic, box, buf_r2, buf_m):
    # Fill the buffers; return the count, or -1 when they are too small (nothing is grown here:
    # re-binding the buffers inside the loop would keep numba from optimising it).
    hx = 0.5 * box[0]
    hy = 0.5 * box[1]
    hz = 0.5 * box[2]
    bx = box[0]
    by = box[1]
    bz = box[2]
    stack = np.empty(STACK_SIZE + 4, np.int64)
    stack[0] = 0
    sp = 1
    count = 0
    cap = buf_r2.shape[0]
    while sp > 0:
        sp -= 1
        node = stack[sp]
        if _box_dist2(x, y, z, lo, hi, node, periodic, box) >= r2max:
            continue
        c = left[node]
        if c >= 0:
            stack[sp] = c + 1
            stack[sp + 1] = c
            sp += 2
            continue
        for k in range(start[node], end[node]):
            dx = tpos[k, 0] - x
            dy = tpos[k, 1] - y
            dz = tpos[k, 2] - z
            if periodic:
                if dx > hx:
                    dx -= bx
                elif dx < -hx:
                    dx += bx
                if dy > hy:
                    dy -= by
                elif dy < -hy:
                    dy += by
                if dz > hz:
                    dz -= bz
                elif dz < -hz:
                    dz += bz
            r2 = dx * dx + dy * dy + dz * dz
            if r2 < r2max:
                if count == cap:
                    return -1
                buf_r2[count] = r2
                buf_m[count] = tmass[k]
                count += 1
    return count


@njit(cache=True)
def _count_ball(x, y, z, r2max, tpos, start, end, left, lo, hi, periodic, box):
    hx = 0.5 * box[0]
    hy = 0.5 * box[1]
    hz = 0.5 * box[2]
    stack = np.empty(STACK_SIZE + 4, np.int64)
    stack[0] = 0
    sp = 1
    count = 0
    while sp > 0:
        sp -= 1
        node = stack[sp]
        if _box_dist2(x, y, z, lo, hi, node, periodic, box) >= r2max:
            continue
        c = left[node]
        if c >= 0:
            stack[sp] = c + 1
            stack[sp + 1] = c
            sp += 2
            continue
        for k in range(start[node], end[node]):
            dx = abs(tpos[k, 0] - x)
            dy = abs(tpos[k, 1] - y)
            dz = abs(tpos[k, 2] - z)
            if periodic:
                dx = min(dx, box[0] - dx)
                dy = min(dy, box[1] - dy)
                dz = min(dz, box[2] - dz)
            if dx * dx + dy * dy + dz * dz < r2max:
                count += 1
    return count


@njit(cache=True)
def gather_ball(x, y, z, radius, tpos, tmass, start, end, left, lo, hi, periodic, box, buf_r2, buf_m):
    """Collect every particle with distance < ``radius`` from (x, y, z).

    Parameters
    ----------
    x, y, z : float
        Centre of the ball (inside the box for periodic runs).
    radius : float
        Search radius; below half the box size for periodic runs (minimum image).
    tpos, tmass : float64 arrays, shapes (N, 3) and (N,)
        Positions and masses in tree order.
    start, end, left, lo, hi : tree arrays from :func:`build_tree`.
    periodic : bool
    box : float64 (3,)
        Box side lengths (ignored when not periodic).
    buf_r2, buf_m : float64 arrays
        Work buffers; when too small, new ones are allocated and returned.

    Returns
    -------
    count : int
        Number of particles gathered (the centre particle itself included).
    buf_r2, buf_m : float64 arrays
        Squared distances and masses of the gathered particles in ``[:count]``.
    """
    r2max = radius * radius
    count = _gather_into(x, y, z, r2max, tpos, tmass, start, end, left, lo, hi, periodic, box, buf_r2, buf_m)
    if count < 0:
        need = _count_ball(x, y, z, r2max, tpos, start, end, left, lo, hi, periodic, box)
        cap = buf_r2.shape[0]
        while cap < need:
            cap *= 2
        buf_r2 = np.empty(cap)
        buf_m = np.empty(cap)
        count = _gather_into(x, y, z, r2max, tpos, tmass, start, end, left, lo, hi, periodic, box, buf_r2, buf_m)
    return count, buf_r2, buf_m


@njit(cache=True)
def leaf_of_slots(start, end, left, n):
    """Leaf node of every tree slot (``out[k]`` is the leaf holding ``perm[k]``)."""
    out = np.empty(n, np.int64)
    for node in range(start.shape[0]):
        if left[node] < 0:
            for k in range(start[node], end[node]):
                out[k] = node
    return out
