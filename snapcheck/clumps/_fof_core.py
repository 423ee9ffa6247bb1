"""Numba cores of the friends-of-friends group finder (private; see :mod:`snapcheck.clumps.fof`).

Every function here takes plain float64/int64 arrays in one length unit and knows nothing of
units or of the public API. The algorithm:

1. Particles are binned on a grid of cubic cells of side ``s <= l / sqrt(3)``, so that any two
   particles in one cell are closer than the linking length ``l``: each occupied cell is
   linked as a whole and becomes one node of a union-find forest.
2. Particles are sorted by cell key ``(ix * ny + iy) * nz + iz`` (the key and the particle
   index packed in one int64, sorted by numpy; :func:`cell_keys`, :func:`gather_cells`); the
   occupied cells form a sorted key array, in which the cells of one ``ix`` column with ``iy``
   and ``iz`` in ranges lie in one run. A cell's neighbours (up to ``k = ceil(l / s)`` cells away
   per axis) are found in ``k + 1`` such runs; since the cells are visited in key order, each
   run's search starts where the previous cell's ended, so finding neighbours costs O(1) per
   run on average.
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
def cell_keys(i0, i1, pos, origin, cell_size, dims, shift, keys):
    """Cell key of the particles ``i0:i1``, with the particle's index in its low bits, into ``keys``.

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
    shift : int
        Bits of the particle index: ``N <= 2**shift`` and ``nx ny nz <= 2**(63 - shift)``.
    keys : int64 array, shape (N,)
        Output: ``key << shift | i`` with ``key = (ix * ny + iy) * nz + iz``, each index clipped
        to the grid (rounding at the upper edge); sorting these sorts by key, then index.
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
        keys[i] = (key << shift) | i


@numba.njit(cache=True, nogil=True)
def gather_cells(i0, i1, packed, shift, pos, order, sorted_keys, sorted_pos):
    """Unpack the sorted keys of :func:`cell_keys` and copy the positions into that order, for rows ``i0:i1``.

    ``order[i]`` is the particle index in the low ``shift`` bits of ``packed[i]``,
    ``sorted_keys[i]`` its cell key, ``sorted_pos[i] = pos[order[i]]``.
    """
    mask = (np.int64(1) << shift) - 1
    for i in range(i0, i1):
        j = packed[i] & mask
        order[i] = j
        sorted_keys[i] = packed[i] >> shift
        sorted_pos[i, 0] = pos[j, 0]
        sorted_pos[i, 1] = pos[j, 1]
        sorted_pos[i, 2] = pos[j, 2]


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


@numba.njit(cache=True, nogil=True, inline="always")
def _box_gap2(c0, c1, c2, h0, h1, h2, centre, half, b):
    """Squared gap between the box of centre ``(c0, c1, c2)`` and half-width ``(h0, h1, h2)`` and cell ``b``'s box (direct distance).

    The operations of :func:`_boxes_apart` without the periodic fold, with one box in registers.
    """
    gap2 = 0.0
    g = abs(c0 - centre[b, 0]) - h0 - half[b, 0]
    if g > 0.0:
        gap2 += g * g
    g = abs(c1 - centre[b, 1]) - h1 - half[b, 1]
    if g > 0.0:
        gap2 += g * g
    g = abs(c2 - centre[b, 2]) - h2 - half[b, 2]
    if g > 0.0:
        gap2 += g * g
    return gap2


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


@numba.njit(cache=True, nogil=True, inline="always")
def _skip_to(keys, value, j, hi):
    """First index in [j, hi) with keys[index] >= value: a look at ``j`` first (the usual answer), else a gallop."""
    if j >= hi or keys[j] >= value:
        return j
    return _gallop(keys, value, j, hi)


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


@numba.njit(cache=True, nogil=True)
def link_slabs(s0, s1, keys, pos, start, centre, half, dims, k, box, periodic, l2, l2_prune, slab_start, parent):
    """Bounding boxes of the cells of slabs ``s0:s1``, and the unions of their cell pairs that do not wrap (phase 1).

    A slab's unions touch only its own nodes, so slabs can run on different threads. Each cell
    ``c`` is compared with the cells after it within ``k`` cells per axis, found in ``k + 1``
    runs of keys: the rest of its own ``ix`` column up to ``iy + k``, and each column
    ``ix + dx`` (``1 <= dx <= k``) from ``(iy - k, iz - k)`` to ``(iy + k, iz + k)``; a run
    holds whole ``(ix, iy)`` rows in between: a cell beyond ``iz + k`` ends the row (a gallop to
    the next row's ``iz - k``), cells below ``iz - k`` are stepped over.
    The cells are visited in key order, so each run's first cell is found by a short scan from
    where the previous cell's run started. The distances are direct (no minimum image): pairs
    across a periodic boundary are left to :func:`link_boundaries`.

    Parameters
    ----------
    s0, s1 : int
        The slabs to link.
    keys, start : int64 arrays
        From :func:`sort_cells`.
    pos : float64 array, shape (N, 3)
        Positions in cell order.
    centre, half : float64 arrays, shape (C, 3)
        Output: the centre and half-width of each cell's particle bounding box
        (:func:`cell_boxes`), for the cells of these slabs.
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
    parent : int64 array, shape (C,)
        The union-find forest (``arange(C)`` to start with), modified in place.
    """
    nx, ny, nz = dims[0], dims[1], dims[2]
    direct = periodic and not periodic  # False, typed as a plain bool: one compiled version of the helpers
    ptr = np.empty(k + 1, dtype=np.int64)
    for s in range(s0, s1):
        lo = slab_start[s]
        hi = slab_start[s + 1]
        cell_boxes(lo, hi, pos, start, centre, half)
        cz = np.empty(hi - lo, dtype=np.int64)  # iz of each cell: no division per candidate
        for c in range(lo, hi):
            cz[c - lo] = keys[c] % nz
        ptr[:] = lo
        for c in range(lo, hi):
            key = keys[c]
            iz = cz[c - lo]
            rest = key // nz
            iy = rest % ny
            ix = rest // ny
            z_lo = max(iz - k, 0)
            z_hi = min(iz + k, nz - 1)
            y_lo = max(iy - k, 0)
            y_hi = min(iy + k, ny - 1)
            ra = _find(parent, c)
            c0, c1, c2 = centre[c, 0], centre[c, 1], centre[c, 2]
            h0, h1, h2 = half[c, 0], half[c, 1], half[c, 2]
            for dx in range(k + 1):
                if ix + dx >= nx:
                    break
                column = (ix + dx) * ny * nz  # key of (ix + dx, 0, 0)
                last = column + y_hi * nz + z_hi
                if dx == 0:
                    j = c + 1
                else:
                    first = column + y_lo * nz + z_lo
                    j = ptr[dx]
                    # the run's start moves forwards, except when y_lo is clipped at 0 and z_lo drops
                    while j > lo and keys[j - 1] >= first:
                        j -= 1
                    while j < hi and keys[j] < first:
                        j += 1
                    ptr[dx] = j
                while j < hi and keys[j] <= last:
                    z = cz[j - lo]
                    if z > z_hi:  # the rest of this (ix, iy) row is out of reach: on to the next row's z_lo
                        j = _skip_to(keys, keys[j] - z + nz + z_lo, j + 1, hi)
                        continue
                    if z >= z_lo and _box_gap2(c0, c1, c2, h0, h1, h2, centre, half, j) <= l2_prune:
                        rb = _find(parent, j)
                        if ra != rb and _cells_touch(pos, start, centre, half, c, j, box, direct, l2, l2_prune):
                            _union(parent, ra, rb)
                            ra = min(ra, rb)
                    j += 1


@numba.njit(cache=True, nogil=True)
def link_boundaries(keys, pos, start, centre, half, dims, k, box, periodic, l2, l2_prune, slab_start,
                    slab_ix_last, parent, order):
    """Phase 2 of the union-find, serially: the cell pairs across slab boundaries and across periodic faces; the groups.

    ``slab_ix_last`` (shape (S,)) is each slab's last ix column;
    ``order`` (shape (N,)) is the input index of each particle in cell order (increasing within
    a cell, as :func:`snapcheck.clumps.fof._sort_cells` sorts); the other
    arguments are those of :func:`link_slabs`, after it ran on every slab.

    Returns
    -------
    cell_group : int64 array, shape (C,)
        Group of each cell, numbered 0.. in order of the groups' first cells.
    ngroups : int
    size : int64 array, shape (ngroups,)
        Particles per group.
    first : int64 array, shape (ngroups,)
        Lowest input index of a particle of each group.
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
            # left the wrapped pairs out); within k columns of its slab's end: the later slabs'
            # cells (only neighbours after c are linked, so a slab's first columns have none)
            face = periodic and (ix < k or ix >= nx - k or iy < k or iy >= ny - k or iz < k or iz >= nz - k)
            near_slab_edge = nslab > 1 and ix > slab_ix_last[s] - k
            if face or near_slab_edge:
                skip_lo = lo if not face else ncell  # a face cell links its own slab's cells too
                skip_hi = hi if not face else ncell
                _link_cell(c, keys, pos, start, centre, half, dims, k, box, periodic, l2,
                           l2_prune, parent, 0, ncell, skip_lo, skip_hi, xs, ys, zr, ptr)
    for c in range(ncell):
        parent[c] = _find(parent, c)
    cell_group, ngroups = _compact_roots(parent)
    size = np.zeros(ngroups, dtype=np.int64)
    first = np.full(ngroups, order.shape[0], dtype=np.int64)
    for c in range(ncell):
        g = cell_group[c]
        size[g] += start[c + 1] - start[c]
        first[g] = min(first[g], order[start[c]])  # a cell's particles are in input order
    return cell_group, ngroups, size, first


@numba.njit(cache=True, nogil=True)
def _compact_roots(roots):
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
