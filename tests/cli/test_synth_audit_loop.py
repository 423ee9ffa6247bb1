"""``snapcheck synth`` output goes round the loop: synthesise, audit, validate."""

from __future__ import annotations

import json

import numpy as np
import pytest

import snapcheck
from snapcheck.cli import main
from snapcheck.report.json_summary import validate_summary


@pytest.mark.slow
@pytest.mark.parametrize("fmt", ["swift", "gadget"])
def test_audit_of_a_synthetic_run_recovers_its_fresh_densities(tmp_path, capsys, fmt):
    path = tmp_path / f"cloud_{fmt}.hdf5"
    assert main(["synth", str(path), "-n", "400", "--t-end", "6Myr", "--format", fmt, "-q"]) == 0
    assert main(["audit", str(path), "--json", "-", "-q"]) == 0
    summary = json.loads(capsys.readouterr().out)
    validate_summary(summary)
    entry = summary["snapshots"][0]
    # the writer records h_min (SWIFT: h_min_ratio 0.25 -> 77.46 pc; Gadget-4: MinGasHsmlFractional)
    assert entry["resolution"]["h_min_pc"] == pytest.approx(77.46, rel=1e-3)
    s = snapcheck.audit(path).snapshots[0]
    # the integrator writes fresh kernel sums: particles not held at h_min are reproduced exactly,
    # those at h_min can only gain density when the clamp is lifted
    free = ~s.arrays.at_h_min
    ratio = s.arrays.nH_recomputed / s.arrays.nH_stored
    assert free.sum() > 0.5 * s.gas.count
    assert np.median(np.abs(ratio[free] - 1)) < 1e-9
    if s.arrays.at_h_min.any():
        assert np.all(ratio[s.arrays.at_h_min] > 1 - 1e-9)
    assert entry["gas"]["fraction_at_h_min"] == pytest.approx(s.gas.fraction_at_h_min_mass)
