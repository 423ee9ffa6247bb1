"""snapcheck.units: constants, conversions at the edge, and command-line quantity parsing."""

import numpy as np
import pytest
import unyt
from hypothesis import given
from hypothesis import strategies as st
from unyt.testing import assert_allclose_units

from snapcheck.errors import UnitError
from snapcheck.units import (
    GAMMA,
    MU,
    X_H,
    density_to_nH,
    from_internal,
    nH_to_density,
    parse_quantity,
    sound_speed,
    temperature_from_sound_speed,
    to_internal,
)


def test_constants_are_the_papers_defaults():
    assert (X_H, MU) == (0.74, 1.28)
    assert GAMMA == pytest.approx(5 / 3)


def test_nH_to_density_is_nH_mH_over_XH():
    rho = nH_to_density(1 * unyt.cm**-3)
    expected = unyt.physical_constants.mass_hydrogen / 0.74 / unyt.cm**3
    assert_allclose_units(rho.to("g/cm**3"), expected.to("g/cm**3"), rtol=1e-12)


def test_hydrogen_fraction_is_overridable():
    rho = nH_to_density(1 * unyt.cm**-3, X_H=0.752)
    assert float(density_to_nH(rho, X_H=0.752).to("cm**-3")) == pytest.approx(1.0, rel=1e-12)
    assert float(density_to_nH(rho).to("cm**-3")) == pytest.approx(0.74 / 0.752, rel=1e-12)


@given(st.floats(min_value=1e-6, max_value=1e10))
def test_nH_density_round_trip(n):
    back = density_to_nH(nH_to_density(n * unyt.cm**-3))
    assert float(back.to("cm**-3")) == pytest.approx(n, rel=1e-12)


def test_sound_speed_matches_paper_prefactor():
    # Ploeckinger et al. (2023) A12-A13: lambda_J,N = 1.5 pc (T/10 K)^1/2 (n_H/100)^-1/2 comes from
    # c_s = sqrt(gamma k T / (mu m_H)) = 0.328 km/s at 10 K.
    assert float(sound_speed(10 * unyt.K).to("km/s")) == pytest.approx(0.3277, abs=2e-4)


@given(st.floats(min_value=1.0, max_value=1e8))
def test_sound_speed_round_trip(T):
    assert float(temperature_from_sound_speed(sound_speed(T * unyt.K)).to("K")) == pytest.approx(T, rel=1e-12)


def test_arrays_broadcast_through_conversions():
    n = unyt.unyt_array([1.0, 10.0, 100.0], "cm**-3")
    assert nH_to_density(n).shape == (3,)
    assert sound_speed(unyt.unyt_array(np.full((2, 3), 100.0), "K")).shape == (2, 3)


def test_to_internal_converts_to_pc_and_msun():
    assert to_internal(1 * unyt.kpc, "length") == pytest.approx(1000.0)
    assert to_internal(1e10 * unyt.Msun, "mass") == pytest.approx(1e10)
    assert isinstance(to_internal(unyt.unyt_array([1.0, 2.0], "kpc"), "length"), np.ndarray)
    assert from_internal(3.0, "length") == 3.0 * unyt.pc


def test_to_internal_accepts_bare_zero_only():
    assert to_internal(0, "length", "h_min") == 0.0
    with pytest.raises(UnitError, match="h_min"):
        to_internal(5.0, "length", "h_min")


def test_to_internal_rejects_wrong_dimension_naming_the_argument():
    with pytest.raises(UnitError, match="softening.*not a length"):
        to_internal(3 * unyt.Msun, "length", "softening")


@pytest.mark.parametrize(
    "text, kind, expected",
    [("250pc", "length", 250 * unyt.pc), ("1e5Msun", "mass", 1e5 * unyt.Msun),
     ("0.2 kpc", "length", 0.2 * unyt.kpc), ("1e4*cm**-3", "number_density", 1e4 * unyt.cm**-3),
     ("3.5e-2 Myr", "time", 0.035 * unyt.Myr)],
)
def test_parse_quantity_reads_command_line_values(text, kind, expected):
    assert_allclose_units(parse_quantity(text, kind), expected)


@pytest.mark.parametrize("text", ["250", "pc", "250 furlongs", "250kg", ""])
def test_parse_quantity_rejects_bad_lengths(text):
    with pytest.raises(UnitError):
        parse_quantity(text, "length", "--softening")
