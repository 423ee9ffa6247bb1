"""The per-particle audit files of a real SWIFT run open in swiftsimio as one snapshot.

The overlay (``particles/<snapshot>.audit-overlay.hdf5``) is what a swiftsimio user loads: the
snapshot's own fields and the audit's side by side, with SWIFT's unit metadata. Checked on the
real two-file SWIFT cosmological output, in memory and chunked.
"""

from __future__ import annotations

import numpy as np
import pytest
import unyt

import snapcheck

sw = pytest.importorskip("swiftsimio")


@pytest.fixture(scope="module")
def audits(tmp_path_factory, fixture_file):
    path = fixture_file("swift_cosmo/snap_0003/snap_0003.hdf5")
    out = {}
    for how, kwargs in (("in_memory", {}), ("chunked", {"memory_limit": "4GB", "min_chunks": 8, "workers": 1})):
        directory = tmp_path_factory.mktemp(how) / "particles"
        out[how] = (snapcheck.audit(str(path), particles_dir=directory, **kwargs).snapshots[0], directory)
    return out


@pytest.mark.parametrize("how", ["in_memory", "chunked"])
def test_the_overlay_loads_in_swiftsimio_with_the_audit_beside_the_snapshot(audits, how):
    s, directory = audits[how]
    data = sw.load(str(directory / "snap_0003.audit-overlay.hdf5"))
    gas = data.gas
    assert gas.coordinates.shape == (s.gas.count, 3) == (13824, 3)
    # the audit's densities in SWIFT's comoving units, converted by swiftsimio like the snapshot's own
    rho = gas.recomputed_densities.to_physical().to("g/cm**3")
    nH = (s.info.X_H * rho / unyt.mh).to_value("cm**-3")
    reference = audits["in_memory"][0].arrays.nH_recomputed
    # float32 storage, and swiftsimio's own constants and a (a constant factor 1 + 3e-6 here)
    np.testing.assert_allclose(nH, reference, rtol=1e-5)
    stored = gas.densities.to_physical().to("g/cm**3")
    assert np.all(rho.v > 0) and np.median(rho.v / stored.v) > 1.0  # h_min -> 0: denser than stored
    at = np.asarray(gas.at_hmin, dtype=bool)
    ratio = np.asarray(gas.smoothing_length_over_hmin)
    assert np.allclose(ratio[at], 1.0, rtol=1e-4) and np.all(ratio[~at] > 1.0 - 1e-4)


def _overlays(audits):
    return {how: sw.load(str(d / "snap_0003.audit-overlay.hdf5")).gas for how, (_, d) in audits.items()}


def test_chunked_and_in_memory_overlays_are_identical(audits):
    # every float64 h of the two solves is the float64 root (a bisection-ended solve takes one
    # Newton step more), so they agree to ~1e-14 and their float32 files bit for bit
    loaded = _overlays(audits)
    for field in ("in_runaway_zone_recomputed", "in_runaway_zone_stored", "at_hmin", "recomputed_densities",
                  "recomputed_smoothing_lengths", "smoothing_length_over_hmin"):
        np.testing.assert_array_equal(np.asarray(getattr(loaded["in_memory"], field)),
                                      np.asarray(getattr(loaded["chunked"], field)), err_msg=field)


def test_the_stars_clump_ids_load_in_swiftsimio_beside_their_coordinates(fixture_file, tmp_path):
    # the real SWIFT run with stars in three clumps (fixtures/swift/README.md), in memory and chunked
    path = fixture_file("swift/clumps_stars_gas_0002.hdf5")
    loaded = {}
    for how, kwargs in (("in_memory", {}), ("chunked", {"memory_limit": "4GB", "min_chunks": 8, "workers": 1})):
        directory = tmp_path / how
        s = snapcheck.audit(str(path), particles_dir=directory, **kwargs).snapshots[0]
        stars = sw.load(str(directory / "clumps_stars_gas_0002.audit-overlay.hdf5")).stars
        loaded[how] = np.asarray(stars.clump_ids)
        assert stars.coordinates.shape == (s.clumps.n_stars, 3) == (2815, 3)
        counts = np.bincount(loaded[how][loaded[how] >= 0])
        assert counts.tolist() == s.clumps.table["members"].tolist() == [371, 183, 89]
        # a clump's stars sit around its centre in the catalogue (minimum image in the periodic box)
        box = snapcheck.open(str(path)).box_pc  # 4 kpc periodic
        assert box is not None
        x = stars.coordinates.to_physical().to("pc").v
        for row in s.clumps.table.itertuples():
            d = x[loaded[how] == row.id] - np.array([row.x_pc, row.y_pc, row.z_pc])
            if box is not None:
                d -= np.asarray(box) * np.round(d / np.asarray(box))
            assert np.max(np.linalg.norm(d, axis=1)) <= row.max_extent_pc * (1 + 1e-6) + 1e-6
    np.testing.assert_array_equal(loaded["in_memory"], loaded["chunked"])
