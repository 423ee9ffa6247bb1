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


# -- issue 25: every wrong argument is one InvalidParameterError naming it (no AttributeError, TypeError) ---
SWIFT = "swift/coldbox_hmin_large_0004.hdf5"


def _api_cases(path):
    from snapcheck.report import write_report

    return [
        ("recompute_density('not a snapshot')", lambda: sc.recompute_density("not a snapshot"),
         "snap = 'not a snapshot': must be a Snapshot"),
        ("recompute_density(42)", lambda: sc.recompute_density(42), "snap = 42: must be a Snapshot"),
        ("open(resolution_overrides=[1, 2])", lambda: sc.open(path, resolution_overrides=[1, 2]),
         "resolution_overrides = [1, 2]: must be a dict"),
        ("open(resolution_overrides={'kernel': 'banana'})",
         lambda: sc.open(path, resolution_overrides={"kernel": "banana"}), "kernel = 'banana': unknown kernel"),
        ("open(resolution_overrides={'bogus': 1})", lambda: sc.open(path, resolution_overrides={"bogus": 1}),
         "unknown key 'bogus'"),
        ("open(resolution_overrides={'softening': 'banana'})",
         lambda: sc.open(path, resolution_overrides={"softening": "banana"}), "softening = 'banana': must be a quantity"),
        ("open(units=5)", lambda: sc.open(path, units=5), "units = 5: must be a dict"),
        ("write_report(None, dir)", lambda: write_report(None, "unused"), "result = 'None': must be the AuditResult"),
        ("write_report(42, dir)", lambda: write_report(42, "unused"), "result = '42': must be the AuditResult"),
        ("audit(client=42)", lambda: sc.audit(path, client=42), "client = 42: must be a distributed.Client"),
        ("audit(region='banana')", lambda: sc.audit(path, region="banana"), "region = 'banana': expected sphere="),
        ("audit(region='sphere=0,0,0,1e300kpc')", lambda: sc.audit(path, region="sphere=0,0,0,1e300kpc"),
         "beyond any simulation"),
        ("audit(memory_limit=inf)", lambda: sc.audit(path, memory_limit=float("inf")), "memory_limit = inf"),
    ]


_CASE_IDS = [c[0] for c in _api_cases("x")]


@pytest.mark.parametrize("index", range(len(_CASE_IDS)), ids=_CASE_IDS)
def test_wrong_arguments_raise_one_line_naming_the_argument(fixture_file, index):
    from snapcheck.errors import InvalidParameterError

    _label, call, needle = _api_cases(fixture_file(SWIFT))[index]
    with pytest.raises(InvalidParameterError) as info:
        call()
    text = str(info.value)
    assert needle in text and len(text.splitlines()) == 1, text


@pytest.fixture(scope="module")
def tiny_audit(tmp_path_factory):
    from snapcheck_testing.files import write_tiny

    path = write_tiny(tmp_path_factory.mktemp("tiny") / "tiny.hdf5")
    return path, sc.audit(path, progress=False)


@pytest.mark.parametrize("directory", [None, 42, 3.5, b"out"], ids=["None", "int", "float", "bytes"])
def test_write_report_refuses_what_is_not_a_directory(tiny_audit, tmp_path, directory):
    from snapcheck.errors import InvalidParameterError

    _path, result = tiny_audit
    with pytest.raises(InvalidParameterError, match=r"^directory = .*: must be a directory path"):
        result.write_report(directory)
    assert list(tmp_path.iterdir()) == []


def test_write_report_refuses_a_json_target_that_is_its_directory(tiny_audit, tmp_path):
    from snapcheck.errors import InvalidParameterError
    from snapcheck.report import write_report

    _path, result = tiny_audit
    with pytest.raises(InvalidParameterError, match="json_target = .*: is the report directory"):
        write_report(result, tmp_path / "out", json_target=tmp_path / "out")
    assert list(tmp_path.iterdir()) == []
