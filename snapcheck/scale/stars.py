"""The star side of a chunked audit as per-chunk reductions: counts, the galaxy centre, the stellar map.

Nothing per-particle of the whole snapshot is gathered (only the clump members are, by
:func:`snapcheck.scale.runner.clump_members`):

* **Counts**: stars and formed stars (birth time or scale factor > 0, the rule of
  :func:`snapcheck.clumps.select_formed_stars`) per chunk, added. Where the clump stage runs its
  FoF pass over the stars (:class:`snapcheck.scale.runner.StarStage`), that pass gives them
  (:func:`side_partials` of each chunk's owned rows, as read for the FoF): no pass of their own.
* **Centre**: the shrinking sphere of :func:`snapcheck.clumps.centre.shrink_loop`, run on a
  :class:`ChunkedSphere`: each step is one pass over the chunks that returns, per chunk, the count,
  sum m and sum m (x - c) of its particles inside the current sphere and every earlier one (a
  chunk re-applies the list of spheres to its particles). The first centre comes from additive
  sums (centre of mass, or the periodic circular mean), the first radius from a max. Above
  :data:`~snapcheck.clumps.centre.SUBSAMPLE_ABOVE` particles the in-memory loop first shrinks on a
  subsample picked per particle by its ID (:func:`~snapcheck.clumps.centre.subsample_mask`): that
  sample (about 1e5 particles, whatever N) is gathered once and shrunk in memory by the same loop;
  the FoF pass keeps a superset of it (the subsample of a set :data:`SAMPLE_OVERSAMPLE` times
  smaller than the stars, :func:`sample_size`), so it is read by a pass of its own only where fewer
  than that share of the stars are selected.
  The result equals the in-memory centre to float rounding (summation order).
* **Map**: the face-on rotation from additive sums (:func:`snapcheck.stages.figure_data.face_on_sums`),
  then per chunk the fixed-grid images and radial profile of :func:`~snapcheck.stages.figure_data.map_partial`,
  added: the in-memory map's numbers. On the driver's loop the image pass maps the stars the
  face-on pass read (kept up to :data:`CACHE_ROWS`), not read again.

A pass reads only the cells whose particles' bounding boxes reach the current sphere. Passes
over few particles (fewer than :data:`DRIVER_ROWS` in the cells they read, or in the whole
snapshot) run on the driver's serial loop, chunk by chunk, rather than as Dask tasks (no scheduler
round trip per shrink step), and each process keeps the particles still inside the spheres, up
to :data:`CACHE_ROWS` rows, for the next step. Every pass reads through ``plan.snapshot``: the
chunked star stage hands them a plan whose stars' columns are read once and held where they are
few (:mod:`snapcheck.scale.held`), the same arrays as from the files.
"""

from __future__ import annotations

import uuid
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from ..clumps import centre as centre_module
from ..clumps.centre import (
    MIN_PARTICLES,
    SHRINK_FACTOR,
    ArraySphere,
    centre_sums,
    initial_centre,
    shrink_loop,
    stop_count,
    subsample_keys,
    subsample_limit,
    subsample_mask,
    subsample_stop,
)
from ..geometry import box_distance, offsets
from ..stages.clumps import MIN_STARS_FOR_CENTRE, centre_note, has_birth_times, stars_or_none
from ..stages.figure_data import (
    NO_VELOCITIES_NOTE,
    clump_entries,
    combine_map,
    empty_face_on_sums,
    empty_star_map,
    face_on_sums,
    in_map,
    map_entries,
    map_frame,
    map_partial,
    map_radii,
    map_radius_limit,
    whole_box,
)
from .cells import read_arrays
from .engines import SERIAL
from .specs import PlanTask

__all__ = ["StarSelection", "ChunkedSphere", "chunked_centre", "chunked_gas_centre", "chunked_star_map",
           "chunked_star_side", "engine_for", "sample_size", "side_partials", "star_selection",
           "CACHE_ROWS", "DRIVER_ROWS", "SAMPLE_BYTES", "SAMPLE_FRACTION", "SAMPLE_OVERSAMPLE"]

CACHE_ROWS = 2_000_000
"""Rows (positions and masses, 32 bytes each) a process keeps between shrink steps, over all chunks; and
the most the star map's face-on pass keeps for its image pass (:func:`_face_on_pass`)."""
DRIVER_ROWS = 2_000_000
"""A pass over cells holding fewer particles than this runs on the driver (serial), not on Dask."""

_CACHE: dict = {}


@dataclass(frozen=True)
class StarSelection:
    """Which particles a star-side pass uses: a type, the formed rule's column, a region.

    ``birth_key``: a column whose value must be > 0 (``"birth_times"`` or
    ``"birth_scale_factors"``), None for every particle. ``token``: names the run's cache entries.
    """

    ptype: str
    birth_key: str | None = None
    region: object = None
    token: str = field(default_factory=lambda: uuid.uuid4().hex)


def _cells_near(plan, ptype, cells, centre_pc, radius_pc):
    """The cells of ``cells`` whose particles' bounding boxes come within ``radius_pc`` of ``centre_pc``."""
    tc = plan.table.types[ptype]
    cells = np.asarray(cells, dtype=np.int64)
    cells = cells[tc.counts[cells] > 0]
    if centre_pc is None or cells.size == 0:
        return cells
    c = np.asarray(centre_pc, np.float64)
    d = box_distance(tc.lo[cells], tc.hi[cells], c, c, plan.box)
    return cells[d <= radius_pc * (1 + 1e-12) + 1e-9]


def _read(plan, chunk, sel: StarSelection, cells, extra=()):
    """(columns of the selected particles of ``cells`` of the chunk, rows read): ``x`` pc, ``m`` Msun, extras."""
    keys = ["coordinates", "masses", *([sel.birth_key] if sel.birth_key else []), *extra]
    rows = plan.table.types[sel.ptype].rows(np.asarray(cells, np.int64))
    cols = read_arrays(plan.snapshot, sel.ptype, list(dict.fromkeys(keys)), rows)
    x = cols["coordinates"]
    n = x.shape[0]
    keep = np.ones(n, bool)
    if sel.birth_key:
        keep &= np.asarray(cols[sel.birth_key]) > 0
    if sel.region is not None:
        keep &= sel.region.contains(x, plan.box)
    out = {"x": x[keep], "m": cols["masses"][keep]}
    for k in extra:
        out[k] = cols[k][keep]
    return out, n


def _plan_rows(plan, tc) -> int:
    """Rows of a type (its cells ``tc``) in the plan's chunks."""
    return int(sum(int(tc.counts[np.asarray(c.cells, np.int64)].sum()) for c in plan.chunks))


def engine_for(plan, ptype, engine):
    """``engine``, or the driver's serial loop when the plan's chunks hold fewer than DRIVER_ROWS of ``ptype``."""
    tc = plan.table.types.get(ptype)
    if tc is None or not engine.distributed:
        return SERIAL if tc is None else engine
    return SERIAL if _plan_rows(plan, tc) < DRIVER_ROWS else engine


def _box_pc(plan):
    return plan.box


def _count_pass(plan, sel, chunk):
    """Per chunk: (rows of the type, selected rows, :func:`~snapcheck.clumps.centre.centre_sums` of the selected)."""
    cells = _cells_near(plan, sel.ptype, chunk.cells, None, None)
    if cells.size == 0:
        return 0, 0, np.zeros(7)
    got, n_rows = _read(plan, chunk, sel, cells)
    return n_rows, int(got["m"].size), centre_sums(got["x"], got["m"], _box_pc(plan))


def _survivors(plan, sel, spheres, chunk):
    """(x, m) of the chunk's selected particles inside every sphere of ``spheres`` [(centre pc, r pc), ...]."""
    key = (sel.token, chunk.index)
    hit = _CACHE.get(key)
    if hit is not None and hit[0] == spheres[: len(hit[0])]:
        done, x, m = hit
    else:
        last = spheres[-1] if spheres else (None, None)
        cells = _cells_near(plan, sel.ptype, chunk.cells, *last)
        got = _read(plan, chunk, sel, cells)[0] if cells.size else {"x": np.zeros((0, 3)), "m": np.zeros(0)}
        done, x, m = (), got["x"], got["m"]
    box = _box_pc(plan)
    for c, r in spheres[len(done):]:
        d = offsets(x, np.asarray(c), box)
        inside = (d * d).sum(1) < r * r
        x, m = x[inside], m[inside]
    _CACHE.pop(key, None)
    if m.size + sum(v[2].size for k, v in _CACHE.items() if k[0] == sel.token) <= CACHE_ROWS:
        _CACHE[key] = (tuple(spheres), x, m)
    return x, m


def _sphere_pass(plan, sel, spheres, query, chunk):
    """One chunk's share of a shrink step: ``("sums", c, r)`` -> (n, sum m, sum m d); ``("max_r2", c)``."""
    x, m = _survivors(plan, sel, spheres, chunk)
    d = offsets(x, np.asarray(query[1]), _box_pc(plan))
    r2 = (d * d).sum(1)
    if query[0] == "max_r2":
        return float(r2.max()) if r2.size else 0.0
    inside = r2 < query[2] * query[2]
    mi = m[inside]
    return int(np.count_nonzero(inside)), float(mi.sum()), (mi[:, None] * d[inside]).sum(0)


SAMPLE_OVERSAMPLE = 8
"""The FoF pass keeps the subsample of a set this many times smaller than the stars' rows (:func:`sample_size`):
about 8e5 rows at 40 bytes, a superset of the centre's subsample whenever at least 1/8 of the stars are
selected (formed, in the region); otherwise the centre reads the subsample in a pass of its own."""
SAMPLE_FRACTION = 0.1
"""The share of the chunk budget the FoF pass's subsample may take (fewer times oversampled below it)."""
SAMPLE_BYTES = 40
"""Bytes a row of that subsample takes: its key (8), position (24) and mass (8)."""


def sample_size(plan, ptype: str = "stars") -> int | None:
    """The set size whose subsample the FoF pass keeps (:func:`side_partials`), or None when no centre needs one.

    :data:`SAMPLE_OVERSAMPLE` times fewer than the plan's rows of ``ptype`` (fewer where
    :data:`SAMPLE_FRACTION` of the chunk budget holds fewer), so that the subsample of the
    selected set, of ``n`` stars, is its part below ``n``'s limit whenever ``n`` is at least that
    size (:func:`~snapcheck.clumps.centre.subsample_keys`). None when the rows are no more than
    :data:`~snapcheck.clumps.centre.SUBSAMPLE_ABOVE` (the centre takes no subsample).
    """
    tc = plan.table.types.get(ptype)
    if tc is None:
        return None
    rows = _plan_rows(plan, tc)
    if rows <= centre_module.SUBSAMPLE_ABOVE:
        return None
    room = SAMPLE_FRACTION * float(plan.chunk_budget) / (centre_module.SUBSAMPLE_SIZE * SAMPLE_BYTES)
    return max(1, int(rows / min(SAMPLE_OVERSAMPLE, max(1.0, room))))


def side_partials(sel: StarSelection, box, sample_n, columns: dict, selected=None) -> dict:
    """One chunk's star side from the FoF pass's owned rows (``columns`` as read: pc, Msun): no pass of its own.

    ``counts``: [rows, selected rows, rows in the region (-1 without a region)], the first two
    :func:`_count_pass`'s; ``sums``: its :func:`~snapcheck.clumps.centre.centre_sums` of the
    selected; ``sample_n``: [``sample_n``] (-1 for None), so that a record read back on resume says
    what it kept; ``sample_keys``, ``sample_x``, ``sample_m``: the selected rows in the subsample of a
    set of ``sample_n`` (:func:`sample_size`; none when None), with their subsample keys.
    ``selected``: the FoF pass's selection of the rows (:func:`snapcheck.scale.runner.formed_selection`,
    ``sel``'s rule, the one of :func:`_read`; None: every row), not made again.
    """
    x, m = columns["coordinates"], columns["masses"]
    keep = np.ones(len(x), bool) if selected is None else np.asarray(selected, bool)
    n_region = -1
    if sel.region is not None:  # the region's stars, formed or not
        n_region = int(np.count_nonzero(sel.region.contains(x, box))) if sel.birth_key else int(keep.sum())
    xs, ms = x[keep], m[keep]
    out = {"counts": np.array([len(x), int(ms.size), n_region], np.int64), "sums": centre_sums(xs, ms, box),
           "sample_n": np.array([-1 if sample_n is None else int(sample_n)], np.int64)}
    if sample_n is not None:
        keys = subsample_keys(np.asarray(columns["particle_ids"])[keep])
        pick = keys < subsample_limit(sample_n)
        out.update(sample_keys=keys[pick], sample_x=xs[pick], sample_m=ms[pick])
    return out


def _sample_pass(plan, sel, n_total, chunk):
    """The chunk's particles of the ID-keyed subsample of a set of ``n_total`` (x pc, m Msun)."""
    cells = _cells_near(plan, sel.ptype, chunk.cells, None, None)
    if cells.size == 0:
        return np.zeros((0, 3)), np.zeros(0)
    got, _ = _read(plan, chunk, sel, cells, extra=("particle_ids",))
    keep = subsample_mask(np.asarray(got["particle_ids"]), n_total)
    return got["x"][keep], got["m"][keep]


class ChunkedSphere:
    """The particle set of :func:`snapcheck.clumps.centre.shrink_loop` over the chunks of a plan.

    ``restrict`` only records the sphere; ``sums`` and ``max_r2`` are one pass over the chunks
    whose cells reach the last sphere, each applying every recorded sphere to its particles.
    """

    def __init__(self, plan, sel: StarSelection, engine=SERIAL):
        self.plan, self.sel, self.engine = plan, sel, engine
        self.spheres: tuple = ()
        self.passes = 0

    def _map(self, query):
        chunks, rows = self.plan.chunks, None
        if self.spheres:
            c, r = self.spheres[-1]
            tc = self.plan.table.types[self.sel.ptype]
            near = [(ch, _cells_near(self.plan, self.sel.ptype, ch.cells, c, r)) for ch in chunks]
            chunks = [ch for ch, cells in near if cells.size]
            rows = int(sum(tc.counts[cells].sum() for _, cells in near))
        engine = SERIAL if rows is not None and rows < DRIVER_ROWS else self.engine
        self.passes += 1
        return engine.map(PlanTask(partial(_sphere_pass, self.plan, self.sel, self.spheres, query)), chunks, progress=False)

    def max_r2(self, c) -> float:
        """Largest squared distance [pc^2] of the set from ``c``."""
        return max(self._map(("max_r2", tuple(float(v) for v in c))), default=0.0)

    def sums(self, c, r):
        """(count, sum m, sum m d) over the chunks, in chunk order."""
        out = self._map(("sums", tuple(float(v) for v in c), float(r)))
        n = sum(o[0] for o in out)
        msum = float(np.sum([o[1] for o in out])) if out else 0.0
        mom = np.sum([o[2] for o in out], axis=0) if out else np.zeros(3)
        return int(n), msum, mom

    def restrict(self, c, r):
        """Record the sphere: later passes keep only particles inside it."""
        self.spheres = (*self.spheres, (tuple(float(v) for v in c), float(r)))


def chunked_centre(plan, sel: StarSelection, n_total: int, sums, engine=SERIAL, sample=None) -> tuple:
    """(centre [pc], passes): the shrinking-sphere centre of the selected particles, as in memory.

    The same steps as :func:`snapcheck.clumps.centre.shrinking_sphere_centre_pc` with the particle
    IDs as subsample keys. ``sample``: (n, per-chunk :func:`side_partials` in chunk order) kept by
    the FoF pass for a set of n; its subsample is that of ``n_total`` when ``n <= n_total``, the
    same rows in the same order as a pass of its own would read.
    """
    engine = engine_for(plan, sel.ptype, engine)
    box = _box_pc(plan)
    c = initial_centre(sums, box)
    stop = stop_count(n_total, MIN_PARTICLES)
    r = None
    passes = 0
    if n_total > centre_module.SUBSAMPLE_ABOVE:  # read at call time, as the in-memory loop does
        if sample is not None and sample[0] is not None and sample[0] <= n_total:
            limit = subsample_limit(int(n_total))
            picks = [p["sample_keys"] < limit for p in sample[1]]
            x = np.concatenate([p["sample_x"][k] for p, k in zip(sample[1], picks, strict=True)] or [np.zeros((0, 3))])
            m = np.concatenate([p["sample_m"][k] for p, k in zip(sample[1], picks, strict=True)] or [np.zeros(0)])
        else:
            parts = engine.map(PlanTask(partial(_sample_pass, plan, sel, int(n_total))), plan.chunks, progress=False)
            x = np.concatenate([p[0] for p in parts])
            m = np.concatenate([p[1] for p in parts])
            passes += 1
        c, r = shrink_loop(ArraySphere(x, m, box), c, None, box, SHRINK_FACTOR, subsample_stop(stop))
        r /= SHRINK_FACTOR
    s = ChunkedSphere(plan, sel, engine)
    try:
        c, _ = shrink_loop(s, c, r, box, SHRINK_FACTOR, stop)
    finally:
        for k in [k for k in _CACHE if k[0] == sel.token]:
            del _CACHE[k]
    return np.asarray(c, np.float64), passes + s.passes


_MAP_CACHE: dict = {}


def _face_on_pass(plan, sel, centre, radius, velocities, token, chunk):
    """The chunk's face-on sums of its stars within ``radius``.

    With a ``token`` (None: nothing kept), the stars the image pass will map are kept for it under
    the token, up to :data:`CACHE_ROWS` in all and :data:`SAMPLE_FRACTION` of the chunk budget
    (:data:`SAMPLE_BYTES` a row): those within the radius, or every one of the chunk
    where the map may be of the whole box (:func:`~snapcheck.stages.figure_data.whole_box`; it is
    known after this pass).
    """
    whole = token is not None and whole_box(_box_pc(plan))
    x, m, v = _map_stars(plan, sel, centre, radius, velocities, whole, chunk)
    inside = in_map(x, radius) if whole else None
    room = min(CACHE_ROWS, int(SAMPLE_FRACTION * float(plan.chunk_budget) / SAMPLE_BYTES))
    if token is not None and m.size + sum(e[1].size for e in _MAP_CACHE.values()) <= room:
        _MAP_CACHE[(token, chunk.index)] = (x, m, inside)
    if inside is not None:
        x, m, v = x[inside], m[inside], (None if v is None else v[inside])
    return face_on_sums(x, v, m)


def _map_stars(plan, sel, centre, radius, velocities, whole, chunk):
    """(x - centre [pc] minimum image, m [Msun], velocities or None) of the chunk's selected stars in the map.

    Within ``radius``, or every star of the box for a ``whole``-box map (:func:`~snapcheck.stages.figure_data.map_frame`).
    """
    cells = chunk.cells if whole else _cells_near(plan, sel.ptype, chunk.cells, centre, radius)
    if cells.size == 0:
        return np.zeros((0, 3)), np.zeros(0), (np.zeros((0, 3)) if velocities else None)
    got, _ = _read(plan, chunk, sel, cells, extra=("velocities",) if velocities else ())
    box = _box_pc(plan)
    x = offsets(got["x"], np.asarray(centre), box)
    inside = in_map(x, radius, whole)
    return x[inside], got["m"][inside], (got["velocities"][inside] if velocities else None)


def _image_pass(plan, sel, centre, radius, rot, whole, token, chunk):
    """The chunk's map partial, of the stars :func:`_face_on_pass` kept under ``token`` where it kept them."""
    hit = None if token is None else _MAP_CACHE.pop((token, chunk.index), None)
    if hit is not None and (hit[2] is not None or not whole):
        x, m, inside = hit
        if inside is not None and not whole:
            x, m = x[inside], m[inside]
    else:
        x, m, _ = _map_stars(plan, sel, centre, radius, False, whole, chunk)
    return map_partial(x @ rot.T, m, map_radii(radius)) if m.size else None


def chunked_star_map(plan, sel: StarSelection, centre_pc, clumps, engine=SERIAL, *, velocities: bool) -> tuple:
    """(map dict, notes) of :func:`snapcheck.stages.figure_data.star_map`, from two passes of additive partials."""
    engine = engine_for(plan, sel.ptype, engine)
    box = _box_pc(plan)
    radius = map_radius_limit(box)
    centre = tuple(float(v) for v in centre_pc)
    # the map's stars kept from the face-on pass for the image pass, on the driver's loop (a task may
    # run on another worker)
    token = None if engine.distributed else uuid.uuid4().hex
    try:
        sums = engine.map(PlanTask(partial(_face_on_pass, plan, sel, centre, radius, velocities, token)), plan.chunks,
                          progress=False)
        rot, projection, whole = map_frame(np.sum(sums, axis=0) if sums else empty_face_on_sums(), velocities, box)
        part = None
        for p in engine.map(PlanTask(partial(_image_pass, plan, sel, centre, radius, rot, whole, token)), plan.chunks,
                            progress=False):
            part = combine_map(part, p)
    finally:
        for k in [k for k in _MAP_CACHE if k[0] == token]:
            del _MAP_CACHE[k]
    out = dict(empty_star_map(), projection=projection, radius_pc=radius, rotation=rot, whole_box=whole,
               **map_entries(part))
    out.update(clump_entries(clumps, np.asarray(centre), rot, box, radius, whole))
    return out, (() if velocities or whole else (NO_VELOCITIES_NOTE,))


def star_selection(stars, region=None) -> StarSelection:
    """The stars the star side counts as formed and centres on: birth time or scale factor > 0 (where stored), in ``region``."""
    stored = set(stars.field_names) - set(stars.derived)
    key = None
    if has_birth_times(stars):
        key = "birth_times" if "birth_times" in stored else "birth_scale_factors"
    return StarSelection("stars", key, region)


def chunked_star_side(snap, plan, engine=SERIAL, *, centre_pc=None, region=None, selection=None, fused=None) -> dict:
    """Counts and galaxy centre of a chunked audit: ``{"n_stars", "n_formed", "centre_pc", "note", "selection", "passes"}``.

    As the in-memory clump stage: the centre of the formed stars when there are at least
    :data:`snapcheck.stages.clumps.MIN_STARS_FOR_CENTRE`, else of the gas; ``centre_pc`` given:
    no centre passes. For a ``region``, only its particles count. ``fused``: (sample size, the
    FoF pass's :func:`side_partials` of every chunk in chunk order, for ``selection``): the counts
    and the centre's subsample from them, without passes of their own.
    """
    stars = stars_or_none(snap)
    out = {"n_stars": 0, "n_formed": 0, "note": None, "passes": 0, "selection": None}
    sel = None
    gas_engine, engine = getattr(engine, "gas_engine", engine), engine_for(plan, "stars", engine)
    if stars is not None and "stars" in plan.table.types:
        sel = selection if fused is not None else star_selection(stars, region)
        if fused is not None:
            parts = fused[1]
            formed = [(int(p["counts"][0]), int(p["counts"][1]), p["sums"]) for p in parts]
            counts = [(0, int(p["counts"][2])) for p in parts] if region is not None and sel.birth_key else None
        else:
            formed = engine.map(PlanTask(partial(_count_pass, plan, sel)), plan.chunks, progress=False)
            if region is not None and sel.birth_key:  # the region's stars, formed or not
                counts = engine.map(PlanTask(partial(_count_pass, plan, StarSelection("stars", None, region))),
                                    plan.chunks, progress=False)
            else:
                counts = None
            out["passes"] += 1 + (counts is not None)
        if region is None:
            out["n_stars"] = int(sum(c[0] for c in formed))
        else:
            out["n_stars"] = int(sum(c[1] for c in (counts if counts is not None else formed)))
        out["n_formed"] = int(sum(c[1] for c in formed))
        out["selection"] = sel
        star_sums = np.sum([c[2] for c in formed], axis=0)
    if centre_pc is not None:
        out["centre_pc"] = np.asarray(centre_pc, np.float64).reshape(3)
        return out
    if out["n_formed"] < MIN_STARS_FOR_CENTRE:
        c, note, passes = chunked_gas_centre(plan, gas_engine, region=region)
        out.update(centre_pc=c, note=note, passes=out["passes"] + passes)
        return out
    c, passes = chunked_centre(plan, sel, out["n_formed"], star_sums, engine, sample=fused)
    out.update(centre_pc=c, note=centre_note(c, True), passes=out["passes"] + passes)
    return out


def chunked_gas_centre(plan, engine=SERIAL, *, region=None) -> tuple:
    """(centre [pc], its note, passes): the shrinking-sphere centre of the gas (of a region's gas).

    The centre of a snapshot with fewer than :data:`snapcheck.stages.clumps.MIN_STARS_FOR_CENTRE`
    formed stars, as the in-memory clump stage takes it.
    """
    sel = StarSelection("gas", None, region)
    engine = engine_for(plan, "gas", engine)
    gas = engine.map(PlanTask(partial(_count_pass, plan, sel)), plan.chunks, progress=False)
    n, sums = int(sum(c[1] for c in gas)), np.sum([c[2] for c in gas], axis=0)
    c, passes = chunked_centre(plan, sel, n, sums, engine)
    return c, centre_note(c, False), passes + 1
