"""The clump catalogue of a chunked audit in batches of whole clumps: no process holds every member star.

The FoF across chunks (:func:`snapcheck.scale.fof.merge_fof`) gives the groups and their member
counts before any member is read. :func:`member_batches` cuts the groups, in order of the first
chunk that holds each, into batches of at most a fixed number of member stars (a larger group is
a batch of its own); each batch's members are read and catalogued by the in-memory stage
(:func:`snapcheck.stages.find_star_clumps`) on their own, and :func:`combine_batches` numbers the
clumps of all batches as the in-memory FoF numbers them: by decreasing mass, ties by the first
member in the snapshot's order. A clump's row depends on its members only, so the table equals
the one of all members at once, and the memory of the stage is that of one batch, whatever the
number of clumps (Ploeckinger et al. 2023, sec. 4: FoF of the stars formed in the run).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from .gathered import GATHER_BYTES_PER_STAR

__all__ = ["batch_rows", "member_batches", "first_members", "combine_batches"]


def batch_rows(plan) -> int:
    """Member stars per batch: :data:`~snapcheck.scale.gathered.GATHER_BYTES_PER_STAR` each within the plan's chunk budget."""
    return max(1, int(plan.chunk_budget // GATHER_BYTES_PER_STAR))


def member_batches(groups, cap_rows: int) -> list:
    """The global labels of the groups of each batch (sorted arrays), at most ``cap_rows`` members a batch.

    ``groups``: :class:`~snapcheck.scale.fof.FoFGroups` (``count`` per group, ``label_of`` per
    chunk). Groups are taken in order of the first chunk holding one of their members, so that a
    batch reads few chunks.
    """
    n = int(groups.count.size)
    if n == 0:
        return []
    home = np.full(n, np.iinfo(np.int64).max, np.int64)
    for c, labels in enumerate(groups.label_of):
        held = labels[labels >= 0]
        if held.size:
            np.minimum.at(home, held, c)
    order = np.lexsort((np.arange(n), home))
    counts = np.asarray(groups.count, np.int64)[order]
    batches, start, total = [], 0, 0
    for i, k in enumerate(counts):
        if total and total + int(k) > cap_rows:
            batches.append(np.sort(order[start:i]))
            start, total = i, 0
        total += int(k)
    batches.append(np.sort(order[start:]))
    return batches


def first_members(labels, file_rows, n_clumps: int) -> np.ndarray:
    """(file, row) of the first member (in ``file_rows``' order, the snapshot's) of each of ``n_clumps`` clumps."""
    labels = np.asarray(labels, np.int64)
    inside = np.flatnonzero(labels >= 0)
    first = np.full(n_clumps, labels.size, np.int64)
    np.minimum.at(first, labels[inside], inside)
    return np.asarray(file_rows, np.int64).reshape(-1, 2)[first]


def combine_batches(tables, firsts) -> tuple:
    """(table, id maps): the batches' clump tables as one, numbered as the in-memory FoF numbers its groups.

    ``tables[b]``: batch b's catalogue (rows by its own ``id`` 0..k-1); ``firsts[b]``: the (file,
    row) of each of its clumps' first member (:func:`first_members`). Clumps are ranked by
    decreasing ``mass_Msun``, ties by the first member's place in the snapshot. ``maps[b][k]``:
    the combined ``id`` of batch b's clump k.

    >>> import numpy as np, pandas as pd
    >>> a = pd.DataFrame({"id": [0, 1], "mass_Msun": [4e7, 1e7]})   # batch 0: two clumps
    >>> b = pd.DataFrame({"id": [0], "mass_Msun": [2e7]})           # batch 1: one
    >>> firsts = [first_members([0, 0, 1, -1], [[0, 5], [0, 9], [1, 2], [1, 3]], 2), np.array([[0, 7]])]
    >>> table, maps = combine_batches([a, b], firsts)
    >>> table["mass_Msun"].tolist(), [m.tolist() for m in maps]
    ([40000000.0, 20000000.0, 10000000.0], [[0, 2], [1]])
    """
    if not tables:
        return None, []
    table = pd.concat(tables, ignore_index=True)
    table.attrs = dict(tables[0].attrs)  # linking length, centre, selection: the same for every batch
    rows = np.concatenate([np.asarray(f, np.int64).reshape(-1, 2) for f in firsts])
    rank = np.lexsort((rows[:, 1], rows[:, 0], -table["mass_Msun"].to_numpy(np.float64)))
    new_id = np.empty(len(table), np.int64)
    new_id[rank] = np.arange(len(table))
    table = table.iloc[rank].reset_index(drop=True)
    table["id"] = np.arange(len(table), dtype=np.int64)
    maps, start = [], 0
    for t in tables:
        maps.append(new_id[start:start + len(t)])
        start += len(t)
    return table, maps
