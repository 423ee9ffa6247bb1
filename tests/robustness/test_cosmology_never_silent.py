"""Missing or unusual cosmology is never silent.

* A comoving Gadget-4 set without ``Parameters/HubbleParam`` (its values are h-scaled) is refused in
  one line: before, h = 1 was assumed silently (gas mass 1.34e13 instead of 1.98e13 Msun, ``info``
  printed ``h 1.0``).
* A scale factor above 1 (a negative redshift: a run into the future) is read, with a note that
  ``info`` (text and JSON) shows; the audit's report and summary.json carry it once the pipeline
  adds the reader's notes (``snapcheck.io.reader_notes``) to the audit's.
* A scale factor of 0 or below, a redshift of -1 or below, and a density parameter that is not one
  stay refused.
"""

from __future__ import annotations

import json
import shutil

import h5py
import numpy as np
import pytest
from snapcheck_testing.files import tree_state
from snapcheck_testing.in_process import assert_one_error_line, run_main

import snapcheck as sc
from snapcheck.errors import CorruptDataError, FieldNotFoundError
from snapcheck.io import reader_notes

GADGET_SET = "gadget4_cosmo/snapdir_003"
SWIFT_SET = "swift_cosmo/snap_0003"


def _copy(tmp_path, fixture_file, rel, edit):
    d = tmp_path / "set"
    shutil.copytree(fixture_file(rel), d)
    for member in sorted(d.glob("*.hdf5")):
        with h5py.File(member, "r+") as fh:
            edit(fh)
    return d


def _gadget(tmp_path, fixture_file, edit):
    return _copy(tmp_path, fixture_file, GADGET_SET, edit) / "snapshot_003.0.hdf5"


def _swift(tmp_path, fixture_file, edit):
    return _copy(tmp_path, fixture_file, SWIFT_SET, edit) / "snap_0003.hdf5"


def _no_hubble(fh):
    del fh["Parameters"].attrs["HubbleParam"]


def _future_gadget(fh):
    fh["Header"].attrs["Time"] = 2.0
    fh["Header"].attrs["Redshift"] = -0.5


def _future_swift(fh):
    for group in ("Header", "Cosmology"):
        fh[group].attrs["Scale-factor"] = np.array([2.0])
        fh[group].attrs["Redshift"] = np.array([-0.5])


def test_the_fixture_reads_its_h(fixture_file):
    snap = sc.open(fixture_file(GADGET_SET + "/snapshot_003.0.hdf5"))
    assert snap.little_h == pytest.approx(0.6777) and snap.redshift == pytest.approx(2.5)
    assert reader_notes(snap) == ()


@pytest.mark.parametrize("command", ["info", "audit"])
def test_a_comoving_gadget_set_without_hubbleparam_is_refused(tmp_path, capsys, fixture_file, command):
    path = _gadget(tmp_path, fixture_file, _no_hubble)
    before = tree_state(tmp_path)
    argv = [command, path] + (["-o", tmp_path / "rep", "-q"] if command == "audit" else [])
    status, out, err = run_main(capsys, argv)
    assert status == 2 and out == ""
    line = assert_one_error_line(err, names=("snapshot_003.0.hdf5",))
    assert "/Parameters/HubbleParam not found; neither is /Header/HubbleParam" in line
    assert "cannot be converted without h" in line
    assert tree_state(tmp_path) == before
    with pytest.raises(FieldNotFoundError, match="HubbleParam"):
        sc.open(path)


def test_hubbleparam_in_the_header_is_enough(tmp_path, fixture_file):
    def moved(fh):
        fh["Header"].attrs["HubbleParam"] = fh["Parameters"].attrs["HubbleParam"]
        del fh["Parameters"].attrs["HubbleParam"]

    assert sc.open(_gadget(tmp_path, fixture_file, moved)).little_h == pytest.approx(0.6777)


@pytest.mark.parametrize("reader, edit, where", [
    (_gadget, _future_gadget, "Header/Time = 2 > 1"),
    (_swift, _future_swift, "Header/Scale-factor = 2 > 1"),
], ids=["Gadget-4", "SWIFT"])
def test_a_scale_factor_above_one_is_read_with_a_note(tmp_path, capsys, fixture_file, reader, edit, where):
    path = reader(tmp_path, fixture_file, edit)
    snap = sc.open(path)
    assert snap.scale_factor == 2.0 and snap.redshift == pytest.approx(-0.5)
    (note,) = reader_notes(snap)
    assert note.startswith(where) and "an output past today (redshift -0.5)" in note
    status, out, err = run_main(capsys, ["info", path, "--json", tmp_path / "i.json"])
    assert status == 0, err
    assert f"note        {note}" in out.splitlines()
    assert json.loads((tmp_path / "i.json").read_text())["notes"] == [note]


@pytest.mark.slow
def test_the_audit_of_an_output_past_today_says_so_in_summary_and_report(tmp_path, capsys, fixture_file):
    path = _swift(tmp_path, fixture_file, _future_swift)
    status, _out, err = run_main(capsys, ["audit", path, "-o", tmp_path / "rep", "-q"])
    assert status in (0, 4), err
    notes = json.loads((tmp_path / "rep" / "summary.json").read_text())["snapshots"][0]["notes"]
    assert any("an output past today (redshift -0.5)" in n for n in notes)
    assert "an output past today" in (tmp_path / "rep" / "index.html").read_text()


@pytest.mark.parametrize("reader, edit, needle", [
    (_gadget, lambda fh: fh["Header"].attrs.__setitem__("Time", 0.0), "/Header/Time: 0.0, must be a positive scale"),
    (_gadget, lambda fh: fh["Header"].attrs.__setitem__("Time", -1.0), "/Header/Time: -1.0, must be a positive"),
    (_gadget, lambda fh: fh["Header"].attrs.__setitem__("Redshift", -1.0), "/Header/Redshift: -1.0, a redshift "
                                                                             "must exceed -1"),
    (_gadget, lambda fh: fh["Parameters"].attrs.__setitem__("Omega0", np.nan), "Omega0"),
    (_gadget, lambda fh: fh["Parameters"].attrs.__setitem__("OmegaLambda", 1e300), "OmegaLambda: 1e+300 is not a "
                                                                                  "density parameter"),
    (_swift, lambda fh: fh["Header"].attrs.__setitem__("Scale-factor", np.array([0.0])), "/Header/Scale-factor: 0.0, "
                                                                                         "must be positive"),
], ids=["a=0", "a<0", "z=-1", "Omega0-nan", "OmegaLambda-1e300", "SWIFT-a=0"])
def test_impossible_cosmologies_stay_refused(tmp_path, capsys, fixture_file, reader, edit, needle):
    path = reader(tmp_path, fixture_file, edit)
    status, _out, err = run_main(capsys, ["info", path])
    assert status == 2
    assert needle in assert_one_error_line(err, names=(path.name,))
    with pytest.raises(CorruptDataError):
        sc.open(path)
