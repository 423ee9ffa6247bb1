"""The chunked runner: the gas stages per chunk and the star stage, on an engine, for one snapshot.

:func:`run_chunked` is the peer of the in-memory runner (:mod:`snapcheck.pipeline.in_memory`):
both take an :class:`~snapcheck.options.AuditOptions` and return a
:class:`~snapcheck.stages.RunResult` to the same ``finish`` (:mod:`snapcheck.pipeline.audit`),
so every number after the gas partials is computed by the same code.

* **Plan** (:func:`plan_audit`): the chunks of whole cells that fit the options' memory limit on
  this engine (the limit minus the process's own memory, :mod:`snapcheck.scale.memory`), at least
  :data:`~snapcheck.scale.engines.CHUNKS_PER_WORKER` per Dask worker, restricted to the region's cells.
* **Gas** (:func:`gas_chunk`, :func:`chunked_gas_partials`): per chunk, the density of the owned
  gas (:func:`~snapcheck.scale.density.solve_chunk`, ghosts included), the owned rows as a lazy
  :class:`~snapcheck.io.ParticleSet` through :func:`snapcheck.stages.read_gas` (T and n_H derived and
  checked exactly as in memory), :func:`snapcheck.stages.density.density_solve` and
  :func:`snapcheck.stages.gas.chunk_partials`. Only the additive partials leave a chunk.
* **Stars** (:class:`StarStage`): the gathered stars and the in-memory stage when they are few
  (:mod:`snapcheck.scale.gathered`; on Dask on the driver while the workers solve the gas), else the
  counts, centre and map as per-chunk reductions (:mod:`snapcheck.scale.stars`) and the clumps by a
  FoF across the chunks whose members alone are gathered (:func:`clump_members`).
* **Checkpoints** (:func:`open_store`): with ``options.checkpoint_dir`` every gas chunk, local FoF
  and clump-member pass writes its record as it finishes (:mod:`snapcheck.scale.checkpoint`), and
  a resumed audit (``options.resume``) computes only the chunks without a valid record.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import time
from functools import cache, partial

import numpy as np
import unyt

from ..clumps import fof
from ..errors import SnapshotError
from ..outputs import checkpoint_dir
from ..stages import GasPartials, RunResult, default_min_members, find_star_clumps, read_gas
from ..stages.clumps import CLUMP_STAR_COLUMNS, has_birth_times, stars_or_none
from ..stages.density import density_notes, density_solve, stage_notes
from ..stages.figure_data import empty_star_map
from ..stages.gas import chunk_partials
from ..stages.haloes import HaloGasPartials, HaloStarPartials, chunk_halo_partials, halo_star_partials, quantum_of
from ..units import DEFAULT_MEMORY_BUDGET, DEFAULT_WORKER_MEMORY, at_h_min_mask, parse_memory
from .batches import batch_rows, combine_batches, first_members, member_batches
from .cells import read_arrays, remove_scratch
from .checkpoint import (
    ChunkStore,
    pack_fof,
    pack_members,
    pack_partials,
    parse_record,
    record_bytes,
    unpack_fof,
    unpack_members,
    unpack_partials,
)
from .density import solve_chunk
from .engines import CHUNKS_PER_WORKER, SERIAL, Session
from .fof import boundary_cells, fof_chunk, merge_fof
from .gathered import (
    GATHER_BYTES_PER_STAR,
    can_gather,
    gather_stars,
    gathered_star_stage,
    hold_star_positions,
    needs_gas_centre,
)
from .ghosts import GHOST_GAP_ROWS, owned_rows, owned_set
from .held import WorkerHeld, batch_budget, hold_stars, release, stars_are_held, worker_held_bytes
from .measure import measurer
from .memory import resident_bytes, stage_peak
from .particles import ParticleFiles, gas_columns, save_rows
from .plan import plan_chunks, plan_record, region_chunks, release_positions, room_beside_chunks
from .specs import PlanTask
from .stars import (
    chunked_gas_centre,
    chunked_star_map,
    chunked_star_side,
    engine_for,
    sample_size,
    side_partials,
    star_selection,
)

__all__ = ["run_chunked", "plan_audit", "gas_chunk", "chunked_gas_partials", "clump_members", "formed_selection",
           "StarStage", "warm_driver", "open_store", "chunked_halo_stars", "where_gas", "driver_batch_rows",
           "DRIVER_BATCH_FLOOR"]


# ----------------------------------------------------------------------------------------------
# the plan
def release_star_positions(plan) -> None:
    """Drop the star positions ``plan``'s snapshot holds for the gathered star stage (:func:`hold_star_positions`).

    Where the chunks run in this process their budget was less them: it has the room again.
    """
    if plan.fof_type == "stars" and "stars" in plan.table.types:
        held = plan.snapshot.stars.held_bytes
        plan.snapshot.stars.release_held()
        if held and not plan.specs:
            plan.chunk_budget = int(plan.chunk_budget + held)


def _keep_star_positions_if_free(plan, region=None) -> None:
    """Keep the star positions :func:`hold_star_positions` held for the plan only where they cost nothing.

    The chunks were planned without them. They stay where the stage will gather the stars
    (:func:`can_gather` on the plan) and, where the chunks run in this process, where the largest
    chunk fits beside them (its budget is then less them, and the stage still gathers); otherwise
    they are dropped now, and the split's reads of them were the only ones from memory.
    """
    held = plan.snapshot.stars.held_bytes if "stars" in plan.table.types else 0
    if not held:
        return
    if not can_gather(plan, region):
        plan.snapshot.stars.release_held()
        return
    if plan.specs:  # the planning process (a Dask driver, no chunk) holds them
        return
    budget = plan.chunk_budget
    if room_beside_chunks(plan, held):
        plan.chunk_budget = int(budget - held)
        if can_gather(plan, region):  # (at the budget less them, which the stage decides on)
            return
        plan.chunk_budget = budget
    plan.snapshot.stars.release_held()


def plan_audit(snap, options, engine=SERIAL, *, while_measuring=None):
    """The chunk plan of a chunked audit of ``snap`` with ``options`` on ``engine``.

    The options' memory limit (default :data:`snapcheck.units.DEFAULT_MEMORY_BUDGET` on the serial
    loop, :data:`snapcheck.units.DEFAULT_WORKER_MEMORY` per Dask worker) minus what
    the engine's processes hold (:meth:`SerialEngine.baseline` for the options' ``memory_scope``; a
    Dask worker's own memory, of :data:`~snapcheck.scale.memory.DASK_MEMORY_FRACTION` of its
    limit); at least ``options.min_chunks`` chunks, and 2 per Dask worker (1 where the whole snapshot
    fits one worker's chunk budget); the region's cells only.
    """
    default = DEFAULT_WORKER_MEMORY if engine.distributed else DEFAULT_MEMORY_BUDGET
    limit = options.memory_limit or parse_memory(default)
    min_chunks, if_fits = int(options.min_chunks), None
    if engine.distributed:  # every worker gets work; one each when the whole snapshot fits one
        min_chunks, if_fits = max(min_chunks, CHUNKS_PER_WORKER * engine.n_workers), max(min_chunks, engine.n_workers)
    baseline = engine.baseline(options.memory_scope)
    # the stars' positions, where the star stage will gather them: the split and the stage read them once
    snap, stars_held = hold_star_positions(snap, engine.plan_limit(limit) - baseline, options.region)
    plan = plan_chunks(snap, engine.plan_limit(limit), min_chunks=min_chunks, min_chunks_if_fits=if_fits,
                       linking_length=options.linking_length_pc, baseline=baseline,
                       measure=measurer(engine, while_measuring), specs=engine.distributed,
                       check=not stars_held)  # (a hold checked the files before its read)
    if stars_held:
        _keep_star_positions_if_free(plan, options.region)
    plan.memory_limit = int(limit)  # what the user asked for (the plan used the engine's share of it)
    return plan if options.region is None else region_chunks(plan, options.region)


# ----------------------------------------------------------------------------------------------
# the gas stages
def _at_h_min(h_min_pc: float, stored_h_pc):
    return at_h_min_mask(stored_h_pc, h_min_pc)


def gas_chunk(plan, info, options, threads, chunk, rows_to=None):
    """Stages read, density, zones and haloes for the owned gas of one chunk -> (GasPartials, stats dict, HaloGasPartials or None).

    Owned particles outside ``options.region`` are dropped after the solve (their neighbours are
    the whole snapshot's). Quick mode solves only the particles at h_min; the others keep their
    stored n_H, as in memory. ``rows_to``: (directory, record name): also write the chunk's
    per-particle audit rows there (:mod:`snapcheck.scale.particles`). With a halo catalogue
    (``options.halo_catalogue``) the owned rows are labelled by halo as in memory
    (:meth:`snapcheck.io.haloes.HaloCatalogue.labels`).
    """
    cat = options.halo_catalogue
    no_haloes = None if cat is None else HaloGasPartials.empty(len(cat), quantum_of(info))
    t0 = time.perf_counter()
    select = partial(_at_h_min, info.h_min_pc) if options.quick else None
    d = solve_chunk(plan, chunk, h_min=options.h_min_recompute_pc, workers=threads,
                    tolerance=options.density_tolerance, select=select)
    t1 = time.perf_counter()
    stats = {"owned": int(d.particle_ids.size), "read": int(d.n_read), "redone": int(d.redone), "density_s": t1 - t0}
    if d.particle_ids.size == 0:
        if rows_to is not None:
            save_rows(rows_to[0], rows_to[1], np.zeros((0, 2), np.int64), {})
        stats["zones_s"] = time.perf_counter() - t1
        return GasPartials.empty(), stats, no_haloes
    keep, x = None, None
    if options.region is not None or (cat is not None and cat.membership == "aperture"):
        x = read_arrays(plan.snapshot, "gas", ["coordinates"], owned_rows(plan, chunk, "gas"))["coordinates"]
    if options.region is not None:
        keep = options.region.contains(x, plan.box)
        stats["owned"] = int(keep.sum())
        if not keep.any():
            if rows_to is not None:
                save_rows(rows_to[0], rows_to[1], np.zeros((0, 2), np.int64), {})
            stats["zones_s"] = time.perf_counter() - t1
            return GasPartials.empty(), stats, no_haloes
    sel = slice(None) if keep is None else keep
    read = {"masses": unyt.unyt_array(d.masses[sel], "Msun"), "smoothing_lengths": unyt.unyt_array(d.stored_h[sel], "pc")}
    gas = read_gas(owned_set(plan, chunk, "gas", keep, read), info.h_min_pc, filename=info.filename)
    recomputed = None if select is None else select(d.stored_h)[sel]
    dens = density_solve(gas, d.densities[sel], d.converged[sel], recomputed, X_H=info.X_H, quick=options.quick)
    part = chunk_partials(info, gas, dens, options.condition_ii)
    haloes = no_haloes
    if cat is not None:
        labels = cat.labels(plan.snapshot, "gas", owned_rows(plan, chunk, "gas"), coordinates_pc=x)[sel]
        haloes = chunk_halo_partials(info, gas, dens, labels, len(cat), options.condition_ii)
    if rows_to is not None:
        _save_rows(plan, chunk, info, options, gas, dens, d, sel, rows_to)
    stats["zones_s"] = time.perf_counter() - t1
    return part, stats, haloes


def _save_rows(plan, chunk, info, options, gas, dens, d, sel, rows_to) -> None:
    """The chunk's per-particle audit rows (its owned gas, in the region) as a record file."""
    rows = owned_rows(plan, chunk, "gas").file_rows()[sel]
    cols = gas_columns(plan.snapshot, info, options, gas, dens.nH_recomputed, d.densities[sel],
                       d.smoothing_lengths[sel])
    save_rows(rows_to[0], rows_to[1], rows, cols)


@cache
def warm_driver() -> None:
    """Load numba's FoF kernel in this process (once): a Dask driver's clump stage runs FoF, not the density solve."""
    x = np.random.default_rng(0).random((300, 3))
    fof(x, 0.05, boxsize=1.0, workers=1)
    fof(x, 0.05, boxsize=None, min_members=2)


# ----------------------------------------------------------------------------------------------
# checkpoints: each chunk's record written as it finishes, reused on resume
def open_store(snap, info, options):
    """The :class:`~snapcheck.scale.checkpoint.ChunkStore` of ``snap`` in ``options.checkpoint_dir``, or None.

    The directory is checked (and made) first (:func:`snapcheck.outputs.checkpoint_dir`); without
    ``options.resume`` this snapshot's earlier records there are removed.
    """
    if options.checkpoint_dir is None:
        return None
    directory = checkpoint_dir(options.checkpoint_dir, option="checkpoint_dir")
    try:
        store = ChunkStore.for_run(directory, snap, options, info)
    except ValueError:
        raise SnapshotError(info.filename, "a snapshot without files cannot be checkpointed; audit it without "
                            "checkpoint_dir") from None
    if not options.resume:
        store.clear()
    return store


def _gas_record(store, plan, info, options, threads, rows, chunk) -> bytes:
    """One gas chunk as record bytes (:func:`gas_chunk`'s partials and stats), written to ``store`` first if given.

    ``rows``: the snapshot's :class:`~snapcheck.scale.particles.ParticleFiles` (per-particle rows), or None.
    """
    rows_to = None if rows is None else (rows.pieces, rows.name(chunk.index))
    part, stats, haloes = gas_chunk(plan, info, options, threads, chunk, rows_to)
    arrays, meta = pack_partials(part)
    meta["stats"] = stats
    meta["haloes"] = halo_digest(options.halo_catalogue)
    if haloes is not None:  # the per-halo partials travel (and are checkpointed) in the same record
        arrays.update(haloes.to_arrays())
    if store is not None:
        return store.save("gas", plan, chunk, arrays, meta)
    return record_bytes(arrays, meta)


def _resumed(store, kind, plan, chunks) -> dict:
    """Chunk index -> (arrays, meta) of the chunks with a valid record in ``store`` (none without one)."""
    if store is None or not store.resume:
        return {}
    out = {}
    for c in chunks:
        rec = store.load(kind, plan, c)
        if rec is not None:
            out[c.index] = rec
    return out


def chunked_gas_partials(snap, info, plan, options, engine=SERIAL, *, progress=None, while_waiting=None,
                         store=None, rows=None) -> tuple:
    """(combined GasPartials, run description) of the gas stages over every chunk of ``plan``.

    ``progress``: tqdm bar over chunks (None: when stderr is a terminal). ``while_waiting``: Dask
    driver work to run while the workers solve the chunks (after :func:`warm_driver`). ``store``:
    checkpoints (:func:`open_store`): each chunk's record is written as it finishes, and the chunks
    with a valid record are not computed again when resuming. Each chunk returns its record's
    compressed bytes (not its ~10 MB of histograms); they are added up one by one, exactly.
    ``rows``: per-particle audit rows (:class:`~snapcheck.scale.particles.ParticleFiles`), written
    by each chunk (a resumed chunk whose rows are missing is computed again).
    """
    threads = options.workers if engine.threads is None else engine.threads
    fn = PlanTask(partial(_gas_record, store, plan, info, options, threads, rows))  # a spec per chunk on Dask
    done = _resumed(store, "gas", plan, plan.chunks)
    if rows is not None:
        done = {i: r for i, r in done.items() if rows.has(i)}
    haloes_now = halo_digest(options.halo_catalogue)  # a record of another catalogue (or none) is computed again
    done = {i: r for i, r in done.items() if r[1].get("haloes") == haloes_now}
    todo = [c for c in plan.chunks if c.index not in done]

    def on_driver():  # the driver idles while the workers solve; once they have their tasks (a thread
        # loading numba's kernels would hold the GIL while the driver sends them); cheap when done
        warm_driver()
        if while_waiting is not None:
            while_waiting()

    workers = engine.n_workers  # the workers the chunks were given (one killed during them is not taken off)
    out = engine.map(fn, todo, progress=progress, desc="gas chunks", while_waiting=on_driver) if todo else []
    if not todo:
        on_driver()
    records = dict(done)
    for c, data in zip(todo, out, strict=True):
        records[c.index] = parse_record(data)
    total, stats = GasPartials.empty(), []
    cat = options.halo_catalogue
    halo_total = None if cat is None else HaloGasPartials.empty(len(cat), quantum_of(info))
    for index in sorted(records):  # any order gives the same numbers (exact masses); this one is fixed anyway
        arrays, meta = records.pop(index)
        total = total + unpack_partials(arrays, meta)
        stats.append(meta["stats"])
        if halo_total is not None:
            halo_total = halo_total + HaloGasPartials.from_arrays(arrays)
    run = {"engine": "dask" if engine.distributed else "serial", "engine_description": engine.describe(),
           "chunks": len(plan.chunks), "workers": workers,
           "cell_source": plan.table.source, "memory_limit_bytes": int(plan.memory_limit),
           "bytes_per_particle": float(plan.bytes_per_particle),
           "largest_chunk_read": max((s["read"] for s in stats), default=0),
           "redone": int(sum(s["redone"] for s in stats)),
           "chunk_density_s": float(sum(s["density_s"] for s in stats)),
           "chunk_zones_s": float(sum(s["zones_s"] for s in stats)),
           "chunks_resumed": len(done), "chunks_computed": len(todo)}
    return total, run, halo_total


def halo_digest(catalogue) -> str | None:
    """What identifies the halo catalogue a gas record's per-halo partials belong to (None: no catalogue)."""
    if catalogue is None:
        return None
    files = []
    for f in catalogue.files + tuple(catalogue.member_files):
        try:
            st = os.stat(f)
            files.append(f"{os.path.abspath(f)}:{st.st_size}:{st.st_mtime_ns}")
        except OSError:
            files.append(os.path.abspath(f))
    return hashlib.sha256("|".join([catalogue.kind, catalogue.level, catalogue.membership, str(len(catalogue)),
                                    *files]).encode()).hexdigest()


# ----------------------------------------------------------------------------------------------
# FoF across chunks: the clump members
def formed_selection(stars, include_initial: bool, region=None, box=None):
    """(select function for :func:`~snapcheck.scale.fof.fof_chunk`, its keys): the stars formed during the run.

    The rule of :func:`snapcheck.clumps.select_formed_stars` with its default ``formed_after``: a
    birth time (or scale factor) > 0; every star when ``include_initial``. With a ``region`` (and
    the periodic ``box``, pc), only the stars inside it, as the gathered star stage.
    """
    key = None
    if not include_initial:
        stored = set(stars.field_names) - set(stars.derived)
        key = "birth_times" if "birth_times" in stored else "birth_scale_factors"
    if key is None and region is None:
        return None, ()
    keys = ((key,) if key else ()) + (("coordinates",) if region is not None else ())
    return partial(_selected, key, region, box), keys


def _selected(key, region, box, columns):
    keep = np.asarray(columns[key]) > 0 if key else np.ones(len(columns["coordinates"]), bool)
    if region is not None:
        keep &= region.contains(np.asarray(columns["coordinates"], np.float64), box)
    return keep


def _fof_pass(plan, boundary, select, keys, threads, min_members, chunk, members=False, side=None, caps=None):
    return fof_chunk(plan, chunk, boundary[chunk.index], workers=threads, select=select, select_keys=keys,
                     min_members=min_members, members=members, owned_hook=side,
                     candidates=None if caps is None else int(caps[chunk.index]))


CANDIDATE_FRACTION = 0.1
"""The share of the chunk budget the FoF pass's record of its kept groups' owned members may take on the
driver, over all chunks (:func:`candidate_caps`): a bit per owned star and a label per candidate."""


def candidate_caps(plan) -> np.ndarray:
    """Bytes each chunk's kept-group members may take (:func:`~snapcheck.scale.fof.fof_chunk`'s ``candidates``), by chunk index.

    :data:`CANDIDATE_FRACTION` of the chunk budget, shared in proportion to the chunks' stars:
    every chunk keeps its record when its candidates are as few a share of its stars as the
    budget allows over all of them; a chunk above its share runs its FoF again in the members pass.
    """
    tc = plan.table.types[plan.fof_type]
    rows = np.zeros(max((c.index for c in plan.chunks), default=-1) + 1)
    for c in plan.chunks:
        rows[c.index] = float(tc.counts[np.asarray(c.cells, np.int64)].sum())
    return CANDIDATE_FRACTION * float(plan.chunk_budget) * rows / max(1.0, rows.sum())


def _members_pass(plan, boundary, select, keys, stored, threads, item, owned_labels=None):
    """The stored columns of the chunk's owned members of a batch's clumps.

    ``item``: (the chunk, its local labels' batch groups or -1, its candidates or None): the
    (packed bits, labels) of its kept groups' owned members (:func:`~snapcheck.scale.fof.fof_chunk`'s
    ``candidates``), where the FoF pass kept them. ``owned_labels``: chunk index -> (owned IDs,
    local labels) kept from the FoF pass (held stars). Else the chunk's FoF is run again (the
    same labels: the same FoF of the same particles). Read from the files, only the members' rows
    are read (:meth:`~snapcheck.io.rows.Rows.select`).
    """
    chunk, label_of, cand = item
    if not (label_of >= 0).any():
        return None
    rows = owned_rows(plan, chunk, "stars")
    if owned_labels is not None:  # held: every owned row from memory, as the FoF pass read them
        ids, labels = owned_labels[chunk.index]
        member_ids = ids[label_of[labels] >= 0]
        owned = owned_set(plan, chunk, "stars")
        keep = np.isin(np.asarray(owned.particle_ids), member_ids)
        return _member_columns(owned, keep, rows.file_rows()[keep], stored) if keep.any() else None
    if cand is not None:
        bits, labels = cand
        keep = np.zeros(len(rows), bool)
        keep[np.flatnonzero(np.unpackbits(bits, count=len(rows)))[label_of[labels] >= 0]] = True
    else:
        r = fof_chunk(plan, chunk, boundary[chunk.index], members=True, workers=threads, select=select,
                      select_keys=keys, owned_hook=_owned_ids)
        keep = np.isin(r.side["ids"], r.owned_ids[label_of[r.owned_labels] >= 0])
    if not keep.any():
        return None
    members = rows.select(keep, gap=GHOST_GAP_ROWS)
    return _member_columns(plan.snapshot.stars.select_rows(members), None, members.file_rows(), stored)


def _owned_ids(columns, selected=None) -> dict:
    """Every owned row's ID, as a members pass's FoF read them (``fof_chunk``'s ``owned_hook``)."""
    return {"ids": np.asarray(columns["particle_ids"])}


def _member_columns(stars, keep, file_rows, stored) -> dict:
    """The ``stored`` columns of the member stars of ``stars`` (those ``keep`` marks; None: all) and their (file, row)."""
    # plain arrays and unit strings: Dask's array serialisation drops ndarray subclasses (unyt)
    out = {}
    for k in stored:
        v = getattr(stars, k)
        out[k] = (np.asarray(v) if keep is None else np.asarray(v)[keep], str(getattr(v, "units", "")))
    out["_file_row"] = file_rows
    return out


def _recorded(store, kind, pack, plan, fn, chunk):
    """``fn(chunk)`` (a FoF pass), its result written to ``store`` as a record of ``kind`` first."""
    item = chunk
    if isinstance(chunk, tuple):  # the members pass takes (chunk, labels)
        chunk = chunk[0]
    result = fn(item)
    store.save(kind, plan, chunk, *pack(result))
    return result


def _map_recorded(engine, store, kind, pack, unpack, plan, fn, items, **kw) -> list:
    """``engine.map(fn, items)``, each result recorded in ``store``; on resume, recorded results are loaded."""
    if store is None:
        return engine.map(PlanTask(fn), items, **kw)
    chunk_of = [it[0] if isinstance(it, tuple) else it for it in items]
    done = _resumed(store, kind, plan, chunk_of)
    todo = [it for it, c in zip(items, chunk_of, strict=True) if c.index not in done]
    out = engine.map(PlanTask(partial(_recorded, store, kind, pack, plan, fn)), todo, **kw) if todo else []
    got = {c.index: r for c, r in zip([c for c in chunk_of if c.index not in done], out, strict=True)}
    return [unpack(*done[c.index]) if c.index in done else got[c.index] for c in chunk_of]


def clump_members(snap, plan, engine=SERIAL, *, min_members: int, include_initial: bool, threads=None,
                  progress=None, region=None, store=None, cap_rows=None, side=None):
    """(merged groups, batches, sides) of a FoF across the chunks; each batch: (member stars, their (file, row)).

    Two passes over the chunks: local FoF with a ghost layer of one linking length, merged by
    particle ID (:func:`~snapcheck.scale.fof.merge_fof`, groups of at least ``min_members`` formed
    stars); then, batch by batch (:func:`~snapcheck.scale.batches.member_batches`, at most
    ``cap_rows`` members a batch, default :func:`~snapcheck.scale.batches.batch_rows`), each chunk
    holding members of the batch's groups returns the stored columns of those owned members, from
    which :func:`snapcheck.stages.find_star_clumps` computes the batch's catalogue. The members of a
    batch are a ParticleSet of ``snap.stars``' type in the snapshot's order; ``batches`` is a
    generator, so one batch is held at a time. Few stars (< :data:`snapcheck.scale.stars.DRIVER_ROWS`)
    run the passes on the driver's serial loop (no scheduler round trips). ``region``: only the
    stars inside it. ``store``: checkpoints of every pass (:func:`open_store`).

    ``side``: a :func:`~snapcheck.scale.fof.fof_chunk` ``owned_hook`` (the star side's
    :func:`~snapcheck.scale.stars.side_partials`): ``sides`` is then its result for every chunk,
    in chunk order (None where a resumed record has none), else None. Unless the FoF pass keeps the
    held stars' labels (this process, no store), it also records which owned rows belong to the
    groups it keeps, within :func:`candidate_caps`, and the members passes read those rows alone;
    the clump batches are then smaller by what those records take.
    """
    engine = engine_for(plan, plan.fof_type, engine) if plan.fof_type else engine
    threads = threads if engine.threads is None else engine.threads
    stars = snap.stars
    select, keys = formed_selection(stars, include_initial, region, plan.box)
    boundary = boundary_cells(plan)
    # held stars on this process (snapcheck.scale.held): the FoF pass keeps each chunk's owned labels
    # (16 bytes a star, in the batches' budget) so that the members passes need not run it again
    keep_labels = store is None and not engine.distributed and stars_are_held(plan)
    caps = None if keep_labels else candidate_caps(plan)
    results = _map_recorded(engine, store, "fof", pack_fof, unpack_fof, plan,
                            partial(_fof_pass, plan, boundary, select, keys, threads, int(min_members),
                                    members=keep_labels, side=side, caps=caps), plan.chunks,
                            progress=progress,
                            desc="FoF chunks")
    owned_labels = {r.chunk: (r.owned_ids, r.owned_labels) for r in results} if keep_labels else None
    candidates = {r.chunk: (r.candidate_bits, r.candidate_labels) for r in results
                  if r.candidate_bits is not None} if caps is not None else None
    kept_bytes = 0 if not candidates else sum(b.nbytes + lab.nbytes for b, lab in candidates.values())
    sides = None
    if side is not None:
        by_chunk = {r.chunk: r.side for r in results}
        sides = [by_chunk.get(c.index) for c in plan.chunks]
    groups = merge_fof(results, min_members=int(min_members), boxsize=plan.box)
    del results
    stored = [k for k in CLUMP_STAR_COLUMNS if k in stars.field_names and k not in stars.derived]
    cap = batch_rows(plan) if cap_rows is None else int(cap_rows)
    cap = max(1, cap - int(kept_bytes // GATHER_BYTES_PER_STAR))  # the candidates stay through the batches

    batch_of = np.full(groups.count.size, -1, np.int64)  # each merged group's batch
    n_batches = 0
    for b, labels in enumerate(member_batches(groups, cap)):
        batch_of[labels] = b
        n_batches = b + 1
    touching = [[] for _ in range(n_batches)]  # the chunks holding members of each batch, found once
    for c in plan.chunks:
        lab = groups.label_of[c.index] if c.index < len(groups.label_of) else np.zeros(0, np.int64)
        for b in np.unique(batch_of[lab[lab >= 0]]):
            touching[b].append(c)

    def batches():
        for b in range(n_batches):
            items = []
            for c in touching[b]:
                lab = groups.label_of[c.index]
                items.append((c, np.where((lab >= 0) & (batch_of[np.maximum(lab, 0)] == b), lab, -1),
                              None if candidates is None else candidates.get(c.index)))
            parts = [p for p in _map_recorded(engine, store, f"members{b}", pack_members, unpack_members, plan,
                                              partial(_members_pass, plan, boundary, select, keys, stored, threads,
                                                      owned_labels=owned_labels),
                                              items, progress=progress, desc="clump members") if p is not None]
            yield _batch_members(stars, stored, parts)

    return groups, batches(), sides


def fused_sides(sides):
    """(sample size, sides) for :func:`~snapcheck.scale.stars.chunked_star_side`'s ``fused``, or None: its own passes then.

    ``sides``: :func:`clump_members`' (None, or one per chunk). None where a chunk has none (a
    resumed record from before they were kept); the sample size is the one every record was kept
    for (a resumed record may be another run's, at another budget), and none (the centre's own
    subsample pass) where they differ.
    """
    if sides is None or any(p is None or "sample_n" not in p for p in sides):
        return None
    kept = {int(p["sample_n"][0]) for p in sides}
    n = kept.pop() if len(kept) == 1 else -1
    return (None if n < 0 else n), sides


def _batch_members(stars, stored, parts) -> tuple:
    """(member stars in the snapshot's order, their (file, row)) from the members pass's chunk parts."""
    if not parts:
        none = stars.select_rows([])
        return stars.with_columns({k: getattr(none, k) for k in stored}), np.zeros((0, 2), np.int64)
    pos = np.concatenate([p["_file_row"] for p in parts])
    order = np.lexsort((pos[:, 1], pos[:, 0]))  # the snapshot's own order
    cols = {}
    for k in stored:
        values, unit = np.concatenate([p[k][0] for p in parts])[order], parts[0][k][1]
        cols[k] = unyt.unyt_array(values, unit) if unit else values
    return stars.with_columns(cols), pos[order]


# ----------------------------------------------------------------------------------------------
# the star stage
class StarStage:
    """Stage "clumps" of a chunked audit, on the gathered stars where they are few, else chunked.

    With the stars gathered (:func:`snapcheck.scale.gathered.can_gather`), :meth:`early` runs the
    in-memory stage on a Dask driver while it waits for the gas chunks (unless the centre needs the
    gas: too few formed stars). :meth:`result` runs what is left. ``how``: ``"gathered"`` or
    ``"chunked"``; ``overlapped_s``: driver seconds spent in :meth:`early` (inside the "density"
    stage's time). ``held``: with the chunked stage, the plan whose star columns are held in
    memory for its passes (:func:`snapcheck.scale.held.hold_stars`), or None.
    """

    def __init__(self, snap, info, engine, options, progress=None, store=None, particle_files=None):
        self.snap, self.info, self.engine, self.options, self.progress = snap, info, engine, options, progress
        self.store, self.particle_files = store, particle_files
        mm = options.min_members
        self.n_min = int(mm) if mm is not None else default_min_members(info.particle_mass_Msun)
        self.how, self.stars, self.done, self.overlapped_s = None, None, None, 0.0
        self.held = None  # the plan whose stars the chunked passes read from memory (snapcheck.scale.held)
        self.worker_held = None  # or the Dask engine whose workers hold their chunks' stars (WorkerHeld)

    @property
    def centre_pc(self):
        """The options' galaxy centre [pc], or None."""
        return None if self.options.centre_pc is None else np.asarray(self.options.centre_pc, float)

    def _decide(self, plan) -> None:
        if self.how is None:
            gather = stars_or_none(self.snap) is not None and can_gather(plan, self.options.region)
            self.how = "gathered" if gather else "chunked"

    def _stage(self, centre_pc, note=None):
        out = gathered_star_stage(self.snap, self.info, self.stars, link_pc=self.options.linking_length_pc,
                                  min_members=self.n_min, centre_pc=centre_pc, workers=self.options.workers,
                                  centre_note=note)
        labels = out[0].labels
        if self.particle_files is not None and labels is not None:  # a label per gathered star
            self.particle_files.save_stars(0, self.stars.file_rows(), labels)
        return out

    def _gather(self, plan):
        """The gathered stars (:func:`gather_stars`), their positions from the plan's snapshot where it holds them.

        :func:`~snapcheck.scale.gathered.hold_star_positions` held them before the plan; the
        gathered set keeps its positions, so the holding is dropped here.
        """
        source = plan.snapshot if plan.snapshot.stars.held_bytes else self.snap
        stars = gather_stars(source, plan, self.options.region)
        release_star_positions(plan)
        return stars

    def decide(self, plan) -> str:
        """How the stage runs on ``plan`` ("gathered" or "chunked"); a chunked one has no use for held star positions."""
        self._decide(plan)
        if self.how != "gathered":
            release_star_positions(plan)
        return self.how

    def early(self, plan) -> None:
        """The gathered stage now, if it needs no chunked pass (called while the driver waits)."""
        self._decide(plan)
        if self.how != "gathered" or self.stars is not None:
            return
        t = time.perf_counter()
        self.stars = self._gather(plan)
        if not needs_gas_centre(self.stars, self.centre_pc):
            self.done = self._stage(self.centre_pc)
        self.overlapped_s += time.perf_counter() - t

    def result(self, plan) -> tuple:
        """(ClumpResult, the star map's function of it), on the audit's (region) ``plan``."""
        self._decide(plan)
        if self.done is not None:
            return self.done
        if self.how == "chunked":
            return self._chunked(plan)
        if self.stars is None:
            self.stars = self._gather(plan)
        centre, note = self.centre_pc, None
        if needs_gas_centre(self.stars, centre):  # the gas centre, by passes over the chunks
            centre, note, _ = chunked_gas_centre(plan, self.engine, region=self.options.region)
        return self._stage(centre, note)

    def star_pass_plan(self, plan) -> tuple:
        """(plan, engine) of the star passes after the stage (the stars per halo): the held plan and this process, if any."""
        if self.held is not None:
            return self.held, SERIAL
        return plan, self.pass_engine

    def _hold(self, plan, stars):
        """The plan with the star columns held (:func:`snapcheck.scale.held.hold_stars`) where its passes run here, else ``plan``.

        Where they run as Dask tasks, each chunk's passes run on one worker, which holds the chunk's
        star columns between them (:class:`snapcheck.scale.held.WorkerHeld`), when they fit.
        """
        if stars is None or "stars" not in plan.table.types:
            return plan
        if engine_for(plan, "stars", self.engine).distributed:
            wh = WorkerHeld(self.engine, plan)
            self.worker_held = wh if wh.fits() else None
            return plan
        self.held = hold_stars(plan, stars, self.options.region)
        return plan if self.held is None else self.held

    @property
    def pass_engine(self):
        """The engine of the chunked star passes (the workers holding their chunks' stars, if they do)."""
        return self.engine if self.worker_held is None else self.worker_held

    def release(self) -> None:
        """Drop the star columns held for the passes (here and on the workers)."""
        release(self.held)
        if self.worker_held is not None:
            self.worker_held.release()

    def _fof(self, plan, stars, region, sel):
        """(batches, sides) of :func:`clump_members`: its FoF pass now, with the star side's partials for ``sel``."""
        cap = batch_rows(batch_budget(plan))  # less what the held stars take
        if self.engine.distributed:  # the catalogue runs on the driver: within the room its workers' limit leaves it
            cap = min(cap, driver_batch_rows(plan, self.engine))
        n = sample_size(plan)
        _, batches, sides = clump_members(self.snap, plan, self.pass_engine, min_members=self.n_min,
                                          include_initial=not has_birth_times(stars), threads=self.options.workers,
                                          region=region, progress=self.progress, store=self.store, cap_rows=cap,
                                          side=partial(side_partials, sel, plan.box, n))
        return batches, fused_sides(sides)

    def _batched(self, catalogue, batches):
        """The clump stage batch by batch of whole clumps (:mod:`snapcheck.scale.batches`), or None without clumps."""
        first, tables, firsts = None, [], []
        for b, (members, rows) in enumerate(batches):
            result = catalogue(members=members)
            if first is None:
                first = result
            tables.append(result.table)
            firsts.append(first_members(result.labels, rows, len(result.table)))
            if self.particle_files is not None:
                self.particle_files.save_stars(b, rows, result.labels)
        if first is None:
            return None
        table, maps = combine_batches(tables, firsts)
        if self.particle_files is not None:
            self.particle_files.renumber_stars(maps)
        return dataclasses.replace(first, table=table, labels=None)

    def _chunked(self, plan) -> tuple:
        """The counts and galaxy centre as per-chunk reductions, the clumps by a FoF across the chunks."""
        snap, region = self.snap, self.options.region
        stars = stars_or_none(snap)
        plan = self._hold(plan, stars)  # the star columns read once, when few (the same arrays as from the files)
        fof_stars = stars is not None and plan.fof_type == "stars"
        batches, fused, sel = None, None, None
        if fof_stars:  # the FoF pass first: it also gives the counts and the centre's subsample (no passes of their own)
            sel = star_selection(stars, region)
            batches, fused = self._fof(plan, stars, region, sel)
        side = chunked_star_side(snap, plan, self.pass_engine, centre_pc=self.centre_pc, region=region,
                                 selection=sel, fused=fused)
        fused = None  # the subsample superset, no longer needed: not held through the clump batches
        catalogue = partial(find_star_clumps, snap, linking_length_pc=self.options.linking_length_pc,
                            min_members=self.n_min, centre_pc=side["centre_pc"], gas_context=self.info.resolution,
                            workers=self.options.workers, star_counts=(side["n_stars"], side["n_formed"], side["note"]))
        if not fof_stars:
            clumps = catalogue(members=None)
        else:  # no clump at all: the stage's result on no member
            clumps = self._batched(catalogue, batches) or catalogue(members=_batch_members(stars, [], [])[0])
        velocities = stars is not None and "velocities" in stars.field_names

        def star_map(result):  # the last star pass (after the stars per halo): the held columns go after it
            try:
                if not side["n_stars"] or side["selection"] is None:
                    return empty_star_map(), ()
                return chunked_star_map(plan, side["selection"], result.centre_pc, result.table, self.pass_engine,
                                        velocities=velocities)
            finally:
                self.release()

        return clumps, star_map


DRIVER_BATCH_FLOOR = 0.125
"""A Dask driver's clump batches hold at least this share of the chunk budget's member stars, however
little room its workers' limit leaves it (:func:`driver_batch_rows`)."""


def driver_batch_rows(plan, engine) -> int:
    """Member stars per clump batch on a Dask driver: within what the workers' limit leaves the driver now.

    The driver gathers and catalogues each batch (:data:`~snapcheck.scale.gathered.GATHER_BYTES_PER_STAR`
    a member); its room is the engine's share of the limit (``engine.plan_limit``, 85 % of a worker's)
    less the driver's resident memory, at least :data:`DRIVER_BATCH_FLOOR` of the chunk budget. At 1e8
    gas the driver held 0.77 GB before the clump stage and peaked at 1.41 GB in it with batches of the
    whole chunk budget (docs/scale.md, "Seventh pass (Dask)").
    """
    room = int(engine.plan_limit(int(plan.memory_limit))) - resident_bytes()
    room = max(room, int(DRIVER_BATCH_FLOOR * plan.chunk_budget))
    return max(1, int(room // GATHER_BYTES_PER_STAR))


# ----------------------------------------------------------------------------------------------
# the runner
def run_chunked(snap, info, options, engine=SERIAL, *, clock, progress=None) -> RunResult:
    """Audit one snapshot's gas in chunks on ``engine`` and its stars by :class:`StarStage`.

    ``clock.done(stage)`` marks the end of stages "read" (the plan), "density" (read, density and
    zones of every chunk) and "zones"; the star stage runs before the result is returned (its time
    is the "clumps" stage of ``finish``).

    Raises
    ------
    SnapshotError
        No gas particle (in the region).
    """
    region = options.region
    default = DEFAULT_WORKER_MEMORY if engine.distributed else DEFAULT_MEMORY_BUDGET
    session = Session(engine, limit=options.memory_limit or parse_memory(default), scope=options.memory_scope,
                      max_readers=options.max_readers)  # peak memory and reads of every process
    store = open_store(snap, info, options)
    rows = None
    if options.particles_dir is not None:
        rows = ParticleFiles(snap, options.particles_dir, pieces=None if store is None else store.directory,
                             key=store.run_key if store is not None else "rows")
    star_stage = StarStage(snap, info, engine, options, progress=progress, store=store, particle_files=rows)
    # a Dask driver loads the clump stage's kernels while a worker measures the bytes per particle;
    # the stage itself then runs while the workers solve the gas chunks
    plan = plan_audit(snap, options, engine, while_measuring=lambda _plan: warm_driver())
    stars_held = plan.snapshot.stars.held_bytes if "stars" in plan.table.types else 0  # the gathered stage's
    try:
        clock.done("read")  # the plan (cell table, memory measurement); the gas is read inside the chunks
        stage_peaks = {"plan": stage_peak()}  # this process's peak per stage, for summary.json
        partials, run, haloes = chunked_gas_partials(snap, info, plan, options, engine, progress=progress,
                                                     while_waiting=lambda: star_stage.early(plan), store=store,
                                                     rows=rows)
        stage_peaks["gas chunks"] = stage_peak()
        held = {"positions_held_bytes": plan.held_bytes - plan.h_held_bytes,
                "smoothing_lengths_held_bytes": plan.h_held_bytes, "star_positions_held_bytes": stars_held}
        release_positions(plan)  # the gas columns held for the gas chunks (split positions, h): no star pass reads them
        star_stage.decide(plan)  # held star positions stay only for a gathered stage that has not gathered yet
        if partials.count == 0:
            raise SnapshotError(info.filename, "no gas particles"
                                + (f" in the region {region.describe()}{where_gas(snap)}" if region else "")
                                + "; the audit needs gas")
        clock.done("density")
        clock.timings["zones"] = 0.0
        clock.report("zones")
        where = f", region {region.describe()}" if region else ""
        notes = (*density_notes(snap, fixed_h=False), *stage_notes(options.quick, partials.nonconverged_count),
                 f"gas stages run in {run['chunks']} chunk{'s' if run['chunks'] != 1 else ''}"
                 f" on the {run['engine']} engine"
                 + (f" ({run['workers']} workers)" if engine.distributed else "") + where
                 + f"; h-rho tolerance {options.density_tolerance:g}")
        engine_entry = {"engine": run["engine"], "chunks": run["chunks"], "workers": run["workers"],
                        "region": region.describe() if region else None, "density_tolerance": options.density_tolerance,
                        "memory_limit_bytes": run["memory_limit_bytes"], "cell_source": run["cell_source"],
                        "redone": run["redone"], "largest_chunk_read": run["largest_chunk_read"],
                        "chunk_density_s": round(run["chunk_density_s"], 4),
                        "chunk_zones_s": round(run["chunk_zones_s"], 4),
                        "chunks_resumed": run["chunks_resumed"], "chunks_computed": run["chunks_computed"]}
        clumps, star_map = star_stage.result(plan)
        stage_peaks["clumps"] = stage_peak()
        engine_entry["driver_peak_rss_by_stage"] = stage_peaks
        engine_entry["star_stage"] = star_stage.how
        engine_entry["clumps_overlapped_s"] = round(star_stage.overlapped_s, 4)
        engine_entry["star_columns_held_bytes"] = (0 if star_stage.held is None
                                                   else star_stage.held.snapshot.stars.held_bytes)
        if star_stage.worker_held is not None:  # each worker's chunks' star columns, held for their passes
            engine_entry["star_columns_held_worker_bytes"] = engine.everywhere(worker_held_bytes)["workers"]
        star_plan, star_engine = star_stage.star_pass_plan(plan)
        halo_stars = None if options.halo_catalogue is None else partial(chunked_halo_stars, snap, info, star_plan,
                                                                         options, star_engine)
        engine_entry.update(plan_record(plan), **held)

        def close() -> dict:  # after the star map and the stars per halo: their passes count in the peaks and reads
            stage_peaks["star map and haloes"] = stage_peak()
            try:
                return session.finish()
            finally:
                remove_scratch(plan.table)  # a binning pass's row-to-cell files: nothing reads the cells any more

        return RunResult(info=info, partials=partials, notes=notes, engine=engine_entry, clumps=clumps,
                         star_map=star_map, haloes=haloes, halo_stars=halo_stars, particle_files=rows,
                         particle_chunks=tuple(c.index for c in plan.chunks), close=close)
    except BaseException:  # nothing reads the cells of a failed audit: a binning pass's files go now
        remove_scratch(plan.table)
        raise


def where_gas(snap) -> str:
    """Where the gas is, for a region that holds none: the physical box at this output (and a, z)."""
    box = snap.box_pc
    if box is None:
        return ""
    side = ", ".join(f"{float(v) / 1e3:.6g}" for v in np.unique(box))
    when = f" at z = {snap.redshift:.4g} (a = {snap.scale_factor:.4g})" if snap.redshift is not None else ""
    hint = "; a comoving position needs a comoving unit (cMpc, ckpc, cMpc/h)" if snap.redshift is not None else ""
    return f" (the particles fill the periodic box [0, {side}] kpc physical{when}{hint})"


# ----------------------------------------------------------------------------------------------
# the stars per halo
def _halo_star_chunk(plan, info, options, clumps, chunk):
    cat = options.halo_catalogue
    e = quantum_of(info)
    rows = owned_rows(plan, chunk, "stars")
    if len(rows) == 0:
        return HaloStarPartials.empty(len(cat), e)
    got = read_arrays(plan.snapshot, "stars", ["coordinates", "masses"], rows)
    x, m = got["coordinates"], got["masses"]
    labels = cat.labels(plan.snapshot, "stars", rows, coordinates_pc=x)
    if options.region is not None:
        keep = options.region.contains(x, plan.box)
        x, m, labels = x[keep], m[keep], labels[keep]
    return halo_star_partials(labels, len(cat), m, x, clumps, plan.box, exponent=e)


def chunked_halo_stars(snap, info, plan, options, engine, clumps) -> HaloStarPartials:
    """The per-halo star partials as one pass over the star chunks, after the clump stage (its clumps' votes).

    Per chunk: the owned stars (inside the region), their halo labels, masses and the stars within
    each clump's extent (:func:`snapcheck.stages.haloes.halo_star_partials`); summed exactly, as in memory.
    """
    cat = options.halo_catalogue
    if stars_or_none(snap) is None or "stars" not in plan.table.types:
        return HaloStarPartials.empty(len(cat), quantum_of(info))
    parts = engine.map(PlanTask(partial(_halo_star_chunk, plan, info, options, clumps)), plan.chunks, progress=None,
                       desc="haloes: star chunks")
    return sum(parts, HaloStarPartials.empty(len(cat), quantum_of(info)))
