"""Audit snapshots for artificial clumping: Snapshot(s) -> :class:`AuditResult`.

:func:`audit` is the one place where the readers (:mod:`snapcheck.io`), the density
recomputation (:mod:`snapcheck.sph`), the criteria (:mod:`snapcheck.criteria`) and the clump
finder (:mod:`snapcheck.clumps`) meet. It follows the analysis of sec. 4 of Ploeckinger et al.
(2023): recompute every gas density as if h_min were zero, measure the gas mass in the runaway
collapse zone (eqs. 9 and 10) with the stored and the recomputed densities, find stellar clumps
with friends-of-friends (25 pc linking length, 50 members for m_B = 1e5 Msun), and turn the result
into recommendations (eqs. 11/15 and 13) and a one-sentence verdict.

Everything that the report shows is computed here; :mod:`snapcheck.report` only draws it.

References
----------
Ploeckinger, S., Nobels, F. S. J., Schaller, M., & Schaye, J. (2023), MNRAS 528, 2930,
"Resolution criteria to avoid artificial clumping in Lagrangian hydrodynamic simulations with a
multi-phase interstellar medium".
"""

from __future__ import annotations

import math
import os
import time as _time
import types
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import pandas as pd
import unyt

from . import __version__
from .errors import FieldNotFoundError, InvalidParameterError, SnapshotError
from .units import X_H, to_internal

__all__ = ["audit", "AuditResult", "SnapshotAudit", "default_min_members", "ZONE_FLAG_PARTICLES"]

REFERENCE_PARTICLE_MASS_MSUN = 1e5
"""Particle mass at which the paper uses 50 FoF members (sec. 4)."""
REFERENCE_MIN_MEMBERS = 50
"""FoF minimum membership of the paper for m_B = 1e5 Msun (sec. 4)."""
ZONE_FLAG_PARTICLES = 10
"""The verdict flags a run when the recomputed runaway-zone mass is at least this many particle masses."""
AT_H_MIN_RTOL = 1e-4
"""Relative tolerance for "stored h equals h_min": 22,871 of the 32,768 particles of the SWIFT fixture
coldbox_hmin_large_0004 (its README), of which 22,815 hold h_min exactly and the rest were drifted up to 1e-4."""
STAR_MAP_RADIUS_PC = 25e3
"""Radius of the stellar surface density map (Fig. 9 of the paper: r = 25 kpc)."""
JEANS_LINE_PARTICLES = (1, 10, 100)
"""The softened Jeans mass is drawn where it equals N m_B for these N (Fig. 8 of the paper)."""

CONDITION_II = ("fit", "root", "exact", "paper_eq10")
"""Ways to evaluate condition (ii) of the runaway zone (see :func:`snapcheck.criteria.zones.runaway_zone`)."""

_NH_GRID_CM3 = np.logspace(-6.0, 10.0, 161)


def default_min_members(particle_mass_Msun: float) -> int:
    """FoF minimum clump membership for a particle mass, scaled as in the paper.

    The paper uses 50 members for m_B = 1e5 Msun and 18 for m_B = 8e5 Msun (sec. 4, "a
    compromise between choosing the same number of particles and the same mass"): the minimum
    clump mass grows by 18 x 8 / 50 = 2.9, i.e. N_min = 50 (m_B / 1e5 Msun)^(-1/2), rounded.

    Parameters
    ----------
    particle_mass_Msun : float
        Baryonic particle mass in Msun.

    Returns
    -------
    int
        At least 2.

    Examples
    --------
    >>> default_min_members(1e5), default_min_members(8e5), default_min_members(1e4)
    (50, 18, 158)
    """
    if not (particle_mass_Msun > 0 and math.isfinite(particle_mass_Msun)):
        return REFERENCE_MIN_MEMBERS
    n = REFERENCE_MIN_MEMBERS * (particle_mass_Msun / REFERENCE_PARTICLE_MASS_MSUN) ** -0.5
    return max(2, int(round(n)))


# ------------------------------------------------------------------------------------------
# results
# ------------------------------------------------------------------------------------------
@dataclass
class SnapshotAudit:
    """The audit of one snapshot: numbers, tables, and the arrays the figures are drawn from.

    Scalars are plain floats in the unit their name carries (``_Msun``, ``_pc``, ``_cm3``,
    ``_Myr``); arrays are float64 in pc, Msun, K and cm^-3. Build it with :func:`audit`.
    """

    filename: str
    name: str
    code: str
    time_Myr: float | None
    redshift: float | None
    resolution: dict
    resolution_sources: dict
    gas_count: int
    gas_mass_Msun: float
    nH_hmin_cm3: float
    fraction_at_h_min_mass: float
    fraction_at_h_min_number: float
    condition_ii: str
    zone_mass_stored_Msun: float
    zone_mass_recomputed_Msun: float
    zone_count_stored: int
    zone_count_recomputed: int
    zones: pd.DataFrame
    density_ratio: dict
    density_ratio_at_h_min: dict
    clumps: pd.DataFrame
    clump_counts: dict
    linking_length_pc: float
    min_members: int
    recommendations: dict
    verdict: str
    flagged: bool
    notes: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)
    # arrays for the figures (report draws, it does not compute)
    nH_stored: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    nH_recomputed: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    temperatures: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    masses: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    at_h_min: np.ndarray = field(default_factory=lambda: np.zeros(0, bool), repr=False)
    zone_nH_min_cm3: float = math.inf
    centre_pc: tuple | None = None
    resolution_obj: Any = field(default=None, repr=False)
    zone_boundary: tuple = field(default_factory=lambda: (np.zeros(0), np.zeros(0)), repr=False)
    jeans_lines: dict = field(default_factory=dict, repr=False)
    cumulative: dict = field(default_factory=dict, repr=False)
    star_map: dict = field(default_factory=dict, repr=False)

    @property
    def log_zone_mass_stored(self) -> float | None:
        """log10 of the stored-density zone mass in Msun, None when it is zero (as the paper prints it)."""
        return _log_or_none(self.zone_mass_stored_Msun)

    @property
    def log_zone_mass_recomputed(self) -> float | None:
        """log10 of the recomputed-density zone mass in Msun, None when it is zero."""
        return _log_or_none(self.zone_mass_recomputed_Msun)

    def summary(self) -> dict:
        """This snapshot's entry of summary.json (keys as in DESIGN.md "summary.json")."""
        res = dict(self.resolution)
        given = res.pop("source", None)
        sources = dict(self.resolution_sources or (given if isinstance(given, dict) else {}))
        res["source"] = given if isinstance(given, str) else _overall_source(sources)
        res["sources"] = {str(k): str(v) for k, v in sources.items()}
        return {
            "snapshot": self.filename,
            "name": self.name,
            "code": self.code,
            "time_Myr": _finite_or_none(self.time_Myr),
            "redshift": _finite_or_none(self.redshift),
            "resolution": {k: _jsonable(v) for k, v in res.items()},
            "gas": {
                "count": int(self.gas_count),
                "mass_Msun": float(self.gas_mass_Msun),
                "n_H_hmin_cm3": _finite_or_none(self.nH_hmin_cm3),
                "fraction_at_h_min": float(self.fraction_at_h_min_mass),
                "fraction_at_h_min_number": float(self.fraction_at_h_min_number),
            },
            "runaway_zone": {
                "mass_stored_Msun": float(self.zone_mass_stored_Msun),
                "mass_recomputed_Msun": float(self.zone_mass_recomputed_Msun),
                "log_mass_stored": self.log_zone_mass_stored,
                "log_mass_recomputed": self.log_zone_mass_recomputed,
                "count_stored": int(self.zone_count_stored),
                "count_recomputed": int(self.zone_count_recomputed),
                "n_H_min_cm3": _finite_or_none(self.zone_nH_min_cm3),
                "condition_ii": self.condition_ii,
            },
            "zones": [
                {k: _jsonable(v) for k, v in row.items()} for row in self.zones.to_dict(orient="records")
            ],
            "density_ratio": {**_ratio_entry(self.density_ratio), "at_h_min": _ratio_entry(self.density_ratio_at_h_min)},
            "clumps": {
                **{k: int(v) for k, v in self.clump_counts.items()},
                "linking_length_pc": float(self.linking_length_pc),
                "min_members": int(self.min_members),
            },
            "recommendations": {
                "h_min_max_pc": _finite_or_none(self.recommendations.get("h_min_max_pc")),
                "softening_min_subk_pc": _finite_or_none(self.recommendations.get("softening_min_subk_pc")),
                "n_H_max_recomputed_cm3": _finite_or_none(self.recommendations.get("n_H_max_recomputed_cm3")),
                "messages": [str(m) for m in self.recommendations.get("messages", [])],
            },
            "verdict": self.verdict,
            "flagged": bool(self.flagged),
            "centre_pc": None if self.centre_pc is None else [float(c) for c in self.centre_pc],
            "notes": [str(n) for n in self.notes],
            "timings_s": {k: round(float(v), 4) for k, v in self.timings.items()},
        }


class AuditResult:
    """The audit of one or several snapshots, ready to be written as a report.

    Attributes
    ----------
    snapshots : list of SnapshotAudit
        One entry per audited snapshot, in the order given.
    summary : dict
        The content of summary.json: ``{"snapcheck_version", "verdict", "snapshots": [...]}``.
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
    def verdict(self) -> str:
        """One sentence for the whole report."""
        if len(self.snapshots) == 1:
            return self.snapshots[0].verdict
        bad = [s for s in self.snapshots if s.flagged]
        if not bad:
            return (f"None of the {len(self.snapshots)} snapshots has gas in the runaway collapse zone: "
                    "h_min is small enough in every one.")
        worst = max(bad, key=lambda s: s.zone_mass_recomputed_Msun)
        return (f"{len(bad)} of {len(self.snapshots)} snapshots have gas in the runaway collapse zone; "
                f"worst: {worst.name}: {worst.verdict}")

    @property
    def same_run(self) -> bool:
        """True when the snapshots are several outputs of one run (see the class docstring)."""
        if len(self.snapshots) < 2:
            return False
        first = self.snapshots[0]
        keys = ("particle_mass_Msun", "softening_pc", "h_min_pc")
        times = [s.time_Myr for s in self.snapshots]
        if any(t is None for t in times) or len(set(times)) != len(times):
            return False
        for s in self.snapshots[1:]:
            if s.code != first.code or s.gas_count <= 0:
                return False
            for k in keys:
                a, b = s.resolution.get(k), first.resolution.get(k)
                if a is None or b is None or not math.isclose(float(a), float(b), rel_tol=1e-6, abs_tol=1e-12):
                    return False
        return True

    @property
    def summary(self) -> dict:
        """The summary.json document."""
        return {
            "snapcheck_version": __version__,
            "verdict": self.verdict,
            "flagged": self.flagged,
            "same_run": self.same_run,
            "settings": {k: _jsonable(v) for k, v in self.settings.items()},
            "snapshots": [s.summary() for s in self.snapshots],
        }

    @property
    def tables(self) -> dict:
        """The report's tables as DataFrames: ``snapshots``, ``zones``, ``clumps``."""
        rows = []
        for s in self.snapshots:
            rows.append({
                "snapshot": s.name, "code": s.code, "time_Myr": s.time_Myr,
                "particle_mass_Msun": s.resolution.get("particle_mass_Msun"),
                "softening_pc": s.resolution.get("softening_pc"), "h_min_pc": s.resolution.get("h_min_pc"),
                "n_H_hmin_cm3": s.nH_hmin_cm3, "fraction_at_h_min": s.fraction_at_h_min_mass,
                "zone_mass_stored_Msun": s.zone_mass_stored_Msun,
                "zone_mass_recomputed_Msun": s.zone_mass_recomputed_Msun,
                "density_ratio_median": s.density_ratio.get("median"),
                "density_ratio_p99": s.density_ratio.get("p99"),
                "clumps": s.clump_counts.get("count", 0),
                "clumps_outside_centre": s.clump_counts.get("count_outside_centre", 0),
                "clumps_massive": s.clump_counts.get("count_massive", 0),
                "h_min_max_pc": s.recommendations.get("h_min_max_pc"),
                "softening_min_subk_pc": s.recommendations.get("softening_min_subk_pc"),
                "flagged": s.flagged,
            })
        zones = [z.assign(snapshot=s.name)[["snapshot", *z.columns]] for s in self.snapshots
                 for z in [s.zones]]
        clumps = [c.assign(snapshot=s.name)[["snapshot", *c.columns]] for s in self.snapshots
                  for c in [s.clumps]]
        return {
            "snapshots": pd.DataFrame(rows),
            "zones": pd.concat(zones, ignore_index=True) if zones else pd.DataFrame(),
            "clumps": pd.concat(clumps, ignore_index=True) if clumps else pd.DataFrame(),
        }

    # --- drawing and writing (delegated to snapcheck.report) ---------------------------------
    @property
    def figures(self) -> dict:
        """The report's figures (matplotlib Figures by name), drawn once on first access."""
        if self._figures is None:
            from .report.figures import make_figures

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
        from .report import write_report

        return write_report(self, directory, json_target=json_target)

    def __repr__(self) -> str:
        return f"AuditResult({len(self.snapshots)} snapshot(s), verdict={self.verdict!r})"


# ------------------------------------------------------------------------------------------
# the audit
# ------------------------------------------------------------------------------------------
def audit(snap_or_snaps, *, resolution_overrides: dict | None = None, h_min_recompute=0,
          linking_length=25 * unyt.pc, min_members: int | None = None, centre=None,
          workers: int | None = None, progress=None, quick: bool = False,
          condition_ii: str = "fit") -> AuditResult:
    """Audit one or several snapshots for artificial clumping (Ploeckinger et al. 2023, sec. 4).

    Parameters
    ----------
    snap_or_snaps : Snapshot, str, os.PathLike, or a sequence of them
        Snapshots, or paths that :func:`snapcheck.open` reads. Every path is opened (and its
        resolution parameters checked) before any work starts.
    resolution_overrides : dict, optional
        Resolution parameters that replace the file's (``particle_mass``, ``softening``,
        ``h_min``, ``h_min_ratio``, ``eta``, ``kernel``...), recorded with source "resolution_overrides argument" (``snapcheck audit`` records "command line").
    h_min_recompute : unyt_quantity, length
        Minimum smoothing length (SWIFT h convention) of the recomputation; the paper's test is
        h_min -> 0 (default 0).
    linking_length : unyt_quantity, length
        FoF linking length on the stars (default 25 pc, paper sec. 4).
    min_members : int, optional
        Minimum clump membership; default ``default_min_members(m_B)``: 50 for 1e5 Msun and 18
        for 8e5 Msun, as in the paper.
    centre : unyt_array, shape (3,), length, optional
        Galaxy centre; default: a shrinking-sphere centre of the stars (of the gas if there are
        no stars). Clumps within 3 kpc of it count as central.
    workers : int, optional
        Threads for the density recomputation (-1 or None: all).
    progress : bool or callable, optional
        True: a tqdm bar on stderr; a callable is called with each stage's name.
    quick : bool
        Recompute only the particles whose stored h equals h_min. Exact for the others in a
        gather SPH density (rho_i depends on h_i and the positions only), up to SWIFT's drifted
        densities of inactive particles.
    condition_ii : {"fit", "root", "exact", "paper_eq10"}
        How condition (ii) of the runaway zone, lambda_J,s < h_min, is evaluated: the fit (A36)
        or root (A35) of the Wendland C2 softened Jeans length, the exact free fall, or the
        paper's eq. (10) approximation (whose 27 K is ~35 K with the paper's own constants).

    Returns
    -------
    AuditResult

    Raises
    ------
    SnapcheckError
        For an unreadable snapshot or a missing resolution parameter (the message says which).

    Notes
    -----
    Runaway collapse zone: n_H > n_H,hmin (eq. 8/9) and lambda_J,s < h_min (condition ii, eq. 10
    or the softened Jeans length itself). Zone masses are given for the stored and the recomputed
    n_H; both use the stored temperatures. The h_min recommendation is eq. (11)/(15) at the maximum
    recomputed n_H; the minimum softening is eq. (13) at the same density.
    """
    if condition_ii not in CONDITION_II:
        raise InvalidParameterError("condition_ii", condition_ii, f"must be one of {', '.join(CONDITION_II)}")
    link_pc = to_internal(linking_length, "length", "linking_length")
    if not link_pc > 0:
        raise InvalidParameterError("linking_length", linking_length, "must be positive")
    h_rec_pc = to_internal(h_min_recompute, "length", "h_min_recompute")
    if h_rec_pc < 0:
        raise InvalidParameterError("h_min_recompute", h_min_recompute, "must be >= 0")
    if min_members is not None and (int(min_members) != min_members or min_members < 2):
        raise InvalidParameterError("min_members", min_members, "must be an integer >= 2")
    centre_pc = None if centre is None else np.asarray(to_internal(centre, "length", "centre"), float).reshape(3)

    snaps = open_all(snap_or_snaps, resolution_overrides)

    stages = ("read", "density", "criteria", "clumps", "star map")
    report_stage = _progress_reporter(progress, len(snaps) * len(stages))
    audits = []
    for snap in snaps:
        audits.append(_audit_one(snap, h_rec_pc=h_rec_pc, link_pc=link_pc, min_members=min_members,
                                 centre_pc=centre_pc, workers=workers, quick=quick,
                                 condition_ii=condition_ii, report_stage=report_stage))
    report_stage(None)
    settings = {"h_min_recompute_pc": h_rec_pc, "linking_length_pc": link_pc, "quick": bool(quick),
                "condition_ii": condition_ii, "workers": workers,
                "resolution_overrides": {k: str(v) for k, v in (resolution_overrides or {}).items()}}
    return AuditResult(audits, settings=settings)


def open_all(snap_or_snaps, resolution_overrides: dict | None = None, *,
             source: str = "resolution_overrides argument") -> list:
    """Open every snapshot and apply the resolution overrides, before any work starts.

    Parameters
    ----------
    snap_or_snaps : Snapshot, path, or a sequence of them
    resolution_overrides : dict, optional
        ``particle_mass``, ``softening``, ``h_min``, ``h_min_ratio``, ``eta``, ``kernel``,
        ``softening_mode``.
    source : str
        The source recorded for overridden values (the CLI passes ``"command line"``).

    Returns
    -------
    list of Snapshot
        Each with a complete :class:`~snapcheck.criteria.resolution.Resolution` (particle mass,
        softening and h_min known); otherwise a MissingResolutionError is raised now.
    """
    from . import io as _io

    if isinstance(snap_or_snaps, (list, tuple)) or isinstance(snap_or_snaps, types.GeneratorType):
        items = list(snap_or_snaps)
    else:  # one path or one snapshot
        items = [snap_or_snaps]
    if not items:
        raise InvalidParameterError("snap_or_snaps", snap_or_snaps, "no snapshot given")
    overrides = {k: v for k, v in (resolution_overrides or {}).items() if v is not None}
    snaps = []
    for item in items:
        snap = _io.open(item) if isinstance(item, (str, os.PathLike)) else item
        if overrides:
            snap = snap.with_resolution(source=source, **overrides)
        _check_resolution(snap)
        snaps.append(snap)
    return snaps


def _check_resolution(snap) -> None:
    from .errors import MissingResolutionError

    res = snap.resolution
    for name, option in (("particle_mass", "--particle-mass 1e5Msun"), ("softening", "--softening 200pc"),
                         ("h_min", "--h-min 77.5pc (or --h-min-ratio 0.25)")):
        if getattr(res, name, None) is None:
            raise MissingResolutionError(name, f"{snap.filename} does not record it; pass {option}")


def _audit_one(snap, *, h_rec_pc, link_pc, min_members, centre_pc, workers, quick, condition_ii,
               report_stage) -> SnapshotAudit:
    """Audit one opened snapshot (the stages of :func:`audit`, timed one by one)."""
    from .criteria import zones as crit
    from .sph import recompute_density

    timings = {}
    notes: list[str] = []
    res = snap.resolution
    rdict = dict(res.to_dict())
    sources = dict(getattr(res, "sources", {}) or {})
    name = Path(str(snap.filename)).name
    m_B = float(rdict["particle_mass_Msun"])
    h_min_pc = float(rdict["h_min_pc"])

    # --- read ---------------------------------------------------------------------------
    t0 = _time.perf_counter()
    gas = snap.gas
    n_gas = len(gas) if gas is not None else 0
    if n_gas == 0:
        raise SnapshotError(snap.filename, "no gas particles; the audit needs gas")
    masses = np.asarray(to_internal(gas.masses, "mass", "gas masses"), dtype=np.float64)
    nH_stored = np.asarray(gas.nH.to_value("cm**-3"), dtype=np.float64)
    T = np.asarray(to_internal(gas.temperatures, "temperature", "gas temperatures"), dtype=np.float64)
    if T.ndim == 0 or T.shape != masses.shape:
        T = np.broadcast_to(T, masses.shape).astype(np.float64)
    h_stored = np.asarray(to_internal(gas.smoothing_lengths, "length", "smoothing lengths"), dtype=np.float64)
    # a particle is at h_min when its stored h equals h_min to AT_H_MIN_RTOL (float32 storage, and
    # SWIFT drifts the h of inactive particles slightly between their time steps)
    at_h_min = h_stored <= h_min_pc * (1.0 + AT_H_MIN_RTOL) if h_min_pc > 0 else np.zeros(n_gas, bool)
    timings["read"] = _time.perf_counter() - t0
    report_stage("read")

    # --- density ------------------------------------------------------------------------
    t0 = _time.perf_counter()
    kwargs = {"h_min": unyt.unyt_quantity(h_rec_pc, "pc"), "workers": workers, "progress": False}
    if quick:
        kwargs["particles"] = "at_h_min"
    if quick and not at_h_min.any():
        dres = None  # nothing is held at h_min: nothing can change
        nH_rec = nH_stored.copy()
    else:
        dres = recompute_density(snap, **kwargs)
        nH_rec = np.asarray(dres.nH.to_value("cm**-3"), dtype=np.float64)
    if quick:
        nH_rec = np.where(np.isfinite(nH_rec) & at_h_min, nH_rec, nH_stored)
        notes.append("quick mode: densities recomputed only for the particles at h_min (exact for a gather "
                     "SPH density: the others keep their stored values)")
    converged = getattr(dres, "converged", None)
    if converged is not None and not np.all(converged):
        notes.append(f"density recomputation: {int(np.size(converged) - np.count_nonzero(converged))} "
                     "particles did not converge")
    timings["density"] = _time.perf_counter() - t0
    report_stage("density")

    # --- criteria -----------------------------------------------------------------------
    t0 = _time.perf_counter()
    nH_q = lambda a: unyt.unyt_array(a, "cm**-3")  # noqa: E731
    T_q = unyt.unyt_array(T, "K")
    # the file's hydrogen fraction, as in its n_H column (SWIFT fixtures: 0.752; else the paper's 0.74)
    x_h = float(getattr(snap, "hydrogen_mass_fraction", None) or X_H)
    notes.append(f"hydrogen mass fraction X_H = {x_h:g} " + ("(from the file)" if getattr(snap, "hydrogen_mass_fraction", None)
                 else "(the paper's value; the file has none)") + " for n_H and every criterion")
    zone = crit.runaway_zone(res, condition_ii=condition_ii, X_H=x_h)
    in_zone_stored = np.asarray(zone.contains(nH_q(nH_stored), T_q), bool)
    in_zone_rec = np.asarray(zone.contains(nH_q(nH_rec), T_q), bool)
    zone_mass_stored = float(masses[in_zone_stored].sum())
    zone_mass_rec = float(masses[in_zone_rec].sum())
    nH_hmin = _as_float(crit.nH_at_h_min(res, X_H=x_h), "cm**-3")
    zone_nH_min = _as_float(getattr(zone, "nH_min", nH_hmin), "cm**-3")

    method = condition_ii if condition_ii in ("fit", "root", "exact") else "fit"
    zones_df = _zone_table(res, nH_stored, nH_rec, T, masses, in_zone_stored, in_zone_rec, method, x_h)

    ratio = nH_rec / np.where(nH_stored > 0, nH_stored, np.nan)
    density_ratio = _distribution(ratio)
    density_ratio_hmin = _distribution(ratio[at_h_min])

    nH_max_rec = float(np.nanmax(nH_rec)) if n_gas else math.nan
    recommendations = _recommendations(crit, res, nH_max_rec, h_min_pc, rdict, zone_mass_rec, m_B, x_h)

    zone_grid_T = _zone_boundary(zone, _NH_GRID_CM3)
    jeans = _jeans_lines(res, method, x_h)
    cumulative = {"stored": _cumulative(nH_stored, masses), "recomputed": _cumulative(nH_rec, masses)}
    timings["criteria"] = _time.perf_counter() - t0
    report_stage("criteria")

    # --- clumps -------------------------------------------------------------------------
    t0 = _time.perf_counter()
    stars = _stars_or_none(snap)
    n_stars = len(stars) if stars is not None else 0
    n_min = int(min_members) if min_members is not None else default_min_members(m_B)
    from .clumps import find_clumps, select_formed_stars, shrinking_sphere_centre

    boxsize = snap.boxsize if getattr(snap, "periodic", False) else None
    formed = None
    if n_stars:
        include_initial, note = _birth_time_policy(stars)
        formed, rule = select_formed_stars(stars, include_initial=include_initial)
        notes.append(note or f"stars used for the clumps and the map: {rule} ({int(formed.sum())} of {n_stars})")
    if centre_pc is None:
        use_stars = n_stars and formed is not None and formed.sum() >= 10
        ps = stars if use_stars else gas
        sel = formed if use_stars else slice(None)
        c = shrinking_sphere_centre(ps.coordinates[sel], ps.masses[sel], boxsize)
        centre_used = np.asarray(to_internal(c, "length", "centre"), float).reshape(3)
        notes.append("galaxy centre: shrinking-sphere centre of the " + ("stars" if use_stars else "gas")
                     + f" at ({centre_used[0]:.4g}, {centre_used[1]:.4g}, {centre_used[2]:.4g}) pc")
    else:
        centre_used = centre_pc
    clumps = _empty_clumps()
    if n_stars:
        clumps = find_clumps(stars, linking_length=unyt.unyt_quantity(link_pc, "pc"), min_members=n_min,
                             centre=unyt.unyt_array(centre_used, "pc"), boxsize=boxsize,
                             include_initial=include_initial, gas_context=res, workers=workers)
        clumps = pd.DataFrame(clumps).reset_index(drop=True)
    else:
        notes.append("no star particles: no clumps can be found")
    counts = {
        "count": int(len(clumps)),
        "count_outside_centre": int(clumps["outside_centre"].sum()) if "outside_centre" in clumps else 0,
        "count_massive": int(clumps["massive"].sum()) if "massive" in clumps else 0,
    }
    timings["clumps"] = _time.perf_counter() - t0
    report_stage("clumps")

    # --- star map -----------------------------------------------------------------------
    t0 = _time.perf_counter()
    star_map = _star_map(snap, stars if n_stars else None, formed, centre_used, clumps, notes)
    timings["star map"] = _time.perf_counter() - t0
    report_stage("star map")

    flagged = zone_mass_rec >= ZONE_FLAG_PARTICLES * m_B
    verdict = _verdict(flagged, zone_mass_stored, zone_mass_rec, h_min_pc, nH_hmin, recommendations, counts)
    time_Myr = None if getattr(snap, "time", None) is None else _as_float(snap.time, "Myr")
    redshift = getattr(snap, "redshift", None)

    return SnapshotAudit(
        filename=str(snap.filename), name=name, code=str(snap.code), time_Myr=time_Myr,
        redshift=None if redshift is None else float(redshift),
        resolution=rdict, resolution_sources=sources, gas_count=n_gas,
        gas_mass_Msun=float(masses.sum()), nH_hmin_cm3=nH_hmin,
        fraction_at_h_min_mass=float(masses[at_h_min].sum() / masses.sum()),
        fraction_at_h_min_number=float(np.count_nonzero(at_h_min) / n_gas),
        condition_ii=condition_ii,
        zone_mass_stored_Msun=zone_mass_stored, zone_mass_recomputed_Msun=zone_mass_rec,
        zone_count_stored=int(np.count_nonzero(in_zone_stored)),
        zone_count_recomputed=int(np.count_nonzero(in_zone_rec)),
        zones=zones_df, density_ratio=density_ratio, density_ratio_at_h_min=density_ratio_hmin,
        clumps=clumps, clump_counts=counts, linking_length_pc=link_pc, min_members=n_min,
        recommendations=recommendations, verdict=verdict, flagged=bool(flagged), notes=notes,
        timings=timings, nH_stored=nH_stored, nH_recomputed=nH_rec, temperatures=T, masses=masses,
        at_h_min=at_h_min, zone_nH_min_cm3=zone_nH_min, zone_boundary=(_NH_GRID_CM3, zone_grid_T),
        jeans_lines=jeans, cumulative=cumulative, star_map=star_map,
        centre_pc=tuple(float(c) for c in centre_used), resolution_obj=res,
    )


# ------------------------------------------------------------------------------------------
# pieces
# ------------------------------------------------------------------------------------------
def _progress_reporter(progress, total: int) -> Callable:
    if callable(progress):
        return lambda stage: progress(stage) if stage is not None else None
    if not progress:
        return lambda stage: None
    from tqdm import tqdm

    bar = tqdm(total=total, desc="audit", unit="stage", leave=False)

    def report(stage):
        if stage is None:
            bar.close()
        else:
            bar.set_postfix_str(stage)
            bar.update(1)

    return report


def _zone_table(res, nH_stored, nH_rec, T, masses, in_zone_stored, in_zone_rec, method, x_h) -> pd.DataFrame:
    """Gas mass and particle count in each zone of sec. 3.2 plus the runaway zone, stored vs recomputed."""
    from .criteria import zones as crit_zones

    T_q = unyt.unyt_array(T, "K")
    codes_s = np.asarray(crit_zones.classify(unyt.unyt_array(nH_stored, "cm**-3"), T_q, res, method=method,
                                             runaway=False, X_H=x_h)) & 3
    codes_r = np.asarray(crit_zones.classify(unyt.unyt_array(nH_rec, "cm**-3"), T_q, res, method=method,
                                             runaway=False, X_H=x_h)) & 3
    rows = []
    for code, label in crit_zones.ZONE_NAMES.items():
        s_, r_ = codes_s == code, codes_r == code
        rows.append({"zone": label, "mass_stored_Msun": float(masses[s_].sum()),
                     "mass_recomputed_Msun": float(masses[r_].sum()),
                     "count_stored": int(np.count_nonzero(s_)), "count_recomputed": int(np.count_nonzero(r_))})
    rows.append({"zone": "runaway_collapse", "mass_stored_Msun": float(masses[in_zone_stored].sum()),
                 "mass_recomputed_Msun": float(masses[in_zone_rec].sum()),
                 "count_stored": int(np.count_nonzero(in_zone_stored)),
                 "count_recomputed": int(np.count_nonzero(in_zone_rec))})
    return pd.DataFrame(rows, columns=["zone", "mass_stored_Msun", "mass_recomputed_Msun", "count_stored",
                                       "count_recomputed"])


def _distribution(x: np.ndarray) -> dict:
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {"count": 0, "median": None, "p90": None, "p99": None, "max": None, "min": None}
    p50, p90, p99 = np.percentile(x, [50, 90, 99])
    return {"count": int(x.size), "median": float(p50), "p90": float(p90), "p99": float(p99),
            "max": float(x.max()), "min": float(x.min())}


def _recommendations(crit, res, nH_max, h_min_pc, rdict, zone_mass_rec, m_B, x_h) -> dict:
    messages = []
    h_max = sub = math.nan
    if math.isfinite(nH_max) and nH_max > 0:
        h_max = _as_float(crit.max_h_min(res, unyt.unyt_quantity(nH_max, "cm**-3"), X_H=x_h), "pc")
        sub = _as_float(crit.min_softening_subk(res, unyt.unyt_quantity(nH_max, "cm**-3"), X_H=x_h), "pc")
        if h_min_pc > h_max:
            messages.append(f"h_min = {_fmt(h_min_pc)} pc is larger than the smoothing length at the highest "
                            f"recomputed density (n_H = {_fmt(nH_max)} cm^-3): use h_min < {_fmt(h_max)} pc "
                            "(eq. 11/15)")
        else:
            messages.append(f"h_min = {_fmt(h_min_pc)} pc is below the smoothing length at the highest "
                            f"recomputed density (n_H = {_fmt(nH_max)} cm^-3, h = {_fmt(h_max)} pc): no "
                            "particle needs to be held at h_min (eq. 11/15)")
        eps = float(rdict.get("softening_pc") or math.nan)
        if math.isfinite(eps) and eps < sub:
            messages.append(f"softening {_fmt(eps)} pc < {_fmt(sub)} pc: sub-kernel fragmentation (l_soft < "
                            f"l_smooth) is possible up to n_H = {_fmt(nH_max)} cm^-3 (eq. 13)")
        elif math.isfinite(eps):
            messages.append(f"softening {_fmt(eps)} pc >= {_fmt(sub)} pc: l_soft > l_smooth above the highest "
                            "recomputed density, no sub-kernel fragmentation is induced (eq. 13)")
    if zone_mass_rec > 0:
        messages.append(f"{_fmt(zone_mass_rec)} Msun of gas ({_fmt(zone_mass_rec / m_B)} particle masses) is in the "
                        "runaway collapse zone with the recomputed densities")
    return {"h_min_max_pc": h_max, "softening_min_subk_pc": sub, "n_H_max_recomputed_cm3": nH_max,
            "messages": messages}


def _verdict(flagged, m_stored, m_rec, h_min_pc, nH_hmin, rec, counts) -> str:
    """The one-sentence verdict of a snapshot (the issue's wording)."""
    h_max = rec.get("h_min_max_pc", math.nan)
    if flagged:
        tail = f"; recommended h_min < {_fmt(h_max)} pc" if math.isfinite(h_max) else ""
        return (f"h_min is too large for this run: {_fmt(m_rec)} Msun of gas is in the runaway collapse zone "
                f"(recomputed densities; {_fmt(m_stored)} Msun with the stored ones){tail}.")
    clumps = counts.get("count_outside_centre", 0)
    where = f"n_H,hmin = {_fmt(nH_hmin)} cm^-3" if math.isfinite(nH_hmin) else "no minimum smoothing length"
    msg = (f"No significant gas mass is in the runaway collapse zone (h_min = {_fmt(h_min_pc)} pc, {where}): "
           "h_min is small enough for this run")
    if clumps:
        msg += f"; {clumps} stellar clump(s) outside the centre need another explanation"
    return msg + "."


def _zone_boundary(zone, nH_grid: np.ndarray) -> np.ndarray:
    """Temperature of condition (ii) along ``nH_grid`` (K), NaN where the zone cannot be."""
    fn = getattr(zone, "T_boundary", None)
    if fn is None:
        return np.full(nH_grid.shape, np.nan)
    with np.errstate(all="ignore"):
        out = fn(unyt.unyt_array(nH_grid, "cm**-3"))
    return np.asarray(out.to_value("K") if hasattr(out, "to_value") else out, dtype=float)


def _jeans_lines(res, method: str, x_h: float) -> dict:
    """T(n_H) where the softened Jeans mass equals N m_B, N in JEANS_LINE_PARTICLES (Fig. 8)."""
    from .criteria import zones as crit_zones

    with np.errstate(all="ignore"):
        lines = crit_zones.jeans_resolved_lines(unyt.unyt_array(_NH_GRID_CM3, "cm**-3"), res,
                                                JEANS_LINE_PARTICLES, method=method, X_H=x_h)
    return {int(n): (_NH_GRID_CM3.copy(), np.asarray(T.to_value("K"), float)) for n, T in lines.items()}


def _cumulative(nH: np.ndarray, masses: np.ndarray, points: int = 400) -> tuple:
    """(n_H, mass fraction of gas with density above n_H), subsampled to ``points`` points."""
    ok = np.isfinite(nH) & (nH > 0)
    order = np.argsort(nH[ok])
    x = nH[ok][order]
    m = masses[ok][order]
    above = 1.0 - np.concatenate([[0.0], np.cumsum(m)[:-1]]) / max(m.sum(), 1e-300)
    if x.size > points:
        idx = np.unique(np.linspace(0, x.size - 1, points).astype(int))
        x, above = x[idx], above[idx]
    return x, above


def _birth_time_policy(stars) -> tuple:
    """Whether to include stars present in the ICs, and a note for the report."""
    for name in ("birth_times", "birth_scale_factors"):
        try:
            getattr(stars, name)
            return False, None
        except (FieldNotFoundError, AttributeError, KeyError):
            continue
    return True, ("the stars have no birth times: all star particles are used for the clumps and the map "
                  "(the paper excludes stars present in the initial conditions)")


def _stars_or_none(snap):
    """The star particles, or None when the snapshot has none."""
    try:
        stars = snap.stars
    except (FieldNotFoundError, AttributeError, KeyError):
        return None
    return stars if stars is not None and len(stars) else None


def _empty_clumps() -> pd.DataFrame:
    return pd.DataFrame({"id": pd.Series(dtype=int), "members": pd.Series(dtype=int),
                         "mass_Msun": pd.Series(dtype=float), "x_pc": pd.Series(dtype=float),
                         "y_pc": pd.Series(dtype=float), "z_pc": pd.Series(dtype=float),
                         "distance_pc": pd.Series(dtype=float), "outside_centre": pd.Series(dtype=bool),
                         "massive": pd.Series(dtype=bool)})


def _star_map(snap, stars, formed, centre_pc, clumps, notes) -> dict:
    """Stellar positions within 25 kpc, face-on by their angular momentum (Fig. 9), in pc."""
    empty = {"x_pc": np.zeros(0), "y_pc": np.zeros(0), "masses_Msun": np.zeros(0), "radius_pc": STAR_MAP_RADIUS_PC,
             "clump_x_pc": np.zeros(0), "clump_y_pc": np.zeros(0), "clump_massive": np.zeros(0, bool),
             "clump_mass_Msun": np.zeros(0), "projection": "none"}
    if stars is None:
        return empty
    x = np.asarray(to_internal(stars.coordinates, "length", "star coordinates"), np.float64)[formed] - centre_pc
    box = snap.boxsize if getattr(snap, "periodic", False) else None
    if box is not None:
        L = np.asarray(to_internal(box, "length", "boxsize"), float) * np.ones(3)
        x -= L * np.round(x / L)
    m = np.asarray(to_internal(stars.masses, "mass", "star masses"), np.float64)[formed]
    radius = STAR_MAP_RADIUS_PC
    if box is not None:  # a periodic box smaller than the paper's 50 kpc map: map the whole box
        radius = min(radius, 0.5 * float(L.min()))
    inside = (x**2).sum(axis=1) < radius**2
    rot, projection = np.eye(3), "x-y plane of the snapshot (no stellar velocities)"
    try:
        v = np.asarray(to_internal(stars.velocities, "velocity", "star velocities"), np.float64)[formed]
        vv = v[inside] - np.average(v[inside], axis=0, weights=m[inside]) if inside.any() else v[inside]
        L_vec = (m[inside, None] * np.cross(x[inside], vv)).sum(axis=0)
        if np.linalg.norm(L_vec) > 0:
            rot = _rotation_to_z(L_vec / np.linalg.norm(L_vec))
            projection = "face-on (stellar angular momentum along the line of sight)"
    except (FieldNotFoundError, AttributeError, KeyError):
        notes.append("stellar map: no star velocities, projected on the snapshot's x-y plane")
    xr = x[inside] @ rot.T
    out = dict(empty, x_pc=xr[:, 0], y_pc=xr[:, 1], masses_Msun=m[inside], projection=projection, radius_pc=radius)
    if len(clumps) and {"x_pc", "y_pc", "z_pc"} <= set(clumps.columns):
        c = clumps[["x_pc", "y_pc", "z_pc"]].to_numpy(float) - centre_pc
        if box is not None:
            c -= L * np.round(c / L)
        cr = c @ rot.T
        out.update(clump_x_pc=cr[:, 0], clump_y_pc=cr[:, 1],
                   clump_massive=clumps["massive"].to_numpy(bool) if "massive" in clumps else np.zeros(len(c), bool),
                   clump_mass_Msun=clumps["mass_Msun"].to_numpy(float) if "mass_Msun" in clumps else np.zeros(len(c)))
    return out


def _rotation_to_z(n: np.ndarray) -> np.ndarray:
    """Rotation matrix that takes the unit vector ``n`` to the z axis."""
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(n, z)
    s, c = np.linalg.norm(v), float(np.dot(n, z))
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx * ((1 - c) / s**2)


# ------------------------------------------------------------------------------------------
# small helpers
# ------------------------------------------------------------------------------------------
def _as_float(q, unit: str) -> float:
    if q is None:
        return math.nan
    if hasattr(q, "to_value"):
        return float(q.to_value(unit))
    return float(q)


def _log_or_none(x: float) -> float | None:
    return round(math.log10(x), 4) if x and x > 0 and math.isfinite(x) else None


def _finite_or_none(x):
    if x is None:
        return None
    try:
        x = float(x)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _ratio_entry(d: dict) -> dict:
    return {k: (int(v) if k == "count" else _finite_or_none(v)) for k, v in d.items()}


def _jsonable(v: Any):
    if isinstance(v, (np.bool_, bool)):
        return bool(v)
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return _finite_or_none(v)
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if v is None or isinstance(v, (int, str)):
        return v
    if hasattr(v, "to_value"):
        return _finite_or_none(v.v) if np.ndim(v) == 0 else [_finite_or_none(x) for x in np.ravel(v.v)]
    return getattr(v, "name", None) or str(v)


def _overall_source(sources: dict) -> str:
    values = list(dict.fromkeys(str(v) for v in sources.values()))
    return values[0] if len(values) == 1 else ", ".join(values) if values else "unknown"


def _fmt(x: float) -> str:
    """Three significant figures, as a person would write them (2.1e9, 77.5, 0.031)."""
    if x is None or not math.isfinite(x):
        return "n/a"
    if x == 0:
        return "0"
    a = abs(x)
    if 1e-2 <= a < 1e4:
        return f"{x:.3g}"
    return f"{x:.2e}".replace("e+0", "e").replace("e-0", "e-").replace("e+", "e")
