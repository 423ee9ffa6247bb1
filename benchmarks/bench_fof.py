"""Benchmark friends-of-friends on clumped star particles: snapcheck against what pip offers.

Methods (each optional except snapcheck; missing ones are reported and skipped):

- ``snapcheck``: :func:`snapcheck.clumps.fof` (union-find over grid cells, numba, all threads),
  unyt positions and linking length as a user passes them, timed after a warm-up call on 1,000
  particles (numba's cache already loaded);
- ``snapcheck_cold``: the same, timed as the first call of a fresh process: numba's start-up in
  the process and the loading of the cached kernels are included (the cache itself is warm: run
  ``snapcheck`` once first, or any FoF call, so that nothing compiles);
- ``scipy``: ``cKDTree.query_pairs`` + ``scipy.sparse.csgraph.connected_components`` (a pair list);
- ``pyfof``: ``pyfof.friends_of_friends`` (R-tree, C++; needs Debian's libboost-dev to build);
- ``kdcount``: ``kdcount.cluster.fof`` (kd-tree, C), tree construction included.

Every measurement runs in a fresh subprocess, so that methods don't share memory or caches: the
subprocess loads the positions, imports its library, warms up on 1,000 particles (numba's cache
load for snapcheck; not for ``snapcheck_cold``), then times one call. Peak memory is the process's peak RSS during the call
(Linux's VmHWM, reset just before it) minus its RSS just before the call, i.e. what the FoF
itself needed on top of the input. Methods are interleaved (snapcheck, scipy, pyfof, kdcount, snapcheck, ...) and the
table shows medians over the repetitions, each method's time as a multiple of snapcheck's and of
kdcount's, and the median of the pairwise ratios snapcheck_cold / kdcount (same repetition).

Two particle sets (``--sets``): ``clumps`` (:func:`clumped_stars`): half in an exponential disc
(scale length 3 kpc, scale height 300 pc), half in Plummer clumps of ~1,000 stars with scale radii
of 10-40 pc, the kind of data the paper's FoF runs on (Fig. 9); and ``gen_data``: the
``stars_<N>.npy`` of ``../shared/bench/gen_data.py`` (beside the repository; ``--gen-data``),
made with its own function and seed (half a thick disc, half Plummer clusters of 10-3,000 stars
with 10-80 pc scale radii), the set the issues' targets are measured on. Linking length 25 pc. The pair list of the scipy method
grows with the number of close pairs (7.5e7 at 1e6 particles), so it is skipped above
``--scipy-max`` particles (default 2e6). Each method's number of groups
with at least 50 members is printed as a check that all methods found the same clumps
(scipy's ``query_pairs`` links r <= l, the others r < l: no pair sits at exactly 25 pc here).

Run::

    python benchmarks/bench_fof.py                    # 1e5 and 1e6, both sets, 3 repetitions
    python benchmarks/bench_fof.py --sets gen_data --sizes 1e6 1e7 --repeat 3 --methods snapcheck snapcheck_cold kdcount
    python benchmarks/bench_fof.py --sizes 1e7 --repeat 1 --methods snapcheck kdcount pyfof
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

METHODS = ("snapcheck", "snapcheck_cold", "scipy", "pyfof", "kdcount")
SETS = ("clumps", "gen_data")
GEN_DATA = Path(__file__).resolve().parents[2] / "shared" / "bench" / "gen_data.py"
LINK_PC = 25.0
MIN_MEMBERS = 50


def clumped_stars(n: int, seed: int = 42) -> np.ndarray:
    """Positions in pc, shape (n, 3): half an exponential disc, half in Plummer clumps.

    One clump per 1,000 clump stars on average (log-normal spread of sizes, sigma 0.7), Plummer
    scale radii uniform in 10-40 pc, on the disc's radial distribution and 100 pc thick. At
    n = 1e6 this gives 7.5e7 pairs closer than 25 pc and a largest clump of ~5,000 stars.
    """
    rng = np.random.default_rng(seed)
    n_disc = n // 2
    n_clump = n - n_disc
    R = rng.gamma(2.0, 3000.0, n_disc)
    phi = rng.uniform(0, 2 * np.pi, n_disc)
    disc = np.c_[R * np.cos(phi), R * np.sin(phi), rng.laplace(0, 300.0, n_disc)]
    n_clumps = max(1, n_clump // 1000)
    weights = rng.lognormal(0.0, 0.7, n_clumps)
    counts = rng.multinomial(n_clump, weights / weights.sum())
    Rc = rng.gamma(2.0, 3000.0, n_clumps)
    pc = rng.uniform(0, 2 * np.pi, n_clumps)
    centres = np.c_[Rc * np.cos(pc), Rc * np.sin(pc), rng.normal(0, 100.0, n_clumps)]
    a = rng.uniform(10.0, 40.0, n_clumps)
    which = np.repeat(np.arange(n_clumps), counts)
    u = np.clip(rng.random(n_clump), 1e-6, 0.999)
    r = np.minimum(a[which] / np.sqrt(u ** (-2 / 3) - 1), 20 * a[which])
    v = rng.normal(size=(n_clump, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    x = np.vstack([disc, centres[which] + v * r[:, None]])
    return x[rng.permutation(n)]


# ------------------------------------------------------------------------------------------
# one measurement (runs in the subprocess)
# ------------------------------------------------------------------------------------------

def gen_data_stars(n: int, gen_data: Path) -> np.ndarray:
    """Positions in pc of gen_data.py's ``stars_<n>.npy`` (its ``make_stars`` with its default seed)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("gen_data", gen_data)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    stars, _ = module.make_stars(n, 2930 + 7 * n)  # gen_data.py's --seed default and its per-size seed
    return np.ascontiguousarray(stars[:, :3] * 1e3)


def _run_snapcheck(x, warm=True):
    import unyt

    from snapcheck.clumps import fof

    xu, link = unyt.unyt_array(x, "pc"), LINK_PC * unyt.pc
    if warm:
        fof(xu[:1000], link)                                 # numba: start and load the compiled cache
    def run():
        return fof(xu, link, min_members=MIN_MEMBERS)
    return run, lambda labels: labels


def _run_snapcheck_cold(x):
    return _run_snapcheck(x, warm=False)


def _run_scipy(x):
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    def run():
        pairs = cKDTree(x).query_pairs(LINK_PC, output_type="ndarray")
        graph = coo_matrix((np.ones(len(pairs), np.int8), (pairs[:, 0], pairs[:, 1])), shape=(len(x), len(x)))
        return connected_components(graph, directed=False)[1]
    return run, lambda labels: labels


def _run_pyfof(x):
    import pyfof

    pyfof.friends_of_friends(x[:1000].copy(), LINK_PC)
    def run():
        return pyfof.friends_of_friends(x, LINK_PC)
    def labels_of(groups):
        labels = np.empty(len(x), dtype=np.int64)
        for g, members in enumerate(groups):
            labels[members] = g
        return labels
    return run, labels_of


def _run_kdcount(x):
    import kdcount.cluster as cluster

    def run():
        return cluster.fof(cluster.dataset(x, boxsize=None), linking_length=LINK_PC, np=0).labels
    return run, lambda labels: labels


def _reset_peak_rss() -> bool:
    """Reset the kernel's peak-RSS mark (Linux >= 4.0), so warm-up and imports don't count."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def _peak_rss() -> int:  # its own /proc reader: the kdcount worker must not import snapcheck
    """Peak RSS in bytes since the last reset (VmHWM), else since the process started."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def _worker(method: str, path: str) -> dict:
    import psutil

    x = np.ascontiguousarray(np.load(path))
    run, labels_of = globals()[f"_run_{method}"](x)
    rss_before = psutil.Process().memory_info().rss
    _reset_peak_rss()
    t0 = time.perf_counter()
    result = run()
    elapsed = time.perf_counter() - t0
    peak = _peak_rss()
    labels = labels_of(result)
    sizes = np.bincount(labels[labels >= 0])
    return {"method": method, "n": len(x), "seconds": elapsed,
            "peak_extra_MB": max(0, peak - rss_before) / 2**20, "peak_rss_MB": peak / 2**20,
            "groups_ge_min": int((sizes >= MIN_MEMBERS).sum()),
            "largest": int(sizes.max()) if sizes.size else 0}


# ------------------------------------------------------------------------------------------
# the driver
# ------------------------------------------------------------------------------------------

def _available(method: str) -> bool:
    module = {"snapcheck": "snapcheck", "snapcheck_cold": "snapcheck", "scipy": "scipy.spatial", "pyfof": "pyfof",
              "kdcount": "kdcount"}[method]
    try:
        __import__(module)
        return True
    except ImportError:
        return False


def _measure(method, path, timeout):
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", method, path]
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=True)
    except subprocess.TimeoutExpired:
        return {"method": method, "error": f"timed out after {timeout:.0f} s"}
    except subprocess.CalledProcessError as err:
        last = (err.stderr.strip().splitlines() or ["?"])[-1]
        return {"method": method, "error": last}
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", nargs="+", default=["1e5", "1e6"], help="particle numbers (default 1e5 1e6)")
    parser.add_argument("--repeat", type=int, default=3, help="repetitions per method and size (default 3)")
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    parser.add_argument("--sets", nargs="+", default=list(SETS), choices=SETS,
                        help="particle sets (default: both): bench_fof's clumps, gen_data.py's stars")
    parser.add_argument("--gen-data", type=Path, default=GEN_DATA,
                        help="gen_data.py of the shared benchmark sets (default: ../shared/bench beside the repository)")
    parser.add_argument("--timeout", type=float, default=900.0, help="seconds per measurement (default 900)")
    parser.add_argument("--scipy-max", type=float, default=2e6,
                        help="skip the scipy pair list above this many particles (default 2e6)")
    parser.add_argument("--json", help="also write all measurements to this JSON file")
    parser.add_argument("--worker", nargs=2, metavar=("METHOD", "NPY"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        print(json.dumps(_worker(*args.worker)))
        return 0

    methods = [m for m in args.methods if _available(m)]
    for m in set(args.methods) - set(methods):
        print(f"# {m}: not installed, skipped (pip install {m}; pyfof needs libboost-dev)")
    print(f"# {os.cpu_count()} CPUs; numba threads: "
          f"{os.environ.get('NUMBA_NUM_THREADS', 'default (all)')}; linking length {LINK_PC} pc")
    if "gen_data" in args.sets and not args.gen_data.exists():
        parser.error(f"--gen-data {args.gen_data}: not found (the gen_data set needs ../shared/bench/gen_data.py)")
    records = []
    with tempfile.TemporaryDirectory() as tmp:
        for which in args.sets:
            for size in args.sizes:
                n = int(float(size))
                path = str(Path(tmp) / f"{which}_{n}.npy")
                np.save(path, clumped_stars(n) if which == "clumps" else gen_data_stars(n, args.gen_data))
                for rep in range(args.repeat):
                    for method in methods:
                        if method == "scipy" and n > args.scipy_max:
                            rec = {"method": method, "error": f"skipped above --scipy-max {args.scipy_max:.0e}"}
                        else:
                            rec = _measure(method, path, args.timeout)
                        rec.update(n=n, rep=rep, set=which)
                        records.append(rec)
                        msg = rec.get("error") or f"{rec['seconds']:.3f} s, +{rec['peak_extra_MB']:.0f} MB"
                        print(f"#   {which} n={n:.0e} rep {rep} {method:14s} {msg}", flush=True)
                os.remove(path)
    for which in args.sets:
        _table([r for r in records if r['set'] == which], methods, args.sizes, which)
    if args.json:
        Path(args.json).write_text(json.dumps(records, indent=1))
    return 0


def _table(records, methods, sizes, which):
    print(f"\n{which}: {'N':>8s} {'method':14s} {'median s':>9s} {'x snapcheck':>11s} {'/ kdcount':>9s} "
          f"{'peak MB':>8s} {'groups>=50':>10s} {'largest':>8s} {'runs':>4s}")
    for size in sizes:
        n = int(float(size))
        ok = {m: [r for r in records if r["n"] == n and r["method"] == m and "error" not in r] for m in methods}
        med = {m: statistics.median(r["seconds"] for r in ok[m]) if ok[m] else float("nan") for m in methods}
        base = med.get("snapcheck", float("nan"))
        kd = med.get("kdcount", float("nan"))
        for m in methods:
            runs = ok[m]
            if not runs:
                err = next((r["error"] for r in records if r["n"] == n and r["method"] == m), "no run")
                print(f"{'':>{len(which) + 1}s} {n:8.0e} {m:14s} {'-':>9s} {'-':>11s} {'-':>9s} {'-':>8s} {'-':>10s} "
                      f"{'-':>8s}    0  ({err})")
                continue
            t = med[m]
            mem = statistics.median(r["peak_extra_MB"] for r in runs)
            print(f"{'':>{len(which) + 1}s} {n:8.0e} {m:14s} {t:9.3f} {t / base:11.2f} {t / kd:9.2f} {mem:8.0f} "
                  f"{runs[0]['groups_ge_min']:10d} {runs[0]['largest']:8d} {len(runs):4d}")
        if ok.get("kdcount"):
            cold = ok.get("snapcheck_cold", [])
            pairs = [(a["seconds"], b["seconds"]) for a, b in zip(cold, ok["kdcount"][:len(cold)], strict=True)]
            if pairs:
                print(f"{'':>{len(which) + 1}s} {n:8.0e} snapcheck_cold / kdcount, pairwise median: "
                      f"{statistics.median(a / b for a, b in pairs):.2f}")


if __name__ == "__main__":
    sys.exit(main())
