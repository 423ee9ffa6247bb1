"""SWIFT snapshots (and SWIFT-format initial conditions): detection and metadata.

Units come from the file itself: the base units in ``/Units`` (not ``/InternalCodeUnits``, which
SWIFT may set differently from the snapshot units) raised to each dataset's ``U_L``, ``U_M``,
``U_t``, ``U_T``, ``U_I`` exponents, times ``a**(a-scale exponent)`` unless the dataset says
``Value stored as physical``. Values of ``/GravityScheme``, ``/HydroScheme`` and ``/Parameters``
are in internal units and use ``/InternalCodeUnits``.

Resolution metadata (Ploeckinger et al. 2023, sec. 3.1): the Plummer-equivalent baryon softening
is ``min(a eps_comoving, eps_max_physical)`` (the maximal physical one in non-cosmological runs),
``h_min = SPH:h_min_ratio * 3 eps / gamma_k`` and ``eta = SPH:resolution_eta``.

References
----------
Schaller M. et al. (2024), MNRAS 530, 2378: SWIFT.
"""

from __future__ import annotations

import math
import re

import numpy as np
import unyt

from ..errors import UnsupportedFormatError
from ..sph.kernels import get_kernel
from ._fields import PART_TYPE_NAMES, attribute_name
from ._hdf5 import decode, get_attr, open_file, parse_parameter, read_attrs
from .metadata import FieldSpec, ParticleTypeInfo, SnapshotMetadata, freeze, unit_and_factor

__all__ = ["is_swift", "read_metadata"]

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


def _base_units(handle, group: str) -> dict[str, float]:
    attrs = read_attrs(handle.get(group))
    out = {}
    for kind, key in _BASE_KEYS.items():
        value = get_attr(attrs, key)
        out[kind] = float(value) if value is not None else 1.0
    return out


def _cosmology(attrs: dict):
    """An astropy cosmology from SWIFT's ``/Cosmology`` group, or None for a non-cosmological run."""
    if not attrs or not int(get_attr(attrs, "Cosmological run", default=0) or 0):
        return None
    from astropy.cosmology import LambdaCDM, w0waCDM

    h = float(get_attr(attrs, "h"))
    om = float(get_attr(attrs, "Omega_m", default=0.0) or 0.0)
    if om == 0.0:
        om = float(get_attr(attrs, "Omega_cdm", default=0.0)) + float(get_attr(attrs, "Omega_b", default=0.0))
    ode = float(get_attr(attrs, "Omega_lambda", default=0.0))
    ob = float(get_attr(attrs, "Omega_b", default=0.0) or 0.0)
    tcmb = float(get_attr(attrs, "T_CMB_0 [K]", default=0.0) or 0.0)
    w0 = float(get_attr(attrs, "w_0", default=-1.0))
    wa = float(get_attr(attrs, "w_a", default=0.0))
    kw = dict(H0=100.0 * h, Om0=om, Ode0=ode, Ob0=ob, Tcmb0=tcmb, name="SWIFT /Cosmology")
    if w0 == 0.0 and wa == 0.0:  # SWIFT writes w_0 = 0 in some versions when unset
        w0 = float(get_attr(attrs, "w", default=-1.0))
    if w0 != -1.0 or wa != 0.0:
        return w0waCDM(w0=w0, wa=wa, **kw)
    return LambdaCDM(**kw)


def _field_spec(name: str, dataset, base: dict, a: float, h: float, is_ic: bool) -> FieldSpec:
    attrs = read_attrs(dataset)
    shape = tuple(dataset.shape[1:])
    is_float = dataset.dtype.kind == "f"
    if not is_float:
        return FieldSpec(name, dataset.name.split("/", 2)[-1], "dimensionless", 1.0, False, shape,
                         "integer, no unit", str(attrs.get("Description", "")))
    if "U_L exponent" in attrs:
        exps = {k: float(attrs.get(key, 0.0)) for k, key in _EXPONENT_KEYS.items()}
        cgs = math.prod(base[k] ** e for k, e in exps.items())
        a_exp = float(get_attr(attrs, "a-scale exponent", default=0.0))
        h_exp = float(get_attr(attrs, "h-scale exponent", default=0.0))
        physical = int(get_attr(attrs, "Value stored as physical", default=0) or 0)
        cosmo = (1.0 if physical else a ** a_exp) * h ** h_exp
        unit, factor = unit_and_factor(cgs * cosmo, exps["length"], exps["mass"], exps["time"],
                                       exps["temperature"], exps["current"])
        text = (f"/Units U_L^{exps['length']:g} U_M^{exps['mass']:g} U_t^{exps['time']:g} "
                f"U_T^{exps['temperature']:g}" + ("" if physical else f" a^{a_exp:g}") + f" -> {unit}")
        return FieldSpec(name, dataset.name.split("/", 2)[-1], unit, factor, True, shape, text,
                         str(attrs.get("Description", "")))
    dims = _IC_DIMENSIONS.get(dataset.name.rsplit("/", 1)[-1])
    if dims is None:
        return FieldSpec(name, dataset.name.split("/", 2)[-1], "dimensionless", 1.0, True, shape,
                         "no unit attributes in the file: returned as stored", "")
    cgs = base["length"] ** dims[0] * base["mass"] ** dims[1] * base["time"] ** dims[2]
    cosmo = a ** (dims[0] if dims[0] > 0 else 0)
    unit, factor = unit_and_factor(cgs * cosmo, *dims)
    return FieldSpec(name, dataset.name.split("/", 2)[-1], unit, factor, True, shape,
                     f"SWIFT IC convention for {dataset.name.rsplit('/', 1)[-1]} with /Units -> {unit}", "")


def _counts(files, part_key: str = "NumPart_ThisFile") -> list[np.ndarray]:
    counts = []
    for path in files:
        with open_file(path) as fh:
            header = read_attrs(fh.get("Header"))
            value = np.atleast_1d(np.asarray(header.get(part_key, header.get("NumPart_Total", [])), dtype=np.int64))
            counts.append(value)
    return counts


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
    """
    filename = filename or files[0]
    header = read_attrs(handle.get("Header"))
    if "NumPart_ThisFile" not in header and "NumPart_Total" not in header:
        raise UnsupportedFormatError(filename, "SWIFT file without Header/NumPart_ThisFile: not a snapshot")
    is_ic = "Code" not in header
    code = "SWIFT"
    base = _base_units(handle, "Units")
    internal = _base_units(handle, "InternalCodeUnits") if "InternalCodeUnits" in handle else base
    params = {k: parse_parameter(v) for k, v in read_attrs(handle.get("Parameters")).items()}
    hydro = read_attrs(handle.get("HydroScheme"))
    gravity = read_attrs(handle.get("GravityScheme"))
    cosmo_attrs = read_attrs(handle.get("Cosmology"))
    cosmology = _cosmology(cosmo_attrs)
    cosmological = cosmology is not None
    a = float(get_attr(header, "Scale-factor", default=1.0) or 1.0)
    z = float(get_attr(header, "Redshift", default=0.0) or 0.0)
    little_h = float(get_attr(cosmo_attrs, "h")) if cosmological else None
    h_for_units = little_h if little_h else 1.0
    sources = {}

    time_value = float(get_attr(header, "Time", default=0.0) or 0.0)
    time = unyt.unyt_quantity(time_value * base["time"], "s").to("Myr")
    sources["time"] = "Header/Time x /Units U_t"
    box = header.get("BoxSize")
    boxsize = None
    if box is not None:
        box = np.broadcast_to(np.asarray(box, dtype=np.float64), (3,)) * base["length"] * (a if cosmological else 1.0)
        boxsize = unyt.unyt_array(box, "cm").to("kpc")
        sources["boxsize"] = "Header/BoxSize x /Units U_L" + (" x a" if cosmological else "")
    periodic_param = params.get("InitialConditions:periodic")
    if periodic_param is not None:
        periodic = bool(int(periodic_param))
        sources["periodic"] = "Parameters InitialConditions:periodic"
    else:
        periodic = boxsize is not None
        sources["periodic"] = "assumed from Header/BoxSize (no InitialConditions:periodic)"

    # ---- particle types and fields
    names = PART_TYPE_NAMES["SWIFT"]
    ntypes = int(get_attr(header, "NumPartTypes", default=7) or 7)
    per_file = _counts(files) if len(files) > 1 else [np.atleast_1d(np.asarray(
        header.get("NumPart_ThisFile", header.get("NumPart_Total")), dtype=np.int64))]
    types = {}
    for index in range(ntypes):
        group_name = f"PartType{index}"
        counts = tuple(int(c[index]) if index < len(c) else 0 for c in per_file)
        group = handle.get(group_name)
        if group is None and sum(counts) == 0:
            continue
        fields = {}
        if group is not None:
            for key, obj in group.items():
                if not hasattr(obj, "dtype"):
                    continue
                name = attribute_name(key)
                if key == "SmoothingLength":  # SWIFT ICs: h, not the support
                    name = "smoothing_lengths"
                fields[name] = _field_spec(name, obj, base, a, h_for_units, is_ic)
        types[names.get(index, group_name.lower())] = ParticleTypeInfo(
            names.get(index, group_name.lower()), group_name, counts, freeze(fields))

    # ---- kernel, eta, composition, equation of state
    kernel_text = get_attr(hydro, "Kernel function")
    kernel = get_kernel(re.sub(r"\s*\(.*?\)", "", str(kernel_text))).name if kernel_text else None
    sources["kernel"] = "HydroScheme 'Kernel function'" if kernel else "not in the file"
    if "SPH:resolution_eta" in params:
        eta, sources["eta"] = float(params["SPH:resolution_eta"]), "Parameters SPH:resolution_eta"
    elif get_attr(hydro, "Kernel eta") is not None:
        eta, sources["eta"] = float(np.float32(get_attr(hydro, "Kernel eta"))), "HydroScheme 'Kernel eta'"
    else:
        eta = None
    if "SPH:H_mass_fraction" in params:
        x_h, sources["hydrogen_mass_fraction"] = float(params["SPH:H_mass_fraction"]), "Parameters SPH:H_mass_fraction"
    elif get_attr(hydro, "Hydrogen mass fraction") is not None:
        x_h = float(get_attr(hydro, "Hydrogen mass fraction"))
        sources["hydrogen_mass_fraction"] = "HydroScheme 'Hydrogen mass fraction'"
    else:
        x_h = None
    derivations = {}
    eos = str(get_attr(hydro, "Equation of state", default="") or "")
    derivations["equation_of_state"] = eos or None
    gamma = get_attr(hydro, "Adiabatic index")
    derivations["adiabatic_index"] = float(params.get("EoS:isothermal_gamma", gamma)) if gamma is not None else None
    if "isothermal" in eos.lower():
        u_internal = params.get("EoS:isothermal_internal_energy")
        src = "Parameters EoS:isothermal_internal_energy"
        if u_internal is None:
            u_internal, src = get_attr(hydro, "Thermal energy per unit mass"), "HydroScheme 'Thermal energy per unit mass'"
        if u_internal is not None:
            u_cgs = float(u_internal) * internal["length"] ** 2 / internal["time"] ** 2
            derivations["isothermal_specific_energy"] = (unyt.unyt_quantity(u_cgs, "cm**2/s**2").to("km**2/s**2"), src)

    # ---- resolution inputs
    res = {}
    init_mass = header.get("InitialMassTable")
    if init_mass is not None and np.atleast_1d(init_mass)[0] > 0:
        # SWIFT writes InitialMassTable in internal units (BoxSize and Time in snapshot units)
        m = float(np.atleast_1d(init_mass)[0]) * internal["mass"]
        res["particle_mass"] = (unyt.unyt_quantity(m, "g").to("Msun"),
                                "Header/InitialMassTable[0] (mean initial gas mass, internal units)")
    elif "gas" in types and "masses" in types["gas"].fields:
        res["particle_mass"] = ("median", "median of PartType0/Masses")
    else:
        res["particle_mass"] = (None, "not in the file")

    comoving = get_attr(gravity, "Comoving baryon softening length (Plummer equivalent) [internal units]")
    max_phys = get_attr(gravity, "Maximal physical baryon softening length (Plummer equivalent) [internal units]")
    c_src, m_src = "GravityScheme 'Comoving baryon softening length (Plummer equivalent)'", \
        "GravityScheme 'Maximal physical baryon softening length (Plummer equivalent)'"
    if comoving is None:  # SWIFT versions before the baryon/DM split
        comoving = get_attr(gravity, "Comoving softening length (Plummer equivalent) [internal units]")
        c_src = "GravityScheme 'Comoving softening length (Plummer equivalent)'"
    if max_phys is None:
        max_phys = get_attr(gravity, "Maximal physical softening length (Plummer equivalent) [internal units]")
        m_src = "GravityScheme 'Maximal physical softening length (Plummer equivalent)'"
    for key in ("Gravity:comoving_baryon_softening", "Gravity:comoving_softening"):
        if comoving is None and key in params:
            comoving, c_src = params[key], f"Parameters {key}"
    for key in ("Gravity:max_physical_baryon_softening", "Gravity:max_physical_softening"):
        if max_phys is None and key in params:
            max_phys, m_src = params[key], f"Parameters {key}"
    eps = None
    if cosmological and comoving is not None and max_phys is not None:
        phys_c, phys_m = a * float(comoving), float(max_phys)
        eps, eps_src = (phys_c, f"a x {c_src}") if phys_c < phys_m else (phys_m, m_src)
    elif max_phys is not None:
        eps, eps_src = float(max_phys), m_src + (" (non-cosmological run)" if not cosmological else "")
    elif comoving is not None:
        eps, eps_src = float(comoving) * (a if cosmological else 1.0), c_src
    if eps is not None and eps > 0:
        res["softening"] = (unyt.unyt_quantity(eps * internal["length"], "cm").to("pc"), eps_src)
    else:
        res["softening"] = (None, "not in the file (no GravityScheme softening)")
    config = str(read_attrs(handle.get("Code")).get("Configuration options", ""))
    if "adaptive-softening" in config:
        res["softening_mode"] = ("adaptive", "Code 'Configuration options' (--with-adaptive-softening)")
    else:
        res["softening_mode"] = ("constant", "SWIFT default (no --with-adaptive-softening in Code 'Configuration options')"
                                 if config else "SWIFT default")
    if "SPH:h_min_ratio" in params:
        res["h_min_ratio"] = (float(params["SPH:h_min_ratio"]), "Parameters SPH:h_min_ratio")
    else:
        res["h_min_ratio"] = (None, "not in the file (no Parameters SPH:h_min_ratio)")
    res["h_min"] = (None, "from h_min_ratio")
    res["eta"] = (eta, sources.get("eta", "not in the file"))
    res["kernel"] = (kernel, sources["kernel"])

    unit_info = {
        "system": "SWIFT /Units",
        "length_cm": base["length"], "mass_g": base["mass"], "time_s": base["time"],
        "temperature_K": base["temperature"], "current_A": base["current"],
        "internal_length_cm": internal["length"], "internal_mass_g": internal["mass"],
        "internal_time_s": internal["time"],
    }
    virtual = bool(int(get_attr(header, "Virtual", default=0) or 0))
    return SnapshotMetadata(
        filename=str(filename), files=tuple(str(f) for f in files), code=code, time=time,
        redshift=z if cosmological else None, scale_factor=a if cosmological else 1.0,
        little_h=little_h, boxsize=boxsize, periodic=periodic, cosmology=cosmology,
        units=freeze(unit_info), kernel=kernel, eta=eta, hydrogen_mass_fraction=x_h,
        parameters=freeze(params), hydro_scheme=freeze(hydro), particle_types=freeze(types),
        stored_h_convention="h", resolution_inputs=freeze(res), derivations=freeze(derivations),
        sources=freeze(sources), virtual=virtual,
    )
