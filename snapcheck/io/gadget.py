"""Gadget-family snapshots: Gadget-2/3, Gadget-4, EAGLE, GIZMO/FIRE, Arepo/IllustrisTNG.

Detection is from file contents only (:func:`detect_flavour`):

- EAGLE: a ``/RuntimePars`` group, or datasets with ``CGSConversionFactor`` attributes
  (``aexp-scale-exponent``, ``h-scale-exponent``).
- Arepo: a ``Config`` option starting with ``VORONOI`` or a gas group with ``Density`` and
  ``Masses`` but no ``SmoothingLength``.
- Gadget-4: unit parameters in ``/Parameters`` and per-field ``to_cgs`` / ``a_scaling`` / ``h_scaling``.
- GIZMO: a ``GIZMO_version`` header attribute, or FIRE's 11- (or 17-) column ``Metallicity``.
- Gadget-2/3: anything else with a Gadget ``Header`` (``NumPart_ThisFile``); units default to
  kpc/h, 1e10 Msun/h, km/s unless the user overrides them.

Every code of this family stores the kernel **support** in ``SmoothingLength``
(:data:`snapcheck.sph.kernels.STORED_H_CONVENTION`).

Each code's resolution metadata is read as its source defines it: GIZMO's header
(``Kernel_Function_ID``, ``Fixed_ForceSoftening_Keplerian_Kernel_Extent``,
``Effective_Kernel_NeighborNumber``; :mod:`snapcheck.io.gizmo`), AREPO's ``/Config`` and
``/Parameters`` (periodicity, adaptive hydro softening, the moving mesh; :mod:`snapcheck.io.arepo`),
and, for what Gadget-2 and GIZMO do not record, the run's parameter file and Config.sh when given
(:mod:`snapcheck.io.run_files`), else what the data shows (:mod:`snapcheck.io.clamp`).

Physical values (per field): Gadget-4/Arepo ``to_cgs * a**a_scaling * h**h_scaling``; EAGLE
``CGSConversionFactor * a**aexp * h**hexp``; Gadget-2/GIZMO the code units with the Gadget-2
conventions of :data:`snapcheck.io._fields.GADGET_CONVENTIONS`.
"""

from __future__ import annotations

import math
import os

import numpy as np

from ..errors import CorruptDataError, FieldNotFoundError, InvalidParameterError, UnsupportedFormatError
from ..sph.kernels import get_kernel
from ..units import convert, is_unyt
from . import arepo, checks, gizmo
from ._fields import DIMENSIONLESS_FIELDS, GADGET_CONVENTIONS, PART_TYPE_NAMES, attribute_name
from ._hdf5 import open_file, parse_parameter, read_attrs
from .metadata import Cosmology, FieldSpec, ParticleTypeInfo, SnapshotMetadata, freeze, unit_and_factor
from .mu import GADGET_X_H, GadgetMu
from .run_files import RunFiles

__all__ = ["is_gadget", "detect_flavour", "read_metadata", "DEFAULT_UNITS"]

DEFAULT_UNITS = {"length": 3.085678e21, "mass": 1.989e43, "velocity": 1e5}
"""Gadget-2's documented default code units (cm, g, cm/s): kpc/h, 1e10 Msun/h, km/s."""

_GADGET_FORCE_SOFTENING_PER_EPS = 2.8
"""Gadget's spline softening support per Plummer-equivalent epsilon (Springel 2005)."""

_KERNEL_FLAGS = {
    "CUBIC_SPLINE_KERNEL": "cubic_spline", "WENDLAND_C2_KERNEL": "wendland_c2",
    "WENDLAND_C4_KERNEL": "wendland_c4", "WENDLAND_C6_KERNEL": "wendland_c6",
    "QUINTIC_KERNEL": "quintic_spline", "WENDLAND_C2": "wendland_c2",
}
def _header(handle) -> dict:
    return read_attrs(handle.get("Header"))


def is_gadget(handle) -> bool:
    """Whether an open HDF5 file has a Gadget-style ``Header`` with particle counts."""
    header = handle.get("Header")
    return header is not None and ("NumPart_ThisFile" in header.attrs or "NumPart_Total" in header.attrs)


def _first_float_dataset_attrs(handle) -> dict:
    for index in range(6):
        group = handle.get(f"PartType{index}")
        if group is None:
            continue
        for key in ("Coordinates", "Masses", "Mass", "Velocities", "Velocity"):
            if key in group:
                return read_attrs(group[key])
    return {}


def detect_flavour(handle) -> str | None:
    """The Gadget-family code that wrote an open HDF5 file, or None if it is not one.

    Returns
    -------
    str or None
        ``"EAGLE"``, ``"Arepo"``, ``"Gadget-4"``, ``"GIZMO"`` or ``"Gadget-2"``.
    """
    if not is_gadget(handle):
        return None
    header = _header(handle)
    attrs = _first_float_dataset_attrs(handle)
    config = read_attrs(handle.get("Config"))
    if "RuntimePars" in handle or "CGSConversionFactor" in attrs:
        return "EAGLE"
    gas = handle.get("PartType0")
    if "GIZMO_version" in header:
        return "GIZMO"
    metals = gas.get("Metallicity") if gas is not None else None
    if metals is not None and metals.ndim == 2 and metals.shape[1] in (11, 17) and "to_cgs" not in attrs:
        return "GIZMO"  # FIRE's layout: total Z, He, C, N, O, Ne, Mg, Si, S, Ca, Fe (+ r-process)
    no_hsml = gas is not None and "Density" in gas and "SmoothingLength" not in gas and "Masses" in gas
    if any(str(k).startswith("VORONOI") for k in config) or (no_hsml and ("to_cgs" in attrs or config)):
        return "Arepo"
    if "to_cgs" in attrs or "UnitLength_in_cm" in read_attrs(handle.get("Parameters")):
        return "Gadget-4"
    return "Gadget-2"


def _as_cgs(value, kind: str) -> float:
    if is_unyt(value):
        target = {"length": "cm", "mass": "g", "velocity": "cm/s"}[kind]
        try:
            return float(value.to(target).v)
        except Exception:
            raise InvalidParameterError(f"units[{kind!r}]", value, f"is not a {kind}") from None
    number = float(value)
    if not (math.isfinite(number) and number > 0):
        raise InvalidParameterError(f"units[{kind!r}]", value, "must be a positive CGS factor")
    return number


_UNIT_KEYS = (
    ("Parameters", ("UnitLength_in_cm", "UnitMass_in_g", "UnitVelocity_in_cm_per_s")),
    ("Header", ("UnitLength_in_cm", "UnitMass_in_g", "UnitVelocity_in_cm_per_s")),
    ("Header", ("UnitLength_In_CGS", "UnitMass_In_CGS", "UnitVelocity_In_CGS")),
    ("Units", ("UnitLength_in_cm", "UnitMass_in_g", "UnitVelocity_in_cm_per_s")),
)
"""Where Gadget-family files record their code units, in the order they are looked for."""


def _code_units(filename, flavour: str, handle, header: dict, params: dict, override: dict | None,
                run: RunFiles | None = None):
    """Code units (cm, g, cm/s), each validated as > 0, and where they came from."""
    units, src = None, ""
    tables = {"Parameters": params if flavour in ("Gadget-4", "Arepo") else {}, "Header": header,
              "Units": read_attrs(handle.get("Units"))}
    for group, keys in _UNIT_KEYS:
        table = tables[group]
        if keys[0] in table:
            units = {kind: checks.positive_number(filename, f"/{group} {key}", table.get(key))
                     for kind, key in zip(("length", "mass", "velocity"), keys, strict=True)}
            src = f"/{group} {', '.join(keys)}" if group != "Header" else f"Header {', '.join(keys)}"
            break
    if units is None and run is not None and all(k in run.parameters for k in _UNIT_KEYS[0][1]):
        keys = _UNIT_KEYS[0][1]
        units = {kind: checks.positive_number(run.parameter_file, f"{run.parameter_source(key)}", run.parameters[key])
                 for kind, key in zip(("length", "mass", "velocity"), keys, strict=True)}
        src = run.parameter_source(", ".join(keys))
    if override:
        units = dict(units or DEFAULT_UNITS)
        for kind, value in override.items():
            if kind not in ("length", "mass", "velocity"):
                raise InvalidParameterError("units", kind, "keys must be 'length', 'mass', 'velocity'")
            units[kind] = _as_cgs(value, kind)
        src = "user override (units=...)" + (f" over {src}" if src else "")
    if units is None:
        units = dict(DEFAULT_UNITS)
        src = "Gadget-2 default code units (kpc/h, 1e10 Msun/h, km/s): the file records none; override with units=..."
    return units, src


def _is_cosmological(filename, flavour: str, header: dict, params: dict) -> tuple[bool, str]:
    for where, table in (("Parameters", params), ("Header", header)):
        if "ComovingIntegrationOn" in table:
            value = checks.number(filename, f"/{where} ComovingIntegrationOn", table["ComovingIntegrationOn"])
            return bool(value), f"{where} ComovingIntegrationOn"
    if flavour == "EAGLE" and "ExpansionFactor" in header:
        return True, "EAGLE Header ExpansionFactor"
    time = checks.number(filename, "/Header/Time", header.get("Time", 0.0) or 0.0)
    z = checks.number(filename, "/Header/Redshift", header.get("Redshift", 0.0) or 0.0)
    omega = checks.number(filename, "/Header/Omega0", header.get("Omega0", header.get("Omega_Matter", 0.0)) or 0.0)
    if omega > 0 and 0 < time <= 1.0 and abs(1.0 / time - 1.0 - z) <= 1e-3 * (1.0 + z) and z > 0:
        return True, "Header Time = 1/(1+Redshift) with Omega0 > 0"
    return False, "Header Redshift and Time not those of a comoving run"


def _cosmology(filename, header: dict, params: dict, h: float):
    """A LambdaCDM :class:`~snapcheck.io.metadata.Cosmology` from the Header/Parameters densities (checked) and ``h``."""

    def pick(*keys, default=0.0):
        for key in keys:
            for where, table in (("/Header", header), ("/Parameters", params)):
                if key in table:
                    return checks.number(filename, f"{where} {key}", table[key])
        return default

    om = pick("Omega0", "Omega_Matter")  # GIZMO writes Omega_Matter, Omega_Lambda, Omega_Baryon
    ode = pick("OmegaLambda", "Omega_Lambda")
    ob = pick("OmegaBaryon", "Omega_Baryon") or 0.0
    for name, value in (("Omega0", om), ("OmegaLambda", ode), ("OmegaBaryon", ob)):
        if not 0.0 <= value <= 10.0:
            raise CorruptDataError(filename, f"{name}: {value!r} is not a density parameter (0 to 10)")
    return Cosmology("LambdaCDM", (("H0", 100.0 * h), ("Om0", om), ("Ode0", ode), ("Ob0", ob),
                                   ("name", "Gadget Header/Parameters")))


def _walk(group, prefix=""):
    for key, obj in group.items():
        path = f"{prefix}{key}"
        if hasattr(obj, "dtype"):
            yield path, obj
        else:
            yield from _walk(obj, path + "/")


def _field_spec(flavour, path, dataset, units, a, h, cosmological, name) -> FieldSpec:
    attrs = read_attrs(dataset)
    shape = tuple(dataset.shape[1:])
    desc = str(attrs.get("VarDescription", attrs.get("Description", "")))
    leaf = path.split("/", 1)[0]
    filename = dataset.file.filename

    def num(key, default=0.0):  # a unit attribute, validated (one-line error naming dataset and attribute)
        return checks.number(filename, f"{dataset.name} '{key}'", attrs.get(key, default))

    def factor_attr(key):
        return checks.positive_number(filename, f"{dataset.name} '{key}'", attrs.get(key))
    if dataset.dtype.kind != "f":
        return FieldSpec(name, path, "dimensionless", 1.0, False, shape, "integer, no unit", desc)
    if name in ("birth_times", "birth_scale_factors"):
        if name == "birth_scale_factors":
            return FieldSpec(name, path, "dimensionless", 1.0, True, shape, "scale factor at birth", desc)
        cgs = units["length"] / units["velocity"] * (h ** -1 if cosmological else 1.0)
        unit, factor = unit_and_factor(cgs, 0, 0, 1)
        return FieldSpec(name, path, unit, factor, True, shape, "time at birth in code units UL/UV", desc)
    if leaf in ("Temperature", "Temperatures"):
        key = "CGSConversionFactor" if "CGSConversionFactor" in attrs else "to_cgs"
        cgs = factor_attr(key) if key in attrs else 1.0
        return FieldSpec(name, path, "K", cgs, True, shape, "temperature in K", desc)
    if leaf in ("StarFormationRate", "StarFormationRates"):
        if "CGSConversionFactor" in attrs or "to_cgs" in attrs:
            eagle = "CGSConversionFactor" in attrs
            cgs = factor_attr("CGSConversionFactor" if eagle else "to_cgs")
            a_exp = num("aexp-scale-exponent" if eagle else "a_scaling")
            h_exp = num("h-scale-exponent" if eagle else "h_scaling")
            unit, factor = unit_and_factor(cgs * a ** a_exp * h ** h_exp, 0, 1, -1)
            return FieldSpec(name, path, unit, factor, True, shape, "file CGS factor -> Msun/yr", desc)
        return FieldSpec(name, path, "Msun/yr", 1.0, True, shape, "Gadget/GIZMO convention: Msun/yr", desc)
    if any(path == d or path.startswith(d + "/") for d in DIMENSIONLESS_FIELDS):
        return FieldSpec(name, path, "dimensionless", 1.0, True, shape, "dimensionless", desc)
    conv = GADGET_CONVENTIONS.get(leaf)
    if flavour in ("Gadget-4", "Arepo") and "to_cgs" in attrs:
        l_exp, m_exp, v_exp, a_exp, h_exp = (
            checks.unit_exponent(filename, f"{dataset.name} '{k}'", attrs.get(k, 0.0))
            for k in ("length_scaling", "mass_scaling", "velocity_scaling", "a_scaling", "h_scaling"))
        if conv is not None and (l_exp, m_exp, v_exp) != tuple(float(c) for c in conv[:3]):
            raise CorruptDataError(filename, f"{dataset.name}: length/mass/velocity_scaling {l_exp:g}/{m_exp:g}/"
                                   f"{v_exp:g}, expected {conv[0]}/{conv[1]}/{conv[2]} for {leaf}")
        cgs = factor_attr("to_cgs") * a ** a_exp * h ** h_exp
        unit, factor = unit_and_factor(cgs, l_exp + v_exp, m_exp, -v_exp)
        return FieldSpec(name, path, unit, factor, True, shape,
                         f"to_cgs x a^{a_exp:g} x h^{h_exp:g} -> {unit}", desc, a_exponent=a_exp, h_exponent=h_exp)
    if flavour == "EAGLE" and "CGSConversionFactor" in attrs:
        a_exp, h_exp = num("aexp-scale-exponent"), num("h-scale-exponent")
        cgs = factor_attr("CGSConversionFactor") * a ** a_exp * h ** h_exp
        if conv is None:
            return FieldSpec(name, path, "dimensionless", cgs, True, shape,
                             "CGSConversionFactor x a^aexp x h^hexp: physical CGS value (dimension not recorded)", desc)
        unit, factor = unit_and_factor(cgs, conv[0] + conv[2], conv[1], -conv[2])
        return FieldSpec(name, path, unit, factor, True, shape,
                         f"CGSConversionFactor x a^{a_exp:g} x h^{h_exp:g} -> {unit}", desc,
                         a_exponent=a_exp, h_exponent=h_exp)
    if conv is None:
        return FieldSpec(name, path, "dimensionless", 1.0, True, shape,
                         "no unit metadata for this field: returned as stored", desc)
    l_exp, m_exp, v_exp, a_exp, h_exp = conv
    if not cosmological:
        a_exp = h_exp = 0.0
    cgs = units["length"] ** l_exp * units["mass"] ** m_exp * units["velocity"] ** v_exp * a ** a_exp * h ** h_exp
    unit, factor = unit_and_factor(cgs, l_exp + v_exp, m_exp, -v_exp)
    return FieldSpec(name, path, unit, factor, True, shape,
                     f"code units (Gadget-2 convention) x a^{a_exp:g} x h^{h_exp:g} -> {unit}", desc,
                     a_exponent=a_exp, h_exponent=h_exp)


def _kernel(filename, flavour: str, t: "_Tables") -> tuple[str | None, str]:
    """The SPH kernel and its source: GIZMO's header, the compile options, else the code's default."""
    if flavour == "GIZMO" and "Kernel_Function_ID" in t.header:
        _, name, src = gizmo.kernel_of_id(filename, t.header["Kernel_Function_ID"])
        return name, src
    for flag, name in _KERNEL_FLAGS.items():
        if flag in t.config:
            return name, t.cwhere(flag)
    if "KERNEL_FUNCTION" in t.config:
        _, name, src = gizmo.kernel_of_id(t.cfile("KERNEL_FUNCTION"), t.config["KERNEL_FUNCTION"])
        return name, src.replace("Header Kernel_Function_ID", t.cwhere("KERNEL_FUNCTION"))
    defaults = {
        "EAGLE": ("wendland_c2", "EAGLE's SPH (Anarchy) uses the Wendland C2 kernel (Schaye et al. 2015)"),
        "Gadget-4": ("cubic_spline", "Gadget-4 default (no *_KERNEL option in Config)"),
        "Gadget-2": ("cubic_spline", "Gadget-2/3 cubic spline kernel (Springel 2005)"),
        "GIZMO": ("cubic_spline", "GIZMO default KERNEL_FUNCTION=3, cubic spline (kernel.h L10-L12; no "
                  "Kernel_Function_ID in the header)"),
        "Arepo": ("cubic_spline", "AREPO has no SPH kernel (moving mesh): the cubic spline's gamma_k only expresses "
                  "the cell radius as l_smooth"),
    }
    return defaults[flavour]


def _counts(filename, files, header: dict) -> list[np.ndarray]:
    """Particle counts per file (``NumPart_ThisFile``), validated."""
    if len(files) == 1:
        return [checks.header_counts(filename, header)]
    out = []
    for path in files:
        with open_file(path) as fh:
            out.append(checks.header_counts(path, _header(fh)))
    return out


def _parameters(flavour: str, handle) -> tuple[dict, str]:
    """Run-time parameters (EAGLE ``/RuntimePars``, else ``/Parameters``) and the group's name."""
    group = "RuntimePars" if flavour == "EAGLE" else "Parameters"
    return {k: parse_parameter(v) for k, v in read_attrs(handle.get(group)).items()}, group


def _header_number(filename, header: dict, key: str, default=None):
    value = header.get(key)
    return default if value is None else checks.number(filename, f"/Header/{key}", value)


def _time_and_cosmology(filename, flavour, header, params, code_units, cosmological):
    """(a, z, cosmology, h used for units, time, time source) of a snapshot.

    A comoving run needs h: its values are h-scaled (comoving kpc/h, 1e10 Msun/h, the Gadget
    family's convention) and its time is the age of its cosmology. Without ``HubbleParam`` in
    the header or the parameters it is refused (assuming h = 1 gave a gas mass 1.5 times too
    small for h = 0.68). A scale factor > 1 (a run past today, negative redshift) is read as any
    other; :func:`_future_note` records it.
    """
    h = _header_number(filename, header, "HubbleParam")
    if h is None and "HubbleParam" in params:
        h = checks.number(filename, "/Parameters HubbleParam", params["HubbleParam"])
    if cosmological and h is None:
        raise FieldNotFoundError(filename, "/Parameters", "HubbleParam",
                                 hint="neither is /Header/HubbleParam, and this cosmological run's values are "
                                 "h-scaled (kpc/h, 1e10 Msun/h): they cannot be converted without h")
    h = 1.0 if h is None or (h == 0 and not cosmological) else h  # unset (0) outside comoving runs
    if cosmological:
        if not h > 0:
            raise CorruptDataError(filename, f"HubbleParam: {h!r}, must be positive")
        key = "ExpansionFactor" if "ExpansionFactor" in header else "Time"
        a = _header_number(filename, header, key, 1.0)
        if not a > 0:
            raise CorruptDataError(filename, f"/Header/{key}: {a!r}, must be a positive scale factor")
        z = _header_number(filename, header, "Redshift", 1.0 / a - 1.0)
        if not z > -1.0:
            raise CorruptDataError(filename, f"/Header/Redshift: {z!r}, a redshift must exceed -1")
        cosmology = _cosmology(filename, header, params, h)
        time = cosmology.age_Myr(z)
        return a, z, cosmology, h, h, time, "age of the universe at Header/Redshift from the file's cosmology"
    t_unit = code_units["length"] / code_units["velocity"]
    time = float(convert(_header_number(filename, header, "Time", 0.0) * t_unit, "s", "Myr"))
    return 1.0, None, None, h, 1.0, time, "Header/Time x UnitLength/UnitVelocity"


def _future_note(header: dict, a: float, z, cosmological: bool) -> dict:
    """``{"scale_factor_note": ...}`` for a comoving output with a > 1 (negative redshift), else ``{}``."""
    if not cosmological or not a > 1.0:
        return {}
    key = "ExpansionFactor" if "ExpansionFactor" in header else "Time"
    return {"scale_factor_note": checks.future_note(f"Header/{key}", a, z)}


def _box_and_periodic(filename, flavour, t: "_Tables", code_units, a, hh, cosmological, sources):
    """Physical box (kpc, or None) and periodicity; a NaN, negative or (periodic) zero box is refused."""
    header, params = t.header, t.params
    box = header.get("BoxSize", params.get("BoxSize"))
    values = None if box is None else np.asarray(box)
    zero = values is not None and values.dtype.kind in "biuf" and values.size and np.all(values == 0)
    periodic, sources["periodic"] = _periodicity(filename, flavour, t, box is not None and not zero, cosmological)
    boxsize = None
    if box is not None and (not zero or periodic):  # Gadget-2 writes BoxSize 0 for open boundaries
        arr = checks.check_boxsize(filename, "/Header/BoxSize", box)
        with np.errstate(over="ignore"):  # an overflow is caught just below, with the file's name
            boxsize = convert(np.asarray(arr * code_units["length"] * (a / hh if cosmological else 1.0), dtype=np.float64),
                              "cm", "kpc")
        checks.box_in_range(filename, "/Header/BoxSize x UnitLength", boxsize)
        sources["boxsize"] = "Header/BoxSize x UnitLength" + (" x a / h" if cosmological else "")
    return boxsize, periodic and boxsize is not None


def _periodicity(filename, flavour, t: "_Tables", has_box: bool, cosmological: bool) -> tuple[bool, str]:
    """Whether the box is periodic, and the source, as each code decides it."""
    if flavour == "Arepo":
        return arepo.periodicity(filename, t.config, t.params, has_box)
    if flavour == "GIZMO":
        return gizmo.periodicity(t.config, t.config_where, cosmological)
    if flavour == "EAGLE":
        return True, "EAGLE runs are periodic boxes"
    if "PERIODIC" in t.config:
        return True, t.cwhere("PERIODIC")
    if flavour == "Gadget-2" and "PeriodicBoundariesOn" in t.params:
        flag = checks.number(t.pfile("PeriodicBoundariesOn"), t.pwhere("PeriodicBoundariesOn"),
                             t.params["PeriodicBoundariesOn"], integer=True)
        return bool(flag), (f"{t.pwhere('PeriodicBoundariesOn')} = {flag} (Gadget-2 requires it to match its PERIODIC "
                            "option, begrun.c L704-L722)")
    if t.config_where is not None:
        return False, f"no PERIODIC in {t.config_where}"
    if not has_box:
        return False, "open: Header/BoxSize is 0 or absent (no Config group)"
    return True, "assumed from Header/BoxSize > 0 (no Config group, no PeriodicBoundariesOn)"


def _particle_types(filename, flavour, files, header, code_units, a, hh, cosmological) -> dict:
    """Particle type name -> ParticleTypeInfo (fields from the first file holding each group)."""
    names = PART_TYPE_NAMES["Gadget"]
    per_file = _counts(filename, files, header)
    ntypes = len(per_file[0])
    mass_table = np.atleast_1d(np.asarray(header.get("MassTable", np.zeros(6))))
    if mass_table.dtype.kind not in "biuf":
        raise CorruptDataError(filename, f"/Header/MassTable: {header.get('MassTable')!r} is not numeric")
    mass_table = mass_table.astype(np.float64)
    groups = {}
    for path, counts in zip(files, per_file, strict=True):  # the first file that has each group describes its fields
        with open_file(path) as fh:
            for i in range(ntypes):
                key = f"PartType{i}"
                if key in fh and "Coordinates" in fh[key] and i < len(counts) and counts[i] > 0:
                    checks.check_vector_dataset(path, fh[key]["Coordinates"], int(counts[i]))
                if key not in groups and key in fh and len(fh[key]):
                    groups[key] = _describe(flavour, fh[key], code_units, a, hh, cosmological)
    types = {}
    for index in range(ntypes):
        counts = tuple(int(c[index]) if index < len(c) else 0 for c in per_file)
        key = f"PartType{index}"
        if sum(counts) == 0 and key not in groups:
            continue
        mt = None
        if index < len(mass_table) and mass_table[index] > 0:
            with np.errstate(over="ignore"):  # an infinite mass is refused with the file's name (Snapshot.resolution)
                mt_cgs = mass_table[index] * code_units["mass"] / (hh if cosmological else 1.0)
                mt = float(convert(mt_cgs, "g", "Msun"))
        name = names.get(index, key.lower())
        types[name] = ParticleTypeInfo(name, key, counts, freeze(dict(groups.get(key, {}))), mt)
    return types


_NEIGHBOUR_DEFINITIONS = {
    "Gadget-2": ("swift", "Gadget-2 counts neighbours unweighted, (4 pi/3) H^3 sum_j W (density.c L556, L581)"),
    "GIZMO": ("swift", "GIZMO counts neighbours unweighted, (4 pi/3) H^3 sum_j W (hydro/density.c L289, L518)"),
    "Gadget-4": ("gadget", "Gadget-4: the mass-weighted number (4 pi/3) H^3 rho_i / m_i"),
    "EAGLE": ("gadget", "EAGLE (Gadget-3): the mass-weighted number (4 pi/3) H^3 rho_i / m_i"),
    "Arepo": ("gadget", "AREPO has no SPH neighbour number (moving mesh)"),
}
"""How each code counts the neighbour number it iterates h to (``definition`` of :func:`snapcheck.sph.density`;
"swift" is the unweighted count, "gadget" the mass-weighted one)."""


def _neighbours(filename, flavour, t: "_Tables") -> tuple:
    """(N_ngb, or "estimate" when the data must say, or None; source) of the code's density estimate."""
    if flavour == "Arepo":
        return None, arepo.DESNUMNGB_NOTE
    if flavour == "GIZMO":
        n, src = gizmo.neighbours_from_header(filename, t.header)
        if n is not None:
            return n, src
    key, value = gizmo.parameter(t.params, "DesNumNgb") if flavour == "GIZMO" else (
        ("DesNumNgb", t.params["DesNumNgb"]) if "DesNumNgb" in t.params else (None, None))
    if key is not None:
        n = checks.positive_number(t.pfile(key), t.pwhere(key), value)
        if not 1.0 < n <= 1e4:
            raise CorruptDataError(t.pfile(key), f"{t.pwhere(key)}: {n!r}, a neighbour number must lie in (1, 1e4]")
        return n, f"{t.pwhere(key)} = {n:g}"
    if flavour in ("Gadget-2", "GIZMO"):
        return "estimate", (f"{flavour} does not record DesNumNgb in its snapshots (pass the run's parameter file, "
                            "--params, or --neighbours)")
    return None, f"not in the file (no {t.pwhere('DesNumNgb')})"


def _hydro(filename, flavour, handle, t: "_Tables", sources) -> tuple:
    """Kernel, neighbours, eta, X_H and how temperatures follow from u (mu, gamma, isothermal)."""
    params, config = t.params, t.config
    kernel, sources["kernel"] = _kernel(filename, flavour, t)
    gamma_k = get_kernel(kernel).gamma_k if kernel else None
    n_ngb, sources["neighbours"] = _neighbours(filename, flavour, t)
    definition, sources["neighbour_definition"] = _NEIGHBOUR_DEFINITIONS[flavour]
    eta = None
    if flavour == "Arepo":
        eta = arepo.eta_of_cell_radius(gamma_k)
        sources["eta"] = arepo.CELL_RADIUS_ETA_NOTE
    elif isinstance(n_ngb, float) and gamma_k:
        eta = (3.0 * n_ngb / (4.0 * math.pi)) ** (1.0 / 3.0) / gamma_k
        sources["eta"] = f"{sources['neighbours']}: eta = (3 N / 4 pi)^(1/3) / gamma_k"
    x_h = None
    chemistry = read_attrs(handle.get("Parameters/ChemicalElements")) if flavour == "EAGLE" else {}
    for key in ("InitAbundance_Hydrogen", "HYDROGEN_MASSFRAC"):
        for where, table, whence in ((t.pwhere(key), params, t.pfile(key)), (t.cwhere(key), config, t.cfile(key)),
                                     ("/Parameters/ChemicalElements " + key, chemistry, filename)):
            if key in table and x_h is None:
                x_h = checks.number(whence, where, table[key])
                if not 0.0 < x_h <= 1.0:
                    raise CorruptDataError(whence, f"{where} = {x_h!r}: a hydrogen mass fraction lies in (0, 1]")
                sources["hydrogen_mass_fraction"] = where.lstrip("/")
    if x_h is None:
        x_h = GADGET_X_H
        sources["hydrogen_mass_fraction"] = f"{_HYDROGEN_CONVENTION[flavour]} (the file records none)"
    mu = GadgetMu(flavour, float(x_h), sources["hydrogen_mass_fraction"])
    sources["mu"] = mu.description()
    gamma = params.get("GAMMA", config.get("GAMMA", 5.0 / 3.0))
    derivations = {"isothermal_eqs": "ISOTHERM_EQS" in config, "mu": mu,
                   "adiabatic_index": checks.number(filename, "GAMMA", gamma) if gamma else 5.0 / 3.0,
                   "neighbour_definition": definition}
    derivations["hydro_method"], sources["hydro_method"] = _hydro_method(flavour, t, handle)
    return kernel, gamma_k, n_ngb, eta, x_h, derivations


_HYDROGEN_CONVENTION = {
    "Gadget-2": "Gadget-2's HYDROGEN_MASSFRAC 0.76 (allvars.h L57)",
    "GIZMO": "GIZMO's HYDROGEN_MASSFRAC 0.76 (allvars.h L1101)",
    "Arepo": "AREPO's HYDROGEN_MASSFRAC 0.76 (src/main/allvars.h L414)",
    "Gadget-4": "GADGET-4's HYDROGEN_MASSFRAC 0.76 (src/data/constants.h)",
    "EAGLE": "GADGET's HYDROGEN_MASSFRAC 0.76 (EAGLE's files normally record InitAbundance_Hydrogen)",
}
"""The hydrogen mass fraction each code assumes when nothing else is set: one X_H for temperatures and n_H."""


def _hydro_method(flavour, t: "_Tables", handle) -> tuple[str, str]:
    """("sph", "meshless" or "moving_mesh", source)."""
    if flavour == "Arepo":
        return "moving_mesh", "AREPO: moving Voronoi mesh (cell density = mass / volume; no smoothing length)"
    if flavour != "GIZMO":
        return "sph", f"{flavour}: SPH"
    for key, method in (("HYDRO_DENSITY_SPH", "sph"), ("HYDRO_PRESSURE_SPH", "sph"),
                        ("HYDRO_MESHLESS_FINITE_MASS", "meshless"), ("HYDRO_MESHLESS_FINITE_VOLUME", "meshless")):
        if key in t.config:
            return method, t.cwhere(key)
    gas = handle.get("PartType0")
    if gas is not None and "ArtificialViscosity" in gas:
        return "sph", ("PartType0/ArtificialViscosity present (written by GIZMO's SPH builds, "
                       "SPHAV_CD10_VISCOSITY_SWITCH, io.c L976-L981)")
    return "meshless", ("no ArtificialViscosity: a meshless (MFM/MFV, GIZMO's default) build; its Density is the same "
                        "kernel sum at the stored support")


def _h_min(filename, flavour, t: "_Tables", eps, eps_src, gizmo_support, gamma_k, length_to_pc, comoving_to_pc,
           derivations):
    """(h_min in pc, "clamp" when the data must say, or None; source) of each code's minimum smoothing length.

    ``eps`` is physical (code units); ``gizmo_support`` (GIZMO's header) comoving.
    """
    if flavour == "Arepo":
        return 0.0, "AREPO moving mesh: no smoothing length and no minimum (h_min does not apply)"
    if flavour == "GIZMO" and gizmo_support is not None:
        key, _ = gizmo.parameter(t.params, "MinGasHsmlFractional")
        where = t.pwhere(key) if key else "the run's parameter file"
        whence = t.pfile(key) if key else filename
        min_hsml, src = gizmo.min_hsml_from_parameters(whence, {key: t.params[key]} if key else {}, where.rsplit(" ", 1)[0]
                                                       if key else where, gizmo_support)
        if min_hsml is not None and gamma_k:
            support_pc = min_hsml * comoving_to_pc
            derivations["h_min_support_pc"] = support_pc
            return support_pc / gamma_k, src
        return "clamp", ("GIZMO does not record MinGasHsmlFractional in its snapshots (pass the run's parameter file, "
                         "--params, or --h-min)")
    key = "MinGasHsmlFractional"
    if key in t.params and eps:
        frac = checks.number(t.pfile(key), t.pwhere(key), t.params[key])
        support_pc = frac * _GADGET_FORCE_SOFTENING_PER_EPS * eps * length_to_pc
        derivations["h_min_support_pc"] = support_pc
        if not gamma_k:
            return None, f"{t.pwhere(key)} = {frac:g}, but the kernel is unknown"
        return (support_pc / gamma_k,
                f"{t.pwhere(key)} = {frac:g}: support = frac x 2.8 eps (Gadget-2 gravtree.c L501-L503), "
                "h_min = support / gamma_k")
    if flavour == "Gadget-4":
        return 0.0, "no MinGasHsmlFractional in /Parameters: Gadget-4 applies no minimum smoothing length"
    if flavour in ("Gadget-2", "GIZMO"):
        return "clamp", (f"{flavour} does not record MinGasHsmlFractional in its snapshots (pass the run's parameter "
                         "file, --params, or --h-min)")
    return None, f"not in the file (no {t.pwhere(key)})"


def _resolution_inputs(filename, flavour, t: "_Tables", types, code_units, a, hh, cosmological,
                       kernel, gamma_k, n_ngb, eta, sources, derivations) -> dict:
    res = {}
    gas = types.get("gas")
    if gas is not None and gas.mass_table:
        res["particle_mass"] = (float(gas.mass_table), "Header/MassTable[0]")
    elif gas is not None and "masses" in gas.fields:
        note = " (cell masses drift on a moving mesh)" if flavour == "Arepo" else ""
        res["particle_mass"] = ("median", f"median of PartType0/{gas.fields['masses'].dataset}{note}")
    else:
        res["particle_mass"] = (None, "not in the file (no gas masses)")
    length_to_pc = code_units["length"] / hh / float(convert(1.0, "pc", "cm"))
    eps, eps_src, mode, mode_src, gizmo_support = _softening(filename, flavour, t, a, cosmological,
                                                             gas.fields if gas is not None else {}, length_to_pc,
                                                             derivations)
    res["softening"] = ((eps * length_to_pc, eps_src) if eps else (None, eps_src))
    res["softening_mode"] = (mode, mode_src)
    if gizmo_support is not None:
        derivations["gas_force_support_pc"] = gizmo_support * length_to_pc * (a if cosmological else 1.0)
    res["h_min"] = _h_min(filename, flavour, t, eps, eps_src, gizmo_support, gamma_k, length_to_pc,
                          length_to_pc * (a if cosmological else 1.0), derivations)
    res["eta"] = (eta, sources.get("eta", f"not in the file ({sources['neighbours']})"))
    res["kernel"] = (kernel, sources["kernel"])
    res["neighbours"] = (n_ngb, sources["neighbours"])
    return res


class _Tables:
    """A file's Header, run-time parameters and compile options, with the run's own files (if given) behind them.

    The snapshot's own ``/Parameters`` (``/RuntimePars``) and ``/Config`` win over the parameter
    file and Config.sh the user passes; each value's source names where it came from.
    """

    def __init__(self, filename, flavour, handle, run_files: RunFiles | None):
        self.filename = filename
        self.header = _header(handle)
        self.file_params, self.group = _parameters(flavour, handle)
        self.file_config = read_attrs(handle.get("Config"))
        self.run = run_files or RunFiles()
        self.params = {**self.run.parameters, **self.file_params}
        self.config = {**self.run.config, **self.file_config}

    @property
    def config_where(self) -> str | None:
        """Where compile options come from: "/Config", the Config.sh given, or None when neither exists."""
        if self.file_config:
            return "/Config"
        return self.run.config_source("").strip() if self.run.config_file else None

    def pwhere(self, key: str) -> str:
        """The source of parameter ``key``."""
        if key in self.file_params or not self.run.parameter_file:
            return f"{self.group} {key}"
        return self.run.parameter_source(key)

    def pfile(self, key: str) -> str:
        """The file a bad value of parameter ``key`` is reported against."""
        return self.filename if key in self.file_params or not self.run.parameter_file else self.run.parameter_file

    def cwhere(self, key: str) -> str:
        """The source of compile option ``key``."""
        if key in self.file_config or not self.run.config_file:
            return f"Config {key}"
        return self.run.config_source(key)

    def cfile(self, key: str) -> str:
        """The file a bad value of compile option ``key`` is reported against."""
        return self.filename if key in self.file_config or not self.run.config_file else self.run.config_file


def read_metadata(files, handle, filename: str | None = None, units: dict | None = None,
                  run_files: RunFiles | None = None) -> SnapshotMetadata:
    """Read a Gadget-family snapshot's metadata (attributes, units, dataset names; no particle data).

    Parameters
    ----------
    files : sequence of str
        The snapshot's files, in order.
    handle : h5py.File
        The first file, open.
    filename : str, optional
        What the user opened, for messages.
    units : dict, optional
        Code units to use instead of the file's (or the Gadget-2 defaults): keys ``"length"``,
        ``"mass"``, ``"velocity"``, values CGS floats or unyt quantities.
    run_files : RunFiles, optional
        The run's parameter file and Config.sh, for what the snapshot does not record.

    Returns
    -------
    SnapshotMetadata

    Raises
    ------
    CorruptDataError
        A non-numeric or non-positive unit, header value or parameter; Coordinates not (N, 3)
        floats; a NaN, negative or (periodic) zero box.
    """
    filename = str(filename or files[0])
    flavour = detect_flavour(handle)
    if flavour is None:
        raise UnsupportedFormatError(filename, "no Gadget Header with NumPart_ThisFile: not a snapshot")
    t = _Tables(filename, flavour, handle, run_files)
    header, params = t.header, t.params
    code_units, units_src = _code_units(filename, flavour, handle, header, t.file_params, units, t.run)
    cosmological, cosmo_src = _is_cosmological(filename, flavour, header, params)
    a, z, cosmology, h, hh, time, time_src = _time_and_cosmology(filename, flavour, header, params, code_units,
                                                                 cosmological)
    sources = {"time": time_src, "units": units_src, "cosmological": cosmo_src, **_future_note(header, a, z, cosmological)}
    if t.run:
        sources["run_files"] = ", ".join(p for p in (t.run.parameter_file, t.run.config_file) if p)
    boxsize, periodic = _box_and_periodic(filename, flavour, t, code_units, a, hh, cosmological, sources)
    types = _particle_types(filename, flavour, files, header, code_units, a, hh, cosmological)
    kernel, gamma_k, n_ngb, eta, x_h, derivations = _hydro(filename, flavour, handle, t, sources)
    res = _resolution_inputs(filename, flavour, t, types, code_units, a, hh, cosmological,
                             kernel, gamma_k, n_ngb, eta, sources, derivations)
    unit_info = {"system": units_src, "length_cm": code_units["length"], "mass_g": code_units["mass"],
                 "velocity_cm_per_s": code_units["velocity"],
                 "time_s": code_units["length"] / code_units["velocity"], "little_h_applied": cosmological}
    return SnapshotMetadata(
        filename=filename, files=tuple(str(f) for f in files), code=flavour, time_Myr=time,
        redshift=z, scale_factor=a, little_h=h if (cosmological or "HubbleParam" in header) else None,
        boxsize_kpc=None if boxsize is None else tuple(float(v) for v in boxsize), periodic=periodic, cosmology=cosmology, units=freeze(unit_info), kernel=kernel,
        eta=eta, hydrogen_mass_fraction=x_h, parameters=freeze(params), hydro_scheme=freeze({}),
        particle_types=freeze(types), stored_h_convention="support", resolution_inputs=freeze(res),
        derivations=freeze(derivations), sources=freeze(sources),
    )


def _describe(flavour, group, code_units, a, h, cosmological) -> dict:
    fields = {}
    for path, dataset in _walk(group):
        if path in ("StellarFormationTime", "GFM_StellarFormationTime"):
            name = "birth_scale_factors" if cosmological else "birth_times"
        else:
            name = attribute_name(path)
        if name in fields:  # e.g. both Metallicity and GFM_Metallicity: keep the snake_case of the second
            name = attribute_name(path.replace("/", "_")) + "_" + path.split("/")[0].lower()
        fields[name] = _field_spec(flavour, path, dataset, code_units, a, h, cosmological, name)
    return fields


def _softening(filename, flavour, t: "_Tables", a, cosmological, gas_fields, length_to_pc, derivations):
    """Plummer-equivalent gas softening in code length units (comoving units / h removed later).

    Returns (eps or None, source, mode, mode source, GIZMO's gas kernel support ForceSoftening[0] or None).
    """
    params, config = t.params, t.config
    mode, mode_src = "constant", f"{flavour}: constant softening (no adaptive option in the file)"
    gizmo_support = None
    if flavour == "Arepo" and "ADAPTIVE_HYDRO_SOFTENING" in config:
        mode = "adaptive"
        table = arepo.adaptive_softening_parameters(t.pfile("GasSoftFactor"), params,
                                                    t.pwhere("GasSoftFactor").rsplit(" ", 1)[0])
        mode_src = (f"{t.cwhere('ADAPTIVE_HYDRO_SOFTENING')}: each cell's softening follows GasSoftFactor x its radius "
                    "/ 2.8 (grav_softening.c L106-L117), down to the floor")
        if table is not None:
            derivations["adaptive_softening"] = freeze({**table, "comoving_to_pc": length_to_pc * (a if cosmological
                                                                                                  else 1.0)})
            value = table["MinimumComovingHydroSoftening"] * (a if cosmological else 1.0)
            return (value, f"{t.pwhere('MinimumComovingHydroSoftening')} (the adaptive softening's floor; the softening "
                    "in effect is larger, see softening_in_effect)", mode, mode_src, None)
    if flavour == "GIZMO":
        kid = t.header.get("Kernel_Function_ID", 3)
        eps, gizmo_support, src = gizmo.softening_from_header(filename, t.header, kid)
        mode, mode_src = gizmo.adaptive_gravsoft(config, t.config_where, gas_fields)
        if gizmo_support is not None:
            if eps is None:
                return None, src, mode, mode_src, gizmo_support
            return eps * (a if cosmological else 1.0), src + (" x a" if cosmological else ""), mode, mode_src, \
                gizmo_support
    pairs = []
    if flavour in ("Gadget-4",):
        cls = int(params.get("SofteningClassOfPartType0", 0))
        pairs.append((f"SofteningComovingClass{cls}", f"SofteningMaxPhysClass{cls}"))
    if flavour == "Arepo":
        cls = int(params.get("SofteningTypeOfPartType0", 0))
        pairs.append((f"SofteningComovingType{cls}", f"SofteningMaxPhysType{cls}"))
    pairs += [("SofteningGas", "SofteningGasMaxPhys"), ("Softening_Type0", "Softening_Type0_MaxPhysLimit")]
    for comoving_key, max_key in pairs:
        if comoving_key in params:
            comoving = checks.number(t.pfile(comoving_key), t.pwhere(comoving_key), params[comoving_key])
            if comoving < 0:
                return None, f"{t.pwhere(comoving_key)} = {comoving:g} in the file is negative", mode, mode_src, None
            if cosmological and max_key in params:
                max_phys = checks.number(t.pfile(max_key), t.pwhere(max_key), params[max_key])
                if max_phys < 0:
                    return None, f"{t.pwhere(max_key)} = {max_phys:g} in the file is negative", mode, mode_src, None
                if a * comoving < max_phys:
                    return a * comoving, f"a x {t.pwhere(comoving_key)}", mode, mode_src, None
                return max_phys, t.pwhere(max_key), mode, mode_src, None
            return comoving * (a if cosmological else 1.0), t.pwhere(comoving_key), mode, mode_src, None
    where = t.group if not t.run.parameter_file else f"/{t.group} or {os.path.basename(t.run.parameter_file)}"
    if flavour in ("Gadget-2", "GIZMO") and not t.run.parameter_file:
        return None, (f"not in the file ({flavour} does not record its softening; pass the run's parameter file, "
                      "--params, or --softening)"), mode, mode_src, None
    return None, f"not in the file (no softening parameter in {where})", mode, mode_src, None
