"""snapcheck's density solve side by side with SWIFT's own first density pass, on the same particles.

SWIFT is not a Python package: build it yourself (non-MPI, SPHENIX, Wendland C2, e.g.
``./configure --with-hydro=sphenix --with-kernel=wendland-C2 --disable-mpi --disable-hand-vec
--enable-ipo=no --with-gcc-arch=native && make``) and pass the binary with ``--swift``.

What runs (``--workdir`` keeps everything, so a rerun skips the set-up):

1. The particles: ``gas_<N>.npy`` of ``../shared/bench/gen_data.py`` (kpc, Msun), shifted by
   +50 kpc into a 100 kpc periodic box, as in issue 16.
2. The right smoothing lengths: one snapcheck solve from scratch (SWIFT's definition, eta
   1.2348, h tolerance 1e-4); they become the ICs' ``SmoothingLength``, so that both codes start
   from the answer.
3. SWIFT's ICs (Gadget-style HDF5, units 1e10 Msun, kpc, km/s) and a parameter file (h_min_ratio
   0, h_tolerance 1e-4, ``-n 1``: one step, whose initialisation does the density pass).
4. ``--repeat`` times, interleaved: SWIFT (``--hydro --threads=T -n 1 -v 1``), timed from its log
   line ``space_init_sinks`` to its first ``engine_launch: (tasks) took X ms`` (the sorts, the
   density self/pair tasks and the ghost; its tree build and IC reading come before and are not
   in it), with the process's CPU time read from /proc over the same span; then snapcheck in a
   fresh process, ``snapcheck.sph.density`` with ``h_guess=`` the right h and from scratch (tree
   build included in both), wall and CPU time.
5. A table of medians, the ratios snapcheck / SWIFT (wall and CPU) and the median of the pairwise
   ratios, and the density agreement with SWIFT's t = 0 snapshot.

Run::

    python ../shared/bench/gen_data.py --outdir bench_data --sizes 1000000
    python benchmarks/bench_swift.py --swift /path/to/swift --gas bench_data/gas_1000000.npy --repeat 5
    python benchmarks/bench_swift.py --swift /path/to/swift --gas bench_data/gas_1000000.npy --threads 1 --repeat 3
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

BOX_KPC = 100.0
ETA = 1.2348
H_TOLERANCE = 1e-4
UNIT_MASS_CGS = 1.98841e43  # 1e10 Msun
UNIT_LENGTH_CGS = 3.08567758149e21  # kpc

PARAMS = """InternalUnitSystem:
  UnitMass_in_cgs:     {mass}
  UnitLength_in_cgs:   {length}
  UnitVelocity_in_cgs: 1e5
  UnitCurrent_in_cgs:  1
  UnitTemp_in_cgs:     1
TimeIntegration:
  time_begin: 0.
  time_end:   1e-3
  dt_min:     1e-12
  dt_max:     1e-4
Snapshots:
  basename:   snap
  time_first: 0.
  delta_time: 1.
  compression: 0
Statistics:
  delta_time: 1.
SPH:
  resolution_eta:     {eta}
  CFL_condition:      0.1
  h_tolerance:        {tol}
  h_min_ratio:        0.
  minimal_temperature: 0.
InitialConditions:
  file_name:  {ics}
  periodic:   1
Scheduler:
  max_top_level_cells: 12
"""


def _positions_kpc(gas_npy: Path) -> tuple[np.ndarray, float]:
    g = np.load(gas_npy)
    mass = float(g[0, 3])
    if not np.all(g[:, 3] == mass):
        sys.exit(f"{gas_npy}: the particles must have equal masses (SWIFT's neighbour number is unweighted)")
    return np.ascontiguousarray((g[:, :3] + 0.5 * BOX_KPC) % BOX_KPC), mass


def _density_kwargs(threads: int) -> dict:
    import unyt

    return dict(kernel="wendland_c2", eta=ETA, boxsize=np.full(3, BOX_KPC) * unyt.kpc, tolerance=H_TOLERANCE,
                workers=threads, definition="swift")


def set_up(gas_npy: Path, workdir: Path, threads: int) -> Path:
    """Right h (cached), SWIFT's ICs and parameter file in ``workdir``; returns the parameter file."""
    import h5py
    import unyt

    import snapcheck as sc

    workdir.mkdir(parents=True, exist_ok=True)
    pos, mass = _positions_kpc(gas_npy)
    h_file = workdir / "h_right_kpc.npy"
    if not h_file.exists():
        d = sc.sph.density(pos * unyt.kpc, mass * unyt.Msun, **_density_kwargs(threads))
        np.save(h_file, d.smoothing_lengths.to("kpc").v)
    h = np.load(h_file)
    ics = workdir / "ics.hdf5"
    if not ics.exists():
        n = pos.shape[0]
        with h5py.File(ics, "w") as f:
            header = f.create_group("Header")
            header.attrs.update({"BoxSize": np.full(3, BOX_KPC), "NumPart_ThisFile": np.array([n, 0, 0, 0, 0, 0], np.uint64),
                                 "NumPart_Total": np.array([n, 0, 0, 0, 0, 0], np.uint32),
                                 "NumPart_Total_HighWord": np.zeros(6, np.uint32), "MassTable": np.zeros(6),
                                 "Time": 0.0, "Flag_Entropy_ICs": 0, "NumFilesPerSnapshot": 1, "Dimension": 3})
            units = f.create_group("Units")
            units.attrs.update({"Unit length in cgs (U_L)": UNIT_LENGTH_CGS, "Unit mass in cgs (U_M)": UNIT_MASS_CGS,
                                "Unit time in cgs (U_t)": UNIT_LENGTH_CGS / 1e5, "Unit current in cgs (U_I)": 1.0,
                                "Unit temperature in cgs (U_T)": 1.0})
            gas = f.create_group("PartType0")
            gas.create_dataset("Coordinates", data=pos)
            gas.create_dataset("Velocities", data=np.zeros((n, 3), np.float32))
            gas.create_dataset("Masses", data=np.full(n, mass * 1e-10, np.float32))
            gas.create_dataset("SmoothingLength", data=h.astype(np.float32))
            gas.create_dataset("InternalEnergy", data=np.full(n, 100.0, np.float32))
            gas.create_dataset("ParticleIDs", data=np.arange(1, n + 1, dtype=np.uint64))
    params = workdir / "params.yml"
    params.write_text(PARAMS.format(mass=UNIT_MASS_CGS, length=UNIT_LENGTH_CGS, eta=ETA, tol=H_TOLERANCE, ics=ics))
    return params


def _process_cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run_swift(swift: Path, params: Path, rundir: Path, threads: int) -> dict:
    """One SWIFT run; the wall (from its log) and CPU time (from /proc) of its first density launch."""
    rundir.mkdir(parents=True, exist_ok=True)
    with open(rundir / "out.log", "w") as log, open(rundir / "err.log", "w") as err:
        p = subprocess.Popen(["stdbuf", "-oL", str(swift), "--hydro", f"--threads={threads}", "-n", "1", "-v", "1",
                              str(params)], cwd=rundir, stdout=subprocess.PIPE, stderr=err, text=True, bufsize=1)
        cpu0 = cpu1 = None
        launch_s = None
        for line in p.stdout:
            log.write(line)
            if cpu0 is None and "space_init_sinks: took" in line:
                cpu0 = _process_cpu_s(p.pid)
            elif cpu0 is not None and launch_s is None and "engine_launch: (tasks) took" in line:
                cpu1 = _process_cpu_s(p.pid)
                launch_s = float(re.search(r"took ([\d.]+) ms", line).group(1)) / 1e3
        p.wait()
    if p.returncode != 0 or launch_s is None:
        sys.exit(f"SWIFT failed (exit {p.returncode}); see {rundir}/out.log and err.log")
    return {"wall": launch_s, "cpu": cpu1 - cpu0}


def run_snapcheck(gas_npy: Path, workdir: Path, threads: int) -> dict:
    """snapcheck in a fresh process: right h and from scratch, wall and CPU seconds."""
    out = subprocess.run([sys.executable, __file__, "--child", "--gas", str(gas_npy), "--workdir", str(workdir),
                          "--threads", str(threads)], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _child(gas_npy: Path, workdir: Path, threads: int) -> None:
    import unyt

    import snapcheck as sc

    pos, mass = _positions_kpc(gas_npy)
    h = np.load(workdir / "h_right_kpc.npy")
    P, M, H = pos * unyt.kpc, mass * unyt.Msun, h * unyt.kpc
    kw = _density_kwargs(threads)
    sc.sph.density(P[:20000], M, h_guess=H[:20000], **kw)  # numba's cache load, not timed
    result = {}
    for case, guess in (("right_h", H), ("scratch", None)):
        t0, c0 = time.perf_counter(), time.process_time()
        sc.sph.density(P, M, h_guess=guess, **kw)
        result[case] = {"wall": time.perf_counter() - t0, "cpu": time.process_time() - c0}
    print(json.dumps(result))


def density_agreement(gas_npy: Path, workdir: Path, rundir: Path) -> str:
    """|rho_snapcheck / rho_SWIFT - 1| (median, p99, max) against SWIFT's t = 0 snapshot."""
    import h5py
    import unyt

    import snapcheck as sc

    with h5py.File(rundir / "snap_0000.hdf5", "r") as f:
        ids = f["PartType0/ParticleIDs"][...]
        rho_swift = f["PartType0/Densities"][...].astype(np.float64)[np.argsort(ids)]
    pos, mass = _positions_kpc(gas_npy)
    h = np.load(workdir / "h_right_kpc.npy")
    d = sc.sph.density(pos * unyt.kpc, mass * unyt.Msun, h_guess=h * unyt.kpc, **_density_kwargs(2))
    rho = d.densities.to("Msun/kpc**3").v * 1e-10  # SWIFT's internal unit: 1e10 Msun / kpc^3
    rel = np.abs(rho / rho_swift - 1.0)
    return f"median {np.median(rel):.1e}, p99 {np.quantile(rel, 0.99):.1e}, max {rel.max():.1e}"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--swift", type=Path, help="the SWIFT binary (non-MPI, SPHENIX, Wendland C2)")
    ap.add_argument("--gas", type=Path, required=True, help="gas_<N>.npy of ../shared/bench/gen_data.py")
    ap.add_argument("--workdir", type=Path, default=Path("bench_swift"), help="ICs, runs and cached h (default: ./bench_swift)")
    ap.add_argument("--threads", type=int, default=2, help="threads for both codes (default: 2)")
    ap.add_argument("--repeat", type=int, default=3, help="interleaved repetitions (default: 3)")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    # SWIFT runs inside its run folder: every path it is given (the parameter file, and the ICs
    # named inside it) must not be relative to the folder this benchmark was started from
    args.gas, args.workdir = args.gas.resolve(), args.workdir.resolve()
    if args.child:
        _child(args.gas, args.workdir, args.threads)
        return
    if args.swift is None or not os.access(args.swift, os.X_OK):
        ap.error(f"--swift {args.swift}: not an executable SWIFT binary")
    params = set_up(args.gas, args.workdir, args.threads)
    swift, mine = [], []
    for rep in range(args.repeat):
        rundir = args.workdir / f"run_t{args.threads}_{rep}"
        swift.append(run_swift(args.swift, params, rundir, args.threads))
        mine.append(run_snapcheck(args.gas, args.workdir, args.threads))
        load = " ".join(Path("/proc/loadavg").read_text().split()[:3])
        print(f"rep {rep}: SWIFT launch {swift[-1]['wall']:.2f} s (cpu {swift[-1]['cpu']:.2f} s), snapcheck right h "
              f"{mine[-1]['right_h']['wall']:.2f} s (cpu {mine[-1]['right_h']['cpu']:.2f} s), from scratch "
              f"{mine[-1]['scratch']['wall']:.2f} s; load {load}", flush=True)
    med = statistics.median
    sw_wall, sw_cpu = med(s["wall"] for s in swift), med(s["cpu"] for s in swift)
    print(f"\n{args.threads} thread(s), medians of {args.repeat}:")
    print(f"{'':>26} {'wall s':>8} {'cpu s':>8} {'/SWIFT wall':>12} {'/SWIFT cpu':>11} {'pairwise':>9}")
    print(f"{'SWIFT density launch':>26} {sw_wall:8.2f} {sw_cpu:8.2f}")
    for case, label in (("right_h", "snapcheck, right h"), ("scratch", "snapcheck, from scratch")):
        wall, cpu = med(m[case]["wall"] for m in mine), med(m[case]["cpu"] for m in mine)
        pairwise = med(m[case]["wall"] / s["wall"] for m, s in zip(mine, swift, strict=True))
        print(f"{label:>26} {wall:8.2f} {cpu:8.2f} {wall / sw_wall:12.2f} {cpu / sw_cpu:11.2f} {pairwise:9.2f}")
    print(f"densities vs SWIFT's t = 0 snapshot (relative): {density_agreement(args.gas, args.workdir, rundir)}")


if __name__ == "__main__":
    main()
