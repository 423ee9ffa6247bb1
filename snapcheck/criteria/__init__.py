"""The physics of Ploeckinger et al. (2023): Jeans scales, zones, recommendations, resolution.

Pure physics: no I/O. Every function takes unyt quantities, broadcasts over arrays of n_H and T,
and returns unyt quantities.

Resolution parameters
    Resolution (m_B, epsilon, h_min, eta_res, kernel, softening mode; presets)
Newtonian and softened Jeans scales (Appendix A; :mod:`snapcheck.criteria.jeans`)
    free_fall_time, free_fall_ratio, jeans_length, jeans_mass,
    softened_jeans_length, softened_jeans_mass, softened_jeans_ratio
"""

from __future__ import annotations

from .jeans import (
    free_fall_ratio,
    free_fall_time,
    jeans_length,
    jeans_mass,
    softened_jeans_length,
    softened_jeans_mass,
    softened_jeans_ratio,
)
from .resolution import Resolution

__all__ = [
    # resolution parameters
    "Resolution",
    # Jeans scales
    "free_fall_time",
    "free_fall_ratio",
    "jeans_length",
    "jeans_mass",
    "softened_jeans_length",
    "softened_jeans_mass",
    "softened_jeans_ratio",
]
