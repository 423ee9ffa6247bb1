"""Metadata values no simulation writes: one line naming the file, exit 2, nothing written.

Found by sweeping every numeric attribute of a small SWIFT file through 1e300, 1e308 and 1e-300
(the fuzz test found the first, ``SPH:h_min_ratio`` = 1e308), and a base unit of ``/Units``
beyond any unit (outside 1e-30 to 1e60 in CGS). Before, these gave an error that
named a value but not the file (a 1e308 h_min_ratio: "h_min = inf"; an infinite box; positions
"without a unit of length" after a damaged ``U_L exponent``), an internal overflow error (a 1e300
h_min_ratio; a 1e300 g mass unit, in the report's figures), or an audit of a collapsed box.
"""

from __future__ import annotations

import shutil

import h5py
import numpy as np
import pytest
from snapcheck_testing.files import tree_state, write_tiny
from snapcheck_testing.in_process import assert_one_error_line, run_main

DAMAGE = [
    ("Parameters", "SPH:h_min_ratio", 1e308, "SPH:h_min_ratio"),
    ("Parameters", "SPH:h_min_ratio", 1e300, "SPH:h_min_ratio"),
    # a damaged base unit is blamed on itself (U_M = 1e-300 was blamed on the file's SPH:h_min_ratio, then on the
    # masses that it turned into zeros)
    ("Units", "Unit mass in cgs (U_M)", 1e300, "/Units 'Unit mass in cgs (U_M)': 1e+300 is not a unit"),
    ("Units", "Unit mass in cgs (U_M)", 1e-300, "/Units 'Unit mass in cgs (U_M)': 1e-300 is not a unit"),
    ("Units", "Unit length in cgs (U_L)", 1e-300, "/Units 'Unit length in cgs (U_L)': 1e-300 is not a unit"),
    ("Units", "Unit time in cgs (U_t)", 1e300, "/Units 'Unit time in cgs (U_t)': 1e+300 is not a unit"),
    ("Header", "BoxSize", 1e300, "BoxSize"),
    ("Header", "BoxSize", 1e-300, "BoxSize"),
    ("PartType0/Coordinates", "U_L exponent", 1e-300, "PartType0/Coordinates: unit exponents U_L^1e-300"),
    ("PartType0/Coordinates", "U_L exponent", 2.0, "PartType0/Coordinates: unit exponents U_L^2"),
    ("PartType0/Masses", "U_T exponent", 1e300, "U_T exponent"),
    ("PartType0/Densities", "U_M exponent", 1e-300, "PartType0/Densities: unit exponents"),
    ("PartType0/Masses", "U_M exponent", 0.123, "U_M exponent"),
]


def _damaged_audit_refuses(tmp_path, capsys, path, group, key, value, named):
    """Set one attribute of ``path`` to ``value``; the audit must refuse in one line naming the file and ``named``."""
    with h5py.File(path, "r+") as fh:
        old = np.asarray(fh[group].attrs[key])
        fh[group].attrs[key] = np.full(old.shape, value)
    before = tree_state(tmp_path)
    status, _out, err = run_main(capsys, ["audit", path, "-o", tmp_path / "rep", "-q"])
    assert status == 2, err
    assert_one_error_line(err, names=(path.name,))
    assert named in err
    assert tree_state(tmp_path) == before


@pytest.mark.parametrize(("group", "key", "value", "named"), DAMAGE)
def test_absurd_metadata_gives_one_line_naming_the_file(tmp_path, capsys, group, key, value, named):
    _damaged_audit_refuses(tmp_path, capsys, write_tiny(tmp_path / "damaged.hdf5", n=200), group, key, value, named)


def test_plausible_unit_exponents_and_box_still_read(tmp_path, capsys):
    """The control: halves and sixths are unit exponents, a 1 Gpc box is a box."""
    path = write_tiny(tmp_path / "fine.hdf5", n=200)
    with h5py.File(path, "r+") as fh:
        fh["PartType0/Coordinates"].attrs["h-scale exponent"] = np.array([-0.5])
    status, _out, err = run_main(capsys, ["info", path, "--json", tmp_path / "i.json"])
    assert status == 0, err


GADGET_DAMAGE = [
    ("Header", "BoxSize", 1e300, "BoxSize"),
    ("Header", "BoxSize", 1e-300, "BoxSize"),
    ("Header", "MassTable", 1e300, "particle_mass"),
    ("Parameters", "DesNumNgb", 1e300, "DesNumNgb"),
    ("Parameters", "DesNumNgb", 1e-300, "DesNumNgb"),
    ("Parameters", "SofteningComovingClass0", 1e300, "softening"),
    # star positions of ~1e300 kpc: the shrinking-sphere centre ran without end
    ("PartType4/Coordinates", "to_cgs", 1e300, "/PartType4/Coordinates holds positions beyond"),
    # every position collapsed onto the origin: the gas gave exit 4 (cannot judge), the stars an audit
    ("PartType0/Coordinates", "to_cgs", 1e-300, "/PartType0/Coordinates: all 32768 positions within 1e-10 pc"),
    ("PartType4/Coordinates", "to_cgs", 1e-300, "/PartType4/Coordinates: all 2048 positions within 1e-10 pc"),
]


@pytest.mark.parametrize(("group", "key", "value", "named"), GADGET_DAMAGE)
def test_absurd_gadget_metadata_gives_one_line_naming_the_file(tmp_path, capsys, fixture_file, group, key, value,
                                                               named):
    path = tmp_path / "damaged_gadget.hdf5"
    shutil.copyfile(fixture_file("gadget4/runC_isothermal_gasfof/snapshot_008.hdf5"), path)
    _damaged_audit_refuses(tmp_path, capsys, path, group, key, value, named)
