"""Kernel sums at given supports, rho_i = sum_j m_j W(r_ij, H_i) (private numba core)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ._kernel_core import shape
from ._tree import gather_ball

__all__ = ["kernel_sums"]


@njit(cache=True, parallel=True)
def kernel_sums(targets, H, tpos, tmass, start, end, left, lo, hi, periodic, box, kernel_id, norm, out_rho):
    """Density of the particles ``targets`` (tree-order indices) at their supports ``H`` (pc).

    ``out_rho`` (Msun/pc^3) gets norm / H^3 sum_j m_j f(r_ij / H), the particle itself included.
    """
    K = targets.shape[0]
    nblocks = (K + 63) // 64
    for blk in prange(nblocks):
        buf_r = np.empty(256)
        buf_m = np.empty(256)
        for t in range(blk * 64, min(K, (blk + 1) * 64)):
            i = targets[t]
            Ht = H[t]
            count, buf_r, buf_m = gather_ball(tpos[i, 0], tpos[i, 1], tpos[i, 2], Ht, tpos, tmass, start, end,
                                              left, lo, hi, periodic, box, buf_r, buf_m)
            inv_h = 1.0 / Ht
            s = 0.0
            for j in range(count):
                s += buf_m[j] * shape(kernel_id, math.sqrt(buf_r[j]) * inv_h)
            out_rho[t] = norm * s * inv_h * inv_h * inv_h
