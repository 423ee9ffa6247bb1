"""Benchmark snapcheck's SPH density solve against a plain cKDTree solve and pynbody's C++ SPH.

For N clumpy gas particles (a uniform medium plus truncated Plummer clumps: kernel densities
over ~6 orders of magnitude) it runs, in one process and interleaved, with medians over repeats:

* ``snapcheck``: :func:`snapcheck.sph.density` (numba kd-tree, SWIFT's h-rho relation, Wendland C2,
  eta = 1.2348, i.e. 57.27 neighbours) from no guess (from scratch);
* ``snapcheck_clamped``: the same, started from the smoothing lengths a run with a minimum smoothing
  length stores: max(h, h_min), with h_min the 57th percentile of the true h (57 % of the particles
  clamped, as in the 1e6 galaxy of issue 16 with h_min = 77.5 pc; the true h many times smaller
  in the clumps);
* ``snapcheck_x30``: started from 30 times the true h everywhere;
* ``ckdtree``: scipy's cKDTree, a k = 64 neighbour query in blocks of 65,536 particles and a
  vectorised SWIFT-style bisection of the same relation on those 64 distances (what one writes
  first; particles whose root lies beyond the 64th neighbour are left as they are);
* ``pynbody``: pynbody's C++ tree, ``f["rho"]`` with the Wendland C2 kernel and 58 neighbours
  (its k-nearest-neighbour h, not SWIFT's relation: the numbers differ, the work is comparable).

With ``--galaxy gas_1000000.npy`` (from ``../shared/bench/gen_data.py``) the particles are instead
N / 1e6 copies of that galaxy side by side (:func:`galaxy_particles`), so that the time per particle
can be compared between 1e6 and 1e7 on one density distribution.

Peak memory is measured separately, each method in a fresh subprocess (the RSS increase during
the call, and the process's peak RSS, VmHWM, including Python, numba and the positions; not
``ru_maxrss``, which Linux carries over from the parent across exec), since freed memory stays in
a process and would be re-used by the next method. In-process RSS increases (sampled every 5 ms)
are printed as well. Needs the ``bench`` extra (``pip install -e .[bench]``); pynbody is skipped
if it is missing.

Usage::

    python benchmarks/bench_density.py                  # 1e5 and 1e6 particles, 3 repeats, 2 threads
    python benchmarks/bench_density.py -n 1e5 -r 5 --workers 2 --json out.json
    python benchmarks/bench_density.py -n 1e6 1e7 -r 2 --methods snapcheck snapcheck_clamped snapcheck_x30 pynbody
    python benchmarks/bench_density.py -n 1e6 1e7 -r 1 --methods snapcheck pynbody \
        --galaxy bench_data/gas_1000000.npy      # 1 and 10 copies of the gen_data.py galaxy
    python benchmarks/bench_density.py -n 1e6 --split   # CPU time of the solve's parts, one thread

Run it with ``PYTHONPATH=.`` from the checkout to measure the working tree (otherwise Python imports
whichever snapcheck is installed). For every method and N it prints the median wall and CPU time (CPU time, summed over threads, is
less sensitive to other jobs on a shared machine), the time per particle, the peak memory of the call
(MB and bytes per particle, fresh process) and the ratio to pynbody; for the starting-h cases also
the ratio to the from-scratch time (target: within 1.2x). The true h of the starting cases comes
from one untimed from-scratch solve.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import threading
import time

import numpy as np

BOX_PC = 10_000.0
PARTICLE_MASS_MSUN = 1e4
GALAXY_BOX_PC = 100_000.0  # the gen_data.py galaxy, shifted by +50 kpc into a 100 kpc periodic box
SETUP = {"box": np.full(3, BOX_PC), "mass": PARTICLE_MASS_MSUN}
"""Box sides (pc) and particle mass (Msun) of the data set being measured (set by :func:`particles`)."""


def clumpy_particles(n: int, seed: int = 42) -> np.ndarray:
    """Positions (pc, shape (n, 3)) of a clumpy gas in a periodic box of 10 kpc.

    Half of the particles are uniform; the rest sit in clumps of ~1,000 particles with Plummer
    profiles of scale radius 10-100 pc (log-uniform), truncated at 10 scale radii.
    """
    rng = np.random.default_rng(seed)
    n_bg = n // 2
    parts = [rng.uniform(0.0, BOX_PC, (n_bg, 3))]
    n_clumps = max(1, (n - n_bg) // 1000)
    sizes = rng.multinomial(n - n_bg, np.full(n_clumps, 1.0 / n_clumps))
    for size in sizes:
        centre = rng.uniform(0.0, BOX_PC, 3)
        a = 10.0 ** rng.uniform(1.0, 2.0)
        u = rng.uniform(0.0, 1.0, size) * (1.0 - 1e-9)
        r = np.minimum(a / np.sqrt(u ** (-2.0 / 3.0) - 1.0), 10.0 * a)
        v = rng.normal(size=(size, 3))
        v /= np.linalg.norm(v, axis=1)[:, None]
        parts.append(centre + v * r[:, None])
    pos = np.concatenate(parts) % BOX_PC
    pos[pos >= BOX_PC] = 0.0
    return pos


def galaxy_particles(n: int, path: str) -> np.ndarray:
    """Positions (pc) of ``n // N0`` copies of the gen_data.py galaxy ``path`` (N0 particles, kpc).

    Each copy is shifted by +50 kpc into its own 100 kpc cell, the cells in a row along x; the box
    is then ``(100 k, 100, 100)`` kpc, so every particle has the same neighbours as in the single
    galaxy in a 100 kpc periodic box: the density distribution does not change with ``n``.
    """
    gal = np.load(path)[:, :3] * 1e3 + 0.5 * GALAXY_BOX_PC
    tiles, rest = divmod(n, len(gal))
    if rest or tiles < 1:
        raise SystemExit(f"--galaxy: N must be a multiple of the file's {len(gal)} particles, not {n}")
    pos = np.concatenate([gal + [k * GALAXY_BOX_PC, 0.0, 0.0] for k in range(tiles)])
    SETUP.update(box=np.array([tiles * GALAXY_BOX_PC, GALAXY_BOX_PC, GALAXY_BOX_PC]),
                 mass=float(np.load(path, mmap_mode="r")[0, 3]))
    return np.ascontiguousarray(pos % SETUP["box"])


def particles(n: int, galaxy: str | None = None) -> np.ndarray:
    """The benchmark positions (pc): :func:`clumpy_particles`, or tiled copies of a galaxy file."""
    if galaxy:
        return galaxy_particles(n, galaxy)
    SETUP.update(box=np.full(3, BOX_PC), mass=PARTICLE_MASS_MSUN)
    return clumpy_particles(n)


class PeakRSS:
    """Context manager sampling the resident set size; ``.peak_mb`` is the increase over the start."""

    def __init__(self, interval: float = 0.005):
        import psutil

        self._proc = psutil.Process()
        self._interval = interval
        self.peak_mb = float("nan")

    def __enter__(self):
        self._start = self._proc.memory_info().rss
        self._peak = self._start
        self._stop = False
        self._thread = threading.Thread(target=self._sample, daemon=True)
        self._thread.start()
        return self

    def _sample(self):
        while not self._stop:
            self._peak = max(self._peak, self._proc.memory_info().rss)
            time.sleep(self._interval)

    def __exit__(self, *exc):
        self._stop = True
        self._thread.join()
        self._peak = max(self._peak, self._proc.memory_info().rss)
        self.peak_mb = (self._peak - self._start) / 2**20
        return False


CLAMPED_PERCENTILE = 57.0  # h_min at this percentile of the true h: that fraction of particles clamped
TOO_LARGE = 30.0  # the "30x too large" starting case

_STARTS: dict = {}


def prepare(method: str, pos, workers) -> None:
    """Compute (untimed) the starting smoothing lengths that ``method`` needs, in pc."""
    if method not in ("snapcheck_clamped", "snapcheck_x30") or _STARTS.get("n") == len(pos):
        return
    import unyt

    from snapcheck.sph import density

    h = density(pos * unyt.pc, SETUP["mass"] * unyt.Msun, boxsize=SETUP["box"] * unyt.pc,
                workers=workers).smoothing_lengths.d
    h_min = float(np.percentile(h, CLAMPED_PERCENTILE))
    _STARTS.update(n=len(pos), snapcheck_clamped=np.maximum(h, h_min), snapcheck_x30=TOO_LARGE * h, h_min=h_min)


def _snapcheck(pos, workers, h_guess=None):
    import unyt

    from snapcheck.sph import density

    # the inputs as a snapshot's columns are (unyt arrays over the numbers, no copy): ``pos * unyt.pc``
    # would put a copy of the positions, 24 B per particle, inside the measured call
    d = density(unyt.unyt_array(pos, "pc"), SETUP["mass"] * unyt.Msun, boxsize=SETUP["box"] * unyt.pc,
                workers=workers, h_guess=None if h_guess is None else unyt.unyt_array(h_guess, "pc"))
    return d.densities.d


def run_snapcheck(pos, workers):
    return _snapcheck(pos, workers)


def run_snapcheck_clamped(pos, workers):
    prepare("snapcheck_clamped", pos, workers)
    return _snapcheck(pos, workers, _STARTS["snapcheck_clamped"])


def run_snapcheck_x30(pos, workers):
    prepare("snapcheck_x30", pos, workers)
    return _snapcheck(pos, workers, _STARTS["snapcheck_x30"])


def run_ckdtree(pos, workers, k=64, block=65_536):
    """Plain cKDTree: k-NN query in blocks, then a vectorised bisection of SWIFT's relation."""
    from scipy.spatial import cKDTree

    from snapcheck.sph import get_kernel

    kern = get_kernel("wendland_c2")
    target = (kern.gamma_k * 1.2348) ** 3 / kern.norm  # sum_j f(r_j / H) at the root
    tree = cKDTree(pos, boxsize=SETUP["box"])
    rho = np.empty(len(pos))
    for a in range(0, len(pos), block):
        r, _ = tree.query(pos[a:a + block], k=k, workers=workers)
        lo = np.zeros(len(r))
        hi = r[:, -1].copy()
        for _ in range(25):  # bisection to 3e-8 of the bracket
            H = 0.5 * (lo + hi)
            g = kern.shape(np.minimum(r / H[:, None], 1.0)).sum(axis=1)
            low = g < target
            lo = np.where(low, H, lo)
            hi = np.where(low, hi, H)
        H = 0.5 * (lo + hi)
        rho[a:a + block] = kern.norm * SETUP["mass"] * kern.shape(np.minimum(r / H[:, None], 1.0)).sum(axis=1) / H**3
    return rho


def run_pynbody(pos, workers):
    import pynbody

    pynbody.config["sph"]["smooth-particles"] = 58
    pynbody.config["sph"]["kernel"] = "WendlandC2"
    pynbody.config["number_of_threads"] = workers
    f = pynbody.new(gas=len(pos))
    f["pos"] = pynbody.array.SimArray(pos, "pc")
    f["mass"] = pynbody.array.SimArray(np.full(len(pos), SETUP["mass"]), "Msol")
    # pynbody's box is a cube: its side is the longest one (tiled galaxies: the same neighbours but
    # for the outermost halo particles, whose periodic images lie farther away)
    f.properties["boxsize"] = pynbody.units.Unit(f"{float(np.max(SETUP['box']))} pc")
    return np.asarray(f["rho"].in_units("Msol pc^-3"))


METHODS = {"snapcheck": run_snapcheck, "snapcheck_clamped": run_snapcheck_clamped, "snapcheck_x30": run_snapcheck_x30,
           "ckdtree": run_ckdtree, "pynbody": run_pynbody}
DEFAULT_METHODS = ["snapcheck", "snapcheck_clamped", "snapcheck_x30", "ckdtree", "pynbody"]


def time_split(pos) -> dict:
    """CPU seconds of the density step's parts, one thread, SWIFT definition, from scratch.

    The solve is timed whole, then re-enacted in parts with the final supports H of that solve:
    the group walks alone (one leaf walk per group of :func:`snapcheck.sph._tree.group_nodes`,
    radius 1.15 max H of the group), the walks plus one ball filter per particle (radius 1.1 H),
    and on top the kernel sums a particle needs (the bracket check, one per Newton step, the
    final density and neighbour number). What is left of the whole solve is the bookkeeping and
    the re-filtering of particles whose first ball was too small.
    """
    import numba
    import unyt

    from snapcheck.sph import _density, _solve, density, get_kernel
    from snapcheck.sph._kernel_core import kernel_sum, mass_and_count_sums
    from snapcheck.sph._tree import LEAF_ROWS, build_tree, gather_leaves_growing, group_nodes

    @numba.njit
    def parts(gs, tpos, tmass, start, end, left, lo, hi, box, H, iters, filt, sums):
        lb = np.empty((LEAF_ROWS, 512))
        lr = np.empty((512, 3), np.int64)
        sel = np.empty(512, np.int64)
        br = np.empty(4096)
        bm = np.empty(4096)
        zero = np.zeros(tpos.shape[0])
        tg = np.arange(tpos.shape[0])
        acc = 0.0
        for g in range(gs.shape[0] - 1):
            a, b = gs[g], gs[g + 1]
            cx, cy, cz, wx, wy, wz, _ = _solve._group_box(a, b, tg, tpos, zero, 1.0, 1.0, 0.0, np.inf)
            Rg = 1.15 * H[a:b].max()
            nl, total, lb, lr = gather_leaves_growing(cx, cy, cz, wx, wy, wz, Rg, start, end, left, lo, hi, True,
                                                      box, lb, lr)
            if br.shape[0] < total:
                br = np.empty(2 * total)
                bm = np.empty(2 * total)
            if sel.shape[0] < nl:
                sel = np.empty(lb.shape[1], np.int64)
            for i in range(a, b) if filt else range(0):
                R = 1.1 * H[i]
                c = _solve._ball_from_leaves(nl, lb, lr, tpos, tmass, cx, cy, cz, tpos[i, 0] - cx, tpos[i, 1] - cy,
                                             tpos[i, 2] - cz, R * R, True, box, br, bm, sel)
                for _ in range(1 + iters[i] if sums else 0):
                    acc += kernel_sum(c, br, bm, 1.0 / H[i], 0, False)[0]
                if sums:
                    acc += mass_and_count_sums(c, br, bm, 1.0 / H[i], 0)[0]
        return acc

    kern = get_kernel("wendland_c2")
    n_ngb = 4.0 * np.pi / 3.0 * (kern.gamma_k * 1.2348) ** 3
    box = np.ascontiguousarray(SETUP["box"], dtype=np.float64)
    d = density(pos * unyt.pc, SETUP["mass"] * unyt.Msun, boxsize=box * unyt.pc, workers=1)
    out = {}
    c0 = time.process_time()
    perm, start, end, left, lo, hi = build_tree(pos, _density._LEAFSIZE)
    out["tree build"] = time.process_time() - c0
    c0 = time.process_time()
    tpos = np.ascontiguousarray(pos[perm])
    tmass = np.full(len(pos), SETUP["mass"])
    nodes = group_nodes(start, end, left, _density._GROUP_MAX)
    gs = np.concatenate((start[nodes], [len(pos)])).astype(np.int64)
    gg = _solve.group_guesses(start, end, left, lo, hi, n_ngb)[nodes]
    out["tree order, groups, estimates"] = time.process_time() - c0
    H = np.ascontiguousarray(d.kernel_support.d[perm])
    iters = np.ascontiguousarray(d.iterations[perm])
    K = len(pos)
    res = [np.empty(K), np.empty(K), np.empty(K), np.zeros(K, np.uint8), np.zeros(K, np.uint8)]
    c0 = time.process_time()
    _solve.solve_groups(0, len(nodes), np.arange(K), gs, gg, tpos, tmass, start, end, left, lo, hi, True, box,
                        kern.kernel_id,
                        kern.norm, n_ngb, False, 0.0, np.inf, np.zeros(K), 1e-4, _solve.MAX_ITERATIONS,
                        _solve.GUESS_TRUST, *res)
    out["solve (whole)"] = time.process_time() - c0
    parts(gs[:3], tpos, tmass, start, end, left, lo, hi, box, H, iters, True, True)  # compile
    for name, filt, sums in (("walks", False, False), ("walks + 1 filter", True, False),
                             ("walks + 1 filter + kernel sums", True, True)):
        c0 = time.process_time()
        parts(gs, tpos, tmass, start, end, left, lo, hi, box, H, iters, filt, sums)
        out[name] = time.process_time() - c0
    out["groups"] = len(nodes)
    out["mean Newton steps"] = float(d.iterations.mean())
    return out


def memory_probe(method: str, n: int, workers: int, galaxy: str | None = None) -> tuple[float, float]:
    """Peak RSS increase during one call of ``method`` and the process's peak RSS, in MB, in a fresh process."""
    import subprocess

    code = (
        "import resource, sys; sys.path.insert(0, %r); import bench_density as b; import numpy, unyt, scipy.spatial; "
        "import snapcheck.sph; pos = b.particles(%d, %r); "
        "%s"
        "s = dict(b.SETUP); b.run_snapcheck(b.particles(2000), %d); b.SETUP.update(s); b.prepare(%r, pos, %d); "
        "m = b.PeakRSS(); m.__enter__(); b.METHODS[%r](pos, %d); m.__exit__(None, None, None); "
        "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')]; "
        "print(m.peak_mb, float(hwm[0].split()[1]) / 1024.0 if hwm else "
        "resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)"
    ) % (str(__import__("pathlib").Path(__file__).parent), n, galaxy,
         "import pynbody; " if method == "pynbody" else "", workers, method, workers, method, workers)
    out = subprocess.run([sys.executable, "-W", "ignore", "-c", code], capture_output=True, text=True, check=True)
    increase, peak = out.stdout.strip().splitlines()[-1].split()
    return float(increase), float(peak)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("-n", "--particles", type=float, nargs="+", default=[1e5, 1e6],
                        help="particle numbers (default: 1e5 1e6)")
    parser.add_argument("-r", "--repeats", type=int, default=3, help="repeats per method (default: 3)")
    parser.add_argument("--workers", type=int, default=2, help="threads for every method (default: 2)")
    parser.add_argument("--no-memory", action="store_true", help="skip the fresh-process memory probes")
    parser.add_argument("--methods", nargs="+", default=DEFAULT_METHODS, choices=list(METHODS),
                        help="methods to run (default: all)")
    parser.add_argument("--galaxy", metavar="GAS_NPY",
                        help="measure tiled copies of this gen_data.py galaxy (gas_1000000.npy of "
                             "../shared/bench/gen_data.py) instead of the clumpy box; N must be a multiple of its size")
    parser.add_argument("--split", action="store_true",
                        help="only print the CPU time of the density step's parts (one thread, from scratch)")
    parser.add_argument("--json", help="also write the results to this file")
    args = parser.parse_args(argv)

    methods = list(args.methods)
    if "pynbody" in methods:
        try:
            import pynbody  # noqa: F401
        except ImportError:
            print("pynbody is not installed (pip install -e .[bench]): skipped", file=sys.stderr)
            methods.remove("pynbody")
    # compile (or load from cache) the numba cores outside the timings
    run_snapcheck(particles(2000), args.workers)
    if args.split:
        for n_float in args.particles:
            pos = particles(int(n_float), args.galaxy)
            split = time_split(pos)
            print(f"N = {len(pos)}, {args.galaxy or 'clumpy box'}, load {open('/proc/loadavg').read().split()[0]}")
            for key, value in split.items():
                print(f"  {key:>32s}: {value:.2f}" + (" s (cpu, 1 thread)" if isinstance(value, float)
                                                      and key[0] != "m" else ""))
        return 0

    results = []
    for n_float in args.particles:
        n = int(n_float)
        pos = particles(n, args.galaxy)
        times = {m: [] for m in methods}
        cpus = {m: [] for m in methods}
        mems = {m: [] for m in methods}
        outputs = {}
        for m in methods:
            if m in METHODS and m.startswith("snapcheck_"):
                prepare(m, pos, args.workers)
        for rep in range(args.repeats):
            for m in methods:  # interleaved
                with PeakRSS() as mem:
                    c0 = time.process_time()
                    t0 = time.perf_counter()
                    outputs[m] = METHODS[m](pos, args.workers)
                    dt = time.perf_counter() - t0
                    cpus[m].append(time.process_time() - c0)
                times[m].append(dt)
                mems[m].append(mem.peak_mb)
                print(f"N={n:>8d} rep {rep} {m:>9s}: {dt:7.2f} s (cpu {cpus[m][-1]:7.2f} s), +{mem.peak_mb:7.1f} MB, "
                      f"load {open('/proc/loadavg').read().split()[0]}", file=sys.stderr)
        rho = outputs[methods[0]]
        row = {"N": n, "workers": args.workers, "repeats": args.repeats, "dataset": args.galaxy or "clumpy",
               "log10_density_range": float(np.log10(rho.max() / rho.min()))}
        for m in methods:
            row[m] = {"median_s": statistics.median(times[m]), "times_s": times[m],
                      "median_cpu_s": statistics.median(cpus[m]), "cpu_s": cpus[m],
                      "rss_increase_in_session_mb": max(mems[m]),
                      }
            if args.no_memory:
                row[m]["peak_increase_mb"] = row[m]["process_peak_rss_mb"] = float("nan")
                continue
            row[m]["peak_increase_mb"], row[m]["process_peak_rss_mb"] = memory_probe(m, n, args.workers, args.galaxy)
            print(f"N={n:>8d} {m:>9s}: memory +{row[m]['peak_increase_mb']:.1f} MB during the call, process peak "
                  f"{row[m]['process_peak_rss_mb']:.0f} MB (fresh process)", file=sys.stderr)
        if "snapcheck" in methods and "pynbody" in methods:
            row["ratio_snapcheck_over_pynbody"] = row["snapcheck"]["median_s"] / row["pynbody"]["median_s"]
            ratio = outputs["pynbody"] / outputs["snapcheck"]
            row["pynbody_over_snapcheck_density"] = {"median": float(np.median(ratio)),
                                                    "min": float(ratio.min()), "max": float(ratio.max())}
        for m in methods:
            row[m]["us_per_particle"] = row[m]["median_s"] / n * 1e6
            row[m]["peak_bytes_per_particle"] = row[m]["peak_increase_mb"] * 2**20 / n
            if "pynbody" in methods:
                row[m]["ratio_to_pynbody"] = row[m]["median_s"] / row["pynbody"]["median_s"]
                row[m]["cpu_ratio_to_pynbody"] = row[m]["median_cpu_s"] / row["pynbody"]["median_cpu_s"]
            if m.startswith("snapcheck_") and "snapcheck" in methods:
                row[m]["ratio_to_from_scratch"] = row[m]["median_s"] / row["snapcheck"]["median_s"]
        if "snapcheck" in methods and "ckdtree" in methods:
            row["ratio_snapcheck_over_ckdtree"] = row["snapcheck"]["median_s"] / row["ckdtree"]["median_s"]
        results.append(row)

    print(f"{'N':>9s} {'method':>18s} {'median s':>9s} {'cpu s':>8s} {'us/part':>8s} {'+MB call':>9s} {'B/part':>7s} "
          f"{'peak RSS MB':>12s} {'/pynbody':>9s} {'cpu/pyn':>8s} {'/scratch':>9s}")
    for row in results:
        for m in methods:
            r = row[m]
            print(f"{row['N']:>9d} {m:>18s} {r['median_s']:9.2f} {r['median_cpu_s']:8.2f} {r['us_per_particle']:8.2f} "
                  f"{r['peak_increase_mb']:9.1f} {r['peak_bytes_per_particle']:7.0f} {r['process_peak_rss_mb']:12.0f} "
                  f"{r.get('ratio_to_pynbody', float('nan')):9.2f} {r.get('cpu_ratio_to_pynbody', float('nan')):8.2f} "
                  f"{r.get('ratio_to_from_scratch', float('nan')):9.2f}")
        if "ratio_snapcheck_over_pynbody" in row:
            print(f"{'':>9s} snapcheck/pynbody = {row['ratio_snapcheck_over_pynbody']:.2f}; "
                  f"density range 10^{row['log10_density_range']:.1f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
