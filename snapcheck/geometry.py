"""Periodic geometry, once: folding into the box, the minimum image, distances between boxes, regions.

Every module that needs a periodic separation or a box distance takes it from here, in whatever
length unit its arrays are in (snapcheck's internal unit is the parsec; the functions only need
every argument in the same unit). :func:`minimum_image` is the scalar form for the numba cores
(:mod:`snapcheck.sph`, :mod:`snapcheck.clumps`); :func:`offsets` the array form.

:class:`Region` is the one sub-volume type (a sphere or an axis-aligned box, physical pc) used by
:meth:`snapcheck.io.Snapshot.region`, ``snapcheck.audit(region=...)`` and the chunk planner.

Examples
--------
>>> import numpy as np
>>> wrap_into_box(np.array([[-1.0, 5.0, 10.0]]), np.array([10.0, 10.0, 10.0])).tolist()
[[9.0, 5.0, 0.0]]
>>> from snapcheck.geometry import minimum_image    # jitted with numba on this first use
>>> minimum_image(9.0, 10.0, True)
-1.0
>>> offsets(np.array([[9.0, 1.0, 5.0]]), np.array([1.0, 9.0, 5.0]), np.full(3, 10.0)).tolist()
[[-2.0, 2.0, 0.0]]
>>> r = make_region(centre="5,5,5kpc", radius="1.5kpc")
>>> r.describe(), r.contains(np.array([[5000.0, 5000.0, 6400.0], [5000.0, 5000.0, 6600.0]])).tolist()
('sphere centre (5, 5, 5) kpc, radius 1.5 kpc', [True, False])
"""

from __future__ import annotations

import importlib
import re
from dataclasses import dataclass

import numpy as np
import unyt

from .errors import InvalidParameterError
from .units import to_internal

__all__ = ["wrap_into_box", "minimum_image",  # noqa: F822 - made by __getattr__
           "offsets", "box_distance", "point_box_distance", "Region",
           "make_region", "parse_region"]


def wrap_into_box(pos: np.ndarray, box: np.ndarray) -> np.ndarray:
    """Positions folded into ``[0, L)`` per axis (same unit as ``box``).

    ``x % L`` is exactly ``L`` for tiny negative ``x`` (rounding); such values are folded to 0.
    The input is returned unchanged (not copied) when it is inside the box already.
    """
    pos = np.asarray(pos, dtype=np.float64)
    if np.all((pos >= 0) & (pos < box)):
        return pos
    out = np.mod(pos, box)
    out[out >= box] = 0.0
    return out


def _minimum_image(dx: float, side: float, periodic: bool) -> float:
    """Separation ``dx`` (both points inside ``[0, side)``) folded to ``[-side/2, side/2]``.

    Jitted on first use as :data:`minimum_image` (a module attribute made by ``__getattr__``), so
    that importing this module does not import numba (``snapcheck info`` needs the geometry, not
    the compiled cores that call the numba form).
    """
    if periodic:
        if dx > 0.5 * side:
            return dx - side
        if dx < -0.5 * side:
            return dx + side
    return dx


def __getattr__(name: str):
    """:data:`minimum_image`: :func:`_minimum_image` jitted with numba (imported here, on first use)."""
    if name == "minimum_image":
        numba = importlib.import_module("numba")
        value = numba.njit(cache=True, nogil=True, inline="always")(_minimum_image)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def offsets(x, c, box=None) -> np.ndarray:
    """Separations ``x - c`` (broadcast), each axis folded to ``[-L/2, L/2]`` when ``box`` (L per axis) is given."""
    d = np.asarray(x, dtype=np.float64) - c
    if box is not None:
        d -= box * np.round(d / box)
    return d


def box_distance(lo, hi, blo, bhi, box=None) -> np.ndarray:
    """Distance between boxes ``[lo, hi]`` (M, 3) and the box ``[blo, bhi]`` (3,); minimum image with ``box``.

    0 where they overlap. A point is a box with ``blo == bhi``.
    """
    gap = np.maximum(0.0, np.maximum(blo - hi, lo - bhi))
    if box is not None:
        for shift in (-box, box):
            gap = np.minimum(gap, np.maximum(0.0, np.maximum(blo + shift - hi, lo - bhi - shift)))
    return np.sqrt(np.einsum("ij,ij->i", gap, gap))


def point_box_distance(x, lo, hi, box=None) -> np.ndarray:
    """Distance from points ``x`` (N, 3) to the box ``[lo, hi]``, minimum image when ``box`` is given."""
    gap = np.maximum(0.0, np.maximum(lo - x, x - hi))
    if box is not None:
        for shift in (-box, box):
            gap = np.minimum(gap, np.maximum(0.0, np.maximum(lo - x - shift, x + shift - hi)))
    return np.sqrt(np.einsum("ij,ij->i", gap, gap))


@dataclass(frozen=True)
class Region:
    """A sphere (``centre``, ``radius``) or an axis-aligned box (``lower``, ``upper``), physical pc.

    Build one with :func:`make_region` (unyt lengths) or :func:`parse_region` (the command line's
    ``sphere=X,Y,Z,R[unit]`` text). Periodic boxes use the minimum image in :meth:`contains` and
    :meth:`overlaps`.
    """

    centre: np.ndarray | None = None
    radius: float | None = None
    lower: np.ndarray | None = None
    upper: np.ndarray | None = None

    @property
    def is_sphere(self) -> bool:
        """True for a sphere, False for a box."""
        return self.radius is not None

    def describe(self) -> str:
        """For a report: ``sphere centre (x, y, z) kpc, radius r kpc`` or ``box (lo) - (hi) kpc``."""
        def kpc(v):
            return ", ".join(f"{float(x) / 1000.0:g}" for x in np.atleast_1d(v))

        if self.is_sphere:
            return f"sphere centre ({kpc(self.centre)}) kpc, radius {kpc(self.radius)} kpc"
        return f"box ({kpc(self.lower)}) - ({kpc(self.upper)}) kpc"

    def overlaps(self, lo, hi, box=None) -> np.ndarray:
        """Whether boxes ``[lo, hi]`` (M, 3, pc) reach into the region."""
        if self.is_sphere:
            return box_distance(lo, hi, self.centre, self.centre, box) <= self.radius
        return box_distance(lo, hi, self.lower, self.upper, box) <= 0.0

    def contains(self, x, box=None) -> np.ndarray:
        """Whether points ``x`` (N, 3, pc) are inside (minimum image with ``box``)."""
        if self.is_sphere:
            d = offsets(x, self.centre, box)
            return np.einsum("ij,ij->i", d, d) <= self.radius ** 2
        mid, half = (self.lower + self.upper) / 2, (self.upper - self.lower) / 2
        return np.all(np.abs(offsets(x, mid, box)) <= half, axis=1)


def _pc(value, name: str, shape=None) -> np.ndarray:
    if isinstance(value, str):
        value = _length_text(value, name)
    arr = np.asarray(to_internal(value, "length", name), dtype=np.float64)
    if shape is not None and arr.shape != shape:
        raise InvalidParameterError(name, value, f"must have shape {shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidParameterError(name, value, "must be finite")
    return arr


def _length_text(text: str, name: str):
    """``"1.5kpc"`` or ``"5,5,5 kpc"`` -> a unyt quantity or array."""
    m = re.fullmatch(r"\s*([-+0-9.eE,\s]+?)\s*([A-Za-z]+)\s*", text)
    if m is None:
        raise InvalidParameterError(name, text, "must be numbers separated by commas, then a length unit")
    try:
        values = [float(v) for v in m.group(1).split(",")]
        unit = unyt.Unit(m.group(2))
    except (ValueError, unyt.exceptions.UnitParseError):
        raise InvalidParameterError(name, text, "must be numbers separated by commas, then a length unit") from None
    return unyt.unyt_quantity(values[0], unit) if len(values) == 1 else unyt.unyt_array(values, unit)


MAX_REGION_PC = 1e12
"""Largest region coordinate or size accepted [pc] (the largest box side a reader accepts)."""


def make_region(centre=None, radius=None, box=None) -> Region:
    """A :class:`Region`: ``centre`` and ``radius``, or ``box=(lower, upper)``.

    Lengths are unyt quantities (or their text, ``"1.5kpc"``, ``"5,5,5kpc"``).

    Raises
    ------
    InvalidParameterError
        Both or neither shape given, a negative radius, an upper corner below the lower one,
        non-finite values or values beyond any simulation (> 1e12 pc).
    """
    if box is not None:
        if centre is not None or radius is not None:
            raise InvalidParameterError("box", box, "give either centre and radius, or box")
        try:
            lo_value, hi_value = box
        except (TypeError, ValueError):
            raise InvalidParameterError("box", box, "must be (lower corner, upper corner)") from None
        lower, upper = _pc(lo_value, "box[0]", (3,)), _pc(hi_value, "box[1]", (3,))
        if np.any(upper < lower):
            raise InvalidParameterError("box", box, "upper corner must not be below the lower corner")
        if max(np.abs(lower).max(), np.abs(upper).max()) > MAX_REGION_PC:
            raise InvalidParameterError("box", box, "beyond any simulation (> 1e12 pc)")
        return Region(lower=lower, upper=upper)
    if centre is None or radius is None:
        raise InvalidParameterError("region", None, "needs centre and radius, or box=(lower, upper)")
    r = float(_pc(radius, "radius"))
    if r < 0:
        raise InvalidParameterError("radius", radius, "must be >= 0")
    c = _pc(centre, "centre", (3,))
    if r > MAX_REGION_PC or np.abs(c).max() > MAX_REGION_PC:
        raise InvalidParameterError("radius" if r > MAX_REGION_PC else "centre", radius if r > MAX_REGION_PC
                                    else centre, "beyond any simulation (> 1e12 pc)")
    return Region(centre=c, radius=r)


def parse_region(text: str) -> Region:
    """``sphere=X,Y,Z,R[unit]`` or ``box=X0,Y0,Z0,X1,Y1,Z1[unit]`` (unit at the end, default kpc) -> Region.

    Raises
    ------
    InvalidParameterError
        (argument ``region``) with what is wrong with the text.
    """
    shape, _, rest = str(text).partition("=")
    shape = shape.strip()
    m = re.fullmatch(r"\s*([-+0-9.eE,\s]+?)\s*([A-Za-z]+)?\s*", rest)
    n_want = {"sphere": 4, "box": 6}.get(shape)
    if n_want is None or m is None:
        raise InvalidParameterError("region", text, "expected sphere=X,Y,Z,R or box=X0,Y0,Z0,X1,Y1,Z1 (unit at the end)")
    try:
        values = [float(v) for v in m.group(1).split(",")]
        unit = unyt.Unit(m.group(2) or "kpc")
    except (ValueError, unyt.exceptions.UnitParseError):
        raise InvalidParameterError("region", text, "numbers separated by commas, then a length unit") from None
    if len(values) != n_want or unit.dimensions != unyt.dimensions.length:
        raise InvalidParameterError("region", text, f"{shape} needs {n_want} numbers and a length unit")
    q = unyt.unyt_array(values, unit)
    if shape == "sphere":
        if not q[3] > 0:
            raise InvalidParameterError("region", text, "the radius must be positive")
        return make_region(centre=q[:3], radius=q[3])
    if not (q[3:] > q[:3]).all():
        raise InvalidParameterError("region", text, "the upper corner must exceed the lower one on every axis")
    return make_region(box=(q[:3], q[3:]))
