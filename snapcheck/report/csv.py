"""clumps.csv and zones.csv: the report's tables as CSV, one row per clump or zone per snapshot.

Column names carry their units (``mass_Msun``, ``x_pc``); the ``snapshot`` column names the file.
"""

from __future__ import annotations

import pandas as pd

__all__ = ["clumps_csv", "zones_csv", "snapshots_csv"]


def _csv(table: pd.DataFrame) -> str:
    return table.to_csv(index=False, float_format="%.6g", lineterminator="\n")


def clumps_csv(result) -> str:
    """The clump catalogue of every snapshot (FoF on stars; ``outside_centre``: beyond 3 kpc)."""
    return _csv(result.tables["clumps"])


def zones_csv(result) -> str:
    """Gas mass [Msun] and particle count in each sec. 3.2 zone and the runaway zone, stored vs recomputed."""
    return _csv(result.tables["zones"])


def snapshots_csv(result) -> str:
    """The comparison table: one row per snapshot."""
    return _csv(result.tables["snapshots"])
