"""Outputs of one run form one series against redshift, by the run's identity and rules, not its physical values.

The SWIFT run (fixtures/swift_cosmo README): softening 0.015 cMpc comoving, at most 0.003 Mpc
physical, h_min_ratio 0.1: the physical softening is 1.5 kpc at z = 9 and 3 kpc at z = 2.5, and
switches regime at a = 0.003 / 0.015 = 0.2 (z = 4). GADGET-4 (its README): 16 ckpc/h, at most
3.2 kpc/h: the switch is at a = 0.2 too.
"""

from __future__ import annotations

import copy
import json
from types import SimpleNamespace

import numpy as np
import pytest
import unyt
from snapcheck_testing import run_cli

import snapcheck
from snapcheck.io.runs import is_run_directory, run_outputs
from snapcheck.report.json_summary import validate_summary
from snapcheck.stages.series import group_series, run_identity, same_run


@pytest.fixture(scope="module")
def swift_run(fixtures_dir):
    return snapcheck.audit(fixtures_dir / "swift_cosmo", quick=True)


def test_run_directory_lists_the_outputs_not_the_catalogues(fixtures_dir):
    outputs, skipped = run_outputs(fixtures_dir / "swift_cosmo")
    assert [p.split("swift_cosmo/")[1] for p in outputs] == ["snap_0000/snap_0000.hdf5", "snap_0003/snap_0003.hdf5"]
    assert skipped == []
    outputs, _ = run_outputs(fixtures_dir / "gadget4_cosmo")
    assert [p.split("gadget4_cosmo/")[1] for p in outputs] == ["snapdir_000/snapshot_000.0.hdf5",
                                                                "snapdir_003/snapshot_003.0.hdf5"]
    assert is_run_directory(fixtures_dir / "gadget4_cosmo")
    assert not is_run_directory(fixtures_dir / "gadget4_cosmo" / "snapdir_003")  # one multi-file set


def test_swift_outputs_are_one_run_against_redshift_though_their_physical_values_differ(swift_run):
    a, b = swift_run.snapshots
    assert a.info.resolution.to_dict()["softening_pc"] == pytest.approx(1500.0, rel=1e-6)
    assert b.info.resolution.to_dict()["softening_pc"] == pytest.approx(3000.0, rel=1e-6)
    assert not snapcheck.pipeline.same_resolution(a, b)  # the old rule would split them
    assert swift_run.same_run
    (series,) = swift_run.series
    assert series.against == "redshift" and series.switch_redshift == pytest.approx(4.0, rel=1e-12)
    assert series.rules == {"Gravity:comoving_baryon_softening": 0.015, "Gravity:max_physical_baryon_softening": 0.003,
                            "SPH:h_min_ratio": 0.1}
    table = series.table(swift_run.snapshots)
    assert table["redshift"].tolist() == pytest.approx([9.0, 2.5]) and table["scale_factor"].is_monotonic_increasing
    assert table["softening_regime"].tolist() == ["comoving", "maximal physical"]
    assert table["h_min_pc"].tolist() == pytest.approx([232.379, 464.758], rel=1e-5)  # README
    assert table["haloes"].tolist() == [0, 19]
    assert table["zone_mass_in_haloes_Msun"].iloc[1] == pytest.approx(b.gas.zone_mass_Msun("recomputed"), rel=1e-12)


def test_every_table_and_summary_entry_carries_z_and_a(swift_run):
    tables = swift_run.tables
    for name in ("snapshots", "zones", "haloes", "series"):
        assert {"redshift", "scale_factor"} <= set(tables[name].columns), name
    assert sorted(set(tables["zones"]["redshift"].round(6))) == [2.5, 9.0]
    summary = swift_run.summary
    validate_summary(summary)
    assert [s["scale_factor"] for s in summary["snapshots"]] == pytest.approx([0.1, 2 / 7])
    (entry,) = summary["series"]
    assert entry["outputs"] == ["snap_0000.hdf5", "snap_0003.hdf5"] and entry["against"] == "redshift"
    assert entry["softening_switch_redshift"] == pytest.approx(4.0)


def test_gadget4_outputs_are_one_run_with_the_switch_at_z_4(fixtures_dir):
    result = snapcheck.audit(fixtures_dir / "gadget4_cosmo", quick=True)
    assert result.same_run
    (series,) = result.series
    assert series.switch_redshift == pytest.approx(4.0, rel=1e-12)
    assert series.table(result.snapshots)["softening_regime"].tolist() == ["comoving", "maximal physical"]


def test_outputs_of_two_codes_or_other_rules_are_not_one_run(swift_run, fixtures_dir):
    g = snapcheck.audit(fixtures_dir / "gadget4_cosmo" / "snapdir_003", quick=True).snapshots[0]
    mixed = snapcheck.AuditResult([*swift_run.snapshots, g])
    assert not mixed.same_run and [len(s.indices) for s in mixed.series] == [2, 1]
    a, b = (s.run for s in swift_run.snapshots)
    assert same_run(a, b)
    other = copy.deepcopy(b)
    other["rules"]["h_min_rule"] = ("SPH:h_min_ratio", 0.01)  # the same ICs run with another h_min rule
    assert not same_run(a, other)
    other = copy.deepcopy(b)
    other["identity"]["InitialConditions:file_name"] = "other_ics.hdf5"
    assert not same_run(a, other)


def test_an_override_on_the_command_line_makes_the_physical_values_the_rule(fixtures_dir):
    snap = snapcheck.open(fixtures_dir / "swift_cosmo" / "snap_0003" / "snap_0003.hdf5")
    key = run_identity(snap.with_resolution(source="command line", softening=2 * unyt.kpc))
    assert key["overridden"] == ["softening"] and key["physical"]["softening_pc"] == pytest.approx(2000.0)


def _box_output(path, time_myr, h_min_ratio):
    from snapcheck.io.write import write_swift

    rng = np.random.default_rng(1)
    n = 400
    gas = {"coordinates": unyt.unyt_array(rng.uniform(0, 2, (n, 3)), "kpc"), "masses": unyt.unyt_array(np.full(n, 1e5), "Msun"),
           "smoothing_lengths": unyt.unyt_array(np.full(n, 0.2), "kpc"),
           "densities": unyt.unyt_array(np.full(n, 5e6), "Msun/kpc**3"),
           "internal_energies": unyt.unyt_array(np.full(n, 1.0), "km**2/s**2"),
           "particle_ids": np.arange(1, n + 1)}
    write_swift(path, boxsize=2 * unyt.kpc, time=time_myr * unyt.Myr, gas=gas, softening=200 * unyt.pc,
                h_min_ratio=h_min_ratio)
    return snapcheck.open(path)


def test_non_cosmological_outputs_of_one_run_are_a_series_against_time(tmp_path):
    snaps = [_box_output(tmp_path / f"run_{i:04d}.hdf5", t, 0.25) for i, t in enumerate((300.0, 100.0))]
    other = _box_output(tmp_path / "other_0000.hdf5", 200.0, 0.02)
    keys = [run_identity(s) for s in (*snaps, other)]
    assert all(k["redshift"] is None and k["switch_scale_factor"] is None for k in keys)
    assert same_run(keys[0], keys[1]) and not same_run(keys[0], keys[2])

    class Output:  # what group_series reads of a SnapshotAudit
        def __init__(self, key):
            self.run, self.info = key, SimpleNamespace(time_Myr=key["time_Myr"])

    series = group_series([Output(k) for k in keys])
    assert [(x.indices, x.against, x.switch_redshift) for x in series] == [((1, 0), "time", None), ((2,), "time", None)]


@pytest.mark.slow
def test_cli_audits_a_run_directory_as_one_series_in_box_mode(fixtures_dir, tmp_path):
    out = tmp_path / "out"
    r = run_cli(["audit", str(fixtures_dir / "swift_cosmo"), "-o", str(out)])
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["same_run"] and len(summary["series"]) == 1
    assert [s["mode"]["mode"] for s in summary["snapshots"]] == ["box", "box"]
    assert summary["snapshots"][1]["haloes"]["count"] == 19
    haloes = (out / "haloes.csv").read_text().splitlines()
    assert haloes[0].startswith("snapshot,redshift,scale_factor,halo_id")
    assert len(haloes) == 1 + 1 + 20  # header, z = 9 (outside only), z = 2.5 (19 + outside)
    assert (out / "series.csv").is_file()
    rows = np.genfromtxt(out / "haloes.csv", delimiter=",", names=True, dtype=None, encoding="utf-8")
    z25 = rows[rows["redshift"] == 2.5]
    assert z25["zone_mass_recomputed_Msun"].sum() == pytest.approx(
        summary["snapshots"][1]["runaway_zone"]["mass_recomputed_Msun"], rel=1e-5)  # haloes.csv: 6 digits
