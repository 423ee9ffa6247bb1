"""Write an audit as a report: index.html, summary.json, clumps.csv, zones.csv, figures/ (PNG and PDF).

The report draws and formats what :func:`snapcheck.audit` computed and computes nothing new.

Modules: :mod:`.figures` (the report's figures), :mod:`.layout` (their layout in inches),
:mod:`.criteria_plane` (the density-temperature plane of a Resolution), :mod:`.runs` (which
snapshots are one run), :mod:`.html` (the self-contained page), :mod:`.json_summary`
(summary.json and its schema), :mod:`.csv` (the tables).
"""

from __future__ import annotations

import io
import os
import sys
from pathlib import Path

from .. import outputs
from ..errors import InvalidParameterError
from . import csv as _csv
from .html import render_html
from .json_summary import summary_text
from .layout import DPI

__all__ = ["write_report", "render_pngs", "render_figures", "report_files", "figure_filename", "REPORT_FILES",
           "FIGURE_FORMATS"]

REPORT_FILES = ("index.html", "summary.json", "clumps.csv", "zones.csv", "snapshots.csv")
"""The files a report directory holds, besides ``figures/``."""
FIGURE_FORMATS = ("png", "pdf")
"""Every figure is written in these formats: PNG for the page, PDF (vector) for a paper."""


def render_figures(result, formats=FIGURE_FORMATS, dpi: int = DPI) -> dict:
    """Draw every figure of ``result``: ``{format: {key: bytes}}`` for each of ``formats``."""
    out = {fmt: {} for fmt in formats}
    for key, fig in result.figures.items():
        for fmt in formats:
            buf = io.BytesIO()
            fig.savefig(buf, format=fmt, dpi=dpi, metadata=outputs.figure_metadata(fmt))
            out[fmt][key] = buf.getvalue()
    return out


def render_pngs(result, dpi: int = DPI) -> dict:
    """Draw every figure of ``result`` and return ``{key: PNG bytes}``."""
    return render_figures(result, ("png",), dpi)["png"]


def figure_stem(result, key: str) -> str:
    """The file name of figure ``key`` in figures/, without its extension."""
    index, _, kind = key.partition("_")
    if not index.isdigit():
        return key
    stem = Path(result.snapshots[int(index)].name).stem
    stem = "".join(c if c.isalnum() or c in "-_." else "_" for c in stem)[:100]  # a file name is at most 255 bytes
    return f"{int(index):02d}_{stem}_{kind}"


def figure_filename(result, key: str) -> str:
    """The PNG file name of figure ``key`` in figures/."""
    return f"{figure_stem(result, key)}.png"


def report_files(result) -> dict:
    """Every file of the report of ``result``: ``{path relative to the report directory: bytes or str}``.

    ``figures/<stem>.png`` and ``.pdf`` for every figure, summary.json, clumps.csv, zones.csv,
    snapshots.csv, haloes.csv (with a halo catalogue), series.csv (outputs of one run) and index.html (which embeds the PNGs and links both files of each figure).
    """
    drawn = render_figures(result)
    stems = {key: figure_stem(result, key) for key in drawn["png"]}
    files = {f"figures/{stems[key]}.{fmt}": data for fmt, figs in drawn.items() for key, data in figs.items()}
    files["summary.json"] = summary_text(result.summary)
    files["clumps.csv"] = _csv.clumps_csv(result)
    files["zones.csv"] = _csv.zones_csv(result)
    files["snapshots.csv"] = _csv.snapshots_csv(result)
    tables = result.tables
    for name, key, text in (("haloes.csv", "haloes", _csv.haloes_csv), ("series.csv", "series", _csv.series_csv)):
        if tables.get(key) is not None and len(tables[key]):  # a halo catalogue; outputs of one run
            files[name] = text(result)
    files["index.html"] = render_html(result, drawn["png"], stems)
    return files


def write_report(result, directory, *, json_target: str | None = None, force: bool = False,
                 inputs=None, option: str = "output directory") -> Path:
    """Write the report of ``result`` into ``directory``, following the ownership rule of :mod:`snapcheck.outputs`.

    The directory must be new, empty, or a previous snapcheck report (it holds
    ``.snapcheck-report.json``, the list of files snapcheck wrote there); only those files are
    replaced or removed, anything else in it is left alone. Every file is written to a staging
    directory first and moved in at the end, the replaced files kept aside until the new report is
    complete: an error while drawing or writing (a full disk, Ctrl-C, SIGTERM) leaves the previous
    state, and a report left half moved in by a killed process is repaired by the next write.

    Parameters
    ----------
    result : AuditResult
        What :func:`snapcheck.audit` returned.
    directory : str or os.PathLike
        Created if it does not exist.
    json_target : str or os.PathLike, optional
        Also write summary.json to this path, or to stdout for ``"-"``.
    force : bool
        Also write into a directory that is not a snapcheck report, replacing regular files with
        the names snapcheck writes (never deleting anything else, never an input).
    inputs : iterable of str, optional
        Files that must never be replaced (default: every file of the audited snapshots: each
        member of a multi-file set and the sources of a virtual file).
    option : str
        How ``directory`` is named in messages (the command line passes ``"-o"``).

    Returns
    -------
    pathlib.Path
        Path of index.html.

    Raises
    ------
    InvalidParameterError
        ``result`` is not an audit result, or the directory (or ``json_target``) may not be
        written; checked before anything is drawn.
    OutputWriteError
        Writing failed (a full disk); the directory is as it was.
    """
    if not (hasattr(result, "snapshots") and hasattr(result, "summary") and hasattr(result, "figures")):
        raise InvalidParameterError("result", _short(result), "must be the AuditResult of snapcheck.audit(...)")
    if not isinstance(directory, (str, os.PathLike)) or isinstance(directory, bool):
        raise InvalidParameterError("directory", _short(directory), "must be a directory path (str or os.PathLike)")
    if json_target is not None and (not isinstance(json_target, (str, os.PathLike)) or isinstance(json_target, bool)):
        raise InvalidParameterError("json_target", _short(json_target), 'must be a file path or "-"')
    if inputs is None:
        inputs = outputs.input_files([s.info.filename for s in result.snapshots if getattr(s.info, "filename", None)])
    out = outputs.check_report_dir(directory, option=option, force=force, inputs=inputs)
    if json_target is not None:
        outputs.check_json_beside_report(json_target, directory, json_option="json_target")
        outputs.check_file(json_target, option="json_target", kind="audit", force=force, inputs=inputs)

    files = report_files(result)
    text = files["summary.json"]
    with outputs.ReportWriter(out, kind="audit-report", force=force, inputs=inputs, option=option) as writer:
        for rel, data in files.items():
            _stage(writer, rel, data)
    if json_target is not None:
        if os.fspath(json_target) == "-":
            sys.stdout.write(text)
        else:
            outputs.atomic_write(json_target, lambda p: Path(p).write_text(text, encoding="utf-8"),
                                 option="json_target")
    return out / "index.html"


def _stage(writer, rel: str, data) -> None:
    """Stage one report file; a failed write names it (the writer then says which report file failed)."""
    path = writer.path(rel)
    try:
        if isinstance(data, bytes):
            path.write_bytes(data)
        else:
            path.write_text(data, encoding="utf-8")
    except OSError as exc:
        if exc.filename is None:
            exc.filename = str(path)
        raise


def _short(value) -> str:
    text = " ".join(repr(value).split())
    return text if len(text) <= 60 else text[:57] + "..."
