"""The real cosmological multi-file outputs, chunked: SWIFT (cells + virtual file), GADGET-4 (binning pass)."""

import numpy as np
import pytest
import unyt
from snapcheck_testing.scale import TIGHT, by_id, canonical_partition

from snapcheck.scale import chunked_density, chunked_fof, plan_chunks


def _density_matches(plan, snap):
    from snapcheck.sph import density, density_settings

    g = snap.gas
    ref = density(g.coordinates, g.masses, h_guess=g.smoothing_lengths, tolerance=TIGHT, **density_settings(snap))
    res = chunked_density(plan, tolerance=TIGHT)
    ids, H, rho = by_id(np.concatenate([r.particle_ids for r in res]), np.concatenate([r.kernel_support for r in res]),
                        np.concatenate([r.densities for r in res]))
    rids, rH, rrho = by_id(g.particle_ids.d, ref.kernel_support.to_value("pc"), ref.densities.to_value("Msun/pc**3"))
    assert np.array_equal(ids, rids)
    assert np.max(np.abs(H / rH - 1)) < 1e-12 and np.max(np.abs(rho / rrho - 1)) < 1e-12


def _fof_matches(plan, snap):
    from snapcheck.clumps import fof

    dm = snap.dark_matter
    ref = fof(dm.coordinates, plan.linking_length * unyt.pc, boxsize=snap.boxsize)
    groups, results = chunked_fof(plan, members=True)
    a = canonical_partition(dm.particle_ids.d, ref)
    b = canonical_partition(*groups.membership(results))
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert np.bincount(ref).max() > 20  # real haloes, not only singletons
    return groups


@pytest.mark.parametrize("relative,grid,source", [("swift_cosmo/snap_0003/snap_0003.hdf5", 2, "cells"),
                                                  ("gadget4_cosmo/snapdir_003/snapshot_003", 3, "binned")])
def test_cosmological_outputs_chunked(fixture_file, fixtures_dir, tmp_path, relative, grid, source):
    import snapcheck

    path = fixture_file(relative + ("" if relative.endswith(".hdf5") else ".0.hdf5"))
    if not relative.endswith(".hdf5"):
        path = fixtures_dir / relative
    snap = snapcheck.open(path)
    n = len(snap.dark_matter)
    l_pc = 0.2 * float(snap.boxsize[0].to_value("pc")) / n ** (1 / 3)  # b = 0.2
    plan = plan_chunks(path, "1GB", grid=grid, linking_length=l_pc, fof_type="dark_matter", bytes_per_particle=300,
                       scratch=str(tmp_path), cells_per_side=4)
    assert plan.table.source == source and len(plan.snapshot.files) == 2
    assert len(plan) == grid ** 3
    _density_matches(plan, snap)
    _fof_matches(plan, snap)
