"""Argument checks shared by the public functions: worker counts, periodic boxes, positive values.

Every check raises :class:`snapcheck.errors.InvalidParameterError` naming the argument, its value and
what is wrong, so that each public function reports bad input the same way. The periodic helpers
come in two forms: :func:`wrap_into_box` folds positions into ``[0, L)`` (NumPy, at the API
boundary) and :func:`minimum_image` is the jitted minimum-image separation used by the numba
cores (:mod:`snapcheck.sph`, :mod:`snapcheck.clumps`).

Examples
--------
>>> import numpy as np
>>> wrap_into_box(np.array([[-1.0, 5.0, 10.0]]), np.array([10.0, 10.0, 10.0])).tolist()
[[9.0, 5.0, 0.0]]
>>> minimum_image(9.0, 10.0, True)
-1.0
"""

from __future__ import annotations

import numba
import numpy as np

from .errors import InvalidParameterError

__all__ = ["worker_count", "wrap_into_box", "minimum_image", "positive_finite", "box_sides"]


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


def wrap_into_box(pos: np.ndarray, box: np.ndarray) -> np.ndarray:
    """Positions folded into ``[0, L)`` per axis (same unit as ``box``).

    ``x % L`` is exactly ``L`` for tiny negative ``x`` (rounding); such values are folded to 0.
    The input is returned unchanged (not copied) when it is inside the box already.
    """
    pos = np.asarray(pos, dtype=np.float64)
    if np.all((pos >= 0) & (pos < box)):
        return pos
    out = np.mod(pos, box)
    out[out >= box] = 0.0
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def minimum_image(dx: float, side: float, periodic: bool) -> float:
    """Separation ``dx`` (both points inside ``[0, side)``) folded to ``[-side/2, side/2]``."""
    if periodic:
        if dx > 0.5 * side:
            return dx - side
        if dx < -0.5 * side:
            return dx + side
    return dx
