"""Report figures: phase diagrams from fixed-edge histograms, star maps, runs, time series, the h_min scan."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib.figure import Figure
from snapcheck_testing.fakes import fake_snapshot_audit

from snapcheck.pipeline import AuditResult
from snapcheck.report import render_pngs
from snapcheck.report.figures import colour_scales, group_runs, h_min_scan, make_figures, map_radius
from snapcheck.report.layout import DPI
from snapcheck.report.panels import (
    PHASE_LOG_NH_EDGES,
    PHASE_LOG_T_EDGES,
    crop_phase_histogram,
    phase_histogram,
    plot_phase_diagram,
    plot_phase_histogram,
)


def test_fixed_phase_edges_are_the_contract_grid():
    assert PHASE_LOG_NH_EDGES[0] == -8 and PHASE_LOG_NH_EDGES[-1] == 14 and len(PHASE_LOG_NH_EDGES) == 441
    assert PHASE_LOG_T_EDGES[0] == 0 and PHASE_LOG_T_EDGES[-1] == 10 and len(PHASE_LOG_T_EDGES) == 201
    np.testing.assert_allclose(np.diff(PHASE_LOG_NH_EDGES), 0.05, atol=1e-9)


def test_crop_and_rebin_conserve_the_mass_inside_the_range():
    rng = np.random.default_rng(0)
    nH, T, m = 10 ** rng.uniform(-2, 4, 5000), 10 ** rng.uniform(1, 5, 5000), rng.uniform(1, 2, 5000)
    H, xe, ye = phase_histogram(nH, T, m)
    assert H.sum() == pytest.approx(m.sum())
    Hc, xc, _yc = crop_phase_histogram(H, xe, ye, (-1.0, 3.0), (2.0, 4.0), rebin=4)
    inside = (np.log10(nH) >= -1) & (np.log10(nH) < 3) & (np.log10(T) >= 2) & (np.log10(T) < 4)
    assert Hc.sum() == pytest.approx(m[inside].sum(), rel=1e-12)
    assert Hc.shape == (20, 10) and xc[0] == pytest.approx(-1) and xc[-1] == pytest.approx(3)
    assert np.diff(xc) == pytest.approx(0.2)


def test_a_precomputed_histogram_draws_the_same_image_as_the_particles():
    rng = np.random.default_rng(1)
    nH, T, m = 10 ** rng.normal(1, 1, 3000), 10 ** rng.normal(3, 0.5, 3000), np.full(3000, 1e5)
    kw = {"log_nH_range": (-3, 5), "log_T_range": (1, 6), "norm": None}
    a = plot_phase_diagram(Figure().add_subplot(), nH, T, m, **kw)
    hist = SimpleNamespace(mass_Msun=phase_histogram(nH, T, m)[0], log_nH_edges=PHASE_LOG_NH_EDGES,
                           log_T_edges=PHASE_LOG_T_EDGES)
    b = plot_phase_histogram(Figure().add_subplot(), hist.mass_Msun, hist.log_nH_edges, hist.log_T_edges, **kw)
    np.testing.assert_array_equal(np.asarray(a.get_array().filled(np.nan)), np.asarray(b.get_array().filled(np.nan)))
    assert a.get_extent() == b.get_extent() == [-3.0, 5.0, 1.0, 6.0]


def test_zone_shading_reaches_the_right_edge_of_the_plot():
    ax = Figure().add_subplot()
    nb = np.logspace(-6, 4, 101)                     # the boundary given only up to 1e4 cm^-3
    plot_phase_diagram(ax, np.zeros(0), np.zeros(0), np.zeros(0), log_nH_range=(-2, 8), log_T_range=(0, 6),
                       norm=None, zone_nH_min_cm3=10.0, zone_boundary=(nb, 27.0 * nb / 100))
    xs = np.concatenate([p.get_paths()[0].vertices[:, 0] for p in ax.collections])
    assert xs.min() == pytest.approx(1.0) and xs.max() == pytest.approx(8.0)


def _run(name, h, times, n_stars, clumps):
    out = []
    for i, t in enumerate(times):
        s = fake_snapshot_audit(name=f"{name}_{i:04d}.hdf5", time_Myr=t, seed=i, h_min_pc=h,
                                n_stars=n_stars[i], n_clumps=clumps[i], zone_mass=1e8 * clumps[i],
                                zone_spread_pc=150.0)
        if n_stars[i]:
            s.figure_data.star_map["x_pc"] = s.figure_data.star_map["x_pc"] / 20.0     # a 200 pc cloud, not a 4 kpc disc
            s.figure_data.star_map["y_pc"] = s.figure_data.star_map["y_pc"] / 20.0
        out.append(s)
    return out


def test_two_runs_of_several_outputs_get_one_time_series_and_a_comparison_of_their_ends(tmp_path):
    large = _run("large", 155.0, [0, 24, 48], [0, 300, 900], [0, 1, 3])
    small = _run("small", 0.031, [0, 24, 48], [0, 0, 0], [0, 0, 0])
    result = AuditResult(large + small)
    assert not result.same_run
    assert group_runs(result.snapshots) == [[0, 1, 2], [3, 4, 5]]
    figs = make_figures(result)
    # stellar maps only where stars formed; the others say so in words
    assert {k for k in figs if k.endswith("_stars")} == {"1_stars", "2_stars"}
    assert "time_series" in figs and "comparison" in figs and "h_min_scan" not in figs
    assert len(figs["time_series"].axes) == 3
    comparison = figs["comparison"]
    texts = [t.get_text() for ax in comparison.axes for t in ax.texts]
    assert "no stars formed" in texts
    # the maps zoom to the stars: 1.2 x the 99 % radius, rounded up, not the audit's 25 kpc
    r = map_radius(result.snapshots)
    assert 100 <= r <= 1000
    assert colour_scales(result.snapshots).map_norm.vmax / colour_scales(result.snapshots).map_norm.vmin == \
        pytest.approx(1e3)
    pngs = render_pngs(result)
    import io

    from matplotlib.image import imread

    img = imread(io.BytesIO(pngs["time_series"]))
    assert img.shape[1] == round(figs["time_series"].get_figwidth() * DPI)           # drawn at 150 dpi
    # the right edge of the time series is white space, not cut-off tick labels
    assert np.all(img[:, -3:, :3] > 0.95)


def test_a_scan_of_h_min_is_recognised_and_its_numbers_are_the_audits():
    snaps = []
    for k, (h, clumps, n_stars) in enumerate(((310.0, 5, 1000), (155.0, 4, 1000), (77.5, 0, 1000), (0.031, 0, 0))):
        s = fake_snapshot_audit(name=f"cloud_hmin{k}.hdf5", time_Myr=72.0, h_min_pc=h, n_clumps=clumps,
                                n_stars=n_stars, zone_mass=1e8 if clumps else 0.0, seed=k,
                                nH_hmin_cm3=5.6 * (h / 100) ** -3)
        snaps.append(s)
    result = AuditResult(snaps)
    scan = h_min_scan(result.snapshots, group_runs(result.snapshots))
    assert scan is not None
    np.testing.assert_allclose(scan["h_min_pc"], [310.0, 155.0, 77.5, 0.031])
    assert scan["clump_counts"].tolist() == [5, 4, 0, 0]
    # fraction in clumps = clump mass / stellar mass formed; no stars: undefined (NaN)
    assert scan["clump_fraction"][0] == pytest.approx(sum([2e8, 5e7, 1e7, 8e6, 6e6]) / 1e8)
    assert math.isnan(scan["clump_fraction"][3])
    assert scan["nH_hmin_coefficient"] == pytest.approx(5.6e6)          # eq. 8: n_H,hmin h_min^3
    assert scan["h_min_recommended_pc"] == 4.2                          # the smallest h_min's eq. 11 value
    figs = make_figures(result)
    assert "h_min_scan" in figs
    top = [c for a in figs["h_min_scan"].axes for c in a.child_axes if c.get_xlabel().startswith("n$_{H,hmin}")]
    assert len(top) == 1
    # two runs are a comparison, not a scan
    assert h_min_scan(snaps[:2], group_runs(snaps[:2])) is None
