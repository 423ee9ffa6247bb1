"""The codes' h_min rules and the one recommendation in the code's own parameter (issue 27).

Reference values are hand calculations from the paper's equations (Ploeckinger et al. 2023): eq. (7)
h = eta (X_H m_B / (m_H n_H))^1/3, eq. (8) n_H,hmin, eq. (11) h_min <= h(n_sim,max), eq. (13)
epsilon >= gamma_k h(n_max,subk) / 1.5, and the codes' rules cited in snapcheck.criteria.run_parameters.
"""

import math

import pytest
import unyt
from hypothesis import given, settings
from hypothesis import strategies as st

from snapcheck.criteria import runaway_zone
from snapcheck.criteria.run_parameters import (
    GIZMO_KERNEL_FUNCTIONS,
    AdaptiveSoftening,
    HMinRule,
    RunParameters,
    SofteningRule,
    advise,
    zone_rows,
)
from snapcheck.errors import InvalidParameterError
from snapcheck.sph.kernels import get_kernel

M_H_G = 1.6737352238051868e-24   # unyt's m_H (hydrogen atom), g
MSUN_G = 1.98841586e33           # unyt's Msun, g
PC_CM = 3.0856775809623245e18
WC2 = get_kernel("wendland_c2").gamma_k
CUBIC = get_kernel("cubic_spline").gamma_k


def h_eq7(m_B_Msun, n_cm3, eta=1.2348, X_H=0.74):
    """Eq. (7) in pc."""
    return eta * (X_H * m_B_Msun * MSUN_G / (M_H_G * n_cm3)) ** (1 / 3) / PC_CM


def swift_run(ratio, eps_pc=250.0, m_B=1e5, **kw):
    return RunParameters("SWIFT", HMinRule.swift(ratio), SofteningRule(max_physical_pc=eps_pc), particle_mass_Msun=m_B,
                         **kw)


def test_swift_rule_gives_the_eagle_h_min_of_table_2():
    # h_min = h_min_ratio x 3 eps / gamma_k: 0.1 x 2100 / 1.936492 = 108.44 pc (Table 2 rounds 3/gamma_k to 1.55: 108.50)
    assert HMinRule.swift(0.1).h_min_pc(700.0) == pytest.approx(108.44, abs=0.005)
    assert HMinRule.swift(0.1).value_for(108.44, 700.0) == pytest.approx(0.1, rel=1e-4)


def test_gadget2_and_gizmo_rules_use_the_support_of_their_gravity_kernel():
    # GADGET-2: support >= frac x 2.8 eps (gravtree.c:503); h = support / gamma_k of the cubic spline
    assert HMinRule.gadget2(0.1).h_min_pc(20.0) == pytest.approx(0.1 * 2.8 * 20 / CUBIC)
    # GIZMO's -1 / kernel_gravity(0) per kernel (kernel.h): cubic 2.8, quintic 956/280, Wendland C2 3, C4 55/16
    assert {k: v[1] for k, v in GIZMO_KERNEL_FUNCTIONS.items()} == {3: 2.8, 5: 956 / 280, 6: 3.0, 7: 55 / 16}
    assert HMinRule.gizmo(1.0, 6).h_min_pc(50.0) == pytest.approx(1.0 * 3.0 * 50 / WC2)
    # MinHsml never below 5e-4 ForceSoftening with self-gravity (gravtree.c:777), 0 without
    assert HMinRule.gizmo(0.0).h_min_pc(50.0) == pytest.approx(5e-4 * 2.8 * 50 / CUBIC)
    assert HMinRule.gizmo(0.0, self_gravity=False).h_min_pc(50.0) == 0.0
    with pytest.raises(InvalidParameterError, match="KERNEL_FUNCTION"):
        HMinRule.gizmo(0.1, kernel_function=9)


def test_softening_rule_is_the_smaller_of_comoving_and_maximal_physical():
    rule = SofteningRule(comoving_pc=15_000.0, max_physical_pc=3_000.0)   # fixtures/swift_cosmo, switch at a = 0.2
    assert [rule.at(a) for a in (0.1, 0.2, 2 / 7)] == pytest.approx([1500.0, 3000.0, 3000.0])
    assert rule.switch_scale_factor == pytest.approx(0.2)
    assert SofteningRule(max_physical_pc=200.0).at(0.01) == 200.0 and not SofteningRule(max_physical_pc=200.0).cosmological
    with pytest.raises(InvalidParameterError):
        SofteningRule(comoving_pc=-1.0)


def test_isolated_galaxy_ratios_of_sec_4_against_eq_11():
    # m_B = 1e5 Msun, eps = 250 pc: eq. 11 at 1e4 cm^-3 gives h = 8.26 pc (X_H = 0.74), i.e. h_min_ratio <= 0.02132
    bound = h_eq7(1e5, 1e4) * WC2 / (3 * 250)
    assert bound == pytest.approx(0.021323, rel=1e-4)
    fiducial = advise(swift_run(0.2))          # 77.5 pc: the paper's clumping run
    assert not fiducial.ok and fiducial.h_min_pc == pytest.approx(77.46, abs=0.01)
    assert fiducial.max_value == pytest.approx(bound, rel=1e-9)
    assert fiducial.headline == "set `SPH:h_min_ratio` <= 0.0213 (h_min <= 8.26 pc)"
    fine = advise(swift_run(0.02))             # 7.75 pc: the paper's run without artificial clumps
    assert fine.ok and fine.headline == "keep `SPH:h_min_ratio` <= 0.0213 (h_min <= 8.26 pc)"
    assert advise(swift_run(0.063)).ok is False  # 24.4 pc


def test_eq_13_says_when_the_softening_itself_must_change():
    # eq. 13: epsilon >= gamma_k h(10 cm^-3) / 1.5 = 160 pc / 1.5 = 106.6 pc for m_B = 1e5 Msun
    small = advise(swift_run(0.01, eps_pc=50.0))
    assert small.softening_ok is False
    assert small.softening_min_subk_pc == pytest.approx(WC2 * h_eq7(1e5, 10) / 1.5, rel=1e-6)
    assert any(s.startswith("the softening itself must change: epsilon = 50 pc < 107 pc") for s in small.sentences)
    assert advise(swift_run(0.01, eps_pc=250.0)).softening_ok is True


def test_gizmo_floor_below_the_bound_asks_for_a_smaller_softening():
    # m_B = 1 Msun at 1e6 cm^-3: h = 0.13 pc; with eps = 1 kpc the bound 9.3e-5 is below GIZMO's floor 5e-4
    run = RunParameters("GIZMO", HMinRule.gizmo(0.0), SofteningRule(max_physical_pc=1000.0), particle_mass_Msun=1.0,
                        kernel="cubic_spline")
    advice = advise(run, n_sim_max_cm3=1e6)
    assert advice.max_value == pytest.approx(h_eq7(1.0, 1e6) * CUBIC / 2800.0, rel=1e-9)
    assert advice.max_value < 5e-4
    assert not advice.ok
    assert any("the softening itself must change" in s and "never lets MinGasHsmlFractional act below 0.0005" in s
               for s in advice.sentences)


def test_gadget4_has_nothing_to_set():
    run = RunParameters("Gadget-4", HMinRule.gadget4(), SofteningRule(max_physical_pc=100.0), particle_mass_Msun=1e6,
                        kernel="cubic_spline")
    advice = advise(run)
    assert advice.ok and advice.max_value is None and run.h_min_pc() == 0.0
    assert advice.headline == "nothing to set: Gadget-4 applies no minimum smoothing length (h_min = 0)"
    assert zone_rows(run)[0]["n_H_hmin_cm3"] is None        # eq. 8 with h_min = 0: no density is held


def test_comoving_run_bound_holds_at_every_output_and_binds_from_the_switch():
    # fixtures/swift_cosmo: 15 ckpc -> 3 kpc, outputs z = 9, 5, 3, 2.5, m_B = 0.02277959 x 1e10 Msun
    m_B, x_h = 2.277959e8, 0.752
    run = RunParameters("SWIFT", HMinRule.swift(0.1), SofteningRule(15_000.0, 3_000.0), particle_mass_Msun=m_B,
                        scale_factors=(0.1, 1 / 6, 0.25, 2 / 7), X_H=x_h)
    assert run.binding_scale_factor == pytest.approx(0.2)       # z = 4, inside the outputs
    advice = advise(run)
    h11 = h_eq7(m_B, 1e4, X_H=x_h)
    assert advice.h_min_max_pc == pytest.approx(h11, rel=1e-4)   # 109 pc
    assert advice.max_value == pytest.approx(h11 * WC2 / 9000.0, rel=1e-4)
    assert advice.headline == "set `SPH:h_min_ratio` <= 0.0235 (h_min <= 109 pc at z <= 4)"
    for a in run.scale_factors:                               # the bound holds at every output
        assert run.h_min.h_min_pc(run.softening.at(a), advice.max_value) <= h11 * (1 + 1e-9)
    # a run that ends before the switch binds at its last output
    early = RunParameters("SWIFT", HMinRule.swift(0.1), SofteningRule(15_000.0, 3_000.0), particle_mass_Msun=m_B,
                          scale_factors=(0.1, 1 / 6), X_H=x_h)
    assert early.binding_scale_factor == pytest.approx(1 / 6)
    assert advise(early).headline.endswith("at z = 5)")
    assert advise(early).max_value == pytest.approx(h11 * WC2 / (3 * 2500.0), rel=1e-4)


def test_zone_rows_follow_eq_8_and_condition_ii_at_each_output():
    m_B, x_h = 2.277959e8, 0.752
    run = RunParameters("SWIFT", HMinRule.swift(0.1), SofteningRule(15_000.0, 3_000.0), particle_mass_Msun=m_B,
                        scale_factors=(0.1, 1 / 6, 0.25, 2 / 7), X_H=x_h)
    rows = zone_rows(run)
    assert [round(r["z"], 6) for r in rows] == [9.0, 5.0, 4.0, 3.0, 2.5]   # the outputs and the switch
    for r in rows:
        h_min = 0.1 * 3 * r["softening_pc"] / WC2
        assert r["h_min_pc"] == pytest.approx(h_min, rel=1e-9)
        # eq. 8: n_H,hmin = (X_H / m_H) eta^3 m_B / h_min^3
        n8 = x_h / M_H_G * 1.2348**3 * m_B * MSUN_G / (h_min * PC_CM) ** 3
        assert r["n_H_hmin_cm3"] == pytest.approx(n8, rel=1e-4)
        zone = runaway_zone(run.resolution(r["a"]), X_H=x_h)
        assert r["T_boundary_at_nH100_K"] == pytest.approx(float(zone.T_boundary(100 * unyt.cm**-3).v), rel=1e-12)
    assert rows[0]["n_H_hmin_cm3"] == pytest.approx(1039.3, rel=1e-3)     # z = 9: eps 1.5 kpc, h_min 232 pc


def test_adaptive_softening_uses_the_softening_at_h_min_for_condition_ii():
    # SWIFT: H = gamma_k h, epsilon = gamma_k h_min / 3 within [min, max]
    adaptive = AdaptiveSoftening(min_pc=1.0, max_pc=math.inf)
    run = RunParameters("SWIFT", HMinRule.swift(0.1), SofteningRule(max_physical_pc=200.0), particle_mass_Msun=1e5,
                        adaptive=adaptive)
    h_min = 0.1 * 3 * 200 / WC2                                   # 30.98 pc
    assert run.zone_softening_pc() == pytest.approx(WC2 * h_min / 3)  # = 0.1 x 200 = 20 pc
    assert run.zone_softening_pc() == pytest.approx(20.0)
    assert float(run.resolution().softening.v) == pytest.approx(20.0)
    assert AdaptiveSoftening(min_pc=50.0).softening_at_h(h_min, "wendland_c2") == 50.0   # the floor
    advice = advise(run)
    assert advice.softening_ok is None                            # eq. 13 does not apply while eps follows h
    assert any(s.startswith("adaptive softening: eq. 13") for s in advice.sentences)


def test_physical_rule_for_unknown_codes():
    run = RunParameters("unknown", HMinRule.physical(77.5), SofteningRule(max_physical_pc=250.0),
                        particle_mass_Msun=1e5)
    assert advise(run).headline == "set h_min <= 8.26 pc"


@settings(max_examples=200, deadline=None)
@given(st.floats(1e2, 1e9), st.floats(1.0, 1e4), st.floats(0.0, 1.0), st.floats(1.0, 1e7))
def test_the_printed_bound_is_safe_and_within_1_percent(m_B, eps, ratio, n):
    advice = advise(swift_run(ratio, eps_pc=eps, m_B=m_B), n_sim_max_cm3=n)
    printed = float(advice.headline.split("<= ")[1].split()[0])
    h = h_eq7(m_B, n, X_H=0.74)
    assert HMinRule.swift(printed).h_min_pc(eps) <= h * (1 + 1e-9)        # the printed value is itself safe
    assert printed >= advice.max_value * (1 - 1e-2)                        # 3 figures, rounded down
    assert advice.ok == (HMinRule.swift(ratio).h_min_pc(eps) <= h * (1 + 1e-9))
    assert advice.headline.startswith("keep" if advice.ok else "set")
