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


MOVING_MESH_NOTE = ("moving mesh: no density recomputation. A cell's density is its mass over its Voronoi volume, "
                    "with no smoothing length and no h_min to lower, so the 'recomputed' densities are the stored "
                    "ones (density ratio 1 by construction) and the runaway-collapse test of sec. 3.1 does not apply")

FIXED_H_SAMPLE = 200_000
"""At most this many gas particles (every k-th) enter the fixed-h consistency check."""


@dataclass(frozen=True)
class DensitySolve:
    """Recomputed n_H [cm^-3] per particle, and whether each particle's h-rho solve converged.

    ``converged`` is True for particles that were not recomputed (quick mode keeps their stored n_H).
    ``fixed_h``: how well a kernel sum at the stored smoothing lengths reproduces the stored
    densities (``median``, ``p99``, ``max`` of |rho_sum / rho_stored - 1|, ``count``), the best
    agreement any recomputation can reach on this output; None when not measured.
    """

    nH_recomputed: np.ndarray = field(repr=False)
    converged: np.ndarray = field(repr=False)
    quick: bool = False
    notes: tuple = ()
    fixed_h: dict | None = None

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

    spec = getattr(snap, "density_definition", None)
    if spec is not None and not spec.recompute:
        return DensitySolve(gas.nH_stored.copy(), np.ones(len(gas), bool), quick, (MOVING_MESH_NOTE,))
    notes = (QUICK_NOTE,) if quick else ()
    if spec is not None:
        notes += (f"density recomputation: {spec.describe()}",)
    fixed = fixed_h_agreement(snap, spec)
    if fixed is not None:
        notes += (fixed_h_note(fixed),)
    if quick and not gas.at_h_min.any():  # nothing is held at h_min: nothing can change
        return DensitySolve(gas.nH_stored.copy(), np.ones(len(gas), bool), True, notes, fixed)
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
    return DensitySolve(nH, converged, quick, notes, fixed)


def fixed_h_agreement(snap, spec) -> dict | None:
    """|rho_sum / rho_stored - 1| for a kernel sum at the stored smoothing lengths (every k-th particle).

    At an output where every particle's density and h are fresh (t = 0, or a code that
    recomputes them all for the output), this is float32 rounding, ~1e-7. A mid-step output
    (Gadget-2, GIZMO, SWIFT between full steps) stores the predicted (drifted) density and h of
    the inactive particles, which a kernel sum over the drifted positions does not reproduce:
    that difference bounds how far any recomputation can agree with the stored densities, and
    is not the effect of h_min. Returns None when it cannot be measured (no stored densities or
    smoothing lengths, a kernel support above half a periodic box).
    """
    from ..errors import SnapcheckError
    from ..sph import get_kernel, kernel_density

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
