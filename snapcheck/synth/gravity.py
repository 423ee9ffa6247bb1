"""Softened self-gravity by direct summation (exact, numba-parallel, blocked over sources).

Two softening laws, both with the Plummer-equivalent softening ``eps`` (Ploeckinger et al. 2023,
sec. 2 and Appendix A):

* ``"plummer"``: potential ``phi = -G m / sqrt(r^2 + eps^2)``, acceleration
  ``|a| = G m r / (r^2 + eps^2)^(3/2)`` (eq. A15-A16).
* ``"wendland_c2"``: support ``H = 3 eps``; for ``u = r / H < 1`` the potential is
  ``phi = -G m W(u) / H`` with ``W(u) = -3u^7 + 15u^6 - 28u^5 + 21u^4 - 7u^2 + 3`` and the
  acceleration ``|a| = G m r V(u) / H^3`` with ``V(u) = 21u^5 - 90u^4 + 140u^3 - 84u^2 + 14``
  (eq. A23-A25, the form SWIFT uses); Newtonian for ``r >= H``.

Internal units: pc, Msun, Myr; ``G`` is :data:`snapcheck.units.G_INTERNAL` (pc^3 Msun^-1 Myr^-2).

Each pair is evaluated once and added with opposite signs to its two particles, so the total
momentum changes only by the round-off of the sums (tested in tests/synth).

References
----------
Ploeckinger S., Nobels F. S. J., Schaller M., Schaye J., 2023, MNRAS, 528, 2930.
Dehnen W., 2001, MNRAS, 324, 273 (softening kernels).
"""

from __future__ import annotations

import numba
import numpy as np

from ..errors import InvalidParameterError
from ..units import G_INTERNAL

__all__ = ["SOFTENING_KERNELS", "accelerations", "potential_energy", "point_mass_acceleration"]

SOFTENING_KERNELS = {"plummer": 0, "wendland_c2": 1}
"""Gravity softening laws by name -> the integer the numba core switches on."""

_BLOCK = 256  # source particles per block


def softening_id(kernel: str) -> int:
    """Integer id of a softening law (``"plummer"`` or ``"wendland_c2"``)."""
    key = str(kernel).strip().lower().replace("-", "_").replace(" ", "_")
    if key in ("wendland", "c2", "wendlandc2"):
        key = "wendland_c2"
    try:
        return SOFTENING_KERNELS[key]
    except KeyError:
        raise InvalidParameterError("softening kernel", kernel,
                                    f"unknown; known: {', '.join(SOFTENING_KERNELS)}") from None


@numba.njit(cache=True, inline="always")
def _force_factor(r2, eps, kid):
    """|a| / (G m r) for a source of unit mass at squared distance r2 (1/pc^3)."""
    if kid == 0:
        s = r2 + eps * eps
        return 1.0 / (s * np.sqrt(s))
    H = 3.0 * eps
    r = np.sqrt(r2)
    if r >= H:
        return 1.0 / (r2 * r)
    u = r / H
    u2 = u * u
    V = 14.0 + u2 * (-84.0 + u * (140.0 + u * (-90.0 + 21.0 * u)))
    return V / (H * H * H)


@numba.njit(cache=True, inline="always")
def _potential_factor(r2, eps, kid):
    """-phi / (G m) for a source of unit mass at squared distance r2 (1/pc)."""
    if kid == 0:
        return 1.0 / np.sqrt(r2 + eps * eps)
    H = 3.0 * eps
    r = np.sqrt(r2)
    if r >= H:
        return 1.0 / r
    u = r / H
    u2 = u * u
    W = 3.0 + u2 * (-7.0 + u2 * (21.0 + u * (-28.0 + u * (15.0 - 3.0 * u))))
    return W / H


def _accel_direct_py(pos, mass, eps, kid, G, nchunks, out):
    """Direct-sum accelerations (pc/Myr^2), each pair evaluated once.

    pos : float64 (N, 3) pc; mass : float64 (N,) Msun; eps : Plummer-equivalent softening, pc.
    Rows are dealt out to ``nchunks`` workers round-robin (balancing the triangle j > i); each
    worker adds +f to i and -f to j in its own accumulator, and the accumulators are summed.
    """
    n = pos.shape[0]
    partial = np.zeros((nchunks, n, 3))
    for c in numba.prange(nchunks):
        acc = partial[c]
        for i in range(c, n, nchunks):
            xi = pos[i, 0]
            yi = pos[i, 1]
            zi = pos[i, 2]
            mi = mass[i]
            ax = 0.0
            ay = 0.0
            az = 0.0
            for j0 in range(i + 1, n, _BLOCK):
                j1 = min(n, j0 + _BLOCK)
                for j in range(j0, j1):
                    dx = pos[j, 0] - xi
                    dy = pos[j, 1] - yi
                    dz = pos[j, 2] - zi
                    f = _force_factor(dx * dx + dy * dy + dz * dz, eps, kid)
                    fj = f * mass[j]
                    ax += fj * dx
                    ay += fj * dy
                    az += fj * dz
                    fi = f * mi
                    acc[j, 0] -= fi * dx
                    acc[j, 1] -= fi * dy
                    acc[j, 2] -= fi * dz
            acc[i, 0] += ax
            acc[i, 1] += ay
            acc[i, 2] += az
    for i in numba.prange(n):
        for d in range(3):
            s = 0.0
            for c in range(nchunks):
                s += partial[c, i, d]
            out[i, d] = G * s


def _potential_direct_py(pos, mass, eps, kid, G):
    """Total potential energy sum_{i<j} m_i m_j phi(r_ij), Msun pc^2 / Myr^2."""
    n = pos.shape[0]
    partial = np.zeros(n)
    for i in numba.prange(n):
        s = 0.0
        for j in range(i + 1, n):
            dx = pos[j, 0] - pos[i, 0]
            dy = pos[j, 1] - pos[i, 1]
            dz = pos[j, 2] - pos[i, 2]
            s += mass[j] * _potential_factor(dx * dx + dy * dy + dz * dz, eps, kid)
        partial[i] = mass[i] * s
    return -G * partial.sum()


# One source, two compilations: thread launches cost more than the whole sum for small N (and
# under oversubscription each launch can wait a scheduler time slice), so small N runs serially.
_SERIAL_BELOW = 1024
_accel_direct = numba.njit(cache=True, parallel=True)(_accel_direct_py)
_accel_direct_serial = numba.njit(cache=True)(_accel_direct_py)
_potential_direct = numba.njit(cache=True, parallel=True)(_potential_direct_py)
_potential_direct_serial = numba.njit(cache=True)(_potential_direct_py)


def _check(pos, mass, eps):
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    mass = np.ascontiguousarray(mass, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise InvalidParameterError("positions", pos.shape, "must have shape (N, 3)")
    if mass.shape != (pos.shape[0],):
        raise InvalidParameterError("masses", mass.shape, f"must have shape ({pos.shape[0]},)")
    if not (eps > 0 and np.isfinite(eps)):
        raise InvalidParameterError("softening", eps, "must be a positive, finite length in pc")
    return pos, mass, float(eps)


def accelerations(pos, mass, eps, kernel="wendland_c2", G=G_INTERNAL, out=None):
    """Softened gravitational accelerations by exact direct summation.

    Parameters
    ----------
    pos : numpy.ndarray, shape (N, 3), pc
        Positions (isolated boundary conditions: no periodic images).
    mass : numpy.ndarray, shape (N,), Msun
        Masses; a zero-mass particle is a test particle (feels, exerts nothing).
    eps : float, pc
        Plummer-equivalent softening epsilon (Wendland C2 support H = 3 eps).
    kernel : {"wendland_c2", "plummer"}
        Softening law (Ploeckinger et al. 2023, eq. A16 and A25).
    G : float
        Newton's constant in pc^3 Msun^-1 Myr^-2.
    out : numpy.ndarray, shape (N, 3), optional
        Array to write into.

    Returns
    -------
    numpy.ndarray, shape (N, 3), pc / Myr^2

    Examples
    --------
    >>> import numpy as np
    >>> a = accelerations(np.array([[0., 0, 0], [1000., 0, 0]]), np.array([1e6, 0.]), 1.0)
    >>> bool(np.isclose(a[1, 0], -G_INTERNAL * 1e6 / 1000.0**2))   # Newtonian beyond H = 3 eps
    True
    """
    pos, mass, eps = _check(pos, mass, eps)
    if out is None:
        out = np.empty_like(pos)
    if len(pos) < _SERIAL_BELOW:
        _accel_direct_serial(pos, mass, eps, softening_id(kernel), float(G), 1, out)
        return out
    nchunks = max(1, min(4 * numba.get_num_threads(), len(pos) // 64 + 1))
    _accel_direct(pos, mass, eps, softening_id(kernel), float(G), nchunks, out)
    return out


def potential_energy(pos, mass, eps, kernel="wendland_c2", G=G_INTERNAL):
    """Total softened potential energy sum over pairs of m_i m_j phi(r_ij), Msun pc^2 Myr^-2.

    Parameters are those of :func:`accelerations`; the potentials are eq. A15 (Plummer) and A24
    (Wendland C2) of Ploeckinger et al. (2023).
    """
    pos, mass, eps = _check(pos, mass, eps)
    core = _potential_direct_serial if len(pos) < _SERIAL_BELOW else _potential_direct
    return float(core(pos, mass, eps, softening_id(kernel), float(G)))


def point_mass_acceleration(r, mass, eps, kernel="wendland_c2", G=G_INTERNAL):
    """Magnitude of the softened acceleration at distance ``r`` (pc) from a point mass (Msun).

    A vectorised reference for tests: ``G m r / (r^2 + eps^2)^(3/2)`` (Plummer) or
    ``G m r V(r/H) / H^3`` (Wendland C2, H = 3 eps), in pc / Myr^2.
    """
    r = np.asarray(r, dtype=float)
    kid = softening_id(kernel)
    if kid == 0:
        return G * mass * r / (r**2 + eps**2) ** 1.5
    H = 3.0 * eps
    u = np.minimum(r / H, 1.0)
    V = 21 * u**5 - 90 * u**4 + 140 * u**3 - 84 * u**2 + 14
    return np.where(r < H, G * mass * r * V / H**3, G * mass / np.maximum(r, 1e-300) ** 2)
