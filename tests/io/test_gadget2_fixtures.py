"""The Gadget-2 reader against a file the public Gadget-2.0.7 wrote (fixtures/gadget2, see its README; issue 24).

Reference numbers: fixtures/gadget2/README.md ("snapcheck on these files"), measured on the same file;
conventions: Gadget-2.0.7's begrun.c, gravtree.c, density.c and io.c as cited in docs/formats.md.
"""

import json

import numpy as np
import pytest
import unyt

import snapcheck
from snapcheck.cli import main
from snapcheck.errors import MissingFileError, MissingResolutionError, UnsupportedFormatError
from snapcheck.sph import get_kernel, kernel_density, recompute_density

SNAP = "gadget2/snapshot_000.hdf5"
PARAMS = "gadget2/evrard_gadget2.param"
KPC_PC = 3.085678e21 / float(unyt.unyt_quantity(1, "pc").in_cgs().v)
CUBIC = get_kernel("cubic_spline").gamma_k


def test_detection_units_and_open_boundaries(fixture_file):
    # README: Header only, BoxSize = 0 (open), Gadget-2's default units are this run's (h = 1)
    snap = snapcheck.open(fixture_file(SNAP))
    assert snap.code == "Gadget-2" and snap.particle_counts == {"gas": 17256}
    assert snap.boxsize is None and snap.periodic is False and "BoxSize is 0" in snap.metadata.sources["periodic"]
    assert "Gadget-2 default code units" in snap.units["system"]
    assert snap.hydro_method == "sph"


def test_neighbour_number_is_estimated_from_the_data_without_the_parameter_file(fixture_file):
    # issue 24 item 8; README: (4 pi/3) H^3 rho / m has median 32.14, p1-p99 31.15-32.94 (DesNumNgb 32 +- 1)
    snap = snapcheck.open(fixture_file(SNAP))
    dd = snap.density_definition
    assert (dd.n_ngb, dd.definition, dd.kernel) == (32.0, "swift", "cubic_spline")
    assert "estimated from the data: median (4 pi/3) H^3 rho / m = 32.1" in dd.sources["neighbours"]
    assert "does not record DesNumNgb" in dd.sources["neighbours"]


def test_the_solve_uses_n_32_and_reproduces_the_readme(fixture_file):
    # README: with 32 neighbours the ratio has median 1.00006, p1 0.9978 and p99 1.0052 (64 gave 0.9914)
    snap = snapcheck.open(fixture_file(SNAP))
    rho = snap.gas.densities.to_value("Msun/pc**3")
    d = recompute_density(snap, h_min=0, progress=False)
    ratio = d.densities.to_value("Msun/pc**3") / rho
    assert d.n_ngb == 32.0
    assert np.median(ratio) == pytest.approx(1.00006, abs=2e-5)
    assert np.percentile(ratio, 1) == pytest.approx(0.9978, abs=2e-4)
    assert np.percentile(ratio, 99) == pytest.approx(1.0052, abs=2e-4)
    # the neighbour number can be given on the command line and reaches the solve (issue 24 item 4)
    d64 = recompute_density(snap.with_resolution(source="command line", neighbours=64), h_min=0, progress=False)
    assert d64.n_ngb == 64.0
    assert np.median(d64.densities.to_value("Msun/pc**3") / rho) == pytest.approx(0.9914, abs=2e-4)


def test_fresh_output_is_the_kernel_sum_at_the_stored_support(fixture_file):
    # README: t = 0: median |d| 2.1e-8, p99 5.2e-8 (float32 exact)
    snap = snapcheck.open(fixture_file(SNAP))
    gas = snap.gas
    rho = kernel_density(gas.coordinates, gas.masses, gas.kernel_support / CUBIC, kernel="cubic_spline")
    dev = np.abs(rho.to_value("Msun/pc**3") / gas.densities.to_value("Msun/pc**3") - 1)
    assert np.percentile(dev, 99) <= 1e-6 and np.median(dev) <= 1e-7


def test_softening_h_min_and_neighbours_are_missing_without_and_known_with_the_parameter_file(fixture_file):
    # README: the softening, DesNumNgb and MinGasHsmlFractional are not recorded anywhere in the file
    path = fixture_file(SNAP)
    with pytest.raises(MissingResolutionError, match="Gadget-2 does not record its softening.*--params"):
        _ = snapcheck.open(path).resolution
    resolved = snapcheck.open(path).resolved_parameters()
    assert resolved["h_min"][0] is None and "no clamp visible" in resolved["h_min"][1]
    snap = snapcheck.open(path, parameter_file=fixture_file(PARAMS))
    res = snap.resolution
    # SofteningGas 0.02 kpc; MinGasHsml = 0.1 x 2.8 x eps (gravtree.c L501-L503), h_min = support / gamma_k
    assert float(res.softening.to("pc")) == pytest.approx(0.02 * KPC_PC, rel=1e-12)
    assert float(res.h_min.to("pc")) == pytest.approx(0.1 * 2.8 * 0.02 * KPC_PC / CUBIC, rel=1e-12)
    assert snap.density_definition.n_ngb == 32.0 and "evrard_gadget2.param DesNumNgb = 32" in res.sources["eta"]
    assert "evrard_gadget2.param" in res.sources["softening"] and "MinGasHsmlFractional = 0.1" in res.sources["h_min"]
    # the parameter file's units and PeriodicBoundariesOn (begrun.c L704-L722) are read too
    assert "evrard_gadget2.param UnitLength_in_cm" in snap.units["system"]
    assert snap.periodic is False and "PeriodicBoundariesOn = 0" in snap.metadata.sources["periodic"]


def test_one_hydrogen_fraction_is_gadget2s_convention(fixture_file):
    # issue 24 item 9: HYDROGEN_MASSFRAC 0.76 (Gadget-2 allvars.h L57) for temperatures and n_H alike
    snap = snapcheck.open(fixture_file(SNAP))
    assert snap.hydrogen_mass_fraction == 0.76
    assert "allvars.h L57" in snap.hydrogen_mass_fraction_source
    assert "X_H = 0.76" in snap.gas.derived["nH"] and "X_H = 0.76" in snap.gas.derived["temperatures"]


def test_bad_run_files_are_one_line_errors(fixture_file, tmp_path, capsys):
    snap = str(fixture_file(SNAP))
    with pytest.raises(MissingFileError, match="no such parameter file"):
        snapcheck.open(snap, parameter_file=tmp_path / "nope.param")
    binary = tmp_path / "binary.param"
    binary.write_bytes(b"\x00\x01DesNumNgb 32")
    with pytest.raises(UnsupportedFormatError, match="a binary file"):
        snapcheck.open(snap, parameter_file=binary)
    assert main(["info", snap, "--params", str(tmp_path / "nope.param")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("snapcheck: error: ") and "nope.param" in err and "\n" not in err
    # a SWIFT snapshot records its parameters: a Gadget-style file is refused
    with pytest.raises(UnsupportedFormatError, match="SWIFT snapshot"):
        snapcheck.open(fixture_file("swift/coldbox_hmin_large_0004.hdf5"), parameter_file=fixture_file(PARAMS))


def test_info_with_the_parameter_file_shows_every_value_with_its_source(fixture_file, capsys):
    assert main(["info", str(fixture_file(SNAP)), "--no-check", "--params", str(fixture_file(PARAMS)),
                 "--json", "-"]) == 0
    data = json.loads(capsys.readouterr().out)
    res = data["resolution"]
    assert res["softening_pc"] == pytest.approx(20.0, rel=1e-5) and res["h_min_pc"] == pytest.approx(3.067, abs=1e-3)
    assert data["density_definition"]["neighbours"] == 32.0
    assert "PeriodicBoundariesOn" in data["periodic_source"] and data["periodic"] is False
