"""The parameter-file readers (snapcheck.params) on the fixtures' own files and on made-up edge cases.

Reference values: the fixtures' READMEs (fixtures/swift, swift_cosmo, gadget4, gadget4_cosmo) and the
codes' rules (snapcheck.criteria.run_parameters, with file and line of each code's source).
"""

import math

import numpy as np
import pytest
import unyt

from snapcheck.errors import MissingResolutionError, ParameterFileError
from snapcheck.io.write import write_swift
from snapcheck.params import check_parameters, read_parameters
from snapcheck.params import gadget as gadget_params
from snapcheck.params import swift as swift_params
from snapcheck.params._text import c_number
from snapcheck.sph.kernels import get_kernel

WC2 = get_kernel("wendland_c2").gamma_k
CUBIC = get_kernel("cubic_spline").gamma_k


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


SWIFT_MINIMAL = """InternalUnitSystem:
  UnitMass_in_cgs:     1.98841e43
  UnitLength_in_cgs:   3.08567758149e21
  UnitVelocity_in_cgs: 1e5
Gravity:
  max_physical_baryon_softening: 0.2
SPH:
  resolution_eta: 1.2348
"""


# ---- SWIFT's line format (src/parser.c) ---------------------------------------------------------
def test_swift_format_reads_tabs_missing_spaces_comments_and_colons_in_values(tmp_path):
    path = write(tmp_path, "p.yml", "# a comment line\nSnapshots:\n  basename:\tsnap   # trailing\n"
                 "  time_first:0.5\n  subdir: out:dir\nstandalone: 3\nignored line without colon\n")
    p = swift_params.parse(path)
    assert p.text("Snapshots:basename") == "snap" and p.number("Snapshots:time_first") == 0.5
    assert p.text("Snapshots:subdir") == "out:dir" and p.number("standalone") == 3
    assert p.line("Snapshots:time_first") == 4


@pytest.mark.parametrize(("text", "line", "message"), [
    ("SPH:\n  h_min_ratio: 0.1\n  h_min_ratio: 0.2\n", 3, "SPH:h_min_ratio given twice (first on line 2)"),
    ("SPH:\n  h_min_ratio: 0.1\n    resolution_eta: 1.2\n", 3, "indented unlike the first parameter"),
    ("  h_min_ratio: 0.1\n", 1, "a parameter indented outside any section"),
    ("SPH:\n  h_min_ratio:\n", 2, "SPH:h_min_ratio: no value"),
])
def test_swift_format_errors_name_the_line(tmp_path, text, line, message):
    path = write(tmp_path, "bad.yml", text)
    with pytest.raises(ParameterFileError) as info:
        swift_params.parse(path)
    assert info.value.line == line and message in str(info.value)
    assert str(info.value).startswith(f"{path}:{line}: ")


def test_numbers_are_read_as_c_reads_them():
    assert c_number("1e-4") == 1e-4 and c_number("0.") == 0.0 and c_number("-2.5E3") == -2500.0
    assert c_number("FLT_MAX") is None and c_number("0.1x") is None and c_number("") is None


def test_a_bad_value_names_the_file_line_and_parameter(tmp_path):
    path = write(tmp_path, "bad.yml", SWIFT_MINIMAL + "  h_min_ratio: abc\n")
    with pytest.raises(ParameterFileError, match=r"bad\.yml:9: SPH:h_min_ratio = 'abc' is not a number"):
        check_parameters(path, particle_mass=1e5 * unyt.Msun)


@pytest.mark.parametrize(("kind", "message"), [("missing", "no such SWIFT parameter file"),
                                               ("directory", "is a directory"), ("binary", "is a binary file")])
def test_unreadable_files_give_one_line(tmp_path, kind, message):
    path = tmp_path / "x.yml"
    if kind == "directory":
        path.mkdir()
    elif kind == "binary":
        path.write_bytes(b"\x89HDF\r\n\x1a\n\0\0\0")
    with pytest.raises(ParameterFileError, match=message) as info:
        read_parameters(path)
    assert "\n" not in str(info.value)


def test_swift_h_min_ratio_defaults_to_zero_and_gives_no_runaway_zone(tmp_path):
    check = check_parameters(write(tmp_path, "p.yml", SWIFT_MINIMAL), particle_mass=1e5 * unyt.Msun)
    assert check.run.h_min.value == 0.0 and check.run.sources["h_min"] == "SPH:h_min_ratio not given: SWIFT's 0"
    assert check.rows[0]["h_min_pc"] == 0.0 and check.rows[0]["n_H_hmin_cm3"] is None
    assert check.advice.ok and check.headline.startswith("keep `SPH:h_min_ratio` <=")
    assert check.run.kernel == "cubic_spline" and "configure option" in check.run.sources["kernel"]
    assert check.run.X_H == pytest.approx(0.752)          # 1 - const_primordial_He_fraction_cgs


def test_adaptive_softening_only_when_its_limits_differ_from_swifts_defaults(tmp_path):
    # SWIFT writes the defaults (0, FLT_MAX / 3) into every used_parameters.yml: no evidence of adaptive softening
    defaults = write(tmp_path, "d.yml", SWIFT_MINIMAL.replace("  max_physical_baryon_softening: 0.2\n",
                     "  max_physical_baryon_softening: 0.2\n  max_adaptive_softening: 1.13427e+38\n"
                     "  min_adaptive_softening: 0\n"))
    assert read_parameters(defaults).adaptive is None
    set_ = write(tmp_path, "a.yml", SWIFT_MINIMAL.replace("  max_physical_baryon_softening: 0.2\n",
                 "  max_physical_baryon_softening: 0.2\n  max_adaptive_softening: FLT_MAX\n"
                 "  min_adaptive_softening: 0.001\n") + "  h_min_ratio: 0.1\n")
    check = check_parameters(set_, particle_mass=1e5 * unyt.Msun, kernel="wendland_c2")
    assert check.run.adaptive.min_pc == pytest.approx(1.0, rel=1e-6)      # 0.001 kpc
    # in the zone h = h_min = 0.1 x 600 / gamma_k = 30.98 pc, so epsilon = gamma_k h_min / 3 = 20 pc (not 200 pc)
    assert check.rows[0]["zone_softening_pc"] == pytest.approx(20.0, rel=1e-6)
    assert check.rows[0]["softening_pc"] == pytest.approx(200.0, rel=1e-6)
    assert check.advice.softening_ok is None
    assert "adaptive softening changes the criteria" in check.text()


def test_initial_conditions_give_the_particle_mass_with_h_factors_and_generated_gas(tmp_path):
    rng = np.random.default_rng(3)
    box = {"coordinates": unyt.unyt_array(rng.random((8, 3)), "kpc"), "smoothing_lengths": unyt.unyt_array(
        np.full(8, 0.1), "kpc")}
    write_swift(tmp_path / "ics.hdf5", boxsize=1 * unyt.kpc, softening=200 * unyt.pc,
                gas={**box, "masses": unyt.unyt_array(np.full(8, 1e5), "Msun")},
                dark_matter={"coordinates": box["coordinates"], "masses": unyt.unyt_array(np.full(8, 1e7), "Msun")})
    text = (SWIFT_MINIMAL.replace("Gravity:\n", "Cosmology:\n  h: 0.7\n  a_begin: 0.1\n  a_end: 1.0\n  Omega_cdm: 0.25\n"
                                  "  Omega_b: 0.05\nGravity:\n  comoving_baryon_softening: 1.0\n")
            + "InitialConditions:\n  file_name: ics.hdf5\n  cleanup_h_factors: 1\n  generate_gas_in_ics: 1\n")
    run = read_parameters(write(tmp_path, "p.yml", text))
    # m_gas = m_DM / h x Omega_b / Omega_m (SWIFT src/space.c:1974-1975)
    assert run.particle_mass_Msun == pytest.approx(1e7 / 0.7 * 0.05 / 0.30, rel=1e-9)
    assert "generate_gas_in_ics" in run.sources["particle_mass"] and "cleanup_h_factors" in run.sources["particle_mass"]
    plain = read_parameters(write(tmp_path, "q.yml", SWIFT_MINIMAL + "InitialConditions:\n  file_name: ics.hdf5\n"))
    assert plain.particle_mass_Msun == pytest.approx(1e5, rel=1e-9)
    # ICs snapcheck cannot read: the reason, and the pre-flight asks for the mass
    (tmp_path / "bad.hdf5").write_bytes(b"not hdf5")
    bad = read_parameters(write(tmp_path, "b.yml", SWIFT_MINIMAL + "InitialConditions:\n  file_name: bad.hdf5\n"))
    assert bad.particle_mass_Msun is None and "the initial conditions cannot be read" in bad.sources["particle_mass"]


# ---- the fixtures' own parameter files ---------------------------------------------------------
def test_coldbox_pre_flight_equals_the_numbers_of_its_readme(fixture_file):
    check = check_parameters(fixture_file("swift/coldbox_hmin_large.yml"), kernel="wendland_c2")
    run = check.run
    assert run.particle_mass_Msun == pytest.approx(1e5, rel=1e-5)   # ICs: 1e-5 x 1e10 Msun (median of Masses)
    assert run.softening_pc() == pytest.approx(200.0) and not run.cosmological
    assert run.h_min_pc() == pytest.approx(77.459, abs=1e-3)        # the yml's comment: 0.077459 kpc
    assert check.rows[0]["n_H_hmin_cm3"] == pytest.approx(0.752 / 1.6737352e-24 * 1.2348**3 * 1e5 * 1.98841586e33
                                                          / (77.459 * 3.0856776e18) ** 3, rel=1e-4)
    assert check.headline == "set `SPH:h_min_ratio` <= 0.0267 (h_min <= 8.3 pc)"
    small = check_parameters(fixture_file("swift/coldbox_hmin_small.yml"), kernel="wendland_c2")
    assert small.run.h_min_pc() == pytest.approx(0.030984, rel=1e-4) and small.advice.ok


def test_cosmological_swift_file_and_swifts_own_dump_agree(fixture_file):
    mass = 0.02277959e10 * unyt.Msun       # fixtures/swift_cosmo/README.md: m = 0.02277959 U_M
    given = check_parameters(fixture_file("swift_cosmo/cosmo_run.yml"), particle_mass=mass, kernel="wendland_c2")
    dumped = check_parameters(fixture_file("swift_cosmo/used_parameters_cosmo_run.yml"), particle_mass=mass,
                              kernel="wendland_c2")
    assert given.run.scale_factors == pytest.approx((0.1, 1 / 6, 0.25, 2 / 7))   # output_list.txt: z = 9, 5, 3, 2.5
    assert given.run.softening.comoving_pc == pytest.approx(15_000.0, rel=1e-6)
    assert given.run.softening.max_physical_pc == pytest.approx(3_000.0, rel=1e-6)
    assert dumped.run.adaptive is None and "SWIFT's defaults" in dumped.run.sources["adaptive"]
    assert given.headline == dumped.headline == "set `SPH:h_min_ratio` <= 0.0235 (h_min <= 109 pc at z <= 4)"
    z9 = given.rows[0]
    assert z9["z"] == pytest.approx(9.0) and z9["h_min_pc"] == pytest.approx(0.1 * 3 * 1500 / WC2, rel=1e-6)


def test_cosmological_swift_file_without_its_ics_asks_for_the_mass(fixture_file):
    with pytest.raises(MissingResolutionError, match="the initial conditions cosmo_ics.hdf5 are not next to "
                       "cosmo_run.yml; pass --particle-mass"):
        check_parameters(fixture_file("swift_cosmo/cosmo_run.yml"))


@pytest.mark.parametrize("relative", ["gadget4/runA_adiabatic_dmfof/param.txt",
                                      "gadget4/runC_isothermal_gasfof/param.txt", "gadget4_cosmo/param.txt"])
def test_gadget4_files_have_no_h_min_to_set(fixture_file, relative):
    check = check_parameters(fixture_file(relative), particle_mass=1e6 * unyt.Msun)
    assert check.run.code == "Gadget-4" and check.run.h_min.kind == "none"
    assert check.headline.startswith("nothing to set: Gadget-4 applies no minimum smoothing length")
    assert all(r["h_min_pc"] == 0.0 and r["n_H_hmin_cm3"] is None for r in check.rows)


def test_gadget4_cosmological_softening_matches_its_readme(fixture_file):
    run = check_parameters(fixture_file("gadget4_cosmo/param.txt"), particle_mass=1e6 * unyt.Msun).run
    # 16 ckpc/h and 3.2 kpc/h with h = 0.6777: physical epsilon 2.356400 kpc at a = 0.0998083, 4.721853 kpc at 2/7
    assert run.softening.at(0.09980825676448149) == pytest.approx(2356.400, rel=2e-6)
    assert run.softening.at(2 / 7) == pytest.approx(4721.853, rel=2e-6)
    assert run.softening.switch_scale_factor == pytest.approx(0.2)
    assert run.scale_factors == pytest.approx((0.1, 1 / 6, 0.25, 2 / 7))   # outputs.txt
    assert run.eta == pytest.approx((3 * 64 / (4 * math.pi)) ** (1 / 3) / CUBIC)
    assert run.X_H == 0.76


# ---- GIZMO, Gadget-2 and AREPO parameter files of fixtures/gizmo, gadget2, arepo (issue 24's copies)
def _code_fixture(fixtures_dir, fixture_file, relative):
    if not (fixtures_dir / relative.split("/")[0]).is_dir():
        pytest.skip(f"fixtures/{relative.split('/')[0]} is not in this checkout yet (issue 24 copies it)")
    return fixture_file(relative)


def test_gadget2_evrard_file(fixtures_dir, fixture_file):
    path = _code_fixture(fixtures_dir, fixture_file, "gadget2/evrard_gadget2.param")
    check = check_parameters(path, particle_mass=1e8 / 17256 * unyt.Msun)   # README: 1e8 Msun in 17256 particles
    run = check.run
    assert run.code == "Gadget-2" and run.h_min.parameter == "MinGasHsmlFractional" and run.h_min.value == 0.1
    assert run.softening_pc() == pytest.approx(20.0, rel=1e-6)                 # SofteningGas 0.02 kpc
    assert run.h_min_pc() == pytest.approx(0.1 * 2.8 * 20.0 / CUBIC, rel=1e-6)  # 3.067 pc
    assert run.eta == pytest.approx((3 * 32 / (4 * math.pi)) ** (1 / 3) / CUBIC)
    # eq. 7 at 1e4 cm^-3 with 32 neighbours and GADGET's X_H = 0.76: h = 2.82 pc < 3.07 pc, so the fraction
    # must drop to 2.82 x 1.8257 / (2.8 x 20 pc) = 0.0918
    h11 = run.eta * (0.76 * run.particle_mass_Msun * 1.98841586e33 / (1.6737352e-24 * 1e4)) ** (1 / 3) / 3.0856776e18
    assert check.advice.h_min_max_pc == pytest.approx(h11, rel=1e-6)
    assert check.advice.max_value == pytest.approx(h11 * CUBIC / (2.8 * 20.0), rel=1e-5)
    assert not check.advice.ok and check.headline == "set `MinGasHsmlFractional` <= 0.0918 (h_min <= 2.82 pc)"


@pytest.mark.parametrize(("relative", "fraction", "eps_pc"), [("gizmo/sph_hmin/evrard_gizmo.params", 1.0, 50.0),
                                                              ("gizmo/sph/evrard_gizmo.params", 0.1, 20.0),
                                                              ("gizmo/mfm/evrard_gizmo.params", 0.1, 20.0)])
def test_gizmo_evrard_files(fixtures_dir, fixture_file, relative, fraction, eps_pc):
    path = _code_fixture(fixtures_dir, fixture_file, relative)
    run = check_parameters(path, particle_mass=1e8 / 17256 * unyt.Msun).run
    assert run.code == "GIZMO" and run.softening_pc() == pytest.approx(eps_pc, rel=1e-6)   # Softening_Type0
    assert run.h_min.value == fraction and run.kernel == "cubic_spline"     # no Config.sh beside: KERNEL_FUNCTION 3
    # MinHsml = frac x ForceSoftening, ForceSoftening = 2.8 eps (gravity/gravtree.c:775); h_min = MinHsml / gamma_k
    assert run.h_min_pc() == pytest.approx(fraction * 2.8 * eps_pc / CUBIC, rel=1e-6)


def test_arepo_file_gives_its_reason(fixtures_dir, fixture_file):
    path = _code_fixture(fixtures_dir, fixture_file, "arepo/evrard/param.txt")
    with pytest.raises(ParameterFileError, match="AREPO .a moving mesh.: no smoothing length"):
        check_parameters(path, particle_mass=1e4 * unyt.Msun)


def test_gadget_format_detection_and_errors(tmp_path):
    base = "UnitLength_in_cm 3.085678e21\nUnitMass_in_g 1.989e43\nComovingIntegrationOn 0\nDesNumNgb 32\n"
    gadget2 = gadget_params.parse(write(tmp_path, "g2.txt", base + "SofteningGas 0.02\nMinGasHsmlFractional 0.1\n"))
    assert gadget_params.detect_code(gadget2) == "Gadget-2"
    assert gadget_params.detect_code(gadget2, {"KERNEL_FUNCTION": "6"}) == "GIZMO"
    with pytest.raises(ParameterFileError, match=r"g\.txt:2: DesNumNgb given twice \(first on line 1\)"):
        gadget_params.parse(write(tmp_path, "g.txt", "DesNumNgb 32\nDesNumNgb 64\n"))
    with pytest.raises(ParameterFileError, match="no MinGasHsmlFractional: GADGET-2 requires it"):
        read_parameters(write(tmp_path, "g3.txt", base + "SofteningGas 0.02\n"))
    # GIZMO with Wendland C2 from Config.sh: support 3 eps (kernel.h), default fraction 0 -> the 5e-4 floor
    config = write(tmp_path, "Config.sh", "KERNEL_FUNCTION=6\n#ADAPTIVE_GRAVSOFT_FORGAS\n")
    run = read_parameters(write(tmp_path, "gz.txt", base + "Softening_Type0 0.05\nMaxHsml 1e10\n"), config=config)
    assert run.kernel == "wendland_c2" and run.h_min.support_per_eps == 3.0
    assert run.h_min_pc() == pytest.approx(5e-4 * 3.0 * 50.0 / WC2, rel=1e-6)   # GADGET kpc = 1000.00001 pc
