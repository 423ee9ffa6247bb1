"""Halo catalogues: SWIFT FoF, GADGET-4 FoF/SUBFIND and SOAP, and which halo each particle belongs to.

A :class:`HaloCatalogue` holds the haloes of one snapshot (IDs, physical centres [pc], masses
[Msun], radii where the catalogue has them, the code's own member counts) and knows how the
snapshot's particles map onto them (:meth:`HaloCatalogue.labels`), for any rows of the snapshot,
so that every chunk of a chunked audit labels its own particles exactly as the in-memory audit
labels all of them:

==================  ===================================================  ============================
catalogue           file layout                                          membership
==================  ===================================================  ============================
SWIFT FoF           ``fof_output_NNNN.hdf5``: ``Groups/Centres``,         the snapshot's ``FOFGroupIDs``
                    ``Masses``, ``Radii``, ``Sizes``, ``GroupIDs``       column (2147483647: no group)
GADGET-4 FoF        ``fof_tab_NNN[.i].hdf5``: ``Group/GroupPos``,         rows ``GroupOffsetType`` ..
                    ``GroupLenType``, ``GroupOffsetType``, ``GroupMass``  ``+ GroupLenType`` per type
GADGET-4 SUBFIND    ``fof_subhalo_tab_NNN[.i].hdf5``: ``Subhalo/``        rows ``SubhaloOffsetType`` ..
                    ``SubhaloPos``, ``SubhaloLenType``, ...              ``+ SubhaloLenType`` per type
SOAP                ``halo_properties_NNNN.hdf5``: ``InputHalos/``        ``membership_NNNN.i.hdf5``
                    ``HaloCatalogueIndex``, ``HaloCentre``, ...           ``GroupNr_bound``, else an
                                                                         aperture of the centre
==================  ===================================================  ============================

Units: SWIFT and SOAP datasets carry SWIFT's unit attributes (physical CGS = value x ``Conversion
factor to CGS (not including cosmological corrections)`` x a^``a-scale exponent`` unless ``Value
stored as physical``); GADGET-4's group catalogues have none and are in the code units of the
catalogue's own ``/Parameters`` (``UnitLength_in_cm``, ``UnitMass_in_g``) with GADGET's comoving
and h scalings (positions x a / h, masses / h, when ``ComovingIntegrationOn``), as its snapshots.
A catalogue is checked to belong to the snapshot: the same ``Header/Time`` (cosmic time, or the
scale factor for GADGET) to 1e-6, and membership arrays that fit the snapshot's particle counts.

Sources: SWIFT ``src/fof_catalogue_io.c`` (``write_fof_hdf5_catalogue``: ``%s_%04i.hdf5`` of
``FOF:basename`` and the snapshot's output count); GADGET-4 ``src/fof/fof_io.cc``
(``fof_subfind_save_groups``: ``groups_NNN/<base>_NNN.i`` for several files, else ``<base>_NNN``;
the base is ``fof_tab``, or ``fof_subhalo_tab`` with SUBFIND, ``src/fof/fof.cc``); SOAP
(SWIFTSIM/SOAP ``SOAP/core/combine_chunks.py``: ``InputHalos/*``, ``Header``, ``Parameters/membership_filename``;
``SOAP/group_membership.py``: ``PartTypeN/GroupNr_bound``, the halo's ``HaloCatalogueIndex`` or -1,
one file per snapshot file in the snapshot's row order).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field

import numpy as np
import unyt
from scipy.spatial import cKDTree

from ..errors import (
    CorruptDataError,
    FieldNotFoundError,
    InvalidParameterError,
    MissingFileError,
    UnsupportedFormatError,
)
from ..geometry import Region, offsets, wrap_into_box
from ._hdf5 import decode, open_file, parse_parameter, read_attrs
from .metadata import FieldSpec, FrozenMapping, ParticleTypeInfo
from .rows import RowReader, Rows, iter_slices

__all__ = ["HaloCatalogue", "read_haloes", "find_haloes", "catalogue_files", "is_catalogue", "halo_region",
           "member_counts", "global_rows", "SWIFT_NO_GROUP", "SOAP_DEFAULT_APERTURE_PC", "KINDS"]

SWIFT_NO_GROUP = 2147483647
"""SWIFT's ``FOF:group_id_default``: the ``FOFGroupIDs`` of a particle in no group (``src/fof.c``)."""
SOAP_DEFAULT_APERTURE_PC = 50e3
"""Aperture of a SOAP catalogue without membership files and without ``SO/200_crit/SORadius`` [pc]
(SOAP's ``ExclusiveSphere/50kpc``, the aperture its parameter files compute for every halo)."""
KINDS = ("SWIFT FoF", "GADGET-4 FoF", "GADGET-4 SUBFIND", "SOAP")
"""The catalogue formats :func:`read_haloes` reads."""
TIME_RTOL = 1e-6
"""A catalogue belongs to a snapshot when their ``Header/Time`` agree to this (relative)."""

_GADGET_TYPE = re.compile(r"PartType(\d+)$")
_MEMBER = re.compile(r"^(?P<stem>.*)\.(?P<index>\d+)\.hdf5$")
_PC_CM = 3.0856775814913673e18  # unyt's pc in cm (the internal length unit)
_MSUN_G = 1.98841586e33  # unyt's Msun in g (the internal mass unit)


@dataclass(frozen=True)
class HaloCatalogue:
    """The haloes of one snapshot, in physical units, and how its particles belong to them.

    Attributes
    ----------
    path : str
        The catalogue as given or found (first file of a multi-file set).
    files : tuple of str
        Every file of the catalogue.
    kind : str
        One of :data:`KINDS`.
    level : {"groups", "subhaloes"}
        FoF groups, or subhaloes (SUBFIND, SOAP).
    ids : numpy.ndarray of int64, shape (N,)
        Halo IDs as the catalogue names them (SWIFT ``GroupIDs``; GADGET-4 group or subhalo
        number; SOAP ``HaloCatalogueIndex``).
    centres_pc : numpy.ndarray, shape (N, 3), physical pc
    masses_Msun : numpy.ndarray, shape (N,)
    radii_pc : numpy.ndarray or None
        SWIFT ``Radii`` (distance of the farthest member from the centre), SOAP ``SORadius`` of
        200 rho_crit, SUBFIND ``SubhaloHalfmassRad``; None for GADGET-4 FoF.
    sizes : numpy.ndarray of int64 or None
        The code's own member count (SWIFT ``Sizes``, GADGET-4 ``GroupLen``/``SubhaloLen``).
    membership : {"FOFGroupIDs", "offsets", "membership files", "aperture"}
    scale_factor : float
    redshift : float or None
    found : str
        How the catalogue was chosen (``--haloes``, or found beside the snapshot by its code's naming).
    sources : mapping
        What each quantity was read from, for the report.
    spans : mapping of str -> (starts, lengths, halo index), or None
        Offsets membership: per particle type, the haloes' row ranges sorted by start (empty ones dropped).
    member_files : tuple of str
        SOAP membership files, one per snapshot file.
    aperture_pc : numpy.ndarray or None
        Aperture membership: radius per halo [pc].
    host_ids : numpy.ndarray of int64 or None
        Subhaloes: the host FoF group (SUBFIND ``SubhaloGroupNr``, SOAP ``SOAP/HostHaloIndex``; -1 for a central).
    """

    path: str
    files: tuple
    kind: str
    level: str
    ids: np.ndarray = field(repr=False)
    centres_pc: np.ndarray = field(repr=False)
    masses_Msun: np.ndarray = field(repr=False)
    radii_pc: np.ndarray | None = field(default=None, repr=False)
    sizes: np.ndarray | None = field(default=None, repr=False)
    membership: str = "FOFGroupIDs"
    scale_factor: float = 1.0
    redshift: float | None = None
    found: str = "--haloes"
    sources: FrozenMapping = field(default_factory=FrozenMapping, repr=False)
    spans: FrozenMapping | None = field(default=None, repr=False)
    member_files: tuple = ()
    aperture_pc: np.ndarray | None = field(default=None, repr=False)
    host_ids: np.ndarray | None = field(default=None, repr=False)

    def __len__(self) -> int:
        return int(self.ids.size)

    def describe(self) -> str:
        """One line for a report: what, where, how many, membership."""
        how = {"FOFGroupIDs": "membership from the snapshot's FOFGroupIDs",
               "offsets": "membership from the catalogue's offsets and lengths",
               "membership files": f"membership from {len(self.member_files)} SOAP membership file(s) (GroupNr_bound)",
               "aperture": "membership: particles within an aperture of each centre (nearest centre wins)"}[self.membership]
        return f"{self.kind} catalogue {os.path.basename(self.path)}: {len(self)} {self.level} ({self.found}); {how}"

    def index_of(self, halo_id: int) -> int:
        """Position of halo ``halo_id`` in the catalogue (InvalidParameterError naming the known range)."""
        where = np.flatnonzero(self.ids == int(halo_id))
        if where.size == 0:
            span = f"{int(self.ids.min())}..{int(self.ids.max())}" if len(self) else "none"
            raise InvalidParameterError("region", f"halo={halo_id}", f"no such halo in {os.path.basename(self.path)} "
                                        f"({len(self)} {self.level}, IDs {span})")
        return int(where[0])

    # -- membership ---------------------------------------------------------------------------
    def labels(self, snap, ptype: str, rows: Rows | None = None, coordinates_pc=None) -> np.ndarray:
        """The halo of each particle of ``ptype`` at ``rows``: its position in the catalogue, -1 for none.

        Parameters
        ----------
        snap : Snapshot
            The snapshot the catalogue belongs to (a chunk's rows are read through its row reader).
        ptype : str
            ``"gas"``, ``"stars"``, ``"dark_matter"``, ...
        rows : Rows, optional
            Rows of the snapshot's files (None: every row), in read order.
        coordinates_pc : numpy.ndarray, shape (n, 3), optional
            Positions [physical pc] of those particles, for aperture membership (read if not given).

        Returns
        -------
        numpy.ndarray of int64, shape (n,)
            Index into :attr:`ids` (0..N-1), -1 for a particle in no halo of the catalogue. A
            particle belongs to at most one halo.
        """
        info = snap.metadata.particle_types.get(ptype)
        if info is None:
            return np.zeros(0, np.int64)
        rows = Rows.every(info.counts) if rows is None else rows
        n = len(rows)
        if n == 0 or len(self) == 0:
            return np.full(n, -1, np.int64)
        if self.membership == "FOFGroupIDs":
            if "fof_group_ids" not in info.fields:
                return np.full(n, -1, np.int64)
            return self._by_id(np.asarray(snap[ptype].read_rows("fof_group_ids", rows), np.int64))
        if self.membership == "membership files":
            return self._by_id(_read_membership(self.member_files, info, rows))
        if self.membership == "offsets":
            span = self.spans.get(ptype)
            if span is None:
                return np.full(n, -1, np.int64)
            return _in_spans(global_rows(rows, info.counts), *span)
        if coordinates_pc is None:
            ps = snap[ptype]
            unit = ps.units_of("coordinates")
            coordinates_pc = ps.read_rows("coordinates", rows) * _length_to_pc(unit)
        return self._by_aperture(np.asarray(coordinates_pc, np.float64), snap.box_pc)

    def _by_id(self, values: np.ndarray) -> np.ndarray:
        order = np.argsort(self.ids, kind="stable")
        sorted_ids = self.ids[order]
        i = np.searchsorted(sorted_ids, values)
        i_ok = np.minimum(i, sorted_ids.size - 1)
        hit = (i < sorted_ids.size) & (sorted_ids[i_ok] == values)
        return np.where(hit, order[i_ok], -1).astype(np.int64)

    def _by_aperture(self, x: np.ndarray, box) -> np.ndarray:
        out = np.full(len(x), -1, np.int64)
        if len(x) == 0:
            return out
        if box is not None:
            x = wrap_into_box(x, box)
            tree = cKDTree(x, boxsize=box)
        else:
            tree = cKDTree(x)
        radii = np.asarray(self.aperture_pc, np.float64)
        best = np.full(len(x), np.inf)
        for k, found in enumerate(tree.query_ball_point(self.centres_pc if box is None else wrap_into_box(self.centres_pc, box),
                                                        radii, return_sorted=False)):
            if not found:
                continue
            idx = np.asarray(found, np.int64)
            d = offsets(x[idx], self.centres_pc[k], box)
            r2 = np.einsum("ij,ij->i", d, d)
            closer = r2 < best[idx]  # the nearest centre wins; ties keep the earlier halo
            out[idx[closer]] = k
            best[idx[closer]] = r2[closer]
        return out


def _length_to_pc(unit: str) -> float:
    return float(unyt.unyt_quantity(1.0, unit).to_value("pc"))


def global_rows(rows: Rows, counts) -> np.ndarray:
    """Rows as indices into the concatenated files of one particle type (file 0's rows first).

    Examples
    --------
    >>> global_rows(Rows.from_ranges([(0, 1, 2), (1, 0, 2)]), counts=[3, 4]).tolist()
    [1, 3, 4]
    """
    start = np.concatenate([[0], np.cumsum(np.asarray(counts, np.int64))])
    fr = rows.file_rows()
    return start[fr[:, 0]] + fr[:, 1] if fr.size else np.zeros(0, np.int64)


def _in_spans(g: np.ndarray, starts: np.ndarray, lengths: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Halo of global rows ``g`` from row ranges ``starts .. starts + lengths`` (sorted, disjoint, non-empty)."""
    if starts.size == 0:
        return np.full(g.size, -1, np.int64)
    k = np.searchsorted(starts, g, side="right") - 1
    k_ok = np.maximum(k, 0)
    inside = (k >= 0) & (g < starts[k_ok] + lengths[k_ok])
    return np.where(inside, index[k_ok], -1).astype(np.int64)


def _spans(off: np.ndarray, length: np.ndarray, n_rows: int, where: str, path: str) -> tuple:
    """(starts, lengths, halo index) of the non-empty ranges, sorted; refuse ranges past the snapshot or overlapping."""
    off, length = np.asarray(off, np.int64), np.asarray(length, np.int64)
    keep = np.flatnonzero(length > 0)
    order = keep[np.argsort(off[keep], kind="stable")]
    s, n = off[order], length[order]
    if s.size and (s[0] < 0 or int(s[-1] + n[-1]) > n_rows):
        raise CorruptDataError(path, f"{where}: member rows up to {int(s[-1] + n[-1])} but the snapshot has {n_rows} "
                               "particles of this type (a catalogue of another snapshot?)")
    if s.size > 1 and np.any(s[1:] < s[:-1] + n[:-1]):
        raise CorruptDataError(path, f"{where}: overlapping member ranges")
    return s, n, order.astype(np.int64)


def _read_membership(files: tuple, info: ParticleTypeInfo, rows: Rows) -> np.ndarray:
    spec = FieldSpec(name="group_nr_bound", dataset="GroupNr_bound", unit="dimensionless", factor=1.0, is_float=False)
    reader = RowReader(files, ParticleTypeInfo(info.name, info.group, info.counts, {"group_nr_bound": spec}))
    return np.asarray(reader.read(spec, rows, check=False), np.int64)


def member_counts(catalogue: HaloCatalogue, snap, ptype: str) -> np.ndarray:
    """Particles of ``ptype`` in each halo (shape (N,)), over every row, read in slices (bounded memory)."""
    info = snap.metadata.particle_types.get(ptype)
    counts = np.zeros(len(catalogue), np.int64)
    if info is None:
        return counts
    for f, n in enumerate(info.counts):
        for a, b in iter_slices(int(n)):
            lab = catalogue.labels(snap, ptype, Rows.from_ranges([(f, a, b)]))
            counts += np.bincount(lab[lab >= 0], minlength=len(catalogue))
    return counts


# ----------------------------------------------------------------------------------------------
# files
def catalogue_files(path) -> list:
    """The files of a catalogue named by one file, a member ``stem.i.hdf5``, the stem, or a ``groups_NNN/`` directory."""
    path = os.fspath(path)
    if os.path.isdir(path):
        stems = sorted({m.group("stem") for m in (_MEMBER.match(os.path.join(path, f)) for f in os.listdir(path))
                        if m and m.group("index") == "0"})
        if len(stems) != 1:
            raise UnsupportedFormatError(path, f"is a directory with {len(stems)} multi-file catalogues; give one file")
        return catalogue_files(stems[0] + ".0.hdf5")
    if os.path.isfile(path):
        m = _MEMBER.match(path)
        if m is None:
            return [path]
        with open_file(path) as fh:
            n = decode(fh["Header"].attrs.get("NumFiles", 1)) if "Header" in fh else 1
        files = [f"{m.group('stem')}.{i}.hdf5" for i in range(int(n or 1))]
        for i, f in enumerate(files):
            if not os.path.isfile(f):
                raise MissingFileError(f, f"member {i} of the {len(files)}-file catalogue {os.path.basename(m.group('stem'))} "
                                       "is missing (Header/NumFiles)")
        return files
    stem = path[:-5] if path.endswith(".hdf5") else path
    if os.path.isfile(stem + ".hdf5"):
        return catalogue_files(stem + ".hdf5")
    if os.path.isfile(stem + ".0.hdf5"):
        return catalogue_files(stem + ".0.hdf5")
    raise MissingFileError(path, "no such halo catalogue (file, stem of a multi-file set, or groups_NNN/ directory)")


def _kind(fh) -> str | None:
    header = read_attrs(fh.get("Header"))
    output = str(header.get("OutputType", ""))
    if output == "FOF" and "Groups" in fh:
        return "SWIFT FoF"
    if output == "SOAP" or "InputHalos" in fh:
        return "SOAP"
    if "Group" in fh or "Ngroups_Total" in header:
        return "GADGET-4 SUBFIND" if int(decode(header.get("Nsubhalos_Total", 0)) or 0) > 0 else "GADGET-4 FoF"
    return None


def is_catalogue(path) -> bool:
    """Whether ``path`` is a halo catalogue or a SOAP membership file (not a snapshot); False for anything unreadable."""
    try:
        with open_file(path) as fh:
            output = str(read_attrs(fh.get("Header")).get("OutputType", ""))
            return _kind(fh) is not None or output == "Membership"
    except Exception:  # noqa: BLE001 - a directory listing: anything that is not a readable catalogue is not one
        return False


# ----------------------------------------------------------------------------------------------
# reading
def read_haloes(path, snap, *, aperture_pc: float | None = None, level: str | None = None,
                found: str = "--haloes") -> HaloCatalogue:
    """Read the halo catalogue at ``path`` for snapshot ``snap``, in physical units.

    Parameters
    ----------
    path : str or os.PathLike
        A SWIFT ``fof_output_NNNN.hdf5``, a GADGET-4 ``fof_tab`` / ``fof_subhalo_tab`` file, member,
        stem or ``groups_NNN/`` directory, or a SOAP ``halo_properties_NNNN.hdf5``.
    snap : Snapshot
    aperture_pc : float, optional
        SOAP without membership files: the aperture [physical pc] (default ``SO/200_crit/SORadius``
        per halo, else :data:`SOAP_DEFAULT_APERTURE_PC`).
    level : {"groups", "subhaloes"}, optional
        GADGET-4 SUBFIND files: the FoF groups or the subhaloes (default: subhaloes).
    found : str
        How the catalogue was chosen, for the report.

    Raises
    ------
    UnsupportedFormatError
        Not a halo catalogue (a snapshot, a SOAP membership file...).
    InvalidParameterError
        The catalogue belongs to another output (its ``Header/Time`` differs from the snapshot's).
    CorruptDataError, FieldNotFoundError, MissingFileError
        A damaged catalogue, a missing dataset or member file.
    """
    files = catalogue_files(path)
    with open_file(files[0]) as fh:
        kind = _kind(fh)
        output = str(read_attrs(fh.get("Header")).get("OutputType", ""))
    if kind is None:
        what = "a SOAP membership file; give the halo_properties file it belongs to" if output == "Membership" else \
            "not a halo catalogue (SWIFT FoF, GADGET-4 FoF/SUBFIND or SOAP)"
        raise UnsupportedFormatError(files[0], what)
    if level not in (None, "groups", "subhaloes"):
        raise InvalidParameterError("halo_level", level, "must be 'groups' or 'subhaloes'")
    if kind == "SWIFT FoF":
        cat = _read_swift_fof(files, snap)
    elif kind == "SOAP":
        cat = _read_soap(files, snap, aperture_pc)
    else:
        cat = _read_gadget(files, snap, kind, "groups" if kind == "GADGET-4 FoF" else (level or "subhaloes"))
    return HaloCatalogue(**{**cat, "path": os.fspath(path), "files": tuple(files), "found": found})


def _time_check(path: str, cat_time, snap) -> None:
    with open_file(snap.metadata.files[0]) as fh:
        snap_time = decode(fh["Header"].attrs.get("Time")) if "Header" in fh else None
    if cat_time is None or snap_time is None:
        return
    t_cat, t_snap = float(np.atleast_1d(cat_time)[0]), float(np.atleast_1d(snap_time)[0])
    if not abs(t_cat - t_snap) <= TIME_RTOL * max(abs(t_snap), 1e-300):
        what = (f"a = {snap.scale_factor:.6g}, z = {snap.redshift:.6g}" if snap.redshift is not None
                else f"t = {float(snap.time.to_value('Myr')):.6g} Myr")
        raise InvalidParameterError("haloes", path, f"is the catalogue of another output: its Header/Time is {t_cat:.8g}, "
                                    f"the snapshot's {t_snap:.8g} ({what})")


def _swift_factor(ds, a: float, path: str) -> float:
    """Physical CGS per stored unit of a dataset with SWIFT's unit attributes."""
    attrs = read_attrs(ds)
    cgs = attrs.get("Conversion factor to CGS (not including cosmological corrections)")
    if cgs is None:
        raise CorruptDataError(path, f"{ds.name}: no 'Conversion factor to CGS' attribute")
    exponent = float(attrs.get("a-scale exponent", 0.0) or 0.0)
    physical = int(attrs.get("Value stored as physical", 0) or 0) == 1
    return float(cgs) * (1.0 if physical else a ** exponent)


def _dataset(fh, path: str, name: str, required: bool = True):
    ds = fh.get(name)
    if ds is None and required:
        group, _, leaf = name.rpartition("/")
        raise FieldNotFoundError(path, f"/{group}", leaf)
    return ds


def _read_swift_fof(files, snap) -> dict:
    path = files[0]
    with open_file(path) as fh:
        header = read_attrs(fh["Header"])
        cosmo = read_attrs(fh.get("Cosmology"))
        a = float(header.get("Scale-factor", cosmo.get("Scale-factor", 1.0)) or 1.0)
        _time_check(path, header.get("Time"), snap)
        n = int(np.atleast_1d(header.get("NumGroups_Total", 0))[0])
        cols = {}
        for key in ("GroupIDs", "Centres", "Masses", "Sizes", "Radii"):
            ds = _dataset(fh, path, f"Groups/{key}", required=key != "Radii" and n > 0)
            cols[key] = None if ds is None else (ds[...], _swift_factor(ds, a, path) if key in ("Centres", "Masses",
                                                                                                 "Radii") else 1.0)
    if n == 0:
        empty = np.zeros(0)
        return dict(kind="SWIFT FoF", level="groups", ids=np.zeros(0, np.int64), centres_pc=np.zeros((0, 3)),
                    masses_Msun=empty, radii_pc=empty, sizes=np.zeros(0, np.int64), membership="FOFGroupIDs",
                    scale_factor=a, redshift=snap.redshift, sources=FrozenMapping(_SWIFT_SOURCES))
    ids = np.asarray(cols["GroupIDs"][0], np.int64)
    if ids.size != n or cols["Centres"][0].shape != (n, 3):
        raise CorruptDataError(path, f"/Groups: {ids.size} GroupIDs and {cols['Centres'][0].shape[0]} Centres for "
                               f"Header NumGroups_Total = {n}")
    radii = None if cols["Radii"] is None else np.asarray(cols["Radii"][0], np.float64) * cols["Radii"][1] / _PC_CM
    return dict(kind="SWIFT FoF", level="groups", ids=ids,
                centres_pc=_wrap(np.asarray(cols["Centres"][0], np.float64) * cols["Centres"][1] / _PC_CM, snap),
                masses_Msun=np.asarray(cols["Masses"][0], np.float64) * cols["Masses"][1] / _MSUN_G, radii_pc=radii,
                sizes=np.asarray(cols["Sizes"][0], np.int64), membership="FOFGroupIDs", scale_factor=a,
                redshift=snap.redshift, sources=FrozenMapping(_SWIFT_SOURCES))


_SWIFT_SOURCES = {"ids": "Groups/GroupIDs", "centres": "Groups/Centres (centre of mass)", "masses": "Groups/Masses",
                  "radii": "Groups/Radii (distance of the farthest member from the centre)",
                  "sizes": "Groups/Sizes", "membership": "PartTypeN/FOFGroupIDs of the snapshot"}


def _wrap(x: np.ndarray, snap) -> np.ndarray:
    box = snap.box_pc
    return x if box is None else wrap_into_box(x, box)


def _gadget_units(path: str, params: dict, header: dict) -> tuple[float, float, float]:
    """(cm per stored length, g per stored mass, a) of a GADGET-4 catalogue from its Parameters and Header."""
    try:
        length, mass = float(params["UnitLength_in_cm"]), float(params["UnitMass_in_g"])
    except KeyError as err:
        raise FieldNotFoundError(path, "/Parameters", str(err.args[0]),
                                 hint="GADGET-4 group catalogues are in the code units of /Parameters") from None
    comoving = bool(int(params.get("ComovingIntegrationOn", 0) or 0))
    h = float(params.get("HubbleParam", 1.0) or 1.0) if comoving else 1.0
    a = float(header.get("Time", 1.0)) if comoving else 1.0
    return length * a / h, mass / h, a


def _read_gadget(files, snap, kind: str, level: str) -> dict:
    group_key = "Group" if level == "groups" else "Subhalo"
    count_key = "Ngroups" if level == "groups" else "Nsubhalos"
    parts: dict[str, list] = {k: [] for k in ("Pos", "Mass", "LenType", "OffsetType", "Len", "GroupNr", "HalfmassRad")}
    params = header = {}
    for i, path in enumerate(files):
        with open_file(path) as fh:
            header, params = read_attrs(fh["Header"]), read_attrs(fh.get("Parameters"))
            if i == 0:
                _time_check(path, header.get("Time"), snap)
            if not int(header.get(f"{count_key}_ThisFile", 0) or 0):
                continue
            for key in parts:
                ds = _dataset(fh, path, f"{group_key}/{group_key}{key}", required=key in ("Pos", "Mass", "LenType",
                                                                                          "OffsetType"))
                if ds is not None:
                    parts[key].append(np.asarray(ds[...]))
    length_cm, mass_g, a = _gadget_units(files[0], params, header)
    total = int(header.get(f"{count_key}_Total", 0) or 0)
    cat = {k: (np.concatenate(v) if v else None) for k, v in parts.items()}
    n = 0 if cat["Pos"] is None else len(cat["Pos"])
    if n != total:
        raise CorruptDataError(files[0], f"/{group_key}: {n} entries over {len(files)} file(s) for Header "
                               f"{count_key}_Total = {total}")
    len_type = cat["LenType"] if n else np.zeros((0, 6), np.int64)
    off_type = cat["OffsetType"] if n else np.zeros((0, 6), np.int64)
    spans = {}
    for name, info in snap.metadata.particle_types.items():
        m = _GADGET_TYPE.match(info.group)
        t = int(m.group(1)) if m else None
        if t is None or t >= len_type.shape[1]:
            continue
        spans[name] = _spans(off_type[:, t], len_type[:, t], info.count, f"/{group_key}/{group_key}OffsetType[:, {t}]",
                             files[0])
    sizes = cat["Len"] if cat["Len"] is not None else (len_type.sum(axis=1) if n else np.zeros(0))
    radii = None if cat["HalfmassRad"] is None else np.asarray(cat["HalfmassRad"], np.float64) * length_cm / _PC_CM
    entry = "group" if level == "groups" else "subhalo"
    return dict(kind=kind, level=level, ids=np.arange(n, dtype=np.int64),
                centres_pc=_wrap(np.asarray(cat["Pos"], np.float64).reshape(-1, 3) * length_cm / _PC_CM, snap)
                if n else np.zeros((0, 3)),
                masses_Msun=(np.asarray(cat["Mass"], np.float64) * mass_g / _MSUN_G) if n else np.zeros(0),
                radii_pc=radii, sizes=np.asarray(sizes, np.int64), membership="offsets", scale_factor=a,
                redshift=snap.redshift, spans=FrozenMapping(spans),
                host_ids=None if cat["GroupNr"] is None else np.asarray(cat["GroupNr"], np.int64),
                sources=FrozenMapping({
                    "ids": f"{entry} number (order of the files)", "centres": f"{group_key}/{group_key}Pos",
                    "masses": f"{group_key}/{group_key}Mass",
                    "sizes": f"{group_key}/{group_key}Len" if cat["Len"] is not None else f"sum of {group_key}LenType",
                    "radii": f"{group_key}/{group_key}HalfmassRad (half-mass radius)",
                    "membership": f"{group_key}/{group_key}OffsetType and {group_key}LenType (the snapshot is in group "
                    "order)",
                    "units": "code units of /Parameters (UnitLength_in_cm, UnitMass_in_g); positions x a / h and "
                    "masses / h when ComovingIntegrationOn"}))


def _read_soap(files, snap, aperture_pc) -> dict:
    path = files[0]
    with open_file(path) as fh:
        header, cosmo, params = read_attrs(fh["Header"]), read_attrs(fh.get("Cosmology")), read_attrs(fh.get("Parameters"))
        a = float(np.atleast_1d(header.get("Scale-factor", cosmo.get("Scale-factor", 1.0)))[0])
        _time_check(path, header.get("Time"), snap)
        ids_ds = _dataset(fh, path, "InputHalos/HaloCatalogueIndex")
        centre_ds = _dataset(fh, path, "InputHalos/HaloCentre")
        ids = np.asarray(ids_ds[...], np.int64)
        centres = _wrap(np.asarray(centre_ds[...], np.float64).reshape(-1, 3) * _swift_factor(centre_ds, a, path) / _PC_CM,
                        snap)
        sources = {"ids": "InputHalos/HaloCatalogueIndex", "centres": "InputHalos/HaloCentre"}
        mass_ds = next((fh[k] for k in ("SO/200_crit/TotalMass", "BoundSubhalo/TotalMass") if k in fh), None)
        masses = np.full(ids.size, np.nan) if mass_ds is None else \
            np.asarray(mass_ds[...], np.float64) * _swift_factor(mass_ds, a, path) / _MSUN_G
        sources["masses"] = mass_ds.name.lstrip("/") if mass_ds is not None else "none in the catalogue"
        radius_ds = fh.get("SO/200_crit/SORadius")
        radii = None if radius_ds is None else \
            np.asarray(radius_ds[...], np.float64) * _swift_factor(radius_ds, a, path) / _PC_CM
        counts = [fh[f"BoundSubhalo/NumberOf{t}Particles"][...] for t in ("Gas", "DarkMatter", "Star", "BlackHole")
                  if f"BoundSubhalo/NumberOf{t}Particles" in fh]
        host = fh.get("SOAP/HostHaloIndex")
        host = None if host is None else np.asarray(host[...], np.int64)
        pattern = decode(params.get("membership_filename")) if params.get("membership_filename") else None
    member_files = _soap_member_files(path, pattern, snap)
    sizes = np.sum(np.asarray(counts, np.int64), axis=0) if counts else None
    out = dict(kind="SOAP", level="subhaloes", ids=ids, centres_pc=centres, masses_Msun=masses, radii_pc=radii,
               sizes=sizes, scale_factor=a, redshift=snap.redshift, host_ids=host)
    if member_files:
        sources["membership"] = f"PartTypeN/GroupNr_bound of {os.path.basename(member_files[0])} and the other files"
        return dict(out, membership="membership files", member_files=tuple(member_files),
                    sources=FrozenMapping(sources))
    if aperture_pc is not None:
        ap, text = np.full(ids.size, float(aperture_pc)), f"an aperture of {aperture_pc / 1e3:g} kpc (given)"
    elif radii is not None:
        ap, text = radii, "SO/200_crit/SORadius (R_200,crit) of each halo"
    else:
        ap, text = np.full(ids.size, SOAP_DEFAULT_APERTURE_PC), "50 kpc (SOAP's ExclusiveSphere/50kpc aperture)"
    sources["membership"] = f"no membership files: particles within {text} of the centre, nearest centre wins"
    return dict(out, membership="aperture", aperture_pc=np.asarray(ap, np.float64), sources=FrozenMapping(sources))


def _soap_member_files(path: str, pattern: str | None, snap) -> list:
    """SOAP membership files, one per snapshot file: ``Parameters/membership_filename``, else beside the catalogue."""
    n = len(snap.metadata.files)
    where = os.path.dirname(os.path.abspath(path))
    number = _output_number(path)
    candidates = []
    if pattern:
        candidates.append(pattern if os.path.isabs(pattern) else os.path.join(where, pattern))
        candidates.append(os.path.join(where, os.path.basename(pattern)))
    if number is not None:
        tag = f"{number:04d}"
        candidates += [os.path.join(where, f"membership_{tag}", f"membership_{tag}.{{file_nr}}.hdf5"),
                       os.path.join(where, f"membership_{tag}.{{file_nr}}.hdf5")]
    for template in candidates:
        if "{file_nr}" not in template:
            continue
        files = [template.replace("{file_nr}", str(i)) for i in range(n)]
        if all(os.path.isfile(f) for f in files):
            return files
    return []


def _output_number(path: str) -> int | None:
    m = re.search(r"_(\d+)(?:\.\d+)?\.hdf5$", os.path.basename(path))
    return int(m.group(1)) if m else None


# ----------------------------------------------------------------------------------------------
# the catalogue beside a snapshot
def find_haloes(snap) -> tuple[str | None, str]:
    """The halo catalogue the snapshot's code wrote beside it, and a note saying which rule found it (or why none).

    SWIFT: ``<FOF:basename>_NNNN.hdf5`` (``src/fof_catalogue_io.c``), NNNN the snapshot's output
    number, in the snapshot's directory or its parent (distributed snapshots sit in
    ``snap_NNNN/``). GADGET-4: ``groups_NNN/fof_subhalo_tab_NNN.0.hdf5`` or ``fof_tab_NNN.0.hdf5``
    beside ``snapdir_NNN/``, else ``fof_subhalo_tab_NNN.hdf5`` / ``fof_tab_NNN.hdf5`` beside the
    snapshot (``src/fof/fof_io.cc``). SOAP: ``halo_properties_NNNN.hdf5`` in the same places.
    """
    files = list(getattr(snap, "files", ()) or ())
    if not files:
        return None, "no halo catalogue: a snapshot built in memory"
    first = os.path.abspath(files[0])
    number = _snapshot_number(first)
    if number is None:
        return None, "no halo catalogue: the snapshot's file name carries no output number"
    here = os.path.dirname(first)
    places = [here, os.path.dirname(here)]
    code = str(getattr(snap, "code", ""))
    candidates = []
    if code == "SWIFT":
        base = str(parse_parameter((getattr(snap, "parameters", {}) or {}).get("FOF:basename", "fof_output")))
        for place in places:
            candidates.append((os.path.join(place, f"{base}_{number:04d}.hdf5"), f"SWIFT's naming ({base}_{number:04d}.hdf5)"))
    elif code.startswith("Gadget") or code == "Arepo":
        for base in ("fof_subhalo_tab", "fof_tab"):
            for place in places:
                candidates.append((os.path.join(place, f"groups_{number:03d}", f"{base}_{number:03d}.0.hdf5"),
                                   f"GADGET-4's naming (groups_{number:03d}/{base}_{number:03d}.*.hdf5)"))
                candidates.append((os.path.join(place, f"{base}_{number:03d}.hdf5"),
                                   f"GADGET-4's naming ({base}_{number:03d}.hdf5)"))
    for place in places:
        candidates.append((os.path.join(place, f"halo_properties_{number:04d}.hdf5"),
                           f"SOAP's naming (halo_properties_{number:04d}.hdf5)"))
    for candidate, rule in candidates:
        if os.path.isfile(candidate):
            return candidate, f"found beside the snapshot by {rule}"
    return None, "no halo catalogue beside the snapshot (looked for its code's own names); pass --haloes PATH"


def _snapshot_number(path: str) -> int | None:
    name = os.path.basename(path)
    m = re.search(r"_(\d+)(?:\.\d+)?\.hdf5$", name)
    return int(m.group(1)) if m else None


# ----------------------------------------------------------------------------------------------
# one halo as a region
def halo_region(catalogue: HaloCatalogue, snap, halo_id: int) -> Region:
    """The sphere around halo ``halo_id`` that holds all its members (physical pc), for ``--region halo=ID``.

    Centre: the catalogue's. Radius: the distance of the farthest member of any particle type
    (read from the members' rows), or the catalogue's radius when it states that (SWIFT
    ``Radii``) or defines membership by it (an aperture), whichever is larger.
    """
    k = catalogue.index_of(halo_id)
    centre = np.asarray(catalogue.centres_pc[k], np.float64)
    radius, how = 0.0, "the farthest member"
    if catalogue.membership == "aperture":
        radius, how = float(catalogue.aperture_pc[k]), "the membership aperture"
    else:
        box = snap.box_pc
        for name, info in snap.metadata.particle_types.items():
            if info.count == 0 or "coordinates" not in info.fields:
                continue
            ps = snap[name]
            scale = _length_to_pc(ps.units_of("coordinates"))
            for f, n in enumerate(info.counts):
                for a, b in iter_slices(int(n)):
                    rows = Rows.from_ranges([(f, a, b)])
                    mine = catalogue.labels(snap, name, rows) == k
                    if mine.any():
                        x = ps.read_rows("coordinates", rows)[mine] * scale
                        d = offsets(x, centre, box)
                        radius = max(radius, float(np.sqrt(np.einsum("ij,ij->i", d, d).max())))
        if catalogue.radii_pc is not None and catalogue.level == "groups" and catalogue.radii_pc[k] > radius:
            radius, how = float(catalogue.radii_pc[k]), catalogue.sources.get("radii", "the catalogue's radius")
    radius *= 1.0 + 1e-9  # the farthest member itself is inside
    given = (f"halo {halo_id} of {os.path.basename(catalogue.path)}: its centre, radius to {how}, "
             f"{radius / 1e3:.4g} kpc")
    return Region(centre=centre, radius=max(radius, 1e-3), given=given)
