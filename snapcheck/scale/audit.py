"""The audit's gas stages per chunk: read, density, zones -> one additive GasPartials per chunk.

:func:`chunked_gas_partials` plans the chunks (or takes a plan), runs :func:`gas_chunk` on each with
:func:`snapcheck.scale.map_chunks` (serial loop or Dask) and sums the partials with
``GasPartials.combine``. Per chunk: the density of the owned gas (:func:`solve_chunk`, ghosts
included), the owned rows' stored columns (:func:`read_owned`) turned into the stage inputs by the
snapshot's own derivations (``ParticleSet.with_columns`` + :func:`snapcheck.stages.read_gas`, so
T and n_H are derived exactly as for the in-memory audit), and
:func:`snapcheck.stages.gas.chunk_partials`. Only the partials (fixed-grid histograms and sums)
leave a chunk.
"""

from __future__ import annotations

import time
from functools import cache, partial

import numpy as np
import unyt

from .engines import engine_name, map_chunks, n_workers
from .ghosts import read_owned

__all__ = ["GAS_STAGE_COLUMNS", "CLUMP_STAR_COLUMNS", "chunked_gas_partials", "clump_members", "formed_selection",
           "gas_chunk", "warm_driver"]

GAS_STAGE_COLUMNS = ("masses", "densities", "nH", "temperatures", "smoothing_lengths", "kernel_support",
                     "internal_energies", "electron_abundances", "smoothed_element_abundance_hydrogen",
                     "element_abundance_hydrogen", "element_mass_fractions", "metallicities")
"""Stored gas columns the read stage may need (masses, n_H, T, h and what T and n_H derive from)."""

_OPEN: dict = {}


def _snapshot(path: str):
    """The snapshot opened once per process (a Dask worker opens it on its first chunk)."""
    snap = _OPEN.get(path)
    if snap is None:
        from ..io import open as open_snapshot

        snap = _OPEN[path] = open_snapshot(path)
    return snap


def at_h_min_rows(h_min_pc: float, stored_h_pc):
    """The owned rows whose stored h is at the snapshot's h_min (:func:`snapcheck.stages.read.at_h_min_mask`)."""
    from ..stages.read import at_h_min_mask

    return at_h_min_mask(stored_h_pc, h_min_pc)


def gas_chunk(plan, info, condition_ii: str, h_min_pc: float, tolerance: float, workers, region, chunk, quick=False):
    """Stages read, density and zones for the owned gas of one chunk -> (GasPartials, stats dict).

    ``region``: a :class:`snapcheck.scale.Region` (owned particles outside it are dropped after
    the solve, so their neighbours are the whole snapshot's) or None. ``quick``: solve only the
    particles at h_min, the others keep their stored n_H (as the in-memory ``quick=True``).
    """
    from ..stages import DensitySolve, GasPartials, read_gas
    from ..stages.gas import chunk_partials
    from ..units import X_H, density_to_nH
    from .density import solve_chunk

    t0 = time.perf_counter()
    select = partial(at_h_min_rows, info.h_min_pc) if quick else None
    d = solve_chunk(plan, chunk, h_min=h_min_pc, workers=workers, tolerance=tolerance, select=select)
    t1 = time.perf_counter()
    stats = {"owned": int(d.particle_ids.size), "read": int(d.n_read), "redone": int(d.redone), "density_s": t1 - t0}
    if d.particle_ids.size == 0:
        stats["zones_s"] = time.perf_counter() - t1
        return GasPartials.empty(), stats
    snap = _snapshot(plan.source.path)
    gas_set = snap.gas
    stored = [n for n in GAS_STAGE_COLUMNS if n in gas_set.field_names and n not in gas_set.derived]
    keys = list(dict.fromkeys(stored + (["coordinates"] if region is not None else [])))
    cols = read_owned(plan, chunk, "gas", keys)
    keep = None
    if region is not None:
        keep = region.contains(np.asarray(cols["coordinates"].to_value("kpc")), plan.source.box)
        cols = {k: v[keep] for k, v in cols.items()}
        stats["owned"] = int(keep.sum())
        if not keep.any():
            stats["zones_s"] = time.perf_counter() - t1
            return GasPartials.empty(), stats
    gas = read_gas(gas_set.with_columns(cols), info.h_min_pc, filename=info.filename)
    x_h = getattr(snap, "hydrogen_mass_fraction", None) or X_H  # as snapcheck.sph.recompute_density
    rho, conv = d.densities, d.converged
    if keep is not None:
        rho, conv = rho[keep], conv[keep]
    nH = np.asarray(density_to_nH(unyt.unyt_array(rho, "Msun/pc**3"), X_H=x_h).to_value("cm**-3"), np.float64)
    if quick:  # as stages.density.recompute: the stored n_H where not recomputed
        nH = np.where(np.isfinite(nH) & gas.at_h_min, nH, gas.nH_stored)
    part = chunk_partials(info, gas, DensitySolve(nH, np.asarray(conv, bool), bool(quick)), condition_ii)
    stats["zones_s"] = time.perf_counter() - t1
    return part, stats


@cache
def warm_driver() -> None:
    """Import the clump stage's modules and load numba's FoF kernel in this process (once).

    A Dask audit's driver runs no density solve, but its clump stage runs FoF (about 0.5 s of
    imports and cache loading on the 2-core test machine); it does so while it waits: for a
    worker's bytes-per-particle measurement, or once the gas chunk tasks are submitted.
    """
    from ..clumps import (
        catalogue,  # noqa: F401 - the clump stage's imports
        fof,
    )
    from . import stars  # noqa: F401

    x = np.random.default_rng(0).random((300, 3))
    fof(x, 0.05, boxsize=1.0, workers=1)
    fof(x, 0.05, boxsize=None, min_members=2)


def chunked_gas_partials(snap, info, *, plan, engine=None, condition_ii: str = "fit", h_min_pc: float = 0.0,
                         tolerance: float = 1e-4, workers=None, region=None, progress=None, quick=False,
                         while_waiting=None) -> tuple:
    """(combined GasPartials, run description) of the gas stages over every chunk of ``plan``.

    Parameters
    ----------
    snap : Snapshot
        Opened by path (workers reopen ``plan.source.path``).
    info : SnapshotInfo
    plan : ChunkPlan
    engine : None, "serial", or distributed.Client
    condition_ii : str
    h_min_pc : float
        Minimum smoothing length of the recomputation [pc].
    tolerance : float
        h-solve tolerance.
    workers : int, optional
        Numba threads per chunk (1 on Dask).
    region : Region, optional
    progress : bool, optional
        tqdm bar over chunks (None: when stderr is a terminal).
    quick : bool
        Solve only the particles at h_min (:func:`gas_chunk`).
    while_waiting : callable, optional
        Dask: driver work to run while the workers solve the chunks (after :func:`warm_driver`);
        the serial loop does not call it.
    """
    from ..stages import GasPartials

    if engine is not None and engine != "serial" and workers is None:
        workers = 1
    fn = partial(gas_chunk, plan, info, condition_ii, float(h_min_pc), float(tolerance), workers, region,
                 quick=bool(quick))
    def on_driver():  # the driver idles while the workers solve; once they have their tasks (a thread
        # loading numba's kernels would hold the GIL while the driver sends them); cheap when done
        warm_driver()
        if while_waiting is not None:
            while_waiting()

    out = map_chunks(fn, plan.chunks, engine, progress=progress, desc="gas chunks", while_waiting=on_driver)
    parts = [p for p, _ in out]
    stats = [s for _, s in out]
    run = {"engine": "serial" if engine is None or engine == "serial" else "dask",
           "engine_description": engine_name(engine), "chunks": len(plan.chunks),
           "workers": n_workers(engine),
           "cell_source": plan.summary().get("cell_source"), "memory_limit_bytes": int(plan.memory_limit),
           "bytes_per_particle": float(plan.bytes_per_particle),
           "largest_chunk_read": max((s["read"] for s in stats), default=0),
           "redone": int(sum(s["redone"] for s in stats)),
           "chunk_density_s": float(sum(s["density_s"] for s in stats)),
           "chunk_zones_s": float(sum(s["zones_s"] for s in stats))}
    return GasPartials.combine(parts) if parts else GasPartials.empty(), run


CLUMP_STAR_COLUMNS = ("coordinates", "masses", "particle_ids", "birth_times", "birth_scale_factors",
                      "birth_densities", "birth_temperatures")
"""Stored star columns the clump catalogue uses (:func:`snapcheck.clumps.find_clumps`)."""


def formed_selection(stars, include_initial: bool, region=None, box=None):
    """(select function for :func:`fof_chunk`, its keys): the stars formed during the run (birth > 0).

    The rule of :func:`snapcheck.clumps.select_formed_stars` with its default ``formed_after``: a
    birth time (or scale factor) > 0; every star when ``include_initial``. With a ``region``
    (and the periodic ``box``, kpc), only the stars inside it, as the gathered star stage.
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


def _fof_pass(plan, boundary, select, keys, workers, chunk):
    from .fof import fof_chunk

    return fof_chunk(plan, chunk, boundary[chunk.index], workers=workers, select=select, select_keys=keys)


def _members_pass(plan, boundary, select, keys, stored, workers, item):
    from .fof import fof_chunk

    chunk, label_of = item
    if not (label_of >= 0).any():
        return None
    r = fof_chunk(plan, chunk, boundary[chunk.index], members=True, workers=workers, select=select, select_keys=keys)
    member_ids = r.owned_ids[label_of[r.owned_labels] >= 0]
    if member_ids.size == 0:
        return None
    cols = read_owned(plan, chunk, "stars", stored)
    keep = np.isin(np.asarray(cols["particle_ids"]), member_ids)
    # plain arrays and unit strings: Dask's array serialisation drops ndarray subclasses (unyt)
    out = {k: (np.asarray(v)[keep], str(getattr(v, "units", ""))) for k, v in cols.items()}
    out["_file_row"] = owned_file_rows(plan, chunk, "stars")[keep]
    return out


def owned_file_rows(plan, chunk, ptype: str) -> np.ndarray:
    """(file index, row) of each owned row of ``chunk``, in the order :func:`read_owned` reads them, shape (n, 2).

    Sorting gathered rows by it restores the snapshot's own particle order (member files in
    order, as a virtual file concatenates them), so order-dependent tie-breaks are the in-memory ones.
    """
    tc = plan.table.types[ptype]
    cells = np.asarray(chunk.cells, dtype=np.int64)
    parts = []
    if tc.files is not None:
        for f, a, b in tc.ranges(cells):
            rows = np.arange(a, b, dtype=np.int64)
            parts.append(np.stack([np.full(rows.size, f, np.int64), rows], axis=1))
    else:
        wanted = np.zeros(plan.table.ncells, bool)
        wanted[cells] = True
        for f, path in enumerate(tc.cell_files):
            if not tc.present[f, cells].any():
                continue
            rows = np.flatnonzero(wanted[np.load(path, mmap_mode="r")])
            parts.append(np.stack([np.full(rows.size, f, np.int64), rows], axis=1))
    return np.concatenate(parts) if parts else np.zeros((0, 2), np.int64)


def clump_members(snap, plan, engine=None, *, min_members: int, include_initial: bool, workers=None, progress=None,
                  region=None):
    """The clump member stars (a ParticleSet of ``snap.stars``' type), by a FoF across the chunks.

    Two passes over the chunks: local FoF with a ghost layer of one linking length, merged by
    particle ID (:func:`snapcheck.scale.merge_fof`, groups of at least ``min_members`` formed
    stars); then each chunk returns the stored columns of its owned members of those groups only
    (few particles), from which :func:`snapcheck.stages.find_star_clumps` computes the catalogue.
    On Dask, snapshots with fewer than :data:`snapcheck.scale.stars.DRIVER_ROWS` stars run both
    passes on the driver, chunk by chunk. ``region``: only the stars inside it.
    """
    from .fof import boundary_cells, merge_fof
    from .stars import engine_for

    # few stars (< stars.DRIVER_ROWS in the plan's chunks): both passes on the driver's serial loop,
    # no scheduler round trips (the star side does the same)
    engine = engine_for(plan, plan.fof_type, engine) if plan.fof_type else engine
    if engine is not None and engine != "serial" and workers is None:
        workers = 1
    stars = snap.stars
    select, keys = formed_selection(stars, include_initial, region, plan.source.box)
    boundary = boundary_cells(plan)
    results = map_chunks(partial(_fof_pass, plan, boundary, select, keys, workers), plan.chunks, engine,
                         progress=progress, desc="FoF chunks")
    groups = merge_fof(results, min_members=int(min_members), boxsize=plan.source.box)
    stored = [k for k in CLUMP_STAR_COLUMNS if k in stars.field_names and k not in stars.derived]
    items = [(c, groups.label_of[c.index] if c.index < len(groups.label_of) else np.zeros(0, np.int64))
             for c in plan.chunks]
    parts = [p for p in map_chunks(partial(_members_pass, plan, boundary, select, keys, stored, workers), items,
                                   engine, progress=progress, desc="clump members") if p is not None]
    if parts:
        pos = np.concatenate([p["_file_row"] for p in parts])
        order = np.lexsort((pos[:, 1], pos[:, 0]))  # the snapshot's own order
        cols = {}
        for k in stored:
            values, unit = np.concatenate([p[k][0] for p in parts])[order], parts[0][k][1]
            cols[k] = unyt.unyt_array(values, unit) if unit else values
    else:
        cols = {k: v[:0] for k, v in read_owned(plan, plan.chunks[0], "stars", stored).items()} if plan.chunks else {}
    return stars.with_columns(cols), groups
