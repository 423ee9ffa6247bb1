"""Stage "density": every gas density recomputed as if h_min were ``h_min_recompute`` (sec. 4).

The stage owns the rules every path applies to the recomputed densities: n_H from the snapshot's
X_H (:func:`recomputed_nH`), quick mode's merge (the particles not at h_min keep their stored n_H:
:func:`density_solve`) and the notes that say so. The in-memory audit runs :func:`recompute` on all
particles; each chunk of a chunked audit solves its own particles and calls :func:`density_solve`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import unyt

from ..sph import recompute_density
from ..units import DEFAULT_DENSITY_TOLERANCE, density_to_nH
from .read import GasColumns

__all__ = ["DensitySolve", "recompute", "density_solve", "recomputed_nH", "stage_notes", "QUICK_NOTE"]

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

    @property
    def nonconverged_count(self) -> int:
        """Particles whose h-rho solve did not converge."""
        return int(self.converged.size - np.count_nonzero(self.converged))


def recomputed_nH(rho_Msun_pc3, X_H: float) -> np.ndarray:
    """n_H [cm^-3] = X_H rho / m_H of recomputed densities [Msun pc^-3] (Ploeckinger et al. 2023, sec. 2.1)."""
    return np.asarray(density_to_nH(unyt.unyt_array(rho_Msun_pc3, "Msun/pc**3"), X_H=X_H).to_value("cm**-3"),
                      dtype=np.float64)


def density_solve(gas: GasColumns, rho_Msun_pc3, converged, recomputed=None, *, X_H: float,
                  quick: bool) -> DensitySolve:
    """The stage's result from solved densities of the particles of ``gas`` (all of them, or one chunk's).

    ``recomputed``: which particles were solved (quick mode: those at h_min; None: all). In quick
    mode the others keep their stored n_H and count as converged.
    """
    nH = recomputed_nH(rho_Msun_pc3, X_H)
    converged = np.asarray(converged, bool)
    if quick:
        nH = np.where(np.isfinite(nH) & gas.at_h_min, nH, gas.nH_stored)
        if recomputed is not None:
            converged = converged | ~np.asarray(recomputed, bool)
    return DensitySolve(nH, converged, bool(quick))


def stage_notes(quick: bool, nonconverged: int) -> tuple:
    """The stage's notes for the report: quick mode, and the particles whose solve did not converge."""
    return ((QUICK_NOTE,) if quick else ()) + (
        (f"density recomputation: {nonconverged} particles did not converge",) if nonconverged else ())


def recompute(snap, gas: GasColumns, *, h_min_recompute_pc: float, X_H: float, workers=None, quick: bool = False,
              tolerance: float = DEFAULT_DENSITY_TOLERANCE) -> DensitySolve:
    """Recompute the gas densities of ``snap`` with :func:`snapcheck.sph.recompute_density` (in memory).

    Parameters
    ----------
    snap : Snapshot
    gas : GasColumns
        From stage "read" (its stored n_H and at-h_min mask fill the particles quick mode skips).
    h_min_recompute_pc : float
        Minimum smoothing length of the recomputation [pc, SWIFT's h]; the paper's test is 0.
    X_H : float
        The snapshot's hydrogen mass fraction (``SnapshotInfo.X_H``) for n_H.
    workers : int, optional
    quick : bool
        Solve only the particles at h_min (``particles="at_h_min"``).
    tolerance : float
        Relative tolerance of the h solve (default :data:`snapcheck.units.DEFAULT_DENSITY_TOLERANCE`).
    """
    if quick and not gas.at_h_min.any():  # nothing is held at h_min: nothing can change
        return DensitySolve(gas.nH_stored.copy(), np.ones(len(gas), bool), True)
    kwargs = {"h_min": unyt.unyt_quantity(h_min_recompute_pc, "pc"), "workers": workers, "progress": False,
              "tolerance": tolerance}
    if quick:
        kwargs["particles"] = "at_h_min"
    dres = recompute_density(snap, **kwargs)
    return density_solve(gas, dres.densities.to_value("Msun/pc**3"), dres.converged, dres.recomputed, X_H=X_H,
                         quick=quick)
