"""`snapcheck synth` and `snapcheck demo`: written snapshots read back, the runaway-collapse demo."""

import json

import h5py
import numpy as np
import pytest

import snapcheck
from snapcheck.cli import main
from snapcheck.cli.demo import density_comparison


def test_synth_swift_snapshot_opens_with_snapcheck_and_by_hand(tmp_path):
    out = tmp_path / "fig2.hdf5"
    assert main(["synth", str(out), "--setup", "fig2_clumped", "--seed", "3", "-q"]) == 0
    snap = snapcheck.open(out)
    assert snap.code == "SWIFT" and len(snap.gas) == 100
    res = snap.resolution
    assert float(res.softening.to_value("pc")) == pytest.approx(200.0)
    assert float(res.h_min.to_value("pc")) == pytest.approx(77.46, abs=0.01)     # 0.25 x 3 x 200 / 1.936492
    assert res.eta == pytest.approx(1.2348) and res.kernel == "wendland_c2"
    with h5py.File(out, "r") as fh:
        params = fh["Parameters"].attrs
        assert float(params["SPH:h_min_ratio"]) == pytest.approx(0.25)
        assert float(params["SPH:resolution_eta"]) == pytest.approx(1.2348)
        assert float(np.ravel(fh["Units"].attrs["Unit length in cgs (U_L)"])[0]) == pytest.approx(3.08567758149e21)
        assert fh["HydroScheme"].attrs["Kernel function"] == b"Wendland C2"           # as SWIFT writes it
        eps_kpc = fh["GravityScheme"].attrs["Maximal physical baryon softening length (Plummer equivalent) [internal units]"]
        assert float(np.ravel(eps_kpc)[0]) == pytest.approx(0.2)
        h = fh["PartType0/SmoothingLengths"][:] * 1e3       # kpc -> pc
    # the clump of 1e6 cm^-3 sits far below h_min: every particle is clamped
    np.testing.assert_allclose(h, 77.46, atol=0.01)
    np.testing.assert_allclose(snap.gas.smoothing_lengths.to_value("pc"), h, rtol=1e-6)


def test_synth_gadget_snapshot_records_min_gas_hsml_and_neighbours(tmp_path):
    out = tmp_path / "sphere.hdf5"
    assert main(["synth", str(out), "--setup", "cold_sphere", "-n", "200", "--t-end", "5Myr", "--format", "gadget",
                 "--h-min-ratio", "0.1", "--softening", "100pc", "-q"]) == 0
    snap = snapcheck.open(out)
    assert snap.code == "Gadget-4" and len(snap.gas) == 200
    assert float(snap.time.to_value("Myr")) == pytest.approx(5.0)
    assert float(snap.resolution.h_min.to_value("pc")) == pytest.approx(0.1 * 300 / 1.936492, rel=1e-6)
    with h5py.File(out, "r") as fh:
        assert int(fh["Parameters"].attrs["DesNumNgb"]) == 57
        assert float(fh["Parameters"].attrs["MinGasHsmlFractional"]) == pytest.approx(0.1 * 3 / 2.8, rel=1e-6)   # support 3 eps x ratio
    # stored densities are the run's own kernel sums: recomputing with the same h_min gives them back
    d = snapcheck.recompute_density(snap, h_min=snap.resolution.h_min)
    np.testing.assert_allclose(d.densities.to_value("Msun/pc**3"), snap.gas.densities.to_value("Msun/pc**3"),
                               rtol=2e-3)


@pytest.mark.parametrize("argv, message", [
    (["--n-particles", "5"], "--n-particles"),
    (["--h-min-ratio", "-1"], "--h-min-ratio"),
])
def test_synth_bad_input_is_one_error_line_and_exit_2(tmp_path, capsys, argv, message):
    assert main(["synth", str(tmp_path / "x.hdf5"), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("snapcheck: error:") and message in err[0]
    assert not (tmp_path / "x.hdf5").exists()


def test_synth_refuses_missing_output_directory(tmp_path, capsys):
    assert main(["synth", str(tmp_path / "nope" / "x.hdf5")]) == 2
    assert "does not exist" in capsys.readouterr().err


@pytest.mark.slow
def test_demo_large_h_min_underestimates_the_densest_gas_tiny_h_min_does_not(tmp_path, capsys):
    """Setup (c), seed 1, 1200 particles, 32 Myr: the Must-show comparison of the issue.

    Measured (2 cores): large h_min (ratio 0.25, 77.5 pc) densest 1 % recomputed/stored 3.5, all
    gas at h_min; tiny h_min (1e-4) 1.000. The 2500-particle default demo gives 3.6 and 1.000
    (3000 particles: 4.2 and 1.000).
    """
    assert main(["demo", "-o", str(tmp_path), "-n", "1200", "--seed", "1", "--outputs", "1", "--t-end", "32Myr"]) == 0
    out = capsys.readouterr().out
    assert "densest 1 %" in out
    large = density_comparison(snapcheck.open(tmp_path / "snapshots" / "cloud_hmin_large.hdf5"))
    small = density_comparison(snapcheck.open(tmp_path / "snapshots" / "cloud_hmin_small.hdf5"))
    assert large["fraction_at_h_min"] > 0.9
    assert large["densest_1pc_median"] > 2.5
    assert small["densest_1pc_median"] == pytest.approx(1.0, abs=2e-3)
    assert small["fraction_at_h_min"] == 0.0
    assert large["nH_max_recomputed_cm3"] > 3 * large["nH_max_stored_cm3"]
    summary_path = tmp_path / "summary.json"
    if summary_path.exists():   # written by the audit
        entries = json.loads(summary_path.read_text())["snapshots"]
        assert len(entries) == 2
        assert entries[0]["density_ratio"]["p99"] > 2.0
        assert entries[1]["density_ratio"]["p99"] == pytest.approx(1.0, abs=2e-3)
