"""A sub-volume of a chunk plan: the chunks' cells that overlap a sphere or a box, plus ghosts.

:func:`region_chunks` keeps, in every chunk, only the cells whose particles' bounding boxes
overlap the region (minimum image in a periodic box) and drops chunks left without cells. Ghost
layers are still taken from the whole cell table, so densities and FoF groups near the region's
edge are those of the whole snapshot. Owned particles of a kept cell can lie outside the region:
select them exactly with :meth:`Region.contains` on their positions.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..errors import InvalidParameterError
from .plan import Chunk, ChunkPlan, box_distance

__all__ = ["Region", "make_region", "region_chunks"]


def _kpc(value, name, shape=None):
    from ..units import to_internal

    if hasattr(value, "units") or (isinstance(value, (list, tuple)) and value and hasattr(value[0], "units")):
        arr = np.asarray(to_internal(value, "length", name), dtype=np.float64) / 1000.0
    else:
        arr = np.asarray(value, dtype=np.float64)  # plain numbers: kpc
    if shape is not None and arr.shape != shape:
        raise InvalidParameterError(name, value, f"must have shape {shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidParameterError(name, value, "must be finite")
    return arr


@dataclass(frozen=True)
class Region:
    """A sphere (``centre``, ``radius``) or a box (``lower``, ``upper``), physical kpc."""

    centre: np.ndarray | None = None
    radius: float | None = None
    lower: np.ndarray | None = None
    upper: np.ndarray | None = None

    def describe(self) -> str:
        """For a report: ``sphere centre (x, y, z) kpc, radius r kpc`` or ``box [lo] - [hi] kpc``."""
        if self.radius is not None:
            return f"sphere centre ({', '.join(f'{v:g}' for v in self.centre)}) kpc, radius {self.radius:g} kpc"
        return (f"box ({', '.join(f'{v:g}' for v in self.lower)}) - ({', '.join(f'{v:g}' for v in self.upper)}) kpc")

    def overlaps(self, lo, hi, box=None) -> np.ndarray:
        """Whether boxes [lo, hi] (M, 3) overlap the region."""
        if self.radius is not None:
            return box_distance(lo, hi, self.centre, self.centre, box) <= self.radius
        return box_distance(lo, hi, self.lower, self.upper, box) <= 0.0

    def contains(self, x, box=None) -> np.ndarray:
        """Whether points ``x`` (N, 3, kpc) are inside (minimum image)."""
        x = np.asarray(x, dtype=np.float64)
        if self.radius is not None:
            d = x - self.centre
            if box is not None:
                d -= box * np.round(d / box)
            return np.einsum("ij,ij->i", d, d) <= self.radius ** 2
        mid, half = (self.lower + self.upper) / 2, (self.upper - self.lower) / 2
        d = x - mid
        if box is not None:
            d -= box * np.round(d / box)
        return np.all(np.abs(d) <= half, axis=1)


def make_region(centre=None, radius=None, box=None) -> Region:
    """A :class:`Region` from unyt lengths (or plain kpc): ``centre`` + ``radius``, or ``box=(lower, upper)``."""
    if box is not None:
        if centre is not None or radius is not None:
            raise InvalidParameterError("box", box, "give either centre and radius, or box")
        lower, upper = _kpc(box[0], "box[0]", (3,)), _kpc(box[1], "box[1]", (3,))
        if np.any(upper < lower):
            raise InvalidParameterError("box", box, "upper corner must not be below the lower corner")
        return Region(lower=lower, upper=upper)
    if centre is None or radius is None:
        raise InvalidParameterError("region", None, "needs centre and radius, or box=(lower, upper)")
    r = float(_kpc(radius, "radius"))
    if r < 0:
        raise InvalidParameterError("radius", radius, "must be >= 0")
    return Region(centre=_kpc(centre, "centre", (3,)), radius=r)


def region_chunks(plan: ChunkPlan, region: Region) -> ChunkPlan:
    """The plan restricted to the cells that overlap ``region`` (chunks renumbered from 0)."""
    table = plan.table
    keep = np.zeros(table.ncells, bool)
    for tc in table.types.values():
        has = tc.counts > 0
        keep[has] |= region.overlaps(tc.lo[has], tc.hi[has], plan.source.box)
    chunks = []
    for c in plan.chunks:
        cells = np.asarray(c.cells)[keep[c.cells]]
        if cells.size == 0:
            continue
        counts = {n: int(tc.counts[cells].sum()) for n, tc in table.types.items()}
        chunks.append(Chunk(index=len(chunks), lo=c.lo, hi=c.hi, cells=cells, counts=counts, estimate=c.estimate))
    return replace(plan, chunks=chunks)
