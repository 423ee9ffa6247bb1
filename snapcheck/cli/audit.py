"""``snapcheck audit``: audit snapshots for artificial clumping and write the report."""

from __future__ import annotations

import argparse
import os
import shutil
import sys

from ..errors import InvalidParameterError
from ..units import format_number
from ._common import (
    add_force,
    int_type,
    positive_quantity_type,
    reading,
    stderr_is_terminal,
    write_json,
)

__all__ = ["register", "run"]

_EPILOG = """\
examples:
  snapcheck audit snap_0100.hdf5 -o audit/
      write audit/index.html (open it in a browser), summary.json, clumps.csv, zones.csv, figures/
  snapcheck audit run/snap_00*.hdf5 -o audit/ --json - -q
      one report for several snapshots (comparison table; a time series if they are one run),
      and the summary on stdout for a script
  snapcheck audit snap_0100.hdf5 --h-min-ratio 0.25 --softening 200pc --fail-if-zone-mass 1e8Msun
      override what the file records; exit 3 when more than 1e8 Msun of gas is in the zone

exit status: 0 audited, 2 bad usage, unreadable input or an output that may not be written
(nothing written), 3 the --fail-if-zone-mass threshold was crossed (the report is still written),
4 the audit could not judge a snapshot (status "undetermined": too few gas particles, or densities
that did not converge; the report says why).
The report directory must be new, empty or an earlier snapcheck report (only the files snapcheck
wrote there are replaced); --force writes into any directory, still deleting nothing of yours.
The criteria are those of Ploeckinger et al. (2023, MNRAS 528, 2930); see docs/guide.md.
"""


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``audit`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "audit",
        help="audit snapshots for artificial clumping and write a report",
        description="Recompute the gas densities as if h_min were 0, measure the gas mass in the runaway "
        "collapse zone (stored vs recomputed densities), find stellar clumps with friends-of-friends and "
        "write a report (index.html, summary.json, clumps.csv, zones.csv, figures/*.png) with a verdict "
        "and recommended resolution parameters.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("snapshots", nargs="+", metavar="SNAP", help="snapshot file(s): SWIFT, Gadget-2/3/4, EAGLE, "
                   "GIZMO, Arepo HDF5; several make one report")
    p.add_argument("-o", "--output", metavar="DIR", default=None,
                   help="report directory (default: audit/ in the current directory, unless --json is given)")
    p.add_argument("--json", metavar="FILE", default=None, help="also write summary.json to FILE ('-' for stdout); "
                   "with --json and no -o, no report directory is written")
    g = p.add_argument_group("resolution overrides (replace what the file records; the report says so)")
    g.add_argument("--particle-mass", metavar="M", type=positive_quantity_type("mass", "--particle-mass"),
                   help="baryon particle mass m_B, e.g. 1e5Msun")
    g.add_argument("--softening", metavar="L", type=positive_quantity_type("length", "--softening"),
                   help="Plummer-equivalent gravitational softening epsilon, e.g. 250pc")
    g.add_argument("--h-min", metavar="L", type=positive_quantity_type("length", "--h-min", allow_zero=True),
                   help="minimum smoothing length in SWIFT's h convention, e.g. 77.5pc")
    g.add_argument("--h-min-ratio", metavar="R", type=float,
                   help="SWIFT's SPH:h_min_ratio; h_min = R x 3 epsilon / gamma_k (give this or --h-min)")
    g.add_argument("--eta", metavar="ETA", type=float, help="eta_res, smoothing length over mean separation "
                   "(SWIFT default 1.2348)")
    g.add_argument("--kernel", metavar="NAME", help="SPH kernel: wendland_c2, cubic_spline, quintic_spline, ...")
    a = p.add_argument_group("analysis")
    a.add_argument("--linking-length", metavar="L", type=positive_quantity_type("length", "--linking-length"),
                   default=None, help="FoF linking length on stars (default 25pc, as in the paper)")
    a.add_argument("--min-members", metavar="N", type=int_type("--min-members", minimum=2), default=None,
                   help="minimum stars per clump (default 50 (m_B/1e5 Msun)^-1/2: 50 for 1e5 Msun, 18 for 8e5 Msun)")
    a.add_argument("--condition-ii", choices=("fit", "root", "exact", "paper_eq10"), default="fit",
                   help="how lambda_J,s < h_min is evaluated: fit (eq. A36, default), root (eq. A35), exact free fall, or the "
                   "paper's eq. 10 approximation")
    a.add_argument("--n-sim-max", metavar="N", type=positive_quantity_type("number_density", "--n-sim-max"),
                   default=None, help="highest density the run should resolve, n_sim,max of eq. 11, e.g. 1e4cm**-3: "
                   "h_min is recommended at it (default 1e4cm**-3) and, separately, at the highest recomputed density")
    a.add_argument("--workers", metavar="N", type=int_type("--workers", minimum=1, maximum=4096, allow=(-1,)),
                   default=None, help="threads for the density recomputation "
                   "(default: all cores)")
    a.add_argument("--quick", action="store_true", help="recompute only the particles whose h equals h_min "
                   "(the others are unchanged in a gather SPH density)")
    a.add_argument("--fail-if-zone-mass", metavar="M", type=positive_quantity_type("mass", "--fail-if-zone-mass",
                   allow_zero=True), default=None,
                   help="exit 3 if any snapshot has more recomputed gas mass than M in the runaway zone, e.g. 1e8Msun")
    _add_scale_options(p)
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors; only the exit status")
    add_force(p)
    p.set_defaults(func=run)
    return p


# --- large snapshots: chunks, Dask, a sub-volume (snapcheck.scale; docs/scale.md) -------------------
def _add_scale_options(p) -> None:
    s = p.add_argument_group("large snapshots (spatial chunks with ghost layers; docs/scale.md)")
    s.add_argument("--memory-limit", metavar="BYTES", default=None,
                   help="audit in chunks so that no process of the audit exceeds this resident memory, e.g. 2GB "
                   "(default: in memory, unless the snapshot needs more than 8GB)")
    s.add_argument("--dask", metavar="SPEC", default=None,
                   help="run the chunks on Dask: local:N (a LocalCluster of N worker processes) or a scheduler "
                   "address tcp://host:8786; needs pip install 'snapcheck[dask]'")
    s.add_argument("--region", metavar="SHAPE", type=_region_type, default=None,
                   help="audit only the gas in sphere=X,Y,Z,R or box=X0,Y0,Z0,X1,Y1,Z1, numbers in the unit that "
                   "ends the list (default kpc), e.g. sphere=5,5,5,1.5kpc or box=0,0,0,2000,2000,2000pc")
    s.add_argument("--density-tolerance", metavar="TOL", type=float, default=None,
                   help="relative tolerance of the h-rho solve (default 1e-10; SWIFT's own is 1e-4)")
    s.add_argument("--max-readers", metavar="N", type=int_type("--max-readers", minimum=1), default=None,
                   help="at most N processes of this machine (this one, its Dask workers, other snapcheck runs) "
                   "read snapshot files at once, e.g. 4 on a shared file system (default: no limit)")
    s.add_argument("--particles", action="store_true",
                   help="also write per-particle audit files into DIR/particles/: for every snapshot file an HDF5 "
                   "file in its particle order (recomputed density and smoothing length in the snapshot's units, "
                   "h/h_min, runaway-zone and h_min flags) and a virtual file overlaying them on the snapshot; "
                   "needs -o DIR")
    s.add_argument("--resume", action="store_true",
                   help="continue a chunked audit that was stopped (killed, Ctrl-C): reuse the chunk results it "
                   "wrote into DIR/.snapcheck-checkpoints for the same input files and options, compute the rest "
                   "(the numbers are those of an uninterrupted run); needs -o DIR. A chunked audit with -o always "
                   "writes them, and removes them once the report is written")


def _region_type(text: str) -> dict:
    """``sphere=X,Y,Z,R[unit]`` or ``box=X0,Y0,Z0,X1,Y1,Z1[unit]`` -> make_region keywords (unyt)."""
    import re

    import unyt

    shape, _, rest = text.partition("=")
    m = re.fullmatch(r"\s*([-+0-9.eE,\s]+?)\s*([A-Za-z]+)?\s*", rest)
    n_want = {"sphere": 4, "box": 6}.get(shape.strip())
    if n_want is None or m is None:
        raise argparse.ArgumentTypeError(f"{text!r}: expected sphere=X,Y,Z,R or box=X0,Y0,Z0,X1,Y1,Z1 (unit at the end)")
    try:
        values = [float(v) for v in m.group(1).split(",")]
        unit = unyt.Unit(m.group(2) or "kpc")
    except (ValueError, unyt.exceptions.UnitParseError):
        raise argparse.ArgumentTypeError(f"{text!r}: numbers separated by commas, then a length unit") from None
    if len(values) != n_want or unit.dimensions != unyt.dimensions.length:
        raise argparse.ArgumentTypeError(f"{text!r}: {shape} needs {n_want} numbers and a length unit")
    q = unyt.unyt_array(values, unit)
    if shape.strip() == "sphere":
        if not q[3] > 0:
            raise argparse.ArgumentTypeError(f"{text!r}: the radius must be positive")
        return {"centre": q[:3], "radius": q[3]}
    if not (q[3:] > q[:3]).all():
        raise argparse.ArgumentTypeError(f"{text!r}: the upper corner must exceed the lower one on every axis")
    return {"box": (q[:3], q[3:])}


def _scale_kwargs(args) -> dict:
    out = {k: v for k, v in (("memory_limit", args.memory_limit), ("client", args.dask),
                                ("region", args.region)) if v is not None}
    if args.density_tolerance is not None:
        out["density_tolerance"] = args.density_tolerance
    out["memory_scope"] = "process"  # this process is the audit: the limit bounds all of it
    return out


def _checkpoints(args, output, snaps):
    """The checkpoint directory of this audit (``output``/.snapcheck-checkpoints), or None.

    A chunked audit (a memory limit, Dask, a region, a snapshot too large for memory, or
    ``--resume``) with a report directory keeps its chunk records there, so that a stopped run can
    be resumed with ``--resume``.
    """
    from ..outputs import CHECKPOINTS
    from ..units import DEFAULT_MEMORY_BUDGET, IN_MEMORY_BYTES_PER_GAS

    if args.resume and output is None:
        raise InvalidParameterError("--resume", True, "needs -o DIR, the report directory whose checkpoints to resume")
    if output is None:
        return None
    large = any(s.particle_counts.get("gas", 0) * IN_MEMORY_BYTES_PER_GAS > DEFAULT_MEMORY_BUDGET for s in snaps)
    chunked = args.resume or large or any(v is not None for v in (args.memory_limit, args.dask, args.region))
    return os.path.join(output, CHECKPOINTS) if chunked else None


def _overrides(args) -> dict:
    if args.h_min is not None and args.h_min_ratio is not None:
        raise InvalidParameterError("--h-min-ratio", args.h_min_ratio, "give --h-min or --h-min-ratio, not both")
    if args.h_min_ratio is not None and not 0 <= args.h_min_ratio < 1e6:
        raise InvalidParameterError("--h-min-ratio", args.h_min_ratio, "must be >= 0 (and finite)")
    if args.eta is not None and not 0 < args.eta < 1e3:
        raise InvalidParameterError("--eta", args.eta, "must be positive (and finite)")
    if args.min_members is not None and args.min_members < 2:
        raise InvalidParameterError("--min-members", args.min_members, "must be at least 2")
    if args.workers is not None and args.workers < 1 and args.workers != -1:
        raise InvalidParameterError("--workers", args.workers, "must be positive (or -1 for all cores)")
    out = {"particle_mass": args.particle_mass, "softening": args.softening, "h_min": args.h_min,
           "h_min_ratio": args.h_min_ratio, "eta": args.eta, "kernel": args.kernel}
    return {k: v for k, v in out.items() if v is not None}


def run(args) -> int:
    """Run ``snapcheck audit``; return the exit status (0, 3 for a crossed threshold, 4 undetermined)."""
    import unyt

    from .. import outputs
    from ..io.rows import limit_readers
    from ..pipeline import audit, open_all
    from ..report import write_report

    overrides = _overrides(args)
    output = args.output if args.output is not None else (None if args.json else "audit")

    def check_outputs(inputs):
        if output is not None:
            outputs.check_report_dir(output, option="-o", force=args.force, inputs=inputs)
        outputs.check_file(args.json, option="--json", kind="audit", force=args.force, inputs=inputs)

    # every output location is checked before any input is read, and again against every member
    # file once the inputs are open; every input is opened and its resolution checked before any work
    check_outputs(args.snapshots)
    snaps = []
    for path in args.snapshots:
        with reading(path):
            snaps.extend(open_all([path], overrides, source="command line"))
    inputs = [*args.snapshots, *outputs.input_files(snaps)]
    check_outputs(inputs)
    limit_readers(args.max_readers)  # this process's reads and, through the chunked audit, its workers'
    checkpoints = _checkpoints(args, output, snaps)
    if args.particles and output is None:
        raise InvalidParameterError("--particles", True, "needs -o DIR, the report directory to write particles/ into")
    particles = os.path.join(output, outputs.PARTICLES) if args.particles else None
    made_output = (checkpoints is not None or particles is not None) and not os.path.lexists(output)
    if made_output:
        os.mkdir(output)
    if checkpoints is not None:
        outputs.checkpoint_dir(checkpoints, option="-o")
    if particles is not None:
        outputs.checkpoint_dir(particles, option="-o", kind="particles")
    try:
        result = audit(snaps, linking_length=args.linking_length if args.linking_length is not None else 25 * unyt.pc,
                       min_members=args.min_members, workers=None if args.workers in (None, -1) else args.workers,
                       progress=(not args.quiet) and stderr_is_terminal(), quick=args.quick,
                       condition_ii=args.condition_ii, n_sim_max=args.n_sim_max, checkpoint_dir=checkpoints,
                       resume=bool(args.resume), particles_dir=particles, **_scale_kwargs(args))
    except Exception:  # an error, not a stop (Ctrl-C, a signal): nothing to resume, nothing left behind
        if checkpoints is not None:
            outputs.remove_checkpoint_dir(checkpoints)
        if made_output:  # this run made the directory: everything in it is this run's
            shutil.rmtree(output, ignore_errors=True)
        raise
    summary = result.summary
    if output is not None:
        index = write_report(result, output, force=args.force, inputs=inputs)
        if checkpoints is not None:  # the audit is complete: its chunk records are no longer needed
            outputs.remove_checkpoint_dir(checkpoints)
        if not args.quiet:
            print(f"{summary['verdict']}", file=sys.stdout if args.json != "-" else sys.stderr)
            print(f"report: {index}", file=sys.stdout if args.json != "-" else sys.stderr)
    elif not args.quiet and args.json != "-":
        print(summary["verdict"])
    if args.json is not None:
        write_json(summary, args.json)
    if args.fail_if_zone_mass is not None:
        limit = float(args.fail_if_zone_mass.to_value("Msun"))
        over = [s for s in result.snapshots if s.zone_mass_recomputed_Msun > limit]
        if over:
            if not args.quiet:
                names = ", ".join(f"{s.name} ({format_number(s.zone_mass_recomputed_Msun, unit='Msun')})"
                                  for s in over)
                print(f"snapcheck: runaway-zone gas mass above {format_number(limit, unit='Msun')} in {names}",
                      file=sys.stderr)
            return 3
    return 4 if result.undetermined else 0
