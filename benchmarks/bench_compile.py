"""Benchmark numba's first-use compilation: a fixture audit with an empty cache, then warm.

Each run is a fresh process with ``NUMBA_CACHE_DIR`` pointing at a new empty directory: first an
audit that compiles every kernel it needs (cold), then ``--repeat`` audits that load them from that
cache (warm). Two ways of running the audit, both measured by default:

* ``cli``: ``snapcheck audit FIXTURE -o DIR``, as a user runs it. On a cold cache the command line
  compiles the kernel families on every core at once (:mod:`snapcheck.pipeline.precompile`) before
  the audit; the wall time of the whole command is measured.
* ``library``: ``sc.audit(sc.open(FIXTURE))`` in Python, which compiles on first use, one kernel at a
  time. For this cold run it lists each compiled function with its compile time exclusive of the
  functions it calls (numba's ``numba:compile`` events) and their total.

``--families`` instead times each kernel family alone (cold, one process each), the figures of
:data:`snapcheck.kernel_families.FAMILY_SECONDS`. The target of issue 28: the cold audit within
15 s of a warm one.

Run::

    python benchmarks/bench_compile.py                                    # coldbox_hmin_large
    python benchmarks/bench_compile.py fixtures/swift/clumps_stars_gas_0002.hdf5 --top 15
    python benchmarks/bench_compile.py --families
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _child(path: str, top: int) -> dict:
    from numba.core import event

    records = []

    class Compiles(event.Listener):
        def __init__(self):
            self.stack = []

        def on_start(self, ev):
            self.stack.append([time.perf_counter(), 0.0])

        def on_end(self, ev):
            t0, inner = self.stack.pop()
            dt = time.perf_counter() - t0
            if self.stack:
                self.stack[-1][1] += dt
            fn = getattr((ev.data or {}).get("dispatcher"), "py_func", None)
            records.append((f"{fn.__module__}.{fn.__qualname__}" if fn else "?", dt - inner))

    event.register("numba:compile", Compiles())
    import snapcheck as sc
    import snapcheck.pipeline  # noqa: F401 - every stage's module, so that every kernel is registered
    from snapcheck.cli.notices import kernels_cached
    from snapcheck.kernel_families import audit_families, modules_of

    families = audit_families([snap := sc.open(path)])
    before = kernels_cached(modules_of(families))
    t0, c0 = time.perf_counter(), time.process_time()
    result = sc.audit(snap)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    by_name = collections.defaultdict(float)
    for name, seconds in records:
        by_name[name] += seconds
    return {"wall": wall, "cpu": cpu, "cached_before": before, "cached_after": kernels_cached(modules_of(families)),
            "stages": {k: round(v, 2) for k, v in result.snapshots[0].timings.items()},
            "compiles": len(records), "compile_s": sum(s for _, s in records),
            "top": sorted(by_name.items(), key=lambda kv: -kv[1])[:top]}


def _run(path: str, cache: str, top: int) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    out = subprocess.run([sys.executable, __file__, "--child", path, "--top", str(top)], env=env, cwd=ROOT,
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _run_cli(path: str, cache: str) -> float:
    """Wall time [s] of ``snapcheck audit path -o <new dir>`` with numba's cache in ``cache``."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "snapcheck", "audit", path, "-o", os.path.join(out, "report")], env=env,
                       cwd=ROOT, capture_output=True, text=True, check=True)
        return time.perf_counter() - t0


def _families() -> None:
    from snapcheck.kernel_families import FAMILY_MODULES, FAMILY_SECONDS

    code = ("import time; from snapcheck.pipeline.precompile import compile_families as c; "
            "t = time.perf_counter(); c([{f!r}]); print(time.perf_counter() - t)")
    print("family   compile alone, s   (kernel_families.FAMILY_SECONDS)")
    for family in FAMILY_MODULES:
        with tempfile.TemporaryDirectory() as cache:
            out = subprocess.run([sys.executable, "-c", code.format(f=family)], env=dict(os.environ, NUMBA_CACHE_DIR=cache),
                                 cwd=ROOT, capture_output=True, text=True, check=True)
        print(f"{family:8s} {float(out.stdout.split()[-1]):8.2f}            ({FAMILY_SECONDS[family]})")


def _load() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("fixture", nargs="?", default="fixtures/swift/coldbox_hmin_large_0004.hdf5")
    ap.add_argument("--repeat", type=int, default=2, help="warm audits after the cold one (default 2)")
    ap.add_argument("--top", type=int, default=10, help="functions listed by compile time (default 10)")
    ap.add_argument("--modes", nargs="+", choices=("cli", "library"), default=["cli", "library"],
                    help="how the audit is run (default: both)")
    ap.add_argument("--families", action="store_true", help="time each kernel family alone instead")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(_child(args.fixture, args.top)))
        return 0
    if args.families:
        _families()
        return 0
    print(f"{args.fixture}; {os.cpu_count()} cores; load {_load()}")
    if "cli" in args.modes:
        with tempfile.TemporaryDirectory() as cache:
            cold = _run_cli(args.fixture, cache)
            warm = [_run_cli(args.fixture, cache) for _ in range(args.repeat)]
        w = statistics.median(warm)
        print(f"cli: snapcheck audit -o DIR: cold {cold:.1f} s, warm {', '.join(f'{x:.1f}' for x in warm)} s; "
              f"cold - warm {cold - w:.1f} s (target <= 15 s); load now {_load()}")
    if "library" in args.modes:
        with tempfile.TemporaryDirectory() as cache:
            cold = _run(args.fixture, cache, args.top)
            warm = [_run(args.fixture, cache, args.top) for _ in range(args.repeat)]
        print(f"library: sc.audit, cold: {cold['wall']:.1f} s (cpu {cold['cpu']:.1f} s), {cold['compiles']} functions "
              f"compiled in {cold['compile_s']:.1f} s; kernels_cached() {cold['cached_before']} before, "
              f"{cold['cached_after']} after; stages {cold['stages']}")
        for name, seconds in cold["top"]:
            print(f"  {seconds:6.2f} s  {name}")
        w = statistics.median(r["wall"] for r in warm)
        walls = ", ".join(f"{r['wall']:.1f}" for r in warm)
        cpus = ", ".join(f"{r['cpu']:.1f}" for r in warm)
        print(f"library warm: {walls} s (cpu {cpus} s); stages {warm[0]['stages']}")
        cpu_gap = cold["cpu"] - statistics.median(r["cpu"] for r in warm)
        print(f"library cold - warm (median): {cold['wall'] - w:.1f} s; cpu {cpu_gap:.1f} s; load now {_load()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
