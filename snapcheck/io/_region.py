"""Spatial sub-selection of a snapshot: a sphere or a box, using SWIFT's cell table when present.

SWIFT writes, per top-level cell and particle type, the particle count, the file and offset of
the cell's first particle and the bounding box of its particles (``/Cells``). A region reads only
the rows of the cells whose bounding boxes overlap it, then masks particles exactly. Without a
cell table (every other code) the coordinates are read whole and masked.
"""

from __future__ import annotations

import numpy as np
import unyt

from ..errors import InvalidParameterError
from ..units import to_internal
from ._hdf5 import open_file, read_attrs
from .snapshot import Snapshot

__all__ = ["make_region", "cell_ranges"]


def _as_kpc(value, name, shape=None):
    arr = np.asarray(to_internal(value, "length", name), dtype=np.float64) / 1000.0
    if shape is not None and arr.shape != shape:
        raise InvalidParameterError(name, value, f"must have shape {shape}")
    return arr


def _interval_distance(lo, hi, c, box):
    """Distance along each axis from point ``c`` to the interval [lo, hi] (minimum image)."""
    d = np.maximum(0.0, np.maximum(lo - c, c - hi))
    if box is not None:
        for shift in (-box, box):
            d = np.minimum(d, np.maximum(0.0, np.maximum(lo + shift - c, c - hi - shift)))
    return d


def _cell_table(snap: Snapshot, group: str):
    """(lo, hi, counts, files, offsets) in physical kpc for one particle group, or None."""
    md = snap.metadata
    if md.code != "SWIFT":
        return None
    with open_file(md.files[0]) as fh:
        cells = fh.get("Cells")
        if cells is None or group not in cells.get("Counts", {}):
            return None
        counts = cells["Counts"][group][:].astype(np.int64)
        files = cells["Files"][group][:].astype(np.int64) if "Files" in cells else np.zeros_like(counts)
        offsets = cells["OffsetsInFile"][group][:].astype(np.int64)
        if "MinPositions" in cells and group in cells["MinPositions"]:
            lo = cells["MinPositions"][group][:].astype(np.float64)
            hi = cells["MaxPositions"][group][:].astype(np.float64)
        else:
            size = np.asarray(read_attrs(cells["Meta-data"])["size"], dtype=np.float64)
            centres = cells["Centres"][:].astype(np.float64)
            lo, hi = centres - size / 2, centres + size / 2
    info = next(t for t in md.particle_types.values() if t.group == group)
    factor = info.fields["coordinates"].factor
    return lo * factor, hi * factor, counts, files, offsets


def cell_ranges(snap: Snapshot, group: str, overlaps) -> list | None:
    """Row ranges ``[(file_index, start, stop)]`` of the SWIFT cells for which ``overlaps(lo, hi)`` holds.

    Returns None when the snapshot has no cell table. For a virtual file, offsets of the
    distributed members are turned into offsets in the virtual file.
    """
    table = _cell_table(snap, group)
    if table is None:
        return None
    lo, hi, counts, files, offsets = table
    keep = overlaps(lo, hi) & (counts > 0)
    md = snap.metadata
    if len(md.files) == 1 and files.max(initial=0) > 0:
        # virtual file: member f starts after all particles of members < f
        per_member = np.bincount(files, weights=counts, minlength=files.max() + 1).astype(np.int64)
        start_of = np.concatenate([[0], np.cumsum(per_member)[:-1]])
        offsets = offsets + start_of[files]
        files = np.zeros_like(files)
    order = np.lexsort((offsets[keep], files[keep]))
    ranges = []
    for f, o, n in zip(files[keep][order], offsets[keep][order], counts[keep][order], strict=True):
        if ranges and ranges[-1][0] == f and ranges[-1][2] == o:
            ranges[-1] = (int(f), ranges[-1][1], int(o + n))
        else:
            ranges.append((int(f), int(o), int(o + n)))
    return ranges


def make_region(snap: Snapshot, centre=None, radius=None, box=None) -> Snapshot:
    """Build the region view described in :meth:`Snapshot.region`."""
    boxsize = None
    if snap.periodic and snap.boxsize is not None:
        boxsize = snap.boxsize.to_value("kpc").astype(np.float64)
    if box is not None:
        if centre is not None or radius is not None:
            raise InvalidParameterError("box", box, "give either centre and radius, or box")
        lower = _as_kpc(box[0], "box[0]", (3,))
        upper = _as_kpc(box[1], "box[1]", (3,))
        if np.any(upper < lower):
            raise InvalidParameterError("box", box, "upper corner must not be below the lower corner")
        mid, half = (lower + upper) / 2, (upper - lower) / 2

        def overlaps(lo, hi):
            return np.all(_interval_distance(lo, hi, mid, boxsize) <= half, axis=-1)

        def inside(x):
            d = x - mid
            if boxsize is not None:
                d -= boxsize * np.round(d / boxsize)
            return np.all(np.abs(d) <= half, axis=-1)
    else:
        if centre is None or radius is None:
            raise InvalidParameterError("region", None, "needs centre and radius, or box=(lower, upper)")
        c = _as_kpc(centre, "centre", (3,))
        r = float(_as_kpc(radius, "radius"))
        if not r >= 0:
            raise InvalidParameterError("radius", radius, "must be >= 0")

        def overlaps(lo, hi):
            return np.sum(_interval_distance(lo, hi, c, boxsize) ** 2, axis=-1) <= r * r

        def inside(x):
            d = x - c
            if boxsize is not None:
                d -= boxsize * np.round(d / boxsize)
            return np.einsum("ij,ij->i", d, d) <= r * r

    region_info = {"centre": centre, "radius": radius, "box": box, "rows_read": {}}
    sets = {}
    for name, info in snap.metadata.particle_types.items():
        if info.count == 0 or "coordinates" not in info.fields:
            continue
        full = snap[name]
        ranges = cell_ranges(snap, info.group, overlaps)
        if ranges is not None and not ranges:
            coords = np.empty((0, 3))
        else:
            coords = full.read_rows("coordinates", ranges)
        mask = inside(coords)
        region_info["rows_read"][name] = len(coords)
        sets[name] = full.select_rows(ranges, mask, unyt.unyt_array(coords[mask], full.units_of("coordinates")))
    return snap.view(particle_sets=sets, region_info=region_info)
