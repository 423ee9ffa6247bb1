"""Whether numba's on-disk cache holds the kernels an audit runs (so that nothing compiles).

snapcheck's numba kernels are compiled on first use and cached in ``__pycache__`` (or
``NUMBA_CACHE_DIR``). The first audit on a machine with an empty cache compiles them (about 15 s
on the 2-core development machine); later processes load them in milliseconds each.
:func:`kernels_cached` tells, without loading or compiling anything, whether that first-use
compile is still ahead, so that a command line can say "compiling kernels once" only when it
will. Modules register the kernels they call from Python (:func:`register_kernels`); the
kernels those call are compiled into them and need no entry of their own.
"""

from __future__ import annotations

__all__ = ["kernels_cached", "register_kernels"]

_KERNELS: list = []
_GROUPS: dict = {}


def register_kernels(group: str, *dispatchers) -> None:
    """Add numba dispatchers (``@njit(cache=True)`` functions called from Python) to those an audit runs.

    ``group`` names the stage that runs them (``"density"``, ``"fof"``), for :func:`kernels_cached`.
    """
    _KERNELS.extend(dispatchers)
    _GROUPS.setdefault(group, []).extend(dispatchers)


def _has_cache_entry(dispatcher) -> bool:
    """True when the dispatcher's cache index exists, matches its source file and lists a compiled version."""
    if dispatcher.signatures:  # compiled or loaded in this process already
        return True
    try:
        index = dispatcher._cache._cache_file._load_index()  # numba's own freshness check (version, source stamp)
    except Exception:  # noqa: BLE001  (no cache, an unreadable index, a numba without these internals)
        return False
    return bool(index)


def kernels_cached(*groups: str) -> bool:
    """Whether the numba kernels of an audit are in numba's cache (or loaded in this process already).

    Parameters
    ----------
    *groups : str
        Only these stages' kernels: ``"density"`` (the tree and the h-rho solve, every audit) and
        ``"fof"`` (the clump stage, which runs only on snapshots with formed stars; registered
        when :mod:`snapcheck.clumps` is imported). None given: every registered kernel.

    Returns
    -------
    bool
        True: the first audit of this process loads the kernels (milliseconds each). False: it
        compiles them first (about 15 s for the density kernels and 5 s for FoF on two cores,
        once per machine and snapcheck version). Only the cache's small index files are read: no
        compilation, no loading of machine code. A cache written on a machine with another CPU
        is not recognised as stale here (numba then compiles anyway).

    Examples
    --------
    >>> isinstance(kernels_cached("density"), bool)
    True
    """
    unknown = [g for g in groups if g not in _GROUPS]
    if unknown:
        raise ValueError(f"kernels_cached: unknown group(s) {unknown}; registered: {sorted(_GROUPS)}")
    kernels = [d for g in groups for d in _GROUPS[g]] if groups else _KERNELS
    return all(_has_cache_entry(d) for d in kernels)
