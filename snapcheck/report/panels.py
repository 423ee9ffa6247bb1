"""The report's panels: each ``plot_*`` function draws one panel into a given matplotlib Axes.

They take plain float64 arrays in pc, Msun, K and cm^-3 (the unit is in every argument's name),
so they can be reused outside a report: density-temperature diagrams from particles
(:func:`plot_phase_diagram`) or from the audit's fixed-grid histograms
(:func:`plot_phase_histogram`), the cumulative mass fraction, surface-density maps with the
clumps they show (:func:`plot_star_map`, :func:`plot_map`), time series of runs and the h_min scan.
:mod:`snapcheck.report.figures` lays them out as the report's figures.

Every text is at least :data:`snapcheck.report.layout.MIN_FONT_PT` points; legends go under the
axes (``legend=True``) or, with ``legend=False``, the labelled artists are left for a legend the
caller places outside the data.

Examples
--------
>>> import numpy as np
>>> H, xe, ye = phase_histogram(np.array([1.0, 100.0]), np.array([100.0, 1e4]), np.array([1e5, 2e5]))
>>> float(H.sum()), float(xe[0]), float(ye[-1])
(300000.0, -8.0, 10.0)
"""

from __future__ import annotations

import math
import textwrap

import matplotlib
import numpy as np
from matplotlib.colors import LogNorm, Normalize
from matplotlib.lines import Line2D
from scipy.ndimage import gaussian_filter

from ..units import format_number
from .layout import FONT_PT, TITLE_PT

__all__ = ["phase_histogram", "crop_phase_histogram", "plot_phase_histogram", "plot_phase_diagram", "plot_cumulative",
           "plot_map", "plot_star_map", "plot_criteria_plane", "plot_time_series", "plot_run_series",
           "run_series_panels", "plot_h_min_scan", "PHASE_LOG_NH_EDGES", "PHASE_LOG_T_EDGES", "MAP_BINS",
           "MAP_DYNAMIC_RANGE"]


PHASE_LOG_NH_EDGES = np.round(np.linspace(-8.0, 14.0, 441), 10)
"""Fixed log10 n_H [cm^-3] bin edges of the phase diagrams: -8 to 14 in 0.05 dex (the audit's grid)."""


PHASE_LOG_T_EDGES = np.round(np.linspace(0.0, 10.0, 201), 10)
"""Fixed log10 T [K] bin edges of the phase diagrams: 0 to 10 in 0.05 dex."""


MAP_BINS = 160
"""Pixels along each side of the stellar surface density map."""


MAP_DYNAMIC_RANGE = 1e3
"""Maps span this factor in surface density below their brightest pixel."""


ZONE_COLOUR = "tab:red"


JEANS_STYLES = {1: ":", 10: "--", 100: "-"}


RUN_COLOURS = ("tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:brown")


MSUN = "M$_\\odot$"


_BEYOND_TEXT = ("n$_H$ below {v} cm$^{{-3}}$", "n$_H$ above {v} cm$^{{-3}}$", "T below {v} K", "T above {v} K")


def phase_histogram(nH_cm3, T_K, masses_Msun, log_nH_edges=PHASE_LOG_NH_EDGES, log_T_edges=PHASE_LOG_T_EDGES):
    """Mass-weighted 2-D histogram of log n_H [cm^-3] and log T [K] on fixed edges.

    Returns
    -------
    mass_Msun : numpy.ndarray, shape (len(log_nH_edges) - 1, len(log_T_edges) - 1)
        Gas mass [Msun] per bin (gas outside the edges is dropped).
    log_nH_edges, log_T_edges : numpy.ndarray
    """
    nH, T, m = (np.asarray(a, float) for a in (nH_cm3, T_K, masses_Msun))
    ok = (nH > 0) & (T > 0) & np.isfinite(nH) & np.isfinite(T)
    H, xe, ye = np.histogram2d(np.log10(nH[ok]), np.log10(T[ok]), bins=[log_nH_edges, log_T_edges],
                               weights=m[ok])
    return H, xe, ye


def crop_phase_histogram(mass_Msun, log_nH_edges, log_T_edges, log_nH_range, log_T_range, rebin=1):
    """Cut a phase histogram to the axis ranges and sum ``rebin`` x ``rebin`` blocks for display.

    The bins kept are those wholly inside the ranges; a ragged end that does not fill a block is
    dropped. Total mass inside the kept bins is conserved.
    """
    H = np.asarray(mass_Msun, float)
    xe, ye = np.asarray(log_nH_edges, float), np.asarray(log_T_edges, float)
    tol = 1e-9
    ix = np.flatnonzero((xe[:-1] >= log_nH_range[0] - tol) & (xe[1:] <= log_nH_range[1] + tol))
    iy = np.flatnonzero((ye[:-1] >= log_T_range[0] - tol) & (ye[1:] <= log_T_range[1] + tol))
    if ix.size == 0 or iy.size == 0:
        return np.zeros((0, 0)), xe[:1], ye[:1]
    H = H[ix[0]:ix[-1] + 1, iy[0]:iy[-1] + 1]
    xe, ye = xe[ix[0]:ix[-1] + 2], ye[iy[0]:iy[-1] + 2]
    r = max(1, int(rebin))
    if r > 1:
        nx, ny = H.shape[0] // r, H.shape[1] // r
        H = H[:nx * r, :ny * r].reshape(nx, r, ny, r).sum(axis=(1, 3))
        xe, ye = xe[:nx * r + 1:r], ye[:ny * r + 1:r]
    return H, xe, ye


def map_hist(x_pc, y_pc, masses_Msun, radius_pc, bins=MAP_BINS):
    H, xe, ye = np.histogram2d(x_pc, y_pc, bins=bins, range=[[-radius_pc, radius_pc]] * 2, weights=masses_Msun)
    pixel_area = (2 * radius_pc / bins) ** 2
    return H / pixel_area, xe, ye


def fit_title(text: str, width_in: float, fontsize: float) -> str:
    """Wrap ``text`` (long file names too) so it fits ``width_in`` inches at ``fontsize`` points."""
    chars = max(12, int(width_in * 72.0 / (0.58 * fontsize)))
    out = []
    for line in str(text).split("\n"):
        out += textwrap.wrap(line, chars, break_long_words=True, break_on_hyphens=False) or [""]
    return "\n".join(out)


def plot_phase_diagram(ax, nH_cm3, T_K, masses_Msun, **kwargs):
    """Draw a density-temperature diagram of gas particles (the paper's Fig. 8).

    Bins the particles with :func:`phase_histogram` on the fixed 0.05 dex edges and draws the
    result with :func:`plot_phase_histogram` (which takes the same keyword arguments), so a
    diagram from particle arrays and one from a precomputed histogram look the same.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    nH_cm3, T_K, masses_Msun : numpy.ndarray, shape (N,)
        Hydrogen number density [cm^-3], temperature [K] and mass [Msun] of each gas particle.
    **kwargs
        As for :func:`plot_phase_histogram`.
    """
    H, xe, ye = phase_histogram(nH_cm3, T_K, masses_Msun)
    return plot_phase_histogram(ax, H, xe, ye, **kwargs)


def _legend_below(ax, handles=None, ncol=2, offset=0.17):
    """A legend under the axes (below the x label), so that it covers no data."""
    handles = handles if handles is not None else ax.get_legend_handles_labels()[0]
    if not handles:
        return None
    return ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -offset), ncol=ncol,
                     fontsize=FONT_PT, frameon=False, handlelength=1.8, columnspacing=1.2)


def _beyond_markers(ax, beyond_Msun, total_Msun, log_nH_range, log_T_range) -> None:
    """Mark gas beyond the histogram grid on the axis edge it left, labelled with its mass (for the legend)."""
    x0, x1 = log_nH_range
    y0, y1 = log_T_range
    spots = (((x0, 0.5 * (y0 + y1)), "<"), ((x1, 0.5 * (y0 + y1)), ">"), ((0.5 * (x0 + x1), y0), "v"),
             ((0.5 * (x0 + x1), y1), "^"))
    grid = (PHASE_LOG_NH_EDGES[0], PHASE_LOG_NH_EDGES[-1], PHASE_LOG_T_EDGES[0], PHASE_LOG_T_EDGES[-1])
    for k, mass in enumerate(np.asarray(beyond_Msun, float)):
        if not mass > 0:
            continue
        (x, y), marker = spots[k]
        share = f" ({format_number(100 * mass / total_Msun, 2)} %)" if total_Msun > 0 else ""
        where = _BEYOND_TEXT[k].format(v=format_number(10 ** grid[k]))
        ax.plot([x], [y], marker=marker, color="k", ms=9, clip_on=False, ls="none", zorder=5,
                label=f"{where}: {format_number(mass, 3)} {MSUN}{share}, off the grid")


def plot_phase_histogram(ax, mass_Msun, log_nH_edges, log_T_edges, *, log_nH_range, log_T_range, norm,
                         zone_nH_min_cm3=math.inf, zone_boundary=None, zone_mass_Msun=0.0, jeans_lines=None,
                         nH_hmin_cm3=math.inf, title="", density_label="n_H", rebin=1, beyond_Msun=None,
                         total_Msun=0.0, legend=True):
    """Draw a mass-weighted density-temperature histogram (the paper's Fig. 8).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    mass_Msun : numpy.ndarray, shape (n_nH, n_T)
        Gas mass [Msun] per bin (e.g. the audit's PhaseHistogram ``mass_Msun``).
    log_nH_edges, log_T_edges : numpy.ndarray, shapes (n_nH + 1,), (n_T + 1,)
        Bin edges in log10 cm^-3 and log10 K.
    log_nH_range, log_T_range : tuple of float
        Axis limits in log10 cm^-3 and log10 K; the histogram is cropped to them.
    norm : matplotlib.colors.Normalize
        Colour scale of log10 (mass per pixel [Msun]); share it across panels.
    zone_nH_min_cm3 : float
        Condition (i) of the runaway collapse zone, n_H > n_H,hmin (eq. 9).
    zone_boundary : tuple of numpy.ndarray, optional
        ``(nH_cm3, T_K)``: condition (ii), the zone is below this temperature (eq. 10). The
        shading is drawn to the right edge of the plot (extrapolated as a power law beyond the
        last point given).
    zone_mass_Msun : float
        Gas mass in the zone, printed in the title as log M_zone [Msun] (as in Fig. 9).
    jeans_lines : dict, optional
        ``{N: (nH_cm3, T_K)}``: where the softened Jeans mass equals N particle masses.
    nH_hmin_cm3 : float
        n_H at which h reaches h_min (eq. 8), marked with a dotted vertical line.
    title : str
    density_label : str
        "n_H" or "n_H,recomputed" (the x label).
    rebin : int
        Sum ``rebin`` x ``rebin`` bins into one pixel.
    beyond_Msun : array of 4 float, optional
        Gas mass beyond the grid's edges (n_H below, above; T below, above), marked on the edge.
    total_Msun : float
        All gas mass, for the share of the gas beyond the grid.
    legend : bool
        Draw the legend (below the axes, outside the data).

    Returns
    -------
    matplotlib.image.AxesImage
        For a colour bar.
    """
    H, xe, ye = crop_phase_histogram(mass_Msun, log_nH_edges, log_T_edges, log_nH_range, log_T_range, rebin)
    with np.errstate(divide="ignore"):
        img = np.where(H > 0, np.log10(np.where(H > 0, H, 1.0)), np.nan)
    if img.size == 0:
        img, xe, ye = np.full((1, 1), np.nan), np.array(log_nH_range, float), np.array(log_T_range, float)
    im = ax.imshow(img.T, origin="lower", extent=[xe[0], xe[-1], ye[0], ye[-1]], aspect="auto", norm=norm,
                   cmap="viridis", interpolation="nearest")
    x0, x1 = log_nH_range
    y0, y1 = log_T_range
    if zone_boundary is not None and math.isfinite(zone_nH_min_cm3) and zone_nH_min_cm3 > 0:
        xs, ys = _zone_outline(zone_boundary, zone_nH_min_cm3, x1)
        if xs.size:
            ax.fill_between(xs, y0, np.clip(ys, y0, y1), color=ZONE_COLOUR, alpha=0.25, lw=0,
                            label="runaway collapse zone")
            ax.plot(xs, np.clip(ys, y0, y1), color=ZONE_COLOUR, lw=1)
    if jeans_lines:
        for n, (jn, jT) in sorted(jeans_lines.items()):
            ok = np.isfinite(jT) & (jT > 0)
            if ok.any():
                ax.plot(np.log10(jn[ok]), np.log10(jT[ok]), color="0.2", lw=1, ls=JEANS_STYLES.get(n, "-."),
                        label=f"M$_{{J,s}}$ = {n} m$_B$")
    if nH_hmin_cm3 and math.isfinite(nH_hmin_cm3) and x0 < math.log10(nH_hmin_cm3) < x1:
        ax.axvline(math.log10(nH_hmin_cm3), color="k", ls=":", lw=1.2,
                   label=f"n$_{{H,hmin}}$ = {format_number(nH_hmin_cm3)} cm$^{{-3}}$ (eq. 8)")
    if beyond_Msun is not None:
        _beyond_markers(ax, beyond_Msun, total_Msun, log_nH_range, log_T_range)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_xlabel("log n$_H$" + (" (recomputed)" if "recomputed" in density_label else "") + " [cm$^{-3}$]")
    ax.set_ylabel("log T [K]")
    mass = (f"log M$_{{zone}}$ [M$_\\odot$] = {math.log10(zone_mass_Msun):.2f}" if zone_mass_Msun > 0
            else "M$_{zone}$ = 0 M$_\\odot$")
    ax.set_title(fit_title(title, _axes_width_in(ax) * 1.15, TITLE_PT) + "\n" + mass, fontsize=TITLE_PT)
    if legend:
        _legend_below(ax)
    return im


def _axes_width_in(ax) -> float:
    fig = ax.get_figure()
    return float(ax.get_position().width * fig.get_figwidth()) if fig is not None else 4.0


def _zone_outline(zone_boundary, zone_nH_min_cm3, log_nH_max):
    """Log n_H and log T of the zone's upper edge from n_H,hmin to ``log_nH_max`` (the plot's edge)."""
    nb, Tb = (np.asarray(a, float) for a in zone_boundary)
    sel = (nb >= zone_nH_min_cm3) & np.isfinite(Tb) & (Tb > 0)
    if not sel.any():
        return np.zeros(0), np.zeros(0)
    lx, ly = np.log10(nb[sel]), np.log10(Tb[sel])
    xs = np.concatenate([[math.log10(zone_nH_min_cm3)], lx])
    ys = np.concatenate([[np.interp(xs[0], lx, ly)], ly])
    if xs[-1] < log_nH_max:  # continue the last power law to the plot's right edge
        slope = (ly[-1] - ly[-2]) / (lx[-1] - lx[-2]) if lx.size > 1 and lx[-1] > lx[-2] else 0.0
        xs = np.append(xs, log_nH_max)
        ys = np.append(ys, ly[-1] + slope * (log_nH_max - lx[-1]))
    return xs, ys


def plot_cumulative(ax, curves: dict, *, nH_hmin_cm3=math.inf, log_nH_range=None, title="", legend=True):
    """Draw the cumulative gas mass fraction above n_H (right column of the paper's Fig. 8).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    curves : dict
        ``{label: (nH_cm3, fraction_above)}``; labels containing "recomputed" are dashed.
    nH_hmin_cm3 : float
        Marked with a dotted vertical line (eq. 8).
    log_nH_range : tuple of float, optional
    title : str
    legend : bool
        Draw the legend (below the axes).
    """
    for label, (nH, frac) in curves.items():
        ok = (nH > 0) & (frac > 0)
        ax.plot(nH[ok], frac[ok], ls="--" if "recomputed" in label else "-", label=f"{label} densities")
    if nH_hmin_cm3 and math.isfinite(nH_hmin_cm3):
        ax.axvline(nH_hmin_cm3, color="k", ls=":", lw=1.2,
                   label=f"n$_{{H,hmin}}$ = {format_number(nH_hmin_cm3)} cm$^{{-3}}$ (eq. 8)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    if log_nH_range:
        ax.set_xlim(10 ** log_nH_range[0], 10 ** log_nH_range[1])
    ax.set_xlabel("n$_H$ [cm$^{-3}$]")
    ax.set_ylabel("gas mass fraction above n$_H$")
    ax.set_title(fit_title(title, _axes_width_in(ax), TITLE_PT), fontsize=TITLE_PT)
    if legend:
        _legend_below(ax, ncol=2)


def _map_unit(radius_pc: float):
    return (1e-3, "kpc") if radius_pc >= 2e3 else (1.0, "pc")


def plot_map(ax, image, *, radius_pc, norm, cmap="magma", title="", smooth_pixels=1.0):
    """Draw a surface density image [Msun pc^-2] over [-radius_pc, radius_pc]^2 (a map of the report).

    Pixels below the colour scale's floor show its darkest colour (zero surface density), not a
    separate background.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    image : numpy.ndarray, shape (n, n)
        Surface density [Msun pc^-2], x along the first axis.
    radius_pc : float
    norm : matplotlib.colors.LogNorm or None
        Share it across panels; None: 3 dex below this image's brightest pixel.
    cmap : str
    title : str
    smooth_pixels : float
        Gaussian sigma of the smoothing, in pixels (0: none).

    Returns
    -------
    matplotlib.image.AxesImage
    """
    unit, name = _map_unit(radius_pc)
    r = radius_pc * unit
    H = np.asarray(image, float)
    if smooth_pixels > 0:
        H = gaussian_filter(H, smooth_pixels, mode="constant")
    base = matplotlib.colormaps[cmap]
    cm = base.with_extremes(under=base(0.0), bad=base(0.0))
    floor = norm.vmin if norm is not None and norm.vmin else max(H.max(), 1e-30) / MAP_DYNAMIC_RANGE
    if norm is None:
        norm = LogNorm(vmin=floor, vmax=max(H.max(), floor * MAP_DYNAMIC_RANGE))
    img = np.where(H > 0, H, 0.5 * floor)
    im = ax.imshow(img.T, origin="lower", extent=[-r, r, -r, r], norm=norm, cmap=cm, interpolation="nearest")
    ax.set_xlim(-r, r)
    ax.set_ylim(-r, r)
    ax.set_aspect("equal")
    ax.set_xlabel(f"x [{name}]")
    ax.set_ylabel(f"y [{name}]")
    ax.set_title(fit_title(title, _axes_width_in(ax) * 1.3, FONT_PT), fontsize=FONT_PT)
    return im


def _clump_marks(ax, sm, radius_pc) -> None:
    """Circle the clumps whose stars the map draws and name the others, as labelled artists (for the legend)."""
    unit, name = _map_unit(radius_pc)
    _group_marks(ax, sm, radius_pc, unit)
    cx, cy = np.asarray(sm.get("clump_x_pc", ()), float), np.asarray(sm.get("clump_y_pc", ()), float)
    if not cx.size:
        return
    massive = np.asarray(sm.get("clump_massive", np.zeros(cx.size, bool)), bool)
    inside = np.asarray(sm.get("clump_inside", np.ones(cx.size, bool)), bool)
    drawn = inside & (np.abs(cx) <= radius_pc) & (np.abs(cy) <= radius_pc)
    n_min = sm.get("min_members")
    for sel, marker, colour, size, label in ((drawn & ~massive, "o", "cyan", 70, "clump"),
                                             (drawn & massive, "D", "lime", 90, "clump > 1e8 M$_\\odot$")):
        if sel.any():
            what = f" (FoF, >= {n_min} stars)" if n_min else ""
            ax.scatter(cx[sel] * unit, cy[sel] * unit, s=size, marker=marker, facecolors="none", edgecolors=colour,
                       lw=1.2, label=f"{label}{what}: {int(sel.sum())}")
    missed = ~drawn
    if missed.any():
        d = np.asarray(sm.get("clump_distance_pc", np.hypot(cx, cy)), float)[missed]
        where = ("beyond the mapped " + format_number(float(sm.get("radius_pc", radius_pc)) * unit, 3, name)
                 if not inside[missed].all() else "outside the drawn square")
        listed = ", ".join(format_number(v * unit, 3) for v in np.sort(d)[:4]) + (", ..." if d.size > 4 else "")
        ax.plot([], [], ls="none", label=f"not drawn: {int(missed.sum())} clump(s) {where} "
                                         f"(at {listed} {name} from the centre)")


def _group_marks(ax, sm, radius_pc, unit) -> None:
    """Mark the compact star groups below the clump threshold (FoF groups of the map's stars that are not clumps)."""
    gx, gy = np.asarray(sm.get("group_x_pc", ()), float), np.asarray(sm.get("group_y_pc", ()), float)
    sel = (np.abs(gx) <= radius_pc) & (np.abs(gy) <= radius_pc)
    if not sel.any():
        return
    lo, hi = sm.get("group_min_members"), sm.get("min_members")
    sizes = f" of {lo}-{hi - 1} stars" if lo and hi else ""
    ax.scatter(gx[sel] * unit, gy[sel] * unit, s=45, marker="s", facecolors="none", edgecolors="violet", lw=1.1,
               label=f"group{sizes}, below the clump threshold: {int(sel.sum())}")


def plot_star_map(ax, x_pc, y_pc, masses_Msun, *, radius_pc, norm, clump_x_pc=(), clump_y_pc=(),
                  clump_massive=(), clump_inside=None, clump_distance_pc=None, title="", projection="",
                  smooth_pixels=1.0, image=None, legend=True, marks=None):
    """Draw the stellar surface density within ``radius_pc`` with the clumps it shows marked (the paper's Fig. 9).

    The stars' masses are binned on :data:`MAP_BINS` x :data:`MAP_BINS` pixels and smoothed with a
    Gaussian of ``smooth_pixels`` pixels (:func:`plot_map`). A clump is circled (a diamond above
    1e8 Msun) only when its stars are in the map (``clump_inside``) and it lies in the drawn
    square; the others are listed in the legend with their distance from the centre.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    x_pc, y_pc, masses_Msun : numpy.ndarray, shape (N,)
        Projected star positions [pc] relative to the centre, and masses [Msun] (unused with ``image``).
    radius_pc : float
        Half the map's side [pc].
    norm : matplotlib.colors.LogNorm
        Colour scale of the surface density [Msun pc^-2]; share it across panels.
    clump_x_pc, clump_y_pc : array_like
        Projected clump centres [pc].
    clump_massive, clump_inside : array_like of bool, optional
    clump_distance_pc : array_like, optional
        Distance of each clump from the centre [pc], for the list of clumps not drawn.
    title, projection : str
    smooth_pixels : float
    image : numpy.ndarray, shape (MAP_BINS, MAP_BINS), optional
        The surface density [Msun pc^-2] already binned (:func:`map_image`), instead of binning the stars.
    legend : bool
        Draw the legend (below the axes).
    marks : dict, optional
        More of the audit's star-map entries: ``min_members`` (the clump threshold),
        ``group_x_pc``, ``group_y_pc``, ``group_min_members`` (compact groups below it, marked
        with dotted squares).

    Returns
    -------
    matplotlib.image.AxesImage
    """
    if image is None:
        image = map_hist(np.asarray(x_pc, float), np.asarray(y_pc, float), np.asarray(masses_Msun, float),
                          radius_pc)[0]
    text = title + (f"\n{projection}" if projection else "")
    im = plot_map(ax, image, radius_pc=radius_pc, norm=norm, title=text, smooth_pixels=smooth_pixels)
    sm = {"clump_x_pc": clump_x_pc, "clump_y_pc": clump_y_pc, "radius_pc": radius_pc, **(marks or {})}
    if len(clump_massive):
        sm["clump_massive"] = clump_massive
    if clump_inside is not None:
        sm["clump_inside"] = clump_inside
    if clump_distance_pc is not None:
        sm["clump_distance_pc"] = clump_distance_pc
    _clump_marks(ax, sm, radius_pc)
    if legend:
        _legend_below(ax, ncol=1, offset=0.14)
    return im


def no_stars_panel(ax, title="", text="no stars formed"):
    """A panel that says there are no stars, in words, instead of an empty map."""
    ax.set_facecolor("0.95")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", fontsize=TITLE_PT, color="0.3")
    ax.set_title(fit_title(title, _axes_width_in(ax), FONT_PT), fontsize=FONT_PT)
    ax.set_aspect("equal")


def plot_criteria_plane(ax, *, log_nH_range, log_T_range, zone_nH_min_cm3, zone_boundary, jeans_lines,
                        nH_hmin_cm3, title=""):
    """Draw the run's criteria in the density-temperature plane without the gas (the paper's Figs. 4-7).

    The runaway collapse zone (eqs. 9, 10), n_H,hmin (eq. 8) and the 1/10/100-particle softened
    Jeans mass lines for the run's parameters, from the audit's curves
    (:func:`snapcheck.report.criteria_plane.draw_criteria_plane` draws the full plane).
    """
    empty = np.zeros(0)
    plot_phase_diagram(ax, empty, empty, empty, log_nH_range=log_nH_range, log_T_range=log_T_range,
                       norm=Normalize(0, 1), zone_nH_min_cm3=zone_nH_min_cm3, zone_boundary=zone_boundary,
                       zone_mass_Msun=0.0, jeans_lines=jeans_lines, nH_hmin_cm3=nH_hmin_cm3, title=title)
    ax.set_title(fit_title(title, _axes_width_in(ax), TITLE_PT), fontsize=TITLE_PT)


def plot_time_series(ax, times_Myr, zone_stored_Msun, zone_recomputed_Msun, clump_counts, *, title=""):
    """Draw M_zone (stored and recomputed) and the clump count against time for one run's snapshots.

    The clump count goes on a right-hand axis; leave room for its labels (e.g.
    ``fig.subplots_adjust(right=0.85)``). :func:`plot_run_series` draws several runs.
    """
    t = np.asarray(times_Myr, float)
    order = np.argsort(t)
    for values, label, ls in ((zone_stored_Msun, "M$_{zone}$, stored n$_H$", "-"),
                              (zone_recomputed_Msun, "M$_{zone}$, recomputed n$_H$", "--")):
        v = np.asarray(values, float)[order]
        ax.plot(t[order], np.where(v > 0, v, np.nan), marker="o", ls=ls, label=label)
    ax.set_yscale("log")
    ax.set_xlabel("time [Myr]")
    ax.set_ylabel("gas mass in the runaway zone [M$_\\odot$]")
    ax2 = ax.twinx()
    ax2.plot(t[order], np.asarray(clump_counts, float)[order], color="k", marker="s", ls=":", label="clumps")
    ax2.set_ylabel("number of stellar clumps")
    ax2.set_ylim(bottom=0)
    h1, _ = ax.get_legend_handles_labels()
    h2, _ = ax2.get_legend_handles_labels()
    _legend_below(ax, h1 + h2)
    ax.set_title(fit_title(title, _axes_width_in(ax), TITLE_PT), fontsize=TITLE_PT)


def run_series_panels(series) -> tuple:
    """The panels of the time series that have something to show.

    ``"zone"`` when some output has gas in the runaway zone, ``"clumps"`` when some output has
    stars, ``"stellar_mass"`` when some stars formed in the run (or, without birth times, exist).
    """
    def any_positive(key):
        return any(float(np.max(np.asarray(r[key], float), initial=0.0)) > 0 for r in series)

    panels = []
    if any_positive("zone_recomputed_Msun") or any_positive("zone_stored_Msun"):
        panels.append("zone")
    if any(bool(np.any(r.get("has_stars", [True]))) for r in series) and (
            any_positive("formed_mass_Msun") or any_positive("clump_counts")):
        panels.append("clumps")
    if any_positive("formed_mass_Msun") or any_positive("clump_mass_Msun"):
        panels.append("stellar_mass")
    return tuple(panels)


def _log_limits(values) -> tuple | None:
    v = np.asarray([x for x in values if x > 0 and math.isfinite(x)], float)
    if not v.size:
        return None
    return float(v.min()) / 3.0, float(v.max()) * 3.0


def plot_run_series(axes, series, panels=None):
    """Draw the time series of one or several runs on stacked Axes, one per panel that exists.

    Parameters
    ----------
    axes : sequence of matplotlib.axes.Axes
        One per entry of ``panels``.
    series : list of dict
        One per run: ``label`` and arrays ``times_Myr``, ``zone_stored_Msun``,
        ``zone_recomputed_Msun``, ``clump_counts``, ``clump_mass_Msun``, ``formed_mass_Msun``.
    panels : sequence of str, optional
        Of ``"zone"`` (gas mass in the runaway zone [Msun], recomputed densities solid, stored
        dashed; an output without zone gas is a triangle on the lower edge), ``"clumps"`` (number
        of stellar clumps), ``"stellar_mass"`` (stellar mass in clumps [Msun], diamonds, and of
        all stars formed, dotted); default :func:`run_series_panels`.

    Returns
    -------
    list of matplotlib.lines.Line2D
        The legend handles (runs by colour, then line styles), for a legend outside the axes.
    """
    panels = tuple(run_series_panels(series) if panels is None else panels)
    ax_of = dict(zip(panels, axes, strict=True))
    runs = []
    for k, run in enumerate(series):
        t = np.asarray(run["times_Myr"], float)
        o = np.argsort(t)
        runs.append((RUN_COLOURS[k % len(RUN_COLOURS)], t[o], o, run))
    t_all = np.concatenate([t for _, t, _, _ in runs])
    handles = [Line2D([], [], color=c, lw=2, label=r["label"]) for c, _, _, r in runs]
    if "zone" in ax_of:
        handles += _zone_series(ax_of["zone"], runs)
    if "clumps" in ax_of:
        ax = ax_of["clumps"]
        for c, t, o, run in runs:
            ax.plot(t, _col("clump_counts", run, o), color=c, marker="s", ms=5)
        top = max([float(np.max(r["clump_counts"], initial=0)) for r in series] + [1.0])
        ax.set_ylim(-0.1 * top - 0.3, top * 1.15 + 0.5)
        ax.yaxis.get_major_locator().set_params(integer=True)
        ax.set_ylabel("stellar clumps")
    if "stellar_mass" in ax_of:
        ax, values = ax_of["stellar_mass"], []
        for c, t, o, run in runs:
            cm, fm = _col("clump_mass_Msun", run, o), _col("formed_mass_Msun", run, o)
            values += [*cm, *fm]
            ax.plot(t, np.where(cm > 0, cm, np.nan), color=c, marker="D", ms=5)
            ax.plot(t, np.where(fm > 0, fm, np.nan), color=c, ls=":", marker=".")
        ax.set_yscale("log")
        ax.set_ylim(*_log_limits(values))
        ax.set_ylabel("stellar mass [M$_\\odot$]")
        handles += [Line2D([], [], color="0.3", marker="D", ms=5, ls="-", label="stellar mass in clumps"),
                    Line2D([], [], color="0.3", ls=":", marker=".", label="all stars formed in the run")]
    span = float(t_all.max() - t_all.min()) if t_all.size else 0.0
    pad = 0.06 * span if span > 0 else 1.0
    for ax in axes:
        ax.set_xlim(float(t_all.min()) - pad, float(t_all.max()) + pad)
    axes[-1].set_xlabel("time [Myr]")
    return handles


def _zone_series(ax, runs) -> list:
    """The runaway-zone panel of :func:`plot_run_series`; returns its legend handles."""
    values = [v for _, _, o, run in runs for key in ("zone_recomputed_Msun", "zone_stored_Msun")
              for v in _col(key, run, o)]
    lo, hi = _log_limits(values)
    zero = False
    for c, t, o, run in runs:
        zr, zs = _col("zone_recomputed_Msun", run, o), _col("zone_stored_Msun", run, o)
        ax.plot(t, np.where(zr > 0, zr, np.nan), color=c, marker="o", ms=5)
        ax.plot(t, np.where(zs > 0, zs, np.nan), color=c, marker="o", ms=4, ls="--", mfc="none")
        none = (zr <= 0) & (zs <= 0)
        if none.any():
            zero = True
            ax.plot(t[none], np.full(int(none.sum()), lo), "v", color=c, ms=7, clip_on=False, ls="none", zorder=5)
    ax.set_yscale("log")
    ax.set_ylim(lo, hi)
    ax.set_ylabel("M$_{zone}$ [M$_\\odot$]")
    handles = [Line2D([], [], color="0.3", marker="o", ms=5, label="M$_{zone}$, recomputed n$_H$"),
               Line2D([], [], color="0.3", marker="o", ms=4, ls="--", mfc="none", label="M$_{zone}$, stored n$_H$")]
    if zero:
        handles.append(Line2D([], [], color="0.3", marker="v", ls="none", label="M$_{zone}$ = 0 (on the lower edge)"))
    return handles


def _col(key, run, order):
    """``run[key]`` as floats in ``order``."""
    return np.asarray(run[key], float)[order]


def plot_h_min_scan(ax_zone, ax_frac, scan):
    """Draw M_zone and the fraction of new stars in clumps against h_min (the paper's Fig. 10 in spirit).

    Parameters
    ----------
    ax_zone, ax_frac : matplotlib.axes.Axes
        Top: gas mass in the runaway zone [Msun], recomputed (filled) and stored (open)
        densities, with zero drawn as a down triangle on the bottom edge. Bottom: stellar
        mass in clumps over all stellar mass formed in the run.
    scan : dict
        ``h_min_pc``, ``zone_recomputed_Msun``, ``zone_stored_Msun``, ``clump_fraction``,
        ``clump_counts`` (arrays over the runs), ``nH_hmin_coefficient`` (n_H,hmin h_min^3 in
        cm^-3 pc^3, eq. 8) and ``h_min_recommended_pc`` (eq. 11, at the highest recomputed density
        of the run with the smallest h_min).

    Returns
    -------
    list of matplotlib.lines.Line2D
        The legend handles, for a legend outside the axes.
    """
    h = np.asarray(scan["h_min_pc"], float)
    o = np.argsort(h)
    h = h[o]
    zr = np.asarray(scan["zone_recomputed_Msun"], float)[o]
    zs = np.asarray(scan["zone_stored_Msun"], float)[o]
    fr = np.asarray(scan["clump_fraction"], float)[o]
    n_cl = np.asarray(scan["clump_counts"], int)[o]
    positive = np.concatenate([zr[zr > 0], zs[zs > 0]])
    floor = 10 ** math.floor(math.log10(positive.min()) - 1) if positive.size else 1.0
    ax_zone.plot(h, np.where(zr > 0, zr, np.nan), "o-", color=ZONE_COLOUR, label="recomputed n$_H$")
    ax_zone.plot(h, np.where(zs > 0, zs, np.nan), "o--", color=ZONE_COLOUR, mfc="none", label="stored n$_H$")
    zero = (zr <= 0) & (zs <= 0)
    if zero.any():
        ax_zone.plot(h[zero], np.full(zero.sum(), floor), "v", color="k", ms=7, clip_on=False, label="M$_{zone}$ = 0")
    ax_zone.set_yscale("log")
    ax_zone.set_ylim(bottom=floor, top=max(positive.max() * 5, floor * 10) if positive.size else floor * 10)
    ax_zone.set_ylabel("M$_{zone}$ [M$_\\odot$]")
    ax_frac.plot(h, fr, "s-", color="tab:blue", label="fraction in clumps (numbers: clumps found)")
    for x, y, n in zip(h, fr, n_cl, strict=True):
        if np.isfinite(y):
            ax_frac.annotate(f"{n}", (x, y), textcoords="offset points", xytext=(0, 6), ha="center", fontsize=FONT_PT)
    ax_frac.set_ylim(-0.05, 1.15)
    ax_frac.set_ylabel("fraction of new stars in clumps")
    ax_frac.set_xlabel("h$_{min}$ [pc] (SWIFT h)")
    rec = scan.get("h_min_recommended_pc")
    for ax in (ax_zone, ax_frac):
        ax.set_xscale("log")
        ax.set_xlim(h[0] / 2, h[-1] * 2)
        if rec and math.isfinite(rec) and rec > 0:
            ax.axvline(rec, color="k", ls="-.", lw=1.2, label=f"recommended h$_{{min}}$ < {format_number(rec, unit='pc')} "
                       "(eq. 11)" if ax is ax_zone else None)
    coeff = scan.get("nH_hmin_coefficient")
    if coeff and math.isfinite(coeff) and coeff > 0:
        top = ax_zone.secondary_xaxis("top", functions=(lambda x: coeff / np.maximum(x, 1e-30) ** 3,
                                                        lambda n: (coeff / np.maximum(n, 1e-300)) ** (1.0 / 3.0)))
        top.set_xlabel("n$_{H,hmin}$ [cm$^{-3}$] (eq. 8)")
    return ax_zone.get_legend_handles_labels()[0] + ax_frac.get_legend_handles_labels()[0]
