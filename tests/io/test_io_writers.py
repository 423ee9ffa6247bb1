"""Writer-made files for every flavour: by-hand a- and h-scaling, multi-file sets, round trips."""

import math
import os

import h5py
import numpy as np
import pytest
import unyt
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import snapcheck
from snapcheck.errors import MissingFileError
from snapcheck.io.write import (
    GADGET_UNITS,
    SWIFT_UNITS,
    write_arepo,
    write_eagle,
    write_gadget2,
    write_gadget4,
    write_gizmo,
    write_swift,
)
from snapcheck.units import m_H

UL, UM, UV = GADGET_UNITS["length"], GADGET_UNITS["mass"], GADGET_UNITS["velocity"]
M_H_G = float(m_H.to("g"))


def make_gas(n=200, seed=0, box=2.0):
    rng = np.random.default_rng(seed)
    return {
        "coordinates": unyt.unyt_array(rng.random((n, 3)) * box, "kpc"),
        "velocities": unyt.unyt_array(rng.normal(size=(n, 3)) * 10, "km/s"),
        "masses": unyt.unyt_array(1e5 * (1 + 0.1 * rng.random(n)), "Msun"),
        "particle_ids": np.arange(1, n + 1),
        "densities": unyt.unyt_array(10 ** rng.uniform(-25, -21, n), "g/cm**3"),
        "smoothing_lengths": unyt.unyt_array(0.01 + 0.1 * rng.random(n), "kpc"),
        "internal_energies": unyt.unyt_array(1 + 100 * rng.random(n), "km**2/s**2"),
    }


def raw(path, dataset):
    with h5py.File(path, "r") as fh:
        return fh[dataset][...].astype(np.float64)


# -- cosmological SWIFT (a != 1) ----------------------------------------------------------------
@pytest.mark.slow
def test_cosmological_swift_scales_with_a_by_hand(tmp_path):
    a, h = 0.25, 0.6777
    gas = make_gas()
    path = tmp_path / "swift_z3.hdf5"
    write_swift(path, boxsize=2 * unyt.kpc, gas=gas, softening=300 * unyt.pc, comoving_softening=2000 * unyt.pc,
                h_min_ratio=0.1, scale_factor=a, little_h=h)
    snap = snapcheck.open(path)
    assert snap.redshift == pytest.approx(3.0) and snap.scale_factor == a and snap.little_h == pytest.approx(h)
    assert snap.cosmology is not None and snap.cosmology.H0.value == pytest.approx(100 * h)
    U_L, U_M = SWIFT_UNITS["length"], SWIFT_UNITS["mass"]
    # comoving code values x U x a^exponent, computed here by hand
    np.testing.assert_allclose(snap.gas.coordinates.to_value("cm"), raw(path, "PartType0/Coordinates") * U_L * a,
                               rtol=1e-12)
    np.testing.assert_allclose(snap.gas.densities.to_value("g/cm**3"),
                               raw(path, "PartType0/Densities") * U_M / U_L**3 * a**-3, rtol=1e-12)
    np.testing.assert_allclose(snap.gas.smoothing_lengths.to_value("cm"),
                               raw(path, "PartType0/SmoothingLengths") * U_L * a, rtol=1e-12)
    np.testing.assert_allclose(snap.gas.masses.to_value("g"), raw(path, "PartType0/Masses") * U_M, rtol=1e-12)
    # and they are the physical values that were written
    np.testing.assert_allclose(snap.gas.coordinates.to_value("kpc"), gas["coordinates"].d, rtol=1e-12)
    np.testing.assert_allclose(snap.boxsize.to_value("kpc"), 2.0, rtol=1e-12)
    # time: cosmic age at z = 3 of the file's cosmology
    assert float(snap.time.to("Myr")) == pytest.approx(float(snap.cosmology.age(3.0).to("Myr").value), rel=1e-9)
    # softening: a x comoving (500 pc) is above the maximal physical one (300 pc): the cap applies
    res = snap.resolution
    assert float(res.softening) == pytest.approx(300.0, rel=1e-12)
    assert "Maximal physical" in res.sources["softening"]
    assert float(res.h_min) == pytest.approx(0.1 * 3 * 300.0 / 1.936492, rel=1e-9)


@pytest.mark.slow
def test_cosmological_swift_uses_comoving_softening_below_the_cap(tmp_path):
    path = tmp_path / "swift_early.hdf5"
    write_swift(path, boxsize=2 * unyt.kpc, gas=make_gas(), softening=300 * unyt.pc, comoving_softening=800 * unyt.pc,
                h_min_ratio=0.1, scale_factor=0.25, little_h=0.7)
    res = snapcheck.open(path).resolution
    assert float(res.softening) == pytest.approx(0.25 * 800.0, rel=1e-12)
    assert res.sources["softening"].startswith("a x")


# -- Gadget-4 cosmological ---------------------------------------------------------------------
def test_cosmological_gadget4_applies_to_cgs_a_and_h_scaling(tmp_path):
    a, h = 0.5, 0.7
    gas = make_gas()
    path = tmp_path / "g4.hdf5"
    write_gadget4(path, boxsize=2 * unyt.kpc, gas=gas, softening=100 * unyt.pc, scale_factor=a, little_h=h)
    with h5py.File(path, "r") as fh:
        attrs = dict(fh["PartType0/Coordinates"].attrs)
        assert attrs["a_scaling"] == 1 and attrs["h_scaling"] == -1
        assert fh["Header"].attrs["Time"] == a
    snap = snapcheck.open(path)
    assert snap.code == "Gadget-4" and snap.redshift == pytest.approx(1.0)
    np.testing.assert_allclose(snap.gas.coordinates.to_value("cm"), raw(path, "PartType0/Coordinates") * UL * a / h,
                               rtol=1e-12)
    np.testing.assert_allclose(snap.gas.velocities.to_value("cm/s"),
                               raw(path, "PartType0/Velocities") * UV * math.sqrt(a), rtol=1e-12)
    np.testing.assert_allclose(snap.gas.masses.to_value("g"), raw(path, "PartType0/Masses") * UM / h, rtol=1e-12)
    np.testing.assert_allclose(snap.gas.densities.to_value("g/cm**3"),
                               raw(path, "PartType0/Density") * UM / UL**3 * h**2 / a**3, rtol=1e-12)
    # stored support = gamma_k h; smoothing_lengths comes back as h
    np.testing.assert_allclose(snap.gas.kernel_support.to_value("cm"),
                               raw(path, "PartType0/SmoothingLength") * UL * a / h, rtol=1e-12)
    np.testing.assert_allclose(snap.gas.smoothing_lengths.to_value("kpc"), gas["smoothing_lengths"].d, rtol=1e-12)
    np.testing.assert_allclose(snap.boxsize.to_value("kpc"), 2.0, rtol=1e-12)
    assert float(snap.resolution.softening) == pytest.approx(100.0, rel=1e-12)


# -- EAGLE-like --------------------------------------------------------------------------------
def test_eagle_like_cgs_conversion_aexp_hexp_and_hsml_parameters(tmp_path):
    a, h = 0.5, 0.6777
    gas = make_gas()
    gas["hydrogen_mass_fractions"] = np.linspace(0.70, 0.76, len(gas["masses"]))
    path = tmp_path / "eagle.hdf5"
    write_eagle(path, boxsize=2 * unyt.kpc, gas=gas, softening=700 * unyt.pc, comoving_softening=2660 * unyt.pc,
                des_num_ngb=58, min_gas_hsml_fractional=0.1, scale_factor=a, little_h=h)
    snap = snapcheck.open(path)
    assert snap.code == "EAGLE"
    with h5py.File(path, "r") as fh:
        ds = fh["PartType0/Density"]
        fac, aexp, hexp = (float(ds.attrs[k]) for k in ("CGSConversionFactor", "aexp-scale-exponent", "h-scale-exponent"))
        assert (aexp, hexp) == (-3.0, 2.0)
        rho_raw = ds[...]
        assert "Mass" in fh["PartType0"] and "Velocity" in fh["PartType0"]
        assert "SofteningGas" in fh["RuntimePars"].attrs
    np.testing.assert_allclose(snap.gas.densities.to_value("g/cm**3"), rho_raw * fac * a**aexp * h**hexp, rtol=1e-12)
    np.testing.assert_allclose(snap.gas.masses.to_value("g"), raw(path, "PartType0/Mass") * UM / h, rtol=1e-12)
    np.testing.assert_allclose(snap.gas.velocities.to_value("cm/s"), raw(path, "PartType0/Velocity") * UV * a**0.5,
                               rtol=1e-12)
    # nH from the ElementAbundance/Hydrogen column
    np.testing.assert_allclose(snap.gas.nH.to_value("cm**-3"),
                               gas["hydrogen_mass_fractions"] * gas["densities"].to_value("g/cm**3") / M_H_G, rtol=1e-12)
    assert "element_abundance_hydrogen" in snap.gas.derived["nH"]
    res = snap.resolution
    # a x 2660 pc = 1330 pc > 700 pc: capped at SofteningGasMaxPhys
    assert float(res.softening) == pytest.approx(700.0, rel=1e-12)
    # MinGasHsmlFractional x 2.8 eps is the minimum support; h_min = support / gamma_k (Wendland C2)
    assert float(res.h_min) == pytest.approx(0.1 * 2.8 * 700.0 / 1.936492, rel=1e-12)
    assert res.eta == pytest.approx((3 * 58 / (4 * math.pi)) ** (1 / 3) / 1.936492, rel=1e-12)
    assert res.kernel == "wendland_c2"
    assert snap.parameters["DesNumNgb"] == 58


# -- GIZMO ---------------------------------------------------------------------------------------
def test_gizmo_has_no_unit_attributes_and_uses_gadget_conventions(tmp_path):
    a, h = 0.5, 0.7
    gas = make_gas()
    path = tmp_path / "gizmo.hdf5"
    units = {"length": 2 * UL, "mass": 1e-3 * UM, "velocity": 1e5}
    write_gizmo(path, boxsize=2 * unyt.kpc, gas=gas, scale_factor=a, little_h=h, units=units)
    with h5py.File(path, "r") as fh:
        assert not dict(fh["PartType0/Coordinates"].attrs)
        assert "GIZMO_version" in fh["Header"].attrs
    snap = snapcheck.open(path)
    assert snap.code == "GIZMO"
    L, M = units["length"], units["mass"]
    np.testing.assert_allclose(snap.gas.coordinates.to_value("cm"), raw(path, "PartType0/Coordinates") * L * a / h,
                               rtol=1e-12)
    np.testing.assert_allclose(snap.gas.masses.to_value("g"), raw(path, "PartType0/Masses") * M / h, rtol=1e-12)
    np.testing.assert_allclose(snap.gas.densities.to_value("g/cm**3"),
                               raw(path, "PartType0/Density") * M / L**3 * h**2 / a**3, rtol=1e-12)
    np.testing.assert_allclose(snap.gas.kernel_support.to_value("cm"), raw(path, "PartType0/SmoothingLength") * L * a / h,
                               rtol=1e-12)
    # GIZMO snapshots carry no softening: missing, and the user supplies it
    assert snap.resolution_parameters["softening"][0] is None
    res = snap.with_resolution(softening=50 * unyt.pc).resolution
    assert float(res.softening) == 50.0


# -- Arepo -----------------------------------------------------------------------------------------
def test_arepo_cell_radius_from_mass_and_density_and_gfm_fields(tmp_path):
    gas = make_gas()
    metals = np.zeros((len(gas["masses"]), 9))
    metals[:, 0] = 0.75
    metals[:, 1] = 0.24
    gas["element_mass_fractions"] = metals
    rng = np.random.default_rng(3)
    stars = {"coordinates": unyt.unyt_array(rng.random((30, 3)) * 2, "kpc"),
             "masses": unyt.unyt_array(np.full(30, 1e5), "Msun"), "birth_scale_factors": rng.uniform(0.1, 0.5, 30),
             "initial_masses": unyt.unyt_array(np.full(30, 1.2e5), "Msun")}
    path = tmp_path / "arepo.hdf5"
    write_arepo(path, boxsize=2 * unyt.kpc, gas=gas, stars=stars, softening=200 * unyt.pc, scale_factor=0.5,
                little_h=0.7)
    with h5py.File(path, "r") as fh:
        assert "SmoothingLength" not in fh["PartType0"]
        assert "GFM_StellarFormationTime" in fh["PartType4"] and "GFM_Metals" in fh["PartType0"]
    snap = snapcheck.open(path)
    assert snap.code == "Arepo"
    m = gas["masses"].to_value("g")
    rho = gas["densities"].to_value("g/cm**3")
    r_cell = np.cbrt(3 * m / (4 * np.pi * rho))
    np.testing.assert_allclose(snap.gas.kernel_support.to_value("cm"), r_cell, rtol=1e-10)
    np.testing.assert_allclose(snap.gas.smoothing_lengths.to_value("cm"), r_cell / 1.825742, rtol=1e-10)
    assert "Arepo has no smoothing length" in snap.gas.derived["kernel_support"]
    np.testing.assert_allclose(snap.gas.nH.to_value("cm**-3"), 0.75 * rho / M_H_G, rtol=1e-12)
    np.testing.assert_allclose(snap.stars.birth_scale_factors.d, stars["birth_scale_factors"], rtol=1e-15)
    ages = snap.cosmology.age(1 / stars["birth_scale_factors"] - 1).to("Myr").value
    np.testing.assert_allclose(snap.stars.birth_times.to_value("Myr"), ages, rtol=1e-4)
    np.testing.assert_allclose(snap.stars.initial_masses.to_value("Msun"), 1.2e5, rtol=1e-12)
    assert float(snap.resolution.h_min) == 0.0


# -- plain Gadget-2 -------------------------------------------------------------------------------
def test_plain_gadget2_uses_documented_default_units_and_accepts_overrides(tmp_path):
    gas = make_gas()
    path = tmp_path / "g2.hdf5"
    write_gadget2(path, boxsize=2 * unyt.kpc, time=100 * unyt.Myr, gas=gas)
    snap = snapcheck.open(path)
    assert snap.code == "Gadget-2"
    assert "default" in snap.units["system"]
    np.testing.assert_allclose(snap.gas.coordinates.to_value("kpc"), gas["coordinates"].d, rtol=1e-12)
    assert float(snap.time.to("Myr")) == pytest.approx(100.0, rel=1e-12)
    other = snapcheck.open(path, units={"length": 1 * unyt.Mpc, "mass": UM, "velocity": UV})
    np.testing.assert_allclose(other.gas.coordinates.to_value("kpc"), 1000 * raw(path, "PartType0/Coordinates"),
                               rtol=1e-12)
    assert "override" in other.units["system"]


# -- multi-file sets ----------------------------------------------------------------------------------
def test_multifile_gadget4_opens_by_member_or_stem_and_concatenates_in_order(tmp_path):
    gas = make_gas(301)
    single = tmp_path / "single.hdf5"
    write_gadget4(single, boxsize=2 * unyt.kpc, gas=gas, softening=100 * unyt.pc)
    stem = tmp_path / "snap_010"
    write_gadget4(str(stem) + ".hdf5", boxsize=2 * unyt.kpc, gas=gas, softening=100 * unyt.pc, nfiles=3)
    members = sorted(os.listdir(tmp_path))
    assert members == ["single.hdf5", "snap_010.0.hdf5", "snap_010.1.hdf5", "snap_010.2.hdf5"]
    reference = snapcheck.open(single)
    for target in (f"{stem}.1.hdf5", str(stem), f"{stem}.hdf5"):
        snap = snapcheck.open(target)
        assert len(snap.files) == 3 and len(snap.gas) == 301
        np.testing.assert_array_equal(snap.gas.coordinates.d, reference.gas.coordinates.d)
        np.testing.assert_array_equal(snap.gas.particle_ids.d, gas["particle_ids"])
    os.remove(f"{stem}.2.hdf5")
    with pytest.raises(MissingFileError, match=r"snap_010\.2\.hdf5.*member 2 of the 3-file"):
        snapcheck.open(f"{stem}.0.hdf5")


def test_multifile_swift_with_virtual_file_and_cells(tmp_path):
    gas = make_gas(400, box=3.0)
    path = tmp_path / "snap_0003.hdf5"
    write_swift(path, boxsize=3 * unyt.kpc, gas=gas, softening=200 * unyt.pc, h_min_ratio=0.1, cells=3, nfiles=2)
    virtual = snapcheck.open(path)
    member = snapcheck.open(tmp_path / "snap_0003.1.hdf5")
    # the virtual file is read through its members (the same rows in the same order)
    assert virtual.metadata.virtual and virtual.files == member.files and len(member.files) == 2
    assert virtual.filename == str(path)
    order = np.argsort(virtual.gas.particle_ids.d)
    np.testing.assert_allclose(virtual.gas.coordinates.d[order], gas["coordinates"].d, rtol=1e-12)
    np.testing.assert_array_equal(virtual.gas.particle_ids.d, member.gas.particle_ids.d)
    np.testing.assert_array_equal(virtual.gas.densities.d, member.gas.densities.d)
    # a region through the virtual file and through the members selects the same particles
    centre, radius = unyt.unyt_array([0.2, 0.2, 0.2], "kpc"), 0.6 * unyt.kpc
    ids_v = np.sort(virtual.region(centre, radius).gas.particle_ids.d)
    ids_m = np.sort(member.region(centre, radius).gas.particle_ids.d)
    d = gas["coordinates"].d - 0.2
    d -= 3.0 * np.round(d / 3.0)
    expected = np.sort(gas["particle_ids"][np.einsum("ij,ij->i", d, d) <= 0.36])
    np.testing.assert_array_equal(ids_v, expected)
    np.testing.assert_array_equal(ids_m, expected)
    os.remove(tmp_path / "snap_0003.1.hdf5")
    with pytest.raises(MissingFileError, match=r"snap_0003\.1\.hdf5"):
        snapcheck.open(path)


# -- round trips -------------------------------------------------------------------------------------
@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(n=st.integers(1, 60), seed=st.integers(0, 2**31 - 1), writer=st.sampled_from(["swift", "gadget4", "eagle"]),
       a=st.sampled_from([1.0, 0.5, 0.1]))
@pytest.mark.slow
def test_written_file_reads_back_identically(tmp_path, n, seed, writer, a):
    gas = make_gas(n, seed)
    path = tmp_path / f"rt_{writer}_{n}_{seed}_{a}.hdf5"
    kw = {} if a == 1.0 else {"scale_factor": a, "little_h": 0.7}
    fn = {"swift": write_swift, "gadget4": write_gadget4, "eagle": write_eagle}[writer]
    fn(path, boxsize=2 * unyt.kpc, time=None, gas=gas, softening=100 * unyt.pc, **kw)
    snap = snapcheck.open(path)
    assert len(snap.gas) == n
    for key, value in gas.items():
        got = getattr(snap.gas, key)
        if isinstance(value, unyt.unyt_array):
            np.testing.assert_allclose(got.to_value(value.units), value.d, rtol=1e-13, err_msg=key)
        else:
            np.testing.assert_array_equal(got.d, value, err_msg=key)
    assert float(snap.resolution.softening) == pytest.approx(100.0, rel=1e-13)


def test_gizmo_hydrogen_fraction_from_metallicity_columns(tmp_path):
    gas = make_gas(40)
    z = np.zeros((40, 11))
    z[:, 0], z[:, 1] = 0.02, 0.25  # GIZMO layout: [:, 0] total metals, [:, 1] helium
    gas["metallicities"] = z
    path = tmp_path / "gizmo_z.hdf5"
    write_gizmo(path, boxsize=2 * unyt.kpc, gas=gas)
    with h5py.File(path, "r+") as fh:  # FIRE-2 headers carry no GIZMO_version: the layout still tells
        del fh["Header"].attrs["GIZMO_version"]
    snap = snapcheck.open(path)
    assert snap.code == "GIZMO"
    np.testing.assert_allclose(snap.gas.nH.to_value("cm**-3"), 0.73 * gas["densities"].to_value("g/cm**3") / M_H_G,
                               rtol=1e-12)
    assert "1 - Z - Y" in snap.gas.derived["nH"]


def test_mass_table_gives_masses_and_particle_mass(tmp_path):
    gas = make_gas(30)
    dm = {"coordinates": unyt.unyt_array(np.random.default_rng(1).random((20, 3)), "kpc")}
    path = tmp_path / "g2_table.hdf5"
    write_gadget2(path, boxsize=2 * unyt.kpc, gas=gas, dark_matter=dm,
                  mass_table={"gas": 2e5 * unyt.Msun, "dark_matter": 1e6 * unyt.Msun}, scale_factor=0.5, little_h=0.7)
    with h5py.File(path, "r") as fh:
        assert "Masses" not in fh["PartType1"]
        table = fh["Header"].attrs["MassTable"]
    snap = snapcheck.open(path)
    # MassTable is in UnitMass / h
    assert table[1] * UM / 0.7 / float(unyt.unyt_quantity(1, "Msun").to("g")) == pytest.approx(1e6, rel=1e-9)
    np.testing.assert_allclose(snap.dark_matter.masses.to_value("Msun"), 1e6, rtol=1e-9)
    assert "MassTable" in snap.dark_matter.derived["masses"]
    assert snap.resolution_parameters["particle_mass"][1] == "Header/MassTable[0]"
    assert float(snap.resolution_parameters["particle_mass"][0].to("Msun")) == pytest.approx(2e5, rel=1e-9)


def test_swift_snapshot_units_differ_from_internal_units(tmp_path):
    # SWIFT converts particle arrays, BoxSize and Time to the snapshot units (/Units) but writes
    # /GravityScheme, /Parameters and Header/InitialMassTable in internal units (/InternalCodeUnits)
    gas = make_gas(50)
    path = tmp_path / "units.hdf5"
    write_swift(path, boxsize=2 * unyt.kpc, time=30 * unyt.Myr, gas=gas, softening=200 * unyt.pc, h_min_ratio=0.1)
    with h5py.File(path, "r+") as fh:
        fh["Units"].attrs["Unit length in cgs (U_L)"] = np.array([1000 * SWIFT_UNITS["length"]])  # Mpc
        fh["Units"].attrs["Unit time in cgs (U_t)"] = np.array([1000 * SWIFT_UNITS["length"] / 1e5])
        fh["Header"].attrs["BoxSize"] = fh["Header"].attrs["BoxSize"] / 1000
        fh["Header"].attrs["Time"] = fh["Header"].attrs["Time"] / 1000
        for name in ("Coordinates", "SmoothingLengths"):
            fh[f"PartType0/{name}"][...] = fh[f"PartType0/{name}"][...] / 1000
        rho = fh["PartType0/Densities"]
        rho[...] = rho[...] * 1000**3
    snap = snapcheck.open(path)
    np.testing.assert_allclose(snap.gas.coordinates.to_value("kpc"), gas["coordinates"].d, rtol=1e-12)
    np.testing.assert_allclose(snap.gas.densities.to_value("g/cm**3"), gas["densities"].d, rtol=1e-12)
    np.testing.assert_allclose(snap.boxsize.to_value("kpc"), 2.0, rtol=1e-12)
    assert float(snap.time.to("Myr")) == pytest.approx(30.0, rel=1e-12)
    res = snap.resolution
    assert float(res.softening.to("pc")) == pytest.approx(200.0, rel=1e-12)
    assert float(res.particle_mass.to("Msun")) == pytest.approx(float(np.median(gas["masses"].d)), rel=1e-12)


def test_multifile_set_opens_from_its_snapdir(tmp_path):
    snapdir = tmp_path / "snapdir_007"
    snapdir.mkdir()
    gas = make_gas(90)
    write_gadget4(snapdir / "snapshot_007.hdf5", boxsize=2 * unyt.kpc, gas=gas, softening=100 * unyt.pc, nfiles=2)
    snap = snapcheck.open(snapdir)
    assert len(snap.files) == 2 and len(snap.gas) == 90
    np.testing.assert_array_equal(snap.gas.particle_ids.d, gas["particle_ids"])
