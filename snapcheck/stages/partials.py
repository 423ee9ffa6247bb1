"""Additive summaries of gas particles on fixed grids, with an exact ``combine``.

Every type here is a *partial result*: computed from any subset of a snapshot's gas particles
(one spatial chunk, one file, or all of them) and combined by addition. Because the grids are
fixed (they do not depend on the data) and every particle is binned by its own value only, the
combination of the partials of disjoint subsets is the partial of their union:

- integer counts (particles per bin, per zone) combine exactly, whatever the split;
- masses are summed as fixed-point integers on a quantum set by the snapshot's particle mass
  (:mod:`snapcheck.stages.exact_sum`; pass ``mass_exponent``), so they too combine exactly: any
  split of the particles, combined in any order, gives the same floats (a float sum would differ
  at the 1e-15 level between splits, float addition not being associative). Partials made
  without ``mass_exponent`` (hand-made ones) add as floats;
- maxima and minima combine exactly.

The in-memory audit computes these partials once, over all particles (one chunk), so a chunked
or distributed audit that combines per-chunk partials gives the same numbers by construction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterable

import numpy as np

from .exact_sum import ExactMass

__all__ = [
    "LOG_NH_EDGES", "LOG_T_EDGES", "LOG_RATIO_LO", "LOG_RATIO_HI", "LOG_RATIO_STEP", "PARTIALS_FORMAT",
    "PhaseHistogram", "MassHistogram", "RatioHistogram", "ZoneTally", "combine_all",
]

LOG_NH_STEP = 0.05
LOG_NH_EDGES = np.linspace(-8.0, 14.0, 441)
"""log10 n_H [cm^-3] bin edges of the phase histograms and cumulative mass (-8 to 14, 0.05 dex; fixed, so partials add)."""
LOG_T_STEP = 0.05
LOG_T_EDGES = np.linspace(0.0, 10.0, 201)
"""log10 T [K] bin edges of the phase histograms (0 to 10, 0.05 dex; fixed, so partials add)."""
PARTIALS_FORMAT = 2
"""The layout of these partials' bins; part of a checkpoint's digest, so that a record written with another
(1: the density-ratio bins had edges, not centres, on the grid points) is never reused."""
LOG_RATIO_LO, LOG_RATIO_HI, LOG_RATIO_STEP = -6.0, 10.0, 1e-4
"""log10 grid of the density-ratio histogram: 1e-6 to 1e10 in 1e-4 dex (160,000 bins centred on the grid points)."""


def _bin_index(log_x: np.ndarray, lo: float, step: float, n_bins: int) -> np.ndarray:
    """Bin of each value on a uniform grid: floor((x - lo) / step); -1 below, n_bins above, NaN -> -2.

    A particle's bin depends on its own value only, so binning is the same in every chunk.
    """
    with np.errstate(invalid="ignore"):
        f = (np.asarray(log_x, dtype=np.float64) - lo) / step
    nan = np.isnan(f)
    np.floor(f, out=f)
    np.clip(f, -1.0, float(n_bins), out=f)  # also maps -inf to -1 and +inf to n_bins
    f[nan] = -2.0
    return f.astype(np.int64)


def _log10(x: np.ndarray) -> np.ndarray:
    """log10 with -inf for 0 and NaN for negative or NaN values (no warnings)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.log10(np.asarray(x, dtype=np.float64))


def exact_plus(a: ExactMass | None, b: ExactMass | None, a_empty: bool, b_empty: bool) -> ExactMass | None:
    """The exact sum of two partials' masses; a partial of no particles without one counts as zero.

    None when one side has only float masses (then the caller's float sum stands).
    """
    if a is not None and b is not None:
        return a + b
    if a is None and a_empty:
        return b
    if b is None and b_empty:
        return a
    return None


@dataclass(frozen=True)
class PhaseHistogram:
    """Mass-weighted density-temperature histogram on the fixed grid.

    Attributes
    ----------
    mass_Msun : numpy.ndarray, shape (440, 200)
        Gas mass [Msun] per (log n_H, log T) bin; bin (i, j) holds
        ``LOG_NH_EDGES[i] <= log10(n_H / cm^-3) < LOG_NH_EDGES[i + 1]`` and likewise for T.
    log_nH_edges : numpy.ndarray, shape (441,)
        :data:`LOG_NH_EDGES` (cm^-3).
    log_T_edges : numpy.ndarray, shape (201,)
        :data:`LOG_T_EDGES` (K).
    mass_outside_Msun : float
        Mass of the particles outside the grid (n_H or T out of range, zero, or not finite), so
        that ``mass_Msun.sum() + mass_outside_Msun`` is the total gas mass.
    count : numpy.ndarray of int64, shape (440, 200)
        Particles per bin (combines exactly).
    count_outside : int
    exact : ExactMass or None
        The masses of the 88,000 bins (row-major) and of the outside, as exact integers, from
        which ``mass_Msun`` and ``mass_outside_Msun`` are read (None: float masses only).
    mass_beyond_Msun : numpy.ndarray, shape (4,)
        Where the mass outside the grid lies, for the report's marks on the diagram's edges: n_H
        below the grid (or 0), above it, T below the grid (or 0), above it (:attr:`BEYOND_EDGES`).
        A particle beyond two edges counts at both; NaN or negative values count at none.
    exact_beyond : ExactMass or None
        The same four masses as exact integers (combined exactly, as ``exact``).
    """

    mass_Msun: np.ndarray = field(repr=False)
    log_nH_edges: np.ndarray = field(default_factory=lambda: LOG_NH_EDGES, repr=False)
    log_T_edges: np.ndarray = field(default_factory=lambda: LOG_T_EDGES, repr=False)
    mass_outside_Msun: float = 0.0
    count: np.ndarray | None = field(default=None, repr=False)
    count_outside: int = 0
    exact: ExactMass | None = field(default=None, repr=False, compare=False)
    mass_beyond_Msun: np.ndarray | None = field(default=None, repr=False, compare=False)
    exact_beyond: ExactMass | None = field(default=None, repr=False, compare=False)

    BEYOND_EDGES = ("n_H below", "n_H above", "T below", "T above")
    """The edges of :attr:`mass_beyond_Msun`, in order."""

    def __post_init__(self):
        if self.count is None:
            object.__setattr__(self, "count", np.zeros(self.mass_Msun.shape, dtype=np.int64))
        if self.mass_beyond_Msun is None:
            beyond = np.zeros(4) if self.exact_beyond is None else self.exact_beyond.to_float()
            object.__setattr__(self, "mass_beyond_Msun", beyond)

    @classmethod
    def from_exact(cls, exact: ExactMass, count: np.ndarray, count_outside: int,
                   exact_beyond: ExactMass | None = None) -> "PhaseHistogram":
        """The histogram whose float masses are read from ``exact`` (bins row-major, then the outside)."""
        m = exact.to_float()
        n_i, n_j = LOG_NH_EDGES.size - 1, LOG_T_EDGES.size - 1
        return cls(m[:-1].reshape(n_i, n_j), mass_outside_Msun=float(m[-1]), count=count,
                   count_outside=int(count_outside), exact=exact, exact_beyond=exact_beyond)

    @classmethod
    def empty(cls) -> "PhaseHistogram":
        """A histogram of no particles on the fixed grid."""
        return cls(np.zeros((LOG_NH_EDGES.size - 1, LOG_T_EDGES.size - 1)))

    @classmethod
    def from_particles(cls, nH_cm3, T_K, masses_Msun, mass_exponent: int | None = None) -> "PhaseHistogram":
        """Histogram of particles with n_H [cm^-3], T [K] and masses [Msun] (arrays of one shape).

        ``mass_exponent``: the snapshot's mass quantum (:func:`~snapcheck.stages.exact_sum.mass_quantum_exponent`)
        for exact masses; None: float sums.
        """
        n_i, n_j = LOG_NH_EDGES.size - 1, LOG_T_EDGES.size - 1
        i = _bin_index(_log10(nH_cm3), LOG_NH_EDGES[0], LOG_NH_STEP, n_i)
        j = _bin_index(_log10(T_K), LOG_T_EDGES[0], LOG_T_STEP, n_j)
        m = np.asarray(masses_Msun, dtype=np.float64)
        inside = (i >= 0) & (i < n_i) & (j >= 0) & (j < n_j)
        flat_index = i[inside] * n_j + j[inside]
        count = np.bincount(flat_index, minlength=n_i * n_j).astype(np.int64).reshape(n_i, n_j)
        n_out = int(np.count_nonzero(~inside))
        side_nH = np.where(i == -1, 0, np.where(i == n_i, 1, -1))  # the edges of mass_beyond_Msun
        side_T = np.where(j == -1, 2, np.where(j == n_j, 3, -1))
        if mass_exponent is not None:
            every = np.where(inside, i * n_j + j, n_i * n_j)  # the outside is the last bin
            beyond = ExactMass.of_bins(side_nH, m, 4, mass_exponent) + ExactMass.of_bins(side_T, m, 4, mass_exponent)
            return cls.from_exact(ExactMass.of_bins(every, m, n_i * n_j + 1, mass_exponent), count, n_out, beyond)
        flat = np.bincount(flat_index, weights=m[inside], minlength=n_i * n_j)
        beyond = np.array([m[side_nH == 0].sum(), m[side_nH == 1].sum(), m[side_T == 2].sum(), m[side_T == 3].sum()])
        return cls(flat.reshape(n_i, n_j), mass_outside_Msun=float(m[~inside].sum()), count=count, count_outside=n_out,
                   mass_beyond_Msun=beyond)

    def __add__(self, other: "PhaseHistogram") -> "PhaseHistogram":
        count, count_outside = self.count + other.count, self.count_outside + other.count_outside
        exact = exact_plus(self.exact, other.exact, self.is_empty, other.is_empty)
        if exact is not None:
            beyond = exact_plus(self.exact_beyond, other.exact_beyond, self.is_empty, other.is_empty)
            return PhaseHistogram.from_exact(exact, count, count_outside, beyond)
        return PhaseHistogram(self.mass_Msun + other.mass_Msun,
                              mass_outside_Msun=self.mass_outside_Msun + other.mass_outside_Msun,
                              count=count, count_outside=count_outside,
                              mass_beyond_Msun=self.mass_beyond_Msun + other.mass_beyond_Msun)

    @property
    def total_Msun(self) -> float:
        """Total mass, inside and outside the grid [Msun]."""
        return float(self.mass_Msun.sum()) + self.mass_outside_Msun

    @property
    def is_empty(self) -> bool:
        """Whether no particle was binned (the identity of ``+``)."""
        return self.count_outside == 0 and not self.count.any()


@dataclass(frozen=True)
class MassHistogram:
    """Gas mass per log n_H bin of :data:`LOG_NH_EDGES`, with an underflow and an overflow bin.

    ``mass_Msun[0]`` holds n_H below 1e-8 cm^-3 (and n_H = 0), ``mass_Msun[1:-1]`` the 440 bins,
    ``mass_Msun[-1]`` n_H of 1e14 cm^-3 and above; ``mass_invalid_Msun`` NaN or negative n_H.
    The cumulative mass curve of the report is read from it (:meth:`fraction_above`).
    """

    mass_Msun: np.ndarray = field(repr=False)
    mass_invalid_Msun: float = 0.0
    exact: ExactMass | None = field(default=None, repr=False, compare=False)
    """The 442 bins' and the invalid mass as exact integers (None: float masses only)."""

    @classmethod
    def empty(cls) -> "MassHistogram":
        """A mass histogram of no particles on the fixed n_H grid."""
        return cls(np.zeros(LOG_NH_EDGES.size + 1))

    @classmethod
    def from_exact(cls, exact: ExactMass) -> "MassHistogram":
        """The histogram whose float masses are read from ``exact`` (442 bins, then the invalid mass)."""
        m = exact.to_float()
        return cls(m[:-1], float(m[-1]), exact)

    @classmethod
    def from_particles(cls, nH_cm3, masses_Msun, mass_exponent: int | None = None) -> "MassHistogram":
        """Mass [Msun] per fixed log n_H bin [cm^-3] of these particles (``mass_exponent``: exact, as PhaseHistogram)."""
        n = LOG_NH_EDGES.size - 1
        i = _bin_index(_log10(nH_cm3), LOG_NH_EDGES[0], LOG_NH_STEP, n)
        m = np.asarray(masses_Msun, dtype=np.float64)
        ok = i >= -1
        if mass_exponent is not None:
            return cls.from_exact(ExactMass.of_bins(np.where(ok, i + 1, n + 2), m, n + 3, mass_exponent))
        return cls(np.bincount(i[ok] + 1, weights=m[ok], minlength=n + 2), float(m[~ok].sum()))

    def __add__(self, other: "MassHistogram") -> "MassHistogram":
        exact = exact_plus(self.exact, other.exact, self.is_empty, other.is_empty)
        if exact is not None:
            return MassHistogram.from_exact(exact)
        return MassHistogram(self.mass_Msun + other.mass_Msun, self.mass_invalid_Msun + other.mass_invalid_Msun)

    @property
    def is_empty(self) -> bool:
        """Whether it holds no mass (the identity of ``+``)."""
        return self.mass_invalid_Msun == 0 and not self.mass_Msun.any()

    def fraction_above(self) -> tuple[np.ndarray, np.ndarray]:
        """(n_H [cm^-3] at edges of :data:`LOG_NH_EDGES`, mass fraction of gas with n_H >= it).

        Exact at the edges (no interpolation). Cropped to the edges from the last one with all
        the mass above it to the first one with none (a single bin of gas gives two points).
        """
        total = float(self.mass_Msun.sum())
        x = 10.0 ** LOG_NH_EDGES
        if not total > 0:
            return x[:0], x[:0]
        # mass at or above edge k: bins k.. and the overflow, i.e. entries k + 1.. of mass_Msun
        above = np.cumsum(self.mass_Msun[::-1])[::-1][1:] / total
        some, full = np.flatnonzero(above > 0), np.flatnonzero(above >= 1.0 - 1e-12)
        if some.size == 0:
            return x[:0], x[:0]
        lo = full[-1] if full.size else 0
        hi = min(some[-1] + 2, x.size)
        return x[lo:hi], above[lo:hi]


@dataclass(frozen=True)
class RatioHistogram:
    """Counts of log10 of a positive ratio on a fine fixed grid, with exact count, min and max.

    Quantiles are read from it (:meth:`quantile`) with np.quantile's definition (linear
    interpolation between order statistics). Accuracy: each order statistic is located exactly
    (by its bin) and estimated by its bin's centre, clamped to the exact [min, max]; the
    estimate is therefore within a factor 10**(LOG_RATIO_STEP / 2) = 1 +- 1.15e-4 of np.quantile
    for any quantile between 10**(-6 - 5e-5) and 10**(10 - 5e-5), the ends of the first and last
    bins (outside, the under/overflow bin gives the exact min or max). Counts combine exactly, so quantiles of combined chunks are those of the whole.

    Attributes
    ----------
    counts : numpy.ndarray of int64, shape (160002,)
        [1:-1]: the grid bins, each centred on its grid point LOG_RATIO_LO + k LOG_RATIO_STEP
        (k = 0 .. 159,999), so that a ratio of 1, log 0, is a bin's centre, not an edge: a solve
        that returns the stored density up to the last bits (the chunks of a chunked audit sum a
        particle's neighbours in another order than one solve of the whole snapshot does: ~1e-13)
        falls in the same bin either way; [0]: below the first bin (ratio < 10**(-6 - 5e-5));
        [-1]: above the last (ratio >= 10**(10 - 5e-5)).
    count : int
        Number of finite positive ratios (the others are not counted).
    min, max : float
        Exact extremes (NaN when ``count`` is 0).
    """

    counts: np.ndarray = field(repr=False)
    count: int = 0
    min: float = math.nan
    max: float = math.nan

    @staticmethod
    def n_bins() -> int:
        """Number of log-ratio bins of the fixed grid."""
        return int(round((LOG_RATIO_HI - LOG_RATIO_LO) / LOG_RATIO_STEP))

    @classmethod
    def empty(cls) -> "RatioHistogram":
        """A ratio histogram of no values."""
        return cls(np.zeros(cls.n_bins() + 2, dtype=np.int64))

    @classmethod
    def from_values(cls, ratio) -> "RatioHistogram":
        """Counts per fixed log bin of the density ratios (recomputed / stored)."""
        r = np.asarray(ratio, dtype=np.float64)
        r = r[np.isfinite(r) & (r > 0)]
        n = cls.n_bins()
        if r.size == 0:
            return cls.empty()
        i = _bin_index(np.log10(r), LOG_RATIO_LO - 0.5 * LOG_RATIO_STEP, LOG_RATIO_STEP, n)  # centred bins
        return cls(np.bincount(i + 1, minlength=n + 2).astype(np.int64), int(r.size), float(r.min()), float(r.max()))

    def __add__(self, other: "RatioHistogram") -> "RatioHistogram":
        return RatioHistogram(self.counts + other.counts, self.count + other.count,
                              float(np.fmin(self.min, other.min)), float(np.fmax(self.max, other.max)))

    def _order_statistic(self, k: int, cum: np.ndarray) -> float:
        b = int(np.searchsorted(cum, k, side="right"))  # bin holding the k-th smallest (0-based)
        if b == 0:
            return self.min
        if b == cum.size - 1:
            return self.max
        centre = LOG_RATIO_LO + (b - 1) * LOG_RATIO_STEP
        return float(min(max(10.0**centre, self.min), self.max))

    def quantile(self, q: float) -> float:
        """The q-quantile (0 <= q <= 1) as np.quantile would give it, to the accuracy above."""
        if self.count == 0:
            return math.nan
        cum = np.cumsum(self.counts)
        rank = q * (self.count - 1)
        k0 = int(math.floor(rank))
        k1 = min(k0 + 1, self.count - 1)
        v0, v1 = self._order_statistic(k0, cum), self._order_statistic(k1, cum)
        return v0 + (rank - k0) * (v1 - v0)

    def summary(self) -> dict:
        """``{"count", "median", "p90", "p99", "max", "min"}`` (None for an empty histogram)."""
        if self.count == 0:
            return {"count": 0, "median": None, "p90": None, "p99": None, "max": None, "min": None}
        return {"count": int(self.count), "median": self.quantile(0.5), "p90": self.quantile(0.9),
                "p99": self.quantile(0.99), "max": float(self.max), "min": float(self.min)}


@dataclass(frozen=True)
class ZoneTally:
    """Gas mass and particle count per zone (rows) and density source (columns).

    Rows: the four zones of sec. 3.2 (:data:`snapcheck.criteria.zones.ZONE_NAMES`, codes 0-3) and
    the runaway collapse zone (row 4; it overlaps the others). Columns: :attr:`SOURCES`.
    """

    mass_Msun: np.ndarray = field(repr=False)
    count: np.ndarray = field(repr=False)
    exact: ExactMass | None = field(default=None, repr=False, compare=False)
    """``mass_Msun`` as exact integers, shape (5, 2) (None: float masses only)."""

    SOURCES = ("stored", "recomputed")
    RUNAWAY_ROW = 4

    @classmethod
    def empty(cls) -> "ZoneTally":
        """A tally of no particles in every zone."""
        return cls(np.zeros((5, 2)), np.zeros((5, 2), dtype=np.int64))

    @classmethod
    def from_codes(cls, codes_by_source: dict, masses_Msun, mass_exponent: int | None = None) -> "ZoneTally":
        """From ``{"stored": (zone codes 0-3 or -1, runaway bool), "recomputed": (...)}`` per particle.

        ``mass_exponent``: exact masses, as :class:`PhaseHistogram`.
        """
        m = np.asarray(masses_Msun, dtype=np.float64)
        mass, count = np.zeros((5, 2)), np.zeros((5, 2), dtype=np.int64)
        limbs = np.zeros((5, 2, 3), np.int64)
        for col, source in enumerate(cls.SOURCES):
            codes, runaway = codes_by_source[source]
            ok = codes >= 0
            count[:4, col] = np.bincount(codes[ok], minlength=4)[:4]
            count[4, col] = int(np.count_nonzero(runaway))
            if mass_exponent is not None:
                limbs[:4, col] = ExactMass.of_bins(codes, m, 4, mass_exponent).limbs
                limbs[4, col] = ExactMass.of_sum(m[runaway], mass_exponent).limbs
                continue
            mass[:4, col] = np.bincount(codes[ok], weights=m[ok], minlength=4)[:4]
            mass[4, col] = float(m[runaway].sum())
        if mass_exponent is not None:
            exact = ExactMass(limbs, int(mass_exponent))
            return cls(exact.to_float(), count, exact)
        return cls(mass, count)

    def __add__(self, other: "ZoneTally") -> "ZoneTally":
        count = self.count + other.count
        exact = exact_plus(self.exact, other.exact, not self.count.any(), not other.count.any())
        if exact is not None:
            return ZoneTally(exact.to_float(), count, exact)
        return ZoneTally(self.mass_Msun + other.mass_Msun, count)


def combine_all(parts: Iterable):
    """Sum an iterable of partials of one type (``functools.reduce`` with ``+``); at least one."""
    parts = list(parts)
    if not parts:
        raise ValueError("combine_all needs at least one partial")
    total = parts[0]
    for p in parts[1:]:
        total = total + p
    return total
