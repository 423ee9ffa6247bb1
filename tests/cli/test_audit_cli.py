"""``snapcheck audit`` on the command line: exit codes, stderr, --json, overrides, nothing written on error."""

from __future__ import annotations

import json

import pytest

from snapcheck.cli import main
from snapcheck.report.json_summary import validate_summary


@pytest.fixture
def large(fixture_file):
    return fixture_file("swift/coldbox_hmin_large_0004.hdf5")


@pytest.fixture
def small(fixture_file):
    return fixture_file("swift/coldbox_hmin_small_0004.hdf5")


def test_audit_help_has_a_worked_example(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["audit", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "snapcheck audit snap_0100.hdf5 -o audit/" in out
    assert "--fail-if-zone-mass" in out and "default 25pc" in out


def test_missing_file_is_one_line_on_stderr_and_exit_2_with_nothing_written(tmp_path, capsys):
    out = tmp_path / "rep"
    status = main(["audit", str(tmp_path / "nope.hdf5"), "-o", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2
    assert len(err) == 1 and err[0].startswith("snapcheck: error: ") and "nope.hdf5" in err[0]
    assert not out.exists()


def test_every_input_is_checked_before_any_work(tmp_path, capsys, small):
    # the good file comes first; the bad second one must stop the run before anything is written
    out = tmp_path / "rep"
    status = main(["audit", str(small), str(tmp_path / "missing_0001.hdf5"), "-o", str(out), "-q"])
    assert status == 2
    assert "missing_0001.hdf5" in capsys.readouterr().err
    assert not out.exists()


def test_bad_quantity_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["audit", "x.hdf5", "--h-min", "77.5"])
    assert exc.value.code == 2
    assert "--h-min" in capsys.readouterr().err


def test_h_min_and_h_min_ratio_together_are_refused(capsys, small):
    status = main(["audit", str(small), "--h-min", "1pc", "--h-min-ratio", "0.1", "--json", "-"])
    assert status == 2
    assert "--h-min-ratio" in capsys.readouterr().err


@pytest.mark.slow
def test_json_to_stdout_validates_and_fail_if_zone_mass_exits_3(capsys, large):
    status = main(["audit", str(large), "--json", "-", "--quick", "--fail-if-zone-mass", "1e8Msun"])
    captured = capsys.readouterr()
    assert status == 3
    summary = json.loads(captured.out)
    validate_summary(summary)
    entry = summary["snapshots"][0]
    assert entry["runaway_zone"]["mass_recomputed_Msun"] > 1e8
    assert "runaway-zone gas mass above 1.00e8 Msun" in captured.err


def test_override_of_h_min_is_used_and_recorded_as_command_line(capsys, small):
    # the tiny-h_min run audited as if h_min were 77.5 pc: the zone fills with gas, and the
    # report says where h_min came from
    status = main(["audit", str(small), "--h-min", "77.5pc", "--json", "-", "-q", "--fail-if-zone-mass", "0Msun"])
    summary = json.loads(capsys.readouterr().out)
    entry = summary["snapshots"][0]
    assert entry["resolution"]["h_min_pc"] == pytest.approx(77.5)
    assert entry["resolution"]["sources"]["h_min"] == "command line"
    assert entry["runaway_zone"]["mass_stored_Msun"] > 0
    assert status == 3


@pytest.mark.slow
def test_report_directory_is_written_and_quiet_prints_nothing(tmp_path, capsys, small):
    out = tmp_path / "rep"
    status = main(["audit", str(small), "-o", str(out), "-q", "--fail-if-zone-mass", "1e8Msun"])
    captured = capsys.readouterr()
    assert status == 0
    assert captured.out == "" and captured.err == ""
    for name in ("index.html", "summary.json", "clumps.csv", "zones.csv"):
        assert (out / name).is_file()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["snapshots"][0]["runaway_zone"]["log_mass_recomputed"] is None
