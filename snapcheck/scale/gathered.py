"""The star stage of a chunked audit when the stars are few: one gathered set, the in-memory stage.

A galaxy or zoom snapshot has ~10 times fewer stars than gas particles, and most of the
stage's work per star is small, so when the stars of the plan's cells fit a fixed share of one
chunk's budget (:func:`can_gather`), they are read once, in the snapshot's own order, and the
in-memory clump stage (:func:`snapcheck.stages.find_star_clumps`) and star map
(:func:`snapcheck.stages.figure_data.star_map`) run on them: the same numbers as the in-memory
audit by construction, without the FoF across chunks, the merge and the dozens of shrinking-sphere
passes of :mod:`snapcheck.scale.stars`. The row cap is fixed, so memory stays flat as the
snapshot grows; above it (or for too small a budget) the chunked star side runs instead.

It needs only the plan's cell table; on Dask the driver runs it while the workers solve the gas
chunks (:func:`snapcheck.scale.runner.chunked_gas_partials`' ``while_waiting``).

>>> import os, tempfile
>>> import numpy as np, unyt
>>> import snapcheck
>>> from snapcheck.io.write import write_swift
>>> from snapcheck.scale import plan_chunks
>>> rng = np.random.default_rng(1)
>>> path = os.path.join(tempfile.mkdtemp(), "snap_0000.hdf5")
>>> gas = {"coordinates": unyt.unyt_array(rng.uniform(0, 10, (2000, 3)), "kpc"),
...        "masses": unyt.unyt_array(np.full(2000, 1e5), "Msun"),
...        "smoothing_lengths": unyt.unyt_array(np.full(2000, 0.9), "kpc"), "particle_ids": np.arange(2000) + 1}
>>> stars = {"coordinates": unyt.unyt_array(rng.uniform(0, 10, (300, 3)), "kpc"),
...          "masses": unyt.unyt_array(np.full(300, 1e5), "Msun"), "particle_ids": np.arange(300) + 5000}
>>> _ = write_swift(path, boxsize=10 * unyt.kpc, gas=gas, stars=stars, cells=4, nfiles=2)
>>> plan = plan_chunks(path, "1GB", grid=2, linking_length=25.0, bytes_per_particle=300.0)
>>> can_gather(plan), gathered_rows(plan)
(True, 300)
>>> snap = snapcheck.open(path)
>>> got = gather_stars(snap, plan)   # every star once, in the files' order (the writer sorts by cell)
>>> bool(np.all(np.asarray(got.particle_ids) == np.asarray(snap.stars.particle_ids)))
True
"""

from __future__ import annotations

import numpy as np

from ..clumps import select_formed_stars
from ..errors import InvalidParameterError
from ..io.rows import check_files
from ..stages.clumps import MIN_STARS_FOR_CENTRE, find_star_clumps, has_birth_times
from ..stages.figure_data import empty_star_map, star_map
from ..units import to_internal
from .stars import DRIVER_ROWS

__all__ = ["GATHER_BYTES_PER_STAR", "can_gather", "gather_stars", "gathered_cells", "gathered_rows",
           "gathered_star_stage", "hold_star_positions", "needs_gas_centre"]

GATHER_BYTES_PER_STAR = 600.0
"""Upper bound [bytes per star] of the in-memory clump stage and star map's peak memory: 2.5x the
228-237 B measured (``measure_peak``) on the 1e6 and 3e6 benchmark snapshots of
``benchmarks/bench_scale.py`` (1e5 and 3e5 stars, 110 and 330 clumps)."""

def gathered_cells(plan, region=None) -> np.ndarray:
    """The cells holding stars (whose stars' bounding boxes overlap ``region``, for one): what :func:`gather_stars` reads.

    Needs only the plan's cell table, not its chunks (the chunks cover every cell).
    """
    tc = plan.table.types.get("stars")
    if tc is None:
        return np.zeros(0, np.int64)
    has = tc.counts > 0
    if region is not None:
        has[has] = region.overlaps(tc.lo[has], tc.hi[has], plan.box)
    return np.flatnonzero(has)


def gathered_rows(plan, region=None) -> int:
    """Star rows in :func:`gathered_cells` (what :func:`gather_stars` reads)."""
    tc = plan.table.types.get("stars")
    return 0 if tc is None else int(tc.counts[gathered_cells(plan, region)].sum())


def can_gather(plan, region=None) -> bool:
    """Whether the plan's stars are gathered (:func:`gathered_rows` within the caps).

    Fewer than :data:`~snapcheck.scale.stars.DRIVER_ROWS` rows, and
    :data:`GATHER_BYTES_PER_STAR` per row within the plan's chunk budget.
    """
    rows = gathered_rows(plan, region)
    return plan.fof_type == "stars" and rows < DRIVER_ROWS and rows * GATHER_BYTES_PER_STAR <= plan.chunk_budget


def hold_star_positions(snap, budget: float, region=None) -> tuple:
    """(``snap`` or a view whose stars hold every position, bytes held): where the star stage will gather them.

    Held (read once, checked: :meth:`~snapcheck.io.ParticleSet.holding`, 24 B a star) before the
    plan when the snapshot's stars are few enough for :func:`can_gather` at ``budget`` [bytes] (the
    plan's budget before its table is known; the audit of a whole box only): the planner's sub-cell
    split then reads the split cells' star positions from memory, and :func:`gather_stars` every
    star's, instead of each reading them from the files. The star stage releases them once it has
    gathered the stars, or at once if it does not gather.
    """
    info = snap.metadata.particle_types.get("stars")
    if region is not None or snap.region_info is not None or info is None or not info.count \
            or "coordinates" not in info.fields:
        return snap, 0
    if int(info.count) >= DRIVER_ROWS or int(info.count) * GATHER_BYTES_PER_STAR > budget:
        return snap, 0
    check_files(snap.metadata)  # before the first read, as the plan does
    try:
        held = snap.stars.holding(["coordinates"])
    except InvalidParameterError:  # a set that is not read from the files whole (a view of a region)
        return snap, 0
    return snap.view(particle_sets={"stars": held}), held.held_bytes


def gather_stars(snap, plan, region=None):
    """The stars of the plan's cells (those inside ``region`` for one), in the snapshot's order.

    Returns a lazy :class:`~snapcheck.io.ParticleSet` of ``snap``'s stars over those rows: its
    positions are read here (checked against the cells, and kept: the stage does not read them
    again), the other columns (checked) when the stage uses them; derived columns follow the
    snapshot's rules. Cells are read in file order (SWIFT cell offsets or the binning pass's rows),
    which is the snapshot's own particle order, so order-dependent tie-breaks are the in-memory ones.
    """
    cells = gathered_cells(plan, region)
    rows = plan.table.types["stars"].rows(cells)
    stars = snap.stars.select_rows(rows)
    coordinates = stars.coordinates  # read once: checked against the cells here, then the stage's own
    x = np.asarray(to_internal(coordinates, "length", "coordinates"), dtype=np.float64)
    plan.table.check_rows(snap, "stars", cells, x, plan.box)
    if region is None:
        return stars
    keep = region.contains(x, plan.box)
    del x
    return snap.stars.select_rows(rows, keep, {"coordinates": coordinates[keep]})


def gathered_star_stage(snap, info, stars, *, link_pc: float, min_members: int, centre_pc=None, workers=None,
                        centre_note=None) -> tuple:
    """(ClumpResult, star map function) of the in-memory stage on ``stars`` (:func:`gather_stars`).

    ``centre_pc``: the galaxy centre when given, or when computed elsewhere (the chunked gas
    centre of a snapshot with too few formed stars, with its ``centre_note``); None: the
    in-memory shrinking-sphere centre of the gathered formed stars.

    Raises
    ------
    InvalidParameterError
        ``centre_pc`` is None and there are too few formed stars for their own centre
        (:func:`needs_gas_centre`).
    """
    if needs_gas_centre(stars, centre_pc):  # the view's gas would be read whole
        raise InvalidParameterError("centre_pc", None, "needed: too few formed stars for their own centre; pass "
                                    "the chunked gas centre (snapcheck.scale.stars.chunked_gas_centre)")
    view = snap.view(particle_sets={"stars": stars})
    clumps = find_star_clumps(view, linking_length_pc=link_pc, min_members=int(min_members), centre_pc=centre_pc,
                              gas_context=info.resolution, workers=workers, centre_note=centre_note)

    def star_map_of(result):
        if not result.n_stars:
            return empty_star_map(), ()
        return star_map(view, view.stars, result.formed, np.asarray(result.centre_pc), result.table)

    return clumps, star_map_of


def needs_gas_centre(stars, centre_pc) -> bool:
    """Whether the galaxy centre must come from the gas: none given and too few formed stars."""
    if centre_pc is not None:
        return False
    if not len(stars):
        return True
    formed, _ = select_formed_stars(stars, include_initial=not has_birth_times(stars))
    return int(np.count_nonzero(formed)) < MIN_STARS_FOR_CENTRE
