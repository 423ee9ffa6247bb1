"""SPH for the built-in integrator: the h-rho solve with the h_min clamp, and pressure forces.

The smoothing length solves SWIFT's condition ``h^3 sum_j W(r_ij, h) = eta^3`` (the same one
:func:`snapcheck.sph.density` solves; Dehnen & Aly 2012 convention ``H = gamma_k h``), written on
the support as ``norm * sum_j f(r_ij / H) = (gamma_k eta)^3`` including the particle itself.
When the solution falls below ``h_min`` the smoothing length is clamped, ``h = h_min``, and the
density is the kernel sum with ``h_min`` (Ploeckinger et al. 2023, sec. 3.1): this is the clamp
that lets collapsed gas have an underestimated density.

Forces are the grad-h ("Omega") SPH equations of motion (Springel & Hernquist 2002; Price 2012)::

    a_i = -sum_j m_j [P_i / (Omega_i rho_i^2) grad_i W_ij(h_i) + P_j / (Omega_j rho_j^2) grad_i W_ij(h_j)]
          -sum_j m_j Pi_ij (grad_i W_ij(h_i) + grad_i W_ij(h_j)) / 2

with ``Omega_i = 1 + h_i / (3 rho_i) d rho_i / d h_i`` (``Omega = 1`` for a particle clamped at
h_min, whose h does not follow its density) and the Monaghan (1997) signal-velocity viscosity
``Pi_ij = -alpha v_sig w_ij / (2 rho_ij)`` for approaching pairs (``w_ij < 0``),
``v_sig = c_i + c_j - 3 w_ij``. Each pair term is added to both particles with opposite signs,
so momentum is conserved to round-off.

Equation of state: isothermal ``P = c_s^2 rho`` (``rho_c = 0``), or barotropic
``P = c_s^2 rho [1 + (rho / rho_c)^(gamma_b - 1)]`` (stiffening above ``rho_c``).

Internal units throughout: pc, Msun, Myr (velocities pc/Myr).

Neighbours come from a uniform cell grid built in numba each call: N is small (at most a few 1e4)
in the built-in integrator, so this is simpler than a tree and fast enough.

References
----------
Dehnen W., Aly H., 2012, MNRAS, 425, 1068.
Monaghan J. J., 1997, J. Comput. Phys., 136, 298.
Price D. J., 2012, J. Comput. Phys., 231, 759.
Springel V., Hernquist L., 2002, MNRAS, 333, 649.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from ..errors import InvalidParameterError
from ..sph.kernels import get_kernel
from ..sph.kernels import jit_shape_and_dq as shape_and_dq
from ..units import DEFAULT_ETA

__all__ = ["EquationOfState", "DensityState", "solve_density", "hydro_accelerations", "thermal_energy"]

_MAX_CELLS_PER_DIM = 96


@dataclass(frozen=True)
class EquationOfState:
    """A barotropic equation of state P(rho) for the gas.

    Attributes
    ----------
    cs2 : float
        Isothermal sound speed squared, (pc/Myr)^2 (``c_s^2 = P / rho`` at low density).
    rho_c : float
        Density above which the gas stiffens, Msun/pc^3; 0 means purely isothermal.
    gamma_b : float
        Barotropic index above ``rho_c``.
    """

    cs2: float
    rho_c: float = 0.0
    gamma_b: float = 5.0 / 3.0

    def pressure(self, rho):
        """Pressure, Msun pc^-1 Myr^-2."""
        rho = np.asarray(rho, dtype=float)
        if self.rho_c <= 0:
            return self.cs2 * rho
        return self.cs2 * rho * (1.0 + (rho / self.rho_c) ** (self.gamma_b - 1.0))


# ---------------------------------------------------------------------------------------------
# neighbour grid


@numba.njit(cache=True)
def _build_grid(pos, cell):
    n = pos.shape[0]
    lo = np.empty(3)
    ncell = np.empty(3, dtype=np.int64)
    for d in range(3):
        lo[d] = pos[:, d].min()
        ncell[d] = max(1, int((pos[:, d].max() - lo[d]) / cell) + 1)
    cid = np.empty(n, dtype=np.int64)
    for i in range(n):
        ix = min(int((pos[i, 0] - lo[0]) / cell), ncell[0] - 1)
        iy = min(int((pos[i, 1] - lo[1]) / cell), ncell[1] - 1)
        iz = min(int((pos[i, 2] - lo[2]) / cell), ncell[2] - 1)
        cid[i] = (ix * ncell[1] + iy) * ncell[2] + iz
    order = np.argsort(cid, kind="mergesort")
    total = ncell[0] * ncell[1] * ncell[2]
    start = np.zeros(total + 1, dtype=np.int64)
    for i in range(n):
        start[cid[i] + 1] += 1
    for c in range(total):
        start[c + 1] += start[c]
    return lo, ncell, order, start


@numba.njit(cache=True)
def _gather(x, y, z, radius, pos, cell, lo, ncell, order, start, idx, dist, fill):
    """Count (and, if ``fill``, store) the particles within ``radius`` of (x, y, z)."""
    r2max = radius * radius
    i0 = max(0, int((x - radius - lo[0]) / cell))
    i1 = min(ncell[0] - 1, int((x + radius - lo[0]) / cell))
    j0 = max(0, int((y - radius - lo[1]) / cell))
    j1 = min(ncell[1] - 1, int((y + radius - lo[1]) / cell))
    k0 = max(0, int((z - radius - lo[2]) / cell))
    k1 = min(ncell[2] - 1, int((z + radius - lo[2]) / cell))
    count = 0
    for ix in range(i0, i1 + 1):
        for iy in range(j0, j1 + 1):
            base = (ix * ncell[1] + iy) * ncell[2]
            for iz in range(k0, k1 + 1):
                c = base + iz
                for s in range(start[c], start[c + 1]):
                    j = order[s]
                    dx = pos[j, 0] - x
                    dy = pos[j, 1] - y
                    dz = pos[j, 2] - z
                    r2 = dx * dx + dy * dy + dz * dz
                    if r2 < r2max:
                        if fill:
                            idx[count] = j
                            dist[count] = np.sqrt(r2)
                        count += 1
    return count


# ---------------------------------------------------------------------------------------------
# density


@numba.njit(cache=True)
def _kernel_sums(dist, weight, n, H, kid):
    """``sum_j w_j f(q_j)`` and ``sum_j w_j q_j f'(q_j)`` over the first ``n`` neighbours, q = r / H."""
    s = 0.0
    sq = 0.0
    for k in range(n):
        q = dist[k] / H
        if q < 1.0:
            f, df = shape_and_dq(kid, q)
            s += weight[k] * f
            sq += weight[k] * q * df
    return s, sq


@numba.njit(cache=True)
def _neighbour_count(dist, ones, n, H, kid, norm):
    """Norm * sum_j f(r_j / H) and its derivative with respect to H."""
    s, sq = _kernel_sums(dist, ones, n, H, kid)
    return norm * s, -norm * sq / H


@numba.njit(cache=True, parallel=True)
def _solve_h_rho(pos, mass, H_guess, H_min, target, kid, norm, tol, cell, lo, ncell, order, start,
                 H_out, rho_out, omega_out, clamped_out):
    n = pos.shape[0]
    empty_i = np.empty(0, dtype=np.int64)
    empty_f = np.empty(0)
    for i in numba.prange(n):
        x = pos[i, 0]
        y = pos[i, 1]
        z = pos[i, 2]
        S = max(1.5 * H_guess[i], 1.0001 * H_min)
        while True:
            cnt = _gather(x, y, z, S, pos, cell, lo, ncell, order, start, empty_i, empty_f, False)
            idx = np.empty(cnt, dtype=np.int64)
            dist = np.empty(cnt)
            _gather(x, y, z, S, pos, cell, lo, ncell, order, start, idx, dist, True)
            ones = np.ones(cnt)
            val, _ = _neighbour_count(dist, ones, cnt, S, kid, norm)
            if val >= target or cnt >= n:
                break
            S *= 1.6
        # bracket [a, b] with count(a) < target <= count(b); Newton steps safeguarded by bisection
        a = 0.0
        b = S
        H = min(max(H_guess[i], 1e-3 * S), S)
        for _ in range(100):
            val, dval = _neighbour_count(dist, ones, cnt, H, kid, norm)
            fval = val - target
            if fval < 0.0:
                a = H
            else:
                b = H
            if dval > 0.0:
                Hn = H - fval / dval
            else:
                Hn = 0.5 * (a + b)
            if Hn <= a or Hn >= b:
                Hn = 0.5 * (a + b)
            if abs(Hn - H) < tol * H:
                H = Hn
                break
            H = Hn
        clamped = H < H_min
        if clamped:
            H = H_min
        sm, smq = _kernel_sums(dist, mass[idx], cnt, H, kid)
        h3 = H * H * H
        rho = sm * norm / h3
        drho = -(3.0 * sm + smq) * norm / (h3 * H)
        H_out[i] = H
        rho_out[i] = rho
        clamped_out[i] = clamped
        if clamped:
            omega_out[i] = 1.0
        else:
            om = 1.0 + H / (3.0 * rho) * drho
            omega_out[i] = om if om > 0.1 else 0.1


@dataclass
class DensityState:
    """SPH state of the gas after a density solve (internal units).

    Attributes
    ----------
    supports : numpy.ndarray, shape (N,), pc
        Kernel support H = gamma_k h.
    smoothing_lengths : numpy.ndarray, shape (N,), pc
        SWIFT's h = H / gamma_k.
    densities : numpy.ndarray, shape (N,), Msun/pc^3
    omegas : numpy.ndarray, shape (N,)
        The grad-h factor Omega (1 for clamped particles).
    at_h_min : numpy.ndarray of bool, shape (N,)
        Whether h was clamped at h_min.
    """

    supports: np.ndarray
    smoothing_lengths: np.ndarray
    densities: np.ndarray
    omegas: np.ndarray
    at_h_min: np.ndarray


def _grid_cell(pos, H):
    extent = float(np.max(np.ptp(pos, axis=0))) if len(pos) > 1 else 1.0
    cell = max(0.5 * float(np.median(H)), extent / _MAX_CELLS_PER_DIM, 1e-6)
    return cell


def solve_density(pos, mass, *, h_min=0.0, eta=DEFAULT_ETA, kernel="wendland_c2", h_guess=None,
                  tolerance=1e-6):
    """Solve SWIFT's h-rho condition for every gas particle, with h clamped at ``h_min``.

    Parameters
    ----------
    pos : numpy.ndarray, shape (N, 3), pc
    mass : numpy.ndarray, shape (N,), Msun
    h_min : float, pc
        Minimum smoothing length (SWIFT's h, not the support).
    eta : float
        Resolution eta (1.2348 gives 57.3 neighbours for Wendland C2).
    kernel : str
        SPH kernel name (:func:`snapcheck.sph.kernels.get_kernel`).
    h_guess : numpy.ndarray, shape (N,), pc, optional
        Starting smoothing lengths (the previous step's), which make the solve fast.
    tolerance : float
        Relative tolerance on h.

    Returns
    -------
    DensityState
    """
    k = get_kernel(kernel)
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    mass = np.ascontiguousarray(mass, dtype=np.float64)
    n = len(pos)
    if n == 0:
        z = np.zeros(0)
        return DensityState(z, z, z, z, np.zeros(0, bool))
    if h_min < 0:
        raise InvalidParameterError("h_min", h_min, "must be >= 0")
    target = (k.gamma_k * eta) ** 3
    if h_guess is None:
        extent = float(np.max(np.ptp(pos, axis=0))) if n > 1 else 1.0
        H_guess = np.full(n, max(extent, 1e-3) * (target / n) ** (1 / 3))
    else:
        H_guess = np.ascontiguousarray(k.support(h_guess), dtype=np.float64)
    cell = _grid_cell(pos, H_guess)
    lo, ncell, order, start = _build_grid(pos, cell)
    H = np.empty(n)
    rho = np.empty(n)
    omega = np.empty(n)
    clamped = np.empty(n, dtype=np.bool_)
    _solve_h_rho(pos, mass, H_guess, float(k.gamma_k * h_min), float(target), k.kernel_id, float(k.norm),
                 float(tolerance), cell, lo, ncell, order, start, H, rho, omega, clamped)
    return DensityState(H, H / k.gamma_k, rho, omega, clamped)


# ---------------------------------------------------------------------------------------------
# forces


@numba.njit(cache=True, inline="always")
def _eos(rho, cs2, rho_c, gamma_b):
    """Pressure and sound speed of the barotropic equation of state."""
    if rho_c <= 0.0:
        return cs2 * rho, np.sqrt(cs2)
    s = (rho / rho_c) ** (gamma_b - 1.0)
    return cs2 * rho * (1.0 + s), np.sqrt(cs2 * (1.0 + gamma_b * s))


@numba.njit(cache=True)
def _forces(pos, vel, mass, H, rho, omega, kid, norm, cs2, rho_c, gamma_b, alpha, beta,
            cell, lo, ncell, order, start, acc, vsig):
    n = pos.shape[0]
    P = np.empty(n)
    c = np.empty(n)
    for i in range(n):
        P[i], c[i] = _eos(rho[i], cs2, rho_c, gamma_b)
        vsig[i] = 2.0 * c[i]
        acc[i, 0] = 0.0
        acc[i, 1] = 0.0
        acc[i, 2] = 0.0
    maxcnt = 64
    idx = np.empty(maxcnt, dtype=np.int64)
    dist = np.empty(maxcnt)
    for i in range(n):
        Hi = H[i]
        cnt = _gather(pos[i, 0], pos[i, 1], pos[i, 2], Hi, pos, cell, lo, ncell, order, start, idx, dist, False)
        if cnt > maxcnt:
            maxcnt = 2 * cnt
            idx = np.empty(maxcnt, dtype=np.int64)
            dist = np.empty(maxcnt)
        _gather(pos[i, 0], pos[i, 1], pos[i, 2], Hi, pos, cell, lo, ncell, order, start, idx, dist, True)
        Ki = P[i] / (omega[i] * rho[i] * rho[i])
        h4 = Hi * Hi * Hi * Hi
        for k in range(cnt):
            j = idx[k]
            r = dist[k]
            if j == i or r == 0.0:
                continue
            q = r / Hi
            _, df = shape_and_dq(kid, q)
            dwdr = norm * df / h4  # dW/dr (r, H_i) < 0
            dx = pos[i, 0] - pos[j, 0]
            dy = pos[i, 1] - pos[j, 1]
            dz = pos[i, 2] - pos[j, 2]
            g = dwdr / r  # grad_i W_ij(h_i) = g * (x_i - x_j)
            # viscosity (half of the symmetrised kernel gradient comes from this side)
            w = ((vel[i, 0] - vel[j, 0]) * dx + (vel[i, 1] - vel[j, 1]) * dy
                 + (vel[i, 2] - vel[j, 2]) * dz) / r
            visc = 0.0
            if w < 0.0:
                vs = c[i] + c[j] - beta * w
                visc = -alpha * vs * w / (rho[i] + rho[j])  # Pi_ij = -alpha v_sig w / (2 rho_ij)
                if vs > vsig[i]:
                    vsig[i] = vs
                if vs > vsig[j]:
                    vsig[j] = vs
            term = (Ki + 0.5 * visc) * g
            fx = term * dx
            fy = term * dy
            fz = term * dz
            acc[i, 0] -= mass[j] * fx
            acc[i, 1] -= mass[j] * fy
            acc[i, 2] -= mass[j] * fz
            acc[j, 0] += mass[i] * fx
            acc[j, 1] += mass[i] * fy
            acc[j, 2] += mass[i] * fz


def hydro_accelerations(pos, vel, mass, state, eos, *, kernel="wendland_c2", alpha=1.0, beta=3.0):
    """SPH pressure and viscosity accelerations of the gas (grad-h form, see module notes).

    Parameters
    ----------
    pos, vel : numpy.ndarray, shape (N, 3), pc and pc/Myr
    mass : numpy.ndarray, shape (N,), Msun
    state : DensityState
        From :func:`solve_density` at these positions.
    eos : EquationOfState
    kernel : str
        The SPH kernel used for the density.
    alpha, beta : float
        Artificial viscosity parameters (alpha = 0 switches it off, e.g. for energy tests).

    Returns
    -------
    acc : numpy.ndarray, shape (N, 3), pc / Myr^2
    vsig : numpy.ndarray, shape (N,), pc / Myr
        Maximum signal velocity over each particle's neighbours (for the Courant condition).
    """
    k = get_kernel(kernel)
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    vel = np.ascontiguousarray(vel, dtype=np.float64)
    n = len(pos)
    acc = np.zeros((n, 3))
    vsig = np.zeros(n)
    if n == 0:
        return acc, vsig
    cell = _grid_cell(pos, state.supports)
    lo, ncell, order, start = _build_grid(pos, cell)
    _forces(pos, vel, np.ascontiguousarray(mass, dtype=np.float64), state.supports, state.densities,
            state.omegas, k.kernel_id, float(k.norm), float(eos.cs2), float(eos.rho_c),
            float(eos.gamma_b), float(alpha), float(beta), cell, lo, ncell, order, start, acc, vsig)
    return acc, vsig


def thermal_energy(mass, rho, eos):
    """Total 'internal' energy of barotropic gas, sum_i m_i u(rho_i), Msun pc^2 / Myr^2.

    For a barotropic gas ``du = P / rho^2 drho``, so ``u = c_s^2 ln(rho)`` plus, above
    ``rho_c``, ``c_s^2 (rho/rho_c)^(gamma_b - 1) / (gamma_b - 1)``: the energy that, added to the
    kinetic and potential energies, is conserved by the inviscid equations of motion.
    """
    rho = np.asarray(rho, dtype=float)
    u = eos.cs2 * np.log(rho)
    if eos.rho_c > 0:
        u = u + eos.cs2 * (rho / eos.rho_c) ** (eos.gamma_b - 1.0) / (eos.gamma_b - 1.0)
    return float(np.sum(np.asarray(mass) * u))
