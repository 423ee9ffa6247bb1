"""The report's figures as a reader of a paper needs them (issue 26).

Every test checks the data a figure is drawn from and the drawn figure: fonts of at least 9 pt at
the size the page shows them, legends outside the data, axis ranges that hold the gas (and gas
beyond the grid marked with its mass), maps that circle only the clumps whose stars they draw,
panels only for quantities that exist, and images that are not empty where there is data.
"""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from matplotlib.image import imread
from matplotlib.text import Text
from snapcheck_testing.fakes import fake_result, fake_snapshot_audit

from snapcheck.pipeline import AuditResult
from snapcheck.report import render_pngs, report_files
from snapcheck.report.figures import colour_scales, make_figures, map_image, run_series
from snapcheck.report.layout import MIN_FONT_PT, Layout
from snapcheck.report.panels import plot_star_map, run_series_panels
from snapcheck.stages.figure_data import (
    FACE_ON_MIN_SPIN,
    clump_entries,
    face_on,
    face_on_sums,
    in_map,
    map_frame,
    small_groups,
    spin_parameter,
)
from snapcheck.stages.partials import PhaseHistogram


def _texts(fig):
    """Every visible text of a figure (titles, labels, tick labels, legends, annotations)."""
    fig.canvas.draw()
    return [t for t in fig.findobj(Text) if t.get_visible() and t.get_text().strip()]


def _boxes_overlap(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


@pytest.fixture(scope="module")
def two_run_figures():
    """Three outputs of a run with zone gas and stars, and a gas-only run: every kind of figure."""
    snaps = [fake_snapshot_audit(name=f"run_{i:04d}.hdf5", time_Myr=100.0 * (i + 1), seed=i, h_min_pc=77.5)
             for i in range(3)]
    result = AuditResult(snaps)
    return result, make_figures(result)


@pytest.mark.slow
def test_every_text_of_every_figure_is_at_least_9_pt_and_inside_the_figure(two_run_figures):
    result, figs = two_run_figures
    assert {"0_phase_stored", "0_stars", "0_zone_gas", "0_criteria_plane", "comparison", "time_series"} <= set(figs)
    for key, fig in figs.items():
        texts = _texts(fig)
        small = [(t.get_text(), t.get_fontsize()) for t in texts if t.get_fontsize() < MIN_FONT_PT - 1e-9]
        assert not small, (key, small[:5])
        # nothing drawn is cut at the figure's edge: what matplotlib draws fits in the figure
        tight = fig.get_tightbbox(fig.canvas.get_renderer())
        w, h = fig.get_size_inches()
        assert tight.x0 >= -0.02 and tight.y0 >= -0.02 and tight.x1 <= w + 0.02 and tight.y1 <= h + 0.02, \
            (key, tight, (w, h))


@pytest.mark.slow
def test_legends_sit_outside_the_data(two_run_figures):
    _, figs = two_run_figures
    renderer = None
    checked = 0
    for key, fig in figs.items():
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        legends = [a for a in fig.legends] + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
        for leg in legends:
            lb = leg.get_window_extent(renderer)
            for ax in fig.axes:
                if ax.get_visible() and ax.get_label() != "<colorbar>":
                    assert not _boxes_overlap(lb, ax.get_window_extent(renderer)), key
            checked += 1
    assert checked >= 6


def test_phase_ranges_hold_every_occupied_bin_and_the_gas_beyond_the_grid_is_marked():
    s = fake_snapshot_audit(n_gas=4000, seed=3)
    # gas below 1 K and above 1e14 cm^-3: beyond the fixed grid of the histogram
    T = np.concatenate([np.full(100, 0.3), 10 ** np.random.default_rng(0).uniform(1, 4, 900)])
    nH = np.concatenate([np.full(100, 1.0), np.full(50, 1e15), 10 ** np.random.default_rng(1).uniform(-2, 3, 850)])
    h = PhaseHistogram.from_particles(nH, T, np.full(1000, 2.0))
    np.testing.assert_allclose(h.mass_beyond_Msun, [0.0, 100.0, 200.0, 0.0])  # n_H above, T below
    assert h.mass_outside_Msun == pytest.approx(300.0)
    both = h + PhaseHistogram.from_particles(nH[:10], T[:10], np.ones(10))
    assert both.mass_beyond_Msun[2] == pytest.approx(210.0)  # additive, as every partial
    gas = s.gas.__class__(**{**s.gas.__dict__, "phase": {"stored": h, "recomputed": h}})
    s = s.__class__(**{**s.__dict__, "gas": gas})
    scales = colour_scales([s])
    rows, cols = np.nonzero(h.mass_Msun)
    assert scales.log_nH_range[0] <= h.log_nH_edges[rows.min()] and h.log_nH_edges[rows.max() + 1] <= \
        scales.log_nH_range[1]
    assert scales.log_T_range[0] <= h.log_T_edges[cols.min()] and h.log_T_edges[cols.max() + 1] <= scales.log_T_range[1]
    fig = make_figures(AuditResult([s]))["0_phase_stored"]
    labels = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
    below = [lab for lab in labels if lab.startswith("T below 1 K")]
    above = [lab for lab in labels if lab.startswith("n$_H$ above 1.00e14 cm")]
    assert len(below) == 1 and "200 M" in below[0] and "off the grid" in below[0]
    assert len(above) == 1 and "100 M" in above[0]
    markers = [line for ax in fig.axes for line in ax.get_lines() if line.get_marker() in ("v", ">")]
    assert len(markers) == 2 and all(not m.get_clip_on() for m in markers)


def test_a_map_circles_only_the_clumps_whose_stars_it_draws():
    import pandas as pd

    clumps = pd.DataFrame({"id": [0, 1, 2], "x_pc": [100.0, 2210.0, 0.0], "y_pc": [0.0, 0.0, 2270.0],
                           "z_pc": [0.0, 0.0, 0.0], "massive": [False, False, True], "mass_Msun": [1e7, 2e7, 2e8]})
    e = clump_entries(clumps, np.zeros(3), np.eye(3), None, 2000.0)
    assert e["clump_inside"].tolist() == [True, False, False]
    np.testing.assert_allclose(e["clump_distance_pc"], [100.0, 2210.0, 2270.0])
    lay = Layout(5.6, 3.6, colour_bar=True)
    image = np.zeros((160, 160))
    image[80, 80] = 1.0
    plot_star_map(lay.axes[0], [], [], [], radius_pc=2000.0, norm=None, clump_x_pc=e["clump_x_pc"],
                  clump_y_pc=e["clump_y_pc"], clump_massive=e["clump_massive"], clump_inside=e["clump_inside"],
                  clump_distance_pc=e["clump_distance_pc"], image=image, legend=False)
    ax = lay.axes[0]
    drawn = np.concatenate([c.get_offsets() for c in ax.collections])
    np.testing.assert_allclose(drawn, [[0.1, 0.0]])  # kpc: the one clump inside the map
    labels = ax.get_legend_handles_labels()[1]
    assert any(lab.startswith("not drawn: 2 clump(s) beyond the mapped 2 kpc") and "2.21, 2.27 kpc" in lab
               for lab in labels)


def test_stars_without_net_rotation_are_drawn_along_a_fixed_axis():
    rng = np.random.default_rng(4)
    x = rng.normal(0, 1000.0, (400, 3)) * [0.05, 1.0, 1.0]  # a disc in the y-z plane
    m = np.ones(400)
    rot, text = face_on(face_on_sums(x, np.zeros((400, 3)), m), True)  # at rest
    np.testing.assert_array_equal(rot, np.eye(3))
    assert "no net rotation" in text
    rot, text = face_on(face_on_sums(x, rng.normal(0, 50.0, (400, 3)), m), True)  # random motions
    np.testing.assert_array_equal(rot, np.eye(3))
    # a disc spinning about x is turned face-on
    v = np.cross(np.array([1.0, 0.0, 0.0]), x) * 0.05
    rot, text = face_on(face_on_sums(x, v, m), True)
    assert text.startswith("face-on")
    np.testing.assert_allclose(rot @ np.array([1.0, 0.0, 0.0]), [0.0, 0.0, 1.0], atol=1e-2)  # L of a sampled disc
    # in a small periodic box: a rotating disc is still drawn face-on (within half the box), stars
    # without net rotation are the whole box along its z axis
    box = np.full(3, 4000.0)
    rot, text, whole = map_frame(face_on_sums(x, v, m), True, box)
    assert text.startswith("face-on") and not whole
    rot, text, whole = map_frame(face_on_sums(x, np.zeros_like(x), m), True, box)
    assert whole and text == "the whole periodic box along its z axis"
    np.testing.assert_array_equal(rot, np.eye(3))
    corner = np.array([[1900.0, 1900.0, 1900.0]])
    assert in_map(corner, 2000.0, whole=True).all() and not in_map(corner, 2000.0).any()


@settings(max_examples=40, deadline=None)
@given(n=st.integers(100, 3000), seed=st.integers(0, 2**32 - 1), spin=st.floats(0.5, 1.0))
def test_the_spin_parameter_is_in_0_1_and_separates_rotation_from_random_motion(n, seed, spin):
    rng = np.random.default_rng(seed)
    x = rng.normal(0, 1.0, (n, 3)) * [1.0, 1.0, 0.1]
    m = rng.uniform(0.5, 2.0, n)
    random_v = rng.normal(0, 1.0, (n, 3)) + 5.0  # any bulk velocity: the mean frame is removed
    k_random = spin_parameter(face_on_sums(x, random_v, m))
    assert 0.0 <= k_random < FACE_ON_MIN_SPIN
    circular = np.cross([0.0, 0.0, 1.0], x) * spin + (1 - spin) * rng.normal(0, 0.3, (n, 3))
    k_disc = spin_parameter(face_on_sums(x, circular, m))
    assert FACE_ON_MIN_SPIN < k_disc <= 1.0


def test_compact_groups_below_the_clump_threshold_are_found_for_the_map():
    rng = np.random.default_rng(5)
    sizes = {(0.0, 0.0, 0.0): 60, (3000.0, 0.0, 0.0): 30, (0.0, 3000.0, 0.0): 12, (-3000.0, 0.0, 0.0): 5}
    x = np.concatenate([np.asarray(c) + rng.normal(0, 3.0, (k, 3)) for c, k in sizes.items()])
    x = np.concatenate([x, rng.uniform(-8000, 8000, (200, 3))])  # field stars, far apart
    centres = small_groups(x, np.ones(len(x)), None, 25.0, 50)
    assert len(centres) == 2  # 30 and 12 members; 60 is a clump, 5 is below the 10 of GROUP_MIN_MEMBERS
    got = sorted(map(tuple, np.round(centres, -3)))
    assert got == [(0.0, 3000.0, 0.0), (3000.0, 0.0, 0.0)]


def test_time_series_of_a_gas_only_run_has_only_the_zone_panel(tmp_path):
    snaps = [fake_snapshot_audit(name=f"gas_{i:04d}.hdf5", time_Myr=50.0 * i, seed=i, n_stars=0, n_clumps=0,
                                 zone_mass=[0.0, 3e8, 9e8][i]) for i in range(3)]
    result = AuditResult(snaps)
    series = run_series(result.snapshots, [[0, 1, 2]])
    assert run_series_panels(series) == ("zone",)
    fig = make_figures(result)["time_series"]
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert len(axes) == 1 and axes[0].get_ylabel().startswith("M$_{zone}$")
    t0, t1 = axes[0].get_xlim()
    assert t0 < 0.0 and t1 > 100.0  # the first and last outputs are not on the axes' edges
    zero = [line for line in axes[0].get_lines() if line.get_marker() == "v"]
    assert len(zero) == 1 and zero[0].get_xdata().tolist() == [0.0]  # the output without zone gas, marked
    texts = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
    assert any("on the lower edge" in t for t in texts)
    assert not any("stellar" in t for t in texts)


def test_no_time_series_when_nothing_changes_that_it_could_show():
    snaps = [fake_snapshot_audit(name=f"ok_{i:04d}.hdf5", time_Myr=50.0 * (i + 1), seed=i, n_stars=0, n_clumps=0,
                                 zone_mass=0.0) for i in range(2)]
    assert "time_series" not in make_figures(AuditResult(snaps))


@pytest.mark.slow
def test_maps_are_not_empty_where_there_are_stars_or_zone_gas(two_run_figures):
    result, figs = two_run_figures
    scales = colour_scales(result.snapshots)
    s = result.snapshots[0]
    zone_image = map_image(s.figure_data.zone_map, scales.map_radius_pc)
    pixel_area = (2 * scales.map_radius_pc / zone_image.shape[0]) ** 2
    # the zone-gas map holds the zone mass the audit measured (all of it within the map here)
    assert zone_image.sum() * pixel_area == pytest.approx(s.gas.zone_mass_Msun("recomputed"), rel=1e-9)
    pngs = render_pngs(result)
    for key in ("0_stars", "0_zone_gas", "0_phase_recomputed"):
        img = imread(io.BytesIO(pngs[key]))[..., :3]
        ax = figs[key].axes[0]
        x0, y0, x1, y1 = (ax.get_position().extents * np.array([img.shape[1], img.shape[0]] * 2)).astype(int)
        inner = img[img.shape[0] - y1 + 3:img.shape[0] - y0 - 3, x0 + 3:x1 - 3]
        # a map: bright pixels where the mass is; a phase diagram: coloured (not white) pixels
        colours = np.unique(np.round(inner.reshape(-1, 3), 2), axis=0)
        assert len(colours) > 20, key


def test_every_figure_is_written_as_pdf_beside_its_png():
    files = report_files(fake_result(1))
    pngs = {k[:-4] for k in files if k.startswith("figures/") and k.endswith(".png")}
    pdfs = {k[:-4] for k in files if k.startswith("figures/") and k.endswith(".pdf")}
    assert pngs == pdfs and len(pngs) == 6
    assert all(files[f"{k}.pdf"][:5] == b"%PDF-" for k in pdfs)
    assert all(f'href="{k}.pdf"' in files["index.html"] for k in pdfs)


def test_cosmological_outputs_of_one_run_make_one_series():
    import dataclasses

    import unyt

    from snapcheck.criteria import Resolution

    snaps = []
    for i, (z, eps) in enumerate(((9.0, 1500.0), (2.5, 3000.0))):
        s = fake_snapshot_audit(name=f"snap_{i:04d}.hdf5", time_Myr=500.0 + 2000 * i, seed=i, n_stars=0, n_clumps=0,
                                zone_mass=[0.0, 1e11][i])
        res = Resolution.from_h_min_ratio(2.3e8 * unyt.Msun, eps * unyt.pc, 0.1)
        snaps.append(dataclasses.replace(s, info=dataclasses.replace(s.info, redshift=z, resolution=res)))
    result = AuditResult(snaps)
    assert result.same_run and math.isclose(snaps[1].info.resolution.h_min_ratio, 0.1)
    fig = make_figures(result)["time_series"]
    assert any(ax.get_xlabel() == "redshift" for ax in fig.axes)
