"""``snapcheck audit`` of a cosmological SWIFT multi-file output, by virtual file, member and stem.

The report's resolution table must show the softening and h_min in effect at the output's
redshift (fixtures/swift_cosmo README, section 6) with where each came from.
"""

from __future__ import annotations

import html
import json
import re

import pytest

from snapcheck.cli import main

PC_CM = 3.08567758149e18
CASES = {  # how the output is named -> (output, softening [pc], h_min [pc])
    "virtual z=2.5": ("snap_0003", "snap_0003/snap_0003.hdf5", 3000.0, 464.758),
    "member z=2.5": ("snap_0003", "snap_0003/snap_0003.0.hdf5", 3000.0, 464.758),
    "stem z=2.5": ("snap_0003", "snap_0003/snap_0003.hdf5:stem", 3000.0, 464.758),
    "virtual z=9": ("snap_0000", "snap_0000/snap_0000.hdf5", 1500.0, 232.379),
}


def _resolution_table(index_html: str) -> dict:
    start = re.search(r"<h3[^>]*>Resolution parameters</h3>", index_html).start()
    table = index_html[start:index_html.index("</table>", start)]
    rows = {}
    for row in re.findall(r"<tr>(.*?)</tr>", table, flags=re.S)[1:]:
        cells = [html.unescape(c) for c in re.findall(r"<td[^>]*>(.*?)</td>", row, flags=re.S)]
        rows[cells[0]] = cells[1:]
    return rows


@pytest.mark.parametrize("case", sorted(CASES))
def test_audit_report_shows_softening_and_h_min_in_effect_with_sources(fixture_file, tmp_path, case):
    _, relative, eps_pc, h_min_pc = CASES[case]
    relative, _, stem = relative.partition(":")
    path = fixture_file("swift_cosmo/" + relative)
    if stem:
        path = path.with_suffix("")  # snap_0003: the stem of the set
    out = tmp_path / "report"
    assert main(["audit", str(path), "-o", str(out), "-q"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    (snap,) = summary["snapshots"]
    res = snap["resolution"]
    assert res["softening_pc"] * 3.0856775814913673e18 / PC_CM == pytest.approx(eps_pc, rel=1e-6)
    assert res["h_min_pc"] * 3.0856775814913673e18 / PC_CM == pytest.approx(h_min_pc, rel=2e-6)
    assert snap["redshift"] == pytest.approx(2.5 if "2.5" in case else 9.0, rel=1e-12)
    table = _resolution_table((out / "index.html").read_text())
    softening = table["softening epsilon"]
    h_min = table["minimum smoothing length h_min (SWIFT h)"]
    assert float(softening[0]) == pytest.approx(eps_pc, rel=1e-3) and softening[1] == "pc"
    assert float(h_min[0]) == pytest.approx(h_min_pc, rel=1e-3) and h_min[1] == "pc"
    assert softening[2].startswith("in effect at this output: PartType0/Softenings")
    assert f"gives {eps_pc:g} pc" in softening[2]  # the header-a rule's value beside it
    assert "SPH:h_min_ratio = 0.1" in h_min[2] and "in effect at this output" in h_min[2]
    assert table["kernel"][:1] == ["wendland_c2"] and "Kernel function" in table["kernel"][-1]
