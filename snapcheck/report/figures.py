"""The report's figures, drawn with matplotlib from arrays that :mod:`snapcheck.auditing` computed.

Each ``plot_*`` function draws one panel into a given Axes from plain float64 arrays in pc,
Msun, K and cm^-3 (the unit is in every argument's name), so it can be reused outside a report.
:func:`make_figures` lays the panels of an :class:`~snapcheck.auditing.AuditResult` out as figures,
with one colour scale per kind of panel shared by every snapshot of the report (as the paper's
Figs. 8-10: "both colour maps are logarithmic and span the same range across all simulations").

Figures are built on :class:`matplotlib.figure.Figure` with the Agg canvas (no pyplot, no
global state, no display needed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from matplotlib.colors import LogNorm, Normalize
from matplotlib.figure import Figure

__all__ = [
    "ColourScales",
    "colour_scales",
    "plot_phase_diagram",
    "plot_cumulative",
    "plot_star_map",
    "plot_criteria_plane",
    "plot_time_series",
    "make_figures",
    "PHASE_BINS",
    "MAP_BINS",
]

PHASE_BINS = (140, 100)
"""Pixels of the phase diagrams along log n_H and log T."""
MAP_BINS = 200
"""Pixels along each side of the stellar surface density map."""
ZONE_COLOUR = "tab:red"
JEANS_STYLES = {1: ":", 10: "--", 100: "-"}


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
    """

    log_nH_range: tuple
    log_T_range: tuple
    phase_norm: Normalize
    map_norm: LogNorm | None


def _phase_hist(nH_cm3, T_K, masses_Msun, log_nH_range, log_T_range, bins=PHASE_BINS):
    ok = (nH_cm3 > 0) & (T_K > 0) & np.isfinite(nH_cm3) & np.isfinite(T_K)
    H, xe, ye = np.histogram2d(np.log10(nH_cm3[ok]), np.log10(T_K[ok]), bins=bins,
                               range=[log_nH_range, log_T_range], weights=masses_Msun[ok])
    return H, xe, ye


def _map_hist(x_pc, y_pc, masses_Msun, radius_pc, bins=MAP_BINS):
    H, xe, ye = np.histogram2d(x_pc, y_pc, bins=bins, range=[[-radius_pc, radius_pc]] * 2, weights=masses_Msun)
    pixel_area = (2 * radius_pc / bins) ** 2
    return H / pixel_area, xe, ye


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
        for nH in (s.nH_stored, s.nH_recomputed):
            H, _, _ = _phase_hist(nH, s.temperatures, s.masses, (x0, x1), (y0, y1))
            if (H > 0).any():
                pmax.append(H.max())
                pmin.append(H[H > 0].min())
    phase_norm = Normalize(vmin=math.log10(min(pmin)) if pmin else 0.0, vmax=math.log10(max(pmax)) if pmax else 1.0)
    mmax, mmin = [], []
    for s in snapshots:
        sm = s.star_map
        if sm and len(sm.get("x_pc", [])):
            H, _, _ = _map_hist(sm["x_pc"], sm["y_pc"], sm["masses_Msun"], sm["radius_pc"])
            if (H > 0).any():
                mmax.append(H.max())
                mmin.append(H[H > 0].min())
    map_norm = LogNorm(vmin=max(min(mmin), max(mmax) * 1e-5), vmax=max(mmax)) if mmax else None
    return ColourScales((x0, x1), (y0, y1), phase_norm, map_norm)


def plot_phase_diagram(ax, nH_cm3, T_K, masses_Msun, *, log_nH_range, log_T_range, norm, zone_nH_min_cm3=math.inf,
                       zone_boundary=None, zone_mass_Msun=0.0, jeans_lines=None, nH_hmin_cm3=math.inf,
                       title="", density_label="n_H"):
    """Draw a density-temperature diagram coloured by log gas mass per pixel (the paper's Fig. 8).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    nH_cm3, T_K, masses_Msun : numpy.ndarray, shape (N,)
        Hydrogen number density [cm^-3], temperature [K] and mass [Msun] of each gas particle.
    log_nH_range, log_T_range : tuple of float
        Axis limits in log10 cm^-3 and log10 K.
    norm : matplotlib.colors.Normalize
        Colour scale of log10 (mass per pixel [Msun]); share it across panels.
    zone_nH_min_cm3 : float
        Condition (i) of the runaway collapse zone, n_H > n_H,hmin (eq. 9).
    zone_boundary : tuple of numpy.ndarray, optional
        ``(nH_cm3, T_K)``: condition (ii), the zone is below this temperature (eq. 10).
    zone_mass_Msun : float
        Gas mass in the zone, printed as log M_zone [Msun] when positive (as in Fig. 9).
    jeans_lines : dict, optional
        ``{N: (nH_cm3, T_K)}``: where the softened Jeans mass equals N particle masses.
    nH_hmin_cm3 : float
        n_H at which h reaches h_min (eq. 8), marked with a dotted vertical line.
    title : str

    Returns
    -------
    matplotlib.image.AxesImage
        For a colour bar.
    """
    H, xe, ye = _phase_hist(nH_cm3, T_K, masses_Msun, log_nH_range, log_T_range)
    with np.errstate(divide="ignore"):
        img = np.where(H > 0, np.log10(np.where(H > 0, H, 1.0)), np.nan)
    im = ax.imshow(img.T, origin="lower", extent=[xe[0], xe[-1], ye[0], ye[-1]], aspect="auto", norm=norm,
                   cmap="viridis", interpolation="nearest")
    x0, x1 = log_nH_range
    y0, y1 = log_T_range
    if zone_boundary is not None and math.isfinite(zone_nH_min_cm3) and zone_nH_min_cm3 > 0:
        nb, Tb = (np.asarray(a, float) for a in zone_boundary)
        sel = (nb >= zone_nH_min_cm3) & np.isfinite(Tb) & (Tb > 0)
        if sel.any():
            xs = np.concatenate([[math.log10(zone_nH_min_cm3)], np.log10(nb[sel])])
            ys = np.concatenate([[np.interp(xs[0], np.log10(nb[sel]), np.log10(Tb[sel]))], np.log10(Tb[sel])])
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
                   label=f"n$_{{H,hmin}}$ = {nH_hmin_cm3:.3g} cm$^{{-3}}$")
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
    ax.set_title(title, fontsize=10)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="lower right", fontsize=7, framealpha=0.8)
    return im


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
        ax.axvline(nH_hmin_cm3, color="k", ls=":", lw=1.2, label=f"n$_{{H,hmin}}$ = {nH_hmin_cm3:.3g} cm$^{{-3}}$")
    ax.set_xscale("log")
    ax.set_yscale("log")
    if log_nH_range:
        ax.set_xlim(10 ** log_nH_range[0], 10 ** log_nH_range[1])
    ax.set_xlabel("n$_H$ [cm$^{-3}$]")
    ax.set_ylabel("gas mass fraction above n$_H$")
    ax.set_title(title, fontsize=10)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)


def plot_star_map(ax, x_pc, y_pc, masses_Msun, *, radius_pc, norm, clump_x_pc=(), clump_y_pc=(),
                  clump_massive=(), title="", projection=""):
    """Draw the stellar surface density within ``radius_pc`` with clumps marked (the paper's Fig. 9).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    x_pc, y_pc, masses_Msun : numpy.ndarray, shape (N,)
        Projected star positions [pc] relative to the centre, and masses [Msun].
    radius_pc : float
        Half the map's side [pc] (25 kpc in the paper).
    norm : matplotlib.colors.LogNorm or None
        Colour scale of the surface density [Msun pc^-2]; share it across panels.
    clump_x_pc, clump_y_pc : array_like
        Projected clump centres [pc]; circles, or diamonds where ``clump_massive`` (> 1e8 Msun).
    title, projection : str
    """
    kpc = 1e-3
    r = radius_pc * kpc
    ax.set_facecolor("black")
    if len(x_pc) and norm is not None:
        H, xe, ye = _map_hist(np.asarray(x_pc), np.asarray(y_pc), np.asarray(masses_Msun), radius_pc)
        img = np.where(H > 0, H, np.nan)
        im = ax.imshow(img.T, origin="lower", extent=[-r, r, -r, r], norm=norm, cmap="magma",
                       interpolation="nearest")
    else:
        im = None
        ax.text(0.5, 0.5, "no star particles", transform=ax.transAxes, ha="center", va="center", color="white")
    cx, cy = np.asarray(clump_x_pc, float) * kpc, np.asarray(clump_y_pc, float) * kpc
    massive = np.asarray(clump_massive, bool) if len(clump_massive) else np.zeros(cx.size, bool)
    if cx.size:
        ax.scatter(cx[~massive], cy[~massive], s=60, facecolors="none", edgecolors="cyan", lw=1,
                   label="clump")
        if massive.any():
            ax.scatter(cx[massive], cy[massive], s=80, marker="D", facecolors="none", edgecolors="lime", lw=1.2,
                       label="clump > 1e8 M$_\\odot$")
        ax.legend(loc="lower right", fontsize=7)
    ax.set_xlim(-r, r)
    ax.set_ylim(-r, r)
    ax.set_aspect("equal")
    ax.set_xlabel("x [kpc]")
    ax.set_ylabel("y [kpc]")
    ax.set_title(title + (f"\n{projection}" if projection else ""), fontsize=9)
    return im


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
    """Draw M_zone (stored and recomputed) and the clump count against time for one run's snapshots."""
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
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=7, loc="upper left")
    ax.set_title(title, fontsize=10)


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
    fig = Figure(figsize=(w, h), dpi=100)
    fig.subplots_adjust(left=0.12, right=0.97, bottom=0.12, top=0.9)
    return fig


def make_figures(result) -> dict:
    """Draw every figure of a report.

    Parameters
    ----------
    result : AuditResult

    Returns
    -------
    dict
        ``{key: Figure}`` with keys ``"<i>_phase_stored"``, ``"<i>_phase_recomputed"``,
        ``"<i>_cumulative"``, ``"<i>_stars"``, ``"<i>_criteria_plane"`` for snapshot index i, plus
        ``"comparison"`` for several snapshots and ``"time_series"`` when they are one run.
    """
    snaps = result.snapshots
    scales = colour_scales(snaps)
    figs = {}
    drawer = _criteria_plane_drawer()
    for i, s in enumerate(snaps):
        label = s.name
        for kind, nH in (("stored", s.nH_stored), ("recomputed", s.nH_recomputed)):
            fig = _new_figure()
            ax = fig.add_subplot()
            mass = s.zone_mass_stored_Msun if kind == "stored" else s.zone_mass_recomputed_Msun
            im = plot_phase_diagram(ax, nH, s.temperatures, s.masses, log_nH_range=scales.log_nH_range,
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
        fig = _new_figure(5.5, 5.0)
        ax = fig.add_subplot()
        sm = s.star_map
        im = plot_star_map(ax, sm["x_pc"], sm["y_pc"], sm["masses_Msun"], radius_pc=sm["radius_pc"],
                           norm=scales.map_norm, clump_x_pc=sm["clump_x_pc"], clump_y_pc=sm["clump_y_pc"],
                           clump_massive=sm["clump_massive"],
                           title=f"{label}: stars within {sm['radius_pc'] / 1e3:.3g} kpc",
                           projection=sm.get("projection", ""))
        if im is not None:
            fig.colorbar(im, ax=ax, label="stellar surface density [M$_\\odot$ pc$^{-2}$]")
        figs[f"{i}_stars"] = fig
        fig = _new_figure()
        ax = fig.add_subplot()
        title = (f"{label}: m$_B$ = {s.resolution.get('particle_mass_Msun'):.3g} M$_\\odot$, "
                 f"$\\epsilon$ = {s.resolution.get('softening_pc'):.3g} pc, "
                 f"h$_{{min}}$ = {s.resolution.get('h_min_pc'):.3g} pc")
        if drawer is not None:
            fig.set_size_inches(7.0, 5.5)
            method = s.condition_ii if s.condition_ii in ("fit", "root", "exact") else "fit"
            drawer(ax, s.resolution_obj if s.resolution_obj is not None else _resolution_for(s),
                   condition_ii=s.condition_ii, method=method, title=title)
        else:
            plot_criteria_plane(ax, log_nH_range=scales.log_nH_range, log_T_range=scales.log_T_range,
                                zone_nH_min_cm3=s.zone_nH_min_cm3, zone_boundary=s.zone_boundary,
                                jeans_lines=s.jeans_lines, nH_hmin_cm3=s.nH_hmin_cm3, title=title)
        figs[f"{i}_criteria_plane"] = fig
    if len(snaps) > 1:
        figs["comparison"] = _comparison_figure(snaps, scales)
    if result.same_run:
        fig = _new_figure(6.5, 4.2)
        plot_time_series(fig.add_subplot(), [s.time_Myr for s in snaps], [s.zone_mass_stored_Msun for s in snaps],
                         [s.zone_mass_recomputed_Msun for s in snaps], [s.clump_counts.get("count", 0) for s in snaps],
                         title="runaway-zone mass and stellar clumps over the run")
        figs["time_series"] = fig
    return figs


def _resolution_for(s):
    """Rebuild the Resolution of a SnapshotAudit made without one (hand-made, in tests)."""
    import unyt

    from ..criteria.resolution import Resolution

    r = s.resolution
    return Resolution(particle_mass=r["particle_mass_Msun"] * unyt.Msun, softening=r["softening_pc"] * unyt.pc,
                      h_min=r["h_min_pc"] * unyt.pc, kernel=r.get("kernel", "wendland_c2"))


def _comparison_figure(snaps, scales) -> Figure:
    """Side by side: recomputed phase diagram and stellar map of each snapshot (the paper's Figs. 9/10)."""
    n = min(len(snaps), 6)
    with_stars = any(len(s.star_map.get("x_pc", [])) for s in snaps)
    rows = 2 if with_stars else 1
    fig = Figure(figsize=(3.4 * n + 1.2, 3.4 * rows), dpi=90)
    axes = fig.subplots(rows, n, squeeze=False)
    fig.subplots_adjust(left=0.08, right=0.9, bottom=0.1 if rows == 2 else 0.16, top=0.94 if rows == 2 else 0.9,
                        wspace=0.35, hspace=0.35)
    im_p = im_m = None
    for j, s in enumerate(snaps[:n]):
        im_p = plot_phase_diagram(axes[0, j], s.nH_recomputed, s.temperatures, s.masses,
                                  log_nH_range=scales.log_nH_range, log_T_range=scales.log_T_range,
                                  norm=scales.phase_norm, zone_nH_min_cm3=s.zone_nH_min_cm3,
                                  zone_boundary=s.zone_boundary, zone_mass_Msun=s.zone_mass_recomputed_Msun,
                                  jeans_lines=None, nH_hmin_cm3=s.nH_hmin_cm3, title=s.name,
                                  density_label="n_H,recomputed")
        if not with_stars:
            continue
        sm = s.star_map
        im = plot_star_map(axes[1, j], sm["x_pc"], sm["y_pc"], sm["masses_Msun"], radius_pc=sm["radius_pc"],
                           norm=scales.map_norm, clump_x_pc=sm["clump_x_pc"], clump_y_pc=sm["clump_y_pc"],
                           clump_massive=sm["clump_massive"], title=s.name)
        im_m = im if im is not None else im_m
    fig.colorbar(im_p, ax=list(axes[0]), label="log gas mass per pixel [M$_\\odot$]")
    if with_stars and im_m is not None:
        fig.colorbar(im_m, ax=list(axes[1]), label="M$_\\odot$ pc$^{-2}$")
    return fig
