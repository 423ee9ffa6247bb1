"""Benchmark: a whole audit of a 1e6-gas-particle snapshot with 1e5 stars, time per stage.

The target (issue 7) is under 2 minutes on 2 cores for the audit itself (reading, density
recomputation with h_min -> 0, criteria, FoF on stars, star map) and the report.

Memory: the peak resident set size of the process during the audit call (Linux's VmHWM, reset just
before the call) minus its resident set size just before it (the process floor: Python, the
libraries, numba's kernels loaded by a warm-up audit of a small snapshot, and the snapshot itself),
printed in MB and in bytes per gas particle (target of issue 28: at most 150 B at 1e7 gas).

The snapshot is built in memory (a rotating exponential disc of gas and stars with dense gas
clumps below h_min and star clumps; the builder is ``clumpy_disc_snapshot`` in
tests/snapcheck_testing/fakes.py). Its "stored" densities are computed with h_min = 77.5 pc, as the
simulation would have; that set-up is timed separately and is not part of the audit.

Run::

    python benchmarks/bench_audit.py                 # 1e6 gas, 1e5 stars, all cores
    python benchmarks/bench_audit.py --gas 2e5 --stars 2e4 --workers 2 --report /tmp/bench_report
    python benchmarks/bench_audit.py --gas 1e7 --stars 1e6 --workers 2   # the memory target's size
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gas", type=float, default=1e6, help="gas particles (default 1e6)")
    parser.add_argument("--stars", type=float, default=1e5, help="star particles (default 1e5)")
    parser.add_argument("--workers", type=int, default=None, help="threads (default: all cores)")
    parser.add_argument("--quick", action="store_true", help="recompute only the particles at h_min")
    parser.add_argument("--report", default=None, help="also write the report to this directory and time it")
    parser.add_argument("--via-file", default=None, metavar="FILE",
                        help="write the snapshot with snapcheck.io.write.write_swift to FILE and audit the file "
                        "(times reading from disk too)")
    args = parser.parse_args(argv)

    from snapcheck_testing.fakes import clumpy_disc_snapshot

    import snapcheck
    from snapcheck.scale.memory import reset_peak_memory

    n_gas, n_stars = int(args.gas), int(args.stars)
    print(f"snapcheck {snapcheck.__version__}; {os.cpu_count()} cores visible; workers = {args.workers}")
    t0 = time.perf_counter()
    snap = clumpy_disc_snapshot(n_gas=n_gas, n_stars=n_stars, n_gas_clumps=max(1, n_gas // 2000),
                                n_star_clumps=max(1, n_stars // 2000), workers=args.workers)
    print(f"set-up (stored densities with h_min = 77.5 pc, not part of the audit): {time.perf_counter() - t0:.1f} s")

    if args.via_file:
        snap = _write(snap, args.via_file)
    small = clumpy_disc_snapshot(n_gas=4000, n_stars=400, n_gas_clumps=2, n_star_clumps=1, workers=args.workers)
    snapcheck.audit(small, workers=args.workers, quick=args.quick)  # loads numba's kernels: not in the floor's growth
    del small
    gc.collect()
    floor = _rss("VmRSS")
    reset = reset_peak_memory()
    t0 = time.perf_counter()
    result = snapcheck.audit(snap, workers=args.workers, quick=args.quick)
    total = time.perf_counter() - t0
    peak = _rss("VmHWM") - floor if reset else float("nan")
    s = result.snapshots[0]
    print(f"audit of {n_gas:.3g} gas + {n_stars:.3g} stars: {total:.1f} s")
    for stage, seconds in s.timings.items():
        print(f"  {stage:10s} {seconds:8.2f} s")
    extra = 0.0
    if args.report:
        t1 = time.perf_counter()
        result.write_report(args.report)
        extra = time.perf_counter() - t1
        print(f"  {'report':10s} {extra:8.2f} s  ({args.report})")
    print(f"total {total + extra:.1f} s (target < 120 s on 2 cores)")
    print(f"memory: peak {peak / 2**20:.0f} MB above the process floor of {floor / 2**20:.0f} MB during the audit call, "
          f"{peak / n_gas:.0f} B per gas particle (target <= 150 B at 1e7 gas)")
    print(f"zone mass stored {s.gas.zone_mass_Msun('stored'):.3g} Msun, recomputed {s.gas.zone_mass_Msun('recomputed'):.3g} Msun; "
          f"clumps {s.clumps.counts}")
    print(f"verdict: {s.verdict.sentence}")
    return 0


def _rss(field: str) -> float:
    """A memory line of /proc/self/status in bytes (VmRSS: now; VmHWM: peak since the last reset)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return float(line.split()[1]) * 1024
    return float("nan")


def _write(snap, path):
    """Write the in-memory snapshot as a SWIFT-like file (h_min via SPH:h_min_ratio) and open it."""
    import unyt

    import snapcheck
    from snapcheck.io.write import write_swift

    t0 = time.perf_counter()
    res = snap.resolution
    ratio = float(res.h_min.to_value("pc")) * res.gamma_k / (3.0 * float(res.softening.to_value("pc")))
    g, s = snap.gas, snap.stars
    gas = {k: getattr(g, k) for k in ("coordinates", "velocities", "masses", "densities", "smoothing_lengths",
                                      "temperatures")}
    stars = {k: getattr(s, k) for k in ("coordinates", "velocities", "masses", "birth_times")}
    write_swift(path, boxsize=100 * unyt.kpc, time=snap.time, gas=gas, stars=stars, softening=res.softening,
                h_min_ratio=ratio, hydrogen_mass_fraction=0.74)
    print(f"wrote {path} in {time.perf_counter() - t0:.1f} s (not part of the audit)")
    return snapcheck.open(path)


if __name__ == "__main__":
    sys.exit(main())
