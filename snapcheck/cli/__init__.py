"""The ``snapcheck`` command line.

Each subcommand lives in its own module of this package (``info``, ``audit``, ``criteria``,
``synth``, ``demo``) and offers ``register(subparsers)``, which adds its parser and sets
``func`` to a ``run(args) -> int``. :func:`main` builds the parser, runs the command, and turns
every :class:`snapcheck.errors.SnapcheckError` into one line on stderr with exit status 2
(no traceback unless ``--debug``).

Exit codes: 0 success; 2 bad usage or unreadable input; 3 a ``--fail-if`` threshold was crossed;
1 is left to real bugs.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from .. import __version__
from ..errors import SnapcheckError

__all__ = ["main", "build_parser", "COMMANDS"]

COMMANDS = ("info", "audit", "criteria", "synth", "demo")
"""Subcommand modules, in the order ``snapcheck --help`` lists them."""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors say ``snapcheck: error: ...`` and exit 2 (as argparse does)."""


def build_parser() -> argparse.ArgumentParser:
    """Build the ``snapcheck`` parser with every available subcommand."""
    parser = _Parser(
        prog="snapcheck",
        description="Audit SPH simulation snapshots for artificial clumping "
        "(Ploeckinger et al. 2023, MNRAS 528, 2930).",
        epilog="Example: snapcheck audit snap_0100.hdf5 -o audit/   (see docs/cli.md)",
    )
    parser.add_argument("--version", action="version", version=f"snapcheck {__version__}")
    parser.add_argument("--debug", action="store_true", help="show a full traceback on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as exc:  # a subcommand not yet built on this checkout
            if exc.name != f"{__name__}.{name}":
                raise
            continue
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the ``snapcheck`` command line and return its exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args.func(args) or 0)
    except SnapcheckError as exc:
        if args.debug:
            raise
        print(f"snapcheck: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("snapcheck: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
