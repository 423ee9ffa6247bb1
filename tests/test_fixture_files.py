"""fixtures/ holds the real outputs unchanged, stays small, and stays out of the built packages.

``tools/repack_fixtures.py`` rewrote the HDF5 files with gzip + shuffle where that was smaller and
recorded in ``fixtures/MANIFEST.json`` a digest of every original: for HDF5 files of every group,
dataset (name, dtype, shape, values) and attribute (name, dtype, shape, value), not of the storage;
for other files of the bytes. Recomputing the digests here proves the rewrite lossless.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import subprocess
import sys
import tarfile
from pathlib import Path

import h5py
import numpy as np
import pytest
import tomllib
from snapcheck_testing import FIXTURES_ENV, fixtures_path

REPOSITORY = Path(__file__).resolve().parents[1]
MANIFEST = json.loads((REPOSITORY / "fixtures" / "MANIFEST.json").read_text())
NOT_IN_MANIFEST = {"MANIFEST.json", "README.md"}   # written for this project, not copied
SIZE_LIMIT_BYTES = 60 * 1024**2


def _repack_tool():
    spec = importlib.util.spec_from_file_location("repack_fixtures", REPOSITORY / "tools" / "repack_fixtures.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


repack_fixtures = _repack_tool()


def _digest(path: Path, entry: dict) -> tuple[str, str]:
    if "hdf5_content_sha256" in entry:
        return entry["hdf5_content_sha256"], repack_fixtures.content_digest(path)
    return entry["file_sha256"], hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.mark.parametrize("relative", sorted(MANIFEST))
def test_fixture_content_equals_the_original(relative, fixture_file):
    expected, actual = _digest(fixture_file(relative), MANIFEST[relative])
    assert actual == expected, f"{relative}: content differs from the original's digest in MANIFEST.json"


def test_every_fixture_file_is_in_the_manifest():
    root = REPOSITORY / "fixtures"
    files = {str(p.relative_to(root)) for p in root.rglob("*") if p.is_file() and p.name not in NOT_IN_MANIFEST}
    assert files == set(MANIFEST), {"not in MANIFEST.json": sorted(files - set(MANIFEST)),
                                    "missing": sorted(set(MANIFEST) - files)}


def test_the_digest_sees_a_changed_value_and_not_the_storage(tmp_path):
    a, b, c = tmp_path / "a.hdf5", tmp_path / "b.hdf5", tmp_path / "c.hdf5"
    with h5py.File(a, "w") as f:
        f.create_dataset("PartType0/x", data=np.arange(1000.0)).attrs["unit"] = "kpc"
        f["GasParticles"] = h5py.SoftLink("/PartType0")   # SWIFT's alias of the gas group
    repack_fixtures.repack(a, b)
    with h5py.File(b, "r") as f:
        assert f["PartType0/x"].compression == "gzip"
        assert isinstance(f.get("GasParticles", getlink=True), h5py.SoftLink)   # a link, not a copy
    with h5py.File(c, "w") as f:
        data = np.arange(1000.0)
        data[500] += 1e-9
        f.create_dataset("PartType0/x", data=data).attrs["unit"] = "kpc"
        f["GasParticles"] = h5py.SoftLink("/PartType0")
    assert repack_fixtures.content_digest(a) == repack_fixtures.content_digest(b)
    assert repack_fixtures.content_digest(a) != repack_fixtures.content_digest(c)
    with h5py.File(c, "w") as f:                            # the link turned into a second copy
        f.create_dataset("PartType0/x", data=np.arange(1000.0)).attrs["unit"] = "kpc"
        f.create_dataset("GasParticles/x", data=np.arange(1000.0)).attrs["unit"] = "kpc"
    assert repack_fixtures.content_digest(a) != repack_fixtures.content_digest(c)


def test_fixtures_are_smaller_than_60_mb():
    total = sum(p.stat().st_size for p in (REPOSITORY / "fixtures").rglob("*") if p.is_file())
    assert total < SIZE_LIMIT_BYTES, f"fixtures/ is {total / 1024**2:.1f} MB"


def test_packaging_leaves_fixtures_out():
    """The sdist prunes fixtures/ (MANIFEST.in) and the wheel packages only snapcheck*."""
    rules = [line.split() for line in (REPOSITORY / "MANIFEST.in").read_text().splitlines() if line.strip()]
    assert ["prune", "fixtures"] in rules
    setuptools_config = tomllib.loads((REPOSITORY / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert setuptools_config["packages"]["find"]["include"] == ["snapcheck*"]
    assert all("fixtures" not in pattern for patterns in setuptools_config.get("package-data", {}).values()
               for pattern in patterns)
    from setuptools import find_packages

    found = find_packages(str(REPOSITORY), include=["snapcheck*"])
    assert found and all(name.split(".")[0] == "snapcheck" for name in found)


@pytest.mark.slow
def test_built_sdist_has_no_fixtures(tmp_path):
    """Build the sdist offline with setuptools' own backend (no isolation, no download)."""
    done = subprocess.run([sys.executable, "-c", "import sys; from setuptools import build_meta; "
                           "print(build_meta.build_sdist(sys.argv[1]))", str(tmp_path)],
                          cwd=REPOSITORY, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    with tarfile.open(tmp_path / done.stdout.strip().splitlines()[-1]) as sdist:
        names = sdist.getnames()
    top = names[0].split("/")[0]
    assert f"{top}/snapcheck/__init__.py" in names
    assert not [n for n in names if n.startswith(f"{top}/fixtures")]
    assert not [n for n in names if n.endswith(".hdf5")]


SHARED = REPOSITORY.parent / "shared" / "fixtures"


@pytest.mark.slow
@pytest.mark.skipif(not SHARED.is_dir(), reason="no ../shared/fixtures beside this checkout: nothing to compare with")
def test_manifest_records_the_originals_in_shared():
    """Depends on ../shared on purpose: where the originals that tools/repack_fixtures.py copied are
    still present (the development machine), their digests must be the ones MANIFEST.json records,
    so the manifest describes the real outputs and not the copies. A clone has no ../shared and
    skips this; the copies are checked against the manifest above."""
    from_shared = [r for r in sorted(MANIFEST) if "source" not in MANIFEST[r]]  # "source": copied from elsewhere
    differ = [relative for relative in from_shared if len(set(_digest(SHARED / relative, MANIFEST[relative]))) != 1]
    assert not differ, f"MANIFEST.json does not describe these originals in {SHARED}: {differ}"


def test_fixture_directory_can_be_moved_with_the_environment_variable(tmp_path, monkeypatch):
    """SNAPCHECK_FIXTURES points the suite at another directory (conftest ``fixtures_dir``)."""
    monkeypatch.setenv(FIXTURES_ENV, str(tmp_path))
    assert fixtures_path() == tmp_path
    monkeypatch.delenv(FIXTURES_ENV)
    assert fixtures_path() == REPOSITORY / "fixtures"
