"""The Gadget-4 reader against real GADGET-4 outputs (fixtures/gadget4, see its README)."""

import h5py
import numpy as np
import pytest

import snapcheck

RUN_A = "gadget4/runA_adiabatic_dmfof/snapshot_009.hdf5"
RUN_C = "gadget4/runC_isothermal_gasfof/snapshot_008.hdf5"
MSUN_FILE_G = 1.989e33


def cgs(path, dataset):
    """A dataset times its own to_cgs attribute (non-cosmological: a_scaling = h_scaling = 0)."""
    with h5py.File(path, "r") as fh:
        ds = fh[dataset]
        assert ds.attrs["a_scaling"] == 0 and ds.attrs["h_scaling"] == 0
        return ds[...].astype(np.float64) * float(ds.attrs["to_cgs"])


@pytest.mark.parametrize("relative", [RUN_A, RUN_C], ids=["runA", "runC"])
def test_counts_positions_masses_equal_direct_h5py_read_in_cgs(relative, fixture_file):
    path = fixture_file(relative)
    snap = snapcheck.open(path)
    assert snap.code == "Gadget-4"
    assert snap.particle_counts == {"gas": 32768, "dark_matter": 32768, "stars": 2048}
    for ptype, group in (("gas", "PartType0"), ("dark_matter", "PartType1"), ("stars", "PartType4")):
        ps = snap[ptype]
        np.testing.assert_allclose(ps.coordinates.to_value("cm"), cgs(path, f"{group}/Coordinates"), rtol=1e-12)
        np.testing.assert_allclose(ps.masses.to_value("g"), cgs(path, f"{group}/Masses"), rtol=1e-12)
    np.testing.assert_allclose(snap.gas.densities.to_value("g/cm**3"), cgs(path, "PartType0/Density"), rtol=1e-12)
    np.testing.assert_allclose(snap.gas.velocities.to_value("cm/s"), cgs(path, "PartType0/Velocities"), rtol=1e-12)


def test_smoothing_length_is_the_support_and_h_is_support_over_gamma_k(fixture_file):
    # README: SmoothingLength is the kernel support radius (W = 0 for r >= h), cubic spline kernel
    path = fixture_file(RUN_A)
    snap = snapcheck.open(path)
    support = cgs(path, "PartType0/SmoothingLength")
    np.testing.assert_allclose(snap.gas.kernel_support.to_value("cm"), support, rtol=1e-12)
    np.testing.assert_allclose(snap.gas.smoothing_lengths.to_value("cm"), support / 1.825742, rtol=1e-12)
    assert snap.kernel == "cubic_spline"
    assert "support" in snap.gas.derived["smoothing_lengths"]


@pytest.mark.parametrize("relative", [RUN_A, RUN_C], ids=["runA", "runC"])
def test_resolution_equals_fixture_readme(relative, fixture_file):
    # README: eps = 0.03 kpc (SofteningComovingClass0 = SofteningMaxPhysClass0), no minimum smoothing
    # length, gas masses scattered around 4.5776e-7 x 1e10 Msun (median ~4,578 Msun), DesNumNgb 64
    snap = snapcheck.open(fixture_file(relative))
    res = snap.resolution
    assert float(res.softening.to("pc")) == pytest.approx(30.0, rel=1e-6)
    assert float(res.h_min.to("pc")) == 0.0
    assert res.particle_mass.to_value("g") / MSUN_FILE_G == pytest.approx(4578, rel=1e-3)
    assert res.kernel == "cubic_spline"
    # eta from DesNumNgb: N = (4 pi / 3) (gamma_k eta)^3
    assert 4 * np.pi / 3 * (1.825742 * res.eta) ** 3 == pytest.approx(64.0, rel=1e-9)
    assert snap.parameters["DesNumNgb"] == 64 and snap.parameters["MaxNumNgbDeviation"] == 0.1
    assert "median" in res.sources["particle_mass"] and "SofteningComovingClass0" in res.sources["softening"]
    assert "MinGasHsmlFractional" in res.sources["h_min"]


def test_time_box_and_units_come_from_header_and_parameters(fixture_file):
    snap = snapcheck.open(fixture_file(RUN_A))
    t_unit_s = 3.085678e21 / 1e5
    assert float(snap.time.to("s")) == pytest.approx(0.44999999999999996 * t_unit_s, rel=1e-12)
    np.testing.assert_allclose(snap.boxsize.to_value("cm"), 10 * 3.085678e21, rtol=1e-12)
    assert snap.periodic and snap.redshift is None and snap.cosmology is None
    assert snap.hydro_scheme == {}


def test_isothermal_run_temperature_from_sound_speed_squared(fixture_file):
    # runC: ISOTHERM_EQS, P = rho u with u = c^2 = 1 (km/s)^2; T = mu m_p c^2 / k_B with GADGET's neutral
    # mu = 4 / (1 + 3 X_H), X_H = HYDROGEN_MASSFRAC 0.76, PROTONMASS and BOLTZMANN of src/data/constants.h
    mu, m_p, k_b = 4 / (1 + 3 * 0.76), 1.67262178e-24, 1.38065e-16
    snap = snapcheck.open(fixture_file(RUN_C))
    T = snap.gas.temperatures.to_value("K")
    expected = mu * m_p * 1e10 / k_b
    np.testing.assert_allclose(T, expected, rtol=1e-12)
    assert "ISOTHERM_EQS" in snap.gas.derived["temperatures"]
    assert "neutral mu" in snap.gas.derived["temperatures"]
    # runA (adiabatic): T = (gamma - 1) mu m_p u / k_B
    run_a = fixture_file(RUN_A)
    snap_a = snapcheck.open(run_a)
    u = cgs(run_a, "PartType0/InternalEnergy")
    np.testing.assert_allclose(snap_a.gas.temperatures.to_value("K"), (2 / 3) * mu * m_p * u / k_b, rtol=1e-12)
