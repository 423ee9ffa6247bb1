"""Kernel sums at given supports, rho_i = sum_j m_j W(r_ij, H_i) (private numba core)."""

from __future__ import annotations

import numpy as np
from numba import njit

from ._kernel_core import kernel_sum
from ._tree import gather_box_growing

__all__ = ["kernel_sums", "TARGET_CHUNK"]

TARGET_CHUNK = 256
"""Targets per work item of :func:`kernel_sums` on threads."""
_FIRST_CAPACITY = 256


@njit(cache=True, nogil=True)
def kernel_sums(t0, t1, targets, H, tpos, tmass, start, end, left, lo, hi, periodic, box, kernel_id, norm, out_rho):
    """Density of the particles ``targets[t0:t1]`` (tree-order indices) at their supports ``H`` (pc).

    ``out_rho`` (Msun/pc^3) gets norm / H^3 sum_j m_j f(r_ij / H), the particle itself included.
    """
    gx = np.empty(_FIRST_CAPACITY)
    gy = np.empty(_FIRST_CAPACITY)
    gz = np.empty(_FIRST_CAPACITY)
    gm = np.empty(_FIRST_CAPACITY)
    r = np.empty(_FIRST_CAPACITY)
    for t in range(t0, t1):
        i = targets[t]
        Ht = H[t]
        count, gx, gy, gz, gm = gather_box_growing(tpos[i, 0], tpos[i, 1], tpos[i, 2], 0.0, 0.0, 0.0, Ht, tpos,
                                                   tmass, start, end, left, lo, hi, periodic, box, gx, gy, gz, gm)
        if r.shape[0] < count:
            r = np.empty(gx.shape[0])
        for j in range(count):
            r[j] = np.sqrt(gx[j] * gx[j] + gy[j] * gy[j] + gz[j] * gz[j])
        inv_h = 1.0 / Ht
        s, _ = kernel_sum(count, r, gm, inv_h, kernel_id, True)
        out_rho[t] = norm * s * inv_h * inv_h * inv_h
