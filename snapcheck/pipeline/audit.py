"""Audit snapshots for artificial clumping: Snapshot(s) -> :class:`~snapcheck.pipeline.AuditResult`.

:func:`audit` validates its options once (:class:`~snapcheck.options.AuditOptions`), opens every
snapshot, and for each picks a runner: in memory (:func:`snapcheck.pipeline.in_memory.run_in_memory`)
or chunked on the serial loop or on Dask (:func:`snapcheck.scale.runner.run_chunked`). Both return
the gas stages' additive result (:class:`~snapcheck.stages.RunResult`) to :func:`finish`, which runs
the rest of the audit of Ploeckinger et al. (2023), sec. 4, once:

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

References
----------
Ploeckinger, S., Nobels, F. S. J., Schaller, M., & Schaye, J. (2023), MNRAS 528, 2930,
"Resolution criteria to avoid artificial clumping in Lagrangian hydrodynamic simulations with a
multi-phase interstellar medium".
"""

from __future__ import annotations

import contextlib
import os
import time
import types

import unyt

from ..criteria import zones as crit_zones
from ..errors import InvalidParameterError, MissingResolutionError
from ..io import open as open_snapshot
from ..io import reader_notes
from ..io.runs import is_run_directory, run_outputs
from ..options import AuditOptions
from ..params import run_parameters_of
from ..scale.engines import SERIAL, as_engine
from ..scale.runner import run_chunked
from ..stages import SnapshotInfo, default_min_members, figure_data, find_star_clumps, judge, read_info, recommend
from ..stages.clumps import in_box_mode, min_members_note
from ..stages.gas import zone_method
from ..stages.haloes import DEFAULT_HALO_MASS_CUT_MB, HaloGasPartials, halo_result, quantum_of, snapshot_star_partials
from ..stages.read import temperature_note
from ..stages.series import run_identity
from ..units import DEFAULT_LINKING_LENGTH_PC, DEFAULT_WORKER_MEMORY
from ..validation import worker_count
from .in_memory import run_in_memory
from .progress import Progress, as_progress
from .result import AuditResult, SnapshotAudit

__all__ = ["audit", "open_all", "finish", "Clock", "STAGES"]

STAGES = ("read", "density", "zones", "clumps", "haloes", "recommendations", "figures")
"""The timed stages of one snapshot, in order (the verdict is instantaneous)."""


def audit(snap_or_snaps, *, resolution_overrides: dict | None = None, h_min_recompute=0,
          linking_length=DEFAULT_LINKING_LENGTH_PC * unyt.pc, min_members: int | None = None, centre=None,
          workers: int | None = None, progress=None, quick: bool = False,
          condition_ii: str = "fit", n_sim_max=None, memory_limit=None, client=None, region=None,
          density_tolerance: float | None = None, min_chunks: int = 1, memory_scope: str = "audit",
          checkpoint_dir=None, resume: bool = False, particles_dir=None,
          haloes=None, halo_aperture=None, halo_level: str | None = None, halo_mass_min=None, mode: str | None = None,
          options: AuditOptions | None = None) -> AuditResult:
    """Audit one or several snapshots for artificial clumping (Ploeckinger et al. 2023, sec. 4).

    Parameters
    ----------
    snap_or_snaps : Snapshot, str, os.PathLike, or a sequence of them
        Snapshots, or paths that :func:`snapcheck.open` reads, or run directories (every output in
        them, :func:`snapcheck.io.runs.run_outputs`). Every path is opened (and its resolution
        parameters checked) before any work starts.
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
    progress : bool, callable or Progress, optional
        What the audit says while it runs (:mod:`snapcheck.pipeline.progress`): None or False
        nothing; True tqdm bars when stderr is a terminal, else one line per stage and per ~10 %
        of the chunks on stderr; a callable is called with each stage's name; a
        :class:`~snapcheck.pipeline.progress.Progress` gets every stage and chunk count.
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
        Bytes (``"2GB"``): audit the gas in spatial chunks with ghost layers that fit it
        (:func:`snapcheck.scale.plan_chunks`), on a serial loop or on ``client``. Default: in
        memory, unless the snapshot's estimated in-memory audit
        (:data:`snapcheck.units.IN_MEMORY_BYTES_PER_GAS` per gas particle) exceeds
        :data:`snapcheck.units.DEFAULT_MEMORY_BUDGET`, in which case it runs chunked at that
        budget. The numbers are the same either way (docs/scale.md).
    memory_scope : {"audit", "process"}
        What ``memory_limit`` bounds on the serial loop: ``"audit"`` (default), the memory the
        audit adds to this process (a notebook's own arrays do not count, nor does loading
        snapcheck's compiled kernels, which stay loaded like any import); ``"process"``, this
        whole process's resident memory (the command line: a batch job's memory per core). A
        Dask worker's limit is always the whole worker process's.
    client : distributed.Client or str, optional
        Run the chunks on Dask: a Client, ``"local:N"`` (a LocalCluster of N one-thread worker
        processes, ``memory_limit`` each) or a scheduler address ``"tcp://host:8786"``.
    region : Region, dict, str or None
        Audit only the gas inside a sphere or box (a :class:`snapcheck.geometry.Region`, a dict
        of :func:`~snapcheck.geometry.make_region`'s keywords ``centre``, ``radius`` / ``box``, or
        the command line's text ``"sphere=5,5,5,1.5kpc"``); densities still use every neighbour.
        Comoving and h-scaled lengths (``"sphere=7.6,5.3,0.87,0.45cMpc"``, ``cMpc/h``) are converted
        with each snapshot's a and h; ``"halo=ID"`` is the sphere of a halo of the catalogue. Runs chunked.
    density_tolerance : float, optional
        Relative tolerance of the h-rho solve, in memory and in chunks alike. The default
        :data:`snapcheck.units.DEFAULT_DENSITY_TOLERANCE` = 1e-10 makes a chunked audit equal to the in-memory one
        to rounding (at SWIFT's 1e-4 a particle's solved h depends at the 1e-4 level on which
        particles are solved together).
    min_chunks : int
        At least this many chunks (chunked runs); on Dask at least 2 per worker
        (:data:`snapcheck.scale.engines.CHUNKS_PER_WORKER`).
    checkpoint_dir : str or os.PathLike, optional
        Run chunked and write each chunk's results into this directory as the chunk finishes
        (made if new; it must be new, empty or an earlier checkpoint directory; on Dask one the
        workers can write). They are kept after the audit (remove the directory when done); the
        command line keeps them in ``<report>/.snapcheck-checkpoints`` and removes them once the
        report is written. See docs/scale.md, "Restart".
    resume : bool
        Reuse every valid chunk record of ``checkpoint_dir`` (same input files, sizes and
        modification times, same analysis options, same chunk) and compute only the other chunks:
        the numbers are those of an uninterrupted audit. Default False: the snapshot's earlier
        records there are removed first.
    particles_dir : str or os.PathLike, optional
        Write per-particle audit files there (made if new): for every member file of each
        snapshot an HDF5 file in its particle order with the recomputed density and smoothing
        length, h / h_min and the zone flags, plus a virtual file overlaying them on the
        snapshot (:mod:`snapcheck.io.write_particles`; files of the same name are replaced).
    haloes : str, os.PathLike or False, optional
        The halo catalogue of the per-halo audit: a path (SWIFT FoF, GADGET-4 FoF/SUBFIND, SOAP;
        :func:`snapcheck.io.haloes.read_haloes`), None for the one each snapshot's code wrote beside it
        (:func:`snapcheck.io.haloes.find_haloes`), False for none.
    halo_aperture : unyt_quantity, length, optional
        SOAP catalogues without membership files: the aperture (default R_200,crit, else 50 kpc).
    halo_level : {"groups", "subhaloes"}, optional
        GADGET-4 SUBFIND catalogues: FoF groups or subhaloes (default subhaloes).
    halo_mass_min : unyt_quantity, mass, optional
        Haloes ranked by zone fraction are at least this heavy (default 100 m_B).
    mode : {"galaxy", "box"}, optional
        One galaxy to centre on, or a volume of haloes; default: decided from each snapshot
        (:func:`snapcheck.stages.mode.decide_mode`: box mode for cosmological runs and boxes the gas fills).

    options : AuditOptions, optional
        Every analysis and run option at once, already validated (then the keywords above, but
        ``resolution_overrides``, ``progress`` and ``client``, must be left at their defaults).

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
    own_engine = isinstance(client, str)
    if options is None:
        options = AuditOptions.create(h_min_recompute=h_min_recompute, linking_length=linking_length,
                                      min_members=min_members, centre=centre, workers=workers, quick=quick,
                                      condition_ii=condition_ii, n_sim_max=n_sim_max,
                                      density_tolerance=density_tolerance, memory_limit=memory_limit,
                                      memory_scope=memory_scope, region=region, min_chunks=min_chunks,
                                      dask=client if own_engine else None, checkpoint_dir=checkpoint_dir,
                                      resume=resume, particles_dir=particles_dir, haloes=haloes,
                                      halo_aperture=halo_aperture, halo_level=halo_level, halo_mass_min=halo_mass_min,
                                      mode=mode)
    snaps = open_all(snap_or_snaps, resolution_overrides)
    reporter = as_progress(progress)
    reporter.start([_name_of(s) for s in snaps], STAGES)
    engine = SERIAL
    try:
        if client is not None:
            engine = as_engine(client, memory_limit=options.memory_limit_text or DEFAULT_WORKER_MEMORY)
            if options.dask is None:
                options = options.replace(dask=engine.address)
        audits = []
        for snap in snaps:
            info = read_info(snap)
            clock = Clock(reporter, info.name)
            snap_options = options.for_snapshot(snap)  # its catalogue, its region in physical pc, its mode
            if engine.distributed or snap_options.runs_chunked(_gas_count(snap)):
                run = run_chunked(snap, info, snap_options, engine, clock=clock, progress=reporter)
            else:
                run = run_in_memory(snap, info, snap_options, clock=clock)
            audits.append(finish(snap, run, snap_options, clock=clock))
    finally:
        if own_engine:
            engine.close()
        reporter.close()
    return AuditResult(audits, settings=options.settings(resolution_overrides))


def _name_of(snap) -> str:
    return os.path.basename(str(getattr(snap, "filename", "snapshot")))


def _gas_count(snap) -> int | None:
    try:
        return len(snap.gas)
    except Exception:  # noqa: BLE001 - the in-memory read reports the problem
        return None


def open_all(snap_or_snaps, resolution_overrides: dict | None = None, *,
             source: str = "resolution_overrides argument") -> list:
    """Open every snapshot and apply the resolution overrides, before any work starts.

    Parameters
    ----------
    snap_or_snaps : Snapshot, path, or a sequence of them
        A path may be a run directory: every output in it (:func:`snapcheck.io.runs.run_outputs`).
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
    if isinstance(snap_or_snaps, (list, tuple, types.GeneratorType)):
        items = list(snap_or_snaps)
    else:  # one path or one snapshot
        items = [snap_or_snaps]
    if not items:
        raise InvalidParameterError("snap_or_snaps", snap_or_snaps, "no snapshot given")
    overrides = {k: v for k, v in (resolution_overrides or {}).items() if v is not None}
    expanded = []
    for item in items:
        if isinstance(item, (str, os.PathLike)) and is_run_directory(item):
            expanded += run_outputs(item)[0]
        else:
            expanded.append(item)
    snaps = []
    for item in expanded:
        if isinstance(item, (str, os.PathLike)):
            snap = open_snapshot(item)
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


class Clock:
    """Times the stages of one snapshot and tells the audit's :class:`~snapcheck.pipeline.progress.Progress`.

    ``done(stage)`` records the time since the last mark as the stage's; ``report(stage)`` only
    reports it (a stage that took no time of its own); ``timings`` maps stage to seconds.
    """

    def __init__(self, progress: Progress | None = None, snapshot: str = "snapshot"):
        self.timings, self._t0 = {}, time.perf_counter()
        self._progress, self._snapshot = progress or Progress(), snapshot

    def done(self, stage: str) -> None:
        """Mark the end of ``stage``."""
        now = time.perf_counter()
        self.timings[stage] = now - self._t0
        self._t0 = now
        self._progress.stage_done(self._snapshot, stage, self.timings[stage])

    def report(self, stage: str) -> None:
        """Tell the progress that ``stage`` is done, without timing it."""
        self._progress.stage_done(self._snapshot, stage, None)


def finish(snap, run, options: AuditOptions, *, clock: Clock | None = None) -> SnapshotAudit:
    """The stages after the gas partials: clumps, recommendations, figures, verdict -> SnapshotAudit.

    Every runner ends here: the in-memory one with the partials of all particles, a chunked one
    with the sum of its chunks' partials and its own clump stage (``run.clumps``, ``run.star_map``).

    Parameters
    ----------
    snap : Snapshot
        For the stars (clumps, map) and the box.
    run : RunResult
        The gas stages combined over every gas particle, and how they ran.
    options : AuditOptions
    clock : Clock, optional
        Stage timer (the audit's; None: not timed).
    """
    clock = clock or Clock()
    try:
        audited = _finish(snap, run, options, clock)
    except BaseException:
        if run.close is not None:  # the record ends (its files closed) whatever stopped the stages
            with contextlib.suppress(Exception):  # the stages' own error is the one to report
                run.close()
        raise
    if run.close is not None:  # every pass is done: the peaks and reads of the whole audit
        audited.engine.update(run.close())
    return audited


def _finish(snap, run, options: AuditOptions, clock: Clock) -> SnapshotAudit:
    info: SnapshotInfo = run.info
    partials = run.partials
    clumps = run.clumps
    if clumps is None:
        n_min = int(options.min_members) if options.min_members is not None else default_min_members(
            info.particle_mass_Msun)
        clumps = find_star_clumps(snap, linking_length_pc=options.linking_length_pc, min_members=n_min,
                                  centre_pc=options.centre_pc, gas_context=info.resolution, workers=options.workers)
    if options.mode == "box":
        clumps = in_box_mode(clumps, options.mode_reason)
    floor = min_members_note(info.particle_mass_Msun, clumps.min_members, options.min_members is not None)
    files = run.particle_files
    if files is not None:  # the per-particle files, now that the stars have their clumps
        if run.clumps is None and clumps.labels is not None:  # the in-memory stage: a label per star
            files.save_stars(0, snap.stars.file_rows(), clumps.labels)
        files.assemble(run.particle_chunks)
    clock.done("clumps")
    haloes = audit_haloes(snap, run, options, clumps, info)
    clock.done("haloes")
    advice = recommend(info.resolution, nH_max_recomputed_cm3=partials.nH_max_recomputed,
                       n_sim_max_cm3=options.n_sim_max_cm3,
                       zone_mass_recomputed_Msun=partials.zone_mass_Msun("recomputed"), X_H=info.X_H,
                       run=run_parameters_of(snap, info.resolution, info.X_H), zones=partials.zone_table())
    clock.done("recommendations")
    zone = crit_zones.runaway_zone(info.resolution, condition_ii=options.condition_ii, X_H=info.X_H)
    method = zone_method(options.condition_ii)
    drawn, map_notes = figure_data(snap, info, zone, method, clumps,
                                     star_map_data=None if run.star_map is None else run.star_map(clumps),
                                     arrays=run.arrays)
    clock.done("figures")
    verdict = judge(info, partials, clumps, advice)
    halo_notes = (options.halo_note,) if options.halo_note and (options.mode == "box" or options.haloes != "auto") \
        else ()
    notes = (*reader_notes(snap), *run.notes, info.x_h_note(), temperature_note(snap), *_zone_notes(options.condition_ii),
             *clumps.notes,
             *((floor,) if floor else ()), *(haloes.notes if haloes is not None else halo_notes), *map_notes)
    return SnapshotAudit(info=info, gas=partials, clumps=clumps, recommendations=advice, figure_data=drawn,
                         verdict=verdict, condition_ii=options.condition_ii, zone_method=method,
                         arrays=run.arrays, notes=notes, timings=clock.timings,
                         engine=run.engine if run.engine is not None else _in_memory_engine(options),
                         haloes=haloes, mode=options.mode or "galaxy", mode_reason=options.mode_reason or "",
                         run=run_identity(snap))


def _in_memory_engine(options: AuditOptions) -> dict:
    """summary.json's ``engine`` of an in-memory run: one chunk, the density solve's threads as its workers."""
    return {"engine": "in-memory", "chunks": 1, "workers": worker_count(options.workers), "region": None}


def audit_haloes(snap, run, options: AuditOptions, clumps, info):
    """Stage "haloes": the halo table from the runner's per-halo gas partials and the stars (None: no catalogue)."""
    cat = options.halo_catalogue
    if cat is None:
        return None
    e = quantum_of(info)
    gas = run.haloes if run.haloes is not None else HaloGasPartials.empty(len(cat), e)
    stars = run.halo_stars(clumps.table) if run.halo_stars is not None else snapshot_star_partials(snap, cat,
                                                                                                   clumps.table, e)
    cut = options.halo_mass_min_Msun
    if cut is None:
        cut = DEFAULT_HALO_MASS_CUT_MB * info.particle_mass_Msun
    notes = (f"haloes: {cat.describe()}", )
    if options.region is not None:
        notes += ("haloes: only the gas and stars of the region are counted in each halo",)
    return halo_result(cat, gas, stars, clumps.table, redshift=info.redshift,
                       scale_factor=getattr(snap, "scale_factor", 1.0) or 1.0, mass_cut_Msun=cut, notes=notes)


def _zone_notes(condition_ii: str) -> tuple:
    if condition_ii != "paper_eq10":
        return ()
    return ("condition (ii) by the paper's eq. (10); the sec. 3.2 zone table computes lambda_J,s with the fit "
            "(A36), since eq. (10) approximates condition (ii) only",)
