"""The GIZMO reader against files the public GIZMO wrote (fixtures/gizmo, see its README; issue 24).

Reference numbers are those of fixtures/gizmo/README.md (section 5, measured on the same files) and
of GIZMO's source (io.c, kernel.h, gravity/gravtree.c, hydro/density.c at c70c760), as cited in
snapcheck/io/gizmo.py and docs/formats.md.
"""

import json
import shutil

import h5py
import numpy as np
import pytest
import unyt

import snapcheck
from snapcheck.cli import main
from snapcheck.errors import MissingResolutionError
from snapcheck.pipeline import open_all
from snapcheck.sph import get_kernel, kernel_density, recompute_density
from snapcheck.stages import read_gas, read_info
from snapcheck.stages.density import fixed_h_agreement, fixed_h_note

SPH_0 = "gizmo/sph/snapshot_000.hdf5"
SPH_4 = "gizmo/sph/snapshot_004.hdf5"
MFM_4 = "gizmo/mfm/snapshot_004.hdf5"
HMIN_3 = "gizmo/sph_hmin/snapshot_003.hdf5"
KPC_PC = 3.085678e21 / float(unyt.unyt_quantity(1, "pc").in_cgs().v)  # the run's UnitLength_In_CGS in pc (1000.0001357)
CUBIC = get_kernel("cubic_spline").gamma_k


def _deviation(a, b) -> np.ndarray:
    return np.abs(np.asarray(a) / np.asarray(b) - 1.0)


def _copy(path, tmp_path, edit) -> str:
    """A copy of a fixture with its Header changed by ``edit(header_attrs)``."""
    target = tmp_path / path.name
    shutil.copyfile(path, target)
    with h5py.File(target, "r+") as fh:
        edit(fh["Header"].attrs, fh)
    return str(target)


@pytest.mark.parametrize("relative, eps_kpc", [(SPH_0, 0.02), (SPH_4, 0.02), (MFM_4, 0.02), (HMIN_3, 0.05)])
def test_softening_is_the_header_kernel_extent_over_2p8(relative, eps_kpc, fixture_file):
    # issue 24 item 1: Fixed_ForceSoftening_Keplerian_Kernel_Extent = 2.8 eps for the cubic spline (kernel.h L709)
    snap = snapcheck.open(fixture_file(relative))
    with h5py.File(fixture_file(relative), "r") as fh:
        extent = fh["Header"].attrs["Fixed_ForceSoftening_Keplerian_Kernel_Extent"]
    assert extent[0] == pytest.approx(2.8 * eps_kpc, rel=1e-12)
    res = snap.resolution
    assert float(res.softening.to("pc")) == pytest.approx(eps_kpc * KPC_PC, rel=1e-12)
    assert "Fixed_ForceSoftening_Keplerian_Kernel_Extent" in res.sources["softening"]
    assert res.softening_mode == "constant" and "ADAPTIVE_GRAVSOFT" in res.sources["softening_mode"]


@pytest.mark.parametrize("relative", [SPH_0, MFM_4, HMIN_3])
def test_kernel_and_neighbour_number_come_from_the_header(relative, fixture_file):
    # issue 24 items 2, 3: Kernel_Function_ID 3 = cubic spline, Effective_Kernel_NeighborNumber = DesNumNgb 32
    snap = snapcheck.open(fixture_file(relative))
    dd = snap.density_definition
    assert (dd.kernel, dd.n_ngb, dd.definition, dd.recompute) == ("cubic_spline", 32.0, "swift", True)
    assert "Kernel_Function_ID = 3" in dd.sources["kernel"]
    assert "Effective_Kernel_NeighborNumber = 32" in dd.sources["neighbours"]
    # eta = (3 N / 4 pi)^(1/3) / gamma_k: 1.0788 for N = 32 (README section 6, problem 2)
    assert snap.resolution.eta == pytest.approx((3 * 32 / (4 * np.pi)) ** (1 / 3) / CUBIC, rel=1e-12)
    assert snap.resolution.eta == pytest.approx(1.0787, abs=1e-4)


@pytest.mark.parametrize("relative", [SPH_0, HMIN_3])
def test_stored_densities_are_the_kernel_sum_at_the_stored_support_to_float32(relative, fixture_file):
    # README section 5: at t = 0 (and in the all-fresh sph_hmin output 003) median 1.9e-8-2.1e-8, p99 5e-8-5.7e-8
    snap = snapcheck.open(fixture_file(relative))
    gas = snap.gas
    rho = kernel_density(gas.coordinates, gas.masses, gas.kernel_support / CUBIC, kernel="cubic_spline")
    dev = _deviation(rho.to_value("Msun/pc**3"), gas.densities.to_value("Msun/pc**3"))
    assert np.percentile(dev, 99) <= 1e-6
    assert np.median(dev) <= 1e-7
    fixed = fixed_h_agreement(snap, snap.density_definition)
    assert fixed["count"] == len(range(0, len(gas), 2)) and fixed["p99"] <= 1e-6  # every 2nd of 17,256


@pytest.mark.parametrize("relative, p99_readme", [(SPH_4, 1.1e-2), (MFM_4, 4.4e-2)])
def test_mid_step_outputs_agree_only_to_the_drift_and_the_audit_says_so(relative, p99_readme, fixture_file):
    # issue 24 item 10, README section 5: drifted rho and H of inactive particles: p99 1.1e-2 (sph), 4.4e-2 (mfm)
    snap = snapcheck.open(fixture_file(relative))
    gas = snap.gas
    rho = kernel_density(gas.coordinates, gas.masses, gas.kernel_support / CUBIC, kernel="cubic_spline")
    dev = _deviation(rho.to_value("Msun/pc**3"), gas.densities.to_value("Msun/pc**3"))
    assert np.percentile(dev, 99) == pytest.approx(p99_readme, rel=0.1)
    fixed = fixed_h_agreement(snap, snap.density_definition)  # the audit's check, on every 2nd particle
    assert fixed["p99"] == pytest.approx(p99_readme, rel=0.3)
    assert 1e-5 < fixed["median"] < 1e-3
    note = fixed_h_note(fixed)
    assert "mid-step output" in note and "cannot agree better than this" in note


def test_clamped_run_h_min_from_the_data_and_from_its_parameter_file(fixture_file):
    # issue 24 item 3; README: MinHsml = 1.0 x 2.8 x 50 pc = 140 pc support, SWIFT h_min 76.68 pc; 15,552 clamped
    path = fixture_file(HMIN_3)
    from_data = snapcheck.open(path).resolution
    assert float(from_data.h_min.to("pc")) == pytest.approx(140.0 * (KPC_PC / 1000) / CUBIC, rel=1e-7)
    assert float(from_data.h_min.to("pc")) == pytest.approx(76.68, abs=0.005)
    assert "the run's own clamp: 15552 particles" in from_data.sources["h_min"]
    assert "MinGasHsmlFractional 1" in from_data.sources["h_min"]
    params = snapcheck.open(path, parameter_file=fixture_file("gizmo/sph_hmin/evrard_gizmo.params")).resolution
    assert float(params.h_min) == pytest.approx(float(from_data.h_min), rel=1e-7)  # float32 0.14 vs 0.14
    assert "evrard_gizmo.params MinGasHsmlFractional = 1" in params.sources["h_min"]


def test_clamped_run_counts_and_reproduces_its_clamped_densities(fixture_file):
    # README section 5: the at-h_min mask counts exactly the 15,552 clamped particles (90.1 %), and the solve
    # with the run's own h_min reproduces the stored densities (max |d| 1.4e-5 for the clamped ones)
    snap = snapcheck.open(fixture_file(HMIN_3))
    h_min_pc = float(snap.resolution.h_min.to("pc"))
    gas = read_gas(snap.gas, h_min_pc)
    with h5py.File(fixture_file(HMIN_3), "r") as fh:
        clamped = fh["PartType0/SmoothingLength"][...] == np.float32(0.14)
    assert int(clamped.sum()) == 15552
    np.testing.assert_array_equal(gas.at_h_min, clamped)
    d = recompute_density(snap, h_min="snapshot", progress=False, tolerance=1e-8)
    dev = _deviation(d.densities.to_value("Msun/pc**3"), snap.gas.densities.to_value("Msun/pc**3"))
    assert dev[clamped].max() <= 2e-5
    assert np.median(dev) <= 1e-5
    assert d.at_h_min[clamped].all()


def test_unclamped_runs_have_h_min_only_from_their_parameter_file(fixture_file):
    # issue 24 item 3: GIZMO writes no MinGasHsmlFractional; 0.1 x 2.8 x 20 pc = 5.6 pc support is never reached
    path = fixture_file(SPH_0)
    res = snapcheck.open(path).resolution_parameters
    snap = snapcheck.open(path)
    assert snap.resolved_parameters()["h_min"][0] is None
    assert "no clamp visible" in snap.resolved_parameters()["h_min"][1] and "--params" in res["h_min"][1]
    with pytest.raises(MissingResolutionError, match="h_min"):
        open_all([path])
    res = snapcheck.open(path, parameter_file=fixture_file("gizmo/sph/evrard_gizmo.params")).resolution
    assert float(res.h_min.to("pc")) == pytest.approx(0.1 * 0.056 * KPC_PC / CUBIC, rel=1e-12)
    assert float(res.h_min.to("pc")) == pytest.approx(3.067, abs=1e-3)


@pytest.mark.parametrize("relative", [SPH_0, HMIN_3])
def test_open_box_is_not_periodic_and_says_why(relative, fixture_file, tmp_path):
    # issue 24 item 5: GIZMO writes BoxSize without BOX_PERIODIC; a non-cosmological run is taken as open
    snap = snapcheck.open(fixture_file(relative))
    assert snap.periodic is False and "BOX_PERIODIC" in snap.metadata.sources["periodic"]
    assert float(snap.boxsize[0].to("kpc")) == pytest.approx(6.0 * KPC_PC / 1000, rel=1e-12)  # still recorded
    cfg = snapcheck.open(fixture_file(relative), config_file=fixture_file("gizmo/config/Config_sph.sh"))
    assert cfg.periodic is False and cfg.metadata.sources["periodic"] == "no BOX_PERIODIC in Config_sph.sh"
    periodic_cfg = tmp_path / "Config.sh"
    periodic_cfg.write_text("HYDRO_DENSITY_SPH\nBOX_PERIODIC\n")
    assert snapcheck.open(fixture_file(relative), config_file=periodic_cfg).periodic is True


def test_one_hydrogen_fraction_for_temperatures_and_nH(fixture_file):
    # issue 24 item 9: GIZMO's HYDROGEN_MASSFRAC 0.76 (allvars.h L1101) for both, as the file records none
    path = fixture_file(SPH_4)
    snap = snapcheck.open(path)
    assert snap.hydrogen_mass_fraction == 0.76 and "HYDROGEN_MASSFRAC" in snap.hydrogen_mass_fraction_source
    rho = snap.gas.densities.to_value("g/cm**3")
    np.testing.assert_allclose(snap.gas.nH.to_value("cm**-3"), 0.76 * rho / float(unyt.mh.in_cgs().v), rtol=2e-4)
    u = snap.gas.internal_energies.to_value("cm**2/s**2")
    mu = 4.0 / (1.0 + 3.0 * 0.76)
    np.testing.assert_allclose(snap.gas.temperatures.to_value("K"), (2 / 3) * mu * 1.67262178e-24 * u / 1.38065e-16,
                               rtol=1e-12)
    info = read_info(snap)
    assert info.X_H == 0.76 and "HYDROGEN_MASSFRAC" in info.x_h_note()


def test_solve_uses_the_runs_kernel_and_neighbour_number(fixture_file):
    # issue 24 items 3, 8: README section 5, sph 000: median ratio 1.00012, p99 1.0031 with N = 32
    snap = snapcheck.open(fixture_file(SPH_0))
    d = recompute_density(snap, h_min=0, progress=False)
    assert (d.kernel, d.n_ngb, d.definition) == ("cubic_spline", 32.0, "swift")
    ratio = d.densities.to_value("Msun/pc**3") / snap.gas.densities.to_value("Msun/pc**3")
    assert np.median(ratio) == pytest.approx(1.00012, abs=2e-4)
    assert np.percentile(ratio, 99) == pytest.approx(1.0031, abs=5e-4)


def test_kernel_and_neighbour_overrides_reach_the_solve(fixture_file):
    # issue 24 item 4: --kernel / --neighbours change the density recomputation, and the result says what was used
    snap = snapcheck.open(fixture_file(SPH_0))
    base = recompute_density(snap, h_min=0, progress=False).densities.to_value("Msun/pc**3")
    n64 = snap.with_resolution(source="command line", neighbours=64)
    d64 = recompute_density(n64, h_min=0, progress=False)
    assert d64.n_ngb == 64.0 and n64.resolution.sources["eta"].startswith("command line")
    assert n64.resolution.eta == pytest.approx((3 * 64 / (4 * np.pi)) ** (1 / 3) / CUBIC, rel=1e-12)
    assert np.median(np.abs(d64.densities.to_value("Msun/pc**3") / base - 1)) > 1e-3
    wc2 = snap.with_resolution(source="command line", kernel="wendland_c2")
    dw = recompute_density(wc2, h_min=0, progress=False)
    assert (dw.kernel, dw.n_ngb) == ("wendland_c2", 32.0)  # GIZMO's N is kept, eta follows the kernel
    assert wc2.resolution.eta == pytest.approx((3 * 32 / (4 * np.pi)) ** (1 / 3) / 1.936492, rel=1e-12)
    # the stored support stays the support: h = SmoothingLength / gamma_k of the kernel in use
    np.testing.assert_allclose(wc2.gas.smoothing_lengths.to_value("pc"), snap.gas.kernel_support.to_value("pc") / 1.936492,
                               rtol=1e-12)
    assert np.median(np.abs(dw.densities.to_value("Msun/pc**3") / base - 1)) > 1e-3


def _wendland_copy(path, tmp_path) -> str:
    """sph/000 as a GIZMO Wendland C2, N = 64 run would write it: Kernel_Function_ID 6, extent 3.0 eps, and the
    Density its kernel sum at the stored support (snapcheck's own sum, so this tests the reading, not GIZMO)."""
    snap = snapcheck.open(path)
    gas = snap.gas
    rho = kernel_density(gas.coordinates, gas.masses, gas.kernel_support / 1.936492, kernel="wendland_c2")
    scale = rho.to_value("Msun/pc**3") / gas.densities.to_value("Msun/pc**3")  # unit-free: rescale the stored values

    def edit(attrs, fh):
        attrs["Kernel_Function_ID"] = np.int32(6)
        attrs["Effective_Kernel_NeighborNumber"] = 64.0
        attrs["Fixed_ForceSoftening_Keplerian_Kernel_Extent"] = np.full(6, 0.06)  # 3.0 x 0.02 (kernel.h L601)
        stored = fh["PartType0/Density"][...].astype(np.float64)
        fh["PartType0/Density"][...] = (stored * scale).astype(np.float32)
    return _copy(path, tmp_path, edit)


def test_wendland_c2_kernel_id_softening_factor_and_fixed_h_densities(fixture_file, tmp_path):
    # issue 24 items 1, 2: Kernel_Function_ID 6 is Wendland C2, whose extent is 3.0 eps (not 2.8)
    snap = snapcheck.open(_wendland_copy(fixture_file(SPH_0), tmp_path))
    dd = snap.density_definition
    assert (dd.kernel, dd.n_ngb) == ("wendland_c2", 64.0) and "Kernel_Function_ID = 6 (Wendland C2" in dd.sources["kernel"]
    assert float(snap.resolution.softening.to("pc")) == pytest.approx(20.0 * KPC_PC / 1000, rel=1e-12)
    fixed = fixed_h_agreement(snap, dd)
    assert fixed["p99"] <= 1e-6  # float32 storage of the Wendland sum
    wrong = fixed_h_agreement(snap.with_resolution(kernel="cubic_spline"), snap.with_resolution(
        kernel="cubic_spline").density_definition)
    assert wrong["median"] > 1e-3  # README problem 3: read as cubic, densities off by median 1.4 % (sph_wc2)


@pytest.mark.parametrize("kid, kernel, factor", [(3, "cubic_spline", 2.8), (4, "quintic_spline", 8393 / 2688),
                                                 (6, "wendland_c2", 3.0), (7, "wendland_c4", 55 / 16),
                                                 (9, "wendland_c6", 245 / 16)])
def test_kernel_ids_and_their_softening_factors_as_gizmo_defines_them(kid, kernel, factor, fixture_file, tmp_path):
    # GIZMO kernel.h: 3 cubic (default), 4 = M6 quintic (labelled 'quartic'), 6/7/9 Wendland C2/C4/C6;
    # eps = extent / (-kernel_gravity(0)), the factor kernel.h's mode -1 branches give
    def edit(attrs, fh):
        attrs["Kernel_Function_ID"] = np.int32(kid)
        attrs["Fixed_ForceSoftening_Keplerian_Kernel_Extent"] = np.full(6, 0.02 * factor)
    snap = snapcheck.open(_copy(fixture_file(SPH_0), tmp_path, edit))
    assert snap.kernel == kernel
    assert float(snap.resolution.softening.to("pc")) == pytest.approx(20.0 * KPC_PC / 1000, rel=1e-12)


def test_kernels_snapcheck_has_not_got_are_refused_with_a_hint(fixture_file, tmp_path, capsys):
    # GIZMO's ID 5 ('quintic' in kernel.h) is the M5 quartic spline: no snapcheck kernel; --kernel overrides
    def edit(attrs, fh):
        attrs["Kernel_Function_ID"] = np.int32(5)
    path = _copy(fixture_file(SPH_0), tmp_path, edit)
    snap = snapcheck.open(path)
    assert snap.kernel is None
    with pytest.raises(MissingResolutionError, match="Kernel_Function_ID = 5 .*M5 quartic.*--kernel"):
        _ = snap.density_definition
    assert main(["info", path, "--no-check"]) == 0
    assert "M5 quartic" in capsys.readouterr().out
    assert snap.with_resolution(kernel="cubic_spline").density_definition.kernel == "cubic_spline"


def test_info_shows_softening_kernel_neighbours_h_min_and_periodicity_with_sources(fixture_file, capsys):
    path = str(fixture_file(HMIN_3))
    assert main(["info", path, "--no-check"]) == 0
    out = capsys.readouterr().out
    assert "not periodic   [GIZMO does not record BOX_PERIODIC" in out
    assert "kernel cubic_spline   [Header Kernel_Function_ID = 3" in out
    assert "N_ngb 32 (unweighted count)" in out and "Effective_Kernel_NeighborNumber = 32" in out
    assert "50 pc (Plummer-equivalent, physical)" in out and "Fixed_ForceSoftening_Keplerian_Kernel_Extent[0] = 0.14" in out
    assert "76.68 pc (SWIFT h convention)" in out and "the run's own clamp" in out
    assert "X_H         0.76 for temperatures and n_H" in out
    assert main(["info", path, "--no-check", "--json", "-"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["density_definition"]["neighbours"] == 32.0 and data["periodic"] is False
    assert data["resolution"]["h_min_pc"] == pytest.approx(76.68, abs=0.005)


@pytest.mark.slow
def test_the_audit_solves_with_the_overridden_neighbours_in_memory_and_chunked_and_says_so(fixture_file):
    # issue 24 item 4: --neighbours reaches every solve (the in-memory stage and the chunked path alike)
    snap = snapcheck.open(fixture_file(HMIN_3)).with_resolution(source="command line", neighbours=64)
    memory = snapcheck.audit(snap).snapshots[0]
    note = next(n for n in memory.notes if n.startswith("density recomputation:"))
    assert "N_ngb = 64 (command line)" in note and "kernel cubic_spline" in note
    chunked = snapcheck.audit(snap, memory_limit="1GB", min_chunks=2).snapshots[0]
    assert chunked.engine["chunks"] >= 2
    assert chunked.gas.ratio.summary()["median"] == pytest.approx(memory.gas.ratio.summary()["median"], rel=2e-4)
    default = snapcheck.audit(snapcheck.open(fixture_file(HMIN_3))).snapshots[0]
    assert abs(default.gas.ratio.summary()["median"] / memory.gas.ratio.summary()["median"] - 1) > 1e-3
