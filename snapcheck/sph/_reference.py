"""Brute-force "reference" density backend: every pair, a bracketed root per particle (tests only).

O(N) memory and O(N^2) time: the ground truth that the numba backend is tested against on small
sets. It solves the same equation as :mod:`snapcheck.sph._solve` (see there) with
:func:`scipy.optimize.brentq` on the full, exact distance list of each particle, and uses the same
conventions for clamps and the cases without a root.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from ..geometry import offsets

__all__ = ["density_reference"]


def density_reference(inputs, kernel, n_ngb, mass_weighted, H_min, H_max, box, tol, workers, progress):
    """Solve every target particle by brute force; same signature as the numba backend.

    ``inputs`` holds ``"pos"`` (float64 (N, 3), pc), ``"mass"`` (float64 (N,), Msun) and
    ``"guess"`` (starting supports of the targets, pc, or None; unused here) and ``"targets"`` (the
    indices to solve, int64; None for every particle).

    Returns
    -------
    dict of numpy arrays for ``targets``: ``H``, ``rho``, ``ngb``, ``iterations``, ``converged``,
    ``at_h_min``, ``at_h_max``.
    """
    del workers, progress  # a brute-force solve needs no starting point
    pos, mass, targets = inputs.pop("pos"), inputs.pop("mass"), inputs.pop("targets")
    if targets is None:
        targets = np.arange(pos.shape[0])
    K = targets.shape[0]
    out = {
        "H": np.empty(K), "rho": np.empty(K), "ngb": np.empty(K),
        "iterations": np.zeros(K, np.int16), "converged": np.ones(K, bool),
        "at_h_min": np.zeros(K, bool), "at_h_max": np.zeros(K, bool),
    }
    T = n_ngb / (4.0 * math.pi / 3.0 * kernel.norm)
    cap = math.inf if box is None else 0.5 * float(np.min(box)) * (1.0 - 1e-12)
    cap = min(cap, H_max)
    for t, i in enumerate(targets):
        d = offsets(pos, pos[i], box)
        r = np.sqrt(np.einsum("ij,ij->i", d, d))
        w = mass / mass[i] if mass_weighted else np.ones_like(mass)

        def g(H, r=r, w=w):
            return float(np.sum(w * kernel.shape(np.minimum(r / H, 1.0)))) - T

        if np.isfinite(cap) and g(cap) < 0.0:
            H = cap
            if cap >= H_max:
                out["at_h_max"][t] = True
            else:
                out["converged"][t] = False
        elif H_min > 0.0 and g(H_min) >= 0.0:
            H = H_min
            out["at_h_min"][t] = True
        elif float(np.sum(w[r == 0.0])) * float(kernel.shape(0.0)) >= T:
            positive = r[r > 0.0]
            H = float(positive.min()) if positive.size else cap
            out["converged"][t] = False
        else:
            hi = cap if np.isfinite(cap) else 2.0 * float(r.max()) + 1.0
            if g(hi) < 0.0:  # open box with too few particles in total
                H = hi
                out["converged"][t] = False
            else:
                lo = H_min if H_min > 0.0 else 0.5 * float(r[r > 0.0].min())
                H, info = brentq(g, lo, hi, xtol=1e-14 * hi, rtol=1e-13, full_output=True)
                out["iterations"][t] = info.iterations
        f = kernel.shape(np.minimum(r / H, 1.0))
        out["H"][t] = H
        out["rho"][t] = kernel.norm * float(np.sum(mass * f)) / H**3
        out["ngb"][t] = 4.0 * math.pi / 3.0 * kernel.norm * float(np.sum(w * f))
    return out
