"""Stage "density": every gas density recomputed as if h_min were ``h_min_recompute`` (sec. 4)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import unyt

from .read import GasColumns

__all__ = ["DensitySolve", "recompute", "DEFAULT_TOLERANCE"]

DEFAULT_TOLERANCE = 1e-10
"""Relative tolerance of the audit's h-rho solve, in memory and per chunk: tight enough that a chunked
audit equals the in-memory one to rounding (SWIFT's own is 1e-4; docs/scale.md, "Auditing a large snapshot")."""

QUICK_NOTE = ("quick mode: densities recomputed only for the particles at h_min (exact for a gather SPH density: "
              "the others keep their stored values)")


@dataclass(frozen=True)
class DensitySolve:
    """Recomputed n_H [cm^-3] per particle, and whether each particle's h-rho solve converged.

    ``converged`` is True for particles that were not recomputed (quick mode keeps their stored n_H).
    """

    nH_recomputed: np.ndarray = field(repr=False)
    converged: np.ndarray = field(repr=False)
    quick: bool = False
    notes: tuple = ()

    @property
    def nonconverged_count(self) -> int:
        """Particles whose h-rho solve did not converge."""
        return int(self.converged.size - np.count_nonzero(self.converged))


def recompute(snap, gas: GasColumns, *, h_min_recompute_pc: float, workers=None, quick: bool = False,
              tolerance: float = DEFAULT_TOLERANCE) -> DensitySolve:
    """Recompute the gas densities of ``snap`` with :func:`snapcheck.sph.recompute_density`.

    Parameters
    ----------
    snap : Snapshot
    gas : GasColumns
        From stage "read" (its stored n_H and at-h_min mask fill the particles quick mode skips).
    h_min_recompute_pc : float
        Minimum smoothing length of the recomputation [pc, SWIFT's h]; the paper's test is 0.
    workers : int, optional
    quick : bool
        Solve only the particles at h_min (``particles="at_h_min"``).
    tolerance : float
        Relative tolerance of the h solve (default :data:`DEFAULT_TOLERANCE` = 1e-10; SWIFT's is 1e-4).
    """
    from ..sph import recompute_density

    notes = (QUICK_NOTE,) if quick else ()
    if quick and not gas.at_h_min.any():  # nothing is held at h_min: nothing can change
        return DensitySolve(gas.nH_stored.copy(), np.ones(len(gas), bool), True, notes)
    kwargs = {"h_min": unyt.unyt_quantity(h_min_recompute_pc, "pc"), "workers": workers, "progress": False,
              "tolerance": tolerance}
    if quick:
        kwargs["particles"] = "at_h_min"
    dres = recompute_density(snap, **kwargs)
    nH = np.asarray(dres.nH.to_value("cm**-3"), dtype=np.float64)
    converged = np.asarray(dres.converged, bool)
    if quick:
        nH = np.where(np.isfinite(nH) & gas.at_h_min, nH, gas.nH_stored)
        converged = converged | ~np.asarray(dres.recomputed, bool)
    n_bad = int(converged.size - np.count_nonzero(converged))
    if n_bad:
        notes += (f"density recomputation: {n_bad} particles did not converge",)
    return DensitySolve(nH, converged, quick, notes)
