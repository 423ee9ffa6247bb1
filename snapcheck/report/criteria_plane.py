"""Draw the criteria of a Resolution in the density-temperature plane (the paper's Figs. 4-8).

The numbers come from :func:`snapcheck.criteria.plane.criteria_plane`; this module only draws
them on a matplotlib Axes. Used by ``snapcheck criteria --plot`` and by the audit report.

Examples
--------
>>> from matplotlib.figure import Figure
>>> from snapcheck.criteria import Resolution
>>> fig = Figure()
>>> curves = draw_criteria_plane(fig.add_subplot(), Resolution.preset("EAGLE"), n_nH=61, n_T=41)
>>> round(curves.nH_hmin_cm3, 1)
79.8
"""

from __future__ import annotations

import numpy as np
from matplotlib.patches import Rectangle

from ..criteria.plane import PlaneCurves, criteria_plane
from ..units import format_number
from .layout import FONT_PT, TITLE_PT, Layout

__all__ = ["draw_criteria_plane", "criteria_plane_figure"]

_ZONE_COLOUR = "tab:red"
_JEANS_STYLES = {1: ":", 10: "--", 100: "-"}


def draw_criteria_plane(ax, resolution, *, log_nH_range=(-4.0, 8.0), log_T_range=(0.5, 8.0),
                        kernel: str = "wendland_c2", method: str = "fit", condition_ii: str = "fit",
                        n_nH: int = 241, n_T: int = 151, contours: bool = True, legend: bool = True,
                        title: str | None = None) -> PlaneCurves:
    """Draw the density-temperature plane of ``resolution`` on ``ax``.

    Shows the runaway collapse zone (shaded, sec. 3.1), contours of log M_J,s [Msun] (Fig. 4),
    lambda_J,N = l_smooth and lambda_J,s = l_smooth (Figs. 5, 6), l_soft = l_smooth (Fig. 7),
    M_J,s = 1/10/100 m_B (Fig. 8), EAGLE's effective EOS (eq. 12) and the WNM/CNM/MC patches.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    resolution : snapcheck.criteria.Resolution
    log_nH_range, log_T_range : (float, float)
        Axis limits in log10 cm^-3 and log10 K.
    kernel, method, condition_ii : str
        Passed to :func:`snapcheck.criteria.plane.criteria_plane`.
    n_nH, n_T : int
        Grid resolution of the contours.
    contours : bool
        Draw the softened Jeans mass contours.
    legend : bool
        Draw a legend inside the axes (:func:`criteria_plane_figure` puts it under them instead).
    title : str, optional
        Defaults to the resolution's name and parameters.

    Returns
    -------
    PlaneCurves
        The numbers that were drawn.
    """
    c = criteria_plane(resolution, log_nH_range, log_T_range, n_nH, n_T, kernel=kernel, method=method,
                       condition_ii=condition_ii)
    x = c.log_nH
    y0, y1 = float(log_T_range[0]), float(log_T_range[1])

    if contours:
        levels = np.arange(np.floor(np.nanmin(c.log_M_Js)), np.ceil(np.nanmax(c.log_M_Js)) + 1.0, 1.0)
        cs = ax.contour(x, c.log_T, c.log_M_Js, levels=levels, colors="0.55", linewidths=0.6)
        ax.clabel(cs, fmt="%d", fontsize=FONT_PT, inline=True)
        ax.plot([], [], color="0.55", lw=0.6, label=r"log $M_{\rm J,s}$ [M$_\odot$]")

    with np.errstate(divide="ignore", invalid="ignore"):
        zone_logT = np.log10(c.zone_T_boundary)
    inside = np.isfinite(zone_logT)
    if np.any(inside):
        ax.fill_between(x, y0, np.clip(zone_logT, y0, y1), where=inside, color=_ZONE_COLOUR, alpha=0.35,
                        lw=0, label=f"runaway collapse zone (ii: {c.condition_ii})")
    if np.isfinite(c.nH_hmin_cm3) and log_nH_range[0] < np.log10(c.nH_hmin_cm3) < log_nH_range[1]:
        ax.axvline(np.log10(c.nH_hmin_cm3), color=_ZONE_COLOUR, ls=":", lw=1.0,
                   label=r"$n_{\rm H,hmin}$ (eq. 8)")

    with np.errstate(divide="ignore", invalid="ignore"):
        ax.plot(x, np.log10(c.T_lambda_N_eq_l_smooth), color="tab:green", ls="--", lw=1.6,
                label=r"$\lambda_{\rm J,N} = l_{\rm smooth}$")
        ax.plot(x, np.log10(c.T_lambda_s_eq_l_smooth), color="k", ls="-", lw=1.6,
                label=r"$\lambda_{\rm J,s} = l_{\rm smooth}$")
        for n_p, T in c.jeans_lines.items():
            ax.plot(x, np.log10(T), color="tab:blue", ls=_JEANS_STYLES.get(n_p, "-."), lw=0.9,
                    label=rf"$M_{{\rm J,s}} = {n_p}\,m_{{\rm B}}$")
        ax.plot(x, np.log10(c.eagle_eos_T), color="0.4", lw=3.0, alpha=0.6, label="EAGLE effective EOS (eq. 12)")
    if np.isfinite(c.nH_l_soft_eq_l_smooth) and log_nH_range[0] < np.log10(c.nH_l_soft_eq_l_smooth) < log_nH_range[1]:
        ax.axvline(np.log10(c.nH_l_soft_eq_l_smooth), color="tab:purple", ls="-.", lw=1.2,
                   label=r"$l_{\rm soft} = l_{\rm smooth}$")

    for name, (n_lo, n_hi, t_lo, t_hi) in c.ism_phases.items():
        ax.add_patch(Rectangle((np.log10(n_lo), np.log10(t_lo)), np.log10(n_hi / n_lo), np.log10(t_hi / t_lo),
                               color="k", alpha=0.55, lw=0))
        ax.text(np.log10(n_lo * n_hi) / 2, np.log10(t_hi) + 0.08, name, ha="center", va="bottom", fontsize=FONT_PT)

    ax.set_xlim(*log_nH_range)
    ax.set_ylim(y0, y1)
    ax.set_xlabel(r"log $n_{\rm H}$ [cm$^{-3}$]")
    ax.set_ylabel(r"log $T$ [K]")
    if title is None:
        r = resolution
        h = "unknown" if r.h_min is None else format_number(float(r.h_min.v), unit='pc')
        title = (f"{r.name + ': ' if r.name else ''}$m_B$ = {format_number(float(r.particle_mass.v))} M$_\\odot$, "
                 f"$\\epsilon$ = {format_number(float(r.softening.v), unit='pc')} ({r.softening_mode}),\n$h_{{min}}$ = {h}")
    ax.set_title(title, fontsize=TITLE_PT)
    if legend:
        ax.legend(fontsize=FONT_PT, loc="upper left", framealpha=0.85)
    return c


def criteria_plane_figure(resolution, width_in: float = 6.4, panel_in: float = 4.2, dpi: int | None = None, **kw):
    """A matplotlib Figure (Agg canvas, no display needed) with :func:`draw_criteria_plane` on it.

    The legend is under the axes (it covers no curve) and the title has its own band above them;
    the figure's height follows from the legend's (:class:`snapcheck.report.layout.Layout`).

    Parameters
    ----------
    resolution : snapcheck.criteria.Resolution
    width_in, panel_in : float
        Figure width and the axes' height [inch].
    dpi : int, optional
        Default :data:`snapcheck.report.layout.DPI`.
    **kw
        As for :func:`draw_criteria_plane` (but ``legend``).

    Returns
    -------
    (matplotlib.figure.Figure, PlaneCurves)
    """
    lay = Layout(width_in, panel_in, top_in=0.65)
    if dpi is not None:
        lay.fig.set_dpi(dpi)
    ax = lay.axes[0]
    curves = draw_criteria_plane(ax, resolution, legend=False, **kw)
    lay.legend(ax.get_legend_handles_labels()[0])
    return lay.fig, curves
