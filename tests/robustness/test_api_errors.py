"""The Python API refuses what is not a snapshot with one SnapcheckError line, not a bare TypeError."""

from __future__ import annotations

import pytest

import snapcheck as sc
from snapcheck.errors import SnapcheckError


@pytest.mark.parametrize("value", [None, 42, 3.5, b"snap.hdf5", ["a.hdf5"], object()],
                         ids=["None", "int", "float", "bytes", "list", "object"])
def test_open_refuses_what_is_not_a_path(value):
    with pytest.raises(SnapcheckError) as info:
        sc.open(value)
    assert len(str(info.value).splitlines()) == 1


@pytest.mark.parametrize("value", [None, 42], ids=["None", "int"])
def test_audit_refuses_what_is_not_a_snapshot(value):
    with pytest.raises(SnapcheckError) as info:
        sc.audit(value, progress=False)
    assert len(str(info.value).splitlines()) == 1


def test_sph_density_is_reachable_without_importing_the_subpackage():
    assert callable(sc.sph.density)
