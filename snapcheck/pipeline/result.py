"""The results of an audit: :class:`SnapshotAudit` (one snapshot, one field per stage) and :class:`AuditResult`.

Both are what the report draws (:mod:`snapcheck.report` computes nothing new) and what a script
reads: every number of summary.json is a property here, computed from the stages' frozen results.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from .. import __version__
from ..stages import ClumpResult, FigureData, GasArrays, GasPartials, Recommendations, SnapshotInfo, Verdict
from ..stages.haloes import HaloResult
from ..stages.text import finite_or_none, jsonable, log_or_none, overall_source
from .series import group_series

__all__ = ["SnapshotAudit", "AuditResult", "same_resolution"]


_NO_ARRAY = np.zeros(0)


@dataclass(frozen=True)
class SnapshotAudit:
    """The audit of one snapshot: one result per stage.

    Attributes
    ----------
    info : SnapshotInfo
        Stage "read": file, code, time, resolution (with sources), X_H.
    gas : GasPartials
        Stage "zones": the additive gas summary (zone masses, phase histograms, density ratio...).
    clumping : ClumpResult
        Stage "clumps".
    advice : Recommendations
        Stage "recommendations": eqs. (11)/(15) and (13) at n_sim,max and at the highest recomputed density.
    drawing : FigureData
        Stage "figures": criteria curves and the stellar map.
    judgement : Verdict
        Stage "verdict": status, reasons, sentence.
    condition_ii : str
        How condition (ii) of the runaway zone was evaluated.
    zone_method : str
        How lambda_J,s was computed for the sec. 3.2 zone table ("fit" when condition_ii is
        "paper_eq10": eq. 10 is an approximation of condition (ii) only).
    arrays : GasArrays or None
        Per-particle arrays (in-memory audits only), for figures that still draw from them.
    notes : tuple of str
    timings : dict of str -> float
        Seconds per stage.
    engine : dict
        How the gas stages ran (summary.json "engine"): ``engine`` ("in-memory", "serial" or
        "dask"), ``chunks``, ``workers``, ``region`` (None: the whole snapshot), ``density_tolerance``.
    haloes : HaloResult or None
        Stage "haloes": the per-halo table, totals and rankings (None: no halo catalogue).
    mode, mode_reason : str
        "galaxy" or "box" (:mod:`snapcheck.stages.mode`) and why.
    run : dict
        The run key of the output (:func:`snapcheck.pipeline.series.run_identity`): which run it
        belongs to, its scale factor, redshift and time.

    The flat names of snapcheck 0.1 (``zone_mass_recomputed_Msun``, ``density_ratio``,
    ``resolution``, ``nH_recomputed``...) are read-only properties computed from these.
    """

    info: SnapshotInfo
    gas: GasPartials = field(repr=False)
    clumping: ClumpResult = field(repr=False)
    advice: Recommendations = field(repr=False)
    drawing: FigureData = field(repr=False)
    judgement: Verdict
    condition_ii: str = "fit"
    zone_method: str = "fit"
    arrays: GasArrays | None = field(default=None, repr=False)
    notes: tuple = ()
    timings: dict = field(default_factory=dict)
    engine: dict = field(default_factory=lambda: {"engine": "in-memory", "chunks": 1, "workers": 1, "region": None})
    haloes: HaloResult | None = field(default=None, repr=False)
    mode: str = "galaxy"
    mode_reason: str = ""
    run: dict = field(default_factory=dict, repr=False)

    # --- status ---------------------------------------------------------------------------
    status = property(lambda self: self.judgement.status, doc='"ok", "flagged" or "undetermined".')
    flagged = property(lambda self: self.judgement.flagged, doc="Gas in the runaway zone above the threshold.")
    undetermined = property(lambda self: self.judgement.undetermined, doc="The audit cannot judge.")
    undetermined_reasons = property(lambda self: list(self.judgement.reasons), doc="Why it cannot judge.")
    verdict = property(lambda self: self.judgement.sentence, doc="The one-sentence verdict.")

    # --- metadata -------------------------------------------------------------------------
    filename = property(lambda self: self.info.filename)
    name = property(lambda self: self.info.name)
    code = property(lambda self: self.info.code)
    time_Myr = property(lambda self: self.info.time_Myr)
    redshift = property(lambda self: self.info.redshift)
    scale_factor = property(lambda self: float(self.run.get("scale_factor", 1.0)) if self.run else
                            (1.0 / (1.0 + self.redshift) if self.redshift is not None else 1.0),
                            doc="Scale factor a of the output (1 when not cosmological).")
    resolution_obj = property(lambda self: self.info.resolution, doc="The Resolution the audit used.")

    @property
    def resolution(self) -> dict:
        """The Resolution as a dict (``particle_mass_Msun``, ``softening_pc``, ``h_min_pc``...)."""
        return self.info.resolution.to_dict()

    @property
    def resolution_sources(self) -> dict:
        """Where each resolution parameter comes from (file metadata, preset, command line)."""
        return dict(self.info.resolution.sources or {})

    # --- gas ------------------------------------------------------------------------------
    gas_count = property(lambda self: self.gas.count)
    gas_mass_Msun = property(lambda self: self.gas.mass_Msun)
    fraction_at_h_min_mass = property(lambda self: self.gas.fraction_at_h_min_mass)
    fraction_at_h_min_number = property(lambda self: self.gas.fraction_at_h_min_number)
    zone_mass_stored_Msun = property(lambda self: self.gas.zone_mass_Msun("stored"))
    zone_mass_recomputed_Msun = property(lambda self: self.gas.zone_mass_Msun("recomputed"))
    zone_count_stored = property(lambda self: self.gas.zone_count("stored"))
    zone_count_recomputed = property(lambda self: self.gas.zone_count("recomputed"))
    zones = property(lambda self: self.gas.zone_table(), doc="The zone table (sec. 3.2 zones and the runaway zone).")
    density_ratio = property(lambda self: self.gas.ratio.summary())
    density_ratio_at_h_min = property(lambda self: self.gas.ratio_at_h_min.summary())
    cumulative = property(lambda self: self.gas.cumulative_curves())
    phase_histograms = property(lambda self: dict(self.gas.phase),
                                doc='{"stored", "recomputed"} -> PhaseHistogram (CONTRACT.md item 3).')
    nH_hmin_cm3 = property(lambda self: self.drawing.zone_nH_min_cm3, doc="n_H,hmin of eq. (8) [cm^-3].")
    zone_nH_min_cm3 = property(lambda self: self.drawing.zone_nH_min_cm3)
    zone_boundary = property(lambda self: self.drawing.zone_boundary)
    jeans_lines = property(lambda self: self.drawing.jeans_lines)
    star_map = property(lambda self: self.drawing.star_map)
    nH_stored = property(lambda self: self.arrays.nH_stored if self.arrays else _NO_ARRAY)
    nH_recomputed = property(lambda self: self.arrays.nH_recomputed if self.arrays else _NO_ARRAY)
    temperatures = property(lambda self: self.arrays.temperatures if self.arrays else _NO_ARRAY)
    masses = property(lambda self: self.arrays.masses if self.arrays else _NO_ARRAY)
    at_h_min = property(lambda self: self.arrays.at_h_min if self.arrays else _NO_ARRAY.astype(bool))

    # --- clumps and recommendations -------------------------------------------------------
    clumps = property(lambda self: self.clumping.table, doc="The clump catalogue (DataFrame).")
    clump_counts = property(lambda self: self.clumping.counts)
    linking_length_pc = property(lambda self: self.clumping.linking_length_pc)
    min_members = property(lambda self: self.clumping.min_members)
    centre_pc = property(lambda self: self.clumping.centre_pc)
    recommendations = property(lambda self: self.advice.to_dict())

    @property
    def log_zone_mass_stored(self) -> float | None:
        """log10 of the stored-density zone mass in Msun, None when it is zero (as the paper prints it)."""
        return log_or_none(self.zone_mass_stored_Msun)

    @property
    def log_zone_mass_recomputed(self) -> float | None:
        """log10 of the recomputed-density zone mass in Msun, None when it is zero."""
        return log_or_none(self.zone_mass_recomputed_Msun)

    def summary(self) -> dict:
        """The snapshot's entry of summary.json (keys of report/summary_schema.json)."""
        return {
            "snapshot": self.filename, "name": self.name, "code": self.code,
            "time_Myr": finite_or_none(self.time_Myr), "redshift": finite_or_none(self.redshift),
            "scale_factor": float(self.scale_factor),
            "resolution": self._resolution_entry(),
            "gas": self._gas_entry(),
            "runaway_zone": {
                "mass_stored_Msun": float(self.zone_mass_stored_Msun),
                "mass_recomputed_Msun": float(self.zone_mass_recomputed_Msun),
                "log_mass_stored": self.log_zone_mass_stored, "log_mass_recomputed": self.log_zone_mass_recomputed,
                "count_stored": int(self.zone_count_stored), "count_recomputed": int(self.zone_count_recomputed),
                "n_H_min_cm3": finite_or_none(self.zone_nH_min_cm3), "condition_ii": self.condition_ii,
                "zone_table_method": self.zone_method,
            },
            "zones": [{k: jsonable(v) for k, v in row.items()} for row in self.zones.to_dict(orient="records")],
            "density_ratio": {**_ratio_entry(self.density_ratio), "at_h_min": _ratio_entry(self.density_ratio_at_h_min)},
            "clumps": {**self.clump_counts, "linking_length_pc": float(self.linking_length_pc),
                       "min_members": int(self.min_members)},
            "recommendations": self._recommendations_entry(),
            "verdict": self.verdict, "status": self.status, "undetermined_reasons": self.undetermined_reasons,
            "mode": {"mode": self.mode, "reason": self.mode_reason},
            "haloes": None if self.haloes is None else self.haloes.summary(),
            "flagged": bool(self.flagged),
            "centre_pc": None if self.centre_pc is None or self.mode == "box" else [float(c) for c in self.centre_pc],
            "notes": [str(n) for n in self.notes],
            "timings_s": {k: round(float(v), 4) for k, v in self.timings.items()},
            "engine": {k: jsonable(v) for k, v in self.engine.items()},
        }

    def _resolution_entry(self) -> dict:
        res = self.resolution
        res.pop("source", None)
        sources = self.resolution_sources
        res["source"] = overall_source(sources)
        res["sources"] = {str(k): str(v) for k, v in sources.items()}
        return {k: jsonable(v) for k, v in res.items()}

    def _gas_entry(self) -> dict:
        g = self.gas
        return {"count": int(g.count), "mass_Msun": float(g.mass_Msun), "n_H_hmin_cm3": finite_or_none(self.nH_hmin_cm3),
                "fraction_at_h_min": float(g.fraction_at_h_min_mass),
                "fraction_at_h_min_number": float(g.fraction_at_h_min_number),
                "nonconverged_count": int(g.nonconverged_count),
                "nonconverged_mass_Msun": float(g.nonconverged_mass_Msun)}

    def _recommendations_entry(self) -> dict:
        r = self.recommendations
        return {"h_min_max_pc": finite_or_none(r["h_min_max_pc"]),
                "softening_min_subk_pc": finite_or_none(r["softening_min_subk_pc"]),
                "n_H_max_recomputed_cm3": finite_or_none(r["n_H_max_recomputed_cm3"]),
                "messages": [str(m) for m in r["messages"]],
                "at_n_sim_max": r["at_n_sim_max"], "at_highest_recomputed": r["at_highest_recomputed"]}


def _ratio_entry(d: dict) -> dict:
    return {k: (int(v) if k == "count" else finite_or_none(v)) for k, v in d.items()}


def same_resolution(a: SnapshotAudit, b: SnapshotAudit) -> bool:
    """Same particle mass, softening and h_min (to 1e-6 relative)."""
    for k in ("particle_mass_Msun", "softening_pc", "h_min_pc"):
        x, y = a.resolution.get(k), b.resolution.get(k)
        if x is None or y is None or not math.isclose(float(x), float(y), rel_tol=1e-6, abs_tol=1e-12):
            return False
    return True


def empty_frame_like(frames) -> pd.DataFrame:
    frames = list(frames)
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


class AuditResult:
    """The audit of one or several snapshots, ready to be written as a report.

    Attributes
    ----------
    snapshots : list of SnapshotAudit
        One entry per audited snapshot, in the order given.
    summary : dict
        The content of summary.json: ``{"snapcheck_version", "verdict", "status", "snapshots": [...]}``.
    tables : dict of pandas.DataFrame
        ``"snapshots"`` (one row per snapshot, the comparison table), ``"zones"`` and
        ``"clumps"`` (with a ``snapshot`` column).
    figures : dict of matplotlib.figure.Figure
        The report's figures, drawn on first access by :mod:`snapcheck.report.figures`.
    same_run : bool
        Whether the snapshots look like outputs of one run (same code, same resolution
        parameters, distinct times; the gas count may fall as stars form): the report then adds a time series.
    """

    def __init__(self, snapshots: Sequence[SnapshotAudit], *, settings: dict | None = None):
        self.snapshots = list(snapshots)
        self.settings = dict(settings or {})
        self._figures = None

    # --- numbers -------------------------------------------------------------------------
    @property
    def flagged(self) -> bool:
        """Whether any snapshot has gas in the runaway collapse zone above the flag threshold."""
        return any(s.flagged for s in self.snapshots)

    @property
    def undetermined(self) -> bool:
        """Whether the audit could not judge at least one snapshot (too few gas particles, unconverged densities)."""
        return any(s.undetermined for s in self.snapshots)

    @property
    def status(self) -> str:
        """``"undetermined"`` if any snapshot is, else ``"flagged"`` if any is, else ``"ok"``."""
        return "undetermined" if self.undetermined else "flagged" if self.flagged else "ok"

    @property
    def verdict(self) -> str:
        """One sentence for the whole report."""
        snaps = self.snapshots
        if len(snaps) == 1:
            return snaps[0].verdict
        unsure = [s for s in snaps if s.undetermined]
        bad = [s for s in snaps if s.flagged]
        head = ""
        if unsure:
            head = (f"The audit cannot judge {len(unsure)} of {len(snaps)} snapshots ("
                    + "; ".join(f"{s.name}: {', '.join(s.undetermined_reasons)}" for s in unsure) + "). ")
        if not bad:
            judged = len(snaps) - len(unsure)
            if not judged:
                return head.strip()
            return head + (f"None of the {judged} judged snapshots has gas in the runaway collapse zone: "
                           "h_min is small enough in every one.")
        worst = max(bad, key=lambda s: s.zone_mass_recomputed_Msun)
        return head + (f"{len(bad)} of {len(snaps)} snapshots have gas in the runaway collapse zone; "
                       f"worst: {worst.name}: {worst.verdict}")

    @property
    def series(self) -> list:
        """The runs among the snapshots (:func:`snapcheck.pipeline.series.group_series`), each a Series in time order."""
        return group_series(self.snapshots)

    @property
    def same_run(self) -> bool:
        """True when the snapshots are several outputs of one run (see the class docstring)."""
        if len(self.snapshots) < 2:
            return False
        times = [s.time_Myr for s in self.snapshots]
        if any(t is None for t in times) or len(set(times)) != len(times):
            return False
        series = self.series
        return len(series) == 1 and all(s.gas_count > 0 for s in self.snapshots)

    @property
    def summary(self) -> dict:
        """The summary.json document."""
        return {
            "snapcheck_version": __version__,
            "verdict": self.verdict,
            "status": self.status,
            "flagged": self.flagged,
            "undetermined": self.undetermined,
            "same_run": self.same_run,
            "series": [x.summary(self.snapshots) for x in self.series if len(x.indices) > 1],
            "settings": {k: jsonable(v) for k, v in self.settings.items()},
            "snapshots": [s.summary() for s in self.snapshots],
        }

    @property
    def tables(self) -> dict:
        """The report's tables as DataFrames: ``snapshots``, ``zones``, ``clumps``, ``haloes`` (each with z and a), ``series``."""
        rows = [_table_row(s) for s in self.snapshots]

        def tagged(s, t):
            return t.assign(snapshot=s.name, redshift=s.redshift, scale_factor=s.scale_factor)[
                ["snapshot", "redshift", "scale_factor", *[c for c in t.columns if c not in ("redshift", "scale_factor")]]]

        zones = [tagged(s, s.zones) for s in self.snapshots]
        clumps = [tagged(s, s.clumps) for s in self.snapshots]
        haloes = [tagged(s, s.haloes.table) for s in self.snapshots if s.haloes is not None]
        series = [x.table(self.snapshots).assign(series=k) for k, x in enumerate(self.series) if len(x.indices) > 1]
        return {
            "snapshots": pd.DataFrame(rows),
            "zones": pd.concat(zones, ignore_index=True) if zones else pd.DataFrame(),
            "clumps": pd.concat(clumps, ignore_index=True) if clumps else pd.DataFrame(),
            "haloes": pd.concat(haloes, ignore_index=True) if haloes else pd.DataFrame(),
            "series": pd.concat(series, ignore_index=True) if series else pd.DataFrame(),
        }

    # --- drawing and writing (delegated to snapcheck.report) ---------------------------------
    @property
    def figures(self) -> dict:
        """The report's figures (matplotlib Figures by name), drawn once on first access."""
        if self._figures is None:
            from ..report.figures import make_figures

            self._figures = make_figures(self)
        return self._figures

    def write_report(self, directory, *, json_target: str | None = None) -> Path:
        """Write index.html, summary.json, clumps.csv, zones.csv, snapshots.csv and figures/*.png to ``directory``.

        Parameters
        ----------
        directory : str or os.PathLike
            Created if needed. Files are written to a temporary sibling first and moved in at
            the end, so a failure leaves nothing half-written.
        json_target : str, optional
            Also write summary.json here (``"-"`` for stdout).

        Returns
        -------
        pathlib.Path
            The path of index.html.
        """
        from ..report import write_report

        return write_report(self, directory, json_target=json_target)

    def __repr__(self) -> str:
        return f"AuditResult({len(self.snapshots)} snapshot(s), status={self.status!r}, verdict={self.verdict!r})"


def _table_row(s: SnapshotAudit) -> dict:
    """One row of the comparison table (snapshots.csv)."""
    rec, res = s.recommendations, s.resolution
    return {
        "snapshot": s.name, "code": s.code, "time_Myr": s.time_Myr, "redshift": s.redshift,
        "scale_factor": s.scale_factor, "mode": s.mode,
        "particle_mass_Msun": res.get("particle_mass_Msun"), "softening_pc": res.get("softening_pc"),
        "h_min_pc": res.get("h_min_pc"), "n_H_hmin_cm3": s.nH_hmin_cm3, "fraction_at_h_min": s.fraction_at_h_min_mass,
        "zone_mass_stored_Msun": s.zone_mass_stored_Msun, "zone_mass_recomputed_Msun": s.zone_mass_recomputed_Msun,
        "density_ratio_median": s.density_ratio.get("median"), "density_ratio_p99": s.density_ratio.get("p99"),
        "clumps": s.clump_counts.get("count", 0), "clumps_outside_centre": s.clump_counts.get("count_outside_centre"),
        "clumps_massive": s.clump_counts.get("count_massive", 0),
        "h_min_max_pc": rec.get("h_min_max_pc"), "softening_min_subk_pc": rec.get("softening_min_subk_pc"),
        "h_min_max_at_n_sim_max_pc": rec["at_n_sim_max"]["h_min_max_pc"],
        "flagged": s.flagged, "status": s.status,
    }
