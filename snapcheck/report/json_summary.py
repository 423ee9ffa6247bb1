"""summary.json: the machine-readable result of an audit, and its JSON schema.

The keys are those of DESIGN.md ("summary.json") and are stable; the schema that pins them is
``summary_schema.json`` next to this module (JSON Schema draft 2020-12). Plain floats carry their
unit in their key (``_Msun``, ``_pc``, ``_cm3``, ``_Myr``); a quantity that does not exist (no
h_min, so n_H,hmin is infinite; no gas in the zone, so no log mass) is ``null``.

Besides the keys of DESIGN.md, each snapshot's entry has its ``status`` ("ok", "flagged",
"undetermined") with ``undetermined_reasons``, ``gas.nonconverged_count`` and
``nonconverged_mass_Msun``, ``runaway_zone.zone_table_method``, and the recommendations at both
densities, ``recommendations.at_n_sim_max`` and ``recommendations.at_highest_recomputed`` (the
block's own ``h_min_max_pc`` and ``softening_min_subk_pc`` are those at the highest recomputed density).
"""

from __future__ import annotations

import json
from functools import lru_cache
from importlib import resources

__all__ = ["SCHEMA_FILE", "load_schema", "validate_summary", "summary_text"]

SCHEMA_FILE = "summary_schema.json"
"""File name of the schema inside the ``snapcheck.report`` package."""


@lru_cache(maxsize=1)
def _schema_text() -> str:
    return resources.files(__package__).joinpath(SCHEMA_FILE).read_text(encoding="utf-8")


def load_schema() -> dict:
    """Return the JSON schema of summary.json as a dict."""
    return json.loads(_schema_text())


def validate_summary(summary: dict) -> None:
    """Check ``summary`` against the schema.

    Raises
    ------
    jsonschema.ValidationError
        When a key is missing or has the wrong type (jsonschema is in the ``test`` extra).
    """
    import jsonschema

    jsonschema.validate(summary, load_schema())


def summary_text(summary: dict) -> str:
    """summary.json's text: indented, no NaN or infinity (those are written as null upstream)."""
    return json.dumps(summary, indent=2, allow_nan=False) + "\n"
