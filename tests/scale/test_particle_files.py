"""Per-particle audit files (issue 27): one per member file, in its order, chunked = in memory, and an overlay.

Read back with h5py; tests/io/test_particles_in_swiftsimio.py loads the overlay of a real SWIFT run
in swiftsimio.
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from snapcheck_testing import run_cli
from snapcheck_testing.zones import OPTIONS, write_zone_snapshot

import snapcheck
from snapcheck.io.write_particles import GAS_FIELDS, STAR_FIELDS


@pytest.fixture(scope="module")
def snap_path(tmp_path_factory):
    return write_zone_snapshot(tmp_path_factory.mktemp("particles") / "snap_0000.hdf5")


@pytest.fixture(scope="module")
def written(snap_path, tmp_path_factory):
    a_dir, b_dir = tmp_path_factory.mktemp("in_memory") / "p", tmp_path_factory.mktemp("chunked") / "p"
    a = snapcheck.audit(str(snap_path), particles_dir=a_dir, **OPTIONS)
    b = snapcheck.audit(str(snap_path), particles_dir=b_dir, memory_limit="4GB", min_chunks=8, workers=1, **OPTIONS)
    return a, a_dir, b, b_dir


def test_one_file_per_member_in_its_order_with_the_snapshot_units(snap_path, written):
    a, a_dir, _, _ = written
    snap = snapcheck.open(snap_path)
    names = sorted(p.name for p in a_dir.glob("*.audit.hdf5"))
    assert names == [f"snap_0000.{i}.audit.hdf5" for i in range(4)]
    gas = snap.gas
    rho_file = []
    for i, member in enumerate(snap.files):
        with h5py.File(a_dir / f"snap_0000.{i}.audit.hdf5", "r") as fh, h5py.File(member, "r") as m:
            g = fh["PartType0"]
            assert set(g) == set(GAS_FIELDS)
            assert g["RecomputedDensities"].shape == m["PartType0/Densities"].shape
            for k, v in m["PartType0/Densities"].attrs.items():  # SWIFT's own unit attributes, copied
                if k != "Description":
                    np.testing.assert_array_equal(g["RecomputedDensities"].attrs[k], v)
            rho_file.append(g["RecomputedDensities"][:].astype(np.float64))
    s = a.snapshots[0]
    flags = {}
    for k in ("InRunawayZoneStored", "InRunawayZoneRecomputed", "AtHMin"):
        flags[k] = np.concatenate([h5py.File(a_dir / f"snap_0000.{i}.audit.hdf5", "r")["PartType0"][k][:]
                                   for i in range(4)])
    # the flags add up to the audit's own counts
    assert flags["InRunawayZoneRecomputed"].sum() == s.gas.zone_count("recomputed") > 100
    assert flags["InRunawayZoneStored"].sum() == s.gas.zone_count("stored")
    assert flags["AtHMin"].sum() == s.gas.at_h_min_count
    # densities in the snapshot's units: converted as the reader converts the stored ones, the solve's values
    spec = snap.metadata.particle_types["gas"].fields["densities"]  # how the reader converts the stored Densities
    rho = snapcheck.units.unyt.unyt_array(np.concatenate(rho_file) * spec.factor, spec.unit).to_value("g/cm**3")
    d = snapcheck.recompute_density(snap, h_min=0 * snapcheck.units.unyt.pc, tolerance=1e-10).densities.to_value("g/cm**3")
    np.testing.assert_allclose(rho, d, rtol=2e-7)  # float32, as SWIFT stores densities
    assert len(rho) == len(gas)


def test_chunked_files_equal_in_memory_files(written):
    # bit for bit: every h is the float64 root of its solve (tests/sph/test_density_path_independence.py)
    _, a_dir, _, b_dir = written
    fields = {"PartType0": GAS_FIELDS, "PartType4": STAR_FIELDS}
    compared = 0
    for f in sorted(a_dir.glob("*.audit.hdf5")):
        with h5py.File(f, "r") as x, h5py.File(b_dir / f.name, "r") as y:
            assert set(x) == set(y)
            for group in x:
                for k in fields[group]:
                    u, v = x[group][k][:], y[group][k][:]
                    assert u.dtype == v.dtype and u.shape == v.shape
                    np.testing.assert_array_equal(u, v, err_msg=f"{f.name} {group}/{k}")
                    compared += u.size
    assert compared > 0


def test_overlay_reads_snapshot_and_audit_fields_together(snap_path, written):
    a, a_dir, _, _ = written
    overlay = a_dir / "snap_0000.audit-overlay.hdf5"
    with h5py.File(overlay, "r") as o, h5py.File(snap_path, "r") as v:
        assert {"Header", "Units", "Cells", "PartType0", "PartType4"} <= set(o)
        g = o["PartType0"]
        np.testing.assert_array_equal(g["ParticleIDs"][:], v["PartType0/ParticleIDs"][:])
        np.testing.assert_array_equal(g["Densities"][:], v["PartType0/Densities"][:])
        assert g["RecomputedDensities"].shape == g["Densities"].shape
        ratio = g["RecomputedDensities"][:] / g["Densities"][:]
        assert np.nanmax(ratio) > 1.5  # the recomputed (h_min -> 0) densities of the clumped gas are higher
        assert g["InRunawayZoneRecomputed"][:].sum() == a.snapshots[0].gas.zone_count("recomputed")
        np.testing.assert_array_equal(o["PartType4/ParticleIDs"][:], v["PartType4/ParticleIDs"][:])
        np.testing.assert_array_equal(o["Header"].attrs["NumPart_Total"], v["Header"].attrs["NumPart_Total"])


def test_cli_particles_into_the_report_directory(snap_path, tmp_path):
    out = tmp_path / "report"
    r = run_cli(["audit", str(snap_path), "-o", str(out), "--particles", "--min-members", "20", "-q"])
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in (out / "particles").glob("*.hdf5")) == [
        *(f"snap_0000.{i}.audit.hdf5" for i in range(4)), "snap_0000.audit-overlay.hdf5"]
    assert (out / "index.html").exists()
    r = run_cli(["audit", str(snap_path), "-o", str(out), "--particles", "--min-members", "20", "-q"])
    assert r.returncode == 0, r.stderr  # an earlier report with its particles/ is replaced
    r = run_cli(["audit", str(snap_path), "--json", "-", "--particles"])
    assert r.returncode == 2 and r.stderr.strip().startswith("snapcheck: error: --particles")


@pytest.mark.slow
def test_dask_files_equal_in_memory_files(snap_path, written, tmp_path):
    pytest.importorskip("distributed")
    _, a_dir, _, _ = written
    c_dir = tmp_path / "p"
    snapcheck.audit(str(snap_path), particles_dir=c_dir, client="local:2", memory_limit="1GB", **OPTIONS)
    for f in sorted(a_dir.glob("*.audit.hdf5")):
        with h5py.File(f, "r") as x, h5py.File(c_dir / f.name, "r") as y:
            for group in x:
                for k in x[group]:
                    np.testing.assert_array_equal(x[group][k][:], y[group][k][:], err_msg=f"{f.name} {group}/{k}")
