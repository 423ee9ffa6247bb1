"""Write an audit as a report: index.html, summary.json, clumps.csv, zones.csv, figures/*.png.

The report draws and formats what :func:`snapcheck.audit` computed and computes nothing new.

Modules: :mod:`.figures` (matplotlib panels and figures), :mod:`.html` (the self-contained page),
:mod:`.json_summary` (summary.json and its schema), :mod:`.csv` (the tables).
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
        inputs = outputs.input_files([s.filename for s in result.snapshots if getattr(s, "filename", None)])
    out = outputs.check_report_dir(directory, option=option, force=force, inputs=inputs)
    if json_target is not None:
        outputs.check_json_beside_report(json_target, directory, json_option="json_target")
        outputs.check_file(json_target, option="json_target", kind="audit", force=force, inputs=inputs)

    summary = result.summary
    text = summary_text(summary)
    pngs = render_pngs(result)
    page = render_html(result, pngs)
    with outputs.ReportWriter(out, kind="audit-report", force=force, inputs=inputs, option=option) as writer:
        for key, png in pngs.items():
            _stage(writer, f"figures/{figure_filename(result, key)}", png)
        _stage(writer, "summary.json", text)
        _stage(writer, "clumps.csv", _csv.clumps_csv(result))
        _stage(writer, "zones.csv", _csv.zones_csv(result))
        _stage(writer, "snapshots.csv", _csv.snapshots_csv(result))
        _stage(writer, "index.html", page)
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
