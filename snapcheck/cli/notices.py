"""What the command line tells the user about the run itself: the one-time compile, a cluster too big.

* :func:`kernels_cached`: whether numba's on-disk cache already holds snapcheck's compiled
  kernels, read from the cache's index files next to the kernel modules (nothing is imported or
  compiled). A first run on a machine compiles them, for about 20 s, once; later runs load
  them in well under a second.
* :class:`CompileNotice`: says so before the audit starts when the cache is cold, measures how
  long numba actually compiled (numba's ``numba:compile`` event) and says that at the end. It
  also speaks up when numba compiled although the cache looked warm (a cache written for another
  CPU or numba version).
* :func:`small_for_dask`: a note when a snapshot is small enough that the in-memory audit
  would finish before a cluster has started.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

__all__ = ["kernels_cached", "CompileNotice", "small_for_dask", "KERNEL_MODULES", "SYNTH_MODULES", "COMPILE_ESTIMATE_S",
           "DASK_WORTH_GAS"]

_PACKAGE = Path(__file__).resolve().parents[1]
KERNEL_MODULES = ("sph/_kernel_core.py", "sph/_kernel_sum.py", "sph/_tree.py", "sph/_solve.py", "clumps/_fof_core.py",
                  "stages/exact_sum.py", "scale/ghosts.py")
"""The modules of the numba kernels an audit runs (density solve, FoF, exact sums, the chunked
path's ghost layers), relative to the package. The minimum image of :mod:`snapcheck.geometry` is
inlined into the solver's and tree's kernels and cached with them."""
SYNTH_MODULES = ("synth/gravity.py", "synth/hydro.py")
"""The modules of the built-in integrator's numba kernels (``snapcheck synth``, ``snapcheck demo``)."""
COMPILE_ESTIMATE_S = 20
"""Measured cold-cache compile of those kernels on the 2-core development machine [s]: 13 s of CPU for
the density kernels (the first audit of the 32k-particle SWIFT fixture, 2.4 s once cached) and about
8 s more for the FoF kernels of a snapshot with formed stars (docs/density.md, sec. 8)."""
DASK_WORTH_GAS = 5_000_000
"""Below this many gas particles (a few hundred MB in memory) the in-memory audit finishes before a
Dask cluster has started its workers (14k particles: 48 s on ``--dask local:2``, 10 s in memory)."""


def _cache_dirs(module: Path) -> list:
    """Where numba keeps a module's cache, in the order it looks.

    NUMBA_CACHE_DIR alone when it is set, else beside the module (``__pycache__``) and, where that
    is not writable, the user's cache.
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return [Path(os.environ["NUMBA_CACHE_DIR"])]
    return [module.parent / "__pycache__", Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "numba"]


def kernels_cached(modules=KERNEL_MODULES, package: Path = _PACKAGE) -> bool:
    """Whether numba's cache holds an index, newer than the source, for every module of ``modules``.

    ``modules``: paths relative to the package, default :data:`KERNEL_MODULES` (an audit's).

    Reads file names and times only: no numba import, no compilation. A module edited after its
    cache was written counts as not cached (numba recompiles it).
    """
    for rel in modules:
        source = package / rel
        if not source.is_file():
            continue
        stamp = source.stat().st_mtime
        fresh = False
        for directory in _cache_dirs(source):
            pattern = f"{source.stem}.*.nbi"
            found = directory.glob(pattern) if directory.name == "__pycache__" else directory.rglob(pattern)
            if any(f.stat().st_mtime >= stamp for f in found):
                fresh = True
                break
        if not fresh:
            return False
    return True


class CompileNotice:
    """Context manager around an audit: the compile notice before, the measured compile time after.

    Parameters
    ----------
    enabled : bool
        False (``--quiet``): say nothing.
    stream : file, optional
        Default: stderr.
    modules : sequence of str
        The kernel modules the command runs (:func:`kernels_cached`).
    """

    def __init__(self, enabled: bool = True, stream=None, modules=KERNEL_MODULES):
        self.enabled, self.stream, self.modules = enabled, stream, tuple(modules)
        self.compiled_s, self.announced = 0.0, False
        self._timer = None

    def _say(self, text: str) -> None:
        print(f"snapcheck: {text}", file=self.stream if self.stream is not None else sys.stderr, flush=True)

    def __enter__(self):
        if not self.enabled:
            return self
        if not kernels_cached(self.modules):
            self._say(f"compiling snapcheck's numerical kernels once (about {COMPILE_ESTIMATE_S} s on 2 cores); "
                      "later runs load them from numba's cache")
            self.announced = True
        try:
            from numba.core import event  # the command line's lazy start: numba loads with the first command
        except ImportError:
            return self
        self._event = event
        self._timer = event.TimingListener()
        event.register("numba:compile", self._timer)
        self._t0 = time.perf_counter()
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if self._timer is None:
            return False
        self._event.unregister("numba:compile", self._timer)
        if self._timer.done:
            self.compiled_s = float(self._timer.duration)
        if exc_type is None and self.compiled_s >= 1.0:
            how = "" if self.announced else " (the cache did not hold them for this machine)"
            self._say(f"compiled the kernels in {self.compiled_s:.0f} s{how}; they are cached for later runs")
        return False


def small_for_dask(snaps) -> str | None:
    """A note for ``--dask`` when every snapshot has fewer than :data:`DASK_WORTH_GAS` gas particles, else None."""
    counts = []
    for snap in snaps:
        try:
            counts.append(int(snap.particle_counts.get("gas", 0)))
        except (AttributeError, TypeError, ValueError):
            return None
    if not counts or max(counts) >= DASK_WORTH_GAS:
        return None
    return (f"the largest snapshot has {max(counts):,} gas particles: the in-memory audit (without --dask) would "
            "finish sooner; a cluster pays from a few million particles, or when a snapshot does not fit in memory")
