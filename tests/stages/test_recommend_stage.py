"""The recommendations stage (issue 27): one recommendation in the code's own parameter, equal to the pre-flight.

The stage runs on the gas partials of real audits (fixtures/swift, swift_cosmo, gadget4) with the
run described by the snapshot's own /Parameters (snapcheck.params.run_parameters_of), as
``snapcheck.pipeline.audit.finish`` calls it once wired (see the report of this change); its headline must be
``snapcheck criteria --params`` of the same run.
"""

import pytest
import unyt

import snapcheck
from snapcheck.params import check_parameters, run_parameters_of
from snapcheck.stages import recommend
from snapcheck.stages.verdict import judge

pytestmark = pytest.mark.slow   # each module fixture audits a real snapshot


def _stage(snap, audit, **kw):
    """The stage as pipeline.audit.finish runs it, with the run from the snapshot's parameters and the zone table."""
    info, gas = audit.info, audit.gas
    return recommend(info.resolution, nH_max_recomputed_cm3=gas.nH_max_recomputed,
                     zone_mass_recomputed_Msun=gas.zone_mass_Msun("recomputed"), X_H=info.X_H,
                     run=run_parameters_of(snap, info.resolution, info.X_H), zones=gas.zone_table(), **kw)


@pytest.fixture(scope="module")
def large(fixture_file):
    snap = snapcheck.open(fixture_file("swift/coldbox_hmin_large_0004.hdf5"))
    return snap, snapcheck.audit(snap, quick=True).snapshots[0]


@pytest.fixture(scope="module")
def small(fixture_file):
    snap = snapcheck.open(fixture_file("swift/coldbox_hmin_small_0004.hdf5"))
    return snap, snapcheck.audit(snap, quick=True).snapshots[0]


@pytest.fixture(scope="module")
def cosmo(fixture_file):
    out = {}
    for name in ("snap_0000", "snap_0003"):
        snap = snapcheck.open(fixture_file(f"swift_cosmo/{name}/{name}.hdf5"))
        out[name] = (snap, snapcheck.audit(snap, quick=True).snapshots[0])
    return out


def test_flagged_coldbox_gets_one_recommendation_equal_to_the_pre_flight(large, fixture_file):
    snap, audit = large
    recs = _stage(snap, audit)
    pre = check_parameters(fixture_file("swift/coldbox_hmin_large.yml"), kernel="wendland_c2")
    assert recs.flagged and recs.headline == pre.headline == "set `SPH:h_min_ratio` <= 0.0267 (h_min <= 8.3 pc)"
    assert recs.parameter.max_value == pytest.approx(pre.advice.max_value, rel=1e-5)   # m_B 99999.7 vs 1e5 Msun
    verdict = judge(audit.info, audit.gas, audit.clumps, recs)
    assert verdict.status == "flagged"
    assert verdict.sentence.endswith("; set `SPH:h_min_ratio` <= 0.0267 (h_min <= 8.3 pc) for gas up to "
                                     "n_sim,max = 1.00e4 cm^-3.")
    assert "highest recomputed" not in verdict.sentence


def test_the_highest_recomputed_density_is_only_a_diagnostic(large):
    snap, audit = large
    recs = _stage(snap, audit)
    hi = recs.at_highest_recomputed
    assert hi.n_H_cm3 == pytest.approx(audit.gas.nH_max_recomputed)
    assert recs.diagnostic.startswith(f"the recomputed gas reaches {snapcheck.units.format_number(hi.n_H_cm3, unit='cm^-3')}"
                                      f"; at that density h_min would have to be < "
                                      f"{snapcheck.units.format_number(hi.h_min_max_pc, unit='pc')}")
    # each number once: the bound at n_sim,max in the recommendation, the one at the highest density in the diagnostic
    text = " ".join(recs.messages)
    assert text.count("8.3 pc") == 2 and text.count(snapcheck.units.format_number(hi.h_min_max_pc, unit="pc")) == 1
    assert not any(m.startswith("softening epsilon =") for m in recs.messages)    # eq. 13 satisfied: not repeated
    d = recs.to_dict()
    assert d["h_min_max_pc"] == hi.h_min_max_pc                                    # the 0.1 key keeps its meaning
    assert d["parameter"]["name"] == "SPH:h_min_ratio" and d["headline"] == recs.headline


def test_zone_sentences_one_per_row_and_only_the_runaway_zone_unfolded(large):
    snap, audit = large
    recs = _stage(snap, audit)
    table = audit.gas.zone_table()
    assert [z["zone"] for z in recs.zones] == list(table["zone"])
    runaway = recs.zones[-1]
    m = float(table["mass_recomputed_Msun"].iloc[-1])
    assert runaway["zone"] == "runaway_collapse" and not runaway["collapsed"]
    assert runaway["mass_recomputed_Msun"] == m
    assert f"{snapcheck.units.format_number(m, unit='Msun')} = " in runaway["sentence"]
    assert "it decides the verdict (flags the run: 10 particle masses)" in runaway["sentence"]
    assert all(z["collapsed"] for z in recs.zones[:-1])
    sec32 = table["mass_recomputed_Msun"].iloc[:-1]
    assert sum(z["fraction"] for z in recs.zones[:-1]) == pytest.approx(1.0)
    assert recs.zones[0]["fraction"] == pytest.approx(float(sec32.iloc[0] / sec32.sum()))


def test_ok_snapshot_gets_no_recommendation(small):
    snap, audit = small
    recs = _stage(snap, audit)
    assert not recs.flagged and recs.headline is None and recs.verdict_clause() == ""
    assert recs.messages == ("no change needed: the runaway collapse zone holds less than 10 particle masses of gas",)
    assert recs.to_dict()["headline"] is None
    assert judge(audit.info, audit.gas, audit.clumps, recs).status == "ok"
    assert audit.recommendations.for_status("ok").headline is None


def test_undetermined_withdraws_the_recommendation(large):
    snap, audit = large
    recs = _stage(snap, audit).for_status("undetermined")
    assert recs.headline is None and recs.messages == ("no recommendation: the audit cannot judge this snapshot (see "
                                                       "the verdict)",)


def test_a_comoving_run_gets_the_same_ratio_at_every_output(cosmo, fixture_file):
    m_B = cosmo["snap_0000"][1].info.particle_mass_Msun
    pre = check_parameters(fixture_file("swift_cosmo/cosmo_run.yml"), particle_mass=m_B * unyt.Msun,
                           kernel="wendland_c2")
    bounds = []
    for name in ("snap_0000", "snap_0003"):
        snap, audit = cosmo[name]
        recs = _stage(snap, audit)
        bounds.append(recs.parameter.max_value)
        assert recs.parameter.headline == pre.headline == "set `SPH:h_min_ratio` <= 0.0235 (h_min <= 109 pc at z <= 4)"
    # z = 9 has half the softening of z = 2.5: the snapshot's own softening would give twice the ratio
    assert bounds[0] == pytest.approx(bounds[1], rel=1e-9)
    assert cosmo["snap_0000"][1].info.resolution.to_dict()["softening_pc"] == pytest.approx(1500.0, rel=1e-6)
    assert _stage(*cosmo["snap_0003"]).flagged and not _stage(*cosmo["snap_0000"]).flagged


def test_gadget4_snapshot_has_nothing_to_set(fixture_file):
    snap = snapcheck.open(fixture_file("gadget4/runA_adiabatic_dmfof/snapshot_009.hdf5"))
    run = run_parameters_of(snap)
    assert run.code == "Gadget-4" and run.h_min.kind == "none"
    recs = recommend(snap.resolution, nH_max_recomputed_cm3=1e3, X_H=0.76, run=run)
    assert recs.headline is None and recs.parameter.headline.startswith("nothing to set")


def test_an_overridden_h_min_is_described_by_the_audits_resolution(large):
    snap, audit = large
    res = audit.info.resolution.replace(h_min=5 * unyt.pc)
    run = run_parameters_of(snap, res, audit.info.X_H)
    # still SWIFT's parameter, at the audit's h_min: 5 pc = ratio x 3 x 200 pc / gamma_k
    assert run.h_min.parameter == "SPH:h_min_ratio" and run.h_min_pc() == pytest.approx(5.0)
    assert run.h_min.value == pytest.approx(5.0 * audit.info.resolution.gamma_k / 600.0, rel=1e-6)
    assert "not the one the snapshot's /Parameters give" in run.notes[0]


def test_the_unwired_stage_falls_back_to_the_resolution_source(large):
    """Before pipeline.audit.finish passes ``run=``, a SWIFT snapshot's h_min source still names SPH:h_min_ratio."""
    snap, audit = large
    assert audit.recommendations.headline == _stage(snap, audit).headline


def test_summary_json_carries_the_recommendation_of_the_whole_run(cosmo):
    """z = 2.5 (flagged): summary.json states the bound of the whole run (at z <= 4), and a sentence per zone."""
    rec = cosmo["snap_0003"][1].summary()["recommendations"]
    assert rec["headline"] == "set `SPH:h_min_ratio` <= 0.0235 (h_min <= 109 pc at z <= 4)"
    assert rec["parameter"]["at_redshift"] == pytest.approx(4.0) and len(rec["zones"]) == 5
