"""The chunk plan of a production snapshot from a synthetic cell table alone (no particle is read or made).

What :func:`snapcheck.scale.plan_chunks` would cut an EAGLE-size snapshot into, for a Dask cluster
of ``--workers`` workers of ``--worker-memory`` each: chunk count, ghost overhead, estimated peak
per worker, and the core-hours projected from a per-particle cost measured on this machine
(``benchmarks/bench_scale.py``, docs/scale.md).

The table is the one the planner makes for a snapshot without SWIFT's ``/Cells`` (EAGLE's Gadget
layout): the binning pass's regular grid, ``clip(round((N / 2000)^(1/3)), 4, 128)`` cells per
side (:func:`snapcheck.scale.cells.bin_particles`), 128^3 here. Per cell:

* gas counts: ``N`` gas particles distributed over the cells with a lognormal weight
  ``exp(sigma g - sigma^2 / 2)`` of a unit-variance Gaussian random field ``g`` with a power-law
  spectrum ``P(k) ~ k^-slope`` (spatially correlated, so that dense regions span neighbouring cells
  as haloes and filaments do), multinomial draws; the defaults (sigma = 2 in ln, slope 2) give a
  densest 0.78 Mpc cell ~10^3-10^4 times the mean, a massive cluster's core;
* stars: ``--star-fraction`` of the gas count, with weights ``w^1.5`` (more concentrated);
* bounds: the whole cell for every occupied cell (what a cell of hundreds of particles has);
* largest kernel support: ``--support-boost`` x the mean-density support H_mean
  (``(3 N_ngb / 4 pi)^(1/3)`` interparticle spacings) x (cell density / mean)^(-1/3), the density
  floored at :data:`VOID_CONTRAST` x the mean.

These are assumptions of the table, not EAGLE's numbers; the planner's own rules (budget, ghost
layers from the supports, bisection, the read-ratio check) do the rest, through its helpers
(``plan_chunks`` itself needs a snapshot to read). A plan that would split cells into sub-cells
must read their positions (:mod:`snapcheck.scale.refine`): how many is reported, and the plan
given is the whole-cell one (an upper bound on the ghost overhead).

Run::

    python benchmarks/plan_on_paper.py                                   # EAGLE L0100N1504, 64 x 4 GB
    python benchmarks/plan_on_paper.py --gas 3.4e9 --seconds-per-particle 4.1e-6
"""

from __future__ import annotations

import argparse
import time
from types import SimpleNamespace

import numpy as np

from snapcheck.scale.cells import CellTable, TypeCells
from snapcheck.scale.engines import CHUNKS_PER_WORKER
from snapcheck.scale.memory import BYTES_PER_PARTICLE_BOUND, DASK_MEMORY_FRACTION, WORKER_BASELINE_BYTES
from snapcheck.scale.plan import COARSE_CELLS, READ_RATIO_TARGET, ChunkPlan, _bisect, read_ratio
from snapcheck.scale.refine import cell_estimates
from snapcheck.units import format_bytes, parse_memory

MPC = 1e6  # pc
VOID_CONTRAST = 0.1
"""Lowest density over the mean the supports follow (z = 0 void centres: delta ~ -0.9)."""


def gaussian_field(n: int, slope: float, rng) -> np.ndarray:
    """Unit-variance periodic Gaussian random field on n^3 cells with spectrum P(k) ~ k^-slope."""
    k = np.fft.fftfreq(n)
    kz = np.fft.rfftfreq(n)
    k2 = k[:, None, None] ** 2 + k[None, :, None] ** 2 + kz[None, None, :] ** 2
    k2[0, 0, 0] = np.inf
    amp = k2 ** (-slope / 4)
    white = np.fft.rfftn(rng.standard_normal((n, n, n)))
    g = np.fft.irfftn(white * amp, s=(n, n, n), axes=(0, 1, 2))
    return (g - g.mean()) / g.std()


def synthetic_table(n_gas: float, n_star: float, box_pc: float, cells: int, sigma: float, slope: float,
                    support_boost: float, n_ngb: float, seed: int) -> CellTable:
    """A binned :class:`CellTable` with clustered counts, whole-cell bounds and supports (see the module docstring)."""
    rng = np.random.default_rng(seed)
    w = np.exp(sigma * gaussian_field(cells, slope, rng) - 0.5 * sigma ** 2).reshape(-1)
    ncells = cells ** 3
    size = np.full(3, box_pc / cells)
    ijk = np.indices((cells,) * 3).reshape(3, -1).T.astype(np.int64)
    lo, hi = ijk * size, (ijk + 1) * size
    spacing = box_pc / n_gas ** (1 / 3)
    h_mean = (3 * n_ngb / (4 * np.pi)) ** (1 / 3) * spacing  # kernel support at the mean density
    types = {}
    for name, n, weights in (("gas", n_gas, w), ("stars", n_star, w ** 1.5)):
        if n <= 0:
            continue
        counts = rng.multinomial(int(n), weights / weights.sum()).astype(np.int64)
        occupied = counts > 0
        tlo, thi = np.where(occupied[:, None], lo, np.inf), np.where(occupied[:, None], hi, -np.inf)
        hmax = None
        if name == "gas":
            # the support follows the local density, floored at a void's (a cell of a few particles
            # has neighbours in the cells around it: its support is not set by its own count)
            contrast = np.maximum(counts / (n_gas / ncells), VOID_CONTRAST)
            hmax = np.where(occupied, support_boost * h_mean * contrast ** (-1 / 3), 0.0)
        types[name] = TypeCells(group=f"PartType{0 if name == 'gas' else 4}", counts=counts, lo=tlo, hi=thi,
                                present=np.ones((1, ncells), bool), hmax=hmax)
    return CellTable(dims=np.full(3, cells, np.int64), origin=np.zeros(3), size=size, ijk=ijk, types=types,
                     source="binned")


def stand_in(table: CellTable, box_pc: float):
    """What plan_chunks asks of a snapshot when it is given the table and no check: types, counts, box."""
    types = {name: SimpleNamespace(count=int(tc.counts.sum()), fields={"coordinates": None}, group=tc.group)
             for name, tc in table.types.items()}
    return SimpleNamespace(metadata=SimpleNamespace(particle_types=types), box_pc=np.full(3, box_pc))


def whole_cell_plan(table: CellTable, box_pc: float, limit: int, workers: int, bytes_per_particle: float,
                    linking_length_pc: float):
    """plan_chunks' steps up to its sub-cells, on the table alone: (plan, per-cell estimates, heavy, coarse).

    The budget and minimum chunk count of a Dask audit (:func:`snapcheck.scale.runner.plan_audit`:
    :data:`DASK_MEMORY_FRACTION` of the worker's limit less its own memory, at least
    :data:`CHUNKS_PER_WORKER` chunks per worker), the per-cell estimates and the bisection of
    :func:`snapcheck.scale.plan.plan_chunks`. Where plan_chunks would go on to split the heavy and
    coarse cells into sub-cells (it reads their positions), the plan returned is the whole-cell one.
    """
    planned_limit = int(DASK_MEMORY_FRACTION * limit)
    budget = planned_limit - WORKER_BASELINE_BYTES
    plan = ChunkPlan(snapshot=stand_in(table, box_pc), table=table, chunks=[], bytes_per_particle=bytes_per_particle,
                     memory_limit=planned_limit, chunk_budget=int(budget), ghost_margin=1.1,
                     linking_length=linking_length_pc, density_type="gas",
                     fof_type="stars" if "stars" in table.types else None)
    estimates = cell_estimates(plan)
    heavy = estimates * bytes_per_particle > budget
    coarse = estimates * bytes_per_particle > budget / COARSE_CELLS
    plan.chunks = _bisect(plan, budget, CHUNKS_PER_WORKER * workers)
    return plan, estimates, heavy, coarse


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--gas", type=float, default=1.5e9, help="gas particles")
    ap.add_argument("--star-fraction", type=float, default=0.1, help="stars per gas particle")
    ap.add_argument("--box-mpc", type=float, default=100.0, help="periodic box side [Mpc], physical (z = 0)")
    ap.add_argument("--files", type=int, default=256, help="member files (recorded; the plan is by position)")
    ap.add_argument("--cells", type=int, default=None, help="cells per side (default: the binning pass's rule)")
    ap.add_argument("--workers", type=int, default=64)
    ap.add_argument("--worker-memory", default="4GB")
    ap.add_argument("--sigma", type=float, default=2.0, help="lognormal width (ln) of the cell densities")
    ap.add_argument("--slope", type=float, default=2.0, help="spectral slope of the Gaussian field")
    ap.add_argument("--support-boost", type=float, default=2.0,
                    help="a cell's largest kernel support over the support at its mean density")
    ap.add_argument("--neighbours", type=float, default=58.0, help="SPH neighbour number (EAGLE: 58)")
    ap.add_argument("--bytes-per-particle", type=float, default=BYTES_PER_PARTICLE_BOUND,
                    help="peak bytes per particle read [B] (default: the planner's bound; a Dask plan measures it)")
    ap.add_argument("--seconds-per-particle", type=float, default=None,
                    help="measured core-seconds per gas particle of the chunked audit, for the projection")
    ap.add_argument("--linking-length-pc", type=float, default=25.0)
    ap.add_argument("--seed", type=int, default=2930)
    a = ap.parse_args()

    n_gas = a.gas
    cells = a.cells or int(np.clip(round((n_gas * (1 + a.star_fraction) / 2000) ** (1 / 3)), 4, 128))
    box_pc = a.box_mpc * MPC
    t0 = time.time()
    table = synthetic_table(n_gas, a.star_fraction * n_gas, box_pc, cells, a.sigma, a.slope, a.support_boost,
                            a.neighbours, a.seed)
    limit = parse_memory(a.worker_memory)
    plan, estimates, heavy, coarse = whole_cell_plan(table, box_pc, limit, a.workers, a.bytes_per_particle,
                                                     a.linking_length_pc)
    bpp = plan.bytes_per_particle
    gas = table.types["gas"]
    mean = n_gas / table.ncells
    owned = np.array([sum(c.counts.values()) for c in plan.chunks])
    est = np.array([sum(c.estimate.values()) for c in plan.chunks])
    peak = est.max() * bpp + WORKER_BASELINE_BYTES
    ratio = read_ratio(plan.chunks)
    print(f"synthetic table: {a.gas:.3g} gas + {a.star_fraction * a.gas:.3g} stars in a {a.box_mpc:g} Mpc box "
          f"({a.files} files), {cells}^3 cells of {box_pc / cells / 1e3:.0f} kpc; gas per cell: mean {mean:.0f}, "
          f"max {gas.counts.max()} ({gas.counts.max() / mean:.0f}x the mean), empty {np.mean(gas.counts == 0):.1%}; "
          f"largest support per cell: median {np.median(gas.hmax[gas.counts > 0]) / 1e3:.0f} kpc, "
          f"max {gas.hmax.max() / 1e3:.0f} kpc")
    print(f"plan for {a.workers} workers x {a.worker_memory}: budget {format_bytes(plan.chunk_budget)} per chunk "
          f"({DASK_MEMORY_FRACTION:.0%} of the limit less a {format_bytes(WORKER_BASELINE_BYTES)} worker), "
          f"{bpp:.0f} B per particle read, at least {CHUNKS_PER_WORKER * a.workers} chunks")
    print(f"cells a one-cell chunk of which exceeds the budget (heavy): {int(heavy.sum())}; coarse (> 1/{COARSE_CELLS} "
          f"of it): {int(coarse.sum())}; largest one-cell chunk {estimates.max():.3g} particles "
          f"({format_bytes(estimates.max() * bpp)})")
    print(f"whole-cell plan: {len(plan)} chunks ({len(plan) / a.workers:.1f} per worker); owned particles per chunk: "
          f"median {np.median(owned):.3g}, max {owned.max():.3g}; read (owned + ghosts, whole ghost cells): median "
          f"{np.median(est):.3g}, max {est.max():.3g}; ghost overhead {ratio - 1:.1%} of the owned particles")
    split = ratio > READ_RATIO_TARGET or heavy.any()
    print(f"estimated peak per worker: {format_bytes(peak)} ({peak / limit:.0%} of {a.worker_memory}: the largest "
          f"chunk {format_bytes(est.max() * bpp)} + the worker's {format_bytes(WORKER_BASELINE_BYTES)})"
          + (f"; plan_chunks would split {int((heavy | coarse).sum())} cells into sub-cells (read ratio "
             f"{ratio:.2f} > {READ_RATIO_TARGET}{' and heavy cells' if heavy.any() else ''}), reading their positions "
             "once: not done here" if split else ""))
    if a.seconds_per_particle:
        core_s = a.seconds_per_particle * n_gas
        print(f"projected: {core_s / 3600:.1f} core-hours ({a.seconds_per_particle:.3g} core-s per gas particle, "
              f"measured with its own ghost overhead, x {n_gas:.3g}; x {ratio:.2f} if every ghost read cost as much "
              f"as an owned particle: {core_s * ratio / 3600:.1f}); {core_s / a.workers / 60:.0f} min on "
              f"{a.workers} workers if the chunks balance")
    print(f"({time.time() - t0:.0f} s)")


if __name__ == "__main__":
    main()
