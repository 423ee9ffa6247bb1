"""Stage "recommendations": one recommendation, in the code's own parameter, and what the zones mean.

The recommendation is eq. (11)/(15) at the run's n_sim,max (``n_sim_max=``, default
:data:`DEFAULT_N_SIM_MAX_CM3`), stated as the parameter the user sets: "set `SPH:h_min_ratio` <=
0.0267 (h_min <= 8.3 pc)" for SWIFT, ``MinGasHsmlFractional`` for GADGET-2 and GIZMO, the physical
h_min for other codes, and for a comoving softening the bound that holds at every output of the
run (:func:`snapcheck.criteria.run_parameters.advise`, the same computation as ``snapcheck criteria
--params``). It is given only when the runaway zone holds at least the flag threshold
(:data:`~snapcheck.stages.verdict.ZONE_FLAG_PARTICLES` particle masses, recomputed densities): the
verdict is then flagged or undetermined, never ok, so an "ok" snapshot gets no recommendation.

Two evaluations are kept as numbers for scripts:

``at_n_sim_max``
    eqs. (11)/(15) and (13) at n_sim,max: the recommendation's h_min bound;
``at_highest_recomputed``
    the same at the highest recomputed density of the snapshot. In a run with runaway collapse that
    density is the artefact itself (1.5e8 cm^-3 gives h_min < 0.34 pc where 1e4 cm^-3
    gives ~8 pc), so it is a diagnostic sentence, never a recommendation.

The sentences (``messages``) say each number once: the recommendation (or that none is needed), the
diagnostic, and the softening only when it must change (eq. 13). ``zones`` has one sentence per
row of the zone table, saying what it means for this run; the sec. 3.2 zones do not decide the
verdict and are marked ``collapsed`` (the report folds them), unless zone D holds enough gas with
a softening eq. (13) finds too small.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import unyt

from ..criteria import run_parameters as rp
from ..criteria import zones as crit_zones
from ..criteria.zones import DEFAULT_N_SIM_MAX_CM3
from ..params.snapshot import from_resolution
from .text import fmt
from .verdict import ZONE_FLAG_PARTICLES

__all__ = ["Recommendation", "Recommendations", "recommend", "zone_sentences", "DEFAULT_N_SIM_MAX_CM3"]

DEFAULT_N_SIM_MAX_SOURCE = "the default, the reference density of eq. 11"

_ZONE_MEANING = {
    "resolved": ("resolved (lambda_J,N > l_smooth)", "gravitational instabilities at the kernel scale are modelled "
                 "correctly"),
    "unresolved_stable": ("unresolved but stable (lambda_J,N < l_smooth < lambda_J,s)", "unstable in nature, held "
                          "stable at the kernel scale by the softening; not an artefact of h_min"),
    "subkernel_induced": ("sub-kernel collapse induced (zone D: lambda_J,s < l_smooth, l_soft < l_smooth)",
                          "fragmentation inside a kernel may grow artificially (sec. 3.2.2, Fig. 7); a larger "
                          "constant softening (eq. 13) suppresses it"),
    "subkernel_suppressed": ("sub-kernel collapse suppressed (lambda_J,s < l_smooth < l_soft)", "unresolved, but the "
                             "softening keeps it from fragmenting inside a kernel"),
    "runaway_collapse": ("runaway collapse zone (n_H > n_H,hmin and lambda_J,s < h_min)", "held at h_min, its SPH "
                         "density is underestimated and it can collapse artificially (sec. 3.1)"),
}


@dataclass(frozen=True)
class Recommendation:
    """Eqs. (11)/(15) and (13) at one density.

    :class:`Recommendations` holds two: at the run's n_sim,max (default
    :data:`DEFAULT_N_SIM_MAX_CM3`) and at the highest recomputed density of the snapshot.

    Attributes
    ----------
    n_H_cm3 : float
        The density [cm^-3] (NaN when unknown: no finite recomputed density); ``source`` says
        where it comes from.
    h_min_max_pc, softening_min_subk_pc : float
        Largest h_min [pc] for which h(n_H) >= h_min (eq. 11/15), and smallest constant softening
        [pc] with l_soft >= l_smooth up to n_H (eq. 13).
    """

    n_H_cm3: float
    h_min_max_pc: float
    softening_min_subk_pc: float
    source: str

    def to_dict(self) -> dict:
        """The recommendation as the plain-number dict of summary.json."""
        def clean(x):
            return x if math.isfinite(x) else None

        return {"n_H_cm3": clean(self.n_H_cm3), "h_min_max_pc": clean(self.h_min_max_pc),
                "softening_min_subk_pc": clean(self.softening_min_subk_pc), "source": self.source}


@dataclass(frozen=True)
class Recommendations:
    """The stage's result: the one recommendation (when the zone holds gas), the diagnostic, the zone sentences.

    Attributes
    ----------
    at_n_sim_max, at_highest_recomputed : Recommendation
        The numbers of eqs. (11)/(15) and (13) at both densities.
    messages : tuple of str
        The report's bullets, each number once.
    parameter : ParameterAdvice or None
        Eq. (11) as a bound on the code's own parameter (None when it cannot be evaluated).
    diagnostic : str
        "the recomputed gas reaches ...; at that density h_min would have to be < ..." ("" when none).
    zones : tuple of dict
        One per zone-table row: ``zone``, ``mass_recomputed_Msun``, ``sentence``, ``collapsed``.
    flagged : bool
        Whether the runaway zone holds the flag threshold with the recomputed densities (the
        recommendation is given only then).
    status : str or None
        The verdict, once known (:meth:`for_status`): "undetermined" withdraws the recommendation.
    """

    at_n_sim_max: Recommendation
    at_highest_recomputed: Recommendation
    messages: tuple = ()
    parameter: rp.ParameterAdvice | None = None
    diagnostic: str = ""
    zones: tuple = ()
    flagged: bool = False
    status: str | None = None

    @property
    def recommends(self) -> bool:
        """Whether a recommendation is given: the zone is flagged and the verdict (if known) is not undetermined."""
        return self.flagged and self.parameter is not None and self.status in (None, "flagged")

    @property
    def headline(self) -> str | None:
        """The one recommendation ("set `SPH:h_min_ratio` <= 0.0267 (h_min <= 8.3 pc)"), None when none is given."""
        if not self.recommends:
            return None
        p = self.parameter
        if p.ok:  # h_min meets eq. 11 at n_sim,max, yet gas is in the zone: the gas is denser than n_sim,max
            return (f"h_min meets eq. 11 at n_sim,max = {fmt(p.n_sim_max_cm3, 'cm^-3')} ({p.headline.split(' ', 1)[1]}),"
                    " but the run's gas goes beyond it: give the highest density it must resolve as n_sim,max")
        return p.headline

    def verdict_clause(self) -> str:
        """The verdict's tail: "; set `SPH:h_min_ratio` <= 0.0267 (h_min <= 8.3 pc) for gas up to n_sim,max = ..."."""
        head = self.headline
        if head is None:
            return ""
        if self.parameter.ok:
            return "; " + head
        return f"; {head} for gas up to n_sim,max = {fmt(self.parameter.n_sim_max_cm3, 'cm^-3')}"

    def for_status(self, status: str) -> "Recommendations":
        """A copy under the verdict ``status`` (its messages say no recommendation is given when it is undetermined)."""
        if status == self.status:
            return self
        out = replace(self, status=status)
        return replace(out, messages=tuple(_messages(out)))

    def to_dict(self) -> dict:
        """summary.json's ``recommendations``: the diagnostic bounds, both evaluations, and the recommendation.

        ``h_min_max_pc`` and ``softening_min_subk_pc`` are at the highest recomputed density (a
        diagnostic); ``headline``, ``parameter``, ``diagnostic`` and ``zones`` state the
        recommendation and what each zone means.
        """
        hi = self.at_highest_recomputed
        return {"h_min_max_pc": hi.h_min_max_pc, "softening_min_subk_pc": hi.softening_min_subk_pc,
                "n_H_max_recomputed_cm3": hi.n_H_cm3, "messages": list(self.messages),
                "at_n_sim_max": self.at_n_sim_max.to_dict(), "at_highest_recomputed": hi.to_dict(),
                "headline": self.headline,
                "parameter": None if self.parameter is None else self.parameter.to_dict(),
                "diagnostic": self.diagnostic or None, "zones": [dict(z) for z in self.zones],
                "flagged": bool(self.flagged), "status": self.status}

    def get(self, key, default=None):
        """Mapping-style access to :meth:`to_dict` (for the report)."""
        return self.to_dict().get(key, default)


def _at(resolution, nH_cm3: float, X_H: float, source: str) -> Recommendation:
    if not (math.isfinite(nH_cm3) and nH_cm3 > 0):
        return Recommendation(math.nan, math.nan, math.nan, source)
    n = unyt.unyt_quantity(nH_cm3, "cm**-3")
    h = float(crit_zones.max_h_min(resolution, n, X_H=X_H).to_value("pc"))
    eps = float(crit_zones.min_softening_subk(resolution, n, X_H=X_H).to_value("pc"))
    return Recommendation(float(nH_cm3), h, eps, source)


def _diagnostic(hi: Recommendation, h_min_pc: float) -> str:
    if not (math.isfinite(hi.h_min_max_pc) and h_min_pc > 0):
        return ""
    return (f"the recomputed gas reaches {fmt(hi.n_H_cm3, 'cm^-3')}; at that density h_min would have to be < "
            f"{fmt(hi.h_min_max_pc, 'pc')} (a diagnostic, not a target: that density is the runaway collapse itself)")


def _messages(recs: Recommendations) -> list:
    p = recs.parameter
    if recs.status == "undetermined":
        return ["no recommendation: the audit cannot judge this snapshot (see the verdict)"]
    if not recs.flagged:
        return [f"no change needed: the runaway collapse zone holds less than {ZONE_FLAG_PARTICLES} particle masses "
                "of gas"]
    out = []
    if p is not None:
        out.append(f"recommended: {recs.headline}")
        out.extend(s for s in p.sentences if p.softening_ok is not True or not s.startswith("softening epsilon ="))
    if recs.diagnostic:
        out.append(recs.diagnostic)
    return out


def zone_sentences(zone_rows, *, particle_mass_Msun: float, softening_ok: bool | None = None) -> tuple:
    """One sentence per row of the zone table (recomputed densities), saying what it means for this run.

    Parameters
    ----------
    zone_rows : pandas.DataFrame or sequence of dict
        :meth:`GasPartials.zone_table` (``zone``, ``mass_stored_Msun``, ``mass_recomputed_Msun``...).
    particle_mass_Msun : float
    softening_ok : bool or None
        Eq. (13)'s verdict on the softening (zone D is shown, not collapsed, when it fails and zone D
        holds the flag threshold).

    Returns
    -------
    tuple of dict
        ``zone``, ``mass_recomputed_Msun``, ``fraction`` (of the gas mass), ``sentence``, ``collapsed``.
    """
    rows = zone_rows.to_dict(orient="records") if hasattr(zone_rows, "to_dict") else list(zone_rows or ())
    sec32 = [r for r in rows if r["zone"] != "runaway_collapse"]
    total = sum(float(r["mass_recomputed_Msun"]) for r in sec32)
    threshold = ZONE_FLAG_PARTICLES * particle_mass_Msun
    out = []
    for r in rows:
        zone, m = str(r["zone"]), float(r["mass_recomputed_Msun"])
        name, meaning = _ZONE_MEANING.get(zone, (zone, ""))
        share = f" ({fmt(100 * m / total, '%')} of the gas)" if total > 0 and zone != "runaway_collapse" else ""
        if zone == "runaway_collapse":
            decision = "flags the run" if m >= threshold else "below the flag threshold"
            text = (f"{name}: {fmt(m, 'Msun')} = {fmt(m / particle_mass_Msun)} particle masses (recomputed; "
                    f"{fmt(float(r.get('mass_stored_Msun', math.nan)), 'Msun')} stored); {meaning}; it decides the "
                    f"verdict ({decision}: {ZONE_FLAG_PARTICLES} particle masses)")
            collapsed = False
        elif m == 0:
            text, collapsed = f"{name}: no gas", True
        else:
            text = f"{name}: {fmt(m, 'Msun')}{share}; {meaning}"
            collapsed = not (zone == "subkernel_induced" and m >= threshold and softening_ok is False)
        out.append({"zone": zone, "mass_recomputed_Msun": m, "fraction": (m / total) if total > 0 else None,
                    "sentence": text, "collapsed": collapsed})
    return tuple(out)


def recommend(resolution, *, nH_max_recomputed_cm3: float, n_sim_max_cm3: float | None = None,
              n_sim_max_source: str | None = None, zone_mass_recomputed_Msun: float = 0.0,
              X_H: float, run: rp.RunParameters | None = None, zones=None) -> Recommendations:
    """The recommendations stage: eq. (11)/(15) in the code's own parameter, at n_sim,max.

    Parameters
    ----------
    resolution : Resolution
        The audit's (after overrides).
    nH_max_recomputed_cm3 : float
        Highest recomputed n_H of the snapshot [cm^-3] (from the combined gas partials: a max).
    n_sim_max_cm3 : float, optional
        The user's n_sim,max [cm^-3]; default :data:`DEFAULT_N_SIM_MAX_CM3`.
    n_sim_max_source : str, optional
        Where it comes from (default: "given by the user ...", or the default's description).
    zone_mass_recomputed_Msun : float
        The runaway zone's gas mass with the recomputed densities (the recommendation is given when
        it reaches the flag threshold).
    X_H : float
    run : RunParameters, optional
        The run the snapshot belongs to (:func:`snapcheck.params.run_parameters_of`): its code's
        parameter and its softening over the run's outputs. Default: the run as the resolution
        alone describes it (the code's rule at this snapshot's softening when the resolution's
        source names it, else the physical h_min).
    zones : pandas.DataFrame or sequence of dict, optional
        The zone table (:meth:`GasPartials.zone_table`), for one sentence per zone.

    Returns
    -------
    Recommendations
    """
    if n_sim_max_cm3 is None:
        n_sim, src = DEFAULT_N_SIM_MAX_CM3, n_sim_max_source or DEFAULT_N_SIM_MAX_SOURCE
    else:
        n_sim, src = float(n_sim_max_cm3), n_sim_max_source or "given by the user (n_sim_max, --n-sim-max)"
    at_user = _at(resolution, n_sim, X_H, src)
    at_max = _at(resolution, nH_max_recomputed_cm3, X_H, "highest recomputed density of the snapshot")
    m_B = float(resolution.particle_mass.v)
    h_min_pc = float(resolution.h_min.v) if resolution.h_min is not None else 0.0
    if run is None:
        run = from_resolution(resolution, X_H)
    advice = rp.advise(replace(run, X_H=X_H), n_sim)
    flagged = zone_mass_recomputed_Msun >= ZONE_FLAG_PARTICLES * m_B
    recs = Recommendations(at_user, at_max, (), advice, _diagnostic(at_max, h_min_pc),
                           zone_sentences(zones, particle_mass_Msun=m_B, softening_ok=advice.softening_ok)
                           if zones is not None else (), flagged)
    return replace(recs, messages=tuple(_messages(recs)))
