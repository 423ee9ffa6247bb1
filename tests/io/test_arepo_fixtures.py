"""The AREPO reader and the moving-mesh audit against files the public AREPO wrote (fixtures/arepo; issue 24).

Reference numbers: fixtures/arepo/README.md (set-up, what AREPO writes); conventions: AREPO's
src/io/parameters.c, src/main/allvars.h, src/gravity/grav_softening.c and src/mesh/voronoi/voronoi.c
(public AREPO at 1a40bb8) as cited in snapcheck/io/arepo.py and docs/formats.md. The variants of the
Evrard file (periodic, adaptive softening, an ElectronAbundance column) change only its /Config,
/Parameters or add a column, to test how each is read.
"""

import json
import math
import shutil

import h5py
import numpy as np
import pytest

import snapcheck
from snapcheck import audit
from snapcheck.cli import main
from snapcheck.criteria import zones as crit_zones
from snapcheck.errors import CorruptDataError, InvalidParameterError
from snapcheck.report.json_summary import validate_summary
from snapcheck.sph import recompute_density

SNAP_0 = "arepo/evrard/snap_000.hdf5"
SNAP_4 = "arepo/evrard/snap_004.hdf5"


def _variant(path, tmp_path, edit, name="variant.hdf5") -> str:
    target = tmp_path / name
    shutil.copyfile(path, target)
    with h5py.File(target, "r+") as fh:
        edit(fh)
    return str(target)


def _cell_radius_pc(snap) -> np.ndarray:
    m, rho = snap.gas.masses.to_value("Msun"), snap.gas.densities.to_value("Msun/pc**3")
    return np.cbrt(3 * m / (4 * np.pi * rho))


def test_a_moving_mesh_has_no_smoothing_length_no_h_min_and_is_not_recomputed(fixture_file):
    # issue 24 item 7; README section 5: Density = cell mass / volume, no SmoothingLength, DesNumNgb only seeds
    snap = snapcheck.open(fixture_file(SNAP_4))
    assert snap.code == "Arepo" and snap.hydro_method == "moving_mesh"
    dd = snap.density_definition
    assert dd.recompute is False and "DesNumNgb only seeds" in dd.sources["neighbours"]
    with pytest.raises(InvalidParameterError, match="no SPH density to recompute"):
        recompute_density(snap, h_min=0, progress=False)
    res = snap.resolution
    assert float(res.h_min) == 0.0 and "h_min does not apply" in res.sources["h_min"]


def test_the_cell_radius_is_l_smooth_and_eta_agrees_with_the_derived_smoothing_lengths(fixture_file):
    # issue 24 item 7: the derived h implied eta 0.34 against the 1.359 used; now one eta, the cell radius's
    snap = snapcheck.open(fixture_file(SNAP_0))
    res = snap.resolution
    assert res.eta == pytest.approx((3 / (4 * np.pi)) ** (1 / 3) / res.gamma_k, rel=1e-12)
    r = _cell_radius_pc(snap)
    np.testing.assert_allclose(snap.gas.kernel_support.to_value("pc"), r, rtol=1e-10)
    # at t = 0 the sphere's cells all have the particle mass (the median): the criteria's l_smooth is their radius
    sphere = np.isclose(snap.gas.masses.to_value("Msun"), float(res.particle_mass), rtol=1e-6)
    assert sphere.sum() == 17256  # README: 17,256 sphere cells of 5,797 Msun
    l_smooth = crit_zones.smoothing_scale(snap.gas.nH[sphere], res, X_H=snap.hydrogen_mass_fraction)
    np.testing.assert_allclose(l_smooth.to_value("pc"), r[sphere], rtol=1e-6)


def test_evrard_box_gravity_is_open_and_the_mesh_wraps(fixture_file):
    # README: GRAVITY_NOT_PERIODIC with PeriodicBoundariesOn 0; the mesh is periodic without REFLECTIVE_*
    snap = snapcheck.open(fixture_file(SNAP_4))
    assert snap.periodic is False
    src = snap.metadata.sources["periodic"]
    assert "GRAVITY_NOT_PERIODIC" in src and "PeriodicBoundariesOn = 0" in src and "gas mesh wraps" in src


def test_a_periodic_arepo_box_is_read_as_periodic(fixture_file, tmp_path):
    # issue 24 item 5: AREPO writes no PERIODIC; without GRAVITY_NOT_PERIODIC and with PeriodicBoundariesOn 1
    def periodic(fh):
        del fh["Config"].attrs["GRAVITY_NOT_PERIODIC"]
        fh["Parameters"].attrs["PeriodicBoundariesOn"] = np.int32(1)
    snap = snapcheck.open(_variant(fixture_file(SNAP_4), tmp_path, periodic))
    assert snap.periodic is True and "no GRAVITY_NOT_PERIODIC" in snap.metadata.sources["periodic"]

    def reflective(fh):
        periodic(fh)
        fh["Config"].attrs["REFLECTIVE_X"] = np.float64(2)
    snap = snapcheck.open(_variant(fixture_file(SNAP_4), tmp_path, reflective, "reflective.hdf5"))
    assert "mesh reflective along X" in snap.metadata.sources["periodic"]

    def contradiction(fh):
        fh["Parameters"].attrs["PeriodicBoundariesOn"] = np.int32(1)
    with pytest.raises(CorruptDataError, match="PeriodicBoundariesOn = 1 contradicts /Config"):
        snapcheck.open(_variant(fixture_file(SNAP_4), tmp_path, contradiction, "bad.hdf5"))


def test_adaptive_hydro_softening_reports_the_softening_in_effect_not_its_floor(fixture_file, tmp_path):
    # issue 24 item 6: with ADAPTIVE_HYDRO_SOFTENING each cell's softening is the table entry
    # eps_0 s^k nearest GasSoftFactor r / 2.8 (grav_softening.c L106-L117); eps_0 is only the floor
    def adaptive(fh):
        fh["Config"].attrs["ADAPTIVE_HYDRO_SOFTENING"] = ""
        fh["Parameters"].attrs["MinimumComovingHydroSoftening"] = 0.001  # 1 pc (kpc code units)
        fh["Parameters"].attrs["AdaptiveHydroSofteningSpacing"] = 1.2
    snap = snapcheck.open(_variant(fixture_file(SNAP_4), tmp_path, adaptive))
    res = snap.resolution
    assert res.softening_mode == "adaptive" and "ADAPTIVE_HYDRO_SOFTENING" in res.sources["softening_mode"]
    assert float(res.softening.to("pc")) == pytest.approx(1.0, rel=1e-3) and "floor" in res.sources["softening"]
    eff = snap.softening_in_effect
    assert eff["count"] == 21264 and eff["min_pc"] >= float(res.softening.to("pc")) * (1 - 1e-9)
    # every cell's value is a table entry, and the entry is within a half step of GasSoftFactor r / 2.8
    eps = np.asarray(snapcheck.io.arepo.adaptive_softening(
        _cell_radius_pc(snap) / 1000.0001357, {"MinimumComovingHydroSoftening": 0.001,
                                               "AdaptiveHydroSofteningSpacing": 1.2, "GasSoftFactor": 2.5}))
    k = np.log(eps / 0.001) / math.log(1.2)
    np.testing.assert_allclose(k, np.round(k), atol=1e-9)
    wanted = 2.5 * _cell_radius_pc(snap) / 1000.0001357 / 2.8
    above = wanted > 0.001 * 1.2**0.5
    assert np.all(np.abs(np.log(eps[above] / wanted[above])) <= 0.5 * math.log(1.2) + 1e-9)
    assert eff["median_pc"] == pytest.approx(float(np.median(eps)) * 1000.0001357, rel=1e-9)
    assert eff["median_pc"] > 10 * float(res.softening.to("pc"))  # far above the floor, as in the README's cosmo box


def test_electron_abundance_gives_the_ionised_mu_and_info_says_so(fixture_file, tmp_path, capsys):
    # issue 24 item 9 (README problem 6): info said "no ElectronAbundance" for a file that has one
    def electrons(fh):
        n = fh["PartType0/Density"].shape[0]
        ds = fh["PartType0"].create_dataset("ElectronAbundance", data=np.full(n, 1.1, np.float32))
        for key, value in (("to_cgs", 0.0), ("a_scaling", 0.0), ("h_scaling", 0.0), ("length_scaling", 0.0),
                           ("mass_scaling", 0.0), ("velocity_scaling", 0.0)):
            ds.attrs[key] = value
    path = _variant(fixture_file(SNAP_4), tmp_path, electrons)
    snap = snapcheck.open(path)
    x = snap.hydrogen_mass_fraction
    u = snap.gas.internal_energies.to_value("cm**2/s**2")
    mu = 4.0 / (1.0 + 3.0 * x + 4.0 * x * 1.1)  # GADGET-4 / AREPO convert_u_to_temp
    np.testing.assert_allclose(snap.gas.temperatures.to_value("K"), (2 / 3) * mu * 1.67262178e-24 * u / 1.38065e-16,
                               rtol=2e-7)
    assert main(["info", path, "--no-check"]) == 0
    out = capsys.readouterr().out
    mu_line = next(line for line in out.splitlines() if line.startswith("mu "))
    assert "from electron_abundances" in mu_line and "no ElectronAbundance" not in out


def test_the_moving_mesh_audit_is_not_applicable_and_says_what_it_checked(fixture_file):
    # issue 24 item 7: no SPH verdict that cannot fail; the sec. 3.2 mesh analogue and the clumps instead
    snap = snapcheck.open(fixture_file(SNAP_4))
    result = audit(snap)
    s = result.snapshots[0]
    v = s.verdict
    assert v.status == "not_applicable" and v.not_applicable and not v.flagged and not v.undetermined
    assert "runaway-collapse test does not apply" in v.sentence and "cell radius as l_smooth" in v.sentence
    assert "constant softening eps = 20 pc" in v.sentence
    summary = s.summary()
    assert summary["status"] == "not_applicable" and summary["undetermined_reasons"] == []
    assert summary["density_ratio"]["median"] == 1.0 and summary["density_ratio"]["max"] == 1.0
    assert any(n.startswith("moving mesh: no density recomputation") for n in summary["notes"])
    assert summary["runaway_zone"]["mass_recomputed_Msun"] == 0.0
    validate_summary(result.summary)
    # every cell is in exactly one sec. 3.2 zone, by mass
    zones = s.gas.zone_table().set_index("zone")
    total = zones.loc[["resolved", "unresolved_stable", "subkernel_induced", "subkernel_suppressed"],
                      "mass_stored_Msun"].sum()
    assert total == pytest.approx(s.gas.mass_Msun, rel=1e-12)


def test_info_shows_the_moving_mesh_periodicity_and_softening_with_sources(fixture_file, capsys):
    assert main(["info", str(fixture_file(SNAP_4)), "--no-check", "--json", "-"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["hydro_method"] == "moving_mesh" and data["density_definition"]["recompute"] is False
    assert data["periodic"] is False and "GRAVITY_NOT_PERIODIC" in data["periodic_source"]
    assert data["resolution"]["softening_pc"] == pytest.approx(20.0, rel=1e-6)
    assert data["resolution"]["source"]["softening"] == "Parameters SofteningComovingType0"
    assert data["hydrogen_mass_fraction"] == 0.76 and "allvars.h L414" in data["hydrogen_mass_fraction_source"]
