"""Memory: limits as the user writes them, this process's resident memory, peak measurement, baselines.

``memory_limit`` (``"2GB"``, ``"512MiB"``, ``2e9``) is parsed once (:func:`parse_memory`) and printed
back in the same decimal units (:func:`format_bytes`). Resident memory comes from Linux's
``/proc/self/status`` (VmRSS, VmHWM); :func:`measure_peak` resets the high-water mark around a piece
of work, so it includes what numba and h5py allocate outside Python's allocator.

What a limit leaves for the chunks: on the serial loop in a user's process, all of it (the limit
bounds what the audit adds, ``memory_scope="audit"``) or the limit minus this process's resident
memory with the kernels loaded (``memory_scope="process"``, the command line,
:func:`snapcheck.scale.engines.process_baseline`); on Dask, the worker's limit times
:data:`DASK_MEMORY_FRACTION` minus the busiest worker's resident memory.

Examples
--------
>>> parse_memory("2GB"), parse_memory("512MiB"), format_bytes(1.5e9)
(2000000000, 536870912, '1.5GB')
"""

from __future__ import annotations

import math
import tracemalloc

import numpy as np

from ..errors import InvalidParameterError

__all__ = ["parse_memory", "format_bytes", "process_memory", "reset_peak_memory", "measure_peak", "resident_bytes",
           "MAX_MEMORY_BYTES", "BYTES_PER_PARTICLE_BOUND", "WORKER_BASELINE_BYTES", "DASK_MEMORY_FRACTION"]


def parse_memory(value) -> int:
    """Bytes from ``2e9``, ``"2GB"``, ``"512MiB"``: a positive, finite amount of at most 1 PB."""
    problem = 'must look like "2GB" or "512MiB"'
    if isinstance(value, (bool, np.bool_)):
        raise InvalidParameterError("memory_limit", value, problem)
    if isinstance(value, (int, float, np.integer, np.floating)):
        number, factor = float(value), 1.0
    else:
        text = str(value).strip().replace(" ", "")
        units = {"KIB": 2**10, "MIB": 2**20, "GIB": 2**30, "TIB": 2**40, "KB": 1e3, "MB": 1e6, "GB": 1e9, "TB": 1e12,
                 "K": 1e3, "M": 1e6, "G": 1e9, "B": 1}
        suffix = next((u for u in units if text.upper().endswith(u)), "")
        factor = units.get(suffix, 1.0)
        try:
            number = float(text[: len(text) - len(suffix)])
        except ValueError:
            raise InvalidParameterError("memory_limit", value, problem) from None
    total = number * factor
    if not math.isfinite(total) or total > MAX_MEMORY_BYTES:
        raise InvalidParameterError("memory_limit", value, f"must be finite, at most {format_bytes(MAX_MEMORY_BYTES)}")
    if total < 1:
        raise InvalidParameterError("memory_limit", value, "must be positive")
    return int(total)


MAX_MEMORY_BYTES = 1e15
"""The largest memory limit accepted (1 PB): beyond any one process."""


def format_bytes(n: float) -> str:
    """``1.5GB``, ``380MB``: a byte count as the memory options take it (decimal units)."""
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= size:
            return f"{n / size:.3g}{unit}"
    return f"{int(n)}B"


def process_memory():
    """(resident bytes, peak resident bytes) of this process from Linux's /proc/self/status, or None."""
    try:
        with open("/proc/self/status") as fh:
            vals = dict(line.split(":", 1) for line in fh)
        return int(vals["VmRSS"].split()[0]) * 1024, int(vals["VmHWM"].split()[0]) * 1024
    except (OSError, KeyError, ValueError):
        return None


def reset_peak_memory() -> bool:
    """Reset this process's peak-resident mark (Linux >= 4.0, /proc/self/clear_refs); False where impossible."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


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
