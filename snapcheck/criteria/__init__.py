"""The physics of Ploeckinger et al. (2023): Jeans scales, zones, recommendations, resolution.

Pure physics: no I/O. Every function takes unyt quantities, broadcasts over arrays of n_H and T,
and returns unyt quantities.

Resolution parameters
    Resolution (m_B, epsilon, h_min, eta_res, kernel, softening mode; presets)
Newtonian and softened Jeans scales (Appendix A; :mod:`snapcheck.criteria.jeans`)
    free_fall_time, free_fall_ratio, jeans_length, jeans_mass,
    softened_jeans_length, softened_jeans_mass, softened_jeans_ratio
Smoothing lengths and zones (sec. 3; :mod:`snapcheck.criteria.zones`)
    smoothing_length, nH_at_h_min, runaway_zone, RunawayZone, classify, zone_name, ZONE_NAMES,
    RUNAWAY_FLAG, jeans_resolved_temperature, jeans_resolved_lines,
    temperature_at_jeans_length, temperature_at_softened_jeans_length
Recommendations (eqs. 11, 13, 15)
    max_h_min, min_softening_subk, min_l_soft_subk
The density-temperature plane as arrays (:mod:`snapcheck.criteria.plane`)
    criteria_plane, PlaneCurves
The recommendation in the code's own parameter (:mod:`snapcheck.criteria.run_parameters`)
    RunParameters, SofteningRule, HMinRule, AdaptiveSoftening, ParameterAdvice, advise, zone_rows

The names are imported from their modules on first use, so that opening a snapshot (which needs
:class:`Resolution` only) does not import the Jeans-scale solvers.
"""

from __future__ import annotations

from .._lazy import lazy_names

_HOMES = {  # public name -> the module that defines it, imported on first use (PEP 562)
    **dict.fromkeys(('free_fall_ratio', 'free_fall_time', 'jeans_length', 'jeans_mass', 'softened_jeans_length', 'softened_jeans_mass', 'softened_jeans_ratio'), '.jeans'),
    **dict.fromkeys(('PlaneCurves', 'criteria_plane'), '.plane'),
    **dict.fromkeys(('Resolution',), '.resolution'),
    **dict.fromkeys(('RunParameters', 'SofteningRule', 'HMinRule', 'AdaptiveSoftening', 'ParameterAdvice', 'advise', 'zone_rows'), '.run_parameters'),
    **dict.fromkeys(('RUNAWAY_FLAG', 'ZONE_NAMES', 'RunawayZone', 'classify', 'jeans_resolved_lines', 'jeans_resolved_temperature', 'max_h_min', 'min_l_soft_subk', 'min_softening_subk', 'nH_at_h_min', 'runaway_zone', 'smoothing_length', 'temperature_at_jeans_length', 'temperature_at_softened_jeans_length', 'zone_name'), '.zones'),
}

__all__ = [  # grouped as in the module docstring
    "Resolution",
    "free_fall_time", "free_fall_ratio", "jeans_length", "jeans_mass", "softened_jeans_length", "softened_jeans_mass",
    "softened_jeans_ratio",
    "smoothing_length", "nH_at_h_min", "runaway_zone", "RunawayZone", "classify", "zone_name", "ZONE_NAMES",
    "RUNAWAY_FLAG", "jeans_resolved_temperature", "jeans_resolved_lines", "temperature_at_jeans_length",
    "temperature_at_softened_jeans_length",
    "max_h_min", "min_softening_subk", "min_l_soft_subk",
    "criteria_plane", "PlaneCurves",
    "RunParameters", "SofteningRule", "HMinRule", "AdaptiveSoftening", "ParameterAdvice", "advise", "zone_rows",
]


__getattr__, __dir__ = lazy_names(__name__, _HOMES, __all__)
