"""Lazy reading: only requested columns and types are read; regions read only overlapping cells."""

import h5py
import numpy as np
import pytest
import unyt

import snapcheck
from snapcheck.io.write import write_swift


@pytest.fixture
def reads(monkeypatch):
    """Record every h5py dataset read as (dataset name, number of rows)."""
    log = []
    original_read_direct = h5py.Dataset.read_direct
    original_getitem = h5py.Dataset.__getitem__

    def read_direct(self, dest, source_sel=None, dest_sel=None):
        rows = self.shape[0] if source_sel is None else len(range(*source_sel[0].indices(self.shape[0]))) \
            if isinstance(source_sel, tuple) else len(range(*source_sel.indices(self.shape[0])))
        log.append((self.name, rows))
        return original_read_direct(self, dest, source_sel, dest_sel)

    def getitem(self, args, *rest, **kw):
        if self.name.startswith("/PartType"):
            log.append((self.name, -1))
        return original_getitem(self, args, *rest, **kw)

    monkeypatch.setattr(h5py.Dataset, "read_direct", read_direct)
    monkeypatch.setattr(h5py.Dataset, "__getitem__", getitem)
    return log


def several_columns(tmp_path, n=2000):
    rng = np.random.default_rng(5)
    gas = {"coordinates": unyt.unyt_array(rng.random((n, 3)), "kpc"),
           "velocities": unyt.unyt_array(rng.normal(size=(n, 3)), "km/s"),
           "masses": unyt.unyt_array(np.full(n, 1e5), "Msun"), "particle_ids": np.arange(n),
           "densities": unyt.unyt_array(rng.random(n) * 1e-23, "g/cm**3"),
           "smoothing_lengths": unyt.unyt_array(rng.random(n) * 0.1, "kpc"),
           "internal_energies": unyt.unyt_array(rng.random(n), "km**2/s**2")}
    stars = {"coordinates": unyt.unyt_array(rng.random((100, 3)), "kpc"),
             "masses": unyt.unyt_array(np.full(100, 1e5), "Msun")}
    path = tmp_path / "lazy.hdf5"
    write_swift(path, boxsize=1 * unyt.kpc, gas=gas, stars=stars, softening=200 * unyt.pc, h_min_ratio=0.1)
    return path


def test_opening_and_touching_a_particle_set_reads_no_particle_data(tmp_path, reads):
    path = several_columns(tmp_path)
    snap = snapcheck.open(path)
    gas = snap.gas
    assert len(gas) == 2000 and "densities" in gas.field_names
    assert [r for r in reads if r[0].startswith("/PartType")] == []


def test_reading_one_column_reads_only_that_dataset_once(tmp_path, reads):
    snap = snapcheck.open(several_columns(tmp_path))
    first = snap.gas.densities
    again = snap.gas.densities
    assert first is again  # cached
    particle_reads = [r for r in reads if r[0].startswith("/PartType")]
    assert particle_reads == [("/PartType0/Densities", 2000)]
    assert snap.gas.is_loaded("densities") and not snap.gas.is_loaded("coordinates")
    del snap.gas.densities  # released; the next access reads again
    assert not snap.gas.is_loaded("densities")
    snap.gas.densities  # noqa: B018
    assert [r for r in reads if r[0].startswith("/PartType")].count(("/PartType0/Densities", 2000)) == 2


def test_derived_column_reads_only_its_inputs(tmp_path, reads):
    snap = snapcheck.open(several_columns(tmp_path))
    snap.gas.kernel_support  # noqa: B018  (gamma_k x SmoothingLengths)
    snap.gas.nH  # noqa: B018  (X_H rho / m_H)
    names = {r[0] for r in reads if r[0].startswith("/PartType")}
    assert names == {"/PartType0/SmoothingLengths", "/PartType0/Densities"}
    assert not any(n.startswith("/PartType4") for n in names)


def test_resolution_reads_nothing_when_mass_is_in_the_header(tmp_path, reads):
    snap = snapcheck.open(several_columns(tmp_path))
    snap.resolution  # noqa: B018
    assert [r for r in reads if r[0].startswith("/PartType")] == []


def test_subset_is_indexed_from_the_parent_columns(tmp_path):
    snap = snapcheck.open(several_columns(tmp_path))
    mask = snap.gas.densities.d > np.median(snap.gas.densities.d)
    sub = snap.gas.subset(mask)
    assert len(sub) == mask.sum()
    np.testing.assert_array_equal(sub.coordinates.d, snap.gas.coordinates.d[mask])
    np.testing.assert_array_equal(sub.subset([0, 2]).particle_ids.d, snap.gas.particle_ids.d[mask][[0, 2]])
    assert sub.field_names == snap.gas.field_names


def test_region_reads_only_the_cells_that_overlap(reads, fixture_file):
    path = fixture_file("swift/clumps_stars_gas_0002.hdf5")
    snap = snapcheck.open(path)
    centre = unyt.unyt_array([0.1, 3.9, 2.0], "kpc")  # next to a periodic face
    radius = 0.6 * unyt.kpc
    region = snap.region(centre, radius)
    coord_reads = [r for r in reads if r[0] == "/PartType0/Coordinates"]
    rows = sum(n for _, n in coord_reads)
    # the rows read are exactly the particles of the cells whose bounding boxes overlap the sphere
    with h5py.File(path, "r") as fh:
        lo = fh["Cells/MinPositions/PartType0"][...]
        hi = fh["Cells/MaxPositions/PartType0"][...]
        counts = fh["Cells/Counts/PartType0"][...]
        x_all = fh["PartType0/Coordinates"][...]
        ids_all = fh["PartType0/ParticleIDs"][...]
    c = centre.to_value("kpc")
    d = np.zeros_like(lo)
    for axis in range(3):
        best = np.full(len(lo), np.inf)
        for shift in (-4.0, 0.0, 4.0):
            gap = np.maximum(0.0, np.maximum(lo[:, axis] + shift - c[axis], c[axis] - hi[:, axis] - shift))
            best = np.minimum(best, gap)
        d[:, axis] = best
    overlapping = np.sum(d**2, axis=1) <= 0.36
    assert rows == counts[overlapping].sum()
    assert rows < 0.5 * counts.sum()
    # and the selection is exact (periodic minimum image), in the same physical units
    dx = x_all - c
    dx -= 4.0 * np.round(dx / 4.0)
    inside = np.einsum("ij,ij->i", dx, dx) <= 0.36
    np.testing.assert_array_equal(np.sort(region.gas.particle_ids.d), np.sort(ids_all[inside]))
    assert len(region.gas) == inside.sum() > 0
    # other columns of the region read the same cells only
    before = len(reads)
    region.gas.densities  # noqa: B018
    dens_rows = sum(n for name, n in reads[before:] if name == "/PartType0/Densities")
    assert dens_rows == rows
    assert region.resolution == snap.resolution


def test_region_without_cells_falls_back_to_masking(tmp_path):
    snap = snapcheck.open(several_columns(tmp_path))
    lower, upper = unyt.unyt_array([0.2, 0.2, 0.2], "kpc"), unyt.unyt_array([0.5, 0.6, 0.7], "kpc")
    box = snap.region(box=(lower, upper))
    x = snap.gas.coordinates.d
    inside = np.all((x >= 0.2) & (x <= np.array([0.5, 0.6, 0.7])), axis=1)
    np.testing.assert_array_equal(np.sort(box.gas.particle_ids.d), np.sort(snap.gas.particle_ids.d[inside]))
    np.testing.assert_allclose(np.sort(box.gas.masses.d), np.sort(snap.gas.masses.d[inside]))


def test_missing_columns_and_types_work_with_hasattr_and_getattr(tmp_path):
    snap = snapcheck.open(several_columns(tmp_path))
    assert hasattr(snap.gas, "densities") and not hasattr(snap.gas, "birth_times")
    assert getattr(snap.stars, "birth_times", None) is None
    assert not hasattr(snap, "black_holes")
    with pytest.raises(KeyError, match="available fields of gas"):
        snap.gas.birth_times  # noqa: B018


def test_with_resolution_shares_loaded_columns_and_records_the_source(tmp_path, reads):
    path = several_columns(tmp_path)
    snap = snapcheck.open(path, resolution_overrides={"h_min_ratio": 0.01})
    assert snap.resolution.h_min_ratio == pytest.approx(0.01) and snap.resolution.sources["h_min"].startswith("user override")
    snap.gas.densities  # noqa: B018
    other = snap.with_resolution(source="command line", softening=100 * unyt.pc)
    other.gas.densities  # noqa: B018
    assert [r for r in reads if r[0] == "/PartType0/Densities"] == [("/PartType0/Densities", 2000)]
    # the ratio stays, h_min follows the new softening (SWIFT's rule h_min = ratio x 3 eps / gamma_k)
    assert float(other.resolution.h_min) == pytest.approx(0.01 * 3 * 100 / 1.936492, rel=1e-12)
    assert other.resolution.sources["softening"] == "command line"
    assert float(snap.resolution.softening) == pytest.approx(200.0)
