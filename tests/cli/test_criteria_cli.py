"""``snapcheck criteria`` through ``main([...])``: exit status, stderr, JSON keys, the plot."""

import json

import pytest

from snapcheck.cli import main


def run(capsys, *argv):
    try:
        status = main(["criteria", *argv])
    except SystemExit as stop:  # a usage error found by argparse (an option's type): exit status 2
        status = stop.code
    out, err = capsys.readouterr()
    return status, out, err


def test_preset_eagle_prints_the_table_with_units_and_sources(capsys):
    status, out, err = run(capsys, "--preset", "EAGLE")
    assert status == 0 and err == ""
    for needle in ("1.81e6 Msun", "700 pc", "108.5 pc", "79.83 cm^-3", "eq. 8", "eqs. 11/15", "eq. 13",
                   "preset EAGLE (Table 2)", "TOO LARGE"):
        assert needle in out, needle


def test_json_to_stdout_has_the_documented_keys(capsys):
    status, out, err = run(capsys, "--preset", "isolated-fiducial", "--json", "-")
    assert status == 0 and err == ""
    d = json.loads(out)
    for key in ("particle_mass_Msun", "softening_pc", "h_min_pc", "h_min_ratio", "eta", "kernel", "n_H_hmin_cm3"):
        assert key in d
    assert d["runaway_zone"]["condition_ii"] == "fit"
    assert d["runaway_zone"]["T_boundary_at_nH100_K"] == pytest.approx(214.5, abs=0.1)
    rec = d["recommendations"]
    assert rec["h_min_max_pc"] == pytest.approx(8.26, abs=0.01)          # eq. 11 at 1e4 cm^-3
    assert rec["softening_min_subk_pc"] == pytest.approx(106.6, abs=0.1)  # eq. 13: l_soft 160 pc / 1.5
    assert rec["l_soft_min_subk_pc"] == pytest.approx(160, abs=0.5)
    assert d["n_H_hmin_cm3"] == pytest.approx(12.10, abs=0.01)
    assert d["source"]["h_min"].startswith("preset ISOLATED-FIDUCIAL")


def test_own_parameters_with_h_min_ratio_and_options(capsys, tmp_path):
    target = tmp_path / "c.json"
    status, out, err = run(capsys, "--particle-mass", "1e5Msun", "--softening", "0.25kpc", "--h-min-ratio", "0.2",
                           "--condition-ii", "paper_eq10", "--n-max", "1e3", "--n-max-subk", "80", "--json",
                           str(target))
    assert status == 0 and err == ""
    d = json.loads(target.read_text())
    assert d["softening_pc"] == 250.0
    assert d["h_min_pc"] == pytest.approx(77.46, abs=0.01)
    assert d["h_min_ratio"] == pytest.approx(0.2)
    assert d["source"]["h_min"] == "command line (--h-min-ratio 0.2)"
    assert d["source"]["eta"] == "default"
    assert d["runaway_zone"]["condition_ii"] == "paper_eq10"
    assert d["recommendations"]["h_min_max_pc"] == pytest.approx(8.26 * 10 ** (1 / 3), abs=0.02)
    assert d["recommendations"]["l_soft_min_subk_pc"] == pytest.approx(80.0, abs=0.2)  # 160 (80/10)^-1/3
    assert "command line" in out


def test_preset_values_can_be_overridden(capsys):
    status, out, err = run(capsys, "--preset", "EAGLE", "--h-min", "2pc", "--json", "-")
    d = json.loads(out)
    assert status == 0 and d["h_min_pc"] == 2.0 and d["source"]["h_min"] == "command line"
    assert d["source"]["softening"].startswith("preset EAGLE")
    # h(1e4 cm^-3) = 21.7 pc for EAGLE's m_B (eq. 11), so 2 pc is safe; the preset's 108.5 pc is not
    assert d["recommendations"]["h_min_max_pc"] == pytest.approx(21.7, abs=0.05)
    assert d["recommendations"]["h_min_ok"] is True
    status, out, err = run(capsys, "--preset", "EAGLE", "--json", "-")
    assert json.loads(out)["recommendations"]["h_min_ok"] is False


def test_adaptive_preset_and_zero_h_min(capsys):
    status, out, err = run(capsys, "--preset", "TNG50", "--json", "-")
    d = json.loads(out)
    assert status == 0 and d["n_H_hmin_cm3"] is None and d["softening_mode"] == "adaptive"
    assert d["runaway_zone"]["T_boundary_at_nH100_K"] == 0.0


def test_plot_writes_a_png(capsys, tmp_path):
    target = tmp_path / "plane.png"
    status, out, err = run(capsys, "--preset", "ALTERNATIVE", "--plot", str(target), "-q")
    assert status == 0 and err == "" and out == ""
    assert target.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_list_presets(capsys):
    status, out, err = run(capsys, "--list-presets")
    assert status == 0
    for name in ("EAGLE", "EAGLE-HIGH-RES", "APOSTLE-L1", "ALTERNATIVE", "FIREBOX", "TNG50", "ISOLATED-FIDUCIAL"):
        assert name in out


@pytest.mark.parametrize("argv, needle", [
    (["--preset", "MILLENNIUM"], "unknown preset"),
    (["--particle-mass", "0Msun", "--softening", "250pc", "--h-min", "1pc"], "--particle-mass"),
    (["--particle-mass", "-1e5Msun", "--softening", "250pc", "--h-min", "1pc"], "must be positive"),
    (["--particle-mass", "1e5Msun", "--softening", "-250pc", "--h-min", "1pc"], "--softening"),
    (["--particle-mass", "1e5Msun", "--softening", "0pc", "--h-min", "1pc"], "--softening"),
    (["--particle-mass", "1e5Msun", "--softening", "250Msun", "--h-min", "1pc"], "not a unit of length"),
    (["--particle-mass", "1e5Msun", "--softening", "250", "--h-min", "1pc"], "--softening"),
    (["--particle-mass", "1e5Msun", "--softening", "250pc", "--h-min", "1K"], "--h-min"),
    (["--particle-mass", "1e5Msun", "--softening", "250pc"], "--h-min"),
    (["--softening", "250pc", "--h-min", "1pc"], "--particle-mass"),
    (["--preset", "EAGLE", "--h-min", "1pc", "--h-min-ratio", "0.1"], "not both"),
    (["--preset", "EAGLE", "--condition-ii", "guess"], "--condition-ii"),
    (["--preset", "EAGLE", "--kernel", "gauss"], "kernel"),
    (["--preset", "EAGLE", "--eta", "zero"], "--eta"),
    (["--preset", "EAGLE", "--n-max", "-5"], "--n-sim-max"),  # the one name of n_sim,max in every subcommand
])
def test_bad_input_is_one_line_on_stderr_and_exit_2(capsys, argv, needle):
    status, out, err = run(capsys, *argv)
    assert status == 2
    lines = err.strip().splitlines()
    # checked by the command ("snapcheck: error: ...") or by the option's type ("snapcheck criteria: error: argument")
    assert len(lines) == 1 and lines[0].startswith(("snapcheck: error: ", "snapcheck criteria: error: argument ")), err
    assert needle in lines[0]
    assert "Traceback" not in err


def test_unwritable_plot_is_an_error_not_a_traceback(capsys, tmp_path):
    status, out, err = run(capsys, "--preset", "EAGLE", "--plot", str(tmp_path / "missing" / "p.png"))
    assert status == 2 and err.startswith("snapcheck: error: --plot")


def test_help_exits_zero(capsys):
    with pytest.raises(SystemExit) as info:
        main(["criteria", "--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    assert "example" in out and "--preset" in out and "default 1e4" in out
