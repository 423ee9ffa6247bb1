"""`snapcheck demo`: the two star-forming runs, audited as two runs of four outputs (slow, about 3-5 min).

Pins the numbers measured for the default demo (seed 1, 2000 particles, 72 Myr, e_sf = 0.2, the
softened-Jeans star-formation criterion, h_min_ratio 0.5 and 1e-4; docs/synth.md "snapcheck demo"):
6 stellar clumps (5.5e7 Msun) in the large-h_min run, none at any output of the tiny one.
"""

from __future__ import annotations

import contextlib
import io
import json

import pytest
import test_docs

import snapcheck
from snapcheck.cli import main
from snapcheck.clumps import find_clumps

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed), contextlib.redirect_stderr(printed):  # as a terminal shows both
        assert main(["demo", "-o", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    by_name = {s["name"]: s for s in summary["snapshots"]}
    DEMO_PRINTED[0] = printed.getvalue().replace(str(out), ".../demo")
    return out, summary, by_name


DEMO_PRINTED = [""]


def test_the_demo_prints_what_docs_cli_shows(demo):
    """docs/cli.md's demo example, compared as tests/test_docs.py compares every block (the demo runs once)."""
    block = next(b for b in test_docs.BLOCKS if b.page.name == "cli.md" and b.text.startswith("$ snapcheck demo -o demo"))
    ((command, expected),) = test_docs.shell_commands(block.text)
    assert command == "snapcheck demo -o demo"
    why = test_docs.output_mismatch(expected, DEMO_PRINTED[0])
    assert why is None, why
    # and the block after it: the report's verdict, read from demo/summary.json
    block = next(b for b in test_docs.BLOCKS if b.page.name == "cli.md" and "demo/summary.json" in b.text
                 and b.text.startswith("$ python"))
    ((_command, expected),) = test_docs.shell_commands(block.text)
    why = test_docs.output_mismatch(expected, demo[1]["verdict"] + "\n")
    assert why is None, why


def test_demo_writes_four_numbered_outputs_per_run_and_one_report(demo):
    out, _summary, by_name = demo
    names = sorted(p.name for p in (out / "snapshots").iterdir())
    assert names == [f"cloud_hmin_{run}_{k:04d}.hdf5" for run in ("large", "small") for k in range(4)]
    assert [round(by_name[f"cloud_hmin_large_{k:04d}.hdf5"]["time_Myr"], 6) for k in range(4)] == [0, 24, 48, 72]
    figures = {p.name for p in (out / "figures").iterdir()}
    assert {"comparison.png", "time_series.png"} <= figures
    text = (out / "index.html").read_text()
    assert "No stellar map" in text          # the t = 0 outputs have no stars: said in words, no empty map
    # the report states the demo's star formation (e_sf and criterion) in every snapshot's notes
    note = ("synthetic run (snapcheck demo): star formation of eq. 14 with e_sf = 0.2 (the paper's runs: 0.0032) "
            "where the gas is Jeans-unstable below its kernel support")
    assert all(any(n.startswith(note) for n in s["notes"]) for s in by_name.values())
    assert text.count("e_sf = 0.2 (the paper&#x27;s runs: 0.0032)") >= 8      # html-escaped, one per snapshot


def test_large_h_min_has_gas_in_the_runaway_zone_and_star_clumps_tiny_h_min_has_right_densities(demo):
    out, _summary, by_name = demo
    large, small = by_name["cloud_hmin_large_0003.hdf5"], by_name["cloud_hmin_small_0003.hdf5"]
    # the stored densities of the large-h_min run are far too low; the tiny-h_min run's are right
    assert large["gas"]["fraction_at_h_min"] > 0.99
    assert large["density_ratio"]["p99"] > 50
    assert small["density_ratio"]["p99"] == pytest.approx(1.0, abs=1e-3)
    assert large["runaway_zone"]["mass_recomputed_Msun"] > 1e7
    assert small["runaway_zone"]["mass_recomputed_Msun"] == 0
    # both runs form stars; the audit finds stellar clumps (FoF 25 pc, >= 50 members) in the large one only
    # (measured 6 clumps, 5.5e7 Msun; seeds 2 and 3: 7 and 4) and none at any output of the tiny one
    assert large["clumps"]["count"] >= 4
    assert large["clumps"]["min_members"] == 50
    assert [by_name[f"cloud_hmin_small_{k:04d}.hdf5"]["clumps"]["count"] for k in range(4)] == [0, 0, 0, 0]
    import csv
    import io

    rows = list(csv.DictReader(io.StringIO((out / "clumps.csv").read_text())))
    mass = {name: sum(float(r["mass_Msun"]) for r in rows if r["snapshot"] == name)
            for name in ("cloud_hmin_large_0003.hdf5", "cloud_hmin_small_0003.hdf5")}
    assert mass["cloud_hmin_large_0003.hdf5"] > 3e7 and mass["cloud_hmin_small_0003.hdf5"] == 0
    # the tiny run forms stars too (measured 5.2e7 Msun against 1.4e8), but where its gas is Jeans-stable at the
    # kernel scale none form: its largest FoF group of new stars has 18 members (large run: 147)
    small_stars = snapcheck.open(out / "snapshots" / "cloud_hmin_small_0003.hdf5").stars
    assert float(small_stars.masses.sum().to_value("Msun")) > 2e7
    groups = find_clumps(small_stars, min_members=2)
    assert int(max(groups["members"], default=0)) < 30
    # the time series: no clumps at t = 0, clumps by the end
    counts = [by_name[f"cloud_hmin_large_{k:04d}.hdf5"]["clumps"]["count"] for k in range(4)]
    assert counts[0] == 0 and counts[-1] == max(counts)
