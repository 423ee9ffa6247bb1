"""Stage "clumps": the galaxy centre and the stellar clumps (FoF on the formed stars, sec. 4)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import unyt

from ..clumps import find_clumps, select_formed_stars
from ..clumps.centre import MIN_PARTICLES, SHRINK_FACTOR, shrinking_sphere_centre_pc
from ..errors import FieldNotFoundError
from ..units import to_internal
from .text import fmt_lengths

__all__ = ["ClumpResult", "find_star_clumps", "default_min_members", "stars_or_none", "has_birth_times",
           "in_box_mode", "REFERENCE_PARTICLE_MASS_MSUN", "REFERENCE_MIN_MEMBERS", "MIN_MEMBERS_FLOOR",
           "MIN_STARS_FOR_CENTRE"]

REFERENCE_PARTICLE_MASS_MSUN = 1e5
"""Particle mass at which the paper uses 50 FoF members (sec. 4)."""
REFERENCE_MIN_MEMBERS = 50
"""FoF minimum membership of the paper for m_B = 1e5 Msun (sec. 4)."""
MIN_MEMBERS_FLOOR = 10
"""Floor of the default minimum clump size: the paper's scaling gives 10 at m_B = 2.5e6 Msun,
just above EAGLE's 1.81e6 Msun (12; Table 2), and fewer members for the heavier particles of
cosmological volumes (2 at 2.3e8 Msun: any two stars within 25 pc would be a clump). 10 is also the
smallest group SWIFT's FoF keeps in the star-clump fixture (``FOF:min_group_size``). An explicit
``min_members`` (``--min-members``) below it is honoured."""
MIN_STARS_FOR_CENTRE = 10
"""The galaxy centre is found on the formed stars when there are at least this many, else on the gas."""
CLUMP_STAR_COLUMNS = ("coordinates", "masses", "particle_ids", "birth_times", "birth_scale_factors",
                      "birth_densities", "birth_temperatures")
"""Stored star columns the clump catalogue uses (:func:`snapcheck.clumps.find_clumps`)."""


def default_min_members(particle_mass_Msun: float) -> int:
    """FoF minimum clump membership for a particle mass, scaled as in the paper.

    The paper uses 50 members for m_B = 1e5 Msun and 18 for m_B = 8e5 Msun (sec. 4, "a
    compromise between choosing the same number of particles and the same mass"): the minimum
    clump mass grows by 18 x 8 / 50 = 2.9, i.e. N_min = 50 (m_B / 1e5 Msun)^(-1/2), rounded, and at
    least :data:`MIN_MEMBERS_FLOOR` = 10 (above m_B = 2.5e6 Msun the scaling would allow clumps of a
    few star particles).

    Parameters
    ----------
    particle_mass_Msun : float
        Baryonic particle mass in Msun.

    Returns
    -------
    int
        At least :data:`MIN_MEMBERS_FLOOR`.

    Examples
    --------
    >>> default_min_members(1e5), default_min_members(8e5), default_min_members(1e4), default_min_members(2.3e8)
    (50, 18, 158, 10)
    """
    if not (particle_mass_Msun > 0 and math.isfinite(particle_mass_Msun)):
        return REFERENCE_MIN_MEMBERS
    n = REFERENCE_MIN_MEMBERS * (particle_mass_Msun / REFERENCE_PARTICLE_MASS_MSUN) ** -0.5
    return max(MIN_MEMBERS_FLOOR, int(round(n)))


def min_members_note(particle_mass_Msun: float, min_members: int, given: bool) -> str | None:
    """The note that the default minimum clump size was raised to its floor (None when it was not)."""
    n = REFERENCE_MIN_MEMBERS * (particle_mass_Msun / REFERENCE_PARTICLE_MASS_MSUN) ** -0.5 \
        if particle_mass_Msun > 0 and math.isfinite(particle_mass_Msun) else REFERENCE_MIN_MEMBERS
    if given or round(n) >= MIN_MEMBERS_FLOOR:
        return None
    return (f"minimum clump size {min_members} star particles: the floor of the default (the paper's 50 (m_B / 1e5 "
            f"Msun)^-1/2 gives {max(1, int(round(n)))} at m_B = {particle_mass_Msun:.3g} Msun); --min-members sets another")


@dataclass(frozen=True)
class ClumpResult:
    """The clump catalogue of one snapshot and how it was made.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per clump (:data:`snapcheck.clumps.CATALOGUE_COLUMNS`); empty without stars.
    centre_pc : tuple of 3 float
        Galaxy centre [pc] (given, or the shrinking-sphere centre).
    linking_length_pc : float
    min_members : int
    n_stars : int
        Star particles in the snapshot.
    formed : numpy.ndarray of bool or None
        Which stars were used (formed during the run), None without stars.
    notes : tuple of str
    mode : {"galaxy", "box"}
        Box mode (:mod:`snapcheck.stages.mode`): no galaxy centre, no clump "outside the centre";
        ``centre_pc`` is then the box centre, the stellar map's.
    labels : numpy.ndarray of int64 or None
        The ``id`` (table row) of each star's clump, -1 for a star in none: per star particle of
        the snapshot, or per member star when the catalogue was computed from ``members`` (a
        chunked audit); None without stars. The per-particle audit files' ``ClumpIDs``.
    """

    table: pd.DataFrame = field(repr=False)
    centre_pc: tuple
    linking_length_pc: float
    min_members: int
    n_stars: int = 0
    formed: np.ndarray | None = field(default=None, repr=False)
    notes: tuple = ()
    mode: str = "galaxy"
    labels: np.ndarray | None = field(default=None, repr=False)

    @property
    def counts(self) -> dict:
        """``{"count", "count_outside_centre", "count_massive"}`` (``count_outside_centre`` None in box mode)."""
        t = self.table
        outside = int(t["outside_centre"].sum()) if "outside_centre" in t else 0
        return {"count": int(len(t)), "count_outside_centre": None if self.mode == "box" else outside,
                "count_massive": int(t["massive"].sum()) if "massive" in t else 0}


def in_box_mode(result: ClumpResult, reason: str) -> ClumpResult:
    """The clump stage's result in box mode: no distance from a galaxy centre, no clump outside it, the mode's note first."""
    table = result.table.copy()
    if "distance_pc" in table:
        table["distance_pc"] = np.nan
    if "outside_centre" in table:
        table["outside_centre"] = False
    return dataclasses.replace(result, table=table, mode="box", notes=(reason, *result.notes))


def empty_clump_table() -> pd.DataFrame:
    return pd.DataFrame({"id": pd.Series(dtype=int), "members": pd.Series(dtype=int),
                         "mass_Msun": pd.Series(dtype=float), "x_pc": pd.Series(dtype=float),
                         "y_pc": pd.Series(dtype=float), "z_pc": pd.Series(dtype=float),
                         "distance_pc": pd.Series(dtype=float), "outside_centre": pd.Series(dtype=bool),
                         "massive": pd.Series(dtype=bool)})


def stars_or_none(snap):
    """The star particles, or None when the snapshot has none (no star group in the file)."""
    try:
        stars = snap.stars
    except FieldNotFoundError:  # the reader's answer for a file without a star group
        return None
    return stars if stars is not None and len(stars) else None


def has_birth_times(stars) -> bool:
    """Whether the stars carry birth times or birth scale factors (else every star is used)."""
    names = getattr(stars, "field_names", None)
    if names is not None:
        return "birth_times" in names or "birth_scale_factors" in names
    return any(getattr(stars, n, None) is not None for n in ("birth_times", "birth_scale_factors"))


NO_BIRTH_TIMES_NOTE = ("the stars have no birth times: all star particles are used for the clumps and the map "
                       "(the paper excludes stars present in the initial conditions)")


def formed_rule(stars) -> str:
    """The words of :func:`snapcheck.clumps.select_formed_stars`' default rule for these stars (birth time or scale factor > 0)."""
    if "birth_times" in getattr(stars, "field_names", ()):
        return "star particles born after t = 0 Myr (birth_times > formed_after)"
    return "star particles born after a = 0 (birth_scale_factors > formed_after)"


def centre_note(c, use_stars: bool) -> str:
    """The note that names the shrinking-sphere centre [pc] and the particles it was found on."""
    return ("galaxy centre: shrinking-sphere centre of the " + ("stars" if use_stars else "gas")
            + f" at {fmt_lengths(c)}")


def _centre(snap, stars, formed, centre_pc, boxsize):
    """(centre [pc], note or None): the given one, or the shrinking-sphere centre of the stars or gas.

    The subsample of large sets is keyed by particle ID when the set has IDs (as in a chunked
    audit, :mod:`snapcheck.scale.stars`, so both pick the same particles).
    """
    if centre_pc is not None:
        return np.asarray(centre_pc, float).reshape(3), None
    use_stars = formed is not None and int(formed.sum()) >= MIN_STARS_FOR_CENTRE
    ps = stars if use_stars else snap.gas
    sel = formed if use_stars else slice(None)
    x = np.asarray(to_internal(ps.coordinates[sel], "length", "centre"), np.float64)
    m = np.asarray(to_internal(ps.masses[sel], "mass", "masses"), np.float64)
    names = getattr(ps, "field_names", ())
    keys = np.asarray(ps.particle_ids)[sel] if "particle_ids" in names else None
    box = None
    if boxsize is not None:
        box = np.broadcast_to(np.asarray(to_internal(boxsize, "length", "boxsize"), np.float64), (3,))
    c = np.asarray(shrinking_sphere_centre_pc(x, m, box, SHRINK_FACTOR, MIN_PARTICLES, keys=keys), float).reshape(3)
    return c, centre_note(c, use_stars)


def find_star_clumps(snap, *, linking_length_pc: float, min_members: int, centre_pc=None, gas_context=None,
                     workers=None, members=None, star_counts=None, centre_note=None) -> ClumpResult:
    """Stage "clumps": FoF on the stars formed during the run (25 pc, 50 members for 1e5 Msun; sec. 4).

    Parameters
    ----------
    snap : Snapshot
    linking_length_pc : float
        FoF linking length [pc].
    min_members : int
    centre_pc : array of 3 float, optional
        Galaxy centre [pc]; default: shrinking-sphere centre of the formed stars (of the gas with
        fewer than :data:`MIN_STARS_FOR_CENTRE` of them).
    gas_context : Resolution, optional
        For the Jeans mass at the clumps' birth densities.
    workers : int, optional
    members : ParticleSet or dict, optional
        Only the stars of the clumps (formed stars in FoF groups of at least ``min_members``),
        e.g. gathered from a FoF across chunks (:func:`snapcheck.scale.runner.clump_members`): the
        catalogue is computed from them (FoF groups are connected components, so the FoF of the
        members alone gives the same groups); the centre and counts still come from ``snap``
        unless given.
    star_counts : tuple (n_stars, n_formed, centre note or None), optional
        The star counts when computed elsewhere (a chunked audit, with ``centre_pc`` and
        ``members``): no per-star array of ``snap`` is read here, and ``formed`` is None.
    centre_note : str, optional
        With ``centre_pc``: the note of a centre found elsewhere (:func:`centre_note`, e.g. a
        chunked audit's gas centre), placed where the centre found here would put its own.
    """
    stars = stars_or_none(snap)
    boxsize = snap.boxsize if getattr(snap, "periodic", False) else None
    notes, formed, include_initial = [], None, False
    if star_counts is not None:
        n_stars, n_formed, note = int(star_counts[0]), int(star_counts[1]), star_counts[2]
        include_initial = bool(n_stars) and not has_birth_times(stars)
        if n_stars:
            notes.append(NO_BIRTH_TIMES_NOTE if include_initial
                         else f"stars used for the clumps and the map: {formed_rule(stars)} ({n_formed} of {n_stars})")
        if note:
            notes.append(note)
    else:
        n_stars = len(stars) if stars is not None else 0
        if n_stars:
            include_initial = not has_birth_times(stars)
            formed, rule = select_formed_stars(stars, include_initial=include_initial)
            notes.append(NO_BIRTH_TIMES_NOTE if include_initial
                         else f"stars used for the clumps and the map: {rule} ({int(formed.sum())} of {n_stars})")
        centre_pc, note = _centre(snap, stars, formed, centre_pc, boxsize)
        note = note or centre_note
        if note:
            notes.append(note)
    centre = np.asarray(centre_pc, float).reshape(3)
    table, labels = empty_clump_table(), None
    if n_stars:
        table, labels = find_clumps(stars if members is None else members,
                                    linking_length=unyt.unyt_quantity(linking_length_pc, "pc"),
                                    min_members=min_members, centre=unyt.unyt_array(centre, "pc"), boxsize=boxsize,
                                    include_initial=include_initial or members is not None, gas_context=gas_context,
                                    workers=workers, return_labels=True)
        table = pd.DataFrame(table).reset_index(drop=True)
    else:
        notes.append("no star particles: no clumps can be found")
    return ClumpResult(table, tuple(float(c) for c in centre), float(linking_length_pc), int(min_members),
                       n_stars, formed, tuple(notes), labels=labels)
