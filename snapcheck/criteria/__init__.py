"""The physics of Ploeckinger et al. (2023): Jeans scales, zones, recommendations, resolution.

Resolution parameters
    Resolution
"""

from __future__ import annotations

from .resolution import Resolution

__all__ = ["Resolution"]
