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

from ._lazy import lazy_module
from .errors import InvalidParameterError
from .units import to_internal

unyt = lazy_module("unyt")  # imported on first use: the readers and `snapcheck info` need no unyt

__all__ = ["wrap_into_box", "minimum_image",  # noqa: F822 - made by __getattr__
           "offsets", "box_distance", "point_box_distance", "Region",
           "make_region", "parse_region", "length_unit", "FRAMES"]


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
        # not cached on its own: inlined into every caller, it is compiled (and cached) only as part of them,
        # and a cache flag here would make the compile notice wait for a file numba never writes
        value = numba.njit(nogil=True, inline="always")(_minimum_image)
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


FRAMES = {(0, 0): "physical", (1, 0): "comoving", (0, -1): "physical, h-scaled", (1, -1): "comoving, h-scaled"}
"""Length frames of a region: (n, m) of ``physical = value x a^n x h^m`` (a scale factor, h little h)."""


@dataclass(frozen=True)
class Region:
    """A sphere (``centre``, ``radius``) or an axis-aligned box (``lower``, ``upper``), or a halo of a catalogue.

    Build one with :func:`make_region` (unyt lengths or their text) or :func:`parse_region` (the
    command line's ``sphere=X,Y,Z,R[unit]``, ``box=...`` or ``halo=ID`` text). Lengths are in pc
    of the region's ``frame``: ``physical = value x a^n x h^m`` with ``frame = (n, m)``; (0, 0)
    is physical, (1, 0) comoving (``cMpc``, ``ckpc``), (0, -1) h-scaled (``Mpc/h``), (1, -1) both
    (``cMpc/h``, as Gadget and most catalogues write them). A comoving or h-scaled region becomes
    physical only with a snapshot's own a and h (:meth:`resolve`); a halo region with the
    snapshot's catalogue (:func:`snapcheck.io.haloes.halo_region`). :meth:`contains` and
    :meth:`overlaps` need a physical region. Periodic boxes use the minimum image.
    """

    centre: np.ndarray | None = None
    radius: float | None = None
    lower: np.ndarray | None = None
    upper: np.ndarray | None = None
    frame: tuple = (0, 0)
    halo: int | None = None
    given: str | None = None

    @property
    def is_sphere(self) -> bool:
        """True for a sphere, False for a box (and for a halo not yet resolved)."""
        return self.radius is not None

    @property
    def is_physical(self) -> bool:
        """Whether the lengths are physical pc (a comoving, h-scaled or halo region must be resolved first)."""
        return tuple(self.frame) == (0, 0) and self.halo is None

    def resolve(self, scale_factor: float, little_h: float | None) -> Region:
        """The physical region at scale factor ``scale_factor`` and Hubble parameter ``little_h``.

        Raises
        ------
        InvalidParameterError
            An h-scaled region and a snapshot that records no h; a halo region (its catalogue
            resolves it).
        """
        if self.halo is not None:
            raise InvalidParameterError("region", self.describe(), "a halo region is resolved by the snapshot's "
                                        "halo catalogue (--haloes)")
        if self.is_physical:
            return self
        n, m = self.frame
        if m and not little_h:
            raise InvalidParameterError("region", self.describe(), "is h-scaled (.../h) but the snapshot records no "
                                        "Hubble parameter h")
        f = float(scale_factor) ** n * (float(little_h) ** m if m else 1.0)
        given = f"{self.describe()} at a = {float(scale_factor):.6g}" + (f", h = {float(little_h):.6g}" if m else "")
        if self.is_sphere:
            return Region(centre=self.centre * f, radius=self.radius * f, given=given)
        return Region(lower=self.lower * f, upper=self.upper * f, given=given)

    def describe(self) -> str:
        """For a report: ``sphere centre (x, y, z) kpc, radius r kpc``, ``box (lo) - (hi) kpc`` or ``halo ID``.

        Comoving and h-scaled regions are described in their own frame (``cMpc/h``); a resolved
        one adds what it was given as.
        """
        if self.halo is not None and self.centre is None:
            return f"halo {self.halo}"
        unit, scale = _FRAME_UNITS[tuple(self.frame)]

        def show(v):
            return ", ".join(f"{float(x) / scale:g}" for x in np.atleast_1d(v))

        if self.is_sphere:
            text = f"sphere centre ({show(self.centre)}) {unit}, radius {show(self.radius)} {unit}"
        else:
            text = f"box ({show(self.lower)}) - ({show(self.upper)}) {unit}"
        return text + (f" (from {self.given})" if self.given else "")

    def _physical(self) -> None:
        if not self.is_physical:
            raise InvalidParameterError("region", self.describe(), "is not physical: resolve it with a snapshot's "
                                        "a and h first (Region.resolve)")

    def overlaps(self, lo, hi, box=None) -> np.ndarray:
        """Whether boxes ``[lo, hi]`` (M, 3, pc) reach into the (physical) region."""
        self._physical()
        if self.is_sphere:
            return box_distance(lo, hi, self.centre, self.centre, box) <= self.radius
        return box_distance(lo, hi, self.lower, self.upper, box) <= 0.0

    def contains(self, x, box=None) -> np.ndarray:
        """Whether points ``x`` (N, 3, pc) are inside the (physical) region (minimum image with ``box``)."""
        self._physical()
        if self.is_sphere:
            d = offsets(x, self.centre, box)
            return np.einsum("ij,ij->i", d, d) <= self.radius ** 2
        mid, half = (self.lower + self.upper) / 2, (self.upper - self.lower) / 2
        return np.all(np.abs(offsets(x, mid, box)) <= half, axis=1)


_FRAME_UNITS = {(0, 0): ("kpc", 1e3), (1, 0): ("cMpc", 1e6), (0, -1): ("Mpc/h", 1e6), (1, -1): ("cMpc/h", 1e6)}

_UNIT_RE = re.compile(r"^(?P<c>c(?=(?:k|M|G)?pc(?:/h)?$))?(?P<unit>[A-Za-z]+)(?P<h>/h)?$")


def length_unit(text: str, name: str = "region"):
    """``"kpc"``, ``"cMpc"``, ``"Mpc/h"``, ``"ckpc/h"`` -> (unyt unit, frame (n, m) of :class:`Region`).

    A ``c`` before ``pc``, ``kpc``, ``Mpc`` or ``Gpc`` marks a comoving length (``cMpc``: comoving
    Mpc, physical = value x a; so ``cpc`` is a comoving parsec, not a centiparsec); a trailing
    ``/h`` an h-scaled one (``Mpc/h``: physical = value / h), as halo catalogues write them. Any
    other unyt length unit (``cm``, ``ly``) is physical.

    Examples
    --------
    >>> [(str(u), f) for u, f in (length_unit("kpc"), length_unit("cMpc/h"), length_unit("ckpc"), length_unit("cm"))]
    [('kpc', (0, 0)), ('Mpc', (1, -1)), ('kpc', (1, 0)), ('cm', (0, 0))]
    """
    m = _UNIT_RE.match(str(text).strip())
    try:
        unit = unyt.Unit(m.group("unit")) if m else None
    except (unyt.exceptions.UnitParseError, ValueError, AttributeError):
        unit = None
    if unit is None or unit.dimensions != unyt.dimensions.length:
        raise InvalidParameterError(name, text, "needs a length unit such as pc, kpc, Mpc, cMpc, ckpc/h or Mpc/h")
    return unit, (1 if m.group("c") else 0, -1 if m.group("h") else 0)


def _pc(value, name: str, shape=None) -> tuple[np.ndarray, tuple | None]:
    """(values in pc of their frame, frame or None for a unyt value) of a unyt length or its text."""
    frame = None
    if isinstance(value, str):
        value, frame = _length_text(value, name)
    arr = np.asarray(to_internal(value, "length", name), dtype=np.float64)
    if shape is not None and arr.shape != shape:
        raise InvalidParameterError(name, value, f"must have shape {shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidParameterError(name, value, "must be finite")
    return arr, frame


_NUMBERS_UNIT_RE = re.compile(r"\s*([-+0-9.eE,\s]+?)\s*([A-Za-z]+(?:/h)?)?\s*")


def _length_text(text: str, name: str, default_unit: str | None = None):
    """``"1.5kpc"``, ``"5,5,5 cMpc/h"`` -> (unyt quantity or array in the unit, frame of :func:`length_unit`)."""
    m = _NUMBERS_UNIT_RE.fullmatch(text)
    if m is None or (m.group(2) is None and default_unit is None):
        raise InvalidParameterError(name, text, "must be numbers separated by commas, then a length unit")
    try:
        values = [float(v) for v in m.group(1).split(",")]
    except ValueError:
        raise InvalidParameterError(name, text, "must be numbers separated by commas, then a length unit") from None
    unit, frame = length_unit(m.group(2) or default_unit, name)
    q = unyt.unyt_quantity(values[0], unit) if len(values) == 1 else unyt.unyt_array(values, unit)
    return q, frame


MAX_REGION_PC = 1e12
"""Largest region coordinate or size accepted [pc] (the largest box side a reader accepts)."""


def _frame_of(frames, comoving: bool, h_scaled: bool) -> tuple:
    """The one frame of a region's lengths: from their text, else the ``comoving``/``h_scaled`` keywords."""
    given = {f for f in frames if f is not None}
    if len(given) > 1:
        raise InvalidParameterError("region", [FRAMES[f] for f in sorted(given)],
                                    "give every length of a region in one frame (all physical, all comoving, ...)")
    keywords = (1 if comoving else 0, -1 if h_scaled else 0)
    if given and (comoving or h_scaled) and given != {keywords}:
        raise InvalidParameterError("region", FRAMES[next(iter(given))], "the lengths' units and the comoving/h_scaled "
                                    "keywords disagree")
    return next(iter(given)) if given else keywords


def make_region(centre=None, radius=None, box=None, *, comoving: bool = False, h_scaled: bool = False,
                halo: int | None = None) -> Region:
    """A :class:`Region`: ``centre`` and ``radius``, ``box=(lower, upper)``, or ``halo=ID``.

    Lengths are unyt quantities or their text (``"1.5kpc"``, ``"5,5,5kpc"``, ``"7.6,5.3,0.87cMpc"``,
    ``"450ckpc/h"``: comoving and h-scaled units as :func:`length_unit` reads them). unyt has no
    comoving units: for unyt values, ``comoving=True`` (physical = value x a) and ``h_scaled=True``
    (physical = value / h) say that they are. Such a region becomes physical per snapshot
    (:meth:`Region.resolve`); so does a halo (the snapshot's catalogue).

    Raises
    ------
    InvalidParameterError
        Both or neither shape given, a negative radius, an upper corner below the lower one,
        lengths in different frames, non-finite values or values beyond any simulation (> 1e12 pc).

    Examples
    --------
    >>> r = make_region(centre="7.61786,5.27278,0.8673cMpc", radius="0.45cMpc")
    >>> r.describe()
    'sphere centre (7.61786, 5.27278, 0.8673) cMpc, radius 0.45 cMpc'
    >>> r.resolve(0.2857142857142857, 0.6777).describe()
    'sphere centre (2176.53, 1506.51, 247.8) kpc, radius 128.571 kpc (from sphere centre (7.61786, 5.27278, 0.8673) \
cMpc, radius 0.45 cMpc at a = 0.285714)'
    """
    if halo is not None:
        if centre is not None or radius is not None or box is not None:
            raise InvalidParameterError("halo", halo, "give a halo, or a sphere or box, not both")
        if isinstance(halo, bool) or int(halo) != halo:
            raise InvalidParameterError("halo", halo, "must be an integer halo ID")
        return Region(halo=int(halo))
    if box is not None:
        if centre is not None or radius is not None:
            raise InvalidParameterError("box", box, "give either centre and radius, or box")
        try:
            lo_value, hi_value = box
        except (TypeError, ValueError):
            raise InvalidParameterError("box", box, "must be (lower corner, upper corner)") from None
        (lower, f_lo), (upper, f_hi) = _pc(lo_value, "box[0]", (3,)), _pc(hi_value, "box[1]", (3,))
        frame = _frame_of((f_lo, f_hi), comoving, h_scaled)
        if np.any(upper < lower):
            raise InvalidParameterError("box", box, "upper corner must not be below the lower corner")
        if max(np.abs(lower).max(), np.abs(upper).max()) > MAX_REGION_PC:
            raise InvalidParameterError("box", box, "beyond any simulation (> 1e12 pc)")
        return Region(lower=lower, upper=upper, frame=frame)
    if centre is None or radius is None:
        raise InvalidParameterError("region", None, "needs centre and radius, box=(lower, upper), or halo=ID")
    (r, f_r), (c, f_c) = _pc(radius, "radius"), _pc(centre, "centre", (3,))
    r = float(r)
    frame = _frame_of((f_c, f_r), comoving, h_scaled)
    if r < 0:
        raise InvalidParameterError("radius", radius, "must be >= 0")
    if r > MAX_REGION_PC or np.abs(c).max() > MAX_REGION_PC:
        raise InvalidParameterError("radius" if r > MAX_REGION_PC else "centre", radius if r > MAX_REGION_PC
                                    else centre, "beyond any simulation (> 1e12 pc)")
    return Region(centre=c, radius=r, frame=frame)


def parse_region(text: str) -> Region:
    """``sphere=X,Y,Z,R[unit]``, ``box=X0,Y0,Z0,X1,Y1,Z1[unit]`` or ``halo=ID`` -> Region.

    The unit ends the list (default kpc) and may be comoving or h-scaled (``cMpc``, ``ckpc/h``,
    ``Mpc/h``: :func:`length_unit`); ``halo=ID`` is a halo of the snapshot's catalogue.

    Raises
    ------
    InvalidParameterError
        (argument ``region``) with what is wrong with the text.

    Examples
    --------
    >>> parse_region("sphere=7.61786,5.27278,0.8673,0.45cMpc").frame, parse_region("halo=8").describe()
    ((1, 0), 'halo 8')
    """
    shape, _, rest = str(text).partition("=")
    shape = shape.strip()
    if shape == "halo":
        try:
            return make_region(halo=int(rest.strip()))
        except ValueError:
            raise InvalidParameterError("region", text, "halo=ID needs an integer halo ID (the catalogue's)") from None
    n_want = {"sphere": 4, "box": 6}.get(shape)
    if n_want is None or _NUMBERS_UNIT_RE.fullmatch(rest) is None:
        raise InvalidParameterError("region", text, "expected sphere=X,Y,Z,R, box=X0,Y0,Z0,X1,Y1,Z1 (unit at the end) "
                                    "or halo=ID")
    q, frame = _length_text(rest, "region", default_unit="kpc")
    values = np.atleast_1d(q.d)
    if values.size != n_want:
        raise InvalidParameterError("region", text, f"{shape} needs {n_want} numbers and a length unit")
    q = unyt.unyt_array(values, q.units)
    comoving, h_scaled = frame[0] == 1, frame[1] == -1
    if shape == "sphere":
        if not q[3] > 0:
            raise InvalidParameterError("region", text, "the radius must be positive")
        return make_region(centre=q[:3], radius=q[3], comoving=comoving, h_scaled=h_scaled)
    if not (q[3:] > q[:3]).all():
        raise InvalidParameterError("region", text, "the upper corner must exceed the lower one on every axis")
    return make_region(box=(q[:3], q[3:]), comoving=comoving, h_scaled=h_scaled)
