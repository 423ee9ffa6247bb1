"""Memory: limits as the user writes them, this process's resident memory, peak measurement, baselines.

Resident memory comes from Linux's
``/proc/self/status`` (VmRSS, VmHWM); :func:`measure_peak` resets the high-water mark around a piece
of work, so it includes what numba and h5py allocate outside Python's allocator.

What a limit leaves for the chunks: on the serial loop in a user's process, all of it (the limit
bounds what the audit adds, ``memory_scope="audit"``) or the limit minus this process's resident
memory with the kernels loaded (``memory_scope="process"``, the command line,
:func:`snapcheck.scale.engines.process_baseline`); on Dask, the worker's limit times
:data:`DASK_MEMORY_FRACTION` minus the busiest worker's resident memory.

Limits are parsed by :func:`snapcheck.units.parse_memory` and printed by
:func:`snapcheck.units.format_bytes`.

Examples
--------
>>> import numpy as np
>>> _, peak = measure_peak(np.ones, 10_000_000)   # 80 MB, touched
>>> 79e6 < peak < 200e6, resident_bytes() > 0
(True, True)
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import tracemalloc

import numpy as np

__all__ = ["process_memory", "reset_peak_memory", "measure_peak", "resident_bytes", "array_bytes", "release_freed_memory",
           "start_peak_record",
           "stage_peak", "recorded_peak", "io_counters", "BYTES_PER_PARTICLE_BOUND", "WORKER_BASELINE_BYTES", "DASK_MEMORY_FRACTION",
           "LIMIT_TOLERANCE"]


def process_memory():
    """(resident bytes, peak resident bytes) of this process from Linux's /proc/self/status, or None."""
    try:
        with open("/proc/self/status") as fh:
            vals = dict(line.split(":", 1) for line in fh)
        return int(vals["VmRSS"].split()[0]) * 1024, int(vals["VmHWM"].split()[0]) * 1024
    except (OSError, KeyError, ValueError):
        return None


_PEAK = {"seen": 0}  # the highest VmHWM seen before a reset since start_peak_record()


def reset_peak_memory() -> bool:
    """Reset this process's peak-resident mark (Linux >= 4.0, /proc/self/clear_refs); False where impossible.

    The mark before the reset is kept for :func:`recorded_peak`, so a measurement that resets it
    (:func:`measure_peak`) does not hide an earlier peak from the audit's record.
    """
    status = process_memory()
    if status is not None:
        _PEAK["seen"] = max(_PEAK["seen"], status[1])
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def start_peak_record() -> dict:
    """Start recording this process's peak resident memory afresh; returns :func:`io_counters` now.

    The peak since then is :func:`recorded_peak` (Linux: the high-water mark is reset; elsewhere
    the process's peak since it started).
    """
    reset_peak_memory()
    status = process_memory()
    _PEAK["seen"] = status[0] if status else 0
    _PEAK["start"] = status[0] if status else 0
    return io_counters()


def stage_peak() -> int:
    """Peak resident bytes of this process since the last call (or :func:`start_peak_record`); then a fresh mark.

    For summary.json's peak per stage of a chunked audit. The overall peak stays in
    :func:`recorded_peak`. Where the mark cannot be reset, the peak since the process started.
    """
    status = process_memory()
    if status is None:
        return 0
    reset_peak_memory()
    return int(status[1])


def recorded_peak() -> dict:
    """``{"peak_rss_bytes", "start_rss_bytes"}`` of this process since :func:`start_peak_record` (0 where unknown)."""
    status = process_memory()
    return {"peak_rss_bytes": int(max(_PEAK["seen"], status[1] if status else 0)),
            "start_rss_bytes": int(_PEAK.get("start", 0))}


def io_counters() -> dict:
    """Bytes read so far by this process, from Linux's /proc/self/io (zeros where unavailable).

    ``rchar``: bytes read by any read call, from the page cache or not; ``read_bytes``: bytes fetched
    from storage.
    """
    try:
        with open("/proc/self/io") as fh:
            vals = dict(line.split(":", 1) for line in fh)
        return {"rchar": int(vals["rchar"]), "read_bytes": int(vals["read_bytes"])}
    except (OSError, KeyError, ValueError):
        return {"rchar": 0, "read_bytes": 0}


def measure_peak(work, *args, **kwargs):
    """Run ``work(*args, **kwargs)`` and return (result, peak bytes above the starting memory).

    The larger of the RSS high-water mark increase (Linux: VmHWM after resetting it through
    /proc/self/clear_refs; includes numba's allocations) and tracemalloc's peak (numpy arrays).
    """
    before = process_memory()
    reset = before is not None and reset_peak_memory()
    tracemalloc.start()
    try:
        result = work(*args, **kwargs)
        _, traced = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    rss_peak = 0
    if reset:
        after = process_memory()
        if after is not None:
            rss_peak = max(0, after[1] - before[0])
    return result, max(int(traced), int(rss_peak))


def array_bytes(obj, _seen: set | None = None) -> int:
    """Bytes of the NumPy arrays held by ``obj``: its own, its attributes', its containers', at any depth.

    What a plan's cell table adds to every process that runs chunks (the plan travels with each
    chunk's function), which a memory limit must leave room for; each array is counted once. A
    table with sub-cells holds its split cells' row codes four containers deep
    (``types[name].split[cell][2]``): a depth limit of 4 missed them (about 100 MB at 1e8 gas).
    An object with its own ``__reduce__`` counts what it reduces to: a
    :class:`~snapcheck.io.Snapshot` pickles as its metadata, not its cached columns and cell table
    (counting those made a chunk task's 50 kB plan header 86 MB at 1e8 gas).

    >>> array_bytes({"a": np.zeros(10), "b": [np.zeros(5, np.int32), {"c": (np.zeros(2, np.uint16),)}]})
    104
    """
    seen = set() if _seen is None else _seen
    if obj is None or isinstance(obj, (str, bytes, int, float, bool)) or id(obj) in seen:
        return 0
    seen.add(id(obj))
    if isinstance(obj, np.ndarray):
        return int(obj.nbytes)
    if isinstance(obj, dict):
        return sum(array_bytes(v, seen) for v in obj.values())
    if isinstance(obj, (list, tuple)):
        return sum(array_bytes(v, seen) for v in obj)
    if type(obj).__reduce__ is not object.__reduce__:  # pickles as its own reduction (a Snapshot: its metadata)
        try:
            reduced = obj.__reduce__()
        except TypeError:
            reduced = None
        if isinstance(reduced, tuple) and len(reduced) >= 2:
            return sum(array_bytes(v, seen) for v in reduced[1:3])
    try:
        state = obj.__getstate__() if hasattr(obj, "__getstate__") else None
    except TypeError:  # an object that does not pickle (a lock, an open file)
        state = None
    if not isinstance(state, dict):  # Python < 3.11 has no default __getstate__; slots give a tuple
        state = getattr(obj, "__dict__", None)
    # what the object pickles as (the state a worker receives; caches it drops are not counted)
    return sum(array_bytes(v, seen) for v in state.values()) if isinstance(state, dict) else 0


def release_freed_memory() -> None:
    """Give the memory freed by the last task back to the system (glibc ``malloc_trim``; elsewhere nothing).

    Arrays below glibc's dynamic mmap threshold (up to 32 MB) live in the heap, and the pages a
    finished chunk freed there stay resident until trimmed: a Dask worker that had measured the
    bytes per particle (the plan arrives inside that task) kept 136 MB more than its neighbour at
    1e8 gas, and then started its first chunk at 844 MB of a 1 GB limit.
    """
    libc = _libc()
    if libc is not None:
        libc.malloc_trim(0)


@functools.lru_cache(maxsize=1)
def _libc():
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        libc.malloc_trim.argtypes = [ctypes.c_size_t]
        return libc
    except (OSError, AttributeError):  # not glibc (macOS, musl without malloc_trim)
        return None


def resident_bytes() -> int:
    """Resident memory of this process now [bytes] (0 where /proc is not available)."""
    status = process_memory()
    return status[0] if status else 0


BYTES_PER_PARTICLE_BOUND = 550.0
"""Upper bound [bytes per particle read] of the chunked density's peak memory: 2.2x the largest value
measured since the density core keeps only tree-order copies of its inputs (245 B on the SWIFT
cosmological fixture, 225 B on the Gadget-4 one, 229-234 B on the 1e6 and 3e6 benchmark snapshots)."""

WORKER_BASELINE_BYTES = 400_000_000
"""Lowest resident memory assumed for a Dask worker process (Python, numpy, numba, h5py, distributed)."""
DASK_MEMORY_FRACTION = 0.85
"""A Dask audit plans its chunks for this fraction of the per-worker limit (Dask kills a worker at 95 %)."""

LIMIT_TOLERANCE = 0.05
"""How far above the limit a process's measured peak may go (5 %): the plan sizes chunks by estimates
(owned and ghost particles x the measured bytes per particle) and the process's own memory moves by a
few per cent (allocator, h5py's and numba's caches); docs/scale.md gives the measured margins."""
