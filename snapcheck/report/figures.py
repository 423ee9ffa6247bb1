"""The report's figures, drawn with matplotlib from arrays that :mod:`snapcheck.pipeline` computed.

Each ``plot_*`` function draws one panel into a given Axes from plain float64 arrays in pc,
Msun, K and cm^-3 (the unit is in every argument's name), so it can be reused outside a report.
:func:`make_figures` lays the panels of an :class:`~snapcheck.pipeline.AuditResult` out as figures,
with one colour scale per kind of panel shared by every snapshot of the report (as the paper's
Figs. 8-10: "both colour maps are logarithmic and span the same range across all simulations").

Figures are built on :class:`matplotlib.figure.Figure` with the Agg canvas (no pyplot, no
global state, no display needed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import matplotlib
import numpy as np
from matplotlib.colors import LogNorm, Normalize
from matplotlib.figure import Figure

from ..units import format_number
from .haloes import draws_map, halo_figures, title_when

__all__ = [
    "ColourScales",
    "colour_scales",
    "phase_histogram",
    "crop_phase_histogram",
    "plot_phase_histogram",
    "plot_phase_diagram",
    "plot_cumulative",
    "plot_star_map",
    "plot_criteria_plane",
    "plot_time_series",
    "plot_run_series",
    "plot_h_min_scan",
    "group_runs",
    "make_figures",
    "PHASE_LOG_NH_EDGES",
    "PHASE_LOG_T_EDGES",
    "MAP_BINS",
    "DPI",
]

PHASE_LOG_NH_EDGES = np.round(np.linspace(-8.0, 14.0, 441), 10)
"""Fixed log10 n_H [cm^-3] bin edges of the phase diagrams: -8 to 14 in 0.05 dex (CONTRACT item 3)."""
PHASE_LOG_T_EDGES = np.round(np.linspace(0.0, 10.0, 201), 10)
"""Fixed log10 T [K] bin edges of the phase diagrams: 0 to 10 in 0.05 dex."""
MAP_BINS = 160
"""Pixels along each side of the stellar surface density map."""
MAP_DYNAMIC_RANGE = 1e3
"""Stellar maps span this factor in surface density below their brightest pixel."""
DPI = 150
"""Resolution of the figures (dots per inch), sharp in the HTML report."""
ZONE_COLOUR = "tab:red"
JEANS_STYLES = {1: ":", 10: "--", 100: "-"}
RUN_COLOURS = ("tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:brown")


@dataclass(frozen=True)
class ColourScales:
    """Axis ranges and colour normalisations shared by every snapshot of one report.

    Attributes
    ----------
    log_nH_range : tuple of float
        log10 n_H [cm^-3] limits of the phase diagrams and cumulative plots.
    log_T_range : tuple of float
        log10 T [K] limits of the phase diagrams.
    phase_norm : matplotlib.colors.Normalize
        Colour scale of log10 (gas mass per pixel [Msun]).
    map_norm : matplotlib.colors.LogNorm or None
        Colour scale of the stellar surface density [Msun pc^-2]; None when no snapshot has stars.
    map_radius_pc : float or None
        Half the side of the drawn stellar maps [pc]: the extent of the stars of every snapshot
        (at most the audit's map radius), so a small run is not a dot in a 50 kpc square.
    """

    log_nH_range: tuple
    log_T_range: tuple
    phase_norm: Normalize
    map_norm: LogNorm | None
    map_radius_pc: float | None = None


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


def _phase_hist(nH_cm3, T_K, masses_Msun, log_nH_range, log_T_range):
    H, xe, ye = phase_histogram(nH_cm3, T_K, masses_Msun)
    return crop_phase_histogram(H, xe, ye, log_nH_range, log_T_range)


def _stored_histogram(s, kind):
    """The audit's precomputed PhaseHistogram of ``kind`` ("stored"/"recomputed"), if it has one."""
    hists = getattr(s, "phase_histograms", None)
    h = hists.get(kind) if isinstance(hists, dict) else None
    if h is None:
        return None
    return np.asarray(h.mass_Msun, float), np.asarray(h.log_nH_edges, float), np.asarray(h.log_T_edges, float)


def _snapshot_phase(s, kind, log_nH_range, log_T_range):
    """Cropped phase histogram of a SnapshotAudit: its precomputed one, else from its arrays."""
    pre = _stored_histogram(s, kind)
    if pre is not None:
        return crop_phase_histogram(*pre, log_nH_range, log_T_range)
    nH = s.nH_stored if kind == "stored" else s.nH_recomputed
    return _phase_hist(nH, s.temperatures, s.masses, log_nH_range, log_T_range)


def _map_hist(x_pc, y_pc, masses_Msun, radius_pc, bins=MAP_BINS):
    H, xe, ye = np.histogram2d(x_pc, y_pc, bins=bins, range=[[-radius_pc, radius_pc]] * 2, weights=masses_Msun)
    pixel_area = (2 * radius_pc / bins) ** 2
    return H / pixel_area, xe, ye


def _nice_up(x: float) -> float:
    """The smallest of 1, 1.5, 2, 3, 5, 7 x 10^k that is >= x."""
    if not (x > 0 and math.isfinite(x)):
        return x
    k = math.floor(math.log10(x))
    for m in (1.0, 1.5, 2.0, 3.0, 5.0, 7.0, 10.0):
        if m * 10**k >= x * (1 - 1e-12):
            return m * 10**k
    return 10.0 ** (k + 1)


def map_radius(snapshots) -> float | None:
    """Half-side [pc] of the stellar maps.

    1.2 x the radius holding 99 % of every snapshot's mapped stellar mass, rounded up to a nice
    number, at most the audit's map radius.
    """
    radii, limit = [], []
    for s in snapshots:
        sm = s.star_map or {}
        if "radius_pc" in sm:
            limit.append(float(sm["radius_pc"]))
        x = np.asarray(sm.get("x_pc", []), float)
        if "r99_pc" in sm:  # the audit's mass profile (chunked audits carry no star positions)
            radii.append(float(sm["r99_pc"]))
        elif x.size:
            r = np.hypot(x, np.asarray(sm["y_pc"], float))
            m = np.asarray(sm["masses_Msun"], float)
            o = np.argsort(r)
            c = np.cumsum(m[o])
            radii.append(float(r[o][np.searchsorted(c, 0.99 * c[-1])]))
    if not radii:
        return None
    r = _nice_up(max(1.2 * max(radii), 100.0))
    return min(r, max(limit)) if limit else r


def has_stars(s) -> bool:
    sm = s.star_map or {}
    return len(sm.get("x_pc", [])) > 0 or float(sm.get("mass_Msun", 0.0)) > 0


def map_image(sm, radius_pc):
    """Surface density [Msun pc^-2] of a star map on MAP_BINS pixels within ``radius_pc``.

    The audit's additive image at that radius (``sm["images"]``, mass per pixel), else the stars binned.
    """
    for R, H in (sm.get("images") or {}).items():
        if abs(R - radius_pc) <= 1e-9 * radius_pc and np.shape(H) == (MAP_BINS, MAP_BINS):
            return np.asarray(H) / (2 * radius_pc / MAP_BINS) ** 2
    return _map_hist(sm["x_pc"], sm["y_pc"], sm["masses_Msun"], radius_pc)[0]


def _fit_title(text: str, width_in: float, fontsize: float) -> str:
    """Wrap ``text`` (long file names too) so it fits ``width_in`` inches at ``fontsize`` points."""
    import textwrap

    chars = max(12, int(width_in * 72.0 / (0.58 * fontsize)))
    out = []
    for line in str(text).split("\n"):
        out += textwrap.wrap(line, chars, break_long_words=True, break_on_hyphens=False) or [""]
    return "\n".join(out)


def colour_scales(snapshots) -> ColourScales:
    """Choose axis ranges and colour scales that fit every snapshot of a report.

    Parameters
    ----------
    snapshots : sequence of SnapshotAudit

    Returns
    -------
    ColourScales
    """
    lo, hi, tlo, thi = [], [], [], []
    for s in snapshots:
        for nH in (s.nH_stored, s.nH_recomputed):
            v = nH[(nH > 0) & np.isfinite(nH)]
            if v.size:
                lo.append(np.log10(v.min()))
                hi.append(np.log10(v.max()))
        t = s.temperatures[(s.temperatures > 0) & np.isfinite(s.temperatures)]
        if t.size:
            tlo.append(np.log10(t.min()))
            thi.append(np.log10(t.max()))
    x0 = math.floor(min(lo, default=-3.0) - 0.5)
    x1 = math.ceil(max(hi, default=3.0) + 0.5)
    # the n_H,hmin marker and the zone edge should be on the plot when they are near the data
    for s in snapshots:
        if s.nH_hmin_cm3 and math.isfinite(s.nH_hmin_cm3) and x0 < math.log10(s.nH_hmin_cm3) < x1 + 3:
            x1 = max(x1, math.ceil(math.log10(s.nH_hmin_cm3) + 0.5))
    y0 = math.floor(min(tlo, default=1.0) - 1.0)
    y1 = math.ceil(max(thi, default=4.0) + 1.0)
    while y1 - y0 < 4:  # an isothermal run still gets a readable temperature axis
        y0, y1 = y0 - 1, y1 + 1
    y0 = max(y0, 0)
    pmax, pmin = [], []
    for s in snapshots:
        for kind in ("stored", "recomputed"):
            H, _, _ = _snapshot_phase(s, kind, (x0, x1), (y0, y1))
            if (H > 0).any():
                pmax.append(H.max())
                pmin.append(H[H > 0].min())
    phase_norm = Normalize(vmin=math.log10(min(pmin)) if pmin else 0.0, vmax=math.log10(max(pmax)) if pmax else 1.0)
    radius = map_radius(snapshots)
    mmax = []
    for s in snapshots:
        if has_stars(s):
            sm = s.star_map
            H = map_image(sm, radius)
            if (H > 0).any():
                mmax.append(H.max())
    map_norm = LogNorm(vmin=max(mmax) / MAP_DYNAMIC_RANGE, vmax=max(mmax)) if mmax else None
    return ColourScales((x0, x1), (y0, y1), phase_norm, map_norm, radius)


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


def plot_phase_histogram(ax, mass_Msun, log_nH_edges, log_T_edges, *, log_nH_range, log_T_range, norm,
                         zone_nH_min_cm3=math.inf, zone_boundary=None, zone_mass_Msun=0.0, jeans_lines=None,
                         nH_hmin_cm3=math.inf, title="", density_label="n_H", rebin=1):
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
        Gas mass in the zone, printed as log M_zone [Msun] when positive (as in Fig. 9).
    jeans_lines : dict, optional
        ``{N: (nH_cm3, T_K)}``: where the softened Jeans mass equals N particle masses.
    nH_hmin_cm3 : float
        n_H at which h reaches h_min (eq. 8), marked with a dotted vertical line.
    title : str
    rebin : int
        Sum ``rebin`` x ``rebin`` bins into one pixel.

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
                   label=f"n$_{{H,hmin}}$ = {format_number(nH_hmin_cm3)} cm$^{{-3}}$")
    if zone_mass_Msun > 0:
        ax.text(0.03, 0.95, f"log M$_{{zone}}$ [M$_\\odot$] = {math.log10(zone_mass_Msun):.2f}",
                transform=ax.transAxes, va="top", ha="left", fontsize=9,
                bbox=dict(facecolor="white", alpha=0.8, lw=0))
    else:
        ax.text(0.03, 0.95, "M$_{zone}$ = 0 M$_\\odot$", transform=ax.transAxes, va="top", ha="left", fontsize=9,
                bbox=dict(facecolor="white", alpha=0.8, lw=0))
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_xlabel("log n$_H$" + (" (recomputed)" if "recomputed" in density_label else "") + " [cm$^{-3}$]")
    ax.set_ylabel("log T [K]")
    ax.set_title(_fit_title(title, _axes_width_in(ax), 10), fontsize=10)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="lower right", fontsize=7, framealpha=0.8)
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


def plot_cumulative(ax, curves: dict, *, nH_hmin_cm3=math.inf, log_nH_range=None, title=""):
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
    """
    for label, (nH, frac) in curves.items():
        ok = (nH > 0) & (frac > 0)
        ax.plot(nH[ok], frac[ok], ls="--" if "recomputed" in label else "-", label=label)
    if nH_hmin_cm3 and math.isfinite(nH_hmin_cm3):
        ax.axvline(nH_hmin_cm3, color="k", ls=":", lw=1.2, label=f"n$_{{H,hmin}}$ = {format_number(nH_hmin_cm3)} cm$^{{-3}}$")
    ax.set_xscale("log")
    ax.set_yscale("log")
    if log_nH_range:
        ax.set_xlim(10 ** log_nH_range[0], 10 ** log_nH_range[1])
    ax.set_xlabel("n$_H$ [cm$^{-3}$]")
    ax.set_ylabel("gas mass fraction above n$_H$")
    ax.set_title(_fit_title(title, _axes_width_in(ax), 10), fontsize=10)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)


def plot_star_map(ax, x_pc, y_pc, masses_Msun, *, radius_pc, norm, clump_x_pc=(), clump_y_pc=(),
                  clump_massive=(), title="", projection="", smooth_pixels=1.0, image=None):
    """Draw the stellar surface density within ``radius_pc`` with clumps marked (the paper's Fig. 9).

    The stars' masses are binned on :data:`MAP_BINS` x :data:`MAP_BINS` pixels and smoothed with a
    Gaussian of ``smooth_pixels`` pixels; pixels below the colour scale's floor show its darkest
    colour (zero surface density), not a separate background.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    x_pc, y_pc, masses_Msun : numpy.ndarray, shape (N,)
        Projected star positions [pc] relative to the centre, and masses [Msun]. N must be > 0:
        callers say "no stars" in words instead of drawing an empty map.
    radius_pc : float
        Half the map's side [pc].
    norm : matplotlib.colors.LogNorm
        Colour scale of the surface density [Msun pc^-2]; share it across panels.
    clump_x_pc, clump_y_pc : array_like
        Projected clump centres [pc]; circles, or diamonds where ``clump_massive`` (> 1e8 Msun).
    title, projection : str
    smooth_pixels : float
        Gaussian sigma of the smoothing, in pixels (0: none).
    image : numpy.ndarray, shape (MAP_BINS, MAP_BINS), optional
        The surface density [Msun pc^-2] already binned (:func:`map_image`), instead of binning the stars.

    Returns
    -------
    matplotlib.image.AxesImage
    """
    from scipy.ndimage import gaussian_filter

    unit, name = (1e-3, "kpc") if radius_pc >= 2e3 else (1.0, "pc")
    r = radius_pc * unit
    if image is not None:
        H = np.asarray(image, float)
    else:
        H, _, _ = _map_hist(np.asarray(x_pc, float), np.asarray(y_pc, float), np.asarray(masses_Msun, float),
                            radius_pc)
    if smooth_pixels > 0:
        H = gaussian_filter(H, smooth_pixels, mode="constant")
    base = matplotlib.colormaps["magma"]
    cmap = base.with_extremes(under=base(0.0), bad=base(0.0))
    floor = norm.vmin if norm is not None and norm.vmin else max(H.max(), 1e-30) / MAP_DYNAMIC_RANGE
    img = np.where(H > 0, H, 0.5 * floor)
    im = ax.imshow(img.T, origin="lower", extent=[-r, r, -r, r], norm=norm, cmap=cmap, interpolation="nearest")
    cx, cy = np.asarray(clump_x_pc, float) * unit, np.asarray(clump_y_pc, float) * unit
    massive = np.asarray(clump_massive, bool) if len(clump_massive) else np.zeros(cx.size, bool)
    if (~massive).any():
        ax.scatter(cx[~massive], cy[~massive], s=70, facecolors="none", edgecolors="cyan", lw=1.0,
                   label=f"clump ({int((~massive).sum())})")
    if cx.size:
        if massive.any():
            ax.scatter(cx[massive], cy[massive], s=90, marker="D", facecolors="none", edgecolors="lime", lw=1.2,
                       label=f"clump > 1e8 M$_\\odot$ ({int(massive.sum())})")
        ax.legend(loc="lower right", fontsize=7, framealpha=0.8)
    ax.set_xlim(-r, r)
    ax.set_ylim(-r, r)
    ax.set_aspect("equal")
    ax.set_xlabel(f"x [{name}]")
    ax.set_ylabel(f"y [{name}]")
    text = title + (f" ({projection})" if projection else "")
    ax.set_title(_fit_title(text, _axes_width_in(ax), 9), fontsize=9)
    return im


def _no_stars_panel(ax, title="", text="no stars formed"):
    """A panel that says there are no stars, in words, instead of an empty map."""
    ax.set_facecolor("0.95")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", fontsize=10, color="0.3")
    ax.set_title(_fit_title(title, _axes_width_in(ax), 9), fontsize=9)
    ax.set_aspect("equal")


def plot_criteria_plane(ax, *, log_nH_range, log_T_range, zone_nH_min_cm3, zone_boundary, jeans_lines,
                        nH_hmin_cm3, title=""):
    """Draw the run's criteria in the density-temperature plane without the gas (the paper's Figs. 4-7).

    Used when :mod:`snapcheck.criteria` offers no drawing function of its own: it shows the
    runaway collapse zone (eqs. 9, 10), n_H,hmin (eq. 8) and the 1/10/100-particle softened
    Jeans mass lines for the run's parameters.
    """
    x0, x1 = log_nH_range
    y0, y1 = log_T_range
    empty = np.zeros(0)
    plot_phase_diagram(ax, empty, empty, empty, log_nH_range=(x0, x1), log_T_range=(y0, y1),
                       norm=Normalize(0, 1), zone_nH_min_cm3=zone_nH_min_cm3, zone_boundary=zone_boundary,
                       zone_mass_Msun=0.0, jeans_lines=jeans_lines, nH_hmin_cm3=nH_hmin_cm3, title=title)
    for t in list(ax.texts):
        t.remove()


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
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=7, loc="upper left")
    ax.set_title(_fit_title(title, _axes_width_in(ax), 10), fontsize=10)


def plot_run_series(axes, series):
    """Draw the time series of one or several runs on three stacked Axes.

    Parameters
    ----------
    axes : sequence of 3 matplotlib.axes.Axes
        Top: gas mass in the runaway zone [Msun] (recomputed densities solid, stored dashed);
        middle: number of stellar clumps (the legend names the runs by colour); bottom: stellar
        mass in clumps [Msun] (solid, diamonds) and of all stars formed in the run (dotted).
    series : list of dict
        One per run: ``label`` and arrays ``times_Myr``, ``zone_stored_Msun``,
        ``zone_recomputed_Msun``, ``clump_counts``, ``clump_mass_Msun``, ``formed_mass_Msun``.
    """
    from matplotlib.lines import Line2D

    a_zone, a_count, a_mass = axes
    zone_max = mass_max = 0.0
    zero_runs = []
    for k, run in enumerate(series):
        c = RUN_COLOURS[k % len(RUN_COLOURS)]
        t = np.asarray(run["times_Myr"], float)
        o = np.argsort(t)
        t = t[o]
        zr, zs = _col("zone_recomputed_Msun", run, o), _col("zone_stored_Msun", run, o)
        zone_max = max(zone_max, float(np.max(zr, initial=0)), float(np.max(zs, initial=0)))
        if not ((zr > 0).any() or (zs > 0).any()):
            zero_runs.append((c, run["label"]))
        a_zone.plot(t, np.where(zr > 0, zr, np.nan), color=c, marker="o", ms=4)
        a_zone.plot(t, np.where(zs > 0, zs, np.nan), color=c, marker="o", ms=3, ls="--", mfc="none")
        a_count.plot(t, _col("clump_counts", run, o), color=c, marker="s", ms=4, label=run["label"])
        cm, fm = _col("clump_mass_Msun", run, o), _col("formed_mass_Msun", run, o)
        mass_max = max(mass_max, float(np.max(cm, initial=0)), float(np.max(fm, initial=0)))
        a_mass.plot(t, np.where(cm > 0, cm, np.nan), color=c, marker="D", ms=4)
        a_mass.plot(t, np.where(fm > 0, fm, np.nan), color=c, ls=":")
    style = [Line2D([], [], color="0.3", marker="o", ms=4, label="recomputed n$_H$"),
             Line2D([], [], color="0.3", marker="o", ms=3, ls="--", mfc="none", label="stored n$_H$")]
    style += [Line2D([], [], color=c, marker="v", ls="none", label=f"{label}: zero at all times")
              for c, label in zero_runs]
    if zone_max > 0:
        a_zone.set_yscale("log")
        a_zone.set_ylim(top=zone_max * 8)           # room for the legend above the data
    a_zone.legend(handles=style, fontsize=6, loc="upper left", framealpha=0.8, ncol=2)
    if mass_max > 0:
        a_mass.set_yscale("log")
        a_mass.set_ylim(top=mass_max * 8)
    else:
        a_mass.text(0.5, 0.5, "no stars formed", transform=a_mass.transAxes, ha="center", va="center", fontsize=8,
                    color="0.3")
    a_mass.legend(handles=[Line2D([], [], color="0.3", marker="D", ms=4, label="in clumps"),
                           Line2D([], [], color="0.3", ls=":", label="all stars formed in the run")],
                  fontsize=6, loc="upper left", framealpha=0.8, ncol=2)
    a_zone.set_ylabel("M$_{zone}$ [M$_\\odot$]")
    a_count.set_ylabel("stellar clumps")
    top = max([float(np.max(r["clump_counts"], initial=0)) for r in series] + [1.0])
    a_count.set_ylim(0, top * 1.5 + 0.5)
    a_count.yaxis.get_major_locator().set_params(integer=True)
    a_count.legend(fontsize=6, loc="upper left", framealpha=0.8, ncol=2 if len(series) > 1 else 1)
    a_mass.set_ylabel("stellar mass [M$_\\odot$]")
    a_mass.set_xlabel("time [Myr]")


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
    ax_zone.set_ylim(bottom=floor)
    ax_zone.set_ylabel("M$_{zone}$ [M$_\\odot$]")
    ax_frac.plot(h, fr, "s-", color="tab:blue")
    for x, y, n in zip(h, fr, n_cl, strict=True):
        if np.isfinite(y):
            ax_frac.annotate(f"{n}", (x, y), textcoords="offset points", xytext=(0, 6), ha="center", fontsize=7)
    ax_frac.set_ylim(-0.05, 1.05)
    ax_frac.set_ylabel("fraction of new stars in clumps")
    ax_frac.set_xlabel("h$_{min}$ [pc] (SWIFT h)")
    rec = scan.get("h_min_recommended_pc")
    for ax in (ax_zone, ax_frac):
        ax.set_xscale("log")
        ax.set_xlim(h[0] / 2, h[-1] * 2)
        if rec and math.isfinite(rec) and rec > 0:
            ax.axvline(rec, color="k", ls="-.", lw=1.2, label=f"recommended h$_{{min}}$ < {format_number(rec, unit='pc')} (eq. 11)"
                       if ax is ax_zone else None)
    coeff = scan.get("nH_hmin_coefficient")
    if coeff and math.isfinite(coeff) and coeff > 0:
        top = ax_zone.secondary_xaxis("top", functions=(lambda x: coeff / np.maximum(x, 1e-30) ** 3,
                                                        lambda n: (coeff / np.maximum(n, 1e-300)) ** (1.0 / 3.0)))
        top.set_xlabel("n$_{H,hmin}$ [cm$^{-3}$] (eq. 8)")
    ax_zone.legend(fontsize=7, loc="lower right", framealpha=0.8)
    ax_frac.text(0.02, 0.95, "numbers: clumps found", transform=ax_frac.transAxes, va="top", fontsize=7,
                 color="0.3")


# ------------------------------------------------------------------------------------------
def _criteria_plane_drawer():
    """:func:`snapcheck.report.criteria_plane.draw_criteria_plane`, or None where it is not installed."""
    try:
        from .criteria_plane import draw_criteria_plane
    except ImportError:
        return None
    return draw_criteria_plane


def _new_figure(w=6.0, h=4.5) -> Figure:
    # fixed margins: matplotlib's constrained layout costs about a second per figure
    fig = Figure(figsize=(w, h), dpi=DPI)
    fig.subplots_adjust(left=0.12, right=0.97, bottom=0.12, top=0.88)
    return fig


def _close(a, b) -> bool:
    return a is not None and b is not None and math.isclose(float(a), float(b), rel_tol=1e-6, abs_tol=1e-12)


def group_runs(snapshots) -> list:
    """Group snapshots into runs: the same code and resolution (m_B, epsilon, h_min), distinct times.

    Returns
    -------
    list of list of int
        Indices into ``snapshots``, each run's in time order, runs in order of first appearance.
    """
    runs = []
    for i, s in enumerate(snapshots):
        for run in runs:
            f = snapshots[run[0]]
            if (s.code == f.code and all(_close(s.resolution.get(k), f.resolution.get(k))
                                         for k in ("particle_mass_Msun", "softening_pc", "h_min_pc"))
                    and s.time_Myr is not None and all(snapshots[j].time_Myr not in (None, s.time_Myr) for j in run)):
                run.append(i)
                break
        else:
            runs.append([i])
    return [sorted(r, key=lambda j: (snapshots[j].time_Myr is None, snapshots[j].time_Myr or 0.0)) for r in runs]


def _clump_mass(s) -> float:
    """Stellar mass in the snapshot's clumps [Msun]."""
    c = s.clumps
    return float(c["mass_Msun"].sum()) if c is not None and len(c) and "mass_Msun" in c else 0.0


def _formed_mass(s) -> float:
    """Mass of the stars formed in the run [Msun], as mapped (within the audit's map radius)."""
    sm = s.star_map or {}
    return float(sm["mass_Msun"]) if "mass_Msun" in sm else float(np.sum(sm.get("masses_Msun", np.zeros(0))))


def _run_label(s) -> str:
    h = s.resolution.get("h_min_pc")
    ratio = s.resolution.get("h_min_ratio")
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
            "times_Myr": [s.time_Myr for s in ss],
            "zone_stored_Msun": [s.zone_mass_stored_Msun for s in ss],
            "zone_recomputed_Msun": [s.zone_mass_recomputed_Msun for s in ss],
            "clump_counts": [s.clump_counts.get("count", 0) for s in ss],
            "clump_mass_Msun": [_clump_mass(s) for s in ss],
            "formed_mass_Msun": [_formed_mass(s) for s in ss],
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
    f = last[0]
    for s in last[1:]:
        if s.code != f.code or not all(_close(s.resolution.get(k), f.resolution.get(k))
                                       for k in ("particle_mass_Msun", "softening_pc")):
            return None
    h = [s.resolution.get("h_min_pc") for s in last]
    if any(x is None or not x > 0 for x in h) or len({round(math.log10(x), 6) for x in h}) < 3:
        return None
    formed = np.array([_formed_mass(s) for s in last])
    clump = np.array([_clump_mass(s) for s in last])
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(formed > 0, clump / formed, np.nan)
    smallest = last[int(np.argmin(h))]
    coeffs = [s.nH_hmin_cm3 * s.resolution["h_min_pc"] ** 3 for s in last
              if s.nH_hmin_cm3 and math.isfinite(s.nH_hmin_cm3)]
    return {
        "names": [s.name for s in last],
        "h_min_pc": np.array(h, float),
        "h_min_ratio": [s.resolution.get("h_min_ratio") for s in last],
        "time_Myr": [s.time_Myr for s in last],
        "zone_recomputed_Msun": np.array([s.zone_mass_recomputed_Msun for s in last]),
        "zone_stored_Msun": np.array([s.zone_mass_stored_Msun for s in last]),
        "clump_counts": np.array([s.clump_counts.get("count", 0) for s in last]),
        "clump_mass_Msun": clump,
        "formed_mass_Msun": formed,
        "clump_fraction": frac,
        "nH_hmin_cm3": np.array([s.nH_hmin_cm3 for s in last], float),
        "nH_hmin_coefficient": float(np.median(coeffs)) if coeffs else None,
        "h_min_recommended_pc": smallest.recommendations.get("h_min_max_pc"),
    }


def make_figures(result) -> dict:
    """Draw every figure of a report.

    Parameters
    ----------
    result : AuditResult

    Returns
    -------
    dict
        ``{key: Figure}`` with keys ``"<i>_phase_stored"``, ``"<i>_phase_recomputed"``,
        ``"<i>_cumulative"``, ``"<i>_stars"`` (only when the snapshot has new stars),
        ``"<i>_criteria_plane"`` for snapshot index i, plus ``"comparison"`` for several
        snapshots (the last output of each run side by side), ``"time_series"`` when a run has
        several outputs (:func:`group_runs`) and ``"h_min_scan"`` when the runs differ only in
        h_min (at least three values, :func:`h_min_scan`).
    """
    snaps = result.snapshots
    scales = colour_scales(snaps)
    figs = {}
    drawer = _criteria_plane_drawer()
    for i, s in enumerate(snaps):
        figs.update(_snapshot_figures(i, s, scales, drawer))
    figs.update(_run_figures(snaps, scales))
    figs.update(halo_figures(result))  # haloes (zone fraction against halo mass) and runs against redshift
    return figs


def _snapshot_figures(i: int, s, scales, drawer) -> dict:
    """Phase diagrams, cumulative mass fraction, stellar map and criteria plane of snapshot ``i``."""
    figs = {}
    label = s.name + title_when(s)
    for kind in ("stored", "recomputed"):
        fig = _new_figure()
        ax = fig.add_subplot()
        mass = s.zone_mass_stored_Msun if kind == "stored" else s.zone_mass_recomputed_Msun
        H, xe, ye = _snapshot_phase(s, kind, scales.log_nH_range, scales.log_T_range)
        im = plot_phase_histogram(ax, H, xe, ye, log_nH_range=scales.log_nH_range,
                                  log_T_range=scales.log_T_range, norm=scales.phase_norm,
                                  zone_nH_min_cm3=s.zone_nH_min_cm3, zone_boundary=s.zone_boundary,
                                  zone_mass_Msun=mass, jeans_lines=s.jeans_lines, nH_hmin_cm3=s.nH_hmin_cm3,
                                  title=f"{label}: {kind} densities",
                                  density_label="n_H" if kind == "stored" else "n_H,recomputed")
        fig.colorbar(im, ax=ax, label="log gas mass per pixel [M$_\\odot$]")
        figs[f"{i}_phase_{kind}"] = fig
    fig = _new_figure(5.5, 4.2)
    plot_cumulative(fig.add_subplot(), {"stored": s.cumulative["stored"], "recomputed": s.cumulative["recomputed"]},
                    nH_hmin_cm3=s.nH_hmin_cm3, log_nH_range=scales.log_nH_range,
                    title=f"{label}: cumulative mass fraction")
    figs[f"{i}_cumulative"] = fig
    sm = s.star_map
    if has_stars(s) and scales.map_norm is not None and draws_map(s):
        fig = _new_figure(5.5, 5.0)
        fig.subplots_adjust(left=0.13, right=0.88, bottom=0.1, top=0.86)
        ax = fig.add_subplot()
        im = plot_star_map(ax, sm["x_pc"], sm["y_pc"], sm["masses_Msun"], radius_pc=scales.map_radius_pc,
                           norm=scales.map_norm, clump_x_pc=sm["clump_x_pc"], clump_y_pc=sm["clump_y_pc"],
                           clump_massive=sm["clump_massive"], title=f"{label}: new stars",
                           projection=_short_projection(sm.get("projection", "")),
                           image=map_image(sm, scales.map_radius_pc))
        fig.colorbar(im, ax=ax, label="stellar surface density [M$_\\odot$ pc$^{-2}$]", extend="min")
        figs[f"{i}_stars"] = fig
    fig = _new_figure()
    ax = fig.add_subplot()
    title = (f"{label}: m$_B$ = {format_number(s.resolution.get('particle_mass_Msun'))} M$_\\odot$, "
             f"$\\epsilon$ = {format_number(s.resolution.get('softening_pc'), unit='pc')}, "
             f"h$_{{min}}$ = {format_number(s.resolution.get('h_min_pc'), unit='pc')}")
    if drawer is not None:
        fig.set_size_inches(7.0, 5.5)
        method = s.condition_ii if s.condition_ii in ("fit", "root", "exact") else "fit"
        drawer(ax, s.resolution_obj if s.resolution_obj is not None else _resolution_for(s),
               condition_ii=s.condition_ii, method=method, title=_fit_title(title, 5.9, 9))
    else:
        plot_criteria_plane(ax, log_nH_range=scales.log_nH_range, log_T_range=scales.log_T_range,
                            zone_nH_min_cm3=s.zone_nH_min_cm3, zone_boundary=s.zone_boundary,
                            jeans_lines=s.jeans_lines, nH_hmin_cm3=s.nH_hmin_cm3, title=title)
    figs[f"{i}_criteria_plane"] = fig
    return figs


def _run_figures(snaps, scales) -> dict:
    """The figures over several snapshots: comparison, time series of each run, h_min scan."""
    figs = {}
    runs = group_runs(snaps)
    if len(snaps) > 1:
        figs["comparison"] = _comparison_figure(snaps, scales, runs)
    series = run_series(snaps, runs)
    if series:
        fig = Figure(figsize=(6.5, 7.0), dpi=DPI)
        axes = fig.subplots(3, 1, sharex=True)
        fig.subplots_adjust(left=0.14, right=0.96, bottom=0.08, top=0.94, hspace=0.12)
        plot_run_series(axes, series)
        axes[0].set_title("runaway-zone gas mass and stellar clumps over " + ("the run" if len(series) == 1 else
                                                                              f"{len(series)} runs"), fontsize=10)
        figs["time_series"] = fig
    scan = h_min_scan(snaps, runs)
    if scan is not None:
        fig = Figure(figsize=(6.5, 6.5), dpi=DPI)
        axes = fig.subplots(2, 1, sharex=True)
        fig.subplots_adjust(left=0.14, right=0.96, bottom=0.09, top=0.88, hspace=0.1)
        plot_h_min_scan(axes[0], axes[1], scan)
        fig.suptitle("h$_{min}$ scan: the same run at " + f"{len(scan['names'])} values of h$_{{min}}$", fontsize=10)
        figs["h_min_scan"] = fig
    return figs


def _short_projection(text: str) -> str:
    return "face-on" if str(text).startswith("face-on") else ("x-y" if str(text).startswith("x-y") else "")


def _resolution_for(s):
    """Rebuild the Resolution of a SnapshotAudit made without one (hand-made, in tests)."""
    import unyt

    from ..criteria.resolution import Resolution

    r = s.resolution
    return Resolution(particle_mass=r["particle_mass_Msun"] * unyt.Msun, softening=r["softening_pc"] * unyt.pc,
                      h_min=r["h_min_pc"] * unyt.pc, kernel=r.get("kernel", "wendland_c2"))


def comparison_snapshots(snapshots, runs=None) -> list:
    """Indices of the snapshots the comparison figure shows.

    The last output of each run when there are several runs, else every snapshot (at most 6).
    """
    runs = group_runs(snapshots) if runs is None else runs
    picks = [r[-1] for r in runs] if len(runs) > 1 else list(range(len(snapshots)))
    return picks[:6]


def _comparison_figure(snaps, scales, runs=None) -> Figure:
    """Side by side: recomputed phase diagram and stellar map of each run (the paper's Figs. 9/10)."""
    picks = [snaps[j] for j in comparison_snapshots(snaps, runs)]
    n = len(picks)
    with_stars = any(has_stars(s) for s in picks) and scales.map_norm is not None
    rows = 2 if with_stars else 1
    fig = Figure(figsize=(3.6 * n + 1.4, 3.7 * rows + 0.3), dpi=DPI)
    axes = fig.subplots(rows, n, squeeze=False)
    fig.subplots_adjust(left=0.07, right=0.88, bottom=0.08 if rows == 2 else 0.16, top=0.92 if rows == 2 else 0.86,
                        wspace=0.38, hspace=0.38)
    im_p = im_m = None
    for j, s in enumerate(picks):
        t = f", t = {format_number(s.time_Myr, unit='Myr')}" if s.time_Myr is not None else ""
        t = title_when(s) + t
        H, xe, ye = _snapshot_phase(s, "recomputed", scales.log_nH_range, scales.log_T_range)
        im_p = plot_phase_histogram(axes[0, j], H, xe, ye, log_nH_range=scales.log_nH_range,
                                    log_T_range=scales.log_T_range, norm=scales.phase_norm,
                                    zone_nH_min_cm3=s.zone_nH_min_cm3, zone_boundary=s.zone_boundary,
                                    zone_mass_Msun=s.zone_mass_recomputed_Msun, jeans_lines=None,
                                    nH_hmin_cm3=s.nH_hmin_cm3, title=f"{_run_label(s)}{t}",
                                    density_label="n_H,recomputed")
        if not with_stars:
            continue
        sm = s.star_map
        ax = axes[1, j]
        title = f"{s.clump_counts.get('count', 0)} clumps, {format_number(_clump_mass(s), 2)} M$_\\odot$"
        if has_stars(s):
            im_m = plot_star_map(ax, sm["x_pc"], sm["y_pc"], sm["masses_Msun"], radius_pc=scales.map_radius_pc,
                                 norm=scales.map_norm, clump_x_pc=sm["clump_x_pc"], clump_y_pc=sm["clump_y_pc"],
                                 clump_massive=sm["clump_massive"], title=title,
                                 image=map_image(sm, scales.map_radius_pc))
        else:
            _no_stars_panel(ax, title="no clumps", text="no stars formed")
    fig.colorbar(im_p, ax=list(axes[0]), label="log gas mass per pixel [M$_\\odot$]")
    if with_stars and im_m is not None:
        fig.colorbar(im_m, ax=list(axes[1]), label="new stars [M$_\\odot$ pc$^{-2}$]", extend="min")
    return fig
