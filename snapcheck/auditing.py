"""Audit snapshots for artificial clumping: Snapshot(s) -> :class:`AuditResult`.

:func:`audit` is the orchestrator of the audit of Ploeckinger et al. (2023), sec. 4. Each stage
is a function of :mod:`snapcheck.stages` that takes what it needs and returns a small frozen
result; :class:`SnapshotAudit` is made of those results:

=================  =========================================  ===========================
stage              function                                   result
=================  =========================================  ===========================
read               :func:`stages.read.read_info`, ``read_gas``  SnapshotInfo, GasColumns
density            :func:`stages.density.recompute`           DensitySolve
zones              :func:`stages.gas.gas_partials`            GasPartials (additive)
clumps             :func:`stages.clumps.find_star_clumps`     ClumpResult
recommendations    :func:`stages.recommend.recommend`         Recommendations
figures            :func:`stages.figure_data.figure_data`     FigureData
verdict            :func:`stages.verdict.judge`               Verdict
=================  =========================================  ===========================

The gas stage's result adds up over disjoint sets of particles (``GasPartials.combine``): the
in-memory audit computes it once over all particles, a chunked audit combines per-chunk partials
and gets the same numbers (docs/architecture.md). Everything the report shows is computed here;
:mod:`snapcheck.report` only draws it.

References
----------
Ploeckinger, S., Nobels, F. S. J., Schaller, M., & Schaye, J. (2023), MNRAS 528, 2930,
"Resolution criteria to avoid artificial clumping in Lagrangian hydrodynamic simulations with a
multi-phase interstellar medium".
"""

from __future__ import annotations

import os
import time as _time
import types
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import pandas as pd
import unyt

from . import __version__
from .criteria import zones as crit_zones
from .criteria.zones import CONDITION_II
from .errors import InvalidParameterError, MissingResolutionError, SnapshotError
from .stages import (
    ClumpResult,
    GasArrays,
    GasPartials,
    SnapshotAudit,
    SnapshotInfo,
    default_min_members,
    figure_data,
    find_star_clumps,
    judge,
    read_gas,
    read_info,
    recommend,
    recompute,
)
from .stages.clumps import REFERENCE_MIN_MEMBERS, REFERENCE_PARTICLE_MASS_MSUN
from .stages.density import DEFAULT_TOLERANCE, QUICK_NOTE
from .stages.figure_data import JEANS_LINE_PARTICLES, STAR_MAP_RADIUS_PC
from .stages.gas import chunk_partials, zone_method
from .stages.read import temperature_note
from .stages.recommend import DEFAULT_N_SIM_MAX_CM3
from .stages.result import same_resolution
from .stages.text import jsonable
from .stages.verdict import ZONE_FLAG_PARTICLES
from .units import AT_H_MIN_RTOL, to_internal

__all__ = ["audit", "open_all", "finish_audit", "AuditResult", "SnapshotAudit", "default_min_members",
           "ZONE_FLAG_PARTICLES", "CONDITION_II", "DEFAULT_N_SIM_MAX_CM3"]

# re-exported for code written against snapcheck 0.1 (each has one home, named in its import above)
_REEXPORTED = (REFERENCE_MIN_MEMBERS, REFERENCE_PARTICLE_MASS_MSUN, JEANS_LINE_PARTICLES, STAR_MAP_RADIUS_PC,
               AT_H_MIN_RTOL)

DEFAULT_DENSITY_TOLERANCE = DEFAULT_TOLERANCE
"""Relative tolerance of the audit's h-rho solve (in memory and per chunk), 1e-10: tight enough that a
chunked audit equals the in-memory one to rounding; SWIFT's own is 1e-4 (docs/scale.md)."""
IN_MEMORY_BYTES_PER_GAS = 370
"""Measured growth of the in-memory audit's peak memory per gas particle (issue 13, snapcheck 0.1)."""
DEFAULT_MEMORY_BUDGET = 8_000_000_000
"""Snapshots whose estimated in-memory audit exceeds this (about 2e7 gas particles) run chunked at it."""

MEMORY_SCOPES = ("audit", "process")
"""What ``memory_limit`` bounds on the serial loop: the memory the audit adds, or the whole process."""

STAGES = ("read", "density", "zones", "clumps", "recommendations", "figures")
"""The timed stages of one snapshot, in order (the verdict is instantaneous)."""


class AuditResult:
    """The audit of one or several snapshots, ready to be written as a report.

    Attributes
    ----------
    snapshots : list of SnapshotAudit
        One entry per audited snapshot, in the order given.
    summary : dict
        The content of summary.json: ``{"snapcheck_version", "verdict", "status", "snapshots": [...]}``.
    tables : dict of pandas.DataFrame
        ``"snapshots"`` (one row per snapshot, the comparison table), ``"zones"`` and
        ``"clumps"`` (with a ``snapshot`` column).
    figures : dict of matplotlib.figure.Figure
        The report's figures, drawn on first access by :mod:`snapcheck.report.figures`.
    same_run : bool
        Whether the snapshots look like outputs of one run (same code, same resolution
        parameters, distinct times; the gas count may fall as stars form): the report then adds a time series.
    """

    def __init__(self, snapshots: Sequence[SnapshotAudit], *, settings: dict | None = None):
        self.snapshots = list(snapshots)
        self.settings = dict(settings or {})
        self._figures = None

    # --- numbers -------------------------------------------------------------------------
    @property
    def flagged(self) -> bool:
        """Whether any snapshot has gas in the runaway collapse zone above the flag threshold."""
        return any(s.flagged for s in self.snapshots)

    @property
    def undetermined(self) -> bool:
        """Whether the audit could not judge at least one snapshot (too few gas particles, unconverged densities)."""
        return any(s.undetermined for s in self.snapshots)

    @property
    def status(self) -> str:
        """``"undetermined"`` if any snapshot is, else ``"flagged"`` if any is, else ``"ok"``."""
        return "undetermined" if self.undetermined else "flagged" if self.flagged else "ok"

    @property
    def verdict(self) -> str:
        """One sentence for the whole report."""
        snaps = self.snapshots
        if len(snaps) == 1:
            return snaps[0].verdict
        unsure = [s for s in snaps if s.undetermined]
        bad = [s for s in snaps if s.flagged]
        head = ""
        if unsure:
            head = (f"The audit cannot judge {len(unsure)} of {len(snaps)} snapshots ("
                    + "; ".join(f"{s.name}: {', '.join(s.undetermined_reasons)}" for s in unsure) + "). ")
        if not bad:
            judged = len(snaps) - len(unsure)
            if not judged:
                return head.strip()
            return head + (f"None of the {judged} judged snapshots has gas in the runaway collapse zone: "
                           "h_min is small enough in every one.")
        worst = max(bad, key=lambda s: s.zone_mass_recomputed_Msun)
        return head + (f"{len(bad)} of {len(snaps)} snapshots have gas in the runaway collapse zone; "
                       f"worst: {worst.name}: {worst.verdict}")

    @property
    def same_run(self) -> bool:
        """True when the snapshots are several outputs of one run (see the class docstring)."""
        if len(self.snapshots) < 2:
            return False
        first = self.snapshots[0]
        times = [s.time_Myr for s in self.snapshots]
        if any(t is None for t in times) or len(set(times)) != len(times):
            return False
        return all(s.code == first.code and s.gas_count > 0 and same_resolution(s, first) for s in self.snapshots[1:])

    @property
    def summary(self) -> dict:
        """The summary.json document."""
        return {
            "snapcheck_version": __version__,
            "verdict": self.verdict,
            "status": self.status,
            "flagged": self.flagged,
            "undetermined": self.undetermined,
            "same_run": self.same_run,
            "settings": {k: jsonable(v) for k, v in self.settings.items()},
            "snapshots": [s.summary() for s in self.snapshots],
        }

    @property
    def tables(self) -> dict:
        """The report's tables as DataFrames: ``snapshots``, ``zones``, ``clumps``."""
        rows = [_table_row(s) for s in self.snapshots]
        zones = [z.assign(snapshot=s.name)[["snapshot", *z.columns]] for s in self.snapshots for z in [s.zones]]
        clumps = [c.assign(snapshot=s.name)[["snapshot", *c.columns]] for s in self.snapshots for c in [s.clumps]]
        return {
            "snapshots": pd.DataFrame(rows),
            "zones": pd.concat(zones, ignore_index=True) if zones else pd.DataFrame(),
            "clumps": pd.concat(clumps, ignore_index=True) if clumps else pd.DataFrame(),
        }

    # --- drawing and writing (delegated to snapcheck.report) ---------------------------------
    @property
    def figures(self) -> dict:
        """The report's figures (matplotlib Figures by name), drawn once on first access."""
        if self._figures is None:
            from .report.figures import make_figures

            self._figures = make_figures(self)
        return self._figures

    def write_report(self, directory, *, json_target: str | None = None) -> Path:
        """Write index.html, summary.json, clumps.csv, zones.csv, snapshots.csv and figures/*.png to ``directory``.

        Parameters
        ----------
        directory : str or os.PathLike
            Created if needed. Files are written to a temporary sibling first and moved in at
            the end, so a failure leaves nothing half-written.
        json_target : str, optional
            Also write summary.json here (``"-"`` for stdout).

        Returns
        -------
        pathlib.Path
            The path of index.html.
        """
        from .report import write_report

        return write_report(self, directory, json_target=json_target)

    def __repr__(self) -> str:
        return f"AuditResult({len(self.snapshots)} snapshot(s), status={self.status!r}, verdict={self.verdict!r})"


def _table_row(s: SnapshotAudit) -> dict:
    """One row of the comparison table (snapshots.csv)."""
    rec, res = s.recommendations, s.resolution
    return {
        "snapshot": s.name, "code": s.code, "time_Myr": s.time_Myr,
        "particle_mass_Msun": res.get("particle_mass_Msun"), "softening_pc": res.get("softening_pc"),
        "h_min_pc": res.get("h_min_pc"), "n_H_hmin_cm3": s.nH_hmin_cm3, "fraction_at_h_min": s.fraction_at_h_min_mass,
        "zone_mass_stored_Msun": s.zone_mass_stored_Msun, "zone_mass_recomputed_Msun": s.zone_mass_recomputed_Msun,
        "density_ratio_median": s.density_ratio.get("median"), "density_ratio_p99": s.density_ratio.get("p99"),
        "clumps": s.clump_counts.get("count", 0), "clumps_outside_centre": s.clump_counts.get("count_outside_centre", 0),
        "clumps_massive": s.clump_counts.get("count_massive", 0),
        "h_min_max_pc": rec.get("h_min_max_pc"), "softening_min_subk_pc": rec.get("softening_min_subk_pc"),
        "h_min_max_at_n_sim_max_pc": rec["at_n_sim_max"]["h_min_max_pc"],
        "flagged": s.flagged, "status": s.status,
    }


# ------------------------------------------------------------------------------------------
# the audit
# ------------------------------------------------------------------------------------------
def audit(snap_or_snaps, *, resolution_overrides: dict | None = None, h_min_recompute=0,
          linking_length=25 * unyt.pc, min_members: int | None = None, centre=None,
          workers: int | None = None, progress=None, quick: bool = False,
          condition_ii: str = "fit", n_sim_max=None, memory_limit=None, client=None, region=None,
          density_tolerance: float = DEFAULT_DENSITY_TOLERANCE, min_chunks: int = 1,
          memory_scope: str = "audit") -> AuditResult:
    """Audit one or several snapshots for artificial clumping (Ploeckinger et al. 2023, sec. 4).

    Parameters
    ----------
    snap_or_snaps : Snapshot, str, os.PathLike, or a sequence of them
        Snapshots, or paths that :func:`snapcheck.open` reads. Every path is opened (and its
        resolution parameters checked) before any work starts.
    resolution_overrides : dict, optional
        Resolution parameters that replace the file's (``particle_mass``, ``softening``,
        ``h_min``, ``h_min_ratio``, ``eta``, ``kernel``...), recorded with source
        "resolution_overrides argument".
    h_min_recompute : unyt_quantity, length
        Minimum smoothing length (SWIFT h convention) of the recomputation; the paper's test is
        h_min -> 0 (default 0).
    linking_length : unyt_quantity, length
        FoF linking length on the stars (default 25 pc, paper sec. 4).
    min_members : int, optional
        Minimum clump membership; default ``default_min_members(m_B)``: 50 for 1e5 Msun and 18
        for 8e5 Msun, as in the paper.
    centre : unyt_array, shape (3,), length, optional
        Galaxy centre; default: a shrinking-sphere centre of the stars (of the gas if there are
        no stars). Clumps within 3 kpc of it count as central.
    workers : int, optional
        Threads for the density recomputation (-1 or None: all).
    progress : bool or callable, optional
        True: a tqdm bar on stderr; a callable is called with each stage's name.
    quick : bool
        Recompute only the particles whose stored h equals h_min. Exact for the others in a
        gather SPH density (rho_i depends on h_i and the positions only), up to SWIFT's drifted
        densities of inactive particles.
    condition_ii : {"fit", "root", "exact", "paper_eq10"}
        How condition (ii) of the runaway zone, lambda_J,s < h_min, is evaluated: the fit (A36)
        or root (A35) of the Wendland C2 softened Jeans length, the exact free fall, or the
        paper's eq. (10) approximation (whose 27 K is ~35 K with the paper's own constants).
        The sec. 3.2 zone table computes lambda_J,s with the same method, and with the fit
        (A36) for "paper_eq10" (eq. 10 approximates condition (ii) only); summary.json records it
        as ``runaway_zone.zone_table_method``.
    n_sim_max : unyt_quantity (number density) or float (cm^-3), optional
        The highest density the run should resolve, n_sim,max of eq. (11): the h_min and
        softening recommendations are given at it and, separately, at the highest recomputed
        density. Default :data:`DEFAULT_N_SIM_MAX_CM3` = 1e4 cm^-3 (the reference density of
        eq. 11).
    memory_limit : str or int, optional
        Bytes per process (``"2GB"``): audit the gas in spatial chunks with ghost layers that fit
        it (:func:`snapcheck.scale.plan_chunks`), on a serial loop or on ``client``. Default: in
        memory, unless the snapshot's estimated in-memory audit (:data:`IN_MEMORY_BYTES_PER_GAS`
        per gas particle) exceeds :data:`DEFAULT_MEMORY_BUDGET`, in which case it runs chunked
        at that budget. The numbers are the same either way (docs/scale.md).
    memory_scope : {"audit", "process"}
        What ``memory_limit`` bounds on the serial loop: ``"audit"`` (default), the memory the
        audit adds to this process (a notebook's own arrays do not count, nor does loading
        snapcheck's compiled kernels, which stay loaded like any import); ``"process"``, this
        whole process's resident memory (the command line: a batch job's memory per core). A
        Dask worker's limit is always the whole worker process's.
    client : distributed.Client or str, optional
        Run the chunks on Dask: a Client, ``"local:N"`` (a LocalCluster of N one-thread worker
        processes, ``memory_limit`` each) or a scheduler address ``"tcp://host:8786"``.
    region : Region, dict or None
        Audit only the gas inside a sphere or box (:func:`snapcheck.scale.make_region`, or a dict
        of its keywords ``centre``, ``radius`` / ``box``); densities still use every neighbour.
        Runs chunked. The stars of the clump stage are the whole snapshot's.
    density_tolerance : float
        Relative tolerance of the h-rho solve, in memory and in chunks alike. The default
        :data:`DEFAULT_DENSITY_TOLERANCE` = 1e-10 makes a chunked audit equal to the in-memory one
        to rounding (at SWIFT's 1e-4 a particle's solved h depends at the 1e-4 level on which
        particles are solved together).
    min_chunks : int
        At least this many chunks (chunked runs); on Dask at least 2 per worker
        (:data:`snapcheck.scale.engines.CHUNKS_PER_WORKER`).

    Returns
    -------
    AuditResult
        Its ``status`` is "undetermined" (and the verdict says why) when a snapshot has too few
        gas particles for an SPH density or unconverged densities that could change the verdict
        (:mod:`snapcheck.stages.verdict`).

    Raises
    ------
    SnapcheckError
        For an unreadable snapshot or a missing resolution parameter (the message says which).

    Notes
    -----
    Runaway collapse zone: n_H > n_H,hmin (eq. 8/9) and lambda_J,s < h_min (condition ii, eq. 10
    or the softened Jeans length itself). Zone masses are given for the stored and the recomputed
    n_H; both use the stored temperatures.
    """
    options = _check_options(linking_length=linking_length, h_min_recompute=h_min_recompute,
                             min_members=min_members, centre=centre, condition_ii=condition_ii, n_sim_max=n_sim_max)
    if memory_scope not in MEMORY_SCOPES:
        raise InvalidParameterError("memory_scope", memory_scope, f"must be one of {', '.join(MEMORY_SCOPES)}")
    snaps = open_all(snap_or_snaps, resolution_overrides)
    report_stage = _progress_reporter(progress, len(snaps) * len(STAGES))
    own_client = isinstance(client, str)
    engine = None
    try:
        if own_client:
            from .scale import make_client

            engine = make_client(client, memory_limit=memory_limit or "2GB")
        else:
            engine = client
        audits = []
        for snap in snaps:
            limit = _memory_limit_for(snap, memory_limit, engine, region)
            if limit is None:
                audits.append(_audit_one(snap, workers=workers, quick=quick, report_stage=report_stage,
                                         density_tolerance=density_tolerance, **options))
            else:
                audits.append(_audit_chunked(snap, workers=workers, quick=quick, report_stage=report_stage,
                                             density_tolerance=density_tolerance, memory_limit=limit, engine=engine,
                                             region=region, min_chunks=min_chunks, progress=progress,
                                             memory_scope=memory_scope, **options))
    finally:
        if own_client and engine is not None:
            cluster = getattr(engine, "cluster", None)
            engine.close()
            if cluster is not None:
                cluster.close()
    report_stage(None)
    settings = {"h_min_recompute_pc": options["h_rec_pc"], "linking_length_pc": options["link_pc"],
                "quick": bool(quick), "condition_ii": condition_ii, "workers": workers,
                "n_sim_max_cm3": (DEFAULT_N_SIM_MAX_CM3 if options["n_sim_max_cm3"] is None
                                  else options["n_sim_max_cm3"]),  # the value the recommendation used
                "density_tolerance": float(density_tolerance),
                "memory_limit": None if memory_limit is None else str(memory_limit),
                "dask": None if client is None else str(client if own_client else getattr(client, "scheduler", client)),
                "region": None if region is None else _as_region(region).describe(),
                "resolution_overrides": {k: str(v) for k, v in (resolution_overrides or {}).items()}}
    return AuditResult(audits, settings=settings)


def _check_options(*, linking_length, h_min_recompute, min_members, centre, condition_ii, n_sim_max) -> dict:
    """Validate :func:`audit`'s analysis options; return them in internal units."""
    if condition_ii not in CONDITION_II:
        raise InvalidParameterError("condition_ii", condition_ii, f"must be one of {', '.join(CONDITION_II)}")
    link_pc = float(to_internal(linking_length, "length", "linking_length"))
    if not link_pc > 0:
        raise InvalidParameterError("linking_length", linking_length, "must be positive")
    h_rec_pc = float(to_internal(h_min_recompute, "length", "h_min_recompute"))
    if not h_rec_pc >= 0:
        raise InvalidParameterError("h_min_recompute", h_min_recompute, "must be >= 0")
    if min_members is not None and (int(min_members) != min_members or min_members < 2):
        raise InvalidParameterError("min_members", min_members, "must be an integer >= 2")
    n_sim = None
    if n_sim_max is not None:
        n_sim = float(to_internal(n_sim_max, "number_density", "n_sim_max"))
        if not (n_sim > 0 and n_sim < float("inf")):
            raise InvalidParameterError("n_sim_max", n_sim_max, "must be a positive, finite number density")
    centre_pc = None if centre is None else np.asarray(to_internal(centre, "length", "centre"), float).reshape(3)
    return {"link_pc": link_pc, "h_rec_pc": h_rec_pc, "min_members": min_members, "centre_pc": centre_pc,
            "condition_ii": condition_ii, "n_sim_max_cm3": n_sim}


def open_all(snap_or_snaps, resolution_overrides: dict | None = None, *,
             source: str = "resolution_overrides argument") -> list:
    """Open every snapshot and apply the resolution overrides, before any work starts.

    Parameters
    ----------
    snap_or_snaps : Snapshot, path, or a sequence of them
    resolution_overrides : dict, optional
        ``particle_mass``, ``softening``, ``h_min``, ``h_min_ratio``, ``eta``, ``kernel``,
        ``softening_mode``.
    source : str
        The source recorded for overridden values (the CLI passes ``"command line"``, and then
        a missing parameter's message names the command-line option).

    Returns
    -------
    list of Snapshot
        Each with a complete :class:`~snapcheck.criteria.resolution.Resolution` (particle mass,
        softening and h_min known); otherwise a MissingResolutionError is raised now.
    """
    from . import io as _io

    if isinstance(snap_or_snaps, (list, tuple, types.GeneratorType)):
        items = list(snap_or_snaps)
    else:  # one path or one snapshot
        items = [snap_or_snaps]
    if not items:
        raise InvalidParameterError("snap_or_snaps", snap_or_snaps, "no snapshot given")
    overrides = {k: v for k, v in (resolution_overrides or {}).items() if v is not None}
    snaps = []
    for item in items:
        if isinstance(item, (str, os.PathLike)):
            snap = _io.open(item)
        elif hasattr(item, "gas") and hasattr(item, "resolution"):  # a Snapshot, or one built in memory
            snap = item
        else:
            raise InvalidParameterError("snapshot", item, "must be a snapshot file path or a snapcheck Snapshot")
        if overrides:
            snap = snap.with_resolution(source=source, **overrides)
        _check_resolution(snap, cli=source == "command line")
        snaps.append(snap)
    return snaps


_HOW_TO_SUPPLY = {  # parameter -> (command-line option, Python keyword of resolution_overrides)
    "particle_mass": ("--particle-mass 1e5Msun", "particle_mass=1e5 * unyt.Msun"),
    "softening": ("--softening 200pc", "softening=200 * unyt.pc"),
    "h_min": ("--h-min 77.5pc (or --h-min-ratio 0.25)", "h_min=77.5 * unyt.pc (or h_min_ratio=0.25)"),
}


def _check_resolution(snap, *, cli: bool) -> None:
    res = snap.resolution
    for name, (option, keyword) in _HOW_TO_SUPPLY.items():
        if getattr(res, name, None) is None:
            how = f"pass {option}" if cli else f"pass resolution_overrides={{{keyword!r}}}".replace("'", "")
            raise MissingResolutionError(name, f"{snap.filename} does not record it; {how}")


class _Clock:
    """Times the stages of one snapshot and reports each to the progress callback."""

    def __init__(self, report_stage: Callable):
        self.timings, self._report, self._t0 = {}, report_stage, _time.perf_counter()

    def done(self, stage: str) -> None:
        now = _time.perf_counter()
        self.timings[stage] = now - self._t0
        self._t0 = now
        self._report(stage)


def _as_region(region):
    from .scale import Region, make_region

    return region if isinstance(region, Region) else make_region(**dict(region))


def _memory_limit_for(snap, memory_limit, engine, region):
    """The chunked run's memory limit for this snapshot, or None to audit it in memory."""
    if memory_limit is not None:
        return memory_limit
    if engine is not None or region is not None:
        return DEFAULT_MEMORY_BUDGET if engine is None else "2GB"
    try:
        n_gas = len(snap.gas)
    except Exception:  # noqa: BLE001 - the in-memory read reports the problem
        return None
    return DEFAULT_MEMORY_BUDGET if n_gas * IN_MEMORY_BYTES_PER_GAS > DEFAULT_MEMORY_BUDGET else None


def _audit_chunked(snap, *, h_rec_pc, link_pc, min_members, centre_pc, workers, quick, condition_ii, n_sim_max_cm3,
                   report_stage, density_tolerance, memory_limit, engine, region, min_chunks, progress,
                   memory_scope="audit") -> SnapshotAudit:
    """Audit one snapshot in chunks: the gas stages per chunk (serial or Dask), combined; then the rest once."""
    from .scale import parse_memory, plan_chunks, region_chunks
    from .scale.audit import chunked_gas_partials, warm_driver
    from .scale.engines import CHUNKS_PER_WORKER, DASK_MEMORY_FRACTION, n_workers, process_baseline, worker_baseline

    clock = _Clock(report_stage)
    info = read_info(snap)
    baseline = process_baseline() if memory_scope == "process" else 0  # the serial loop
    if engine is not None:  # every worker gets work: at least CHUNKS_PER_WORKER chunks each
        min_chunks = max(int(min_chunks), CHUNKS_PER_WORKER * n_workers(engine))
        # a worker's own memory counts against its limit, and Dask kills it at 95 % of the limit
        memory_limit = int(DASK_MEMORY_FRACTION * parse_memory(memory_limit))
        baseline = worker_baseline(engine)
    reg = None if region is None else _as_region(region)
    star_stage = _ChunkedStarStage(snap, info, engine, link_pc=link_pc, min_members=min_members,
                                   centre_pc=centre_pc, workers=workers, progress=progress, region=reg)
    # a Dask driver loads the clump stage's kernels while a worker measures the bytes per particle;
    # the stage itself then runs while the workers solve the gas chunks
    plan = plan_chunks(snap, memory_limit, min_chunks=int(min_chunks), linking_length=link_pc / 1000.0,
                       baseline=baseline, client=engine, while_measuring=lambda _plan: warm_driver())
    if reg is not None:
        plan = region_chunks(plan, reg)
    clock.done("read")  # the plan (cell table, memory measurement); the gas is read inside the chunks
    partials, run = chunked_gas_partials(snap, info, plan=plan, engine=engine, condition_ii=condition_ii,
                                         h_min_pc=h_rec_pc, tolerance=density_tolerance, workers=workers, region=reg,
                                         quick=quick,
                                         progress=bool(progress) if progress is not None and not callable(progress)
                                         else None, while_waiting=lambda: star_stage.early(plan))
    if partials.count == 0:
        raise SnapshotError(info.filename, "no gas particles" + (f" in the region {reg.describe()}" if reg else "")
                            + "; the audit needs gas")
    clock.done("density")  # read + density + zones of every chunk
    clock.timings["zones"] = 0.0
    report_stage("zones")
    notes = [QUICK_NOTE] if quick else []
    if partials.nonconverged_count:
        notes.append(f"density recomputation: {partials.nonconverged_count} particles did not converge")
    where = f", region {reg.describe()}" if reg else ""
    notes.append(f"gas stages run in {run['chunks']} chunks on the {run['engine']} engine"
                 + (f" ({run['workers']} workers)" if run["engine"] == "dask" else "") + where
                 + f"; h-rho tolerance {density_tolerance:g}")
    engine_entry = {"engine": run["engine"], "chunks": run["chunks"], "workers": run["workers"],
                    "region": reg.describe() if reg else None, "density_tolerance": float(density_tolerance),
                    "memory_limit_bytes": run["memory_limit_bytes"], "cell_source": run["cell_source"],
                    "redone": run["redone"], "largest_chunk_read": run["largest_chunk_read"],
                    "chunk_density_s": round(run["chunk_density_s"], 4),
                    "chunk_zones_s": round(run["chunk_zones_s"], 4)}
    clumps, star_map = star_stage.result(plan)
    engine_entry["star_stage"] = star_stage.how
    engine_entry["clumps_overlapped_s"] = round(star_stage.overlapped_s, 4)
    return finish_audit(snap, info, partials, condition_ii=condition_ii, link_pc=link_pc, min_members=min_members,
                        centre_pc=centre_pc, n_sim_max_cm3=n_sim_max_cm3, workers=workers, notes=tuple(notes),
                        arrays=None, clock=clock, engine=engine_entry, clumps=clumps, star_map=star_map)


class _ChunkedStarStage:
    """Stage "clumps" of a chunked audit, on the gathered stars where they are few, else chunked.

    With the stars gathered (:func:`snapcheck.scale.gathered.can_gather`), :meth:`early` runs
    the in-memory stage on a Dask driver while it waits for the gas chunks (unless the centre
    needs the gas: too few formed stars). :meth:`result` runs what is left. ``how``:
    ``"gathered"`` or ``"chunked"``; ``overlapped_s``: driver seconds spent in :meth:`early`
    (inside the "density" stage's time).
    """

    def __init__(self, snap, info, engine, *, link_pc, min_members, centre_pc, workers, progress, region):
        self.snap, self.info, self.engine, self.region = snap, info, engine, region
        self.link_pc, self.centre_pc, self.workers, self.progress = link_pc, centre_pc, workers, progress
        self.n_min = int(min_members) if min_members is not None else default_min_members(info.particle_mass_Msun)
        self.how, self.stars, self.done, self.overlapped_s = None, None, None, 0.0

    def _decide(self, plan) -> None:
        from .scale.gathered import can_gather
        from .stages.clumps import stars_or_none

        if self.how is None:
            gather = stars_or_none(self.snap) is not None and can_gather(plan, self.region)
            self.how = "gathered" if gather else "chunked"

    def _stage(self, centre_pc, note=None):
        from .scale.gathered import gathered_star_stage

        return gathered_star_stage(self.snap, self.info, self.stars, link_pc=self.link_pc, min_members=self.n_min,
                                   centre_pc=centre_pc, workers=self.workers, centre_note=note)

    def early(self, plan) -> None:
        """The gathered stage now, if it needs no chunked pass (called while the driver waits)."""
        from .scale.gathered import gather_stars, needs_gas_centre

        self._decide(plan)
        if self.how != "gathered" or self.stars is not None:
            return
        t = _time.perf_counter()
        self.stars = gather_stars(self.snap, plan, self.region)
        if not needs_gas_centre(self.stars, self.centre_pc):
            self.done = self._stage(self.centre_pc)
        self.overlapped_s += _time.perf_counter() - t

    def result(self, plan) -> tuple:
        """(ClumpResult, the star map's function of it), on the audit's (region) ``plan``."""
        from .scale.gathered import gather_stars, needs_gas_centre
        from .scale.stars import chunked_gas_centre

        self._decide(plan)
        if self.done is not None:
            return self.done
        if self.how == "chunked":
            return _chunked_clumps(self.snap, self.info, plan, self.engine, link_pc=self.link_pc,
                                   min_members=self.n_min, centre_pc=self.centre_pc, workers=self.workers,
                                   progress=self.progress, region=self.region)
        if self.stars is None:
            self.stars = gather_stars(self.snap, plan, self.region)
        centre, note = self.centre_pc, None
        if needs_gas_centre(self.stars, centre):  # the gas centre, by passes over the chunks
            centre, note, _ = chunked_gas_centre(plan, self.engine, region=self.region)
        return self._stage(centre, note)


def _chunked_clumps(snap, info, plan, engine, *, link_pc, min_members, centre_pc, workers, progress, region=None):
    """Stage "clumps" chunked: (ClumpResult, the star map's function of it) for :func:`finish_audit`.

    The star counts and the galaxy centre are per-chunk reductions (:mod:`snapcheck.scale.stars`),
    the clumps a FoF across the chunks whose members alone are gathered (the region's cells
    only, for a region; its centre and map from the stars inside it).
    """
    from .scale.audit import clump_members
    from .scale.stars import chunked_star_map, chunked_star_side
    from .stages.clumps import has_birth_times, stars_or_none
    from .stages.figure_data import empty_star_map

    n_min = int(min_members) if min_members is not None else default_min_members(info.particle_mass_Msun)
    stars = stars_or_none(snap)
    side = chunked_star_side(snap, plan, engine, centre_pc=centre_pc, region=region)
    members = None
    if stars is not None and plan.fof_type == "stars":
        members, _ = clump_members(snap, plan, engine, min_members=n_min, include_initial=not has_birth_times(stars),
                                   workers=workers, region=region,
                                   progress=bool(progress) if progress is not None and not callable(progress) else None)
    clumps = find_star_clumps(snap, linking_length_pc=link_pc, min_members=n_min, centre_pc=side["centre_pc"],
                              gas_context=info.resolution, workers=workers, members=members,
                              star_counts=(side["n_stars"], side["n_formed"], side["note"]))
    velocities = stars is not None and "velocities" in stars.field_names

    def star_map(result):
        if not side["n_stars"] or side["selection"] is None:
            return empty_star_map(), ()
        return chunked_star_map(plan, side["selection"], result.centre_pc, result.table, engine, velocities=velocities)

    return clumps, star_map


def _audit_one(snap, *, h_rec_pc, link_pc, min_members, centre_pc, workers, quick, condition_ii, n_sim_max_cm3,
               report_stage, density_tolerance=DEFAULT_DENSITY_TOLERANCE) -> SnapshotAudit:
    """Audit one opened snapshot in memory: the gas stages on all particles (one chunk), then the rest."""
    clock = _Clock(report_stage)
    info = read_info(snap)
    gas = read_gas(snap.gas, info.h_min_pc, filename=info.filename)
    clock.done("read")
    dens = recompute(snap, gas, h_min_recompute_pc=h_rec_pc, workers=workers, quick=quick,
                     tolerance=density_tolerance)
    clock.done("density")
    partials = chunk_partials(info, gas, dens, condition_ii)
    clock.done("zones")
    arrays = GasArrays(gas.masses, gas.nH_stored, dens.nH_recomputed, gas.temperatures, gas.at_h_min)
    return finish_audit(snap, info, partials, condition_ii=condition_ii, link_pc=link_pc, min_members=min_members,
                        centre_pc=centre_pc, n_sim_max_cm3=n_sim_max_cm3, workers=workers, notes=dens.notes,
                        arrays=arrays, clock=clock)


def finish_audit(snap, info: SnapshotInfo, partials: GasPartials, *, condition_ii: str = "fit", link_pc: float = 25.0,
                 min_members: int | None = None, centre_pc=None, n_sim_max_cm3: float | None = None, workers=None,
                 notes: tuple = (), arrays: GasArrays | None = None, clock=None,
                 clumps: ClumpResult | None = None, engine: dict | None = None, star_map=None) -> SnapshotAudit:
    """The stages after the gas partials: clumps, recommendations, figures, verdict -> SnapshotAudit.

    The in-memory audit calls it with the partials of all particles; a chunked audit calls it
    once with the sum of its chunks' partials (``GasPartials.combine``) and ``arrays=None``.

    Parameters
    ----------
    snap : Snapshot
        For the stars (clumps, map) and the box.
    info : SnapshotInfo
    partials : GasPartials
        Combined over every gas particle of the snapshot.
    condition_ii, link_pc, min_members, centre_pc, n_sim_max_cm3, workers
        As for :func:`audit`, in internal units (pc, cm^-3).
    notes : tuple of str
        Notes of the earlier stages (e.g. the density solve's).
    arrays : GasArrays, optional
    clock : optional
        Stage timer (the audit's; None: not timed).
    clumps : ClumpResult, optional
        A clump stage computed elsewhere (e.g. FoF merged across chunks); default: run
        :func:`~snapcheck.stages.clumps.find_star_clumps` on ``snap``.
    engine : dict, optional
        How the gas stages ran (``SnapshotAudit.engine``); default: in memory.
    star_map : callable, optional
        ``star_map(clumps) -> (map dict, notes)`` for the figures stage (a chunked audit's
        additive map); default: :func:`~snapcheck.stages.figure_data.star_map` of ``snap``'s stars.
    """
    clock = clock or _Clock(lambda stage: None)
    if clumps is None:
        n_min = int(min_members) if min_members is not None else default_min_members(info.particle_mass_Msun)
        clumps = find_star_clumps(snap, linking_length_pc=link_pc, min_members=n_min, centre_pc=centre_pc,
                                  gas_context=info.resolution, workers=workers)
    clock.done("clumps")
    advice = recommend(info.resolution, nH_max_recomputed_cm3=partials.nH_max_recomputed,
                       n_sim_max_cm3=n_sim_max_cm3, zone_mass_recomputed_Msun=partials.zone_mass_Msun("recomputed"),
                       X_H=info.X_H)
    clock.done("recommendations")
    zone = crit_zones.runaway_zone(info.resolution, condition_ii=condition_ii, X_H=info.X_H)
    drawing, map_notes = figure_data(snap, info, zone, zone_method(condition_ii), clumps,
                                     star_map_data=None if star_map is None else star_map(clumps))
    clock.done("figures")
    judgement = judge(info, partials, clumps, advice)
    notes = (*notes, info.x_h_note(), temperature_note(snap), *_zone_notes(condition_ii), *clumps.notes,
             *map_notes)
    return SnapshotAudit(info=info, gas=partials, clumping=clumps, advice=advice, drawing=drawing,
                         judgement=judgement, condition_ii=condition_ii, zone_method=zone_method(condition_ii),
                         arrays=arrays, notes=notes, timings=clock.timings,
                         **({"engine": engine} if engine is not None else {}))


def _zone_notes(condition_ii: str) -> tuple:
    if condition_ii != "paper_eq10":
        return ()
    return ("condition (ii) by the paper's eq. (10); the sec. 3.2 zone table computes lambda_J,s with the fit "
            "(A36), since eq. (10) approximates condition (ii) only",)


def _progress_reporter(progress, total: int) -> Callable:
    if callable(progress):
        return lambda stage: progress(stage) if stage is not None else None
    if not progress:
        return lambda stage: None
    from tqdm import tqdm

    bar = tqdm(total=total, desc="audit", unit="stage", leave=False)

    def report(stage):
        if stage is None:
            bar.close()
        else:
            bar.set_postfix_str(stage)
            bar.update(1)

    return report
