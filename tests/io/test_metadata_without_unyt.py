"""Opening a snapshot and ``snapcheck info`` run without unyt, with unyt's own numbers.

The readers keep their numbers as plain floats (time in Myr, box in kpc, particle mass in Msun,
softening and h_min in pc), converted with :data:`snapcheck.units.BASE_VALUES` and the column
factors with :data:`snapcheck.io.metadata.CGS_VALUES`: every such number must be the float unyt
gives, so that nothing the audit prints moves by an ulp, and unyt must not be imported on the way
(it costs ~0.5 s of the ~0.7 s ``snapcheck info`` takes).
"""

import json
import os
import subprocess
import sys

import h5py
import numpy as np
import pytest
import unyt
from hypothesis import given, settings
from hypothesis import strategies as st

import snapcheck
from snapcheck import units
from snapcheck.criteria import Resolution
from snapcheck.io import metadata

FIXTURES = os.path.join(os.path.dirname(__file__), "..", "..", "fixtures")
SWIFT = os.path.join(FIXTURES, "swift", "coldbox_hmin_large_0004.hdf5")
GADGET4 = os.path.join(FIXTURES, "gadget4", "runA_adiabatic_dmfof", "snapshot_009.hdf5")
SWIFT_STARS = os.path.join(FIXTURES, "swift", "clumps_stars_gas_0002.hdf5")


@pytest.mark.parametrize("unit", sorted(units.BASE_VALUES))
def test_base_values_are_unyts(unit):
    assert units.BASE_VALUES[unit] == unyt.Unit(unit).base_value


@pytest.mark.parametrize("unit", sorted(metadata.CGS_VALUES))
def test_cgs_values_are_unyts(unit):
    assert metadata.CGS_VALUES[unit] == float(unyt.unyt_quantity(1.0, unit).in_cgs().v)


def test_constants_are_unyts():
    pc = unyt.physical_constants
    assert units.G_INTERNAL == float(pc.G.to("pc**3/(Msun*Myr**2)"))
    assert units.M_H_MSUN == float(pc.mass_hydrogen.to("Msun"))
    assert units.M_H_G == float(pc.mass_hydrogen.to("g"))
    assert units.M_P_G == float(unyt.mp.in_cgs())
    assert units.K_B_CGS == float(unyt.kb.in_cgs())
    assert units.PC_CM == float(unyt.unyt_quantity(1.0, "pc").to("cm"))
    assert units.MYR_S == float(unyt.unyt_quantity(1.0, "Myr").to("s"))
    assert units.G is pc.G and units.m_H is pc.mass_hydrogen and units.k_B is pc.boltzmann_constant


_PAIRS = [("s", "Myr"), ("cm", "kpc"), ("cm", "pc"), ("g", "Msun"), ("kpc", "pc"), ("pc", "cm"),
          ("cm**2/s**2", "km**2/s**2"), ("km**2/s**2", "cm**2/s**2"), ("Myr", "s"), ("pc", "kpc")]


@settings(max_examples=200, deadline=None)
@given(st.floats(min_value=1e-30, max_value=1e40, allow_nan=False), st.sampled_from(_PAIRS))
def test_convert_gives_unyts_floats(value, pair):
    source, target = pair
    assert units.convert(value, source, target) == unyt.unyt_quantity(value, source).to_value(target)


def test_convert_arrays_as_unyt_does():
    x = np.random.default_rng(3).lognormal(0, 10, 1000)
    assert np.array_equal(units.convert(x, "cm", "kpc"), unyt.unyt_array(x, "cm").to_value("kpc"))


def _stored_swift_numbers(path):
    with h5py.File(path, "r") as f:
        header, u = dict(f["Header"].attrs), dict(f["Units"].attrs)
        internal = dict(f["InternalCodeUnits"].attrs)
    t_s = float(np.atleast_1d(header["Time"])[0]) * float(np.atleast_1d(u["Unit time in cgs (U_t)"])[0])
    box_cm = np.asarray(header["BoxSize"], dtype=np.float64) * float(np.atleast_1d(u["Unit length in cgs (U_L)"])[0])
    m_g = float(np.atleast_1d(header["InitialMassTable"])[0]) * float(
        np.atleast_1d(internal["Unit mass in cgs (U_M)"])[0])
    return t_s, box_cm, m_g


def test_swift_metadata_is_what_unyt_gives():
    snap = snapcheck.open(SWIFT)
    t_s, box_cm, m_g = _stored_swift_numbers(SWIFT)
    assert snap.metadata.time_Myr == float(unyt.unyt_quantity(t_s, "s").to("Myr"))
    assert snap.time == unyt.unyt_quantity(t_s, "s").to("Myr") and str(snap.time.units) == "Myr"
    assert np.array_equal(snap.boxsize.d, unyt.unyt_array(box_cm, "cm").to("kpc").d)
    assert str(snap.boxsize.units) == "kpc"
    mass, source = snap.resolution_parameters["particle_mass"]
    assert isinstance(mass, unyt.unyt_quantity) and str(mass.units) == "Msun"
    assert float(mass) == float(unyt.unyt_quantity(m_g, "g").to("Msun")) and "InitialMassTable" in source
    assert snap.resolution.particle_mass_Msun == float(mass)
    # every stored column's factor is the one unyt's CGS value of its display unit gives
    for spec in snap.metadata.particle_types["gas"].fields.values():
        if spec.unit != "dimensionless" and spec.unit in metadata.CGS_VALUES:
            assert metadata._cgs_value(spec.unit) == float(unyt.unyt_quantity(1.0, spec.unit).in_cgs().v)


def test_isothermal_energy_kept_in_km_per_s_squared():
    snap = snapcheck.open(SWIFT_STARS)
    u, source = snap.metadata.derivations["isothermal_specific_energy"]
    assert isinstance(u, float) and source == "Parameters EoS:isothermal_internal_energy"
    with h5py.File(SWIFT_STARS, "r") as f:
        u_internal = float(f["Parameters"].attrs["EoS:isothermal_internal_energy"])
        internal = dict(f["InternalCodeUnits"].attrs)
    u_cgs = u_internal * float(np.atleast_1d(internal["Unit length in cgs (U_L)"])[0]) ** 2 / float(
        np.atleast_1d(internal["Unit time in cgs (U_t)"])[0]) ** 2
    assert u == float(unyt.unyt_quantity(u_cgs, "cm**2/s**2").to("km**2/s**2"))


def test_resolution_from_values_equals_the_unyt_one():
    by_numbers = Resolution.from_values(1e5, 250.0, 77.5, sources={"h_min": "test"})
    by_quantities = Resolution(1e5 * unyt.Msun, 0.25 * unyt.kpc, h_min=77.5 * unyt.pc, sources={"h_min": "test"})
    assert by_numbers == by_quantities and hash(by_numbers) == hash(by_quantities)
    assert by_numbers.softening == unyt.unyt_quantity(250.0, "pc") and str(by_numbers.h_min.units) == "pc"
    assert by_numbers.sources["particle_mass"] == "argument"
    ratio = by_numbers.replace(h_min_ratio=0.2)
    assert ratio.h_min_pc == pytest.approx(77.4597, rel=1e-5) and ratio.sources["h_min"] == "command line"
    assert Resolution.from_h_min_ratio(1e5 * unyt.Msun, 250 * unyt.pc, 0.2).h_min_pc == ratio.h_min_pc


def test_resolution_from_values_is_checked():
    with pytest.raises(snapcheck.errors.InvalidParameterError, match="particle_mass = .*must be positive"):
        Resolution.from_values(-1.0, 250.0)
    with pytest.raises(snapcheck.errors.InvalidParameterError, match="must be finite"):
        Resolution.from_values(1e5, float("inf"))
    with pytest.raises(snapcheck.errors.UnitError):
        Resolution(1e5, 250 * unyt.pc)  # a bare number from a user is still refused


_PROBE = """
import contextlib, io, json, sys
from snapcheck.cli import main
out = io.StringIO()
with contextlib.redirect_stdout(out):
    code = main(["info", sys.argv[1], "--json", "-"])
print(json.dumps({"code": code, "loaded": {m: m in sys.modules for m in ("unyt", "sympy", "numba", "scipy")},
                  "info": json.loads(out.getvalue())}))
"""


@pytest.mark.parametrize("path", [SWIFT, GADGET4], ids=["swift", "gadget4"])
def test_info_imports_neither_unyt_nor_the_kernels(path):
    result = subprocess.run([sys.executable, "-c", _PROBE, path], capture_output=True, text=True, check=True,
                            env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    probe = json.loads(result.stdout)
    assert probe["code"] == 0
    assert probe["loaded"] == {"unyt": False, "sympy": False, "numba": False, "scipy": False}
    # and it says what the unyt path says
    snap = snapcheck.open(path)
    info = probe["info"]
    assert info["time_Myr"] == float(snap.time.to_value("Myr"))
    assert info["boxsize_kpc"] == [float(v) for v in snap.boxsize.to_value("kpc")]
    assert info["resolution"]["softening_pc"] == float(snap.resolution.softening.to_value("pc"))
    assert info["gas_extent_kpc"][1] == [float(v) for v in snap.gas.coordinates.to_value("kpc").max(axis=0)]


@pytest.mark.parametrize("z", [0.0, 0.5, 1.0, 2.500000000000001, 5.0, 9.019211159650947, -0.5])
@pytest.mark.parametrize("om", [0.307, 0.3, 0.25])
def test_flat_lcdm_age_is_astropys(z, om):
    from astropy.cosmology import LambdaCDM

    spec = metadata.Cosmology("LambdaCDM", (("H0", 67.77), ("Om0", om), ("Ode0", 1.0 - om), ("Ob0", 0.048)))
    reference = float(LambdaCDM(H0=67.77, Om0=om, Ode0=1.0 - om, Ob0=0.048).age(z).to("Myr").value)
    assert spec.age_Myr(z) == pytest.approx(reference, rel=1e-12)
    assert metadata.MPC_KM == pytest.approx(float(__import__("astropy.units").units.Mpc.to("km")), rel=1e-15)


def test_other_cosmologies_ask_astropy():
    spec = metadata.Cosmology("LambdaCDM", (("H0", 70.0), ("Om0", 0.3), ("Ode0", 0.6), ("Tcmb0", 2.7255)))
    assert spec.age_Myr(1.0) == float(spec.build().age(1.0).to("Myr").value)
