"""``snapcheck synth``: synthesise a snapshot with the built-in integrator."""

from __future__ import annotations

import argparse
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
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    add_force(p)
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    """Synthesise and write the snapshot; return the exit status."""
    from .. import outputs
    from ..synth.run import eta_for_gadget, synthesise, write_snapshot

    if not 0 <= args.h_min_ratio < 1e6:
        raise InvalidParameterError("--h-min-ratio", args.h_min_ratio, "must be >= 0 (and finite)")
    if args.n_particles < 10:
        raise InvalidParameterError("--n-particles", args.n_particles, "must be at least 10")
    if args.n_particles > 10**7:
        raise InvalidParameterError("--n-particles", args.n_particles, "must be at most 1e7 (direct-sum gravity)")
    # the output is checked before any work: a snapshot snapcheck wrote is replaced, anything else needs --force
    outputs.check_file(args.output, option="OUT.hdf5", kind="snapshot", force=args.force)
    eta = eta_for_gadget() if args.format == "gadget" else 1.2348
    result = synthesise(args.setup, n_particles=args.n_particles, softening=args.softening,
                        h_min_ratio=args.h_min_ratio, t_end=args.t_end, temperature=args.temperature,
                        particle_mass=args.particle_mass, seed=args.seed, gravity_kernel=args.gravity_kernel,
                        eta=eta, star_formation=args.star_formation, nH=args.nH,
                        progress=stderr_is_terminal() and not args.quiet)
    outputs.atomic_write(args.output, lambda tmp: write_snapshot(tmp, result, format=args.format), option="OUT.hdf5")
    if not args.quiet:
        p = result.particles
        print(f"{args.output}: {args.setup}, {int(p.is_gas.sum())} gas + {int((~p.is_gas).sum())} star particles, "
              f"t = {p.time:.2f} Myr in {result.steps} steps, h_min = {result.params.h_min:.3g} pc, "
              f"{100 * p.at_h_min[p.is_gas].mean():.1f}% of the gas at h_min", file=sys.stdout)
    return 0
