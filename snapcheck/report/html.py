"""index.html: the human-readable report, one self-contained file that opens offline.

The figures are embedded as PNG data URIs (the same PNGs are also written to ``figures/``), the
style sheet is inline, and a Content-Security-Policy forbids every network request, so the page
shows the same thing on a laptop without network as on the machine that made it. The verdict is
the first thing on the page; every number says its unit and where it came from.

A few lines of inline script record, on ``<body>``, how many images decoded
(``data-images-loaded`` of ``data-images-total``) and any script error (``data-errors``): a
headless browser test reads them from the rendered DOM.
"""

from __future__ import annotations

import base64
import html

import numpy as np

from ..units import format_bytes, format_number

__all__ = ["render_html"]

_CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;margin:1.5em auto;max-width:1400px;padding:0 1em;color:#222}
h1{font-size:1.5em;margin-bottom:.2em} h2{font-size:1.2em;border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:1.6em}
h3{font-size:1.05em}
.verdict{font-size:1.15em;padding:.8em 1em;border-radius:6px;margin:1em 0}
.verdict.bad{background:#fde2e1;border-left:6px solid #c0392b}
.verdict.good{background:#e3f6e5;border-left:6px solid #2e8b3e}
table{border-collapse:collapse;margin:.6em 0;font-size:.9em}
th,td{border:1px solid #ccc;padding:.25em .6em;text-align:right}
th{background:#f3f3f3} td.l,th.l{text-align:left}
.figs{display:flex;flex-wrap:wrap;gap:1em}
.figs figure{margin:0;flex:1 1 420px;max-width:640px}
.figs figure.wide{max-width:100%;flex-basis:100%}
.figs figure.wide img{width:auto;max-width:100%}
.scroll{overflow-x:auto}
.figs img{width:100%;height:auto;border:1px solid #ddd}
figcaption{font-size:.85em;color:#555}
.notes li,.msgs li{margin:.2em 0}
.meta{color:#666;font-size:.85em}
"""

_SCRIPT = """
(function(){
  var errors=[];
  window.addEventListener('error',function(e){errors.push(String(e.message||'resource error'));
    document.body.setAttribute('data-errors',errors.join(' | '));},true);
  document.addEventListener('securitypolicyviolation',function(e){errors.push('blocked '+e.blockedURI);
    document.body.setAttribute('data-errors',errors.join(' | '));});
  window.addEventListener('load',function(){
    var imgs=document.images,ok=0;
    for(var i=0;i<imgs.length;i++){if(imgs[i].complete&&imgs[i].naturalWidth>0){ok++;}}
    document.body.setAttribute('data-images-total',String(imgs.length));
    document.body.setAttribute('data-images-loaded',String(ok));
    document.body.setAttribute('data-errors',errors.join(' | '));
  });
})();
"""

_CSP = ("default-src 'none'; img-src data:; style-src 'unsafe-inline'; script-src 'unsafe-inline'; "
        "base-uri 'none'; form-action 'none'")


def _e(x) -> str:
    return html.escape(str(x), quote=True)


def _num(x, digits: int = 3) -> str:
    """A number of the page in the one number format (:func:`snapcheck.units.format_number`); text escaped."""
    if x is None or isinstance(x, (int, float, np.integer, np.floating)):
        return format_number(x, digits)
    try:
        return format_number(float(x), digits)
    except (TypeError, ValueError):
        return _e(x)


def _table(rows: list, header: list, left=(0,)) -> str:
    """An HTML table; cells are already escaped; columns in ``left`` are left-aligned (text)."""
    cls = lambda i: "l" if i in left else ""  # noqa: E731
    out = ['<div class="scroll"><table><thead><tr>']
    out += [f'<th class="{cls(i)}">{_e(h)}</th>' for i, h in enumerate(header)]
    out.append("</tr></thead><tbody>")
    for row in rows:
        out.append("<tr>" + "".join(f'<td class="{cls(i)}">{c}</td>' for i, c in enumerate(row)) + "</tr>")
    out.append("</tbody></table></div>")
    return "".join(out)


def _img(png: bytes, alt: str, caption: str, wide: bool = False) -> str:
    data = base64.b64encode(png).decode("ascii")
    cls = ' class="wide"' if wide else ""
    return (f'<figure{cls}><img src="data:image/png;base64,{data}" alt="{_e(alt)}">'
            f"<figcaption>{_e(caption)}</figcaption></figure>")


_FIG_CAPTIONS = {
    "phase_stored": "Stored SPH densities: log n_H [cm^-3] vs log T [K], colour = log gas mass per pixel [Msun]; "
                    "red: runaway collapse zone (eqs. 9, 10) with its gas mass; dotted: n_H,hmin (eq. 8); "
                    "black lines: softened Jeans mass = 1, 10, 100 particle masses.",
    "phase_recomputed": "The same with the densities recomputed as if h_min were 0 (the paper's Fig. 8, bottom row).",
    "cumulative": "Gas mass fraction above n_H [cm^-3] for the stored (solid) and recomputed (dashed) densities.",
    "stars": "Surface density [Msun pc^-2] of the stars formed in the run (Gaussian-smoothed over one pixel, "
             "3 dex below the brightest pixel of the report), zoomed to the stars' extent; circles: FoF clumps, "
             "diamonds: clumps > 1e8 Msun.",
    "criteria_plane": "The criteria of the run's resolution parameters in the density-temperature plane.",
}


_TIME_SERIES_CAPTION = (
    "Over each run with several outputs (colours: runs): top, gas mass in the runaway collapse zone [Msun] with "
    "recomputed (solid) and stored (dashed) densities; middle, the number of stellar clumps (FoF on the stars "
    "formed in the run); bottom, the stellar mass in clumps (diamonds) and of all stars formed (dotted) [Msun], "
    "against time [Myr].")
_SCAN_CAPTION = (
    "The same initial conditions run at several h_min (last output of each run): top, gas mass in the runaway "
    "collapse zone [Msun] (filled: recomputed densities, open: stored; triangles on the bottom edge: zero); "
    "bottom, the fraction of the stellar mass formed in the run that sits in FoF clumps (numbers: clumps found). "
    "Top axis: n_H,hmin of each h_min (eq. 8); dash-dotted: the recommended h_min of eq. 11, at the highest "
    "recomputed density of the run with the smallest h_min.")


def _no_map_reason(sa) -> str:
    notes = " ".join(str(n) for n in sa.notes)
    if "no star particles" in notes:
        return "the snapshot has no star particles"
    return "no stars formed during the run (none has a birth time after the start)"


def _comparison_caption(result) -> str:
    from .figures import comparison_snapshots, has_stars

    picks = [result.snapshots[j] for j in comparison_snapshots(result.snapshots)]
    names = ", ".join(s.name for s in picks)
    text = (f"Side by side ({names}): recomputed phase diagrams (top) and the surface density of the stars formed "
            "in the run (bottom), same colour scales (the paper's Figs. 9/10).")
    empty = [s.name for s in picks if not has_stars(s)]
    if len(empty) == len(picks):
        return (f"Recomputed phase diagrams of {names}, same colour scale; no stellar maps: no stars formed in any "
                "of them.")
    if empty:
        text += f" No stars formed in {', '.join(empty)}: its panel says so instead of showing an empty map."
    return text


def _scan_table(result) -> str:
    from .figures import group_runs, h_min_scan

    scan = h_min_scan(result.snapshots, group_runs(result.snapshots))
    if scan is None:
        return ""
    rows = []
    for k in range(len(scan["names"])):
        rows.append([_e(scan["names"][k]), _num(scan["h_min_ratio"][k]), _num(scan["h_min_pc"][k]),
                     _num(scan["nH_hmin_cm3"][k]), _num(scan["zone_recomputed_Msun"][k]),
                     _num(scan["zone_stored_Msun"][k]), str(int(scan["clump_counts"][k])),
                     _num(scan["clump_mass_Msun"][k]), _num(scan["formed_mass_Msun"][k]),
                     _num(scan["clump_fraction"][k])])
    header = ["snapshot", "h_min_ratio", "h_min [pc]", "n_H,hmin [cm^-3]", "M_zone recomputed [Msun]",
              "M_zone stored [Msun]", "clumps", "stellar mass in clumps [Msun]", "stellar mass formed [Msun]",
              "fraction in clumps"]
    return _table(rows, header)


def _resolution_rows(s: dict) -> list:
    r = s["resolution"]
    src = r.get("sources", {})
    rows = []
    for key, label, unit in (("particle_mass_Msun", "particle mass m_B", "Msun"), ("softening_pc", "softening epsilon", "pc"),
                             ("h_min_pc", "minimum smoothing length h_min (SWIFT h)", "pc"),
                             ("h_min_ratio", "h_min_ratio", ""), ("eta", "eta_res", ""),
                             ("kernel", "kernel", ""), ("softening_mode", "softening mode", "")):
        if key not in r:
            continue
        field = key.rsplit("_", 1)[0] if unit else ("h_min" if key == "h_min_ratio" else key)
        source = src.get(field, src.get(key, r.get("source", "")))
        value = _num(r[key], 4) if isinstance(r[key], (int, float)) or r[key] is None else _e(r[key])
        rows.append([_e(label), value, _e(unit), _e(source)])
    return rows


def _head(summary: dict) -> list:
    """The document head, the title line and the overall verdict (the first thing on the page)."""
    snaps = summary["snapshots"]
    bad = summary["flagged"]
    return [
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        f'<meta http-equiv="Content-Security-Policy" content="{_CSP}">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>snapcheck audit: {_e(', '.join(s['name'] for s in snaps))}</title>",
        f"<style>{_CSS}</style><script>{_SCRIPT}</script></head><body>",
        "<h1>snapcheck audit</h1>",
        f'<p class="meta">snapcheck {_e(summary["snapcheck_version"])}; criteria of Ploeckinger et al. (2023, '
        "MNRAS 528, 2930); condition (ii) of the runaway zone evaluated with "
        f'"{_e(snaps[0]["runaway_zone"]["condition_ii"])}"</p>',
        f'<div class="verdict {"bad" if bad else "good"}" id="verdict"><strong>Verdict:</strong> '
        f'{_e(summary["verdict"])}</div>',
    ]


def _figs(png: bytes, alt: str, caption: str, wide: bool = False) -> str:
    return '<div class="figs">' + _img(png, alt, caption, wide=wide) + "</div>"


def _comparison_section(result, snaps: list, pngs: dict) -> list:
    """Several snapshots (``snaps``: their summary dicts): a table row each, the comparison figures, the h_min scan."""
    rows = []
    for s in snaps:
        rz, cl, rec = s["runaway_zone"], s["clumps"], s["recommendations"]
        rows.append([_e(s["name"]), _num(s["time_Myr"], 4), _num(s["resolution"]["particle_mass_Msun"]),
                     _num(s["resolution"]["softening_pc"]), _num(s["resolution"]["h_min_pc"]),
                     _num(s["gas"]["n_H_hmin_cm3"]), _num(s["gas"]["fraction_at_h_min"]),
                     _num(rz["log_mass_stored"], 4), _num(rz["log_mass_recomputed"], 4),
                     _num(s["density_ratio"]["median"]), _num(s["density_ratio"]["p99"]),
                     f'{cl["count"]} / {cl["count_outside_centre"]} / {cl["count_massive"]}',
                     _num(rec["h_min_max_pc"])])
    parts = ["<h2>Comparison</h2>",
             _table(rows, ["snapshot", "t [Myr]", "m_B [Msun]", "epsilon [pc]", "h_min [pc]",
                           "n_H,hmin [cm^-3]", "mass fraction at h_min", "log M_zone stored [Msun]",
                           "log M_zone recomputed [Msun]", "rho_rec/rho median", "rho_rec/rho p99",
                           "clumps all / outside 3 kpc / > 1e8 Msun", "recommended h_min < [pc]"])]
    if "comparison" in pngs:
        parts.append(_figs(pngs["comparison"], "comparison", _comparison_caption(result), wide=True))
    if "time_series" in pngs:
        parts.append(_figs(pngs["time_series"], "time series", _TIME_SERIES_CAPTION))
    if "h_min_scan" in pngs:
        parts.append("<h2>h_min scan</h2>")
        parts.append(_figs(pngs["h_min_scan"], "h_min scan", _SCAN_CAPTION))
        parts.append(_scan_table(result))
    return parts


def _gas_tables(s: dict) -> list:
    """The gas and runaway-zone table, the density-ratio quantiles and the zone table of one snapshot."""
    rz, g, dr = s["runaway_zone"], s["gas"], s["density_ratio"]
    rows = [
        ["gas particles", _num(g["count"], 7), ""], ["gas mass", _num(g["mass_Msun"]), "Msun"],
        ["n_H,hmin (eq. 8)", _num(g["n_H_hmin_cm3"]), "cm^-3"],
        ["gas at h_min (by mass)", _num(g["fraction_at_h_min"]), ""],
        ["gas at h_min (by number)", _num(g.get("fraction_at_h_min_number")), ""],
        ["M_zone, stored densities", _num(rz["mass_stored_Msun"]), "Msun"],
        ["M_zone, recomputed densities", _num(rz["mass_recomputed_Msun"]), "Msun"],
        ["log M_zone stored / recomputed", f'{_num(rz["log_mass_stored"], 4)} / {_num(rz["log_mass_recomputed"], 4)}',
         "log Msun"],
    ]
    parts = ["<h3>Gas and the runaway collapse zone</h3>", _table(rows, ["quantity", "value", "unit"]),
             "<h3>Recomputed / stored density</h3>"]
    ah = dr.get("at_h_min", {})
    rows = [["all gas", _num(dr["median"]), _num(dr["p90"]), _num(dr["p99"]), _num(dr["max"])],
            ["gas at h_min", _num(ah.get("median")), _num(ah.get("p90")), _num(ah.get("p99")), _num(ah.get("max"))]]
    parts.append(_table(rows, ["particles", "median", "p90", "p99", "max"]))
    parts.append("<h3>Zones of sec. 3.2</h3>")
    rows = [[_e(z["zone"]), _num(z["mass_stored_Msun"]), _num(z["mass_recomputed_Msun"]),
             _num(z["count_stored"], 8), _num(z["count_recomputed"], 8)] for z in s["zones"]]
    parts.append(_table(rows, ["zone", "mass, stored n_H [Msun]", "mass, recomputed n_H [Msun]",
                               "particles, stored", "particles, recomputed"]))
    return parts


def _clump_section(cl: dict, table) -> list:
    """The clump counts and the first 30 rows of the clump catalogue ``table`` (a DataFrame)."""
    parts = ["<h3>Stellar clumps</h3>",
             f'<p>{cl["count"]} clumps (FoF on stars, linking length {_num(cl["linking_length_pc"])} pc, '
             f'at least {cl["min_members"]} members), {cl["count_outside_centre"]} outside the inner 3 kpc, '
             f'{cl["count_massive"]} above 1e8 Msun.</p>']
    if len(table):
        cols = [c for c in ("id", "members", "mass_Msun", "x_pc", "y_pc", "z_pc", "distance_pc", "outside_centre",
                            "massive") if c in table.columns]
        rows = [[_e(v) if not isinstance(v, float) else _num(v, 4) for v in rec_] for rec_ in
                table[cols].head(30).itertuples(index=False)]
        parts.append(_table(rows, cols, left=()))
        if len(table) > 30:
            parts.append(f"<p class='meta'>first 30 of {len(table)} clumps; all are in clumps.csv</p>")
    return parts


def _advice_section(s: dict) -> list:
    """Recommendations, notes, and how the audit ran (engine, chunks, workers, stage times)."""
    rec = s["recommendations"]
    parts = ["<h3>Recommendations</h3><ul class='msgs'>",
             f"<li>recommended h_min &lt; {_num(rec['h_min_max_pc'])} pc (eq. 11/15, at the highest recomputed "
             f"density)</li><li>minimum constant softening against sub-kernel fragmentation: "
             f"{_num(rec['softening_min_subk_pc'])} pc (eq. 13)</li>"]
    parts += [f"<li>{_e(m)}</li>" for m in rec["messages"]]
    parts.append("</ul>")
    if s.get("notes"):
        parts.append("<h3>Notes</h3><ul class='notes'>" + "".join(f"<li>{_e(n)}</li>" for n in s["notes"]) + "</ul>")
    eng, times = s.get("engine") or {}, s.get("timings_s") or {}
    if eng:  # how the audit ran (docs/scale.md): engine, chunks, workers, region, seconds per stage
        parts.append("<p class='meta'>" + _e(f"engine: {eng.get('engine')}, {eng.get('chunks')} chunk(s), "
                     f"{eng.get('workers')} worker(s), region: {eng.get('region') or 'whole snapshot'}; "
                     + (f"clump stage on the {eng['star_stage']} stars"
                        + (f" ({format_number(eng['clumps_overlapped_s'], unit='s')} of it while the gas chunks ran)"
                           if eng.get("clumps_overlapped_s") else "") + "; " if eng.get("star_stage") else "")
                     + (f"peak memory {format_bytes(max(eng['peak_rss_bytes']['workers'] or [eng['peak_rss_bytes']['driver']]))} per process, limit {format_bytes(eng['memory_limit_bytes'])} ({eng['memory_scope']} scope); " if eng.get("peak_rss_bytes") else "")
                     + "stage times: " + ", ".join(f"{k} {format_number(v, unit='s')}" for k, v in times.items())) + "</p>")
    return parts


def _figure_section(i: int, s: dict, sa, pngs: dict) -> list:
    """The figures of snapshot ``i``, and why there is no stellar map if there is none."""
    parts = ["<h3>Figures</h3><div class='figs'>"]
    for kind, caption in _FIG_CAPTIONS.items():
        key = f"{i}_{kind}"
        if key in pngs:
            parts.append(_img(pngs[key], f"{s['name']} {kind}", caption))
    parts.append("</div>")
    if f"{i}_stars" not in pngs:
        parts.append(f"<p class='meta'>No stellar map: {_e(_no_map_reason(sa))}.</p>")
    return parts


def _snapshot_section(i: int, s: dict, sa, pngs: dict, several: bool) -> list:
    """Everything about snapshot ``i``: its summary dict ``s`` and its ``SnapshotAudit`` ``sa``."""
    parts = [f'<h2 id="snap{i}">{_e(s["name"])}</h2>',
             f'<p class="meta">{_e(s["snapshot"])}: {_e(s["code"])}, t = {_num(s["time_Myr"], 5)} Myr'
             + (f', z = {_num(s["redshift"], 4)}' if s["redshift"] is not None else "") + "</p>"]
    if several:
        parts.append(f'<div class="verdict {"bad" if s["flagged"] else "good"}">{_e(s["verdict"])}</div>')
    parts.append("<h3>Resolution parameters</h3>")
    parts.append(_table(_resolution_rows(s), ["parameter", "value", "unit", "source"], left=(0, 3)))
    parts += _gas_tables(s)
    parts += _clump_section(s["clumps"], sa.clumps)
    parts += _advice_section(s)
    parts += _figure_section(i, s, sa, pngs)
    return parts


def render_html(result, pngs: dict) -> str:
    """Render the report page.

    Parameters
    ----------
    result : AuditResult
    pngs : dict
        ``{figure key: PNG bytes}`` as drawn by :func:`snapcheck.report.figures.make_figures`.

    Returns
    -------
    str
        The whole HTML document.
    """
    summary = result.summary
    snaps = summary["snapshots"]
    parts = _head(summary)
    if len(snaps) > 1:
        parts += _comparison_section(result, snaps, pngs)
    for i, (s, sa) in enumerate(zip(snaps, result.snapshots, strict=True)):
        parts += _snapshot_section(i, s, sa, pngs, several=len(snaps) > 1)
    parts.append("<h2>Files</h2><p>summary.json (numbers, schema in snapcheck/report/summary_schema.json), clumps.csv, "
                 "zones.csv, snapshots.csv and figures/*.png are next to this page.</p>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"
