"""`snapcheck info`: text and JSON descriptions of real and writer-made snapshots."""

import json

import numpy as np
import pytest
import unyt

from snapcheck.cli import main
from snapcheck.io.write import write_gizmo


def test_info_prints_code_time_box_counts_fields_units_and_resolution_sources(capsys, fixture_file):
    status = main(["info", str(fixture_file("swift/clumps_stars_gas_0002.hdf5"))])
    out = capsys.readouterr().out
    assert status == 0
    for text in ("SWIFT", "9.778 Myr", "4 x 4 x 4 kpc", "gas 16,384", "stars 2,815", "coordinates [kpc]",
                 "wendland_c2", "77.46 pc", "200 pc", "Parameters SPH:h_min_ratio", "GravityScheme",
                 "derived temperatures: isothermal"):
        assert text in out, text


def test_info_json_to_stdout_has_the_resolution_with_sources(capsys, fixture_file):
    status = main(["info", str(fixture_file("gadget4/runA_adiabatic_dmfof/snapshot_009.hdf5")), "--json", "-"])
    data = json.loads(capsys.readouterr().out)
    assert status == 0
    assert data["code"] == "Gadget-4"
    assert data["particle_counts"] == {"gas": 32768, "dark_matter": 32768, "stars": 2048}
    assert data["resolution"]["softening_pc"] == pytest.approx(30.0, rel=1e-6)
    assert data["resolution"]["h_min_pc"] == 0.0
    assert data["resolution"]["kernel"] == "cubic_spline"
    assert "DesNumNgb" in data["resolution"]["source"]["eta"]
    assert data["fields"]["gas"]["kernel_support"] == "kpc"
    assert data["time_Myr"] == pytest.approx(0.45 * 3.085678e16 / 3.15576e13, rel=1e-4)


def test_info_overrides_are_reported_as_command_line(capsys, tmp_path, fixture_file):
    target = tmp_path / "info.json"
    status = main(["info", str(fixture_file("swift/coldbox_hmin_small_0004.hdf5")), "--h-min", "5pc",
                   "--json", str(target), "--no-check"])
    assert status == 0
    data = json.loads(target.read_text())
    assert data["resolution"]["h_min_pc"] == 5.0
    assert data["resolution"]["source"]["h_min"] == "command line"
    assert "gas_extent_kpc" not in data


def test_info_lists_missing_resolution_values_and_still_succeeds(capsys, tmp_path):
    rng = np.random.default_rng(0)
    gas = {"coordinates": unyt.unyt_array(rng.random((20, 3)), "kpc"), "masses": unyt.unyt_array(np.ones(20), "Msun")}
    path = tmp_path / "gizmo.hdf5"
    write_gizmo(path, boxsize=1 * unyt.kpc, gas=gas)
    status = main(["info", str(path)])
    out = capsys.readouterr().out
    assert status == 0
    assert "softening       MISSING" in out and "--softening" in out
    status = main(["info", str(path), "--softening", "80pc", "--json", "-"])
    data = json.loads(capsys.readouterr().out)
    assert data["resolution"]["softening_pc"] == 80.0 and data["resolution"]["h_min_pc"] is None


def test_info_help_has_an_example(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["info", "--help"])
    assert exc.value.code == 0
    assert "snapcheck info snap_0004.hdf5" in capsys.readouterr().out
