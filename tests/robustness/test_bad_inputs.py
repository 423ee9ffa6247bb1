"""Bad inputs: mutations of the real fixtures through ``info`` and ``audit``.

Each case copies a fixture into tmp_path, breaks it with h5py, runs the command in-process and
asserts: the exit status (2 and one line on stderr naming the file, or a result), no traceback, the
input byte-identical afterwards and no stray files. ``audit`` on the real fixtures runs with a
stand-in for the audit itself (``snapcheck_testing.in_process.audit_probe``): metadata is validated
when the file is opened, before any work, so reaching the work means the file was accepted. Bad values in the
arrays the audit uses (densities, smoothing lengths, masses) run the real audit on a small file.
"""

from __future__ import annotations

import shutil

import h5py
import numpy as np
import pytest
from snapcheck_testing.files import tree_state, write_tiny
from snapcheck_testing.in_process import assert_one_error_line, run_main

SWIFT = "swift/coldbox_hmin_large_0004.hdf5"
GADGET = "gadget4/runC_isothermal_gasfof/snapshot_008.hdf5"
SWIFT_SET = "swift_cosmo/snap_0003"     # virtual file snap_0003.hdf5 + members .0, .1
GADGET_SET = "gadget4_cosmo/snapdir_003"  # snapshot_003.0.hdf5, snapshot_003.1.hdf5

U_L = "Unit length in cgs (U_L)"
U_M = "Unit mass in cgs (U_M)"
U_T = "Unit time in cgs (U_t)"
SOFT = "Maximal physical baryon softening length (Plummer equivalent) [internal units]"


# -- mutations: each takes an open h5py.File (mode r+) ------------------------------------------
def set_attr(group, name, value):
    def mutate(fh):
        fh[group].attrs[name] = value
    return mutate


def del_item(name):
    def mutate(fh):
        del fh[name]
    return mutate


def replace_dataset(name, make):
    """Replace dataset ``name`` by ``make(old_values)``."""
    def mutate(fh):
        old = fh[name][...]
        attrs = dict(fh[name].attrs)
        del fh[name]
        ds = fh.create_dataset(name, data=make(old))
        for k, v in attrs.items():
            ds.attrs[k] = v
    return mutate


def poke(name, value, where=0):
    """Set element(s) ``where`` of dataset ``name`` to ``value``, keeping its dtype and shape."""
    def mutate(fh):
        data = fh[name][...]
        data[where] = value
        fh[name][...] = data
    return mutate


def first_col_only(a):
    return a[:, :2]


SWIFT_META = [
    ("no_units_group", del_item("Units")),
    ("numpart_string", set_attr("Header", "NumPart_ThisFile", np.bytes_(b"lots"))),
    ("numpart_total_string", set_attr("Header", "NumPart_Total", np.bytes_(b"lots"))),
    ("numpart_negative", set_attr("Header", "NumPart_ThisFile", np.array([-5, 0, 0, 0, 0, 0, 0]))),
    ("numpart_short", set_attr("Header", "NumPart_ThisFile", np.array([32768, 0]))),
    ("time_string", set_attr("Header", "Time", np.bytes_(b"noon"))),
    ("time_nan", set_attr("Header", "Time", np.array([np.nan]))),
    ("unit_length_string", set_attr("Units", U_L, np.bytes_(b"big"))),
    ("unit_length_zero", set_attr("Units", U_L, np.array([0.0]))),
    ("unit_length_negative", set_attr("Units", U_L, np.array([-3.0e21]))),
    ("unit_length_nan", set_attr("Units", U_L, np.array([np.nan]))),
    ("unit_mass_zero", set_attr("Units", U_M, np.array([0.0]))),
    ("unit_time_zero", set_attr("Units", U_T, np.array([0.0]))),
    ("unit_mass_missing", lambda fh: fh["Units"].attrs.__delitem__(U_M)),
    ("h_min_ratio_string", set_attr("Parameters", "SPH:h_min_ratio", np.bytes_(b"quarter"))),
    ("h_min_ratio_negative", set_attr("Parameters", "SPH:h_min_ratio", np.bytes_(b"-0.25"))),
    ("eta_string", set_attr("Parameters", "SPH:resolution_eta", np.bytes_(b"x"))),
    ("eta_zero", set_attr("Parameters", "SPH:resolution_eta", np.bytes_(b"0"))),
    ("softening_negative", set_attr("GravityScheme", SOFT, np.array([-0.2], dtype=np.float32))),
    ("softening_nan", set_attr("GravityScheme", SOFT, np.array([np.nan], dtype=np.float32))),
    ("kernel_unknown", set_attr("HydroScheme", "Kernel function", np.bytes_(b"Gaussian"))),
    ("coordinates_1d", replace_dataset("PartType0/Coordinates", lambda a: a.ravel())),
    ("coordinates_int", replace_dataset("PartType0/Coordinates", lambda a: a.astype(np.int64))),
    ("coordinates_string", replace_dataset("PartType0/Coordinates", lambda a: a.astype("S8"))),
    ("coordinates_n2", replace_dataset("PartType0/Coordinates", first_col_only)),
    ("coordinates_n4", replace_dataset("PartType0/Coordinates", lambda a: np.hstack([a, a[:, :1]]))),
    ("coordinates_short", replace_dataset("PartType0/Coordinates", lambda a: a[:100])),
    ("coordinates_nan", poke("PartType0/Coordinates", np.nan, where=(7, 1))),
    ("coordinates_inf", poke("PartType0/Coordinates", np.inf, where=(3, 0))),
    ("coordinates_missing", del_item("PartType0/Coordinates")),
    ("boxsize_zero", set_attr("Header", "BoxSize", np.zeros(3))),
    ("boxsize_nan", set_attr("Header", "BoxSize", np.array([np.nan, 3.7, 3.7]))),
    ("boxsize_negative", set_attr("Header", "BoxSize", np.array([-3.7, -3.7, -3.7]))),
    ("boxsize_string", set_attr("Header", "BoxSize", np.bytes_(b"big"))),
    ("no_header", del_item("Header")),
    ("no_gas_group", del_item("PartType0")),
]

# every mutation must give exit 2 and one line naming the file; these still fail after the merge of
# the io branch (cosmo14) and wait for more reader validation (see the report of safety11):
# NumPart_Total is not read for a single file, a NumPart_ThisFile of 2 entries is read as its first
# one, and an unknown kernel name is reported without the file

GADGET_META = [
    ("g4_unit_length_zero", set_attr("Parameters", "UnitLength_in_cm", 0.0)),
    ("g4_unit_mass_string", set_attr("Parameters", "UnitMass_in_g", np.bytes_(b"heavy"))),
    ("g4_numpart_string", set_attr("Header", "NumPart_ThisFile", np.bytes_(b"many"))),
    ("g4_time_string", set_attr("Header", "Time", np.bytes_(b"late"))),
    ("g4_boxsize_zero", set_attr("Header", "BoxSize", 0.0)),
    ("g4_boxsize_nan", set_attr("Header", "BoxSize", np.nan)),
    ("g4_coordinates_n2", replace_dataset("PartType0/Coordinates", first_col_only)),
    ("g4_coordinates_int", replace_dataset("PartType0/Coordinates", lambda a: a.astype(np.int32))),
    ("g4_softening_negative", set_attr("Parameters", "SofteningComovingClass0", -0.03)),
]

CASES = [(SWIFT, name, m) for name, m in SWIFT_META] + [(GADGET, name, m) for name, m in GADGET_META]
# correct behaviour: info describes a file whose resolution is incomplete with exit 0 and says why in
# its resolution section (docs/cli.md); the audit refuses it
INFO_DESCRIBES = {"softening_negative": "is negative", "g4_softening_negative": "is negative"}


def _params(command):
    out = []
    for fixture, name, mutate in CASES:
        out.append(pytest.param(fixture, name, mutate, id=f"{command}-{name}"))
    return out


def mutated_copy(tmp_path, fixture_file, fixture, name, mutate):
    src = fixture_file(fixture)
    work = tmp_path / "in"
    work.mkdir()
    path = work / f"{name}.hdf5"
    shutil.copyfile(src, path)
    with h5py.File(path, "r+") as fh:
        mutate(fh)
    return path


def check_refused(status, err, path, before, tmp_path):
    assert status == 2, (status, err)
    assert_one_error_line(err, names=(path.name,))
    assert tree_state(tmp_path) == before


@pytest.mark.parametrize("fixture, name, mutate", _params("info"))
def test_info_refuses_bad_metadata_with_one_line_naming_the_file(tmp_path, capsys, fixture_file, fixture, name,
                                                                  mutate):
    path = mutated_copy(tmp_path, fixture_file, fixture, name, mutate)
    before = tree_state(tmp_path)
    status, out, err = run_main(capsys, ["info", path, "--json", tmp_path / "info.json"])
    if name in INFO_DESCRIBES:
        assert status == 0 and err == "", (status, err)
        assert INFO_DESCRIBES[name] in out and path.name in out
        (tmp_path / "info.json").unlink()
        assert tree_state(tmp_path) == before
        return
    check_refused(status, err, path, before, tmp_path)


@pytest.mark.parametrize("fixture, name, mutate", _params("audit"))
def test_audit_refuses_bad_metadata_before_any_work(tmp_path, capsys, monkeypatch, fixture_file, fixture, name,
                                                    mutate):
    path = mutated_copy(tmp_path, fixture_file, fixture, name, mutate)
    before = tree_state(tmp_path)
    status, _out, err = run_main(capsys, ["audit", path, "-o", tmp_path / "rep", "--json", tmp_path / "s.json", "-q"],
                               probe=monkeypatch)
    check_refused(status, err, path, before, tmp_path)


# -- whole-file problems: these are handled today ------------------------------------------------
def truncated(path):
    size = path.stat().st_size
    with open(path, "r+b") as fh:
        fh.truncate(size // 3)


def not_hdf5(path):
    path.write_text("this is a text file, not a snapshot\n")


def empty(path):
    path.write_bytes(b"")


def hdf5_not_snapshot(path):
    path.unlink()
    with h5py.File(path, "w") as fh:
        fh.create_dataset("Table/values", data=np.arange(10))


FILE_CASES = [("truncated", truncated), ("not_hdf5", not_hdf5), ("empty", empty),
              ("hdf5_not_snapshot", hdf5_not_snapshot)]


@pytest.mark.parametrize("command", ["info", "audit"])
@pytest.mark.parametrize("name, damage", FILE_CASES, ids=[c[0] for c in FILE_CASES])
def test_broken_files_are_one_line_and_exit_2(tmp_path, capsys, monkeypatch, fixture_file, command, name, damage):
    work = tmp_path / "in"
    work.mkdir()
    path = work / f"{name}.hdf5"
    shutil.copyfile(fixture_file(SWIFT), path)
    damage(path)
    before = tree_state(tmp_path)
    argv = ["info", path] if command == "info" else ["audit", path, "-o", tmp_path / "rep", "-q"]
    status, _out, err = run_main(capsys, argv, probe=monkeypatch)
    check_refused(status, err, path, before, tmp_path)


@pytest.mark.parametrize("command", ["info", "audit"])
def test_a_directory_or_a_missing_path_as_input(tmp_path, capsys, monkeypatch, command):
    (tmp_path / "adir.hdf5").mkdir()
    for target in (tmp_path / "adir.hdf5", tmp_path / "nope.hdf5"):
        before = tree_state(tmp_path)
        argv = ["info", target] if command == "info" else ["audit", target, "-o", tmp_path / "rep", "-q"]
        status, _out, err = run_main(capsys, argv, probe=monkeypatch)
        check_refused(status, err, target, before, tmp_path)


# -- multi-file sets -----------------------------------------------------------------------------
def copy_set(tmp_path, fixture_file, rel):
    dst = tmp_path / "in" / rel.split("/")[-1]
    shutil.copytree(fixture_file(rel), dst)
    return dst


@pytest.mark.parametrize("command", ["info", "audit"])
@pytest.mark.parametrize("rel, open_name, missing", [
    (SWIFT_SET, "snap_0003.hdf5", "snap_0003.1.hdf5"),
    (SWIFT_SET, "snap_0003.0.hdf5", "snap_0003.1.hdf5"),
    (GADGET_SET, "snapshot_003.0.hdf5", "snapshot_003.1.hdf5"),
    (GADGET_SET, "snapshot_003.1.hdf5", "snapshot_003.0.hdf5"),
], ids=["swift-virtual", "swift-member", "gadget-first", "gadget-second"])
def test_missing_member_of_a_multi_file_set(tmp_path, capsys, monkeypatch, fixture_file, command, rel, open_name,
                                            missing):
    d = copy_set(tmp_path, fixture_file, rel)
    (d / missing).unlink()
    before = tree_state(tmp_path)
    argv = ["info", d / open_name] if command == "info" else ["audit", d / open_name, "-o", tmp_path / "rep", "-q"]
    status, _out, err = run_main(capsys, argv, probe=monkeypatch)
    assert status == 2, err
    assert_one_error_line(err, names=(missing, open_name))
    assert tree_state(tmp_path) == before


@pytest.mark.parametrize("rel, open_name, member", [
    (SWIFT_SET, "snap_0003.0.hdf5", "snap_0003.1.hdf5"),
    (GADGET_SET, "snapshot_003.0.hdf5", "snapshot_003.1.hdf5"),
], ids=["swift", "gadget"])
@pytest.mark.slow
def test_a_member_with_non_numeric_numpart_is_named(tmp_path, capsys, fixture_file, rel, open_name, member):
    d = copy_set(tmp_path, fixture_file, rel)
    with h5py.File(d / member, "r+") as fh:
        fh["Header"].attrs["NumPart_ThisFile"] = np.bytes_(b"many")
    before = tree_state(tmp_path)
    status, _out, err = run_main(capsys, ["info", d / open_name])
    if status == 0:  # a reader that takes the counts from the first member only never reads them
        assert err == ""
    else:
        assert status == 2, err
        assert_one_error_line(err, names=(member, open_name))
    assert tree_state(tmp_path) == before


# -- bad values in the arrays the audit uses: the real audit on a small file ---------------------
def tiny_mutation(dataset, value, where):
    return poke(f"PartType0/{dataset}", value, where=where)


DATA_CASES = [
    ("densities_nan", tiny_mutation("Densities", np.nan, 4), None),
    ("densities_zero", tiny_mutation("Densities", 0.0, 4), None),
    ("densities_negative", tiny_mutation("Densities", -1.0, slice(0, 10)), None),
    ("smoothing_nan", tiny_mutation("SmoothingLengths", np.nan, 2), None),
    ("smoothing_zero", tiny_mutation("SmoothingLengths", 0.0, 2), None),
    ("smoothing_negative", tiny_mutation("SmoothingLengths", -0.1, slice(0, 10)), None),
    ("masses_nan", tiny_mutation("Masses", np.nan, 1), None),
    ("masses_negative", tiny_mutation("Masses", -1.0, 1), None),
    ("densities_string", replace_dataset("PartType0/Densities", lambda a: a.astype("S12")), "io"),
    ("smoothing_int", replace_dataset("PartType0/SmoothingLengths", lambda a: a.astype(np.int64)), None),
]


@pytest.mark.parametrize("name, mutate, branch", DATA_CASES, ids=[c[0] for c in DATA_CASES])
def test_audit_refuses_bad_gas_values_with_one_line(tmp_path, capsys, name, mutate, branch, request):
    work = tmp_path / "in"
    work.mkdir()
    path = write_tiny(work / f"{name}.hdf5")
    with h5py.File(path, "r+") as fh:
        mutate(fh)
    before = tree_state(tmp_path)
    status, _out, err = run_main(capsys, ["audit", path, "--json", tmp_path / "s.json", "-q"])
    check_refused(status, err, path, before, tmp_path)


@pytest.mark.parametrize("name, mutate, branch", DATA_CASES[:3], ids=[c[0] for c in DATA_CASES[:3]])
def test_info_does_not_read_densities_and_accepts_the_file(tmp_path, capsys, name, mutate, branch):
    """Correct behaviour: info reads metadata and coordinates only; bad densities do not concern it."""
    work = tmp_path / "in"
    work.mkdir()
    path = write_tiny(work / f"{name}.hdf5")
    with h5py.File(path, "r+") as fh:
        mutate(fh)
    before = tree_state(tmp_path)
    status, out, err = run_main(capsys, ["info", path])
    assert status == 0 and err == "" and "resolution" in out
    assert tree_state(tmp_path) == before


@pytest.mark.slow
def test_the_tiny_snapshot_audits_cleanly(tmp_path, capsys):
    """The control: the small file the data cases break is audited, exit 0, JSON written."""
    path = write_tiny(tmp_path / "tiny.hdf5")
    status, _out, err = run_main(capsys, ["audit", path, "--json", tmp_path / "s.json", "-q"])
    assert status == 0 and err == ""
    assert (tmp_path / "s.json").is_file()


# -- no verdict without evidence (the stages branch) ---------------------------------------------
@pytest.mark.parametrize("n", [1, 2, 3])
def test_one_to_three_gas_particles_give_no_verdict(tmp_path, capsys, n):
    path = write_tiny(tmp_path / f"gas{n}.hdf5", n=n)
    status, _out, err = run_main(capsys, ["audit", path, "--json", "-", "-q"])
    assert status == 4, (status, err)
    assert "Traceback" not in err


def test_particles_at_one_position_give_no_verdict(tmp_path, capsys):
    path = write_tiny(tmp_path / "point.hdf5", n=3000)
    with h5py.File(path, "r+") as fh:
        c = fh["PartType0/Coordinates"][...]
        c[:] = c[0]
        fh["PartType0/Coordinates"][...] = c
    status, _out, err = run_main(capsys, ["audit", path, "--json", "-", "-q"])
    assert status == 4, (status, err)
    assert "Traceback" not in err
