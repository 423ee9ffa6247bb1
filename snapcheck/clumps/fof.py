"""Friends-of-friends groups of particles: one label per particle.

Two particles are friends when they are closer than the linking length ``l`` (strictly, as in
SWIFT's FoF: ``r < l``), with the minimum-image distance in a periodic box; a group is a set of
particles connected by friendships. :func:`fof` finds the groups with a union-find over grid
cells (see :mod:`snapcheck.clumps._fof_core`): memory is O(N) whatever the number of close pairs,
so dense stellar clumps cost no more memory than a smooth disc.

The paper (Ploeckinger et al. 2023, sec. 4 and Fig. 9) runs SWIFT's FoF on the star particles
formed during the run with ``l = 25 pc`` and at least 50 members (18 for 8x heavier particles).

References
----------
Davis M., Efstathiou G., Frenk C. S., White S. D. M., 1985, ApJ, 292, 371 (friends-of-friends).
Ploeckinger S., Nobels F. S. J., Schaller M., Schaye J., 2023, MNRAS, 528, 2930.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree
from unyt import unyt_array

from .._threads import parallel_ranges
from ..errors import InvalidParameterError, UnitError
from ..geometry import wrap_into_box
from ..sph import register_kernels
from ..units import to_internal
from ..validation import worker_count
from . import _fof_core as _core

__all__ = ["fof", "relabel_groups", "attach_to_nearest", "gadget4_search_radius", "NO_GROUP"]

NO_GROUP = -1
"""Label of a particle in no group (or in a group below ``min_members``)."""

_MAX_KEY = 2**62

register_kernels("fof", _core.bounds, _core.cell_keys, _core.column_order, _core.sort_columns, _core.gather_sorted,
                 _core.cell_table, _core.cell_boxes, _core.link_slabs, _core.link_boundaries, _core.compact_roots,
                 _core.cell_first, _core.label_particles)


def fof(positions, linking_length=None, boxsize=None, min_members: int = 1, *, masses=None,
        mean_separation_fraction: float | None = None, workers: int | None = None) -> np.ndarray:
    """Label particles by friends-of-friends group.

    Parameters
    ----------
    positions : unyt_array, shape (N, 3), length; or float array, shape (N, 3)
        Particle positions. Plain floats are allowed when ``linking_length`` and ``boxsize`` are
        plain floats in the same unit. In a periodic box, positions outside [0, L) are wrapped.
    linking_length : unyt_quantity, length; or float
        Particles closer than this (strictly) are friends. Give either this or
        ``mean_separation_fraction``.
    boxsize : unyt_quantity or unyt_array of shape (3,), length; or float, optional
        Side of the periodic box (one value or one per axis). ``None`` (default): open boundaries.
    min_members : int
        Groups with fewer particles get the label -1. Default 1 (every particle has a group).
    masses : unyt_array, shape (N,), mass; or float array, optional
        When given, groups are numbered by decreasing total mass instead of size.
    mean_separation_fraction : float, optional
        Use ``l = b (V / N)^(1/3)`` with ``b`` this value, ``V`` the box volume and ``N`` the number
        of positions given (Gadget's and SWIFT's convention, usually b = 0.2). Needs ``boxsize``.
    workers : int, optional
        Threads to use; ``None`` or -1 (default): all of numba's threads. The labels do not
        depend on it.

    Returns
    -------
    labels : numpy.ndarray of int64, shape (N,)
        Group of each particle: 0 for the most massive (or largest) group, 1 for the next...;
        ties are broken by the lowest particle index in the group. -1 (``NO_GROUP``): the
        particle's group has fewer than ``min_members`` members.

    Raises
    ------
    UnitError
        If a quantity has the wrong dimension, or plain floats are mixed with unyt quantities.
    InvalidParameterError
        If the shapes are wrong, a value is not finite or not positive, or the grid the linking
        length needs would be too fine for the particles' extent.

    Notes
    -----
    The groups are exactly those of comparing every pair (tests check this against a brute-force
    reference and against SWIFT's and Gadget-4's FoF outputs), for any input order and thread
    count; only the numbering of groups of equal size (or mass) follows the input order.

    Examples
    --------
    >>> import unyt
    >>> x = unyt.unyt_array([[0, 0, 0], [20, 0, 0], [40, 0, 0], [100, 0, 0]], "pc")
    >>> fof(x, 25 * unyt.pc)
    array([0, 0, 0, 1])
    >>> fof(x, 25 * unyt.pc, min_members=2)
    array([ 0,  0,  0, -1])
    >>> fof(x, 25 * unyt.pc, boxsize=110 * unyt.pc)   # 100 pc and 0 pc are 10 pc apart
    array([0, 0, 0, 0])
    """
    pos, box, l = _coerce(positions, linking_length, boxsize, mean_separation_fraction)
    n = pos.shape[0]
    min_members = check_min_members(min_members)
    weights = None if masses is None else _coerce_masses(masses, n, unitful=isinstance(positions, unyt_array))
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    return _fof_labels(pos, l, box, worker_count(workers), weights, min_members)


def relabel_groups(labels, min_members: int = 1, masses=None) -> np.ndarray:
    """Renumber arbitrary group labels the way :func:`fof` numbers them.

    Parameters
    ----------
    labels : array_like of int, shape (N,)
        Any integer per particle naming its group; negative values mean "no group".
    min_members : int
        Groups with fewer particles become -1.
    masses : array_like, shape (N,), optional
        Number by decreasing total mass (else by size).

    Returns
    -------
    numpy.ndarray of int64, shape (N,)
        0 for the largest (most massive) group, ...; ties by lowest particle index; -1 for none.

    Examples
    --------
    >>> relabel_groups([7, 3, 3, -1, 7, 3], min_members=2)
    array([ 1,  0,  0, -1,  1,  0])
    """
    labels = np.asarray(labels)
    if labels.ndim != 1 or not np.issubdtype(labels.dtype, np.integer):
        raise InvalidParameterError("labels", labels.shape, "must be a 1-d array of integers")
    min_members = check_min_members(min_members)
    valid = labels >= 0
    compact = np.full(labels.shape[0], -1, dtype=np.int64)
    uniq, inverse = np.unique(labels[valid], return_inverse=True)
    compact[valid] = inverse
    weights = None
    if masses is not None:
        weights = _coerce_masses(masses, labels.shape[0], unitful=isinstance(masses, unyt_array))
    return _canonical(compact, uniq.shape[0], weights, min_members)


def attach_to_nearest(primary_positions, primary_labels, secondary_positions, search_radius,
                      boxsize=None) -> np.ndarray:
    """Give each secondary particle the label of its nearest primary particle within a radius.

    This is how Gadget-4 (and Gadget-3, Arepo) put gas and stars into the groups found by
    linking dark matter: after the primary FoF, each secondary particle joins the group of the
    nearest primary particle, if one is closer than its search radius.

    Parameters
    ----------
    primary_positions : unyt_array, shape (P, 3), length; or float array
    primary_labels : array_like of int, shape (P,)
        Group of each primary particle (from :func:`fof` with ``min_members=1``, so that every
        primary particle has one; a size cut belongs after the attachment).
    secondary_positions : unyt_array, shape (S, 3), length; or float array
    search_radius : unyt_quantity or unyt_array of shape (S,), length; or float(s)
        Only a primary particle closer than this (strictly) counts.
    boxsize : unyt_quantity, length; or float, optional
        Periodic box side; ``None`` for open boundaries.

    Returns
    -------
    numpy.ndarray of int64, shape (S,)
        The label of the nearest primary particle, or -1 when none is within the radius.

    Notes
    -----
    Gadget-4's search radius (``fof_find_nearest_dmparticle`` in ``fof/fof_nearest.cc``) starts
    at the gas particle's kernel support (``SmoothingLength``), or ``0.1 l`` for other types, and
    doubles while no primary particle is found and the radius is below ``4 l``; see
    :func:`gadget4_search_radius`.
    """
    unitful = isinstance(primary_positions, unyt_array)
    p = _coerce_positions(primary_positions, "primary_positions", unitful)
    s = _coerce_positions(secondary_positions, "secondary_positions", unitful)
    labels = np.asarray(primary_labels, dtype=np.int64)
    if labels.shape != (p.shape[0],):
        raise InvalidParameterError("primary_labels", labels.shape, f"must have shape ({p.shape[0]},)")
    radius = np.broadcast_to(_coerce_length(search_radius, "search_radius", unitful, allow_array=True),
                             (s.shape[0],))
    if np.any(~(radius > 0)):
        raise InvalidParameterError("search_radius", search_radius, "must be positive")
    box = None if boxsize is None else coerce_box(boxsize, unitful)
    if p.shape[0] == 0 or s.shape[0] == 0:
        return np.full(s.shape[0], NO_GROUP, dtype=np.int64)
    if box is not None:
        p, s = wrap_into_box(p, box), wrap_into_box(s, box)
    tree = cKDTree(p, boxsize=box)
    dist, index = tree.query(s, k=1)
    out = labels[index]
    out[~(dist < radius)] = NO_GROUP
    return out


def gadget4_search_radius(initial_radius, linking_length):
    """Largest radius Gadget-4 searches for a secondary particle's nearest primary particle.

    Gadget-4 searches within ``h0``, then ``2 h0``, ``4 h0``... while nothing is found and the
    radius is below ``4 l``; the search ends at the first radius ``h0 2^K >= 4 l``.

    Parameters
    ----------
    initial_radius : float array or unyt_array
        ``h0``: the gas kernel support (``SmoothingLength``), or ``0.1 l`` for other types.
    linking_length : float or unyt_quantity
        In the same unit as ``initial_radius``.

    Returns
    -------
    Same type as ``initial_radius``: ``h0 2^K`` with the smallest ``K >= 0`` giving ``>= 4 l``.

    Examples
    --------
    >>> float(gadget4_search_radius(0.1, 1.0))   # 0.1 -> 0.2 ... 3.2 -> 6.4
    6.4
    """
    h0 = initial_radius
    limit = 4 * linking_length
    radius = h0 * 1.0
    # doubling exactly as the code does, so the radius has the same rounding
    for _ in range(64):
        grow = radius < limit
        if not np.any(grow):
            break
        radius = np.where(grow, radius * 2.0, radius) if np.ndim(radius) else radius * 2.0
    if isinstance(h0, unyt_array) and not isinstance(radius, unyt_array):
        radius = unyt_array(radius, h0.units)
    return radius


# ------------------------------------------------------------------------------------------
# the work
# ------------------------------------------------------------------------------------------

_ROWS = 1 << 16  # particles per work item of the threaded kernels
_CELLS = 1 << 14  # cells per work item
_COLUMNS = 64  # grid columns per work item of the sort
_SLABS = 16  # slabs of the union-find: a constant, so that the work does not depend on the thread count


def _fof_labels(pos: np.ndarray, l: float, box: np.ndarray | None, nthreads: int, weights, min_members: int):
    """FoF labels of ``pos`` (float64, wrapped into the box), numbered as :func:`fof` documents."""
    n = pos.shape[0]
    periodic = box is not None
    side = l / math.sqrt(3.0) * (1.0 - _core.CELL_MARGIN)
    if periodic:
        counts = [max(1, math.ceil(b / side)) for b in box]
        origin = np.zeros(3)
        box_arr = box.astype(np.float64)
    else:
        origin, top = _bounds(pos, nthreads)
        span = top - origin
        counts = [int(s // side) + 1 for s in span]
        box_arr = np.zeros(3)
    if counts[0] * counts[1] * counts[2] > _MAX_KEY:
        raise InvalidParameterError(
            "linking_length", l, f"is too small for the particles' extent ({counts[0]:.3g} x {counts[1]:.3g} x "
            f"{counts[2]:.3g} grid cells would be needed); select a region first")
    dims = np.array(counts, dtype=np.int64)
    cell = box / dims if periodic else np.full(3, side)
    # neighbour range in cells, with a margin for the rounding of the cell index
    k = int(max(math.ceil(l / c * (1.0 + _core.CELL_MARGIN)) for c in cell))
    keys = np.empty(n, np.int64)
    parallel_ranges(_core.cell_keys, n, nthreads, _ROWS, pos, origin, cell, dims, keys)
    nyz = int(dims[1]) * int(dims[2])
    if dims[0] <= 4 * n + 1024 and nyz * n < 2**62:  # any order within a cell will do
        order, offsets = _core.column_order(keys, nyz, int(dims[0]))
        parallel_ranges(_core.sort_columns, int(dims[0]), nthreads, _COLUMNS, offsets, keys, nyz, order)
        del offsets
    else:
        order = np.argsort(keys, kind="quicksort")
    sorted_keys = np.empty(n, np.int64)
    spos = np.empty((n, 3))
    parallel_ranges(_core.gather_sorted, n, nthreads, _ROWS, order, keys, pos, sorted_keys, spos)
    del keys
    cell_keys, start = _core.cell_table(sorted_keys)
    del sorted_keys
    ncell = cell_keys.shape[0]
    centre = np.empty((ncell, 3))
    half = np.empty((ncell, 3))
    parallel_ranges(_core.cell_boxes, ncell, nthreads, _CELLS, spos, start, centre, half)
    slab_start, ix_first, ix_last = _slabs(cell_keys, start, dims, k)
    parent = np.arange(ncell, dtype=np.int64)
    link = (cell_keys, spos, start, centre, half, dims, k, box_arr, periodic, l * l,
            (l * l) * (1.0 + _core.PRUNE_MARGIN), slab_start)
    parallel_ranges(_core.link_slabs, slab_start.shape[0] - 1, nthreads, 1, *link, _core.forward_rows(k), parent)
    _core.link_boundaries(*link, ix_first, ix_last, parent)
    del link, spos, centre, half
    cell_group, ngroups = _core.compact_roots(parent)
    del parent
    return _number_groups(cell_group, ngroups, start, order, n, weights, min_members, nthreads)


def _bounds(pos, nthreads):
    """Lowest and highest coordinate per axis of ``pos`` (float64 (N, 3), N >= 1), in one threaded pass."""
    nranges = (pos.shape[0] + _ROWS - 1) // _ROWS
    lo = np.empty((nranges, 3))
    hi = np.empty((nranges, 3))
    parallel_ranges(_core.bounds, nranges, nthreads, 4, _ROWS, pos, lo, hi)
    return lo.min(axis=0), hi.max(axis=0)


def _number_groups(cell_group, ngroups, start, order, n, weights, min_members, nthreads):
    """Particle labels from each cell's group: by decreasing size (or mass), ties by lowest particle index.

    Only the groups of at least ``min_members`` are ranked (the others get -1), so the numbering
    costs O(N) passes over the cells in parallel and a sort of the kept groups alone.
    """
    ncell = cell_group.shape[0]
    first = np.empty(ncell, np.int64)
    parallel_ranges(_core.cell_first, ncell, nthreads, _CELLS, start, order, first)
    size = np.bincount(cell_group, weights=np.diff(start), minlength=ngroups).astype(np.int64)
    group_first = np.full(ngroups, n, np.int64)
    np.minimum.at(group_first, cell_group, first)
    del first
    keep = np.flatnonzero(size >= min_members)
    if weights is None:
        key = size[keep]
    else:
        # group masses summed over particles in input order (np.bincount), as the numbering always did
        compact = np.empty(n, np.int64)
        parallel_ranges(_core.label_particles, ncell, nthreads, _CELLS, start, order, cell_group, compact)
        key = np.bincount(compact, weights=weights, minlength=ngroups)[keep]
        del compact
    ranked = keep[np.lexsort((group_first[keep], -key))]
    new_id = np.full(ngroups, NO_GROUP, dtype=np.int64)
    new_id[ranked] = np.arange(ranked.shape[0], dtype=np.int64)
    labels = np.empty(n, np.int64)
    parallel_ranges(_core.label_particles, ncell, nthreads, _CELLS, start, order, new_id[cell_group], labels)
    return labels


def _slabs(cell_keys, start, dims, k):
    """Cut the cells into runs of whole ix columns holding about equal numbers of particles."""
    ncell = cell_keys.shape[0]
    nyz = int(dims[1]) * int(dims[2])
    ix = cell_keys // nyz
    nslab = _SLABS
    # slabs narrower than ~4k columns would leave most of the work to the serial boundary pass
    nslab = max(1, min(nslab, int(dims[0]) // (4 * k)))
    if nslab == 1:
        bounds = np.array([0, ncell], dtype=np.int64)
    else:
        targets = np.linspace(0, start[-1], nslab + 1)[1:-1]
        cuts = np.searchsorted(start, targets)            # cell index near each target
        cuts = np.searchsorted(ix, ix[np.minimum(cuts, ncell - 1)], side="left")  # column start
        bounds = np.unique(np.concatenate(([0], cuts, [ncell]))).astype(np.int64)
    first = ix[bounds[:-1]]
    last = ix[bounds[1:] - 1]
    return bounds, first.astype(np.int64), last.astype(np.int64)


def _canonical(compact: np.ndarray, ngroups: int, weights, min_members: int) -> np.ndarray:
    """Number groups by decreasing weight (mass or size), ties by lowest particle index."""
    if weights is None:
        return _core.canonical_by_size(compact, ngroups, min_members)
    valid = compact >= 0
    sizes = np.bincount(compact[valid], minlength=ngroups)
    if weights is None:
        key = sizes.astype(np.float64)
    else:
        key = np.bincount(compact[valid], weights=weights[valid], minlength=ngroups)
    first = _core.first_index(compact, ngroups)
    rank_order = np.lexsort((first, -key))            # group ids, best first
    keep = sizes[rank_order] >= min_members
    new_id = np.full(ngroups, NO_GROUP, dtype=np.int64)
    new_id[rank_order[keep]] = np.arange(int(keep.sum()), dtype=np.int64)
    out = np.full(compact.shape[0], NO_GROUP, dtype=np.int64)
    out[valid] = new_id[compact[valid]]
    return out


# ------------------------------------------------------------------------------------------
# checks at the boundary
# ------------------------------------------------------------------------------------------

def _coerce(positions, linking_length, boxsize, fraction):
    unitful = isinstance(positions, unyt_array)
    pos = _coerce_positions(positions, "positions", unitful)
    box = None if boxsize is None else coerce_box(boxsize, unitful)
    if (linking_length is None) == (fraction is None):
        raise InvalidParameterError("linking_length", linking_length,
                                    "give exactly one of linking_length and mean_separation_fraction")
    if fraction is not None:
        b = float(fraction)
        if not (math.isfinite(b) and b > 0):
            raise InvalidParameterError("mean_separation_fraction", fraction, "must be a positive number")
        if box is None:
            raise InvalidParameterError("mean_separation_fraction", fraction,
                                        "needs boxsize (the mean separation is (box volume / N)^(1/3))")
        if pos.shape[0] == 0:
            raise InvalidParameterError("positions", "(0, 3)", "the mean separation of no particles is undefined")
        l = b * (float(np.prod(box)) / pos.shape[0]) ** (1.0 / 3.0)
    else:
        l = float(_coerce_length(linking_length, "linking_length", unitful))
    if not (math.isfinite(l) and l > 0):
        raise InvalidParameterError("linking_length", linking_length, "must be positive and finite")
    if box is not None:
        pos = wrap_into_box(pos, box)
    return pos, box, l


def _coerce_positions(positions, name, unitful):
    if unitful:
        if not isinstance(positions, unyt_array):
            raise UnitError(name, type(positions).__name__, "must be a unyt length like the other positions")
        arr = to_internal(positions, "length", name)
    else:
        if isinstance(positions, unyt_array):
            raise UnitError(name, positions.units, "plain-float and unyt positions cannot be mixed")
        arr = positions
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InvalidParameterError(name, arr.shape, "must have shape (N, 3)")
    # min and max are NaN when any value is, and infinite when any value is: two flat reductions
    # instead of an isfinite mask of the whole array
    if arr.size and not (np.isfinite(arr.min()) and np.isfinite(arr.max())):
        bad = int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])
        raise InvalidParameterError(name, f"row {bad}", "holds a NaN or infinite coordinate")
    return arr


def _coerce_length(value, name, unitful, allow_array=False):
    if unitful:
        if not isinstance(value, unyt_array):
            raise UnitError(name, value, "needs a unit of length (the positions have units), e.g. 25*unyt.pc")
        out = to_internal(value, "length", name)
    else:
        if isinstance(value, unyt_array):
            raise UnitError(name, value, "has units but the positions are plain floats; give both with units")
        out = np.asarray(value, dtype=np.float64)
        out = float(out) if out.ndim == 0 else out
    if not allow_array and np.ndim(out) != 0:
        raise InvalidParameterError(name, value, "must be a single value")
    return out


def coerce_box(boxsize, unitful):
    box = np.asarray(_coerce_length(boxsize, "boxsize", unitful, allow_array=True), dtype=np.float64)
    box = np.broadcast_to(box, (3,)).copy() if box.ndim == 0 or box.shape == (1,) else box
    if box.shape != (3,):
        raise InvalidParameterError("boxsize", boxsize, "must be one value or one per axis")
    if not np.all(np.isfinite(box) & (box > 0)):
        raise InvalidParameterError("boxsize", boxsize, "must be positive and finite")
    return box


def _coerce_masses(masses, n, unitful):
    if unitful and isinstance(masses, unyt_array):
        arr = to_internal(masses, "mass", "masses")
    elif isinstance(masses, unyt_array):
        raise UnitError("masses", masses.units, "has units but the positions are plain floats")
    else:
        arr = masses
    arr = np.asarray(arr, dtype=np.float64)
    if arr.shape != (n,):
        raise InvalidParameterError("masses", arr.shape, f"must have shape ({n},), one per position")
    if not np.all(np.isfinite(arr)):
        raise InvalidParameterError("masses", "NaN/inf", "must be finite")
    return arr


def check_min_members(min_members):
    if isinstance(min_members, bool) or int(min_members) != min_members or min_members < 1:
        raise InvalidParameterError("min_members", min_members, "must be a whole number >= 1")
    return int(min_members)
