"""The centre of a galaxy from its particles: the shrinking-sphere method.

References
----------
Power C., Navarro J. F., Jenkins A., Frenk C. S., White S. D. M., Springel V., Stadel J.,
Quinn T., 2003, MNRAS, 338, 14 (sec. 2.2.2: the shrinking-sphere centre).
"""

from __future__ import annotations

import numpy as np

from ..errors import InvalidParameterError
from ..geometry import offsets, wrap_into_box
from ..units import from_internal, to_internal

__all__ = ["shrinking_sphere_centre", "SHRINK_FACTOR", "MIN_PARTICLES", "SUBSAMPLE_ABOVE", "SUBSAMPLE_SIZE"]

SHRINK_FACTOR = 0.9
"""Radius factor per step of the shrinking sphere (Power et al. 2003 shrink by 2.5 % per step; snapcheck
takes 10 % steps, fewer iterations for the galaxy-scale centre the clump distances need)."""
MIN_PARTICLES = 100
"""The sphere stops shrinking before fewer than this many particles (or 1 % of N) are inside."""
SUBSAMPLE_ABOVE = 200_000
"""Sets larger than this first shrink on a subsample (:func:`shrinking_sphere_centre_pc`)."""
SUBSAMPLE_SIZE = 100_000
"""Expected size of that subsample."""


def shrinking_sphere_centre(positions, masses=None, boxsize=None, *, shrink: float = SHRINK_FACTOR,
                            min_particles: int = MIN_PARTICLES):
    """Centre of the densest concentration of particles, by iterating a shrinking sphere.

    Start from the centre of mass of all particles and a sphere holding all of them; then
    repeatedly take the centre of mass of the particles inside the sphere and shrink its
    radius by ``shrink``, until fewer than ``max(min_particles, 1 % of N)`` particles are left.

    Parameters
    ----------
    positions : unyt_array, shape (N, 3), length
    masses : unyt_array, shape (N,), mass, optional
        Weights; equal weights when omitted.
    boxsize : unyt_quantity or unyt_array of shape (3,), length, optional
        Periodic box side; distances use the minimum image and the first centre is the
        per-axis circular mean (so a galaxy straddling the box edge is handled).
    shrink : float
        Radius factor per step, in (0, 1). Default 0.9.
    min_particles : int
        Stop before fewer than this many particles (or 1 % of N, if larger) are in the sphere.

    Returns
    -------
    unyt_array, shape (3,), length (pc)
        The centre, inside [0, L) in a periodic box.

    Examples
    --------
    >>> import numpy as np, unyt
    >>> rng = np.random.default_rng(0)
    >>> x = np.vstack([rng.normal(0, 100, (5000, 3)) + 1000, rng.uniform(-5e3, 5e3, (5000, 3))])
    >>> c = shrinking_sphere_centre(unyt.unyt_array(x, "pc"))
    >>> bool(np.all(np.abs(c.to_value("pc") - 1000) < 20))
    True
    """
    x = np.asarray(to_internal(positions, "length", "positions"), dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3 or x.shape[0] == 0:
        raise InvalidParameterError("positions", x.shape, "must have shape (N, 3) with N >= 1")
    m = np.ones(x.shape[0]) if masses is None else np.asarray(to_internal(masses, "mass", "masses"), np.float64)
    if m.shape != (x.shape[0],):
        raise InvalidParameterError("masses", m.shape, f"must have shape ({x.shape[0]},)")
    if not 0 < shrink < 1:
        raise InvalidParameterError("shrink", shrink, "must be between 0 and 1")
    box = None
    if boxsize is not None:
        box = np.broadcast_to(np.asarray(to_internal(boxsize, "length", "boxsize"), np.float64), (3,))
    return from_internal(shrinking_sphere_centre_pc(x, m, box, shrink, min_particles), "length")


def shrinking_sphere_centre_pc(x, m, box, shrink, min_particles, keys=None):
    """The shrinking-sphere loop on float64 pc arrays; returns the centre (3,).

    For use inside snapcheck on already converted arrays. ``keys``: one integer per particle
    (e.g. particle IDs) that picks the subsample below; default the row index.

    Above :data:`SUBSAMPLE_ABOVE` particles the sphere first shrinks on a subsample of about
    :data:`SUBSAMPLE_SIZE` particles until 1,000 of them are left, then goes on with all the
    particles inside it: the same centre (the early steps only need a rough centre of mass) at a
    fraction of the cost. The subsample is :func:`subsample_mask` of the keys, a per-particle
    rule, so a chunked run (:mod:`snapcheck.scale.stars`) picks the same particles.
    """
    c = initial_centre(centre_sums(x, m, box), box)
    n = x.shape[0]
    stop = stop_count(n, min_particles)
    r = None
    if n > SUBSAMPLE_ABOVE:
        sub = subsample_mask(np.arange(n) if keys is None else keys, n)
        c, r = shrink_loop(ArraySphere(x[sub], m[sub], box), c, None, box, shrink, subsample_stop(stop))
        r /= shrink                      # the last sphere that still held enough particles
    c, _ = shrink_loop(ArraySphere(x, m, box), c, r, box, shrink, stop)
    return c


def stop_count(n: int, min_particles: int) -> int:
    """The sphere stops before fewer than max(min_particles, 1 % of n, 1) particles are inside."""
    return max(int(min_particles), int(0.01 * n), 1)


def subsample_stop(stop: int) -> int:
    """Stop count of the subsample phase."""
    return max(1000, stop // 10)


def subsample_mask(keys, n: int) -> np.ndarray:
    """Which particles form the subsample of a set of ``n``: splitmix64(key) below 2^64 x SUBSAMPLE_SIZE / n.

    About :data:`SUBSAMPLE_SIZE` particles (binomial, +- its square root), a pseudo-random choice
    that depends on each particle's own key only, not on the order or the chunk it is read in.
    """
    return subsample_keys(keys) < subsample_limit(n)


def subsample_keys(keys) -> np.ndarray:
    """The 53-bit value each particle's key is compared with (:func:`subsample_mask`), uint64.

    A particle is in the subsample of a set of ``n`` when its value is below
    :func:`subsample_limit` of ``n``; the limit falls as ``n`` grows, so the subsample of a set of
    ``n`` is the part of any set of fewer (``n' <= n``) whose values are below ``n``'s limit.
    """
    return splitmix64(np.asarray(keys).astype(np.uint64, copy=False)) >> np.uint64(11)


def subsample_limit(n: int) -> np.uint64:
    """:func:`subsample_keys` values below this are in the subsample of a set of ``n``: 2^53 x SUBSAMPLE_SIZE / n."""
    return np.uint64(min(int(2**53 * SUBSAMPLE_SIZE / max(n, 1)), 2**53))


def splitmix64(z: np.ndarray) -> np.ndarray:
    """The splitmix64 mix of uint64 values (Steele, Lea & Flood 2014), wrapping arithmetic."""
    with np.errstate(over="ignore"):
        z = z + np.uint64(0x9E3779B97F4A7C15)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


def centre_sums(x, m, box) -> np.ndarray:
    """Additive sums for the first centre, shape (7,): [sum m, sum m x (3), and, periodic, sum m sin, sum m cos ...].

    Periodic boxes: ``[sum m, sum m sin(2 pi x / L) (3), sum m cos(2 pi x / L) (3)]``; otherwise
    ``[sum m, sum m x (3), 0, 0, 0]``. Sums of disjoint sets add.
    """
    out = np.zeros(7)
    out[0] = m.sum()
    if box is not None:
        theta = 2 * np.pi * x / box
        out[1:4] = (m[:, None] * np.sin(theta)).sum(0)
        out[4:7] = (m[:, None] * np.cos(theta)).sum(0)
    else:
        out[1:4] = (m[:, None] * x).sum(0)
    return out


def initial_centre(sums, box) -> np.ndarray:
    """The first centre from :func:`centre_sums`: the circular mean per axis (periodic) or the centre of mass [pc]."""
    if box is not None:
        ang = np.arctan2(sums[1:4], sums[4:7])
        return np.mod(ang, 2 * np.pi) * box / (2 * np.pi)
    return sums[1:4] / sums[0]


class ArraySphere:
    """Particles in memory, restricted sphere by sphere (the set of :func:`shrink_loop`)."""

    def __init__(self, x, m, box):
        self.x, self.m, self.box = x, m, box
        self._last = None

    def max_r2(self, c) -> float:
        """Largest squared distance [pc^2] of the set from ``c`` (0 for an empty set)."""
        d = offsets(self.x, c, self.box)
        r2 = (d * d).sum(1)
        return float(r2.max()) if r2.size else 0.0

    def sums(self, c, r):
        """(count, sum m, sum m d) of the set's particles with |d| < r, d = x - c (minimum image)."""
        d = offsets(self.x, c, self.box)
        inside = (d * d).sum(1) < r * r
        self._last = (c, r, inside)
        m = self.m[inside]
        return int(np.count_nonzero(inside)), float(m.sum()), (m[:, None] * d[inside]).sum(0)

    def restrict(self, c, r):
        """Keep only the particles within ``r`` of ``c``."""
        if self._last is not None and self._last[0] is c and self._last[1] == r:
            inside = self._last[2]
        else:
            d = offsets(self.x, c, self.box)
            inside = (d * d).sum(1) < r * r
        self.x, self.m, self._last = self.x[inside], self.m[inside], None


def shrink_loop(s, c, r, box, shrink, stop):
    """Shrink a sphere from radius ``r`` (None: enclosing all) until fewer than ``stop`` are left.

    ``s`` is the particle set (an :class:`ArraySphere`, or the chunked set of
    :mod:`snapcheck.scale.stars`): ``max_r2(c)``, ``sums(c, r)`` and ``restrict(c, r)``. Each step
    takes the centre of mass of the particles inside the sphere that were inside every earlier
    one. Returns (centre [pc], the radius of the sphere that held too few).
    """
    c = np.asarray(c, np.float64)
    if r is None:
        r = float(np.sqrt(s.max_r2(c)))
    else:
        s.restrict(c, r)
    while r > 0:
        r *= shrink
        n, msum, mom = s.sums(c, r)
        if n < stop or msum <= 0:
            break
        s.restrict(c, r)
        c = c + mom / msum
        if box is not None:
            c = wrap_into_box(c, box)
    return c, r
