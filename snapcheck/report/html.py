"""index.html: the human-readable report, one self-contained file that opens offline.

The figures are embedded as PNG data URIs (the same PNGs, and PDFs for a paper, are also
written to ``figures/``), the style sheet and the script are inline, and a
Content-Security-Policy forbids every network request, so the page shows the same thing on a
laptop without network as on the machine that made it. The verdict is the first thing on the
page, then a table of contents; every number says its unit and where it came from.
A link to ``index.html#sort=<table id>:<column>[:desc]`` opens the page with that table sorted.

Every figure is shown at its size in inches (96 CSS pixels per inch), so its fonts are the
points they were drawn in (:mod:`snapcheck.report.layout`). Tables sort by any column on a click
of its header; the comparison's rows link to the snapshots' sections.

A few lines of inline script record, on ``<body>``, how many images decoded
(``data-images-loaded`` of ``data-images-total``) and any script error (``data-errors``): a
headless browser test reads them from the rendered DOM.
"""

from __future__ import annotations

import base64
import html
import struct

import numpy as np

from ..units import format_bytes, format_number
from .figures import comparison_snapshots, group_runs, h_min_scan, has_stars
from .haloes import clump_location, halo_section, series_section
from .layout import CSS_PX_PER_INCH, DPI

__all__ = ["render_html", "display_width_px"]

_CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;margin:1.5em auto;max-width:1400px;padding:0 1em;color:#222}
h1{font-size:1.5em;margin-bottom:.2em} h2{font-size:1.2em;border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:1.6em}
h3{font-size:1.05em}
.verdict{font-size:1.15em;padding:.8em 1em;border-radius:6px;margin:1em 0}
.verdict.bad{background:#fde2e1;border-left:6px solid #c0392b}
.verdict.good{background:#e3f6e5;border-left:6px solid #2e8b3e}
.verdict.na{background:#eef1f5;border-left:6px solid #6b7a8f}
.verdict.unsure{background:#fff4d6;border-left:6px solid #b7950b}
nav.toc{background:#f7f7f7;border:1px solid #ddd;border-radius:6px;padding:.4em 1.2em;margin:1em 0;font-size:.92em}
nav.toc ol{margin:.3em 0;padding-left:1.4em} nav.toc li{margin:.15em 0}
nav.toc .st{font-size:.85em;color:#666}
table{border-collapse:collapse;margin:.6em 0;font-size:.9em}
th,td{border:1px solid #ccc;padding:.25em .6em;text-align:right}
th{background:#f3f3f3} td.l,th.l{text-align:left}
table.sortable th{cursor:pointer;user-select:none}
table.sortable th::after{content:" \\2195";color:#aaa;font-size:.8em}
table.sortable th[aria-sort=ascending]::after{content:" \\2191";color:#333}
table.sortable th[aria-sort=descending]::after{content:" \\2193";color:#333}
.figs{display:flex;flex-wrap:wrap;gap:1.2em;align-items:flex-start}
.figs figure{margin:0;flex:0 1 auto;max-width:100%}
.figs img{max-width:100%;height:auto;border:1px solid #ddd;display:block}
.scroll{overflow-x:auto}
figcaption{font-size:.85em;color:#555;max-width:640px}
figcaption a{color:#555}
.notes li,.msgs li{margin:.2em 0}
.meta{color:#666;font-size:.85em}
"""

_SCRIPT = r"""
(function(){
  var errors=[];
  function note(){document.body.setAttribute('data-errors',errors.join(' | '));}
  window.addEventListener('error',function(e){errors.push(String(e.message||'resource error'));note();},true);
  document.addEventListener('securitypolicyviolation',function(e){errors.push('blocked '+e.blockedURI);note();});
  function key(td){var v=td.getAttribute('data-v');if(v===null){v=td.textContent;}
    var x=parseFloat(v);return isNaN(x)?{n:false,v:String(v).toLowerCase()}:{n:true,v:x};}
  function sortBy(table,col,th){
    var body=table.tBodies[0],rows=Array.prototype.slice.call(body.rows);
    var up=th.getAttribute('aria-sort')!=='ascending';
    rows.sort(function(a,b){var x=key(a.cells[col]),y=key(b.cells[col]);
      if(x.n!==y.n){return x.n?-1:1;}
      var d=x.n?x.v-y.v:(x.v<y.v?-1:x.v>y.v?1:0);return up?d:-d;});
    for(var i=0;i<rows.length;i++){body.appendChild(rows[i]);}
    var ths=table.tHead.rows[0].cells;
    for(var j=0;j<ths.length;j++){ths[j].removeAttribute('aria-sort');}
    th.setAttribute('aria-sort',up?'ascending':'descending');}
  window.addEventListener('DOMContentLoaded',function(){
    var tables=document.querySelectorAll('table.sortable');
    for(var t=0;t<tables.length;t++){(function(table){
      var ths=table.tHead.rows[0].cells;
      for(var c=0;c<ths.length;c++){(function(col){
        ths[col].addEventListener('click',function(){sortBy(table,col,ths[col]);});})(c);}
    })(tables[t]);}
    document.body.setAttribute('data-sortable-tables',String(tables.length));
    var m=/^#sort=([\w-]+):(\d+)(:desc)?$/.exec(location.hash);
    var table=m&&document.getElementById(m[1]);
    if(table){var th=table.tHead.rows[0].cells[+m[2]];if(th){if(m[3]){th.setAttribute('aria-sort','ascending');}
      sortBy(table,+m[2],th);}}
  });
  window.addEventListener('load',function(){
    var imgs=document.images,ok=0;
    for(var i=0;i<imgs.length;i++){if(imgs[i].complete&&imgs[i].naturalWidth>0){ok++;}}
    document.body.setAttribute('data-images-total',String(imgs.length));
    document.body.setAttribute('data-images-loaded',String(ok));
    note();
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


class Cell(str):
    """An escaped table cell that sorts by ``value`` (a number), not by its text."""

    def __new__(cls, text: str, value):
        obj = super().__new__(cls, text)
        obj.value = value
        return obj


def _n(x, digits: int = 3) -> Cell:
    """A number cell: formatted text, sorted by the number itself."""
    try:
        value = float(x)
    except (TypeError, ValueError):
        value = None
    return Cell(_num(x, digits), value if value is not None and np.isfinite(value) else None)


def _td(c, cls: str) -> str:
    value = getattr(c, "value", None)
    sort = f' data-v="{value!r}"' if value is not None else ""
    return f'<td class="{cls}"{sort}>{c}</td>'


def _table(rows: list, header: list, left=(0,), sortable: bool = True, ident: str | None = None) -> str:
    """An HTML table; cells are already escaped; columns in ``left`` are left-aligned (text)."""
    cls = lambda i: "l" if i in left else ""  # noqa: E731
    id_attr = f' id="{ident}"' if ident else ""
    sort_attr = ' class="sortable"' if sortable else ""
    out = [f'<div class="scroll"><table{id_attr}{sort_attr}><thead><tr>']
    out += [f'<th class="{cls(i)}">{_e(h)}</th>' for i, h in enumerate(header)]
    out.append("</tr></thead><tbody>")
    for row in rows:
        out.append("<tr>" + "".join(_td(c, cls(i)) for i, c in enumerate(row)) + "</tr>")
    out.append("</tbody></table></div>")
    return "".join(out)


def display_width_px(png: bytes) -> int | None:
    """The CSS width [px] at which the report shows a PNG of :data:`~snapcheck.report.layout.DPI` dots per inch.

    Its size in inches times 96 CSS pixels per inch, so that a font of N points is N points on the page.
    """
    if len(png) < 24 or png[:8] != b"\x89PNG\r\n\x1a\n":
        return None
    width = struct.unpack(">I", png[16:20])[0]
    return int(round(width / DPI * CSS_PX_PER_INCH))


def _img(png: bytes, alt: str, caption: str, files: str | None = None) -> str:
    data = base64.b64encode(png).decode("ascii")
    w = display_width_px(png)
    size = f' width="{w}"' if w else ""
    link = f' <a href="figures/{_e(files)}.pdf">PDF</a>, <a href="figures/{_e(files)}.png">PNG</a>' if files else ""
    return (f'<figure><img src="data:image/png;base64,{data}" alt="{_e(alt)}"{size}>'
            f"<figcaption>{_e(caption)}{link}</figcaption></figure>")


_FIG_ORDER = ("phase_stored", "phase_recomputed", "cumulative", "criteria_plane", "stars", "zone_gas")
_FIG_CAPTIONS = {
    "phase_stored": "Stored SPH densities: log n_H [cm^-3] vs log T [K], colour = log gas mass per pixel [Msun]; "
                    "red: runaway collapse zone (eqs. 9, 10), its gas mass in the title; dotted: n_H,hmin (eq. 8); "
                    "black lines: softened Jeans mass = 1, 10, 100 particle masses. The axes hold every bin with "
                    "gas; gas beyond the histogram grid (n_H 1e-8 to 1e14 cm^-3, T 1 to 1e10 K) is a triangle on "
                    "the edge it left, with its mass in the legend.",
    "phase_recomputed": "The same with the densities recomputed as if h_min were 0 (the paper's Fig. 8, bottom row).",
    "cumulative": "Gas mass fraction above n_H [cm^-3] for the stored (solid) and recomputed (dashed) densities.",
    "criteria_plane": "The criteria of the run's resolution parameters in the density-temperature plane.",
}


def _stars_caption(sa) -> str:
    sm = sa.figure_data.star_map
    which = ("all star particles (the file has no birth times, so stars of the initial conditions are "
             "included)" if sm.get("which") == "all" else "the stars formed in the run")
    where = ("the whole periodic box, projected along its z axis" if sm.get("whole_box")
             else f"within {format_number(float(sm.get('radius_pc', 25e3)) / 1e3, 3, 'kpc')} of the centre, "
                  + ("face-on (their angular momentum along the line of sight)"
                     if str(sm.get("projection", "")).startswith("face-on")
                     else "along the snapshot's z axis (they do not rotate)"))
    return (f"Surface density [Msun pc^-2] of {which}, {where}; Gaussian-smoothed over one pixel, 3 dex below the "
            "brightest pixel of the report, zoomed to the extent of the stars and the zone gas. Circles: the "
            "FoF clumps whose stars the map shows (diamonds: > 1e8 Msun); violet squares: compact groups below "
            "the clump threshold; clumps outside the map are listed in the legend.")


def _zone_caption(sa) -> str:
    zm = sa.figure_data.zone_map
    where = ("the whole periodic box, projected along its z axis" if zm.get("whole_box")
             else f"within {format_number(float(zm.get('radius_pc', 25e3)) / 1e3, 3, 'kpc')} of the centre")
    return ("Surface density [Msun pc^-2] of the gas in the runaway collapse zone with the recomputed densities "
            f"(the gas the verdict is about), {where}, in the frame and at the scale of the stellar map; 3 dex "
            "below the brightest pixel of the report. The legend gives the zone mass and, when some of it lies "
            "outside the map, the share inside.")


_TIME_SERIES_CAPTION = (
    "Over each run with several outputs (colours: runs), against time [Myr] (and redshift, for a cosmological "
    "run): the gas mass in the runaway collapse zone [Msun] with recomputed (solid) and stored (dashed) "
    "densities (a triangle on the lower edge: no gas in the zone at that output); where the runs have stars, "
    "the number of stellar clumps and the stellar mass in clumps (diamonds) and of all stars formed (dotted) "
    "[Msun]. Only the quantities that exist in these runs are drawn.")
_SCAN_CAPTION = (
    "The same initial conditions run at several h_min (last output of each run): top, gas mass in the runaway "
    "collapse zone [Msun] (filled: recomputed densities, open: stored; triangles on the bottom edge: zero); "
    "bottom, the fraction of the stellar mass formed in the run that sits in FoF clumps (numbers: clumps found). "
    "Top axis: n_H,hmin of each h_min (eq. 8); dash-dotted: the h_min of eq. 11 at the highest recomputed "
    "density of the run with the smallest h_min (a diagnostic, not the recommendation).")


def _no_map_reason(sa) -> str:
    if sa.mode == "box" and sa.clumps.n_stars:
        return "box mode: no face-on map of a volume larger than the 50 kpc map; the stars per halo are in the halo table"
    notes = " ".join(str(n) for n in sa.notes)
    if "no star particles" in notes or not sa.clumps.n_stars:
        return "the snapshot has no star particles"
    return "no stars formed during the run (none has a birth time after the start)"


def _no_zone_map_reason(sa) -> str | None:
    if sa.gas.zone_mass_Msun("recomputed") <= 0:
        return "no gas is in the runaway zone with the recomputed densities"
    if sa.arrays is None:
        return ("a chunked audit keeps no per-particle gas data; the zone mass and the phase diagrams are "
                "complete")
    return None


def _comparison_caption(result) -> str:
    picks = [result.snapshots[j] for j in comparison_snapshots(result.snapshots)]
    names = ", ".join(s.name for s in picks)
    text = (f"Side by side ({names}): recomputed phase diagrams (top) and the surface density of the stars of the "
            "map (bottom), same colour scales (the paper's Figs. 9/10); red: the runaway collapse zone, its gas mass in "
            "the title; dotted: n_H,hmin (eq. 8).")
    empty = [s.name for s in picks if not has_stars(s)]
    if len(empty) == len(picks):
        return (f"Recomputed phase diagrams of {names}, same colour scale (red: the runaway collapse zone, its gas mass "
                "in the title; dotted: n_H,hmin, eq. 8); no stellar maps: no stars formed in any of them.")
    if empty:
        text += f" No stars formed in {', '.join(empty)}: its panel says so instead of showing an empty map."
    return text


def _scan_table(result) -> str:
    scan = h_min_scan(result.snapshots, group_runs(result.snapshots))
    if scan is None:
        return ""
    rows = []
    for k in range(len(scan["names"])):
        rows.append([_e(scan["names"][k]), _n(scan["h_min_ratio"][k]), _n(scan["h_min_pc"][k]),
                     _n(scan["nH_hmin_cm3"][k]), _n(scan["zone_recomputed_Msun"][k]),
                     _n(scan["zone_stored_Msun"][k]), _n(int(scan["clump_counts"][k]), 8),
                     _n(scan["clump_mass_Msun"][k]), _n(scan["formed_mass_Msun"][k]),
                     _n(scan["clump_fraction"][k])])
    header = ["snapshot", "h_min_ratio", "h_min [pc]", "n_H,hmin [cm^-3]", "M_zone recomputed [Msun]",
              "M_zone stored [Msun]", "clumps", "stellar mass in clumps [Msun]", "stellar mass formed [Msun]",
              "fraction in clumps"]
    return _table(rows, header)


def _x_h_row(sa) -> list:
    info = sa.info
    where = "the file" if info.X_H_from_file else "the paper's value (the file has none)"
    return [_e("hydrogen mass fraction X_H (n_H and every criterion)"), _num(info.X_H, 4), "", _e(where)]


def _resolution_rows(s: dict, sa) -> list:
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
        digits = 5 if key == "eta" else 4
        value = _num(r[key], digits) if isinstance(r[key], (int, float)) or r[key] is None else _e(r[key])
        rows.append([_e(label), value, _e(unit), _e(source)])
    rows.append(_x_h_row(sa))
    return rows


def _verdict_class(status: str) -> str:
    """The verdict box's class: red flagged, yellow undetermined, grey not applicable (a moving mesh), else green."""
    return {"flagged": "bad", "undetermined": "unsure", "not_applicable": "na"}.get(status, "good")


def _head(summary: dict, result) -> list:
    """The document head, the title line and the overall verdict (the first thing on the page)."""
    snaps = summary["snapshots"]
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
        f'<div class="verdict {_verdict_class(summary["status"])}" id="verdict"><strong>Verdict:</strong> '
        f"{_e(result.headline)}</div>",
    ]


_SECTIONS = (("resolution", "resolution"), ("gas", "gas and zone"), ("ratio", "density ratio"), ("zones", "zones"),
             ("clumps", "clumps"), ("recommendations", "recommendations"), ("notes", "notes"), ("figures", "figures"))
"""The sections of a snapshot (their ids ``snap<i>-<key>``) and their names in the contents."""


def _toc(summary: dict, result, pngs: dict, several: bool) -> str:
    """The table of contents: the report's parts and, for each snapshot, its sections."""
    items = []
    if several:
        items.append('<li><a href="#comparison">Comparison</a></li>')
        if "time_series" in pngs:
            items.append('<li><a href="#time-series">Time series</a></li>')
        if "h_min_scan" in pngs:
            items.append('<li><a href="#h-min-scan">h_min scan</a></li>')
    for i, (s, sa) in enumerate(zip(summary["snapshots"], result.snapshots, strict=True)):
        subs = ", ".join(f'<a href="#snap{i}-{key}">{_e(label)}</a>' for key, label in _SECTIONS
                         if key != "notes" or _shown_notes(sa))
        items.append(f'<li><a href="#snap{i}">{_e(s["name"])}</a> <span class="st">({_e(s["status"])}; '
                     f"{subs.strip()})</span></li>")
    items.append('<li><a href="#files">Files</a></li>')
    return '<nav class="toc" id="contents"><strong>Contents</strong><ol>' + "".join(items) + "</ol></nav>"


def _figs(png: bytes, alt: str, caption: str, files: str | None = None) -> str:
    return '<div class="figs">' + _img(png, alt, caption, files) + "</div>"


def _comparison_section(result, snaps: list, pngs: dict, files: dict) -> list:
    """Several snapshots (``snaps``: their summary dicts): a table row each, the comparison figures, the h_min scan."""
    rows = []
    for i, (s, sa) in enumerate(zip(snaps, result.snapshots, strict=True)):
        rz, cl = s["runaway_zone"], s["clumps"]
        rows.append([f'<a href="#snap{i}">{_e(s["name"])}</a>', _n(s["time_Myr"], 4),
                     _n(s["resolution"]["particle_mass_Msun"]), _n(s["resolution"]["softening_pc"]),
                     _n(s["resolution"]["h_min_pc"]), _n(s["gas"]["n_H_hmin_cm3"]), _n(s["gas"]["fraction_at_h_min"]),
                     _n(rz["log_mass_stored"], 4), _n(rz["log_mass_recomputed"], 4),
                     _n(s["density_ratio"]["median"]), _n(s["density_ratio"]["p99"]),
                     Cell(f'{cl["count"]} / {"-" if cl["count_outside_centre"] is None else cl["count_outside_centre"]} / '
                          f'{cl["count_massive"]}', cl["count"]),
                     _recommendation_cell(sa), Cell(_e(s["status"]), None)])
    parts = ['<h2 id="comparison">Comparison</h2>',
             _table(rows, ["snapshot", "t [Myr]", "m_B [Msun]", "epsilon [pc]", "h_min [pc]",
                           "n_H,hmin [cm^-3]", "mass fraction at h_min", "log M_zone stored [Msun]",
                           "log M_zone recomputed [Msun]", "rho_rec/rho median", "rho_rec/rho p99",
                           "clumps all / outside 3 kpc / > 1e8 Msun", "recommendation (eq. 11 at n_sim,max)", "status"],
                    left=(0, 13), ident="comparison-table")]
    if "comparison" in pngs:
        parts.append(_figs(pngs["comparison"], "comparison", _comparison_caption(result), files.get("comparison")))
    if "time_series" in pngs:
        parts.append('<h2 id="time-series">Time series</h2>')
        parts.append(_figs(pngs["time_series"], "time series", _TIME_SERIES_CAPTION, files.get("time_series")))
    if "h_min_scan" in pngs:
        parts.append('<h2 id="h-min-scan">h_min scan</h2>')
        parts.append(_figs(pngs["h_min_scan"], "h_min scan", _SCAN_CAPTION, files.get("h_min_scan")))
        parts.append(_scan_table(result))
    return parts


def _gas_tables(i: int, s: dict) -> list:
    """The gas and runaway-zone table, the density-ratio quantiles and the zone table of one snapshot."""
    rz, g, dr = s["runaway_zone"], s["gas"], s["density_ratio"]
    rows = [
        ["gas particles", _n(g["count"], 12), ""], ["gas mass", _n(g["mass_Msun"]), "Msun"],
        ["n_H,hmin (eq. 8)", _n(g["n_H_hmin_cm3"]), "cm^-3"],
        ["gas at h_min (by mass)", _n(g["fraction_at_h_min"]), ""],
        ["gas at h_min (by number)", _n(g.get("fraction_at_h_min_number")), ""],
        ["M_zone, stored densities", _n(rz["mass_stored_Msun"]), "Msun"],
        ["M_zone, recomputed densities", _n(rz["mass_recomputed_Msun"]), "Msun"],
        ["log M_zone stored / recomputed", f'{_num(rz["log_mass_stored"], 4)} / {_num(rz["log_mass_recomputed"], 4)}',
         "log Msun"],
    ]
    parts = [f'<h3 id="snap{i}-gas">Gas and the runaway collapse zone</h3>',
             _table(rows, ["quantity", "value", "unit"], sortable=False),
             f'<h3 id="snap{i}-ratio">Recomputed / stored density</h3>']
    ah = dr.get("at_h_min", {})
    if not ah.get("count"):
        rows = [["all gas", _n(dr["median"]), _n(dr["p90"]), _n(dr["p99"]), _n(dr["max"])]]
        note = "<p class='meta'>No gas particle is held at h_min (its stored h is above h_min).</p>"
    else:
        rows = [["all gas", _n(dr["median"]), _n(dr["p90"]), _n(dr["p99"]), _n(dr["max"])],
                ["gas at h_min", _n(ah.get("median")), _n(ah.get("p90")), _n(ah.get("p99")), _n(ah.get("max"))]]
        note = ""
    parts.append(_table(rows, ["particles", "median", "p90", "p99", "max"], sortable=False) + note)
    parts.append(f'<h3 id="snap{i}-zones">Zones of sec. 3.2</h3>')
    rows = [[_e(z["zone"].replace("_", " ")), _n(z["mass_stored_Msun"]), _n(z["mass_recomputed_Msun"]),
             _n(z["count_stored"], 12), _n(z["count_recomputed"], 12)] for z in s["zones"]]
    parts.append(_table(rows, ["zone", "mass, stored n_H [Msun]", "mass, recomputed n_H [Msun]",
                               "particles, stored", "particles, recomputed"]))
    return parts


_CLUMP_COLUMNS = (("id", "id", 1.0, 8), ("members", "members", 1.0, 8), ("mass_Msun", "mass [Msun]", 1.0, 3),
                  ("x_pc", "x [kpc]", 1e-3, 4), ("y_pc", "y [kpc]", 1e-3, 4), ("z_pc", "z [kpc]", 1e-3, 4),
                  ("distance_pc", "distance from the centre [kpc]", 1e-3, 3),
                  ("outside_centre", "outside 3 kpc", None, 0), ("massive", "> 1e8 Msun", None, 0))


def _clump_section(i: int, cl: dict, table) -> list:
    """The clump counts and the first 30 rows of the clump catalogue ``table`` (a DataFrame)."""
    parts = [f'<h3 id="snap{i}-clumps">Stellar clumps</h3>',
             f'<p>{cl["count"]} clumps (FoF on stars, linking length {_num(cl["linking_length_pc"])} pc, '
             f'at least {cl["min_members"]} members), {_e(clump_location(cl))}, '
             f'{cl["count_massive"]} above 1e8 Msun.</p>']
    if len(table):
        cols = [c for c in _CLUMP_COLUMNS if c[0] in table.columns]
        rows = []
        for rec_ in table[[c[0] for c in cols]].head(30).itertuples(index=False):
            row = []
            for (_key, _label, scale, digits), v in zip(cols, rec_, strict=True):
                row.append(Cell("yes" if v else "no", int(bool(v))) if scale is None else _n(float(v) * scale, digits))
            rows.append(row)
        parts.append(_table(rows, [c[1] for c in cols], left=()))
        if len(table) > 30:
            parts.append(f"<p class='meta'>first 30 of {len(table)} clumps; all are in clumps.csv</p>")
    return parts


def _recommendation_cell(sa) -> Cell:
    """The comparison table's recommendation: the code's parameter bound when the snapshot is flagged, else none.

    The cell sorts by the h_min bound of eq. 11 at n_sim,max [pc].
    """
    rec = sa.recommendations.for_status(sa.verdict.status)
    p = rec.parameter
    if not rec.recommends:
        return Cell(_e(f"none ({sa.verdict.status})"), None)
    text = p.bound if p.bound and not p.ok else rec.headline
    return Cell(_e(text), p.h_min_max_pc)


def _shown_notes(sa) -> list:
    """The snapshot's notes, without the X_H note (the resolution table states X_H once)."""
    return [n for n in sa.notes if not str(n).startswith("hydrogen mass fraction X_H")]


def _advice_section(i: int, s: dict, sa) -> list:
    """The recommendation, the zone sentences, notes, and how the audit ran (engine, chunks, workers, stage times)."""
    rec = sa.recommendations.for_status(sa.verdict.status)
    parts = [f'<h3 id="snap{i}-recommendations">Recommendation</h3><ul class="msgs">']
    parts += [f"<li>{_e(m)}</li>" for m in rec.messages]
    parts += [f"<li>{_e(z['sentence'])}</li>" for z in rec.zones if not z["collapsed"]]
    folded = [z for z in rec.zones if z["collapsed"]]
    if folded:
        parts.append("<li><details><summary>the other zones (they do not decide the verdict)</summary><ul>"
                     + "".join(f"<li>{_e(z['sentence'])}</li>" for z in folded) + "</ul></details></li>")
    parts.append("</ul>")
    notes = _shown_notes(sa)
    if notes:
        parts.append(f'<h3 id="snap{i}-notes">Notes</h3><ul class="notes">'
                     + "".join(f"<li>{_e(n)}</li>" for n in notes) + "</ul>")
    parts.append(_engine_line(s))
    return parts


def _engine_line(s: dict) -> str:
    eng, times = s.get("engine") or {}, s.get("timings_s") or {}
    if not eng:
        return ""
    chunks = int(eng.get("chunks") or 1)
    workers = eng.get("workers")
    text = (f"engine: {eng.get('engine')}, {chunks} chunk{'s' if chunks != 1 else ''}"
            + (f", {workers} worker{'s' if workers != 1 else ''}" if workers is not None else "")
            + f", region: {eng.get('region') or 'whole snapshot'}; ")
    if eng.get("star_stage"):
        text += f"clump stage on the {eng['star_stage']} stars"
        if eng.get("clumps_overlapped_s"):
            text += f" ({format_number(eng['clumps_overlapped_s'], unit='s')} of it while the gas chunks ran)"
        text += "; "
    peak = eng.get("peak_rss_bytes")
    if peak:  # the measured peak per process and the limit it is held to (docs/scale.md)
        text += (f"peak memory {format_bytes(max(peak['workers'] or [peak['driver']]))} per process, limit "
                 f"{format_bytes(eng['memory_limit_bytes'])} ({eng['memory_scope']} scope); ")
    text += "stage times: " + ", ".join(f"{k} {format_number(v, unit='s')}" for k, v in times.items())
    return "<p class='meta'>" + _e(text) + "</p>"


def _figure_section(i: int, s: dict, sa, pngs: dict, files: dict) -> list:
    """The figures of snapshot ``i``, and why a map is missing where one is."""
    parts = [f'<h3 id="snap{i}-figures">Figures</h3><div class="figs">']
    captions = {**_FIG_CAPTIONS, "stars": _stars_caption(sa), "zone_gas": _zone_caption(sa)}
    for kind in _FIG_ORDER:
        key = f"{i}_{kind}"
        if key in pngs:
            parts.append(_img(pngs[key], f"{s['name']} {kind}", captions[kind], files.get(key)))
    parts.append("</div>")
    if f"{i}_stars" not in pngs:
        parts.append(f"<p class='meta'>No stellar map: {_e(_no_map_reason(sa))}.</p>")
    reason = _no_zone_map_reason(sa)
    if f"{i}_zone_gas" not in pngs and reason:
        parts.append(f"<p class='meta'>No map of the zone gas: {_e(reason)}.</p>")
    return parts


def _snapshot_section(i: int, s: dict, sa, pngs: dict, several: bool, files: dict) -> list:
    """Everything about snapshot ``i``: its summary dict ``s`` and its ``SnapshotAudit`` ``sa``."""
    parts = [f'<h2 id="snap{i}">{_e(s["name"])}</h2>',
             f'<p class="meta">{_e(s["snapshot"])}: {_e(s["code"])}, t = {_num(s["time_Myr"], 5)} Myr'
             + (f', z = {_num(s["redshift"], 4)} (a = {_num(s.get("scale_factor"), 4)})' if s["redshift"] is not None
                else "")
             + (f'; region {_e(sa.region)}' if sa.region else "") + "</p>"]
    if several:
        parts.append(f'<div class="verdict {_verdict_class(s["status"])}">{_e(s["verdict"])}</div>')
    parts.append(f'<h3 id="snap{i}-resolution">Resolution parameters</h3>')
    parts.append(_table(_resolution_rows(s, sa), ["parameter", "value", "unit", "source"], left=(0, 3),
                        sortable=False))
    parts += _gas_tables(i, s)
    parts += _clump_section(i, s["clumps"], sa.clumps.table)
    parts += halo_section(i, sa, pngs)  # the mode and, with a catalogue, the most affected haloes
    parts += _advice_section(i, s, sa)
    parts += _figure_section(i, s, sa, pngs, files)
    return parts


def render_html(result, pngs: dict, files: dict | None = None) -> str:
    """Render the report page.

    Parameters
    ----------
    result : AuditResult
    pngs : dict
        ``{figure key: PNG bytes}`` as drawn by :func:`snapcheck.report.figures.make_figures`.
    files : dict, optional
        ``{figure key: file name stem in figures/}``: each caption then links the figure's PDF and PNG.

    Returns
    -------
    str
        The whole HTML document.
    """
    files = files or {}
    summary = result.summary
    snaps = summary["snapshots"]
    several = len(snaps) > 1
    parts = _head(summary, result)
    parts.append(_toc(summary, result, pngs, several))
    if several:
        parts += _comparison_section(result, snaps, pngs, files)
    parts += series_section(result, pngs)  # outputs of one run, against redshift or time
    for i, (s, sa) in enumerate(zip(snaps, result.snapshots, strict=True)):
        parts += _snapshot_section(i, s, sa, pngs, several, files)
    parts.append('<h2 id="files">Files</h2><p>summary.json (every number; schema in '
                 "snapcheck/report/summary_schema.json), clumps.csv, zones.csv, snapshots.csv, haloes.csv (with a halo "
                 "catalogue), series.csv (outputs of one run) and figures/ (each "
                 "figure as PNG and as PDF) are next to this page.</p>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"
