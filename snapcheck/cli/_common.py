"""Argument types and helpers shared by the subcommands."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from .._lazy import lazy_module
from ..errors import InvalidParameterError, UnitError
from ..sph.kernels import get_kernel
from ..units import PLAUSIBLE_RANGES, format_number, parse_quantity

unyt = lazy_module("unyt")  # imported on first use: the readers and `snapcheck info` need no unyt

__all__ = ["quantity_type", "positive_quantity_type", "number_density_type", "int_type", "write_json",
           "stderr_is_terminal", "add_force", "check_range", "RANGES", "density_overrides"]

RANGES = PLAUSIBLE_RANGES
"""Magnitudes a quantity option accepts, per kind: :data:`snapcheck.units.PLAUSIBLE_RANGES`."""


def check_range(q, kind: str, option: str, text=None) -> None:
    """Refuse a non-finite quantity, or one outside :data:`RANGES` (zero passes: checked by the caller)."""
    value = float(q.v)
    if not math.isfinite(value):
        raise InvalidParameterError(option, text if text is not None else str(q), "must be finite")
    if kind in RANGES and value != 0:
        lo, hi, unit = RANGES[kind]
        v = abs(float(q.to_value(unit)))
        if not lo <= v <= hi:
            raise InvalidParameterError(option, text if text is not None else str(q),
                                        f"out of range: give between {format_number(lo, 1)} and "
                                        f"{format_number(hi, 1, unit.replace('**', '^'))}")


def quantity_type(kind: str, option: str):
    """An argparse ``type=`` that parses "250pc"-style text into a unyt quantity of ``kind``."""

    def parse(text: str):
        try:
            return parse_quantity(text, kind, option)
        except UnitError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = kind  # argparse names the type in its message
    return parse


def positive_quantity_type(kind: str, option: str, allow_zero: bool = False):
    """Like :func:`quantity_type`, and refuse negative (and, unless ``allow_zero``, zero) values."""
    base = quantity_type(kind, option)

    def parse(text: str):
        q = base(text)
        try:
            check_range(q, kind, option, text)
        except InvalidParameterError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        if q.v < 0 or (q.v == 0 and not allow_zero):
            raise argparse.ArgumentTypeError(f"{option} = {text!r}: must be {'>= 0' if allow_zero else 'positive'}")
        return q

    parse.__name__ = kind
    return parse


def number_density_type(option: str):
    """An argparse ``type=`` for a number density: a bare number in cm^-3 (``1e4``) or with a unit (``1e4cm**-3``).

    The one rule of every subcommand's n_sim,max. Returns the value in cm^-3 (a float), positive
    and within :data:`RANGES`.
    """

    def parse(text: str) -> float:
        raw = str(text).strip()
        try:
            q = unyt.unyt_quantity(float(raw), "cm**-3")
        except ValueError:
            try:
                q = parse_quantity(raw, "number_density", option)
            except UnitError as exc:
                raise argparse.ArgumentTypeError(f"{option} = {text!r}: give a number in cm^-3 (1e4) or a number "
                                                 f"with a unit (1e4cm**-3){_why(exc)}") from None
        try:
            check_range(q, "number_density", option, text)
        except InvalidParameterError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        if not q.v > 0:
            raise argparse.ArgumentTypeError(f"{option} = {text!r}: must be positive")
        return float(q.to_value("cm**-3"))

    parse.__name__ = "number density"
    return parse


def _why(exc) -> str:
    """What was wrong with a unit the user gave ("unknown unit 'foo'", "'pc' is not a unit of number density")."""
    problem = str(getattr(exc, "problem", ""))
    return f" ({problem})" if "unit" in problem and "expected a number" not in problem else ""


def int_type(option: str, minimum: int | None = None, maximum: int | None = None, allow: tuple = ()):
    """An argparse ``type=`` for an integer in [minimum, maximum] (or one of ``allow``)."""

    def parse(text: str) -> int:
        try:
            value = int(str(text).strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} = {text!r}: must be an integer") from None
        if value in allow:
            return value
        if minimum is not None and value < minimum:
            raise argparse.ArgumentTypeError(f"{option} = {text!r}: must be at least {minimum}")
        if maximum is not None and value > maximum:
            raise argparse.ArgumentTypeError(f"{option} = {text!r}: must be at most {maximum}")
        return value

    parse.__name__ = "integer"
    return parse


def add_force(parser) -> None:
    """Add ``--force`` (the ownership rule of :mod:`snapcheck.outputs`) to a subcommand's parser."""
    parser.add_argument("--force", action="store_true",
                        help="replace output files (or write into a directory) that snapcheck did not write; "
                        "never an input, never a directory, never anything else in the directory")


def write_json(data, target: str) -> None:
    """Write ``data`` as indented JSON to the file ``target`` (atomically), or to stdout for ``-``.

    Check ``target`` with :func:`snapcheck.outputs.check_file` before the work starts.
    """
    from ..outputs import atomic_write

    text = json.dumps(data, indent=2, sort_keys=False, allow_nan=False)
    if target == "-":
        sys.stdout.write(text + "\n")
    else:
        atomic_write(target, lambda p: Path(p).write_text(text + "\n", encoding="utf-8"), option="--json")


class reading:
    """Context manager turning an unexpected exception while reading ``path`` into a SnapshotError.

    The :class:`~snapcheck.errors.SnapshotError` names the file (one line, exit 2; ``--debug`` shows
    the original traceback). SnapcheckErrors, interrupts and MemoryError pass unchanged.
    """

    def __init__(self, path):
        self.path = path

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        from ..errors import SnapcheckError, SnapshotError

        if exc is None or not isinstance(exc, Exception) or isinstance(exc, (SnapcheckError, MemoryError)):
            return False
        text = " ".join(str(exc).split())[:300]
        raise SnapshotError(self.path, f"cannot be read as a snapshot ({type(exc).__name__}: {text})") from exc


def stderr_is_terminal() -> bool:
    """Whether progress bars should be shown (stderr is an interactive terminal)."""
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def density_overrides(args) -> dict:
    """``kernel``, ``eta`` and ``neighbours`` overrides from ``--kernel``, ``--eta``, ``--neighbours`` (checked)."""
    out = {}
    eta, n = getattr(args, "eta", None), getattr(args, "neighbours", None)
    if eta is not None and n is not None:
        raise InvalidParameterError("--neighbours", n, "give --eta or --neighbours, not both (each fixes the other)")
    if eta is not None:
        if not (math.isfinite(eta) and 0 < eta < 1e3):
            raise InvalidParameterError("--eta", eta, "must be positive (and finite)")
        out["eta"] = eta
    if n is not None:
        if not (math.isfinite(n) and 1 < n <= 1e4):
            raise InvalidParameterError("--neighbours", n, "a neighbour number must lie in (1, 1e4]")
        out["neighbours"] = n
    kernel = getattr(args, "kernel", None)
    if kernel is not None:
        try:
            out["kernel"] = get_kernel(kernel).name
        except InvalidParameterError as exc:
            raise InvalidParameterError("--kernel", kernel, exc.problem) from None
    return out
