"""The centre of a galaxy from its particles: the shrinking-sphere method.

References
----------
Power C., Navarro J. F., Jenkins A., Frenk C. S., White S. D. M., Springel V., Stadel J.,
Quinn T., 2003, MNRAS, 338, 14 (sec. 2.2.2: the shrinking-sphere centre).
"""

from __future__ import annotations

import numpy as np

from ..errors import InvalidParameterError
from ..units import from_internal, to_internal

__all__ = ["shrinking_sphere_centre", "SHRINK_FACTOR", "MIN_PARTICLES"]

SHRINK_FACTOR = 0.9
"""Radius factor per step of the shrinking sphere (Power et al. 2003 shrink by 2.5 % per step; snapcheck
takes 10 % steps, fewer iterations for the galaxy-scale centre the clump distances need)."""
MIN_PARTICLES = 100
"""The sphere stops shrinking before fewer than this many particles (or 1 % of N) are inside."""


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


def shrinking_sphere_centre_pc(x, m, box, shrink, min_particles):
    """The shrinking-sphere loop on float64 pc arrays; returns the centre (3,).

    For use inside :mod:`snapcheck.clumps` on already converted arrays (not exported).

    Above 200,000 particles the sphere first shrinks on a fixed random subsample of 100,000 until
    1,000 of them are left, then goes on with all the particles inside it: the same centre (the
    early steps only need a rough centre of mass) at a fraction of the cost.
    """
    if box is not None:
        theta = 2 * np.pi * x / box
        ang = np.arctan2((m[:, None] * np.sin(theta)).sum(0), (m[:, None] * np.cos(theta)).sum(0))
        c = np.mod(ang, 2 * np.pi) * box / (2 * np.pi)
    else:
        c = np.average(x, axis=0, weights=m)
    stop = max(int(min_particles), int(0.01 * x.shape[0]), 1)
    r = None
    if x.shape[0] > 200_000:
        sub = np.random.default_rng(0).choice(x.shape[0], 100_000, replace=False)
        c, r = _shrink(x[sub], m[sub], c, None, box, shrink, max(1000, stop // 10))
        r /= shrink                      # the last sphere that still held enough particles
    c, _ = _shrink(x, m, c, r, box, shrink, stop)
    return c


def _shrink(x, m, c, r, box, shrink, stop):
    """Shrink a sphere from radius ``r`` (None: enclosing all) until fewer than ``stop`` are left."""
    d = _offsets(x, c, box)
    r2 = (d * d).sum(1)
    if r is not None:
        keep = r2 < r * r
        x, m, d, r2 = x[keep], m[keep], d[keep], r2[keep]
    else:
        r = float(np.sqrt(r2.max())) if r2.size else 0.0
    while r > 0:
        r *= shrink
        inside = r2 < r * r
        if np.count_nonzero(inside) < stop or m[inside].sum() <= 0:
            break
        x, m, d = x[inside], m[inside], d[inside]
        c = c + (m[:, None] * d).sum(0) / m.sum()
        if box is not None:
            c = np.mod(c, box)
        d = _offsets(x, c, box)
        r2 = (d * d).sum(1)
    return c, r


def _offsets(x, c, box):
    d = x - c
    if box is not None:
        d -= box * np.round(d / box)
    return d
