"""Chunked SPH density == the in-memory solve of the whole snapshot, per particle."""

import numpy as np
import pytest
import unyt
from snapcheck_testing.scale import TIGHT, by_id

from snapcheck.scale import chunked_density, plan_chunks, solve_chunk


def compare(results, ref_ids, ref):
    ids = np.concatenate([r.particle_ids for r in results])
    H = np.concatenate([r.kernel_support for r in results])
    rho = np.concatenate([r.densities for r in results])
    ids, H, rho = by_id(ids, H, rho)
    rids, rH, rrho = by_id(ref_ids, ref.kernel_support.to_value("pc"), ref.densities.to_value("Msun/pc**3"))
    assert np.array_equal(ids, rids)  # every particle solved exactly once
    return np.abs(H / rH - 1), np.abs(rho / rrho - 1)


@pytest.fixture(scope="module")
def serial(swift_plan):
    return chunked_density(swift_plan, tolerance=TIGHT)


def test_chunked_equals_in_memory(serial, swift_plan, swift_reference):
    dH, drho = compare(serial, swift_reference["ids"], swift_reference["tight"])
    assert dH.max() < 1e-12 and drho.max() < 1e-12
    # exactly equal h for a good part of the particles (same neighbours, same Newton path)
    assert np.mean(dH == 0) > 0.3
    # the ghost layer of the stale sparse region was too thin: those particles were redone
    assert sum(r.redone for r in serial) > 0
    # a chunk without gas, and supports larger than a cell (1.25 kpc) and than a chunk (2.5 kpc)? the
    # sparse region's supports span more than one cell
    assert any(r.particle_ids.size == 0 for r in serial)
    cell = float(swift_plan.table.size.min())
    assert max(r.kernel_support.max(initial=0) for r in serial) > 0.5 * cell


def test_support_spanning_chunks_is_complete(serial, swift_plan, swift_reference):
    """Owned particles whose kernel reaches into other chunks (across faces and the periodic box)."""
    plan = swift_plan
    snap = swift_reference["snap"]
    pos = snap.gas.coordinates.to_value("pc")
    order = np.argsort(swift_reference["ids"])
    size = plan.table.size
    box = plan.box
    crossing = wrapping = 0
    for chunk, r in zip(plan.chunks, serial, strict=True):
        if r.particle_ids.size == 0:
            continue
        x = pos[order[np.searchsorted(swift_reference["ids"][order], r.particle_ids)]]
        lo = np.asarray(chunk.lo) * size
        hi = np.asarray(chunk.hi) * size
        H = r.kernel_support
        reach_lo = x - H[:, None] < lo
        reach_hi = x + H[:, None] > hi
        crossing += int(np.any(reach_lo | reach_hi, axis=1).sum())
        wrapping += int(np.any((x - H[:, None] < 0) | (x + H[:, None] > box), axis=1).sum())
    assert crossing > 1000 and wrapping > 100


def test_default_tolerance_agrees_to_the_tolerance(swift_plan, swift_reference):
    """At SWIFT's 1e-4 the solver's path depends on the tree leaves: agreement to the tolerance only."""
    from snapcheck.sph import density

    snap = swift_reference["snap"]
    g = snap.gas
    sub = [c for c in swift_plan.chunks if 0 < c.counts["gas"]][:6]
    res = [solve_chunk(swift_plan, c) for c in sub]
    ids = np.concatenate([r.particle_ids for r in res])
    ref = density(g.coordinates, g.masses, kernel=snap.kernel, eta=snap.eta, boxsize=snap.boxsize,
                  h_guess=g.smoothing_lengths, h_min=0 * unyt.pc)
    order = np.argsort(swift_reference["ids"])
    idx = order[np.searchsorted(swift_reference["ids"][order], ids)]
    dH = np.abs(np.concatenate([r.kernel_support for r in res]) / ref.kernel_support.to_value("pc")[idx] - 1)
    assert dH.max() < 2e-4  # within twice the h tolerance; how many differ at all depends on the solver


def test_gadget_binned_density(gadget_multi, tmp_path):
    import snapcheck
    from snapcheck.sph import density

    plan = plan_chunks(gadget_multi, "1GB", grid=3, linking_length=25.0, bytes_per_particle=300,
                       scratch=str(tmp_path), cells_per_side=6)
    res = chunked_density(plan, tolerance=TIGHT)
    snap = snapcheck.open(gadget_multi)
    g = snap.gas
    ref = density(g.coordinates, g.masses, kernel=snap.kernel, definition="gadget", n_ngb=64, boxsize=snap.boxsize,
                  h_guess=g.smoothing_lengths, tolerance=TIGHT)
    dH, drho = compare(res, g.particle_ids.d, ref)
    assert dH.max() < 1e-12 and drho.max() < 1e-12
