"""The whole audit in memory, chunked on the serial loop (>= 27 chunks) and on Dask: the same numbers.

Snapshot: the 8-member SWIFT layout of ``conftest.swift_multi`` (2e5 gas, 2e4 stars, 8^3 cells,
periodic 10 kpc box; a star cluster on the box corner, cut by the periodic boundary, and one at
the box centre, cut by the chunk faces; an empty block of cells, a sparse region of large
supports) written here with a populated runaway collapse zone: h_min = 20 pc (the stored h is
clamped there), stored densities from that clamped solve and temperatures from 5 K to 1e4 K, so
that the recomputed densities (h_min -> 0) put gas in the zone.
"""

import math

import numpy as np
import pytest
import unyt
from snapcheck_testing import run_cli
from snapcheck_testing.scale import BOX, N_GAS, N_STARS, STALE, make_gas, make_stars, particle_columns, stored_h

from snapcheck.units import format_bytes

ZONE_RTOL = 1e-10
QUANTILE_RTOL = 2.5e-4  # RatioHistogram: within 10**(step/2) = 1 +- 1.15e-4 of np.quantile, each


@pytest.fixture(scope="module")
def zone_snapshot(tmp_path_factory):
    from snapcheck.io.write import write_swift
    from snapcheck.sph import density

    rng = np.random.default_rng(13)
    gpos, sparse = make_gas(rng, N_GAS)
    spos = make_stars(rng, N_STARS)
    gm = np.full(len(gpos), 1e4)
    res = density(unyt.unyt_array(gpos, "kpc"), unyt.unyt_array(gm, "Msun"), kernel="wendland_c2",
                  h_min=20 * unyt.pc, boxsize=BOX * unyt.kpc)
    h = res.smoothing_lengths.to_value("kpc")
    h[sparse] *= STALE
    u = 10 ** rng.uniform(-2.3, 1.9, len(gpos))  # km^2/s^2: T from ~5 K to ~1e4 K
    out = tmp_path_factory.mktemp("audit_engines") / "snap_0000.hdf5"
    gas, stars = particle_columns(gpos, gm, h, spos, 1e4)
    gas.update(densities=res.densities.to("Msun/kpc**3"), internal_energies=unyt.unyt_array(u, "km**2/s**2"))
    write_swift(out, boxsize=BOX * unyt.kpc, time=500 * unyt.Myr, gas=gas, stars=stars, softening=20 * unyt.pc,
                h_min_ratio=1.0, cells=8, nfiles=8, virtual=True)
    return out


OPTIONS = {"min_members": 20, "workers": None}


@pytest.fixture(scope="module")
def in_memory(zone_snapshot):
    import snapcheck

    return snapcheck.audit(str(zone_snapshot), **OPTIONS)


@pytest.fixture(scope="module")
def serial(zone_snapshot):
    import snapcheck

    return snapcheck.audit(str(zone_snapshot), memory_limit="4GB", min_chunks=27, **OPTIONS)


@pytest.fixture(scope="module")
def serial_chunked_stars(zone_snapshot):
    """The serial audit with the star stage forced onto the chunks (FoF across chunks, merged; chunked centre and map)."""
    import snapcheck
    import snapcheck.scale.gathered as gathered

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(gathered, "GATHER_BYTES_PER_STAR", float("inf"))
        return snapcheck.audit(str(zone_snapshot), memory_limit="4GB", min_chunks=27, **OPTIONS)


def _rel(a, b):
    return abs(a - b) / max(abs(a), abs(b), 1e-300)


def assert_same_audit(a, b):
    """Zone masses to 1e-10, counts, zone table, quantiles within the histogram accuracy, clumps, verdict."""
    sa, sb = a.snapshots[0], b.snapshots[0]
    assert sa.gas.count == sb.gas.count
    for source in ("stored", "recomputed"):
        ma, mb = sa.gas.zone_mass_Msun(source), sb.gas.zone_mass_Msun(source)
        assert _rel(ma, mb) <= ZONE_RTOL, (source, ma, mb)
        assert sa.gas.zone_count(source) == sb.gas.zone_count(source)
    za, zb = sa.gas.zone_table(), sb.gas.zone_table()
    assert list(za["zone"]) == list(zb["zone"])
    for col in ("count_stored", "count_recomputed"):
        assert list(za[col]) == list(zb[col])
    for col in ("mass_stored_Msun", "mass_recomputed_Msun"):
        np.testing.assert_allclose(zb[col], za[col], rtol=ZONE_RTOL, atol=0)
    for key in ("median", "p90", "p99"):
        assert _rel(sa.gas.ratio.summary()[key], sb.gas.ratio.summary()[key]) <= QUANTILE_RTOL, key
    assert _rel(sa.gas.nH_max_recomputed, sb.gas.nH_max_recomputed) <= 1e-9
    for k in ("stored", "recomputed"):
        ha, hb = sa.gas.phase[k].mass_Msun, sb.gas.phase[k].mass_Msun
        assert np.allclose(ha, hb, rtol=1e-10, atol=1e-6 * float(ha.max()))
    ca, cb = sa.clumps.table, sb.clumps.table
    assert len(ca) == len(cb)
    assert list(ca["members"]) == list(cb["members"])
    np.testing.assert_allclose(cb["mass_Msun"], ca["mass_Msun"], rtol=1e-12)
    for c in ("x_pc", "y_pc", "z_pc"):
        np.testing.assert_allclose(cb[c], ca[c], rtol=0, atol=1e-6)
    assert sa.verdict.status == sb.verdict.status and a.verdict.status == b.verdict.status
    assert sa.verdict.sentence == sb.verdict.sentence
    assert_same_stars(sa, sb)


def assert_same_stars(sa, sb):
    """Galaxy centre to 1e-12 relative, the same star counts and the same stellar-map images (chunked: additive)."""
    ca, cb = np.asarray(sa.clumps.centre_pc), np.asarray(sb.clumps.centre_pc)
    assert np.max(np.abs(ca - cb)) <= 1e-12 * np.max(np.abs(ca)), (ca, cb)
    assert sa.clumps.n_stars == sb.clumps.n_stars
    assert [n for n in sa.notes if n.startswith("stars used")] == [n for n in sb.notes if n.startswith("stars used")]
    ma, mb = sa.figure_data.star_map, sb.figure_data.star_map
    assert ma["projection"] == mb["projection"] and ma["radius_pc"] == mb["radius_pc"]
    assert set(ma.get("images", {})) == set(mb.get("images", {}))
    for R, H in ma.get("images", {}).items():
        np.testing.assert_allclose(mb["images"][R], H, rtol=1e-12, atol=1e-9 * max(float(H.max()), 1.0))
    if "r99_pc" in ma:
        assert ma["r99_pc"] == mb["r99_pc"] and math.isclose(ma["mass_Msun"], mb["mass_Msun"], rel_tol=1e-12)


def test_zone_is_populated_and_clumps_cut_by_boundaries(in_memory, serial):
    """The comparison is not vacuous: gas in the runaway zone, and clumps on the corner and at the centre."""
    s = in_memory.snapshots[0]
    assert s.gas.zone_mass_Msun("recomputed") > 1e6 and s.gas.zone_count("recomputed") > 100
    assert s.verdict.status == "flagged"
    pos = s.clumps.table[["x_pc", "y_pc", "z_pc"]].to_numpy() / 1000.0
    d_corner = np.linalg.norm(pos - BOX * np.round(pos / BOX), axis=1)  # distance to the nearest box corner
    assert (d_corner < 0.1).any()  # the periodic cluster, found whole (members on 8 sides of the box)
    assert (np.linalg.norm(pos - BOX / 2, axis=1) < 0.1).any()
    e = serial.snapshots[0].engine
    assert e["engine"] == "serial" and e["chunks"] >= 27 and e["workers"] == 1 and e["region"] is None


def test_serial_chunks_equal_in_memory(in_memory, serial):
    assert_same_audit(in_memory, serial)
    assert in_memory.snapshots[0].engine["engine"] == "in-memory"
    summary = serial.summary["snapshots"][0]
    assert summary["engine"]["chunks"] == serial.snapshots[0].engine["chunks"]
    assert set(summary["timings_s"]) >= {"read", "density", "zones", "clumps"}


def test_star_stage_gathered_or_chunked_equal_in_memory(in_memory, serial, serial_chunked_stars):
    """2e4 stars are gathered (the in-memory stage); forced onto the 27+ chunks, the FoF across them gives the same."""
    assert serial.snapshots[0].engine["star_stage"] == "gathered"
    assert serial_chunked_stars.snapshots[0].engine["star_stage"] == "chunked"
    assert serial_chunked_stars.snapshots[0].engine["chunks"] >= 27
    assert_same_audit(in_memory, serial_chunked_stars)
    assert_same_audit(serial, serial_chunked_stars)


def test_region_star_stage_gathered_equals_chunked(zone_snapshot):
    """A region's clumps, star counts, centre and map: the stars inside it, gathered or by FoF across chunks."""
    import snapcheck
    import snapcheck.scale.gathered as gathered

    region = {"centre": np.array([5.0, 5.0, 5.0]) * unyt.kpc, "radius": 1.5 * unyt.kpc}
    a = snapcheck.audit(str(zone_snapshot), region=region, memory_limit="4GB", min_chunks=8, **OPTIONS)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(gathered, "GATHER_BYTES_PER_STAR", float("inf"))
        b = snapcheck.audit(str(zone_snapshot), region=region, memory_limit="4GB", min_chunks=8, **OPTIONS)
    sa, sb = a.snapshots[0], b.snapshots[0]
    assert (sa.engine["star_stage"], sb.engine["star_stage"]) == ("gathered", "chunked")
    assert 0 < sa.clumps.n_stars < N_STARS and len(sa.clumps.table) >= 1
    assert list(sa.clumps.table["members"]) == list(sb.clumps.table["members"])
    np.testing.assert_allclose(sb.clumps.table["mass_Msun"], sa.clumps.table["mass_Msun"], rtol=1e-12)
    for c in ("x_pc", "y_pc", "z_pc"):
        np.testing.assert_allclose(sb.clumps.table[c], sa.clumps.table[c], rtol=0, atol=1e-6)
        d = sa.clumps.table[c].to_numpy() / 1000.0 - 5.0
        assert np.all(np.abs(d) < 1.5)  # every clump inside the sphere
    assert_same_stars(sa, sb)


def test_summary_validates_against_schema(serial):
    jsonschema = pytest.importorskip("jsonschema")
    import json
    from importlib import resources

    schema = json.loads(resources.files("snapcheck.report").joinpath("summary_schema.json").read_text())
    doc = json.loads(json.dumps(serial.summary))
    jsonschema.validate(doc, schema)


def test_dask_two_workers_equal_in_memory(zone_snapshot, in_memory):
    pytest.importorskip("distributed")
    import snapcheck
    from snapcheck.scale import make_client

    client = make_client("local:2", memory_limit="1GB", quiet=True)
    try:
        res = snapcheck.audit(str(zone_snapshot), client=client, memory_limit="1GB", min_chunks=8, **OPTIONS)
    finally:
        cluster = client.cluster
        client.close()
        cluster.close()
    assert res.snapshots[0].engine["engine"] == "dask" and res.snapshots[0].engine["workers"] == 2
    assert_same_audit(in_memory, res)


def test_region_sphere_equals_in_memory_selection(zone_snapshot, in_memory):
    """A sphere around the centre clump: the gas partials of the in-memory particles inside it."""
    import snapcheck
    from snapcheck.stages import gas_partials
    from snapcheck.stages.gas import zone_method

    centre, radius = np.array([5.0, 5.0, 5.0]), 1.5
    res = snapcheck.audit(str(zone_snapshot), region={"centre": centre * unyt.kpc, "radius": radius * unyt.kpc},
                          memory_limit="4GB", min_chunks=8, **OPTIONS)
    s = in_memory.snapshots[0]
    x = snapcheck.open(str(zone_snapshot)).gas.coordinates.to_value("kpc")
    d = x - centre
    d -= BOX * np.round(d / BOX)
    inside = np.einsum("ij,ij->i", d, d) <= radius ** 2
    arr = s.arrays
    from snapcheck.criteria import zones as crit_zones

    info = s.info
    zone = crit_zones.runaway_zone(info.resolution, condition_ii="fit", X_H=info.X_H)
    ref = gas_partials(arr.masses[inside], arr.nH_stored[inside], arr.nH_recomputed[inside],
                       arr.temperatures[inside], arr.at_h_min[inside], np.ones(int(inside.sum()), bool), zone=zone,
                       resolution=info.resolution, zone_method=zone_method("fit"), X_H=info.X_H)
    got = res.snapshots[0].gas
    assert got.count == ref.count == int(inside.sum()) and 0 < got.count < N_GAS
    assert ref.zone_mass_Msun("recomputed") > 0
    for source in ("stored", "recomputed"):
        assert _rel(got.zone_mass_Msun(source), ref.zone_mass_Msun(source)) <= ZONE_RTOL
        assert got.zone_count(source) == ref.zone_count(source)
    assert math.isclose(got.mass_Msun, ref.mass_Msun, rel_tol=1e-12)
    e = res.snapshots[0].engine
    assert e["region"].startswith("sphere centre (5, 5, 5) kpc, radius 1.5 kpc")
    assert "region" in res.summary["settings"] and res.summary["settings"]["region"] == e["region"]


@pytest.mark.parametrize("relative", ["swift_cosmo/snap_0003/snap_0003.hdf5",
                                      "gadget4_cosmo/snapdir_003/snapshot_003.0.hdf5"])
def test_real_cosmological_outputs_chunked_equal_in_memory(fixture_file, relative):
    import snapcheck

    path = str(fixture_file(relative))
    a = snapcheck.audit(path)
    b = snapcheck.audit(path, memory_limit="4GB", min_chunks=8)
    assert b.snapshots[0].engine["chunks"] >= 8
    assert_same_audit(a, b)


def test_cli_memory_limit_and_region(zone_snapshot, in_memory, tmp_path):
    """``snapcheck audit --memory-limit 4GB [--region sphere=...]``: summary.json states the engine and region.

    Run as the user runs it, in a process of its own: on the command line the limit bounds the whole
    process, so the test process's own memory must not count.
    """
    import json

    out = tmp_path / "summary.json"
    cmd = ["audit", str(zone_snapshot), "--json", str(out), "-q", "--min-members", "20", "--memory-limit", "4GB"]
    assert run_cli(cmd).returncode == 0  # flagged, without --fail-if-zone-mass
    snap = json.loads(out.read_text())["snapshots"][0]
    assert snap["engine"]["engine"] == "serial" and snap["engine"]["region"] is None
    ref = in_memory.snapshots[0].gas.zone_mass_Msun("recomputed")
    assert _rel(snap["runaway_zone"]["mass_recomputed_Msun"], ref) <= ZONE_RTOL
    bad = run_cli(cmd + ["--region", "sphere=5,5,5"])
    assert bad.returncode == 2 and "sphere needs 4 numbers" in bad.stderr
    assert run_cli(cmd + ["--region", "sphere=5000,5000,5000,1500pc"]).returncode == 0
    snap = json.loads(out.read_text())["snapshots"][0]
    assert snap["engine"]["region"] == "sphere centre (5, 5, 5) kpc, radius 1.5 kpc"
    assert 0 < snap["gas"]["count"] < N_GAS


def test_report_states_engine(serial, tmp_path):
    index = serial.write_report(tmp_path / "report")
    html = index.read_text()
    e = serial.snapshots[0].engine
    assert (f"engine: serial, {e['chunks']} chunks, 1 worker, region: whole snapshot; clump stage on the "
            "gathered stars; peak memory ") in html
    # the measured peak and the limit it is held to (issue 29)
    assert e["peak_rss_bytes"]["driver"] > e["start_rss_bytes"]["driver"] > 0 and e["within_limit"]
    peak = format_bytes(e["peak_rss_bytes"]["driver"])
    assert f"peak memory {peak} per process, limit 4GB (audit scope); stage times: read" in html


def kill_once_plugin(marker, victim, delay_s=0.3):
    """A Dask worker plugin: the first worker to start chunk task ``victim`` of a run dies (SIGKILL) mid-task.

    ``marker`` (a file, created atomically) records that it happened, so the restarted worker and
    the rerun survive.
    """
    from distributed.diagnostics.plugin import WorkerPlugin

    class KillOnce(WorkerPlugin):
        name = "snapcheck-kill-once"

        def transition(self, key, start, finish, **kwargs):
            import os
            import signal
            import threading

            name = key if isinstance(key, str) else str(key)
            if finish != "executing" or not name.startswith("snapcheck-chunk-") or not name.endswith(f"-{victim}"):
                return
            try:
                fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                return
            os.write(fd, f"{os.getpid()} {name}".encode())
            os.close(fd)
            threading.Timer(delay_s, os.kill, (os.getpid(), signal.SIGKILL)).start()

    return KillOnce()


def _comparable(result):
    """summary.json without what is measured of the run itself: times, memory, bytes read, chunks redone."""
    import json

    measured = ("timings_s", "peak_rss_bytes", "start_rss_bytes", "driver_peak_rss_by_stage", "reads", "within_limit",
                "redone")

    def strip(x):
        if isinstance(x, dict):
            return {k: strip(v) for k, v in x.items() if not (k.endswith("_s") or k in measured)}
        if isinstance(x, list):
            return [strip(v) for v in x]
        return x

    return json.dumps(strip(result.summary), sort_keys=True, default=str)


@pytest.mark.slow
def test_dask_audit_with_a_killed_worker_equals_an_undisturbed_run(zone_snapshot, tmp_path):
    """Issue 13, Faults: a worker process killed mid-run (during a chunk task); the audit's result is identical."""
    pytest.importorskip("distributed")
    import os
    import sys

    import cloudpickle

    import snapcheck
    from snapcheck.scale import make_client

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    client = make_client("local:2", memory_limit="1GB", quiet=True)
    try:
        calm = snapcheck.audit(str(zone_snapshot), client=client, memory_limit="1GB", min_chunks=8, **OPTIONS)
        pids = set(client.run(os.getpid).values())
        marker = str(tmp_path / "killed")
        client.register_plugin(kill_once_plugin(marker, victim=3))
        hit = snapcheck.audit(str(zone_snapshot), client=client, memory_limit="1GB", min_chunks=8, **OPTIONS)
        client.wait_for_workers(2, timeout=60)
        after = set(client.run(os.getpid).values())
    finally:
        cluster = client.cluster
        client.close()
        cluster.close()
    assert os.path.exists(marker)
    with open(marker) as fh:
        killed = int(fh.read().split()[0])
    assert killed in pids and killed not in after  # that worker process really died; the nanny started a new one
    assert _comparable(hit) == _comparable(calm)
    sa, sb = calm.snapshots[0], hit.snapshots[0]
    for source in ("stored", "recomputed"):
        assert sa.gas.zone_mass_Msun(source) == sb.gas.zone_mass_Msun(source)
    assert sa.clumps.table.equals(sb.clumps.table)
    assert all(np.array_equal(sa.figure_data.star_map["images"][R], sb.figure_data.star_map["images"][R]) for R in sa.figure_data.star_map["images"])


def test_quick_chunked_equals_quick_in_memory(zone_snapshot):
    """quick=True (solve only the particles at h_min, the others keep their stored n_H) in 8 chunks."""
    import snapcheck
    from snapcheck.stages.density import QUICK_NOTE

    a = snapcheck.audit(str(zone_snapshot), quick=True, **OPTIONS)
    b = snapcheck.audit(str(zone_snapshot), quick=True, memory_limit="4GB", min_chunks=8, **OPTIONS)
    assert_same_audit(a, b)
    sa, sb = a.snapshots[0], b.snapshots[0]
    assert QUICK_NOTE in sa.notes and QUICK_NOTE in sb.notes and b.summary["settings"]["quick"] is True
    assert 0 < sa.gas.fraction_at_h_min_mass < 1  # some particles solved, the others kept: the comparison is not vacuous


def test_few_formed_stars_centre_from_the_gas(tmp_path):
    """5 formed stars (of 40): the gathered stage takes the chunked gas centre, as in memory (centre, note, map)."""
    import snapcheck
    from snapcheck.io.write import write_swift
    from snapcheck.stages.clumps import MIN_STARS_FOR_CENTRE

    rng = np.random.default_rng(21)
    gpos = np.mod(rng.normal(3.0, 1.2, (6000, 3)), BOX)
    gm = np.full(len(gpos), 1e4)
    spos = np.mod(rng.normal(7.0, 0.5, (40, 3)), BOX)
    gas, stars = particle_columns(gpos, gm, stored_h(gpos, gm, 0.0, "wendland_c2"), spos, 1e4)
    birth = np.full(40, -1.0)
    birth[:5] = 100.0
    assert 5 < MIN_STARS_FOR_CENTRE
    stars["birth_times"] = unyt.unyt_array(birth, "Myr")
    path = tmp_path / "few_0000.hdf5"
    write_swift(path, boxsize=BOX * unyt.kpc, time=500 * unyt.Myr, gas=gas, stars=stars, softening=20 * unyt.pc,
                h_min_ratio=1.0, cells=8, nfiles=4)
    a = snapcheck.audit(str(path), **OPTIONS)
    b = snapcheck.audit(str(path), memory_limit="4GB", min_chunks=8, **OPTIONS)
    sa, sb = a.snapshots[0], b.snapshots[0]
    assert sb.engine["star_stage"] == "gathered" and sb.engine["chunks"] >= 8
    assert_same_stars(sa, sb)
    gas_note = [n for n in sa.notes if n.startswith("galaxy centre: shrinking-sphere centre of the gas")]
    assert len(gas_note) == 1
    assert [n for n in sb.notes if n.startswith("galaxy centre")] == gas_note
    assert sa.clumps.n_stars == sb.clumps.n_stars == 40
