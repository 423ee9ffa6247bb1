"""``snapcheck synth``: synthesise a snapshot with the built-in integrator."""

from __future__ import annotations

import argparse
import os
import sys

from ..errors import InvalidParameterError
from ._common import add_force, int_type, positive_quantity_type, stderr_is_terminal

__all__ = ["register", "run"]

_SETUP_HELP = {
    "clumpy_cloud": "isolated cold clumpy cloud that collapses in softened gravity (default t-end 32 Myr)",
    "cold_sphere": "pressure-less uniform gas sphere, free fall in softened gravity (default t-end 40 Myr)",
    "fig2_clumped": "Fig. 2 top row: one 100-particle clump at --nH (default 1e5 cm^-3), no dynamics",
    "fig2_smooth": "Fig. 2 bottom row: gas uniform below h_min at --nH, no dynamics",
}

_EPILOG = """\
setups:
""" + "".join(f"  {name:<13} {text}\n" for name, text in _SETUP_HELP.items()) + """
examples:
  snapcheck synth cloud_hmin_large.hdf5 --setup clumpy_cloud --h-min-ratio 0.25 --seed 1
      3000 gas particles of 1e5 Msun, T = 100 K, eps = 200 pc, h_min = 77.5 pc, evolved 32 Myr
  snapcheck synth cloud_hmin_large.hdf5 && snapcheck audit cloud_hmin_large.hdf5 -o audit/

The snapshot records softening, h_min_ratio (SWIFT) or MinGasHsmlFractional (Gadget-4), eta,
kernel and units, so `snapcheck info` and `snapcheck audit` read it like a real run.
"""


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``synth`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "synth",
        help="synthesise a snapshot with the built-in integrator (softened gravity, SPH with h_min)",
        description="Build the initial conditions of a setup, evolve them with snapcheck's built-in "
        "kick-drift-kick leapfrog (direct-sum softened gravity, SPH with SWIFT's h-rho solve and an enforced "
        "h_min, isothermal gas) and write a SWIFT-like or Gadget-4-like snapshot.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("output", metavar="OUT.hdf5", help="snapshot file to write (an existing file is replaced only "
                   "if snapcheck wrote it, or with --force)")
    p.add_argument("--setup", choices=tuple(_SETUP_HELP), default="clumpy_cloud",
                   help="initial conditions (default: clumpy_cloud; see below)")
    p.add_argument("--format", choices=("swift", "gadget"), default="swift",
                   help="file layout: SWIFT-like or Gadget-4-like (default: swift)")
    p.add_argument("--seed", type=int_type("--seed", minimum=0, maximum=2**63 - 1), default=1,
                   help="seed of the initial conditions, an integer >= 0 (default: 1)")
    p.add_argument("-n", "--n-particles", type=int, default=3000, metavar="N",
                   help="gas particles (default: 3000; direct-sum gravity costs N^2 per step)")
    p.add_argument("--h-min-ratio", type=float, default=0.25, metavar="R",
                   help="SWIFT's SPH:h_min_ratio, h_min = R x 3 eps / gamma_k (default: 0.25, i.e. 77.5 pc at 200 pc)")
    p.add_argument("--softening", type=positive_quantity_type("length", "--softening"), default="200pc",
                   metavar="L", help="Plummer-equivalent softening epsilon (default: 200pc)")
    p.add_argument("--gravity-kernel", choices=("wendland_c2", "plummer"), default="wendland_c2",
                   help="softening law (default: wendland_c2 with support 3 eps, as SWIFT)")
    p.add_argument("--particle-mass", type=positive_quantity_type("mass", "--particle-mass"), default="1e5Msun",
                   metavar="M", help="gas particle mass (default: 1e5Msun)")
    p.add_argument("--temperature", type=positive_quantity_type("temperature", "--temperature"), default="100K",
                   metavar="T", help="isothermal gas temperature (default: 100K)")
    p.add_argument("--t-end", type=positive_quantity_type("time", "--t-end", allow_zero=True), default=None,
                   metavar="T", help="end time, e.g. 32Myr (default: per setup, see below)")
    p.add_argument("--nH", type=positive_quantity_type("number_density", "--nH"), default=None, metavar="N",
                   help="set density of fig2_* (default 1e5cm**-3) and cold_sphere (default 2cm**-3)")
    p.add_argument("--star-formation", action="store_true",
                   help="stochastic star formation (n_H > 0.1 cm^-3, T < 1000 K, eq. 14 with e_sf = 0.32%%)")
    p.add_argument("--sf-efficiency", type=float, default=0.0032, metavar="E",
                   help="star formation efficiency e_sf of eq. 14 (default: 0.0032, the paper's 0.32%%)")
    p.add_argument("--sf-nH-threshold", type=positive_quantity_type("number_density", "--sf-nH-threshold"),
                   default="0.1cm**-3", metavar="N", help="star formation needs n_H above this (default: 0.1cm**-3)")
    p.add_argument("--sf-T-max", type=positive_quantity_type("temperature", "--sf-T-max"), default="1000K",
                   metavar="T", help="star formation needs T below this (default: 1000K)")
    p.add_argument("--sf-criterion", choices=("threshold", "jeans"), default="threshold",
                   help="threshold (default): the n_H and T thresholds only, as the paper's runs; jeans: the "
                   "particle must also be Jeans-unstable at its own SPH density (mass above the Newtonian Jeans "
                   "mass with the sound speed of the equation of state)")
    p.add_argument("--stiffening-nH", type=positive_quantity_type("number_density", "--stiffening-nH"), default=None,
                   metavar="N", help="barotropic stiffening above this n_H, P = c_s^2 rho (1 + (rho/rho_c)^(gamma-1)) "
                   "(default: none, isothermal gas)")
    p.add_argument("--stiffening-gamma", type=float, default=2.0, metavar="G",
                   help="barotropic index above --stiffening-nH (default: 2)")
    p.add_argument("--outputs", type=int, default=1, metavar="N",
                   help="snapshots per run: 1 (default: the end state, written to OUT.hdf5) or N > 1 evenly "
                   "spaced from t = 0 to --t-end, written SWIFT-style as OUT_0000.hdf5 ... (Gadget-4: OUT_000.hdf5)")
    p.add_argument("--scan", metavar="h_min_ratio=R1,R2,...", default=None,
                   help="run the same initial conditions once per h_min_ratio value, writing OUT_hmin<R>.hdf5 "
                   "(with --outputs: OUT_hmin<R>_0000.hdf5 ...); audit them together for the h_min scan figure")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    add_force(p)
    p.set_defaults(func=run)
    return p


def parse_scan(text: str) -> list:
    """The h_min_ratio values of ``--scan h_min_ratio=R1,R2,...`` (at least two, each >= 0)."""
    key, sep, values = str(text).partition("=")
    if not sep or key.strip().replace("-", "_") != "h_min_ratio":
        raise InvalidParameterError("--scan", text, "must look like h_min_ratio=0.5,0.25,0.05,0.01")
    try:
        ratios = [float(v) for v in values.split(",") if v.strip()]
    except ValueError:
        raise InvalidParameterError("--scan", text, "values must be numbers, e.g. h_min_ratio=0.5,0.25,0.05") from None
    if len(ratios) < 2 or any(not (r >= 0) for r in ratios):
        raise InvalidParameterError("--scan", text, "needs at least two h_min_ratio values, each >= 0")
    return ratios


def scan_path(path: str, ratio: float) -> str:
    """``OUT.hdf5`` -> ``OUT_hmin<ratio>.hdf5`` for one run of an h_min scan."""
    stem = path.removesuffix(".hdf5")
    return f"{stem}_hmin{ratio:g}.hdf5"


def run(args) -> int:
    """Synthesise and write the snapshot; return the exit status."""
    from .. import outputs as owned
    from ..synth.run import eta_for_gadget, output_paths, snapshot_bytes_min, synthesise, write_snapshot

    if not 0 <= args.h_min_ratio < 1e6:
        raise InvalidParameterError("--h-min-ratio", args.h_min_ratio, "must be >= 0 (and finite)")
    if args.n_particles < 10:
        raise InvalidParameterError("--n-particles", args.n_particles, "must be at least 10")
    if args.n_particles > 10**7:
        raise InvalidParameterError("--n-particles", args.n_particles, "must be at most 1e7 (direct-sum gravity)")
    if args.outputs < 1:
        raise InvalidParameterError("--outputs", args.outputs, "must be at least 1")
    if not 0 <= args.sf_efficiency <= 1:
        raise InvalidParameterError("--sf-efficiency", args.sf_efficiency, "must be between 0 and 1")
    ratios = parse_scan(args.scan) if args.scan is not None else [args.h_min_ratio]
    # every output is checked before any work: a snapshot snapcheck wrote is replaced, anything else needs --force
    every = []
    for ratio in ratios:
        target = scan_path(args.output, ratio) if args.scan is not None else args.output
        for path in output_paths(target, args.outputs, args.format):
            owned.check_file(path, option="OUT.hdf5", kind="snapshot", force=args.force)
            every.append(path)
    # and room for them (a lower bound): a full disk is found before the run, not after it
    what = f"{len(every)} snapshot{'s' if len(every) > 1 else ''} of {args.n_particles:,} particles"
    owned.check_free_space(args.output, len(every) * snapshot_bytes_min(args.n_particles), option="OUT.hdf5",
                           what=what)
    eta = eta_for_gadget() if args.format == "gadget" else 1.2348
    for ratio in ratios:  # the same seed gives the scan's runs the same initial conditions
        result = synthesise(args.setup, n_particles=args.n_particles, softening=args.softening,
                            h_min_ratio=ratio, t_end=args.t_end, temperature=args.temperature,
                            particle_mass=args.particle_mass, seed=args.seed, gravity_kernel=args.gravity_kernel,
                            eta=eta, star_formation=args.star_formation, sf_efficiency=args.sf_efficiency,
                            sf_nH_threshold=args.sf_nH_threshold, sf_T_max=args.sf_T_max, outputs=args.outputs,
                            sf_criterion=args.sf_criterion,
                            stiffening_nH=args.stiffening_nH, stiffening_gamma=args.stiffening_gamma,
                            nH=args.nH, progress=stderr_is_terminal() and not args.quiet)
        target = scan_path(args.output, ratio) if args.scan is not None else args.output
        parts = result.output_runs()
        paths = output_paths(target, len(parts), args.format)
        for path, one in zip(paths, parts, strict=True):  # each file written to a temporary sibling and moved in
            owned.atomic_write(path, lambda tmp, one=one: write_snapshot(tmp, one, format=args.format),
                               option="OUT.hdf5")
        if not args.quiet:
            p = result.particles
            where = paths[0] if len(paths) == 1 else f"{paths[0]} ... {os.path.basename(paths[-1])}"
            print(f"{where}: {args.setup}, {int(p.is_gas.sum())} gas + {int((~p.is_gas).sum())} star particles, "
                  f"t = {p.time:.2f} Myr in {result.steps} steps, h_min = {result.params.h_min:.3g} pc, "
                  f"{100 * p.at_h_min[p.is_gas].mean():.1f}% of the gas at h_min", file=sys.stdout)
    return 0
