"""Resolution: validation, conversions, presets (Ploeckinger et al. 2023, Table 2, secs. 3.2 and 4)."""

import json

import pytest
import unyt

from snapcheck.criteria import Resolution
from snapcheck.errors import InvalidParameterError, SnapcheckError, UnitError

GAMMA_K_C2 = 1.936492


def test_resolution_normalises_units_to_msun_and_pc():
    r = Resolution(2e36 * unyt.g, 0.25 * unyt.kpc, h_min=7.75e-3 * unyt.kpc)
    assert str(r.particle_mass.units) == "Msun" and str(r.softening.units) == "pc"
    assert float(r.softening.v) == pytest.approx(250.0)
    assert float(r.h_min.v) == pytest.approx(7.75)
    assert float(r.particle_mass.v) == pytest.approx(2e36 / 1.98841586e33, rel=1e-6)


@pytest.mark.parametrize("kwargs, error, needle", [
    (dict(particle_mass=0 * unyt.Msun, softening=250 * unyt.pc), InvalidParameterError, "particle_mass"),
    (dict(particle_mass=-1 * unyt.Msun, softening=250 * unyt.pc), InvalidParameterError, "must be positive"),
    (dict(particle_mass=1e5 * unyt.Msun, softening=0 * unyt.pc), InvalidParameterError, "softening"),
    (dict(particle_mass=1e5 * unyt.Msun, softening=250 * unyt.Msun), UnitError, "length"),
    (dict(particle_mass=1e5, softening=250 * unyt.pc), UnitError, "unit"),
    (dict(particle_mass=1e5 * unyt.Msun, softening=250 * unyt.pc, h_min=-1 * unyt.pc), InvalidParameterError, ">= 0"),
    (dict(particle_mass=1e5 * unyt.Msun, softening=250 * unyt.pc, eta=0.0), InvalidParameterError, "eta"),
    (dict(particle_mass=1e5 * unyt.Msun, softening=250 * unyt.pc, kernel="gauss"), InvalidParameterError, "kernel"),
    (dict(particle_mass=1e5 * unyt.Msun, softening=250 * unyt.pc, softening_mode="sometimes"),
     InvalidParameterError, "softening mode"),
])
def test_resolution_rejects_bad_parameters_with_a_named_error(kwargs, error, needle):
    with pytest.raises(error) as info:
        Resolution(**kwargs)
    assert isinstance(info.value, SnapcheckError)
    assert needle in str(info.value)


def test_h_min_zero_is_accepted_as_a_bare_number():
    r = Resolution(1e5 * unyt.Msun, 250 * unyt.pc, h_min=0)
    assert float(r.h_min.v) == 0.0 and r.h_min_ratio == 0.0


def test_from_h_min_ratio_follows_swift_rule():
    # SWIFT: h_min = h_min_ratio * 3 eps / gamma_k = 1.5492 eps h_min_ratio (sec. 3.1)
    r = Resolution.from_h_min_ratio(1e5 * unyt.Msun, 250 * unyt.pc, 0.2)
    assert float(r.h_min.v) == pytest.approx(0.2 * 3 * 250 / GAMMA_K_C2, rel=1e-12)
    assert r.h_min_ratio == pytest.approx(0.2, rel=1e-12)
    assert "h_min_ratio" in r.sources["h_min"]


def test_derived_scales():
    r = Resolution(1e5 * unyt.Msun, 250 * unyt.pc, h_min=77.5 * unyt.pc)
    assert float(r.l_soft.v) == pytest.approx(375.0)                      # l_soft = 1.5 eps
    assert float(r.H_grav.v) == pytest.approx(750.0)                      # H = 3 eps
    assert float(r.l_smooth_min.v) == pytest.approx(GAMMA_K_C2 * 77.5)    # gamma_k h_min
    assert r.gamma_k == GAMMA_K_C2


def test_replace_records_the_source_of_changed_fields_only():
    r = Resolution.preset("EAGLE").replace(h_min=10 * unyt.pc)
    assert float(r.h_min.v) == 10.0
    assert r.sources["h_min"] == "command line"
    assert r.sources["softening"].startswith("preset EAGLE")
    r2 = r.replace(source="file: /Parameters SPH:h_min_ratio", h_min_ratio=0.02)
    assert float(r2.h_min.v) == pytest.approx(0.02 * 3 * 700 / GAMMA_K_C2)
    assert r2.sources["h_min"] == "file: /Parameters SPH:h_min_ratio"
    with pytest.raises(InvalidParameterError):
        r.replace(mass=1)


def test_to_dict_is_json_ready_with_the_summary_keys():
    d = Resolution.preset("ISOLATED-FIDUCIAL").to_dict()
    assert set(d) >= {"particle_mass_Msun", "softening_pc", "h_min_pc", "h_min_ratio", "eta", "kernel",
                      "softening_mode", "source", "name"}
    json.dumps(d, allow_nan=False)
    assert d["h_min_pc"] == 77.5 and d["softening_pc"] == 250.0 and d["particle_mass_Msun"] == 1e5
    unknown = Resolution(1e5 * unyt.Msun, 250 * unyt.pc).to_dict()
    assert unknown["h_min_pc"] is None and unknown["h_min_ratio"] is None


def test_resolution_is_hashable_and_compares_by_value():
    a, b = Resolution.preset("EAGLE"), Resolution.preset("eagle")
    assert a == b and hash(a) == hash(b)
    assert a != a.replace(h_min=1 * unyt.pc)


def test_preset_names_are_case_insensitive_and_unknown_ones_list_the_known():
    assert Resolution.preset("eagle-high-res").name == "EAGLE-HIGH-RES"
    with pytest.raises(InvalidParameterError) as info:
        Resolution.preset("MILLENNIUM")
    for name in ("EAGLE", "APOSTLE-L1", "FIREBOX", "TNG50"):
        assert name in str(info.value)


def test_every_literature_row_is_a_preset():
    names = set(Resolution.presets())
    assert {"EAGLE", "EAGLE-HIGH-RES", "APOSTLE-L1", "ALTERNATIVE", "FIREBOX", "TNG50",
            "ISOLATED-FIDUCIAL", "ISOLATED-HMIN24.5", "ISOLATED-HMIN7.75", "ISOLATED-EPS500",
            "ISOLATED-MB8E5"} <= names
    for name in names:
        r = Resolution.preset(name)
        assert r.name == name
        assert all(src.startswith(f"preset {name} (") for src in r.sources.values())


# Table 2 and sec. 4: (m_B, eps, h_min as printed, nominal h_min_ratio, tolerance of the ratio rule).
# The paper rounds 3/gamma_k = 1.5492 to 1.55 (0.05 %); 24.5 pc is quoted for ratio 0.063 (0.4 %);
# the alternative set quotes h_min = 2 pc with h_min_ratio = 0.006 (1.86 pc, 7 %).
TABLE = [
    ("EAGLE", 1.81e6, 700, 108.50, 0.1, 1e-3),
    ("EAGLE-HIGH-RES", 2.26e5, 350, 54.25, 0.1, 1e-3),
    ("APOSTLE-L1", 1.0e4, 134, 20.77, 0.1, 1e-3),
    ("ALTERNATIVE", 1e5, 200, 2.00, 0.006, 0.08),
    ("ISOLATED-FIDUCIAL", 1e5, 250, 77.5, 0.2, 1e-3),
    ("ISOLATED-HMIN24.5", 1e5, 250, 24.5, 0.063, 5e-3),
    ("ISOLATED-HMIN7.75", 1e5, 250, 7.75, 0.02, 1e-3),
]


@pytest.mark.parametrize("name, m_B, eps, h_min, ratio, rtol", TABLE)
def test_h_min_column_of_the_literature_table_follows_from_the_ratios(name, m_B, eps, h_min, ratio, rtol):
    r = Resolution.preset(name)
    assert float(r.particle_mass.v) == m_B and float(r.softening.v) == eps and float(r.h_min.v) == h_min
    from_ratio = Resolution.from_h_min_ratio(m_B * unyt.Msun, eps * unyt.pc, ratio)
    assert float(from_ratio.h_min.v) == pytest.approx(h_min, rel=rtol)


def test_adaptive_presets_match_sec_3_2_1_2():
    fire = Resolution.preset("FIREBOX")
    assert fire.softening_mode == "adaptive"
    assert float(fire.l_soft.v) == pytest.approx(2.25)            # l_soft,min = 1.5 * 1.5 pc
    assert float(fire.l_smooth_min.v) == pytest.approx(2.25, rel=1e-6)  # = l_smooth,min
    tng = Resolution.preset("TNG50")
    assert tng.softening_mode == "adaptive" and float(tng.l_soft.v) == pytest.approx(108.0)
    assert float(tng.h_min.v) == 0.0
