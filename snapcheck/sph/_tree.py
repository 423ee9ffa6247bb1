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

from ..validation import minimum_image

__all__ = ["build_tree", "gather_box", "gather_box_growing", "gather_leaves", "gather_leaves_growing", "group_nodes", "node_of_slots",
           "STACK_SIZE"]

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
    stack, sp = _root_stack()
    while sp > 0:
        sp -= 1
        node = stack[sp]
        s = start[node]
        e = end[node]
        _tight_box(pos, perm, s, e, lo, hi, node)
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
        i = _partition(pos, perm, s, e, dim, 0.5 * (lo[node, dim] + hi[node, dim]))
        if i == s or i == e:
            continue  # rounding left one side empty: keep as a leaf
        if nnodes + 2 > cap:
            cap *= 2
            start, end, left, depth = (_grow_int(start, cap, 0), _grow_int(end, cap, 0), _grow_int(left, cap, -1),
                                       _grow_int(depth, cap, 0))
            lo, hi = _grow_box(lo, cap), _grow_box(hi, cap)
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
def _root_stack():
    """A walk stack holding the root node, and its size (1)."""
    stack = np.empty(STACK_SIZE + 4, np.int64)
    stack[0] = 0
    return stack, 1


@njit(cache=True)
def _tight_box(pos, perm, s, e, lo, hi, node):
    """Set ``lo[node]``, ``hi[node]`` to the bounding box of ``pos[perm[s:e]]``."""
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


@njit(cache=True)
def _partition(pos, perm, s, e, dim, mid):
    """Reorder ``perm[s:e]`` so that positions below ``mid`` along ``dim`` come first; returns the split."""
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
    return i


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


@njit(cache=True, inline="always")
def _node_gap2(node, cx, cy, cz, wx, wy, wz, lo, hi, periodic, box):
    """Squared gap between a node's box and the query box (centre c, half-widths w), minimum image."""
    g2 = 0.0
    for d in range(3):
        c = cx if d == 0 else (cy if d == 1 else cz)
        w = wx if d == 0 else (wy if d == 1 else wz)
        dc = minimum_image(0.5 * (lo[node, d] + hi[node, d]) - c, box[d], periodic)
        gap = abs(dc) - 0.5 * (hi[node, d] - lo[node, d]) - w
        if gap > 0.0:
            g2 += gap * gap
    return g2


@njit(cache=True, inline="always")
def _next_leaf(stack, sp, cx, cy, cz, wx, wy, wz, R2, left, lo, hi, periodic, box):
    """Depth-first walk step: the next leaf closer than sqrt(R2) to the query box, and the new stack top.

    Returns ``(-1, 0)`` when the walk is over. Children are visited left first, so the leaves come
    in tree order.
    """
    while sp > 0:
        sp -= 1
        node = stack[sp]
        if _node_gap2(node, cx, cy, cz, wx, wy, wz, lo, hi, periodic, box) >= R2:
            continue
        ch = left[node]
        if ch < 0:
            return node, sp
        stack[sp] = ch + 1
        stack[sp + 1] = ch
        sp += 2
    return -1, 0


@njit(cache=True)
def gather_box(cx, cy, cz, wx, wy, wz, radius, tpos, tmass, start, end, left, lo, hi, periodic, box,
               gx, gy, gz, gm):
    """Collect every particle closer than ``radius`` to a box (a point when the half-widths are 0).

    The one tree walk of the density core: a ball gather around one particle is the case
    ``wx = wy = wz = 0``; a leaf group gathers once around its bounding box. Node and particle
    distances use the minimum image in a periodic box (:func:`snapcheck.validation.minimum_image`).

    Parameters
    ----------
    cx, cy, cz : float
        Centre of the query box (inside the box for periodic runs).
    wx, wy, wz : float
        Half-widths of the query box (>= 0).
    radius : float
        Search radius; ``radius + |w|`` below half the box size for periodic runs.
    tpos, tmass : float64 arrays, shapes (N, 3) and (N,)
        Positions and masses in tree order.
    start, end, left, lo, hi : tree arrays from :func:`build_tree`.
    periodic : bool
    box : float64 (3,)
        Box side lengths (ignored when not periodic).
    gx, gy, gz, gm : float64 arrays
        Output: separations from the centre (minimum image) and masses of the gathered particles.

    Returns
    -------
    int
        Number gathered into ``[:count]``, or -1 when the output arrays are too small (nothing is
        grown here: re-binding arrays inside the walk would keep numba from optimising it).
    """
    R2 = radius * radius
    stack, sp = _root_stack()
    count = 0
    cap = gx.shape[0]
    while True:
        node, sp = _next_leaf(stack, sp, cx, cy, cz, wx, wy, wz, R2, left, lo, hi, periodic, box)
        if node < 0:
            return count
        for k in range(start[node], end[node]):
            dx = minimum_image(tpos[k, 0] - cx, box[0], periodic)
            dy = minimum_image(tpos[k, 1] - cy, box[1], periodic)
            dz = minimum_image(tpos[k, 2] - cz, box[2], periodic)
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


@njit(cache=True)
def gather_box_growing(cx, cy, cz, wx, wy, wz, radius, tpos, tmass, start, end, left, lo, hi, periodic, box,
                       gx, gy, gz, gm):
    """:func:`gather_box`, with the output arrays grown (x4) until everything fits.

    Returns ``(count, gx, gy, gz, gm)``.
    """
    while True:
        count = gather_box(cx, cy, cz, wx, wy, wz, radius, tpos, tmass, start, end, left, lo, hi, periodic,
                           box, gx, gy, gz, gm)
        if count >= 0:
            return count, gx, gy, gz, gm
        cap = 4 * gx.shape[0]
        gx = np.empty(cap)
        gy = np.empty(cap)
        gz = np.empty(cap)
        gm = np.empty(cap)


@njit(cache=True)
def gather_leaves(cx, cy, cz, wx, wy, wz, radius, start, end, left, lo, hi, periodic, box, lbox, lrange):
    """Collect every leaf whose box is closer than ``radius`` to a query box (one walk per group).

    The group walk of the density core: instead of copying particles, it lists the leaves a
    group's particles may need, so that each particle then tests those leaves' boxes against its
    own ball and reads only the particles of the leaves it overlaps (contiguous in tree order).

    Parameters
    ----------
    cx, cy, cz, wx, wy, wz, radius, start, end, left, lo, hi, periodic, box
        As for :func:`gather_box`.
    lbox : float64 (cap, 9)
        Output per leaf: its box centre relative to ``(cx, cy, cz)`` in the minimum image (3),
        its half-widths (3) and the periodic shift added to ``tpos - c`` of its particles (3).
    lrange : int64 (cap, 3)
        Output per leaf: first and end tree slot, and 1 when the shift is exact for every
        particle of the leaf (the leaf lies within half a box of the centre), else 0 (the
        particles then need their own minimum image).

    Returns
    -------
    (int, int)
        Number of leaves in ``[:count]`` (-1 when the output arrays are too small) and the number
        of particles they hold.
    """
    R2 = radius * radius
    stack, sp = _root_stack()
    count = 0
    total = 0
    cap = lbox.shape[0]
    while True:
        node, sp = _next_leaf(stack, sp, cx, cy, cz, wx, wy, wz, R2, left, lo, hi, periodic, box)
        if node < 0:
            return count, total
        if count == cap:
            return -1, total
        exact = 1
        for d in range(3):
            c = cx if d == 0 else (cy if d == 1 else cz)
            raw = 0.5 * (lo[node, d] + hi[node, d]) - c
            dc = minimum_image(raw, box[d], periodic)
            half = 0.5 * (hi[node, d] - lo[node, d])
            shift = 0.0
            if dc != raw:
                shift = -box[d] if raw > 0.0 else box[d]
            if periodic and abs(dc) + half > 0.5 * box[d]:
                exact = 0
            lbox[count, d] = dc
            lbox[count, 3 + d] = half
            lbox[count, 6 + d] = shift
        lrange[count, 0] = start[node]
        lrange[count, 1] = end[node]
        lrange[count, 2] = exact
        total += end[node] - start[node]
        count += 1


@njit(cache=True)
def gather_leaves_growing(cx, cy, cz, wx, wy, wz, radius, start, end, left, lo, hi, periodic, box, lbox, lrange):
    """:func:`gather_leaves`, with the output arrays grown (x4) until every leaf fits.

    Returns ``(count, total, lbox, lrange)``.
    """
    while True:
        count, total = gather_leaves(cx, cy, cz, wx, wy, wz, radius, start, end, left, lo, hi, periodic, box,
                                     lbox, lrange)
        if count >= 0:
            return count, total, lbox, lrange
        cap = 4 * lbox.shape[0]
        lbox = np.empty((cap, 9))
        lrange = np.empty((cap, 3), np.int64)


def group_nodes(start, end, left, max_count):
    """The largest nodes holding at most ``max_count`` particles (leaves if larger), in tree order.

    These are the solve's groups: one walk per group lists the leaves around it. Returns an int64
    array of node indices whose particle ranges ``start:end`` tile ``[0, N)`` in ascending order.
    """
    count = end - start
    parent = np.full(start.shape[0], -1, np.int64)
    inner = np.flatnonzero(left >= 0)
    parent[left[inner]] = inner
    parent[left[inner] + 1] = inner
    small = (left < 0) | (count <= max_count)
    top = (parent < 0) | (count[np.maximum(parent, 0)] > max_count)
    nodes = np.flatnonzero(small & top & (count > 0))
    return nodes[np.argsort(start[nodes], kind="stable")].astype(np.int64)


@njit(cache=True)
def node_of_slots(start, end, nodes, n):
    """Node of every tree slot among ``nodes`` (which tile the slots): ``out[k]`` holds ``perm[k]``."""
    out = np.empty(n, np.int64)
    for node in nodes:
        for k in range(start[node], end[node]):
            out[k] = node
    return out
