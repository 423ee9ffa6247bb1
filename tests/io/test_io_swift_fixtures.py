"""The SWIFT reader against real SWIFT outputs (fixtures/swift, see its README)."""

import h5py
import numpy as np
import pytest
import unyt

import snapcheck
from snapcheck.errors import FieldNotFoundError, MissingResolutionError

MSUN_FILE_G = 1.98841e33  # the README's Msun: /Units U_M = 1.98841e43 g for 1e10 Msun


def physical_cgs(path, dataset):
    """A dataset times its own 'Conversion factor to physical CGS' attribute (the README's CGS factors)."""
    with h5py.File(path, "r") as fh:
        ds = fh[dataset]
        return ds[...].astype(np.float64) * float(ds.attrs["Conversion factor to physical CGS (including cosmological corrections)"][0])


@pytest.mark.parametrize("name, n_gas, n_stars", [("coldbox_hmin_large_0004.hdf5", 32768, 0),
                                                  ("clumps_stars_gas_0002.hdf5", 16384, 2815)])
def test_counts_positions_masses_equal_direct_h5py_read_in_cgs(name, n_gas, n_stars, fixture_file):
    path = fixture_file(f"swift/{name}")
    snap = snapcheck.open(path)
    assert snap.code == "SWIFT"
    assert snap.particle_counts.get("gas") == n_gas and len(snap.gas) == n_gas
    assert snap.particle_counts.get("stars", 0) == n_stars
    np.testing.assert_allclose(snap.gas.coordinates.to_value("cm"), physical_cgs(path, "PartType0/Coordinates"), rtol=1e-12)
    np.testing.assert_allclose(snap.gas.masses.to_value("g"), physical_cgs(path, "PartType0/Masses"), rtol=1e-12)
    np.testing.assert_allclose(snap.gas.densities.to_value("g/cm**3"), physical_cgs(path, "PartType0/Densities"), rtol=1e-12)
    np.testing.assert_allclose(snap.gas.velocities.to_value("cm/s"), physical_cgs(path, "PartType0/Velocities"), rtol=1e-12)
    assert snap.gas.coordinates.dtype == np.float64 and snap.gas.masses.dtype == np.float64
    with h5py.File(path, "r") as fh:
        np.testing.assert_array_equal(snap.gas.particle_ids.d, fh["PartType0/ParticleIDs"][...])
    if n_stars:
        np.testing.assert_allclose(snap.stars.coordinates.to_value("cm"), physical_cgs(path, "PartType4/Coordinates"),
                                   rtol=1e-12)


@pytest.mark.parametrize("name, ratio, h_min_pc", [("coldbox_hmin_large_0004.hdf5", 0.25, 77.46),
                                                   ("coldbox_hmin_small_0004.hdf5", 1e-4, 0.031)])
def test_resolution_equals_fixture_readme(name, ratio, h_min_pc, fixture_file):
    # README: m_B = 1e5 Msun, eps = 200 pc, h_min = ratio x 3 eps / gamma_k (77.46 pc or 0.031 pc), eta 1.2348
    res = snapcheck.open(fixture_file(f"swift/{name}")).resolution
    assert res.particle_mass.to_value("g") / MSUN_FILE_G == pytest.approx(1e5, rel=1e-6)
    assert float(res.softening.to("pc")) == pytest.approx(200.0, rel=1e-6)
    assert float(res.h_min.to("pc")) == pytest.approx(h_min_pc, rel=2e-3)
    assert float(res.h_min.to("pc")) == pytest.approx(ratio * 3 * 200.0 / 1.936492, rel=1e-6)
    assert res.h_min_ratio == pytest.approx(ratio, rel=1e-6)
    assert res.eta == 1.2348 and res.kernel == "wendland_c2" and res.softening_mode == "constant"
    assert "SPH:h_min_ratio" in res.sources["h_min"]
    assert "softening" in res.sources["softening"].lower()


def test_particles_at_h_min_have_smoothing_length_equal_to_h_min(fixture_file):
    # README: "The particles at h_min have SmoothingLengths equal to h_min"; most of run 1a sits there
    snap = snapcheck.open(fixture_file("swift/coldbox_hmin_large_0004.hdf5"))
    h = snap.gas.smoothing_lengths.to_value("pc")
    h_min = float(snap.resolution.h_min.to("pc"))
    assert h.min() == pytest.approx(h_min, rel=1e-6)
    assert np.sum(np.isclose(h, h_min, rtol=1e-6)) > 22000
    # SWIFT stores h; the support is gamma_k h
    np.testing.assert_allclose(snap.gas.kernel_support.to_value("pc"), 1.936492 * h, rtol=1e-12)


def test_stored_nH_median_matches_readme(fixture_file):
    # README: run 1a stored n_H median 72.8, max 1,481 cm^-3 (X_H = 0.752 from the file)
    snap = snapcheck.open(fixture_file("swift/coldbox_hmin_large_0004.hdf5"))
    nH = snap.gas.nH.to_value("cm**-3")
    assert np.median(nH) == pytest.approx(72.8, rel=2e-3)
    assert nH.max() == pytest.approx(1481, rel=2e-3)
    assert snap.hydrogen_mass_fraction == 0.752
    assert "0.752" in snap.gas.derived["nH"]


def test_isothermal_temperature_comes_from_hydroscheme_not_internal_energies(fixture_file):
    # README: isothermal EOS, u = 1.014318 (km/s)^2 is T = 100 K for mu = 1.22; snapcheck uses SWIFT's
    # neutral mu = 4 / (1 + 3 X_H) and m_p from /PhysicalConstants/CGS (src/hydro_properties.c)
    path = fixture_file("swift/coldbox_hmin_large_0004.hdf5")
    snap = snapcheck.open(path)
    assert snap.hydro_scheme["Equation of state"] == "Isothermal gas"
    T = snap.gas.temperatures.to_value("K")
    assert np.all(T == T[0])
    with h5py.File(path, "r") as fh:
        x_h = float(fh["HydroScheme"].attrs["Hydrogen mass fraction"][0])
        m_p = float(fh["PhysicalConstants/CGS"].attrs["proton_mass"][0])
        k_b = float(fh["PhysicalConstants/CGS"].attrs["boltzmann_k"][0])
    mu = 4 / (1 + 3 * x_h)
    assert T[0] == pytest.approx((2 / 3) * mu * m_p * 1.014318e10 / k_b, rel=1e-5)
    assert "isothermal" in snap.gas.derived["temperatures"] and "not used" in snap.gas.derived["temperatures"]
    u = snap.gas.internal_energies.to_value("km**2/s**2")
    assert u.max() > 1.5 * u.min()  # the InternalEnergies column varies (viscous heating), T does not


def test_ideal_gas_run_uses_stored_temperatures(fixture_file):
    path = fixture_file("swift/coldbox_cool_hmin_large_0004.hdf5")
    snap = snapcheck.open(path)
    assert "temperatures" not in snap.gas.derived
    np.testing.assert_allclose(snap.gas.temperatures.to_value("K"), physical_cgs(path, "PartType0/Temperatures"))
    assert snap.gas.temperatures.to_value("K").min() >= 99.0  # the 100 K floor


def test_metadata_time_box_parameters(fixture_file):
    snap = snapcheck.open(fixture_file("swift/coldbox_hmin_large_0004.hdf5"))
    assert float(snap.time.to("Myr")) == pytest.approx(78.2, rel=1e-3)  # README: t = 0.08 (78.2 Myr)
    np.testing.assert_allclose(snap.boxsize.to_value("kpc"), 3.679740, rtol=1e-6)
    assert snap.periodic and snap.redshift is None and snap.scale_factor == 1.0 and snap.cosmology is None
    assert snap.parameters["SPH:h_min_ratio"] == 0.25
    assert snap.parameters["SPH:resolution_eta"] == 1.2348
    with pytest.raises(TypeError):
        snap.parameters["SPH:h_min_ratio"] = 0.0  # read-only
    assert snap.units["length_cm"] == pytest.approx(3.08567758e21, rel=1e-8)


def test_initial_conditions_are_read_with_singular_names(fixture_file):
    path = fixture_file("swift/coldbox_ics.hdf5")
    snap = snapcheck.open(path)
    assert snap.code == "SWIFT" and len(snap.gas) == 32768
    assert {"coordinates", "masses", "smoothing_lengths", "internal_energies"} <= set(snap.gas.field_names)
    with h5py.File(path, "r") as fh:
        raw = fh["PartType0/Masses"][...].astype(float) * fh["Units"].attrs["Unit mass in cgs (U_M)"]
    np.testing.assert_allclose(snap.gas.masses.to_value("g"), raw, rtol=1e-12)
    with pytest.raises(MissingResolutionError, match="softening"):
        snap.resolution  # noqa: B018  (ICs hold no softening: reported, not guessed)
    res = snap.with_resolution(softening=200 * unyt.pc, h_min=0 * unyt.pc).resolution
    assert float(res.softening) == 200.0 and res.sources["softening"] == "user override"


def test_missing_particle_type_and_field_are_clear_errors(fixture_file):
    snap = snapcheck.open(fixture_file("swift/coldbox_hmin_large_0004.hdf5"))
    with pytest.raises(FieldNotFoundError, match="no particles of type .stars."):
        snap.stars  # noqa: B018
    with pytest.raises(FieldNotFoundError, match="birth_times"):
        snap.gas.birth_times  # noqa: B018
