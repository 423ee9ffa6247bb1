"""Reader-side validation (issue 11): every bad input is one SnapcheckError line naming file and field.

Each case mutates a copy of a real fixture (one member file of the cosmological sets, opened on
its own) and asserts, at the API level: the error class, that ``str(err)`` is one line starting
with the file's path, naming the dataset or attribute, and what is wrong; and that it is raised
by ``snapcheck.open`` (metadata only) or, for values, on first read of the column.
"""

from __future__ import annotations

import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest

import snapcheck
from snapcheck.errors import (
    CorruptDataError,
    FieldNotFoundError,
    InvalidParameterError,
    MissingResolutionError,
    SnapcheckError,
)

SWIFT_MEMBER = "swift_cosmo/snap_0000/snap_0000.0.hdf5"
GADGET_MEMBER = "gadget4_cosmo/snapdir_000/snapshot_000.0.hdf5"


@pytest.fixture
def swift_copy(fixture_file, tmp_path):
    path = tmp_path / "swift.hdf5"  # no ".N.hdf5": opened as a single file
    shutil.copy(fixture_file(SWIFT_MEMBER), path)
    return path


@pytest.fixture
def gadget_copy(fixture_file, tmp_path):
    path = tmp_path / "gadget.hdf5"
    shutil.copy(fixture_file(GADGET_MEMBER), path)
    return path


def _one_line(err: Exception, path, *words):
    text = str(err)
    assert isinstance(err, SnapcheckError)
    assert "\n" not in text and text.startswith(str(path) + ": "), text
    for word in words:
        assert word in text, (word, text)
    return text


def _set_attr(path, group, key, value):
    with h5py.File(path, "r+") as fh:
        fh[group].attrs[key] = value


def _replace(path, dataset, data):
    with h5py.File(path, "r+") as fh:
        del fh[dataset]
        fh[dataset] = data


def _open_error(path, cls=SnapcheckError):
    with pytest.raises(cls) as info:
        snapcheck.open(path)
    return info.value


# ---- units -----------------------------------------------------------------------------------------
def test_swift_file_without_units_is_an_error_not_cgs(swift_copy):
    with h5py.File(swift_copy, "r+") as fh:
        del fh["Units"]
    err = _open_error(swift_copy, FieldNotFoundError)
    _one_line(err, swift_copy, "/Units")


@pytest.mark.parametrize("value, problem", [("abc", "not a number"), (0.0, "must be positive"),
                                            (-3.0e24, "must be positive"), (np.nan, "not finite")])
def test_swift_unit_must_be_a_positive_number(swift_copy, value, problem):
    _set_attr(swift_copy, "Units", "Unit length in cgs (U_L)", value)
    _one_line(_open_error(swift_copy, CorruptDataError), swift_copy, "/Units", "Unit length in cgs (U_L)", problem)


@pytest.mark.parametrize("value, problem", [("kpc", "not a number"), (0.0, "must be positive"),
                                            (np.inf, "not finite")])
def test_gadget_unit_must_be_a_positive_number(gadget_copy, value, problem):
    _set_attr(gadget_copy, "Parameters", "UnitLength_in_cm", value)
    _one_line(_open_error(gadget_copy, CorruptDataError), gadget_copy, "UnitLength_in_cm", problem)


# ---- numeric header fields and parameters ------------------------------------------------------------
@pytest.mark.parametrize("key, value", [("NumPart_ThisFile", "many"), ("NumPart_ThisFile", [1.5, 2, 0, 0, 0, 0, 0]),
                                        ("NumPart_ThisFile", [-5, 0, 0, 0, 0, 0, 0]), ("Time", "yesterday"),
                                        ("Scale-factor", "0.1x"), ("BoxSize", "eight")])
def test_swift_header_fields_must_be_numeric(swift_copy, key, value):
    _set_attr(swift_copy, "Header", key, value)
    _one_line(_open_error(swift_copy, CorruptDataError), swift_copy, f"/Header/{key}")


@pytest.mark.parametrize("key, value", [("NumPart_ThisFile", "many"), ("Time", "a"), ("Redshift", "high")])
def test_gadget_header_fields_must_be_numeric(gadget_copy, key, value):
    _set_attr(gadget_copy, "Header", key, value)
    _one_line(_open_error(gadget_copy, CorruptDataError), gadget_copy, f"/Header/{key}")


@pytest.mark.parametrize("value, problem", [(b"zero point one", "not a number"), (b"-0.1", "must be >= 0")])
def test_h_min_ratio_must_be_a_number_at_least_zero(swift_copy, value, problem):
    _set_attr(swift_copy, "Parameters", "SPH:h_min_ratio", value)
    _one_line(_open_error(swift_copy, CorruptDataError), swift_copy, "SPH:h_min_ratio", problem)


def test_gadget_hubble_parameter_must_be_positive_in_a_comoving_run(gadget_copy):
    _set_attr(gadget_copy, "Parameters", "HubbleParam", 0.0)
    _one_line(_open_error(gadget_copy, CorruptDataError), gadget_copy, "HubbleParam", "must be positive")


# ---- coordinates: shape and dtype from the dataset's metadata -------------------------------------------
@pytest.mark.parametrize("reader", ["swift", "gadget"])
@pytest.mark.parametrize("make, problem", [
    (lambda n: np.zeros((n, 2)), "shape ({n}, 2), expected (N, 3)"),
    (lambda n: np.zeros((n, 4)), "shape ({n}, 4), expected (N, 3)"),
    (lambda n: np.zeros(n), "shape ({n},), expected (N, 3)"),
    (lambda n: np.zeros((n, 3), dtype=np.int32), "dtype int32, expected a float type"),
    (lambda n: np.full((n, 3), b"x"), "expected a float type"),
    (lambda n: np.zeros((n - 1, 3)), "{m} rows but the header counts {n} particles"),
])
def test_coordinates_must_be_n_by_3_floats(swift_copy, gadget_copy, reader, make, problem):
    path = swift_copy if reader == "swift" else gadget_copy
    with h5py.File(path, "r") as fh:
        n = fh["PartType0/Coordinates"].shape[0]
    _replace(path, "PartType0/Coordinates", make(n))
    err = _open_error(path, CorruptDataError)  # at open: no particle data is read
    _one_line(err, path, "/PartType0/Coordinates", problem.format(n=n, m=n - 1))


# ---- box size ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("reader", ["swift", "gadget"])
@pytest.mark.parametrize("value", [0.0, -8.0, np.nan, np.inf, [8.0, 0.0, 8.0]])
def test_box_size_must_be_positive_and_finite(swift_copy, gadget_copy, reader, value):
    path = swift_copy if reader == "swift" else gadget_copy
    _set_attr(path, "Header", "BoxSize", value)
    _one_line(_open_error(path, CorruptDataError), path, "/Header/BoxSize", "must be positive and finite")


# ---- values checked where they are used: on read -------------------------------------------------------
@pytest.mark.parametrize("reader, dataset, column", [
    ("swift", "Densities", "densities"), ("swift", "SmoothingLengths", "smoothing_lengths"),
    ("swift", "Masses", "masses"), ("gadget", "Density", "densities"),
    ("gadget", "SmoothingLength", "kernel_support"), ("gadget", "Masses", "masses"),
])
@pytest.mark.parametrize("bad", [np.nan, 0.0, -1.0, np.inf])
def test_densities_smoothing_lengths_masses_must_be_positive_and_finite_on_read(
        swift_copy, gadget_copy, reader, dataset, column, bad):
    path = swift_copy if reader == "swift" else gadget_copy
    with h5py.File(path, "r+") as fh:
        fh[f"PartType0/{dataset}"][3] = bad
        fh[f"PartType0/{dataset}"][7] = bad
    snap = snapcheck.open(path)  # metadata is fine
    with pytest.raises(CorruptDataError) as info:
        getattr(snap.gas, column)
    _one_line(info.value, path, f"/PartType0/{dataset}", "zero, negative, NaN or infinite values for 2 of")


def test_nan_coordinates_are_reported_on_read(swift_copy):
    with h5py.File(swift_copy, "r+") as fh:
        fh["PartType0/Coordinates"][5, 1] = np.nan
    with pytest.raises(CorruptDataError) as info:
        snapcheck.open(swift_copy).gas.coordinates  # noqa: B018
    _one_line(info.value, swift_copy, "/PartType0/Coordinates", "NaN or infinite values for 1 of")


# ---- softening ---------------------------------------------------------------------------------------------
def test_negative_softening_is_reported_as_negative(swift_copy, gadget_copy):
    for key in ("Gravity:comoving_baryon_softening",):
        _set_attr(swift_copy, "Parameters", key, b"-0.015")
    with h5py.File(swift_copy, "r+") as fh:
        del fh["GravityScheme"]  # so the (negative) parameter is the only record
    snap = snapcheck.open(swift_copy)
    with pytest.raises(MissingResolutionError) as info:
        snap.resolution  # noqa: B018
    text = str(info.value)
    assert "\n" not in text and str(swift_copy) in text and "negative" in text and "not in the file" not in text
    assert "comoving_baryon_softening" in text
    # an override still works
    import unyt

    assert float(snap.with_resolution(softening=250 * unyt.pc).resolution.softening.to("pc")) == 250.0
    _set_attr(gadget_copy, "Parameters", "SofteningComovingClass0", -16.0)
    with pytest.raises(MissingResolutionError, match="SofteningComovingClass0 = -16 in the file is negative"):
        snapcheck.open(gadget_copy).resolution  # noqa: B018


# ---- the API itself ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [None, 42, 3.5, ["snap.hdf5"], True])
def test_open_of_something_that_is_not_a_path_is_a_clear_error(bad):
    with pytest.raises(InvalidParameterError) as info:
        snapcheck.open(bad)
    text = str(info.value)
    assert "\n" not in text and text.startswith("path = ") and "must be a snapshot file path" in text


def test_subpackages_are_reachable_without_importing_them_first():
    code = ("import snapcheck as sc; f = sc.sph.density; assert callable(f); "
            "assert callable(sc.io.open); print('ok')")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr


def test_same_validation_whatever_the_way_the_file_is_opened(fixture_file, tmp_path):
    # a bad member is refused when the set is opened by its stem, by that member or by another member
    src = fixture_file("gadget4_cosmo/snapdir_000/snapshot_000.0.hdf5").parent
    out = tmp_path / "snapdir_000"
    shutil.copytree(src, out)
    bad = out / "snapshot_000.1.hdf5"
    _replace(bad, "PartType0/Coordinates", np.zeros((6644, 2)))
    for path in (out / "snapshot_000", out / "snapshot_000.0.hdf5", bad, out):
        err = _open_error(path, CorruptDataError)
        _one_line(err, bad, "/PartType0/Coordinates", "shape (6644, 2)")


def test_a_bad_swift_member_is_refused_by_its_name_and_by_the_others(fixture_file, tmp_path):
    src = fixture_file("swift_cosmo/snap_0000/snap_0000.hdf5").parent
    out = tmp_path / "snap_0000"
    shutil.copytree(src, out)
    bad = out / "snap_0000.1.hdf5"
    _replace(bad, "PartType1/Coordinates", np.zeros((11592, 3), dtype=np.int64))
    for path in (out / "snap_0000.0.hdf5", bad):  # the stem names the virtual file, which converts on read
        _one_line(_open_error(path, CorruptDataError), bad, "/PartType1/Coordinates", "expected a float type")


def test_a_missing_particle_type_is_reported_with_its_own_group(swift_copy, gadget_copy):
    snap = snapcheck.open(swift_copy)
    with pytest.raises(FieldNotFoundError) as info:
        snap["sinks"]
    _one_line(info.value, swift_copy, "/PartType3", "'sinks'")
    with pytest.raises(FieldNotFoundError) as info:
        snap["nonsense"]
    assert "PartType0" not in str(info.value) and "(nonsense)" in str(info.value)
    with pytest.raises(FieldNotFoundError) as info:
        snapcheck.open(gadget_copy).stars  # noqa: B018
    _one_line(info.value, gadget_copy, "/PartType4")
    with pytest.raises(AttributeError) as info:
        snap.dark_matter.densities  # noqa: B018
    assert "/PartType1/densities" in str(info.value)


@pytest.mark.parametrize("reader, dataset, key, value, problem", [
    ("gadget", "PartType0/Density", "to_cgs", "big", "not a number"),
    ("gadget", "PartType0/Density", "to_cgs", 0.0, "must be positive"),
    ("gadget", "PartType0/Coordinates", "a_scaling", "one", "not a number"),
    ("swift", "PartType0/Densities", "U_L exponent", "minus three", "not a number"),
    ("swift", "PartType0/Densities", "a-scale exponent", np.nan, "not finite"),
])
def test_dataset_unit_attributes_must_be_numbers(swift_copy, gadget_copy, reader, dataset, key, value, problem):
    path = swift_copy if reader == "swift" else gadget_copy
    _set_attr(path, dataset, key, value)
    _one_line(_open_error(path, CorruptDataError), path, f"/{dataset} '{key}'", problem)
