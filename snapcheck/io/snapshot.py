"""Snapshot and ParticleSet: lazy, cached, unit-carrying views of a snapshot's particles.

A :class:`ParticleSet` has one property per dataset of its particle group, named from the file's
own dataset names (:mod:`snapcheck.io._fields`), plus the derived columns snapcheck needs in one
convention for every code (``smoothing_lengths`` in SWIFT's h, ``kernel_support``,
``temperatures``, ``nH``). A column is read on first access, in one h5py call per file, converted
in place to float64 in physical units, and cached; ``del ps.coordinates`` releases it.
"""

from __future__ import annotations

import math
import os
from functools import cached_property

import numpy as np

from .._lazy import lazy_module
from ..criteria.resolution import Resolution, _Internal
from ..errors import CorruptDataError, FieldNotFoundError, InvalidParameterError, MissingResolutionError
from ..geometry import Region, make_region
from ..sph.kernels import get_kernel
from ..units import M_H_G, PLAUSIBLE_RANGES, convert, format_number, is_unyt
from . import arepo, clamp
from ._fields import PART_TYPE_NAMES
from .cells import check_rows_in_cells, outside_message, read_cells, rows_outside
from .density_definition import DensityDefinition, resolve_density_definition
from .metadata import ParticleTypeInfo, SnapshotMetadata
from .rows import HeldReader, RowReader, Rows, iter_slices
from .swift import H_MIN_CLAMP_RTOL

__all__ = ["Snapshot", "ParticleSet", "ColumnNotFoundError"]

_QUANTITY_UNITS = {"particle_mass": "Msun", "softening": "pc", "h_min": "pc"}
"""The unit of each resolution input a reader gives as a plain number (SnapshotMetadata.resolution_inputs)."""


# unyt is imported on the first column or quantity asked for: opening a snapshot and describing it
# (``snapcheck info``) need no unyt, whose import alone costs ~0.5 s
unyt = lazy_module("unyt")


def unyt_array(data, unit):
    return unyt.unyt_array(data, unit)


def unyt_quantity(value, unit):
    return unyt.unyt_quantity(value, unit)


def _as_quantity(key: str, value):
    """A reader's plain number for ``key`` as a unyt quantity (overrides, None and strings as they are)."""
    if key in _QUANTITY_UNITS and isinstance(value, float) and not is_unyt(value):
        return unyt_quantity(float(value), _QUANTITY_UNITS[key])
    return value


_RESOLUTION_KEYS = frozenset({"particle_mass", "softening", "h_min", "h_min_ratio", "eta", "kernel",
                              "softening_mode", "neighbours"})


class ColumnNotFoundError(FieldNotFoundError, AttributeError):
    """A column or particle type that the snapshot does not have.

    A :class:`~snapcheck.errors.FieldNotFoundError` (so a ``KeyError`` and a ``SnapshotError``)
    that is also an ``AttributeError``, so ``hasattr(snap.gas, "birth_times")`` and
    ``getattr(snap.stars, "birth_times", None)`` work as usual.
    """


def _make_property(name: str, doc: str):
    def getter(self):
        return self._get(name)

    def deleter(self):
        self._cache.pop(name, None)

    return property(getter, None, deleter, doc)


_CLASS_CACHE: dict[tuple, type] = {}


class ParticleSet:
    """The particles of one type, with one lazy, cached, deletable property per column.

    Do not build one directly: use ``snap.gas``, ``snap.stars``, ``snap.dark_matter``... or
    :meth:`subset`. Columns are unyt arrays in physical units (float64 for floats).

    Attributes
    ----------
    name : str
        ``"gas"``, ``"stars"``, ...
    field_names : tuple of str
        Every column available (stored and derived).
    derived : dict
        Derived column name -> how it is (or would be) computed from the file; stored columns
        are not in it.
    provenance : dict
        Column name -> where it comes from (dataset path and unit conversion, or the derivation).

    Examples
    --------
    >>> import snapcheck, unyt                                          # doctest: +SKIP
    >>> snap = snapcheck.open("snap_0004.hdf5")                        # doctest: +SKIP
    >>> snap.gas.coordinates.units, len(snap.gas)                       # doctest: +SKIP
    (kpc, 32768)
    """

    def __new__(cls, *args, **kwargs):
        """A subclass with one property per field of this set, so each column reads as an attribute."""
        if cls is not ParticleSet:
            return super().__new__(cls)
        names = kwargs.get("field_names_")
        key = tuple(names)
        klass = _CLASS_CACHE.get(key)
        if klass is None:
            props = {n: _make_property(n, f"The ``{n}`` column (lazy, cached; ``del`` releases it).") for n in names}
            klass = type("ParticleSet", (ParticleSet,), props)
            _CLASS_CACHE[key] = klass
        return super().__new__(klass)

    def __init__(self, *, name: str, count: int, snapshot, specs: dict, derived: dict, field_names_,
                 loader=None, ranges=None, mask=None, parent=None, index=None):
        self.name = name
        self._count = int(count)
        self._snapshot = snapshot
        self._specs = specs
        self.derived = dict(derived)
        self.field_names = tuple(field_names_)
        self._loader = loader
        self._ranges = ranges
        self._mask = mask
        self._parent = parent
        self._index = index
        self._cache: dict[str, unyt_array] = {}

    # -- basic protocol ---------------------------------------------------------------------------
    def __len__(self) -> int:
        return self._count

    def __repr__(self) -> str:
        loaded = [n for n in self.field_names if n in self._cache]
        return f"<ParticleSet {self.name}: {self._count} particles, {len(self.field_names)} fields, loaded {loaded}>"

    def __dir__(self):
        return sorted(set(super().__dir__()) | set(self.field_names))

    def __getattr__(self, item):
        # only reached for names that are not columns of this set
        if item.startswith("_"):
            raise AttributeError(item)
        snap = self.__dict__.get("_snapshot")
        filename = snap.filename if snap is not None else "?"
        group = snap.group_of(self.name) if snap is not None else None
        raise ColumnNotFoundError(filename, f"/{group}" if group else f"/({self.name})", item,
                                  hint=f"available fields of {self.name}: {', '.join(self.field_names)}")

    @property
    def count(self) -> int:
        """Number of particles."""
        return self._count

    @property
    def counts_per_file(self) -> tuple:
        """Rows of this type in each of the snapshot's files (a set read from the files)."""
        return tuple(self._loader.counts) if self._loader is not None else (self._count,)

    @property
    def filename(self) -> str:
        """The snapshot file these particles come from."""
        return self._snapshot.filename

    @property
    def provenance(self) -> dict:
        """Column name -> where its values come from."""
        out = {}
        for n in self.field_names:
            if n in self._specs:
                spec = self._specs[n]
                out[n] = f"{spec.dataset}: {spec.conversion}"
            else:
                out[n] = self.derived.get(n, "")
        return out

    def file_rows(self) -> np.ndarray:
        """(file index, row) of each particle of this set, in its order, shape (N, 2).

        Where each particle sits in the snapshot's files: what the per-particle audit files are
        written by (:mod:`snapcheck.io.write_particles`).
        """
        if self._parent is not None:
            return self._parent.file_rows()[self._index]
        rows = self._ranges.file_rows() if self._ranges is not None else Rows.every(self._loader.counts).file_rows()
        return rows if self._mask is None else rows[self._mask]

    def is_loaded(self, name: str) -> bool:
        """Whether column ``name`` is in memory."""
        return name in self._cache

    def units_of(self, name: str) -> str:
        """The unit a stored column is returned in, without reading it."""
        if name in self._specs:
            return self._specs[name].unit
        return str(self._get(name).units)

    # -- reading ----------------------------------------------------------------------------------
    def _get(self, name: str) -> unyt_array:
        cached = self._cache.get(name)
        if cached is not None:
            return cached
        if self._parent is not None:
            value = self._parent._get(name)[self._index]
        elif name in self._specs:
            data = self.read_rows(name, self._ranges)
            if self._mask is not None:
                data = data[self._mask]
            value = unyt_array(data, self._specs[name].unit)
        else:
            value = self._snapshot._derive(self, name)
        self._cache[name] = value
        return value

    def read_rows(self, name: str, rows=None) -> np.ndarray:
        """Read stored column ``name`` over file rows, checked, without caching it.

        Parameters
        ----------
        name : str
            A stored column (not a derived one).
        rows : Rows or list of (file_index, start, stop), optional
            Rows of the snapshot's files (None: every row): a :class:`snapcheck.io.rows.Rows`
            selection, or contiguous ranges. Used by :meth:`Snapshot.region` and the chunks of a
            chunked audit.

        Returns
        -------
        numpy.ndarray
            Physical values in ``units_of(name)`` (float64 for floats).

        Raises
        ------
        CorruptDataError
            NaN coordinates; zero, negative or non-finite densities, smoothing lengths or masses
            (:mod:`snapcheck.io.rows`: the same message whichever rows are read).
        """
        spec = self._specs[name]
        if self._loader is None:
            raise InvalidParameterError("name", name, "read_rows needs a set read from the files, not a subset")
        if rows is not None and not isinstance(rows, Rows):
            rows = Rows.from_ranges(rows)
        return self._loader.read(spec, rows)

    def values(self, name: str, unit: str) -> np.ndarray:
        """Column ``name`` in ``unit`` as numpy (unyt's floats), read without caching it when it is not in memory.

        For what is scanned once (the run's clamp, the neighbour number, ``snapcheck info``'s extent):
        no unyt column is made, and none stays cached beside the caller's copy.
        """
        if self.is_loaded(name) or name not in self._specs or self._loader is None or self._parent is not None:
            return self._get(name).to_value(unit)
        data = self.read_rows(name, self._ranges)
        if self._mask is not None:
            data = data[self._mask]
        source = self.units_of(name)
        return data if source == unit else convert(data, source, unit)

    def comoving(self, name: str) -> unyt_array:
        """Column ``name`` as the file stores it, comoving (and h-scaled), in the same unit as the physical one.

        Columns are physical by default; this undoes the file's own cosmological scaling:
        ``physical = comoving x a^n x h^m`` with n, m the dataset's exponents (SWIFT ``a-scale
        exponent``, ``h-scale exponent``; Gadget-4 ``a_scaling``, ``h_scaling``; EAGLE
        ``aexp-scale-exponent``, ``h-scale-exponent``; the Gadget-2 conventions otherwise).

        Parameters
        ----------
        name : str
            A stored column, e.g. ``"coordinates"``, ``"densities"``.

        Returns
        -------
        unyt_array
            ``physical / (a^n h^m)``. Positions come out in comoving kpc (times h^-m for h-scaled
            files: Gadget's ckpc/h positions are returned as ckpc/h numbers labelled kpc).

        Raises
        ------
        ColumnNotFoundError
            ``name`` is not a stored column, or the file does not record its exponents.

        Examples
        --------
        >>> snap.gas.comoving("coordinates")                     # doctest: +SKIP
        unyt_array([...], 'kpc')
        """
        spec = self._specs.get(name)
        if spec is None or spec.a_exponent is None:
            raise ColumnNotFoundError(self.filename, f"/{self._snapshot.group_of(self.name) or self.name}",
                                      f"{name} (comoving)", hint="only stored columns with a recorded a-scale "
                                      "exponent have a comoving value")
        md = self._snapshot.metadata
        scale = md.scale_factor ** spec.a_exponent * (md.little_h or 1.0) ** (spec.h_exponent or 0.0)
        physical = self._get(name)
        return unyt_array(physical.d / scale, physical.units)

    def comoving_exponents(self, name: str) -> tuple[float, float]:
        """(n, m) of ``physical = comoving x a^n h^m`` for stored column ``name``, from the file."""
        spec = self._specs[name]
        return spec.a_exponent, spec.h_exponent or 0.0

    def load(self, *names: str) -> "ParticleSet":
        """Read the named columns now (all stored ones when none are named); returns self."""
        for n in names or tuple(self._specs):
            self._get(n)
        return self

    def subset(self, selection) -> "ParticleSet":
        """An in-memory ParticleSet of the selected particles.

        Parameters
        ----------
        selection : array_like of bool, shape (N,), or array_like of int
            A mask over this set's particles, or indices into it.

        Returns
        -------
        ParticleSet
            Its columns are this set's columns indexed by ``selection`` (read on first use).
        """
        sel = np.asarray(selection)
        if sel.dtype == bool:
            if sel.shape != (self._count,):
                raise InvalidParameterError("selection", f"mask of shape {sel.shape}",
                                            f"must have shape ({self._count},)")
            index = np.flatnonzero(sel)
        else:
            index = sel.astype(np.int64, copy=False).ravel()
            if index.size and (index.min() < -self._count or index.max() >= self._count):
                raise InvalidParameterError("selection", "indices", f"out of range for {self._count} particles")
        child = ParticleSet(name=self.name, count=len(index), snapshot=self._snapshot, specs=self._specs,
                            derived=self.derived, field_names_=self.field_names, parent=self, index=index)
        return child

    def with_columns(self, columns: dict) -> "ParticleSet":
        """A set of other particles of this type whose stored columns are given (e.g. rows read by a chunk).

        Derived columns (``temperatures``, ``nH``, ``kernel_support``...) follow this snapshot's
        rules, exactly as for the whole set; a stored column that is not given cannot be read.

        Parameters
        ----------
        columns : dict of str to unyt_array or numpy.ndarray
            Stored columns of the same particles (same length), in any unit of the right dimension.
        """
        n = len(next(iter(columns.values()))) if columns else 0
        ps = ParticleSet(name=self.name, count=n, snapshot=self._snapshot, specs=self._specs,
                         derived=self.derived, field_names_=self.field_names)
        ps._cache.update(columns)
        return ps

    def holding(self, names, rows=None, values: dict | None = None) -> "ParticleSet":
        """A set of the same particles whose stored columns ``names`` are read once now and then held in memory.

        Each held column is read over ``rows`` (a :class:`~snapcheck.io.rows.Rows`; None: every
        row) once, checked as every read is (:class:`~snapcheck.io.rows.HeldReader`); the sets
        :meth:`select_rows` makes of it take those columns at rows among ``rows`` from memory, the
        same values bit for bit, and read everything else from the files. ``held_bytes`` of the
        result says what it holds; ``release_held()`` drops it. Pass it to :meth:`Snapshot.view`
        (``particle_sets={name: set}``) for code that reads through a snapshot. ``values``: the
        columns at ``rows`` already read and checked by another process (:meth:`held_part`), taken
        instead of read.

        Raises
        ------
        InvalidParameterError
            A set that is not read from the files (a subset), or a name that is not a stored column.
        """
        if self._loader is None or self._parent is not None or self._ranges is not None or self._mask is not None:
            raise InvalidParameterError("holding", self.name, "needs a whole set read from the files")
        missing = [n for n in names if n not in self._specs]
        if missing:
            raise InvalidParameterError("names", missing, f"not stored columns of {self.name}")
        if rows is not None and not isinstance(rows, Rows):
            rows = Rows.from_ranges(rows)
        return ParticleSet(name=self.name, count=self._count, snapshot=self._snapshot, specs=self._specs,
                           derived=self.derived, field_names_=self.field_names,
                           loader=HeldReader(self._loader, names, rows, values))

    def _holders(self) -> list:
        """The :class:`~snapcheck.io.rows.HeldReader` layers of this set's reads, outermost first (a holding of a holding)."""
        out, loader = [], self._loader
        while isinstance(loader, HeldReader):
            out.append(loader)
            loader = loader.reader
        return out

    def held_part(self, rows, more=None) -> list:
        """[(the rows of ``rows`` one holding holds, {column: their values}), ...], a pair per holding that has some.

        For another process's :meth:`holding` (``values=``), one pair after the other: a Dask
        driver sends a chunk its own held rows' columns (the split cells' positions, every gas
        row's smoothing length), which the chunk then does not read again. [] if it holds none.
        ``more``: (column, other rows): the holdings of that column give those rows too (a chunk's
        ghost layer's positions, where its own smoothing lengths are all it reads of the rest).
        """
        out = []
        for layer in reversed(self._holders()):  # innermost first: the order they were made in
            if layer.held:
                kept, values = layer.part(_with_more(layer, rows, more))
                if len(kept):
                    out.append((kept, values))
        return out

    def held_part_bytes(self, rows, more=None) -> int:
        """Bytes of the arrays :meth:`held_part` of ``rows`` (and ``more``) makes (0 if this set holds none), without making them."""
        return int(sum(layer.part_bytes(_with_more(layer, rows, more)) for layer in self._holders() if layer.held))

    def row_bytes(self, names) -> int:
        """Bytes one particle's stored columns ``names`` take once read (8 per component: float64, 64-bit IDs)."""
        return int(sum(8 * int(np.prod(self._specs[n].shape, dtype=np.int64)) for n in names))

    @property
    def held_bytes(self) -> int:
        """Bytes of the columns this set's reads take from memory (:meth:`holding`, every layer; 0 for any other set)."""
        return int(sum(layer.nbytes for layer in self._holders()))

    def release_held(self, outermost: bool = False, innermost: bool = False) -> None:
        """Drop the columns :meth:`holding` keeps in memory (later reads go to the files); nothing for other sets.

        ``outermost``: only those of the last :meth:`holding` (the one that made this set), not
        those of the set it was made from; ``innermost``: only those of the first.
        """
        layers = self._holders()
        for layer in layers[:1] if outermost else layers[-1:] if innermost else layers:
            layer.release()

    def select_rows(self, rows, mask=None, columns: dict | None = None) -> "ParticleSet":
        """A lazy set of the particles at file ``rows`` that ``mask`` keeps (a region, a chunk of a chunked audit).

        Stored columns are read on first use over those rows only (checked as every read is);
        derived columns follow this snapshot's rules. Pass it to :meth:`Snapshot.view`
        (``particle_sets={name: set}``) to attach it to a new view; until then it belongs to this
        set's snapshot.

        Parameters
        ----------
        rows : Rows, list of (file_index, start, stop), or None
            Rows of the snapshot's files (None: every row).
        mask : numpy.ndarray of bool, optional
            Over the rows of ``rows``, in order (None: keep every row).
        columns : dict of str to unyt_array, optional
            Columns of the kept particles already read (e.g. their coordinates), cached in the new set.
        """
        if rows is None:
            rows = Rows.every(self._loader.counts)
        elif not isinstance(rows, Rows):
            rows = Rows.from_ranges(rows)
        count = len(rows) if mask is None else int(np.count_nonzero(mask))
        ps = ParticleSet(name=self.name, count=count, snapshot=self._snapshot, specs=self._specs,
                         derived=self.derived, field_names_=self.field_names, loader=self._loader,
                         ranges=rows, mask=mask)
        ps._cache.update(columns or {})
        return ps


def _with_more(layer, rows, more):
    """``rows``, and ``more``'s rows where ``layer`` holds ``more``'s column (:meth:`ParticleSet.held_part`)."""
    if more is None or more[0] not in layer.held or not len(more[1]):
        return rows
    return rows + more[1]


def _interp_birth_times(cosmology, a: np.ndarray) -> np.ndarray:
    """Cosmic time (Myr) at scale factors ``a`` by interpolation on a log-spaced grid."""
    a = np.asarray(a, dtype=np.float64)
    good = a > 0
    out = np.full(a.shape, np.nan)
    if not good.any():
        return out
    lo, hi = float(a[good].min()), float(a[good].max())
    grid = np.geomspace(max(lo * 0.999, 1e-6), max(hi * 1.001, lo * 1.001 + 1e-9), 512)
    ages = cosmology.age(1.0 / grid - 1.0).to("Myr").value
    out[good] = np.interp(np.log(a[good]), np.log(grid), ages)
    return out


class Snapshot:
    """A simulation snapshot opened by :func:`snapcheck.open`.

    Attributes are read from the file's metadata when it is opened; particle columns only when
    first used (``snap.gas.coordinates``). See docs/formats.md for what each code provides.

    Parameters
    ----------
    metadata : SnapshotMetadata
        What a reader returned.
    resolution_overrides : dict, optional
        Resolution values that replace (or fill in) those of the file: ``particle_mass``,
        ``softening``, ``h_min`` (unyt quantities), ``h_min_ratio``, ``eta``, ``kernel``,
        ``softening_mode``.
    override_source : str
        The source recorded for overridden values.
    """

    def __init__(self, metadata: SnapshotMetadata, resolution_overrides: dict | None = None,
                 override_source: str = "user override"):
        self.metadata = metadata
        self._overrides = dict(resolution_overrides or {})
        self._override_source = override_source
        unknown = set(self._overrides) - _RESOLUTION_KEYS
        if unknown:
            raise InvalidParameterError("resolution_overrides", sorted(unknown), "unknown resolution field(s)")
        if {"eta", "neighbours"} <= set(self._overrides):
            raise InvalidParameterError("resolution_overrides", ["eta", "neighbours"],
                                        "give eta or neighbours, not both (each fixes the other for a kernel)")
        n = self._overrides.get("neighbours")
        if n is not None and not (isinstance(n, (int, float)) and not isinstance(n, bool) and 1.0 < float(n) <= 1e4):
            raise InvalidParameterError("neighbours", n, "a neighbour number must lie in (1, 1e4]")
        self._sets: dict[str, ParticleSet] = {}
        self._view_sets: dict[str, ParticleSet] = {}  # the particle sets a view was built with
        self._root: Snapshot = self
        self.region_info: dict | None = None
        """For a region view: ``centre``, ``radius``, ``box`` and ``rows_read`` per type; else None."""

    def __reduce__(self):
        # the file's description and the overrides: a worker reads its own rows (no cached columns travel)
        return Snapshot, (self.metadata, self._overrides, self._override_source)

    def view(self, *, resolution_overrides: dict | None = None, source: str | None = None,
             particle_sets: dict | None = None, region_info: dict | None = None) -> "Snapshot":
        """A new Snapshot of the same file that shares this one's metadata (the one way to derive one).

        The view's resolution is computed from the whole snapshot (a region's median gas mass is
        the full snapshot's), with the view's overrides.

        Parameters
        ----------
        resolution_overrides : dict, optional
            Replace the overrides (default: keep this snapshot's).
        source : str, optional
            Source recorded for the overrides (default: this snapshot's).
        particle_sets : dict, optional
            Name -> ParticleSet built for the view (:meth:`ParticleSet.select_rows`), attached to
            the view; None shares this snapshot's sets (loaded columns are not read again).
        region_info : dict, optional
            What selected the particles (kept as :attr:`region_info`); default: this snapshot's.

        Returns
        -------
        Snapshot
        """
        overrides = self._overrides if resolution_overrides is None else resolution_overrides
        out = Snapshot(self.metadata, overrides, source or self._override_source)
        out._root = self._root
        if particle_sets is None and out._column_kernel() != self._column_kernel():
            out._sets = {}  # derived h = support / gamma_k (or the reverse) follows the new kernel: fresh sets
        elif particle_sets is None:
            out._sets = self._sets
            out._view_sets = self._view_sets
        else:
            out._sets = dict(particle_sets)
            out._view_sets = {**self._view_sets, **particle_sets}
            for ps in out._sets.values():
                ps._snapshot = out
        out.region_info = self.region_info if region_info is None else region_info
        return out

    # -- metadata --------------------------------------------------------------------------------
    filename = property(lambda self: self.metadata.filename, doc="The path that was opened (str).")
    files = property(lambda self: list(self.metadata.files), doc="Every file of the snapshot, in order.")
    code = property(lambda self: self.metadata.code, doc='"SWIFT", "Gadget-2", "Gadget-4", "EAGLE", "GIZMO" or "Arepo".')
    time = property(lambda self: unyt_quantity(self.metadata.time_Myr, "Myr"),
                    doc="Simulation time (cosmic time in cosmological runs), unyt Myr.")
    redshift = property(lambda self: self.metadata.redshift, doc="Redshift (float) in cosmological runs, else None.")
    scale_factor = property(lambda self: self.metadata.scale_factor, doc="Scale factor a (1.0 when not cosmological).")
    little_h = property(lambda self: self.metadata.little_h, doc="Hubble parameter h the file's units use, or None.")
    boxsize = property(lambda self: None if self.metadata.boxsize_kpc is None else
                       unyt_array(np.asarray(self.metadata.boxsize_kpc, dtype=np.float64), "kpc"),
                       doc="Box side lengths, unyt_array (3,), physical kpc, or None.")
    periodic = property(lambda self: self.metadata.periodic, doc="Whether the box is periodic.")
    cosmology = property(lambda self: None if self.metadata.cosmology is None else self.metadata.cosmology.build(),
                         doc="An astropy cosmology, or None (built from the file's parameters on first use).")
    units = property(lambda self: dict(self.metadata.units), doc="The file's unit system (CGS factors and source).")
    kernel = property(lambda self: self.metadata.kernel, doc="SPH kernel name as in snapcheck.sph.kernels, or None.")
    eta = property(lambda self: self.metadata.eta, doc="eta_res from the file, or None.")
    hydrogen_mass_fraction = property(lambda self: self.metadata.hydrogen_mass_fraction,
                                      doc="The snapshot's one hydrogen mass fraction (float), for its temperatures "
                                      "and n_H: the file's, else its code's own convention; see "
                                      ":attr:`hydrogen_mass_fraction_source`.")
    hydrogen_mass_fraction_source = property(
        lambda self: self.metadata.sources["hydrogen_mass_fraction"],
        doc="Where :attr:`hydrogen_mass_fraction` comes from (a file attribute or the code's convention).")
    hydro_method = property(lambda self: self.metadata.derivations.get("hydro_method", "sph"),
                            doc='"sph", "meshless" (GIZMO MFM/MFV) or "moving_mesh" (AREPO): how the gas density is '
                            "estimated; a moving mesh has no smoothing length and is not recomputed.")
    parameters = property(lambda self: self.metadata.parameters,
                          doc="Run-time parameters as the file stores them (read-only mapping).")
    hydro_scheme = property(lambda self: self.metadata.hydro_scheme,
                            doc="SWIFT /HydroScheme attributes ({} for other codes; read-only mapping).")

    @property
    def particle_counts(self) -> dict:
        """Particle type name -> number of particles (all files; a view's own sets where it has them)."""
        own = self._view_sets
        return {name: len(own[name]) if name in own else info.count
                for name, info in self.metadata.particle_types.items()}

    @property
    def particle_types(self) -> tuple:
        """Names of the particle types present."""
        return tuple(self.metadata.particle_types)

    def __repr__(self) -> str:
        counts = ", ".join(f"{k}={v}" for k, v in self.particle_counts.items())
        return f"<Snapshot {os.path.basename(self.filename)} ({self.code}, t = {self.metadata.time_Myr:.4g} Myr; {counts})>"

    def _type_info(self, name: str) -> ParticleTypeInfo:
        info = self.metadata.particle_types.get(name)
        if info is None:
            group = self.group_of(name)
            raise ColumnNotFoundError(self.filename, "/", group or f"({name})",
                                      hint=f"this snapshot has no particles of type {name!r} "
                                      f"(types present: {', '.join(self.particle_types) or 'none'})")
        return info

    def group_of(self, name: str) -> str | None:
        """The HDF5 group (``"PartType3"``) of particle type ``name`` in this code's layout, or None."""
        info = self.metadata.particle_types.get(name)
        if info is not None:
            return info.group
        table = PART_TYPE_NAMES["SWIFT" if self.metadata.code == "SWIFT" else "Gadget"]
        return next((f"PartType{i}" for i, n in table.items() if n == name), None)

    # -- particle sets ---------------------------------------------------------------------------
    def _particle_set(self, name: str) -> ParticleSet:
        if name in self._sets:
            return self._sets[name]
        info = self._type_info(name)
        specs = dict(info.fields)
        derived = self._derivations(info, specs)
        names = sorted(set(specs) | set(derived))
        ps = ParticleSet(name=name, count=info.count, snapshot=self, specs=specs, derived=derived,
                         field_names_=names, loader=RowReader(self.metadata.files, info))
        self._sets[name] = ps
        return ps

    gas = property(lambda self: self._particle_set("gas"), doc="Gas particles (PartType0), a lazy ParticleSet.")
    stars = property(lambda self: self._particle_set("stars"), doc="Star particles (PartType4).")
    dark_matter = property(lambda self: self._particle_set("dark_matter"), doc="Dark matter (PartType1).")
    black_holes = property(lambda self: self._particle_set("black_holes"), doc="Black holes (PartType5).")

    def __getitem__(self, name: str) -> ParticleSet:
        """The ParticleSet of any type by name (``snap["sinks"]``)."""
        return self._particle_set(name)

    # -- derived columns ---------------------------------------------------------------------------
    def _x_h_description(self, specs) -> tuple[str, str | None]:
        for candidate in ("smoothed_element_abundance_hydrogen", "element_abundance_hydrogen"):
            if candidate in specs:
                return f"from column {candidate}", candidate
        if "element_mass_fractions" in specs and specs["element_mass_fractions"].shape:
            return "from column element_mass_fractions[:, 0] (hydrogen)", "element_mass_fractions"
        if self.metadata.code == "GIZMO" and "metallicities" in specs and specs["metallicities"].shape \
                and specs["metallicities"].shape[0] >= 2:
            return "X_H = 1 - Z - Y from column metallicities[:, 0] (Z) and [:, 1] (He), GIZMO layout", "metallicities"
        return f"X_H = {self.metadata.hydrogen_mass_fraction:g} ({self.hydrogen_mass_fraction_source})", None

    def _derivations(self, info: ParticleTypeInfo, specs: dict) -> dict:
        md = self.metadata
        out = {}
        kernel = self._column_kernel()
        gamma = get_kernel(kernel).gamma_k if kernel else None
        if "masses" not in specs and info.mass_table:
            out["masses"] = f"Header/MassTable = {info.mass_table:.6g} Msun for every particle"
        if info.name == "gas":
            if gamma is not None:
                if "smoothing_lengths" in specs and "kernel_support" not in specs:
                    out["kernel_support"] = f"gamma_k x smoothing_lengths (gamma_k = {gamma:.6f}, {kernel})"
                elif "kernel_support" in specs and "smoothing_lengths" not in specs:
                    out["smoothing_lengths"] = (f"SmoothingLength (the kernel support) / gamma_k "
                                                f"(gamma_k = {gamma:.6f}, {kernel})")
                elif md.code == "Arepo" and "densities" in specs and ("masses" in specs or "masses" in out):
                    out["kernel_support"] = ("Arepo has no smoothing length: radius of the sphere of the cell's "
                                             "volume, (3 m / (4 pi rho))^(1/3)")
                    out["smoothing_lengths"] = f"kernel_support / gamma_k (gamma_k = {gamma:.6f}, {kernel})"
            if "temperatures" not in specs:
                mu_text = self.mu_description("electron_abundances" in specs)
                iso = md.derivations.get("isothermal_specific_energy")
                if iso is not None:
                    out["temperatures"] = (f"isothermal equation of state: constant T from {iso[1]} "
                                           f"= {iso[0]:.6g} (km/s)^2, gamma = 5/3; {mu_text}; "
                                           "InternalEnergies is not used")
                elif "internal_energies" in specs:
                    if md.derivations.get("isothermal_eqs"):
                        out["temperatures"] = f"isothermal (Config ISOTHERM_EQS): T = mu m_p u / k_B; {mu_text}"
                    else:
                        g = md.derivations.get("adiabatic_index") or 5.0 / 3.0
                        out["temperatures"] = (f"from internal_energies: T = (gamma - 1) mu m_p u / k_B, "
                                               f"gamma = {g:.4g}; {mu_text}")
            if "densities" in specs and "nH" not in specs:
                out["nH"] = "X_H rho / m_H, " + self._x_h_description(specs)[0]
        if "birth_scale_factors" in specs and "birth_times" not in specs and md.cosmology is not None:
            out["birth_times"] = "cosmic time at birth_scale_factors from the file's cosmology"
        return out

    def _column_kernel(self) -> str | None:
        """The kernel that turns a stored support into SWIFT's h and back: the overridden one, else the file's."""
        return self._overrides.get("kernel") or self.metadata.kernel

    def _derive(self, ps: ParticleSet, name: str) -> unyt_array:
        md = self.metadata
        if name not in ps.derived:
            return ps.__getattr__(name)
        info = self._type_info(ps.name)
        if name == "masses":
            return unyt_array(np.full(len(ps), info.mass_table, dtype=np.float64), "Msun")
        kernel = self._column_kernel()
        gamma = get_kernel(kernel).gamma_k if kernel else None
        if name == "kernel_support":
            if "smoothing_lengths" in ps._specs:
                h = ps._get("smoothing_lengths")
                return unyt_array(h.d * gamma, h.units)
            m = ps._get("masses").to_value("Msun")
            rho = ps._get("densities").to_value("Msun/kpc**3")
            with np.errstate(divide="ignore", invalid="ignore"):  # empty cells (rho = 0) get inf, not a warning
                radius = np.cbrt(3.0 * m / (4.0 * math.pi * rho))
            return unyt_array(radius, "kpc")
        if name == "smoothing_lengths":
            H = ps._get("kernel_support")
            return unyt_array(H.d / gamma, H.units)
        if name == "temperatures":
            return unyt_array(self._temperatures(ps), "K")
        if name == "nH":
            rho = ps._get("densities").to_value("g/cm**3")
            x = self._hydrogen_fraction(ps)
            return unyt_array(x * rho / M_H_G, "cm**-3")
        if name == "birth_times":
            return unyt_array(_interp_birth_times(md.cosmology.build(), ps._get("birth_scale_factors").d), "Myr")
        raise FieldNotFoundError(self.filename, "/", name)  # pragma: no cover

    def mu_description(self, electron_abundances: bool = False) -> str:
        """Which mean molecular weight a temperature from internal energy uses, and its source.

        SWIFT: its neutral / ionised mu and temperature regimes (``src/hydro_properties.c``,
        ``cooling_get_temperature``); Gadget family: from ``ElectronAbundance`` when present,
        else neutral (GADGET-4 ``src/cooling_sfr/cooling.cc``). See :mod:`snapcheck.io.mu`.
        """
        return self.metadata.derivations["mu"].description(electron_abundances)

    def _temperatures(self, ps: ParticleSet) -> np.ndarray:
        md = self.metadata
        mu = md.derivations["mu"]
        iso = md.derivations.get("isothermal_specific_energy")
        if iso is not None:
            return mu.temperatures(np.full(len(ps), float(convert(iso[0], "km**2/s**2", "cm**2/s**2"))))
        u = ps._get("internal_energies").to_value("cm**2/s**2")
        n_e, x_h = None, None
        if mu.per_particle:
            if "electron_abundances" in ps._specs:
                n_e = ps._get("electron_abundances").d
            x_h = self._hydrogen_fraction(ps)
        gamma = md.derivations.get("adiabatic_index") or 5.0 / 3.0
        return mu.temperatures(u, gamma=gamma, isothermal=bool(md.derivations.get("isothermal_eqs")),
                               electron_abundances=n_e, x_h=x_h)

    def _hydrogen_fraction(self, ps: ParticleSet):
        _, column = self._x_h_description(ps._specs)
        if column == "element_mass_fractions":
            return ps._get(column).d[:, 0]
        if column == "metallicities":
            z = ps._get(column).d
            return 1.0 - z[:, 0] - z[:, 1]
        if column is not None:
            return ps._get(column).d
        return float(self.metadata.hydrogen_mass_fraction)

    # -- resolution ---------------------------------------------------------------------------------
    @property
    def resolution_parameters(self) -> dict:
        """Resolution field -> (value or None, source), after overrides; nothing is computed from data.

        Particle mass, softening and h_min are unyt quantities (or None, or the strings ``"median"``
        and ``"clamp"``: the data decides).
        """
        return {k: (_as_quantity(k, v), s) for k, (v, s) in self._parameters().items()}

    def _parameters(self) -> dict:
        """:attr:`resolution_parameters` with the file's numbers as they are stored (Msun, pc), without unyt."""
        out = {k: (_Internal(v) if k in _QUANTITY_UNITS and isinstance(v, float) else v, s)
               for k, (v, s) in self.metadata.resolution_inputs.items()}
        for key, value in self._overrides.items():
            out[key] = (value, self._override_source)
            if key == "h_min":
                out["h_min_ratio"] = (None, "h_min given")
            if key == "h_min_ratio":
                out["h_min"] = (None, "from h_min_ratio")
        return out

    def resolved_parameters(self, quantities: bool = True) -> dict:
        """:attr:`resolution_parameters` with what the data decides filled in (no softening needed).

        The median gas mass, the run's own clamp (h_min), and the neighbour number, eta and kernel
        of :attr:`density_definition`: what ``info`` shows when the resolution is incomplete.
        With ``quantities=False`` the particle mass, softening and h_min the file or the data
        gives are plain floats in Msun and pc (overrides as given).
        """
        out = dict(self._parameters())
        mass = out.get("particle_mass", (None, ""))
        if mass[0] == "median" and "gas" in self.metadata.particle_types and len(self._root.gas):
            out["particle_mass"] = (_Internal(self._root._median_gas_mass()[0]), mass[1])
        try:
            dd = self.density_definition
        except MissingResolutionError as exc:
            out["kernel"] = (None, str(exc))
        else:
            out["kernel"] = (dd.kernel, dd.sources["kernel"])
            out["eta"] = (dd.eta, dd.sources["eta"])
            out["neighbours"] = (dd.n_ngb, dd.sources["neighbours"])
            out["h_min"] = self._h_min_parameter(out, dd)
        return {k: (_as_quantity(k, v), s) for k, (v, s) in out.items()} if quantities else out

    @cached_property
    def resolution(self):
        """The run's resolution parameters as a :class:`snapcheck.criteria.Resolution`.

        Particle mass: the file's initial/MassTable gas mass, else the median of the gas masses;
        softening: Plummer-equivalent, physical, the value in effect at this output where the file
        records it (SWIFT ``Softenings``; else the run's own h_min clamp), else the rule with the
        header's scale factor; h_min in SWIFT's h convention. Every value records its source.
        A view (region, overridden resolution) uses the whole snapshot's data.

        Raises
        ------
        MissingResolutionError
            The particle mass or softening is neither in the file nor overridden.
        CorruptDataError
            A value from the file that no simulation has (an infinite particle mass, a softening
            above 1e10 pc).
        """
        try:
            res = self._resolution_of_parameters()
        except InvalidParameterError as err:
            if err.name in self._overrides or err.name not in self._parameters():
                raise
            raise CorruptDataError(self.filename, f"{err.name} from {self._parameters()[err.name][1]}: "
                                   f"{err.problem}") from None
        self._check_plausible(res)
        return res

    def _check_plausible(self, res) -> None:
        """Refuse resolution values from the file beyond any simulation (damaged attributes or units)."""
        top_mass, top_length = PLAUSIBLE_RANGES["mass"], PLAUSIBLE_RANGES["length"]
        # the Resolution's numbers are in Msun and pc, the units of PLAUSIBLE_RANGES' mass and length
        bounds = {"particle_mass": (res.particle_mass_Msun, top_mass[2], top_mass[1]),
                  "softening": (res.softening_pc, top_length[2], top_length[1]),
                  "h_min": (res.h_min_pc, top_length[2], top_length[1])}
        for key, (value, unit, top) in bounds.items():
            if key in self._overrides or value is None:
                continue
            if not value <= top:
                raise CorruptDataError(self.filename, f"{key} = {format_number(value, unit=unit)} "
                                       f"from {res.sources.get(key, 'the file')}: beyond any simulation "
                                       f"(> {format_number(top, 1, unit)})")
        if "eta" not in self._overrides and not 0.0 < res.eta <= 10.0:
            raise CorruptDataError(self.filename, f"eta = {res.eta:g} from {res.sources.get('eta', 'the file')}: "
                                   "a resolution parameter must lie in (0, 10]")

    def _resolution_of_parameters(self):
        params = self._parameters()
        sources = {}
        mass, sources["particle_mass"] = params.get("particle_mass", (None, ""))
        if isinstance(mass, str) and mass == "median":
            median, (p1, p99) = self._root._median_gas_mass()
            mass = _Internal(median)
            if self.hydro_method == "moving_mesh" and p1 is not None:
                sources["particle_mass"] += (f"; the cell masses span p1-p99 {format_number(float(p1), 3)}-"
                                             f"{format_number(float(p99), 3, 'Msun')}")
        eps, sources["softening"] = params.get("softening", (None, ""))
        for key, value, flag in (("particle_mass", mass, "--particle-mass 1e5Msun"),
                                 ("softening", eps, "--softening 250pc")):
            if value is None:
                raise MissingResolutionError(key, f"{self.filename}: {params[key][1]}; pass {flag} "
                                             f"(or resolution_overrides={{'{key}': ...}})")
        kw = {}
        dd = self.density_definition
        kw["eta"], kw["kernel"] = dd.eta, dd.kernel
        sources["eta"], sources["kernel"] = dd.sources["eta"], dd.sources["kernel"]
        value, src = params.get("softening_mode", (None, ""))
        if value is not None:
            kw["softening_mode"] = value
        sources["softening_mode"] = src if value is not None else (f"default ({src})" if src else "default")
        h_min, h_src = self._h_min_parameter(params, dd)
        ratio, r_src = params.get("h_min_ratio", (None, ""))
        if h_min is None and ratio is not None:
            note = self.metadata.derivations.get("h_min_note") if "softening" not in self._overrides else None
            sources["h_min"] = f"{r_src} = {float(ratio):g}: h_min = ratio x 3 eps / gamma_k" + (f", {note}" if note else "")
            try:
                res = Resolution.from_h_min_ratio(mass, eps, float(ratio), sources=sources, **kw)
            except InvalidParameterError as err:
                if {"softening", "h_min_ratio"} & set(self._overrides):
                    raise
                # a ratio the file holds (e.g. 1e308) that gives no usable h_min with the file's softening
                raise CorruptDataError(self.filename, f"{r_src} = {float(ratio):g} gives an unusable h_min "
                                       f"({err.problem}; softening from {sources['softening']})") from None
            if self.metadata.derivations.get("h_min_from_clamp") and not {"softening", "h_min_ratio"} & set(self._overrides):
                res = self._h_min_from_clamp(res, float(ratio))
            return res
        sources["h_min"] = h_src if h_min is not None else f"unknown: {h_src or r_src}"
        return Resolution(mass, eps, h_min=h_min, sources=sources, **kw)

    def _median_gas_mass(self) -> tuple:
        """(median, (p1, p99)) of the gas masses [Msun], cached; read without caching the column when not loaded.

        (p1, p99) is (None, None) without gas particles.
        """
        cache = self.__dict__.setdefault("_data_cache", {})
        if "median_mass" not in cache:
            gas = self.gas
            masses = gas.values("masses", "Msun")
            percentiles = tuple(float(v) for v in np.percentile(masses, [1, 99])) if masses.size else (None, None)
            cache["median_mass"] = (float(np.median(masses)), percentiles)
        return cache["median_mass"]

    def _h_min_parameter(self, params: dict, dd: DensityDefinition) -> tuple:
        """(h_min or None, source): the file's, the run's own clamp in the data, or unknown.

        A minimum the code sets on the kernel support (Gadget-2, GIZMO) is converted to SWIFT's h
        with the kernel in use, so an overridden kernel keeps the support where the run put it.
        """
        h_min, h_src = params.get("h_min", (None, ""))
        derivations = self.metadata.derivations
        if "h_min" in self._overrides:
            return h_min, h_src
        gamma_k = get_kernel(dd.kernel).gamma_k
        if isinstance(h_min, str) and h_min == "clamp":
            found = self._root._support_clamp()
            if found is None:
                return None, f"{h_src}; {self._root._no_clamp_text()}"
            text = found.describe(unit=" pc")
            force = derivations.get("gas_force_support_pc")
            if force:
                text += (f"; that is {found.support / force:.4g} x the gas gravity kernel support "
                         f"(Header/Fixed_ForceSoftening_Keplerian_Kernel_Extent[0]): MinGasHsmlFractional "
                         f"{found.support / force:.4g}")
            return _Internal(found.support / gamma_k), f"{text}; h_min = support / gamma_k"
        support = derivations.get("h_min_support_pc")
        if support is not None and "kernel" in self._overrides:
            return _Internal(support / gamma_k), f"{h_src} (support {support:.6g} pc / gamma_k of {dd.kernel})"
        return h_min, h_src

    # -- what the data shows when the metadata does not say (Gadget-2, GIZMO) ----------------------
    def _support_columns(self):
        """(stored kernel supports [pc], densities [Msun/pc^3], masses [Msun]) of the gas, cached on the root."""
        cache = self.__dict__.setdefault("_data_cache", {})
        if "columns" not in cache:
            gas = self.gas
            cache["columns"] = (gas.values("kernel_support", "pc"), gas.values("densities", "Msun/pc**3"),
                                gas.values("masses", "Msun"))
        return cache["columns"]

    def _support_clamp(self):
        """The run's own clamp on the kernel support in the data (:func:`snapcheck.io.clamp.find_support_clamp`)."""
        cache = self.__dict__.setdefault("_data_cache", {})
        if "clamp" not in cache:
            if not self._has_support_columns():
                cache["clamp"] = None
            else:
                n_file = self.metadata.resolution_inputs.get("neighbours", (None, ""))[0]
                target = float(n_file) if isinstance(n_file, (int, float)) else None
                cache["clamp"] = clamp.find_support_clamp(*self._support_columns(), target)
        return cache["clamp"]

    def _no_clamp_text(self) -> str:
        if not self._has_support_columns():
            return "no SmoothingLength and Density in the file to look for a clamp in"
        H = self._support_columns()[0]
        low = float(H.min())
        return (f"no clamp visible in the data (smallest SmoothingLength {low:.6g} pc, held by "
                f"{int(np.count_nonzero(H == low))} particle(s))")

    def _has_support_columns(self) -> bool:
        info = self.metadata.particle_types.get("gas")
        return info is not None and info.count > 0 and {"kernel_support", "densities", "masses"} <= set(
            self.gas.field_names)

    def _estimate_neighbours(self) -> tuple:
        """(N_ngb, source) from the stored supports and densities, for codes that do not record it."""
        root = self._root
        cache = root.__dict__.setdefault("_data_cache", {})
        if "neighbours" not in cache:
            if not root._has_support_columns():
                cache["neighbours"] = (None, "no SmoothingLength and Density in the file")
            else:
                cache["neighbours"] = clamp.estimate_neighbours(*root._support_columns(), root._support_clamp())
        return cache["neighbours"]

    @cached_property
    def density_definition(self) -> DensityDefinition:
        """Kernel, N_ngb, eta and neighbour counting of this snapshot's density estimate, after overrides.

        The one source for the resolution's kernel and eta and for every density solve
        (:func:`snapcheck.sph.recompute_density`); see :mod:`snapcheck.io.density_definition`.
        A Gadget-2 or GIZMO file without its neighbour number gets it from the data
        (:func:`snapcheck.io.clamp.estimate_neighbours`), which reads the gas supports and densities.

        Raises
        ------
        MissingResolutionError
            A kernel snapcheck does not implement (GIZMO's M5 quartic, ...): pass ``kernel=``.
        """
        params = self._parameters()
        return resolve_density_definition(params, set(self._overrides), self.metadata.code, self.metadata.derivations,
                                          estimate=self._estimate_neighbours, filename=self.filename,
                                          definition_source=self.metadata.sources.get("neighbour_definition", ""))

    @cached_property
    def softening_in_effect(self) -> dict | None:
        """The gas softening in effect at this output where it varies per particle (adaptive softening).

        AREPO with ``ADAPTIVE_HYDRO_SOFTENING``: each cell's table entry (:func:`snapcheck.io.arepo.
        adaptive_softening`); SWIFT with adaptive softening: the per-particle ``Softenings`` when
        written, else the kernel support / 3 within the run's limits. ``resolution.softening`` is
        then only the floor.

        Returns
        -------
        dict or None
            ``min_pc``, ``median_pc``, ``max_pc`` (Plummer-equivalent, physical), ``count`` and
            ``source``; None when the softening is one constant (``resolution.softening``).
        """
        table = self.metadata.derivations.get("adaptive_softening")
        if table is None or "gas" not in self.metadata.particle_types or not len(self._root.gas):
            return None
        gas = self._root.gas
        if table.get("kind") == "swift":
            if "softenings" in gas.field_names and "softenings" not in gas.derived:
                eps = gas.softenings.to_value("pc")
                src = "PartType0/Softenings (SWIFT's per-particle Plummer-equivalent softening)"
            else:
                eps = np.clip(gas.kernel_support.to_value("pc") / 3.0, table["min_pc"], table["max_pc"])
                src = ("kernel support / 3 within Gravity:min/max_adaptive_softening (SWIFT adaptive_softening.h "
                       "gravity_update_softening; Wendland C2 gravity support = 3 eps)")
        else:
            c2pc = float(table["comoving_to_pc"])
            eps = arepo.adaptive_softening(gas.kernel_support.to_value("pc") / c2pc, table) * c2pc
            src = ("MinimumComovingHydroSoftening x AdaptiveHydroSofteningSpacing^k per cell, the entry nearest "
                   "GasSoftFactor x cell radius / 2.8 (AREPO grav_softening.c L106-L117)")
        eps = np.asarray(eps, dtype=np.float64)
        return {"min_pc": float(eps.min()), "median_pc": float(np.median(eps)), "max_pc": float(eps.max()),
                "count": int(eps.size), "source": src}

    def _h_min_from_clamp(self, rule, ratio: float):
        """SWIFT without ``Softenings``: h_min (and eps) from the run's own clamp when particles sit at it."""
        gas = self._root.gas
        if "smoothing_lengths" not in gas._specs or len(gas) == 0 or not rule.h_min_pc > 0:
            return rule
        h_min = float(np.min(gas.smoothing_lengths.to_value("pc")))
        rule_pc = rule.h_min_pc
        if abs(h_min / rule_pc - 1.0) > H_MIN_CLAMP_RTOL:
            return rule
        eps = _Internal(h_min * rule.gamma_k / (3.0 * ratio))
        text = (f"in effect at this output, from the run's own clamp: minimum PartType0/SmoothingLengths = "
                f"{h_min:.6g} pc (particles sit at it); header-a rule gives {rule_pc:.6g} pc")
        return rule.replace(h_min=_Internal(h_min), softening=eps,
                            sources={"h_min": text, "softening": f"h_min x gamma_k / (3 h_min_ratio), {text}"})

    def with_resolution(self, source: str = "user override", **overrides) -> "Snapshot":
        """A Snapshot of the same file with some resolution values replaced (see :meth:`view`).

        Loaded columns are shared with this snapshot (nothing is read again).

        Parameters
        ----------
        source : str
            Where the new values come from (``"command line"``).
        **overrides
            ``particle_mass``, ``softening``, ``h_min`` (unyt quantities), ``h_min_ratio``,
            ``eta``, ``kernel``, ``softening_mode``.
        """
        return self.view(resolution_overrides={**self._overrides, **overrides}, source=source)

    # -- spatial selection --------------------------------------------------------------------------
    def region(self, centre=None, radius=None, *, box=None) -> "Snapshot":
        """A Snapshot-like view holding only the particles in a sphere or a box.

        SWIFT snapshots carry a top-level cell table (``/Cells``, :mod:`snapcheck.io.cells`): only
        cells whose particle bounding boxes overlap the region are read, then particles are
        masked exactly. Other files are read whole and masked. Periodic boxes use the minimum
        image.

        Parameters
        ----------
        centre : unyt_array, shape (3,), length, or a :class:`snapcheck.geometry.Region`
        radius : unyt_quantity, length
        box : tuple of two unyt_array, shape (3,), length, optional
            ``(lower, upper)`` corners instead of a sphere.

        Returns
        -------
        Snapshot
            Its particle sets hold the selected particles (``particle_counts`` counts them); its
            resolution is the full snapshot's.
        """
        region = centre if isinstance(centre, Region) else make_region(centre, radius, box)
        box_pc = self.box_pc
        cells = self.cells
        info_out = {"centre": centre, "radius": radius, "box": box, "region": region, "rows_read": {}}
        sets = {}
        for name, info in self.metadata.particle_types.items():
            if info.count == 0 or "coordinates" not in info.fields:
                continue
            full = self[name]
            table = None if cells is None else cells.types.get(name)
            rows = None
            if table is not None:
                near = np.flatnonzero((table.counts > 0) & region.overlaps(table.lo, table.hi, box_pc))
                rows = Rows.from_ranges(table.ranges(near))
            coords = full.read_rows("coordinates", rows)
            x_pc = coords * (1000.0 if full.units_of("coordinates") == "kpc" else float(convert(1.0, full.units_of("coordinates"), "pc")))
            if table is not None:
                check_rows_in_cells(self.metadata.files[0], info.group, table, cells.centres, near, x_pc, box_pc,
                                    whole_table=lambda name=name: self.check_cells(name))
            mask = region.contains(x_pc, box_pc)
            info_out["rows_read"][name] = len(coords)
            sets[name] = full.select_rows(rows, mask, {"coordinates": unyt_array(coords[mask],
                                                                               full.units_of("coordinates"))})
        return self.view(particle_sets=sets, region_info=info_out)

    @property
    def box_pc(self):
        """Periodic box sides [physical pc] as a float64 array (3,), or None for open boundaries."""
        if not self.periodic or self.metadata.boxsize_kpc is None:
            return None
        return np.asarray(convert(np.asarray(self.metadata.boxsize_kpc, dtype=np.float64), "kpc", "pc")) * np.ones(3)

    def check_cells(self, name: str) -> None:
        """Refuse a SWIFT cell table that assigns rows of type ``name`` to the wrong cells (no-op without one).

        Compares every particle's position with SWIFT's bounds of its cell, as every chunked read
        does, so an in-memory audit refuses exactly the files a chunked one refuses. Uses the
        positions already in memory, or reads them in slices.

        Raises
        ------
        CorruptDataError
            Naming ``/Cells/OffsetsInFile``, with how many of the type's particles lie outside.
        """
        cells = self.cells
        table = None if cells is None else cells.types.get(name)
        if table is None or not table.bounds_are_particles:
            return
        ps = self[name]
        of = table.cells_of_rows(np.arange(cells.ncells))
        if ps.is_loaded("coordinates"):
            n_out, first = rows_outside(table, cells.centres, of, ps.coordinates.to_value("pc"), self.box_pc)
        else:
            n_out, first, start = 0, None, 0
            for f, n in enumerate(ps.counts_per_file):
                for a, b in iter_slices(n):
                    x = ps.read_rows("coordinates", [(f, a, b)]) * float(convert(1.0, ps.units_of("coordinates"), "pc"))
                    k, c = rows_outside(table, cells.centres, of[start + a:start + b], x, self.box_pc)
                    n_out, first = n_out + k, first if first is not None else c
                start += n
        if n_out:
            raise CorruptDataError(self.metadata.files[0], outside_message(self._type_info(name).group, n_out, len(ps),
                                                                           first))

    @property
    def cells(self):
        """SWIFT's top-level cell table (:class:`snapcheck.io.cells.SwiftCells`, pc), validated; None for other files.

        Read once per opened snapshot (its views share it).
        """
        root = self._root
        if not hasattr(root, "_cells"):
            root._cells = read_cells(self.metadata)
        return root._cells
