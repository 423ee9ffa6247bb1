"""What the particle data of a Gadget-family file shows when its metadata does not say.

Gadget-2 and GIZMO clamp a gas particle's kernel support at a minimum, ``All.MinGasHsml``
(Gadget-2 ``density.c`` L385-L386) or ``All.MinHsml`` (GIZMO ``hydro/density.c`` L682-L693,
L843), and write neither that minimum nor ``MinGasHsmlFractional`` into their snapshots. The
clamp is visible in the data: every clamped particle stores exactly the same ``SmoothingLength``,
and it holds more neighbours than the code's target, because its own support would have been
smaller. A value shared by many particles is not enough on its own: on a lattice at t = 0
dozens to a thousand particles share their support exactly (the fixtures' Evrard spheres), but
there each holds the target neighbour number.

:func:`find_support_clamp` therefore calls a value the run's clamp only when (i) it is the most
frequent stored support, held by at least :data:`MIN_CLAMPED` particles, (ii) at most
:data:`MAX_BELOW_FRACTION` of the gas lies below it (GIZMO's first output can hold a few
particles under the clamp: 96 of 17,256 in the fixtures' run), and (iii) the median neighbour
number of its particles, (4 pi / 3) H^3 rho / m, exceeds the target by more than
:data:`NEIGHBOUR_EXCESS`. Anything less is reported as "no clamp visible", never guessed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["implied_neighbours", "find_support_clamp", "SupportClamp", "estimate_neighbours",
           "MIN_CLAMPED", "MAX_BELOW_FRACTION", "NEIGHBOUR_EXCESS"]

MIN_CLAMPED = 10
"""Fewest particles at one support for a clamp."""
MAX_BELOW_FRACTION = 0.01
"""Largest fraction of the gas below a clamp."""
NEIGHBOUR_EXCESS = 0.1
"""The clamped particles' median neighbour number must exceed the target by this fraction (GIZMO's and
Gadget-2's own tolerance on it is far smaller: 0.05 at the first step, ``MaxNumNgbDeviation``)."""


def implied_neighbours(support, density, mass) -> np.ndarray:
    """(4 pi / 3) H^3 rho / m per particle, in any consistent units: the neighbour number a support holds.

    For equal masses this is the unweighted number (4 pi / 3) H^3 sum_j W(r_ij, H) that Gadget-2
    and GIZMO iterate to ``DesNumNgb``, exactly where the stored density is fresh.

    Examples
    --------
    >>> round(float(implied_neighbours(2.0, 3.0 / (4.0 * math.pi), 1.0)), 12)   # (4 pi/3) 2^3 x 3/(4 pi) / 1
    8.0
    """
    H = np.asarray(support, dtype=np.float64)
    return 4.0 * math.pi / 3.0 * H**3 * np.asarray(density, dtype=np.float64) / np.asarray(mass, dtype=np.float64)


@dataclass(frozen=True)
class SupportClamp:
    """The run's own minimum kernel support, seen in the data.

    Attributes
    ----------
    support : float
        The clamped ``SmoothingLength`` (the unit of the input).
    count : int
        Particles at it.
    below : int
        Particles below it.
    median_neighbours : float
        Their median (4 pi / 3) H^3 rho / m.
    target : float
        The neighbour number it was compared with.
    """

    support: float
    count: int
    below: int
    median_neighbours: float
    target: float

    def describe(self, dataset: str = "PartType0/SmoothingLength", unit: str = "") -> str:
        """One line for the sources."""
        return (f"the run's own clamp: {self.count} particles hold {dataset} = {self.support:.6g}{unit} exactly "
                f"({self.below} below), with median (4 pi/3) H^3 rho / m = {self.median_neighbours:.4g} > "
                f"{self.target:.4g} neighbours")


def _most_frequent(H: np.ndarray) -> tuple[float, int]:
    values, counts = np.unique(H, return_counts=True)
    i = int(np.argmax(counts))
    return float(values[i]), int(counts[i])


def find_support_clamp(support, density, mass, target: float | None) -> SupportClamp | None:
    """The minimum kernel support the run clamped at, or None when the data shows none (module notes).

    Parameters
    ----------
    support, density, mass : array_like, shape (N,)
        Stored ``SmoothingLength`` (as stored: float32 values compare exactly), ``Density`` and
        ``Masses`` in consistent units.
    target : float or None
        The code's neighbour number; None: the median (4 pi / 3) H^3 rho / m of the particles
        above the candidate.

    Returns
    -------
    SupportClamp or None

    Examples
    --------
    A lattice where every particle holds the target number is no clamp; supports raised to a
    floor, which then hold more neighbours than the target, are:

    >>> import numpy as np
    >>> H = np.full(1000, 2.0)
    >>> rho = np.full(1000, 32 / (4 * np.pi / 3 * 8.0))        # 32 neighbours at H = 2
    >>> find_support_clamp(H, rho, np.ones(1000), 32) is None
    True
    >>> c = find_support_clamp(np.maximum(H, 3.0), rho, np.ones(1000), 32)
    >>> c.count, c.below, round(c.median_neighbours, 1)        # 32 x (3/2)^3 = 108
    (1000, 0, 108.0)
    """
    H = np.asarray(support)
    if H.size < MIN_CLAMPED:
        return None
    value, count = _most_frequent(H)
    below = int(np.count_nonzero(H < value))
    if count < MIN_CLAMPED or below > MAX_BELOW_FRACTION * H.size:
        return None
    at = H == value
    n = implied_neighbours(H, density, mass)
    if target is None:
        rest = n[~at & (H > value)]
        if rest.size == 0:
            return None
        target = float(np.median(rest))
    median = float(np.median(n[at]))
    if not median > target * (1.0 + NEIGHBOUR_EXCESS):
        return None
    return SupportClamp(value, count, below, median, float(target))


def estimate_neighbours(support, density, mass, clamp: SupportClamp | None = None) -> tuple[float, str]:
    """The code's neighbour number from the data: the nearest integer to the median (4 pi / 3) H^3 rho / m.

    Particles at a clamp are left out (they hold more). The stored values are fresh only for the
    particles active at the output, so the median is not exact mid-step; ``DesNumNgb`` is an
    integer in every set-up the codes document, hence the rounding, stated in the source.
    """
    H = np.asarray(support)
    n = implied_neighbours(H, density, mass)
    keep = np.ones(H.shape, bool) if clamp is None else H > clamp.support
    n = n[keep & np.isfinite(n)]
    if n.size == 0:
        return math.nan, "no particle to estimate the neighbour number from"
    median = float(np.median(n))
    p1, p99 = (float(v) for v in np.percentile(n, [1, 99]))
    rounded = float(max(2, round(median)))
    return rounded, (f"estimated from the data: median (4 pi/3) H^3 rho / m = {median:.4g} (p1-p99 {p1:.4g}-{p99:.4g}) "
                     f"over {n.size} particles, rounded to {rounded:g}")
