"""Run a nogil numba kernel over ranges of work items on a few Python threads.

snapcheck's numba cores are serial functions compiled with ``nogil=True``; their parallel loops
are driven from here rather than by numba's ``parallel=True``. A ``parallel=True`` function costs
seconds to compile for each parallel loop (numba's parfor pass and one gufunc per loop, with its
callees compiled again under the gufunc's flags), and loading it from the cache starts numba's
threading layer; a nogil kernel compiles once and loads in milliseconds. The work is cut into
ranges of a fixed size that do not depend on the number of threads, and each thread takes the
next range as it finishes one, so results do not depend on the number of threads and uneven
ranges (dense clumps) balance.

Examples
--------
>>> import numpy as np
>>> out = np.zeros(10)
>>> def square(a, b, out):
...     out[a:b] = np.arange(a, b) ** 2
>>> parallel_ranges(square, 10, 2, 3, out)
>>> out.tolist()
[0.0, 1.0, 4.0, 9.0, 16.0, 25.0, 36.0, 49.0, 64.0, 81.0]
"""

from __future__ import annotations

import itertools
import threading
from typing import Callable

__all__ = ["parallel_ranges"]


def parallel_ranges(fn: Callable[..., None], n: int, workers: int, chunk: int, *args) -> None:
    """Call ``fn(a, b, *args)`` for the ranges ``[a, b)`` of ``range(n)`` of length ``chunk`` (the last shorter).

    Parameters
    ----------
    fn : callable
        Takes the range's first and end index; a numba ``nogil`` kernel (or a wrapper around one)
        that writes only the outputs of its own items, so that ranges can run in any order.
    n : int
        Number of work items.
    workers : int
        Threads; with 1 (or a single range) everything runs in the calling thread.
    chunk : int
        Items per range (at least 1). A constant of the caller, not a function of ``workers``.
    *args
        Passed on to every call after the range.

    Raises
    ------
    Exception
        The first exception raised by ``fn`` in any thread, after every thread has stopped.
    """
    chunk = max(1, int(chunk))
    nranges = (int(n) + chunk - 1) // chunk
    if nranges == 0:
        return
    if workers <= 1 or nranges == 1:
        for r in range(nranges):
            fn(r * chunk, min(n, (r + 1) * chunk), *args)
        return
    ticket = itertools.count()  # next() on a count is atomic under the GIL: each range is taken once
    errors: list[BaseException] = []

    def work():
        for r in ticket:
            if r >= nranges or errors:
                return
            try:
                fn(r * chunk, min(n, (r + 1) * chunk), *args)
            except BaseException as err:  # noqa: BLE001  (re-raised in the calling thread)
                errors.append(err)
                return

    threads = [threading.Thread(target=work, daemon=True) for _ in range(min(int(workers), nranges) - 1)]
    for t in threads:
        t.start()
    work()  # the calling thread is one of the workers
    for t in threads:
        t.join()
    if errors:
        raise errors[0]
