"""What the command line tells the user about the run itself: the one-time compile, a cluster too big.

* :func:`kernels_cached`: whether numba's on-disk cache already holds snapcheck's compiled
  kernels, read from the cache's index files next to the kernel modules (nothing is imported or
  compiled). A first run on a machine compiles them once (12-15 s on 2 cores, 15-20 s on one);
  later runs load them in well under a second.
* :class:`CompileNotice`: says so before the audit starts when the cache is cold, compiles the
  kernel families the run needs on every core at once (:mod:`snapcheck.pipeline.precompile`),
  and says at the end how long compiling took (numba's ``numba:compile`` event). It also speaks
  up when numba compiled although the cache looked warm (a cache written for another CPU or
  numba version).
* :func:`small_for_dask`: a note when a snapshot is small enough that the in-memory audit
  would finish before a cluster has started.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import os
import pickle
import sys
import time
from pathlib import Path

from ..kernel_families import AUDIT_FAMILIES, FAMILY_MODULES, FAMILY_SECONDS, SYNTH_MODULES, SYNTH_SECONDS, modules_of

__all__ = ["kernels_cached", "CompileNotice", "compile_estimate", "small_for_dask", "KERNEL_MODULES", "SYNTH_MODULES",
           "COMPILE_ESTIMATE_S", "DASK_WORTH_GAS"]

_PACKAGE = Path(__file__).resolve().parents[1]
KERNEL_MODULES = modules_of(FAMILY_MODULES)
"""The modules of the numba kernels an audit may run (density solve, tree, exact sums, FoF, the
chunked path's ghost layers), relative to the package: every family of
:mod:`snapcheck.kernel_families`. The minimum image of :mod:`snapcheck.geometry` is inlined into
the solver's and tree's kernels and cached with them."""
COMPILE_ESTIMATE_S = 20
"""Measured cold-cache compile of an audit's kernels on one core of the 2-core development machine
[s]: 15 s for the density kernels (the first audit of the 32k-particle SWIFT fixture) and about 4-7 s
more for the FoF kernels of a snapshot with formed stars (docs/density.md, sec. 8). On several
cores :func:`snapcheck.pipeline.precompile.precompile` shares them out (:func:`compile_estimate`)."""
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
    """Whether numba's cache holds an index for the current source of every module of ``modules``.

    ``modules``: paths relative to the package, default :data:`KERNEL_MODULES` (every family's).

    Reads the cache's index files only: no numba import, no compilation. An index is for this
    source when it was written by the installed numba and stamps the source's SHA-256 (as numba
    0.68 stamps each index) or, for an older numba's time stamp, is newer than the
    source. A module edited since its cache was written therefore counts as not cached (numba
    recompiles it), one touched but unchanged (a checkout, a revert) as cached, as numba sees them.
    """
    for rel in modules:
        source = package / rel
        if not source.is_file():
            continue
        digest = hashlib.sha256(source.read_bytes()).digest()
        stamp = source.stat().st_mtime
        fresh = False
        for directory in _cache_dirs(source):
            pattern = f"{source.stem}.*.nbi"
            found = directory.glob(pattern) if directory.name == "__pycache__" else directory.rglob(pattern)
            if any(_index_is_for(f, digest, stamp) for f in found):
                fresh = True
                break
        if not fresh:
            return False
    return True


def _index_is_for(index: Path, digest: bytes, source_mtime: float) -> bool:
    """Whether numba's cache index file ``index`` was written by this numba for a source of SHA-256 ``digest``."""
    try:
        with open(index, "rb") as f:
            version = pickle.load(f)  # numba's version, a string: the rest needs numba to unpickle
            data = f.read()
    except (OSError, pickle.UnpicklingError, EOFError, ValueError):
        return False
    if version != _numba_version():
        return False
    return digest in data or index.stat().st_mtime >= source_mtime


@functools.lru_cache(maxsize=1)
def _numba_version():
    try:
        return importlib.metadata.version("numba")
    except importlib.metadata.PackageNotFoundError:
        return None


def compile_estimate(families, processes: int) -> float:
    """About how long compiling ``families`` takes on ``processes`` cores [s]: the largest share, plus a start."""
    from ..pipeline.precompile import split  # the command line's lazy start: numba and the kernels load here

    groups = split(families, processes)
    return max((sum(FAMILY_SECONDS[f] for f in g) for g in groups), default=0.0) + (1.5 if len(groups) > 1 else 0.0)


class CompileNotice:
    """Context manager around an audit: the compile notice and the compile on every core before, the time after.

    When numba's cache does not hold the kernels of ``families`` (:func:`kernels_cached`), it says
    so once, compiles them on up to ``processes`` processes at once
    (:func:`snapcheck.pipeline.precompile.precompile`), and at the end says how long compiling
    took. It also speaks up when numba compiled although the cache looked warm (a cache written
    for another CPU or numba version).

    Parameters
    ----------
    enabled : bool
        False (``--quiet``): say nothing (the kernels are still compiled on every core).
    stream : file, optional
        Default: stderr.
    families : sequence of str
        The kernel families the command runs (:mod:`snapcheck.kernel_families`).
    extra_modules : sequence of str
        Further kernel modules the command compiles itself (the demo's integrator).
    processes : int, optional
        Processes to compile on (default: the number of cores).
    compile_ahead : bool
        False: only say and measure; the kernels compile on first use in the run itself.
    """

    def __init__(self, enabled: bool = True, stream=None, families=AUDIT_FAMILIES, extra_modules=(),
                 processes: int | None = None, compile_ahead: bool = True):
        self.enabled, self.stream, self.compile_ahead = enabled, stream, compile_ahead
        self.families, self.processes = tuple(families), (os.cpu_count() or 1) if processes is None else int(processes)
        self.extra_modules = tuple(extra_modules)
        self.modules = modules_of(self.families) + self.extra_modules
        self.compiled_s, self.announced = 0.0, False
        self._timer = None

    def _say(self, text: str) -> None:
        if self.enabled:
            print(f"snapcheck: {text}", file=self.stream if self.stream is not None else sys.stderr, flush=True)

    def __enter__(self):
        cold = [f for f in self.families if not kernels_cached(FAMILY_MODULES[f])]
        # ahead only when the cold families can share the cores; a single one compiles on first use
        ahead = self.compile_ahead and len(cold) > 1 and self.processes > 1
        if not kernels_cached(self.modules):
            processes = self.processes if ahead else 1
            cores = f", on {processes} cores" if ahead else ""
            extra = SYNTH_SECONDS if self.extra_modules and not kernels_cached(self.extra_modules) else 0.0
            self._say(f"compiling snapcheck's numerical kernels once{cores} (about "
                      f"{max(compile_estimate(cold, processes) + extra, 1.0):.0f} s); later runs load them from "
                      "numba's cache")
            self.announced = True
        try:
            from numba.core import event  # the command line's lazy start: numba loads with the first command
        except ImportError:
            return self
        self._event = event
        self._timer = event.TimingListener()
        event.register("numba:compile", self._timer)
        self._t0 = time.perf_counter()
        self._precompile_s = 0.0
        if ahead:
            from ..pipeline.precompile import precompile

            precompile(cold, self.processes)
            self._precompile_s = time.perf_counter() - self._t0
        self._compiled_before = self._compile_time()
        return self

    def _compile_time(self) -> float:
        try:
            return float(self._timer.duration) if self._timer.done else 0.0
        except (AttributeError, RuntimeError):
            return 0.0

    def __exit__(self, exc_type, exc, tb) -> bool:
        if self._timer is None:
            return False
        self._event.unregister("numba:compile", self._timer)
        later = max(self._compile_time() - self._compiled_before, 0.0)
        self.compiled_s = self._precompile_s + later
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
