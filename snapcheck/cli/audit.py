"""``snapcheck audit``: audit snapshots for artificial clumping and write the report."""

from __future__ import annotations

import argparse
import os
import shutil
import sys

from ..errors import InvalidParameterError, SnapshotError
from ..geometry import parse_region
from ..sph.kernels import get_kernel
from ..units import format_number
from ._common import (
    add_force,
    density_overrides,
    int_type,
    number_density_type,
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
  snapcheck audit run/ -o audit/
      every output of a run directory (snapshots, snap_NNNN/ or snapdir_NNN/; not the catalogues) as one
      series against redshift, with a per-halo table (haloes.csv) from the halo catalogues beside them
  snapcheck audit snap_0003.hdf5 --region sphere=7.61786,5.27278,0.8673,0.45cMpc
      a sphere given in comoving Mpc, as a catalogue writes it (also ckpc, Mpc/h, cMpc/h, or halo=ID)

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
                   "GIZMO, Arepo HDF5; several make one report; a run directory audits every output in it as one series")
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
    g.add_argument("--neighbours", metavar="N", type=float, help="neighbour number N_ngb of the density estimate "
                   "(Gadget's DesNumNgb); give this or --eta (default: from the file, or estimated from its data)")
    g.add_argument("--kernel", metavar="NAME", help="SPH kernel: wendland_c2, cubic_spline, quintic_spline, ...")
    g.add_argument("--params", metavar="FILE", help="the run's parameter file (Gadget-2, GIZMO, AREPO), for what "
                   "the snapshots do not record (GIZMO's MinGasHsmlFractional, Gadget-2's softening, DesNumNgb)")
    g.add_argument("--config", metavar="FILE", help="the run's Config.sh (compile options such as GIZMO's BOX_PERIODIC)")
    a = p.add_argument_group("analysis")
    a.add_argument("--linking-length", metavar="L", type=positive_quantity_type("length", "--linking-length"),
                   default=None, help="FoF linking length on stars (default 25pc, as in the paper)")
    a.add_argument("--min-members", metavar="N", type=int_type("--min-members", minimum=2), default=None,
                   help="minimum stars per clump (default 50 (m_B/1e5 Msun)^-1/2: 50 for 1e5 Msun, 18 for 8e5 Msun)")
    a.add_argument("--condition-ii", choices=("fit", "root", "exact", "paper_eq10"), default="fit",
                   help="how lambda_J,s < h_min is evaluated: fit (eq. A36, default), root (eq. A35), exact free fall, or the "
                   "paper's eq. 10 approximation")
    a.add_argument("--n-sim-max", metavar="N", type=number_density_type("--n-sim-max"),
                   default=None, help="highest density the run should resolve, n_sim,max of eq. 11, in cm^-3 (1e4) "
                   "or with a unit (1e4cm**-3): h_min is recommended at it (default 1e4) and, separately, at the "
                   "highest recomputed density")
    a.add_argument("--workers", metavar="N", type=int_type("--workers", minimum=1, maximum=4096, allow=(-1,)),
                   default=None, help="threads for the density recomputation "
                   "(default: all cores)")
    a.add_argument("--quick", action="store_true", help="recompute only the particles whose h equals h_min "
                   "(the others are unchanged in a gather SPH density)")
    a.add_argument("--fail-if-zone-mass", metavar="M", type=positive_quantity_type("mass", "--fail-if-zone-mass",
                   allow_zero=True), default=None,
                   help="exit 3 if any snapshot has more recomputed gas mass than M in the runaway zone, e.g. 1e8Msun")
    _add_cosmology_options(p)
    _add_scale_options(p)
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors; only the exit status")
    add_force(p)
    p.set_defaults(func=run)
    return p


# --- cosmological volumes: haloes, box or galaxy mode (snapcheck.io.haloes, snapcheck.stages.mode) -----
def _add_cosmology_options(p) -> None:
    h = p.add_argument_group("haloes and volumes (docs/guide.md, 'A cosmological run')")
    h.add_argument("--haloes", metavar="PATH", default=None,
                   help="halo catalogue of the per-halo audit (haloes.csv): SWIFT fof_output_NNNN.hdf5, GADGET-4 "
                   "fof_tab/fof_subhalo_tab (file, stem or groups_NNN/), SOAP halo_properties_NNNN.hdf5; 'none' for no "
                   "per-halo audit (default: the catalogue the code wrote beside each snapshot, if any)")
    h.add_argument("--halo-aperture", metavar="L", type=positive_quantity_type("length", "--halo-aperture"),
                   default=None, help="SOAP catalogues without membership files: the particles within L of a halo's "
                   "centre belong to it (default R_200,crit, else 50kpc)")
    h.add_argument("--halo-level", choices=("groups", "subhaloes"), default=None,
                   help="GADGET-4 SUBFIND catalogues: audit the FoF groups or the subhaloes (default subhaloes)")
    h.add_argument("--halo-mass-min", metavar="M", type=positive_quantity_type("mass", "--halo-mass-min",
                   allow_zero=True), default=None,
                   help="rank haloes at least this heavy by their runaway-zone fraction (default 100 particle masses)")
    h.add_argument("--mode", choices=("galaxy", "box"), default=None,
                   help="galaxy: one galaxy to centre on (clumps inside/outside its inner 3 kpc, face-on map); box: a "
                   "volume (no centre, clumps and zone gas located in haloes); default: box for cosmological runs and "
                   "for periodic boxes the gas fills, galaxy otherwise")


def _cosmology_kwargs(args) -> dict:
    return {"haloes": args.haloes, "halo_aperture": args.halo_aperture, "halo_level": args.halo_level,
            "halo_mass_min": args.halo_mass_min, "mode": args.mode}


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
                   "ends the list (default kpc; comoving cMpc, ckpc, h-scaled Mpc/h, cMpc/h as catalogues write them, "
                   "converted with each snapshot's a and h), e.g. sphere=5,5,5,1.5kpc or box=0,0,0,2000,2000,2000pc; "
                   "or halo=ID, a halo of the catalogue")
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


def _region_type(text: str):
    """``sphere=...``, ``box=...`` (any length unit, comoving or h-scaled) or ``halo=ID`` -> a Region (:func:`snapcheck.geometry.parse_region`)."""
    try:
        return parse_region(text)
    except InvalidParameterError as exc:
        raise argparse.ArgumentTypeError(f"{text!r}: {exc.problem}") from None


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

    if args.resume and output is None:
        raise InvalidParameterError("--resume", True, "needs -o DIR, the report directory whose checkpoints to resume")
    if output is None:
        return None
    return os.path.join(output, CHECKPOINTS) if _chunked(args, snaps) else None


def _chunked(args, snaps) -> bool:
    """Whether the audit runs chunked: a memory limit, Dask, a region, ``--resume`` or a snapshot too large for memory."""
    from ..units import DEFAULT_MEMORY_BUDGET, IN_MEMORY_BYTES_PER_GAS

    large = any(s.particle_counts.get("gas", 0) * IN_MEMORY_BYTES_PER_GAS > DEFAULT_MEMORY_BUDGET for s in snaps)
    return bool(args.resume or large or any(v is not None for v in (args.memory_limit, args.dask, args.region)))


def _overrides(args) -> dict:
    if args.h_min is not None and args.h_min_ratio is not None:
        raise InvalidParameterError("--h-min-ratio", args.h_min_ratio, "give --h-min or --h-min-ratio, not both")
    if args.h_min_ratio is not None and not 0 <= args.h_min_ratio < 1e6:
        raise InvalidParameterError("--h-min-ratio", args.h_min_ratio, "must be >= 0 (and finite)")
    if args.min_members is not None and args.min_members < 2:
        raise InvalidParameterError("--min-members", args.min_members, "must be at least 2")
    if args.workers is not None and args.workers < 1 and args.workers != -1:
        raise InvalidParameterError("--workers", args.workers, "must be positive (or -1 for all cores)")
    if args.kernel is not None:
        try:
            get_kernel(args.kernel)
        except InvalidParameterError as exc:
            raise InvalidParameterError("--kernel", args.kernel, exc.problem) from None
    out = {"particle_mass": args.particle_mass, "softening": args.softening, "h_min": args.h_min,
           "h_min_ratio": args.h_min_ratio, **density_overrides(args)}
    return {k: v for k, v in out.items() if v is not None}


def _check_has_gas(path, snap) -> None:
    """The audit needs gas: a snapshot with none is refused before any work, naming what it holds."""
    counts = getattr(snap, "particle_counts", None)
    if counts is None or counts.get("gas", 0) > 0:
        return
    held = ", ".join(f"{name} {n:,}" for name, n in counts.items() if n) or "no particles"
    raise SnapshotError(path, f"no gas particles ({held}); the audit needs gas")


class _as_options:
    """Name the command-line option (and the text typed) in an error the audit raises for its keyword."""

    OPTIONS = {"memory_limit": ("--memory-limit", "memory_limit"), "density_tolerance": ("--density-tolerance",
               "density_tolerance"), "client": ("--dask", "dask"), "dask": ("--dask", "dask")}

    def __init__(self, args):
        self.args = args

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if isinstance(exc, InvalidParameterError) and exc.name in self.OPTIONS:
            option, attr = self.OPTIONS[exc.name]
            typed = getattr(self.args, attr, None)
            raise InvalidParameterError(option, typed if typed is not None else exc.value, exc.problem) from exc
        return False


def run(args) -> int:
    """Run ``snapcheck audit``; return the exit status (0, 3 for a crossed threshold, 4 undetermined)."""
    import unyt

    from .. import io, outputs
    from ..io.rows import limit_readers
    from ..kernel_families import audit_families
    from ..pipeline import LogProgress, TerminalProgress, audit, open_all
    from ..report import write_report
    from .notices import CompileNotice, small_for_dask

    overrides = _overrides(args)
    output = args.output if args.output is not None else (None if args.json else "audit")

    def check_outputs(inputs):
        outputs.check_json_beside_report(args.json, output, json_option="--json")
        if output is not None:
            outputs.check_report_dir(output, option="-o", force=args.force, inputs=inputs)
        outputs.check_file(args.json, option="--json", kind="audit", force=args.force, inputs=inputs)

    # every output location is checked before any input is read, and again against every member
    # file once the inputs are open; every input is opened and its resolution checked before any work
    check_outputs(args.snapshots)
    snaps = []
    for path in args.snapshots:
        with reading(path):
            item = path if args.params is None and args.config is None else \
                io.open(path, parameter_file=args.params, config_file=args.config)
            snaps.extend(open_all([item], overrides, source="command line"))
            _check_has_gas(path, snaps[-1])
    inputs = [*args.snapshots, *outputs.input_files(snaps)]
    check_outputs(inputs)
    if args.dask and not args.quiet:
        note = small_for_dask(snaps)
        if note:
            print(f"snapcheck: note: {note}", file=sys.stderr)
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
    # bars on a terminal, one line per stage and per ~10 % of the chunks on a log (snapcheck.pipeline.progress)
    progress = None if args.quiet else TerminalProgress() if stderr_is_terminal() else LogProgress()
    try:
        notice = CompileNotice(enabled=not args.quiet, families=audit_families(snaps, _chunked(args, snaps)),
                               processes=args.workers if args.workers not in (None, -1) else None)
        with notice, _as_options(args):
            result = audit(snaps, linking_length=args.linking_length if args.linking_length is not None else 25 * unyt.pc,
                           min_members=args.min_members, workers=None if args.workers in (None, -1) else args.workers,
                           progress=progress, quick=args.quick, condition_ii=args.condition_ii,
                           n_sim_max=None if args.n_sim_max is None else args.n_sim_max * unyt.cm**-3,
                           checkpoint_dir=checkpoints, resume=bool(args.resume), particles_dir=particles,
                           **_cosmology_kwargs(args),
                           **_scale_kwargs(args))
    except Exception:  # an error, not a stop (Ctrl-C, a signal): nothing to resume, nothing left behind
        if checkpoints is not None:
            outputs.remove_checkpoint_dir(checkpoints)
        if made_output:  # this run made the directory: everything in it is this run's
            shutil.rmtree(output, ignore_errors=True)
        raise
    summary = result.summary
    if output is not None:
        if isinstance(progress, LogProgress):
            progress.line(f"drawing the report into {output}")
        index = write_report(result, output, force=args.force, inputs=inputs, option="-o")
        if checkpoints is not None:  # the audit is complete: its chunk records are no longer needed
            outputs.remove_checkpoint_dir(checkpoints)
        if not args.quiet:
            print(result.headline, file=sys.stdout if args.json != "-" else sys.stderr)
            print(f"report: {index}", file=sys.stdout if args.json != "-" else sys.stderr)
    elif not args.quiet and args.json != "-":
        print(result.headline)
    if args.json is not None:
        write_json(summary, args.json)
    if args.fail_if_zone_mass is not None:
        limit = float(args.fail_if_zone_mass.to_value("Msun"))
        over = [s for s in result.snapshots if s.gas.zone_mass_Msun("recomputed") > limit]
        if over:
            if not args.quiet:
                names = ", ".join(f"{s.name} ({format_number(s.gas.zone_mass_Msun('recomputed'), unit='Msun')})"
                                  for s in over)
                print(f"snapcheck: runaway-zone gas mass above {format_number(limit, unit='Msun')} in {names}",
                      file=sys.stderr)
            return 3
    return 4 if result.verdict.undetermined else 0
