"""The "not_applicable" status of stage "verdict" (a moving mesh; issue 24) and its place in summary.json."""

from snapcheck.report.json_summary import load_schema
from snapcheck.stages.verdict import STATUSES


def test_every_status_is_allowed_by_the_schema_and_no_other():
    schema = load_schema()
    top = schema["properties"]["status"]["enum"]
    per_snapshot = schema["properties"]["snapshots"]["items"]["properties"]["status"]["enum"]
    assert tuple(top) == STATUSES and tuple(per_snapshot) == STATUSES
    assert "not_applicable" in STATUSES
