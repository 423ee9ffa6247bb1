"""Argument checks shared by the public functions: worker counts, periodic box sides, positive values.

Every check raises :class:`snapcheck.errors.InvalidParameterError` naming the argument, its value and
what is wrong, so that each public function reports bad input the same way. The periodic geometry
itself (folding into the box, the minimum image) is :mod:`snapcheck.geometry`.

Examples
--------
>>> box_sides(10.0).tolist()
[10.0, 10.0, 10.0]
"""

from __future__ import annotations

import numba
import numpy as np

from .errors import InvalidParameterError

__all__ = ["worker_count", "positive_finite", "box_sides"]


def worker_count(workers) -> int:
    """Number of threads for a numba parallel loop.

    Parameters
    ----------
    workers : int or None
        A positive whole number (``2.0`` is accepted), or ``None`` / ``-1`` for every thread numba has
        (``numba.config.NUMBA_NUM_THREADS``). Larger values are capped there.

    Returns
    -------
    int

    Raises
    ------
    InvalidParameterError
        For booleans, non-integers, zero and negative values other than -1.
    """
    available = numba.config.NUMBA_NUM_THREADS
    whole = (not isinstance(workers, bool) and isinstance(workers, (int, np.integer, float, np.floating))
             and float(workers).is_integer())
    if workers is None or (whole and workers == -1):
        return available
    if not whole or workers < 1:
        raise InvalidParameterError("workers", workers, "must be a positive integer, -1 or None (all threads)")
    return int(min(int(workers), available))


def positive_finite(value, name: str) -> np.ndarray:
    """``value`` as a float64 array after checking that every element is positive and finite."""
    arr = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(arr) & (arr > 0)):
        raise InvalidParameterError(name, value, "must be positive and finite")
    return arr


def box_sides(box, name: str = "boxsize") -> np.ndarray:
    """Periodic box sides as a float64 array of shape (3,) (one value is used for every axis)."""
    arr = np.asarray(box, dtype=np.float64)
    if arr.ndim == 0 or arr.shape == (1,):
        arr = np.full(3, float(arr.reshape(-1)[0]))
    if arr.shape != (3,):
        raise InvalidParameterError(name, box, "must be one value or one per axis")
    return positive_finite(arr, name).copy()
