"""Friends-of-friends across chunks: local FoF with a ghost layer, then a union-find by particle ID.

Each chunk runs :func:`snapcheck.clumps.fof` (``min_members=1``) on its own particles plus every
particle within one linking length l of them (:mod:`snapcheck.scale.ghosts`). Every friendship
with an owned end is then inside the chunk, so the chunk's local groups are unions of pieces of
true groups and never join particles that are not connected. A ghost of chunk A is owned by a chunk
B; A reports (ID, its local group) for its ghosts, B reports (ID, its local group) for its owned
particles in the cells other chunks read as ghosts. Labels that share an ID, across chunk faces and
across the periodic boundary alike, are merged with a union-find over (chunk, local group) labels,
as distributed halo finders do. Each chunk's per-group partial sums (members, mass, mass-weighted
offset from an anchor particle) over its owned members then add up to the merged groups'.

The merged partition equals the in-memory FoF partition of all the particles (tests check it).
Lengths in pc, masses in Msun.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..clumps import fof
from ..geometry import offsets, wrap_into_box
from .cells import ghost_cells
from .ghosts import read_chunk
from .plan import Chunk, ChunkPlan

__all__ = ["ChunkFoF", "FoFGroups", "boundary_cells", "fof_chunk", "merge_fof"]


@dataclass
class ChunkFoF:
    """One chunk's local FoF: boundary reports and per-local-group partials over owned members.

    Attributes
    ----------
    chunk : int
    n_groups : int
        Local groups with at least one owned member (labels 0..n_groups-1).
    link_ids, link_labels : numpy.ndarray
        (ID, local label) of the ghosts and of the owned particles in boundary cells.
    count, mass : numpy.ndarray, shape (n_groups,)
    anchor : numpy.ndarray, shape (n_groups, 3)
        Position of one owned member [pc].
    moment : numpy.ndarray, shape (n_groups, 3)
        Sum of m (x - anchor) over owned members, minimum image [Msun pc].
    min_id : numpy.ndarray, shape (n_groups,)
        Smallest owned member ID.
    owned_ids, owned_labels : numpy.ndarray or None
        Every owned particle's ID and local label (only with ``members=True``).
    n_read : int
    groups : numpy.ndarray or None
        The local labels ``count`` ... ``min_id`` describe (None: every one, 0..n_groups-1). With
        ``fof_chunk(..., min_members=k)`` a group with fewer than k owned members and no particle
        in the boundary reports is left out: it is the whole of its global group, too small to
        count, and a field of single stars would otherwise cost ~72 bytes a star on the driver.
    side : dict or None
        What ``fof_chunk(..., owned_hook=f)`` returned for the owned rows (arrays), else None.
    candidate_bits, candidate_labels : numpy.ndarray or None
        With ``fof_chunk(..., candidates=cap)``: which owned rows (of every owned row, selected or
        not, in read order; ``numpy.packbits``) are members of the local groups ``groups`` keeps,
        and their local labels (uint16 where they fit, else int64); None where they are more than
        ``cap`` bytes, or the chunk has no selected owned particle (no group).
    """

    chunk: int
    n_groups: int
    link_ids: np.ndarray
    link_labels: np.ndarray
    count: np.ndarray
    mass: np.ndarray
    anchor: np.ndarray
    moment: np.ndarray
    min_id: np.ndarray
    owned_ids: np.ndarray | None
    owned_labels: np.ndarray | None
    n_read: int
    groups: np.ndarray | None = None
    side: dict | None = None
    candidate_bits: np.ndarray | None = None
    candidate_labels: np.ndarray | None = None


def boundary_cells(plan: ChunkPlan, ptype: str | None = None) -> list:
    """For each chunk, its owned cells that some other chunk reads as FoF ghosts."""
    ptype = ptype or plan.fof_type
    ncells = plan.table.ncells
    read_by = np.zeros(ncells, np.int64)
    owner = np.full(ncells, -1, np.int64)
    for ch in plan.chunks:
        owner[ch.cells] = ch.index
    is_ghost = np.zeros(ncells, bool)
    for ch in plan.chunks:
        g = ghost_cells(plan.table, ch.cells, ptype, plan.linking_length, plan.box, indexed=True)
        is_ghost[g] = True
        read_by[g] += 1
    return [np.asarray(ch.cells)[is_ghost[ch.cells]] for ch in plan.chunks]


def fof_chunk(plan: ChunkPlan, chunk: Chunk, boundary: np.ndarray, *, ptype: str | None = None,
              members: bool = False, workers: int | None = None, select=None, select_keys=(),
              min_members: int = 1, owned_hook=None, candidates: int | None = None) -> ChunkFoF:
    """Local FoF of one chunk with a ghost layer of one linking length.

    Parameters
    ----------
    boundary : numpy.ndarray of int
        The chunk's entry of :func:`boundary_cells`.
    members : bool
        Also return every owned particle's (ID, local label) (tests, small snapshots).
    select : callable, optional
        ``select(columns) -> bool mask`` over the rows read (owned and ghosts alike), e.g. the stars
        formed during the run from ``select_keys=("birth_scale_factors",)``; unselected rows take
        no part (the same selection applied to the whole snapshot gives the same groups).
    min_members : int
        The merged groups' smallest size: local groups below it that no other chunk links to are
        left out of the partials (``ChunkFoF.groups``); their labels stay the same.
    owned_hook : callable, optional
        ``owned_hook(columns, selected) -> dict``: called on the owned rows' columns as read (every
        owned row; ``selected`` the ``select`` mask over them, or None), its result kept as
        ``ChunkFoF.side``: other reductions of the same rows (the star side's counts and
        subsample, :func:`snapcheck.scale.stars.side_partials`) without reading them again.
    candidates : int, optional
        Keep which owned rows belong to the groups kept (``ChunkFoF.candidate_bits`` and
        ``candidate_labels``) when they take at most this many bytes: the members pass then reads
        only its members' rows and runs no FoF again.
    """
    ptype = ptype or plan.fof_type
    l = plan.linking_length
    box = plan.box
    keys = ["coordinates", "masses", "particle_ids"] + [k for k in select_keys if k not in
                                                         ("coordinates", "masses", "particle_ids")]
    data = read_chunk(plan, chunk, ptype, keys, l)
    n_own = n_rows = data.n_owned
    c = data.columns
    own_cell = data.owned_cells
    mask = None
    if select is not None:
        mask = np.asarray(select(c), dtype=bool)
    side = None if owned_hook is None else owned_hook({k: v[:n_own] for k, v in c.items()},
                                                      None if mask is None else mask[:n_own])
    if mask is not None:
        c = {k: v[mask] for k, v in c.items()}
        own_cell = own_cell[mask[:n_own]]
        n_own = int(mask[:n_own].sum())
        data.columns, data.n_owned = c, n_own
    x, m, ids = c["coordinates"], c["masses"], c["particle_ids"]
    if data.n_read == 0 or n_own == 0:
        z = np.zeros(0, np.int64)
        # no group, so no member: no record of candidates (a members pass never visits the chunk)
        return ChunkFoF(chunk.index, 0, z, z, z, np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), z,
                        z if members else None, z if members else None, data.n_read, side=side)
    xf, fbox = x, box
    if box is not None:
        # unwrap around the chunk: FoF's grid then spans the chunk and its layer, not the whole box
        ref = x[0]
        xu = ref + offsets(x, ref, box)
        if np.all(np.ptp(xu, axis=0) < box - 2.0 * l):
            xf, fbox = xu, None
    if workers is None and data.n_read < 100_000:
        workers = 1  # thread launches cost more than they save on small sets
    labels = fof(xf, float(l), boxsize=fbox, min_members=1, workers=workers)
    # renumber so that groups with owned members come first, by their first owned member
    own_labels = labels[:n_own]
    uniq, first = np.unique(own_labels, return_index=True)
    order = np.argsort(first, kind="stable")
    new = np.full(int(labels.max()) + 1, -1, np.int64)
    new[uniq[order]] = np.arange(uniq.size)
    n_groups = int(uniq.size)
    # ghost-only groups get labels after those: they still link their particles
    rest = np.flatnonzero(new < 0)
    new[rest] = n_groups + np.arange(rest.size)
    labels = new[labels]
    own_labels = labels[:n_own]
    count = np.bincount(own_labels, minlength=n_groups)
    mass = np.bincount(own_labels, weights=m[:n_own], minlength=n_groups)
    firsts = np.sort(first)
    anchor = x[firsts].copy()
    d = offsets(x[:n_own], anchor[own_labels], box)
    moment = np.stack([np.bincount(own_labels, weights=m[:n_own] * d[:, k], minlength=n_groups) for k in range(3)],
                      axis=1)
    min_id = np.full(n_groups, np.iinfo(np.int64).max, np.int64)
    np.minimum.at(min_id, own_labels, ids[:n_own].astype(np.int64))
    # boundary reports: ghosts, and owned particles in cells other chunks read
    in_boundary = np.zeros(plan.table.ncells, bool)
    in_boundary[plan.table.local(boundary)] = True  # the plan's ids (a chunk's spec has its own)
    link_own = np.flatnonzero(in_boundary[own_cell])
    link = np.concatenate([link_own, np.arange(n_own, data.n_read)])
    link_labels = labels[link]
    groups = None
    keep = None
    if min_members > 1:
        linked = np.zeros(n_groups, bool)
        linked[link_labels[link_labels < n_groups]] = True
        keep = linked | (count >= min_members)
        if not keep.all():
            groups = np.flatnonzero(keep)
            count, mass, anchor, moment, min_id = count[groups], mass[groups], anchor[groups], moment[groups], \
                min_id[groups]
    bits = cand_labels = None
    if candidates is not None:
        bits, cand_labels = _candidates(own_labels, None if groups is None else keep, mask, n_rows, n_groups, candidates)
    return ChunkFoF(chunk=chunk.index, n_groups=n_groups, link_ids=ids[link].astype(np.int64), link_labels=link_labels,
                    count=count, mass=mass, anchor=anchor, moment=moment, min_id=min_id,
                    owned_ids=ids[:n_own].astype(np.int64) if members else None,
                    owned_labels=own_labels.copy() if members else None, n_read=data.n_read, groups=groups,
                    side=side, candidate_bits=bits, candidate_labels=cand_labels)


def _candidates(own_labels, kept, mask, n_rows: int, n_groups: int, cap: int) -> tuple:
    """(packed bits over the ``n_rows`` owned rows, local labels) of the owned members of the ``kept`` groups, or (None, None) above ``cap`` bytes.

    ``own_labels``: the local label of each selected owned row (``mask[:n_rows]`` the selection, None:
    every row); ``kept``: bool per local group (None: every group).
    """
    member = np.ones(own_labels.size, bool) if kept is None else kept[own_labels]
    dtype = np.uint16 if n_groups <= np.iinfo(np.uint16).max else np.int64
    n = int(np.count_nonzero(member))
    if (n_rows + 7) // 8 + n * np.dtype(dtype).itemsize > cap:
        return None, None
    rows = np.zeros(n_rows, bool)
    sel = np.arange(n_rows) if mask is None else np.flatnonzero(mask[:n_rows])
    rows[sel[member]] = True
    return np.packbits(rows), own_labels[member].astype(dtype)


def _components(n: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Root label of each of ``n`` labels after merging the pairs (a[k], b[k]) (union-find result).

    The connected components of the label graph (scipy.sparse.csgraph), the same partition a
    union-find over the pairs gives, in O(n + pairs).
    """
    if n == 0:
        return np.zeros(0, np.int64)
    g = coo_matrix((np.ones(a.size, np.int8), (a, b)), shape=(n, n))
    _, comp = connected_components(g, directed=False)
    return comp.astype(np.int64)


@dataclass
class FoFGroups:
    """Merged FoF groups over all chunks.

    Attributes
    ----------
    count, mass : numpy.ndarray, per group, by decreasing mass (ties: smaller min_id first)
    centre : numpy.ndarray, shape (G, 3), pc (mass-weighted, minimum image, wrapped into the box)
    min_id : numpy.ndarray
    label_of : list of numpy.ndarray
        For each chunk, the final group of each local label (-1: below ``min_members``).
    """

    count: np.ndarray
    mass: np.ndarray
    centre: np.ndarray
    min_id: np.ndarray
    label_of: list

    def __len__(self):
        return int(self.count.size)

    def membership(self, results) -> tuple:
        """(particle IDs, group label) of every owned particle (needs ``members=True`` results)."""
        ids = np.concatenate([r.owned_ids for r in results])
        lab = np.concatenate([self.label_of[r.chunk][r.owned_labels] if r.owned_labels.size else
                              np.zeros(0, np.int64) for r in results])
        return ids, lab


def merge_fof(results, *, min_members: int = 1, boxsize=None) -> FoFGroups:
    """Merge the chunks' local groups (a list of :class:`ChunkFoF`, any order) into global groups.

    Only the boundary reports and the per-group partials are used, never per-particle arrays of
    the whole snapshot.
    """
    results = sorted(results, key=lambda r: r.chunk)
    nchunks = (max((r.chunk for r in results), default=-1) + 1)
    n_local = np.zeros(nchunks, np.int64)
    for r in results:
        n_local[r.chunk] = max(r.n_groups, int(r.link_labels.max(initial=-1)) + 1)
    offset = np.concatenate([[0], np.cumsum(n_local)])
    ids = np.concatenate([r.link_ids for r in results]) if results else np.zeros(0, np.int64)
    glab = np.concatenate([r.link_labels + offset[r.chunk] for r in results]) if results else np.zeros(0, np.int64)
    order = np.argsort(ids, kind="stable")
    ids, glab = ids[order], glab[order]
    same = np.flatnonzero(ids[1:] == ids[:-1])
    root = _components(int(offset[-1]), glab[same], glab[same + 1])
    # partials of every local group with owned members, by root
    box = None if boxsize is None else np.asarray(boxsize, dtype=np.float64)
    have = [r for r in results if r.n_groups]
    if not have:
        return FoFGroups(np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 3)), np.zeros(0, np.int64),
                         [np.full(n, -1, np.int64) for n in n_local])
    roots = np.concatenate([root[offset[r.chunk] + (np.arange(r.n_groups) if r.groups is None else r.groups)]
                            for r in have])
    count, mass, anchor, moment, min_id = (np.concatenate([getattr(r, f) for r in have])
                                           for f in ("count", "mass", "anchor", "moment", "min_id"))
    u, inv = np.unique(roots, return_inverse=True)
    G = u.size
    g_count = np.bincount(inv, weights=count, minlength=G).astype(np.int64)
    g_mass = np.bincount(inv, weights=mass, minlength=G)
    g_min = np.full(G, np.iinfo(np.int64).max, np.int64)
    np.minimum.at(g_min, inv, min_id)
    # reference anchor per merged group: the anchor of its piece with the smallest min_id
    ref_piece = np.full(G, -1, np.int64)
    piece_order = np.lexsort((min_id, inv))
    firsts = piece_order[np.concatenate([[True], inv[piece_order][1:] != inv[piece_order][:-1]])]
    ref_piece[inv[firsts]] = firsts
    ref = anchor[ref_piece]
    shift = offsets(anchor, ref[inv], box)
    mom = moment + mass[:, None] * shift
    g_mom = np.stack([np.bincount(inv, weights=mom[:, k], minlength=G) for k in range(3)], axis=1)
    centre = ref + g_mom / np.where(g_mass > 0, g_mass, 1.0)[:, None]
    if box is not None:
        centre = wrap_into_box(centre, box)
    keep = g_count >= min_members
    rank = np.lexsort((g_min, -g_mass))
    rank = rank[keep[rank]]
    final = np.full(G, -1, np.int64)
    final[rank] = np.arange(rank.size)
    group_of_root = np.full(int(offset[-1]) if offset[-1] else 1, -1, np.int64)
    group_of_root[u] = final
    label_of = [group_of_root[root[offset[c]:offset[c + 1]]] for c in range(nchunks)]
    return FoFGroups(count=g_count[rank], mass=g_mass[rank], centre=centre[rank], min_id=g_min[rank],
                     label_of=label_of)
