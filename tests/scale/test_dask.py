"""The same chunks on a Dask LocalCluster with 2 worker processes: identical results, and a killed worker."""

import os
import signal
import sys

import numpy as np
import pytest
from snapcheck_testing.scale import TIGHT, by_id, canonical_partition

distributed = pytest.importorskip("distributed")


def test_make_client_spec_errors():
    from snapcheck.errors import InvalidParameterError
    from snapcheck.scale import make_client

    with pytest.raises(InvalidParameterError):
        make_client("local:zero")
    with pytest.raises(InvalidParameterError):
        make_client("somewhere")


def _dask_density(client, plan, every):
    from functools import partial

    from snapcheck.scale import map_chunks, solve_chunk

    chunks = plan.chunks[::every]
    res = map_chunks(partial(solve_chunk, plan, h_min=0.0, workers=1, tolerance=TIGHT), chunks, client)
    serial = [solve_chunk(plan, c, tolerance=TIGHT) for c in chunks] if every > 1 else None
    return res, serial


@pytest.mark.parametrize("every", [pytest.param(1, marks=pytest.mark.slow), 5])
def test_dask_density_and_fof_equal_serial_and_in_memory(client, swift_plan, swift_reference, every):
    """Every chunk (slow), or every 5th chunk against the serial loop too; FoF over all chunks."""
    from snapcheck.scale import as_engine, chunked_fof

    assert as_engine(client).describe() == "dask (2 workers)"
    res, serial = _dask_density(client, swift_plan, every)
    if serial is not None:  # bit-identical to the serial loop (thread count does not matter)
        for a, b in zip(res, serial, strict=True):
            assert np.array_equal(a.kernel_support, b.kernel_support) and np.array_equal(a.densities, b.densities)
    ids = np.concatenate([r.particle_ids for r in res])
    H = np.concatenate([r.kernel_support for r in res])
    rho = np.concatenate([r.densities for r in res])
    ids, H, rho = by_id(ids, H, rho)
    ref = swift_reference["tight"]
    rids, rH, rrho = by_id(swift_reference["ids"], ref.kernel_support.to_value("pc"),
                           ref.densities.to_value("Msun/pc**3"))
    keep = np.isin(rids, ids)
    rids, rH, rrho = rids[keep], rH[keep], rrho[keep]
    assert np.array_equal(ids, rids) and (every > 1 or ids.size == 200_000)
    assert np.max(np.abs(H / rH - 1)) < 1e-12 and np.max(np.abs(rho / rrho - 1)) < 1e-12
    groups, results = chunked_fof(swift_plan, client, members=True)
    a = canonical_partition(swift_reference["star_ids"], swift_reference["star_labels"])
    b = canonical_partition(*groups.membership(results))
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


_MARKER = {}


def _fof_or_die(plan, boundary, marker, victim, chunk):
    """FoF of a chunk; the first time chunk ``victim`` runs, kill this worker process instead."""
    from snapcheck.scale import fof_chunk

    if chunk.index == victim and not os.path.exists(marker):
        with open(marker, "w") as fh:
            fh.write(str(os.getpid()))
        os.kill(os.getpid(), signal.SIGKILL)
    return fof_chunk(plan, chunk, boundary[chunk.index], members=True, workers=1)


def test_killed_worker_chunk_is_rerun(client, swift_plan, tmp_path):
    from functools import partial

    import cloudpickle

    from snapcheck.scale import boundary_cells, map_chunks, merge_fof

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    plan = swift_plan
    boundary = boundary_cells(plan)
    marker = str(tmp_path / "killed")
    victim = int(np.argmax([c.counts["stars"] for c in plan.chunks]))
    fn = partial(_fof_or_die, plan, boundary, marker, victim)
    results = map_chunks(fn, plan.chunks, client)
    assert os.path.exists(marker)  # a worker process really died mid-run
    serial = map_chunks(partial(_fof_or_die, plan, boundary, marker, -1), plan.chunks, None)
    got = merge_fof(results, boxsize=plan.box)
    want = merge_fof(serial, boxsize=plan.box)
    assert np.array_equal(got.count, want.count) and np.array_equal(got.min_id, want.min_id)
    assert np.array_equal(got.centre, want.centre)
    a = canonical_partition(*got.membership(results))
    b = canonical_partition(*want.membership(serial))
    assert np.array_equal(a[1], b[1])


def _square_slowly(offset, x):
    import time

    time.sleep(0.5)
    return offset + x * x


def test_chunks_whose_scattered_function_was_lost_are_submitted_again(client):
    # a restart of every worker loses the scattered function (with the plan) and Dask forgets the
    # tasks that need it: the engine scatters it again and submits the unfinished items once more
    from functools import partial

    import cloudpickle

    from snapcheck.scale.engines import DaskEngine

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    engine = DaskEngine(client)
    restarts = []

    def restart_every_worker():
        # Dask's default, 4 x the 30 s connect timeout, was too short on a 2-core machine under load
        client.restart(timeout=600, wait_for_workers=True)
        restarts.append(True)

    out = engine.map(partial(_square_slowly, 100), list(range(8)), while_waiting=restart_every_worker)
    assert restarts == [True]
    assert out == [100 + i * i for i in range(8)]


def test_local_workers_neither_spill_nor_pause(client):
    # the scattered plan is a worker's only data: spilling and reloading it made a second copy and
    # workers cycled through the nanny's kill at 95 % at 1e8 gas (the chunks are sized to the limit)
    import dask

    def settings():
        return {k: dask.config.get(f"distributed.worker.memory.{k}") for k in ("target", "spill", "pause", "terminate")}

    for got in client.run(settings).values():
        assert got == {"target": False, "spill": False, "pause": False, "terminate": 0.95}
