"""The report writers draw and write what an AuditResult holds (hand-made numbers, no snapshot)."""

from __future__ import annotations

import csv
import io
import json
import math
import re

import jsonschema
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from snapcheck_testing.fakes import fake_result, fake_snapshot_audit

from snapcheck.pipeline import AuditResult
from snapcheck.report import REPORT_FILES, write_report
from snapcheck.report.json_summary import load_schema, validate_summary
from snapcheck.stages import default_min_members

DESIGN_KEYS = {
    "resolution": {"particle_mass_Msun", "softening_pc", "h_min_pc", "eta", "kernel", "softening_mode", "source"},
    "gas": {"count", "mass_Msun", "n_H_hmin_cm3", "fraction_at_h_min"},
    "runaway_zone": {"mass_stored_Msun", "mass_recomputed_Msun", "log_mass_stored", "log_mass_recomputed",
                     "condition_ii"},
    "density_ratio": {"median", "p90", "p99", "max"},
    "clumps": {"count", "count_outside_centre", "count_massive", "linking_length_pc", "min_members"},
    "recommendations": {"h_min_max_pc", "softening_min_subk_pc", "messages"},
}


def test_default_min_members_reproduces_the_papers_50_and_18():
    # Ploeckinger et al. (2023) sec. 4: 50 members for m_B = 1e5 Msun, 18 for 8e5 Msun
    assert default_min_members(1e5) == 50
    assert default_min_members(8e5) == 18
    # the minimum clump mass then grows by the paper's "factor of ~2.9"
    assert default_min_members(8e5) * 8e5 / (default_min_members(1e5) * 1e5) == pytest.approx(2.9, abs=0.05)


def test_summary_has_every_design_key_and_validates_against_the_schema():
    summary = fake_result(2).summary
    validate_summary(summary)
    assert summary["snapcheck_version"] and summary["verdict"]
    for entry in summary["snapshots"]:
        for key in ("snapshot", "code", "time_Myr", "redshift", "verdict"):
            assert key in entry
        for group, keys in DESIGN_KEYS.items():
            assert keys <= set(entry[group]), group
    entry = summary["snapshots"][0]
    assert entry["runaway_zone"]["log_mass_recomputed"] == pytest.approx(math.log10(2.1e9), abs=1e-4)
    ratio = fake_snapshot_audit(name="run_0000.hdf5", time_Myr=100.0, seed=0).arrays
    ratio = ratio.nH_recomputed / ratio.nH_stored
    assert entry["density_ratio"]["p99"] == pytest.approx(np.quantile(ratio, 0.99), rel=1.2e-4)
    assert entry["resolution"]["sources"]["h_min"] == "command line"


def test_schema_rejects_a_summary_missing_the_zone_mass():
    summary = fake_result(1).summary
    del summary["snapshots"][0]["runaway_zone"]["mass_recomputed_Msun"]
    with pytest.raises(jsonschema.ValidationError):
        validate_summary(summary)
    assert load_schema()["$schema"].endswith("2020-12/schema")


@settings(max_examples=30, deadline=None)
@given(m_stored=st.one_of(st.just(0.0), st.floats(1e-3, 1e13)), m_rec=st.one_of(st.just(0.0), st.floats(1e-3, 1e13)))
def test_log_zone_mass_is_null_exactly_when_the_mass_is_zero(m_stored, m_rec):
    s = fake_snapshot_audit(n_gas=50, n_stars=0, n_clumps=0, zone_mass_stored=m_stored, zone_mass=m_rec)
    entry = AuditResult([s]).summary["snapshots"][0]["runaway_zone"]
    validate_summary(AuditResult([s]).summary)
    for mass, log in ((m_stored, entry["log_mass_stored"]), (m_rec, entry["log_mass_recomputed"])):
        if mass == 0:
            assert log is None
        else:
            assert log == pytest.approx(math.log10(mass), abs=1e-4)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """One report of three snapshots of one run (drawn once: figures are the slow part)."""
    result = fake_result(3, same_run=True)
    out = tmp_path_factory.mktemp("report") / "rep"
    index = write_report(result, out)
    return result, out, index


@pytest.mark.slow
def test_report_directory_holds_every_file_and_csv_matches_the_tables(report):
    result, out, index = report
    assert index == out / "index.html"
    for name in REPORT_FILES:
        assert (out / name).is_file(), name
    pngs = sorted((out / "figures").glob("*.png"))
    # 6 figures per snapshot (with the zone-gas map) + the side-by-side comparison + the time series
    assert len(pngs) == 20
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)
    rows = list(csv.DictReader(io.StringIO((out / "clumps.csv").read_text())))
    assert len(rows) == 9 and {r["snapshot"] for r in rows} == {"run_0000.hdf5", "run_0001.hdf5", "run_0002.hdf5"}
    assert float(rows[0]["mass_Msun"]) == 2e8
    zones = list(csv.DictReader(io.StringIO((out / "zones.csv").read_text())))
    runaway = [z for z in zones if z["zone"].startswith("runaway") and z["snapshot"] == "run_0000.hdf5"]
    assert float(runaway[0]["mass_recomputed_Msun"]) == pytest.approx(2.1e9)
    summary = json.loads((out / "summary.json").read_text())
    validate_summary(summary)
    assert len(summary["snapshots"]) == 3


@pytest.mark.slow
def test_html_is_self_contained_with_the_verdict_first(report):
    result, out, index = report
    text = index.read_text()
    body = text[text.index("<body>"):]
    assert body.index('id="verdict"') < body.index("<h2")
    # the page's own numbers use the one number format: M_zone (recomputed) = 2.1e9 Msun of the fake
    assert '<td class="l">M_zone, recomputed densities</td><td class="" data-v="2100000000.0">2.10e9</td>' in body
    # every figure is embedded; nothing is fetched from anywhere
    assert len(re.findall(r'<img src="data:image/png;base64,', text)) == 20
    # nothing is fetched: every src is a data URI, every link a section of the page or a file beside it
    assert not re.search(r'src="(?!data:)', text)
    links = re.findall(r'href="([^"]*)"', text)
    assert links and all(h.startswith("#") or re.fullmatch(r"figures/[\w.-]+\.(pdf|png)", h) for h in links)
    # every page-internal link has its target, and every figure linked is written
    ids = set(re.findall(r'id="([^"]+)"', text))
    assert {h[1:] for h in links if h.startswith("#")} <= ids
    assert all((out / h).is_file() for h in links if h.startswith("figures/"))
    assert "default-src 'none'" in text
    # text from the audit is escaped
    assert "a note &lt;with&gt; markup &amp; ampersand" in text


@pytest.mark.slow
def test_several_snapshots_of_one_run_get_a_comparison_and_a_time_series(report):
    result, out, index = report
    assert result.same_run
    names = {p.name for p in (out / "figures").glob("*.png")}
    assert {"comparison.png", "time_series.png"} <= names
    text = index.read_text()
    assert '<h2 id="comparison">Comparison</h2>' in text and text.count("run_000") >= 6
    # snapshots with different h_min are not one run: no time series
    assert not fake_result(2, same_run=False).same_run


def test_a_failure_while_writing_leaves_nothing_behind(tmp_path, monkeypatch):
    import snapcheck.report as report_mod
    import snapcheck.report.csv as csv_mod

    def broken(result):
        raise OSError("disk full")

    monkeypatch.setattr(report_mod, "render_pngs", lambda result: {"0_stars": b"\x89PNG"})
    monkeypatch.setattr(csv_mod, "zones_csv", broken)
    with pytest.raises(OSError):
        write_report(fake_result(1), tmp_path / "rep")
    assert list(tmp_path.iterdir()) == []


def test_colour_scales_are_shared_by_all_snapshots():
    from snapcheck.report.figures import colour_scales

    result = fake_result(2)
    scales = colour_scales(result.snapshots)
    for s in result.snapshots:
        for nH in (s.arrays.nH_stored, s.arrays.nH_recomputed):
            assert scales.log_nH_range[0] <= math.log10(nH.min()) and math.log10(nH.max()) <= scales.log_nH_range[1]
    # the phase colour scale spans the heaviest pixel of any panel: at least one particle mass
    assert scales.phase_norm.vmax >= math.log10(1e5)
    assert scales.map_norm.vmax > scales.map_norm.vmin > 0


def test_report_tables_print_numbers_in_the_one_format():
    """snapcheck.units.format_number everywhere: "2.10e9" and "1050", never Python's "2.1e+09" or "1.05e+03"."""
    from snapcheck.report.html import render_html

    page = render_html(fake_result(3), {})
    cells = re.findall(r"<td[^>]*>([^<]*)</td>", page)
    assert len(cells) > 100
    assert [c for c in cells if re.search(r"\de[+]|\de-0", c)] == []
    # the fake's zone mass 2.1e9 Msun and the third snapshot's h_min 77.5 / 100 = 0.775 pc
    assert "2.10e9" in cells and "0.775" in cells
