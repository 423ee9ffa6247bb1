"""The audit's stages: small functions that take what they need and return frozen results.

==================  ===================================  ===============================================
module              function                             result (combine rule)
==================  ===================================  ===============================================
:mod:`.read`        ``read_info``, ``read_gas``          SnapshotInfo, GasColumns (per particle)
:mod:`.density`     ``recompute``                        DensitySolve (per particle)
:mod:`.gas`         ``gas_partials``                     GasPartials: ``a + b`` / ``GasPartials.combine``
:mod:`.clumps`      ``find_star_clumps``                 ClumpResult (whole snapshot)
:mod:`.recommend`   ``recommend``                        Recommendations (from combined partials)
:mod:`.figure_data` ``figure_data``                      FigureData (criteria curves, stellar map)
:mod:`.verdict`     ``judge``                            Verdict (status, reasons, sentence)
==================  ===================================  ===============================================

:mod:`.partials` holds the additive building blocks (fixed-grid histograms, zone tallies) and
:mod:`.result` the :class:`RunResult` a runner hands to the audit's finish. :func:`snapcheck.audit`
runs them in this order; a chunked audit runs read/density/gas per chunk, combines the
GasPartials, and runs the rest once (docs/architecture.md); :class:`snapcheck.pipeline.SnapshotAudit`
is made of the results.
"""

from __future__ import annotations

from .clumps import ClumpResult, default_min_members, find_star_clumps
from .density import DensitySolve, recompute
from .figure_data import FigureData, figure_data
from .gas import GasPartials, gas_partials
from .partials import (
    LOG_NH_EDGES,
    LOG_T_EDGES,
    MassHistogram,
    PhaseHistogram,
    RatioHistogram,
    ZoneTally,
)
from .read import GasArrays, GasColumns, SnapshotInfo, read_gas, read_info
from .recommend import Recommendation, Recommendations, recommend
from .result import RunResult
from .verdict import Verdict, judge, minimum_gas_particles

__all__ = [
    "SnapshotInfo", "GasColumns", "read_info", "read_gas",
    "DensitySolve", "recompute",
    "GasPartials", "gas_partials", "PhaseHistogram", "MassHistogram", "RatioHistogram", "ZoneTally",
    "LOG_NH_EDGES", "LOG_T_EDGES",
    "ClumpResult", "find_star_clumps", "default_min_members",
    "Recommendation", "Recommendations", "recommend",
    "FigureData", "figure_data",
    "Verdict", "judge", "minimum_gas_particles",
    "GasArrays", "RunResult",
]
