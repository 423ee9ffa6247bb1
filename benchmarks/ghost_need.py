"""How many of a chunked plan's density ghosts the owned particles need: kept, read and needed, per chunk.

For each chunk of ``plan_chunks(SNAPSHOT, LIMIT)`` (the chunked audit's density pass: ghost width
``ghost_margin`` x each owned cell's largest stored support), the gas positions it reads (owned and
ghost candidates, in rows), the ghosts it keeps, and the ghosts within the solved kernel support H of at least one owned particle
(h_min -> 0, tolerance 1e-10), which are all the density of the owned particles uses. The gap
between kept and needed is what a per-particle ghost selection could save; the needed ones are the
floor of any chunked density's ghost reads (docs/scale.md, "Where the targets stand").

    python benchmarks/ghost_need.py /tmp/bench_scale/galaxy_3000000_swift 500MB --baseline 300MB

Prints one line per chunk and the totals.
"""

import argparse

import numpy as np
from scipy.spatial import cKDTree

from snapcheck.io import open as open_snapshot
from snapcheck.io.rows import READS, reset_read_stats
from snapcheck.scale import plan_chunks
from snapcheck.scale.density import KEYS, OWNED_KEYS, _solve
from snapcheck.scale.ghosts import read_chunk
from snapcheck.units import parse_memory


def needed_ghosts(x: np.ndarray, support: np.ndarray, n_owned: int, box=None) -> int:
    """Ghost rows (x[n_owned:]) within ``support`` [pc] of at least one owned row (x[:n_owned])."""
    ghosts = x[n_owned:]
    if ghosts.size == 0:
        return 0
    tree = cKDTree(ghosts if box is None else np.mod(ghosts, box), boxsize=box)
    owned = x[:n_owned] if box is None else np.mod(x[:n_owned], box)
    need = np.zeros(len(ghosts), bool)
    for found in tree.query_ball_point(owned, support, workers=-1):
        need[found] = True
    return int(need.sum())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("snapshot")
    ap.add_argument("limit", help="the memory limit, e.g. 500MB")
    ap.add_argument("--baseline", default="300MB", help="the process's memory before the first chunk")
    ap.add_argument("--bytes-per-particle", type=float, default=206.0, help="as the audit measured it")
    args = ap.parse_args()
    snap = open_snapshot(args.snapshot)
    plan = plan_chunks(snap, args.limit, baseline=parse_memory(args.baseline),
                       bytes_per_particle=args.bytes_per_particle, linking_length=25.0)
    hmax = plan.table.types[plan.density_type].hmax
    box = None if plan.box is None else np.asarray(plan.box, np.float64)
    totals = np.zeros(4, np.int64)
    print(f"{len(plan.chunks)} chunks; columns: owned, positions read (rows), ghosts kept, ghosts needed")
    for chunk in plan.chunks:
        cells = np.asarray(chunk.cells, np.int64)
        widths = np.maximum(hmax[cells] * plan.ghost_margin, 1e-9)
        reset_read_stats()
        data = read_chunk(plan, chunk, plan.density_type, list(KEYS), widths, owned_only=OWNED_KEYS)
        rows_read = sum(v for (_, d), v in READS.read.items() if d.endswith("/Coordinates")) // 24
        n = data.n_owned
        res = _solve(plan, data, np.arange(n), 0.0, None, 1e-10)
        need = needed_ghosts(data.columns["coordinates"], res.kernel_support.to_value("pc")[:n], n, box)
        row = np.array([n, rows_read, data.n_read - n, need])
        totals += row
        print(f"chunk {chunk.index:3d}: " + "  ".join(f"{v:10,d}" for v in row))
    owned = max(1, int(totals[0]))
    print("total    : " + "  ".join(f"{v:10,d}" for v in totals)
          + f"   (kept {totals[2] / owned:.3f}, needed {totals[3] / owned:.3f} per owned particle)")


if __name__ == "__main__":
    main()
