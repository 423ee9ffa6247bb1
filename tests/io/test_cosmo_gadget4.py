"""The Gadget-4 reader on GADGET-4's cosmological 2-file outputs (fixtures/gadget4_cosmo, see its README).

Exact checks: a direct h5py read, physical CGS = value x a^a_scaling x h^h_scaling x to_cgs (a =
Header/Time, h = Parameters/HubbleParam). README values in M_sun and pc use GADGET's own
M_sun = 1.989e33 g and pc = 3.085678e18 cm, so they are compared in CGS with those constants.
"""

from __future__ import annotations

import shutil

import h5py
import numpy as np
import pytest
import unyt

import snapcheck

PC_G4 = 3.085678e18  # GADGET-4 src/data/constants.h PARSEC
MSUN_G4 = 1.989e33  # SOLAR_MASS
OUTPUTS = {  # name: (a, z, physical box [kpc], softening [kpc], mean gas density [Msun/pc^3], median, max)
    "snapshot_000": (0.09980825676448149, 9.019211159650947, 1472.7498, 2.356400, 6.184634e-6, 6.622639e-6, 4.358621e-5),
    "snapshot_003": (0.28571428571428564, 2.500000000000001, 4215.9405, 4.721853, 2.636438e-7, 4.653449e-7, 1.166328e-4),
}
NAMED = {  # README section 5: ParticleID -> (position [kpc], rho [Msun/pc^3], H [pc])
    "snapshot_000": {13825: ((1458.2782, 1454.6196, 1458.6456), 2.224652e-05, 99379.99),
                     15226: ((108.4695, 638.6818, 492.1588), 6.587144e-06, 149145.12),
                     15816: ((160.0885, 617.4966, 1424.3279), 1.607361e-05, 110778.95),
                     19845: ((581.5326, 609.4990, 1182.4110), 2.655326e-06, 201871.58),
                     23510: ((922.2814, 1114.8895, 776.7817), 1.278375e-05, 119556.99)},
    "snapshot_003": {13825: ((110.6586, 12.1199, 75.8919), 1.048178e-05, 127760.36),
                     15226: ((410.1174, 2076.9184, 1181.8279), 4.654280e-07, 360517.61),
                     15816: ((487.7870, 1971.5609, 79.6707), 1.166328e-04, 57227.47),
                     19845: ((1641.7140, 1837.8218, 3281.4135), 5.135902e-08, 752307.12),
                     23510: ((2502.5017, 3065.3474, 2275.1929), 1.593507e-05, 111071.26)},
}


def _dir(name):
    return "snapdir_" + name.split("_")[1]


def _members(fixture_file, name):
    return [fixture_file(f"gadget4_cosmo/{_dir(name)}/{name}.{i}.hdf5") for i in (0, 1)]


def _paths(fixture_file, name):
    members = _members(fixture_file, name)
    return {"member0": members[0], "member1": members[1], "stem": members[0].parent / name,
            "snapdir": members[0].parent}


def _direct(path, dataset):
    with h5py.File(path, "r") as fh:
        a = float(fh["Header"].attrs["Time"])
        h = float(fh["Parameters"].attrs["HubbleParam"])
        ds = fh[dataset]
        return ds[...].astype(np.float64) * a ** float(ds.attrs["a_scaling"]) * h ** float(ds.attrs["h_scaling"]) \
            * float(ds.attrs["to_cgs"])


@pytest.mark.parametrize("name", sorted(OUTPUTS))
def test_header_cosmology_box_and_softening_equal_the_readme(fixture_file, name):
    a, z, box_kpc, eps_kpc = OUTPUTS[name][:4]
    for how, path in _paths(fixture_file, name).items():
        snap = snapcheck.open(path)
        assert snap.code == "Gadget-4" and len(snap.files) == 2, how
        assert snap.scale_factor == a and snap.redshift == z and snap.little_h == 0.6777
        assert snap.particle_counts == {"gas": 13824, "dark_matter": 13824}
        assert float(snap.cosmology.H0.to_value("km/(s*Mpc)")) == pytest.approx(67.77, rel=1e-12)
        assert (snap.cosmology.Om0, snap.cosmology.Ob0) == (0.307, 0.0482519)
        np.testing.assert_allclose(snap.boxsize.to_value("cm"), 10000 * a / 0.6777 * 3.085678e21, rtol=1e-12)
        np.testing.assert_allclose(snap.boxsize.to_value("cm") / (1e3 * PC_G4), box_kpc, rtol=1e-7)
        res = snap.resolution
        assert float(res.softening.to_value("cm")) / (1e3 * PC_G4) == pytest.approx(eps_kpc, rel=1e-6)
        regime = "SofteningComovingClass0" if a * 16 < 3.2 else "SofteningMaxPhysClass0"
        assert regime in res.sources["softening"]
        assert float(res.h_min) == 0 and "MinGasHsmlFractional" in res.sources["h_min"]
        assert res.kernel == "cubic_spline" and "Gadget-4 default" in res.sources["kernel"]
    # the same cosmology as the SWIFT set: the cosmic time at z = 2.5 equals SWIFT's Header/Time
    if name == "snapshot_003":
        swift = snapcheck.open(fixture_file("swift_cosmo/snap_0003/snap_0003.hdf5"))
        assert float(snap.time.to("Myr")) == pytest.approx(float(swift.time.to("Myr")), rel=1e-6)


@pytest.mark.parametrize("name", sorted(OUTPUTS))
def test_columns_equal_direct_h5py_read_for_every_member_and_the_stem(fixture_file, name):
    members = _members(fixture_file, name)
    columns = {"coordinates": ("Coordinates", "cm"), "velocities": ("Velocities", "cm/s"), "masses": ("Masses", "g"),
               "densities": ("Density", "g/cm**3"), "kernel_support": ("SmoothingLength", "cm"),
               "internal_energies": ("InternalEnergy", "cm**2/s**2"), "pressures": ("Pressure", "g/(cm*s**2)")}
    gas_ids = np.concatenate([h5py.File(m, "r")["PartType0/ParticleIDs"][...] for m in members])
    dm_ids = np.concatenate([h5py.File(m, "r")["PartType1/ParticleIDs"][...] for m in members])
    for how, path in _paths(fixture_file, name).items():
        snap = snapcheck.open(path)
        for column, (dataset, unit) in columns.items():
            expected = np.concatenate([_direct(m, f"PartType0/{dataset}") for m in members])
            np.testing.assert_allclose(getattr(snap.gas, column).to_value(unit), expected, rtol=1e-12,
                                       err_msg=f"{how} {column}")
        for column, unit in (("coordinates", "cm"), ("velocities", "cm/s")):
            expected = np.concatenate([_direct(m, f"PartType1/{column.capitalize()}") for m in members])
            np.testing.assert_allclose(getattr(snap.dark_matter, column).to_value(unit), expected, rtol=1e-12)
        # DM masses only in MassTable[1], in 1e10 Msun/h
        np.testing.assert_allclose(snap.dark_matter.masses.to_value("g"), 0.5193587737 * 1.989e43 / 0.6777, rtol=1e-9)
        np.testing.assert_array_equal(snap.gas.particle_ids.d, gas_ids)
        np.testing.assert_array_equal(snap.dark_matter.particle_ids.d, dm_ids)
        # smoothing_lengths in SWIFT's h convention: H / gamma_k of the cubic spline
        np.testing.assert_allclose(snap.gas.smoothing_lengths.d * 1.825742, snap.gas.kernel_support.d, rtol=1e-6)


@pytest.mark.parametrize("name", sorted(OUTPUTS))
def test_named_particles_and_density_statistics_equal_the_readme(fixture_file, name):
    snap = snapcheck.open(_paths(fixture_file, name)["stem"])
    gas = snap.gas
    ids = gas.particle_ids.d
    rho = gas.densities.to_value("g/cm**3") * PC_G4**3 / MSUN_G4
    for pid, (pos_kpc, rho_ref, support_pc) in NAMED[name].items():
        i = int(np.flatnonzero(ids == pid)[0])
        np.testing.assert_allclose(gas.coordinates[i].to_value("cm") / (1e3 * PC_G4), pos_kpc, rtol=1e-7, atol=1e-4)
        assert rho[i] == pytest.approx(rho_ref, rel=1e-6)
        assert gas.kernel_support[i].to_value("cm") / PC_G4 == pytest.approx(support_pc, rel=1e-7, abs=0.006)
    mean, median, top = OUTPUTS[name][4:]
    volume = float(np.prod(snap.boxsize.to_value("cm"))) / PC_G4**3
    assert float(gas.masses.to_value("g").sum()) / MSUN_G4 / volume == pytest.approx(mean, rel=1e-6)
    assert np.median(rho) == pytest.approx(median, rel=1e-6)
    assert rho.max() == pytest.approx(top, rel=1e-6)
    support = {"snapshot_000": 79421.3, "snapshot_003": 57227.5}[name]
    assert gas.kernel_support.to_value("cm").min() / PC_G4 == pytest.approx(support, abs=0.06)


def test_temperatures_state_gadgets_mu(fixture_file, tmp_path):
    snap = snapcheck.open(_paths(fixture_file, "snapshot_003")["stem"])
    how = snap.gas.derived["temperatures"]
    assert "no ElectronAbundance" in how and "0.76" in how and "src/data/constants.h" in how
    u = snap.gas.internal_energies.to_value("cm**2/s**2")
    mu = 4 / (1 + 3 * 0.76)
    np.testing.assert_allclose(snap.gas.temperatures.to_value("K"), (2 / 3) * mu * 1.67262178e-24 * u / 1.38065e-16,
                               rtol=1e-12)
    # with ElectronAbundance, mu = 4 / (1 + 3 X_H + 4 X_H n_e) (GADGET-4 src/cooling_sfr/cooling.cc)
    path = tmp_path / "with_ne.hdf5"
    shutil.copy(_members(fixture_file, "snapshot_003")[0], path)
    with h5py.File(path, "r+") as fh:
        n = fh["PartType0/Masses"].shape[0]
        n_e = np.linspace(0.0, 1.2, n)
        fh["PartType0/ElectronAbundance"] = n_e
        fh["Header"].attrs["NumFilesPerSnapshot"] = 1
        fh["Header"].attrs["NumPart_Total"] = fh["Header"].attrs["NumPart_ThisFile"]
    one = snapcheck.open(path)
    assert "from electron_abundances" in one.gas.derived["temperatures"]
    u1 = one.gas.internal_energies.to_value("cm**2/s**2")
    expected = (2 / 3) * 4 / (1 + 3 * 0.76 + 4 * 0.76 * n_e) * 1.67262178e-24 * u1 / 1.38065e-16
    np.testing.assert_allclose(one.gas.temperatures.to_value("K"), expected, rtol=1e-12)


@pytest.mark.parametrize("name", sorted(OUTPUTS))
def test_comoving_values_are_physical_over_a_and_h_powers(fixture_file, name):
    snap = snapcheck.open(_paths(fixture_file, name)["member1"])
    a, h = snap.scale_factor, snap.little_h
    members = _members(fixture_file, name)
    for column, dataset, unit in (("coordinates", "Coordinates", "cm"), ("densities", "Density", "g/cm**3"),
                                  ("velocities", "Velocities", "cm/s"), ("kernel_support", "SmoothingLength", "cm"),
                                  ("masses", "Masses", "g")):
        with h5py.File(members[0], "r") as fh:
            attrs = fh[f"PartType0/{dataset}"].attrs
            n, m, to_cgs = float(attrs["a_scaling"]), float(attrs["h_scaling"]), float(attrs["to_cgs"])
        assert snap.gas.comoving_exponents(column) == (n, m)
        comoving = snap.gas.comoving(column)
        np.testing.assert_allclose(comoving.to_value(unit) * a**n * h**m, getattr(snap.gas, column).to_value(unit),
                                   rtol=1e-12)
        raw = np.concatenate([h5py.File(f, "r")[f"PartType0/{dataset}"][...] for f in members]) * to_cgs
        np.testing.assert_allclose(comoving.to_value(unit), raw, rtol=1e-12)
    assert snap.gas.comoving_exponents("coordinates") == (1.0, -1.0)
    assert snap.gas.comoving_exponents("velocities") == (0.5, 0.0)


def test_region_across_the_two_files_is_the_exact_periodic_selection(fixture_file):
    paths = _paths(fixture_file, "snapshot_003")
    full = snapcheck.open(paths["stem"])
    box = full.boxsize.to_value("kpc")
    x = full.gas.coordinates.to_value("kpc")
    ids = full.gas.particle_ids.d
    for centre, radius in ((x[np.argmax(full.gas.densities.d)], 400.0), (box * 0.999, 600.0)):
        d = x - centre
        d -= box * np.round(d / box)
        expected = np.sort(ids[np.einsum("ij,ij->i", d, d) <= radius**2])
        assert len(expected) > 0
        for how, path in paths.items():
            region = snapcheck.open(path).region(unyt.unyt_array(centre, "kpc"), radius * unyt.kpc)
            np.testing.assert_array_equal(np.sort(region.gas.particle_ids.d), expected, err_msg=how)
            assert region.resolution == full.resolution
