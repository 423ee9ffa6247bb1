"""The star-clump catalogue: which stars, their FoF groups, and one row per clump.

Ploeckinger et al. (2023, sec. 4, Figs. 9 and 10) find artificial stellar clumps by running
FoF on the star particles formed during the run (linking length 25 pc, at least 50 members; 18
for particles 8x heavier), mark the clumps outside the inner 3 kpc and highlight those above
1e8 Msun. :func:`find_clumps` does the same on any star :class:`~snapcheck.io.ParticleSet`.

References
----------
Ploeckinger S., Nobels F. S. J., Schaller M., Schaye J., 2023, MNRAS, 528, 2930.
"""

from __future__ import annotations

import os
from types import SimpleNamespace

import numpy as np
import pandas as pd
import unyt
from scipy.spatial import cKDTree
from unyt import unyt_array

from ..criteria import softened_jeans_mass
from ..errors import FieldNotFoundError, InvalidParameterError, SnapcheckError, UnitError
from ..geometry import offsets, wrap_into_box
from ..units import DEFAULT_LINKING_LENGTH_PC, X_H, density_to_nH, to_internal
from .centre import MIN_PARTICLES, SHRINK_FACTOR, shrinking_sphere_centre_pc
from .fof import NO_GROUP, check_min_members, coerce_box, fof

__all__ = ["find_clumps", "select_formed_stars", "write_catalogue_csv", "CATALOGUE_COLUMNS"]

CATALOGUE_COLUMNS = {
    "id": "clump number, 0 for the most massive (the FoF label of its members)",
    "members": "number of star particles",
    "mass_Msun": "total stellar mass [Msun]",
    "x_pc": "centre of mass, x [pc] (periodic-aware, inside the box)",
    "y_pc": "centre of mass, y [pc]",
    "z_pc": "centre of mass, z [pc]",
    "densest_x_pc": "position of the member with the highest stellar density, x [pc]",
    "densest_y_pc": "... y [pc]",
    "densest_z_pc": "... z [pc]",
    "half_mass_radius_pc": "radius around the centre of mass holding half the mass [pc]",
    "max_extent_pc": "largest member distance from the centre of mass [pc]",
    "mean_density_Msun_pc3": "half the mass over the volume of the half-mass sphere [Msun pc^-3]",
    "distance_pc": "distance of the centre of mass from the galaxy centre [pc]",
    "outside_centre": "distance_pc > exclusion_radius",
    "massive": "mass_Msun > massive_mass",
    "birth_nH_cm3": "median n_H of the gas the members formed from [cm^-3] (NaN if unknown)",
    "birth_T_K": "median temperature of the gas the members formed from [K] (NaN if unknown)",
    "jeans_mass_Msun": "softened Jeans mass at (birth_nH_cm3, birth_T_K) [Msun] (NaN if unknown)",
}
"""Catalogue column -> meaning and unit, in the order of the DataFrame's columns."""

_DENSITY_NEIGHBOURS = 32


def find_clumps(stars, linking_length=DEFAULT_LINKING_LENGTH_PC * unyt.pc, min_members: int = 50, *, formed_after=None,
                include_initial: bool = False, centre=None, exclusion_radius=3 * unyt.kpc,
                massive_mass=1e8 * unyt.Msun, boxsize=None, gas_context=None,
                workers: int | None = None, return_labels: bool = False):
    """Find the stellar clumps of a snapshot with friends-of-friends and describe each one.

    Parameters
    ----------
    stars : ParticleSet, dict or object
        Star particles: ``coordinates`` (unyt (N, 3), length) and ``masses`` (unyt (N,), mass) are
        needed; ``particle_ids``, ``birth_times`` (unyt time) or ``birth_scale_factors``,
        ``birth_densities`` (unyt mass density) and ``birth_temperatures`` (unyt temperature) are
        used when present. A dict with those keys works too.
    linking_length : unyt_quantity, length
        FoF linking length (friends if closer, strictly). Default 25 pc, the paper's.
    min_members : int
        Smallest clump, in star particles. Default 50 (the paper's; it uses 18 for particles
        8x heavier than 1e5 Msun).
    formed_after : unyt_quantity (time) or float (scale factor), optional
        Stars born at or before this are treated as present in the initial conditions. Default:
        0, i.e. a star counts as formed during the run when its birth time (or birth scale
        factor) is > 0. SWIFT gives stars read from the ICs a birth time of -1 (unless
        ``Stars:birth_time`` overrides it) and Gadget-family codes a formation time of 0; pass
        the start time of the run (a time, or a scale factor when the stars carry
        ``birth_scale_factors``) for restarted runs or ICs whose stars carry real ages.
    include_initial : bool
        Use every star particle, also those from the initial conditions. Needed when the stars
        have no birth times or scale factors at all (stars placed in the ICs of an idealised
        run): without it, such a set raises :class:`~snapcheck.errors.FieldNotFoundError`.
    centre : unyt_array, shape (3,), length, optional
        Galaxy centre; default: the shrinking-sphere centre of all the star particles (mass
        weighted; :func:`~snapcheck.clumps.shrinking_sphere_centre`).
    exclusion_radius : unyt_quantity, length
        Clumps farther than this from the centre are ``outside_centre``. Default 3 kpc.
    massive_mass : unyt_quantity, mass
        Clumps heavier than this are ``massive``. Default 1e8 Msun.
    boxsize : unyt_quantity or unyt_array (3,), length, optional
        Periodic box side (``snap.boxsize`` for a periodic snapshot); ``None``: open boundaries.
    gas_context : Resolution or dict, optional
        Gravitational softening for the Jeans mass at the clumps' birth conditions: a
        :class:`~snapcheck.Resolution` (its ``softening``; Wendland C2 softening as in SWIFT) or a
        dict with ``softening`` and optionally ``kernel`` ("wendland_c2" or "plummer") and
        ``method`` ("exact", "root", "fit"; default "exact"). Without it, ``jeans_mass_Msun`` is NaN.
    workers : int, optional
        Threads for the FoF (see :func:`~snapcheck.clumps.fof`).
    return_labels : bool
        Also return the clump label of every star particle (-1: not in a clump, or not used).

    Returns
    -------
    catalogue : pandas.DataFrame
        One row per clump, most massive first, with the columns of :data:`CATALOGUE_COLUMNS`
        (units in the names: Msun, pc, cm^-3, K). ``catalogue.attrs`` records the linking length
        (``linking_length_pc``), ``min_members``, the centre (``centre_pc``), the exclusion radius
        (``exclusion_radius_pc``), ``massive_mass_Msun`` and the selection rule (``selection``).
    labels : numpy.ndarray of int64, shape (N,)
        Only with ``return_labels=True``: the row ``id`` of each star particle's clump, or -1.

    Raises
    ------
    FieldNotFoundError
        If the stars have no birth times or scale factors and ``include_initial`` is False, or
        lack coordinates or masses.
    UnitError, InvalidParameterError
        For a quantity of the wrong dimension or an impossible value.

    Notes
    -----
    Stellar density of a member: the mass of its 32 nearest fellow members (itself included)
    over the sphere reaching the 32nd; the densest member maximises it. The birth conditions of
    a clump are the medians over its members; n_H = X_H rho / m_H with X_H = 0.74
    (:data:`snapcheck.units.X_H`). The Jeans mass is
    :func:`snapcheck.criteria.softened_jeans_mass` (Ploeckinger et al. 2023, eq. 6 with A22/A37).

    Examples
    --------
    >>> import numpy as np, unyt
    >>> rng = np.random.default_rng(1)
    >>> x = np.vstack([rng.normal(0, 5, (200, 3)) + 5000, rng.uniform(-2e4, 2e4, (300, 3))])
    >>> stars = {"coordinates": unyt.unyt_array(x, "pc"),
    ...          "masses": unyt.unyt_array(np.full(500, 1e5), "Msun")}
    >>> cat = find_clumps(stars, include_initial=True, centre=[0, 0, 0] * unyt.pc)
    >>> cat[["members", "mass_Msun", "outside_centre", "massive"]]
       members   mass_Msun  outside_centre  massive
    0      200  20000000.0            True    False
    """
    stars = _as_namespace(stars)
    min_members = check_min_members(min_members)
    pos = _required(stars, "coordinates", "length")
    mass = _required(stars, "masses", "mass")
    n = pos.shape[0]
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise InvalidParameterError("stars.coordinates", pos.shape, "must have shape (N, 3)")
    if mass.shape != (n,):
        raise InvalidParameterError("stars.masses", mass.shape, f"must have shape ({n},)")
    link_pc = float(to_internal(linking_length, "length", "linking_length"))
    excl_pc = float(to_internal(exclusion_radius, "length", "exclusion_radius"))
    massive_Msun = float(to_internal(massive_mass, "mass", "massive_mass"))
    box = None if boxsize is None else coerce_box(boxsize, unitful=True)
    if box is not None:
        pos = wrap_into_box(pos, box)
    selected, rule = select_formed_stars(stars, formed_after=formed_after, include_initial=include_initial)

    if centre is None:
        centre_pc = shrinking_sphere_centre_pc(pos, mass, box, SHRINK_FACTOR, MIN_PARTICLES) if n else np.full(3, np.nan)
    else:
        centre_pc = np.broadcast_to(np.asarray(to_internal(centre, "length", "centre"), np.float64), (3,)).copy()

    index = np.flatnonzero(selected)
    labels = np.full(n, NO_GROUP, dtype=np.int64)
    if index.size:
        labels[index] = fof(pos[index], link_pc, None if box is None else box, min_members,
                            masses=mass[index], workers=workers)
    catalogue = _describe(stars, pos, mass, labels, box, centre_pc, excl_pc, massive_Msun, gas_context)
    catalogue.attrs.update(linking_length_pc=link_pc, min_members=min_members,
                           centre_pc=[float(v) for v in centre_pc], exclusion_radius_pc=excl_pc,
                           massive_mass_Msun=massive_Msun, selection=rule)
    return (catalogue, labels) if return_labels else catalogue


def select_formed_stars(stars, formed_after=None, include_initial: bool = False):
    """Which star particles formed during the run (the paper's clump stars).

    Parameters
    ----------
    stars : ParticleSet, dict or object
        As for :func:`find_clumps`.
    formed_after : unyt_quantity (time) or float (scale factor), optional
        Default 0: formed during the run means birth time (or birth scale factor) > 0.
    include_initial : bool
        Select every particle.

    Returns
    -------
    selected : numpy.ndarray of bool, shape (N,)
    rule : str
        The rule applied, in words (for reports).

    Raises
    ------
    FieldNotFoundError
        If neither birth times nor birth scale factors exist and ``include_initial`` is False.
    UnitError
        If ``formed_after`` is a time but the stars have only scale factors, or the reverse.

    Examples
    --------
    >>> import unyt
    >>> stars = {"coordinates": unyt.unyt_array([[0, 0, 0]] * 3, "pc"),
    ...          "birth_times": unyt.unyt_array([-1, 5, 20], "Myr")}
    >>> select_formed_stars(stars)[0].tolist()
    [False, True, True]
    >>> select_formed_stars(stars, formed_after=10 * unyt.Myr)[0].tolist()
    [False, False, True]
    """
    stars = _as_namespace(stars)
    n = _required(stars, "coordinates", "length").shape[0]
    if include_initial:
        return np.ones(n, dtype=bool), "all star particles (include_initial=True)"
    times = _optional(stars, "birth_times")
    if times is not None:
        t_Myr = np.asarray(to_internal(times, "time", "stars.birth_times"), np.float64)
        if formed_after is None:
            after = 0.0
        elif isinstance(formed_after, unyt_array):
            after = float(to_internal(formed_after, "time", "formed_after"))
        else:
            raise UnitError("formed_after", formed_after, "needs a unit of time: the stars carry birth times")
        return t_Myr > after, f"star particles born after t = {after:.6g} Myr (birth_times > formed_after)"
    factors = _optional(stars, "birth_scale_factors")
    if factors is not None:
        a = np.asarray(factors, dtype=np.float64)
        if formed_after is None:
            after = 0.0
        elif isinstance(formed_after, unyt_array) and not formed_after.units.is_dimensionless:
            raise UnitError("formed_after", formed_after,
                            "must be a scale factor (a plain number): the stars carry birth scale factors")
        else:
            after = float(formed_after)
        return a > after, f"star particles born after a = {after:.6g} (birth_scale_factors > formed_after)"
    raise FieldNotFoundError(
        _filename(stars), "/PartType4", "BirthTimes (or BirthScaleFactors)",
        hint="so the stars present in the initial conditions cannot be told apart from those formed "
             "during the run; pass include_initial=True to use every star particle")


def write_catalogue_csv(catalogue: pd.DataFrame, path) -> str:
    """Write a clump catalogue as CSV, one row per clump, with a header line of column names.

    Parameters
    ----------
    catalogue : pandas.DataFrame
        From :func:`find_clumps`.
    path : str or os.PathLike
        Output file (``"-"``: return the text without writing).

    Returns
    -------
    str
        The path written, or the CSV text for ``"-"``.

    Examples
    --------
    >>> import pandas as pd
    >>> print(write_catalogue_csv(pd.DataFrame({"id": [0], "mass_Msun": [2e7]}), "-"), end="")
    id,mass_Msun
    0,20000000.0
    """
    if not isinstance(catalogue, pd.DataFrame):
        raise InvalidParameterError("catalogue", type(catalogue).__name__, "must be a pandas DataFrame")
    if str(path) == "-":
        return catalogue.to_csv(index=False)
    path = os.fspath(path)
    try:
        catalogue.to_csv(path, index=False)
    except OSError as err:
        raise SnapcheckError(f"{path}: cannot write the clump catalogue ({err.strerror or err})") from None
    return path


# ------------------------------------------------------------------------------------------
# the rows
# ------------------------------------------------------------------------------------------

def _describe(stars, pos, mass, labels, box, centre_pc, excl_pc, massive_Msun, gas_context):
    """One row per clump from the labels (float64 pc / Msun arrays in, DataFrame out)."""
    ngroups = int(labels.max()) + 1 if labels.size and labels.max() >= 0 else 0
    if ngroups == 0:
        return _empty()
    members = np.flatnonzero(labels >= 0)
    order = members[np.argsort(labels[members], kind="stable")]
    lab = labels[order]
    x, m = pos[order], mass[order]
    bounds = np.searchsorted(lab, np.arange(ngroups + 1))
    counts = np.diff(bounds)
    # unwrap each clump around its first member (FoF groups are far smaller than half a box)
    ref = np.repeat(x[bounds[:-1]], counts, axis=0)
    d = offsets(x, ref, box)
    M = np.bincount(lab, weights=m, minlength=ngroups)
    com_rel = np.stack([np.bincount(lab, weights=m * d[:, k], minlength=ngroups) for k in range(3)], 1) / M[:, None]
    com = x[bounds[:-1]] + com_rel
    if box is not None:
        com = wrap_into_box(com, box)
    dr = d - np.repeat(com_rel, counts, axis=0)
    r = np.sqrt((dr * dr).sum(1))
    # half-mass radius: sort by radius inside each clump
    by_r = np.lexsort((r, lab))
    cum = np.cumsum(m[by_r])
    start_mass = np.concatenate(([0.0], cum[bounds[1:-1] - 1]))
    cum -= np.repeat(start_mass, counts)
    r_half = np.empty(ngroups)
    r_max = np.empty(ngroups)
    densest = np.empty((ngroups, 3))
    rs = r[by_r]
    for g in range(ngroups):
        lo, hi = bounds[g], bounds[g + 1]
        j = lo + int(np.searchsorted(cum[lo:hi], 0.5 * M[g] * (1 - 1e-12)))
        r_half[g] = rs[min(j, hi - 1)]
        r_max[g] = rs[hi - 1]
        densest[g] = x[bounds[g]] + d[lo + _densest(d[lo:hi], m[lo:hi])]
    if box is not None:
        densest = wrap_into_box(densest, box)
    to_c = offsets(com, centre_pc, box)
    dist = np.sqrt((to_c * to_c).sum(1))
    with np.errstate(divide="ignore"):
        mean_density = 0.5 * M / (4.0 / 3.0 * np.pi * r_half**3)
    nH, T, jeans = _birth_context(stars, order, bounds, gas_context)
    return pd.DataFrame({
        "id": np.arange(ngroups, dtype=np.int64), "members": counts.astype(np.int64), "mass_Msun": M,
        "x_pc": com[:, 0], "y_pc": com[:, 1], "z_pc": com[:, 2],
        "densest_x_pc": densest[:, 0], "densest_y_pc": densest[:, 1], "densest_z_pc": densest[:, 2],
        "half_mass_radius_pc": r_half, "max_extent_pc": r_max, "mean_density_Msun_pc3": mean_density,
        "distance_pc": dist, "outside_centre": dist > excl_pc, "massive": M > massive_Msun,
        "birth_nH_cm3": nH, "birth_T_K": T, "jeans_mass_Msun": jeans,
    })


def _densest(d, m):
    """Index of the member with the highest k-nearest-neighbour stellar density."""
    k = min(_DENSITY_NEIGHBOURS, d.shape[0])
    if k < 2:
        return 0
    dist, idx = cKDTree(d).query(d, k=k, workers=-1)
    rk = dist[:, -1]
    mk = m[idx].sum(1)
    with np.errstate(divide="ignore"):
        rho = mk / (4.0 / 3.0 * np.pi * rk**3)
    return int(np.argmax(rho))


def _birth_context(stars, order, bounds, gas_context):
    """Median birth n_H [cm^-3] and T [K] per clump, and the softened Jeans mass [Msun] there."""
    ng = bounds.shape[0] - 1
    nH = np.full(ng, np.nan)
    T = np.full(ng, np.nan)
    rho = _optional(stars, "birth_densities")
    if rho is not None:
        n_all = np.asarray(density_to_nH(rho, X_H).to_value("cm**-3"), np.float64)[order]
        nH = np.array([np.median(n_all[bounds[g]:bounds[g + 1]]) for g in range(ng)])
    temps = _optional(stars, "birth_temperatures")
    if temps is not None:
        t_all = np.asarray(to_internal(temps, "temperature", "stars.birth_temperatures"), np.float64)[order]
        T = np.array([np.median(t_all[bounds[g]:bounds[g + 1]]) for g in range(ng)])
    jeans = np.full(ng, np.nan)
    ok = np.isfinite(nH) & np.isfinite(T) & (nH > 0) & (T > 0)
    if gas_context is not None and ok.any():
        softening, kernel, method = _softening_of(gas_context)
        jeans[ok] = softened_jeans_mass(unyt_array(nH[ok], "cm**-3"), unyt_array(T[ok], "K"), softening,
                                        kernel=kernel, method=method).to_value("Msun")
    return nH, T, jeans


def _softening_of(gas_context):
    if isinstance(gas_context, dict):
        if "softening" not in gas_context:
            raise InvalidParameterError("gas_context", gas_context, "needs a 'softening' entry (a length)")
        return (gas_context["softening"], gas_context.get("kernel", "wendland_c2"),
                gas_context.get("method", "exact"))
    softening = getattr(gas_context, "softening", None)
    if softening is None:
        raise InvalidParameterError("gas_context", type(gas_context).__name__,
                                    "must be a Resolution or a dict with 'softening'")
    return softening, "wendland_c2", "exact"


def _empty() -> pd.DataFrame:
    dtypes = {"id": np.int64, "members": np.int64, "outside_centre": bool, "massive": bool}
    return pd.DataFrame({c: pd.Series(dtype=dtypes.get(c, np.float64)) for c in CATALOGUE_COLUMNS})


# ------------------------------------------------------------------------------------------
# reading the star set
# ------------------------------------------------------------------------------------------

def _as_namespace(stars):
    if isinstance(stars, dict):
        return SimpleNamespace(**stars)
    return stars


def _filename(stars) -> str:
    """The snapshot file the stars come from, for messages ("stars" when unknown)."""
    if isinstance(stars, SimpleNamespace):
        return str(getattr(stars, "filename", None) or "stars")
    # a reader's ParticleSet raises FieldNotFoundError for a name that is not one of its columns
    for owner in (stars, getattr(stars, "__dict__", {}).get("_snapshot")):
        try:
            name = getattr(owner, "filename", None)
        except FieldNotFoundError:
            continue
        if name:
            return str(name)
    return "stars"


def _optional(stars, name):
    if isinstance(stars, SimpleNamespace):  # a dict of columns
        return getattr(stars, name, None)
    names = getattr(stars, "field_names", None)
    if names is not None:  # a ParticleSet: ask for the column only if it has it
        return getattr(stars, name) if name in names else None
    try:  # any other object: a missing column is FieldNotFoundError (reader-like) or AttributeError
        return getattr(stars, name)
    except (FieldNotFoundError, AttributeError):
        return None


def _required(stars, name, kind):
    value = _optional(stars, name)
    if value is None:
        raise FieldNotFoundError(_filename(stars), "/PartType4", name)
    if not isinstance(value, unyt_array):
        raise UnitError(f"stars.{name}", type(value).__name__, f"must be a unyt array ({kind})")
    return np.asarray(to_internal(value, kind, f"stars.{name}"), dtype=np.float64)
