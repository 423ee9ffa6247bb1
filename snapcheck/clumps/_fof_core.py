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
Parallelism: the kernels are serial ``nogil`` functions over ranges of particles, cells or
slabs, run on Python threads by :func:`snapcheck._threads.parallel_ranges` (no ``parallel=True``:
it costs seconds to compile and its cache load starts numba's threading layer). The cells are cut
into a fixed number of slabs of whole ``ix`` columns; each thread links the cell pairs inside its
slabs (a union-find restricted to the slab's index range, so threads never touch each other's
nodes), then one serial pass links the pairs across slab boundaries. The roots are the lowest
cell index of each set whatever the order of the unions, so the result is the same for any
number of threads.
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


@numba.njit(cache=True, nogil=True)
def bounds(r0, r1, chunk, pos, lo, hi):
    """Lowest and highest coordinate per axis of the ranges ``r0:r1`` of ``chunk`` rows of ``pos``.

    Range ``r`` writes ``lo[r]`` and ``hi[r]`` (shape (3,) each); the values must be finite.
    """
    n = pos.shape[0]
    for r in range(r0, r1):
        for d in range(3):
            lo[r, d] = np.inf
            hi[r, d] = -np.inf
        for i in range(r * chunk, min(n, (r + 1) * chunk)):
            for d in range(3):
                v = pos[i, d]
                lo[r, d] = min(lo[r, d], v)
                hi[r, d] = max(hi[r, d], v)


@numba.njit(cache=True, nogil=True)
def cell_keys(i0, i1, pos, origin, cell_size, dims, keys):
    """Cell key of the particles ``i0:i1`` into ``keys``.

    Parameters
    ----------
    i0, i1 : int
        The particles to key (a range of :func:`snapcheck._threads.parallel_ranges`).
    pos : float64 array, shape (N, 3)
        Positions; inside [0, L) per axis in a periodic box.
    origin : float64 array, shape (3,)
        Lower corner of the grid.
    cell_size : float64 array, shape (3,)
        Cell side per axis.
    dims : int64 array, shape (3,)
        Number of cells per axis.
    keys : int64 array, shape (N,)
        Output: ``(ix * ny + iy) * nz + iz``, each index clipped to the grid (rounding at the upper edge).
    """
    inv = np.empty(3)
    for d in range(3):
        inv[d] = 1.0 / cell_size[d]
    for i in range(i0, i1):
        key = 0
        for d in range(3):
            # truncation of a non-negative offset; a product by 1 / size may differ from the
            # quotient in the last bit, which moves a particle on a cell face to the next cell:
            # harmless, the cells are CELL_MARGIN smaller than the size that keeps them exact
            v = (pos[i, d] - origin[d]) * inv[d]
            c = np.int64(v) if v > 0.0 else 0
            if c >= dims[d]:
                c = dims[d] - 1
            key = key * dims[d] + c
        keys[i] = key


@numba.njit(cache=True, nogil=True)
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


@numba.njit(cache=True, nogil=True)
def cell_boxes(c0, c1, pos, start, centre, half):
    """Centre and half-width (into ``centre``, ``half``, shape (C, 3)) of the particle bounding box of cells ``c0:c1``."""
    for c in range(c0, c1):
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


def forward_rows(k):
    """The neighbour rows ``(dx, dy, dz_lo, dz_hi)`` of a cell with larger keys (half of the stencil), int64 (R, 4).

    Every cell within ``k`` cells along each axis whose key is larger than the cell's own: the
    rows ``dx > 0`` (any ``dy``), ``dx = 0, dy > 0``, each with ``dz`` in ``[-k, k]``, and the
    cell's own row with ``dz`` in ``[1, k]``.
    """
    rows = [(0, 0, 1, k)] + [(0, dy, -k, k) for dy in range(1, k + 1)]
    rows += [(dx, dy, -k, k) for dx in range(1, k + 1) for dy in range(-k, k + 1)]
    return np.array(rows, dtype=np.int64)


@numba.njit(cache=True, nogil=True)
def link_slabs(s0, s1, keys, pos, start, centre, half, dims, k, box, periodic, l2, l2_prune, slab_start, rows,
               parent):
    """Link the cell pairs inside each slab ``s0:s1`` that do not wrap around a periodic box (phase 1).

    A slab's unions touch only its own nodes, so slabs can run on different threads. Each cell is
    compared with the cells of its forward rows (:func:`forward_rows`) in the slab; the cells are
    visited in key order, so the first candidate of each row only moves forwards and is found by a
    short linear scan from where the previous cell's left it. The distances are direct (no
    minimum image): pairs across a periodic boundary are left to :func:`link_boundaries`.

    Parameters
    ----------
    s0, s1 : int
        The slabs to link.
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
    rows : int64 array, shape (R, 4)
        From :func:`forward_rows`.
    parent : int64 array, shape (C,)
        The union-find forest (``arange(C)`` to start with), modified in place.
    """
    nx, ny, nz = dims[0], dims[1], dims[2]
    direct = periodic and not periodic  # False, typed as a plain bool: one compiled version of the helpers
    nrows = rows.shape[0]
    ptr = np.empty(nrows, dtype=np.int64)
    delta = np.empty(nrows, dtype=np.int64)
    for r in range(nrows):
        delta[r] = (rows[r, 0] * ny + rows[r, 1]) * nz
    for s in range(s0, s1):
        lo = slab_start[s]
        hi = slab_start[s + 1]
        ptr[:] = lo
        for c in range(lo, hi):
            key = keys[c]
            iz = key % nz
            rest = key // nz
            iy = rest % ny
            ix = rest // ny
            ra = _find(parent, c)
            for r in range(nrows):
                x2 = ix + rows[r, 0]
                y2 = iy + rows[r, 1]
                if x2 >= nx or y2 < 0 or y2 >= ny:
                    continue
                z0 = max(iz + rows[r, 2], 0)
                z1 = min(iz + rows[r, 3], nz - 1)
                if z0 > z1:
                    continue
                first = key + delta[r] + (z0 - iz)
                last = first + (z1 - z0)
                j = ptr[r]
                while j < hi and keys[j] < first:
                    j += 1
                ptr[r] = j
                while j < hi and keys[j] <= last:
                    if not _boxes_apart(centre, half, c, j, box, direct, l2_prune):
                        rb = _find(parent, j)
                        if ra != rb and _cells_touch(pos, start, centre, half, c, j, box, direct, l2, l2_prune):
                            _union(parent, ra, rb)
                            ra = min(ra, rb)
                    j += 1


@numba.njit(cache=True, nogil=True)
def link_boundaries(keys, pos, start, centre, half, dims, k, box, periodic, l2, l2_prune, slab_start,
                    slab_ix_first, slab_ix_last, parent):
    """Phase 2 of the union-find, serially: the cell pairs across slab boundaries and across periodic faces.

    ``slab_ix_first``, ``slab_ix_last`` (shape (S,)) are each slab's first and last ix column;
    the other arguments are those of :func:`link_slabs`. Afterwards ``parent`` holds the root
    cell of every cell (fully compressed): the FoF groups as sets of cells.
    """
    ncell = keys.shape[0]
    nslab = slab_start.shape[0] - 1
    nx, ny, nz = dims[0], dims[1], dims[2]
    xs = np.empty(2 * k + 1, dtype=np.int64)
    ys = np.empty(2 * k + 1, dtype=np.int64)
    zr = np.empty(4, dtype=np.int64)
    ptr = np.zeros(2 * (2 * k + 1) ** 2, dtype=np.int64)
    for s in range(nslab):
        lo = slab_start[s]
        hi = slab_start[s + 1]
        for c in range(lo, hi):
            key = keys[c]
            iz = key % nz
            iy = (key // nz) % ny
            ix = key // (nz * ny)
            # within k cells of a periodic face: every neighbour, its own slab's too (phase 1
            # left the wrapped pairs out); near a slab boundary: the other slabs' cells
            face = periodic and (ix < k or ix >= nx - k or iy < k or iy >= ny - k or iz < k or iz >= nz - k)
            near_slab_edge = nslab > 1 and (ix < slab_ix_first[s] + k or ix > slab_ix_last[s] - k)
            if face or near_slab_edge:
                skip_lo = lo if not face else ncell  # a face cell links its own slab's cells too
                skip_hi = hi if not face else ncell
                _link_cell(c, keys, pos, start, centre, half, dims, k, box, periodic, l2,
                           l2_prune, parent, 0, ncell, skip_lo, skip_hi, xs, ys, zr, ptr)
    for c in range(ncell):
        parent[c] = _find(parent, c)


@numba.njit(cache=True, nogil=True)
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


@numba.njit(cache=True, nogil=True)
def first_index(labels, ngroups):
    """Lowest particle index of each group 0..ngroups-1 (labels < 0 ignored)."""
    out = np.full(ngroups, labels.shape[0], dtype=np.int64)
    for i in range(labels.shape[0] - 1, -1, -1):
        g = labels[i]
        if g >= 0:
            out[g] = i
    return out


@numba.njit(cache=True, nogil=True)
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


@numba.njit(cache=True, nogil=True)
def gather_sorted(i0, i1, order, keys, pos, sorted_keys, sorted_pos):
    """``sorted_keys = keys[order]`` and ``sorted_pos = pos[order]`` for the rows ``i0:i1``."""
    for i in range(i0, i1):
        j = order[i]
        sorted_keys[i] = keys[j]
        sorted_pos[i, 0] = pos[j, 0]
        sorted_pos[i, 1] = pos[j, 1]
        sorted_pos[i, 2] = pos[j, 2]


@numba.njit(cache=True, nogil=True)
def cell_first(c0, c1, start, order, first):
    """Lowest particle index (input order) of each cell ``c0:c1`` into ``first``."""
    for c in range(c0, c1):
        lowest = order[start[c]]
        for i in range(start[c] + 1, start[c + 1]):
            if order[i] < lowest:
                lowest = order[i]
        first[c] = lowest


@numba.njit(cache=True, nogil=True)
def label_particles(c0, c1, start, order, cell_label, labels):
    """``labels[order[i]] = cell_label[c]`` for the particles ``i`` of cells ``c0:c1`` (input order)."""
    for c in range(c0, c1):
        g = cell_label[c]
        for i in range(start[c], start[c + 1]):
            labels[order[i]] = g


@numba.njit(cache=True, nogil=True)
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


@numba.njit(cache=True, nogil=True)
def column_order(keys, nyz, nx):
    """Counting sort of the particles by column ``ix = key // nyz``: (order, column offsets).

    O(N); the order within a column is the input order. Needs ``nx`` (the number of columns) of
    the order of N or less. :func:`sort_columns` then sorts each column by key.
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
    return order, offsets


@numba.njit(cache=True, nogil=True)
def _sift_down(a, root, end):
    """Restore the max-heap property of ``a[:end]`` below ``root``."""
    while True:
        child = 2 * root + 1
        if child >= end:
            return
        if child + 1 < end and a[child + 1] > a[child]:
            child += 1
        if a[root] >= a[child]:
            return
        a[root], a[child] = a[child], a[root]
        root = child


@numba.njit(cache=True, nogil=True)
def _heap_sort(a):
    """Sort the int64 array ``a`` in place (heap sort: small to compile, O(m log m), no recursion)."""
    m = a.shape[0]
    for root in range(m // 2 - 1, -1, -1):
        _sift_down(a, root, m)
    for end in range(m - 1, 0, -1):
        a[0], a[end] = a[end], a[0]
        _sift_down(a, 0, end)


@numba.njit(cache=True, nogil=True)
def sort_columns(b0, b1, offsets, keys, nyz, order):
    """Sort ``order`` by ``keys[order]`` within each column ``b0:b1`` of :func:`column_order` (in place).

    Short columns by insertion sort, longer ones by a plain sort of (key offset, position) packed
    in one int64 (needs ``nyz * N < 2**62``); the order within equal keys (one cell) does not matter.
    """
    for b in range(b0, b1):
        lo = offsets[b]
        hi = offsets[b + 1]
        m = hi - lo
        if m <= 1:
            continue
        if m <= 24:
            for i in range(lo + 1, hi):
                o = order[i]
                kv = keys[o]
                j = i - 1
                while j >= lo and keys[order[j]] > kv:
                    order[j + 1] = order[j]
                    j -= 1
                order[j + 1] = o
            continue
        # key offset within the column (< nyz) and position in the column packed in one int64,
        # so that a plain sort (no indirection) orders them; the caller checks nyz * m < 2**62
        base = keys[order[lo]] - keys[order[lo]] % nyz
        sub = np.empty(m, dtype=np.int64)
        for i in range(m):
            sub[i] = (keys[order[lo + i]] - base) * m + i
        _heap_sort(sub)
        tmp = np.empty(m, dtype=np.int64)
        for i in range(m):
            tmp[i] = order[lo + sub[i] % m]
        for i in range(m):
            order[lo + i] = tmp[i]
