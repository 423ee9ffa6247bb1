"""Which numba kernels an audit compiles, by family, and where numba caches them (no numba import).

An audit's compiled code falls into families with no compiled function in common; each family's
kernels live in a few modules, and numba keeps one cache index per kernel beside them. The
command line reads this table to tell, from the cache's index files alone, whether a run will
compile (:func:`snapcheck.cli.notices.kernels_cached`), and :mod:`snapcheck.pipeline.precompile`
compiles the families on several processes at once.

Examples
--------
>>> families_for(stars=True, chunked=False)
('solve', 'tree', 'exact', 'fof')
>>> modules_of(("tree", "exact"))
('sph/_tree.py', 'stages/exact_sum.py')
"""

from __future__ import annotations

__all__ = ["FAMILY_MODULES", "FAMILY_SECONDS", "AUDIT_FAMILIES", "SYNTH_MODULES", "SYNTH_SECONDS", "families_for",
           "audit_families", "modules_of"]

FAMILY_MODULES = {
    "solve": ("sph/_solve.py", "sph/_kernel_core.py", "sph/_kernel_sum.py"),
    "tree": ("sph/_tree.py",),
    "exact": ("stages/exact_sum.py",),
    "fof": ("clumps/_fof_core.py",),
    "ghosts": ("scale/ghosts.py",),
}
"""The modules (relative to the package) of each family's kernels: the h-rho solve with the kernel
sums at given h, the kd-tree build, the exact mass sums, FoF, the chunked path's ghost filter."""
FAMILY_SECONDS = {"solve": 9.9, "tree": 2.2, "exact": 0.5, "fof": 4.4, "ghosts": 0.7}
"""Compile time of each family alone with an empty cache, on one core of the 2-core development
machine [s] (``python benchmarks/bench_compile.py --families``, 2026-12-24 at load ~1, after the
FoF kernels went from 12 to 5)."""
AUDIT_FAMILIES = ("solve", "tree", "exact")
"""The families every audit runs: the density of every gas particle and the exact zone masses."""
SYNTH_MODULES = ("synth/gravity.py", "synth/hydro.py")
"""The modules of the built-in integrator's numba kernels (``snapcheck synth``, ``snapcheck demo``)."""
SYNTH_SECONDS = 13.0
"""Their compile time with an empty cache [s], compiled on first use by the integrator itself: a
fresh clone's ``snapcheck demo`` compiled for 26 s in all, 13 s of it the audit's families ahead."""


def families_for(stars: bool, chunked: bool) -> tuple:
    """The families an audit runs: FoF only for snapshots with stars, the ghost filter only chunked."""
    return AUDIT_FAMILIES + (("fof",) if stars else ()) + (("ghosts",) if chunked else ())


def audit_families(snapshots=(), chunked: bool = False) -> tuple:
    """The families an audit of ``snapshots`` runs (:func:`families_for`; FoF when one of them has stars)."""
    return families_for(any(_count(snap, "stars") for snap in snapshots), chunked)


def _count(snap, ptype: str) -> int:
    try:
        return int(snap.particle_counts.get(ptype, 0))
    except (AttributeError, TypeError, ValueError):
        return 0


def modules_of(families) -> tuple:
    """The kernel modules of ``families``, each once, in order."""
    return tuple(dict.fromkeys(m for f in families for m in FAMILY_MODULES[f]))
