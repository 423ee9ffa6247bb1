"""The report's haloes, modes and redshift series: figures and page sections (draws, never computes).

What a cosmologist reads first: which haloes hold the runaway-zone gas and how much of each halo's
gas it is (the most affected haloes, by zone mass and by zone fraction above a halo-mass cut, and
zone fraction against halo mass for every halo), why the audit is in box or galaxy mode, and the
outputs of one run against redshift (h_min and softening in effect, the zone masses, the fraction
of the gas at h_min, the redshift where the softening switches from comoving to maximal physical).
Every number comes from the audit (:mod:`snapcheck.stages.haloes`, :mod:`snapcheck.stages.series`);
every table and figure title of a cosmological output says its z and a.

:func:`halo_figures` returns ``{"<i>_haloes": Figure}`` per snapshot with a halo catalogue and
``{"series_redshift_<k>": Figure}`` per run of several outputs against redshift;
:func:`halo_section` and :func:`series_section` the HTML of a snapshot's haloes and of the runs.
"""

from __future__ import annotations

import base64
import html
import math

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from ..stages.figure_data import STAR_MAP_RADIUS_PC
from ..units import format_number

__all__ = ["when", "title_when", "draws_map", "halo_figures", "halo_section", "series_section", "mode_paragraph",
           "clump_location", "HALO_FIGURE_CAPTION", "SERIES_CAPTION"]

HALO_FIGURE_CAPTION = (
    "Each halo of the catalogue: the fraction of its gas mass in the runaway collapse zone (recomputed densities) "
    "against its mass [Msun] (the catalogue's); point area: the halo's gas mass; triangles on the bottom edge: no "
    "zone gas; dashed: the halo-mass cut of the zone-fraction ranking. Every halo is in haloes.csv.")
SERIES_CAPTION = (
    "The outputs of one run against redshift: top, gas mass in the runaway collapse zone [Msun] with the "
    "recomputed (filled) and stored (open) densities (triangles on the bottom edge: zero) and, right axis, the "
    "mass fraction of the gas held at h_min; bottom, the Plummer-equivalent softening and h_min in effect at each "
    "output [physical pc]; dotted: the redshift where the softening switches from comoving to maximal physical.")
_DPI = 150
_TOP_COLUMNS = (("halo_id", "halo ID", None), ("halo_mass_Msun", "halo mass [Msun]", 3),
                ("gas_mass_Msun", "gas mass [Msun]", 3), ("zone_mass_recomputed_Msun", "M_zone recomputed [Msun]", 3),
                ("zone_mass_stored_Msun", "M_zone stored [Msun]", 3), ("zone_fraction", "zone fraction of the gas", 3),
                ("fraction_at_h_min", "fraction at h_min", 3), ("ratio_median", "rho_rec/rho median", 4),
                ("ratio_p99", "rho_rec/rho p99", 3), ("star_mass_Msun", "star mass [Msun]", 3),
                ("clump_count", "clumps", None))


def _e(x) -> str:
    return html.escape(str(x), quote=True)


def _num(x, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return format_number(float(x), digits)


def _table(rows: list, header: list) -> str:
    out = ['<div class="scroll"><table><thead><tr>', *[f"<th>{_e(h)}</th>" for h in header], "</tr></thead><tbody>"]
    out += ["<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows]
    out.append("</tbody></table></div>")
    return "".join(out)


def _figure(png: bytes, alt: str, caption: str) -> str:
    data = base64.b64encode(png).decode("ascii")
    return (f'<div class="figs"><figure><img src="data:image/png;base64,{data}" alt="{_e(alt)}">'
            f"<figcaption>{_e(caption)}</figcaption></figure></div>")


def when(s) -> str:
    """``"z = 2.5 (a = 0.2857), t = 2628 Myr"`` for a cosmological output, ``"t = 78.2 Myr"`` otherwise."""
    t = f"t = {format_number(s.info.time_Myr, 4, unit='Myr')}" if s.info.time_Myr is not None else ""
    if s.info.redshift is None:
        return t
    z = f"z = {format_number(s.info.redshift, 4)} (a = {format_number(s.scale_factor, 4)})"
    return f"{z}, {t}" if t else z


def title_when(s) -> str:
    """The suffix of a figure title: ``", z = 2.5"`` for a cosmological output, else ``""``."""
    return f", z = {format_number(s.info.redshift, 3)}" if s.info.redshift is not None else ""


def draws_map(s) -> bool:
    """Whether the report draws the snapshot's stellar map: in galaxy mode, and in box mode when the map covers the box.

    The map is the stars within 25 kpc of the centre (half the box in a smaller periodic box,
    :func:`snapcheck.stages.figure_data.map_radius_limit`): in box mode a map of the box centre of
    a larger volume would be a map of nothing in particular.
    """
    if getattr(s, "mode", "galaxy") != "box":
        return True
    return float((s.figure_data.star_map or {}).get("radius_pc", STAR_MAP_RADIUS_PC)) < STAR_MAP_RADIUS_PC


def mode_paragraph(s) -> str:
    """The sentence that says the audit's mode and why."""
    reason = s.mode_reason or f"{s.mode} mode"
    head, sep, rest = reason.partition(": ")
    if not sep:
        head, rest = f"{s.mode} mode", reason
    return f"<p><b>{_e(head[0].upper() + head[1:])}</b>: {_e(rest)}.</p>"


def clump_location(cl: dict) -> str:
    """How the clumps are located: outside the inner 3 kpc (galaxy mode), or in haloes (box mode)."""
    if cl.get("count_outside_centre") is None:
        return "no galaxy centre (box mode: the clumps are located in the haloes)"
    return f"{cl['count_outside_centre']} outside the inner 3 kpc"


# ----------------------------------------------------------------------------------------------
# figures
def _halo_figure(s) -> Figure:
    h = s.haloes
    t = h.haloes
    fig = Figure(figsize=(6.0, 4.5), dpi=_DPI)
    fig.subplots_adjust(left=0.13, right=0.96, bottom=0.13, top=0.88)
    ax = fig.add_subplot()
    mass = t["halo_mass_Msun"].to_numpy(float)
    frac = t["zone_fraction"].to_numpy(float)
    gas = t["gas_mass_Msun"].to_numpy(float)
    ok = np.isfinite(mass) & (mass > 0)
    size = 12.0 + 120.0 * np.sqrt(gas / gas[ok].max()) if ok.any() and np.nanmax(gas[ok]) > 0 else np.full(len(t), 12)
    some = ok & (frac > 0)
    floor = 10 ** np.floor(np.log10(frac[some].min())) / 3 if some.any() else 1e-3
    if some.any():
        ax.scatter(mass[some], frac[some], s=size[some], c="tab:red", alpha=0.7, edgecolors="k", linewidths=0.4,
                   label="haloes with zone gas")
    else:
        ax.text(0.5, 0.5, "no halo holds runaway-zone gas", transform=ax.transAxes, ha="center", va="center",
                fontsize=10, color="0.3")
    none = ok & ~(frac > 0)
    ax.scatter(mass[none], np.full(int(none.sum()), floor), s=20, marker="v", c="0.5",
               label="no zone gas")
    if ok.any():
        ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_ylim(floor / 1.5, 1.5)
    if h.mass_cut_Msun > 0 and ok.any():
        ax.axvline(h.mass_cut_Msun, ls="--", c="0.3", lw=1, label=f"cut {format_number(h.mass_cut_Msun, 2)} M$_\\odot$")
    ax.set_xlabel("halo mass [M$_\\odot$]")
    ax.set_ylabel("runaway-zone fraction of the gas mass")
    ax.set_title(f"{s.name}{title_when(s)}: {len(t)} {h.catalogue.level} ({h.catalogue.kind})", fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    return fig


def _rule_curve(a, values, a_switch, a_grid):
    """A quantity proportional to the softening in effect: a x comoving value before ``a_switch``, constant after."""
    a, values = np.asarray(a, float), np.asarray(values, float)
    ok = np.isfinite(values) & (values > 0)
    if a_switch is None or not ok.any():
        return None
    ref = np.flatnonzero(ok)[-1]
    top = values[ref] * (a_switch / a[ref] if a[ref] < a_switch else 1.0)  # the maximal physical value
    return top * np.minimum(a_grid / a_switch, 1.0)


def _series_figure(audits, series) -> Figure:
    table = series.table(audits)
    z = table["redshift"].to_numpy(float)
    a = table["scale_factor"].to_numpy(float)
    fig = Figure(figsize=(6.5, 6.0), dpi=_DPI)
    top, bottom = fig.subplots(2, 1, sharex=True)
    fig.subplots_adjust(left=0.14, right=0.86, bottom=0.09, top=0.93, hspace=0.08)
    x = 1.0 + z
    zone_r, zone_s = (table[c].to_numpy(float) for c in ("zone_mass_recomputed_Msun", "zone_mass_stored_Msun"))
    positive = np.concatenate([zone_r[zone_r > 0], zone_s[zone_s > 0]])
    floor = positive.min() / 10 if positive.size else 1.0
    for values, style, filled, label in ((zone_r, "o-", True, "M$_{zone}$ recomputed"),
                                         (zone_s, "s--", False, "M$_{zone}$ stored")):
        shown = np.where(values > 0, values, np.nan)
        top.plot(x, shown, style, c="tab:red", mfc="tab:red" if filled else "none", label=label)
        zero = ~(values > 0)
        top.plot(x[zero], np.full(int(zero.sum()), floor), "v", c="tab:red", mfc="tab:red" if filled else "none")
    top.set_yscale("log")
    top.set_ylim(floor / 2, (positive.max() if positive.size else 1.0) * 5)
    if not positive.size:
        top.text(0.5, 0.5, "no runaway-zone gas in any output", transform=top.transAxes, ha="center", va="center",
                 fontsize=10, color="0.3")
        top.yaxis.set_major_formatter(NullFormatter())
        top.yaxis.set_minor_formatter(NullFormatter())
    top.set_ylabel("M$_{zone}$ [M$_\\odot$]")
    twin = top.twinx()
    twin.plot(x, table["fraction_at_h_min"].to_numpy(float), "d:", c="tab:blue", label="fraction at h$_{min}$")
    twin.set_ylabel("mass fraction at h$_{min}$", color="tab:blue")
    twin.set_ylim(0, max(1e-3, float(np.nanmax(table["fraction_at_h_min"].to_numpy(float)))) * 1.3)
    handles = top.get_legend_handles_labels()[0] + twin.get_legend_handles_labels()[0]
    top.legend(handles, [h.get_label() for h in handles], fontsize=7, loc="upper left")
    a_sw = None if series.switch_redshift is None else 1.0 / (1.0 + series.switch_redshift)
    a_grid = np.geomspace(a.min(), a.max(), 200)
    for column, marker, colour, label in (("softening_pc", "o", "k", "softening $\\epsilon$"),
                                          ("h_min_pc", "s", "tab:green", "h$_{min}$")):
        values = table[column].to_numpy(float)
        shown = np.where(values > 0, values, np.nan)
        bottom.plot(x, shown, marker, c=colour, label=f"{label} in effect" if np.isfinite(shown).any() else
                    f"{label} = 0 (none)")
        curve = _rule_curve(a, values, a_sw, a_grid)
        if curve is not None:
            bottom.plot(1.0 / a_grid, curve, "-", c=colour, lw=0.8, alpha=0.6)
    bottom.set_yscale("log")
    bottom.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
    bottom.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: format_number(v, 2)))
    bottom.yaxis.set_minor_formatter(NullFormatter())
    bottom.set_ylabel("physical length [pc]")
    bottom.set_xscale("log")
    bottom.invert_xaxis()  # time runs to the right
    ticks = np.unique(np.round(z, 3))
    bottom.set_xticks(1.0 + ticks)
    bottom.set_xticklabels([format_number(v, 3) for v in ticks])
    bottom.minorticks_off()
    bottom.set_xlabel("redshift z")
    if a_sw is not None:
        for ax in (top, bottom):
            ax.axvline(1.0 + series.switch_redshift, ls=":", c="0.4")
        bottom.text(1.0 + series.switch_redshift, 0.03, f" softening: comoving | maximal physical (z = "
                    f"{format_number(series.switch_redshift, 3)})", transform=bottom.get_xaxis_transform(), fontsize=7,
                    ha="center", va="bottom", color="0.3", backgroundcolor="w")
    bottom.legend(fontsize=7, loc="upper left")
    top.set_title(f"one run, {len(table)} outputs from z = {format_number(z.max(), 3)} to z = "
                  f"{format_number(z.min(), 3)}", fontsize=10)
    return fig


def halo_figures(result) -> dict:
    """``{"<i>_haloes": zone fraction against halo mass}`` per snapshot with haloes, ``{"series_redshift_<k>": ...}`` per run against z."""
    figs = {}
    for i, s in enumerate(result.snapshots):
        if s.haloes is not None and len(s.haloes.haloes):
            figs[f"{i}_haloes"] = _halo_figure(s)
    for k, series in enumerate(result.series):
        if len(series.indices) > 1 and series.against == "redshift":
            figs[f"series_redshift_{k}"] = _series_figure(result.snapshots, series)
    return figs


# ----------------------------------------------------------------------------------------------
# page sections
def _top_rows(frame) -> list:
    return [[_e(int(r[c])) if digits is None else _num(r[c], digits) for c, _, digits in _TOP_COLUMNS]
            for r in frame.to_dict(orient="records")]


def halo_section(i: int, s, pngs: dict) -> list:
    """The haloes of snapshot ``i`` (its SnapshotAudit ``s``): the catalogue, totals, the most affected, the figure."""
    parts = ["<h3>Haloes</h3>", mode_paragraph(s)]
    h = s.haloes
    if h is None:
        note = next((n for n in s.notes if "halo catalogue" in n or "per-halo audit" in n), None)
        if s.mode == "box" and note:
            parts.append(f"<p>No per-halo audit: {_e(note)}.</p>")
        return parts if s.mode == "box" or note else []
    cat, tot, out = h.catalogue, h.totals(), h.outside
    in_h = tot["in_haloes"]
    parts.append(f"<p>{_e(cat.describe())}. {len(h.haloes)} {_e(cat.level)} at {_e(when(s))}: "
                 f"{_num(in_h['gas_mass_Msun'])} Msun of gas in them ({in_h['gas_count']} particles), "
                 f"{_num(out['gas_mass_Msun'])} Msun outside every halo. Runaway-zone gas (recomputed densities): "
                 f"{_num(in_h['zone_mass_recomputed_Msun'])} Msun in haloes, {_num(out['zone_mass_recomputed_Msun'])} "
                 f"Msun outside; the rows add up to the snapshot's {_num(tot['all']['zone_mass_recomputed_Msun'])} "
                 f"Msun. Every halo is in haloes.csv.</p>")
    header = [label for _, label, _ in _TOP_COLUMNS]
    top = h.top_by_zone_mass()
    if len(top):
        parts.append(f"<p>The {len(top)} haloes with most runaway-zone gas:</p>")
        parts.append(_table(_top_rows(top), header))
    else:
        parts.append("<p>No halo holds gas in the runaway collapse zone.</p>")
    frac = h.top_by_zone_fraction()
    if len(frac):
        parts.append(f"<p>The {len(frac)} haloes of at least {_num(h.mass_cut_Msun)} Msun with the largest zone "
                     "fraction of their gas:</p>")
        parts.append(_table(_top_rows(frac), header))
    if f"{i}_haloes" in pngs:
        parts.append(_figure(pngs[f"{i}_haloes"], f"{s.name} haloes", HALO_FIGURE_CAPTION))
    return parts


def series_section(result, pngs: dict) -> list:
    """The runs of several outputs: one table per run in time order (z and a when cosmological), and its figure."""
    parts = []
    for k, series in enumerate(result.series):
        if len(series.indices) < 2:
            continue
        table = series.table(result.snapshots)
        cosmo = series.against == "redshift"
        parts.append("<h2>The run across redshift</h2>" if cosmo else "<h2>The run over time</h2>")
        rules = ", ".join(f"{_e(key)} = {_e(value)}" for key, value in series.rules.items())
        switch = (f"; the softening switches from comoving to maximal physical at z = "
                  f"{_num(series.switch_redshift)}" if series.switch_redshift is not None else "")
        parts.append(f"<p>{len(table)} outputs of one run (the same code, run identity and particle mass; the "
                     f"softening and h_min rules {rules}){switch}.</p>")
        rows = []
        for r in table.to_dict(orient="records"):
            rows.append([_e(r["snapshot"]), _num(r["redshift"], 4), _num(r["scale_factor"], 4), _num(r["time_Myr"], 4),
                         _num(r["softening_pc"], 4), _num(r["h_min_pc"], 4), _e(r["softening_regime"] or "-"),
                         _num(r["fraction_at_h_min"]), _num(r["zone_mass_stored_Msun"]),
                         _num(r["zone_mass_recomputed_Msun"]), _e(r["clumps"]),
                         "-" if r["haloes"] is None else _e(f"{r['haloes_with_zone_gas']} of {r['haloes']}")])
        parts.append(_table(rows, ["snapshot", "z", "a", "t [Myr]", "softening [pc]", "h_min [pc]", "softening regime",
                                   "mass fraction at h_min", "M_zone stored [Msun]", "M_zone recomputed [Msun]",
                                   "clumps", "haloes with zone gas"]))
        if f"series_redshift_{k}" in pngs:
            parts.append(_figure(pngs[f"series_redshift_{k}"], "run against redshift", SERIES_CAPTION))
    return parts
