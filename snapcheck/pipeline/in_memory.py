"""The in-memory runner: the gas stages on every particle at once (one chunk), for one snapshot.

The peer of the chunked runner (:func:`snapcheck.scale.runner.run_chunked`): it takes the same
:class:`~snapcheck.options.AuditOptions` and returns the same :class:`~snapcheck.stages.RunResult`,
plus the per-particle arrays only an in-memory run keeps.
"""

from __future__ import annotations

import numpy as np
import unyt

from ..io.rows import Rows
from ..scale.particles import ParticleFiles, gas_columns, save_rows
from ..sph import recompute_density
from ..stages import GasArrays, RunResult, read_gas, recompute
from ..stages.density import density_notes, density_solve, stage_notes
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
    if options.particles_dir is None:
        dens = recompute(snap, gas, h_min_recompute_pc=options.h_min_recompute_pc, X_H=info.X_H,
                         workers=options.workers, quick=options.quick, tolerance=options.density_tolerance)
    else:
        dens, dres = _recompute_keeping_h(snap, gas, info, options)
    clock.done("density")
    partials = chunk_partials(info, gas, dens, options.condition_ii)
    cat = options.halo_catalogue
    haloes = None if cat is None else chunk_halo_partials(info, gas, dens, gas_labels(snap, cat), len(cat),
                                                          options.condition_ii)
    files = None
    if options.particles_dir is not None:  # the per-particle files, as one chunk of every row
        files = ParticleFiles(snap, options.particles_dir)
        rows = Rows.every(snap.gas.counts_per_file).file_rows()
        rho = dres.densities.to_value("Msun/pc**3")
        if options.quick:  # the particles not solved have no recomputed density, as in a chunk
            rho = np.where(dres.recomputed, rho, np.nan)
        save_rows(files.pieces, files.name(0), rows, gas_columns(snap, info, options, gas, dens.nH_recomputed, rho,
                                                                 dres.smoothing_lengths.to_value("pc")))
    clock.done("zones")
    arrays = GasArrays(gas.masses, gas.nH_stored, dens.nH_recomputed, gas.temperatures, gas.at_h_min)
    notes = (*density_notes(snap), *stage_notes(options.quick, partials.nonconverged_count))
    return RunResult(info=info, partials=partials, notes=notes, arrays=arrays, haloes=haloes, particle_files=files,
                     particle_chunks=(0,))


def _recompute_keeping_h(snap, gas, info, options):
    """Stage "density" as :func:`snapcheck.stages.recompute` does it, keeping the solve's densities and h for the files."""
    kwargs = {"h_min": unyt.unyt_quantity(options.h_min_recompute_pc, "pc"), "workers": options.workers,
              "progress": False, "tolerance": options.density_tolerance}
    if options.quick:
        kwargs["particles"] = "at_h_min"
    dres = recompute_density(snap, **kwargs)
    dens = density_solve(gas, dres.densities.to_value("Msun/pc**3"), dres.converged, dres.recomputed, X_H=info.X_H,
                         quick=options.quick)
    return dens, dres
