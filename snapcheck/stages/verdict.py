"""Stage "verdict": the status ("ok", "flagged", "undetermined"), its reasons and one sentence.

No verdict without the evidence for it:

- **Too few gas particles.** An SPH density sums over ~N_ngb neighbours (57.3 for Wendland C2
  and eta = 1.2348). With fewer than :data:`MIN_GAS_NEIGHBOUR_MULTIPLE` x N_ngb gas particles in
  all, almost every kernel reaches the edge of the particle distribution (or the same particles
  through the periodic images), so no density measures local gas and nothing can be said about
  the runaway zone: the status is "undetermined". For Wendland C2 and eta = 1.2348 the minimum
  is ceil(3 x 57.27) = 172 particles.
- **Densities that did not converge.** When the density solve did not converge for some
  particles (``DensityResult.converged``), their recomputed n_H is not trustworthy. The verdict
  stands if it does not depend on them: flagged when the converged particles alone put at least
  the flag threshold (:data:`ZONE_FLAG_PARTICLES` particle masses) in the runaway zone, ok when
  even adding all non-converged mass stays below it. Otherwise (the threshold lies between the
  two) the status is "undetermined".
- **A moving mesh** (AREPO, ``info.hydro_method == "moving_mesh"``). There is no smoothing
  length and no h_min: a cell's density is its mass over its volume, and nothing holds it
  at a floor, so the runaway-collapse test of sec. 3.1 cannot fail and is not run as if it
  could. The status is "not_applicable" and the sentence states what was audited instead: the
  mesh analogue of the sec. 3.2 zones, with the cell radius (3 m / 4 pi rho)^(1/3) as l_smooth
  and the run's constant or adaptive softening as l_soft (the gas mass where the Newtonian Jeans
  length is below a cell, where the softened one is too and l_soft < r_cell, so fragmentation
  below a cell is possible, the analogue of zone D, and where it is suppressed), and the
  stellar clumps, which a mesh code can form as well.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..criteria import zones as crit_zones
from ..sph.kernels import get_kernel
from .text import fmt

__all__ = ["Verdict", "judge", "minimum_gas_particles", "ZONE_FLAG_PARTICLES", "MIN_GAS_NEIGHBOUR_MULTIPLE",
           "STATUSES"]

ZONE_FLAG_PARTICLES = 10
"""The verdict flags a run when the recomputed runaway-zone mass is at least this many particle masses."""
MIN_GAS_NEIGHBOUR_MULTIPLE = 3
"""Fewest gas particles for a verdict, in units of the kernel's neighbour number N_ngb (see the module notes)."""
STATUSES = ("ok", "flagged", "undetermined", "not_applicable")
"""``not_applicable``: the runaway-collapse criterion does not exist for the snapshot's hydro scheme (a
moving mesh); the sentence says which mesh analogues were evaluated."""


def minimum_gas_particles(kernel: str, eta: float) -> int:
    """ceil(MIN_GAS_NEIGHBOUR_MULTIPLE x N_ngb), N_ngb = (4 pi / 3) (gamma_k eta)^3 (SWIFT's definition).

    Examples
    --------
    >>> minimum_gas_particles("wendland_c2", 1.2348)
    172
    """
    n_ngb = 4.0 * math.pi / 3.0 * (get_kernel(kernel).gamma_k * float(eta)) ** 3
    return int(math.ceil(MIN_GAS_NEIGHBOUR_MULTIPLE * n_ngb))


@dataclass(frozen=True)
class Verdict:
    """Status, reasons for "undetermined", and the one-sentence verdict of a snapshot."""

    status: str
    sentence: str
    reasons: tuple = ()

    @property
    def flagged(self) -> bool:
        """Whether the gas in the runaway collapse zone crosses the flag threshold."""
        return self.status == "flagged"

    @property
    def undetermined(self) -> bool:
        """Whether the audit could not judge (too few particles, unconverged densities)."""
        return self.status == "undetermined"

    @property
    def not_applicable(self) -> bool:
        """Whether the paper's runaway-collapse test does not apply (a moving mesh)."""
        return self.status == "not_applicable"


def _reasons(gas, m_B: float, min_gas: int) -> list:
    out = []
    if gas.count < min_gas:
        out.append(f"only {gas.count} gas particle(s): an SPH density needs at least {min_gas} "
                   f"({MIN_GAS_NEIGHBOUR_MULTIPLE} x the kernel's neighbour number)")
    threshold = ZONE_FLAG_PARTICLES * m_B
    converged_zone = gas.zone_mass_Msun("recomputed") - gas.nonconverged_zone_mass_Msun
    if gas.nonconverged_count and converged_zone < threshold <= converged_zone + gas.nonconverged_mass_Msun:
        out.append(f"the density solve did not converge for {gas.nonconverged_count} of {gas.count} particles "
                   f"({fmt(gas.nonconverged_mass_Msun, 'Msun')}, "
                   f"{fmt(100 * gas.nonconverged_mass_Msun / gas.mass_Msun, '%')} of the gas mass), enough to "
                   f"change whether the runaway zone holds the {fmt(threshold, 'Msun')} that flags a run")
    return out


def judge(info, gas, clumps, recs, *, min_gas: int | None = None) -> Verdict:
    """The status and verdict sentence of one snapshot.

    Parameters
    ----------
    info : SnapshotInfo
    gas : GasPartials
        Combined over all the snapshot's particles.
    clumps : ClumpResult
    recs : Recommendations
    min_gas : int, optional
        Fewest gas particles for a verdict; default :func:`minimum_gas_particles` of the run's kernel and eta.
    """
    res = info.resolution
    m_B = info.particle_mass_Msun
    if getattr(info, "hydro_method", "sph") == "moving_mesh":
        return _moving_mesh(info, gas, clumps)
    if min_gas is None:
        min_gas = minimum_gas_particles(res.kernel, res.eta)
    reasons = _reasons(gas, m_B, min_gas)
    if reasons:
        return Verdict("undetermined", "The audit cannot judge this snapshot: " + "; ".join(reasons) + ".",
                       tuple(reasons))
    m_rec, m_stored = gas.zone_mass_Msun("recomputed"), gas.zone_mass_Msun("stored")
    if m_rec - gas.nonconverged_zone_mass_Msun >= ZONE_FLAG_PARTICLES * m_B:
        tail = recs.for_status("flagged").verdict_clause()  # the one recommendation, in the code's own parameter
        return Verdict("flagged", f"h_min is too large for this run: {fmt(m_rec, 'Msun')} of gas is in the runaway "
                       f"collapse zone (recomputed densities; {fmt(m_stored, 'Msun')} with the stored ones){tail}.")
    h_min_pc = info.h_min_pc
    nH_hmin = float(crit_zones.nH_at_h_min(res, X_H=info.X_H).to_value("cm**-3"))
    where = f"n_H,hmin = {fmt(nH_hmin, 'cm^-3')}" if math.isfinite(nH_hmin) else "no minimum smoothing length"
    msg = (f"No significant gas mass is in the runaway collapse zone (h_min = {fmt(h_min_pc, 'pc')}, {where}): "
           "h_min is small enough for this run")
    n_out = clumps.counts.get("count_outside_centre", 0)
    if n_out:
        msg += f"; {n_out} stellar clump(s) outside the centre need another explanation"
    return Verdict("ok", msg + ".")


def _moving_mesh(info, gas, clumps) -> Verdict:
    """The "not_applicable" verdict of a moving-mesh snapshot, with the mesh analogues it was audited for."""
    res = info.resolution
    table = gas.zone_table().set_index("zone")["mass_stored_Msun"]
    total = gas.mass_Msun if gas.mass_Msun > 0 else float("nan")

    def part(zone: str) -> str:
        m = float(table.get(zone, 0.0))
        return f"{fmt(m, 'Msun')} ({fmt(100 * m / total, '%')})"

    soft = (f"adaptive softening (l_soft follows the cells, floor eps = {fmt(float(res.softening.v), 'pc')})"
            if res.softening_mode == "adaptive" else f"constant softening eps = {fmt(float(res.softening.v), 'pc')}")
    msg = (f"Moving mesh ({info.code}): the runaway-collapse test does not apply (no smoothing length and no h_min; a "
           f"cell's density is its mass over its volume). Mesh analogue of the sec. 3.2 zones, with the cell radius as "
           f"l_smooth and {soft}: {part('unresolved_stable')} of the gas is unresolved but stable "
           f"(lambda_J,N < r_cell < lambda_J,s), {part('subkernel_induced')} could fragment below a cell "
           f"(lambda_J,s < r_cell, l_soft < r_cell), {part('subkernel_suppressed')} has that fragmentation suppressed "
           f"(l_soft >= r_cell)")
    counts = clumps.counts
    if counts.get("count", 0):
        msg += (f"; {counts['count']} stellar clump(s), {counts.get('count_outside_centre', 0)} outside the centre "
                "(the clump criteria apply to any code)")
    return Verdict("not_applicable", msg + ".")
