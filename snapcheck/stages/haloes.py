"""Stage "haloes": the audit per halo of a catalogue, as additive partials keyed by halo, and the halo table.

Every gas particle has a halo (its position in the catalogue, :meth:`snapcheck.io.haloes.HaloCatalogue.labels`)
or none; the particles of no halo are one more row, "outside". Per row, :class:`HaloGasPartials`
holds the gas count and mass, the runaway-zone mass and count with the stored and the recomputed
densities (Ploeckinger et al. 2023, sec. 3.1; the same rule as the whole-snapshot zone masses,
:func:`snapcheck.stages.gas.runaway_mask`), the gas at h_min, and a histogram of the density ratio
n_H,recomputed / n_H,stored; :class:`HaloStarPartials` the star count and mass and, per clump of
the clump stage, the stars within its extent in each row (the clump's vote). Both are additive over
disjoint sets of particles, like :class:`~snapcheck.stages.gas.GasPartials`: counts (and the
ratio histograms, and so the quantiles) and masses combine exactly. :func:`halo_result` turns
them into one row per halo (``haloes.csv``), the most affected haloes and the totals, whose sums
over the rows are the whole-snapshot numbers. Masses are summed as fixed-point integers on the
snapshot's mass quantum, as the whole-snapshot partials are (:mod:`snapcheck.stages.exact_sum`):
the tables of any chunking, on any engine, are identical, bit for bit.

A clump belongs to the row with the most stars within its extent (``max_extent_pc`` of its centre of
mass, which holds every member), ties to the lower row: an exact count, the same on every path.

Density ratio quantiles per halo are read from a histogram of log10 ratio in
:data:`HALO_RATIO_STEP` = 1e-3 dex bins centred on 10^(k x 1e-3) (so that unchanged gas, a ratio of
1 +- 1.15e-3, reads 1; 1e-6 .. 1e10, np.quantile's interpolation): within a factor 10**(step/2) =
1 +- 1.15e-3 of np.quantile of the halo's particles, clamped to the exact extremes. The histogram
is sparse: one entry per (halo, bin) that holds gas, at most the number of particles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from ..criteria import zones as crit_zones
from ..geometry import offsets, wrap_into_box
from ..units import to_internal
from .clumps import stars_or_none
from .exact_sum import ExactMass, mass_quantum_exponent
from .gas import runaway_mask
from .partials import LOG_RATIO_HI, LOG_RATIO_LO

__all__ = ["HaloGasPartials", "HaloStarPartials", "HaloResult", "halo_gas_partials", "chunk_halo_partials",
           "halo_star_partials", "halo_result", "gas_labels", "snapshot_star_partials", "quantum_of", "HALO_TABLE_COLUMNS", "HALO_RATIO_STEP", "DEFAULT_HALO_MASS_CUT_MB",
           "TOP_HALOES"]

HALO_RATIO_STEP = 1e-3
"""log10 bin width of the per-halo density-ratio histograms (dex)."""
_NB = int(round((LOG_RATIO_HI - LOG_RATIO_LO) / HALO_RATIO_STEP)) + 2  # with under- and overflow
DEFAULT_HALO_MASS_CUT_MB = 100.0
"""The default halo-mass cut of the zone-fraction ranking, in baryon particle masses m_B: a halo of
100 m_B holds ~16 gas particles at the cosmic baryon fraction (0.16), the fewest for which a fraction
of its gas says something."""
TOP_HALOES = 10
"""How many haloes each ranking of summary.json and the report lists."""

HALO_TABLE_COLUMNS = {
    "redshift": "redshift of the snapshot (NaN when not cosmological)",
    "scale_factor": "scale factor a of the snapshot (1 when not cosmological)",
    "halo_id": "the catalogue's halo ID; -1: the gas and stars outside every halo",
    "host_id": "subhaloes: the host FoF group (-1 for a central); NaN for FoF groups",
    "halo_mass_Msun": "the catalogue's halo mass [Msun]",
    "x_pc": "halo centre, x [physical pc]", "y_pc": "... y [physical pc]", "z_pc": "... z [physical pc]",
    "radius_pc": "the catalogue's radius [physical pc] (NaN where it has none)",
    "members_catalogue": "the code's own member count (all particle types)",
    "gas_count": "gas particles audited in the halo", "gas_mass_Msun": "their mass [Msun]",
    "zone_mass_stored_Msun": "runaway-zone gas mass with the stored densities [Msun]",
    "zone_mass_recomputed_Msun": "runaway-zone gas mass with the recomputed densities [Msun]",
    "zone_count_stored": "runaway-zone particles, stored densities",
    "zone_count_recomputed": "runaway-zone particles, recomputed densities",
    "zone_fraction": "zone_mass_recomputed_Msun / gas_mass_Msun",
    "at_h_min_count": "gas particles held at h_min", "at_h_min_mass_Msun": "their mass [Msun]",
    "fraction_at_h_min": "at_h_min_mass_Msun / gas_mass_Msun",
    "ratio_median": "median of n_H,recomputed / n_H,stored", "ratio_p90": "90th percentile",
    "ratio_p99": "99th percentile", "ratio_max": "largest",
    "star_count": "star particles in the halo", "star_mass_Msun": "their mass [Msun]",
    "clump_count": "star clumps in the halo", "clump_mass_Msun": "their stellar mass [Msun]",
}
"""haloes.csv's columns and their meaning (units in the names)."""


def _merge_sparse(keys_a, counts_a, keys_b, counts_b) -> tuple[np.ndarray, np.ndarray]:
    """Sum of two sparse count vectors (sorted unique keys and their int64 counts); exact."""
    keys = np.concatenate([keys_a, keys_b]).astype(np.int64)
    counts = np.concatenate([counts_a, counts_b]).astype(np.int64)
    if keys.size == 0:
        return keys, counts
    uniq, inv = np.unique(keys, return_inverse=True)
    out = np.zeros(uniq.size, np.int64)
    np.add.at(out, inv, counts)
    return uniq.astype(np.int64), out


def _sparse_counts(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    uniq, counts = np.unique(np.asarray(keys, np.int64), return_counts=True)
    return uniq.astype(np.int64), counts.astype(np.int64)


def _rows(labels, n: int) -> np.ndarray:
    """Row of each particle: its halo (0..n-1), or n for none."""
    lab = np.asarray(labels, np.int64)
    return np.where(lab >= 0, lab, n)


_GAS_MASSES = ("gas", "zone_stored", "zone_recomputed", "at_h_min")  # the exact mass sums per row, in this order


@dataclass(frozen=True)
class HaloGasPartials:
    """The gas of a set of particles per halo row (n haloes + "outside"); ``a + b`` combines disjoint sets exactly.

    Attributes
    ----------
    n : int
        Haloes in the catalogue; arrays have n + 1 rows, the last for the gas in no halo.
    count, at_h_min_count : numpy.ndarray of int64, shape (n + 1,)
    zone_count : numpy.ndarray of int64, shape (n + 1, 2)
        Runaway-zone particles with the stored (column 0) and recomputed (1) densities.
    exact : ExactMass, shape (n + 1, 4)
        Gas mass, zone mass (stored, recomputed) and mass at h_min per row, as fixed-point integers
        on the snapshot's mass quantum (:mod:`snapcheck.stages.exact_sum`): any split of the
        particles gives the same sums, bit for bit.
    ratio_keys, ratio_counts : numpy.ndarray of int64
        Sparse histogram of log10(n_H,rec / n_H,stored): key = row x bins + bin, sorted, unique.
    ratio_min, ratio_max : numpy.ndarray, shape (n + 1,)
        Exact extremes of the ratio per row (NaN: none).
    """

    n: int
    count: np.ndarray = field(repr=False)
    zone_count: np.ndarray = field(repr=False)
    at_h_min_count: np.ndarray = field(repr=False)
    exact: ExactMass = field(repr=False)
    ratio_keys: np.ndarray = field(repr=False)
    ratio_counts: np.ndarray = field(repr=False)
    ratio_min: np.ndarray = field(repr=False)
    ratio_max: np.ndarray = field(repr=False)

    @classmethod
    def empty(cls, n: int, exponent: int) -> "HaloGasPartials":
        """The partials of no particles for a catalogue of ``n`` haloes, masses in quanta of 2**``exponent`` Msun."""
        zi = np.zeros(n + 1, np.int64)
        return cls(int(n), zi, np.zeros((n + 1, 2), np.int64), zi.copy(),
                   ExactMass.zeros((n + 1, len(_GAS_MASSES)), exponent), np.zeros(0, np.int64), np.zeros(0, np.int64),
                   np.full(n + 1, np.nan), np.full(n + 1, np.nan))

    def __add__(self, other: "HaloGasPartials") -> "HaloGasPartials":
        if other.n != self.n:
            raise ValueError("halo partials of different catalogues")
        keys, counts = _merge_sparse(self.ratio_keys, self.ratio_counts, other.ratio_keys, other.ratio_counts)
        return HaloGasPartials(self.n, self.count + other.count, self.zone_count + other.zone_count,
                               self.at_h_min_count + other.at_h_min_count, self.exact + other.exact, keys, counts,
                               np.fmin(self.ratio_min, other.ratio_min), np.fmax(self.ratio_max, other.ratio_max))

    def masses_Msun(self) -> dict:
        """``{"gas", "zone_stored", "zone_recomputed", "at_h_min"}`` -> mass per row [Msun] (floats of the exact sums)."""
        m = self.exact.to_float()
        return {k: m[:, i] for i, k in enumerate(_GAS_MASSES)}

    def to_arrays(self, prefix: str = "haloes.") -> dict:
        """The partials as plain arrays (a chunk record's; :meth:`from_arrays` reads them back bit for bit)."""
        return {f"{prefix}count": self.count, f"{prefix}zone_count": self.zone_count,
                f"{prefix}at_h_min_count": self.at_h_min_count, f"{prefix}limbs": self.exact.limbs,
                f"{prefix}exponent": np.asarray([self.exact.exponent], np.int64),
                f"{prefix}ratio_keys": self.ratio_keys, f"{prefix}ratio_counts": self.ratio_counts,
                f"{prefix}ratio_min": self.ratio_min, f"{prefix}ratio_max": self.ratio_max}

    @classmethod
    def from_arrays(cls, arrays: dict, prefix: str = "haloes.") -> "HaloGasPartials":
        """The partials of :meth:`to_arrays`' output."""
        count = np.asarray(arrays[f"{prefix}count"], np.int64)
        return cls(count.size - 1, count, np.asarray(arrays[f"{prefix}zone_count"], np.int64),
                   np.asarray(arrays[f"{prefix}at_h_min_count"], np.int64),
                   ExactMass(np.asarray(arrays[f"{prefix}limbs"], np.int64), int(arrays[f"{prefix}exponent"][0])),
                   np.asarray(arrays[f"{prefix}ratio_keys"], np.int64), np.asarray(arrays[f"{prefix}ratio_counts"],
                                                                                 np.int64),
                   np.asarray(arrays[f"{prefix}ratio_min"], np.float64), np.asarray(arrays[f"{prefix}ratio_max"],
                                                                                 np.float64))

    def quantiles(self, qs=(0.5, 0.9, 0.99)) -> np.ndarray:
        """Density-ratio quantiles per row, shape (n + 1, len(qs)), np.quantile's definition (NaN: no ratio)."""
        rows = self.n + 1
        out = np.full((rows, len(qs)), np.nan)
        if self.ratio_keys.size == 0:
            return out
        row_of = self.ratio_keys // _NB
        per_row = np.bincount(row_of, weights=self.ratio_counts.astype(np.float64), minlength=rows).round().astype(np.int64)
        start = np.concatenate([[0], np.cumsum(per_row)[:-1]])
        cum = np.cumsum(self.ratio_counts)
        has = np.flatnonzero(per_row > 0)
        c = per_row[has]
        for j, q in enumerate(qs):
            rank = q * (c - 1)
            k0 = np.floor(rank).astype(np.int64)
            k1 = np.minimum(k0 + 1, c - 1)
            v0, v1 = self._order_statistic(has, start[has] + k0, cum), self._order_statistic(has, start[has] + k1, cum)
            out[has, j] = v0 + (rank - k0) * (v1 - v0)
        return out

    def _order_statistic(self, rows, positions, cum) -> np.ndarray:
        entry = np.searchsorted(cum, positions, side="right")
        b = self.ratio_keys[entry] % _NB
        centre = 10.0 ** (LOG_RATIO_LO + (b - 1) * HALO_RATIO_STEP)
        lo, hi = self.ratio_min[rows], self.ratio_max[rows]
        return np.where(b == 0, lo, np.where(b == _NB - 1, hi, np.clip(centre, lo, hi)))


def halo_gas_partials(labels, n: int, masses, nH_stored, nH_recomputed, temperatures, at_h_min, zone, *,
                      exponent: int) -> HaloGasPartials:
    """The per-halo gas partials of a set of particles (stage "haloes").

    Parameters
    ----------
    labels : numpy.ndarray of int64
        Each particle's halo (0..n-1) or -1 (:meth:`snapcheck.io.haloes.HaloCatalogue.labels`).
    n : int
        Haloes in the catalogue.
    masses : numpy.ndarray, Msun
    nH_stored, nH_recomputed : numpy.ndarray, cm^-3
    temperatures : numpy.ndarray, K
    at_h_min : numpy.ndarray of bool
    zone : RunawayZone
        The runaway collapse zone of the run (sec. 3.1), as in the whole-snapshot partials.
    exponent : int
        The snapshot's mass quantum, 2**exponent Msun (:func:`snapcheck.stages.exact_sum.mass_quantum_exponent`).
    """
    rows = _rows(labels, n)
    m = np.asarray(masses, np.float64)
    n_s, n_r = np.asarray(nH_stored, np.float64), np.asarray(nH_recomputed, np.float64)
    T = np.asarray(temperatures, np.float64)
    at = np.asarray(at_h_min, bool)
    size = n + 1
    zone_count = np.zeros((size, 2), np.int64)
    sums = [ExactMass.of_bins(rows, m, size, exponent)]
    for col, nH in enumerate((n_s, n_r)):
        inside = runaway_mask(nH, T, zone)
        sums.append(ExactMass.of_bins(rows[inside], m[inside], size, exponent))
        zone_count[:, col] = np.bincount(rows[inside], minlength=size)
    sums.append(ExactMass.of_bins(rows[at], m[at], size, exponent))
    exact = ExactMass(np.stack([x.limbs for x in sums], axis=1), exponent)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = n_r / np.where(n_s > 0, n_s, np.nan)
    ok = np.isfinite(ratio) & (ratio > 0)
    r, rr = ratio[ok], rows[ok]
    with np.errstate(invalid="ignore"):
        f = (np.log10(r) - LOG_RATIO_LO) / HALO_RATIO_STEP + 0.5  # bins centred on the grid: a ratio of 1 is a centre
    b = np.clip(np.floor(f), -1.0, float(_NB - 2)).astype(np.int64) + 1
    keys, counts = _sparse_counts(rr * _NB + b)
    rmin, rmax = np.full(size, np.inf), np.full(size, -np.inf)
    np.minimum.at(rmin, rr, r)
    np.maximum.at(rmax, rr, r)
    rmin[~np.isfinite(rmin)] = np.nan
    rmax[~np.isfinite(rmax)] = np.nan
    return HaloGasPartials(int(n), np.bincount(rows, minlength=size).astype(np.int64), zone_count,
                           np.bincount(rows[at], minlength=size).astype(np.int64), exact, keys, counts, rmin, rmax)


def quantum_of(info) -> int:
    """The mass quantum exponent of a snapshot (:class:`SnapshotInfo`), as its whole-snapshot partials use."""
    return mass_quantum_exponent(info.particle_mass_Msun)


def chunk_halo_partials(info, gas, dens, labels, n: int, condition_ii: str) -> HaloGasPartials:
    """Stage "haloes" for one set of owned particles (a chunk, or all of them), as :func:`~snapcheck.stages.gas.chunk_partials`.

    ``gas`` (GasColumns) and ``dens`` (DensitySolve) of the same particles, in the order of ``labels``.
    """
    zone = crit_zones.runaway_zone(info.resolution, condition_ii=condition_ii, X_H=info.X_H)
    return halo_gas_partials(labels, n, gas.masses, gas.nH_stored, dens.nH_recomputed, gas.temperatures, gas.at_h_min,
                             zone, exponent=quantum_of(info))


@dataclass(frozen=True)
class HaloStarPartials:
    """The stars of a set of particles per halo row, and each clump's votes; ``a + b`` combines disjoint sets exactly.

    Attributes
    ----------
    n : int
    count : numpy.ndarray of int64, shape (n + 1,)
    exact : ExactMass, shape (n + 1,)
        Star mass per row, fixed-point on the snapshot's mass quantum.
    vote_keys, vote_counts : numpy.ndarray of int64
        Stars within each clump's extent per row: key = clump x (n + 1) + row, sorted, unique.
    """

    n: int
    count: np.ndarray = field(repr=False)
    exact: ExactMass = field(repr=False)
    vote_keys: np.ndarray = field(repr=False)
    vote_counts: np.ndarray = field(repr=False)

    @property
    def mass_Msun(self) -> np.ndarray:
        """Star mass per row [Msun]."""
        return self.exact.to_float()

    @classmethod
    def empty(cls, n: int, exponent: int) -> "HaloStarPartials":
        """No stars, for a catalogue of ``n`` haloes."""
        return cls(int(n), np.zeros(n + 1, np.int64), ExactMass.zeros(n + 1, exponent), np.zeros(0, np.int64),
                   np.zeros(0, np.int64))

    def __add__(self, other: "HaloStarPartials") -> "HaloStarPartials":
        keys, counts = _merge_sparse(self.vote_keys, self.vote_counts, other.vote_keys, other.vote_counts)
        return HaloStarPartials(self.n, self.count + other.count, self.exact + other.exact, keys, counts)

    def clump_rows(self, n_clumps: int) -> np.ndarray:
        """The row of each clump: the one with most stars within its extent (ties: the lower row; none: outside)."""
        out = np.full(n_clumps, self.n, np.int64)
        if self.vote_keys.size == 0:
            return out
        clump, row = self.vote_keys // (self.n + 1), self.vote_keys % (self.n + 1)
        order = np.lexsort((row, -self.vote_counts, clump))  # per clump: most votes first, then the lower row
        first = np.concatenate([[True], clump[order][1:] != clump[order][:-1]])
        best = order[first]
        out[clump[best]] = row[best]
        return out


def halo_star_partials(labels, n: int, masses, coordinates_pc=None, clumps: pd.DataFrame | None = None,
                       box=None, *, exponent: int) -> HaloStarPartials:
    """The per-halo star partials of a set of star particles.

    ``coordinates_pc`` (physical pc) are needed only for the clump votes (``clumps`` with
    ``x_pc, y_pc, z_pc, max_extent_pc``); ``box`` (3,) pc for a periodic snapshot; masses summed
    on the quantum 2**``exponent`` Msun.

    Examples
    --------
    Two chunks of stars of a catalogue of 2 haloes (-1: in none) add up to their union:

    >>> a = halo_star_partials([0, 1, -1], 2, [1.0, 2.0, 4.0], exponent=-40)
    >>> b = halo_star_partials([1, 1], 2, [8.0, 16.0], exponent=-40)
    >>> (a + b).count.tolist(), (a + b).mass_Msun.tolist()
    ([1, 3, 1], [1.0, 26.0, 4.0])
    """
    rows = _rows(labels, n)
    m = np.asarray(masses, np.float64)
    size = n + 1
    keys = np.zeros(0, np.int64)
    counts = np.zeros(0, np.int64)
    if clumps is not None and len(clumps) and coordinates_pc is not None and len(m):
        x = np.asarray(coordinates_pc, np.float64)
        centres = clumps[["x_pc", "y_pc", "z_pc"]].to_numpy(float)
        radii = clumps["max_extent_pc"].to_numpy(float) * (1.0 + 1e-9) + 1e-6
        if box is not None:
            x, centres = wrap_into_box(x, box), wrap_into_box(centres, box)
        tree = cKDTree(x, boxsize=box) if box is not None else cKDTree(x)
        pairs = []
        for k, found in enumerate(tree.query_ball_point(centres, radii, return_sorted=False)):
            if found:
                idx = np.asarray(found, np.int64)
                d = offsets(x[idx], centres[k], box)
                idx = idx[np.einsum("ij,ij->i", d, d) <= radii[k] ** 2]
                pairs.append(k * size + rows[idx])
        if pairs:
            keys, counts = _sparse_counts(np.concatenate(pairs))
    return HaloStarPartials(int(n), np.bincount(rows, minlength=size).astype(np.int64),
                            ExactMass.of_bins(rows, m, size, exponent), keys, counts)


# ----------------------------------------------------------------------------------------------
# the result
@dataclass(frozen=True)
class HaloResult:
    """The per-halo audit of one snapshot.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per halo of the catalogue, in its order, then the "outside" row (``halo_id`` -1):
        the columns of :data:`HALO_TABLE_COLUMNS`. Each additive column sums over the rows to the
        whole snapshot's (region's) number.
    catalogue : HaloCatalogue
    mass_cut_Msun : float
        Haloes at least this heavy are ranked by zone fraction.
    clump_halo_ids : numpy.ndarray of int64
        The halo of each clump of the clump stage (-1: outside every halo).
    notes : tuple of str
    """

    table: pd.DataFrame = field(repr=False)
    catalogue: object = field(repr=False)
    mass_cut_Msun: float = 0.0
    clump_halo_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64), repr=False)
    notes: tuple = ()

    @property
    def haloes(self) -> pd.DataFrame:
        """The rows of the haloes (without "outside")."""
        return self.table[self.table["halo_id"] != -1] if len(self.table) else self.table

    @property
    def outside(self) -> dict:
        """The "outside" row as a dict."""
        return {k: _plain(v) for k, v in self.table.iloc[-1].to_dict().items()}

    def top_by_zone_mass(self, k: int = TOP_HALOES) -> pd.DataFrame:
        """The ``k`` haloes with most recomputed runaway-zone gas mass (those with any)."""
        h = self.haloes
        h = h[h["zone_mass_recomputed_Msun"] > 0]
        return h.sort_values(["zone_mass_recomputed_Msun", "halo_mass_Msun"], ascending=False, kind="stable").head(k)

    def top_by_zone_fraction(self, k: int = TOP_HALOES) -> pd.DataFrame:
        """The ``k`` haloes of at least :attr:`mass_cut_Msun` with the highest zone fraction (those with any)."""
        h = self.haloes
        h = h[(h["halo_mass_Msun"] >= self.mass_cut_Msun) & (h["zone_fraction"] > 0)]
        return h.sort_values(["zone_fraction", "halo_mass_Msun"], ascending=False, kind="stable").head(k)

    def totals(self) -> dict:
        """The additive columns summed over every row (the whole snapshot) and over the haloes only."""
        cols = ("gas_count", "gas_mass_Msun", "zone_mass_stored_Msun", "zone_mass_recomputed_Msun", "zone_count_stored",
                "zone_count_recomputed", "at_h_min_count", "at_h_min_mass_Msun", "star_count", "star_mass_Msun",
                "clump_count", "clump_mass_Msun")
        h = self.haloes
        return {"all": {c: _plain(self.table[c].sum()) for c in cols},
                "in_haloes": {c: _plain(h[c].sum()) for c in cols}}

    def summary(self) -> dict:
        """summary.json's ``haloes`` block: the catalogue, totals, "outside" and the two rankings."""
        cat = self.catalogue
        keep = ("halo_id", "halo_mass_Msun", "gas_mass_Msun", "zone_mass_recomputed_Msun", "zone_mass_stored_Msun",
                "zone_fraction", "fraction_at_h_min", "ratio_median", "star_mass_Msun", "clump_count", "x_pc", "y_pc",
                "z_pc")

        def listed(frame):
            return [{c: _plain(r[c]) for c in keep} for r in frame.to_dict(orient="records")]

        return {"catalogue": str(cat.path), "kind": cat.kind, "level": cat.level, "count": len(cat),
                "found": cat.found, "membership": cat.membership, "sources": {str(k): str(v) for k, v in
                                                                                cat.sources.items()},
                "mass_cut_Msun": float(self.mass_cut_Msun), "totals": self.totals(), "outside": self.outside,
                "top_by_zone_mass": listed(self.top_by_zone_mass()),
                "top_by_zone_fraction": listed(self.top_by_zone_fraction()), "notes": [str(n) for n in self.notes]}


def _plain(v):
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating, float)):
        return float(v) if math.isfinite(float(v)) else None
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def halo_result(catalogue, gas: HaloGasPartials, stars: HaloStarPartials | None, clumps: pd.DataFrame | None, *,
                redshift: float | None, scale_factor: float, mass_cut_Msun: float, notes: tuple = ()) -> HaloResult:
    """The halo table of one snapshot from its combined partials and clump catalogue."""
    n = len(catalogue)
    stars = stars if stars is not None else HaloStarPartials.empty(n, gas.exact.exponent)
    size = n + 1
    n_clumps = 0 if clumps is None else len(clumps)
    clump_rows = stars.clump_rows(n_clumps)
    clump_mass = np.zeros(size)
    if n_clumps:
        clump_mass = np.bincount(clump_rows, weights=clumps["mass_Msun"].to_numpy(float), minlength=size)
    q = gas.quantiles()
    pad = np.concatenate
    centres = pad([np.asarray(catalogue.centres_pc, float).reshape(-1, 3), np.full((1, 3), np.nan)])
    radii = np.full(n, np.nan) if catalogue.radii_pc is None else np.asarray(catalogue.radii_pc, float)
    sizes = np.full(n, -1, np.int64) if catalogue.sizes is None else np.asarray(catalogue.sizes, np.int64)
    m = gas.masses_Msun()
    with np.errstate(divide="ignore", invalid="ignore"):
        zone_fraction = np.where(m["gas"] > 0, m["zone_recomputed"] / m["gas"], 0.0)
        at_fraction = np.where(m["gas"] > 0, m["at_h_min"] / m["gas"], 0.0)
    table = pd.DataFrame({
        "redshift": np.full(size, np.nan if redshift is None else float(redshift)),
        "scale_factor": np.full(size, float(scale_factor)),
        "halo_id": pad([np.asarray(catalogue.ids, np.int64), [-1]]),
        "host_id": (pad([np.asarray(catalogue.host_ids, float), [np.nan]]) if catalogue.host_ids is not None
                    else np.full(size, np.nan)),
        "halo_mass_Msun": pad([np.asarray(catalogue.masses_Msun, float), [np.nan]]),
        "x_pc": centres[:, 0], "y_pc": centres[:, 1], "z_pc": centres[:, 2],
        "radius_pc": pad([radii, [np.nan]]),
        "members_catalogue": pad([sizes, [-1]]).astype(np.int64),
        "gas_count": gas.count, "gas_mass_Msun": m["gas"],
        "zone_mass_stored_Msun": m["zone_stored"], "zone_mass_recomputed_Msun": m["zone_recomputed"],
        "zone_count_stored": gas.zone_count[:, 0], "zone_count_recomputed": gas.zone_count[:, 1],
        "zone_fraction": zone_fraction, "at_h_min_count": gas.at_h_min_count,
        "at_h_min_mass_Msun": m["at_h_min"], "fraction_at_h_min": at_fraction,
        "ratio_median": q[:, 0], "ratio_p90": q[:, 1], "ratio_p99": q[:, 2], "ratio_max": gas.ratio_max,
        "star_count": stars.count, "star_mass_Msun": stars.mass_Msun,
        "clump_count": np.bincount(clump_rows, minlength=size).astype(np.int64), "clump_mass_Msun": clump_mass,
    }, columns=list(HALO_TABLE_COLUMNS))
    ids = pad([np.asarray(catalogue.ids, np.int64), [-1]])
    return HaloResult(table, catalogue, float(mass_cut_Msun), ids[clump_rows] if n_clumps else np.zeros(0, np.int64),
                      tuple(notes))


def gas_labels(snap, catalogue) -> np.ndarray:
    """The halo of every gas particle of ``snap`` (in memory), in ``snap.gas`` order."""
    x = None
    if catalogue.membership == "aperture":
        x = np.asarray(to_internal(snap.gas.coordinates, "length", "gas coordinates"), np.float64)
    return catalogue.labels(snap, "gas", None, coordinates_pc=x)


def snapshot_star_partials(snap, catalogue, clumps: pd.DataFrame | None, exponent: int) -> HaloStarPartials:
    """The per-halo star partials of every star of ``snap`` (in memory), with the clumps' votes."""
    stars = stars_or_none(snap)
    n = len(catalogue)
    if stars is None:
        return HaloStarPartials.empty(n, exponent)
    x = np.asarray(to_internal(stars.coordinates, "length", "star coordinates"), np.float64)
    m = np.asarray(to_internal(stars.masses, "mass", "star masses"), np.float64)
    return halo_star_partials(catalogue.labels(snap, "stars", None, coordinates_pc=x), n, m, x, clumps,
                              getattr(snap, "box_pc", None), exponent=exponent)
