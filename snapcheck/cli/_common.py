"""Argument types and helpers shared by the subcommands."""

from __future__ import annotations

import argparse
import json
import sys

from ..errors import UnitError
from ..units import parse_quantity

__all__ = ["quantity_type", "positive_quantity_type", "write_json", "stderr_is_terminal"]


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
        if q.v < 0 or (q.v == 0 and not allow_zero):
            raise argparse.ArgumentTypeError(f"{option} = {text!r}: must be {'>= 0' if allow_zero else 'positive'}")
        return q

    parse.__name__ = kind
    return parse


def write_json(data, target: str) -> None:
    """Write ``data`` as indented JSON to the file ``target``, or to stdout for ``-``."""
    text = json.dumps(data, indent=2, sort_keys=False, allow_nan=False)
    if target == "-":
        sys.stdout.write(text + "\n")
    else:
        with open(target, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")


def stderr_is_terminal() -> bool:
    """Whether progress bars should be shown (stderr is an interactive terminal)."""
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False
