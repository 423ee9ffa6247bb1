"""Smoothing length, runaway collapse zone, sec. 3.2 zones and recommendations (secs. 3.1, 3.2)."""

import numpy as np
import pytest
import unyt
from hypothesis import given, settings
from hypothesis import strategies as st

from snapcheck.criteria import (
    RUNAWAY_FLAG,
    ZONE_NAMES,
    Resolution,
    classify,
    jeans_length,
    jeans_resolved_lines,
    max_h_min,
    min_l_soft_subk,
    min_softening_subk,
    nH_at_h_min,
    runaway_zone,
    smoothing_length,
    softened_jeans_length,
    softened_jeans_mass,
    temperature_at_softened_jeans_length,
    zone_name,
)
from snapcheck.criteria.zones import nH_at_l_soft_equals_l_smooth, smoothing_scale
from snapcheck.errors import InvalidParameterError, MissingResolutionError

CM3 = unyt.cm**-3


def res(m_B=1e5, eps=700.0, h_min=100.0, **kw):
    return Resolution(m_B * unyt.Msun, eps * unyt.pc, h_min=None if h_min is None else h_min * unyt.pc, **kw)


# --- eqs. (7), (8), (11), (13) --------------------------------------------------------------
def test_smoothing_length_is_38_3_pc_at_1e5_msun_and_100_cm3():
    h = smoothing_length(100 * CM3, 1e5 * unyt.Msun)
    assert float(h.to("pc")) == pytest.approx(38.3, abs=0.05)
    assert float(smoothing_length(800 * CM3, 8e5 * unyt.Msun) / h) == pytest.approx(1.0, rel=1e-12)


def test_nH_hmin_is_5_6_cm3_for_1e5_msun_and_100_pc():
    assert float(nH_at_h_min(res())) == pytest.approx(5.6, abs=0.05)
    # scaling of eq. (8): n ~ m_B h_min^-3
    assert float(nH_at_h_min(res(m_B=2e5, h_min=50.0))) == pytest.approx(16 * float(nH_at_h_min(res())), rel=1e-12)
    # at n_H,hmin the smoothing length of eq. (7) equals h_min
    assert float(smoothing_length(nH_at_h_min(res()), 1e5 * unyt.Msun)) == pytest.approx(100.0, rel=1e-12)


def test_nH_hmin_of_firebox_is_about_2e6():
    # sec. 3.2.1.2: ~2e6 cm^-3 for m_B = 6e4 Msun and h_min ~ 1.2 pc
    n = float(nH_at_h_min(Resolution.preset("FIREBOX")))
    assert 1.5e6 < n < 2.5e6
    assert float(nH_at_h_min(res(m_B=6e4, h_min=1.2))) == pytest.approx(2e6, rel=0.1)


def test_nH_hmin_needs_h_min_and_is_infinite_for_zero():
    with pytest.raises(MissingResolutionError, match="h_min"):
        nH_at_h_min(res(h_min=None))
    assert np.isinf(float(nH_at_h_min(res(h_min=0.0))))


def test_max_h_min_is_8_3_pc_for_1e5_msun_and_1e4_cm3():
    # eqs. (11), (15)
    assert float(max_h_min(1e5 * unyt.Msun, 1e4 * CM3)) == pytest.approx(8.3, abs=0.05)
    assert float(max_h_min(res(m_B=8e5), 1e4 * CM3)) == pytest.approx(16.5, abs=0.05)
    assert float(max_h_min(res(), 1e7 * CM3)) == pytest.approx(0.83, abs=0.005)
    # the recommendation is h(n_max) >= h_min, i.e. n_H,hmin >= n_max
    r = res(h_min=float(max_h_min(res(), 1e4 * CM3)))
    assert float(nH_at_h_min(r)) == pytest.approx(1e4, rel=1e-10)


def test_min_softening_subk_gives_l_soft_160_pc_at_10_cm3():
    # eq. (13): l_min,subk = 1.5 eps_min,subk > 160 pc (n_max,subk / 10)^-1/3 (m_B/1e5)^1/3
    l_soft = min_l_soft_subk(1e5 * unyt.Msun, 10 * CM3)
    eps = min_softening_subk(res(), 10 * CM3)
    assert float(l_soft) == pytest.approx(160, abs=0.5)
    assert float(eps) == pytest.approx(160 / 1.5, abs=0.5)
    assert float(min_l_soft_subk(8e5 * unyt.Msun, 80 * CM3)) == pytest.approx(float(l_soft), rel=1e-12)
    # at eps = eps_min the crossing l_soft = l_smooth sits exactly at n_max,subk
    r = res(eps=float(eps), h_min=0.0)
    assert float(nH_at_l_soft_equals_l_smooth(r)) == pytest.approx(10.0, rel=1e-10)


# --- runaway zone: condition (ii) and eq. (10) ----------------------------------------------
def test_condition_ii_eq10_is_27_K_but_the_softened_jeans_length_gives_35_K():
    # eq. (10) prints 27 K at h_min = 100 pc, eps = 700 pc, n_H = 100 cm^-3. The approximation it is
    # built on (lambda_J,s ~ 0.27^0.3 lambda_J,N^0.4 H^0.6) evaluates to 35.0 K with X_H = 0.74,
    # mu = 1.28, gamma = 5/3 (PAPER_NOTES); snapcheck's conditions use lambda_J,s itself.
    r = res()
    n = 100 * CM3
    T = {c: float(runaway_zone(r, c).T_boundary(n)) for c in ("paper_eq10", "fit", "root", "exact")}
    assert T["paper_eq10"] == pytest.approx(27.0, rel=1e-12)
    assert T["fit"] == pytest.approx(35.0, abs=0.05)
    assert T["root"] == pytest.approx(34.3, abs=0.05)
    assert T["exact"] == pytest.approx(34.0, abs=0.05)
    H = 3 * 700.0
    lam_N = (100.0 / (0.27**0.3 * H**0.6)) ** 2.5
    T_approx = 10.0 * (lam_N / float(jeans_length(n, 10 * unyt.K))) ** 2
    assert T_approx == pytest.approx(35.0, abs=0.05)


@pytest.mark.parametrize("condition", ["fit", "root", "exact"])
def test_zone_boundary_is_where_the_softened_jeans_length_equals_h_min(condition):
    r = Resolution.preset("ISOLATED-FIDUCIAL")
    zone = runaway_zone(r, condition)
    n = np.logspace(1.5, 7, 12) * CM3
    T = zone.T_boundary(n)
    lam = softened_jeans_length(n, T, r.softening, method=condition)
    np.testing.assert_allclose(lam.to_value("pc"), 77.5, rtol=1e-8)
    # T_boundary is proportional to n_H (fixed lambda_J,N at fixed epsilon)
    np.testing.assert_allclose((T / n).to_value("K*cm**3"), float(T[0] / n[0]), rtol=1e-8)
    # just inside / just outside
    inside = zone.contains(n, T * 0.999)
    outside = zone.contains(n, T * 1.001)
    assert np.all(inside[n.v > float(zone.nH_min)]) and not np.any(outside)


def test_eq10_scalings_of_the_paper_form():
    z = runaway_zone(res(h_min=200.0, eps=350.0), "paper_eq10")
    assert float(z.T_boundary(1e3 * CM3)) == pytest.approx(27 * 2**5 * 2**3 * 10, rel=1e-12)


def test_zone_contains_needs_both_conditions_and_mass_sums_particles_inside():
    r = Resolution.preset("EAGLE")
    z = runaway_zone(r)
    n = [10, 1e3, 1e3, 1e3] * CM3        # 10 < n_H,hmin = 79.8
    T = [1, 1, 1e3, 1e4] * unyt.K        # T_boundary(1e3) = 526 K
    assert z.contains(n, T).tolist() == [False, True, False, False]
    assert float(z.mass(n, T, [1, 2, 4, 8] * unyt.Msun)) == pytest.approx(2.0, rel=1e-12)
    assert float(z.mass(n, T, 1.81e6 * unyt.Msun)) == pytest.approx(1.81e6)


def test_smaller_h_min_pushes_the_zone_to_higher_densities():
    # sec. 3.1 / Fig. 3 bottom: reducing h_min tenfold moves the zone (at T ~ 10 K) from ~1e2 to > 1e6 cm^-3
    def lowest_density_at_10K(r):
        n = np.logspace(-2, 12, 1401) * CM3
        inside = runaway_zone(r).contains(n, 10 * unyt.K)
        return float(n[inside][0]) if inside.any() else np.inf

    eagle = Resolution.preset("EAGLE")
    assert 50 < lowest_density_at_10K(eagle) < 200
    assert lowest_density_at_10K(eagle.replace(h_min=eagle.h_min / 10)) > 1e6
    # sec. 3.1.1: the alternative set (200 pc, 2 pc) confines the zone to n_H > 1e8
    assert lowest_density_at_10K(Resolution.preset("ALTERNATIVE")) > 1e8


def test_zone_is_empty_without_minimum_smoothing_length_and_needs_h_min():
    z = runaway_zone(res(h_min=0.0))
    assert not np.any(z.contains(np.logspace(-4, 12, 50) * CM3, 1 * unyt.K))
    with pytest.raises(MissingResolutionError):
        runaway_zone(res(h_min=None)).contains(100 * CM3, 10 * unyt.K)
    with pytest.raises(InvalidParameterError, match="condition_ii"):
        runaway_zone(res(), "guess")


def test_adaptive_softening_zone_uses_the_softening_at_h_min():
    fire = Resolution.preset("FIREBOX")
    z = runaway_zone(fire)
    assert float(z.softening) == pytest.approx(1.5, rel=1e-6)  # l_soft,min = l_smooth,min = 2.25 pc
    big = fire.replace(h_min=10 * unyt.pc)
    assert float(runaway_zone(big).softening) == pytest.approx(1.936492 * 10 / 1.5)


@settings(max_examples=40, deadline=None)
@given(st.floats(0.5, 3.0), st.floats(1.0, 3.5), st.floats(0.1, 1.0), st.floats(0.0, 10.0), st.floats(0.5, 6.0))
def test_zone_shrinks_when_h_min_shrinks_and_grows_when_softening_shrinks(log_eps, log_hmin, shrink, log_n, log_T):
    r = res(eps=10**log_eps * 10, h_min=10**log_hmin / 10)
    n, T = 10**log_n * CM3, 10**log_T * unyt.K
    smaller_h = r.replace(h_min=r.h_min * shrink)
    smaller_eps = r.replace(softening=r.softening * shrink)
    if runaway_zone(smaller_h).contains(n, T):
        assert runaway_zone(r).contains(n, T)
    if runaway_zone(r).contains(n, T):
        assert runaway_zone(smaller_eps).contains(n, T)


# --- sec. 3.2 zones ---------------------------------------------------------------------------
def _grid():
    n, T = np.meshgrid(np.logspace(-4, 8, 61), np.logspace(0.5, 8, 41))
    return n.ravel() * CM3, T.ravel() * unyt.K


def test_classify_matches_the_definitions_of_sec_3_2_on_a_grid():
    r = res(m_B=1e5, eps=100.0 / 1.5, h_min=0.0)  # Fig. 7: l_soft = 100 pc, l_smooth,min = 0
    n, T = _grid()
    codes = classify(n, T, r, runaway=False)
    l_smooth = smoothing_scale(n, r).to_value("pc")
    lam_N = jeans_length(n, T).to_value("pc")
    lam_s = softened_jeans_length(n, T, r.softening, method="fit").to_value("pc")
    assert np.array_equal(codes == 0, lam_N > l_smooth)
    assert np.array_equal(codes == 1, (lam_N <= l_smooth) & (lam_s >= l_smooth))
    assert np.array_equal(codes == 2, (lam_s < l_smooth) & (100.0 < l_smooth))
    assert np.array_equal(codes == 3, (lam_s < l_smooth) & (100.0 >= l_smooth))
    assert set(np.unique(codes)) == {0, 1, 2, 3}


def test_adaptive_softening_never_induces_subkernel_collapse():
    # sec. 3.2.2.2: with l_soft >= l_smooth, fragmentation within a kernel is suppressed
    n, T = _grid()
    for name in ("FIREBOX", "TNG50"):
        codes = classify(n, T, Resolution.preset(name)) & 3
        assert not np.any(codes == 2)
        assert np.any(codes == 3) and np.any(codes == 0)


def test_classify_flags_the_runaway_zone():
    r = Resolution.preset("ISOLATED-FIDUCIAL")
    n, T = _grid()
    codes = classify(n, T, r)
    assert np.array_equal((codes & RUNAWAY_FLAG) > 0, runaway_zone(r).contains(n, T))
    assert zone_name(3 | RUNAWAY_FLAG) == "subkernel_suppressed+runaway"
    assert set(ZONE_NAMES.values()) == {"resolved", "unresolved_stable", "subkernel_induced", "subkernel_suppressed"}


def test_l_soft_equals_l_smooth_density_of_fig7():
    r = res(m_B=1e5, eps=100.0 / 1.5, h_min=0.0)
    n = float(nH_at_l_soft_equals_l_smooth(r))
    assert float(smoothing_scale(n * CM3, r)) == pytest.approx(100.0, rel=1e-10)
    big_hmin = res(m_B=1e5, eps=10.0, h_min=50.0)
    assert np.isinf(float(nH_at_l_soft_equals_l_smooth(big_hmin)))


# --- lines --------------------------------------------------------------------------------------
@pytest.mark.parametrize("method", ["fit", "root", "exact"])
def test_jeans_resolved_lines_give_n_particle_masses(method):
    r = Resolution.preset("ISOLATED-FIDUCIAL")
    n = np.logspace(-3, 7, 21) * CM3
    lines = jeans_resolved_lines(n, r, method=method)
    assert set(lines) == {1, 10, 100}
    for N, T in lines.items():
        m = softened_jeans_mass(n, T, r.softening, method=method)
        np.testing.assert_allclose(m.to_value("Msun"), N * 1e5, rtol=1e-8)


def test_temperature_at_softened_jeans_length_inverts_it():
    n = np.logspace(-2, 6, 9) * CM3
    T = temperature_at_softened_jeans_length(n, 50 * unyt.pc, 250 * unyt.pc, kernel="plummer", method="exact")
    lam = softened_jeans_length(n, T, 250 * unyt.pc, kernel="plummer", method="exact")
    np.testing.assert_allclose(lam.to_value("pc"), 50.0, rtol=1e-8)
