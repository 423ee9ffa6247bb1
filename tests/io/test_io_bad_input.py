"""Bad input: one clear SnapshotError each, exit 2 from `snapcheck info`, input file unchanged."""

import hashlib
import os
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
import unyt

import snapcheck
from snapcheck.cli import main
from snapcheck.errors import (
    CorruptDataError,
    FieldNotFoundError,
    MissingFileError,
    SnapshotError,
    UnsupportedFormatError,
)
from snapcheck.io.write import write_gadget4, write_swift


def small_gas(n=50):
    rng = np.random.default_rng(2)
    return {"coordinates": unyt.unyt_array(rng.random((n, 3)), "kpc"),
            "masses": unyt.unyt_array(np.full(n, 1e5), "Msun"),
            "densities": unyt.unyt_array(np.full(n, 1e-23), "g/cm**3"),
            "smoothing_lengths": unyt.unyt_array(np.full(n, 0.1), "kpc")}


def truncated(tmp_path):
    path = tmp_path / "truncated.hdf5"
    write_swift(path, boxsize=1 * unyt.kpc, gas=small_gas(5000), softening=200 * unyt.pc)
    size = path.stat().st_size
    with open(path, "r+b") as fh:
        fh.truncate(size // 2)
    return path


def not_hdf5(tmp_path):
    path = tmp_path / "notes.hdf5"
    path.write_text("this is not a snapshot\n")
    return path


def hdf5_not_snapshot(tmp_path):
    path = tmp_path / "table.hdf5"
    with h5py.File(path, "w") as fh:
        fh.create_dataset("Table/values", data=np.arange(10))
    return path


def missing_parttype0(tmp_path):
    path = tmp_path / "nogas.hdf5"
    write_gadget4(path, boxsize=1 * unyt.kpc, gas=small_gas(), softening=100 * unyt.pc)
    with h5py.File(path, "r+") as fh:
        del fh["PartType0"]
    return path


def missing_member(tmp_path):
    write_gadget4(tmp_path / "snap_002.hdf5", boxsize=1 * unyt.kpc, gas=small_gas(60), softening=100 * unyt.pc,
                  nfiles=3)
    os.remove(tmp_path / "snap_002.1.hdf5")
    return tmp_path / "snap_002.0.hdf5"


def nan_positions(tmp_path):
    gas = small_gas()
    coords = gas["coordinates"].d.copy()
    coords[7, 1] = np.nan
    gas["coordinates"] = unyt.unyt_array(coords, "kpc")
    path = tmp_path / "nan.hdf5"
    write_swift(path, boxsize=1 * unyt.kpc, gas=gas, softening=200 * unyt.pc)
    return path


CASES = [
    (truncated, CorruptDataError, "truncated"),
    (not_hdf5, UnsupportedFormatError, "not an HDF5 file"),
    (hdf5_not_snapshot, UnsupportedFormatError, "not a simulation snapshot"),
    (missing_parttype0, FieldNotFoundError, "PartType0"),
    (missing_member, MissingFileError, "snap_002.1.hdf5"),
    (nan_positions, CorruptDataError, "NaN"),
]


def digest(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest(), os.stat(path).st_mtime_ns


def open_and_read(path):
    snap = snapcheck.open(path)
    snap.gas.coordinates  # noqa: B018
    return snap


@pytest.mark.parametrize("make, error, words", CASES, ids=[c[0].__name__ for c in CASES])
def test_bad_input_raises_one_clear_snapshot_error_naming_the_file(tmp_path, make, error, words):
    path = make(tmp_path)
    before = digest(path)
    with pytest.raises(error) as info:
        open_and_read(path)
    assert isinstance(info.value, SnapshotError)
    message = str(info.value)
    assert words in message
    assert os.path.basename(str(info.value.filename)).split(".")[0] in message  # names the file
    assert digest(path) == before  # opened read-only, unchanged


@pytest.mark.parametrize("make, error, words", CASES, ids=[c[0].__name__ for c in CASES])
def test_snapcheck_info_exits_2_with_one_stderr_line_and_no_traceback(tmp_path, capsys, make, error, words):
    path = make(tmp_path)
    before = digest(path)
    status = main(["info", str(path)])
    captured = capsys.readouterr()
    assert status == 2
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("snapcheck: error: ")
    assert words in lines[0] and "Traceback" not in captured.err
    assert digest(path) == before
    assert not [p for p in os.listdir(tmp_path) if p.endswith((".lock", ".tmp"))]


def test_missing_file_and_stem_are_missing_file_errors(tmp_path):
    with pytest.raises(MissingFileError, match="no such file"):
        snapcheck.open(tmp_path / "nothing_here")
    with pytest.raises(MissingFileError):
        snapcheck.open(tmp_path / "nothing_here.hdf5")


def test_gas_free_snapshot_opens_but_has_no_gas(tmp_path):
    path = tmp_path / "dmonly.hdf5"
    write_gadget4(path, boxsize=1 * unyt.kpc, gas=None, dark_matter=small_gas(), softening=100 * unyt.pc)
    snap = snapcheck.open(path)
    assert snap.particle_counts == {"dark_matter": 50}
    with pytest.raises(FieldNotFoundError, match="no particles of type .gas."):
        snap.gas  # noqa: B018


def test_real_fixture_is_unchanged_after_a_full_read(tmp_path, fixture_file):
    source = fixture_file("swift/clumps_stars_gas_0002.hdf5")
    copy = tmp_path / source.name
    shutil.copy2(source, copy)
    before = digest(copy)
    snap = snapcheck.open(copy)
    snap.gas.load()
    snap.stars.load()
    snap.region(unyt.unyt_array([2, 2, 2], "kpc"), 0.5 * unyt.kpc).gas.densities  # noqa: B018
    assert digest(copy) == before
    assert sorted(os.listdir(tmp_path)) == [source.name]


@pytest.mark.parametrize("catalogue", ["swift/fof_clumps_stars_gas_0002.hdf5", "gadget4/runA_adiabatic_dmfof/fof_tab_009.hdf5"])
def test_group_catalogues_are_refused_with_a_hint(catalogue, fixture_file):
    path = fixture_file(catalogue)
    with pytest.raises(UnsupportedFormatError, match="group catalogue"):
        snapcheck.open(path)
