"""Engines run the chunks: :class:`SerialEngine` (an in-process loop) or :class:`DaskEngine` (one task per chunk).

Both have the same small interface, so the chunked audit has one code path:

* ``engine.map(fn, chunks)``: ``[fn(c) for c in chunks]``, results in the order of ``chunks``;
* ``engine.distributed``, ``engine.n_workers``, ``engine.threads`` (numba threads per chunk: all on
  the serial loop, one in a one-thread Dask worker), ``engine.describe()``;
* ``engine.baseline(scope)``: the resident memory that counts against a memory limit before any
  chunk (:mod:`snapcheck.scale.memory`); ``engine.plan_limit(limit)``: the part of the limit a plan
  may use;
* ``engine.everywhere(fn)``: ``fn()`` in every process of the engine, ``{"driver": ..., "workers": [...]}``
  (the audit's :class:`Session`: peak memory and reads per process, reader slots, open files);
* ``engine.close()``: closes what the engine started (a LocalCluster), nothing else.

On Dask a worker that dies mid-task has its tasks rerun elsewhere by the scheduler (up to
``distributed.scheduler.allowed-failures`` times); chunk tasks are pure functions of the chunk, so
a rerun gives the same result. ``fn(chunk)`` must return a small partial (sums, histograms,
boundary reports), never per-particle arrays of the whole snapshot. Dask is imported only when used
(``pip install "snapcheck[dask]"``).
"""

from __future__ import annotations

import contextlib
import copy
import logging
import math
import os
import re
import sys
import threading
import uuid

import numpy as np
import unyt

from ..clumps import fof
from ..errors import InvalidParameterError
from ..interrupts import deferred
from ..io.rows import FILES, READERS, close_files, limit_readers, read_stats, reset_read_stats
from ..sph import density
from ..units import format_bytes, parse_memory
from .ghosts import load_check, near_kernel
from .memory import (
    DASK_MEMORY_FRACTION,
    LIMIT_TOLERANCE,
    WORKER_BASELINE_BYTES,
    io_counters,
    recorded_peak,
    release_freed_memory,
    resident_bytes,
    start_peak_record,
)
from .specs import MAX_RESPECS, PlanTask, SpecTooNarrow, map_specs, run_payload

__all__ = ["SerialEngine", "DaskEngine", "SERIAL", "as_engine", "check_worker_limit", "make_client", "map_chunks",
           "parse_dask_spec", "quiet_dask", "smallest_worker_limit", "warm_up", "process_baseline", "wait_warm",
           "warm_workers", "worker_baseline", "CHUNKS_PER_WORKER", "Session", "session_start", "session_end"]

CHUNKS_PER_WORKER = 2
"""A Dask audit plans at least this many chunks per worker (balanced load, few ghost layers); one per worker
where the whole snapshot fits one worker's chunk budget (``plan_chunks(min_chunks_if_fits=)``)."""

LOCAL_WORKER_MEMORY = {"distributed.worker.memory.target": False, "distributed.worker.memory.spill": False,
                       "distributed.worker.memory.pause": False, "distributed.worker.memory.terminate": 0.95}
"""Dask memory settings of the LocalCluster workers :func:`make_client` starts: the nanny restarts
a worker above 95 % of its limit, nothing else (see the comment there)."""

LOCAL_WORKER_PROFILE = {"distributed.worker.profile.enabled": False}
"""Dask settings of the LocalCluster workers :func:`make_client` starts: no statistical profiler.

A worker's profiler samples its task thread every 10 ms and keeps one call tree per second for
the last ``distributed.admin.low-level-log-length`` (1000) seconds, overall and per task prefix:
with the chunk tasks' call stacks (h5py reads, the density solve) about 0.5 MB and 500 Python dicts
a 1e6-particle chunk task on the 3e7 benchmark (4-8 s a task), until 1000 s of trees are held
(docs/scale.md, "Seventh pass (Dask)"). For a cluster of your own, set
``DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False`` in the workers' environment.
"""

SPECS_IN_FLIGHT = 2
"""Chunk tasks with their specs submitted per worker at a time (:meth:`DaskEngine._map_specs`): one
running and one waiting on each worker."""

RESUBMITS = 2
"""How many times :meth:`DaskEngine.map` submits again the items whose tasks Dask forgot (their
scattered function lost with the workers that held it)."""

_WARMING: dict = {}  # id(client) -> the warm-up futures (kept so that the scheduler runs them)


def warm_up(parallel: bool = True) -> None:
    """Load the numba kernels of the density solve, FoF, the ghost filter and the ghost rows' bounds check on a few hundred random points.

    ``parallel``: also the multi-threaded variants (the serial loop's); a Dask worker runs one thread.
    """
    x = np.random.default_rng(0).random((300, 3))
    density(unyt.unyt_array(x, "kpc"), unyt.unyt_array(np.ones(300), "Msun"), boxsize=1.0 * unyt.kpc, workers=1)
    if parallel:
        density(unyt.unyt_array(x, "kpc"), unyt.unyt_array(np.ones(300), "Msun"), boxsize=1.0 * unyt.kpc)
    fof(x, 0.05, boxsize=1.0, workers=1)
    one = np.zeros(1, np.int64)
    near_kernel(x, one, one + 1, np.array([0, 1]), one, x[:1], x[:1], np.ones(1), True, np.ones(3))
    load_check()  # the ghost rows' bounds check


def process_baseline() -> int:
    """Resident memory [bytes] of this process with snapcheck's kernels loaded (loads them first).

    What a limit on the whole process (``memory_scope="process"``, the command line) leaves for
    the chunks is the limit minus this.
    """
    warm_up(parallel=True)
    return resident_bytes()


def worker_baseline(client) -> int:
    """Resident memory [bytes] of the busiest Dask worker process now, at least :data:`WORKER_BASELINE_BYTES`."""
    try:
        measured = max(client.run(resident_bytes).values(), default=0)
    except Exception:  # noqa: BLE001 - a planning floor only
        measured = 0
    return max(int(measured), WORKER_BASELINE_BYTES)


class _Bar:
    """A tqdm bar over chunks on stderr (``progress`` None: when stderr is a terminal), or nothing."""

    def __init__(self, total: int, desc: str, progress):
        if hasattr(progress, "chunk_counter"):  # an audit's reporter (snapcheck.pipeline.progress.Progress)
            self.bar = progress.chunk_counter(total, desc)
            return
        if progress is None:
            progress = bool(getattr(sys.stderr, "isatty", lambda: False)())
        self.bar = None
        if progress:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total, unit="chunk", desc=desc, file=sys.stderr)

    def update(self) -> None:
        if self.bar is not None:
            self.bar.update(1)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        if self.bar is not None:
            self.bar.close()


class SerialEngine:
    """The chunks one after another in this process: memory bounded by the largest chunk.

    ``specs=True``: each chunk function over a plan (:class:`~snapcheck.scale.specs.PlanTask`) runs
    on its chunk's spec alone, pickled and unpickled, as a Dask worker receives it
    (:func:`~snapcheck.scale.specs.map_specs`): Dask's path without a cluster (tests, checks).
    """

    distributed = False
    n_workers = 1
    threads = None  # numba's threads: every core

    def __init__(self, specs: bool = False):
        self.specs = bool(specs)

    def describe(self) -> str:
        """``"serial"``, for reports."""
        return "serial"

    @property
    def address(self) -> str:
        """``"serial"`` (an audit given this engine as its ``client`` records it as its ``dask`` setting)."""
        return "serial (specs)" if self.specs else "serial"

    def baseline(self, scope: str) -> int:
        """Bytes that count against the limit before any chunk: this process's, for ``scope="process"``, else 0."""
        return process_baseline() if scope == "process" else 0

    def plan_limit(self, limit: int) -> int:
        """The part of ``limit`` a plan may use: all of it."""
        return int(limit)

    def map(self, fn, items, *, progress=None, desc: str = "chunks", retries: int = 0, while_waiting=None) -> list:
        """``[fn(c) for c in items]`` with a tqdm bar over them (None: when stderr is a terminal)."""
        items = list(items)
        with _Bar(len(items), desc, progress) as bar:
            out = []
            for c in items:
                out.append(map_specs(fn, [c])[0] if self.specs and isinstance(fn, PlanTask) else fn(c))
                bar.update()
            return out

    def submit(self, fn, *args, **kwargs):
        """Run ``fn`` here now (a Dask engine runs it on a worker): returns its result."""
        return fn(*args, **kwargs)

    def everywhere(self, fn, *args) -> dict:
        """``{"driver": fn(*args)}``: this process is the only one."""
        return {"driver": fn(*args)}

    def close(self) -> None:
        """Nothing to close."""


SERIAL = SerialEngine()
"""The serial engine (it holds no state)."""


def _apply(fn, chunk):
    try:
        return fn(chunk)
    finally:
        release_freed_memory()  # the next chunk starts from what the worker holds, not from this one's heap


def _apply_payload(common, payload):
    """:func:`~snapcheck.scale.specs.run_payload` as a Dask task: the heap it freed given back when it ends.

    Without it a worker kept each chunk's freed temporaries in glibc's heap (165 MB after the first
    1e6-particle chunk of the 3e7 benchmark, growing about 1 MB a chunk after it; docs/scale.md,
    "Seventh pass (Dask)").
    """
    try:
        return run_payload(common, payload)
    finally:
        release_freed_memory()


class DaskEngine:
    """One Dask task per chunk on a :class:`distributed.Client`.

    Parameters
    ----------
    client : distributed.Client
    own : bool
        Whether the engine started the client (and its cluster): :meth:`close` then closes both.
    """

    distributed = True
    threads = 1

    def __init__(self, client, own: bool = False):
        self.client, self.own = client, bool(own)
        self.placement = None  # chunk index -> worker address preferred for its tasks (pinned)

    def pinned(self, placement: dict) -> DaskEngine:
        """A copy of this engine whose chunk tasks over a plan prefer a worker each: ``placement`` chunk index -> worker address.

        Each task of chunk ``i`` is submitted to ``placement[i]`` (``allow_other_workers``: if that
        worker is gone, any other runs it), so that what a worker keeps of a chunk between passes
        (:func:`snapcheck.scale.held.worker_held`) serves that chunk's later tasks. Closing it
        closes nothing.
        """
        out = copy.copy(self)
        out.own, out.placement = False, dict(placement)
        return out

    def worker_addresses(self) -> list:
        """The workers' addresses, sorted (empty if the scheduler does not answer)."""
        try:
            return sorted(self.client.scheduler_info().get("workers", {}))
        except Exception:  # noqa: BLE001 - a placement hint only
            return []

    @classmethod
    def start(cls, spec: str, *, memory_limit="2GB", quiet: bool = False) -> DaskEngine:
        """A LocalCluster (``"local:N"``) or a connection to a scheduler (``"tcp://host:8786"``), owned."""
        return cls(make_client(spec, memory_limit=memory_limit, quiet=quiet), own=True)

    @property
    def n_workers(self) -> int:
        """Worker processes (0 if the scheduler does not answer)."""
        try:
            return len(self.client.scheduler_info().get("workers", {}))
        except Exception:  # noqa: BLE001 - a planning hint and a report number only
            return 0

    def describe(self) -> str:
        """``"dask (N workers)"`` for reports."""
        return f"dask ({self.n_workers or '?'} workers)"

    @property
    def address(self) -> str:
        """The scheduler's address, for summary.json."""
        return str(getattr(self.client, "scheduler", None) and self.client.scheduler.address or self.client)

    def baseline(self, scope: str = "process") -> int:
        """The busiest worker's resident memory: a worker's limit is always the whole worker's."""
        return worker_baseline(self.client)

    def plan_limit(self, limit: int) -> int:
        """:data:`~snapcheck.scale.memory.DASK_MEMORY_FRACTION` of the limit (Dask kills a worker at 95 %)."""
        return int(DASK_MEMORY_FRACTION * limit)

    def submit(self, fn, *args, **kwargs):
        """Run ``fn`` as a task on one worker; returns its future."""
        return self.client.submit(fn, *args, pure=False, **kwargs)

    def everywhere(self, fn, *args) -> dict:
        """``{"driver": fn(*args), "workers": [fn(*args) in each worker]}`` (``client.run``, in worker order)."""
        workers = self.client.run(fn, *args)
        return {"driver": fn(*args), "workers": [workers[k] for k in sorted(workers)]}

    def map(self, fn, items, *, progress=None, desc: str = "chunks", retries: int = 0, while_waiting=None) -> list:
        """One task per item; ``while_waiting()`` runs on the driver once the tasks are under way.

        A chunk function over a plan (:class:`~snapcheck.scale.specs.PlanTask`) is sent as its
        small common part and, per task, the item's spec (:meth:`_map_specs`). Any other function
        is scattered to every worker once. Scattered data cannot be recomputed: when every worker holding it has been restarted
        (Dask restarts a worker at 95 % of its memory limit), the scheduler forgets the tasks that
        need it and their futures are cancelled. The items not finished then are submitted again
        with the function scattered anew, up to :data:`RESUBMITS` times.
        """
        from distributed import as_completed
        from distributed.client import FutureCancelledError


        items = list(items)
        if isinstance(fn, PlanTask) and items:  # one item too: the whole plan never travels
            return self._map_specs(fn, items, progress=progress, desc=desc, retries=retries,
                                   while_waiting=while_waiting)
        client = self.client
        out = [None] * len(items)
        pending = list(range(len(items)))
        with _Bar(len(items), desc, progress) as bar:
            token = uuid.uuid4().hex[:12]
            for attempt in range(RESUBMITS + 1):
                keys = [f"snapcheck-chunk-{token}-{attempt}-{i}" for i in pending]
                fn_ref = client.scatter(fn, broadcast=True, hash=False) if len(items) > 1 else fn
                futures = client.map(_apply, [fn_ref] * len(pending), [items[i] for i in pending], key=keys,
                                     pure=False, retries=retries)
                if attempt == 0 and while_waiting is not None:
                    try:
                        while_waiting()
                    except BaseException:
                        client.cancel(futures)
                        raise
                index = {f.key: i for f, i in zip(futures, pending, strict=True)}
                lost = []
                for fut in as_completed(futures):
                    try:
                        out[index[fut.key]] = fut.result()
                    except FutureCancelledError:
                        if attempt == RESUBMITS:
                            raise
                        lost.append(index[fut.key])
                        continue
                    fut.release()
                    bar.update()
                del fn_ref, futures
                if not lost:
                    return out
                pending = sorted(lost)
            return out

    def _map_specs(self, task, items, *, progress, desc, retries, while_waiting) -> list:
        """One task per item on its spec: the common part and the spec travel with each task, nothing is scattered.

        At most :data:`SPECS_IN_FLIGHT` tasks per worker are submitted at a time (each spec is made
        on the driver when its task is submitted, so the driver and the scheduler hold a few specs,
        not all of them). A worker that dies takes nothing with it that a rerun needs: Dask runs its
        tasks again elsewhere. A task whose spec is too narrow for a wider density layer
        (:class:`~snapcheck.scale.specs.SpecTooNarrow`) is submitted again with a wider spec.
        ``while_waiting()`` runs in a thread of the driver meanwhile.
        """
        from distributed import as_completed


        client = self.client
        common = task.common()
        token = uuid.uuid4().hex[:12]
        out = [None] * len(items)
        wider = [None] * len(items)
        tries = [0] * len(items)
        todo = list(range(len(items)))[::-1]
        index: dict = {}
        ac = as_completed()

        placement = self.placement or {}
        where = [placement.get((it[0] if isinstance(it, tuple) else it).index) for it in items]
        queues: dict = {}  # worker (None: any) -> its items still to submit, the next last
        for i in todo:
            queues.setdefault(where[i], []).append(i)

        def submit(i: int) -> None:
            key = f"snapcheck-chunk-{token}-{tries[i]}-{i}"  # ends with the item (as the other map's keys)
            pin = {} if where[i] is None else {"workers": [where[i]], "allow_other_workers": True}
            fut = client.submit(_apply_payload, common, task.payload(items[i], wider[i]), key=key, pure=False,
                                retries=retries, **pin)
            index[fut.key] = i
            ac.add(fut)

        def next_item(w):
            """The next item to submit after one of worker ``w`` finished: ``w``'s own, else the longest queue's."""
            q = queues.get(w)
            if not q:
                q = max(queues.values(), key=len, default=[])
            return q.pop() if q else None

        window = SPECS_IN_FLIGHT * max(1, self.n_workers)
        if placement:  # each worker's own window, so that no worker idles while another's queue is long
            for w in list(queues):
                for _ in range(min(SPECS_IN_FLIGHT, len(queues[w]))):
                    submit(queues[w].pop())
        else:
            for _ in range(min(window, len(todo))):
                submit(next_item(None))
        failed: list = []
        thread = None
        if while_waiting is not None:
            def wait_work():
                try:
                    while_waiting()
                except BaseException as exc:  # noqa: BLE001 - raised on the driver's thread below
                    failed.append(exc)

            thread = threading.Thread(target=wait_work, name="snapcheck-while-waiting", daemon=True)
            thread.start()
        try:
            with _Bar(len(items), desc, progress) as bar:
                for fut in ac:
                    i = index.pop(fut.key)
                    try:
                        out[i] = fut.result()
                    except SpecTooNarrow as exc:
                        tries[i] += 1
                        if tries[i] > MAX_RESPECS:
                            raise
                        wider[i] = {**(wider[i] or {}), exc.ptype: exc.width}
                        submit(i)
                        continue
                    fut.release()
                    bar.update()
                    nxt = next_item(where[i])
                    if nxt is not None:
                        submit(nxt)
        except BaseException:
            client.cancel(list(ac.futures))
            raise
        finally:
            if thread is not None:
                thread.join()
        if failed:
            raise failed[0]
        return out

    def close(self) -> None:
        """Close the client and its cluster if this engine started them."""
        if not self.own:
            return
        cluster = getattr(self.client, "cluster", None)
        _WARMING.pop(id(self.client), None)
        self.client.close()
        if cluster is not None:
            cluster.close()


def as_engine(engine, *, memory_limit="2GB"):
    """An engine from ``None`` / ``"serial"`` (the serial loop), an engine, a Client, or a ``"local:N"`` / address text.

    Raises
    ------
    InvalidParameterError
        (argument ``client``) for anything else.
    """
    if engine is None or engine == "serial":
        return SERIAL
    if isinstance(engine, (SerialEngine, DaskEngine)):
        return engine
    if isinstance(engine, str):
        return DaskEngine.start(engine, memory_limit=memory_limit)
    if hasattr(engine, "submit") and hasattr(engine, "scheduler_info"):
        return DaskEngine(engine, own=False)
    raise InvalidParameterError("client", engine, 'must be a distributed.Client, "local:N" or a scheduler address '
                                "like tcp://host:8786")


def map_chunks(fn, chunks, engine=None, *, progress=None, desc: str = "chunks", retries: int = 0,
               while_waiting=None) -> list:
    """``[fn(c) for c in chunks]`` on any engine (:func:`as_engine`); an engine started here is closed at the end."""
    eng = as_engine(engine)
    try:
        return eng.map(fn, chunks, progress=progress, desc=desc, retries=retries, while_waiting=while_waiting)
    finally:
        if eng is not engine:
            eng.close()


_SCHEMES = ("tcp", "tls", "ws", "wss")
"""Scheduler address schemes :func:`make_client` accepts (Dask's network transports)."""
_MAX_LOCAL_WORKERS = 4096
_ADDRESS = re.compile(r"^(?:(?P<scheme>[A-Za-z]+)://)?(?P<host>\[[0-9A-Fa-f:.]+\]|[^\s:/\[\]]+)?(?::(?P<port>[^:/]*))?/?$")
_HOW = 'must be "local:N" or a scheduler address like tcp://host:8786'


def parse_dask_spec(spec) -> tuple[str, object]:
    """``("local", N)`` or ``("address", "tcp://host:port")`` from a ``--dask`` value, or one clear error.

    Examples
    --------
    >>> parse_dask_spec("local:4"), parse_dask_spec("tcp://10.0.0.5:8786"), parse_dask_spec("node7:8786")
    (('local', 4), ('address', 'tcp://10.0.0.5:8786'), ('address', 'tcp://node7:8786'))
    >>> parse_dask_spec("tcp://127.0.0.1")
    Traceback (most recent call last):
    ...
    snapcheck.errors.InvalidParameterError: dask = 'tcp://127.0.0.1': needs a port, e.g. tcp://127.0.0.1:8786
    """
    if not isinstance(spec, str):
        raise InvalidParameterError("dask", spec, _HOW + " (a string), or a distributed.Client")
    text = spec.strip()
    if text == "local" or text.startswith("local:"):
        n = text.partition(":")[2] or "2"
        try:
            count = int(n)
        except ValueError:
            raise InvalidParameterError("dask", spec, _HOW) from None
        if not 1 <= count <= _MAX_LOCAL_WORKERS:
            raise InvalidParameterError("dask", spec, f"needs between 1 and {_MAX_LOCAL_WORKERS} workers")
        return "local", count
    match = _ADDRESS.match(text)
    if not text or match is None or ("://" not in text and ":" not in text):
        raise InvalidParameterError("dask", spec, _HOW)
    scheme = (match.group("scheme") or "tcp").lower()
    host, port = match.group("host"), match.group("port")
    if scheme not in _SCHEMES:
        raise InvalidParameterError("dask", spec, f"unknown scheme {scheme!r}; use one of {', '.join(_SCHEMES)}")
    if not host:
        raise InvalidParameterError("dask", spec, "needs a host and a port, e.g. tcp://127.0.0.1:8786")
    if not port:
        raise InvalidParameterError("dask", spec, f"needs a port, e.g. {scheme}://{host}:8786")
    if not port.isdigit() or not 1 <= int(port) <= 65535:
        raise InvalidParameterError("dask", spec, f"port {port!r} is not a number between 1 and 65535")
    return "address", f"{scheme}://{host}:{int(port)}"


def smallest_worker_limit() -> int:
    """The smallest per-worker ``memory_limit`` [bytes] a Dask audit can plan a chunk in.

    A worker process holds at least :data:`WORKER_BASELINE_BYTES` of its own; the audit plans for
    :data:`DASK_MEMORY_FRACTION` of the limit and needs a tenth of that for a chunk, with 5 %
    for the worker's own variation (the rule of :func:`snapcheck.scale.plan_chunks`), rounded up to 10 MB.
    """
    return int(math.ceil(WORKER_BASELINE_BYTES * 1.05 / 0.9 / DASK_MEMORY_FRACTION / 1e7) * 1e7)


def check_worker_limit(memory_limit) -> int:
    """``memory_limit`` (the user's value) in bytes, refused with that value if no worker could run in it."""
    limit = parse_memory(memory_limit)
    smallest = smallest_worker_limit()
    if limit < smallest:
        raise InvalidParameterError("memory_limit", memory_limit, f"is too small for a Dask worker, which needs "
                                    f"at least {format_bytes(smallest)} (its own {format_bytes(WORKER_BASELINE_BYTES)} "
                                    f"and room for a chunk, within the {DASK_MEMORY_FRACTION:.0%} Dask lets it use)")
    return limit


@contextlib.contextmanager
def quiet_dask():
    """Silence Dask's, tornado's and asyncio's loggers in this process (shutting a cluster down)."""
    loggers = [logging.getLogger(name) for name in ("distributed", "tornado", "asyncio")]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        for lg, level in zip(loggers, levels, strict=True):
            lg.setLevel(level)


def _close_quietly(*things) -> None:
    """Close clients and clusters without a log line or a traceback, whatever state they are in."""
    with quiet_dask(), deferred():
        for thing in things:
            if thing is None:
                continue
            try:
                thing.close(timeout=CLOSE_TIMEOUT_S)
            except BaseException:  # noqa: BLE001 - a half-started cluster cannot always close; its workers die with us
                pass


CLOSE_TIMEOUT_S = 10
"""Seconds a client or cluster is given to close (Dask's own default is 20 to 30)."""


def make_client(spec, *, memory_limit="1GB", threads_per_worker: int = 1, quiet: bool = False):
    """A :class:`distributed.Client` from ``"local:N"`` (a LocalCluster of N worker processes) or an address.

    The client and its cluster close quietly (no Dask log lines or tracebacks on stderr, also after
    an interrupt or a failed task: snapcheck reports the problem itself in one line).

    Parameters
    ----------
    spec : str
        ``"local:4"``: LocalCluster with 4 worker processes, ``memory_limit`` each;
        ``"tcp://host:8786"``: connect to a running scheduler (e.g. one started by dask-jobqueue).
    memory_limit : str or int
        Per worker (a local worker is restarted above 95 % of it, and neither spills nor pauses:
        :data:`LOCAL_WORKER_MEMORY`); at least
        :func:`smallest_worker_limit` (550MB).
    threads_per_worker : int
    quiet : bool
        Do not print the dashboard link.

    Raises
    ------
    InvalidParameterError
        ``spec`` is neither ``local:N`` nor ``scheme://host:port``, or ``memory_limit`` is not
        a memory amount or too small for a worker (the message shows the value as given).
    """
    kind, value = parse_dask_spec(spec)
    check_worker_limit(memory_limit)
    try:
        from distributed import Client, LocalCluster
        from distributed.deploy.spec import SpecCluster
    except ImportError:  # pragma: no cover - the extra is installed in CI
        raise InvalidParameterError("dask", spec, 'needs the optional extra: pip install "snapcheck[dask]"') from None

    class QuietClient(Client):
        """A Client that closes its LocalCluster with it, without log lines."""

        def close(self, *args, **kwargs):
            cluster = getattr(self, "_snapcheck_cluster", None)
            with quiet_dask(), deferred():
                try:
                    return super().close(*args, **kwargs)
                finally:
                    if cluster is not None:
                        self._snapcheck_cluster = None
                        _close_quietly(cluster)

    before = set(SpecCluster._instances)
    cluster = client = None
    try:
        if kind == "local":
            import dask

            # Dask sets MALLOC_TRIM_THRESHOLD_=65536 in worker processes, which turns off glibc's
            # dynamic mmap threshold: every large temporary array is then mmapped and page-faulted
            # afresh, +20 % CPU for a chunk's density solve (measured, 1e6 snapshot, 4 chunks)
            env = {k: v for k, v in dict(dask.config.get("distributed.nanny.pre-spawn-environ", {})).items()
                   if k != "MALLOC_TRIM_THRESHOLD_"}
            # no spilling and no pause: the chunks are sized to the limit already, and the only data a
            # worker holds is the scattered plan: spilling it at 60-70 % of the limit frees little
            # (the heap stays), unspilling it for the next task makes a second copy, and a pause at
            # 80 % (below the 85 % the chunks are planned to) can hold a worker idle for good; at 1e8
            # gas (a 107 MB plan) workers kept being killed at 95 %. The whole configuration goes to
            # each nanny, which gives it to every worker process it starts: a worker it restarts
            # would otherwise get the configuration of that moment, Dask's defaults.
            # a signal while the worker processes start is held until they are up: closing a cluster
            # whose worker is still being spawned makes that child print an EOFError traceback
            with dask.config.set({"distributed.nanny.pre-spawn-environ": env, **LOCAL_WORKER_MEMORY,
                                  **LOCAL_WORKER_PROFILE}), deferred():
                config = copy.deepcopy(dask.config.config)
                cluster = LocalCluster(n_workers=value, threads_per_worker=threads_per_worker, processes=True,
                                       memory_limit=memory_limit, dashboard_address=":0",
                                       silence_logs=logging.CRITICAL, config=config)
            client = QuietClient(cluster)
            client._snapcheck_cluster = cluster
        else:
            try:
                client = QuietClient(value, timeout=CONNECT_TIMEOUT_S)
            except (OSError, TimeoutError) as exc:
                raise InvalidParameterError("dask", spec, f"no Dask scheduler answers at {value} "
                                            f"({' '.join(str(exc).split())[:200]})") from None
    except BaseException:
        # interrupted (or failed) while the cluster starts: close what exists, and keep Dask's own
        # exit-time cleanup away from the half-started cluster (it would print a traceback)
        started = [c for c in SpecCluster._instances if c not in before]
        _close_quietly(client, *started)
        for c in started:
            SpecCluster._instances.discard(c)
        raise
    if not quiet:
        print(f"snapcheck: Dask dashboard at {client.dashboard_link}", file=sys.stderr)
    warm_workers(client)
    return client


CONNECT_TIMEOUT_S = 30
"""Seconds :func:`make_client` waits for a scheduler address to answer."""


def _warm() -> int:
    """Import the chunk code and load numba's kernels (density solve, FoF) in this worker process."""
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


# ----------------------------------------------------------------------------------------------
# what an audit's processes used: peak memory, reads, file opens
_SESSION: dict = {}


def session_start(max_readers=None) -> bool:
    """In this process: start an audit's record (peak memory, reads), allow ``max_readers`` concurrent readers."""
    limit_readers(max_readers)
    reset_read_stats()
    _SESSION["io"] = start_peak_record()
    return True


def session_end() -> dict:
    """In this process: the audit's record since :func:`session_start`; closes the snapshot files it opened."""
    io0, io1 = _SESSION.get("io", {"rchar": 0, "read_bytes": 0}), io_counters()
    out = {**recorded_peak(), "rchar": io1["rchar"] - io0["rchar"], "read_bytes": io1["read_bytes"] - io0["read_bytes"],
           **read_stats(), "max_opens_per_file": max(FILES.opens.values(), default=0)}
    close_files()
    return out


class Session:
    """An audit's record on an engine: started in every process, ended with summary.json's numbers.

    ``max_readers``: concurrent readers per machine in every process (None: this process's own
    setting, :func:`snapcheck.io.rows.limit_readers`, e.g. the command line's ``--max-readers``).
    ``limit``: the memory limit [bytes] each process's peak is compared with; ``scope``: what it
    bounds (``"process"``: the resident memory; ``"audit"``: the growth of the calling process
    during the audit; a Dask worker's limit is always its whole process's).
    """

    def __init__(self, engine, *, limit: int, scope: str, max_readers=None):
        self.engine, self.limit, self.scope = engine, int(limit), "process" if engine.distributed else scope
        self.max_readers = READERS.n if max_readers is None else int(max_readers)
        engine.everywhere(session_start, self.max_readers)

    def finish(self) -> dict:
        """summary.json's engine entries: peak and starting resident memory per process, reads, opens."""
        got = self.engine.everywhere(session_end)
        procs = [got["driver"], *got.get("workers", [])]
        needed = {}
        for p in procs:
            for name, (_, size) in p["datasets"].items():
                needed[name] = size
        read = sum(p["bytes_read"] for p in procs)
        per_dataset: dict = {}  # "/PartType4/Coordinates" -> [bytes read, bytes of the dataset], over every member file
        for name, size in needed.items():
            per_dataset.setdefault(name[name.index(":/") + 1:], [0, 0])[1] += int(size)
        for p in procs:
            for name, (n_read, _) in p["datasets"].items():
                per_dataset[name[name.index(":/") + 1:]][0] += int(n_read)
        bounded = got.get("workers") if self.engine.distributed else [got["driver"]]
        used = [p["peak_rss_bytes"] - (p["start_rss_bytes"] if self.scope == "audit" else 0) for p in bounded]
        return {"memory_scope": self.scope, "limit_tolerance": LIMIT_TOLERANCE,
                "peak_rss_bytes": {"driver": got["driver"]["peak_rss_bytes"],
                                   "workers": [p["peak_rss_bytes"] for p in got.get("workers", [])]},
                "start_rss_bytes": {"driver": got["driver"]["start_rss_bytes"],
                                    "workers": [p["start_rss_bytes"] for p in got.get("workers", [])]},
                "within_limit": bool(all(u <= self.limit * (1 + LIMIT_TOLERANCE) for u in used)),
                "reads": {"rchar_bytes": int(sum(p["rchar"] for p in procs)),
                          "storage_bytes": int(sum(p["read_bytes"] for p in procs)),
                          "columns_read_bytes": int(read), "columns_needed_bytes": int(sum(needed.values())),
                          "read_ratio": round(read / max(1, sum(needed.values())), 3),
                          "file_opens": int(sum(p["file_opens"] for p in procs)),
                          "max_opens_per_file_per_process": int(max(p["max_opens_per_file"] for p in procs)),
                          "max_readers": self.max_readers,
                          "datasets": {k: {"read_bytes": r, "needed_bytes": n, "read_ratio": round(r / max(1, n), 3)}
                                       for k, (r, n) in sorted(per_dataset.items())}}}
