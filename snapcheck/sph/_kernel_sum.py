"""Kernel sums at given supports, rho_i = sum_j m_j W(r_ij, H_i) (private numba core)."""

from __future__ import annotations

import numpy as np
from numba import njit

from ._kernel_core import mass_and_count_sums
from ._solve import FIRST_CAPACITY, FIRST_LEAVES, own_ball
from ._tree import LEAF_ROWS

__all__ = ["kernel_sums", "TARGET_CHUNK"]

TARGET_CHUNK = 256
"""Targets per work item of :func:`kernel_sums` on threads."""


@njit(cache=True, nogil=True)
def kernel_sums(t0, t1, targets, H, tpos, tmass, start, end, left, lo, hi, periodic, box, kernel_id, norm, out_rho):
    """Density of the particles ``targets[t0:t1]`` (tree-order indices) at their supports ``H`` (pc).

    ``out_rho`` (Msun/pc^3) gets norm / H^3 sum_j m_j f(r_ij / H), the particle itself included.
    Each ball is gathered as the h-rho solve gathers a particle's own ball
    (:func:`snapcheck.sph._solve.own_ball`) and summed with the solve's final density sum: the same
    candidates, order and arithmetic as a solved particle's density at the same support, and no
    second tree walk to compile.
    """
    lbox = np.empty((LEAF_ROWS, FIRST_LEAVES))
    lrange = np.empty((FIRST_LEAVES, 3), np.int64)
    sel = np.empty(FIRST_LEAVES, np.int64)
    buf_r = np.empty(FIRST_CAPACITY)
    buf_m = np.empty(FIRST_CAPACITY)
    for t in range(t0, t1):
        i = targets[t]
        Ht = H[t]
        count, lbox, lrange, buf_r, buf_m, sel = own_ball(tpos[i, 0], tpos[i, 1], tpos[i, 2], Ht, tpos, tmass, start,
                                                          end, left, lo, hi, periodic, box, lbox, lrange, buf_r,
                                                          buf_m, sel)
        inv_h = 1.0 / Ht
        rho_sum, _ = mass_and_count_sums(count, buf_r, buf_m, inv_h, kernel_id)
        out_rho[t] = norm * rho_sum * inv_h * inv_h * inv_h
