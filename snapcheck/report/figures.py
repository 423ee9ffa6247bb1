"""The report's figures, drawn with matplotlib from what :mod:`snapcheck.pipeline` computed.

:func:`make_figures` lays the panels of :mod:`snapcheck.report.panels` out as the figures of an
:class:`~snapcheck.pipeline.AuditResult`, with one colour scale per kind of panel shared by every
snapshot of the report (as the paper's Figs. 8-10: "both colour maps are logarithmic and span the
same range across all simulations"), and :mod:`snapcheck.report.layout` sizes them in inches.

What a reader of a paper expects of them, and what the tests check:

* every text is at least :data:`snapcheck.report.layout.MIN_FONT_PT` points at the size the report shows the figure
  (the HTML page displays a figure at its size in inches, 96 CSS pixels per inch);
* legends sit outside the data (below the axes), so they hide no gas;
* the axis ranges contain all the gas of the fixed histogram grid, and gas beyond the grid's
  edges is marked on that edge with its mass;
* a panel is drawn only for a quantity that exists (no stellar-mass axis without stars);
* a map circles only the clumps whose stars it draws, and lists the others;
* the map of the zone gas sits beside the stellar map, in its frame and at its scale.

Figures are built on :class:`matplotlib.figure.Figure` with the Agg canvas (no pyplot, no
global state, no display needed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LogNorm, Normalize
from matplotlib.figure import Figure

from ..stages.series import group_series
from ..units import format_number
from .criteria_plane import draw_criteria_plane
from .haloes import draws_map, halo_figures, title_when
from .layout import DPI, TITLE_PT, Layout
from .panels import (
    MAP_BINS,
    MAP_DYNAMIC_RANGE,
    MSUN,
    PHASE_LOG_NH_EDGES,
    PHASE_LOG_T_EDGES,
    crop_phase_histogram,
    map_hist,
    no_stars_panel,
    plot_cumulative,
    plot_h_min_scan,
    plot_map,
    plot_phase_histogram,
    plot_run_series,
    plot_star_map,
    run_series_panels,
)

__all__ = ["ColourScales", "colour_scales", "make_figures", "group_runs", "run_series", "h_min_scan",
           "comparison_snapshots", "map_radius", "map_image", "has_stars", "has_zone_gas", "COMPARISON_COLUMNS",
           "MAP_PANEL_IN"]


@dataclass(frozen=True)
class ColourScales:
    """Axis ranges and colour normalisations shared by every snapshot of one report.

    Attributes
    ----------
    log_nH_range : tuple of float
        log10 n_H [cm^-3] limits of the phase diagrams and cumulative plots: every occupied bin
        of every snapshot's histograms, and n_H,hmin when it is near the gas.
    log_T_range : tuple of float
        log10 T [K] limits of the phase diagrams.
    phase_norm : matplotlib.colors.Normalize
        Colour scale of log10 (gas mass per pixel [Msun]).
    map_norm : matplotlib.colors.LogNorm or None
        Colour scale of the stellar surface density [Msun pc^-2]; None when no snapshot has stars.
    map_radius_pc : float or None
        Half the side of the drawn maps [pc]: the extent of the stars and of the zone gas of
        every snapshot (at most the audit's map radius), so a small run is not a dot in a 50 kpc square.
    zone_norm : matplotlib.colors.LogNorm or None
        Colour scale of the zone-gas surface density [Msun pc^-2]; None when no snapshot has zone gas.
    """

    log_nH_range: tuple
    log_T_range: tuple
    phase_norm: Normalize
    map_norm: LogNorm | None
    map_radius_pc: float | None = None
    zone_norm: LogNorm | None = None


def _histogram_of(s, kind):
    """(mass per bin [Msun], log n_H edges, log T edges, mass beyond the 4 grid edges [Msun]) of a SnapshotAudit."""
    h = s.gas.phase[kind]
    beyond = getattr(h, "mass_beyond_Msun", None)
    return (np.asarray(h.mass_Msun, float), np.asarray(h.log_nH_edges, float), np.asarray(h.log_T_edges, float),
            np.zeros(4) if beyond is None else np.asarray(beyond, float))


def _occupied_range(s, kind):
    """(log n_H lo, hi, log T lo, hi) of the occupied bins of a snapshot's histogram, or None."""
    H, xe, ye, _ = _histogram_of(s, kind)
    rows, cols = np.flatnonzero(H.sum(axis=1) > 0), np.flatnonzero(H.sum(axis=0) > 0)
    if rows.size == 0:
        return None
    return xe[rows[0]], xe[rows[-1] + 1], ye[cols[0]], ye[cols[-1] + 1]


def _nice_up(x: float) -> float:
    """The smallest of 1, 1.5, 2, 3, 5, 7 x 10^k that is >= x."""
    if not (x > 0 and math.isfinite(x)):
        return x
    k = math.floor(math.log10(x))
    for m in (1.0, 1.5, 2.0, 3.0, 5.0, 7.0, 10.0):
        if m * 10**k >= x * (1 - 1e-12):
            return m * 10**k
    return 10.0 ** (k + 1)


def _map_r99(sm) -> float | None:
    """The projected radius [pc] holding 99 % of a map's mass: the audit's, else from the stars' positions."""
    if not sm:
        return None
    if "r99_pc" in sm:
        return float(sm["r99_pc"])
    x = np.asarray(sm.get("x_pc", []), float)
    if not x.size:
        return None
    r = np.hypot(x, np.asarray(sm["y_pc"], float))
    m = np.asarray(sm["masses_Msun"], float)
    o = np.argsort(r)
    c = np.cumsum(m[o])
    return float(r[o][np.searchsorted(c, 0.99 * c[-1])])


def map_radius(snapshots) -> float | None:
    """Half-side [pc] of the maps.

    1.2 x the largest radius holding 99 % of a snapshot's mapped stellar or zone-gas mass,
    rounded up to a nice number, at most the largest radius the audit mapped (maps with mass only).
    """
    radii, limit = [], []
    for s in snapshots:
        for sm in (s.figure_data.star_map, s.figure_data.zone_map):
            if not (sm and has_map_mass(sm)):  # an empty map (no stars) neither sets nor limits the radius
                continue
            if "radius_pc" in sm:
                limit.append(float(sm["radius_pc"]))
            r = _map_r99(sm)
            if r is not None:
                radii.append(r)
    if not radii:
        return None
    r = _nice_up(max(1.2 * max(radii), 100.0))
    return min(r, max(limit)) if limit else r


def has_map_mass(sm) -> bool:
    """Whether a map dict holds any mass."""
    sm = sm or {}
    return len(sm.get("x_pc", [])) > 0 or float(sm.get("mass_Msun", 0.0)) > 0


def has_stars(s) -> bool:
    """Whether the snapshot's stellar map has stars."""
    return has_map_mass(s.figure_data.star_map)


def has_zone_gas(s) -> bool:
    """Whether the snapshot's zone-gas map has gas (in-memory audits with gas in the runaway zone)."""
    return has_map_mass(s.figure_data.zone_map)


def map_image(sm, radius_pc):
    """Surface density [Msun pc^-2] of a map on MAP_BINS pixels within ``radius_pc``.

    The audit's additive image at that radius (``sm["images"]``, mass per pixel), else the stars binned.
    """
    for R, H in (sm.get("images") or {}).items():
        if abs(R - radius_pc) <= 1e-9 * radius_pc and np.shape(H) == (MAP_BINS, MAP_BINS):
            return np.asarray(H) / (2 * radius_pc / MAP_BINS) ** 2
    return map_hist(sm["x_pc"], sm["y_pc"], sm["masses_Msun"], radius_pc)[0]


def _log_norm(images) -> LogNorm | None:
    peaks = [float(H.max()) for H in images if H is not None and (H > 0).any()]
    return LogNorm(vmin=max(peaks) / MAP_DYNAMIC_RANGE, vmax=max(peaks)) if peaks else None


def colour_scales(snapshots) -> ColourScales:
    """Choose axis ranges and colour scales that fit every snapshot of a report.

    The phase-diagram ranges contain every occupied bin of every snapshot's stored and
    recomputed histograms (0.5 dex of margin in n_H, 1 dex in T, at least 4 dex of T), within
    the fixed grid; gas beyond the grid is marked on its edge (:func:`plot_phase_histogram`).

    Parameters
    ----------
    snapshots : sequence of SnapshotAudit

    Returns
    -------
    ColourScales
    """
    spans = [r for s in snapshots for kind in ("stored", "recomputed") for r in [_occupied_range(s, kind)] if r]
    x_lo, x_hi = PHASE_LOG_NH_EDGES[0], PHASE_LOG_NH_EDGES[-1]
    t_lo, t_hi = PHASE_LOG_T_EDGES[0], PHASE_LOG_T_EDGES[-1]
    x0 = math.floor(min((r[0] for r in spans), default=-3.0) - 0.5)
    x1 = math.ceil(max((r[1] for r in spans), default=3.0) + 0.5)
    # the n_H,hmin marker and the zone edge should be on the plot when they are near the gas
    for s in snapshots:
        n = s.nH_hmin_cm3
        if n and math.isfinite(n) and x0 < math.log10(n) < x1 + 3:
            x1 = max(x1, math.ceil(math.log10(n) + 1.5))  # and 1.5 dex of the zone beyond it
    y0 = math.floor(min((r[2] for r in spans), default=1.0) - 1.0)
    y1 = math.ceil(max((r[3] for r in spans), default=4.0) + 1.0)
    while y1 - y0 < 4:  # an isothermal run still gets a readable temperature axis
        y0, y1 = y0 - 1, y1 + 1
    x0, x1 = max(x0, x_lo), min(x1, x_hi)
    y0, y1 = max(y0, t_lo), min(y1, t_hi)
    pmax, pmin = [], []
    for s in snapshots:
        for kind in ("stored", "recomputed"):
            H, _, _ = crop_phase_histogram(*_histogram_of(s, kind)[:3], (x0, x1), (y0, y1))
            if (H > 0).any():
                pmax.append(H.max())
                pmin.append(H[H > 0].min())
    phase_norm = Normalize(vmin=math.log10(min(pmin)) if pmin else 0.0, vmax=math.log10(max(pmax)) if pmax else 1.0)
    radius = map_radius(snapshots)
    star_images = [map_image(s.figure_data.star_map, radius) for s in snapshots if radius and has_stars(s)]
    zone_images = [map_image(s.figure_data.zone_map, radius) for s in snapshots if radius and has_zone_gas(s)]
    return ColourScales((x0, x1), (y0, y1), phase_norm, _log_norm(star_images), radius, _log_norm(zone_images))


def group_runs(snapshots) -> list:
    """Group snapshots into runs (:func:`snapcheck.stages.series.group_series`: one simulation's outputs).

    Returns
    -------
    list of list of int
        Indices into ``snapshots``, each run's in time order, runs in order of first appearance.
    """
    return [list(series.indices) for series in group_series(snapshots)]


def _clump_mass(s) -> float:
    """Stellar mass in the snapshot's clumps [Msun]."""
    c = s.clumps.table
    return float(c["mass_Msun"].sum()) if c is not None and len(c) and "mass_Msun" in c else 0.0


def _formed_mass(s) -> float:
    """Mass of the stars formed in the run [Msun], as mapped (within the audit's map radius)."""
    sm = s.figure_data.star_map or {}
    return float(sm["mass_Msun"]) if "mass_Msun" in sm else float(np.sum(sm.get("masses_Msun", np.zeros(0))))


def _res(s) -> dict:
    return s.info.resolution.to_dict()


def _run_label(s) -> str:
    r = _res(s)
    h, ratio = r.get("h_min_pc"), r.get("h_min_ratio")
    if s.info.redshift is not None and isinstance(ratio, (int, float)):
        return f"h$_{{min}}$ ratio {format_number(ratio)}"
    text = f"h$_{{min}}$ = {format_number(h, unit='pc')}" if h is not None else s.name
    return text + (f" (ratio {format_number(ratio)})" if isinstance(ratio, (int, float)) else "")


def run_series(snapshots, runs) -> list:
    """The time series of every run with at least two outputs (for :func:`plot_run_series`)."""
    out = []
    for run in runs:
        if len(run) < 2:
            continue
        ss = [snapshots[j] for j in run]
        out.append({
            "label": _run_label(ss[0]),
            "times_Myr": [s.info.time_Myr for s in ss],
            "redshifts": [s.info.redshift for s in ss],
            "zone_stored_Msun": [s.gas.zone_mass_Msun("stored") for s in ss],
            "zone_recomputed_Msun": [s.gas.zone_mass_Msun("recomputed") for s in ss],
            "clump_counts": [s.clumps.counts.get("count", 0) for s in ss],
            "clump_mass_Msun": [_clump_mass(s) for s in ss],
            "formed_mass_Msun": [_formed_mass(s) for s in ss],
            "has_stars": [bool(s.clumps.n_stars) for s in ss],
        })
    return out


def h_min_scan(snapshots, runs) -> dict | None:
    """The numbers of the h_min scan figure, or None when the runs are not a scan.

    A scan is at least three runs of one code, particle mass and softening that differ in
    h_min; each run contributes its last output.
    """
    last = [snapshots[r[-1]] for r in runs]
    if len(last) < 3:
        return None
    f = _res(last[0])
    for s in last[1:]:
        r = _res(s)
        if s.info.code != last[0].info.code or not all(_close(r.get(k), f.get(k))
                                                       for k in ("particle_mass_Msun", "softening_pc")):
            return None
    h = [_res(s).get("h_min_pc") for s in last]
    if any(x is None or not x > 0 for x in h) or len({round(math.log10(x), 6) for x in h}) < 3:
        return None
    formed = np.array([_formed_mass(s) for s in last])
    clump = np.array([_clump_mass(s) for s in last])
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(formed > 0, clump / formed, np.nan)
    smallest = last[int(np.argmin(h))]
    coeffs = [s.nH_hmin_cm3 * hh ** 3 for s, hh in zip(last, h, strict=True)
              if s.nH_hmin_cm3 and math.isfinite(s.nH_hmin_cm3)]
    return {
        "names": [s.name for s in last],
        "h_min_pc": np.array(h, float),
        "h_min_ratio": [_res(s).get("h_min_ratio") for s in last],
        "time_Myr": [s.info.time_Myr for s in last],
        "zone_recomputed_Msun": np.array([s.gas.zone_mass_Msun("recomputed") for s in last]),
        "zone_stored_Msun": np.array([s.gas.zone_mass_Msun("stored") for s in last]),
        "clump_counts": np.array([s.clumps.counts.get("count", 0) for s in last]),
        "clump_mass_Msun": clump,
        "formed_mass_Msun": formed,
        "clump_fraction": frac,
        "nH_hmin_cm3": np.array([s.nH_hmin_cm3 for s in last], float),
        "nH_hmin_coefficient": float(np.median(coeffs)) if coeffs else None,
        "h_min_recommended_pc": smallest.recommendations.at_highest_recomputed.h_min_max_pc,
    }


def _close(a, b) -> bool:
    return a is not None and b is not None and math.isclose(float(a), float(b), rel_tol=1e-6, abs_tol=1e-12)


def make_figures(result) -> dict:
    """Draw every figure of a report.

    Parameters
    ----------
    result : AuditResult

    Returns
    -------
    dict
        ``{key: Figure}`` with keys ``"<i>_phase_stored"``, ``"<i>_phase_recomputed"``,
        ``"<i>_cumulative"``, ``"<i>_stars"`` (only when the snapshot has stars in its map),
        ``"<i>_zone_gas"`` (only when it has gas in the runaway zone and the audit kept the
        particles), ``"<i>_criteria_plane"`` for snapshot index i, plus ``"comparison"`` for
        several snapshots (the last output of each run side by side), ``"time_series"`` when a
        run has several outputs and something changes over them (:func:`group_runs`,
        :func:`run_series_panels`) and ``"h_min_scan"`` when the runs differ only in h_min (at
        least three values, :func:`h_min_scan`).
    """
    snaps = result.snapshots
    scales = colour_scales(snaps)
    figs = {}
    for i, s in enumerate(snaps):
        figs.update(_snapshot_figures(i, s, scales))
    figs.update(_run_figures(snaps, scales))
    figs.update(halo_figures(result))  # haloes (zone fraction against halo mass) and runs against redshift
    for fig in figs.values():  # the Agg canvas (no display): drawn and measured the same everywhere
        if not isinstance(fig.canvas, FigureCanvasAgg):
            FigureCanvasAgg(fig)
    return figs


def _handles(ax) -> list:
    return ax.get_legend_handles_labels()[0]


def _phase_figure(s, kind, scales) -> Figure:
    lay = Layout(6.4, 3.3, colour_bar=True, top_in=0.62)
    ax = lay.axes[0]
    H, xe, ye, beyond = _histogram_of(s, kind)
    im = plot_phase_histogram(ax, H, xe, ye, log_nH_range=scales.log_nH_range, log_T_range=scales.log_T_range,
                              norm=scales.phase_norm, zone_nH_min_cm3=s.figure_data.zone_nH_min_cm3,
                              zone_boundary=s.figure_data.zone_boundary,
                              zone_mass_Msun=s.gas.zone_mass_Msun(kind), jeans_lines=s.figure_data.jeans_lines,
                              nH_hmin_cm3=s.nH_hmin_cm3, title=f"{s.name}{title_when(s)}: {kind} densities",
                              density_label="n_H" if kind == "stored" else "n_H,recomputed", beyond_Msun=beyond,
                              total_Msun=s.gas.mass_Msun, legend=False)
    lay.fig.colorbar(im, cax=lay.caxes[0], label="log gas mass per pixel [M$_\\odot$]")
    lay.legend(_handles(ax))
    return lay.fig


def _cumulative_figure(s, scales) -> Figure:
    lay = Layout(6.4, 3.0, top_in=0.45, left_in=0.9)
    ax = lay.axes[0]
    curves = s.gas.cumulative_curves()
    plot_cumulative(ax, {"stored": curves["stored"], "recomputed": curves["recomputed"]}, nH_hmin_cm3=s.nH_hmin_cm3,
                    log_nH_range=scales.log_nH_range, title=f"{s.name}{title_when(s)}: cumulative mass fraction", legend=False)
    lay.legend(_handles(ax))
    return lay.fig


def _which_stars(sm) -> str:
    return "all stars (no birth times in the file)" if sm.get("which") == "all" else "stars formed in the run"


def _short_projection(sm) -> str:
    text = str(sm.get("projection", ""))
    if sm.get("whole_box") or text.startswith("the whole"):
        return "the whole periodic box, along z"
    if text.startswith("face-on"):
        return "face-on"
    if "no net rotation" in text:
        return "x-y plane (the stars do not rotate)"
    return "x-y plane" if text.startswith("x-y") else ""


MAP_PANEL_IN = 3.6
"""Side of a map panel [inch]."""


def _star_figure(s, scales) -> Figure:
    sm = s.figure_data.star_map
    lay = Layout(MAP_PANEL_IN + 2.0, MAP_PANEL_IN, colour_bar=True, top_in=0.62, left_in=0.75)
    ax = lay.axes[0]
    marks = {k: sm[k] for k in ("group_x_pc", "group_y_pc", "group_min_members") if k in sm}
    marks["min_members"] = s.clumps.min_members
    im = plot_star_map(ax, sm["x_pc"], sm["y_pc"], sm["masses_Msun"], radius_pc=scales.map_radius_pc,
                       norm=scales.map_norm, clump_x_pc=sm["clump_x_pc"], clump_y_pc=sm["clump_y_pc"],
                       clump_massive=sm["clump_massive"], clump_inside=sm.get("clump_inside"),
                       clump_distance_pc=sm.get("clump_distance_pc"), title=f"{s.name}{title_when(s)}\n{_which_stars(sm)}",
                       projection=_short_projection(sm), image=map_image(sm, scales.map_radius_pc), legend=False,
                       marks=marks)
    lay.fig.colorbar(im, cax=lay.caxes[0], label="stellar surface density [M$_\\odot$ pc$^{-2}$]", extend="min")
    lay.legend(_handles(ax), ncol=1)
    return lay.fig


def _zone_figure(s, scales) -> Figure:
    zm = s.figure_data.zone_map
    lay = Layout(MAP_PANEL_IN + 2.0, MAP_PANEL_IN, colour_bar=True, top_in=0.62, left_in=0.75)
    ax = lay.axes[0]
    inside, total = float(zm.get("mass_Msun", 0.0)), float(zm.get("mass_total_Msun", 0.0))
    share = ("" if total <= 0 or inside >= total * (1 - 1e-9)
             else f" ({format_number(100 * inside / total, 2)} % of it in the map)")
    title = f"{s.name}\ngas in the runaway zone (recomputed densities)\n{_short_projection(zm) or 'x-y plane'}"
    im = plot_map(ax, map_image(zm, scales.map_radius_pc), radius_pc=scales.map_radius_pc, norm=scales.zone_norm,
                  cmap="inferno", title=title)
    ax.plot([], [], ls="none", label=f"M$_{{zone}}$ = {format_number(total, 3)} {MSUN}{share}")
    lay.fig.colorbar(im, cax=lay.caxes[0], label="zone gas surface density [M$_\\odot$ pc$^{-2}$]", extend="min")
    lay.legend(_handles(ax), ncol=1)
    return lay.fig


def _criteria_figure(s) -> Figure:
    r = _res(s)
    title = (f"{s.name}\nm$_B$ = {format_number(r.get('particle_mass_Msun'))} M$_\\odot$, "
             f"$\\epsilon$ = {format_number(r.get('softening_pc'), unit='pc')}, "
             f"h$_{{min}}$ = {format_number(r.get('h_min_pc'), unit='pc')}")
    lay = Layout(6.4, 4.2, top_in=0.62)
    ax = lay.axes[0]
    method = s.condition_ii if s.condition_ii in ("fit", "root", "exact") else "fit"
    draw_criteria_plane(ax, s.info.resolution, condition_ii=s.condition_ii, method=method, title=title, legend=False)
    lay.legend(_handles(ax))
    return lay.fig


def _snapshot_figures(i: int, s, scales) -> dict:
    """Phase diagrams, cumulative mass fraction, maps and criteria plane of snapshot ``i``."""
    figs = {f"{i}_phase_{kind}": _phase_figure(s, kind, scales) for kind in ("stored", "recomputed")}
    figs[f"{i}_cumulative"] = _cumulative_figure(s, scales)
    if has_stars(s) and scales.map_norm is not None and draws_map(s):
        figs[f"{i}_stars"] = _star_figure(s, scales)
    if has_zone_gas(s) and scales.zone_norm is not None:
        figs[f"{i}_zone_gas"] = _zone_figure(s, scales)
    figs[f"{i}_criteria_plane"] = _criteria_figure(s)
    return figs


def _redshift_axis(ax, series) -> None:
    """A top axis with the outputs' redshifts when every output of every run has one."""
    pairs = sorted({(float(t), float(z)) for r in series for t, z in zip(r["times_Myr"], r.get("redshifts", ()),
                                                                          strict=False) if z is not None})
    if not pairs or any(z is None for r in series for z in r.get("redshifts", [None])):
        return
    top = ax.twiny()
    top.set_xlim(ax.get_xlim())
    top.set_xticks([t for t, _ in pairs])
    top.set_xticklabels([format_number(z, 3) for _, z in pairs])
    top.set_xlabel("redshift")


def _time_series_figure(series, panels) -> Figure:
    lay = Layout(6.6, 2.2, len(panels), top_in=0.95 if all(all(z is not None for z in r.get("redshifts", [None]))
                                                            for r in series) else 0.45, gap_in=0.12, left_in=0.95)
    for ax in lay.axes[:-1]:
        ax.tick_params(labelbottom=False)
    handles = plot_run_series(lay.axes, series, panels)
    what = {"zone": "runaway-zone gas mass", "clumps": "stellar clumps", "stellar_mass": "stellar mass"}
    title = ", ".join(what[p] for p in panels) + " over " + ("the run" if len(series) == 1 else f"{len(series)} runs")
    _redshift_axis(lay.axes[0], series)
    lay.fig.suptitle(title, fontsize=TITLE_PT, y=1 - 0.08 / lay.height)
    lay.legend(handles)
    return lay.fig


def _scan_figure(scan) -> Figure:
    lay = Layout(6.6, 2.6, 2, top_in=1.0, gap_in=0.12, left_in=0.95)
    lay.axes[0].tick_params(labelbottom=False)
    handles = plot_h_min_scan(lay.axes[0], lay.axes[1], scan)
    lay.fig.suptitle("h$_{min}$ scan: the same run at " + f"{len(scan['names'])} values of h$_{{min}}$",
                     fontsize=TITLE_PT, y=1 - 0.08 / lay.height)
    lay.legend(handles)
    return lay.fig


def _run_figures(snaps, scales) -> dict:
    """The figures over several snapshots: comparison, time series of each run, h_min scan."""
    figs = {}
    runs = group_runs(snaps)
    if len(snaps) > 1:
        figs["comparison"] = _comparison_figure(snaps, scales, runs)
    series = run_series(snaps, runs)
    panels = run_series_panels(series) if series else ()
    if panels:
        figs["time_series"] = _time_series_figure(series, panels)
    scan = h_min_scan(snaps, runs)
    if scan is not None:
        figs["h_min_scan"] = _scan_figure(scan)
    return figs


def comparison_snapshots(snapshots, runs=None) -> list:
    """Indices of the snapshots the comparison figure shows.

    The last output of each run when there are several runs, else every snapshot (at most 6).
    """
    runs = group_runs(snapshots) if runs is None else runs
    picks = [r[-1] for r in runs] if len(runs) > 1 else list(range(len(snapshots)))
    return picks[:6]


COMPARISON_COLUMNS = 3
"""Panels side by side in the comparison figure (more snapshots take more rows)."""


def _comparison_figure(snaps, scales, runs=None) -> Figure:
    """Side by side: recomputed phase diagram and stellar map of each run (the paper's Figs. 9/10)."""
    picks = [snaps[j] for j in comparison_snapshots(snaps, runs)]
    n = len(picks)
    cols = min(n, COMPARISON_COLUMNS)
    blocks = math.ceil(n / cols)
    with_stars = any(has_stars(s) for s in picks) and scales.map_norm is not None
    per_block = 2 if with_stars else 1
    rows = blocks * per_block
    width, height = 3.7 * cols + 1.5, 3.9 * rows + 0.4
    fig = Figure(figsize=(width, height), dpi=DPI)
    axes = fig.subplots(rows, cols, squeeze=False)
    fig.subplots_adjust(left=0.75 / width, right=1 - 1.3 / width, bottom=0.6 / height, top=1 - 0.75 / height,
                        wspace=0.42, hspace=0.62)
    im_p = im_m = None
    for j, s in enumerate(picks):
        b, c = divmod(j, cols)
        when = [f"t = {format_number(s.info.time_Myr, unit='Myr')}"] if s.info.time_Myr is not None else []
        when += [f"z = {format_number(s.info.redshift, 3)}"] if s.info.redshift is not None else []
        H, xe, ye, beyond = _histogram_of(s, "recomputed")
        im_p = plot_phase_histogram(axes[b * per_block, c], H, xe, ye, log_nH_range=scales.log_nH_range,
                                    log_T_range=scales.log_T_range, norm=scales.phase_norm,
                                    zone_nH_min_cm3=s.figure_data.zone_nH_min_cm3,
                                    zone_boundary=s.figure_data.zone_boundary,
                                    zone_mass_Msun=s.gas.zone_mass_Msun("recomputed"), jeans_lines=None,
                                    nH_hmin_cm3=s.nH_hmin_cm3, title=_run_label(s) + "\n" + ", ".join(when),
                                    density_label="n_H,recomputed", legend=False)
        if not with_stars:
            continue
        sm = s.figure_data.star_map
        ax = axes[b * per_block + 1, c]
        title = f"{s.clumps.counts.get('count', 0)} clumps, {format_number(_clump_mass(s), 2)} M$_\\odot$"
        if has_stars(s):
            im_m = plot_star_map(ax, sm["x_pc"], sm["y_pc"], sm["masses_Msun"], radius_pc=scales.map_radius_pc,
                                 norm=scales.map_norm, clump_x_pc=sm["clump_x_pc"], clump_y_pc=sm["clump_y_pc"],
                                 clump_massive=sm["clump_massive"], clump_inside=sm.get("clump_inside"),
                                 clump_distance_pc=sm.get("clump_distance_pc"), title=title,
                                 image=map_image(sm, scales.map_radius_pc), legend=False)
        else:
            no_stars_panel(ax, title="no clumps", text="no stars formed")
    for j in range(n, blocks * cols):  # the empty places of the last block
        b, c = divmod(j, cols)
        for r in range(per_block):
            axes[b * per_block + r, c].set_visible(False)
    phase_axes = [axes[b * per_block, c] for b in range(blocks) for c in range(cols)]
    fig.colorbar(im_p, ax=phase_axes, label="log gas mass per pixel [M$_\\odot$]", fraction=0.03, pad=0.04)
    if with_stars and im_m is not None:
        star_axes = [axes[b * per_block + 1, c] for b in range(blocks) for c in range(cols)]
        fig.colorbar(im_m, ax=star_axes, label="stars [M$_\\odot$ pc$^{-2}$]", extend="min", fraction=0.03,
                     pad=0.04)
    return fig
