"""Stage "zones": the additive gas partials of one set of particles (:class:`GasPartials`).

Input: per-particle masses, stored and recomputed n_H, temperatures, the at-h_min mask and the
convergence flags of the density solve (stages "read" and "density"). Output: zone masses and
counts per zone and density source (sec. 3.1 and 3.2 of Ploeckinger et al. 2023), phase
histograms, cumulative mass, the density-ratio histograms, the at-h_min and non-converged counts,
all of which add up exactly over disjoint sets of particles (:mod:`snapcheck.stages.partials`):
counts as integers, masses as fixed-point integers on the snapshot's mass quantum
(:mod:`snapcheck.stages.exact_sum`), so that every split of the particles, combined in any order,
gives the same floats.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import unyt

from ..criteria import zones as crit_zones
from .exact_sum import ExactMass, mass_quantum_exponent
from .partials import (
    MassHistogram,
    PhaseHistogram,
    RatioHistogram,
    ZoneTally,
    combine_all,
    exact_plus,
)

__all__ = ["GasPartials", "gas_partials", "chunk_partials", "zone_method", "runaway_mask", "classifiable",
           "ZONE_TABLE_COLUMNS", "ZONE_BLOCK"]

ZONE_TABLE_COLUMNS = ("zone", "mass_stored_Msun", "mass_recomputed_Msun", "count_stored", "count_recomputed")
RUNAWAY_ROW_NAME = "runaway_collapse"


@dataclass(frozen=True)
class GasPartials:
    """Additive summary of a set of gas particles; ``a + b`` (or :meth:`combine`) is exact.

    Attributes
    ----------
    count : int
        Gas particles.
    mass_Msun : float
        Their mass [Msun].
    at_h_min_count, at_h_min_mass_Msun : int, float
        Particles whose stored h equals h_min (within ``AT_H_MIN_RTOL``) and their mass.
    nonconverged_count, nonconverged_mass_Msun : int, float
        Particles whose density solve did not converge (``DensityResult.converged`` False).
    nonconverged_zone_mass_Msun : float
        The part of the recomputed runaway-zone mass carried by non-converged particles.
    nH_max_recomputed_cm3, nH_max_stored_cm3 : float
        Highest finite n_H [cm^-3] (-inf for no particles); combine by max.
    zones : ZoneTally
        Mass and count per zone (sec. 3.2 zones and the runaway zone) and density source.
    phase : dict of str -> PhaseHistogram
        ``"stored"`` and ``"recomputed"`` mass-weighted (n_H, T) histograms.
    cumulative : dict of str -> MassHistogram
        ``"stored"`` and ``"recomputed"`` mass per log n_H bin (the cumulative mass curves).
    ratio, ratio_at_h_min : RatioHistogram
        n_H,recomputed / n_H,stored, for every particle and for those at h_min.
    exact_masses : ExactMass or None
        ``mass_Msun``, ``at_h_min_mass_Msun``, ``nonconverged_mass_Msun`` and
        ``nonconverged_zone_mass_Msun`` as exact integers, shape (4,), from which those floats
        are read (None: float sums, for partials made by hand).
    """

    count: int
    mass_Msun: float
    at_h_min_count: int
    at_h_min_mass_Msun: float
    nonconverged_count: int
    nonconverged_mass_Msun: float
    nonconverged_zone_mass_Msun: float
    nH_max_recomputed_cm3: float
    nH_max_stored_cm3: float
    zones: ZoneTally = field(repr=False)
    phase: dict = field(repr=False)
    cumulative: dict = field(repr=False)
    ratio: RatioHistogram = field(repr=False)
    ratio_at_h_min: RatioHistogram = field(repr=False)
    exact_masses: ExactMass | None = field(default=None, repr=False, compare=False)

    # --- combining ------------------------------------------------------------------------
    def __add__(self, other: "GasPartials") -> "GasPartials":
        exact = exact_plus(self.exact_masses, other.exact_masses, self.count == 0, other.count == 0)
        if exact is not None:
            masses = exact.to_float()
        else:
            masses = (self.mass_Msun + other.mass_Msun, self.at_h_min_mass_Msun + other.at_h_min_mass_Msun,
                      self.nonconverged_mass_Msun + other.nonconverged_mass_Msun,
                      self.nonconverged_zone_mass_Msun + other.nonconverged_zone_mass_Msun)
        return GasPartials(
            count=self.count + other.count, mass_Msun=float(masses[0]),
            at_h_min_count=self.at_h_min_count + other.at_h_min_count,
            at_h_min_mass_Msun=float(masses[1]),
            nonconverged_count=self.nonconverged_count + other.nonconverged_count,
            nonconverged_mass_Msun=float(masses[2]),
            nonconverged_zone_mass_Msun=float(masses[3]),
            nH_max_recomputed_cm3=max(self.nH_max_recomputed_cm3, other.nH_max_recomputed_cm3),
            nH_max_stored_cm3=max(self.nH_max_stored_cm3, other.nH_max_stored_cm3),
            zones=self.zones + other.zones,
            phase={k: self.phase[k] + other.phase[k] for k in self.phase},
            cumulative={k: self.cumulative[k] + other.cumulative[k] for k in self.cumulative},
            ratio=self.ratio + other.ratio, ratio_at_h_min=self.ratio_at_h_min + other.ratio_at_h_min,
            exact_masses=exact,
        )

    @classmethod
    def combine(cls, parts) -> "GasPartials":
        """The partial of the union of disjoint particle sets, from theirs (at least one)."""
        return combine_all(parts)

    # --- derived numbers (what the report and summary.json show) ---------------------------
    def zone_mass_Msun(self, source: str) -> float:
        """Runaway-zone gas mass [Msun] with the ``"stored"`` or ``"recomputed"`` densities."""
        return float(self.zones.mass_Msun[ZoneTally.RUNAWAY_ROW, ZoneTally.SOURCES.index(source)])

    def zone_count(self, source: str) -> int:
        """Runaway-zone particle count with the ``"stored"`` or ``"recomputed"`` densities."""
        return int(self.zones.count[ZoneTally.RUNAWAY_ROW, ZoneTally.SOURCES.index(source)])

    @property
    def fraction_at_h_min_mass(self) -> float:
        """Mass fraction of the gas held at h_min (stored h within AT_H_MIN_RTOL)."""
        return self.at_h_min_mass_Msun / self.mass_Msun if self.mass_Msun > 0 else 0.0

    @property
    def fraction_at_h_min_number(self) -> float:
        """Number fraction of the gas held at h_min."""
        return self.at_h_min_count / self.count if self.count else 0.0

    @property
    def nH_max_recomputed(self) -> float:
        """Highest recomputed n_H [cm^-3], NaN when there is none."""
        return self.nH_max_recomputed_cm3 if math.isfinite(self.nH_max_recomputed_cm3) else math.nan

    def zone_table(self) -> pd.DataFrame:
        """Mass [Msun] and count in each sec. 3.2 zone and the runaway zone, stored vs recomputed."""
        names = [*crit_zones.ZONE_NAMES.values(), RUNAWAY_ROW_NAME]
        m, c = self.zones.mass_Msun, self.zones.count
        rows = [{"zone": name, "mass_stored_Msun": float(m[i, 0]), "mass_recomputed_Msun": float(m[i, 1]),
                 "count_stored": int(c[i, 0]), "count_recomputed": int(c[i, 1])} for i, name in enumerate(names)]
        return pd.DataFrame(rows, columns=list(ZONE_TABLE_COLUMNS))

    def cumulative_curves(self) -> dict:
        """``{"stored": (n_H, fraction above), "recomputed": (...)}`` on the fixed grid."""
        return {k: h.fraction_above() for k, h in self.cumulative.items()}

    @classmethod
    def empty(cls) -> "GasPartials":
        """Partials of no particles: the identity of ``combine``."""
        return cls(0, 0.0, 0, 0.0, 0, 0.0, 0.0, -math.inf, -math.inf, ZoneTally.empty(),
                   {k: PhaseHistogram.empty() for k in ZoneTally.SOURCES},
                   {k: MassHistogram.empty() for k in ZoneTally.SOURCES},
                   RatioHistogram.empty(), RatioHistogram.empty())


def classifiable(nH, T) -> np.ndarray:
    """Particles a zone can be given to: finite positive n_H [cm^-3] and a temperature >= 0 [K]."""
    return np.isfinite(nH) & (nH > 0) & ~np.isnan(T) & (T >= 0)


def runaway_mask(nH, T, zone) -> np.ndarray:
    """Whether each particle (n_H [cm^-3], T [K]) is in the runaway collapse zone; False where it cannot be classified.

    The one rule of the zone masses, whole-snapshot and per halo (:mod:`snapcheck.stages.haloes`).
    """
    nH, T = np.asarray(nH, np.float64), np.asarray(T, np.float64)
    ok = classifiable(nH, T)
    runaway = np.zeros(nH.shape, bool)
    if ok.any():
        runaway[ok] = np.asarray(zone.contains(unyt.unyt_array(nH[ok], "cm**-3"), unyt.unyt_array(T[ok], "K")), bool)
    return runaway


def _classify(nH, T, zone, resolution, method, x_h):
    """(sec. 3.2 code per particle, -1 where n_H is not finite and positive; runaway-zone mask)."""
    ok = classifiable(nH, T)
    codes = np.full(nH.shape, -1, dtype=np.int64)
    if ok.any():
        n_q, T_q = unyt.unyt_array(nH[ok], "cm**-3"), unyt.unyt_array(T[ok], "K")
        codes[ok] = np.asarray(crit_zones.classify(n_q, T_q, resolution, method=method, runaway=False,
                                                   X_H=x_h)) & 3
    return codes, runaway_mask(nH, T, zone)


def _finite_max(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(x.max()) if x.size else -math.inf


def gas_partials(masses, nH_stored, nH_recomputed, temperatures, at_h_min, converged, *, zone, resolution,
                 zone_method: str, X_H: float) -> GasPartials:
    """The additive gas summary of a set of particles (stage "zones").

    Parameters
    ----------
    masses : numpy.ndarray, Msun
    nH_stored, nH_recomputed : numpy.ndarray, cm^-3
    temperatures : numpy.ndarray, K
    at_h_min, converged : numpy.ndarray of bool
        Stored h at h_min; density solve converged (True for particles not recomputed).
    zone : RunawayZone
        The runaway collapse zone (sec. 3.1) of the run, with its condition (ii).
    resolution : Resolution
    zone_method : {"fit", "root", "exact"}
        How lambda_J,s is computed for the sec. 3.2 zones (the audit states which it used).
    X_H : float
        Hydrogen mass fraction of n_H.

    Returns
    -------
    GasPartials
        Masses summed exactly on the quantum of ``resolution``'s particle mass
        (:func:`~snapcheck.stages.exact_sum.mass_quantum_exponent`), the same for every chunk of a
        snapshot: any split of these particles, combined in any order, gives the same floats.
    """
    m = np.asarray(masses, dtype=np.float64)
    n_s, n_r = np.asarray(nH_stored, np.float64), np.asarray(nH_recomputed, np.float64)
    T = np.asarray(temperatures, np.float64)
    at_h_min, converged = np.asarray(at_h_min, bool), np.asarray(converged, bool)
    coded = {"stored": _classify(n_s, T, zone, resolution, zone_method, X_H),
             "recomputed": _classify(n_r, T, zone, resolution, zone_method, X_H)}
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = n_r / np.where(n_s > 0, n_s, np.nan)
    bad = ~converged
    e = mass_quantum_exponent(float(resolution.particle_mass.to_value("Msun")))
    # the four scalar masses: every particle, at h_min, not converged, not converged in the zone
    sums = [ExactMass.of_sum(x, e) for x in (m, m[at_h_min], m[bad], m[bad & coded["recomputed"][1]])]
    exact = ExactMass(np.stack([s.limbs for s in sums]), e)
    masses = exact.to_float()
    return GasPartials(
        count=int(m.size), mass_Msun=float(masses[0]),
        at_h_min_count=int(np.count_nonzero(at_h_min)), at_h_min_mass_Msun=float(masses[1]),
        nonconverged_count=int(np.count_nonzero(bad)), nonconverged_mass_Msun=float(masses[2]),
        nonconverged_zone_mass_Msun=float(masses[3]),
        nH_max_recomputed_cm3=_finite_max(n_r), nH_max_stored_cm3=_finite_max(n_s),
        zones=ZoneTally.from_codes(coded, m, e),
        phase={"stored": PhaseHistogram.from_particles(n_s, T, m, e),
               "recomputed": PhaseHistogram.from_particles(n_r, T, m, e)},
        cumulative={"stored": MassHistogram.from_particles(n_s, m, e),
                    "recomputed": MassHistogram.from_particles(n_r, m, e)},
        ratio=RatioHistogram.from_values(ratio), ratio_at_h_min=RatioHistogram.from_values(ratio[at_h_min]),
        exact_masses=exact,
    )


def zone_method(condition_ii: str) -> str:
    """lambda_J,s method of the sec. 3.2 zone table: condition_ii's, or the fit (A36) for "paper_eq10".

    Eq. (10) approximates condition (ii) of the runaway zone only; it does not give lambda_J,s
    for the sec. 3.2 zones, so those use the full fit (A36) and the audit says so.
    """
    return condition_ii if condition_ii in ("fit", "root", "exact") else "fit"


ZONE_BLOCK = 1 << 19
"""Particles per block of stage "zones": its per-particle temporaries (float64 n_H, T and Jeans
lengths, int64 bins; ~120 B per particle) are one block's, not the whole snapshot's."""


def chunk_partials(info, gas, dens, condition_ii: str, *, block: int = ZONE_BLOCK) -> GasPartials:
    """Stage "zones" for one set of owned particles (a chunk, or all of them), ``block`` particles at a time.

    The blocks' partials add up exactly to those of all the particles at once
    (:mod:`snapcheck.stages.partials`), so the block size changes the peak memory only.

    Parameters
    ----------
    info : SnapshotInfo
        Resolution and X_H of the snapshot.
    gas : GasColumns
        Stage "read" of these particles.
    dens : DensitySolve
        Stage "density" of the same particles, in the same order.
    condition_ii : str
        Condition (ii) of the runaway zone (:data:`snapcheck.criteria.zones.CONDITION_II`).
    block : int
        Particles per block (default :data:`ZONE_BLOCK`).
    """
    zone = crit_zones.runaway_zone(info.resolution, condition_ii=condition_ii, X_H=info.X_H)
    total = None
    for a in range(0, max(len(gas), 1), block):
        s = slice(a, a + block)
        part = gas_partials(gas.masses[s], gas.nH_stored[s], dens.nH_recomputed[s], gas.temperatures[s],
                            gas.at_h_min[s], dens.converged[s], zone=zone, resolution=info.resolution,
                            zone_method=zone_method(condition_ii), X_H=info.X_H)
        total = part if total is None else total + part  # a running sum: one block's histograms at a time
    return total
