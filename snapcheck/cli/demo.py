"""``snapcheck demo``: two synthetic runs (large and tiny h_min) of one cloud, audited side by side."""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from .._lazy import lazy_module
from ..errors import InvalidParameterError
from ..units import format_number
from ._common import add_force, int_type, positive_quantity_type, stderr_is_terminal

unyt = lazy_module("unyt")  # imported on first use: building the parser needs no unyt

__all__ = ["register", "run", "density_comparison", "clump_numbers", "DEMO_CLOUD", "SCAN_RATIOS"]

DEMO_OUTPUTS = 4
"""Snapshots per demo run (t = 0, 24, 48, 72 Myr)."""
DEMO_SF_EFFICIENCY = 0.2
"""e_sf of the demo runs (eq. 14): 20 %, so that a 72 Myr run turns a good part of the dense gas into stars."""
DEMO_SF_CRITERION = "jeans"
"""Star-formation criterion of the demo runs: the paper's thresholds and Jeans instability at the particle's own
SPH density (:func:`snapcheck.synth.integrator.jeans_mass`)."""
DEMO_TEMPERATURE_K = 100.0
"""Gas temperature of the demo cloud below the stiffening density [K]."""
DEMO_STIFFENING_NH = 1.0
"""[cm^-3] Above this n_H the demo gas stiffens, P = c_s^2 rho (1 + rho / rho_c): an effective equation of state."""
DEMO_STIFFENING_GAMMA = 2.0
DEMO_CLOUD = {"nH_clump": 5.0, "nH_cloud": 0.1, "particles_per_clump": 200}
"""The clumpy cloud of the demo (n_H in cm^-3)."""
SCAN_RATIOS = (1.0, 0.5, 0.25, 0.1, 1e-4)
"""h_min_ratio values of ``snapcheck demo --scan``."""

_EPILOG = """\
example:
  snapcheck demo -o demo/
      writes demo/snapshots/cloud_hmin_large_0000.hdf5 ... _0003.hdf5 and cloud_hmin_small_*.hdf5,
      the audit report demo/index.html (+ summary.json, figures/) and prints the numbers
  snapcheck demo --scan -o scan/
      the same cloud at h_min_ratio 1, 0.5, 0.25, 0.1 and 1e-4, one report with the h_min scan figure

What it shows (Ploeckinger et al. 2023, sec. 3.1 and 4): the same cold clumpy cloud (2000 gas
particles of 1e5 Msun, 100 K with a barotropic stiffening above n_H = 1 cm^-3, eps = 200 pc,
star formation of eq. 14 with e_sf = 0.2 where the gas is Jeans-unstable below its kernel support)
is evolved for 72 Myr once with h_min_ratio 0.5 (h_min = 155 pc) and once with 1e-4, four outputs
each. With the large h_min the clumps collapse below h_min, where their stored SPH density (and so
their pressure) is underestimated: recomputing it with h_min = 0 raises it by a factor of several
hundred, the gas stays unstable at the kernel scale and turns into stellar clumps; the report
shows the gas in the runaway zone, the clumps and their time series. The densities of the
tiny-h_min run are right (ratio 1): its dense gas is Jeans-stable, and its stars form no clumps.
See docs/synth.md for the measured numbers.
Takes about 2-4 minutes on 2 cores, plus numba compilation on the first run.
"""


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``demo`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "demo",
        help="synthesise two small runs (large and tiny h_min) and audit both",
        description="Synthesise two runs of the same cold clumpy cloud with snapcheck's built-in integrator, "
        "one with a large minimum smoothing length (h_min_ratio 0.5 by default) and one with a tiny one (1e-4), "
        "audit both and write one report.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("-o", "--output", metavar="DIR", default="snapcheck-demo",
                   help="directory for the snapshots and the report (default: snapcheck-demo)")
    p.add_argument("-n", "--n-particles", type=int, default=2000, metavar="N",
                   help="gas particles per run (default: 2000; the cost grows as N^2)")
    p.add_argument("--t-end", type=positive_quantity_type("time", "--t-end"), default="72Myr", metavar="T",
                   help="end time of both runs (default: 72Myr, about 4 free-fall times of the initial clumps)")
    p.add_argument("--seed", type=int_type("--seed", minimum=0, maximum=2**63 - 1), default=1,
                   help="seed of the shared initial conditions, an integer >= 0 (default: 1)")
    p.add_argument("--large-ratio", type=float, default=0.5, metavar="R",
                   help="h_min_ratio of the large-h_min run (default: 0.5, h_min = 155 pc)")
    p.add_argument("--small-ratio", type=float, default=1e-4, metavar="R",
                   help="h_min_ratio of the tiny-h_min run (default: 1e-4)")
    p.add_argument("--outputs", type=int, default=DEMO_OUTPUTS, metavar="N",
                   help=f"snapshots per run, evenly spaced from t = 0 (default: {DEMO_OUTPUTS}; the report draws "
                   "their time series)")
    p.add_argument("--sf-efficiency", type=float, default=DEMO_SF_EFFICIENCY, metavar="E",
                   help=f"star formation efficiency e_sf of eq. 14 (default: {DEMO_SF_EFFICIENCY:g}, chosen so "
                   "the demo forms stars in its short run; the paper's runs use 0.0032)")
    p.add_argument("--sf-criterion", choices=("threshold", "jeans"), default=DEMO_SF_CRITERION,
                   help=f"star formation criterion (default: {DEMO_SF_CRITERION}: gas forms stars only where its "
                   "particle mass exceeds its Jeans mass at its own SPH density and pressure; threshold: the "
                   "paper's n_H > 0.1 cm^-3 and T < 1000 K only)")
    p.add_argument("--scan", action="store_true",
                   help="instead of the two runs, run the same cloud once per --scan-ratios value and draw "
                   "M_zone and the fraction of new stars in clumps against h_min (about 5-8 minutes)")
    p.add_argument("--scan-ratios", default=",".join(f"{r:g}" for r in SCAN_RATIOS), metavar="R1,R2,...",
                   help=f"h_min_ratio values of --scan (default: {','.join(f'{r:g}' for r in SCAN_RATIOS)})")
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
    arrays = snapshot_audit.arrays
    return _ratio_statistics(arrays.nH_stored, arrays.nH_recomputed, snapshot_audit.gas.fraction_at_h_min_number)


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


def _run_pairs(args):
    """(label, h_min_ratio) of the runs to make."""
    if args.scan:
        from .synth import parse_scan

        return [(f"{r:g}", r) for r in parse_scan(f"h_min_ratio={args.scan_ratios}")]
    return [("large", args.large_ratio), ("small", args.small_ratio)]


def _stage_report(writer, result):
    """Stage the report files of ``result`` in ``writer`` (moved in when the transaction ends)."""
    from ..report import report_files

    for rel, data in report_files(result).items():
        path = writer.path(rel)
        if isinstance(data, bytes):
            path.write_bytes(data)
        else:
            path.write_text(data, encoding="utf-8")
    return writer.directory / "index.html"


def run(args) -> int:
    """Run the demo (or, with ``--scan``, the h_min scan); return the exit status."""
    from .. import outputs as owned
    from ..kernel_families import SYNTH_MODULES, families_for
    from ..synth.run import output_paths
    from .notices import CompileNotice

    if args.n_particles < 400:
        raise InvalidParameterError("--n-particles", args.n_particles, "must be at least 400 (two clumps of 200)")
    for name, value in (("--large-ratio", args.large_ratio), ("--small-ratio", args.small_ratio)):
        if not 0 <= value < 1e6:
            raise InvalidParameterError(name, value, "must be >= 0 (and finite)")
    if args.outputs < 1:
        raise InvalidParameterError("--outputs", args.outputs, "must be at least 1")
    if not 0 <= args.sf_efficiency <= 1:
        raise InvalidParameterError("--sf-efficiency", args.sf_efficiency, "must be between 0 and 1")
    pairs = _run_pairs(args)
    outputs = 1 if args.scan else args.outputs
    out = os.path.abspath(args.output)
    stems = {label: (f"cloud_hmin{label}" if args.scan else f"cloud_hmin_{label}") for label, _ in pairs}
    rel_paths = {label: output_paths(f"snapshots/{stem}.hdf5", outputs, "swift") for label, stem in stems.items()}
    # the directory is checked before any work: new, empty, or written by snapcheck (or --force)
    owned.check_report_dir(args.output, option="-o", force=args.force,
                           files=(*(p for v in rel_paths.values() for p in v), "index.html", "summary.json",
                                  "clumps.csv", "zones.csv", "snapshots.csv"), subdirs=("figures", "snapshots"))
    say = (lambda *a: None) if args.quiet else (lambda *a: print(*a, file=sys.stderr))
    with CompileNotice(enabled=not args.quiet, families=families_for(stars=True, chunked=False),
                       extra_modules=SYNTH_MODULES):
        return _run_demo(args, pairs, outputs, out, stems, say)


def _run_demo(args, pairs, outputs, out, stems, say) -> int:
    """Synthesise the runs, write their snapshots, audit them and write the report (see :func:`run`)."""
    import snapcheck

    from .. import outputs as owned
    from ..pipeline import LogProgress, TerminalProgress
    from ..synth import setups
    from ..synth.run import output_paths, synthesise, write_snapshot
    from ..units import to_internal

    progress = not args.quiet and stderr_is_terminal()
    audit_progress = None if args.quiet else TerminalProgress() if progress else LogProgress()

    ics = setups.clumpy_cloud(args.n_particles, seed=args.seed, **DEMO_CLOUD)
    t_end = to_internal(args.t_end, "time")
    runs = {}
    t0 = time.perf_counter()
    for label, ratio in pairs:
        say(f"snapcheck demo: run with h_min_ratio {ratio:g} ({len(ics)} gas particles, {t_end:.0f} Myr, "
            f"e_sf = {args.sf_efficiency:g}, {args.sf_criterion} criterion, {outputs} output{'s' if outputs > 1 else ''})")
        runs[label] = synthesise("clumpy_cloud", h_min_ratio=ratio, t_end=args.t_end, seed=args.seed,
                                 n_particles=args.n_particles, initial=ics, progress=progress, cloud=DEMO_CLOUD,
                                 temperature=DEMO_TEMPERATURE_K * unyt.K,
                                 stiffening_nH=DEMO_STIFFENING_NH * unyt.cm**-3,
                                 stiffening_gamma=DEMO_STIFFENING_GAMMA, star_formation=True,
                                 sf_efficiency=args.sf_efficiency, sf_criterion=args.sf_criterion,
                                 outputs=outputs)
        say(f"  {runs[label].steps} steps, {int((~runs[label].particles.is_gas).sum())} stars formed, "
            f"{time.perf_counter() - t0:.0f} s")

    labels = [label for label, _ in pairs]
    report = None
    finals = {}
    # one transaction: the snapshots are moved in, audited where they stay, then the report is
    # written; any failure (or Ctrl-C) restores the directory as it was
    with owned.ReportWriter(out, kind="demo", force=args.force, option="-o") as writer:
        paths = {}
        for label in labels:
            parts = runs[label].output_runs()
            rels = output_paths(f"snapshots/{stems[label]}.hdf5", len(parts), "swift")
            for rel, one in zip(rels, parts, strict=True):
                write_snapshot(writer.path(rel), one, format="swift")
            paths[label] = [os.path.join(out, rel) for rel in rels]
        writer.commit()
        for label in labels:
            say(f"snapcheck demo: wrote {_describe(paths[label])}")
        if args.no_audit:
            comparison = {label: density_comparison(snapcheck.open(paths[label][-1])) for label in labels}
        else:
            say(f"snapcheck demo: auditing {sum(len(v) for v in paths.values())} snapshots")
            snaps = [snapcheck.open(path) for label in labels for path in paths[label]]
            result = snapcheck.audit(snaps, progress=audit_progress)
            _note_star_formation(result, args)
            report = _stage_report(writer, result)
            by_file = {os.path.abspath(a.info.filename): a for a in result.snapshots}
            finals = {label: by_file[os.path.abspath(paths[label][-1])] for label in labels}
            # the audit has recomputed every density already: reuse its arrays
            comparison = {label: _comparison_from_audit(a) for label, a in finals.items()}
    if not args.quiet:
        _print_summary(pairs, comparison, finals, args, report, time.perf_counter() - t0, stems)
    return 0


def _note_star_formation(result, args) -> None:
    """Add the demo's star-formation settings to every snapshot's notes (the report lists them)."""
    import dataclasses

    how = ("where the gas is Jeans-unstable below its kernel support (softened Jeans length < gamma_k h at its "
           "SPH density and pressure)" if args.sf_criterion == "jeans" else "above n_H = 0.1 cm^-3 and below 1000 K")
    note = (f"synthetic run (snapcheck demo): star formation of eq. 14 with e_sf = {args.sf_efficiency:g} (the paper's "
            f"runs: 0.0032) {how}; no feedback")
    result.snapshots = [dataclasses.replace(a, notes=(*a.notes, note)) for a in result.snapshots]


def _describe(paths) -> str:
    return paths[0] if len(paths) == 1 else f"{paths[0]} ... {os.path.basename(paths[-1])}"


def clump_numbers(snapshot_audit) -> dict:
    """Stars formed, clumps and the mass in them for one audited snapshot (Msun)."""
    c = snapshot_audit.clumps.table
    formed = float(np.sum(snapshot_audit.figure_data.star_map.get("masses_Msun", np.zeros(0))))
    in_clumps = float(c["mass_Msun"].sum()) if len(c) else 0.0
    return {"clumps": int(snapshot_audit.clumps.counts.get("count", 0)), "clump_mass_Msun": in_clumps,
            "formed_mass_Msun": formed, "fraction_in_clumps": in_clumps / formed if formed > 0 else 0.0,
            "zone_recomputed_Msun": snapshot_audit.gas.zone_mass_Msun("recomputed"),
            "zone_stored_Msun": snapshot_audit.gas.zone_mass_Msun("stored")}


def headlines(pairs, finals, stems) -> list:
    """One verdict line per run, naming the run and its last output (not the initial conditions)."""
    lines = []
    for label, ratio in pairs:
        a = finals[label]
        t = "" if a.info.time_Myr is None else f", t = {format_number(a.info.time_Myr, 3, 'Myr')}"
        lines.append(f"{stems[label]} (h_min_ratio {ratio:g}; last output {a.name}{t}): {a.verdict.sentence}")
    return lines


def _print_summary(pairs, comparison, finals, args, report, elapsed, stems):
    num = format_number
    print("recomputed (h_min = 0) / stored gas density at the end of each run:")
    print(f"  {'run':<28}{'at h_min':>9}{'median':>9}{'p99':>9}{'max':>9}{'densest 1%':>12}")
    for label, ratio in pairs:
        c = comparison[label]
        print(f"  {f'h_min_ratio {ratio:g}':<28}{100 * c['fraction_at_h_min']:>8.1f}%{num(c['median']):>9}"
              f"{num(c['p99']):>9}{num(c['max']):>9}{num(c['densest_1pc_median']):>12}")
    if finals:
        print(f"stars and clumps at the end of each run (e_sf = {args.sf_efficiency:g}; FoF 25 pc, >= 50 members;"
              " masses in Msun):")
        print(f"  {'run':<28}{'new stars':>12}{'clumps':>8}{'in clumps':>12}{'fraction':>10}{'M_zone rec':>12}"
              f"{'M_zone st':>11}")
        for label, ratio in pairs:
            n = clump_numbers(finals[label])
            print(f"  {f'h_min_ratio {ratio:g}':<28}{num(n['formed_mass_Msun']):>12}{n['clumps']:>8d}"
                  f"{num(n['clump_mass_Msun']):>12}{n['fraction_in_clumps']:>10.2f}"
                  f"{num(n['zone_recomputed_Msun']):>12}{num(n['zone_stored_Msun']):>11}")
    if not args.scan and len(pairs) == 2:
        big, small = comparison["large"]["densest_1pc_median"], comparison["small"]["densest_1pc_median"]
        print(f"With the large h_min the densest 1 % of the gas is {big:.1f}x denser than stored; with the tiny "
              f"h_min {small:.3f}x.")
    if finals:
        print("verdict of each run, at its last output:")
        for line in headlines(pairs, finals, stems):
            print(f"  {line}")
    if report is not None:
        print(f"report: {os.path.join(str(report), 'index.html') if os.path.isdir(str(report)) else report}")
    print(f"total {elapsed:.0f} s")
