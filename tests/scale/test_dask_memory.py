"""What a Dask worker keeps after each chunk task: nothing that grows with the tasks it has run.

Issue 29: a worker's resident memory grew after every gas chunk (~4.8 MB a 1e6-particle chunk at
1e8 gas, from its first chunk to its last), toward the nanny's kill line at a few hundred chunks
a worker. Traced on the 3e7 benchmark (docs/scale.md, "Seventh pass (Dask)"): the chunk tasks on
specs did not give their freed heap back (165 MB after the first chunk, then ~1 MB a chunk), and
Dask's statistical profiler kept a call tree of the task thread every second (~500 dicts a
1e6-particle chunk task, up to 1000 s of them). Measured here on a worker, per chunk task, without timing:

* what ``malloc_trim`` can give back when a chunk task has ended (the heap it freed and kept): at
  most 1 MB;
* the worker's Python objects from its second chunk task to its last: no growth beyond a few
  hundred (Dask's own bounded logs), after a full collection;
* the profiler: off on the workers ``make_client`` starts, with no call tree kept.

Snapshot: ``swift_multi`` of conftest.py (2e5 gas, 2e4 stars, 8 member files), 16 chunks on 2
workers.
"""

from __future__ import annotations

import pytest

import snapcheck

pytest.importorskip("distributed")


def _task_log_plugin():
    """A worker plugin that records, when each chunk task ends, the heap ``malloc_trim`` gives back and the objects alive."""
    from distributed.diagnostics.plugin import WorkerPlugin

    class TaskMemory(WorkerPlugin):
        name = "snapcheck-test-task-memory"

        def setup(self, worker):
            self.records = []

        def transition(self, key, start, finish, **kwargs):
            if start != "executing" or "snapcheck-chunk" not in str(key):
                return
            import gc

            from snapcheck.scale.memory import release_freed_memory, resident_bytes

            before = resident_bytes()
            release_freed_memory()  # what the task left freed but resident
            kept = before - resident_bytes()
            gc.collect()
            self.records.append((str(key), int(kept), len(gc.get_objects())))

    return TaskMemory()


def _records(dask_worker):
    return dask_worker.plugins["snapcheck-test-task-memory"].records


def _profile_state(dask_worker):
    return "profile" in dask_worker.periodic_callbacks, len(dask_worker.profile_history), \
        len(dask_worker.profile_keys_history)


@pytest.fixture(scope="module")
def audited(swift_multi):
    from snapcheck.scale import make_client

    client = make_client("local:2", memory_limit="1GB", quiet=True)
    try:
        client.register_plugin(_task_log_plugin())
        s = snapcheck.audit(swift_multi, client=client, memory_limit="1GB", min_chunks=16).snapshots[0]
        records = client.run(_records)
        profile = client.run(_profile_state)
    finally:
        cluster = client.cluster
        client.close()
        cluster.close()
    return s, records, profile


def test_each_chunk_task_gives_its_freed_heap_back(audited):
    s, records, _ = audited
    assert s.engine["engine"] == "dask" and s.engine["chunks"] >= 16
    gas = [r for rs in records.values() for r in rs]
    assert len(gas) >= 16  # the gas chunks and the star and FoF passes, each a chunk task
    kept = sorted(r[1] for r in gas)
    # at most 1 MB left for malloc_trim by any chunk task (the tasks on specs kept 5-60 MB each before)
    assert kept[-1] <= 1_000_000, kept[-5:]


def test_a_worker_keeps_no_more_objects_after_more_tasks(audited):
    _, records, _ = audited
    for rs in records.values():
        objects = [r[2] for r in rs]
        assert len(objects) >= 6
        # from its second chunk task to its last (first-use state built by then): Dask's bounded logs only
        # (measured: -20 over 8 tasks; +1232 with the profiler and without the trim)
        assert objects[-1] - objects[1] <= 300, objects


def test_workers_run_without_the_profiler(audited):
    _, _, profile = audited
    assert list(profile.values()) == [(False, 0, 0)] * 2
