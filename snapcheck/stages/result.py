"""What a runner hands to the audit's finish: :class:`RunResult`.

The in-memory runner (:mod:`snapcheck.pipeline.in_memory`) and the chunked one
(:mod:`snapcheck.scale.runner`) both end with the gas stages' additive result combined over every
particle, and hand it, with how it was computed, to one ``finish`` (:mod:`snapcheck.pipeline.audit`)
that runs clumps (unless the runner did), recommendations, figures and verdict.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

from .clumps import ClumpResult
from .gas import GasPartials
from .haloes import HaloGasPartials
from .read import GasArrays, SnapshotInfo

__all__ = ["RunResult"]


@dataclass(frozen=True)
class RunResult:
    """The gas stages of one snapshot, combined, and how they ran.

    Attributes
    ----------
    info : SnapshotInfo
    partials : GasPartials
        Combined over every gas particle (of the region).
    notes : tuple of str
        The runner's notes (quick mode, unconverged particles, the engine).
    arrays : GasArrays or None
        Per-particle arrays (in-memory runs only).
    engine : dict or None
        summary.json's ``engine`` block (None: in memory).
    clumps : ClumpResult or None
        The clump stage when the runner computed it (chunked runs); None: ``finish`` runs the
        in-memory stage on the snapshot.
    star_map : callable or None
        ``star_map(clumps) -> (map dict, notes)`` (a chunked run's additive map); None: the
        in-memory map of the snapshot's stars.
    haloes : HaloGasPartials or None
        The per-halo gas partials over every gas particle (None: no halo catalogue).
    halo_stars : callable or None
        ``halo_stars(clump table) -> HaloStarPartials`` (a chunked run's pass over the star
        chunks); None: ``finish`` computes them from the snapshot's stars.
    particle_files : ParticleFiles or None
        The per-particle audit files (``particles_dir``), their gas rows recorded: ``finish``
        adds the stars' clump IDs and assembles them (:class:`snapcheck.scale.particles.ParticleFiles`).
    particle_chunks : tuple of int
        The chunks whose gas row records the files take.
    close : callable or None
        ``close() -> dict``: ends a chunked run's record of every process (peak memory, reads,
        open files) once its last pass is done (the star map and the stars per halo run in
        ``finish``); ``finish`` adds the entries to ``engine``. None: nothing to end (in memory).
    """

    info: SnapshotInfo
    partials: GasPartials = field(repr=False)
    notes: tuple = ()
    arrays: GasArrays | None = field(default=None, repr=False)
    engine: dict | None = None
    clumps: ClumpResult | None = field(default=None, repr=False)
    star_map: Callable | None = field(default=None, repr=False)
    haloes: HaloGasPartials | None = field(default=None, repr=False)
    halo_stars: Callable | None = field(default=None, repr=False)
    particle_files: object | None = field(default=None, repr=False)
    particle_chunks: tuple = ()
    close: Callable | None = field(default=None, repr=False)
