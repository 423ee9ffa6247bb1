"""Stage "density": every gas density recomputed as if h_min were ``h_min_recompute`` (sec. 4).

The stage owns the rules every path applies to the recomputed densities: n_H from the snapshot's
X_H (:func:`recomputed_nH`), quick mode's merge (the particles not at h_min keep their stored n_H:
:func:`density_solve`) and the notes that say so. The in-memory audit runs :func:`recompute` on all
particles; each chunk of a chunked audit solves its own particles and calls :func:`density_solve`.

:func:`density_notes` says what the solve used (the snapshot's ``density_definition``: kernel,
N_ngb, how neighbours are counted, each with its source), and, in memory, how well a kernel sum at
the stored smoothing lengths reproduces the stored densities (:func:`fixed_h_agreement`): the best
agreement any recomputation can reach on a mid-step output. A moving mesh (AREPO) is not
recomputed (:data:`MOVING_MESH_NOTE`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import unyt

from ..errors import SnapcheckError
from ..sph import get_kernel, kernel_density, recompute_density
from ..units import DEFAULT_DENSITY_TOLERANCE, density_to_nH
from .read import GasColumns

__all__ = ["DensitySolve", "recompute", "density_solve", "recomputed_nH", "stage_notes", "density_notes",
           "fixed_h_agreement", "fixed_h_note", "QUICK_NOTE", "MOVING_MESH_NOTE"]

QUICK_NOTE = ("quick mode: densities recomputed only for the particles at h_min (exact for a gather SPH density: "
              "the others keep their stored values)")

MOVING_MESH_NOTE = ("moving mesh: no density recomputation. A cell's density is its mass over its Voronoi volume, "
                    "with no smoothing length and no h_min to lower, so the 'recomputed' densities are the stored "
                    "ones (density ratio 1 by construction) and the runaway-collapse test of sec. 3.1 does not apply")

FIXED_H_SAMPLE = 10_000
"""At most this many gas particles (every k-th) enter the fixed-h consistency check."""

FIXED_H_MAX_GAS = 2_000_000
"""Above this many gas particles the check is not made: its kernel sums need a tree over all of them, on
top of the solve's (about 100 MB at this size), which a large in-memory audit should not pay."""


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
    spec = getattr(snap, "density_definition", None)
    if spec is not None and not spec.recompute:  # a moving mesh: the cells' densities are the only ones
        return DensitySolve(gas.nH_stored.copy(), np.ones(len(gas), bool), bool(quick))
    if quick and not gas.at_h_min.any():  # nothing is held at h_min: nothing can change
        return DensitySolve(gas.nH_stored.copy(), np.ones(len(gas), bool), True)
    kwargs = {"h_min": unyt.unyt_quantity(h_min_recompute_pc, "pc"), "workers": workers, "progress": False,
              "tolerance": tolerance}
    if quick:
        kwargs["particles"] = "at_h_min"
    dres = recompute_density(snap, **kwargs)
    return density_solve(gas, dres.densities.to_value("Msun/pc**3"), dres.converged, dres.recomputed, X_H=X_H,
                         quick=quick)


def density_notes(snap, *, fixed_h: bool = True) -> tuple:
    """The notes that say what the density solve used and how far it can agree with the stored densities.

    Parameters
    ----------
    snap : Snapshot
    fixed_h : bool
        Also measure :func:`fixed_h_agreement` (the in-memory audit; a chunked one does not read
        every particle in one place).

    Returns
    -------
    tuple of str
        ``"density recomputation: kernel ..., N_ngb = ... (source), counted ...; eta = ..."`` and the
        fixed-h note; :data:`MOVING_MESH_NOTE` alone for a moving mesh; () for a snapshot-like object
        without a ``density_definition``.
    """
    try:
        spec = getattr(snap, "density_definition", None)
    except SnapcheckError:
        return ()
    if spec is None:
        return ()
    if not spec.recompute:
        return (MOVING_MESH_NOTE,)
    notes = (f"density recomputation: {spec.describe()}",)
    fixed = fixed_h_agreement(snap, spec) if fixed_h else None
    return notes + ((fixed_h_note(fixed),) if fixed is not None else ())


def fixed_h_agreement(snap, spec) -> dict | None:
    """|rho_sum / rho_stored - 1| for a kernel sum at the stored smoothing lengths (every k-th particle).

    At an output where every particle's density and h are fresh (t = 0, or a code that
    recomputes them all for the output), this is float32 rounding, ~1e-7. A mid-step output
    (Gadget-2, GIZMO, SWIFT between full steps) stores the predicted (drifted) density and h of
    the inactive particles, which a kernel sum over the drifted positions does not reproduce:
    that difference bounds how far any recomputation can agree with the stored densities, and
    is not the effect of h_min.

    Returns
    -------
    dict or None
        ``median``, ``p99``, ``max`` of the relative difference and ``count``; None when it cannot be
        measured (no stored densities or smoothing lengths, a kernel support above half a periodic box,
        more than :data:`FIXED_H_MAX_GAS` gas particles).
    """
    if spec is None:
        return None
    gas = snap.gas
    names = set(getattr(gas, "field_names", ()))
    derived = getattr(gas, "derived", {})
    if not {"densities", "smoothing_lengths"} <= names or "densities" in derived or len(gas) == 0:
        return None
    if "smoothing_lengths" in derived and "kernel_support" in derived:  # a derived support (a mesh): no stored h
        return None
    n = len(gas)
    if n > FIXED_H_MAX_GAS:
        return None
    step = max(1, -(-n // FIXED_H_SAMPLE))
    sample = np.arange(0, n, step)
    box = snap.boxsize if getattr(snap, "periodic", False) else None
    if "kernel_support" in names and "kernel_support" not in derived:  # the stored support, in the kernel used
        h = gas.kernel_support / get_kernel(spec.kernel).gamma_k
    else:
        h = gas.smoothing_lengths
    try:
        rho = kernel_density(gas.coordinates, gas.masses, h, kernel=spec.kernel, boxsize=box,
                             particles=sample).to_value("Msun/pc**3")[sample]
    except SnapcheckError:
        return None
    stored = gas.densities.to_value("Msun/pc**3")[sample]
    with np.errstate(divide="ignore", invalid="ignore"):
        dev = np.abs(rho / stored - 1.0)
    dev = dev[np.isfinite(dev)]
    if dev.size == 0:
        return None
    return {"median": float(np.median(dev)), "p99": float(np.percentile(dev, 99)), "max": float(dev.max()),
            "count": int(dev.size)}


def fixed_h_note(fixed: dict) -> str:
    """The note saying how far a fixed-h check agrees on this output, and what that means."""
    head = (f"consistency at the stored smoothing lengths: a kernel sum reproduces the stored densities to median "
            f"{fixed['median']:.2g}, p99 {fixed['p99']:.2g}, max {fixed['max']:.2g} ({fixed['count']} particles)")
    if fixed["p99"] <= 1e-5:
        return head + ": every stored density and h is fresh (float32 precision)"
    return (head + ": this is a mid-step output, whose inactive particles carry drifted densities and smoothing "
            "lengths, so recomputed and stored densities cannot agree better than this; density ratios within "
            "about that of 1 are drift, not the effect of h_min")
