"""A file's h_min_ratio so large that h_min overflows: one line naming the file, exit 2, nothing written.

Found by the fuzz test (``SPH:h_min_ratio`` set to 1e308): the error named the h_min value but
not the file it came from.
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from robust_helpers import assert_one_error_line, run_cli, tree_state, write_tiny


@pytest.mark.parametrize("ratio", [1e308, 1e300])
def test_overflowing_h_min_ratio_names_the_file(tmp_path, capsys, ratio):
    path = write_tiny(tmp_path / "huge_ratio.hdf5", n=200)
    with h5py.File(path, "r+") as fh:
        fh["Parameters"].attrs["SPH:h_min_ratio"] = np.array([ratio])
    before = tree_state(tmp_path)
    for argv in (["audit", path, "-o", tmp_path / "rep", "-q"], ["info", path, "--json", tmp_path / "i.json"]):
        status, _out, err = run_cli(capsys, argv)
        if argv[0] == "info" and status == 0:  # info only lists the values; the audit must refuse
            (tmp_path / "i.json").unlink()
            continue
        assert status == 2, err
        assert_one_error_line(err, names=("huge_ratio.hdf5",))
        assert "SPH:h_min_ratio" in err and "h_min" in err
        assert tree_state(tmp_path) == before
