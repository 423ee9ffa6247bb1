"""Jeans scales and free-fall times against the paper (Appendix A, Table 1, sec. 2, Fig. 1)."""

import numpy as np
import pytest
import unyt
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate
from unyt.testing import assert_allclose_units

from snapcheck.criteria import (
    free_fall_ratio,
    free_fall_time,
    jeans_length,
    jeans_mass,
    softened_jeans_length,
    softened_jeans_mass,
    softened_jeans_ratio,
)
from snapcheck.criteria import jeans as J
from snapcheck.errors import InvalidParameterError, UnitError

N100 = 100 * unyt.cm**-3
KERNELS = ("plummer", "wendland_c2")


def _W(u):  # eq. (A24)
    return -3 * u**7 + 15 * u**6 - 28 * u**5 + 21 * u**4 - 7 * u**2 + 3


def _V(u):  # eq. (A25)
    return 21 * u**5 - 90 * u**4 + 140 * u**3 - 84 * u**2 + 14


def _paper_form(f, kernel):
    """The paper's integrals as printed (A18, A29, A33), by adaptive quadrature.

    scipy's QAWS rule carries the (1 - x)^-1/2 end-point singularity as an algebraic weight; the
    remaining factor is evaluated with its limit at x = 1.
    """
    if kernel == "plummer":
        def g(x):
            if x >= 1.0:
                return (1 + f * f) ** 0.75
            return np.sqrt(1 - x) * ((x * x + f * f) ** -0.5 - (1 + f * f) ** -0.5) ** -0.5
        val = integrate.quad(g, 0, 1, weight="alg", wvar=(0, -0.5), epsabs=0, epsrel=1e-12, limit=200)[0]
        return 2 / np.pi * val
    if f >= 1:
        def g(x):
            if x >= 1.0:
                return f / np.sqrt(_V(1 / f))
            return np.sqrt(1 - x) * (_W(x / f) - _W(1 / f)) ** -0.5
        val = integrate.quad(g, 0, 1, weight="alg", wvar=(0, -0.5), epsabs=0, epsrel=1e-12, limit=200)[0]
        return 2 / np.pi * np.sqrt(f) * val
    c = np.sqrt(1 / f - 1)
    val = integrate.quad(lambda u: (_W(u) - f) ** -0.5, 0, 1, epsabs=0, epsrel=1e-12, limit=200)[0]
    return 2 / np.pi * (f * c + np.arctan(c) + f**1.5 * val)


# --- Newtonian prefactors (A10, A13, A14) -------------------------------------------------------
def test_newtonian_free_fall_time_is_4_4_myr_at_100_cm3():
    t = free_fall_time(N100, method="newtonian")
    assert str(t.units) == "Myr"
    assert float(t) == pytest.approx(4.4, abs=0.05)
    assert float(free_fall_time(1e4 * unyt.cm**-3, method="newtonian")) == pytest.approx(float(t) / 10, rel=1e-12)


def test_newtonian_jeans_length_is_1_5_pc_and_mass_46_msun():
    lam = jeans_length(N100, 10 * unyt.K)
    m = jeans_mass(N100, 10 * unyt.K)
    assert float(lam.to("pc")) == pytest.approx(1.5, abs=0.05)
    assert float(m.to("Msun")) == pytest.approx(46, abs=0.5)
    # scalings: lambda ~ T^1/2 n^-1/2, M ~ T^3/2 n^-1/2
    assert float(jeans_length(4 * N100, 40 * unyt.K) / lam) == pytest.approx(1.0, rel=1e-12)
    assert float(jeans_mass(N100, 40 * unyt.K) / m) == pytest.approx(8.0, rel=1e-12)


def test_newtonian_jeans_length_matches_eq_a12_written_out():
    T, n = 10 * unyt.K, N100
    G, k, mH = unyt.physical_constants.G, unyt.physical_constants.kb, unyt.physical_constants.mass_hydrogen
    lam = np.sqrt(3 * np.pi * (5 / 3) * 0.74 * k * T / (32 * G * 1.28 * mH**2 * n))
    assert_allclose_units(jeans_length(n, T), lam.to("pc"), rtol=1e-10)


def test_constants_are_overridable():
    base = jeans_length(N100, 10 * unyt.K)
    molecular = jeans_length(N100, 10 * unyt.K, mu=2.0, gamma=1.4)
    assert float(molecular / base) == pytest.approx(np.sqrt(1.4 / (5 / 3) * 1.28 / 2.0), rel=1e-12)
    assert float(jeans_length(N100, 10 * unyt.K, X_H=0.37) / base) == pytest.approx(np.sqrt(0.5), rel=1e-12)


# --- exact free fall -----------------------------------------------------------------------------
@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("f", [1e-3, 0.03, 0.3, 0.9, 0.999, 1.0, 1.001, 1.5, 3.0, 10.0, 30.0])
def test_exact_free_fall_matches_adaptive_quadrature_of_the_paper_integral(kernel, f):
    assert free_fall_ratio(f, kernel, "quadrature") == pytest.approx(_paper_form(f, kernel), rel=1e-8)
    assert free_fall_ratio(f, kernel) == pytest.approx(_paper_form(f, kernel), rel=1e-8)


@pytest.mark.parametrize("kernel", KERNELS)
def test_free_fall_quadrature_is_converged(kernel, monkeypatch):
    f = np.logspace(-4, 5, 97)
    base = J._ratio_quadrature(f, kernel)
    nodes, weights = np.polynomial.legendre.leggauss(48)
    monkeypatch.setattr(J, "_GL_X", nodes)
    monkeypatch.setattr(J, "_GL_W", weights)
    monkeypatch.setattr(J, "_PANELS", 24)
    finer = J._ratio_quadrature(f, kernel)
    np.testing.assert_allclose(base, finer, rtol=1e-12)


@pytest.mark.parametrize("kernel", KERNELS)
def test_free_fall_table_interpolates_to_1e_9_between_its_nodes(kernel):
    mids = 10 ** (0.5 * (J._TABLE_LOG_F[:-1] + J._TABLE_LOG_F[1:]))
    err = free_fall_ratio(mids, kernel) / free_fall_ratio(mids, kernel, "quadrature") - 1
    assert np.max(np.abs(err)) < 1e-9


# For f >> 1 the paper's form loses all digits to cancellation; the limits are analytic instead:
# Plummer r -> 2^1/2 f^3/2, Wendland C2 (harmonic core, W ~ 3 - 7u^2) r -> f^3/2 / 7^1/2.
ASYMPTOTE = {"plummer": lambda f: np.sqrt(2) * f**1.5, "wendland_c2": lambda f: f**1.5 / np.sqrt(7)}


@pytest.mark.parametrize("kernel", KERNELS)
def test_free_fall_approaches_its_analytic_large_f_limit(kernel):
    f = np.array([1e3, 1e4, 1e5])
    np.testing.assert_allclose(free_fall_ratio(f, kernel) / ASYMPTOTE[kernel](f), 1.0, rtol=3e-6)


@pytest.mark.parametrize("kernel", KERNELS)
def test_free_fall_outside_the_table_falls_back_to_quadrature(kernel):
    r = free_fall_ratio(np.array([1e-8, 3e7]), kernel)
    assert r[0] == pytest.approx(1.0, abs=1e-12)
    assert r[1] / ASYMPTOTE[kernel](3e7) == pytest.approx(1.0, rel=1e-12)


def test_plummer_free_fall_is_slowed_2_0_at_fp_1_and_45_at_fp_10():
    # sec. A2: "slowed down by a factor of ~2.0 if f_P = 1 and ~45 for f_P = 10" (the fit A19);
    # the exact integral gives 2.13 and 44.97
    assert free_fall_ratio(1.0, "plummer", "fit") == pytest.approx(2.0, abs=0.05)
    assert free_fall_ratio(10.0, "plummer", "fit") == pytest.approx(45, abs=0.5)
    assert free_fall_ratio(1.0, "plummer") == pytest.approx(2.1256, abs=1e-4)
    assert free_fall_ratio(10.0, "plummer") == pytest.approx(45, abs=0.5)


@pytest.mark.parametrize("kernel", KERNELS)
def test_doubling_a_large_softening_slows_the_collapse_2_8_times(kernel):
    # eq. (3): t_ff,s ~ eps^1.5 for eps >> R
    r = free_fall_ratio([500.0, 1000.0], kernel)
    assert r[1] / r[0] == pytest.approx(2.83, abs=0.01)


# Measured maxima over f = 1e-3..1e3 (tests/criteria/test_criteria_jeans.py); the paper says
# "within a few per cent" for A19 and shows A34 in Fig. A1.
FREE_FALL_FIT_ACCURACY = {"plummer": 0.050, "wendland_c2": 0.061}


@pytest.mark.parametrize("kernel", KERNELS)
def test_free_fall_fit_is_within_a_few_per_cent_of_exact_for_f_1e_3_to_1e3(kernel):
    f = np.logspace(-3, 3, 3001)
    dev = free_fall_ratio(f, kernel, "fit") / free_fall_ratio(f, kernel) - 1
    assert np.max(np.abs(dev)) < FREE_FALL_FIT_ACCURACY[kernel]
    assert np.max(np.abs(dev)) > 0.8 * FREE_FALL_FIT_ACCURACY[kernel]  # the figure is a measurement
    assert abs(dev[0]) < 1e-4 and abs(dev[-1]) < 1e-4  # both limits are exact


# --- softened Jeans length -----------------------------------------------------------------------
@pytest.mark.parametrize("kernel", KERNELS)
def test_exact_jeans_length_is_the_root_of_exact_free_fall_equals_sound_crossing(kernel):
    n = np.logspace(-2, 6, 17) * unyt.cm**-3
    T, eps = 30 * unyt.K, 300 * unyt.pc
    lam = softened_jeans_length(n, T, eps, kernel, "exact")
    t_ff = free_fall_time(n, lam, eps, kernel, "exact")
    t_sc = (lam / (np.sqrt((5 / 3) * unyt.physical_constants.kb * T
                           / (1.28 * unyt.physical_constants.mass_hydrogen)))).to("Myr")
    np.testing.assert_allclose(t_ff.to_value("Myr"), t_sc.to_value("Myr"), rtol=1e-8)


@pytest.mark.parametrize("kernel, eq", [("plummer", lambda y, s: y ** (10 / 3) - y**2 - 2 ** (2 / 3) * s**2),
                                        ("wendland_c2", lambda y, s: y**5 - y**3 - (3 * s) ** 3 / 7)])
def test_root_method_solves_a20_and_a35(kernel, eq):
    s = np.logspace(-2, 5, 50)
    y = softened_jeans_ratio(s, kernel, "root")
    scale = y ** (10 / 3) if kernel == "plummer" else y**5
    np.testing.assert_allclose(eq(y, s) / scale, 0, atol=1e-12)


def test_wendland_fit_uses_the_3_10_exponent_not_table_1s_9_10():
    # eq. (4)/(A36): (1 + 0.27 (H/lambda)^2)^(3/10) = (1 + 2.43 (eps/lambda)^2)^(3/10); Table 1's second
    # form prints 9/10, which would be the Jeans *mass* exponent (A37).
    s = np.logspace(-2, 3, 30)
    y = softened_jeans_ratio(s, "wendland_c2", "fit")
    np.testing.assert_allclose(y, (1 + 0.27 * (3 * s) ** 2) ** 0.3, rtol=1e-12)
    np.testing.assert_allclose(y, (1 + 2.43 * s**2) ** 0.3, rtol=1e-12)
    root = softened_jeans_ratio(s, "wendland_c2", "root")
    typo = (1 + 2.43 * s**2) ** 0.9
    assert np.max(np.abs(y / root - 1)) < 0.03
    assert np.max(np.abs(typo / root - 1)) > 10


def test_softened_jeans_mass_is_cube_of_length_ratio_times_newtonian_mass():
    n, T, eps = [1, 100, 1e4] * unyt.cm**-3, 20 * unyt.K, 100 * unyt.pc
    for kernel in KERNELS:
        for method in ("exact", "root", "fit"):
            y = softened_jeans_length(n, T, eps, kernel, method) / jeans_length(n, T)
            m = softened_jeans_mass(n, T, eps, kernel, method) / jeans_mass(n, T)
            np.testing.assert_allclose(m.to_value(""), y.to_value("") ** 3, rtol=1e-12)


# Fit (A22, A37) against the root of the fit-based equation (A20, A35): the paper's "up to 20 per cent"
# (Fig. A1); measured maxima over eps/lambda_J,N = 1e-3..1e3.
JEANS_MASS_FIT_VS_ROOT = {"plummer": 0.17, "wendland_c2": 0.085}
# The fits against the exact free-fall root (not in the paper): measured maxima.
JEANS_MASS_FIT_VS_EXACT = {"plummer": 0.23, "wendland_c2": 0.16}


@pytest.mark.parametrize("kernel", KERNELS)
def test_jeans_mass_fit_within_20_percent_of_root_and_close_to_exact(kernel):
    s = np.logspace(-3, 3, 3001)
    fit = softened_jeans_ratio(s, kernel, "fit") ** 3
    root = softened_jeans_ratio(s, kernel, "root") ** 3
    exact = softened_jeans_ratio(s, kernel, "exact") ** 3
    assert np.max(np.abs(fit / root - 1)) < min(0.20, JEANS_MASS_FIT_VS_ROOT[kernel])
    assert np.max(np.abs(fit / exact - 1)) < JEANS_MASS_FIT_VS_EXACT[kernel]
    assert np.max(np.abs(root / exact - 1)) < 0.11


@pytest.mark.parametrize("kernel", KERNELS)
def test_fig1_orders_of_magnitude(kernel):
    # sec. 2 / Fig. 1: at a few tens of K and n_H = 100 cm^-3, M_J,N ~ 1e2 Msun, M_J,s ~ 1e5 Msun for
    # eps = 100 pc and ~1e7 Msun for eps = 1000 pc, for both kernels (the fits A22, A37)
    T = [20, 30] * unyt.K
    assert np.all(np.abs(np.log10(jeans_mass(N100, T).to_value("Msun")) - 2) < 0.5)
    for eps, order in ((100, 5), (1000, 7)):
        for method in ("fit", "exact"):
            m = softened_jeans_mass(N100, T, eps * unyt.pc, kernel, method).to_value("Msun")
            # "~1e5" / "~1e7": within 0.65 dex (Wendland C2 sits ~0.2 dex above Plummer, as in Fig. 1)
            assert np.all(np.abs(np.log10(m) - order) < 0.65), (eps, method, m)
            if kernel == "plummer":
                assert np.all(np.round(np.log10(m)) == order)


# --- properties ----------------------------------------------------------------------------------
log_n = st.floats(-4, 8)
log_T = st.floats(0.5, 8)
log_eps = st.floats(-1, 4)
methods = st.sampled_from(("exact", "root", "fit"))
kernels = st.sampled_from(KERNELS)


@settings(max_examples=60, deadline=None)
@given(log_n, log_T, log_eps, st.floats(0.01, 2.0), kernels, methods)
def test_softened_jeans_length_grows_with_softening(ln, lT, le, dlog, kernel, method):
    n, T = 10**ln * unyt.cm**-3, 10**lT * unyt.K
    lam = softened_jeans_length(n, T, [10**le, 10 ** (le + dlog)] * unyt.pc, kernel, method).to_value("pc")
    assert lam[1] >= lam[0] * (1 - 1e-12)


@settings(max_examples=60, deadline=None)
@given(log_n, log_T, log_eps, kernels, methods)
def test_softened_jeans_length_is_never_below_newtonian(ln, lT, le, kernel, method):
    n, T = 10**ln * unyt.cm**-3, 10**lT * unyt.K
    lam_s = softened_jeans_length(n, T, 10**le * unyt.pc, kernel, method)
    assert float(lam_s / jeans_length(n, T)) >= 1 - 1e-12


@settings(max_examples=40, deadline=None)
@given(log_n, log_T, kernels, methods)
def test_softened_jeans_scales_tend_to_newtonian_as_softening_vanishes(ln, lT, kernel, method):
    n, T = 10**ln * unyt.cm**-3, 10**lT * unyt.K
    lam_N = float(jeans_length(n, T).to("pc"))
    tiny = softened_jeans_length(n, T, 1e-4 * lam_N * unyt.pc, kernel, method)
    assert float(tiny.to("pc")) == pytest.approx(lam_N, rel=1e-5)
    zero = softened_jeans_mass(n, T, 0 * unyt.pc, kernel, method)
    assert float(zero / jeans_mass(n, T)) == pytest.approx(1.0, rel=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.floats(-5, 5), kernels)
def test_free_fall_ratio_is_at_least_one_and_increasing(lf, kernel):
    r = free_fall_ratio([10**lf, 10 ** (lf + 0.01)], kernel)
    assert r[0] >= 1 and r[1] > r[0]


# --- interface -----------------------------------------------------------------------------------
def test_functions_broadcast_over_nH_and_T_and_keep_units():
    n = np.logspace(-2, 4, 4) * unyt.cm**-3
    T = np.logspace(1, 4, 3)[:, None] * unyt.K
    m = softened_jeans_mass(n, T, 200 * unyt.pc)
    assert m.shape == (3, 4) and str(m.units) == "Msun"
    for i in range(3):
        for j in range(4):
            assert float(m[i, j]) == pytest.approx(float(softened_jeans_mass(n[j], T[i, 0], 200 * unyt.pc)), rel=1e-12)
    assert isinstance(softened_jeans_length(N100, 10 * unyt.K, 1 * unyt.kpc), unyt.unyt_quantity)


def test_bad_inputs_raise_named_errors():
    with pytest.raises(UnitError):
        jeans_length(100, 10 * unyt.K)
    with pytest.raises(UnitError):
        softened_jeans_mass(N100, 10 * unyt.K, 1 * unyt.Msun)
    with pytest.raises(InvalidParameterError, match="kernel"):
        softened_jeans_mass(N100, 10 * unyt.K, 1 * unyt.pc, kernel="cubic_spline")
    with pytest.raises(InvalidParameterError, match="method"):
        softened_jeans_mass(N100, 10 * unyt.K, 1 * unyt.pc, method="guess")
    with pytest.raises(InvalidParameterError, match="nH"):
        jeans_mass(-1 * unyt.cm**-3, 10 * unyt.K)
    with pytest.raises(InvalidParameterError):
        free_fall_ratio(-1.0)
    with pytest.raises(InvalidParameterError, match="radius"):
        free_fall_time(N100)


def test_wendland_free_fall_fit_in_terms_of_epsilon_is_eq_2():
    # eq. (2): t_ff,s = t_ff,N (1 + 27/7 (eps/R)^3)^1/2, i.e. A34 with f_W = H/R = 3 eps/R
    R = [10, 100, 1000] * unyt.pc
    eps = 150 * unyt.pc
    t = free_fall_time(N100, R, eps, "wendland_c2", "fit") / free_fall_time(N100, method="newtonian")
    np.testing.assert_allclose(t.to_value(""), np.sqrt(1 + 27 / 7 * (150 / R.v) ** 3), rtol=1e-12)
    zero = free_fall_time(N100, R, 0 * unyt.pc, "wendland_c2", "exact") / free_fall_time(N100, method="newtonian")
    np.testing.assert_allclose(zero.to_value(""), 1.0, rtol=1e-12)


@pytest.mark.parametrize("kernel, f", [("plummer", 0.5), ("plummer", 3.0), ("wendland_c2", 0.5),
                                       ("wendland_c2", 1.0), ("wendland_c2", 4.0)])
def test_exact_free_fall_agrees_with_integrating_the_orbit(kernel, f):
    # independent check of A18/A29/A33: integrate r'' = -|a(r)| from rest at R = 1 (G M = 1) to r = 0
    from scipy.integrate import solve_ivp

    if kernel == "plummer":
        eps = f

        def acc(r):
            return r / (r * r + eps * eps) ** 1.5
    else:
        H = f  # f_W = H / R

        def acc(r):
            if r >= H:
                return 1.0 / (r * r)
            u = r / H
            return r * (21 * u**5 - 90 * u**4 + 140 * u**3 - 84 * u**2 + 14) / H**3

    def rhs(t, y):
        return [y[1], -acc(max(y[0], 0.0))]

    def hit_centre(t, y):
        return y[0]

    hit_centre.terminal = True
    sol = solve_ivp(rhs, (0, 1e3), [1.0, 0.0], events=hit_centre, rtol=1e-11, atol=1e-13, method="DOP853")
    t_newton = np.pi / (2 * np.sqrt(2))  # (pi^2 R^3 / (8 G M))^1/2
    assert sol.t_events[0][0] / t_newton == pytest.approx(free_fall_ratio(f, kernel), rel=1e-6)
