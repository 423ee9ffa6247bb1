"""recompute_density on snapshots opened with snapcheck.open (real SWIFT and Gadget-4 fixtures)."""

from types import SimpleNamespace

import numpy as np
import pytest
import unyt

import snapcheck
from snapcheck.errors import CorruptDataError, InvalidParameterError, MissingResolutionError
from snapcheck.sph import definition_for_code, recompute_density


@pytest.fixture(scope="module")
def open_fixture(fixture_file):
    """``open_fixture("swift/x.hdf5")``: a real fixture opened with snapcheck.open."""
    return lambda relative: snapcheck.open(fixture_file(relative))


def _by_id(snap, values, reference):
    """values of snap's particles reordered to the reference snapshot's order (match by ParticleIDs)."""
    ids, ref_ids = np.asarray(snap.gas.particle_ids), np.asarray(reference.gas.particle_ids)
    ia, ib = np.argsort(ids), np.argsort(ref_ids)
    assert np.array_equal(ids[ia], ref_ids[ib])
    out = np.empty_like(np.asarray(values))
    out[ib] = np.asarray(values)[ia]
    return out


@pytest.fixture(scope="module")
def swift_large(open_fixture):
    return open_fixture("swift/coldbox_hmin_large_0004.hdf5")


def test_recompute_with_hmin_zero_reproduces_swift_restart(swift_large, open_fixture):
    ref = open_fixture("swift/recompute_hmin_small_0000.hdf5")
    d = snapcheck.recompute_density(swift_large, h_min=0, progress=False)
    assert d.definition == "swift" and d.kernel == "wendland_c2" and d.hydrogen_mass_fraction == 0.752
    rho = _by_id(swift_large, d.densities.to_value("Msun/pc**3"), ref)
    rel = np.abs(rho / ref.gas.densities.to_value("Msun/pc**3") - 1)
    assert np.median(rel) < 1e-3 and np.percentile(rel, 99) < 1e-2
    ratio = d.densities / swift_large.gas.densities
    assert float(np.median(ratio)) == pytest.approx(1.416, abs=0.002)   # fixture README


def test_recompute_with_snapshot_hmin_reproduces_swift_restart(swift_large, open_fixture):
    ref = open_fixture("swift/recompute_hmin_large_0000.hdf5")
    d = recompute_density(swift_large, h_min="snapshot", progress=False)
    assert d.h_min.to_value("pc") == pytest.approx(77.4597, rel=1e-5)
    rho = _by_id(swift_large, d.densities.to_value("Msun/pc**3"), ref)
    rel = np.abs(rho / ref.gas.densities.to_value("Msun/pc**3") - 1)
    assert np.median(rel) < 1e-3 and np.percentile(rel, 99) < 1e-2


@pytest.mark.slow
def test_quick_mode_solves_only_particles_at_h_min(swift_large):
    full = recompute_density(swift_large, h_min=0, progress=False)
    quick = recompute_density(swift_large, h_min=0, particles="at_h_min", progress=False)
    assert quick.recomputed.sum() == 22871   # README: particles at h_min (within SWIFT's h tolerance)
    sel = quick.recomputed
    np.testing.assert_allclose(quick.densities[sel].d, full.densities[sel].d, rtol=1e-3)
    np.testing.assert_array_equal(quick.densities[~sel].to_value("Msun/pc**3"),
                                  swift_large.gas.densities[~sel].to_value("Msun/pc**3"))
    # the others did not change by lowering h_min, as a full solve confirms (to SWIFT's drift)
    assert np.median(np.abs(full.densities[~sel] / quick.densities[~sel] - 1)) < 1e-2


def test_recompute_gadget4_uses_its_definition_and_desnumngb(open_fixture):
    snap = open_fixture("gadget4/runC_isothermal_gasfof/snapshot_008.hdf5")
    d = recompute_density(snap, progress=False)
    assert d.definition == "gadget" and d.kernel == "cubic_spline" and d.n_ngb == 64
    rel = np.abs(d.densities / snap.gas.densities - 1)
    assert np.median(rel) < 3e-3 and np.percentile(rel, 99) < 1e-2
    rel_h = np.abs(d.kernel_support / snap.gas.kernel_support - 1)
    assert np.median(rel_h) < 3e-3 and np.percentile(rel_h, 99) < 1e-2
    # Gadget-4 has no minimum smoothing length: the quick mode has nothing to do
    quick = recompute_density(snap, particles="at_h_min", progress=False)
    assert not quick.recomputed.any()


def _fake_snapshot(**overrides):
    rng = np.random.default_rng(0)
    pos = rng.uniform(0, 100, (400, 3)) * unyt.pc
    gas = SimpleNamespace(coordinates=pos, masses=np.full(400, 1e4) * unyt.Msun,
                          smoothing_lengths=np.full(400, 20.0) * unyt.pc,
                          densities=np.full(400, 4.0) * unyt.Msun / unyt.pc**3)
    snap = SimpleNamespace(gas=gas, code="SWIFT", kernel="wendland_c2", eta=1.2348, periodic=True,
                           boxsize=np.full(3, 100.0) * unyt.pc, parameters={}, hydrogen_mass_fraction=0.74,
                           resolution=SimpleNamespace(h_min=None), filename="fake.hdf5")
    for key, value in overrides.items():
        setattr(snap, key, value)
    return snap


def test_snapshot_hmin_unknown_raises_missing_resolution():
    with pytest.raises(MissingResolutionError, match="h_min"):
        recompute_density(_fake_snapshot(), h_min="snapshot")
    with pytest.raises(MissingResolutionError, match="at_h_min"):
        recompute_density(_fake_snapshot(), particles="at_h_min")


def test_bad_snapshot_values_raise_corrupt_data_with_filename():
    snap = _fake_snapshot()
    coords = snap.gas.coordinates.copy()
    coords[3, 1] = np.nan
    snap.gas.coordinates = coords
    with pytest.raises(CorruptDataError, match="fake.hdf5"):
        recompute_density(snap)


def test_bad_arguments_are_named():
    with pytest.raises(InvalidParameterError, match="h_min"):
        recompute_density(_fake_snapshot(), h_min="tiny")
    with pytest.raises(InvalidParameterError, match="particles"):
        recompute_density(_fake_snapshot(), particles="some")
    with pytest.raises(InvalidParameterError, match="code"):
        recompute_density(_fake_snapshot(code="Phantom"))


def test_explicit_h_min_length_and_open_box():
    snap = _fake_snapshot(periodic=False, boxsize=None)
    d = recompute_density(snap, h_min=60 * unyt.pc, progress=False)    # h ~ 17 pc inside, more at edges
    assert d.at_h_min.all() and d.h_min == 60 * unyt.pc
    # an open box loses the neighbours across the faces: h can only grow, most near the faces
    h_open = recompute_density(snap, h_min=0, progress=False).smoothing_lengths.d
    h_periodic = recompute_density(_fake_snapshot(), h_min=0, progress=False).smoothing_lengths.d
    assert (h_open >= h_periodic * (1 - 1e-6)).all()
    x = snap.gas.coordinates.d
    near_face = np.min(np.minimum(x, 100 - x), axis=1) < 5.0
    assert np.median(h_open[near_face] / h_periodic[near_face]) > 1.15


@pytest.mark.parametrize(("code", "expected"), [
    ("SWIFT", ("swift", None)), ("Gadget-2", ("gadget", 64)), ("Gadget-4", ("gadget", 64)),
    ("EAGLE", ("gadget", 58)), ("GIZMO", ("gadget", 32)),
])
def test_each_code_gets_its_neighbour_definition(code, expected):
    assert definition_for_code(code) == expected


@pytest.mark.slow
def test_run5_cooling_box_reproduces_readme_ratios_and_swift_restart(open_fixture):
    """README, run 5: recomputed/stored median 1.420, p99 29.1, max 170.9 (stored sums are fresh)."""
    snap = open_fixture("swift/coldbox_cool_hmin_large_0004.hdf5")
    ref = open_fixture("swift/recompute_cool_hmin_small_0000.hdf5")
    d = recompute_density(snap, h_min=0, progress=False)
    ratio = np.asarray(d.densities / snap.gas.densities)
    assert np.median(ratio) == pytest.approx(1.420, abs=0.002)
    assert np.percentile(ratio, 99) == pytest.approx(29.1, abs=0.1)
    assert ratio.max() == pytest.approx(170.9, abs=0.5)
    rel = np.abs(_by_id(snap, d.densities.to_value("Msun/pc**3"), ref) / ref.gas.densities.to_value("Msun/pc**3") - 1)
    assert np.median(rel) < 1e-3 and np.percentile(rel, 99) < 1e-2
    # with the snapshot's own h_min the stored (fresh) densities come back
    same = recompute_density(snap, h_min="snapshot", progress=False)
    rel_same = np.abs(np.asarray(same.densities / snap.gas.densities) - 1)
    assert np.median(rel_same) < 1e-3 and np.percentile(rel_same, 99) < 1e-2
