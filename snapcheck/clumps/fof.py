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
import threading

import numpy as np
from scipy.spatial import cKDTree
from unyt import Unit, unyt_array

from .._threads import parallel_ranges
from ..errors import InvalidParameterError, UnitError
from ..geometry import wrap_into_box
from ..units import INTERNAL, to_internal
from ..validation import worker_count
from . import _fof_core as _core

__all__ = ["fof", "relabel_groups", "attach_to_nearest", "gadget4_search_radius", "NO_GROUP"]

NO_GROUP = -1
"""Label of a particle in no group (or in a group below ``min_members``)."""

_MAX_KEY = 2**62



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
    nthreads = worker_count(workers)
    loader = _start_loading(nthreads)
    try:
        pos, box, l = _coerce(positions, linking_length, boxsize, mean_separation_fraction)
        n = pos.shape[0]
        min_members = check_min_members(min_members)
        weights = None if masses is None else _coerce_masses(masses, n, unitful=isinstance(positions, unyt_array))
        if n == 0:
            return np.zeros(0, dtype=np.int64)
        return _fof_labels(pos, l, box, nthreads, weights, min_members, loader)
    finally:
        if loader is not None:
            loader.join()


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
_SLABS = 16  # slabs of the union-find: a constant, so that the work does not depend on the thread count


def _fof_labels(pos: np.ndarray, l: float, box: np.ndarray | None, nthreads: int, weights, min_members: int,
                loader: _Loader | None = None):
    """FoF labels of ``pos`` (float64, wrapped into the box), numbered as :func:`fof` documents.

    With a ``loader`` (see :func:`_start_loading`) the particles are sorted with numpy while it
    runs, and the numba kernels wait for it.
    """
    n = pos.shape[0]
    periodic = box is not None
    origin, cell, dims, k = _grid(pos, l, box)
    if loader is None:
        order, spos, cell_keys, start = _sort_cells(pos, origin, cell, dims, nthreads)
    else:
        order, spos, cell_keys, start = _sort_cells_numpy(pos, origin, cell, dims)
        loader.linking.wait()
    ncell = cell_keys.shape[0]
    centre = np.empty((ncell, 3))
    half = np.empty((ncell, 3))
    slab_start, ix_last = _slabs(cell_keys, start, dims, k)
    parent = np.arange(ncell, dtype=np.int64)
    box_arr = box.astype(np.float64) if periodic else np.zeros(3)
    link = (cell_keys, spos, start, centre, half, dims, k, box_arr, periodic, l * l,
            (l * l) * (1.0 + _core.PRUNE_MARGIN), slab_start)
    parallel_ranges(_core.link_slabs, slab_start.shape[0] - 1, nthreads, 1, *link, parent)
    cell_group, ngroups, size, group_first = _core.link_boundaries(*link, ix_last, parent, order)
    del link, spos, centre, half, parent
    return _number_groups(cell_group, ngroups, size, group_first, start, order, n, weights, min_members, nthreads)


def _grid(pos, l, box):
    """The cell grid: origin (3,), cell size (3,), cells per axis (int64 (3,)) and the neighbour range in cells.

    The cells are at most ``l / sqrt(3)`` wide (any two particles of a cell are friends); in a
    periodic box they tile it, else they cover the particles' bounding box.
    """
    side = l / math.sqrt(3.0) * (1.0 - _core.CELL_MARGIN)
    if box is not None:
        counts = [max(1, math.ceil(b / side)) for b in box]
        origin = np.zeros(3)
    else:
        origin = np.array([pos[:, d].min() for d in range(3)])
        top = np.array([pos[:, d].max() for d in range(3)])
        counts = [int(s // side) + 1 for s in top - origin]
    if counts[0] * counts[1] * counts[2] > _MAX_KEY:
        raise InvalidParameterError(
            "linking_length", l, f"is too small for the particles' extent ({counts[0]:.3g} x {counts[1]:.3g} x "
            f"{counts[2]:.3g} grid cells would be needed); select a region first")
    dims = np.array(counts, dtype=np.int64)
    cell = box / dims if box is not None else np.full(3, side)
    # neighbour range in cells, with a margin for the rounding of the cell index
    k = int(max(math.ceil(l / c * (1.0 + _core.CELL_MARGIN)) for c in cell))
    return origin, cell, dims, k


def _index_bits(n, dims):
    """Bits for the particle index below the cell key in one int64 (see :func:`_core.cell_keys`), or 0 if they don't fit."""
    shift = max(1, (n - 1).bit_length())
    top = int(dims[0]) * int(dims[1]) * int(dims[2]) - 1
    return shift if top.bit_length() + shift <= 63 else 0


def _sort_cells(pos, origin, cell, dims, nthreads):
    """Particles sorted by cell, and the occupied cells.

    Returns
    -------
    order : int64 (N,)
        Input index of each particle in sorted order (within a cell: increasing).
    sorted_pos : float64 (N, 3)
        ``pos[order]``.
    cell_keys : int64 (C,)
        The occupied cells' keys, increasing.
    start : int64 (C + 1,)
        Particles of cell c are ``start[c]:start[c + 1]`` in sorted order.
    """
    n = pos.shape[0]
    shift = _index_bits(n, dims)
    if not shift:
        return _sort_cells_numpy(pos, origin, cell, dims)
    packed = np.empty(n, np.int64)
    parallel_ranges(_core.cell_keys, n, nthreads, _ROWS, pos, origin, cell, dims, shift, packed)
    packed.sort()  # numpy's vectorised sort: keys and index in one int64, no argsort
    order = np.empty(n, np.int64)
    keys = np.empty(n, np.int64)
    spos = np.empty((n, 3))
    parallel_ranges(_core.gather_cells, n, nthreads, _ROWS, packed, shift, pos, order, keys, spos)
    del packed
    return (order, spos) + _cell_table(keys)


def _sort_cells_numpy(pos, origin, cell, dims):
    """:func:`_sort_cells` with numpy alone (for the first call, while numba starts).

    The same keys (the same float64 operations as :func:`_core.cell_keys`) and order.
    """
    n = pos.shape[0]
    index = pos - origin
    index *= 1.0 / cell
    index = index.astype(np.int64)  # truncation; negative offsets become 0 below
    np.clip(index, 0, dims - 1, out=index)
    keys = index[:, 0] * dims[1]
    keys += index[:, 1]
    keys *= dims[2]
    keys += index[:, 2]
    del index
    shift = _index_bits(n, dims)
    if shift:
        keys <<= shift
        keys |= np.arange(n)
        keys.sort()
        order = keys & ((1 << shift) - 1)
        keys >>= shift
    else:
        order = np.argsort(keys, kind="stable")
        keys = keys[order]
    return (order, np.take(pos, order, axis=0)) + _cell_table(keys)


def _cell_table(sorted_keys):
    """Distinct keys (C,) of sorted particle keys, and where each cell's particles start (C + 1,)."""
    n = sorted_keys.shape[0]
    new_cell = np.empty(n, dtype=bool)
    new_cell[0] = True
    np.not_equal(sorted_keys[1:], sorted_keys[:-1], out=new_cell[1:])
    first = np.flatnonzero(new_cell)
    return sorted_keys[first], np.append(first, n).astype(np.int64)


def _start_loading(nthreads):
    """On the first call in a process, a started thread that loads the kernels (:func:`_load_kernels`); else None.

    Numba's start in a process and the loading of the cached kernels take 0.3-0.5 s, mostly
    Python holding the GIL; the calling thread meanwhile checks the input and sorts the particles
    with numpy, whose loops release the GIL. Not with one worker thread.
    """
    if nthreads <= 1 or _kernels_loaded():
        return None
    loader = _Loader()
    loader.start()
    return loader


class _Loader(threading.Thread):
    """Runs :func:`_load_kernels`; its ``linking`` event is set once the kernels after the sort are loaded."""

    def __init__(self):
        super().__init__(daemon=True)
        self.linking = threading.Event()

    def run(self):
        try:
            _load_kernels(self.linking)
        finally:
            self.linking.set()  # also on an error: the calling thread then meets it itself


def _kernels_loaded() -> bool:
    """True once this process has loaded (or compiled) the FoF kernels."""
    return bool(_core.link_boundaries.overloads)


def _load_kernels(linking: threading.Event | None = None):
    """Call every kernel of the FoF path once on no particles: numba starts and loads them from its cache.

    The arguments have the types of the real calls, so that these are the compiled versions the
    real calls use (a test checks that each kernel ends up with one signature). The kernels of
    the union-find and the labels come first and ``linking`` is set after them; the sort's
    kernels (used from the second call on) load while the first call links.
    """
    none_i = np.empty(0, dtype=np.int64)
    none_x = np.empty((0, 3))
    one = np.ones(3)
    dims = np.ones(3, dtype=np.int64)
    zero = np.zeros(1, dtype=np.int64)
    link = (none_i, none_x, zero, none_x, none_x, dims, 1, one, False, 1.0, 1.0, zero)
    _core.link_slabs(0, 0, *link, none_i)
    _core.link_boundaries(*link, none_i, none_i, none_i)
    _core.label_particles(0, 0, zero, none_i, none_i, none_i)
    if linking is not None:
        linking.set()
    _core.cell_keys(0, 0, none_x, one, one, dims, 1, none_i)
    _core.gather_cells(0, 0, none_i, 1, none_x, none_i, none_i, none_x)


def _number_groups(cell_group, ngroups, size, group_first, start, order, n, weights, min_members, nthreads):
    """Particle labels from each cell's group: by decreasing size (or mass), ties by lowest particle index.

    Only the groups of at least ``min_members`` are ranked (the others get -1), so the numbering
    costs O(N) passes over the cells in parallel and a sort of the kept groups alone.
    """
    ncell = cell_group.shape[0]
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
    """Cut the cells into runs of whole ix columns holding about equal numbers of particles.

    Returns the runs' cell index bounds (int64 (S + 1,)) and each run's last ix column (int64 (S,)).
    """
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
    return bounds, ix[bounds[1:] - 1].astype(np.int64)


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
        # already in the internal unit (the usual case): read in place, as plain floats are; the
        # positions are never written to, and a copy of 1e6 rows costs more than the search
        same = positions.units == Unit(INTERNAL.unit("length"))
        arr = positions.d if same else to_internal(positions, "length", name)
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
