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

__all__ = ["FigureData", "figure_data", "star_map", "NH_GRID_CM3", "STAR_MAP_RADIUS_PC", "JEANS_LINE_PARTICLES"]

NH_GRID_CM3 = np.logspace(-6.0, 10.0, 161)
"""n_H grid [cm^-3] of the drawn criteria curves (0.1 dex)."""
STAR_MAP_RADIUS_PC = 25e3
"""Radius of the stellar surface density map (Fig. 9 of the paper: r = 25 kpc)."""
JEANS_LINE_PARTICLES = (1, 10, 100)
"""The softened Jeans mass is drawn where it equals N m_B for these N (Fig. 8 of the paper)."""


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


def _face_on(x, v, m):
    """(rotation, projection text): face-on by the stars' angular momentum, or the x-y plane."""
    if v is None:
        return np.eye(3), "x-y plane of the snapshot (no stellar velocities)"
    vv = v - np.average(v, axis=0, weights=m) if len(v) else v
    L_vec = (m[:, None] * np.cross(x, vv)).sum(axis=0)
    if np.linalg.norm(L_vec) > 0:
        return rotation_to_z(L_vec / np.linalg.norm(L_vec)), "face-on (stellar angular momentum along the line of sight)"
    return np.eye(3), "x-y plane of the snapshot (no stellar velocities)"


def star_map(snap, stars, formed, centre_pc, clumps) -> tuple[dict, tuple]:
    """(map dict, notes): formed stars within 25 kpc of the centre, face-on (Fig. 9), in pc."""
    if stars is None:
        return empty_star_map(), ()
    x = np.asarray(to_internal(stars.coordinates, "length", "star coordinates"), np.float64)[formed] - centre_pc
    box = snap.boxsize if getattr(snap, "periodic", False) else None
    radius = STAR_MAP_RADIUS_PC
    if box is not None:
        L = np.asarray(to_internal(box, "length", "boxsize"), float) * np.ones(3)
        x -= L * np.round(x / L)
        radius = min(radius, 0.5 * float(L.min()))  # a box smaller than the paper's 50 kpc map: map the whole box
    m = np.asarray(to_internal(stars.masses, "mass", "star masses"), np.float64)[formed]
    inside = (x**2).sum(axis=1) < radius**2
    v = _star_velocities(stars)
    notes = () if v is not None else ("stellar map: no star velocities, projected on the snapshot's x-y plane",)
    rot, projection = _face_on(x[inside], None if v is None else v[formed][inside], m[inside])
    xr = x[inside] @ rot.T
    out = dict(empty_star_map(), x_pc=xr[:, 0], y_pc=xr[:, 1], masses_Msun=m[inside], projection=projection,
               radius_pc=radius)
    if len(clumps) and {"x_pc", "y_pc", "z_pc"} <= set(clumps.columns):
        c = clumps[["x_pc", "y_pc", "z_pc"]].to_numpy(float) - centre_pc
        if box is not None:
            c -= L * np.round(c / L)
        cr = c @ rot.T
        out.update(clump_x_pc=cr[:, 0], clump_y_pc=cr[:, 1],
                   clump_massive=clumps["massive"].to_numpy(bool) if "massive" in clumps else np.zeros(len(c), bool),
                   clump_mass_Msun=clumps["mass_Msun"].to_numpy(float) if "mass_Msun" in clumps else np.zeros(len(c)))
    return out, notes


def figure_data(snap, info, zone, zone_method: str, clumps) -> tuple[FigureData, tuple]:
    """Stage "figures": (FigureData, notes) for one snapshot."""
    from .clumps import stars_or_none

    stars = stars_or_none(snap) if clumps.n_stars else None
    smap, notes = star_map(snap, stars, clumps.formed, np.asarray(clumps.centre_pc), clumps.table)
    nH_min = float(zone.nH_min.to_value("cm**-3"))
    return FigureData((NH_GRID_CM3, _zone_boundary(zone)), nH_min, _jeans_lines(info.resolution, zone_method, info.X_H),
                      smap), notes
