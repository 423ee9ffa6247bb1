"""One code path, two engines: ``map_chunks(fn, chunks, engine)``.

* ``engine=None`` or ``"serial"``: an in-process loop, one chunk at a time (memory bounded by the
  largest chunk), with a tqdm bar over chunks when stderr is a terminal.
* a :class:`distributed.Client` (or ``"local:N"`` / ``"tcp://host:8786"``, see :func:`make_client`):
  one Dask task per chunk. A worker that dies mid-task has its tasks rerun elsewhere by the
  scheduler (up to ``distributed.scheduler.allowed-failures`` times); chunk tasks are pure
  functions of the chunk, so a rerun gives the same result.

``fn(chunk)`` must return a small partial (sums, histograms, boundary reports), never per-particle
arrays of the whole snapshot. Dask is imported only when used (``pip install "snapcheck[dask]"``).
"""

from __future__ import annotations

import sys
import uuid

from ..errors import InvalidParameterError

__all__ = ["engine_name", "make_client", "map_chunks", "n_workers", "process_baseline", "wait_warm", "warm_workers",
           "worker_baseline",
           "CHUNKS_PER_WORKER",
           "DASK_MEMORY_FRACTION", "WORKER_BASELINE_BYTES"]

CHUNKS_PER_WORKER = 2
"""A Dask audit plans at least this many chunks per worker (balanced load, few ghost layers)."""

_WARMING: dict = {}  # id(client) -> the warm-up futures (kept so that the scheduler runs them)


def make_client(spec, *, memory_limit="1GB", threads_per_worker: int = 1, quiet: bool = False):
    """A :class:`distributed.Client` from ``"local:N"`` (a LocalCluster of N worker processes) or an address.

    Parameters
    ----------
    spec : str
        ``"local:4"``: LocalCluster with 4 worker processes, ``memory_limit`` each;
        ``"tcp://host:8786"``: connect to a running scheduler (e.g. one started by dask-jobqueue).
    memory_limit : str or int
        Per worker, for LocalCluster (Dask pauses a worker at 80 % and restarts it at 95 %).
    threads_per_worker : int
    quiet : bool
        Do not print the dashboard link.
    """
    try:
        from distributed import Client, LocalCluster
    except ImportError:  # pragma: no cover - the extra is installed in CI
        raise InvalidParameterError("dask", spec, 'needs the optional extra: pip install "snapcheck[dask]"') from None
    text = str(spec)
    if text.startswith("local"):
        n = text.partition(":")[2] or "2"
        try:
            n_workers = int(n)
        except ValueError:
            raise InvalidParameterError("dask", spec, 'must be "local:N" or a scheduler address') from None
        if n_workers < 1:
            raise InvalidParameterError("dask", spec, "needs at least one worker")
        import dask

        # Dask sets MALLOC_TRIM_THRESHOLD_=65536 in worker processes, which turns off glibc's
        # dynamic mmap threshold: every large temporary array is then mmapped and page-faulted
        # afresh, +20 % CPU for a chunk's density solve (measured, 1e6 snapshot, 4 chunks)
        env = {k: v for k, v in dict(dask.config.get("distributed.nanny.pre-spawn-environ", {})).items()
               if k != "MALLOC_TRIM_THRESHOLD_"}
        with dask.config.set({"distributed.nanny.pre-spawn-environ": env}):
            cluster = LocalCluster(n_workers=n_workers, threads_per_worker=threads_per_worker, processes=True,
                                   memory_limit=memory_limit, dashboard_address=":0")
        client = Client(cluster)
    elif "://" in text or ":" in text:
        client = Client(text)
    else:
        raise InvalidParameterError("dask", spec, 'must be "local:N" or a scheduler address like tcp://host:8786')
    if not quiet:
        print(f"snapcheck: Dask dashboard at {client.dashboard_link}", file=sys.stderr)
    warm_workers(client)
    return client


def _warm() -> int:
    """Import the chunk code and load numba's kernels (density solve, FoF) in this worker process."""
    import os

    from .plan import warm_up

    warm_up(parallel=False)
    return os.getpid()


def warm_workers(client) -> list:
    """Start, without waiting, one warm-up task per worker: imports and numba's cache load (about 2-6 s each).

    They run while the driver plans the chunks, so the first chunk task of a worker does not pay
    for them. Returns the futures (also kept with the client until it is closed).
    """
    try:
        workers = list(client.scheduler_info().get("workers", {}))
    except Exception:  # noqa: BLE001 - warming is an optimisation only
        return []
    futures = [client.submit(_warm, workers=[w], allow_other_workers=False, pure=False,
                             key=f"snapcheck-warm-{uuid.uuid4().hex[:8]}") for w in workers]
    _WARMING[id(client)] = futures
    return futures


def wait_warm(client) -> int:
    """Wait until the warm-up tasks of :func:`warm_workers` have finished; the number of workers warmed.

    A cluster that has just been started is then ready as a long-running one is (its workers have
    imported the chunk code and loaded numba's kernels), e.g. before timing an audit on it.
    """
    futures = _WARMING.get(id(client), [])
    return len(set(client.gather(futures))) if futures else 0


def _apply(fn, chunk):
    return fn(chunk)


WORKER_BASELINE_BYTES = 400_000_000
"""Lowest resident memory assumed for a Dask worker process (Python, numpy, numba, h5py, distributed)."""
DASK_MEMORY_FRACTION = 0.85
"""A Dask audit plans its chunks for this fraction of the per-worker limit (Dask kills a worker at 95 %)."""


def _rss_bytes() -> int:
    from .plan import process_memory

    status = process_memory()
    return status[0] if status else 0


def process_baseline() -> int:
    """Resident memory [bytes] of this process with snapcheck's kernels loaded (loads them first).

    What a limit on the whole process (``memory_scope="process"``, the command line) leaves for
    the chunks is the limit minus this.
    """
    from .plan import warm_up

    warm_up(parallel=True)
    return _rss_bytes()


def worker_baseline(client) -> int:
    """Resident memory [bytes] of the busiest Dask worker process now, at least :data:`WORKER_BASELINE_BYTES`."""
    try:
        measured = max(client.run(_rss_bytes).values(), default=0)
    except Exception:  # noqa: BLE001 - a planning floor only
        measured = 0
    return max(int(measured), WORKER_BASELINE_BYTES)


def n_workers(engine) -> int:
    """Worker processes of a Dask client (1 for the serial loop, 0 if the scheduler does not answer)."""
    if engine is None or engine == "serial":
        return 1
    try:
        return len(engine.scheduler_info().get("workers", {}))
    except Exception:  # noqa: BLE001 - a planning hint and a report number only
        return 0


def engine_name(engine) -> str:
    """``"serial"`` or ``"dask (N workers)"`` for reports."""
    if engine is None or engine == "serial":
        return "serial"
    try:
        n = len(engine.scheduler_info().get("workers", {}))
    except Exception:  # noqa: BLE001 - a report string only
        n = "?"
    return f"dask ({n} workers)"


def _progress(total, desc, progress):
    if progress is None:
        progress = bool(getattr(sys.stderr, "isatty", lambda: False)())
    if not progress:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, unit="chunk", desc=desc, file=sys.stderr)


def map_chunks(fn, chunks, engine=None, *, progress=None, desc: str = "chunks", retries: int = 0,
               while_waiting=None) -> list:
    """``[fn(c) for c in chunks]`` on the serial loop or on Dask; results in the order of ``chunks``.

    Parameters
    ----------
    fn : callable
        A picklable function of one chunk returning a small partial.
    chunks : sequence
    engine : None, "serial", distributed.Client, or str
        A string is passed to :func:`make_client` (the client is closed at the end).
    progress : bool, optional
        tqdm bar over chunks (None: when stderr is a terminal).
    retries : int
        Dask only: extra attempts for a task that raised (a killed worker is always rerun).
    while_waiting : callable, optional
        Dask only: called with no argument on the driver once every task is submitted, before
        the results are collected (driver work that overlaps the workers'; the serial loop does
        not call it).
    """
    chunks = list(chunks)
    bar = _progress(len(chunks), desc, progress)
    try:
        if engine is None or engine == "serial":
            out = []
            for c in chunks:
                out.append(fn(c))
                if bar is not None:
                    bar.update(1)
            return out
        own = isinstance(engine, str)
        client = make_client(engine) if own else engine
        try:
            from distributed import as_completed

            token = uuid.uuid4().hex[:12]
            keys = [f"snapcheck-chunk-{token}-{i}" for i in range(len(chunks))]
            # the function (with the plan, megabytes for a large cell table) goes to each worker once
            fn_ref = client.scatter(fn, broadcast=True, hash=False) if len(chunks) > 1 else fn
            futures = client.map(_apply, [fn_ref] * len(chunks), chunks, key=keys, pure=False, retries=retries)
            if while_waiting is not None:
                try:
                    while_waiting()
                except BaseException:
                    client.cancel(futures)
                    raise
            index = {f.key: i for i, f in enumerate(futures)}
            out = [None] * len(chunks)
            for fut in as_completed(futures):
                out[index[fut.key]] = fut.result()
                fut.release()
                if bar is not None:
                    bar.update(1)
            return out
        finally:
            if own:
                cluster = getattr(client, "cluster", None)
                _WARMING.pop(id(client), None)
                client.close()
                if cluster is not None:
                    cluster.close()
    finally:
        if bar is not None:
            bar.close()
