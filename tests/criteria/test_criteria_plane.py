"""The density-temperature plane: curves as numbers (criteria.plane) and their drawing (report)."""

import numpy as np
import pytest
import unyt
from matplotlib.figure import Figure

from snapcheck.criteria import Resolution, jeans_length, softened_jeans_length
from snapcheck.criteria.plane import ISM_PHASES, criteria_plane, eagle_eos_temperature
from snapcheck.criteria.zones import smoothing_scale
from snapcheck.report.criteria_plane import criteria_plane_figure, draw_criteria_plane


def test_eagle_effective_eos_is_8000_K_at_0_1_with_slope_one_third():
    # eq. (12) with gamma_eff = 4/3
    assert float(eagle_eos_temperature(0.1)) == pytest.approx(8000.0)
    assert float(eagle_eos_temperature(100.0)) == pytest.approx(8000.0 * 1000 ** (1 / 3))


def test_plane_lines_satisfy_their_definitions():
    r = Resolution.preset("ISOLATED-FIDUCIAL")
    c = criteria_plane(r, n_nH=41, n_T=21)
    n = c.nH * unyt.cm**-3
    l_smooth = smoothing_scale(n, r).to_value("pc")
    lam_N = jeans_length(n, c.T_lambda_N_eq_l_smooth * unyt.K).to_value("pc")
    np.testing.assert_allclose(lam_N, l_smooth, rtol=1e-10)
    lam_s = softened_jeans_length(n, c.T_lambda_s_eq_l_smooth * unyt.K, r.softening, method="fit").to_value("pc")
    np.testing.assert_allclose(lam_s, l_smooth, rtol=1e-8)
    # the runaway zone starts at n_H,hmin (eq. 8) and its edge lies below the lambda_J,s = l_smooth line
    assert c.nH_hmin_cm3 == pytest.approx(12.10, abs=0.01)
    inside = np.isfinite(c.zone_T_boundary)
    assert np.all(c.nH[inside] > c.nH_hmin_cm3) and np.all(c.nH[~inside] <= c.nH_hmin_cm3)
    assert np.all(c.zone_T_boundary[inside] < c.T_lambda_s_eq_l_smooth[inside])
    assert c.log_M_Js.shape == (21, 41)
    assert set(c.jeans_lines) == {1, 10, 100}
    assert np.all(c.jeans_lines[10] > c.jeans_lines[1])
    assert np.isnan(c.eagle_eos_T[c.nH < 0.1]).all() and np.isfinite(c.eagle_eos_T[c.nH >= 0.1]).all()
    assert c.ism_phases == ISM_PHASES


def test_plane_without_h_min_has_no_zone():
    r = Resolution(1e5 * unyt.Msun, 250 * unyt.pc)
    c = criteria_plane(r, n_nH=11, n_T=5)
    assert np.isnan(c.nH_hmin_cm3) and np.all(np.isnan(c.zone_T_boundary))


def test_draw_criteria_plane_draws_every_element_with_labels():
    fig = Figure()
    ax = fig.add_subplot()
    draw_criteria_plane(ax, Resolution.preset("EAGLE"), n_nH=61, n_T=31)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    for needle in ("runaway collapse zone", "n_{\\rm H,hmin}", "lambda_{\\rm J,N} = l_{\\rm smooth}",
                   "lambda_{\\rm J,s} = l_{\\rm smooth}", "l_{\\rm soft} = l_{\\rm smooth}", "EAGLE effective EOS",
                   "M_{\\rm J,s}", "1\\,m_{\\rm B}", "100\\,m_{\\rm B}"):
        assert any(needle in label for label in labels), needle
    assert "[cm$^{-3}$]" in ax.get_xlabel() and "[K]" in ax.get_ylabel()
    assert {t.get_text() for t in ax.texts} >= {"WNM", "CNM", "MC"}
    assert len(ax.patches) >= 3


@pytest.mark.slow
def test_criteria_plane_figure_renders_adaptive_presets(tmp_path):
    for name in ("FIREBOX", "TNG50"):
        fig, curves = criteria_plane_figure(Resolution.preset(name), n_nH=41, n_T=21)
        fig.savefig(tmp_path / f"{name}.png")
        assert (tmp_path / f"{name}.png").stat().st_size > 1000
        assert np.isnan(curves.nH_l_soft_eq_l_smooth)
