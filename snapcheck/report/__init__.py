"""Write an audit as a report: index.html, summary.json, clumps.csv, zones.csv, figures/*.png.

The report draws and formats what :func:`snapcheck.audit` computed and computes nothing new.

Modules: :mod:`.figures` (matplotlib panels and figures), :mod:`.html` (the self-contained page),
:mod:`.json_summary` (summary.json and its schema), :mod:`.csv` (the tables).
"""

from __future__ import annotations

import io
from pathlib import Path

__all__ = ["write_report", "render_pngs", "REPORT_FILES"]

REPORT_FILES = ("index.html", "summary.json", "clumps.csv", "zones.csv", "snapshots.csv")
"""The files a report directory holds, besides ``figures/``."""


def render_pngs(result, dpi: int = 150) -> dict:
    """Draw every figure of ``result`` and return ``{key: PNG bytes}``."""
    pngs = {}
    for key, fig in result.figures.items():
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=dpi)
        pngs[key] = buf.getvalue()
    return pngs


def figure_filename(result, key: str) -> str:
    index, _, kind = key.partition("_")
    if not index.isdigit():
        return f"{key}.png"
    stem = Path(result.snapshots[int(index)].name).stem
    stem = "".join(c if c.isalnum() or c in "-_." else "_" for c in stem)[:100]  # a file name is at most 255 bytes
    return f"{int(index):02d}_{stem}_{kind}.png"


def write_report(result, directory, *, json_target: str | None = None, force: bool = False,
                 inputs=None) -> Path:
    """Write the report of ``result`` into ``directory``, following the ownership rule of :mod:`snapcheck.outputs`.

    The directory must be new, empty, or a previous snapcheck report (it holds
    ``.snapcheck-report.json``, the list of files snapcheck wrote there); only those files are
    replaced or removed, anything else in it is left alone. Every file is written to a staging
    directory first and moved in at the end, the replaced files kept aside until the new report is
    complete: an error while drawing or writing (or Ctrl-C) leaves the previous state.

    Parameters
    ----------
    result : AuditResult
    directory : str or os.PathLike
        Created if it does not exist.
    json_target : str, optional
        Also write summary.json to this path, or to stdout for ``"-"``.
    force : bool
        Also write into a directory that is not a snapcheck report, replacing regular files with
        the names snapcheck writes (never deleting anything else, never an input).
    inputs : iterable of str, optional
        Files that must never be replaced (default: the audited snapshots).

    Returns
    -------
    pathlib.Path
        Path of index.html.

    Raises
    ------
    InvalidParameterError
        If the directory (or ``json_target``) may not be written; checked before anything is drawn.
    """
    from .. import outputs
    from . import csv as _csv
    from .html import render_html
    from .json_summary import summary_text

    if inputs is None:
        inputs = [s.filename for s in getattr(result, "snapshots", ()) if getattr(s, "filename", None)]
    out = outputs.check_report_dir(directory, option="output directory", force=force, inputs=inputs)
    if json_target is not None:
        outputs.check_file(json_target, option="json_target", kind="audit", force=force, inputs=inputs)

    summary = result.summary
    text = summary_text(summary)
    pngs = render_pngs(result)
    page = render_html(result, pngs)
    with outputs.ReportWriter(out, kind="audit-report", force=force, inputs=inputs,
                              option="output directory") as writer:
        for key, png in pngs.items():
            writer.path(f"figures/{figure_filename(result, key)}").write_bytes(png)
        writer.path("summary.json").write_text(text, encoding="utf-8")
        writer.path("clumps.csv").write_text(_csv.clumps_csv(result), encoding="utf-8")
        writer.path("zones.csv").write_text(_csv.zones_csv(result), encoding="utf-8")
        writer.path("snapshots.csv").write_text(_csv.snapshots_csv(result), encoding="utf-8")
        tables = result.tables
        for name, table, text in (("haloes.csv", tables.get("haloes"), _csv.haloes_csv),
                                  ("series.csv", tables.get("series"), _csv.series_csv)):
            if table is not None and len(table):  # a catalogue (haloes.csv), outputs of one run (series.csv)
                writer.path(name).write_text(text(result), encoding="utf-8")
        writer.path("index.html").write_text(page, encoding="utf-8")
    if json_target is not None:
        if json_target == "-":
            import sys

            sys.stdout.write(text)
        else:
            outputs.atomic_write(json_target, lambda p: Path(p).write_text(text, encoding="utf-8"))
    return out / "index.html"
