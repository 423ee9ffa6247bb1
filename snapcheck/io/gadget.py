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

Physical values (per field): Gadget-4/Arepo ``to_cgs * a**a_scaling * h**h_scaling``; EAGLE
``CGSConversionFactor * a**aexp * h**hexp``; Gadget-2/GIZMO the code units with the Gadget-2
conventions of :data:`snapcheck.io._fields.GADGET_CONVENTIONS`.
"""

from __future__ import annotations

import math

import numpy as np
import unyt

from ..errors import CorruptDataError, FieldNotFoundError, InvalidParameterError, UnsupportedFormatError
from ..sph.kernels import get_kernel
from . import checks
from ._fields import DIMENSIONLESS_FIELDS, GADGET_CONVENTIONS, PART_TYPE_NAMES, attribute_name
from ._hdf5 import open_file, parse_parameter, read_attrs
from .metadata import FieldSpec, ParticleTypeInfo, SnapshotMetadata, freeze, unit_and_factor
from .mu import gadget_mu_recipe, mu_description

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
_GIZMO_KERNELS = {1: "cubic_spline", 2: "quintic_spline", 3: "wendland_c2", 4: "wendland_c4",
                  5: "wendland_c6"}
"""GIZMO ``KERNEL_FUNCTION`` values (users guide, Config options)."""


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
    if isinstance(value, unyt.unyt_array):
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


def _code_units(filename, flavour: str, handle, header: dict, params: dict, override: dict | None):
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
    """An astropy LambdaCDM from the Header/Parameters density parameters (each checked) and ``h``."""
    from astropy.cosmology import LambdaCDM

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
    return LambdaCDM(H0=100.0 * h, Om0=om, Ode0=ode, Ob0=ob, name="Gadget Header/Parameters")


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


def _kernel(flavour: str, config: dict, params: dict) -> tuple[str, str]:
    for flag, name in _KERNEL_FLAGS.items():
        if flag in config:
            return name, f"Config {flag}"
    if "KERNEL_FUNCTION" in config:
        try:
            return _GIZMO_KERNELS[int(config["KERNEL_FUNCTION"])], "Config KERNEL_FUNCTION"
        except (KeyError, ValueError):
            pass
    defaults = {
        "EAGLE": ("wendland_c2", "EAGLE's SPH (Anarchy) uses the Wendland C2 kernel (Schaye et al. 2015)"),
        "Gadget-4": ("cubic_spline", "Gadget-4 default (no *_KERNEL option in Config)"),
        "Gadget-2": ("cubic_spline", "Gadget-2/3 cubic spline kernel (Springel 2005)"),
        "GIZMO": ("cubic_spline", "GIZMO default KERNEL_FUNCTION=3 cubic spline (no Config in file)"),
        "Arepo": ("cubic_spline", "Arepo has no SPH kernel: cubic spline assumed for density recomputation"),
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
        time = unyt.unyt_quantity(float(cosmology.age(z).to("Myr").value), "Myr")
        return a, z, cosmology, h, h, time, "age of the universe at Header/Redshift from the file's cosmology"
    t_unit = code_units["length"] / code_units["velocity"]
    time = unyt.unyt_quantity(_header_number(filename, header, "Time", 0.0) * t_unit, "s").to("Myr")
    return 1.0, None, None, h, 1.0, time, "Header/Time x UnitLength/UnitVelocity"


def _future_note(header: dict, a: float, z, cosmological: bool) -> dict:
    """``{"scale_factor_note": ...}`` for a comoving output with a > 1 (negative redshift), else ``{}``."""
    if not cosmological or not a > 1.0:
        return {}
    key = "ExpansionFactor" if "ExpansionFactor" in header else "Time"
    return {"scale_factor_note": checks.future_note(f"Header/{key}", a, z)}


def _box_and_periodic(filename, flavour, header, params, config, code_units, a, hh, cosmological, sources):
    """Physical box (kpc, or None) and periodicity; a NaN, negative or (periodic) zero box is refused."""
    box = header.get("BoxSize", params.get("BoxSize"))
    periodic_flag = ("PERIODIC" in config or flavour == "EAGLE") if config else None
    boxsize = None
    if box is not None:
        values = np.asarray(box)
        zero = values.dtype.kind in "biuf" and values.size and np.all(values == 0)
        if not (zero and not periodic_flag):  # Gadget-2 writes BoxSize 0 for open boundaries
            arr = checks.check_boxsize(filename, "/Header/BoxSize", box)
            with np.errstate(over="ignore"):  # an overflow is caught just below, with the file's name
                boxsize = unyt.unyt_array(arr * code_units["length"] * (a / hh if cosmological else 1.0), "cm").to("kpc")
            checks.box_in_range(filename, "/Header/BoxSize x UnitLength", boxsize)
            sources["boxsize"] = "Header/BoxSize x UnitLength" + (" x a / h" if cosmological else "")
    if periodic_flag is not None:
        sources["periodic"] = "Config PERIODIC" if "PERIODIC" in config else "no PERIODIC in Config"
        return boxsize, periodic_flag and boxsize is not None
    sources["periodic"] = "assumed from Header/BoxSize > 0 (no Config group)"
    return boxsize, boxsize is not None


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
                mt = float(unyt.unyt_quantity(mt_cgs, "g").to("Msun").v)
        name = names.get(index, key.lower())
        types[name] = ParticleTypeInfo(name, key, counts, freeze(dict(groups.get(key, {}))), mt)
    return types


def _hydro(filename, flavour, handle, params, params_src, config, sources) -> tuple:
    """Kernel, eta (from DesNumNgb), X_H and the temperature recipe (mu, gamma, isothermal)."""
    kernel, sources["kernel"] = _kernel(flavour, config, params)
    gamma_k = get_kernel(kernel).gamma_k
    eta = None
    if "DesNumNgb" in params:
        n_ngb = checks.positive_number(filename, f"/{params_src} DesNumNgb", params["DesNumNgb"])
        if not 1.0 < n_ngb <= 1e4:
            raise CorruptDataError(filename, f"/{params_src} DesNumNgb: {n_ngb!r}, a neighbour number must lie in (1, 1e4]")
        eta = (3.0 * n_ngb / (4.0 * math.pi)) ** (1.0 / 3.0) / gamma_k
        sources["eta"] = f"{params_src} DesNumNgb = {n_ngb:g}: eta = (3 N / 4 pi)^(1/3) / gamma_k"
    x_h = None
    chemistry = read_attrs(handle.get("Parameters/ChemicalElements")) if flavour == "EAGLE" else {}
    for key in ("InitAbundance_Hydrogen", "HYDROGEN_MASSFRAC"):
        for where, table in ((params_src, params), ("Config", config), ("Parameters/ChemicalElements", chemistry)):
            if key in table and x_h is None:
                x_h = checks.number(filename, f"/{where} {key}", table[key])
                sources["hydrogen_mass_fraction"] = f"{where} {key}"
    recipe = gadget_mu_recipe(flavour, x_h, sources.get("hydrogen_mass_fraction"))
    sources["mu"] = mu_description(recipe, False)
    gamma = params.get("GAMMA", config.get("GAMMA", 5.0 / 3.0))
    derivations = {"isothermal_eqs": "ISOTHERM_EQS" in config, "mu": freeze(recipe),
                   "adiabatic_index": checks.number(filename, "GAMMA", gamma) if gamma else 5.0 / 3.0}
    return kernel, gamma_k, eta, x_h, derivations


def _resolution_inputs(filename, flavour, params, params_src, config, types, code_units, a, hh, cosmological,
                       kernel, gamma_k, eta, sources) -> dict:
    res = {}
    gas = types.get("gas")
    if gas is not None and gas.mass_table:
        res["particle_mass"] = (unyt.unyt_quantity(gas.mass_table, "Msun"), "Header/MassTable[0]")
    elif gas is not None and "masses" in gas.fields:
        res["particle_mass"] = ("median", f"median of PartType0/{gas.fields['masses'].dataset}")
    else:
        res["particle_mass"] = (None, "not in the file (no gas masses)")
    eps, eps_src, mode, mode_src = _softening(filename, flavour, params, params_src, config, a, cosmological)
    length_to_pc = code_units["length"] / hh / float(unyt.unyt_quantity(1, "pc").in_cgs().v)
    res["softening"] = ((unyt.unyt_quantity(eps * length_to_pc, "pc"), eps_src) if eps else (None, eps_src))
    res["softening_mode"] = (mode, mode_src)
    if "MinGasHsmlFractional" in params and eps:
        frac = checks.number(filename, f"/{params_src} MinGasHsmlFractional", params["MinGasHsmlFractional"])
        support = frac * _GADGET_FORCE_SOFTENING_PER_EPS * eps * length_to_pc
        res["h_min"] = (unyt.unyt_quantity(support / gamma_k, "pc"),
                        f"{params_src} MinGasHsmlFractional = {frac:g}: support = frac x 2.8 eps, h_min = support / gamma_k")
    elif flavour == "Gadget-4":
        res["h_min"] = (unyt.unyt_quantity(0.0, "pc"),
                        "no MinGasHsmlFractional in /Parameters: Gadget-4 applies no minimum smoothing length")
    elif flavour == "Arepo":
        res["h_min"] = (unyt.unyt_quantity(0.0, "pc"), "Arepo moving mesh: no minimum cell (smoothing) size")
    else:
        res["h_min"] = (None, f"not in the file (no {params_src} MinGasHsmlFractional)")
    res["eta"] = (eta, sources.get("eta", f"not in the file (no {params_src} DesNumNgb)"))
    res["kernel"] = (kernel, sources["kernel"])
    return res


def read_metadata(files, handle, filename: str | None = None, units: dict | None = None) -> SnapshotMetadata:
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
    header = _header(handle)
    config = read_attrs(handle.get("Config"))
    params, params_src = _parameters(flavour, handle)
    code_units, units_src = _code_units(filename, flavour, handle, header, params, units)
    cosmological, cosmo_src = _is_cosmological(filename, flavour, header, params)
    a, z, cosmology, h, hh, time, time_src = _time_and_cosmology(filename, flavour, header, params, code_units,
                                                                 cosmological)
    sources = {"time": time_src, "units": units_src, "cosmological": cosmo_src, **_future_note(header, a, z, cosmological)}
    boxsize, periodic = _box_and_periodic(filename, flavour, header, params, config, code_units, a, hh,
                                          cosmological, sources)
    types = _particle_types(filename, flavour, files, header, code_units, a, hh, cosmological)
    kernel, gamma_k, eta, x_h, derivations = _hydro(filename, flavour, handle, params, params_src, config, sources)
    res = _resolution_inputs(filename, flavour, params, params_src, config, types, code_units, a, hh, cosmological,
                             kernel, gamma_k, eta, sources)
    unit_info = {"system": units_src, "length_cm": code_units["length"], "mass_g": code_units["mass"],
                 "velocity_cm_per_s": code_units["velocity"],
                 "time_s": code_units["length"] / code_units["velocity"], "little_h_applied": cosmological}
    return SnapshotMetadata(
        filename=filename, files=tuple(str(f) for f in files), code=flavour, time=time,
        redshift=z, scale_factor=a, little_h=h if (cosmological or "HubbleParam" in header) else None,
        boxsize=boxsize, periodic=periodic, cosmology=cosmology, units=freeze(unit_info), kernel=kernel,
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


def _softening(filename, flavour, params, src, config, a, cosmological):
    """Plummer-equivalent gas softening in code length units (comoving units / h removed later)."""
    mode, mode_src = "constant", f"{flavour}: constant softening (no adaptive option in the file)"
    if flavour == "Arepo" and "ADAPTIVE_HYDRO_SOFTENING" in config:
        mode, mode_src = "adaptive", "Config ADAPTIVE_HYDRO_SOFTENING"
        if "MinimumComovingHydroSoftening" in params:
            value = float(params["MinimumComovingHydroSoftening"]) * (a if cosmological else 1.0)
            return value, f"{src} MinimumComovingHydroSoftening (floor)", mode, mode_src
    if flavour == "GIZMO" and any(k.startswith("ADAPTIVE_GRAVSOFT") for k in config):
        mode, mode_src = "adaptive", "Config ADAPTIVE_GRAVSOFT_*"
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
            comoving = checks.number(filename, f"/{src} {comoving_key}", params[comoving_key])
            if comoving < 0:
                return None, f"{src} {comoving_key} = {comoving:g} in the file is negative", mode, mode_src
            if cosmological and max_key in params:
                max_phys = checks.number(filename, f"/{src} {max_key}", params[max_key])
                if max_phys < 0:
                    return None, f"{src} {max_key} = {max_phys:g} in the file is negative", mode, mode_src
                if a * comoving < max_phys:
                    return a * comoving, f"a x {src} {comoving_key}", mode, mode_src
                return max_phys, f"{src} {max_key}", mode, mode_src
            return comoving * (a if cosmological else 1.0), f"{src} {comoving_key}", mode, mode_src
    return None, f"not in the file (no softening parameter in {src})", mode, mode_src
