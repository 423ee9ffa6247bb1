"""Stage "recommendations": the largest safe h_min (eqs. 11/15) and smallest softening (eq. 13).

Both are evaluated at two densities, kept apart because they answer different questions:

``at_n_sim_max``
    the highest density the user expects the run to resolve, n_sim,max (``n_sim_max=``;
    default :data:`DEFAULT_N_SIM_MAX_CM3`): "what h_min does this run need?";
``at_highest_recomputed``
    the highest recomputed density of the snapshot. In a run with runaway collapse that
    density is the artefact itself (issue 14: 1.5e8 cm^-3 gives h_min < 0.34 pc where 1e4
    cm^-3 gives ~8 pc), so it is shown, not recommended.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import unyt

from ..criteria import zones as crit_zones
from ..criteria.zones import DEFAULT_N_SIM_MAX_CM3
from .text import fmt

__all__ = ["Recommendation", "Recommendations", "recommend", "DEFAULT_N_SIM_MAX_CM3"]

DEFAULT_N_SIM_MAX_SOURCE = "the default, the reference density of eq. 11"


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
    """The two evaluations and the report's sentences about them."""

    at_n_sim_max: Recommendation
    at_highest_recomputed: Recommendation
    messages: tuple = ()

    def to_dict(self) -> dict:
        """summary.json's ``recommendations``: the 0.1 keys (at the highest recomputed density) plus both evaluations."""
        hi = self.at_highest_recomputed
        return {"h_min_max_pc": hi.h_min_max_pc, "softening_min_subk_pc": hi.softening_min_subk_pc,
                "n_H_max_recomputed_cm3": hi.n_H_cm3, "messages": list(self.messages),
                "at_n_sim_max": self.at_n_sim_max.to_dict(), "at_highest_recomputed": hi.to_dict()}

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


def _messages(rec: Recommendation, label: str, h_min_pc: float, softening_pc: float) -> list:
    if not math.isfinite(rec.h_min_max_pc):
        return []
    where = label.format(n=fmt(rec.n_H_cm3, "cm^-3"))
    if h_min_pc > rec.h_min_max_pc:
        out = [f"h_min = {fmt(h_min_pc, 'pc')} is larger than the smoothing length at {where}: use h_min < "
               f"{fmt(rec.h_min_max_pc, 'pc')} (eq. 11/15)"]
    else:
        out = [f"h_min = {fmt(h_min_pc, 'pc')} is below the smoothing length at {where}, "
               f"h = {fmt(rec.h_min_max_pc, 'pc')}: no particle up to that density needs to be held at h_min "
               "(eq. 11/15)"]
    if math.isfinite(softening_pc) and softening_pc < rec.softening_min_subk_pc:
        out.append(f"softening {fmt(softening_pc, 'pc')} < {fmt(rec.softening_min_subk_pc, 'pc')}: sub-kernel "
                   f"fragmentation (l_soft < l_smooth) is possible up to {where} (eq. 13)")
    elif math.isfinite(softening_pc):
        out.append(f"softening {fmt(softening_pc, 'pc')} >= {fmt(rec.softening_min_subk_pc, 'pc')}: "
                   f"l_soft > l_smooth up to {where}, no sub-kernel fragmentation is induced (eq. 13)")
    return out


def recommend(resolution, *, nH_max_recomputed_cm3: float, n_sim_max_cm3: float | None = None,
              n_sim_max_source: str | None = None, zone_mass_recomputed_Msun: float = 0.0,
              X_H: float) -> Recommendations:
    """Eqs. (11)/(15) and (13) at n_sim,max and at the highest recomputed density.

    Parameters
    ----------
    resolution : Resolution
    nH_max_recomputed_cm3 : float
        Highest recomputed n_H of the snapshot [cm^-3] (from the combined gas partials: a max).
    n_sim_max_cm3 : float, optional
        The user's n_sim,max [cm^-3]; default :data:`DEFAULT_N_SIM_MAX_CM3`.
    n_sim_max_source : str, optional
        Where it comes from (default: "given by the user ...", or the default's description).
    zone_mass_recomputed_Msun : float
    X_H : float
    """
    if n_sim_max_cm3 is None:
        n_sim, src = DEFAULT_N_SIM_MAX_CM3, n_sim_max_source or DEFAULT_N_SIM_MAX_SOURCE
    else:
        n_sim, src = float(n_sim_max_cm3), n_sim_max_source or "given by the user (n_sim_max, --n-sim-max)"
    at_user = _at(resolution, n_sim, X_H, src)
    at_max = _at(resolution, nH_max_recomputed_cm3, X_H, "highest recomputed density of the snapshot")
    h_min_pc = float(resolution.h_min.v) if resolution.h_min is not None else 0.0
    eps = float(resolution.softening.v)
    messages = _messages(at_user, "n_sim,max = {n} (" + src + ")", h_min_pc, eps)
    messages += _messages(at_max, "the highest recomputed density (n_H = {n})", h_min_pc, eps)
    m_B = float(resolution.particle_mass.v)
    if zone_mass_recomputed_Msun > 0:
        messages.append(f"{fmt(zone_mass_recomputed_Msun, 'Msun')} of gas ({fmt(zone_mass_recomputed_Msun / m_B)} "
                        "particle masses) is in the runaway collapse zone with the recomputed densities")
    return Recommendations(at_user, at_max, tuple(messages))
