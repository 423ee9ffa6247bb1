"""Benchmark the chunked engine: in-memory vs chunked serial (1 GB budget) vs a 2-worker LocalCluster.

The snapshots are clumpy SWIFT snapshots with 16 member files and a cell table (6.25 kpc cells),
written with :func:`snapcheck.io.write.write_swift`: one galaxy of ``--base`` gas particles (+10 %
stars) tiled k times on a lattice of 100 kpc, so that the density distribution is the same at every
size. The galaxy is ../shared/bench/gen_data.py's (beside the repository) ``make_gas``/``make_stars`` when that file is
there (``--gen-data``), else an exponential disc with Plummer clumps made here. Stored h: the SPH
solve with h_min = 50 pc (dense gas clamped there, as in the paper's runs), solved once for the
base galaxy and tiled with it.

The work measured is the audit's heavy part: the SPH density of every gas particle with
h_min -> 0, reduced per chunk to a mass-weighted histogram of log10 rho (0.01 dex bins), and FoF
of the stars (l = 25 pc, >= 50 members). Each mode runs in a fresh subprocess; peak memory is
Linux's VmHWM of each process (the driver, and each Dask worker via ``client.run``), wall time
includes opening the snapshot, the plan (its bytes-per-particle measurement) and, for Dask,
starting the cluster. The whole-audit modes (``audit-*``) also print the cluster start and the
``snapcheck.audit`` call separately: the 1.3x target is for the audit call (a running cluster, as
on Slurm), the total wall time includes the interpreter start and imports of each process.

Run::

    python benchmarks/bench_scale.py --sizes 1e6 3e6            # writes to ./bench_scale_data
    python benchmarks/bench_scale.py --sizes 1e6 --modes serial dask
    python benchmarks/bench_scale.py --sizes 1e6 3e6 --modes audit-inmem audit-serial audit-dask   # whole audit
    python benchmarks/bench_scale.py --sizes 1e6 --modes audit-inmem audit-dask --repeat 3          # medians
    python benchmarks/bench_scale.py --galaxy-box --sizes 3e6 --modes audit-inmem audit-serial --memory-limit 500MB
    python benchmarks/bench_scale.py --sizes 1e8 --modes audit-serial --gen-data ../shared/bench/gen_data.py

``--memory-limit`` is the serial audit's limit and each Dask worker's (default 1GB); the serial audit's
limit bounds its whole process (``--memory-scope process``, as on the command line). ``audit-inmem``
stays in memory at every size (the audit alone would chunk above its 8 GB estimate). Writing the
1e8-gas snapshot takes about 12 GB of memory and 7 GB of disk.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import time

import numpy as np

TILE = 100.0  # kpc between galaxy centres
CELL = 6.25  # kpc, cell side
H_MIN_PC = 50.0
EDGES = np.arange(-8.0, 6.0 + 1e-9, 0.01)  # log10 rho (Msun/pc^3)


def vm_rss() -> int:
    """Resident bytes of this process (0 where /proc/self/status is absent)."""
    from snapcheck.scale.memory import process_memory

    return (process_memory() or (0, 0))[0]


def vm_hwm() -> int:
    """Peak resident bytes of this process (VmHWM; 0 where absent)."""
    from snapcheck.scale.memory import process_memory

    return (process_memory() or (0, 0))[1]


# ------------------------------------------------------------------------------------------------
# snapshots


def _galaxy(n, gen_data):
    if gen_data and os.path.exists(gen_data):
        sys.path.insert(0, os.path.dirname(gen_data))
        import gen_data as g

        gas, _ = g.make_gas(n, 2930 + n)
        stars, _ = g.make_stars(n // 10, 2930 + 7 * n)
        return gas[:, :3], stars[:, :3]
    print(f"{gen_data}: not found; the galaxy is this file's disc with Plummer clumps (its stars have no clump "
          "of 50 at 25 pc): pass --gen-data for the documented tables", file=sys.stderr)
    rng = np.random.default_rng(n)
    r = rng.gamma(2.0, 3.0, n)
    phi = rng.uniform(0, 2 * np.pi, n)
    gas = np.column_stack([r * np.cos(phi), r * np.sin(phi), rng.laplace(0, 0.2, n)])
    k = int(0.35 * n)
    centres = gas[rng.integers(0, n, k // 1000 + 1)]
    u = rng.uniform(1e-6, 0.97, k)
    rr = 0.1 / np.sqrt(u ** (-2 / 3) - 1)
    v = rng.normal(size=(k, 3))
    v /= np.linalg.norm(v, axis=1)[:, None]
    gas[:k] = centres[np.arange(k) % len(centres)] + v * np.minimum(rr, 1.0)[:, None]
    ns = n // 10
    stars = gas[rng.integers(0, n, ns)] + rng.normal(0, 0.02, (ns, 3))
    return gas, stars


def _tiled(x, offsets):
    """``x`` repeated at each offset (kpc), as one array written in place."""
    out = np.empty((len(offsets) * len(x), 3))
    for i, o in enumerate(offsets):
        np.add(x, o, out=out[i * len(x):(i + 1) * len(x)])
    return out


def write_snapshot(outdir, n_total, base, gen_data):
    import unyt

    from snapcheck.io.write import write_swift
    from snapcheck.sph import density

    k = round(n_total / base)
    path = os.path.join(outdir, f"snap_{k}x{base}", "snap_0000.hdf5")
    if os.path.exists(path):
        return path
    os.makedirs(os.path.dirname(path), exist_ok=True)
    cache = os.path.join(outdir, f"galaxy_{base}.npz")
    if os.path.exists(cache):
        z = np.load(cache)
        gas, stars, h = z["gas"], z["stars"], z["h"]
    else:
        gas, stars = _galaxy(base, gen_data)
        keep = np.all(np.abs(gas) < 0.45 * TILE, axis=1)
        gas = gas[keep]
        stars = stars[np.all(np.abs(stars) < 0.45 * TILE, axis=1)]
        t = time.time()
        res = density(unyt.unyt_array(gas, "kpc"), 1e5 * unyt.Msun, h_min=H_MIN_PC * unyt.pc)
        h = res.smoothing_lengths.to_value("kpc")
        print(f"stored h of the base galaxy: {time.time() - t:.1f} s", file=sys.stderr)
        np.savez(cache, gas=gas, stars=stars, h=h)
    m = int(np.ceil(k ** (1 / 3) - 1e-9))
    lattice = np.array([(i, j, l) for i in range(m) for j in range(m) for l in range(m)][:k], dtype=float)
    offsets = (lattice + 0.5) * TILE
    g, s = _tiled(gas, offsets), _tiled(stars, offsets)  # filled in place: 1e8 gas is 2.4 GB of positions
    hh = np.tile(h, k)
    rho = np.divide(1.2348, hh)  # for the whole-audit modes: rho from h = eta (m / rho)^(1/3) (SWIFT)
    rho **= 3
    rho *= 1e5
    box = m * TILE
    ng, ns = len(g), len(s)
    write_swift(path, boxsize=box * unyt.kpc, time=1000 * unyt.Myr,
                gas={"coordinates": unyt.unyt_array(g, "kpc"), "masses": unyt.unyt_array(np.full(ng, 1e5), "Msun"),
                     "smoothing_lengths": unyt.unyt_array(hh, "kpc"),
                     "particle_ids": np.arange(ng, dtype=np.int64) + 1,
                     "densities": unyt.unyt_array(rho, "Msun/kpc**3"),
                     # cold gas (~10 K)
                     "internal_energies": unyt.unyt_array(np.full(ng, 0.01), "km**2/s**2")},
                stars={"coordinates": unyt.unyt_array(s, "kpc"), "masses": unyt.unyt_array(np.full(ns, 1e5), "Msun"),
                       "particle_ids": np.arange(ns, dtype=np.int64) + ng + 1},
                softening=0.2 * unyt.kpc, h_min_ratio=H_MIN_PC / 1000 * 1.936492 / (3 * 0.2) * 1.0,
                cells=round(box / CELL), nfiles=16)
    return path


GALAXY_BOX = 100.0  # kpc, the periodic box of the single-galaxy case
GALAXY_SOFTENING_PC = 200.0
GALAXY_H_MIN_RATIO = 0.25


def swift_order(pos, box, levels: int = 10):
    """Row order of particles as SWIFT stores them: by top-level cell, and inside each cell by its cell tree.

    SWIFT's ``cell_split`` sorts a cell's particles into its 8 progeny, recursively (SWIFT
    ``src/cell_split.c``), so a top-level cell's rows follow an octree (Morton) order of position;
    :func:`snapcheck.io.write.write_swift` sorts by top-level cell keeping the input order inside each.
    """
    from snapcheck.scale.refine import morton

    q = np.clip(np.floor(np.mod(pos, box) / box * 2 ** levels), 0, 2 ** levels - 1).astype(np.int64)
    return np.argsort(morton(q, levels), kind="stable")


def write_galaxy_box(outdir, n_gas, gen_data, order="swift"):
    """The single galaxy in a box of issue 29.

    gen_data's clumpy galaxy (``n_gas`` gas, n_gas / 10 stars) at the centre of a 100 kpc periodic
    box, 16^3 cells in 8 member files, softening 200 pc, h_min_ratio 0.25 (h_min 77.5 pc), stored
    h the SPH solve with that h_min (cached in ``galaxy_box_<n>.npz``). ``order``: ``"swift"``, the
    rows of each top-level cell in the order of SWIFT's cell tree (:func:`swift_order`), or
    ``"random"``, gen_data's own (random) order inside each cell.
    """
    import unyt

    from snapcheck.io.write import write_swift
    from snapcheck.sph import density, get_kernel

    path = os.path.join(outdir, f"galaxy_{int(n_gas)}" + ("" if order == "random" else f"_{order}"), "snap_0000.hdf5")
    if os.path.exists(path):
        return path
    os.makedirs(os.path.dirname(path), exist_ok=True)
    cache = os.path.join(outdir, f"galaxy_box_{int(n_gas)}.npz")
    if os.path.exists(cache):
        z = np.load(cache)
        gas, stars, h = z["gas"], z["stars"], z["h"]
    else:
        sys.path.insert(0, os.path.dirname(gen_data))
        import gen_data as g

        gas = np.mod(g.make_gas(int(n_gas), 2930 + int(n_gas))[0][:, :3] + 0.5 * GALAXY_BOX, GALAXY_BOX)
        stars = np.mod(g.make_stars(int(n_gas) // 10, 2930 + 7 * (int(n_gas) // 10))[0][:, :3] + 0.5 * GALAXY_BOX,
                       GALAXY_BOX)
        h_min_pc = GALAXY_H_MIN_RATIO * 3 * GALAXY_SOFTENING_PC / get_kernel("wendland_c2").gamma_k
        t = time.time()
        h = density(unyt.unyt_array(gas, "kpc"), 1e5 * unyt.Msun, h_min=h_min_pc * unyt.pc,
                    boxsize=GALAXY_BOX * unyt.kpc).smoothing_lengths.to_value("kpc")
        print(f"stored h of the galaxy in a box (h_min {h_min_pc:.1f} pc): {time.time() - t:.1f} s", file=sys.stderr)
        np.savez(cache, gas=gas, stars=stars, h=h)
    if order == "swift":
        o = swift_order(gas, GALAXY_BOX)
        gas, h = gas[o], h[o]
        stars = stars[swift_order(stars, GALAXY_BOX)]
    ng, ns = len(gas), len(stars)
    write_swift(path, boxsize=GALAXY_BOX * unyt.kpc, time=1000 * unyt.Myr,
                gas={"coordinates": unyt.unyt_array(gas, "kpc"), "masses": unyt.unyt_array(np.full(ng, 1e5), "Msun"),
                     "smoothing_lengths": unyt.unyt_array(h, "kpc"),
                     "particle_ids": np.arange(ng, dtype=np.int64) + 1,
                     "densities": unyt.unyt_array(1e5 * (1.2348 / h) ** 3, "Msun/kpc**3"),
                     "internal_energies": unyt.unyt_array(np.full(ng, 0.01), "km**2/s**2")},
                stars={"coordinates": unyt.unyt_array(stars, "kpc"),
                       "masses": unyt.unyt_array(np.full(ns, 1e5), "Msun"),
                       "particle_ids": np.arange(ns, dtype=np.int64) + ng + 1},
                softening=GALAXY_SOFTENING_PC * unyt.pc, h_min_ratio=GALAXY_H_MIN_RATIO, cells=16, nfiles=8)
    return path


def member_path(path: str) -> str:
    """The first member file (``snap_0000.0.hdf5``) of the set whose virtual file is ``path``."""
    stem, ext = os.path.splitext(path)
    return f"{stem}.0{ext}"


# ------------------------------------------------------------------------------------------------
# one measurement per subprocess


def _hist_task(plan, workers, chunk):
    """Density of one chunk reduced to a mass histogram of log10 rho (a small partial)."""
    from snapcheck.scale import solve_chunk

    r = solve_chunk(plan, chunk, h_min=0.0, workers=workers)
    return np.histogram(np.log10(r.densities), bins=EDGES, weights=r.masses)[0] if r.densities.size else \
        np.zeros(EDGES.size - 1)


def _peaks_and_close(client) -> dict:
    """Peak resident bytes of the driver and of each Dask worker; closes the client and its cluster."""
    peaks = {"driver": vm_hwm()}
    if client is not None:
        peaks.update({f"worker{i}": v for i, v in enumerate(client.run(vm_hwm).values())})
        cluster = client.cluster
        client.close()
        cluster.close()
    return peaks


def task_rss_plugin(prefix):
    """A Dask worker plugin: each worker appends, when a task starts and ends, its resident memory and peak.

    One line per event to ``<prefix>.<pid>.log``: unix time, ``start``/``end``, the task's key, VmRSS
    and VmHWM [bytes] (the peak is reset at each start, so an end line's peak is the task's).
    """
    from distributed.diagnostics.plugin import WorkerPlugin

    class TaskRSS(WorkerPlugin):
        name = "bench-task-rss"

        def transition(self, key, start, finish, **kwargs):
            import os
            import time

            from snapcheck.scale.memory import process_memory, reset_peak_memory

            if start != "executing" and finish != "executing":
                return
            event = "start" if finish == "executing" else "end"
            rss, hwm = process_memory() or (0, 0)
            with open(f"{prefix}.{os.getpid()}.log", "a") as fh:
                fh.write(f"{time.time():.2f} {event} {key} {rss} {hwm}\n")
            if event == "start":
                reset_peak_memory()

    return TaskRSS()


def run_mode(mode, path, limit="1GB", scope="process"):
    import unyt

    import snapcheck

    t0 = time.time()
    out = {"mode": mode}
    out["load_avg"] = os.getloadavg()[0]
    if mode.startswith("audit-"):  # the whole audit (snapcheck.audit) in memory, chunked at `limit`, or Dask 2 x `limit`
        client = None
        out["cluster_s"] = 0.0
        if mode == "audit-dask":
            from snapcheck.scale import make_client
            from snapcheck.scale.engines import wait_warm

            t = time.time()
            client = make_client("local:2", memory_limit=limit, quiet=True)  # also starts the workers' warm-up
            out["cluster_s"] = time.time() - t
            # a running cluster, as on Slurm: the workers have imported snapcheck and loaded numba's kernels
            wait_warm(client)
            out["warm_s"] = time.time() - t - out["cluster_s"]
            if os.environ.get("SNAPCHECK_BENCH_TASK_RSS"):  # --task-rss-log
                client.register_plugin(task_rss_plugin(os.environ["SNAPCHECK_BENCH_TASK_RSS"]))
        # Dask: the audit's default of 2 chunks per worker. Serial: the limit bounds this whole process
        # (scope "process", as on the command line), since the process runs nothing but the audit.
        kw = {} if mode == "audit-inmem" else {"memory_limit": limit, "client": client, "memory_scope": scope}
        if mode == "audit-inmem":  # in memory at every size: above 8 GB estimated the audit would chunk by itself
            import snapcheck.options

            snapcheck.options.DEFAULT_MEMORY_BUDGET = float("inf")
        t = time.time()
        s = snapcheck.audit(path, **kw).snapshots[0]
        out["audit_s"] = time.time() - t
        # the snapshots' gas is colder than the phase grid's lowest T (all of it beyond its edge), so the
        # digest is of the recomputed/stored density-ratio histogram (1e-4 dex bins, exact counts)
        hist = s.gas.ratio.counts
        out.update(n_groups=int(s.clumps.counts["count"]), chunks=int(s.engine["chunks"]),
                   zone_mass_recomputed=float(s.gas.zone_mass_Msun("recomputed")),
                   zone_count_recomputed=int(s.gas.zone_count("recomputed")), timings=s.timings,
                   engine={k: v for k, v in s.engine.items() if not isinstance(v, (list, dict)) or k in
                           ("peak_rss_bytes", "start_rss_bytes", "reads", "plan", "driver_peak_rss_by_stage")})
        out["peak_bytes"] = _peaks_and_close(client)
    elif mode == "inmem":
        from snapcheck.clumps import fof
        from snapcheck.sph import recompute_density

        snap = snapcheck.open(path)
        d = recompute_density(snap, h_min=0 * unyt.pc, progress=False)
        hist = np.histogram(np.log10(d.densities.to_value("Msun/pc**3")), bins=EDGES,
                            weights=snap.gas.masses.to_value("Msun"))[0]
        labels = fof(snap.stars.coordinates, 25 * unyt.pc, boxsize=snap.boxsize, min_members=50)
        out.update(n_groups=int(labels.max() + 1), chunks=1)
        out["peak_bytes"] = {"driver": vm_hwm()}
    else:
        from functools import partial

        from snapcheck.scale import chunked_fof, make_client, map_chunks, plan_chunks

        client = None
        if mode == "dask":
            import cloudpickle

            cloudpickle.register_pickle_by_value(sys.modules[__name__])
            client = make_client("local:2", memory_limit=limit, quiet=True)
        # a chunk may use the budget minus what the process holds before its first chunk
        baseline = None if client is None else max(client.run(vm_rss).values())
        # on Dask, at least 4 chunks per worker so that both workers have work
        plan = plan_chunks(path, limit, linking_length=25 * unyt.pc, baseline=baseline,
                           min_chunks=1 if client is None else 8)
        parts = map_chunks(partial(_hist_task, plan, None if client is None else 1), plan.chunks, client,
                           progress=False)
        hist = np.sum(parts, axis=0)
        groups, _ = chunked_fof(plan, client, min_members=50)
        out.update(n_groups=len(groups), chunks=len(plan), plan=plan.summary())
        out["peak_bytes"] = _peaks_and_close(client)
    out["wall_s"] = time.time() - t0
    out["hist_mass"] = float(hist.sum())
    out["hist_sha"] = hashlib.sha1(np.round(hist, 3).tobytes()).hexdigest()[:10]
    print(json.dumps(out))


def _line(n, mode, r) -> str:
    """One printed row: wall times, chunks, peak memory per process, the numbers, and the engine block's record."""
    peaks = dict(r["peak_bytes"])
    eng = r.get("engine", {})
    if "peak_rss_bytes" in eng:  # the audit's own record: it keeps the peaks from before its resets of VmHWM
        peaks = {"driver": eng["peak_rss_bytes"]["driver"],
                 **{f"worker{i}": v for i, v in enumerate(eng["peak_rss_bytes"]["workers"])}}
    audit = (f" (cluster start {r['cluster_s']:.1f} s + warm-up {r.get('warm_s', 0.0):.1f} s, "
             f"audit call {r['audit_s']:.1f} s)" if "audit_s" in r else "")
    line = (f"{n:9.2g} {mode:7s} {r['wall_s']:7.1f} s{audit}  load {r['load_avg']:.1f}  chunks {r['chunks']:4d}  "
            f"peak/process {max(peaks.values()) / 1e9:5.2f} GB ({', '.join(f'{k} {v / 1e9:.2f}' for k, v in peaks.items())})"
            f"  groups {r['n_groups']}  hist {r['hist_sha']}"
            + (f"  zone {r['zone_mass_recomputed']:.6g} Msun ({r['zone_count_recomputed']} particles)"
               if "zone_mass_recomputed" in r else "")
            + ("  stages " + " ".join(f"{k} {v:.1f}" for k, v in r["timings"].items() if v >= 0.05) + " s"
               if "timings" in r else ""))
    if "driver_peak_rss_by_stage" in eng:
        line += "\n" + " " * 19 + "driver peak by stage: " + ", ".join(
            f"{k} {v / 1e9:.2f} GB" for k, v in eng["driver_peak_rss_by_stage"].items())
    if "reads" in eng:
        rd = eng["reads"]
        line += (f"\n{'':19s}engine: limit {eng.get('memory_limit_bytes', 0) / 1e9:.2f} GB ({eng.get('memory_scope')})"
                 f" within_limit {eng.get('within_limit')}  largest chunk read {eng.get('largest_chunk_read')}"
                 f"  rchar {rd['rchar_bytes'] / 1e9:.2f} GB  columns read {rd['columns_read_bytes'] / 1e9:.2f} GB"
                 f" / needed {rd['columns_needed_bytes'] / 1e9:.2f} GB ({rd['read_ratio']}x)"
                 f"  opens {rd['file_opens']} (max {rd['max_opens_per_file_per_process']} per file per process)")
    return line


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=float, nargs="+", default=[1e6, 3e6])
    ap.add_argument("--base", type=float, default=1e6, help="gas particles of the tiled galaxy")
    ap.add_argument("--galaxy-box", action="store_true",
                    help="the single galaxy in a 100 kpc box (write_galaxy_box) of --sizes gas instead of the tiles")
    ap.add_argument("--order", default="swift", choices=["swift", "random"], help="--galaxy-box rows within a cell")
    ap.add_argument("--modes", nargs="+", default=["inmem", "serial", "dask"])
    ap.add_argument("--memory-limit", default="1GB", help="audit-serial's limit and each audit-dask worker's")
    ap.add_argument("--memory-scope", default="process", choices=["process", "audit"],
                    help="what audit-serial's limit bounds (the command line's is 'process')")
    ap.add_argument("--outdir", default="bench_scale_data")
    ap.add_argument("--gen-data", default=os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                                                         "..", "..", "shared", "bench", "gen_data.py")))
    ap.add_argument("--repeat", type=int, default=1, help="rounds over the modes (alternated), for medians")
    ap.add_argument("--task-rss-log", default=None, metavar="PREFIX",
                    help="audit-dask: each worker logs its resident memory at each task's start and end to PREFIX.<pid>.log")
    ap.add_argument("--run", nargs=4, metavar=("MODE", "PATH", "LIMIT", "SCOPE"), help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.run:
        run_mode(*a.run)
        return
    os.makedirs(a.outdir, exist_ok=True)
    rows = []
    for n in a.sizes:
        path = (write_galaxy_box(a.outdir, int(n), a.gen_data, a.order) if a.galaxy_box
                else write_snapshot(a.outdir, int(n), int(a.base), a.gen_data))
        # the audit opens the set by its first member: a virtual file whose last members hold no
        # particle at all lists fewer members than its cell table's file indices (snapcheck.io.cells
        # virtual_members reads them from the virtual datasets' sources, which skip empty members) and
        # is refused; the tiled lattice leaves members empty at every size
        path = member_path(path)
        env = dict(os.environ, PYTHONPATH=os.getcwd())
        if a.task_rss_log:
            env["SNAPCHECK_BENCH_TASK_RSS"] = os.path.abspath(a.task_rss_log)
        for mode in [m for _ in range(a.repeat) for m in a.modes]:
            proc = subprocess.run([sys.executable, __file__, "--run", mode, path, a.memory_limit, a.memory_scope],
                                  capture_output=True, text=True, check=False, env=env)
            if proc.returncode != 0:
                print(f"{n:9.2g} {mode}: failed\n" + proc.stderr[-2000:], file=sys.stderr, flush=True)
                continue
            r = json.loads(proc.stdout.strip().splitlines()[-1])
            r["n"] = n
            rows.append(r)
            print(_line(n, mode, r), flush=True)
    print(json.dumps(rows), file=sys.stderr)


if __name__ == "__main__":
    main()
