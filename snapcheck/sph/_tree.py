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

from .._threads import parallel_ranges
from ..geometry import minimum_image

__all__ = ["build_tree", "build_tree_sorted", "gather_leaves", "gather_leaves_growing", "group_nodes", "node_of_slots",
           "gather_in_order", "scatter_in_order",
           "STACK_SIZE"]

STACK_SIZE = 512
"""Depth budget of a tree walk; the build refuses to go deeper (a leaf is made instead)."""
LEAF_ROWS = 10
"""Rows of a leaf list's ``lbox`` (one column per leaf): centre (3), half-widths (3), shift (3), scratch (1).

One row per quantity, so that the per-particle box test over a group's ~100 leaves reads
contiguous rows (a loop LLVM vectorises) instead of a 9-wide record per leaf."""
WHOLE_LEAF = 1e300
"""Half-width given to a leaf whose particles take their own minimum image: any ball reads it."""


TOP_COUNT = 8192
"""Particles above which a node is split by the level-by-level top of the build; smaller nodes are
whole subtrees, built one per thread. A constant (not a function of the thread count), so the tree
is the same for any number of threads."""


def build_tree(pos, leafsize, workers=1):
    """Build the kd-tree of ``pos`` (float64, shape (N, 3); not modified).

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
    perm, _, start, end, left, lo, hi = build_tree_sorted(np.array(pos, dtype=np.float64, order="C"), leafsize,
                                                           workers)
    return perm, start, end, left, lo, hi


def build_tree_sorted(pos, leafsize, workers=1):
    """:func:`build_tree` on positions that the build may reorder: returns ``tpos``, ``pos`` in tree order.

    ``pos`` (float64, C-contiguous, shape (N, 3)) is taken over: its rows are swapped together
    with ``perm`` by the build, so every pass over a node reads memory in order, and it is
    returned as ``tpos = pos_given[perm]`` (no copy). Nodes of more than :data:`TOP_COUNT`
    particles are split level by level (the nodes of a level on ``workers`` threads); each smaller
    node is then a subtree built depth first by one thread into its own stretch of a node slab,
    and the slabs are packed into one array set. Splitting a node depends only on which particles
    it holds, so the tree is the same whatever the number of threads.

    Returns ``(perm, tpos, start, end, left, lo, hi)``.
    """
    tpos = pos
    n = tpos.shape[0]
    perm = np.arange(n, dtype=np.int64)
    tstart, tend, tleft, tdepth, tlo, thi, T, roots = _build_top(tpos, perm, leafsize, TOP_COUNT, workers)
    F = roots.shape[0]
    count = tend[roots] - tstart[roots]
    # each root's stretch of the first slab: m / 3 + 32 nodes (a tree averages ~m / 5)
    base = np.concatenate(([0], np.cumsum(count // 3 + 32))).astype(np.int64)
    slab = _node_arrays(int(base[-1]))
    used = np.empty(F, np.int64)
    parallel_ranges(_build_subtrees, F, workers, SUBTREE_CHUNK, tpos, perm, leafsize, roots, tstart, tend, tdepth, base,
                    used, *slab)
    # subtrees that overflowed their stretch: again, into a second slab at the exact bound 2 m - 1
    over = used < 0
    base2 = np.concatenate(([0], np.cumsum(np.where(over, 2 * count, 0)))).astype(np.int64)
    slab2 = _node_arrays(max(int(base2[-1]), 1))
    used2 = np.zeros(F, np.int64)
    if over.any():
        parallel_ranges(_build_subtrees, F, workers, SUBTREE_CHUNK, tpos, perm, leafsize, roots, tstart, tend, tdepth,
                        base2, used2, *slab2)
    size = np.where(over, used2, used)
    dst = T + np.concatenate(([0], np.cumsum(size - 1)[:-1])).astype(np.int64)
    total = int(T + (size - 1).sum())
    start = np.empty(total, np.int64)
    end = np.empty(total, np.int64)
    left = np.empty(total, np.int64)
    lo = np.empty((total, 3))
    hi = np.empty((total, 3))
    start[:T], end[:T], left[:T], lo[:T], hi[:T] = tstart[:T], tend[:T], tleft[:T], tlo[:T], thi[:T]
    del tstart, tend, tleft, tdepth, tlo, thi
    parallel_ranges(_pack_subtrees, F, workers, SUBTREE_CHUNK, roots, over, dst, base, used, *slab, base2, used2, *slab2,
                    start, end, left, lo, hi)
    return perm, tpos, start, end, left, lo, hi


SUBTREE_CHUNK = 4
"""Subtrees per work item of the parallel build."""


def _node_arrays(cap):
    """Empty node arrays (start, end, left, depth, lo, hi) for ``cap`` nodes."""
    return (np.empty(cap, np.int64), np.empty(cap, np.int64), np.full(cap, -1, np.int64),
            np.zeros(cap, np.int64), np.empty((cap, 3)), np.empty((cap, 3)))


def _grow(arrays, cap):
    """The node arrays of :func:`_node_arrays`, with room for ``cap`` nodes (contents kept)."""
    out = _node_arrays(cap)
    for old, new in zip(arrays, out, strict=True):
        new[: old.shape[0]] = old
    return out


@njit(cache=True, nogil=True)
def _split_node(tpos, perm, node, leafsize, start, end, depth, lo, hi):
    """Tight box of ``node``, then the slot where its particles split (-1: the node is a leaf)."""
    s = start[node]
    e = end[node]
    _tight_box(tpos, s, e, lo, hi, node)
    if e - s <= leafsize or depth[node] >= STACK_SIZE - 2:
        return -1
    dim = np.int64(0)  # not a literal 0: numba would compile _partition once more for Literal[int](0)
    ext = hi[node, 0] - lo[node, 0]
    for d in range(1, 3):
        if hi[node, d] - lo[node, d] > ext:
            ext = hi[node, d] - lo[node, d]
            dim = d
    if ext <= 0.0:
        return -1  # identical positions: one leaf
    i = _partition(tpos, perm, s, e, dim, 0.5 * (lo[node, dim] + hi[node, dim]))
    if i == s or i == e:
        return -1  # rounding left one side empty: keep as a leaf
    return i


@njit(cache=True, nogil=True)
def _split_level(a, b, level, tpos, perm, leafsize, start, end, depth, lo, hi, cut):
    """:func:`_split_node` for the nodes ``level[a:b]`` of one level of the top; cuts into ``cut``."""
    for j in range(a, b):
        cut[j] = _split_node(tpos, perm, level[j], leafsize, start, end, depth, lo, hi)


def _build_top(tpos, perm, leafsize, top_count, workers):
    """Split every node of more than ``top_count`` particles, one tree level at a time.

    Returns the top's node arrays (start, end, left, depth, lo, hi), their count, and the nodes
    left unsplit with at most ``top_count`` particles (the subtree roots), in tree order.
    """
    n = tpos.shape[0]
    start, end, left, depth, lo, hi = _node_arrays(64)
    start[0], end[0] = 0, n
    nnodes = 1
    roots = [np.zeros(1, np.int64)] if n <= top_count else []
    level = np.zeros(0 if n <= top_count else 1, np.int64)
    while level.shape[0] > 0:
        L = level.shape[0]
        cut = np.empty(L, np.int64)
        parallel_ranges(_split_level, L, workers, 1, level, tpos, perm, leafsize, start, end, depth, lo, hi, cut)
        split = level[cut >= 0]
        cuts = cut[cut >= 0]
        m = split.shape[0]
        if nnodes + 2 * m > start.shape[0]:
            start, end, left, depth, lo, hi = _grow((start, end, left, depth, lo, hi), 2 * (nnodes + 2 * m))
        c = nnodes + 2 * np.arange(m, dtype=np.int64)
        nnodes += 2 * m
        left[split] = c
        start[c], end[c] = start[split], cuts
        start[c + 1], end[c + 1] = cuts, end[split]
        depth[c] = depth[c + 1] = depth[split] + 1
        children = np.stack((c, c + 1), axis=1).reshape(-1)
        big = end[children] - start[children] > top_count
        roots.append(children[~big])
        level = children[big]
    roots = np.concatenate(roots) if roots else np.zeros(0, np.int64)
    roots = roots[np.argsort(start[roots], kind="stable")]
    return start, end, left, depth, lo, hi, nnodes, roots


@njit(cache=True, nogil=True)
def _build_subtrees(a, b, tpos, perm, leafsize, roots, tstart, tend, tdepth, base, used, sstart, send, sleft, sdepth,
                    slo, shi):
    """Build the subtrees of ``roots[a:b]`` depth first, root f into the slab at ``base[f]:base[f + 1]``.

    ``used[f]`` gets the number of nodes made, or -1 when the stretch was too small (the subtree is
    then built again, from where this try left its particles, into a slab at its exact bound,
    2 m - 1 nodes). Both tries depend only on the root's particles, so the result is the same for
    any number of threads.
    """
    for f in range(a, b):
        if base[f + 1] > base[f]:
            used[f] = _build_range(tpos, perm, leafsize, tstart[roots[f]], tend[roots[f]], tdepth[roots[f]], base[f],
                                   base[f + 1], sstart, send, sleft, sdepth, slo, shi)


@njit(cache=True, nogil=True)
def _build_range(tpos, perm, leafsize, s0, e0, d0, first, limit, start, end, left, depth, lo, hi):
    """Depth-first build of the subtree of slots ``[s0, e0)`` (depth ``d0``) into ``slab[first:limit]``.

    The root goes to ``first``; the children of a node are consecutive (``left``, ``left + 1``),
    as absolute slab indices. Returns the number of nodes made, or -1 when ``limit`` is reached.
    """
    start[first] = s0
    end[first] = e0
    depth[first] = d0
    nnodes = first + 1
    stack = np.empty(STACK_SIZE + 4, np.int64)
    stack[0] = first
    sp = 1
    while sp > 0:
        sp -= 1
        node = stack[sp]
        left[node] = -1
        i = _split_node(tpos, perm, node, leafsize, start, end, depth, lo, hi)
        if i < 0:
            continue
        if nnodes + 2 > limit:
            return -1
        c = nnodes
        nnodes += 2
        left[node] = c
        start[c], end[c] = start[node], i
        start[c + 1], end[c + 1] = i, end[node]
        depth[c] = depth[node] + 1
        depth[c + 1] = depth[node] + 1
        stack[sp] = c + 1
        stack[sp + 1] = c
        sp += 2
    return nnodes - first


@njit(cache=True, nogil=True)
def _pack_subtrees(a, b, roots, over, dst, base, used, sstart, send, sleft, _sdepth, slo, shi, base2, used2, sstart2,
                   send2, sleft2, _sdepth2, slo2, shi2, start, end, left, lo, hi):
    """Copy the subtrees ``a:b`` from their slab into the packed arrays after the top nodes.

    A subtree's root takes the place of its top node; its other nodes go to ``dst[f]`` on, in
    their depth-first order, with ``left`` moved to the packed indices.
    """
    for f in range(a, b):
        if over[f]:
            _pack_one(roots[f], dst[f], base2[f], used2[f], sstart2, send2, sleft2, slo2, shi2, start, end, left, lo,
                      hi)
        else:
            _pack_one(roots[f], dst[f], base[f], used[f], sstart, send, sleft, slo, shi, start, end, left, lo, hi)


@njit(cache=True, nogil=True)
def _pack_one(root, dst, first, u, sstart, send, sleft, slo, shi, start, end, left, lo, hi):
    shift = dst - first - 1
    for q in range(first, first + u):
        j = root if q == first else q + shift
        start[j] = sstart[q]
        end[j] = send[q]
        left[j] = sleft[q] + shift if sleft[q] >= 0 else -1
        for d in range(3):
            lo[j, d] = slo[q, d]
            hi[j, d] = shi[q, d]


@njit(cache=True, nogil=True)
def _root_stack():
    """A walk stack holding the root node, and its size (1)."""
    stack = np.empty(STACK_SIZE + 4, np.int64)
    stack[0] = 0
    return stack, 1


@njit(cache=True, nogil=True)
def _tight_box(tpos, s, e, lo, hi, node):
    """Set ``lo[node]``, ``hi[node]`` to the bounding box of ``tpos[s:e]``."""
    # the running bounds in locals (stores into lo / hi inside the loop, which may alias tpos for
    # all the compiler knows, kept every step in memory: 2.4x slower)
    x0 = y0 = z0 = np.inf
    x1 = y1 = z1 = -np.inf
    for k in range(s, e):
        x = tpos[k, 0]
        y = tpos[k, 1]
        z = tpos[k, 2]
        x0 = min(x0, x)
        x1 = max(x1, x)
        y0 = min(y0, y)
        y1 = max(y1, y)
        z0 = min(z0, z)
        z1 = max(z1, z)
    lo[node, 0] = x0
    lo[node, 1] = y0
    lo[node, 2] = z0
    hi[node, 0] = x1
    hi[node, 1] = y1
    hi[node, 2] = z1


@njit(cache=True, nogil=True)
def _partition(tpos, perm, s, e, dim, mid):
    """Reorder slots ``s:e`` (``perm`` and ``tpos`` rows): positions below ``mid`` along ``dim`` first.

    Returns the split slot.
    """
    i = s
    j = e - 1
    while i <= j:
        if tpos[i, dim] < mid:
            i += 1
        else:
            t = perm[i]
            perm[i] = perm[j]
            perm[j] = t
            for d in range(3):
                v = tpos[i, d]
                tpos[i, d] = tpos[j, d]
                tpos[j, d] = v
            j -= 1
    return i


@njit(cache=True, nogil=True, inline="always")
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


@njit(cache=True, nogil=True, inline="always")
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


@njit(cache=True, nogil=True)
def gather_leaves(cx, cy, cz, wx, wy, wz, radius, start, end, left, lo, hi, periodic, box, lbox, lrange):
    """Collect every leaf whose box is closer than ``radius`` to a query box (one walk per group).

    The group walk of the density core: instead of copying particles, it lists the leaves a
    group's particles may need, so that each particle then tests those leaves' boxes against its
    own ball and reads only the particles of the leaves it overlaps (contiguous in tree order).

    Parameters
    ----------
    cx, cy, cz : float
        Centre of the query box (inside the box for periodic runs).
    wx, wy, wz : float
        Half-widths of the query box (>= 0; 0 for the ball around one particle).
    radius : float
        Search radius; ``radius + |w|`` below half the box size for periodic runs.
    start, end, left, lo, hi : tree arrays from :func:`build_tree`.
    periodic : bool
    box : float64 (3,)
        Box side lengths (ignored when not periodic); node distances use the minimum image
        (:func:`snapcheck.geometry.minimum_image`).
    lbox : float64 (LEAF_ROWS, cap)
        Output, one column per leaf: its box centre relative to ``(cx, cy, cz)`` in the minimum
        image (rows 0-2), its half-widths (rows 3-5; :data:`WHOLE_LEAF` for a leaf that is not
        exact, below, so that every ball reads it) and the periodic shift added to ``tpos - c``
        of its particles (rows 6-8); row 9 is scratch for the reader.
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
    cap = lbox.shape[1]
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
            lbox[d, count] = dc
            lbox[3 + d, count] = half
            lbox[6 + d, count] = shift
        if exact == 0:
            for d in range(3):
                lbox[3 + d, count] = WHOLE_LEAF
        lrange[count, 0] = start[node]
        lrange[count, 1] = end[node]
        lrange[count, 2] = exact
        total += end[node] - start[node]
        count += 1


@njit(cache=True, nogil=True)
def gather_leaves_growing(cx, cy, cz, wx, wy, wz, radius, start, end, left, lo, hi, periodic, box, lbox, lrange):
    """:func:`gather_leaves`, with the output arrays grown (x4) until every leaf fits.

    Returns ``(count, total, lbox, lrange)``.
    """
    while True:
        count, total = gather_leaves(cx, cy, cz, wx, wy, wz, radius, start, end, left, lo, hi, periodic, box,
                                     lbox, lrange)
        if count >= 0:
            return count, total, lbox, lrange
        cap = 4 * lbox.shape[1]
        lbox = np.empty((LEAF_ROWS, cap))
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


@njit(cache=True, nogil=True)
def node_of_slots(start, end, nodes, n):
    """Node of every tree slot among ``nodes`` (which tile the slots): ``out[k]`` holds ``perm[k]``."""
    out = np.empty(n, np.int64)
    for node in nodes:
        for k in range(start[node], end[node]):
            out[k] = node
    return out


GATHER_CHUNK = 1 << 16
"""Items per work item of the parallel gathers and scatters."""


def gather_in_order(values, index, workers=1):
    """``values[index]`` (1-d), read on ``workers`` threads: the tree-order copy of a per-particle array.

    8-byte values (float64, int64) go through one compiled kernel, as int64 words; other dtypes
    use NumPy's fancy indexing.
    """
    values = np.ascontiguousarray(values)
    if values.dtype.itemsize != 8:
        return values[index]
    out = np.empty(index.shape[0], values.dtype)
    src, dst = values.view(np.int64), out.view(np.int64)
    parallel_ranges(_gather_words, index.shape[0], workers, GATHER_CHUNK, src, index, dst)
    return out


def scatter_in_order(values, index, workers=1):
    """``out[index] = values`` (1-d, ``index`` a permutation), written on ``workers`` threads."""
    values = np.ascontiguousarray(values)
    if values.dtype.itemsize != 8:
        out = np.empty_like(values)
        out[index] = values
        return out
    out = np.empty(values.shape[0], values.dtype)
    src, dst = values.view(np.int64), out.view(np.int64)
    parallel_ranges(_scatter_words, values.shape[0], workers, GATHER_CHUNK, src, index, dst)
    return out


@njit(cache=True, nogil=True)
def _gather_words(a, b, values, index, out):
    for k in range(a, b):
        out[k] = values[index[k]]


@njit(cache=True, nogil=True)
def _scatter_words(a, b, values, index, out):
    for k in range(a, b):
        out[index[k]] = values[k]
