"""``snapcheck criteria --params FILE`` through ``main([...])``: exit status, stderr, the table, the JSON."""

import json

import pytest

from snapcheck.cli import main


def run(capsys, *argv):
    status = main(["criteria", *argv])
    out, err = capsys.readouterr()
    return status, out, err


def test_swift_file_prints_the_run_the_zone_and_the_recommendation(capsys, fixture_file):
    status, out, err = run(capsys, "--params", str(fixture_file("swift/coldbox_hmin_large.yml")), "--kernel",
                           "wendland_c2")
    assert status == 0 and err == ""
    for needle in ("(SWIFT)", "1.00e5 Msun", "median gas mass of the ICs ./coldbox_ics.hdf5", "200 pc",
                   "SPH:h_min_ratio = 0.25", "src/hydro_properties.c:405", "77.46", "12.3",
                   "recommendation (n_sim,max = 1.00e4 cm^-3): set `SPH:h_min_ratio` <= 0.0267 (h_min <= 8.3 pc)"):
        assert needle in out, needle


def test_json_has_the_recommendation_and_each_output(capsys, fixture_file, tmp_path):
    target = tmp_path / "pre.json"
    status, out, err = run(capsys, "--params", str(fixture_file("swift_cosmo/cosmo_run.yml")), "--kernel",
                           "wendland_c2", "--particle-mass", "2.277959e8Msun", "--n-sim-max", "1e3", "--json",
                           str(target), "-q")
    assert status == 0 and err == "" and out == ""
    d = json.loads(target.read_text())
    assert d["snapcheck_output"] == "criteria" and d["code"] == "SWIFT"
    assert d["outputs"]["count"] == 4 and d["outputs"]["z_first"] == pytest.approx(9.0)
    assert [round(r["z"], 6) for r in d["by_output"]] == [9.0, 5.0, 4.0, 3.0, 2.5]
    rec = d["recommendation"]
    assert rec["name"] == "SPH:h_min_ratio" and rec["n_sim_max_cm3"] == 1e3
    # eq. 7 at n_sim,max = 1e3 cm^-3 with SWIFT's X_H = 0.752: 235 pc
    h = 1.2348 * (0.752 * 2.277959e8 * 1.98841586e33 / (1.6737352238e-24 * 1e3)) ** (1 / 3) / 3.0856775809623245e18
    assert rec["h_min_max_pc"] == pytest.approx(h, rel=1e-6)
    assert h == pytest.approx(235.4, abs=0.05)
    assert rec["at_redshift"] == pytest.approx(4.0) and rec["ok"] is False
    # a second run may replace the file snapcheck wrote
    assert run(capsys, "--params", str(fixture_file("swift_cosmo/cosmo_run.yml")), "--kernel", "wendland_c2",
               "--particle-mass", "2.277959e8Msun", "--json", str(target), "-q")[0] == 0


@pytest.mark.parametrize(("argv", "message"), [
    (["--softening", "250pc"], "--softening = '250pc': comes from the --params file"),
    (["--preset", "EAGLE"], "--preset = 'EAGLE': comes from the --params file"),
    (["--code", "banana"], "code 'banana': one of SWIFT, Gadget-2, Gadget-4, GIZMO, Arepo"),
])
def test_bad_combinations_give_one_line(capsys, fixture_file, argv, message):
    status, out, err = run(capsys, "--params", str(fixture_file("swift/coldbox_hmin_large.yml")), *argv)
    assert status == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("snapcheck: error: ") and message in err


def test_config_without_params_is_refused(capsys):
    status, out, err = run(capsys, "--preset", "EAGLE", "--config", "Config.sh")
    assert status == 2 and "--config = 'Config.sh': goes with --params FILE" in err


def test_missing_particle_mass_names_the_file_and_writes_nothing(capsys, fixture_file, tmp_path):
    target = tmp_path / "pre.json"
    status, out, err = run(capsys, "--params", str(fixture_file("gadget4_cosmo/param.txt")), "--json", str(target))
    assert status == 2 and out == "" and not target.exists()
    assert err == (f"snapcheck: error: particle mass m_B is not known: {fixture_file('gadget4_cosmo/param.txt')}: the "
                   "initial conditions dummy_ics.hdf5 are not next to the parameter file; pass --particle-mass "
                   "1e5Msun\n")


def test_not_a_parameter_file_gives_its_reason(capsys, fixture_file):
    path = fixture_file("swift_params/FLAMINGO/select_output.yml")
    status, out, err = run(capsys, "--params", str(path), "--particle-mass", "1e6Msun")
    assert status == 2 and err.startswith(f"snapcheck: error: {path}: no InternalUnitSystem section")


def test_gadget4_file_says_there_is_nothing_to_set(capsys, fixture_file):
    status, out, err = run(capsys, "--params", str(fixture_file("gadget4/runA_adiabatic_dmfof/param.txt")),
                           "--particle-mass", "1e6Msun")
    assert status == 0 and err == ""
    assert "nothing to set: Gadget-4 applies no minimum smoothing length (h_min = 0)" in out
    assert "src/sph/density.cc:557-647" in out and "inf (no h_min)" in out


def test_plain_criteria_now_state_the_recommendation_in_swifts_parameter(capsys):
    status, out, err = run(capsys, "--particle-mass", "1e5Msun", "--softening", "250pc", "--h-min-ratio", "0.2",
                           "--json", "-")
    d = json.loads(out)
    assert d["recommendation"]["name"] == "SPH:h_min_ratio"
    assert d["recommendation"]["headline"] == "set `SPH:h_min_ratio` <= 0.0213 (h_min <= 8.26 pc)"
    status, out, err = run(capsys, "--preset", "EAGLE")
    assert "recommendation: set h_min <= 21.7 pc" in out
