"""No verdict without evidence (issue 11 item 4), and n_sim,max (issue 14 item 4)."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
import unyt

import snapcheck
from snapcheck.cli import main
from snapcheck.io.write import write_swift
from snapcheck.report.json_summary import validate_summary
from snapcheck.stages import minimum_gas_particles
from snapcheck.stages.verdict import ZONE_FLAG_PARTICLES, judge

M_B = 1e5


def _write(path, pos_kpc, h_pc=100.0, T_K=100.0):
    n = len(pos_kpc)
    gas = {"coordinates": unyt.unyt_array(pos_kpc, "kpc"), "masses": unyt.unyt_array(np.full(n, M_B), "Msun"),
           "smoothing_lengths": unyt.unyt_array(np.full(n, h_pc), "pc"),
           "densities": unyt.unyt_array(np.full(n, 1.0), "Msun/pc**3"),
           "temperatures": unyt.unyt_array(np.full(n, T_K), "K"),
           "velocities": unyt.unyt_array(np.zeros((n, 3)), "km/s")}
    write_swift(path, boxsize=10 * unyt.kpc, time=1 * unyt.Gyr, gas=gas, softening=200 * unyt.pc, h_min_ratio=0.25)
    return path


def test_minimum_gas_count_is_three_neighbour_numbers():
    # N_ngb = 4 pi / 3 (gamma_k eta)^3 = 57.27 for Wendland C2 (gamma_k = 1.936492) and eta = 1.2348
    n_ngb = 4 * math.pi / 3 * (1.936492 * 1.2348) ** 3
    assert n_ngb == pytest.approx(57.27, abs=0.01)
    assert minimum_gas_particles("wendland_c2", 1.2348) == math.ceil(3 * n_ngb) == 172


@pytest.mark.parametrize("n_gas", [1, 2, 3])
def test_a_handful_of_gas_particles_is_undetermined(tmp_path, n_gas):
    path = _write(tmp_path / f"few_{n_gas}.hdf5", np.random.default_rng(n_gas).uniform(0, 10, (n_gas, 3)))
    result = snapcheck.audit(path)
    s = result.snapshots[0]
    assert result.verdict.undetermined and result.verdict.status == "undetermined" and not result.verdict.flagged
    assert s.verdict.status == "undetermined"
    assert s.verdict.sentence.startswith("The audit cannot judge this snapshot")
    assert "small enough" not in s.verdict.sentence and f"only {n_gas} gas particle" in s.verdict.sentence
    summary = result.summary
    validate_summary(summary)
    assert summary["status"] == "undetermined"
    entry = summary["snapshots"][0]
    assert entry["status"] == "undetermined" and len(entry["undetermined_reasons"]) == 1
    assert "172" in entry["undetermined_reasons"][0]


def test_particles_at_one_position_do_not_converge_and_give_no_recommendation_as_a_verdict(tmp_path):
    path = _write(tmp_path / "one_point.hdf5", np.full((3000, 3), 5.0))
    s = snapcheck.audit(path).snapshots[0]
    # 3000 exact duplicates: no h gives N_ngb distinct neighbours, no density converges
    assert s.gas.nonconverged_count == 3000
    assert s.gas.nonconverged_mass_Msun == pytest.approx(3000 * M_B, rel=1e-12)
    assert s.verdict.status == "undetermined"
    assert "recommended h_min" not in s.verdict.sentence
    assert "did not converge for 3000 of 3000 particles" in s.verdict.sentence
    entry = s.summary()
    assert entry["gas"]["nonconverged_count"] == 3000 and entry["status"] == "undetermined"


def test_cli_exit_code_4_for_an_undetermined_audit(tmp_path):
    path = _write(tmp_path / "few.hdf5", np.random.default_rng(0).uniform(0, 10, (3, 3)))
    out = tmp_path / "summary.json"
    assert main(["audit", str(path), "-q", "--json", str(out)]) == 4
    assert json.loads(out.read_text())["status"] == "undetermined"


@pytest.fixture(scope="module")
def large(fixture_file):
    return snapcheck.open(fixture_file("swift/coldbox_hmin_large_0004.hdf5"))


def _partials_with_nonconverged(s, mass_Msun, zone_mass_Msun):
    return dataclasses.replace(s.gas, nonconverged_count=int(mass_Msun / M_B), nonconverged_mass_Msun=mass_Msun,
                               nonconverged_zone_mass_Msun=zone_mass_Msun)


def test_unconverged_mass_only_matters_when_it_can_change_the_verdict(large):
    s = snapcheck.audit(large, quick=True).snapshots[0]
    m_B = float(large.resolution.particle_mass.to_value("Msun"))
    threshold = ZONE_FLAG_PARTICLES * m_B
    assert s.verdict.status == "flagged" and s.gas.zone_mass_Msun("recomputed") > 100 * threshold
    # the converged particles alone flag the run: a few unconverged ones do not change it
    g = _partials_with_nonconverged(s, 50 * m_B, 50 * m_B)
    assert judge(s.info, g, s.clumps, s.recommendations).status == "flagged"
    # all zone mass unconverged: the verdict hangs on them
    g = _partials_with_nonconverged(s, s.gas.zone_mass_Msun("recomputed"), s.gas.zone_mass_Msun("recomputed"))
    v = judge(s.info, g, s.clumps, s.recommendations)
    assert v.status == "undetermined" and "did not converge" in v.reasons[0]


def test_n_sim_max_recommendation_is_eq_11_and_is_kept_apart_from_the_highest_density(large):
    default = snapcheck.audit(large, quick=True).snapshots[0]
    user = snapcheck.audit(large, quick=True, n_sim_max=1e6 * unyt.cm**-3).snapshots[0]
    m_B = float(large.resolution.particle_mass.to_value("Msun"))
    x_h = large.hydrogen_mass_fraction
    eta = large.resolution.eta
    for s, n in ((default, 1e4), (user, 1e6)):
        rec = s.summary()["recommendations"]
        # eq. (11): h_min < eta (X_H m_B / (m_H n_sim,max))^(1/3)
        h_pc = eta * (x_h * m_B * 1.98841e33 / (1.6735575e-24 * n)) ** (1 / 3) / 3.0856775814913673e18
        assert rec["at_n_sim_max"]["n_H_cm3"] == n
        assert rec["at_n_sim_max"]["h_min_max_pc"] == pytest.approx(h_pc, rel=1e-3)
        hi = rec["at_highest_recomputed"]
        assert hi["n_H_cm3"] == pytest.approx(s.gas.nH_max_recomputed, rel=1e-12)
        assert rec["h_min_max_pc"] == hi["h_min_max_pc"]  # the 0.1 key keeps its meaning
        assert ("default" if n == 1e4 else "given by the user") in rec["at_n_sim_max"]["source"]
        assert "highest recomputed" in hi["source"]
        assert f"n_sim,max = {'1.00e4' if n == 1e4 else '1.00e6'} cm^-3" in s.verdict.sentence
        # issue 27: one recommendation, in SWIFT's own parameter; the highest density is no recommendation
        res = s.info.resolution
        ratio = rec["at_n_sim_max"]["h_min_max_pc"] * res.gamma_k / (3 * res.softening.to_value("pc"))
        printed = float(s.verdict.sentence.split("set `SPH:h_min_ratio` <= ")[1].split()[0])
        assert ratio * (1 - 1e-2) <= printed <= ratio   # 3 figures, rounded down so that it is safe
        assert "highest recomputed" not in s.verdict.sentence
    # the paper's scaling: 8.3 pc (m_B / 1e5 Msun)^1/3 at 1e4 cm^-3, and x100 in density is /100^(1/3)
    assert default.recommendations.at_n_sim_max.h_min_max_pc == pytest.approx(8.3 * (m_B / 1e5) ** (1 / 3), rel=0.01)
    assert user.recommendations.at_n_sim_max.h_min_max_pc == pytest.approx(
        default.recommendations.at_n_sim_max.h_min_max_pc / 100 ** (1 / 3), rel=1e-9)
    with pytest.raises(snapcheck.errors.InvalidParameterError):
        snapcheck.audit(large, quick=True, n_sim_max=-1 * unyt.cm**-3)


def test_the_report_of_an_undetermined_audit_says_it_cannot_judge(tmp_path):
    path = _write(tmp_path / "one.hdf5", np.random.default_rng(5).uniform(0, 10, (1, 3)))
    result = snapcheck.audit(path)
    index = result.write_report(tmp_path / "report")
    assert "The audit cannot judge this snapshot" in index.read_text()
    summary = json.loads((tmp_path / "report" / "summary.json").read_text())
    assert summary["status"] == "undetermined" and summary["snapshots"][0]["undetermined_reasons"]
