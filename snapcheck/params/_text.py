"""What every parameter-file reader shares: values with their line, C-style numbers, output lists."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

from ..errors import ParameterFileError

__all__ = ["Value", "Parameters", "c_number", "read_text", "read_output_list"]

# what C's strtod / sscanf("%lf") accept at the start of a string: decimal (with exponent), inf, nan
_C_NUMBER = re.compile(r"^\s*([-+]?(?:inf(?:inity)?|nan|(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?))", re.IGNORECASE)


@dataclass(frozen=True)
class Value:
    """A parameter's text as written, and the line it is on (1-based)."""

    text: str
    line: int


class Parameters:
    """The parameters of one file, name -> :class:`Value`, and the typed getters that name the file and line.

    Parameters
    ----------
    filename : str
    values : dict of str to Value
    """

    def __init__(self, filename, values: dict):
        self.filename = str(filename)
        self.values = dict(values)

    def __contains__(self, name: str) -> bool:
        return name in self.values

    def __len__(self) -> int:
        return len(self.values)

    def keys(self):
        """The parameter names."""
        return self.values.keys()

    def line(self, name: str) -> int | None:
        """The line a parameter is on (None when it is not in the file)."""
        v = self.values.get(name)
        return None if v is None else v.line

    def text(self, name: str, default: str | None = None) -> str | None:
        """A parameter's text (``default`` when absent)."""
        v = self.values.get(name)
        return default if v is None else v.text

    def number(self, name: str, default: float | None = None, *, positive: bool = False,
               non_negative: bool = False) -> float | None:
        """A parameter as a float, read as C's ``sscanf("%lf")`` reads it (SWIFT src/parser.c ``PARSER_GET_VALUE``).

        Raises
        ------
        ParameterFileError
            Naming the file and line when the text is not one number, or breaks ``positive``/``non_negative``.
        """
        v = self.values.get(name)
        if v is None:
            return default
        value = c_number(v.text)
        if value is None:
            raise ParameterFileError(self.filename, f"{name} = {v.text!r} is not a number", v.line)
        if not math.isfinite(value):
            raise ParameterFileError(self.filename, f"{name} = {v.text!r} must be finite", v.line)
        if positive and not value > 0:
            raise ParameterFileError(self.filename, f"{name} = {v.text!r} must be positive", v.line)
        if non_negative and value < 0:
            raise ParameterFileError(self.filename, f"{name} = {v.text!r} must be >= 0", v.line)
        return value

    def flag(self, name: str, default: bool = False) -> bool:
        """An integer switch (``OutputListOn 1``, ``output_list_on: 1``) as a bool."""
        value = self.number(name)
        return default if value is None else value != 0

    def require(self, name: str, why: str) -> Value:
        """The parameter, or a :class:`ParameterFileError` saying it is missing and why it is needed."""
        v = self.values.get(name)
        if v is None:
            raise ParameterFileError(self.filename, f"no {name}: {why}")
        return v


def c_number(text: str) -> float | None:
    """The number C's ``sscanf(" %lf%s")`` reads from ``text`` when nothing else follows, else None.

    Examples
    --------
    >>> c_number("1e-4"), c_number(" 0.1 "), c_number("inf"), c_number("FLT_MAX"), c_number("0.1x")
    (0.0001, 0.1, inf, None, None)
    """
    match = _C_NUMBER.match(str(text))
    if not match or str(text)[match.end():].strip():
        return None
    return float(match.group(1))


def read_text(path, what: str) -> list[str]:
    """The lines of a text file (read-only, UTF-8 with replacement), or a one-line error."""
    p = Path(path)
    if not p.exists():
        raise ParameterFileError(p, f"no such {what}")
    if p.is_dir():
        raise ParameterFileError(p, f"is a directory, not a {what}")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise ParameterFileError(p, f"cannot read: {exc.strerror or exc}") from None
    if b"\0" in data[:4096]:
        raise ParameterFileError(p, f"is a binary file, not a {what} (text)")
    return data.decode("utf-8", errors="replace").splitlines()


def read_output_list(path, kinds: dict, default_kind: str | None = None) -> tuple[str, list]:
    """An output list: the first column of a text file, with its header naming the quantity.

    Parameters
    ----------
    path : str or Path
    kinds : dict of str to str
        Header word (lower case) -> kind (``{"redshift": "redshift", "scale factor": "a", "time": "time"}``).
    default_kind : str, optional
        The kind when the file has no header (GADGET: scale factors or times, one per line).

    Returns
    -------
    (kind, values)

    Raises
    ------
    ParameterFileError
        For a missing or unreadable file, an unknown header, or a value that is not a number.
    """
    kind = default_kind
    values = []
    for number, raw in enumerate(read_text(path, "output list"), start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith(("#", "%")):
            header = line.lstrip("#% ").lower()
            for word, k in kinds.items():
                if header.startswith(word):
                    kind = k
                    break
            continue
        first = re.split(r"[\s,]+", line)[0]
        value = c_number(first)
        if value is None or not math.isfinite(value):
            raise ParameterFileError(path, f"{first!r} is not a number", number)
        values.append(value)
    if kind is None:
        raise ParameterFileError(path, "no header line saying what the list holds (# Redshift, # Scale Factor, # Time)")
    if not values:
        raise ParameterFileError(path, "no output in the list")
    return kind, values
