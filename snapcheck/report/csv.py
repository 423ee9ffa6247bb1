"""clumps.csv, zones.csv, haloes.csv, series.csv: the report's tables as CSV, one row per clump, zone, halo or output.

Column names carry their units (``mass_Msun``, ``x_pc``); the ``snapshot`` column names the file,
``redshift`` and ``scale_factor`` the output's z and a.
"""

from __future__ import annotations

import pandas as pd

__all__ = ["clumps_csv", "zones_csv", "snapshots_csv", "haloes_csv", "series_csv"]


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


def haloes_csv(result) -> str:
    """Every halo of every snapshot with a catalogue, and the gas outside them (``halo_id`` -1): haloes.csv."""
    return _csv(result.tables["haloes"])


def series_csv(result) -> str:
    """The outputs of each run in time order, against redshift or time (``series`` numbers the runs)."""
    return _csv(result.tables["series"])
