"""SWIFT snapshots (and SWIFT-format initial conditions): detection and metadata.

Units come from the file itself: the base units in ``/Units`` (not ``/InternalCodeUnits``, which
SWIFT may set differently from the snapshot units) raised to each dataset's ``U_L``, ``U_M``,
``U_t``, ``U_T``, ``U_I`` exponents, times ``a**(a-scale exponent)`` unless the dataset says
``Value stored as physical``. Values of ``/GravityScheme``, ``/HydroScheme`` and ``/Parameters``
are in internal units and use ``/InternalCodeUnits``. A file without ``/Units`` is refused.

Resolution metadata (Ploeckinger et al. 2023, sec. 3.1). The rule: the Plummer-equivalent baryon
softening is ``min(a eps_comoving, eps_max_physical)`` (the maximal physical one in
non-cosmological runs), ``h_min = SPH:h_min_ratio * 3 eps / gamma_k`` and
``eta = SPH:resolution_eta``. SWIFT updates the softening and h_min once per time-step, with the
scale factor at the end of that step, not at the output time (``src/engine.c``,
``gravity_props_update`` in ``src/gravity_properties.c``, ``hydro_props_update`` in
``src/hydro_properties.c``), so a mid-run output of a cosmological run carries values up to
~1e-4 away from the rule evaluated with the header's scale factor. The value *in effect* is read
from the gas ``Softenings`` dataset (SWIFT's comoving Plummer epsilon of that step); without it
the run's own clamp (the minimum ``SmoothingLengths`` when particles sit at h_min) is used, and
the header-a rule is the last fallback. Every choice is recorded in the resolution sources.

Mean molecular weight (SWIFT ``src/hydro_properties.c``, ``hydro_props_init``:
``mu_neutral = 4 / (1 + 3 X_H)``, ``mu_ionised = 4 / (8 - 5 (1 - X_H))``; temperature regime as in
``cooling_get_temperature`` of ``src/cooling/const_lambda/cooling.h`` and
``src/cooling/none/cooling.h``): ``T/mu = (gamma - 1) u m_p / k_B``; T = mu_ionised T/mu above
``(T_tr + 1) / mu_ionised``, mu_neutral T/mu below ``(T_tr - 1) / mu_neutral``, else T_tr, with
``T_tr`` = ``SPH:H_ionization_temperature`` (default 1e4 K) and the proton mass and k_B from the
file's ``/PhysicalConstants/CGS``.

Kernel: ``HydroScheme/Kernel function``; for files without ``/HydroScheme`` (stand-alone FoF
outputs) the ``--with-kernel=`` option of ``Code/Configuration options``, else SWIFT's default,
the cubic spline (``configure.ac``).

References
----------
Schaller M. et al. (2024), MNRAS 530, 2378: SWIFT.
"""

from __future__ import annotations

import math
import re

import numpy as np

from ..errors import CorruptDataError, FieldNotFoundError, InvalidParameterError, UnsupportedFormatError
from ..sph.kernels import get_kernel
from ..units import K_B_CGS, M_P_G, convert
from . import checks
from ._fields import PART_TYPE_NAMES, attribute_name
from ._hdf5 import decode, get_attr, open_file, parse_parameter, read_attrs
from .metadata import Cosmology, FieldSpec, ParticleTypeInfo, SnapshotMetadata, freeze, unit_and_factor
from .mu import SWIFT_DEFAULT_H_IONIZATION_K, SWIFT_DEFAULT_X_H, SwiftMu

__all__ = ["is_swift", "read_metadata", "SWIFT_DEFAULT_KERNEL", "SOFTENING_IN_EFFECT_RTOL",
           "H_MIN_CLAMP_RTOL"]

SWIFT_DEFAULT_KERNEL = "cubic_spline"
"""SWIFT's kernel when ``./configure`` is given no ``--with-kernel`` (SWIFT ``configure.ac``)."""

SOFTENING_IN_EFFECT_RTOL = 1e-2
"""The per-step softening read from ``Softenings`` is used only within this of the header-a rule;
a larger difference means the dataset holds something else (adaptive softening) and the rule is used."""

H_MIN_CLAMP_RTOL = 1e-3
"""The minimum stored h is taken as the run's own clamp only within this of the header-a rule."""

_BASE_KEYS = {
    "mass": "Unit mass in cgs (U_M)",
    "length": "Unit length in cgs (U_L)",
    "time": "Unit time in cgs (U_t)",
    "temperature": "Unit temperature in cgs (U_T)",
    "current": "Unit current in cgs (U_I)",
}
_EXPONENT_KEYS = {"mass": "U_M exponent", "length": "U_L exponent", "time": "U_t exponent",
                  "temperature": "U_T exponent", "current": "U_I exponent"}

# Dimension (L, M, t) of the datasets of SWIFT initial conditions, which carry no unit attributes
_IC_DIMENSIONS = {
    "Coordinates": (1, 0, 0), "Velocities": (1, 0, -1), "Masses": (0, 1, 0),
    "SmoothingLength": (1, 0, 0), "SmoothingLengths": (1, 0, 0), "InternalEnergy": (2, 0, -2),
    "InternalEnergies": (2, 0, -2), "Density": (-3, 1, 0), "Densities": (-3, 1, 0),
    "ParticleIDs": (0, 0, 0),
}

_SOFTENING_KEYS = {
    "comoving": (("GravityScheme", "Comoving baryon softening length (Plummer equivalent) [internal units]"),
                 ("GravityScheme", "Comoving softening length (Plummer equivalent) [internal units]"),
                 ("Parameters", "Gravity:comoving_baryon_softening"),
                 ("Parameters", "Gravity:comoving_softening")),
    "max_physical": (("GravityScheme", "Maximal physical baryon softening length (Plummer equivalent) [internal units]"),
                     ("GravityScheme", "Maximal physical softening length (Plummer equivalent) [internal units]"),
                     ("Parameters", "Gravity:max_physical_baryon_softening"),
                     ("Parameters", "Gravity:max_physical_softening")),
}
"""Where SWIFT records the baryon softening, newest names first (older versions had one softening)."""


def is_swift(handle) -> bool:
    """Whether an open HDF5 file is a SWIFT snapshot (``Header/Code`` = SWIFT) or SWIFT ICs.

    SWIFT initial conditions have no ``Code`` attribute; they are recognised by a ``/Units``
    group with SWIFT's attribute names and a ``Header`` without Gadget's unit parameters.
    """
    header = handle.get("Header")
    if header is None:
        return False
    code = decode(header.attrs.get("Code", b""))
    if isinstance(code, str) and code.strip().upper() == "SWIFT":
        return True
    units = handle.get("Units")
    return units is not None and "Unit length in cgs (U_L)" in units.attrs and "RuntimePars" not in handle


# ---- units, header, cosmology -----------------------------------------------------------------
def _base_units(filename, handle, group: str) -> dict[str, float]:
    """The five base units of ``/Units`` (or ``/InternalCodeUnits``), each validated as > 0."""
    if group not in handle:
        raise FieldNotFoundError(filename, "/", group, hint="a SWIFT file records its unit system there; "
                                 "without it the values cannot be converted")
    attrs = read_attrs(handle[group])
    out = {}
    for kind, key in _BASE_KEYS.items():
        value = get_attr(attrs, key)
        if value is None:
            if kind in ("mass", "length", "time"):
                raise FieldNotFoundError(filename, f"/{group}", key)
            out[kind] = 1.0
        else:
            out[kind] = checks.unit_factor(filename, f"/{group} '{key}'", value)
    return out


def _header_value(filename, header: dict, key: str, default=None, *, integer: bool = False):
    value = get_attr(header, key)
    if value is None:
        return default
    return checks.number(filename, f"/Header/{key}", value, integer=integer)


def _cosmology(filename, attrs: dict):
    """The run's :class:`~snapcheck.io.metadata.Cosmology` from SWIFT's ``/Cosmology`` group (None: not cosmological)."""
    if not attrs or not checks.number(filename, "/Cosmology 'Cosmological run'",
                                      get_attr(attrs, "Cosmological run", default=0), integer=True):
        return None

    def value(key, default=0.0):
        got = get_attr(attrs, key)
        return default if got is None else checks.number(filename, f"/Cosmology '{key}'", got)

    h = checks.positive_number(filename, "/Cosmology 'h'", get_attr(attrs, "h"))
    om = value("Omega_m") or value("Omega_cdm") + value("Omega_b")
    w0, wa = value("w_0", -1.0), value("w_a", 0.0)
    if w0 == 0.0 and wa == 0.0:  # SWIFT writes w_0 = 0 in some versions when unset
        w0 = value("w", -1.0)
    kw = (("H0", 100.0 * h), ("Om0", om), ("Ode0", value("Omega_lambda")), ("Ob0", value("Omega_b")),
          ("Tcmb0", value("T_CMB_0 [K]")), ("name", "SWIFT /Cosmology"))
    if w0 != -1.0 or wa != 0.0:
        return Cosmology("w0waCDM", (("w0", w0), ("wa", wa), *kw))
    return Cosmology("LambdaCDM", kw)


def _time_box_periodic(filename, header: dict, params: dict, base: dict, a: float, cosmological: bool):
    """Time (Myr), physical box (kpc) and periodicity, each with its source."""
    sources = {}
    time_value = _header_value(filename, header, "Time", 0.0)
    time = float(convert(time_value * base["time"], "s", "Myr"))
    sources["time"] = "Header/Time x /Units U_t"
    boxsize = None
    if "BoxSize" in header:
        box = checks.check_boxsize(filename, "/Header/BoxSize", header["BoxSize"])
        with np.errstate(over="ignore"):  # an overflow is caught just below, with the file's name
            boxsize = np.asarray(convert(np.asarray(box * base["length"] * (a if cosmological else 1.0),
                                                    dtype=np.float64), "cm", "kpc"))
        checks.box_in_range(filename, "/Header/BoxSize x /Units U_L", boxsize)
        sources["boxsize"] = "Header/BoxSize x /Units U_L" + (" x a" if cosmological else "")
    periodic_param = params.get("InitialConditions:periodic")
    if periodic_param is not None:
        periodic = bool(checks.number(filename, "/Parameters InitialConditions:periodic", periodic_param, integer=True))
        sources["periodic"] = "Parameters InitialConditions:periodic"
    else:
        periodic = boxsize is not None
        sources["periodic"] = "assumed from Header/BoxSize (no InitialConditions:periodic)"
    return time, boxsize, periodic, sources


# ---- particle types and fields ------------------------------------------------------------------
def _field_spec(name: str, dataset, base: dict, a: float, h: float) -> FieldSpec:
    attrs = read_attrs(dataset)
    shape = tuple(dataset.shape[1:])
    path = dataset.name.split("/", 2)[-1]
    if dataset.dtype.kind != "f":
        return FieldSpec(name, path, "dimensionless", 1.0, False, shape, "integer, no unit",
                         str(attrs.get("Description", "")))
    if "U_L exponent" in attrs:
        filename = dataset.file.filename
        exps = {k: checks.unit_exponent(filename, f"{dataset.name} '{key}'", attrs.get(key, 0.0))
                for k, key in _EXPONENT_KEYS.items()}
        _check_dimension(filename, dataset.name, exps)
        cgs = math.prod(base[k] ** e for k, e in exps.items())
        a_exp = checks.number(filename, f"{dataset.name} 'a-scale exponent'", get_attr(attrs, "a-scale exponent", default=0.0))
        h_exp = checks.number(filename, f"{dataset.name} 'h-scale exponent'", get_attr(attrs, "h-scale exponent", default=0.0))
        physical = checks.number(filename, f"{dataset.name} 'Value stored as physical'",
                                 get_attr(attrs, "Value stored as physical", default=0), integer=True)
        cosmo = (1.0 if physical else a ** a_exp) * h ** h_exp
        unit, factor = unit_and_factor(cgs * cosmo, exps["length"], exps["mass"], exps["time"],
                                       exps["temperature"], exps["current"])
        text = (f"/Units U_L^{exps['length']:g} U_M^{exps['mass']:g} U_t^{exps['time']:g} "
                f"U_T^{exps['temperature']:g}" + ("" if physical else f" a^{a_exp:g}") + f" -> {unit}")
        return FieldSpec(name, path, unit, factor, True, shape, text, str(attrs.get("Description", "")),
                         a_exponent=0.0 if physical else a_exp, h_exponent=h_exp)
    dims = _IC_DIMENSIONS.get(dataset.name.rsplit("/", 1)[-1])
    if dims is None:
        return FieldSpec(name, path, "dimensionless", 1.0, True, shape,
                         "no unit attributes in the file: returned as stored", "")
    cgs = base["length"] ** dims[0] * base["mass"] ** dims[1] * base["time"] ** dims[2]
    a_exp = float(dims[0]) if dims[0] > 0 else 0.0
    unit, factor = unit_and_factor(cgs * a ** a_exp, *dims)
    return FieldSpec(name, path, unit, factor, True, shape,
                     f"SWIFT IC convention for {dataset.name.rsplit('/', 1)[-1]} with /Units -> {unit}", "",
                     a_exponent=a_exp)


def _check_dimension(filename, dataset_name: str, exps: dict) -> None:
    """The unit exponents of a dataset snapcheck reads by name must give its dimension (Coordinates a length)."""
    dims = _IC_DIMENSIONS.get(dataset_name.rsplit("/", 1)[-1])
    if dims is None:
        return
    got = (exps["length"], exps["mass"], exps["time"])
    if got != tuple(float(d) for d in dims) or exps["temperature"] != 0 or exps["current"] != 0:
        raise CorruptDataError(filename, f"{dataset_name}: unit exponents U_L^{got[0]:g} U_M^{got[1]:g} "
                               f"U_t^{got[2]:g} U_T^{exps['temperature']:g} U_I^{exps['current']:g}, expected "
                               f"U_L^{dims[0]} U_M^{dims[1]} U_t^{dims[2]}")


def _counts(filename, files, header: dict, ntypes: int) -> list[np.ndarray]:
    """Particle counts per file (``NumPart_ThisFile``), validated."""
    if len(files) == 1:
        return [checks.header_counts(filename, header, ntypes)]
    out = []
    for path in files:
        with open_file(path) as fh:
            out.append(checks.header_counts(path, read_attrs(fh.get("Header")), ntypes))
    return out


def _check_member_coordinates(files, group_name: str, counts) -> None:
    """Every member of a distributed snapshot: Coordinates (N, 3) floats with the header's N rows."""
    if len(files) < 2:
        return
    for path, n in zip(files, counts, strict=True):
        if n > 0:
            with open_file(path) as fh:
                ds = fh.get(f"{group_name}/Coordinates")
                if ds is None:
                    raise FieldNotFoundError(path, f"/{group_name}", "Coordinates")
                checks.check_vector_dataset(path, ds, n)


def _particle_types(filename, files, handle, header: dict, base: dict, a: float, h: float) -> dict:
    """Particle type name -> ParticleTypeInfo, with each group's fields described."""
    names = PART_TYPE_NAMES["SWIFT"]
    ntypes = _header_value(filename, header, "NumPartTypes", 7, integer=True)
    per_file = _counts(filename, files, header, ntypes)
    types = {}
    for index in range(ntypes):
        group_name = f"PartType{index}"
        counts = tuple(int(c[index]) if index < len(c) else 0 for c in per_file)
        group = handle.get(group_name)
        if group is None and sum(counts) == 0:
            continue
        fields = {}
        if group is not None:
            if "Coordinates" in group and sum(counts):
                checks.check_vector_dataset(filename, group["Coordinates"],
                                            sum(counts) if len(files) == 1 else None)
            _check_member_coordinates(files, group_name, counts)
            for key, obj in group.items():
                if not hasattr(obj, "dtype"):
                    continue
                name = "smoothing_lengths" if key == "SmoothingLength" else attribute_name(key)  # SWIFT ICs store h
                fields[name] = _field_spec(name, obj, base, a, h)
        name = names.get(index, group_name.lower())
        types[name] = ParticleTypeInfo(name, group_name, counts, freeze(fields))
    return types


# ---- hydro scheme: kernel, eta, composition, equation of state, mu ------------------------------
def _kernel(handle, hydro: dict) -> tuple[str | None, str]:
    """Kernel name and source: HydroScheme, else ``--with-kernel=``, else SWIFT's default."""
    text = get_attr(hydro, "Kernel function")
    if text:
        try:
            return get_kernel(re.sub(r"\s*\(.*?\)", "", str(text))).name, "HydroScheme 'Kernel function'"
        except InvalidParameterError as exc:
            raise CorruptDataError(handle.filename, f"/HydroScheme 'Kernel function': {exc}") from None
    config = str(read_attrs(handle.get("Code")).get("Configuration options", ""))
    match = re.search(r"--with-kernel=([\w-]+)", config)
    if match:
        try:
            return (get_kernel(match.group(1)).name,
                    f"Code 'Configuration options' --with-kernel={match.group(1)} (no /HydroScheme)")
        except InvalidParameterError:
            return None, f"Code 'Configuration options' --with-kernel={match.group(1)}: not a kernel snapcheck has"
    where = "no --with-kernel in Code 'Configuration options'" if config else "no /HydroScheme, no Code group"
    return SWIFT_DEFAULT_KERNEL, f"SWIFT default kernel, the cubic spline ({where})"


def _composition(filename, hydro: dict, params: dict, constants: dict) -> tuple[float, SwiftMu, dict]:
    """The snapshot's hydrogen mass fraction and its SWIFT mu, with their sources.

    X_H from ``SPH:H_mass_fraction``, else the HydroScheme's, else 1 - the file's primordial He
    fraction, else SWIFT's default 1 - 0.248 (:data:`snapcheck.io.mu.SWIFT_DEFAULT_X_H`).

    Examples
    --------
    >>> x_h, mu, sources = _composition("snap.hdf5", {}, {}, {})
    >>> x_h, mu.transition_K, round(mu.neutral, 4), sources["hydrogen_mass_fraction"][:36]
    (0.752, 10000.0, 1.2285, "SWIFT's default 1 - primordial He fr")
    """
    sources = {}
    if "SPH:H_mass_fraction" in params:
        x_h = checks.number(filename, "/Parameters SPH:H_mass_fraction", params["SPH:H_mass_fraction"])
        sources["hydrogen_mass_fraction"] = "Parameters SPH:H_mass_fraction"
    elif get_attr(hydro, "Hydrogen mass fraction") is not None:
        x_h = checks.number(filename, "/HydroScheme 'Hydrogen mass fraction'", get_attr(hydro, "Hydrogen mass fraction"))
        sources["hydrogen_mass_fraction"] = "HydroScheme 'Hydrogen mass fraction'"
    elif "primordial_He_fraction" in constants:
        x_h = 1.0 - checks.number(filename, "/PhysicalConstants/CGS primordial_He_fraction",
                                  constants["primordial_He_fraction"])
        sources["hydrogen_mass_fraction"] = "1 - PhysicalConstants/CGS primordial_He_fraction (SWIFT's default)"
    else:  # SWIFT's own default, hydro_props_init: 1 - const_primordial_He_fraction
        x_h = SWIFT_DEFAULT_X_H
        sources["hydrogen_mass_fraction"] = ("SWIFT's default 1 - primordial He fraction 0.248 (src/hydro_properties.c "
                                             "L150-L153, src/physical_constants_cgs.h L144; the file records none)")
    if "SPH:H_ionization_temperature" in params:
        t_tr = checks.number(filename, "/Parameters SPH:H_ionization_temperature", params["SPH:H_ionization_temperature"])
        t_src = "Parameters SPH:H_ionization_temperature"
    elif get_attr(hydro, "Hydrogen ionization transition temperature") is not None:
        t_tr = float(get_attr(hydro, "Hydrogen ionization transition temperature"))
        t_src = "HydroScheme 'Hydrogen ionization transition temperature'"
    else:
        t_tr, t_src = SWIFT_DEFAULT_H_IONIZATION_K, "SWIFT default 1e4 K"
    m_p = constants.get("proton_mass")
    k_b = constants.get("boltzmann_k")
    mu = SwiftMu(hydrogen_mass_fraction=x_h, transition_K=t_tr, transition_source=t_src,
                 proton_mass_g=float(m_p) if m_p is not None else M_P_G,
                 boltzmann_cgs=float(k_b) if k_b is not None else K_B_CGS,
                 constants_source="PhysicalConstants/CGS proton_mass, boltzmann_k" if m_p is not None and k_b is not None
                 else "unyt proton mass and k_B (no /PhysicalConstants/CGS)")
    sources["mu"] = mu.description()
    return x_h, mu, sources


def _hydro(filename, handle, hydro: dict, params: dict, internal: dict):
    """Kernel, eta, X_H, equation of state and mu: (values, derivations, sources)."""
    sources = {}
    kernel, sources["kernel"] = _kernel(handle, hydro)
    if "SPH:resolution_eta" in params:
        eta = checks.positive_number(filename, "/Parameters SPH:resolution_eta", params["SPH:resolution_eta"])
        sources["eta"] = "Parameters SPH:resolution_eta"
    elif get_attr(hydro, "Kernel eta") is not None:
        eta = float(np.float32(checks.positive_number(filename, "/HydroScheme 'Kernel eta'", get_attr(hydro, "Kernel eta"))))
        sources["eta"] = "HydroScheme 'Kernel eta'"
    else:
        eta = None
    constants = read_attrs(handle.get("PhysicalConstants/CGS"))
    x_h, mu, more = _composition(filename, hydro, params, constants)
    sources.update(more)
    derivations = {"mu": mu}
    eos = str(get_attr(hydro, "Equation of state", default="") or "")
    derivations["equation_of_state"] = eos or None
    gamma = get_attr(hydro, "Adiabatic index")
    gamma = params.get("EoS:isothermal_gamma", gamma)
    derivations["adiabatic_index"] = checks.positive_number(filename, "/HydroScheme 'Adiabatic index'", gamma) \
        if gamma is not None else None
    if "isothermal" in eos.lower():
        u_internal = params.get("EoS:isothermal_internal_energy")
        src = "Parameters EoS:isothermal_internal_energy"
        if u_internal is None:
            u_internal, src = get_attr(hydro, "Thermal energy per unit mass"), "HydroScheme 'Thermal energy per unit mass'"
        if u_internal is not None:
            u_cgs = checks.number(filename, f"/{src}", u_internal) * internal["length"] ** 2 / internal["time"] ** 2
            # (u in km^2/s^2, source)
            derivations["isothermal_specific_energy"] = (float(convert(u_cgs, "cm**2/s**2", "km**2/s**2")), src)
    return (kernel, eta, x_h), derivations, sources


# ---- resolution inputs ----------------------------------------------------------------------------
def _softening_parameter(filename, gravity: dict, params: dict, kind: str):
    """(value in internal units, source) of the comoving or maximal physical baryon softening."""
    for group, key in _SOFTENING_KEYS[kind]:
        table = gravity if group == "GravityScheme" else params
        value = get_attr(table, key) if group == "GravityScheme" else table.get(key)
        if value is not None:
            label = key.replace(" [internal units]", "")
            where = f"GravityScheme '{label}'" if group == "GravityScheme" else f"Parameters {key}"
            return checks.number(filename, f"/{where}", value), where
    return None, None


def _softening_rule(filename, gravity, params, a: float, cosmological: bool, length_cm: float):
    """The header-a rule: (physical Plummer eps in cm or None, source, regime)."""
    comoving, c_src = _softening_parameter(filename, gravity, params, "comoving")
    max_phys, m_src = _softening_parameter(filename, gravity, params, "max_physical")
    for value, src in ((comoving, c_src), (max_phys, m_src)):
        if value is not None and value < 0:
            return None, f"{src} = {value:g} in the file is negative", None
    if cosmological and comoving is not None and max_phys is not None:
        if a * comoving < max_phys:
            return a * comoving * length_cm, f"a x {c_src}", "comoving"
        return max_phys * length_cm, m_src, "max_physical"
    if max_phys is not None and max_phys > 0:
        return max_phys * length_cm, m_src + ("" if cosmological else " (non-cosmological run)"), "max_physical"
    if comoving is not None and comoving > 0:
        return comoving * (a if cosmological else 1.0) * length_cm, c_src, "comoving"
    return None, "not in the file (no GravityScheme softening)", None


def _softening_from_dataset(filename, files, types: dict) -> float | None:
    """SWIFT's per-step gas softening, physical kpc, from the first gas row of ``Softenings``."""
    gas = types.get("gas")
    if gas is None or "softenings" not in gas.fields:
        return None
    spec = gas.fields["softenings"]
    for path, n in zip(files, gas.counts, strict=True):
        if n <= 0:
            continue
        with open_file(path) as fh:
            value = float(fh[f"{gas.group}/{spec.dataset}"][0])
        if not (math.isfinite(value) and value > 0):
            raise CorruptDataError(path, f"/{gas.group}/{spec.dataset}: first value {value!r}, must be positive")
        return value * spec.factor
    return None


def _softening_in_effect(filename, files, types, rule_cm, rule_src, regime, cosmological, adaptive):
    """(eps in pc or None, source, clamp flag) for the softening in effect at this output."""
    if rule_cm is None:
        return None, rule_src, False
    rule = float(convert(rule_cm, "cm", "pc"))
    if not cosmological or adaptive:
        return rule, rule_src, False
    from_file = _softening_from_dataset(filename, files, types)
    rule_text = f"header-a rule ({rule_src}) gives {float(rule):.6g} pc"
    if from_file is not None:
        eps = float(convert(from_file, "kpc", "pc"))
        if abs(float(eps) / float(rule) - 1.0) <= SOFTENING_IN_EFFECT_RTOL:
            return eps, (f"in effect at this output: PartType0/Softenings (SWIFT's comoving Plummer eps of the last "
                         f"step) x a = {float(eps):.6g} pc; {rule_text}"), False
        return rule, (f"{rule_text}; PartType0/Softenings x a = {float(eps):.6g} pc differs by more than "
                      f"{SOFTENING_IN_EFFECT_RTOL:g}, not used"), False
    clamp = regime == "max_physical"
    return rule, (f"{rule_src} (header-a rule; no PartType0/Softenings" +
                  ("; h_min from the run's own clamp when particles sit at it)" if clamp else ")")), clamp


_ADAPTIVE_DEFAULT_MAX = 1e37
"""Above this, ``Gravity:max_adaptive_softening`` is SWIFT's default FLT_MAX / 3 (no limit,
``src/gravity_properties.c`` L44, L248-L257); SWIFT writes it (and the minimum, default 0) in every
snapshot's ``/Parameters``, adaptive or not."""


def _adaptive_softening(filename, handle, params: dict) -> tuple[bool, str, dict]:
    """(adaptive, source, {"min", "max"} comoving Plummer-equivalent limits in internal units) of SWIFT's gas softening.

    Adaptive softening is a build option (``./configure --with-adaptive-softening=yes``,
    ``configure.ac``, which defines ``ADAPTIVE_SOFTENING``; without it the gas softening is the
    baryon one, ``src/gravity/MultiSoftening/gravity.h`` L362-L364). The limits are read in every
    build (``src/gravity_properties.c`` L248-L257), so their presence proves nothing: only the
    configuration does, or, when the file has none, limits set away from their defaults.
    """
    limits = {}
    for kind, key, default in (("min", "Gravity:min_adaptive_softening", 0.0),
                               ("max", "Gravity:max_adaptive_softening", math.inf)):
        value = params.get(key)
        limits[kind] = default if value is None else checks.number(filename, f"/Parameters {key}", value)
        if kind == "max" and limits[kind] >= _ADAPTIVE_DEFAULT_MAX:
            limits[kind] = math.inf
    config = str(read_attrs(handle.get("Code")).get("Configuration options", ""))
    match = re.search(r"--with-adaptive-softening(?:=['\"]?([A-Za-z]+))?", config)
    text = f"Gravity:min/max_adaptive_softening = {limits['min']:g}/{limits['max']:g}"
    if match:
        on = (match.group(1) or "yes").lower() != "no"
        flag = f"--with-adaptive-softening={'yes' if on else 'no'} in Code 'Configuration options'"
        return on, (f"{flag}; {text}" if on else flag), limits
    if config:
        return False, "SWIFT default (no --with-adaptive-softening in Code 'Configuration options')", limits
    if limits["min"] > 0 or math.isfinite(limits["max"]):
        return True, (f"assumed adaptive: {text} set away from the defaults, and the file records no build "
                      "configuration to say whether the build uses them"), limits
    return False, "SWIFT default (no Code 'Configuration options'; adaptive-softening limits at their defaults)", limits


def _resolution_inputs(filename, files, handle, header, params, gravity, types, internal, a, cosmological,
                       kernel, eta, kernel_src, eta_src) -> tuple[dict, dict]:
    res, derivations = {}, {}
    init_mass = header.get("InitialMassTable")
    if init_mass is not None and np.atleast_1d(init_mass)[0] > 0:
        # SWIFT writes InitialMassTable in internal units (BoxSize and Time in snapshot units)
        m = checks.number(filename, "/Header/InitialMassTable[0]", np.atleast_1d(init_mass)[0]) * internal["mass"]
        res["particle_mass"] = (float(convert(m, "g", "Msun")),
                                "Header/InitialMassTable[0] (mean initial gas mass, internal units)")
    elif "gas" in types and "masses" in types["gas"].fields:
        res["particle_mass"] = ("median", "median of PartType0/Masses")
    else:
        res["particle_mass"] = (None, "not in the file")
    adaptive, mode_src, limits = _adaptive_softening(filename, handle, params)
    res["softening_mode"] = ("adaptive" if adaptive else "constant", mode_src)
    rule_cm, rule_src, regime = _softening_rule(filename, gravity, params, a, cosmological, internal["length"])
    eps, eps_src, clamp = _softening_in_effect(filename, files, types, rule_cm, rule_src, regime, cosmological, adaptive)
    if adaptive and eps is not None:
        to_pc = internal["length"] * (a if cosmological else 1.0) / float(convert(1.0, "pc", "cm"))
        lo, hi = (limits[k] * to_pc for k in ("min", "max"))
        derivations["adaptive_softening"] = freeze({"kind": "swift", "min_pc": lo, "max_pc": hi})
        eps_src += (f"; adaptive gas softening: the gas gravity support is the SPH kernel support within "
                    f"Gravity:min/max_adaptive_softening = {lo:.4g}/{hi:.4g} pc (src/adaptive_softening.h, "
                    f"gravity_update_softening), so this baryon softening (stars; it sets h_min through "
                    f"h_min_ratio, hydro_properties.c L405) is only an upper bound of the gas softening's floor")
    res["softening"] = (eps, eps_src)
    derivations["h_min_from_clamp"] = clamp
    if eps_src.startswith("in effect"):
        derivations["h_min_note"] = "in effect at this output (eps from PartType0/Softenings)"
    elif cosmological and eps is not None:
        derivations["h_min_note"] = "eps from the header-a rule"
    derivations["softening_regime"] = regime
    if "SPH:h_min_ratio" in params:
        ratio = checks.number(filename, "/Parameters SPH:h_min_ratio", params["SPH:h_min_ratio"])
        if ratio < 0:
            raise CorruptDataError(filename, f"/Parameters SPH:h_min_ratio: {ratio!r}, must be >= 0")
        res["h_min_ratio"] = (ratio, "Parameters SPH:h_min_ratio")
    else:
        res["h_min_ratio"] = (None, "not in the file (no Parameters SPH:h_min_ratio)")
    res["h_min"] = (None, "from h_min_ratio")
    res["eta"] = (eta, eta_src or "not in the file")
    res["kernel"] = (kernel, kernel_src)
    return res, derivations


def read_metadata(files, handle, filename: str | None = None) -> SnapshotMetadata:
    """Read a SWIFT snapshot's metadata (attributes, units, dataset names; no particle data).

    Parameters
    ----------
    files : sequence of str
        The file(s) of the snapshot, in order (one, or the members of a distributed snapshot).
    handle : h5py.File
        The first file (or the virtual file), open.
    filename : str, optional
        What the user opened, for messages.

    Returns
    -------
    SnapshotMetadata

    Raises
    ------
    FieldNotFoundError
        No ``/Units`` (or a base unit missing in it).
    CorruptDataError
        A non-numeric or non-positive unit, header value or parameter; Coordinates not (N, 3) floats.
    """
    filename = str(filename or files[0])
    header = read_attrs(handle.get("Header"))
    if "NumPart_ThisFile" not in header and "NumPart_Total" not in header:
        raise UnsupportedFormatError(filename, "SWIFT file without Header/NumPart_ThisFile: not a snapshot")
    base = _base_units(filename, handle, "Units")
    internal = _base_units(filename, handle, "InternalCodeUnits") if "InternalCodeUnits" in handle else base
    params = {k: parse_parameter(v) for k, v in read_attrs(handle.get("Parameters")).items()}
    hydro = read_attrs(handle.get("HydroScheme"))
    gravity = read_attrs(handle.get("GravityScheme"))
    cosmo_attrs = read_attrs(handle.get("Cosmology"))
    cosmology = _cosmology(filename, cosmo_attrs)
    cosmological = cosmology is not None
    a = _header_value(filename, header, "Scale-factor", 1.0)
    if cosmological and not a > 0:
        raise CorruptDataError(filename, f"/Header/Scale-factor: {a!r}, must be positive")
    z = _header_value(filename, header, "Redshift", 0.0)
    little_h = float(get_attr(cosmo_attrs, "h")) if cosmological else None
    time, boxsize, periodic, sources = _time_box_periodic(filename, header, params, base, a, cosmological)
    if cosmological and a > 1.0:  # a run past today: read as any other, and said in info, the report, summary.json
        sources["scale_factor_note"] = checks.future_note("Header/Scale-factor", a, z)
    types = _particle_types(filename, files, handle, header, base, a, little_h or 1.0)
    (kernel, eta, x_h), derivations, hydro_sources = _hydro(filename, handle, hydro, params, internal)
    sources.update(hydro_sources)
    res, res_derivations = _resolution_inputs(filename, files, handle, header, params, gravity, types, internal, a,
                                              cosmological, kernel, eta, sources["kernel"], sources.get("eta"))
    derivations.update(res_derivations)
    unit_info = {
        "system": "SWIFT /Units",
        "length_cm": base["length"], "mass_g": base["mass"], "time_s": base["time"],
        "temperature_K": base["temperature"], "current_A": base["current"],
        "internal_length_cm": internal["length"], "internal_mass_g": internal["mass"],
        "internal_time_s": internal["time"],
    }
    virtual = bool(_header_value(filename, header, "Virtual", 0, integer=True))
    return SnapshotMetadata(
        filename=filename, files=tuple(str(f) for f in files), code="SWIFT", time_Myr=time,
        redshift=z if cosmological else None, scale_factor=a if cosmological else 1.0,
        little_h=little_h, boxsize_kpc=None if boxsize is None else tuple(float(v) for v in np.atleast_1d(boxsize)), periodic=periodic, cosmology=cosmology,
        units=freeze(unit_info), kernel=kernel, eta=eta, hydrogen_mass_fraction=x_h,
        parameters=freeze(params), hydro_scheme=freeze(hydro), particle_types=freeze(types),
        stored_h_convention="h", resolution_inputs=freeze(res), derivations=freeze(derivations),
        sources=freeze(sources), virtual=virtual,
    )
