"""Write an audit as a report: index.html, summary.json, clumps.csv, zones.csv, figures/*.png.

The report draws and formats what :func:`snapcheck.audit` computed and computes nothing new.

Modules: :mod:`.figures` (matplotlib panels and figures), :mod:`.html` (the self-contained page),
:mod:`.json_summary` (summary.json and its schema), :mod:`.csv` (the tables).
"""

from __future__ import annotations

import io
import os
import shutil
import tempfile
from pathlib import Path

from ..errors import InvalidParameterError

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


def _figure_filename(result, key: str) -> str:
    index, _, kind = key.partition("_")
    if not index.isdigit():
        return f"{key}.png"
    stem = Path(result.snapshots[int(index)].name).stem
    stem = "".join(c if c.isalnum() or c in "-_." else "_" for c in stem)
    return f"{int(index):02d}_{stem}_{kind}.png"


def write_report(result, directory, *, json_target: str | None = None) -> Path:
    """Write the report of ``result`` into ``directory``.

    Everything is first written to a temporary directory next to ``directory`` and moved in at
    the end: an error while drawing or writing leaves nothing behind.

    Parameters
    ----------
    result : AuditResult
    directory : str or os.PathLike
        Created if it does not exist; existing report files in it are replaced.
    json_target : str, optional
        Also write summary.json to this path, or to stdout for ``"-"``.

    Returns
    -------
    pathlib.Path
        Path of index.html.

    Raises
    ------
    InvalidParameterError
        If ``directory`` exists and is not a directory, or its parent cannot be written.
    """
    from . import csv as _csv
    from .html import render_html
    from .json_summary import summary_text

    out = Path(directory)
    if out.exists() and not out.is_dir():
        raise InvalidParameterError("output directory", str(out), "exists and is not a directory")
    parent = out.resolve().parent
    if not parent.exists():
        raise InvalidParameterError("output directory", str(out), f"its parent {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise InvalidParameterError("output directory", str(out), f"cannot write in {parent}")

    summary = result.summary
    text = summary_text(summary)
    pngs = render_pngs(result)
    page = render_html(result, pngs)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=parent))
    try:
        (tmp / "figures").mkdir()
        for key, png in pngs.items():
            (tmp / "figures" / _figure_filename(result, key)).write_bytes(png)
        (tmp / "summary.json").write_text(text, encoding="utf-8")
        (tmp / "clumps.csv").write_text(_csv.clumps_csv(result), encoding="utf-8")
        (tmp / "zones.csv").write_text(_csv.zones_csv(result), encoding="utf-8")
        (tmp / "snapshots.csv").write_text(_csv.snapshots_csv(result), encoding="utf-8")
        (tmp / "index.html").write_text(page, encoding="utf-8")
        out.mkdir(exist_ok=True)
        if (out / "figures").is_dir():
            shutil.rmtree(out / "figures")
        for item in tmp.iterdir():
            os.replace(item, out / item.name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    if json_target is not None:
        if json_target == "-":
            import sys

            sys.stdout.write(text)
        else:
            Path(json_target).write_text(text, encoding="utf-8")
    return out / "index.html"
