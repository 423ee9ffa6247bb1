"""The SWIFT reader on SWIFT's cosmological multi-file outputs (fixtures/swift_cosmo, see its README).

Reference values: the README's tables (the run's own definitions); exact checks: a direct h5py
read with each dataset's own attributes, physical CGS = value x F x a^(a-scale exponent).
"""

from __future__ import annotations

import shutil

import h5py
import numpy as np
import pytest
import unyt

import snapcheck

F_KEY = "Conversion factor to CGS (not including cosmological corrections)"
PC_CM = 3.08567758149e18  # the README's parsec (= /Units U_L / 1e6)
MSUN_G = 1.98841e33  # /Units U_M / 1e10
GAMMA_K = 1.936492  # HydroScheme 'Kernel gamma' (Wendland C2)
OUTPUTS = {
    # name: (Header Scale-factor, Redshift, Time [U_t], box [kpc], eps gas [kpc], h_min [pc], n at h_min)
    "snap_0000": (0.09999999999999998, 9.000000000000002, 0.00056123, 800.000, 1.500, 232.379, 0),
    "snap_0003": (0.28571428571428564, 2.500000000000001, 0.00268819, 2285.714, 3.000, 464.758, 615),
}
NAMED = {  # README section 6: ParticleID -> (position [kpc], rho [Msun/pc^3], h [pc])
    "snap_0000": {1: ((53.2265, 7.8038, 4.4259), 7.475691e-06, 38568.14),
                  217: ((793.4594, 333.3365, 32.6906), 5.191807e-06, 43556.37),
                  962: ((1.0458, 540.4170, 82.1130), 1.720071e-05, 29214.79),
                  5505: ((312.1541, 422.1307, 270.8041), 1.652975e-06, 63780.75),
                  11857: ((702.9992, 501.0904, 36.4074), 3.419386e-05, 23234.29)},
    "snap_0003": {1: ((289.5846, 79.0220, 2221.3674), 6.320476e-06, 40788.17),
                  217: ((2153.3997, 1077.1643, 193.0515), 1.070427e-06, 73726.02),
                  962: ((2171.2955, 1510.7329, 244.6719), 1.268433e+02, 464.76),
                  5505: ((869.8492, 1106.3991, 713.3003), 2.468467e-08, 259001.99),
                  11857: ((2170.7126, 1509.8957, 245.2747), 1.223623e+00, 705.10)},
}


def _paths(fixture_file, name):
    """The three ways to name one output: virtual file, a member, the stem."""
    virtual = fixture_file(f"swift_cosmo/{name}/{name}.hdf5")
    member = fixture_file(f"swift_cosmo/{name}/{name}.1.hdf5")
    return {"virtual": virtual, "member": member, "stem": virtual.with_suffix("")}


def _direct(path, dataset):
    """Physical CGS values read with h5py: value x F x a^(a-scale exponent), a from the header."""
    with h5py.File(path, "r") as fh:
        a = float(fh["Header"].attrs["Scale-factor"][0])
        ds = fh[dataset]
        assert float(ds.attrs["h-scale exponent"][0]) == 0.0
        return ds[...].astype(np.float64) * float(ds.attrs[F_KEY][0]) * a ** float(ds.attrs["a-scale exponent"][0])


def _members(fixture_file, name):
    return [fixture_file(f"swift_cosmo/{name}/{name}.{i}.hdf5") for i in (0, 1)]


@pytest.mark.parametrize("name", sorted(OUTPUTS))
def test_header_cosmology_and_box_equal_the_readme(fixture_file, name):
    a, z, time_ut, box_kpc = OUTPUTS[name][:4]
    for how, path in _paths(fixture_file, name).items():
        snap = snapcheck.open(path)
        assert snap.code == "SWIFT" and snap.scale_factor == a and snap.redshift == z, how
        assert snap.particle_counts == {"gas": 13824, "dark_matter": 13824}, how
        assert snap.little_h == 0.6777
        assert float(snap.cosmology.H0.to_value("km/(s*Mpc)")) == pytest.approx(67.77, rel=1e-12)
        assert snap.cosmology.Om0 == pytest.approx(0.307, rel=1e-12)
        u_t = snap.units["time_s"]
        assert float(snap.time.to_value("s")) == pytest.approx(time_ut * u_t, rel=1e-5)  # README: 6 digits
        np.testing.assert_allclose(snap.boxsize.to_value("kpc"), box_kpc, rtol=1e-6)
        # exactly BoxSize x U_L x a
        np.testing.assert_allclose(snap.boxsize.to_value("cm"), 8.0 * 3.08567758149e24 * a, rtol=1e-12)
        assert snap.periodic


@pytest.mark.parametrize("name", sorted(OUTPUTS))
@pytest.mark.parametrize("ptype, group, columns", [
    ("gas", "PartType0", {"coordinates": ("Coordinates", "cm"), "densities": ("Densities", "g/cm**3"),
                          "smoothing_lengths": ("SmoothingLengths", "cm"), "masses": ("Masses", "g"),
                          "velocities": ("Velocities", "cm/s"), "internal_energies": ("InternalEnergies", "cm**2/s**2"),
                          "softenings": ("Softenings", "cm")}),
    ("dark_matter", "PartType1", {"coordinates": ("Coordinates", "cm"), "masses": ("Masses", "g"),
                                  "velocities": ("Velocities", "cm/s")}),
])
def test_columns_equal_direct_h5py_read_for_virtual_member_and_stem(fixture_file, name, ptype, group, columns):
    members = _members(fixture_file, name)
    for how, path in _paths(fixture_file, name).items():
        ps = snapcheck.open(path)[ptype]
        for column, (dataset, unit) in columns.items():
            expected = np.concatenate([_direct(m, f"{group}/{dataset}") for m in members])
            np.testing.assert_allclose(getattr(ps, column).to_value(unit), expected, rtol=1e-12,
                                       err_msg=f"{how} {column}")
        ids = np.concatenate([h5py.File(m, "r")[f"{group}/ParticleIDs"][...] for m in members])
        np.testing.assert_array_equal(ps.particle_ids.d, ids)
    # the virtual file's rows are the members' rows in order (README section 4)
    np.testing.assert_allclose(_direct(_paths(fixture_file, name)["virtual"], f"{group}/Coordinates"),
                               np.concatenate([_direct(m, f"{group}/Coordinates") for m in members]), rtol=0)


@pytest.mark.parametrize("name", sorted(OUTPUTS))
def test_named_particles_and_density_statistics_equal_the_readme(fixture_file, name):
    snap = snapcheck.open(_paths(fixture_file, name)["virtual"])
    gas = snap.gas
    ids = gas.particle_ids.d
    for pid, (pos_kpc, rho, h_pc) in NAMED[name].items():
        i = int(np.flatnonzero(ids == pid)[0])
        np.testing.assert_allclose(gas.coordinates[i].to_value("cm") / (1e3 * PC_CM), pos_kpc, rtol=2e-6, atol=1e-4)
        assert gas.densities[i].to_value("g/cm**3") * PC_CM**3 / MSUN_G == pytest.approx(rho, rel=1e-6)
        assert gas.smoothing_lengths[i].to_value("cm") / PC_CM == pytest.approx(h_pc, rel=1e-6, abs=0.006)  # README: 0.01 pc
        assert gas.kernel_support[i].to_value("cm") / PC_CM == pytest.approx(GAMMA_K * h_pc, rel=1e-6, abs=0.012)
    rho = gas.densities.to_value("g/cm**3") * PC_CM**3 / MSUN_G
    mean = {"snap_0000": 6.150489e-6, "snap_0003": 2.637022e-7}[name]
    top = {"snap_0000": 1.198860e-2, "snap_0003": 129.0822}[name]
    median = {"snap_0000": 7.404245e-6, "snap_0003": 1.070288e-6}[name]
    volume_pc3 = float(np.prod(snap.boxsize.to_value("cm"))) / PC_CM**3
    assert float(gas.masses.to_value("g").sum()) / MSUN_G / volume_pc3 == pytest.approx(mean, rel=1e-6)
    assert rho.max() == pytest.approx(top, rel=1e-6)
    assert np.median(rho) == pytest.approx(median, rel=1e-6)


@pytest.mark.parametrize("name", sorted(OUTPUTS))
def test_softening_and_h_min_in_effect_with_their_sources(fixture_file, name):
    a, _, _, _, eps_kpc, h_min_pc, n_at = OUTPUTS[name]
    for how, path in _paths(fixture_file, name).items():
        snap = snapcheck.open(path)
        res = snap.resolution
        assert float(res.softening.to_value("cm")) / (1e3 * PC_CM) == pytest.approx(eps_kpc, rel=1e-6), how
        assert float(res.h_min.to_value("cm")) / PC_CM == pytest.approx(h_min_pc, rel=1e-6), how
        assert res.h_min_ratio == pytest.approx(0.1, rel=1e-6)
        # the value in effect is SWIFT's own per-step softening (the gas Softenings dataset) x a
        eps_file = _direct(_members(fixture_file, name)[0], "PartType0/Softenings")[0]
        assert float(res.softening.to_value("cm")) == pytest.approx(eps_file, rel=1e-12)
        assert res.sources["softening"].startswith("in effect at this output: PartType0/Softenings")
        assert "header-a rule" in res.sources["softening"]
        assert "in effect" in res.sources["h_min"] and "h_min_ratio" in res.sources["h_min"]
        # comoving h_min (README: 2.3237897e-3 / 1.6266528e-3 cMpc)
        comoving = {"snap_0000": 2.3237897e-3, "snap_0003": 1.6266528e-3}[name]
        assert float(res.h_min.to_value("cm")) / a / 3.08567758149e24 == pytest.approx(comoving, rel=1e-6)
        h = snap.gas.smoothing_lengths.to_value("pc")
        assert int(np.count_nonzero(h <= float(res.h_min.to("pc")) * (1 + 1e-4))) == n_at
    # SWIFT's own clamp: at z = 2.5 the smallest stored h is h_min (README: min SmoothingLengths 1.6266529e-3)
    if n_at:
        assert h.min() == pytest.approx(float(res.h_min.to("pc")), rel=1e-6)


def _mid_run_copy(fixture_file, tmp_path, factor, drop_softenings=False):
    """snap_0003 with the header's scale factor multiplied by ``factor``, as in a mid-run output whose
    last step ended before the output time (README section 5): Softenings and SmoothingLengths keep
    SWIFT's per-step values, only the header a changes."""
    src = fixture_file("swift_cosmo/snap_0003/snap_0003.hdf5").parent
    out = tmp_path / "snap_0003"
    shutil.copytree(src, out)
    for path in sorted(out.glob("*.hdf5")):
        with h5py.File(path, "r+") as fh:
            for group in ("Header", "Cosmology"):
                a = fh[group].attrs["Scale-factor"] * factor
                fh[group].attrs["Scale-factor"] = a
                fh[group].attrs["Redshift"] = 1.0 / a - 1.0
            if drop_softenings:
                del fh["PartType0/Softenings"]
    return out / "snap_0003.hdf5"


def _clamped_by_swift(path):
    """Particles SWIFT held at h_min: comoving h within SWIFT's h_tolerance 1e-4 of the smallest one."""
    with h5py.File(path, "r") as fh:
        h = fh["PartType0/SmoothingLengths"][...].astype(np.float64)
    return int(np.count_nonzero(h <= h.min() * (1 + 1e-4)))


@pytest.mark.parametrize("factor", [1 + 5e-5, 1 + 3e-4, 1 - 3e-4])
def test_mid_run_at_h_min_count_equals_particles_swift_clamped(fixture_file, tmp_path, factor):
    path = _mid_run_copy(fixture_file, tmp_path, factor)
    snap = snapcheck.open(path)
    res = snap.resolution
    h = snap.gas.smoothing_lengths.to_value("pc")
    at_h_min = int(np.count_nonzero(h <= float(res.h_min.to("pc")) * (1 + 1e-4)))
    assert at_h_min == _clamped_by_swift(path) == 615
    # the header-a rule (physical h_min fixed at 464.758 pc) is off by the factor and would miss them
    rule_pc = 0.1 * 3 * 3000.0 / GAMMA_K * (3.08567758149e24 / 1e6 / PC_CM)
    assert float(res.h_min.to("pc")) / rule_pc == pytest.approx(factor, rel=1e-6)
    rule_count = int(np.count_nonzero(h <= rule_pc * (1 + 1e-4)))
    assert (rule_count == 0) if factor > 1 + 1e-4 else (rule_count == 615)
    assert "header-a rule" in res.sources["softening"] and "gives 3000 pc" in res.sources["softening"]


def test_mid_run_without_softenings_uses_the_runs_own_clamp(fixture_file, tmp_path):
    path = _mid_run_copy(fixture_file, tmp_path, 1 + 3e-4, drop_softenings=True)
    snap = snapcheck.open(path)
    res = snap.resolution
    h = snap.gas.smoothing_lengths.to_value("pc")
    assert float(res.h_min.to("pc")) == h.min()
    assert int(np.count_nonzero(h <= float(res.h_min.to("pc")) * (1 + 1e-4))) == _clamped_by_swift(path) == 615
    assert "clamp" in res.sources["h_min"] and "header-a rule" in res.sources["h_min"]
    # eps in effect follows from h_min = 0.1 x 3 eps / gamma_k
    assert float(res.softening.to("pc")) == pytest.approx(float(res.h_min.to("pc")) * GAMMA_K / 0.3, rel=1e-6)


def test_without_softenings_or_particles_at_h_min_the_rule_is_used(fixture_file, tmp_path):
    path = _mid_run_copy(fixture_file, tmp_path, 1.01, drop_softenings=True)  # clamp 1 % off: not h_min
    res = snapcheck.open(path).resolution
    assert res.sources["softening"].startswith("GravityScheme 'Maximal physical baryon softening")
    assert "header-a rule" in res.sources["softening"]
    assert float(res.softening.to_value("cm")) == pytest.approx(0.003 * 3.08567758149e24, rel=1e-6)


def _shift(x, centre, box):
    d = x - centre
    return d - box * np.round(d / box)


@pytest.mark.parametrize("name", sorted(OUTPUTS))
def test_region_reads_across_members_return_the_exact_periodic_selection(fixture_file, name):
    paths = _paths(fixture_file, name)
    full = snapcheck.open(paths["virtual"])
    box = full.boxsize.to_value("kpc")
    for ptype in ("gas", "dark_matter"):
        x = full[ptype].coordinates.to_value("kpc")
        ids = full[ptype].particle_ids.d
        # a sphere around the densest clump, and one on a box corner (wraps in all three axes)
        for centre, radius in ((x[np.argmax(full.gas.densities.d)] if ptype == "gas" else x[0], 300.0),
                               (np.zeros(3), 0.2 * box[0])):
            d = _shift(x, centre, box)
            expected = np.sort(ids[np.einsum("ij,ij->i", d, d) <= radius**2])
            assert len(expected) > 0
            for how, path in paths.items():
                region = snapcheck.open(path).region(unyt.unyt_array(centre, "kpc"), radius * unyt.kpc)
                np.testing.assert_array_equal(np.sort(region[ptype].particle_ids.d), expected, err_msg=how)
                got = region[ptype].coordinates.to_value("kpc")
                assert np.all(np.einsum("ij,ij->i", *(2 * [_shift(got, centre, box)])) <= radius**2)
        lower, upper = box * 0.9, box * 1.15  # a box across the periodic faces
        d = _shift(x, (lower + upper) / 2, box)
        expected = np.sort(ids[np.all(np.abs(d) <= (upper - lower) / 2, axis=1)])
        for how, path in paths.items():
            region = snapcheck.open(path).region(box=(unyt.unyt_array(lower, "kpc"), unyt.unyt_array(upper, "kpc")))
            np.testing.assert_array_equal(np.sort(region[ptype].particle_ids.d), expected, err_msg=how)
    # the region's resolution is the whole snapshot's
    assert snapcheck.open(paths["member"]).region(np.zeros(3) * unyt.kpc, 1 * unyt.kpc).resolution == full.resolution


def test_temperatures_from_internal_energy_use_swifts_mu_and_regimes(fixture_file, tmp_path):
    src = fixture_file("swift_cosmo/snap_0003/snap_0003.0.hdf5")
    path = tmp_path / "no_temperatures.hdf5"  # a single file: not part of a set
    shutil.copy(src, path)
    with h5py.File(path, "r+") as fh:
        stored = fh["PartType0/Temperatures"][...].astype(np.float64)
        del fh["PartType0/Temperatures"]
        fh["Header"].attrs["NumFilesPerSnapshot"] = [1]
    snap = snapcheck.open(path)
    how = snap.gas.derived["temperatures"]
    assert "src/hydro_properties.c" in how and "1.2285" in how and "0.5917" in how
    T = snap.gas.temperatures.to_value("K")
    np.testing.assert_allclose(T, stored, rtol=2e-6)  # SWIFT's Temperatures (float32)
    # both regimes occur in this member: the 100 K floor (neutral mu) and shock-heated gas (ionised mu)
    assert np.isclose(stored, 100.0, rtol=1e-4).sum() > 1000 and (stored > 1e5).sum() > 10
    neutral_only = (2 / 3) * snap.gas.internal_energies.to_value("cm**2/s**2") * 1.67262192369e-24 / 1.380649e-16 * 1.2285
    assert np.all(np.abs(T / neutral_only - 1)[stored > 1e5] > 0.5)  # mu = 1.28 (or 1.2285) would be 2x off
    assert snapcheck.io.mu.swift_mu(0.752) == pytest.approx((4 / (1 + 3 * 0.752), 4 / (8 - 5 * 0.248)), rel=1e-15)
    # the example: u of 100.7 K neutral gas
    assert snap.metadata.derivations["mu"].temperatures(
        np.array([100.7 * 1.380649e-16 / (2 / 3 * 1.67262192369e-24 * 4 / (1 + 3 * 0.752))]))[0] == pytest.approx(
        100.7, rel=1e-6)


def test_kernel_without_hydroscheme_comes_from_configuration_options(fixture_file, tmp_path):
    path = tmp_path / "no_hydroscheme.hdf5"
    shutil.copy(fixture_file("swift_cosmo/snap_0000/snap_0000.0.hdf5"), path)
    with h5py.File(path, "r+") as fh:
        del fh["HydroScheme"]
        fh["Header"].attrs["NumFilesPerSnapshot"] = [1]
        config = fh["Code"].attrs["Configuration options"]
    snap = snapcheck.open(path)
    assert snap.kernel == "wendland_c2"
    assert snap.resolution.kernel == "wendland_c2"
    assert "--with-kernel=wendland-C2" in snap.resolution.sources["kernel"]
    with h5py.File(path, "r+") as fh:
        fh["Code"].attrs["Configuration options"] = config.replace(b"--with-kernel=wendland-C2 ", b"")
    snap = snapcheck.open(path)
    assert snap.kernel == "cubic_spline" and "SWIFT default" in snap.resolution.sources["kernel"]
    assert snap.gas.kernel_support[0].v == pytest.approx(snap.gas.smoothing_lengths[0].v * 1.825742, rel=1e-6)


@pytest.mark.parametrize("name", sorted(OUTPUTS))
def test_comoving_values_are_physical_over_a_power_of_a(fixture_file, name):
    paths = _paths(fixture_file, name)
    snap = snapcheck.open(paths["stem"])
    a = snap.scale_factor
    members = _members(fixture_file, name)
    for column, dataset, unit in (("coordinates", "Coordinates", "cm"), ("densities", "Densities", "g/cm**3"),
                                  ("smoothing_lengths", "SmoothingLengths", "cm"),
                                  ("internal_energies", "InternalEnergies", "cm**2/s**2"), ("masses", "Masses", "g")):
        with h5py.File(members[0], "r") as fh:
            n = float(fh[f"PartType0/{dataset}"].attrs["a-scale exponent"][0])
        assert snap.gas.comoving_exponents(column) == (n, 0.0)
        comoving = snap.gas.comoving(column)
        physical = getattr(snap.gas, column)
        assert comoving.units == physical.units
        np.testing.assert_allclose(comoving.to_value(unit) * a**n, physical.to_value(unit), rtol=1e-12)
        raw = np.concatenate([h5py.File(m, "r")[f"PartType0/{dataset}"][...].astype(np.float64)
                              * float(h5py.File(m, "r")[f"PartType0/{dataset}"].attrs[F_KEY][0]) for m in members])
        np.testing.assert_allclose(comoving.to_value(unit), raw, rtol=1e-12)
    assert (snap.gas.comoving_exponents("coordinates"), snap.gas.comoving_exponents("densities")) == ((1.0, 0.0), (-3.0, 0.0))
    with pytest.raises(snapcheck.errors.FieldNotFoundError, match="comoving"):
        snap.gas.comoving("nH")  # derived: no file exponent


def test_info_shows_the_values_in_effect_the_rule_and_mu(fixture_file, capsys):
    from snapcheck.cli import main

    assert main(["info", str(fixture_file("swift_cosmo/snap_0003/snap_0003.1.hdf5"))]) == 0
    out = capsys.readouterr().out
    softening = next(line for line in out.splitlines() if line.strip().startswith("softening "))
    h_min = next(line for line in out.splitlines() if line.strip().startswith("h_min "))
    assert "3000 pc" in softening and "in effect at this output: PartType0/Softenings" in softening
    assert "header-a rule" in softening and "gives 3000 pc" in softening
    assert "464.8 pc" in h_min and "in effect at this output" in h_min
    assert "neutral 4/(1+3 X_H) = 1.2285" in out and "src/hydro_properties.c" in out
