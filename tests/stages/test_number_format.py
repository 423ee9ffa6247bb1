"""One number format for every sentence and table (snapcheck.units.format_number).

The verdict, the recommendations, the report page and the CLI tables once mixed "1.05e+03"
(Python's ``.3g``) with "2.41e5" (snapcheck's own); they now all go through one function.
"""

import math
import re

import pytest
import unyt
from hypothesis import given
from hypothesis import strategies as st

from snapcheck.criteria.resolution import Resolution
from snapcheck.stages import recommend
from snapcheck.units import format_number


@pytest.mark.parametrize(("x", "digits", "unit", "text"), [
    (2.18e9, 3, "Msun", "2.18e9 Msun"),        # the README's runaway-zone mass
    (1050.0, 3, "cm^-3", "1050 cm^-3"),        # was "1.05e+03 cm^-3" in the verdict (docs/cli.md)
    (241_500.0, 3, "cm^-3", "2.42e5 cm^-3"),   # the fixture's highest recomputed n_H, rounded
    (1e4, 3, "cm^-3", "1.00e4 cm^-3"),         # n_sim,max of eq. 11
    (77.46, 3, "pc", "77.5 pc"),
    (77.46, 4, "pc", "77.46 pc"),
    (0.031, 3, None, "0.031"),
    (9999.7, 3, None, "1.00e4"),               # rounds across the plain/exponent boundary
    (0.0099996, 3, None, "0.01"),
    (-3.1e-5, 3, None, "-3.10e-5"),
    (0.0, 3, "Msun", "0 Msun"),
    (32768, 3, None, "32768"),                 # an integer count is printed in full
    (12345.6, 5, "Myr", "12346 Myr"),          # more digits widen the plain range
    (None, 3, "Msun", "n/a"),
    (math.nan, 3, "pc", "n/a"),
    (math.inf, 3, None, "n/a"),
])
def test_format_number_writes_numbers_as_a_person_would(x, digits, unit, text):
    assert format_number(x, digits, unit) == text


@given(st.floats(min_value=-1e30, max_value=1e30, allow_nan=False).filter(lambda v: v == 0 or abs(v) > 1e-30),
       st.integers(min_value=1, max_value=8))
def test_the_printed_number_reads_back_to_its_significant_figures(x, digits):
    text = format_number(x, digits)
    assert "+" not in text and "e0" not in text and "e-0" not in text
    back = float(text)
    assert back == pytest.approx(x, rel=0.5 * 10.0 ** (1 - digits) * (1 + 1e-9), abs=1e-300)


def test_recommendation_messages_print_1050_cm3_plainly():
    res = Resolution(1e5 * unyt.Msun, 250 * unyt.pc, h_min=77.5 * unyt.pc)
    recs = recommend(res, nH_max_recomputed_cm3=1050.0, zone_mass_recomputed_Msun=1e7, X_H=0.74)
    text = " ".join(recs.messages)
    assert "reaches 1050 cm^-3" in text
    assert not re.search(r"\de[+]", text)
    # eq. 11/15: h = 8.26 pc at 1e4 cm^-3 (the paper rounds to 8.3 pc), x (1e4 / 1050)^1/3 = 2.12 at 1050 cm^-3;
    # the first is the recommendation, the second only a diagnostic (issue 27)
    assert "n_sim,max = 1.00e4 cm^-3" in text and "set h_min <= 8.26 pc" in text
    assert "h_min would have to be < 17.5 pc" in text

