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
from functools import partial

import numpy as np
import unyt

from .engines import engine_name, map_chunks
from .ghosts import read_owned

__all__ = ["gas_chunk", "chunked_gas_partials", "GAS_STAGE_COLUMNS"]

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


def gas_chunk(plan, info, condition_ii: str, h_min_pc: float, tolerance: float, workers, region, chunk):
    """Stages read, density and zones for the owned gas of one chunk -> (GasPartials, stats dict).

    ``region``: a :class:`snapcheck.scale.Region` (owned particles outside it are dropped after
    the solve, so their neighbours are the whole snapshot's) or None.
    """
    from ..stages import DensitySolve, GasPartials, read_gas
    from ..stages.gas import chunk_partials
    from ..units import X_H, density_to_nH
    from .density import solve_chunk

    t0 = time.perf_counter()
    d = solve_chunk(plan, chunk, h_min=h_min_pc, workers=workers, tolerance=tolerance)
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
    part = chunk_partials(info, gas, DensitySolve(nH, np.asarray(conv, bool)), condition_ii)
    stats["zones_s"] = time.perf_counter() - t1
    return part, stats


def chunked_gas_partials(snap, info, *, plan, engine=None, condition_ii: str = "fit", h_min_pc: float = 0.0,
                         tolerance: float = 1e-4, workers=None, region=None, progress=None) -> tuple:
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
    """
    from ..stages import GasPartials

    if engine is not None and engine != "serial" and workers is None:
        workers = 1
    fn = partial(gas_chunk, plan, info, condition_ii, float(h_min_pc), float(tolerance), workers, region)
    out = map_chunks(fn, plan.chunks, engine, progress=progress, desc="gas chunks")
    parts = [p for p, _ in out]
    stats = [s for _, s in out]
    run = {"engine": "serial" if engine is None or engine == "serial" else "dask",
           "engine_description": engine_name(engine), "chunks": len(plan.chunks),
           "workers": 1 if engine is None or engine == "serial" else _n_workers(engine),
           "cell_source": plan.summary().get("cell_source"), "memory_limit_bytes": int(plan.memory_limit),
           "bytes_per_particle": float(plan.bytes_per_particle),
           "largest_chunk_read": max((s["read"] for s in stats), default=0),
           "redone": int(sum(s["redone"] for s in stats)),
           "chunk_density_s": float(sum(s["density_s"] for s in stats)),
           "chunk_zones_s": float(sum(s["zones_s"] for s in stats))}
    return GasPartials.combine(parts) if parts else GasPartials.empty(), run


def _n_workers(client) -> int:
    try:
        return len(client.scheduler_info().get("workers", {}))
    except Exception:  # noqa: BLE001 - a report number only
        return 0
