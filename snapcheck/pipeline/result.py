"""The results of an audit: :class:`SnapshotAudit` (one snapshot, one field per stage) and :class:`AuditResult`.

Both are what the report draws (:mod:`snapcheck.report` computes nothing new) and what a script
reads. A :class:`SnapshotAudit` holds the stages' frozen results under the names of what they are
(``info``, ``gas``, ``clumps``, ``recommendations``, ``figure_data``, ``verdict``); summary.json's
entry of a snapshot (:meth:`SnapshotAudit.summary`) is computed from them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import pandas as pd

from .. import __version__
from ..report import write_report
from ..report.figures import make_figures
from ..stages import ClumpResult, FigureData, GasArrays, GasPartials, Recommendations, SnapshotInfo, Verdict
from ..stages.haloes import HaloResult
from ..stages.series import group_series
from ..stages.text import finite_or_none, jsonable, log_or_none, overall_source

__all__ = ["SnapshotAudit", "AuditResult"]


@dataclass(frozen=True)
class SnapshotAudit:
    """The audit of one snapshot: one result per stage, and how the audit ran.

    Attributes
    ----------
    info : SnapshotInfo
        Stage "read": file, code, time, resolution parameters (with sources), X_H.
    gas : GasPartials
        Stage "zones": the additive summary of every gas particle (zone masses
        ``gas.zone_mass_Msun("recomputed")``, phase histograms ``gas.phase``, density ratio
        ``gas.ratio``...).
    clumps : ClumpResult
        Stage "clumps": the catalogue (``clumps.table``, a DataFrame), ``clumps.counts``, the
        galaxy centre.
    recommendations : Recommendations
        Stage "recommendations": eqs. (11)/(15) and (13) at n_sim,max (``.at_n_sim_max``) and at
        the highest recomputed density (``.at_highest_recomputed``).
    figure_data : FigureData
        Stage "figures": criteria curves, the stellar map and the zone-gas map.
    verdict : Verdict
        Stage "verdict": ``status`` ("ok", "flagged", "undetermined"), ``sentence``, ``reasons``.
    condition_ii : str
        How condition (ii) of the runaway zone was evaluated ("fit", "root", "exact", "paper_eq10").
    zone_method : str
        How lambda_J,s was computed for the sec. 3.2 zone table ("fit" when condition_ii is
        "paper_eq10": eq. 10 approximates condition (ii) only).
    arrays : GasArrays or None
        Per-particle gas arrays (in-memory audits only; a chunked audit keeps none).
    notes : tuple of str
        What the reader and the stages want the reader of the report to know.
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
        The run key of the output (:func:`snapcheck.stages.series.run_identity`): which run it
        belongs to, its scale factor, redshift and time.
    """

    info: SnapshotInfo
    gas: GasPartials = field(repr=False)
    clumps: ClumpResult = field(repr=False)
    recommendations: Recommendations = field(repr=False)
    figure_data: FigureData = field(repr=False)
    verdict: Verdict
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

    @property
    def name(self) -> str:
        """The snapshot's file name without its directory (the report's label)."""
        return self.info.name

    @property
    def scale_factor(self) -> float:
        """Scale factor a of the output (1 when not cosmological)."""
        if self.run:
            return float(self.run.get("scale_factor", 1.0))
        z = self.info.redshift
        return 1.0 / (1.0 + z) if z is not None else 1.0

    @property
    def region(self) -> str | None:
        """The audited region's description, None for the whole snapshot."""
        return (self.engine or {}).get("region")

    @property
    def nH_hmin_cm3(self) -> float:
        """n_H,hmin of eq. (8) [cm^-3], condition (i) of the runaway zone (inf without h_min)."""
        return self.figure_data.zone_nH_min_cm3

    def summary(self) -> dict:
        """The snapshot's entry of summary.json (keys of report/summary_schema.json)."""
        info, gas, counts = self.info, self.gas, self.clumps.counts
        m_stored, m_rec = gas.zone_mass_Msun("stored"), gas.zone_mass_Msun("recomputed")
        centre = self.clumps.centre_pc
        return {
            "snapshot": info.filename, "name": info.name, "code": info.code,
            "time_Myr": finite_or_none(info.time_Myr), "redshift": finite_or_none(info.redshift),
            "scale_factor": float(self.scale_factor),
            "resolution": self._resolution_entry(),
            "gas": self._gas_entry(),
            "runaway_zone": {
                "mass_stored_Msun": float(m_stored), "mass_recomputed_Msun": float(m_rec),
                "log_mass_stored": log_or_none(m_stored), "log_mass_recomputed": log_or_none(m_rec),
                "count_stored": int(gas.zone_count("stored")), "count_recomputed": int(gas.zone_count("recomputed")),
                "n_H_min_cm3": finite_or_none(self.nH_hmin_cm3), "condition_ii": self.condition_ii,
                "zone_table_method": self.zone_method,
            },
            "zones": [{k: jsonable(v) for k, v in row.items()} for row in gas.zone_table().to_dict(orient="records")],
            "density_ratio": {**_ratio_entry(gas.ratio.summary()), "at_h_min": _ratio_entry(gas.ratio_at_h_min.summary())},
            "clumps": {**counts, "linking_length_pc": float(self.clumps.linking_length_pc),
                       "min_members": int(self.clumps.min_members)},
            "recommendations": self._recommendations_entry(),
            "verdict": self.verdict.sentence, "status": self.verdict.status,
            "undetermined_reasons": list(self.verdict.reasons), "flagged": bool(self.verdict.flagged),
            "mode": {"mode": self.mode, "reason": self.mode_reason},
            "haloes": None if self.haloes is None else self.haloes.summary(),
            "centre_pc": None if centre is None or self.mode == "box" else [float(c) for c in centre],
            "notes": [str(n) for n in self.notes],
            "timings_s": {k: round(float(v), 4) for k, v in self.timings.items()},
            "engine": {k: jsonable(v) for k, v in self.engine.items()},
        }

    def _resolution_entry(self) -> dict:
        res = self.info.resolution.to_dict()
        res.pop("source", None)
        sources = dict(self.info.resolution.sources or {})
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
        r = self.recommendations.for_status(self.verdict.status).to_dict()
        return {k: jsonable(v) for k, v in r.items()}


def _ratio_entry(d: dict) -> dict:
    return {k: (int(v) if k == "count" else finite_or_none(v)) for k, v in d.items()}


def _combined_verdict(snaps: list) -> Verdict:
    if len(snaps) == 1:
        return snaps[0].verdict
    unsure = [s for s in snaps if s.verdict.undetermined]
    bad = [s for s in snaps if s.verdict.flagged]
    status = "undetermined" if unsure else "flagged" if bad else "ok"
    reasons = tuple(f"{s.name}: {r}" for s in unsure for r in s.verdict.reasons)
    head = ""
    if unsure:
        head = (f"The audit cannot judge {len(unsure)} of {len(snaps)} snapshots ("
                + "; ".join(f"{s.name}: {', '.join(s.verdict.reasons)}" for s in unsure) + "). ")
    if not bad:
        judged = len(snaps) - len(unsure)
        if not judged:
            return Verdict(status, head.strip(), reasons)
        return Verdict(status, head + (f"None of the {judged} judged snapshots has gas in the runaway collapse zone: "
                                       "h_min is small enough in every one."), reasons)
    worst = max(bad, key=lambda s: s.gas.zone_mass_Msun("recomputed"))
    return Verdict(status, head + (f"{len(bad)} of {len(snaps)} snapshots have gas in the runaway collapse zone; "
                                   f"worst: {worst.name}: {worst.verdict.sentence}"), reasons)


class AuditResult:
    """The audit of one or several snapshots, ready to be written as a report.

    Attributes
    ----------
    snapshots : list of SnapshotAudit
        One entry per audited snapshot, in the order given.
    settings : dict
        The audit's options, as summary.json records them.
    verdict : Verdict
        Of all snapshots: ``status`` "undetermined" if any snapshot is, else "flagged" if any is,
        else "ok"; one ``sentence`` for the whole report.
    headline : str
        The sentence as printed, beginning "In the region ... only:" for a region audit.
    summary : dict
        The content of summary.json: ``{"snapcheck_version", "verdict", "status", "snapshots": [...]}``.
    tables : dict of pandas.DataFrame
        ``"snapshots"`` (one row per snapshot, the comparison table), ``"zones"`` and
        ``"clumps"`` (with a ``snapshot`` column).
    figures : dict of matplotlib.figure.Figure
        The report's figures, drawn on first access by :mod:`snapcheck.report.figures`.
    same_run : bool
        Whether the snapshots are the outputs of one run (:func:`snapcheck.stages.series.group_series`:
        one simulation's identity, particle mass and softening/h_min rules; distinct times): the
        report then adds a time series.
    """

    def __init__(self, snapshots: Sequence[SnapshotAudit], *, settings: dict | None = None):
        self.snapshots = list(snapshots)
        self.settings = dict(settings or {})
        self._figures = None

    @property
    def verdict(self) -> Verdict:
        """The verdict of the whole audit (see the class docstring)."""
        return _combined_verdict(self.snapshots)

    @property
    def headline(self) -> str:
        """The verdict's sentence as the report and the command line print it: with the region, for a region audit."""
        regions = sorted({s.region for s in self.snapshots if s.region})
        sentence = self.verdict.sentence
        return f"In the region {', '.join(regions)} only: {sentence}" if regions else sentence

    @property
    def series(self) -> list:
        """The runs among the snapshots (:func:`snapcheck.stages.series.group_series`), each a Series in time order."""
        return group_series(self.snapshots)

    @property
    def same_run(self) -> bool:
        """True when the snapshots are several outputs of one run (see the class docstring)."""
        if len(self.snapshots) < 2:
            return False
        times = [s.info.time_Myr for s in self.snapshots]
        if any(t is None for t in times) or len(set(times)) != len(times):
            return False
        return len(self.series) == 1 and all(s.gas.count > 0 for s in self.snapshots)

    @property
    def summary(self) -> dict:
        """The summary.json document."""
        verdict = self.verdict
        return {
            "snapcheck_version": __version__,
            "verdict": verdict.sentence,
            "status": verdict.status,
            "flagged": any(s.verdict.flagged for s in self.snapshots),
            "undetermined": verdict.undetermined,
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
            return t.assign(snapshot=s.name, redshift=s.info.redshift, scale_factor=s.scale_factor)[
                ["snapshot", "redshift", "scale_factor", *[c for c in t.columns if c not in ("redshift", "scale_factor")]]]

        zones = [tagged(s, s.gas.zone_table()) for s in self.snapshots]
        clumps = [tagged(s, s.clumps.table) for s in self.snapshots]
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
            self._figures = make_figures(self)
        return self._figures

    def write_report(self, directory, *, json_target: str | None = None) -> Path:
        """Write index.html, summary.json, clumps.csv, zones.csv, snapshots.csv and figures/ to ``directory``.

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
        return write_report(self, directory, json_target=json_target)

    def __repr__(self) -> str:
        v = self.verdict
        return f"AuditResult({len(self.snapshots)} snapshot(s), status={v.status!r}, verdict={v.sentence!r})"


def _table_row(s: SnapshotAudit) -> dict:
    """One row of the comparison table (snapshots.csv)."""
    res, counts = s.info.resolution.to_dict(), s.clumps.counts
    ratio = s.gas.ratio.summary()
    hi, user = s.recommendations.at_highest_recomputed, s.recommendations.at_n_sim_max
    return {
        "snapshot": s.name, "code": s.info.code, "time_Myr": s.info.time_Myr, "redshift": s.info.redshift,
        "scale_factor": s.scale_factor, "mode": s.mode,
        "particle_mass_Msun": res.get("particle_mass_Msun"), "softening_pc": res.get("softening_pc"),
        "h_min_pc": res.get("h_min_pc"), "n_H_hmin_cm3": s.nH_hmin_cm3,
        "fraction_at_h_min": s.gas.fraction_at_h_min_mass,
        "zone_mass_stored_Msun": s.gas.zone_mass_Msun("stored"),
        "zone_mass_recomputed_Msun": s.gas.zone_mass_Msun("recomputed"),
        "density_ratio_median": ratio.get("median"), "density_ratio_p99": ratio.get("p99"),
        "clumps": counts.get("count", 0), "clumps_outside_centre": counts.get("count_outside_centre", 0),
        "clumps_massive": counts.get("count_massive", 0),
        "h_min_max_pc": hi.h_min_max_pc, "softening_min_subk_pc": hi.softening_min_subk_pc,
        "h_min_max_at_n_sim_max_pc": user.h_min_max_pc,
        "flagged": s.verdict.flagged, "status": s.verdict.status,
    }
