"""The options of an audit, parsed and validated once: :class:`AuditOptions`.

:func:`snapcheck.audit` builds one from its keyword arguments (or takes one ready-made), and every
runner (in memory, chunked on the serial loop or on Dask) and the chunk planner read it: there is
one place where a linking length becomes parsecs, a memory limit becomes bytes and a region text
becomes a :class:`~snapcheck.geometry.Region`. The options are frozen and picklable (they travel
to Dask workers inside the chunk tasks).

It sits below both :mod:`snapcheck.scale` and :mod:`snapcheck.pipeline` (which picks a runner),
so that the chunk planner can take it without importing the package that calls it.

Examples
--------
>>> import unyt
>>> opts = AuditOptions.create(linking_length=50 * unyt.pc, memory_limit="1GB", region="sphere=5,5,5,1kpc")
>>> opts.linking_length_pc, opts.memory_limit, opts.chunked
(50.0, 1000000000, True)
>>> opts.region.describe()
'sphere centre (5, 5, 5) kpc, radius 1 kpc'
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field

import numpy as np

from .criteria.zones import CONDITION_II, DEFAULT_N_SIM_MAX_CM3
from .errors import InvalidParameterError, SnapcheckError
from .geometry import Region, make_region, parse_region
from .io.haloes import find_haloes, halo_region, read_haloes
from .stages.mode import MODES, decide_mode
from .units import (
    DEFAULT_DENSITY_TOLERANCE,
    DEFAULT_LINKING_LENGTH_PC,
    DEFAULT_MEMORY_BUDGET,
    IN_MEMORY_BYTES_PER_GAS,
    parse_memory,
    to_internal,
)

__all__ = ["AuditOptions", "MEMORY_SCOPES"]

MEMORY_SCOPES = ("audit", "process")
"""What ``memory_limit`` bounds on the serial loop: the memory the audit adds, or the whole process."""


@dataclass(frozen=True)
class AuditOptions:
    """How to audit: the analysis settings in internal units (pc, cm^-3) and how to run the gas stages.

    Attributes
    ----------
    h_min_recompute_pc : float
        Minimum smoothing length of the recomputation [pc, SWIFT's h]; the paper's test is 0.
    linking_length_pc : float
        FoF linking length on the stars [pc] (default 25 pc, paper sec. 4).
    min_members : int or None
        Minimum clump membership (None: :func:`snapcheck.stages.default_min_members` of m_B).
    centre_pc : tuple of 3 float or None
        Galaxy centre [pc] (None: the shrinking-sphere centre).
    workers : int or None
        Threads of the density solve and FoF (None: all; a Dask worker uses one).
    quick : bool
        Recompute only the particles at h_min.
    condition_ii : str
        How condition (ii) of the runaway zone is evaluated (:data:`snapcheck.criteria.zones.CONDITION_II`).
    n_sim_max_cm3 : float or None
        The run's n_sim,max [cm^-3] for the recommendation (None: the default of eq. 11).
    density_tolerance : float
        Relative tolerance of the h-rho solve, in memory and per chunk alike.
    memory_limit : int or None
        Bytes: run the gas stages in chunks that fit it (None: in memory unless the snapshot is
        larger than :data:`snapcheck.units.DEFAULT_MEMORY_BUDGET` allows).
    memory_limit_text : str or None
        The limit as the user gave it (``"200MB"``), for messages and summary.json.
    memory_scope : {"audit", "process"}
        What the limit bounds on the serial loop (:data:`MEMORY_SCOPES`); a Dask worker's limit is
        always the whole worker's.
    region : Region or None
        Audit only the gas inside it (chunked).
    min_chunks : int
        At least this many chunks in a chunked run.
    dask : str or None
        How the Dask engine was given (``"local:2"``, a scheduler address), for summary.json.
    haloes : str
        The per-halo audit's catalogue: ``"auto"`` (the one the snapshot's code wrote beside it,
        :func:`snapcheck.io.haloes.find_haloes`), ``"none"``, or a path (:func:`snapcheck.io.haloes.read_haloes`).
    halo_aperture_pc : float or None
        SOAP catalogues without membership files: the aperture [physical pc] (None: R_200,crit, else 50 kpc).
    halo_level : str or None
        GADGET-4 SUBFIND catalogues: ``"groups"`` or ``"subhaloes"`` (None: subhaloes).
    halo_mass_min_Msun : float or None
        Haloes at least this heavy are ranked by zone fraction (None: 100 m_B,
        :data:`snapcheck.stages.haloes.DEFAULT_HALO_MASS_CUT_MB`).
    mode : str or None
        ``"galaxy"`` or ``"box"`` (None: decided from each snapshot, :func:`snapcheck.stages.mode.decide_mode`).
    checkpoint_dir : str or None
        Write each chunk's results there as it finishes (:mod:`snapcheck.scale.checkpoint`); runs
        chunked.
    resume : bool
        Reuse the valid chunk records of ``checkpoint_dir`` (else they are removed first).
    particles_dir : str or None
        Write the per-particle audit files there (:mod:`snapcheck.io.write_particles`).
    max_readers : int or None
        At most this many processes of a machine read the snapshot's files at once (chunked runs;
        :func:`snapcheck.io.rows.limit_readers`); None: no limit.

    The fields below are set per snapshot by :meth:`for_snapshot` (the options of one snapshot's audit):

    halo_catalogue : HaloCatalogue or None
        The snapshot's catalogue.
    halo_note : str or None
        Which catalogue the audit used and how it was found, or why there is none.
    mode_reason : str or None
        The snapshot's mode (``mode``) and why.
    """

    h_min_recompute_pc: float = 0.0
    linking_length_pc: float = DEFAULT_LINKING_LENGTH_PC
    min_members: int | None = None
    centre_pc: tuple | None = None
    workers: int | None = None
    quick: bool = False
    condition_ii: str = "fit"
    n_sim_max_cm3: float | None = None
    density_tolerance: float = DEFAULT_DENSITY_TOLERANCE
    memory_limit: int | None = None
    memory_limit_text: str | None = None
    memory_scope: str = "audit"
    region: Region | None = field(default=None, compare=False)
    min_chunks: int = 1
    dask: str | None = None
    haloes: str = "auto"
    halo_aperture_pc: float | None = None
    halo_level: str | None = None
    halo_mass_min_Msun: float | None = None
    mode: str | None = None
    halo_catalogue: object = field(default=None, compare=False, repr=False)
    halo_note: str | None = field(default=None, compare=False)
    mode_reason: str | None = field(default=None, compare=False)
    checkpoint_dir: str | None = field(default=None, compare=False)
    resume: bool = False
    particles_dir: str | None = field(default=None, compare=False)
    max_readers: int | None = None

    @classmethod
    def create(cls, *, h_min_recompute=0, linking_length=None, min_members=None, centre=None, workers=None,
               quick: bool = False, condition_ii: str = "fit", n_sim_max=None, density_tolerance=None,
               memory_limit=None, memory_scope: str = "audit", region=None, min_chunks: int = 1,
               dask: str | None = None, checkpoint_dir=None, resume: bool = False,
               particles_dir=None, haloes=None, halo_aperture=None, halo_level: str | None = None,
               halo_mass_min=None, mode: str | None = None,
               max_readers: int | None = None) -> AuditOptions:
        """Validate the keyword arguments of :func:`snapcheck.audit` and convert them to internal units.

        Raises
        ------
        InvalidParameterError
            Naming the argument: a negative or non-length linking length, ``min_members`` below
            2, an unknown ``condition_ii`` or ``memory_scope``, a memory limit that is not an
            amount of bytes, a region that is not a Region, dict or ``sphere=...`` text, an
            unknown ``mode`` or ``halo_level``, a non-length aperture or non-mass halo-mass cut, a
            ``max_readers`` that is not a positive integer.
        """
        if mode not in (None, *MODES):
            raise InvalidParameterError("mode", mode, f"must be one of {', '.join(MODES)} (or None: decided per snapshot)")
        if halo_level not in (None, "groups", "subhaloes"):
            raise InvalidParameterError("halo_level", halo_level, "must be 'groups' or 'subhaloes'")
        aperture_pc = None if halo_aperture is None else float(to_internal(halo_aperture, "length", "halo_aperture"))
        if aperture_pc is not None and not 0 < aperture_pc < float("inf"):
            raise InvalidParameterError("halo_aperture", halo_aperture, "must be a positive, finite length")
        mass_min = None if halo_mass_min is None else float(to_internal(halo_mass_min, "mass", "halo_mass_min"))
        if mass_min is not None and not 0 <= mass_min < float("inf"):
            raise InvalidParameterError("halo_mass_min", halo_mass_min, "must be a mass >= 0")
        if condition_ii not in CONDITION_II:
            raise InvalidParameterError("condition_ii", condition_ii, f"must be one of {', '.join(CONDITION_II)}")
        if memory_scope not in MEMORY_SCOPES:
            raise InvalidParameterError("memory_scope", memory_scope, f"must be one of {', '.join(MEMORY_SCOPES)}")
        link_pc = DEFAULT_LINKING_LENGTH_PC if linking_length is None else float(
            to_internal(linking_length, "length", "linking_length"))
        if not 0 < link_pc < float("inf"):
            raise InvalidParameterError("linking_length", linking_length, "must be positive and finite")
        h_rec_pc = float(to_internal(h_min_recompute, "length", "h_min_recompute"))
        if not 0 <= h_rec_pc < float("inf"):
            raise InvalidParameterError("h_min_recompute", h_min_recompute, "must be >= 0 and finite")
        if min_members is not None and (isinstance(min_members, bool) or int(min_members) != min_members
                                        or min_members < 2):
            raise InvalidParameterError("min_members", min_members, "must be an integer >= 2")
        n_sim = None
        if n_sim_max is not None:
            n_sim = float(to_internal(n_sim_max, "number_density", "n_sim_max"))
            if not 0 < n_sim < float("inf"):
                raise InvalidParameterError("n_sim_max", n_sim_max, "must be a positive, finite number density")
        centre_pc = None
        if centre is not None:
            c = np.asarray(to_internal(centre, "length", "centre"), float).reshape(-1)
            if c.shape != (3,) or not np.all(np.isfinite(c)):
                raise InvalidParameterError("centre", centre, "must be 3 finite lengths")
            centre_pc = tuple(float(v) for v in c)
        tolerance = DEFAULT_DENSITY_TOLERANCE if density_tolerance is None else density_tolerance
        if isinstance(tolerance, bool) or not isinstance(tolerance, (int, float, np.floating)) or not 0 < tolerance < 1:
            raise InvalidParameterError("density_tolerance", density_tolerance, "must be a number in (0, 1)")
        if isinstance(min_chunks, bool) or int(min_chunks) != min_chunks or min_chunks < 1:
            raise InvalidParameterError("min_chunks", min_chunks, "must be a positive integer")
        if max_readers is not None and (isinstance(max_readers, bool) or not isinstance(max_readers, (int, np.integer))
                                        or max_readers < 1):
            raise InvalidParameterError("max_readers", max_readers, "must be a positive integer")
        limit = None if memory_limit is None else parse_memory(memory_limit)
        if not isinstance(resume, bool):
            raise InvalidParameterError("resume", resume, "must be True or False")
        if resume and checkpoint_dir is None:
            raise InvalidParameterError("resume", resume, "needs checkpoint_dir=, the directory of the chunk records "
                                        "to resume from")
        return cls(h_min_recompute_pc=h_rec_pc, linking_length_pc=link_pc,
                   min_members=None if min_members is None else int(min_members), centre_pc=centre_pc,
                   workers=workers, quick=bool(quick), condition_ii=condition_ii, n_sim_max_cm3=n_sim,
                   density_tolerance=float(tolerance), memory_limit=limit,
                   memory_limit_text=None if memory_limit is None else str(memory_limit), memory_scope=memory_scope,
                   region=as_region(region), min_chunks=int(min_chunks), dask=dask,
                   checkpoint_dir=None if checkpoint_dir is None else os.fspath(checkpoint_dir), resume=resume,
                   particles_dir=None if particles_dir is None else os.fspath(particles_dir), haloes=_haloes(haloes),
                   halo_aperture_pc=aperture_pc, halo_level=halo_level, halo_mass_min_Msun=mass_min, mode=mode,
                   max_readers=None if max_readers is None else int(max_readers))

    def replace(self, **changes) -> AuditOptions:
        """A copy with some fields replaced (already in internal units)."""
        return dataclasses.replace(self, **changes)

    def for_snapshot(self, snap) -> AuditOptions:
        """The options of one snapshot's audit: its halo catalogue, its region in physical pc, its mode.

        The catalogue is ``haloes`` (a path) or the one found beside the snapshot (``"auto"``; one
        that cannot be read, or belongs to another output, is skipped with a note); a comoving or
        h-scaled region is converted with the snapshot's own a and h, a ``halo=ID`` region with its
        catalogue (:func:`snapcheck.io.haloes.halo_region`); the mode is decided from the snapshot
        unless given (:func:`snapcheck.stages.mode.decide_mode`). In box mode without a galaxy
        centre, the clump stage uses the box centre for its geometry and no shrinking sphere.

        Raises
        ------
        SnapcheckError
            A ``haloes`` path that is not a catalogue of this snapshot; a ``halo=ID`` region
            without a catalogue or with an unknown ID.
        """
        catalogue, note = self._catalogue(snap)
        region = self.region
        if region is not None and region.halo is not None and region.centre is None:
            if catalogue is None:
                raise InvalidParameterError("region", region.describe(), f"needs a halo catalogue ({note})")
            region = halo_region(catalogue, snap, region.halo)
        elif region is not None and not region.is_physical:
            region = region.resolve(getattr(snap, "scale_factor", 1.0) or 1.0, getattr(snap, "little_h", None))
        mode = decide_mode(snap, self.mode)
        centre = self.centre_pc
        box = getattr(snap, "box_pc", None)
        if mode.box and centre is None and box is not None:
            centre = tuple(float(c) for c in 0.5 * np.asarray(box, float))
        return self.replace(halo_catalogue=catalogue, halo_note=note, region=region, mode=mode.mode,
                            mode_reason=mode.reason, centre_pc=centre)

    def _catalogue(self, snap) -> tuple:
        if self.haloes == "none":
            return None, "no per-halo audit (--haloes none)"
        if not getattr(snap, "files", None) or getattr(snap, "region_info", None) is not None:
            return None, "no per-halo audit: " + ("a region view of a snapshot" if getattr(snap, "files", None)
                                                   else "a snapshot built in memory")
        kwargs = {"aperture_pc": self.halo_aperture_pc, "level": self.halo_level}
        if self.haloes != "auto":
            return read_haloes(self.haloes, snap, found="given (--haloes)", **kwargs), None
        path, note = find_haloes(snap)
        if path is None:
            return None, note
        try:
            return read_haloes(path, snap, found=note, **kwargs), None
        except SnapcheckError as err:  # a file of the code's naming that is not this output's catalogue
            return None, f"halo catalogue {path} not used: {err}"

    @property
    def chunked(self) -> bool:
        """Whether the options alone ask for a chunked run (a memory limit, a region, a Dask engine or checkpoints)."""
        return (self.memory_limit is not None or self.region is not None or self.dask is not None
                or self.checkpoint_dir is not None)

    def runs_chunked(self, n_gas: int | None) -> bool:
        """Whether a snapshot of ``n_gas`` gas particles is audited in chunks with these options.

        Chunked when asked for (:attr:`chunked`), or when its estimated in-memory audit
        (:data:`~snapcheck.units.IN_MEMORY_BYTES_PER_GAS` per gas particle) exceeds
        :data:`~snapcheck.units.DEFAULT_MEMORY_BUDGET`.
        """
        return self.chunked or (n_gas is not None and n_gas * IN_MEMORY_BYTES_PER_GAS > DEFAULT_MEMORY_BUDGET)

    def settings(self, resolution_overrides: dict | None = None) -> dict:
        """summary.json's ``settings`` block (plain numbers and strings)."""
        return {"h_min_recompute_pc": self.h_min_recompute_pc, "linking_length_pc": self.linking_length_pc,
                "quick": self.quick, "condition_ii": self.condition_ii, "workers": self.workers,
                "n_sim_max_cm3": DEFAULT_N_SIM_MAX_CM3 if self.n_sim_max_cm3 is None else self.n_sim_max_cm3,
                "density_tolerance": self.density_tolerance, "memory_limit": self.memory_limit_text,
                "dask": self.dask, "region": None if self.region is None else self.region.describe(),
                "haloes": self.haloes, "mode": self.mode, "halo_aperture_pc": self.halo_aperture_pc,
                "halo_level": self.halo_level, "halo_mass_min_Msun": self.halo_mass_min_Msun,
                "resolution_overrides": {k: str(v) for k, v in (resolution_overrides or {}).items()}}


def _haloes(haloes) -> str:
    """``haloes`` of :meth:`AuditOptions.create`: None or "auto", False or "none", or a path."""
    if haloes is None or haloes is True or haloes == "auto":
        return "auto"
    if haloes is False or haloes == "none":
        return "none"
    if isinstance(haloes, (str, os.PathLike)):
        return os.fspath(haloes)
    raise InvalidParameterError("haloes", haloes, 'must be a catalogue path, "auto" or "none"')


def as_region(region) -> Region | None:
    """A :class:`Region` from a Region, a dict of :func:`~snapcheck.geometry.make_region` keywords or its text."""
    if region is None or isinstance(region, Region):
        return region
    if isinstance(region, str):
        return parse_region(region)
    if isinstance(region, dict):
        unknown = set(region) - {"centre", "radius", "box", "comoving", "h_scaled", "halo"}
        if unknown:
            raise InvalidParameterError("region", region, f"unknown keys {sorted(unknown)}; use centre and radius, "
                                        "or box")
        return make_region(**region)
    raise InvalidParameterError("region", region, 'must be a Region, a dict (centre=, radius= or box=) or text like '
                                '"sphere=5,5,5,1.5kpc"')
