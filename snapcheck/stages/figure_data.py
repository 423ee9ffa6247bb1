"""Stage "figures": what the report draws besides the gas partials (curves and maps).

The curves of the criteria (zone boundary, Jeans lines: functions of the resolution, not of the
particles), the stellar surface-density map (stars within 25 kpc, Fig. 9 of the paper) and the
map of the gas in the runaway collapse zone (recomputed densities) in the same frame. The phase
diagrams and cumulative curves come from :class:`~snapcheck.stages.gas.GasPartials`.

The maps are additive images on fixed grids (:func:`map_partial`), so a chunked audit builds the
stellar map chunk by chunk (:mod:`snapcheck.scale.stars`). Their frame:

* the stars within 25 kpc of the centre (half the box in a smaller periodic box), face-on when
  they rotate (their angular momentum along the line of sight, :func:`face_on`);
* when they do not rotate (stars at rest, or in random motion, have no stable face-on direction:
  two outputs of one run would be drawn turned differently), along the snapshot's z axis, and a
  periodic box smaller than the paper's 50 kpc map whole (:func:`map_frame`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import unyt

from ..clumps import fof
from ..criteria import zones as crit_zones
from ..errors import FieldNotFoundError
from ..geometry import offsets
from ..units import internal_view, to_internal
from .clumps import NO_BIRTH_TIMES_NOTE, stars_or_none

__all__ = ["FigureData", "figure_data", "star_map", "zone_map", "map_partial", "combine_map", "face_on_sums",
           "empty_face_on_sums", "face_on", "map_frame", "spin_parameter", "in_map", "whole_box", "map_radii", "NH_GRID_CM3",
           "STAR_MAP_RADIUS_PC", "JEANS_LINE_PARTICLES", "STAR_MAP_BINS", "PROFILE_EDGES_PC", "FACE_ON_MIN_SPIN"]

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
FACE_ON_MIN_SPIN = 0.3
"""Smallest spin parameter (:func:`spin_parameter`) for a face-on map; below it (or below the
noise of N random velocities, 3 / sqrt(N)) the stars have no net rotation and the map is drawn
along the snapshot's z axis."""
FACE_ON_SUMS_SIZE = 13
"""Length of :func:`face_on_sums`."""
GROUP_MIN_MEMBERS = 10
"""The map also marks compact FoF groups of the stars below the clump threshold, from this many
members (or a fifth of the threshold, whichever is larger): bright spots a reader would otherwise
take for clumps the audit missed."""


@dataclass(frozen=True)
class FigureData:
    """Curves of the criteria and the maps, for :mod:`snapcheck.report.figures`.

    Attributes
    ----------
    zone_boundary : tuple (n_H [cm^-3], T [K])
        Condition (ii) of the runaway zone along :data:`NH_GRID_CM3` (NaN where it cannot hold).
    zone_nH_min_cm3 : float
        Condition (i), n_H,hmin (inf without h_min).
    jeans_lines : dict of int -> (n_H, T)
        Where the softened Jeans mass is N m_B (Fig. 8).
    star_map : dict
        The stellar map (:func:`star_map`): ``images`` {half-side R [pc]: mass per pixel [Msun]},
        the radial ``profile_Msun``, ``r99_pc``, ``mass_Msun``, ``radius_pc`` (the selection
        radius), ``projection`` (words), ``rotation`` (3 x 3), ``whole_box``, ``which``
        ("formed": stars formed in the run; "all": the file has no birth times), the clumps'
        projected positions ``clump_x_pc, clump_y_pc``, ``clump_massive``, ``clump_mass_Msun``,
        ``clump_distance_pc`` and ``clump_inside`` (their stars are in the map); in-memory
        audits also ``x_pc, y_pc, masses_Msun`` of the mapped stars.
    zone_map : dict
        The projected gas mass in the runaway zone with the recomputed densities, in the stellar
        map's frame (:func:`zone_map`: ``images``, ``profile_Msun``, ``r99_pc``, ``mass_Msun``,
        ``radius_pc``, ``projection``); empty when the audit kept no per-particle arrays (a
        chunked audit).
    """

    zone_boundary: tuple = field(repr=False)
    zone_nH_min_cm3: float
    jeans_lines: dict = field(repr=False)
    star_map: dict = field(repr=False)
    zone_map: dict = field(default_factory=dict, repr=False)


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
    """The star map of no stars."""
    return {"x_pc": np.zeros(0), "y_pc": np.zeros(0), "masses_Msun": np.zeros(0), "radius_pc": STAR_MAP_RADIUS_PC,
            "clump_x_pc": np.zeros(0), "clump_y_pc": np.zeros(0), "clump_massive": np.zeros(0, bool),
            "clump_mass_Msun": np.zeros(0), "clump_distance_pc": np.zeros(0), "clump_inside": np.zeros(0, bool),
            "clump_id": np.zeros(0, np.int64), "projection": "none", "rotation": np.eye(3), "whole_box": False,
            "which": "formed"}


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


def whole_box(box_pc) -> bool:
    """Whether a map without rotation shows a whole periodic box: one smaller than the paper's map (2 x 25 kpc)."""
    return box_pc is not None and 0.5 * float(np.min(box_pc)) <= STAR_MAP_RADIUS_PC


def in_map(x, radius_pc: float, whole: bool = False) -> np.ndarray:
    """Which positions ``x`` [pc] (N, 3; relative to the centre, minimum image) the map keeps.

    All of them in a whole-box map (``whole``, :func:`map_frame`), else those within ``radius_pc``.
    """
    x = np.asarray(x, float)
    if whole:
        return np.ones(len(x), bool)
    return (x**2).sum(axis=1) < radius_pc**2


def face_on_sums(x, v, m) -> np.ndarray:
    """Additive sums for the face-on rotation, shape (13,).

    [sum m, sum m v (3), sum m x cross v (3), sum m x (3), sum m |x|^2, sum m |v|^2, N], with ``x``
    [pc] relative to the centre, ``v`` [pc/Myr] (None: zeros), ``m`` [Msun]: the sums of disjoint
    sets add, so a chunked audit computes them chunk by chunk. The angular momentum about the
    centre in the frame of the stars' mean velocity is sum m x cross v - (sum m x) cross (sum m v)
    / sum m (:func:`face_on`).
    """
    x, m = np.asarray(x, float).reshape(-1, 3), np.asarray(m, float)
    out = np.zeros(FACE_ON_SUMS_SIZE)
    out[0] = m.sum()
    out[7:10] = (m[:, None] * x).sum(0)
    out[10] = float((m * (x**2).sum(axis=1)).sum())
    out[12] = m.size
    if v is not None and len(v):
        v = np.asarray(v, float).reshape(-1, 3)
        out[1:4] = (m[:, None] * v).sum(0)
        out[4:7] = (m[:, None] * np.cross(x, v)).sum(0)
        out[11] = float((m * (v**2).sum(axis=1)).sum())
    return out


def empty_face_on_sums() -> np.ndarray:
    """:func:`face_on_sums` of no stars."""
    return np.zeros(FACE_ON_SUMS_SIZE)


def _angular_momentum(sums) -> np.ndarray:
    return sums[4:7] - np.cross(sums[7:10], sums[1:4] / sums[0])


def spin_parameter(sums) -> float:
    """|L| / sqrt(sum m |x|^2 sum m |v - v_mean|^2), in [0, 1], from :func:`face_on_sums`.

    1 for stars on one circular orbit, about 1 / sqrt(N) for N stars in random motion, 0 (or NaN
    made 0) for stars at rest. By Cauchy-Schwarz |sum m x cross (v - v_mean)| <= the
    denominator.
    """
    sums = np.asarray(sums, float)
    if not sums[0] > 0:
        return 0.0
    dispersion = sums[11] - float(np.dot(sums[1:4], sums[1:4])) / sums[0]
    denominator = math.sqrt(max(sums[10], 0.0) * max(dispersion, 0.0))
    if not denominator > 0:
        return 0.0
    return float(min(1.0, np.linalg.norm(_angular_momentum(sums)) / denominator))


def face_on(sums, has_velocities: bool, whole: bool = False):
    """(rotation, projection text) of the map from :func:`face_on_sums`.

    Face-on (the stars' angular momentum along the line of sight) when they rotate: a spin
    parameter of at least :data:`FACE_ON_MIN_SPIN` and above the noise of random motion,
    3 / sqrt(N); otherwise, and for a whole periodic box (``whole``), along the snapshot's z axis.
    """
    if whole:
        return np.eye(3), "the whole periodic box along its z axis"
    if not has_velocities:
        return np.eye(3), "x-y plane of the snapshot (no stellar velocities)"
    sums = np.asarray(sums, float)
    n = sums[12] if sums.size >= FACE_ON_SUMS_SIZE else 0.0
    kappa = spin_parameter(sums) if sums.size >= FACE_ON_SUMS_SIZE else 0.0
    if n > 0 and kappa >= max(FACE_ON_MIN_SPIN, 3.0 / math.sqrt(n)):
        L_vec = _angular_momentum(sums)
        return (rotation_to_z(L_vec / np.linalg.norm(L_vec)),
                f"face-on (stellar angular momentum along the line of sight, spin {kappa:.2f})")
    return np.eye(3), f"x-y plane of the snapshot (the stars have no net rotation, spin {kappa:.2f})"


def map_frame(sums, has_velocities: bool, box_pc) -> tuple:
    """(rotation, projection text, whole box) of a map, from the :func:`face_on_sums` of the stars within its radius.

    Face-on when the stars rotate (:func:`face_on`); otherwise along z, the whole box when the
    box is periodic and smaller than the paper's map (:func:`whole_box`).
    """
    rot, projection = face_on(sums, has_velocities)
    if projection.startswith("face-on") or not whole_box(box_pc):
        return rot, projection, False
    rot, projection = face_on(sums, has_velocities, whole=True)
    return rot, projection, True


def map_partial(xr, m, radii) -> dict | None:
    """Additive map partial of particles at projected positions ``xr`` [pc] (N, 3) with masses ``m`` [Msun].

    ``{"images": {R: mass per pixel [Msun], STAR_MAP_BINS x STAR_MAP_BINS over [-R, R]^2}, "profile":
    mass per bin of projected radius on PROFILE_EDGES_PC, "mass": sum m}``; None without particles.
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
    """The map dict entries of a combined :func:`map_partial`: images, profile, r99_pc, mass_Msun."""
    if part is None:
        return {}
    c = np.cumsum(part["profile"])
    r99 = float(PROFILE_EDGES_PC[min(int(np.searchsorted(c, 0.99 * c[-1])) + 1, PROFILE_EDGES_PC.size - 1)])
    return {"images": part["images"], "profile_edges_pc": PROFILE_EDGES_PC, "profile_Msun": part["profile"],
            "r99_pc": r99, "mass_Msun": part["mass"]}


def clump_entries(clumps, centre_pc, rot, L, radius_pc: float | None = None, whole: bool = False) -> dict:
    """Projected clump positions [pc] for the map (``clump_x_pc``...), from the catalogue.

    ``clump_inside`` marks the clumps whose centre is inside the map's selection (:func:`in_map`
    with ``radius_pc`` and ``whole``; all of them without a radius): only those are drawn, the
    others are listed with their ``clump_distance_pc`` from the centre.
    """
    if not (len(clumps) and {"x_pc", "y_pc", "z_pc"} <= set(clumps.columns)):
        return {}
    c = offsets(clumps[["x_pc", "y_pc", "z_pc"]].to_numpy(float), centre_pc, L)
    cr = c @ rot.T
    inside = np.ones(len(c), bool) if radius_pc is None else in_map(c, radius_pc, whole)
    return {"clump_x_pc": cr[:, 0], "clump_y_pc": cr[:, 1],
            "clump_massive": clumps["massive"].to_numpy(bool) if "massive" in clumps else np.zeros(len(c), bool),
            "clump_mass_Msun": clumps["mass_Msun"].to_numpy(float) if "mass_Msun" in clumps else np.zeros(len(c)),
            "clump_distance_pc": np.sqrt((c**2).sum(axis=1)), "clump_inside": inside,
            "clump_id": clumps["id"].to_numpy() if "id" in clumps else np.arange(len(c))}


def map_radius_limit(box_pc) -> float:
    """The map's radius [pc]: :data:`STAR_MAP_RADIUS_PC`, or half the smallest box side in a smaller periodic box."""
    if box_pc is None:
        return STAR_MAP_RADIUS_PC
    # to 12 digits: the box read in another unit gives the same radius
    return min(STAR_MAP_RADIUS_PC, float(f"{0.5 * float(np.min(box_pc)):.12g}"))


def _box_pc(snap):
    box = snap.boxsize if getattr(snap, "periodic", False) else None
    return None if box is None else np.asarray(to_internal(box, "length", "boxsize"), float) * np.ones(3)


def _offsets(coordinates, centre_pc, L, name: str) -> np.ndarray:
    """Offsets [pc] of ``coordinates`` from ``centre_pc``, minimum image in the box ``L`` (a new array)."""
    return offsets(np.asarray(internal_view(coordinates, "length", name), np.float64), centre_pc, L)


def small_groups(x_pc, m_Msun, L, linking_length_pc: float, min_members: int) -> np.ndarray:
    """Centres [pc] (K, 3) of the FoF groups of :data:`GROUP_MIN_MEMBERS` to ``min_members - 1`` stars.

    ``x_pc`` (N, 3) are the stars' positions (any origin), ``L`` the periodic box [pc] or None;
    each centre is the mass-weighted mean of its members' minimum-image offsets from one member.
    """
    lo = max(GROUP_MIN_MEMBERS, int(min_members) // 5)
    if len(x_pc) < lo or lo >= min_members:
        return np.zeros((0, 3))
    labels = fof(x_pc, float(linking_length_pc), boxsize=L, min_members=lo)  # fof folds x into the box
    sizes = np.bincount(labels[labels >= 0]) if (labels >= 0).any() else np.zeros(0, np.int64)
    keep = np.flatnonzero((sizes >= lo) & (sizes < min_members))
    centres = []
    for g in keep:
        members = np.flatnonzero(labels == g)
        d = offsets(x_pc[members], x_pc[members[0]], L)
        w = m_Msun[members]
        centres.append(x_pc[members[0]] + (w[:, None] * d).sum(axis=0) / w.sum())
    return np.asarray(centres, float).reshape(-1, 3)


def star_map(snap, stars, formed, centre_pc, clumps, *, linking_length_pc=None, min_members=None
             ) -> tuple[dict, tuple]:
    """(map dict, notes): the formed stars within 25 kpc of the centre (Fig. 9), or of a whole small box, in pc.

    The map is the additive :func:`map_partial` of those stars (images at every radius of
    :func:`map_radii`, a profile of projected radius), as a chunked audit computes it chunk by
    chunk (:mod:`snapcheck.scale.stars`), plus the stars' projected positions ``x_pc``, ``y_pc``
    and ``masses_Msun`` (in-memory audits only). The frame is :func:`face_on`'s. With the clump
    stage's ``linking_length_pc`` and ``min_members``, also the projected centres of the smaller
    groups (:func:`small_groups`): ``group_x_pc``, ``group_y_pc``, ``group_min_members``.
    """
    if stars is None:
        return empty_star_map(), ()
    L = _box_pc(snap)
    x = _offsets(stars.coordinates, centre_pc, L, "star coordinates")[formed]
    radius = map_radius_limit(L)  # in a box smaller than the paper's 50 kpc map: half its side
    m = np.asarray(to_internal(stars.masses, "mass", "star masses"), np.float64)[formed]
    v = _star_velocities(stars)
    sphere = in_map(x, radius)
    rot, projection, whole = map_frame(face_on_sums(x[sphere], None if v is None else v[formed][sphere], m[sphere]),
                                       v is not None, L)
    notes = () if v is not None or whole else (NO_VELOCITIES_NOTE,)
    inside = in_map(x, radius, whole)
    xr = x[inside] @ rot.T
    out = dict(empty_star_map(), x_pc=xr[:, 0], y_pc=xr[:, 1], masses_Msun=m[inside], projection=projection,
               radius_pc=radius, rotation=rot, whole_box=whole,
               **map_entries(map_partial(xr, m[inside], map_radii(radius))))
    out.update(clump_entries(clumps, centre_pc, rot, L, radius, whole))
    if linking_length_pc is not None and min_members is not None:
        x_abs = np.asarray(to_internal(stars.coordinates, "length", "star coordinates"), np.float64)[formed][inside]
        g = offsets(small_groups(x_abs, m[inside], L, linking_length_pc, min_members), centre_pc, L)
        g = g[in_map(g, radius, whole)] @ rot.T
        out.update(group_x_pc=g[:, 0], group_y_pc=g[:, 1],
                   group_min_members=max(GROUP_MIN_MEMBERS, int(min_members) // 5))
    return out, notes


NO_VELOCITIES_NOTE = "stellar map: no star velocities, projected on the snapshot's x-y plane"


def zone_map(snap, zone, arrays, centre_pc, smap: dict) -> dict:
    """The gas of the runaway zone (recomputed n_H, stored T) projected in the stellar map's frame.

    Parameters
    ----------
    snap : Snapshot
        For the gas coordinates (in the order of ``arrays``) and the box.
    zone : RunawayZone
        The audit's zone (its condition (ii)).
    arrays : GasArrays or None
        The audit's per-particle arrays; None (a chunked audit): no map, ``{}``.
    centre_pc : array of 3 float
    smap : dict
        The stellar map (:func:`star_map`): its ``rotation``, ``radius_pc`` and ``projection``
        (without stars, the frame of a stellar map of stars at rest).

    Returns
    -------
    dict
        As the stellar map: ``images``, ``profile_Msun``, ``r99_pc``, ``mass_Msun`` (the zone gas
        inside the map, which is the zone mass of the audit when all of it is within the map's
        radius), ``mass_total_Msun`` (all zone gas), ``radius_pc``, ``projection``.
    """
    if arrays is None:
        return {}
    nH, T, m = (np.asarray(a, float) for a in (arrays.nH_recomputed, arrays.temperatures, arrays.masses))
    ok = np.isfinite(nH) & (nH > 0) & ~np.isnan(T) & (T >= 0)
    sel = np.zeros(nH.shape, bool)
    if ok.any():
        sel[ok] = np.asarray(zone.contains(unyt.unyt_array(nH[ok], "cm**-3"), unyt.unyt_array(T[ok], "K")), bool)
    L = _box_pc(snap)
    if smap.get("projection", "none") != "none":  # the stellar map's frame
        radius, rot = float(smap["radius_pc"]), np.asarray(smap.get("rotation", np.eye(3)), float)
        whole, projection = bool(smap.get("whole_box")), smap["projection"]
    else:  # no stars: the frame a stellar map would have without rotation
        radius, rot, whole = map_radius_limit(L), np.eye(3), whole_box(L)
        projection = face_on(empty_face_on_sums(), False, whole=whole)[1] if whole else "x-y plane of the snapshot"
    out = {"radius_pc": radius, "projection": projection, "whole_box": whole, "mass_total_Msun": float(m[sel].sum()),
           "mass_Msun": 0.0}
    if not sel.any():
        return out
    xr, m_in = _in_frame(snap.gas.coordinates, sel, m, np.asarray(centre_pc, float), L, radius, whole, rot)
    out.update(map_entries(map_partial(xr, m_in, map_radii(radius))))
    return out


def _in_frame(coordinates, sel, m, centre_pc, L, radius: float, whole: bool, rot) -> tuple:
    """(positions [pc] in the map's frame, masses [Msun]) of the particles ``sel`` that the map keeps (:func:`in_map`).

    ``coordinates`` and ``m`` are of every particle. A function of its own so that the selected
    coordinates and their unrotated offsets are freed before the map is binned (the zone map's
    peak memory).
    """
    x = _offsets(coordinates[sel], centre_pc, L, "gas coordinates")
    inside = in_map(x, radius, whole)
    x = x[inside]
    return x @ rot.T, m[sel][inside]


def figure_data(snap, info, zone, zone_method: str, clumps, *, star_map_data=None, arrays=None
                ) -> tuple[FigureData, tuple]:
    """Stage "figures": (FigureData, notes) for one snapshot.

    ``star_map_data``: a (map dict, notes) computed elsewhere (a chunked audit's
    :func:`snapcheck.scale.stars.chunked_star_map`); default: :func:`star_map` of ``snap``'s stars.
    ``arrays``: the in-memory audit's per-particle gas arrays, for the zone-gas map.
    """
    if star_map_data is None:
        stars = stars_or_none(snap) if clumps.n_stars else None
        star_map_data = star_map(snap, stars, clumps.formed, np.asarray(clumps.centre_pc), clumps.table,
                                 linking_length_pc=clumps.linking_length_pc, min_members=clumps.min_members)
    smap, notes = star_map_data
    smap = dict(smap, which="all" if NO_BIRTH_TIMES_NOTE in clumps.notes else "formed")
    nH_min = float(zone.nH_min.to_value("cm**-3"))
    zmap = zone_map(snap, zone, arrays, np.asarray(clumps.centre_pc, float), smap)
    return FigureData((NH_GRID_CM3, _zone_boundary(zone)), nH_min, _jeans_lines(info.resolution, zone_method, info.X_H),
                      smap, zmap), notes
