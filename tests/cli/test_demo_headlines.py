"""The demo's closing lines: each run's verdict at its last output, in the SnapshotAudit vocabulary."""

import snapcheck
from snapcheck.cli.demo import clump_numbers, headlines


def test_headlines_name_the_run_its_last_output_and_the_verdict(fixture_file):
    s = snapcheck.audit(fixture_file("swift/coldbox_hmin_large_0004.hdf5"), quick=True).snapshots[0]
    (line,) = headlines([("large", 0.25)], {"large": s}, {"large": "cloud_hmin_large"})
    assert line.startswith("cloud_hmin_large (h_min_ratio 0.25; last output coldbox_hmin_large_0004.hdf5, t = 78.2 Myr): ")
    assert line.endswith(s.verdict.sentence) and "runaway collapse zone" in line
    n = clump_numbers(s)
    assert n["zone_recomputed_Msun"] == s.gas.zone_mass_Msun("recomputed") > 1e9 and n["clumps"] == 0
