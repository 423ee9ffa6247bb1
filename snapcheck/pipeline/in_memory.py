"""The in-memory runner: the gas stages on every particle at once (one chunk), for one snapshot.

The peer of the chunked runner (:func:`snapcheck.scale.runner.run_chunked`): it takes the same
:class:`~snapcheck.options.AuditOptions` and returns the same :class:`~snapcheck.stages.RunResult`,
plus the per-particle arrays only an in-memory run keeps.
"""

from __future__ import annotations

from ..stages import GasArrays, RunResult, read_gas, recompute
from ..stages.density import stage_notes
from ..stages.gas import chunk_partials
from ..stages.haloes import chunk_halo_partials, gas_labels

__all__ = ["run_in_memory"]


def run_in_memory(snap, info, options, *, clock) -> RunResult:
    """Stages read, density and zones on all of ``snap``'s gas; ``clock.done(stage)`` after each.

    SWIFT's cell table is checked against the positions the audit reads anyway, so that the
    in-memory and chunked audits refuse the same files (:meth:`snapcheck.io.Snapshot.check_cells`).
    """
    gas = read_gas(snap.gas, info.h_min_pc, filename=info.filename)
    check_cells = getattr(snap, "check_cells", None)  # snapshots built in memory have no cell table
    for name in ("gas", "stars") if check_cells is not None else ():
        if snap.particle_counts.get(name):
            check_cells(name)
    clock.done("read")
    dens = recompute(snap, gas, h_min_recompute_pc=options.h_min_recompute_pc, X_H=info.X_H, workers=options.workers,
                     quick=options.quick, tolerance=options.density_tolerance)
    clock.done("density")
    partials = chunk_partials(info, gas, dens, options.condition_ii)
    cat = options.halo_catalogue
    haloes = None if cat is None else chunk_halo_partials(info, gas, dens, gas_labels(snap, cat), len(cat),
                                                          options.condition_ii)
    clock.done("zones")
    arrays = GasArrays(gas.masses, gas.nH_stored, dens.nH_recomputed, gas.temperatures, gas.at_h_min)
    return RunResult(info=info, partials=partials, notes=stage_notes(options.quick, partials.nonconverged_count),
                     arrays=arrays, haloes=haloes)
