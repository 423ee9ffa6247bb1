"""The ``snapcheck`` command line.

Each subcommand lives in its own module of this package (``info``, ``audit``, ``criteria``,
``synth``, ``demo``) and offers ``register(subparsers)``, which adds its parser and sets
``func`` to a ``run(args) -> int``. :func:`main` builds the parser, runs the command, and turns
every :class:`snapcheck.errors.SnapcheckError` into one line on stderr with exit status 2
(no traceback unless ``--debug``).

Exit codes (docs/cli.md): 0 success; 2 bad usage, unreadable input or an output that may not be
written (a full disk included); 3 a ``--fail-if`` threshold was crossed; 4 the audit could not
judge; 1 an internal error (a bug: one line ``snapcheck: internal error: ...``, the traceback with
``--debug``); 130 interrupted by Ctrl-C, 143 by SIGTERM, 129 by SIGHUP (the three are handled
alike, :mod:`snapcheck.interrupts`: outputs are left as they were, or complete). A closed stdout
(``snapcheck criteria --preset EAGLE | head -1``) ends quietly with 0.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import os
import re
import signal
import sys

from .. import __version__, interrupts
from ..errors import SnapcheckError

__all__ = ["main", "build_parser", "COMMANDS"]

COMMANDS = ("info", "audit", "criteria", "synth", "demo")
"""Subcommand modules, in the order ``snapcheck --help`` lists them."""


def _leave_ctrl_c_to_the_parent() -> None:
    """In a worker process spawned for ``--dask local:N``, ignore Ctrl-C: the command stops its workers.

    multiprocessing's spawn runs the parent's main script (the ``snapcheck`` command, which imports
    this package) in each child before the child loads Dask, with the child's own command line
    still in ``sys.orig_argv``. A Ctrl-C in a terminal reaches every process of the foreground
    group; without this, a worker that was still starting printed its own KeyboardInterrupt
    traceback. (``python -m snapcheck`` children skip the parent's ``__main__`` module, as
    multiprocessing does for every package's ``__main__``.)
    """
    if "--multiprocessing-fork" in getattr(sys, "orig_argv", ()):
        try:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        except (OSError, ValueError):
            pass


_leave_ctrl_c_to_the_parent()


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line, ``snapcheck audit: error: ...``, and exit 2."""

    def error(self, message):  # argparse's public hook for usage errors
        text = " ".join(str(message).split())
        self.exit(2, f"{self.prog}: error: {text} (see {self.prog} --help)\n")


# a negative value with a unit or an exponent ("-250pc", "-1e5Msun"), which argparse would take for
# an option: main() passes it as "--option=VALUE" so that the command's check says what is wrong
_NEGATIVE_VALUE = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?\s*[A-Za-z_*/^()]*$")
_PLAIN_NEGATIVE = re.compile(r"^-\d+$|^-\d*\.\d+$")  # argparse already reads these as values


def _join_negative_values(argv: list[str]) -> list[str]:
    out: list[str] = []
    i = 0
    while i < len(argv):
        tok = argv[i]
        if tok == "--":
            out.extend(argv[i:])
            break
        nxt = argv[i + 1] if i + 1 < len(argv) else None
        if (tok.startswith("--") and len(tok) > 2 and "=" not in tok and nxt is not None
                and _NEGATIVE_VALUE.match(nxt) and not _PLAIN_NEGATIVE.match(nxt)):
            out.append(f"{tok}={nxt}")
            i += 2
            continue
        out.append(tok)
        i += 1
    return out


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
    parser.subcommands = sub.choices  # name -> the subcommand's parser (its usage errors name its --help)
    return parser


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _describe_os_error(exc: OSError) -> str:
    """One line for an OSError that escaped the commands' own handling: ``path: reason``."""
    text = exc.strerror or errno.errorcode.get(exc.errno or 0, "") or str(exc)
    if exc.filename is not None:
        extra = f" -> {os.fsdecode(exc.filename2)}" if getattr(exc, "filename2", None) else ""
        return f"{os.fsdecode(exc.filename)}{extra}: {text}"
    return str(exc)


def _quiet_stdout() -> None:
    """After a broken pipe: point stdout at /dev/null so that the exit-time flush is silent too."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass


def main(argv: list[str] | None = None) -> int:
    """Run the ``snapcheck`` command line and return its exit status (see the module docstring)."""
    argv = _join_negative_values(list(sys.argv[1:] if argv is None else argv))
    restore_signals = interrupts.install()  # first: a Ctrl-C while the modules load is handled too
    try:
        try:
            parser = build_parser()
            args, extras = parser.parse_known_args(argv)
            if extras:  # said by the subcommand's parser, so that the message points to its own --help
                getattr(parser, "subcommands", {}).get(getattr(args, "command", None), parser).error(
                    "unrecognized arguments: " + " ".join(extras))
            if getattr(args, "command", None) in _COMPILING_COMMANDS:
                _watch_numba_compiles()
        except BrokenPipeError:  # --help into a closed pipe (snapcheck audit --help | head -1)
            _quiet_stdout()
            return 0
        except SystemExit:
            try:
                sys.stdout.flush()
            except BrokenPipeError:
                _quiet_stdout()
            raise
        except KeyboardInterrupt as exc:
            if "--debug" in argv:
                raise
            return _interrupted(exc)
        if not getattr(args, "func", None):
            parser.print_help(sys.stderr)
            return 2
        return _run(args)
    finally:
        restore_signals()


def _watch_numba_compiles() -> None:
    """Tell :mod:`snapcheck.interrupts` when numba holds its compiler lock (numba's documented event API)."""
    if _WATCHING:
        return
    try:
        from numba.core import event  # the command line's lazy start: numba only once a command runs
    except ImportError:  # without numba nothing compiles
        return

    class Listener(event.Listener):
        def on_start(self, ev):
            interrupts.compilation_started()

        def on_end(self, ev):
            interrupts.compilation_ended()

    event.register("numba:compiler_lock", Listener())
    _WATCHING.append(True)


_WATCHING: list = []
_COMPILING_COMMANDS = ("audit", "demo", "synth")
"""The commands that run numba kernels (info and criteria load neither numba nor scipy)."""


def _interrupted(exc) -> int:
    with interrupts.deferred():  # a second signal does not cut the message
        print(interrupts.message(exc), file=sys.stderr)
    return interrupts.exit_status(exc)


def _run(args) -> int:
    """Run the parsed command; every failure becomes one line and an exit status."""
    try:
        status = int(args.func(args) or 0)
        sys.stdout.flush()
        return status
    except BrokenPipeError:
        if args.debug:
            raise
        _quiet_stdout()
        return 0
    except KeyboardInterrupt as exc:  # Ctrl-C, SIGTERM, SIGHUP
        if args.debug:
            raise
        return _interrupted(exc)
    except SnapcheckError as exc:
        if args.debug:
            raise
        print(f"snapcheck: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except OSError as exc:  # a write that failed after the checks (disk full, permissions changed...)
        if args.debug:
            raise
        print(f"snapcheck: error: {_one_line(_describe_os_error(exc))}", file=sys.stderr)
        return 2
    except MemoryError:
        if args.debug:
            raise
        print("snapcheck: error: out of memory", file=sys.stderr)
        return 2
    except Exception as exc:  # a bug: still one line, the traceback with --debug
        if args.debug:
            raise
        print(f"snapcheck: internal error: {type(exc).__name__}: {_one_line(exc)[:500]} "
              "(run with --debug for the traceback and please report it)", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
