"""Numba cores of the friends-of-friends group finder (private; see :mod:`snapcheck.clumps.fof`).

Every function here takes plain float64/int64 arrays in one length unit and knows nothing of
units or of the public API. The algorithm:

1. Particles are binned on a grid of cubic cells of side ``s <= l / sqrt(3)``, so that any two
   particles in one cell are closer than the linking length ``l``: each occupied cell is
   linked as a whole and becomes one node of a union-find forest.
2. Particles are sorted by cell key ``(ix * ny + iy) * nz + iz``; the occupied cells form a
   sorted key array, and the cells of one ``(ix, iy)`` row with ``iz`` in a range are
   contiguous in it. A cell's neighbours (up to ``k = ceil(l / s)`` cells away per axis) are
   found with one search per row; since the cells are visited in key order, each row's search
   starts where the previous cell's ended (a short gallop), so finding neighbours costs
   O(1) per row on average.
3. For each pair of neighbouring cells whose particle bounding boxes are within ``l`` and that
   are not yet in one set, particles are compared until one pair closer than ``l`` is found
   (then the two sets are merged) or none is; the bounding box also prunes single particles.
   A dense clump therefore costs about one successful comparison per cell pair.

Memory is O(N) and does not grow with the number of close pairs: no pair list is ever built.
Parallelism: the cells are cut into slabs of whole ``ix`` columns; each thread links the cell
pairs inside its slab (a union-find restricted to the slab's index range, so threads never
touch each other's nodes), then one serial pass links the pairs across slab boundaries. The
partition is the same for any number of threads.
"""

from __future__ import annotations

import numba
import numpy as np

from ..geometry import minimum_image

# Relative margin that keeps the grid-based shortcuts exact: a cell is at most
# l / sqrt(3) * (1 - _CELL_MARGIN) wide, and a bounding-box test only prunes when the gap
# exceeds l by the factor (1 + _PRUNE_MARGIN). Both are far above float64 rounding.
CELL_MARGIN = 1e-9
PRUNE_MARGIN = 1e-9


@numba.njit(cache=True, nogil=True)
def _find(parent, i):
    """Root of node ``i``, halving the path on the way (parent is modified in place)."""
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@numba.njit(cache=True, nogil=True)
def _union(parent, a, b):
    """Merge the sets of roots ``a`` and ``b``; the smaller index becomes the root."""
    if a < b:
        parent[b] = a
    else:
        parent[a] = b


@numba.njit(cache=True, parallel=True)
def cell_keys(pos, origin, cell_size, dims, periodic):
    """Cell key of every particle.

    Parameters
    ----------
    pos : float64 array, shape (N, 3)
        Positions; inside [0, L) per axis when ``periodic``.
    origin : float64 array, shape (3,)
        Lower corner of the grid.
    cell_size : float64 array, shape (3,)
        Cell side per axis.
    dims : int64 array, shape (3,)
        Number of cells per axis.
    periodic : bool
        Whether indices wrap (only used to clip rounding at the upper edge).

    Returns
    -------
    int64 array, shape (N,)
        ``(ix * ny + iy) * nz + iz``.
    """
    n = pos.shape[0]
    keys = np.empty(n, dtype=np.int64)
    for i in numba.prange(n):
        key = 0
        for d in range(3):
            c = np.int64(np.floor((pos[i, d] - origin[d]) / cell_size[d]))
            if c < 0:
                c = 0
            if c >= dims[d]:
                c = dims[d] - 1
            key = key * dims[d] + c
        keys[i] = key
    return keys


@numba.njit(cache=True)
def cell_table(sorted_keys):
    """Occupied cells of sorted particle keys.

    Returns
    -------
    keys : int64 array, shape (C,)
        Distinct keys in increasing order.
    start : int64 array, shape (C + 1,)
        Particles of cell c are ``start[c]:start[c + 1]`` in sorted order.
    """
    n = sorted_keys.shape[0]
    count = 0
    for i in range(n):
        if i == 0 or sorted_keys[i] != sorted_keys[i - 1]:
            count += 1
    keys = np.empty(count, dtype=np.int64)
    start = np.empty(count + 1, dtype=np.int64)
    c = 0
    for i in range(n):
        if i == 0 or sorted_keys[i] != sorted_keys[i - 1]:
            keys[c] = sorted_keys[i]
            start[c] = i
            c += 1
    start[count] = n
    return keys, start


@numba.njit(cache=True, parallel=True)
def cell_boxes(pos, start):
    """Centre and half-width of the particle bounding box of each cell, shape (C, 3) each."""
    ncell = start.shape[0] - 1
    centre = np.empty((ncell, 3))
    half = np.empty((ncell, 3))
    for c in numba.prange(ncell):
        for d in range(3):
            lo = pos[start[c], d]
            hi = lo
            for i in range(start[c] + 1, start[c + 1]):
                v = pos[i, d]
                if v < lo:
                    lo = v
                if v > hi:
                    hi = v
            centre[c, d] = 0.5 * (lo + hi)
            half[c, d] = 0.5 * (hi - lo)
    return centre, half


@numba.njit(cache=True, nogil=True, inline="always")
def _boxes_apart(centre, half, a, b, box, periodic, l2_prune):
    """True if the particle bounding boxes of cells ``a`` and ``b`` are farther apart than l."""
    gap2 = 0.0
    for d in range(3):
        g = abs(minimum_image(centre[a, d] - centre[b, d], box[d], periodic)) - half[a, d] - half[b, d]
        if g > 0.0:
            gap2 += g * g
    return gap2 > l2_prune


@numba.njit(cache=True, nogil=True)
def _cells_touch(pos, start, centre, half, a, b, box, periodic, l2, l2_prune):
    """True if some particle of cell ``a`` is closer than sqrt(l2) to some particle of cell ``b``.

    The caller has checked that the cells' bounding boxes are within l of each other.
    """
    for i in range(start[a], start[a + 1]):
        # distance from particle i to the bounding box of cell b
        gi2 = 0.0
        for d in range(3):
            g = abs(minimum_image(pos[i, d] - centre[b, d], box[d], periodic)) - half[b, d]
            if g > 0.0:
                gi2 += g * g
        if gi2 > l2_prune:
            continue
        for j in range(start[b], start[b + 1]):
            dx = minimum_image(pos[i, 0] - pos[j, 0], box[0], periodic)
            dy = minimum_image(pos[i, 1] - pos[j, 1], box[1], periodic)
            dz = minimum_image(pos[i, 2] - pos[j, 2], box[2], periodic)
            if dx * dx + dy * dy + dz * dz < l2:
                return True
    return False


@numba.njit(cache=True, nogil=True)
def _lower_bound(keys, value, lo, hi):
    """First index in [lo, hi) with keys[index] >= value (hi if none)."""
    while lo < hi:
        mid = (lo + hi) >> 1
        if keys[mid] < value:
            lo = mid + 1
        else:
            hi = mid
    return lo


@numba.njit(cache=True, nogil=True)
def _gallop(keys, value, base, hi):
    """First index in [base, hi) with keys[index] >= value, searching outwards from ``base``.

    Costs O(log(answer - base)): neighbouring rows of a cell are close in the sorted keys.
    """
    if base >= hi or keys[base] >= value:
        return base
    step = 1
    lo = base
    while base + step < hi and keys[base + step] < value:
        lo = base + step
        step *= 2
    return _lower_bound(keys, value, lo + 1, min(base + step, hi))


@numba.njit(cache=True, nogil=True)
def _axis_neighbours(i, k, n, periodic, out):
    """Distinct cell indices within ``k`` of ``i`` along an axis of ``n`` cells; returns their count."""
    m = 0
    if periodic and n <= 2 * k + 1:
        for j in range(n):
            out[m] = j
            m += 1
        return m
    for d in range(-k, k + 1):
        j = i + d
        if periodic:
            if j < 0:
                j += n
            elif j >= n:
                j -= n
        elif j < 0 or j >= n:
            continue
        out[m] = j
        m += 1
    return m


@numba.njit(cache=True, nogil=True)
def _link_cell(c, keys, pos, start, centre, half, dims, k, box, periodic, l2, l2_prune, parent,
               lo_limit, hi_limit, skip_lo, skip_hi, xs, ys, zr, ptr):
    """Link cell ``c`` to its neighbours ``c2 > c`` with ``lo_limit <= c2 < hi_limit``.

    Neighbours with ``skip_lo <= c2 < skip_hi`` are left out (the serial boundary pass uses this to
    skip the cells of c's own slab, already linked by the parallel pass). ``xs``, ``ys`` (2k + 1)
    and ``zr`` (4) are scratch buffers; ``ptr`` (2 (2k + 1)^2) keeps, per neighbour row, where the
    previous cell's search ended: cells are visited in key order, so the rows' start positions
    mostly move forwards and each search is a short gallop from there.
    """
    nx, ny, nz = dims[0], dims[1], dims[2]
    key = keys[c]
    iz = key % nz
    iy = (key // nz) % ny
    ix = key // (nz * ny)
    nxs = _axis_neighbours(ix, k, nx, periodic, xs)
    nys = _axis_neighbours(iy, k, ny, periodic, ys)
    # z ranges [z0, z1] (at most two once wrapped)
    nzr = 0
    if periodic and nz <= 2 * k + 1:
        zr[0] = 0
        zr[1] = nz - 1
        nzr = 1
    else:
        z0 = iz - k
        z1 = iz + k
        if periodic:
            if z0 < 0:
                zr[0] = 0
                zr[1] = z1
                zr[2] = z0 + nz
                zr[3] = nz - 1
                nzr = 2
            elif z1 >= nz:
                zr[0] = z0
                zr[1] = nz - 1
                zr[2] = 0
                zr[3] = z1 - nz
                nzr = 2
            else:
                zr[0] = z0
                zr[1] = z1
                nzr = 1
        else:
            zr[0] = max(z0, 0)
            zr[1] = min(z1, nz - 1)
            nzr = 1
    lo_search = max(c + 1, lo_limit)
    ra = _find(parent, c)
    width = 2 * k + 1
    for a in range(nxs):
        for b in range(nys):
            row = (xs[a] * ny + ys[b]) * nz
            for r in range(nzr):
                first = row + zr[2 * r]
                last = row + zr[2 * r + 1]
                if last <= key:
                    continue
                if first <= key:
                    first = key + 1
                slot = 2 * (a * width + b) + r
                j = ptr[slot]
                # a valid start has every key before it below ``first``; else search from the left
                if j < lo_search or j > hi_limit or (j > lo_search and keys[j - 1] >= first):
                    j = lo_search
                j = _gallop(keys, first, j, hi_limit)
                ptr[slot] = j
                while j < hi_limit and keys[j] <= last:
                    if (j < skip_lo or j >= skip_hi) and not _boxes_apart(centre, half, c, j, box, periodic, l2_prune):
                        rb = _find(parent, j)
                        if ra != rb:
                            if _cells_touch(pos, start, centre, half, c, j, box, periodic, l2, l2_prune):
                                _union(parent, ra, rb)
                                ra = min(ra, rb)
                    j += 1


@numba.njit(cache=True, parallel=True)
def link_cells(keys, pos, start, centre, half, dims, k, box, periodic, l2, l2_prune, slab_start,
               slab_ix_first, slab_ix_last):
    """Union-find forest over the occupied cells: the FoF groups as sets of cells.

    Parameters
    ----------
    keys, start : int64 arrays
        From :func:`cell_table`.
    pos : float64 array, shape (N, 3)
        Positions in cell order.
    centre, half : float64 arrays, shape (C, 3)
        From :func:`cell_boxes`.
    dims : int64 array, shape (3,)
        Cells per axis.
    k : int
        Neighbour range in cells.
    box : float64 array, shape (3,)
        Box side (ignored unless ``periodic``).
    periodic : bool
    l2, l2_prune : float
        Squared linking length, and the squared gap above which a bounding box is pruned.
    slab_start : int64 array, shape (S + 1,)
        Cell index ranges of the slabs (each a run of whole ix columns).
    slab_ix_first, slab_ix_last : int64 arrays, shape (S,)
        First and last ix column of each slab.

    Returns
    -------
    int64 array, shape (C,)
        Root cell of each cell (fully compressed).
    """
    ncell = keys.shape[0]
    nslab = slab_start.shape[0] - 1
    nyz = dims[1] * dims[2]
    parent = np.arange(ncell)
    # phase 1: inside each slab, in parallel; a slab's unions only touch its own nodes
    for s in numba.prange(nslab):
        lo = slab_start[s]
        hi = slab_start[s + 1]
        xs = np.empty(2 * k + 1, dtype=np.int64)
        ys = np.empty(2 * k + 1, dtype=np.int64)
        zr = np.empty(4, dtype=np.int64)
        ptr = np.full(2 * (2 * k + 1) ** 2, lo, dtype=np.int64)
        for c in range(lo, hi):
            _link_cell(c, keys, pos, start, centre, half, dims, k, box, periodic, l2, l2_prune,
                       parent, lo, hi, 0, 0, xs, ys, zr, ptr)
    # phase 2: pairs across slab boundaries (including the periodic x wrap), serially
    if nslab > 1:
        xs = np.empty(2 * k + 1, dtype=np.int64)
        ys = np.empty(2 * k + 1, dtype=np.int64)
        zr = np.empty(4, dtype=np.int64)
        ptr = np.zeros(2 * (2 * k + 1) ** 2, dtype=np.int64)
        for s in range(nslab):
            lo = slab_start[s]
            hi = slab_start[s + 1]
            for c in range(lo, hi):
                ix = keys[c] // nyz
                if ix < slab_ix_first[s] + k or ix > slab_ix_last[s] - k:
                    _link_cell(c, keys, pos, start, centre, half, dims, k, box, periodic, l2,
                               l2_prune, parent, 0, ncell, lo, hi, xs, ys, zr, ptr)
    for c in range(ncell):
        parent[c] = _find(parent, c)
    return parent


@numba.njit(cache=True)
def compact_roots(roots):
    """Number the distinct roots 0.. in order of first appearance; shape (C,) -> (C,), count."""
    n = roots.shape[0]
    lookup = np.full(n, -1, dtype=np.int64)
    out = np.empty(n, dtype=np.int64)
    count = 0
    for c in range(n):
        r = roots[c]
        if lookup[r] < 0:
            lookup[r] = count
            count += 1
        out[c] = lookup[r]
    return out, count


@numba.njit(cache=True)
def first_index(labels, ngroups):
    """Lowest particle index of each group 0..ngroups-1 (labels < 0 ignored)."""
    out = np.full(ngroups, labels.shape[0], dtype=np.int64)
    for i in range(labels.shape[0] - 1, -1, -1):
        g = labels[i]
        if g >= 0:
            out[g] = i
    return out


@numba.njit(cache=True)
def brute_force_labels(pos, box, periodic, l2):
    """Reference FoF by comparing every pair (O(N^2); small N, tests only). Root per particle."""
    n = pos.shape[0]
    parent = np.arange(n)
    for i in range(n):
        for j in range(i + 1, n):
            dx = minimum_image(pos[i, 0] - pos[j, 0], box[0], periodic)
            dy = minimum_image(pos[i, 1] - pos[j, 1], box[1], periodic)
            dz = minimum_image(pos[i, 2] - pos[j, 2], box[2], periodic)
            if dx * dx + dy * dy + dz * dz < l2:
                ra = _find(parent, i)
                rb = _find(parent, j)
                if ra != rb:
                    _union(parent, ra, rb)
    for i in range(n):
        parent[i] = _find(parent, i)
    return parent


@numba.njit(cache=True, parallel=True)
def gather_rows(pos, order):
    """``pos[order]`` for an (N, 3) array, in parallel."""
    n = order.shape[0]
    out = np.empty((n, 3))
    for i in numba.prange(n):
        j = order[i]
        out[i, 0] = pos[j, 0]
        out[i, 1] = pos[j, 1]
        out[i, 2] = pos[j, 2]
    return out


@numba.njit(cache=True)
def scatter_cell_groups(cell_group, start, order, n):
    """Group of every particle in input order, from the group of each cell."""
    out = np.empty(n, dtype=np.int64)
    for c in range(cell_group.shape[0]):
        g = cell_group[c]
        for i in range(start[c], start[c + 1]):
            out[order[i]] = g
    return out


@numba.njit(cache=True)
def canonical_by_size(compact, ngroups, min_members):
    """Renumber compact group ids by decreasing size, ties by lowest particle index; -1 below min.

    A counting sort over sizes of the groups taken in order of their lowest particle index:
    O(N + ngroups), no comparison sort.
    """
    n = compact.shape[0]
    size = np.zeros(ngroups, dtype=np.int64)
    for i in range(n):
        if compact[i] >= 0:
            size[compact[i]] += 1
    # groups in order of first appearance (= lowest particle index)
    seen = np.zeros(ngroups, dtype=np.bool_)
    appearance = np.empty(ngroups, dtype=np.int64)
    m = 0
    for i in range(n):
        g = compact[i]
        if g >= 0 and not seen[g]:
            seen[g] = True
            appearance[m] = g
            m += 1
    # stable counting sort by decreasing size
    largest = 0
    for g in range(ngroups):
        if size[g] > largest:
            largest = size[g]
    count = np.zeros(largest + 2, dtype=np.int64)
    for g in range(ngroups):
        count[largest - size[g] + 1] += 1
    for s in range(1, largest + 2):
        count[s] += count[s - 1]
    new_id = np.full(ngroups, -1, dtype=np.int64)
    for a in range(m):
        g = appearance[a]
        slot = largest - size[g]
        rank = count[slot]
        count[slot] += 1
        if size[g] >= min_members:
            new_id[g] = rank
    out = np.empty(n, dtype=np.int64)
    for i in range(n):
        out[i] = new_id[compact[i]] if compact[i] >= 0 else -1
    return out


@numba.njit(cache=True, parallel=True)
def argsort_keys(keys, nyz, nx):
    """Permutation sorting ``keys`` (order within equal keys arbitrary).

    A counting sort on the column ``ix = key // nyz`` (O(N), serial), then the columns sorted in
    parallel; about 3x faster than ``np.argsort`` for 1e7 keys on two cores. Needs ``nx`` (the
    number of columns) of the order of N or less.
    """
    n = keys.shape[0]
    offsets = np.zeros(nx + 1, dtype=np.int64)
    for i in range(n):
        offsets[keys[i] // nyz + 1] += 1
    for b in range(nx):
        offsets[b + 1] += offsets[b]
    fill = offsets[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        b = keys[i] // nyz
        order[fill[b]] = i
        fill[b] += 1
    for b in numba.prange(nx):
        lo = offsets[b]
        hi = offsets[b + 1]
        if hi - lo > 1:
            sub = np.empty(hi - lo, dtype=np.int64)
            for i in range(lo, hi):
                sub[i - lo] = keys[order[i]]
            o = np.argsort(sub)
            tmp = np.empty(hi - lo, dtype=np.int64)
            for i in range(hi - lo):
                tmp[i] = order[lo + o[i]]
            for i in range(hi - lo):
                order[lo + i] = tmp[i]
    return order
