"""Stage "figures": what the report draws besides the gas partials (curves and the stellar map).

Only the curves of the criteria (zone boundary, Jeans lines: functions of the resolution, not of
the particles) and the stellar surface-density map (stars within 25 kpc, Fig. 9 of the paper).
The phase diagrams and cumulative curves come from :class:`~snapcheck.stages.gas.GasPartials`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import unyt

from ..criteria import zones as crit_zones
from ..errors import FieldNotFoundError
from ..units import to_internal
from .clumps import stars_or_none

__all__ = ["FigureData", "figure_data", "star_map", "map_partial", "combine_map", "face_on_sums", "face_on", "map_radii",
           "NH_GRID_CM3", "STAR_MAP_RADIUS_PC", "JEANS_LINE_PARTICLES", "STAR_MAP_BINS", "PROFILE_EDGES_PC"]

NH_GRID_CM3 = np.logspace(-6.0, 10.0, 161)
"""n_H grid [cm^-3] of the drawn criteria curves (0.1 dex)."""
STAR_MAP_RADIUS_PC = 25e3
"""Radius of the stellar surface density map (Fig. 9 of the paper: r = 25 kpc)."""
JEANS_LINE_PARTICLES = (1, 10, 100)
"""The softened Jeans mass is drawn where it equals N m_B for these N (Fig. 8 of the paper)."""
STAR_MAP_BINS = 160
"""Pixels along each side of the map's images (the report's ``MAP_BINS``)."""
MAP_NICE = (1.0, 1.5, 2.0, 3.0, 5.0, 7.0)
"""The report draws the map at a half-side of one of these x 10^k pc (its ``_nice_up``), or at the limit."""
MAP_MIN_RADIUS_PC = 100.0
"""Smallest half-side of the map [pc] (the report's floor)."""
PROFILE_EDGES_PC = 10.0 ** np.linspace(-1.0, 5.0, 60001)
"""Projected-radius bin edges [pc] of the map's mass profile (1e-4 dex, 0.1 pc to 100 kpc), for the
report's zoom radius (1.2 x the radius holding 99 % of the mapped mass, to within 2.3e-4 relative)."""


@dataclass(frozen=True)
class FigureData:
    """Curves of the criteria and the stellar map, for :mod:`snapcheck.report.figures`.

    Attributes
    ----------
    zone_boundary : tuple (n_H [cm^-3], T [K])
        Condition (ii) of the runaway zone along :data:`NH_GRID_CM3` (NaN where it cannot hold).
    zone_nH_min_cm3 : float
        Condition (i), n_H,hmin (inf without h_min).
    jeans_lines : dict of int -> (n_H, T)
        Where the softened Jeans mass is N m_B (Fig. 8).
    star_map : dict
        ``x_pc, y_pc, masses_Msun`` of the stars in the map, ``radius_pc``, clump positions
        ``clump_x_pc, clump_y_pc, clump_massive, clump_mass_Msun`` and ``projection``.
    """

    zone_boundary: tuple = field(repr=False)
    zone_nH_min_cm3: float
    jeans_lines: dict = field(repr=False)
    star_map: dict = field(repr=False)


def _zone_boundary(zone) -> np.ndarray:
    with np.errstate(all="ignore"):
        out = zone.T_boundary(unyt.unyt_array(NH_GRID_CM3, "cm**-3"))
    return np.asarray(out.to_value("K"), dtype=float)


def _jeans_lines(res, method: str, x_h: float) -> dict:
    with np.errstate(all="ignore"):
        lines = crit_zones.jeans_resolved_lines(unyt.unyt_array(NH_GRID_CM3, "cm**-3"), res,
                                                JEANS_LINE_PARTICLES, method=method, X_H=x_h)
    return {int(n): (NH_GRID_CM3.copy(), np.asarray(T.to_value("K"), float)) for n, T in lines.items()}


def empty_star_map() -> dict:
    return {"x_pc": np.zeros(0), "y_pc": np.zeros(0), "masses_Msun": np.zeros(0), "radius_pc": STAR_MAP_RADIUS_PC,
            "clump_x_pc": np.zeros(0), "clump_y_pc": np.zeros(0), "clump_massive": np.zeros(0, bool),
            "clump_mass_Msun": np.zeros(0), "projection": "none"}


def rotation_to_z(n: np.ndarray) -> np.ndarray:
    """Rotation matrix that takes the unit vector ``n`` to the z axis."""
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(n, z)
    s, c = np.linalg.norm(v), float(np.dot(n, z))
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx * ((1 - c) / s**2)


def _star_velocities(stars):
    """Star velocities [pc/Myr], or None when the file has none."""
    names = getattr(stars, "field_names", None)
    if names is not None and "velocities" not in names:
        return None
    try:
        v = stars.velocities
    except FieldNotFoundError:  # a reader-like object without field_names
        return None
    return np.asarray(to_internal(v, "velocity", "star velocities"), np.float64)


def map_radii(limit_pc: float) -> tuple:
    """The half-sides [pc] the report may draw the map at.

    Every nice value (:data:`MAP_NICE` x 10^k) in [:data:`MAP_MIN_RADIUS_PC`, ``limit_pc``), and ``limit_pc``.
    """
    out = []
    k = int(np.floor(np.log10(MAP_MIN_RADIUS_PC)))
    while 10.0 ** k < limit_pc:
        out += [m * 10.0 ** k for m in MAP_NICE if MAP_MIN_RADIUS_PC <= m * 10.0 ** k < limit_pc * (1 - 1e-12)]
        k += 1
    return (*out, float(limit_pc))


def face_on_sums(x, v, m) -> np.ndarray:
    """Additive sums for the face-on rotation, shape (10,): [sum m, sum m v (3), sum m x cross v (3), sum m x (3)].

    ``x`` [pc] relative to the centre, ``v`` [pc/Myr] (None: zeros), ``m`` [Msun]. The angular
    momentum about the centre in the frame of the stars' mean velocity is
    sum m x cross v - (sum m x) cross (sum m v) / sum m (:func:`face_on`).
    """
    out = np.zeros(10)
    out[0] = m.sum()
    out[7:10] = (m[:, None] * x).sum(0)
    if v is not None and len(v):
        out[1:4] = (m[:, None] * v).sum(0)
        out[4:7] = (m[:, None] * np.cross(x, v)).sum(0)
    return out


def face_on(sums, has_velocities: bool):
    """(rotation, projection text) from :func:`face_on_sums`: face-on by the stars' angular momentum, or the x-y plane."""
    if has_velocities and sums[0] > 0:
        L_vec = sums[4:7] - np.cross(sums[7:10], sums[1:4] / sums[0])
        if np.linalg.norm(L_vec) > 0:
            return (rotation_to_z(L_vec / np.linalg.norm(L_vec)),
                    "face-on (stellar angular momentum along the line of sight)")
    return np.eye(3), "x-y plane of the snapshot (no stellar velocities)"


def map_partial(xr, m, radii) -> dict | None:
    """Additive map partial of stars at face-on positions ``xr`` [pc] (N, 3) with masses ``m`` [Msun].

    ``{"images": {R: mass per pixel [Msun], STAR_MAP_BINS x STAR_MAP_BINS over [-R, R]^2}, "profile":
    mass per bin of projected radius on PROFILE_EDGES_PC, "mass": sum m}``; None without stars.
    Partials of disjoint sets add (:func:`combine_map`).
    """
    if len(m) == 0:
        return None
    images = {float(R): np.histogram2d(xr[:, 0], xr[:, 1], bins=STAR_MAP_BINS, range=[[-R, R]] * 2, weights=m)[0]
              for R in radii}
    r = np.clip(np.hypot(xr[:, 0], xr[:, 1]), PROFILE_EDGES_PC[0], PROFILE_EDGES_PC[-1])
    profile = np.histogram(r, bins=PROFILE_EDGES_PC, weights=m)[0]
    return {"images": images, "profile": profile, "mass": float(m.sum())}


def combine_map(a, b):
    """Sum of two :func:`map_partial` results (either may be None)."""
    if a is None or b is None:
        return a if b is None else b
    return {"images": {R: a["images"][R] + b["images"][R] for R in a["images"]}, "profile": a["profile"] + b["profile"],
            "mass": a["mass"] + b["mass"]}


def map_entries(part) -> dict:
    """The star-map dict entries of a combined :func:`map_partial`: images, profile, r99_pc, mass_Msun."""
    if part is None:
        return {}
    c = np.cumsum(part["profile"])
    r99 = float(PROFILE_EDGES_PC[min(int(np.searchsorted(c, 0.99 * c[-1])) + 1, PROFILE_EDGES_PC.size - 1)])
    return {"images": part["images"], "profile_edges_pc": PROFILE_EDGES_PC, "profile_Msun": part["profile"],
            "r99_pc": r99, "mass_Msun": part["mass"]}


def clump_entries(clumps, centre_pc, rot, L) -> dict:
    """Projected clump positions [pc] for the map (``clump_x_pc``...), from the catalogue."""
    if not (len(clumps) and {"x_pc", "y_pc", "z_pc"} <= set(clumps.columns)):
        return {}
    c = clumps[["x_pc", "y_pc", "z_pc"]].to_numpy(float) - centre_pc
    if L is not None:
        c -= L * np.round(c / L)
    cr = c @ rot.T
    return {"clump_x_pc": cr[:, 0], "clump_y_pc": cr[:, 1],
            "clump_massive": clumps["massive"].to_numpy(bool) if "massive" in clumps else np.zeros(len(c), bool),
            "clump_mass_Msun": clumps["mass_Msun"].to_numpy(float) if "mass_Msun" in clumps else np.zeros(len(c))}


def map_radius_limit(box_pc) -> float:
    """The map's radius [pc]: :data:`STAR_MAP_RADIUS_PC`, or half the smallest box side in a smaller periodic box."""
    if box_pc is None:
        return STAR_MAP_RADIUS_PC
    # to 12 digits: the box read in another unit (a chunked audit's kpc) gives the same radius
    return min(STAR_MAP_RADIUS_PC, float(f"{0.5 * float(np.min(box_pc)):.12g}"))


def star_map(snap, stars, formed, centre_pc, clumps) -> tuple[dict, tuple]:
    """(map dict, notes): formed stars within 25 kpc of the centre, face-on (Fig. 9), in pc.

    The map is the additive :func:`map_partial` of those stars (images at every radius of
    :func:`map_radii`, a profile of projected radius), as a chunked audit computes it chunk by
    chunk (:mod:`snapcheck.scale.stars`), plus the stars' projected positions ``x_pc``, ``y_pc``
    and ``masses_Msun`` (in-memory audits only).
    """
    if stars is None:
        return empty_star_map(), ()
    x = np.asarray(to_internal(stars.coordinates, "length", "star coordinates"), np.float64)[formed] - centre_pc
    box = snap.boxsize if getattr(snap, "periodic", False) else None
    L = None if box is None else np.asarray(to_internal(box, "length", "boxsize"), float) * np.ones(3)
    if L is not None:
        x -= L * np.round(x / L)
    radius = map_radius_limit(L)  # a box smaller than the paper's 50 kpc map: map the whole box
    m = np.asarray(to_internal(stars.masses, "mass", "star masses"), np.float64)[formed]
    inside = (x**2).sum(axis=1) < radius**2
    v = _star_velocities(stars)
    notes = () if v is not None else (NO_VELOCITIES_NOTE,)
    rot, projection = face_on(face_on_sums(x[inside], None if v is None else v[formed][inside], m[inside]),
                              v is not None)
    xr = x[inside] @ rot.T
    out = dict(empty_star_map(), x_pc=xr[:, 0], y_pc=xr[:, 1], masses_Msun=m[inside], projection=projection,
               radius_pc=radius, **map_entries(map_partial(xr, m[inside], map_radii(radius))))
    out.update(clump_entries(clumps, centre_pc, rot, L))
    return out, notes


NO_VELOCITIES_NOTE = "stellar map: no star velocities, projected on the snapshot's x-y plane"


def figure_data(snap, info, zone, zone_method: str, clumps, *, star_map_data=None) -> tuple[FigureData, tuple]:
    """Stage "figures": (FigureData, notes) for one snapshot.

    ``star_map_data``: a (map dict, notes) computed elsewhere (a chunked audit's
    :func:`snapcheck.scale.stars.chunked_star_map`); default: :func:`star_map` of ``snap``'s stars.
    """
    if star_map_data is None:
        stars = stars_or_none(snap) if clumps.n_stars else None
        star_map_data = star_map(snap, stars, clumps.formed, np.asarray(clumps.centre_pc), clumps.table)
    smap, notes = star_map_data
    nH_min = float(zone.nH_min.to_value("cm**-3"))
    return FigureData((NH_GRID_CM3, _zone_boundary(zone)), nH_min, _jeans_lines(info.resolution, zone_method, info.X_H),
                      smap), notes
