"""Every SWIFT example parameter file (fixtures/swift_params, SWIFT 8a8f0d7's examples/) parses or gives a reason.

The reasons are the four of fixtures/swift_params/README.md; the recommendations of a few of the
EAGLE and isolated-galaxy set-ups are checked against hand calculations of eqs. (7), (8) and (11).
"""

import json
from pathlib import Path

import pytest
import unyt

from snapcheck.errors import ParameterFileError
from snapcheck.params import check_parameters
from snapcheck.sph.kernels import get_kernel

REPOSITORY = Path(__file__).resolve().parents[2]
MANIFEST = json.loads((REPOSITORY / "fixtures" / "MANIFEST.json").read_text())
FILES = sorted(k.removeprefix("swift_params/") for k in MANIFEST if k.startswith("swift_params/") and k.endswith(".yml"))
REASONS = ("no Gravity section: hydrodynamics without self-gravity", "no SPH section: a run without SPH gas",
           "no InternalUnitSystem section: not a SWIFT run's parameter file")
WC2 = get_kernel("wendland_c2").gamma_k
M_B = 1e6 * unyt.Msun


def h_eq7_pc(m_B_Msun, n_cm3, x_h=0.752, eta=1.2348):
    return eta * (x_h * m_B_Msun * 1.98841586e33 / (1.6737352238e-24 * n_cm3)) ** (1 / 3) / 3.0856775809623245e18


def test_the_manifest_holds_every_example_file():
    assert len(FILES) == 210


@pytest.mark.parametrize("relative", FILES)
def test_every_example_parses_or_gives_a_one_line_reason(fixture_file, relative):
    path = fixture_file(f"swift_params/{relative}")
    try:
        check = check_parameters(path, particle_mass=M_B, kernel="wendland_c2")
    except ParameterFileError as exc:
        text = str(exc)
        assert "\n" not in text and text.startswith(f"{path}: ")
        assert text.removeprefix(f"{path}: ").startswith(REASONS), text
        return
    run = check.run
    assert run.code == "SWIFT" and run.particle_mass_Msun == pytest.approx(1e6)
    assert check.headline.startswith(("set `SPH:h_min_ratio` <= ", "keep `SPH:h_min_ratio` <= "))
    # eq. 11 in the file's own parameter: the bound times 3 eps / gamma_k where h_min is largest is h(n_sim,max)
    advice = check.advice
    assert advice.h_min_max_pc == pytest.approx(h_eq7_pc(1e6, 1e4, x_h=run.X_H, eta=run.eta), rel=1e-6)
    assert advice.max_value * 3 * run.softening_pc() / WC2 == pytest.approx(advice.h_min_max_pc, rel=1e-9)
    assert advice.ok == (run.h_min_pc() <= advice.h_min_max_pc * (1 + 1e-9))
    assert len(check.rows) >= 1 and check.text().count("\n") > 10


def test_outcomes_are_the_readmes_counts(fixture_file):
    counts = {"ok": 0, **{r: 0 for r in REASONS}}
    for relative in FILES:
        path = fixture_file(f"swift_params/{relative}")
        try:
            check_parameters(path, particle_mass=M_B, kernel="wendland_c2")
            counts["ok"] += 1
        except ParameterFileError as exc:
            counts[next(r for r in REASONS if str(exc).removeprefix(f"{path}: ").startswith(r))] += 1
    assert list(counts.values()) == [66, 116, 25, 3]


def test_eagle_25_low_z_recommendation(fixture_file):
    # h_min_ratio 0.1, eps = min(a 2.6994 ckpc, 0.7 pkpc), outputs from a = 0.91 on: 0.7 kpc at every output
    check = check_parameters(fixture_file("swift_params/EAGLE_low_z/EAGLE_25/eagle_25.yml"),
                             particle_mass=1.81e6 * unyt.Msun, kernel="wendland_c2")
    run = check.run
    assert run.softening.comoving_pc == pytest.approx(2699.4, rel=1e-4)
    assert run.softening.max_physical_pc == pytest.approx(700.0, rel=1e-6)
    assert run.h_min_pc() == pytest.approx(0.1 * 3 * 700 / WC2, rel=1e-6)       # 108.4 pc, Table 2's 108.5
    h11 = h_eq7_pc(1.81e6, 1e4)                                                  # 21.8 pc
    assert check.advice.max_value == pytest.approx(h11 * WC2 / 2100, rel=1e-6)   # 0.0201
    assert check.headline == "set `SPH:h_min_ratio` <= 0.0201 (h_min <= 21.8 pc at z <= 0.0989)"
    assert check.rows[0]["n_H_hmin_cm3"] == pytest.approx(
        0.752 / 1.6737352238e-24 * 1.2348**3 * 1.81e6 * 1.98841586e33 / (run.h_min_pc() * 3.0856775809623245e18) ** 3,
        rel=1e-6)


def test_eagle_ics_file_with_the_small_ratio_is_safe_at_z_0(fixture_file):
    check = check_parameters(fixture_file("swift_params/EAGLE_ICs/EAGLE_25/eagle_25.yml"),
                             particle_mass=1.81e6 * unyt.Msun, kernel="wendland_c2")
    assert check.run.h_min.value == 0.01 and check.run.h_min_pc() == pytest.approx(10.84, abs=0.01)
    assert check.advice.ok and check.headline.startswith("keep `SPH:h_min_ratio` <= 0.0201")
    assert check.run.sources["outputs"].startswith("Snapshots:output_list ./output_list.txt")
