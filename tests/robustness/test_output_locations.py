"""Outputs are owned: every command refuses, before any work, to write where it would destroy a file.

Refusals: exit 2, one line naming the option and the path, no traceback, the inputs and every other
file byte-identical (sha256) and nothing new in the directory. Accepted locations: the stand-in
audit is reached (the checks passed), or the real write happens and replaces only snapcheck's files.
"""

from __future__ import annotations

import json
import os
import shutil

import pytest
from snapcheck_testing.files import tree_state, write_tiny
from snapcheck_testing.in_process import assert_one_error_line, run_main

from snapcheck.outputs import MANIFEST, ReportWriter, check_report_dir

SWIFT = "swift/coldbox_hmin_large_0004.hdf5"
SWIFT_SET = "swift_cosmo/snap_0003"


@pytest.fixture
def snap(tmp_path, fixture_file):
    path = tmp_path / "snap.hdf5"
    shutil.copyfile(fixture_file(SWIFT), path)
    return path


def refused(capsys, tmp_path, argv, *, needle=None, monkeypatch=None):
    before = tree_state(tmp_path)
    status, _out, err = run_main(capsys, argv, probe=monkeypatch)
    assert status == 2, (status, err)
    line = assert_one_error_line(err)
    if needle:
        assert needle in line, line
    assert tree_state(tmp_path) == before
    return line


# -- the list 1: --json onto an input -----------------------------------------------------
@pytest.mark.parametrize("force", [False, True])
@pytest.mark.parametrize("command", ["audit", "info"])
def test_json_never_overwrites_the_input(tmp_path, capsys, monkeypatch, snap, command, force):
    argv = [command, snap, "--json", snap] + (["-q"] if command == "audit" else []) + (["--force"] if force else [])
    line = refused(capsys, tmp_path, argv, needle="is an input", monkeypatch=monkeypatch)
    assert "snap.hdf5" in line


def test_json_never_overwrites_an_input_through_another_name(tmp_path, capsys, monkeypatch, snap):
    (tmp_path / "link.hdf5").symlink_to(snap)
    os.link(snap, tmp_path / "hard.hdf5")
    for target in ("link.hdf5", "hard.hdf5"):
        refused(capsys, tmp_path, ["audit", snap, "-q", "--json", tmp_path / target, "--force"], needle="input",
                monkeypatch=monkeypatch)
        refused(capsys, tmp_path, ["info", snap, "--json", tmp_path / target, "--force"], needle="input")


@pytest.mark.parametrize("member", ["snap_0003.0.hdf5", "snap_0003.1.hdf5"])
def test_json_never_overwrites_a_member_of_the_input_set(tmp_path, capsys, monkeypatch, fixture_file, member):
    d = tmp_path / "set"
    shutil.copytree(fixture_file(SWIFT_SET), d)
    refused(capsys, tmp_path, ["info", d / "snap_0003.hdf5", "--json", d / member, "--force"], needle="input")
    refused(capsys, tmp_path, ["audit", d / "snap_0003.hdf5", "-q", "--json", d / member, "--force"],
            needle="input", monkeypatch=monkeypatch)


def test_criteria_json_refuses_a_file_that_is_not_a_criteria_json(tmp_path, capsys, snap):
    refused(capsys, tmp_path, ["criteria", "--preset", "EAGLE", "--json", snap, "-q"], needle="--force")
    notes = tmp_path / "notes.json"
    notes.write_text('{"mine": 1}\n')
    refused(capsys, tmp_path, ["criteria", "--preset", "EAGLE", "--json", notes, "-q"], needle="notes.json")
    info_json = tmp_path / "i.json"
    info_json.write_text(json.dumps({"snapcheck_output": "info", "snapcheck_version": "0.1.0"}))
    refused(capsys, tmp_path, ["criteria", "--preset", "EAGLE", "--json", info_json, "-q"], needle="criteria JSON")


def test_criteria_json_replaces_its_own_output_and_force_replaces_any_file(tmp_path, capsys):
    target = tmp_path / "c.json"
    assert run_main(capsys, ["criteria", "--preset", "EAGLE", "--json", target, "-q"])[0] == 0
    first = json.loads(target.read_text())
    assert first["snapcheck_output"] == "criteria" and first["particle_mass_Msun"] == pytest.approx(1.81e6)
    assert run_main(capsys, ["criteria", "--preset", "TNG50", "--json", target, "-q"])[0] == 0
    assert json.loads(target.read_text())["particle_mass_Msun"] != first["particle_mass_Msun"]
    other = tmp_path / "other.txt"
    other.write_text("mine\n")
    assert run_main(capsys, ["criteria", "--preset", "EAGLE", "--json", other, "-q", "--force"])[0] == 0
    assert json.loads(other.read_text())["snapcheck_output"] == "criteria"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.json", "other.txt"]  # no temporary left


@pytest.mark.slow
@pytest.mark.parametrize("suffix", ["png", "pdf", "svg"])
def test_criteria_plot_replaces_its_own_figure_but_not_another(tmp_path, capsys, suffix):
    plot = tmp_path / f"plane.{suffix}"
    assert run_main(capsys, ["criteria", "--preset", "EAGLE", "--plot", plot, "-q"])[0] == 0
    first = plot.read_bytes()
    assert run_main(capsys, ["criteria", "--preset", "TNG50", "--plot", plot, "-q"])[0] == 0
    assert plot.read_bytes() != first
    mine = tmp_path / f"mine.{suffix}"
    mine.write_bytes(b"my own figure")
    refused(capsys, tmp_path, ["criteria", "--preset", "EAGLE", "--plot", mine, "-q"], needle="--force")
    assert run_main(capsys, ["criteria", "--preset", "EAGLE", "--plot", mine, "-q", "--force"])[0] == 0
    assert mine.read_bytes() != b"my own figure"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([plot.name, mine.name])


def test_info_json_is_written_then_replaced_but_not_an_audit_summary(tmp_path, capsys, snap):
    target = tmp_path / "i.json"
    assert run_main(capsys, ["info", snap, "--json", target])[0] == 0
    data = json.loads(target.read_text())
    assert data["snapcheck_output"] == "info" and data["particle_counts"]["gas"] == 32768
    assert run_main(capsys, ["info", snap, "--json", target])[0] == 0
    summary = tmp_path / "summary.json"
    summary.write_text(json.dumps({"snapcheck_version": "0.1.0", "verdict": "x", "snapshots": []}))
    refused(capsys, tmp_path, ["info", snap, "--json", summary], needle="info JSON")


# -- list 2: report directories -------------------------------------------------------------------
def test_audit_refuses_a_directory_with_a_users_figure(tmp_path, capsys, monkeypatch, snap):
    (tmp_path / "out" / "figures").mkdir(parents=True)
    (tmp_path / "out" / "figures" / "my_plot.png").write_text("mine\n")
    line = refused(capsys, tmp_path, ["audit", snap, "-o", tmp_path / "out"], needle="not a snapcheck report",
                   monkeypatch=monkeypatch)
    assert "--force" in line


@pytest.mark.parametrize("name", ["index.html", "summary.json", "notes.txt"])
def test_audit_refuses_a_non_report_directory(tmp_path, capsys, monkeypatch, snap, name):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / name).write_text("mine\n")
    refused(capsys, tmp_path, ["audit", snap, "-o", tmp_path / "out", "-q"], needle="out",
            monkeypatch=monkeypatch)


def test_the_default_audit_directory_is_owned_too(tmp_path, capsys, monkeypatch, snap):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "audit").mkdir()
    (tmp_path / "audit" / "thesis.tex").write_text("mine\n")
    refused(capsys, tmp_path, ["audit", snap, "-q"], needle="audit", monkeypatch=monkeypatch)


@pytest.mark.parametrize("setup", ["empty", "new", "report"])
def test_audit_accepts_a_new_empty_or_report_directory(tmp_path, capsys, monkeypatch, snap, setup):
    out = tmp_path / "out"
    if setup == "empty":
        out.mkdir()
    if setup == "report":
        out.mkdir()
        (out / MANIFEST).write_text(json.dumps({"snapcheck_version": "0.1.0", "files": ["index.html"]}))
        (out / "index.html").write_text("old report\n")
    status, _out, err = run_main(capsys, ["audit", snap, "-o", out, "-q"], probe=monkeypatch)
    assert status == "work", err
    assert not (out / ".snapcheck-probe").exists()


def test_an_input_inside_a_report_is_never_replaced(tmp_path, capsys, monkeypatch, snap):
    out = tmp_path / "out"
    out.mkdir()
    shutil.copyfile(snap, out / "summary.json")  # perverse, but an input all the same
    (out / MANIFEST).write_text(json.dumps({"snapcheck_version": "0.1.0", "files": ["summary.json"]}))
    refused(capsys, tmp_path, ["audit", out / "summary.json", "-o", out, "-q", "--force"], needle="input",
            monkeypatch=monkeypatch)


def test_demo_refuses_a_directory_with_a_users_snapshot(tmp_path, capsys):
    (tmp_path / "d" / "snapshots").mkdir(parents=True)
    (tmp_path / "d" / "snapshots" / "cloud_hmin_large.hdf5").write_text("my run\n")
    argv = ["demo", "-o", tmp_path / "d", "-n", "400", "--outputs", "1"]
    refused(capsys, tmp_path, argv, needle="not a snapcheck report")
    (tmp_path / "d" / MANIFEST).write_text(json.dumps({"snapcheck_version": "0.1.0", "files": []}))
    refused(capsys, tmp_path, argv, needle="cloud_hmin_large.hdf5")
    refused(capsys, tmp_path, [*argv[:-2], "--outputs", "4", "--seed", "-1"], needle="--seed")


@pytest.mark.parametrize("force", [False, True])
def test_synth_refuses_to_overwrite_a_real_snapshot(tmp_path, capsys, snap, force):
    argv = ["synth", snap, "-n", "200", "--setup", "fig2_clumped", "-q"]
    if force:  # with --force the real snapshot may go, but the argument checks still come first
        argv[3] = "5"
        refused(capsys, tmp_path, argv + ["--force"], needle="--n-particles")
    else:
        refused(capsys, tmp_path, argv, needle="not a snapshot written by snapcheck")


def test_synth_replaces_its_own_output_but_not_other_hdf5(tmp_path, capsys):
    out = tmp_path / "s.hdf5"
    argv = ["synth", out, "--setup", "fig2_clumped", "--seed", "3", "-q"]
    assert run_main(capsys, argv)[0] == 0
    first = out.read_bytes()
    assert run_main(capsys, ["synth", out, "--setup", "fig2_clumped", "--seed", "4", "-q"])[0] == 0
    assert out.read_bytes() != first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.hdf5"]
    import h5py
    other = tmp_path / "table.hdf5"
    with h5py.File(other, "w") as fh:
        fh["x"] = [1, 2, 3]
    refused(capsys, tmp_path, ["synth", other, "--setup", "fig2_clumped", "-q"], needle="table.hdf5")


# -- list 5: a directory where a file is expected; list 7: impossible locations --------------------
def test_summary_json_a_directory_is_refused_even_with_force(tmp_path, capsys, monkeypatch, snap):
    (tmp_path / "out" / "summary.json").mkdir(parents=True)
    (tmp_path / "out" / "summary.json" / "k").write_text("")
    refused(capsys, tmp_path, ["audit", snap, "-o", tmp_path / "out"], monkeypatch=monkeypatch)
    refused(capsys, tmp_path, ["audit", snap, "-o", tmp_path / "out", "--force"], needle="not a regular file",
            monkeypatch=monkeypatch)


def test_a_symlinked_figures_directory_is_refused(tmp_path, capsys, monkeypatch, snap):
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "elsewhere" / "keep.png").write_text("mine\n")
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "figures").symlink_to(tmp_path / "elsewhere")
    refused(capsys, tmp_path, ["audit", snap, "-o", tmp_path / "out"], needle="not a snapcheck report",
            monkeypatch=monkeypatch)
    refused(capsys, tmp_path, ["audit", snap, "-o", tmp_path / "out", "--force"], needle="symbolic link",
            monkeypatch=monkeypatch)
    (tmp_path / "out" / MANIFEST).write_text(json.dumps({"snapcheck_version": "0.1.0", "files": []}))
    refused(capsys, tmp_path, ["audit", snap, "-o", tmp_path / "out"], needle="symbolic link",
            monkeypatch=monkeypatch)


LONG = "x" * 300


@pytest.mark.parametrize("argv_of, needle", [
    (lambda t, s: ["audit", s, "-o", "/proc/x"], "/proc"),
    (lambda t, s: ["audit", s, "-o", "/proc/self/x", "--force"], "/proc"),
    (lambda t, s: ["audit", s, "-o", t / LONG], "too long"),
    (lambda t, s: ["audit", s, "-o", t / "missing" / "out"], "does not exist"),
    (lambda t, s: ["audit", s, "-o", s], "not a directory"),
    (lambda t, s: ["audit", s, "-q", "--json", t], "directory"),
    (lambda t, s: ["audit", s, "-q", "--json", str(t) + "/"], "directory"),
    (lambda t, s: ["audit", s, "-q", "--json", t / LONG], "too long"),
    (lambda t, s: ["audit", s, "-q", "--json", "/proc/x.json"], "/proc"),
    (lambda t, s: ["audit", s, "-q", "--json", "/dev/sda"], "/dev/sda"),
    (lambda t, s: ["audit", s, "-q", "--json", t / "nope" / "s.json"], "does not exist"),
    (lambda t, s: ["audit", s, "-q", "--json", s / "s.json"], "not a directory"),
    (lambda t, s: ["audit", s, "-q", "--json", ""], "empty"),
    (lambda t, s: ["info", s, "--json", t], "directory"),
    (lambda t, s: ["info", s, "--json", "/proc/self/status", "--force"], "/proc"),
    (lambda t, s: ["info", s, "--json", t / LONG], "too long"),
    (lambda t, s: ["criteria", "--preset", "EAGLE", "--json", t, "-q"], "directory"),
    (lambda t, s: ["criteria", "--preset", "EAGLE", "--plot", t], "directory"),
    (lambda t, s: ["criteria", "--preset", "EAGLE", "--plot", t / "p.xyz"], "format"),
    (lambda t, s: ["criteria", "--preset", "EAGLE", "--plot", t / "p.png", "--json", t / "p.png", "-q"], "different"),
    (lambda t, s: ["criteria", "--preset", "EAGLE", "--plot", "/proc/p.png"], "/proc"),
    (lambda t, s: ["criteria", "--preset", "EAGLE", "--plot", "-"], "--plot"),
    (lambda t, s: ["synth", t], "directory"),
    (lambda t, s: ["synth", "/proc/x.hdf5"], "/proc"),
    (lambda t, s: ["synth", t / LONG], "too long"),
    (lambda t, s: ["synth", t / "nope" / "x.hdf5"], "does not exist"),
    (lambda t, s: ["demo", "-o", "/proc/x"], "/proc"),
    (lambda t, s: ["demo", "-o", s], "not a directory"),
    (lambda t, s: ["demo", "-o", t / LONG], "too long"),
], ids=["audit-o-proc", "audit-o-proc-force", "audit-o-long", "audit-o-no-parent", "audit-o-file",
        "audit-json-dir", "audit-json-trailing-slash", "audit-json-long", "audit-json-proc", "audit-json-block-device",
        "audit-json-no-parent", "audit-json-parent-is-file", "audit-json-empty", "info-json-dir", "info-json-proc",
        "info-json-long", "criteria-json-dir", "criteria-plot-dir", "criteria-plot-format", "criteria-plot-is-json",
        "criteria-plot-proc", "criteria-plot-stdout", "synth-dir", "synth-proc", "synth-long", "synth-no-parent",
        "demo-proc", "demo-file", "demo-long"])
def test_impossible_output_locations_are_refused_before_any_work(tmp_path, capsys, monkeypatch, snap, argv_of,
                                                                 needle):
    refused(capsys, tmp_path, argv_of(tmp_path, snap), needle=needle, monkeypatch=monkeypatch)


def test_a_read_only_directory_is_refused(tmp_path, capsys, monkeypatch, snap):
    if os.geteuid() == 0:
        pytest.skip("root writes into read-only directories")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        refused(capsys, tmp_path, ["audit", snap, "-q", "--json", ro / "s.json"], needle="cannot write",
                monkeypatch=monkeypatch)
    finally:
        ro.chmod(0o755)


def test_json_to_dev_null_is_written_in_place(tmp_path, capsys, snap):
    status, _out, err = run_main(capsys, ["info", snap, "--json", os.devnull])
    assert status == 0 and err == ""
    assert os.path.exists(os.devnull) and not os.path.isfile(os.devnull)


# -- real writes: ownership, replacement, rollback ---------------------------------------------------
@pytest.fixture(scope="module")
def tiny_result(tmp_path_factory):
    """A real audit of a small uniform snapshot (drawn figures are the slow part of a report)."""
    import snapcheck

    d = tmp_path_factory.mktemp("tiny")
    path = write_tiny(d / "tiny.hdf5")
    return path, snapcheck.audit(snapcheck.open(path), progress=False)


@pytest.mark.slow
def test_a_report_replaces_only_the_files_its_manifest_lists(tmp_path, tiny_result):
    from snapcheck.report import write_report

    _path, result = tiny_result
    out = tmp_path / "out"
    write_report(result, out)
    manifest = json.loads((out / MANIFEST).read_text())
    assert manifest["snapcheck_version"] and "index.html" in manifest["files"]
    figures = sorted(f for f in manifest["files"] if f.startswith("figures/"))
    assert figures and all((out / f).is_file() for f in manifest["files"])
    # the user adds a figure of their own; an old snapcheck figure is listed but no longer drawn
    (out / "figures" / "my_plot.png").write_text("mine\n")
    (out / "figures" / "99_old_stars.png").write_text("old\n")
    manifest["files"].append("figures/99_old_stars.png")
    (out / MANIFEST).write_text(json.dumps(manifest))
    (out / "index.html").write_text("stale\n")
    write_report(result, out)
    assert (out / "figures" / "my_plot.png").read_text() == "mine\n"
    assert not (out / "figures" / "99_old_stars.png").exists()
    assert (out / "index.html").read_text() != "stale\n"
    assert sorted(os.listdir(out)) == sorted([MANIFEST, "clumps.csv", "figures", "index.html", "snapshots.csv",
                                              "summary.json", "zones.csv"])


@pytest.mark.slow
def test_force_writes_into_a_foreign_directory_and_deletes_nothing(tmp_path, tiny_result):
    from snapcheck.errors import InvalidParameterError
    from snapcheck.report import write_report

    _path, result = tiny_result
    out = tmp_path / "out"
    (out / "figures").mkdir(parents=True)
    (out / "figures" / "my_plot.png").write_text("mine\n")
    (out / "notes.txt").write_text("mine\n")
    with pytest.raises(InvalidParameterError, match="not a snapcheck report"):
        write_report(result, out)
    write_report(result, out, force=True)
    assert (out / "figures" / "my_plot.png").read_text() == "mine\n"
    assert (out / "notes.txt").read_text() == "mine\n"
    assert (out / MANIFEST).is_file() and (out / "index.html").is_file()


@pytest.mark.slow
def test_a_failure_while_moving_in_restores_the_previous_report(tmp_path, tiny_result, monkeypatch):
    import snapcheck.report.csv as csv_mod
    from snapcheck.report import write_report

    _path, result = tiny_result
    out = tmp_path / "out"
    write_report(result, out)
    (out / "figures" / "my_plot.png").write_text("mine\n")
    before = tree_state(tmp_path)

    def broken(result):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(csv_mod, "zones_csv", broken)
    with pytest.raises(OSError):
        write_report(result, out)
    assert tree_state(tmp_path) == before


def test_a_failure_between_two_commits_rolls_back_both(tmp_path):
    out = tmp_path / "d"
    out.mkdir()
    (out / "snapshots").mkdir()
    (out / "snapshots" / "a.hdf5").write_text("old a\n")
    (out / MANIFEST).write_text(json.dumps({"snapcheck_version": "0.1.0", "files": ["snapshots/a.hdf5"]}))
    (out / "mine.txt").write_text("mine\n")
    before = tree_state(tmp_path)
    check_report_dir(out, files=("snapshots/a.hdf5",), subdirs=("snapshots",))
    with pytest.raises(KeyboardInterrupt), ReportWriter(out, kind="demo") as w:
        w.path("snapshots/a.hdf5").write_text("new a\n")
        w.commit()
        assert (out / "snapshots" / "a.hdf5").read_text() == "new a\n"
        w.path("index.html").write_text("page\n")
        raise KeyboardInterrupt
    assert tree_state(tmp_path) == before


@pytest.mark.slow
def test_the_cli_writes_a_report_then_replaces_it(tmp_path, capsys):
    path = write_tiny(tmp_path / "tiny.hdf5")
    out = tmp_path / "rep"
    assert run_main(capsys, ["audit", path, "-o", out, "-q", "--json", tmp_path / "s.json"])[0] == 0
    assert (out / MANIFEST).is_file() and (tmp_path / "s.json").is_file()
    (out / "figures" / "my_plot.png").write_text("mine\n")
    status, _out, err = run_main(capsys, ["audit", path, "-o", out, "-q", "--json", tmp_path / "s.json"])
    assert status == 0 and err == ""
    assert (out / "figures" / "my_plot.png").read_text() == "mine\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep", "s.json", "tiny.hdf5"]


def test_an_audit_into_a_demo_directory_keeps_the_demo_snapshots(tmp_path):
    out = tmp_path / "d"
    with ReportWriter(out, kind="demo") as w:
        w.path("snapshots/cloud_hmin_large.hdf5").write_text("run\n")
        w.path("figures/00_old_stars.png").write_text("old figure\n")
        w.path("index.html").write_text("old page\n")
    with ReportWriter(out, kind="audit-report") as w:
        w.path("index.html").write_text("new page\n")
        w.path("figures/00_new_stars.png").write_text("new figure\n")
    files = json.loads((out / MANIFEST).read_text())["files"]
    assert files == ["figures/00_new_stars.png", "index.html", "snapshots/cloud_hmin_large.hdf5"]
    assert (out / "snapshots" / "cloud_hmin_large.hdf5").read_text() == "run\n"
    assert not (out / "figures" / "00_old_stars.png").exists()
    assert (out / "index.html").read_text() == "new page\n"


@pytest.mark.slow
def test_demo_rewrites_its_own_directory_and_keeps_the_users_files(tmp_path, capsys):
    out = tmp_path / "demo"
    argv = ["demo", "-o", out, "-n", "400", "--t-end", "1Myr", "--outputs", "1", "-q"]
    assert run_main(capsys, [*argv, "--no-audit"])[:1] == (0,)
    first = tree_state(out)
    assert set(json.loads((out / MANIFEST).read_text())["files"]) == {"snapshots/cloud_hmin_large.hdf5",
                                                                      "snapshots/cloud_hmin_small.hdf5"}
    (out / "mine.txt").write_text("mine\n")
    status, _out, err = run_main(capsys, [*argv, "--seed", "2"])
    assert status == 0 and err == ""
    assert (out / "mine.txt").read_text() == "mine\n"
    after = tree_state(out)
    assert after["snapshots/cloud_hmin_large.hdf5"] != first["snapshots/cloud_hmin_large.hdf5"]
    files = set(json.loads((out / MANIFEST).read_text())["files"])
    assert {"index.html", "summary.json", "snapshots/cloud_hmin_small.hdf5"} <= files and "mine.txt" not in files
    assert not [name for name in os.listdir(out) if name.startswith(".snapcheck-tmp")]


# -- issue 25: the cleanup never goes through a link; the API protects every member ------------------
def test_the_stale_figure_cleanup_never_goes_through_a_symlinked_directory(tmp_path):
    """A tampered manifest lists a file under a symlinked figures/ subdirectory: it is not snapcheck's."""
    out, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    with ReportWriter(out) as w:
        w.path("index.html").write_text("old page\n")
        w.path("figures/00_a_stars.png").write_text("old figure\n")
    elsewhere.mkdir()
    (elsewhere / "x.png").write_text("the user's file\n")
    (out / "figures" / "sub").symlink_to(elsewhere)
    manifest = json.loads((out / MANIFEST).read_text())
    manifest["files"] += ["figures/sub/x.png", "figures/sub"]
    (out / MANIFEST).write_text(json.dumps(manifest))
    before = tree_state(elsewhere)
    with ReportWriter(out) as w:  # draws no figure: every old one is stale
        w.path("index.html").write_text("new page\n")
    assert tree_state(elsewhere) == before
    assert (out / "figures" / "sub").is_symlink()
    assert not (out / "figures" / "00_a_stars.png").exists()  # the report's own stale figure is removed
    assert "figures/sub/x.png" not in json.loads((out / MANIFEST).read_text())["files"]


def test_a_new_file_is_never_moved_in_through_a_symlinked_directory(tmp_path):
    out, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    with ReportWriter(out) as w:
        w.path("figures/a.png").write_text("a\n")
    elsewhere.mkdir()
    (out / "figures" / "sub").symlink_to(elsewhere)
    from snapcheck.errors import InvalidParameterError

    with pytest.raises(InvalidParameterError, match="figures/sub/ is a symbolic link"), ReportWriter(out) as w:
        w.path("figures/sub/b.png").write_text("b\n")
    assert list(elsewhere.iterdir()) == []


@pytest.fixture(scope="module")
def two_file_set(tmp_path_factory):
    """A SWIFT-like set of two member files (no virtual file) and its audit."""
    import snapcheck

    d = tmp_path_factory.mktemp("set")
    write_tiny(d / "snap.hdf5", n=400, seed=3, nfiles=2, virtual=False)
    members = sorted(d.glob("snap.*.hdf5"))
    assert [m.name for m in members] == ["snap.0.hdf5", "snap.1.hdf5"]
    return members, snapcheck.audit(str(d / "snap"), progress=False)


@pytest.mark.slow
@pytest.mark.parametrize("member", [0, 1])
def test_write_report_never_replaces_a_member_of_the_audited_set(tmp_path, two_file_set, member):
    """The API protects every member, as the CLI does (it protected only the first, even with force)."""
    from snapcheck.errors import InvalidParameterError
    from snapcheck.report import write_report

    members, result = two_file_set
    before = {m.name: m.read_bytes() for m in members}
    with pytest.raises(InvalidParameterError, match="is an input"):
        write_report(result, tmp_path / "out", json_target=members[member], force=True)
    assert {m.name: m.read_bytes() for m in members} == before
    assert not (tmp_path / "out").exists()
