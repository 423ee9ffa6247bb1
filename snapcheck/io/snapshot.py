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
from unyt import unyt_array, unyt_quantity

from ..errors import CorruptDataError, FieldNotFoundError, InvalidParameterError, MissingResolutionError
from ..sph.kernels import get_kernel
from ..units import MU, X_H, k_B, m_H
from ._hdf5 import open_file
from .metadata import FieldSpec, ParticleTypeInfo, SnapshotMetadata

__all__ = ["Snapshot", "ParticleSet", "ColumnNotFoundError"]

_M_H_G = float(m_H.to("g"))
_K_B_CGS = float(k_B.to("erg/K"))
_CM_PER_KPC = float(unyt_quantity(1.0, "kpc").to("cm"))
_G_PER_MSUN = float(unyt_quantity(1.0, "Msun").to("g"))


class _Loader:
    """Reads (rows of) one particle type's datasets from the snapshot files, scaled to physical units."""

    def __init__(self, metadata: SnapshotMetadata, ptype: ParticleTypeInfo):
        self.metadata = metadata
        self.ptype = ptype
        self.files = metadata.files
        self.counts = ptype.counts

    def read(self, spec: FieldSpec, ranges=None) -> np.ndarray:
        """Read ``spec``'s dataset over ``ranges`` ([(file_index, start, stop), ...]; None = all)."""
        if ranges is None:
            ranges = [(i, 0, n) for i, n in enumerate(self.counts) if n > 0]
        total = sum(stop - start for _, start, stop in ranges)
        dtype = np.float64 if spec.is_float else None
        out = None
        offset = 0
        by_file: dict[int, list] = {}
        for i, start, stop in ranges:
            by_file.setdefault(i, []).append((start, stop))
        for i in sorted(by_file):
            path = self.files[i]
            with open_file(path) as fh:
                group = fh.get(self.ptype.group)
                ds = None if group is None else group.get(spec.dataset)
                if ds is None:
                    raise FieldNotFoundError(path, f"/{self.ptype.group}", spec.dataset)
                if ds.shape[0] != self.counts[i]:
                    raise CorruptDataError(path, f"/{self.ptype.group}/{spec.dataset} has {ds.shape[0]} rows but "
                                           f"the header counts {self.counts[i]} particles")
                if out is None:
                    out = np.empty((total,) + ds.shape[1:], dtype=dtype or ds.dtype)
                for start, stop in by_file[i]:
                    n = stop - start
                    if n <= 0:
                        continue
                    try:
                        if start == 0 and stop == ds.shape[0] and n == total:
                            ds.read_direct(out)
                        else:
                            ds.read_direct(out, source_sel=np.s_[start:stop], dest_sel=np.s_[offset:offset + n])
                    except (OSError, RuntimeError) as exc:
                        raise CorruptDataError(path, f"cannot read /{self.ptype.group}/{spec.dataset} "
                                               f"({' '.join(str(exc).split())[:120]}); the file may be truncated") from None
                    offset += n
        if out is None:
            out = np.empty((0,) + spec.shape, dtype=dtype or np.float64)
        if spec.column is not None:
            out = np.ascontiguousarray(out[:, spec.column])
        if spec.is_float and spec.factor != 1.0:
            out *= spec.factor
        return out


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
        group = f"/PartType{snap._group_index(self.name)}" if snap is not None else "/"
        raise ColumnNotFoundError(filename, group, item,
                                  hint=f"available fields of {self.name}: {', '.join(self.field_names)}")

    @property
    def count(self) -> int:
        """Number of particles."""
        return self._count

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
            spec = self._specs[name]
            data = self._loader.read(spec, self._ranges)
            if self._mask is not None:
                data = data[self._mask]
            if name == "coordinates":
                self._check_finite(data, spec)
            value = unyt_array(data, spec.unit)
        else:
            value = self._snapshot._derive(self, name)
        self._cache[name] = value
        return value

    def _check_finite(self, data: np.ndarray, spec: FieldSpec) -> None:
        bad = ~np.isfinite(data)
        if bad.any():
            n_bad = int(bad.any(axis=-1).sum()) if data.ndim > 1 else int(bad.sum())
            raise CorruptDataError(self._snapshot.filename,
                                   f"/{self._snapshot._type_info(self.name).group}/{spec.dataset} holds NaN or "
                                   f"infinite values for {n_bad} of {len(data)} particles")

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
                 override_source: str = "user override", _sets: dict | None = None):
        self.metadata = metadata
        self._overrides = dict(resolution_overrides or {})
        self._override_source = override_source
        unknown = set(self._overrides) - {"particle_mass", "softening", "h_min", "h_min_ratio", "eta", "kernel",
                                          "softening_mode"}
        if unknown:
            raise InvalidParameterError("resolution_overrides", sorted(unknown), "unknown resolution field(s)")
        self._sets: dict[str, ParticleSet] = _sets if _sets is not None else {}

    # -- metadata --------------------------------------------------------------------------------
    filename = property(lambda self: self.metadata.filename, doc="The path that was opened (str).")
    files = property(lambda self: list(self.metadata.files), doc="Every file of the snapshot, in order.")
    code = property(lambda self: self.metadata.code, doc='"SWIFT", "Gadget-2", "Gadget-4", "EAGLE", "GIZMO" or "Arepo".')
    time = property(lambda self: self.metadata.time, doc="Simulation time (cosmic time in cosmological runs), unyt Myr.")
    redshift = property(lambda self: self.metadata.redshift, doc="Redshift (float) in cosmological runs, else None.")
    scale_factor = property(lambda self: self.metadata.scale_factor, doc="Scale factor a (1.0 when not cosmological).")
    little_h = property(lambda self: self.metadata.little_h, doc="Hubble parameter h the file's units use, or None.")
    boxsize = property(lambda self: self.metadata.boxsize, doc="Box side lengths, unyt_array (3,), physical kpc, or None.")
    periodic = property(lambda self: self.metadata.periodic, doc="Whether the box is periodic.")
    cosmology = property(lambda self: self.metadata.cosmology, doc="An astropy cosmology, or None.")
    units = property(lambda self: dict(self.metadata.units), doc="The file's unit system (CGS factors and source).")
    kernel = property(lambda self: self.metadata.kernel, doc="SPH kernel name as in snapcheck.sph.kernels, or None.")
    eta = property(lambda self: self.metadata.eta, doc="eta_res from the file, or None.")
    hydrogen_mass_fraction = property(lambda self: self.metadata.hydrogen_mass_fraction,
                                      doc="Hydrogen mass fraction from the file's metadata, or None.")
    parameters = property(lambda self: self.metadata.parameters,
                          doc="Run-time parameters as the file stores them (read-only mapping).")
    hydro_scheme = property(lambda self: self.metadata.hydro_scheme,
                            doc="SWIFT /HydroScheme attributes ({} for other codes; read-only mapping).")

    @property
    def particle_counts(self) -> dict:
        """Particle type name -> number of particles (all files)."""
        return {name: info.count for name, info in self.metadata.particle_types.items()}

    @property
    def particle_types(self) -> tuple:
        """Names of the particle types present."""
        return tuple(self.metadata.particle_types)

    def __repr__(self) -> str:
        counts = ", ".join(f"{k}={v}" for k, v in self.particle_counts.items())
        return f"<Snapshot {os.path.basename(self.filename)} ({self.code}, t = {float(self.time):.4g} Myr; {counts})>"

    def _type_info(self, name: str) -> ParticleTypeInfo:
        info = self.metadata.particle_types.get(name)
        if info is None:
            index = self._group_index(name)
            raise ColumnNotFoundError(self.filename, "/", f"PartType{index}",
                                      hint=f"this snapshot has no particles of type {name!r} "
                                      f"(types present: {', '.join(self.particle_types) or 'none'})")
        return info

    @staticmethod
    def _group_index(name: str) -> int:
        return {"gas": 0, "dark_matter": 1, "stars": 4, "black_holes": 5}.get(name, 0)

    # -- particle sets ---------------------------------------------------------------------------
    def _particle_set(self, name: str) -> ParticleSet:
        if name in self._sets:
            return self._sets[name]
        info = self._type_info(name)
        specs = dict(info.fields)
        derived = self._derivations(info, specs)
        names = sorted(set(specs) | set(derived))
        ps = ParticleSet(name=name, count=info.count, snapshot=self, specs=specs, derived=derived,
                         field_names_=names, loader=_Loader(self.metadata, info))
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
        if self.metadata.hydrogen_mass_fraction is not None:
            return (f"X_H = {self.metadata.hydrogen_mass_fraction:g} from the file "
                    f"({self.metadata.sources.get('hydrogen_mass_fraction', 'metadata')})"), None
        return f"X_H = {X_H:g} (snapcheck default; the file records none)", None

    def _derivations(self, info: ParticleTypeInfo, specs: dict) -> dict:
        md = self.metadata
        out = {}
        kernel = md.kernel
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
                iso = md.derivations.get("isothermal_specific_energy")
                if iso is not None:
                    out["temperatures"] = (f"isothermal equation of state: constant T from {iso[1]} "
                                           f"= {float(iso[0]):.6g} (km/s)^2 with mu = {MU:g}; "
                                           "InternalEnergies is not used")
                elif "internal_energies" in specs:
                    mu_text = ("mu from electron_abundances (mu = 4 / (1 + 3 X_H + 4 X_H x_e))"
                               if "electron_abundances" in specs else f"neutral mu = {MU:g}")
                    if md.derivations.get("isothermal_eqs"):
                        out["temperatures"] = f"isothermal (Config ISOTHERM_EQS): T = mu m_H u / k_B, {mu_text}"
                    else:
                        g = md.derivations.get("adiabatic_index") or 5.0 / 3.0
                        out["temperatures"] = f"from internal_energies: T = (gamma - 1) mu m_H u / k_B, gamma = {g:.4g}, {mu_text}"
            if "densities" in specs and "nH" not in specs:
                out["nH"] = "X_H rho / m_H, " + self._x_h_description(specs)[0]
        if "birth_scale_factors" in specs and "birth_times" not in specs and md.cosmology is not None:
            out["birth_times"] = "cosmic time at birth_scale_factors from the file's cosmology"
        return out

    def _derive(self, ps: ParticleSet, name: str) -> unyt_array:
        md = self.metadata
        if name not in ps.derived:
            return ps.__getattr__(name)
        info = self._type_info(ps.name)
        if name == "masses":
            return unyt_array(np.full(len(ps), info.mass_table, dtype=np.float64), "Msun")
        gamma = get_kernel(md.kernel).gamma_k if md.kernel else None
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
            iso = md.derivations.get("isothermal_specific_energy")
            if iso is not None:
                u_cgs = float(iso[0].to_value("cm**2/s**2"))
                gamma_a = 5.0 / 3.0
                temp = (gamma_a - 1.0) * MU * _M_H_G * u_cgs / _K_B_CGS
                return unyt_array(np.full(len(ps), temp), "K")
            u = ps._get("internal_energies").to_value("cm**2/s**2")
            if "electron_abundances" in ps._specs:
                x = self._hydrogen_fraction(ps)
                mu = 4.0 / (1.0 + 3.0 * x + 4.0 * x * ps._get("electron_abundances").d)
            else:
                mu = MU
            if md.derivations.get("isothermal_eqs"):
                temp = mu * _M_H_G * u / _K_B_CGS
            else:
                g = md.derivations.get("adiabatic_index") or 5.0 / 3.0
                temp = (g - 1.0) * mu * _M_H_G * u / _K_B_CGS
            return unyt_array(np.asarray(temp, dtype=np.float64), "K")
        if name == "nH":
            rho = ps._get("densities").to_value("g/cm**3")
            x = self._hydrogen_fraction(ps)
            return unyt_array(x * rho / _M_H_G, "cm**-3")
        if name == "birth_times":
            return unyt_array(_interp_birth_times(md.cosmology, ps._get("birth_scale_factors").d), "Myr")
        raise FieldNotFoundError(self.filename, "/", name)  # pragma: no cover

    def _hydrogen_fraction(self, ps: ParticleSet):
        _, column = self._x_h_description(ps._specs)
        if column == "element_mass_fractions":
            return ps._get(column).d[:, 0]
        if column == "metallicities":
            z = ps._get(column).d
            return 1.0 - z[:, 0] - z[:, 1]
        if column is not None:
            return ps._get(column).d
        if self.metadata.hydrogen_mass_fraction is not None:
            return float(self.metadata.hydrogen_mass_fraction)
        return X_H

    # -- resolution ---------------------------------------------------------------------------------
    @property
    def resolution_parameters(self) -> dict:
        """Resolution field -> (value or None, source), after overrides; nothing is computed from data."""
        out = {k: tuple(v) for k, v in self.metadata.resolution_inputs.items()}
        for key, value in self._overrides.items():
            out[key] = (value, self._override_source)
            if key == "h_min":
                out["h_min_ratio"] = (None, "h_min given")
            if key == "h_min_ratio":
                out["h_min"] = (None, "from h_min_ratio")
        return out

    @cached_property
    def resolution(self):
        """The run's resolution parameters as a :class:`snapcheck.criteria.Resolution`.

        Particle mass: the file's initial/MassTable gas mass, else the median of the gas masses;
        softening: Plummer-equivalent, physical at this snapshot; h_min in SWIFT's h convention.
        Every value records its source.

        Raises
        ------
        MissingResolutionError
            The particle mass or softening is neither in the file nor overridden.
        """
        from ..criteria.resolution import Resolution

        params = self.resolution_parameters
        sources = {}
        mass, src = params.get("particle_mass", (None, ""))
        if isinstance(mass, str) and mass == "median":
            full = self.__dict__.get("_parent_snapshot") or self  # a region uses the whole snapshot's gas
            mass = unyt_quantity(float(np.median(full.gas.masses.to_value("Msun"))), "Msun")
        sources["particle_mass"] = src
        eps, sources["softening"] = params.get("softening", (None, ""))
        for key, value, flag in (("particle_mass", mass, "--particle-mass 1e5Msun"),
                                 ("softening", eps, "--softening 250pc")):
            if value is None:
                raise MissingResolutionError(key, f"{self.filename}: {params[key][1]}; pass {flag} "
                                             f"(or resolution_overrides={{'{key}': ...}})")
        kw = {}
        for key in ("eta", "kernel", "softening_mode"):
            value, src = params.get(key, (None, ""))
            if value is not None:
                kw[key] = value
                sources[key] = src
            else:
                sources[key] = f"default ({src})" if src else "default"
        h_min, h_src = params.get("h_min", (None, ""))
        ratio, r_src = params.get("h_min_ratio", (None, ""))
        if h_min is None and ratio is not None:
            sources["h_min"] = f"{r_src} = {float(ratio):g}: h_min = ratio x 3 eps / gamma_k"
            return Resolution.from_h_min_ratio(mass, eps, float(ratio), sources=sources, **kw)
        sources["h_min"] = h_src if h_min is not None else f"unknown: {r_src or h_src}"
        return Resolution(mass, eps, h_min=h_min, sources=sources, **kw)

    def with_resolution(self, source: str = "user override", **overrides) -> "Snapshot":
        """A Snapshot of the same file with some resolution values replaced.

        Loaded columns are shared with this snapshot (nothing is read again).

        Parameters
        ----------
        source : str
            Where the new values come from (``"command line"``).
        **overrides
            ``particle_mass``, ``softening``, ``h_min`` (unyt quantities), ``h_min_ratio``,
            ``eta``, ``kernel``, ``softening_mode``.
        """
        merged = dict(self._overrides)
        merged.update(overrides)
        clone = type(self).__new__(type(self))
        clone.__dict__.update({k: v for k, v in self.__dict__.items() if k != "resolution"})
        clone._overrides = {}
        Snapshot.__init__(clone, self.metadata, merged, source, _sets=self._sets)
        for key in ("_parent_snapshot", "_region"):
            if key in self.__dict__:
                clone.__dict__[key] = self.__dict__[key]
        return clone

    # -- spatial selection --------------------------------------------------------------------------
    def region(self, centre=None, radius=None, *, box=None) -> "Snapshot":
        """A Snapshot-like view holding only the particles in a sphere or a box.

        SWIFT snapshots carry a top-level cell table (``/Cells``): only cells whose particle
        bounding boxes overlap the region are read, then particles are masked exactly. Other files
        are read whole and masked. Periodic boxes use the minimum image.

        Parameters
        ----------
        centre : unyt_array, shape (3,), length
        radius : unyt_quantity, length
        box : tuple of two unyt_array, shape (3,), length, optional
            ``(lower, upper)`` corners instead of a sphere.

        Returns
        -------
        Snapshot
            Its particle sets hold the selected particles; its resolution is the full snapshot's.
        """
        from ._region import make_region

        return make_region(self, centre, radius, box)
