"""The command line tells the user what it is doing (issue 26): progress in a log, the one-time
compile, a cluster too big for the input, one n_sim,max rule, and an info that loads no kernels."""

from __future__ import annotations

import hashlib
import importlib.metadata
import io
import json
import os
import pickle
import re
import subprocess
import sys
import textwrap

import pytest

import snapcheck
from snapcheck.cli import main
from snapcheck.cli.notices import CompileNotice, kernels_cached, small_for_dask
from snapcheck.pipeline import LogProgress, Progress
from snapcheck.validation import worker_count


def _numba_index(path, source: bytes, version=None) -> None:
    """A cache index as numba writes one: its version, then the pickled (source stamp, overloads)."""
    with open(path, "wb") as f:
        pickle.dump(importlib.metadata.version("numba") if version is None else version, f, protocol=-1)
        f.write(pickle.dumps((hashlib.sha256(source).digest(), {}), protocol=-1))


def test_kernels_cached_reads_the_index_files_beside_each_kernel_module(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)  # numba's own default: beside the module
    pkg = tmp_path / "pkg"
    (pkg / "sph" / "__pycache__").mkdir(parents=True)
    source = pkg / "sph" / "_solve.py"
    source.write_text("# a kernel module\n")
    modules = ("sph/_solve.py",)
    assert not kernels_cached(modules, package=pkg)  # nothing compiled yet
    index = pkg / "sph" / "__pycache__" / "_solve.solve_groups-210.py311.nbi"
    _numba_index(index, source.read_bytes())
    assert kernels_cached(modules, package=pkg)
    os.utime(source, (index.stat().st_mtime + 10,) * 2)  # touched, not changed (a checkout): numba loads it
    assert kernels_cached(modules, package=pkg)
    source.write_text("# a kernel module, edited\n")  # edited since: numba recompiles
    os.utime(source, (index.stat().st_mtime + 10,) * 2)
    assert not kernels_cached(modules, package=pkg)
    _numba_index(index, source.read_bytes(), version="0.0.1")  # written by another numba
    assert not kernels_cached(modules, package=pkg)
    index.write_bytes(b"not an index")
    assert not kernels_cached(modules, package=pkg)


def test_the_compile_notice_comes_before_and_the_measured_compile_time_after(monkeypatch):
    import numba

    import snapcheck.cli.notices as notices

    monkeypatch.setattr(notices, "kernels_cached", lambda modules=(): False)
    out = io.StringIO()
    with CompileNotice(stream=out, compile_ahead=False) as notice:
        # a function numba has never seen: it compiles now (about a second)
        fresh = numba.njit(lambda x: x * 2.0 + 0.318309886)
        assert fresh(1.0) > 1.0
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("snapcheck: compiling snapcheck's numerical kernels once (about ")
    assert notice.compiled_s > 0.0
    if notice.compiled_s >= 1.0:  # how long it took, when it took long enough to matter
        assert lines[-1].startswith("snapcheck: compiled the kernels in ")
    # a warm cache and nothing compiled: not a word
    monkeypatch.setattr(notices, "kernels_cached", lambda modules=(): True)
    quiet = io.StringIO()
    with CompileNotice(stream=quiet):
        pass
    assert quiet.getvalue() == ""
    with CompileNotice(enabled=False, stream=quiet):
        pass
    assert quiet.getvalue() == ""


def test_a_gas_only_audit_does_not_wait_for_fof_or_ghost_kernels_it_never_compiles(monkeypatch):
    # an in-memory audit of a snapshot without stars compiles neither FoF nor the ghost filter: their
    # empty cache must not make every such run say that it compiles (it did, each time)
    import snapcheck.cli.notices as notices
    from snapcheck.kernel_families import families_for

    never = {"clumps/_fof_core.py", "scale/ghosts.py"}
    monkeypatch.setattr(notices, "kernels_cached", lambda modules=(): not never & set(modules))
    out = io.StringIO()
    with CompileNotice(stream=out, families=families_for(stars=False, chunked=False)):
        pass
    assert out.getvalue() == ""
    with CompileNotice(stream=out, families=families_for(stars=True, chunked=False), compile_ahead=False):
        pass
    from snapcheck.kernel_families import FAMILY_SECONDS

    # FoF alone (the one cold family) compiles on first use, in about its measured time
    assert out.getvalue().startswith("snapcheck: compiling snapcheck's numerical kernels once "
                                     f"(about {FAMILY_SECONDS['fof']:.0f} s)")


def test_a_log_gets_one_line_per_stage_and_per_tenth_of_the_chunks(fixture_file):
    buf = io.StringIO()
    path = fixture_file("swift/coldbox_hmin_small_0004.hdf5")
    snapcheck.audit(path, progress=LogProgress(buf), memory_limit="2GB", min_chunks=20)
    lines = buf.getvalue().splitlines()
    assert lines[0] == ("snapcheck: auditing 1 snapshot: stages read, density, zones, clumps, haloes, "
                        "recommendations, figures")
    for stage in ("read", "density", "zones", "clumps", "haloes", "recommendations", "figures"):
        assert sum(line.startswith(f"snapcheck: coldbox_hmin_small_0004.hdf5: {stage} done") for line in lines) == 1
    chunks = [line for line in lines if line.startswith("snapcheck: gas chunks ")]
    n = int(chunks[0].split(" of ")[1].split()[0])
    assert n >= 20 and 9 <= len(chunks) <= 11 and chunks[-1].endswith("of %d (100 %%)" % n)
    assert lines[-1].startswith("snapcheck: audit done in ")


def test_the_command_logs_its_progress_to_stderr_without_a_terminal_and_q_silences_it(capsys, tmp_path,
                                                                                        fixture_file):
    path = str(fixture_file("swift/coldbox_hmin_small_0004.hdf5"))
    assert main(["audit", path, "-o", str(tmp_path / "a")]) == 0
    out, err = capsys.readouterr()
    assert "report:" in out
    assert "snapcheck: coldbox_hmin_small_0004.hdf5: density done" in err
    assert f"snapcheck: drawing the report into {tmp_path / 'a'}" in err
    assert main(["audit", path, "-o", str(tmp_path / "b"), "-q"]) == 0
    out, err = capsys.readouterr()
    assert out == "" and err == ""
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    # an in-memory audit ran its density solve on every thread numba has: the engine says so
    assert summary["snapshots"][0]["engine"]["workers"] == worker_count(None)


@pytest.mark.parametrize("value", ["1e3", "1e3cm**-3", "1000 cm^-3", "1e9 m**-3"])
def test_n_sim_max_takes_a_bare_number_in_cm3_or_a_unit_in_audit_and_criteria(capsys, tmp_path, fixture_file,
                                                                                 value):
    path = str(fixture_file("swift/coldbox_hmin_small_0004.hdf5"))
    assert main(["audit", path, "--n-sim-max", value, "--json", str(tmp_path / "s.json"), "-q"]) == 0
    rec = json.loads((tmp_path / "s.json").read_text())["snapshots"][0]["recommendations"]["at_n_sim_max"]
    assert rec["n_H_cm3"] == pytest.approx(1e3, rel=1e-12)
    assert main(["criteria", "--preset", "EAGLE", "--n-sim-max", value, "--json", "-"]) == 0
    out, _ = capsys.readouterr()
    assert json.loads(out)["recommendations"]["n_max_cm3"] == pytest.approx(1e3, rel=1e-12)


def test_a_bad_option_points_to_the_subcommands_own_help(capsys, fixture_file):
    path = str(fixture_file("swift/coldbox_hmin_small_0004.hdf5"))
    with pytest.raises(SystemExit) as stop:
        main(["audit", path, "--no-such-option"])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err == "snapcheck audit: error: unrecognized arguments: --no-such-option (see snapcheck audit --help)"


def test_dask_on_a_small_snapshot_gets_a_note():
    class Snap:
        def __init__(self, n):
            self.particle_counts = {"gas": n}

    note = small_for_dask([Snap(13824), Snap(32768)])
    assert note.startswith("the largest snapshot has 32,768 gas particles: the in-memory audit")
    assert small_for_dask([Snap(50_000_000)]) is None


@pytest.mark.parametrize("relative", ["swift/coldbox_hmin_large_0004.hdf5", "swift_cosmo/snap_0003/snap_0003.hdf5"])
def test_info_loads_no_numerical_kernels_and_names_a_virtual_files_members(fixture_file, relative):
    path = fixture_file(relative)
    script = textwrap.dedent(f"""
        import sys
        from snapcheck.cli import main
        status = main(["info", {str(path)!r}])
        print("loaded:", sorted(m for m in ("numba", "scipy", "matplotlib", "pandas", "snapcheck.sph._density",
                                            "unyt", "astropy") if m in sys.modules))
        sys.exit(status)
    """)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(snapcheck.__path__[0].rsplit(os.sep, 1)[0]),
                                                       os.environ.get("PYTHONPATH", "")]))
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    # neither unyt nor astropy: a SWIFT file records its time, and its cosmology is built on first use
    assert lines[-1] == "loaded: []"
    if "cosmo" in relative:
        assert lines[0].endswith("(SWIFT virtual file over 2 member files: snap_0003.0.hdf5, snap_0003.1.hdf5)")
    else:
        assert lines[0] == "snapshot    " + str(path)


def test_info_rounds_eta(capsys, fixture_file):
    assert main(["info", str(fixture_file("gadget4/runA_adiabatic_dmfof/snapshot_009.hdf5")), "--no-check"]) == 0
    out = capsys.readouterr().out
    assert "N_ngb 64 (mass-weighted count), eta 1.3591 " in out and "1.3591197" not in out


def test_the_progress_argument_takes_the_documented_kinds():
    from snapcheck.errors import InvalidParameterError
    from snapcheck.pipeline.progress import StageCallback, as_progress

    assert type(as_progress(None)) is Progress and type(as_progress(False)) is Progress
    seen = []
    reporter = as_progress(seen.append)
    assert isinstance(reporter, StageCallback)
    reporter.stage_done("x.hdf5", "density", 1.0)
    assert seen == ["density"]
    log = LogProgress(io.StringIO())
    assert as_progress(log) is log
    with pytest.raises(InvalidParameterError):
        as_progress(42)


def test_a_region_audit_says_so_in_its_headline(capsys, tmp_path, fixture_file):
    path = str(fixture_file("swift/coldbox_hmin_large_0004.hdf5"))
    assert main(["audit", path, "--region", "sphere=1.8,1.8,1.8,1kpc", "-o", str(tmp_path / "r")]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("In the region sphere centre (1.8, 1.8, 1.8) kpc, radius 1 kpc only: h_min is too large")
    page = (tmp_path / "r" / "index.html").read_text()
    assert "<strong>Verdict:</strong> In the region sphere centre (1.8, 1.8, 1.8) kpc, radius 1 kpc only:" in page
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["verdict"] == out[0].split(" only: ", 1)[1]  # summary.json's sentence is the verdict's own


def test_the_criteria_plot_has_room_for_its_title_and_its_legend_under_the_axes():
    from snapcheck.criteria import Resolution
    from snapcheck.report.criteria_plane import criteria_plane_figure
    from snapcheck.report.layout import MIN_FONT_PT

    fig, _ = criteria_plane_figure(Resolution.preset("EAGLE"), n_nH=61, n_T=41)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    (ax,) = fig.axes
    title = ax.title.get_window_extent(renderer)
    assert fig.bbox.y1 - title.y1 >= 0.1 * fig.dpi  # at least 0.1 inch above the title
    legend = fig.legends[0].get_window_extent(renderer)
    assert legend.y1 < ax.get_window_extent(renderer).y0 and legend.y0 >= 0  # under the axes, inside the figure
    assert min(t.get_fontsize() for t in fig.legends[0].get_texts()) >= MIN_FONT_PT


def test_a_memory_limit_too_small_is_named_as_typed_with_the_limit_that_works(capsys, tmp_path, fixture_file):
    path = str(fixture_file("swift/coldbox_hmin_small_0004.hdf5"))
    assert main(["audit", path, "--memory-limit", "1MB", "-o", str(tmp_path / "m"), "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("snapcheck: error: --memory-limit = '1MB': leaves ")
    assert not (tmp_path / "m").exists()
    # the limit it names depends on what this process holds (the command line's limit is the process's);
    # whatever it is, it works
    found = re.search(r"; the smallest limit that works is (\d+(?:\.\d+)?[MG]B)$", err)
    assert found, err
    assert main(["audit", path, "--memory-limit", found.group(1), "-o", str(tmp_path / "m"), "-q"]) == 0


def test_kernels_cached_looks_only_in_numba_cache_dir_when_it_is_set(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    pkg = tmp_path / "pkg"
    (pkg / "sph" / "__pycache__").mkdir(parents=True)
    (pkg / "sph" / "_tree.py").write_text("# a kernel module\n")
    _numba_index(pkg / "sph" / "__pycache__" / "_tree.build-57.py311.nbi", b"# a kernel module\n")
    assert kernels_cached(("sph/_tree.py",), package=pkg)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "empty"))  # numba then ignores __pycache__
    assert not kernels_cached(("sph/_tree.py",), package=pkg)
    nested = tmp_path / "empty" / "pkg" / "sph"
    nested.mkdir(parents=True)
    _numba_index(nested / "_tree.build-57.py311.nbi", b"# a kernel module\n")
    assert kernels_cached(("sph/_tree.py",), package=pkg)


def test_the_demo_notice_counts_the_integrator_it_compiles_itself(monkeypatch):
    # the demo's integrator compiles on first use after the audit's families are compiled ahead:
    # its time belongs in the estimate (a fresh clone's demo: "about 13 s" said, 26 s taken)
    import snapcheck.cli.notices as notices
    from snapcheck.kernel_families import FAMILY_SECONDS, SYNTH_MODULES, SYNTH_SECONDS, families_for

    monkeypatch.setattr(notices, "kernels_cached", lambda modules=(): False)
    out = io.StringIO()
    with CompileNotice(stream=out, families=families_for(stars=True, chunked=False), extra_modules=SYNTH_MODULES,
                       processes=2, compile_ahead=False):
        pass
    serial = sum(FAMILY_SECONDS[f] for f in families_for(stars=True, chunked=False)) + SYNTH_SECONDS
    assert f"(about {serial:.0f} s)" in out.getvalue()
