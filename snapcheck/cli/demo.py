"""``snapcheck demo``: two synthetic runs (large and tiny h_min) of one cloud, audited side by side."""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from ..errors import InvalidParameterError
from ._common import add_force, int_type, positive_quantity_type, stderr_is_terminal

__all__ = ["register", "run", "density_comparison"]

_EPILOG = """\
example:
  snapcheck demo -o demo/
      writes demo/snapshots/cloud_hmin_large.hdf5 and cloud_hmin_small.hdf5, the audit report
      demo/index.html (+ summary.json, figures/) and prints the density comparison

What it shows (Ploeckinger et al. 2023, sec. 3.1): the same cold clumpy cloud (2500 gas
particles of 1e5 Msun, T = 100 K, eps = 200 pc) is evolved for 32 Myr once with h_min_ratio
0.25 (h_min = 77.5 pc) and once with 1e-4. With the large h_min the collapsed clumps sit below
h_min and their stored SPH density is underestimated: recomputing it with h_min = 0 raises it
several-fold (3.6x for the densest 1 %). With the tiny h_min the ratio is 1.
Takes about 1 minute on 2 cores, plus numba compilation on the first run.
"""


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``demo`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "demo",
        help="synthesise two small runs (large and tiny h_min) and audit both",
        description="Synthesise two runs of the same cold clumpy cloud with snapcheck's built-in integrator, "
        "one with a large minimum smoothing length (h_min_ratio 0.25) and one with a tiny one (1e-4), "
        "audit both and write one report.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("-o", "--output", metavar="DIR", default="snapcheck-demo",
                   help="directory for the snapshots and the report (default: snapcheck-demo)")
    p.add_argument("-n", "--n-particles", type=int, default=2500, metavar="N",
                   help="gas particles per run (default: 2500; the cost grows as N^2)")
    p.add_argument("--t-end", type=positive_quantity_type("time", "--t-end"), default="32Myr", metavar="T",
                   help="end time of both runs (default: 32Myr, about 1.6 clump free-fall times)")
    p.add_argument("--seed", type=int_type("--seed", minimum=0, maximum=2**63 - 1), default=1,
                   help="seed of the shared initial conditions, an integer >= 0 (default: 1)")
    p.add_argument("--large-ratio", type=float, default=0.25, metavar="R",
                   help="h_min_ratio of the large-h_min run (default: 0.25)")
    p.add_argument("--small-ratio", type=float, default=1e-4, metavar="R",
                   help="h_min_ratio of the tiny-h_min run (default: 1e-4)")
    p.add_argument("--no-audit", action="store_true", help="only print the density comparison, write no report")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    add_force(p)
    p.set_defaults(func=run)
    return p


def density_comparison(snap) -> dict:
    """Recomputed (h_min = 0) over stored gas density of a snapshot.

    Returns
    -------
    dict
        ``median``, ``p99`` and ``max`` over all gas, ``densest_1pc_median`` (median over the
        1 % of the gas that is densest after the recomputation), ``fraction_at_h_min`` and the
        largest stored and recomputed ``nH_max_stored_cm3``, ``nH_max_recomputed_cm3``.
    """
    from .. import recompute_density
    from ..units import density_to_nH

    stored = density_to_nH(snap.gas.densities).to_value("cm**-3")
    recomputed = recompute_density(snap, h_min=0).nH.to_value("cm**-3")
    h = np.asarray(snap.gas.smoothing_lengths.to_value("pc"))
    h_min = float(snap.resolution.h_min.to_value("pc")) if snap.resolution.h_min is not None else 0.0
    fraction = float(np.mean(h <= h_min * (1 + 1e-6))) if h_min > 0 else 0.0
    return _ratio_statistics(stored, recomputed, fraction)


def _comparison_from_audit(snapshot_audit) -> dict:
    """The same numbers as :func:`density_comparison`, from arrays the audit already computed."""
    return _ratio_statistics(snapshot_audit.nH_stored, snapshot_audit.nH_recomputed,
                             snapshot_audit.fraction_at_h_min_number)


def _ratio_statistics(nH_stored, nH_recomputed, fraction_at_h_min: float) -> dict:
    stored = np.asarray(nH_stored, dtype=float)
    recomputed = np.asarray(nH_recomputed, dtype=float)
    ratio = recomputed / stored
    top = np.argsort(recomputed)[-max(1, len(recomputed) // 100):]
    return {
        "median": float(np.median(ratio)),
        "p99": float(np.percentile(ratio, 99)),
        "max": float(np.max(ratio)),
        "densest_1pc_median": float(np.median(ratio[top])),
        "fraction_at_h_min": float(fraction_at_h_min),
        "nH_max_stored_cm3": float(np.max(stored)),
        "nH_max_recomputed_cm3": float(np.max(recomputed)),
    }


def _stage_report(writer, result):
    """Stage the report files of ``result`` in ``writer`` (moved in when the transaction ends)."""
    from ..report import _figure_filename, render_pngs
    from ..report import csv as _csv
    from ..report.html import render_html
    from ..report.json_summary import summary_text

    pngs = render_pngs(result)
    for key, png in pngs.items():
        writer.path(f"figures/{_figure_filename(result, key)}").write_bytes(png)
    writer.path("summary.json").write_text(summary_text(result.summary), encoding="utf-8")
    writer.path("clumps.csv").write_text(_csv.clumps_csv(result), encoding="utf-8")
    writer.path("zones.csv").write_text(_csv.zones_csv(result), encoding="utf-8")
    writer.path("snapshots.csv").write_text(_csv.snapshots_csv(result), encoding="utf-8")
    writer.path("index.html").write_text(render_html(result, pngs), encoding="utf-8")
    return writer.directory / "index.html"


def run(args) -> int:
    """Run the demo; return the exit status."""
    import snapcheck

    from ..synth import setups
    from ..synth.run import synthesise, write_snapshot

    if args.n_particles < 400:
        raise InvalidParameterError("--n-particles", args.n_particles, "must be at least 400 (two clumps of 200)")
    for name, value in (("--large-ratio", args.large_ratio), ("--small-ratio", args.small_ratio)):
        if not 0 <= value < 1e6:
            raise InvalidParameterError(name, value, "must be >= 0 (and finite)")
    from .. import outputs

    out = os.path.abspath(args.output)
    snapshot_files = tuple(f"snapshots/cloud_hmin_{label}.hdf5" for label in ("large", "small"))
    # the directory is checked before any work: new, empty, or written by snapcheck (or --force)
    outputs.check_report_dir(args.output, option="-o", force=args.force,
                             files=(*snapshot_files, "index.html", "summary.json", "clumps.csv", "zones.csv",
                                    "snapshots.csv"), subdirs=("figures", "snapshots"))
    say = (lambda *a: None) if args.quiet else (lambda *a: print(*a, file=sys.stderr))
    progress = stderr_is_terminal() and not args.quiet

    from ..units import to_internal

    ics = setups.clumpy_cloud(args.n_particles, seed=args.seed)
    runs = {}
    t0 = time.perf_counter()
    for label, ratio in (("large", args.large_ratio), ("small", args.small_ratio)):
        say(f"snapcheck demo: run with h_min_ratio {ratio:g} ({len(ics)} gas particles, "
            f"{to_internal(args.t_end, 'time'):.0f} Myr)")
        runs[label] = synthesise("clumpy_cloud", h_min_ratio=ratio, t_end=args.t_end, seed=args.seed,
                                 n_particles=args.n_particles, initial=ics, progress=progress)
        say(f"  {runs[label].steps} steps, {time.perf_counter() - t0:.0f} s")

    # one transaction: the snapshots are moved in, audited where they stay, then the report is
    # written; any failure (or Ctrl-C) restores the directory as it was
    report = None
    with outputs.ReportWriter(out, kind="demo", force=args.force, option="-o") as writer:
        for label, rel in zip(("large", "small"), snapshot_files):
            write_snapshot(writer.path(rel), runs[label], format="swift")
        writer.commit()
        paths = {label: os.path.join(out, rel) for label, rel in zip(("large", "small"), snapshot_files)}
        say(f"snapcheck demo: wrote {paths['large']} and {paths['small']}")
        snaps = {label: snapcheck.open(path) for label, path in paths.items()}
        if args.no_audit:
            comparison = {label: density_comparison(s) for label, s in snaps.items()}
        else:
            say("snapcheck demo: auditing both runs")
            result = snapcheck.audit([snaps["large"], snaps["small"]], progress=progress)
            report = _stage_report(writer, result)
            # the audit has recomputed every density already: reuse its arrays
            comparison = dict(zip(("large", "small"), map(_comparison_from_audit, result.snapshots)))
    if not args.quiet:
        print("recomputed (h_min = 0) / stored gas density:")
        print(f"  {'run':<28}{'at h_min':>9}{'median':>9}{'p99':>9}{'max':>9}{'densest 1%':>12}")
        for label, ratio in (("large", args.large_ratio), ("small", args.small_ratio)):
            c = comparison[label]
            print(f"  {f'h_min_ratio {ratio:g}':<28}{100 * c['fraction_at_h_min']:>8.1f}%{c['median']:>9.3g}"
                  f"{c['p99']:>9.3g}{c['max']:>9.3g}{c['densest_1pc_median']:>12.3g}")
        big, small = comparison["large"]["densest_1pc_median"], comparison["small"]["densest_1pc_median"]
        print(f"With the large h_min the densest 1 % of the gas is {big:.1f}x denser than stored; with the tiny "
              f"h_min {small:.3f}x.")
        if report is not None:
            print(f"report: {os.path.join(str(report), 'index.html') if os.path.isdir(str(report)) else report}")
        print(f"total {time.perf_counter() - t0:.0f} s")
    return 0
