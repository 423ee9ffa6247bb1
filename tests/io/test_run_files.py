"""The run's own text files: Gadget-2 / GIZMO / AREPO parameter files and Config.sh (snapcheck.io.run_files)."""

import pytest
from hypothesis import given
from hypothesis import strategies as st

import snapcheck
from snapcheck.errors import UnsupportedFormatError
from snapcheck.io.run_files import read_config_file, read_parameter_file


def test_the_fixtures_parameter_files_parse_to_the_runs_values(fixture_file):
    gizmo = read_parameter_file(fixture_file("gizmo/sph_hmin/evrard_gizmo.params"))
    assert gizmo["MinGasHsmlFractional"] == 1.0 and gizmo["DesNumNgb"] == 32 and gizmo["Softening_Type0"] == 0.05
    assert gizmo["InitCondFile"] == "evrard_n32" and gizmo["UnitLength_in_cm"] == 3.085678e21
    gadget2 = read_parameter_file(fixture_file("gadget2/evrard_gadget2.param"))
    assert gadget2["TimeMax"] == 0.05 and gadget2["PeriodicBoundariesOn"] == 0  # "TimeMax\t 0.05": any whitespace
    arepo = read_parameter_file(fixture_file("arepo/evrard/param.txt"))
    assert arepo["GasSoftFactor"] == 2.5 and arepo["SofteningComovingType0"] == 0.02
    assert read_config_file(fixture_file("gizmo/config/Config_sph_wc2.sh")) == {
        "HYDRO_DENSITY_SPH": "", "EOS_GAMMA": "(5.0/3.0)", "KERNEL_FUNCTION": 6}
    arepo_config = read_config_file(fixture_file("arepo/evrard/Config.sh"))
    assert "GRAVITY_NOT_PERIODIC" in arepo_config and arepo_config["DOUBLEPRECISION"] == 1


def test_gizmo_alternate_parameter_names_are_understood(fixture_file, tmp_path):
    # GIZMO begrun.c L1206-L1230: Minimum_Gas_KernelSize_RelativetoSoftening is MinGasHsmlFractional
    params = tmp_path / "run.params"
    params.write_text("Minimum_Gas_KernelSize_RelativetoSoftening  0.1\n% comment\n")
    res = snapcheck.open(fixture_file("gizmo/sph/snapshot_000.hdf5"), parameter_file=params).resolution
    assert float(res.h_min.to("pc")) == pytest.approx(3.0672, abs=1e-4)
    assert "Minimum_Gas_KernelSize_RelativetoSoftening = 0.1" in res.sources["h_min"]


def test_a_file_with_no_tag_value_line_is_refused(tmp_path):
    path = tmp_path / "empty.param"
    path.write_text("% only comments\n\n")
    with pytest.raises(UnsupportedFormatError, match="no 'Tag value' line"):
        read_parameter_file(path)


@given(st.dictionaries(st.from_regex(r"[A-Za-z][A-Za-z0-9_]{0,15}", fullmatch=True),
                       st.one_of(st.integers(-10**6, 10**6), st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)),
                       min_size=1, max_size=12))
def test_written_parameters_read_back(tmp_path_factory, values):
    path = tmp_path_factory.mktemp("params") / "p.txt"
    path.write_text("\n".join(f"{k}    {v!r}   % note" for k, v in values.items()) + "\n")
    got = read_parameter_file(path)
    assert got.keys() == values.keys()
    for key, value in values.items():
        assert got[key] == pytest.approx(value, rel=1e-15, abs=0)
