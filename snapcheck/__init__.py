"""snapcheck: audit SPH simulation snapshots for artificial clumping.

snapcheck implements the resolution criteria of Ploeckinger, Nobels, Schaller & Schaye (2023,
MNRAS 528, 2930): when the minimum smoothing length h_min is too large for the gravitational
softening, dense gas collapses below h_min, its stored SPH density is underestimated and
artificial star clumps form. snapcheck reads a snapshot, recomputes the gas densities as if
h_min were zero, measures the gas mass in the runaway collapse zone, finds dense star clumps,
and says which resolution parameters avoid the problem.

The public API (every name below is importable as ``snapcheck.<name>``):

Opening snapshots
    open, Snapshot, ParticleSet
Resolution parameters
    Resolution
Density recomputation
    recompute_density, DensityResult
Criteria (the paper's physics)
    criteria (subpackage), runaway_zone
Pre-flight of a run's parameter file
    params (subpackage), check_parameters
Clumps
    clumps (subpackage), find_clumps
Audit
    audit, AuditOptions, AuditResult, pipeline (subpackage), precompile (numba's kernels compiled
    on every core before a first audit)
Errors
    SnapcheckError and its subclasses in :mod:`snapcheck.errors`

Names are resolved on first use (PEP 562), so ``import snapcheck`` is cheap and does not compile
any numba code until a function that needs it is called.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

__cite__ = r"""@article{Ploeckinger2023,
  author  = {Ploeckinger, Sylvia and Nobels, Folkert S. J. and Schaller, Matthieu and Schaye, Joop},
  title   = {Resolution criteria to avoid artificial clumping in Lagrangian hydrodynamic
             simulations with a multiphase interstellar medium},
  journal = {Monthly Notices of the Royal Astronomical Society},
  year    = {2024},
  volume  = {528},
  pages   = {2930--2955},
  doi     = {10.1093/mnras/stad3935}
}"""

# name -> "module:attribute" (attribute empty for a subpackage)
_LAZY = {
    # opening snapshots
    "open": "snapcheck.io:open",
    "Snapshot": "snapcheck.io:Snapshot",
    "ParticleSet": "snapcheck.io:ParticleSet",
    # resolution parameters
    "Resolution": "snapcheck.criteria.resolution:Resolution",
    "io": "snapcheck.io:",
    # density recomputation
    "sph": "snapcheck.sph:",
    "recompute_density": "snapcheck.sph:recompute_density",
    "DensityResult": "snapcheck.sph:DensityResult",
    # criteria
    "criteria": "snapcheck.criteria:",
    "runaway_zone": "snapcheck.criteria.zones:runaway_zone",
    # pre-flight of a parameter file
    "params": "snapcheck.params:",
    "check_parameters": "snapcheck.params:check_parameters",
    # clumps
    "clumps": "snapcheck.clumps:",
    "find_clumps": "snapcheck.clumps:find_clumps",
    # synthetic snapshots
    "synth": "snapcheck.synth:",
    # audit
    "audit": "snapcheck.pipeline:audit",
    "AuditResult": "snapcheck.pipeline:AuditResult",
    "AuditOptions": "snapcheck.options:AuditOptions",
    "pipeline": "snapcheck.pipeline:",
    "precompile": "snapcheck.pipeline.precompile:precompile",
    # units and errors
    "units": "snapcheck.units:",
    "errors": "snapcheck.errors:",
    "SnapcheckError": "snapcheck.errors:SnapcheckError",
}

__all__ = ["__version__", "__cite__", *_LAZY]


def __getattr__(name: str):
    try:
        target = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'snapcheck' has no attribute {name!r}") from None
    module_name, _, attribute = target.partition(":")
    module = importlib.import_module(module_name)
    value = getattr(module, attribute) if attribute else module
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
