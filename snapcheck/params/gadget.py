r"""GADGET-2/3, GADGET-4 and GIZMO parameter files (``param.txt``), with their ``Config.sh`` where given.

The format (GADGET-2 ``read_parameter_file``, Gadget2/begrun.c:603-606; GADGET-4 and GIZMO keep it):
one ``Name value`` per line, anything after them ignored, lines whose first word starts with ``%``
skipped (``#`` too, as GIZMO's files use it). ``Config.sh`` lists the compile options, one per
line (``KERNEL_FUNCTION=6``), ``#`` comments.

Which code wrote the file is read from names only one of them has: GADGET-4 ``SofteningComovingClass0``;
GIZMO ``Softening_Type0``, ``MaxHsml`` or another of its alternate names (begrun.c of
pfhopkins/gizmo-public), or a GIZMO compile option; AREPO ``CellShapingSpeed`` or
``SofteningComovingType0``; GADGET-2 otherwise. ``code=`` overrides.

What the run's resolution is made of (conventions in :mod:`snapcheck.criteria.run_parameters`):

- lengths and masses in ``UnitLength_in_cm`` and ``UnitMass_in_g``, divided by ``HubbleParam`` in a
  comoving run (``ComovingIntegrationOn 1``), as GADGET's h-scaled code units are;
- softening: GADGET-2 and GIZMO ``SofteningGas`` / ``SofteningGasMaxPhys`` (GIZMO also
  ``Softening_Type0`` / ``Softening_Type0_MaxPhysLimit``), GADGET-4 ``SofteningComovingClassN`` /
  ``SofteningMaxPhysClassN`` of the gas class ``SofteningClassOfPartType0``;
- h_min: ``MinGasHsmlFractional`` (GADGET-2, GIZMO; GIZMO's default 0, or 1 with adaptive gas
  softening, begrun.c:2195-2199); GADGET-4 has none;
- kernel: GADGET-2 the cubic spline; GADGET-4 the cubic spline unless ``Config.sh`` says
  ``WENDLAND_C2_KERNEL`` (C4, C6); GIZMO ``KERNEL_FUNCTION`` (default 3, the cubic spline);
- eta from the neighbour number ``DesNumNgb`` (GIZMO ``Effective_Kernel_NeighborNumber``):
  N = (4 pi / 3) (gamma_k eta)^3;
- X_H: 0.76 (``HYDROGEN_MASSFRAC``: Gadget2/allvars.h:57, GADGET-4 src/data/constants.h:112,
  GIZMO allvars.h:1101);
- outputs: ``TimeBegin`` .. ``TimeMax`` (scale factors in a comoving run), and the
  ``OutputListFilename`` list (``OutputListOn 1``) or ``TimeOfFirstSnapshot`` x ``TimeBetSnapshot``^k;
- particle mass: the HDF5 initial conditions ``InitCondFile`` (+ ``.hdf5``; ``ICFormat 3``).

Examples
--------
GADGET-2 with ``SofteningGas`` 0.02 kpc and ``MinGasHsmlFractional`` 0.1 (the Evrard run of the
shared Gadget-2 set): the support floor is 0.1 x 2.8 x 20 pc = 5.6 pc, h_min = 5.6 / 1.8257 = 3.07 pc:

>>> import os, pathlib, tempfile
>>> path = os.path.join(tempfile.mkdtemp(), "param.txt")
>>> _ = pathlib.Path(path).write_text("% Evrard\nUnitLength_in_cm 3.085678e21\nUnitMass_in_g 1.989e43\n"
...                                   "ComovingIntegrationOn 0\nSofteningGas 0.02\nMinGasHsmlFractional 0.1\n"
...                                   "DesNumNgb 32\nInitCondFile evrard\nICFormat 3\n")
>>> run = run_parameters(parse(path))
>>> run.code, f"{run.h_min_pc():.3f} pc", f"{run.eta:.4f}"
('Gadget-2', '3.067 pc', '1.0787')
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import unyt

from ..criteria.run_parameters import (
    GIZMO_KERNEL_FUNCTIONS,
    AdaptiveSoftening,
    HMinRule,
    RunParameters,
    SofteningRule,
)
from ..errors import ParameterFileError
from ..io.mu import GADGET_X_H
from ..sph.kernels import get_kernel
from . import ics
from ._text import Parameters, Value, read_output_list, read_text

__all__ = ["parse", "parse_config", "detect_code", "run_parameters", "CODES"]

CODES = ("Gadget-2", "Gadget-4", "GIZMO", "Arepo")

_PC_CM = float(unyt.unyt_quantity(1.0, "pc").to("cm"))

_GIZMO_ALIASES = {  # GIZMO's alternate parameter names (begrun.c) -> the GADGET-2 name
    "Initial_Conditions_File": "InitCondFile", "Snapshot_Times_Table_Filename": "OutputListFilename",
    "Use_Tabulated_Snapshot_Times": "OutputListOn", "Hubble_Param_Little_h": "HubbleParam",
    "Simulation_Time_of_First_Snapshot": "TimeOfFirstSnapshot", "Initial_Simulation_Time": "TimeBegin",
    "Final_Simulation_Time": "TimeMax", "ScaleFac_Between_Snapshots": "TimeBetSnapshot",
    "UnitLength_in_centimeters": "UnitLength_in_cm", "UnitMass_in_grams": "UnitMass_in_g",
    "Minimum_Gas_KernelSize_RelativetoSoftening": "MinGasHsmlFractional", "Maximum_KernelSize_CodeUnits": "MaxHsml",
    "Effective_Kernel_NeighborNumber": "DesNumNgb", "Cosmological_Simulation_On": "ComovingIntegrationOn",
    "Initial_Conditions_Format": "ICFormat", "Softening_Type0": "SofteningGas",
    "Softening_Type0_MaxPhysLimit": "SofteningGasMaxPhys",
}
_GIZMO_ONLY = {"MaxHsml", *_GIZMO_ALIASES}
_GIZMO_OPTIONS = ("KERNEL_FUNCTION", "HYDRO_DENSITY_SPH", "HYDRO_PRESSURE_SPH", "HYDRO_MESHLESS_FINITE_MASS",
                  "HYDRO_MESHLESS_FINITE_VOLUME", "ADAPTIVE_GRAVSOFT_FORGAS", "ADAPTIVE_GRAVSOFT_FORALL")
_AREPO_ONLY = {"CellShapingSpeed", "CellMaxAngleFactor", "SofteningComovingType0", "SofteningTypeOfPartType0",
               "GasSoftFactor"}
_GADGET4_ONLY = {"SofteningComovingClass0", "SofteningClassOfPartType0", "MaxFilesWithConcurrentIO"}
_GADGET4_KERNELS = {"WENDLAND_C2_KERNEL": "wendland_c2", "WENDLAND_C4_KERNEL": "wendland_c4",
                    "WENDLAND_C6_KERNEL": "wendland_c6", "CUBIC_SPLINE_KERNEL": "cubic_spline"}
_GADGET_SOURCES = {
    "Gadget-2": "GADGET-2 (Gadget2/gravtree.c:454-504, density.c:385)",
    "GIZMO": "GIZMO (gravity/gravtree.c:753-778)",
    "Gadget-4": "GADGET-4 (src/gravtree/gravtree_build.cc set_softenings)",
}


def parse(path) -> Parameters:
    """Read ``Name value`` lines (GADGET-2 begrun.c:603-606); a name given twice is an error."""
    values: dict = {}
    for number, raw in enumerate(read_text(path, "parameter file"), start=1):
        words = raw.split()
        if len(words) < 2 or words[0].startswith(("%", "#")):
            continue
        name, value = words[0], words[1]
        if name in values:
            raise ParameterFileError(path, f"{name} given twice (first on line {values[name].line})", number)
        values[name] = Value(value, number)
    if not values:
        raise ParameterFileError(path, "no 'Name value' line: not a GADGET, GIZMO or AREPO parameter file")
    return Parameters(path, values)


def parse_config(path) -> dict:
    """Compile options of a ``Config.sh``: option -> value (``True`` for a bare switch)."""
    options: dict = {}
    for raw in read_text(path, "Config.sh"):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        name, _, value = line.split()[0].partition("=")
        options[name] = value if value else True
    return options


def detect_code(params: Parameters, config: dict | None = None) -> str:
    """Which code's parameter file this is, from names only one code uses (see the module notes)."""
    keys = set(params.keys())
    config = config or {}
    if keys & _AREPO_ONLY:
        return "Arepo"
    if keys & _GADGET4_ONLY:
        return "Gadget-4"
    if keys & _GIZMO_ONLY or any(k in config for k in _GIZMO_OPTIONS):
        return "GIZMO"
    return "Gadget-2"


def _aliased(params: Parameters) -> Parameters:
    values = {}
    for name, value in params.values.items():
        target = _GIZMO_ALIASES.get(name, name)
        if target in values:
            raise ParameterFileError(params.filename, f"{name} and {target} are the same GIZMO parameter; give one",
                                     value.line)
        values[target] = value
    return Parameters(params.filename, values)


def _eta(params: Parameters, kernel: str) -> tuple[float, str]:
    n = params.number("DesNumNgb", None, positive=True)
    if n is None:
        raise ParameterFileError(params.filename, "no DesNumNgb: the neighbour number sets eta (eq. 7)")
    eta = (3.0 * n / (4.0 * math.pi)) ** (1.0 / 3.0) / get_kernel(kernel).gamma_k
    return eta, f"DesNumNgb = {n:g}: N = (4 pi / 3) (gamma_k eta)^3"


def _softening(params: Parameters, code: str, length_pc: float, comoving: bool) -> SofteningRule:
    if code == "Gadget-4":
        cls = int(params.number("SofteningClassOfPartType0", 0.0, non_negative=True))
        keys = (f"SofteningComovingClass{cls}", f"SofteningMaxPhysClass{cls}")
    else:
        keys = ("SofteningGas", "SofteningGasMaxPhys")
    eps = params.number(keys[0], None, positive=True)
    if eps is None:
        raise ParameterFileError(params.filename, f"no {keys[0]}: the gas softening is needed for h_min and the "
                                 "softened-gravity criteria")
    where = _GADGET_SOURCES[code]
    if not comoving:
        return SofteningRule(None, eps * length_pc, f"{keys[0]} (ComovingIntegrationOn 0), {where}")
    eps_max = params.number(keys[1], None, positive=True)
    if eps_max is None:
        return SofteningRule(eps * length_pc, None, f"a x {keys[0]} (no {keys[1]}), {where}")
    return SofteningRule(eps * length_pc, eps_max * length_pc, f"min(a x {keys[0]}, {keys[1]}), {where}")


def _outputs(params: Parameters, directory: Path) -> tuple[tuple, str]:
    a_begin = params.number("TimeBegin", None, positive=True)
    a_end = params.number("TimeMax", None, positive=True)
    if a_begin is None or a_end is None:
        raise ParameterFileError(params.filename, "a comoving run needs TimeBegin and TimeMax (scale factors)")
    if not a_begin < a_end <= 1.0 + 1e-12:
        raise ParameterFileError(params.filename, f"TimeBegin = {a_begin:g}, TimeMax = {a_end:g}: need 0 < TimeBegin "
                                 "< TimeMax <= 1 (scale factors)", params.line("TimeMax"))
    if params.flag("OutputListOn"):
        name = params.text("OutputListFilename")
        if name is not None and (directory / name).exists():
            _, values = read_output_list(directory / name, {}, default_kind="a")
            a = [x for x in values if a_begin <= x <= a_end * (1 + 1e-12)]
            if a:
                return tuple(a), f"OutputListFilename {name} ({len(a)} outputs in TimeBegin..TimeMax)"
        return (a_begin, a_end), f"TimeBegin..TimeMax (the output list {name} is not next to the file)"
    first = params.number("TimeOfFirstSnapshot", a_begin, positive=True)
    step = params.number("TimeBetSnapshot", None)
    if step is not None and step > 1.0 and first < a_end:
        n = int(math.floor(math.log(a_end / first) / math.log(step) + 1e-9))
        a = tuple(first * step**k for k in range(min(n, 100000) + 1))
        return a, f"TimeOfFirstSnapshot x TimeBetSnapshot^k up to TimeMax ({len(a)} outputs)"
    return (max(first, a_begin), a_end), "TimeOfFirstSnapshot .. TimeMax"


def _kernel(code: str, config: dict, given: str | None) -> tuple[str, str, int | None]:
    if given:
        return get_kernel(given).name, "given", None
    if code == "GIZMO":
        text = config.get("KERNEL_FUNCTION", 3)
        number = int(text) if not isinstance(text, bool) else 3
        if number not in GIZMO_KERNEL_FUNCTIONS:
            raise ParameterFileError("Config.sh", f"KERNEL_FUNCTION={number}: no snapcheck kernel for it (known: "
                                     f"{', '.join(str(k) for k in GIZMO_KERNEL_FUNCTIONS)})")
        how = "Config.sh KERNEL_FUNCTION" if "KERNEL_FUNCTION" in config else "GIZMO's default KERNEL_FUNCTION 3"
        return GIZMO_KERNEL_FUNCTIONS[number][0], f"{how} (kernel.h)", number
    if code == "Gadget-4":
        for option, kernel in _GADGET4_KERNELS.items():
            if option in config:
                return kernel, f"Config.sh {option}", None
        return "cubic_spline", "GADGET-4's default cubic spline" + ("" if config else " (no Config.sh given)"), None
    return "cubic_spline", "GADGET-2's cubic spline", None


def run_parameters(params: Parameters, *, config: dict | None = None, code: str | None = None,
                   kernel: str | None = None, directory=None, name: str | None = None,
                   read_ics: bool = True) -> RunParameters:
    """The run's resolution from a GADGET-2/4 or GIZMO parameter file (or a snapshot's ``/Parameters``).

    ``read_ics=False`` leaves the particle mass unknown instead of reading the initial conditions.

    Raises
    ------
    ParameterFileError
        For an AREPO file (a moving mesh has no h_min: the message says what that means), a missing
        unit or softening, or a bad value (file and line named).
    """
    config = dict(config or {})
    code = code or detect_code(params, config)
    file = params.filename
    directory = Path(file).parent if directory is None else Path(directory)
    if code == "Arepo":
        raise ParameterFileError(file, "AREPO (a moving mesh): no smoothing length and no minimum smoothing length, "
                                 "so the runaway collapse zone of sec. 3.1 (over-smoothing at h_min) has nothing to "
                                 "check; the audit of its snapshots says which criteria apply to cells")
    if code == "GIZMO":
        params = _aliased(params)
    for key in ("UnitLength_in_cm", "UnitMass_in_g"):
        params.require(key, f"{code} needs its code units")
    comoving = params.flag("ComovingIntegrationOn")
    little_h = params.number("HubbleParam", None, positive=True) if comoving else None
    if comoving and little_h is None:
        raise ParameterFileError(file, "ComovingIntegrationOn 1 needs HubbleParam (lengths and masses are per h)",
                                 params.line("ComovingIntegrationOn"))
    length_pc = params.number("UnitLength_in_cm", positive=True) / _PC_CM / (little_h or 1.0)
    mass_g = params.number("UnitMass_in_g", positive=True)
    softening = _softening(params, code, length_pc, comoving)
    kernel_name, kernel_src, kernel_function = _kernel(code, config, kernel)
    eta, eta_src = _eta(params, kernel_name)
    sources = {"softening": softening.source, "kernel": kernel_src, "eta": eta_src,
               "X_H": "HYDROGEN_MASSFRAC 0.76 of the code"}
    notes = []
    adaptive = None
    if code == "Gadget-4":
        rule = HMinRule.gadget4(kernel_name)
        if "MinGasHsmlFractional" in params:
            notes.append("MinGasHsmlFractional is not a GADGET-4 parameter (src/data/allvars.cc registers none): "
                         "ignored, as GADGET-4 ignores it")
        if "ADAPTIVE_HYDRO_SOFTENING" in config:
            notes.append("ADAPTIVE_HYDRO_SOFTENING: the gas softening follows GasSoftFactor x Hsml in classes from "
                         "MinimumComovingHydroSoftening (src/data/simparticles.h:419-430); without an h floor the "
                         "runaway zone cannot occur either way")
        sources["h_min"] = rule.source
    else:
        adaptive_gas = code == "GIZMO" and any(k in config for k in ("ADAPTIVE_GRAVSOFT_FORGAS",
                                                                     "ADAPTIVE_GRAVSOFT_FORALL"))
        default = 1.0 if adaptive_gas else 0.0
        frac = params.number("MinGasHsmlFractional", None, non_negative=True)
        if frac is None:
            if code == "Gadget-2":
                raise ParameterFileError(file, "no MinGasHsmlFractional: GADGET-2 requires it (begrun.c:449)")
            frac = default
            sources["h_min"] = f"MinGasHsmlFractional not given: GIZMO's default {default:g} (begrun.c:2195-2199)"
        else:
            sources["h_min"] = "MinGasHsmlFractional"
        if code == "GIZMO":
            rule = HMinRule.gizmo(frac, kernel_function or 3, self_gravity="SELFGRAVITY_OFF" not in config)
            if adaptive_gas:
                adaptive = AdaptiveSoftening(None, math.inf, "Config ADAPTIVE_GRAVSOFT_FORGAS/FORALL: the gas softening "
                                             "follows the kernel length, SofteningGas its minimum",
                                             support_per_eps=rule.support_per_eps)
                sources["adaptive"] = adaptive.source
        else:
            rule = HMinRule.gadget2(frac, kernel_name)
        sources["h_min"] += f"; {rule.source}"
    scale_factors = ()
    if comoving:
        scale_factors, sources["outputs"] = _outputs(params, directory)
    ic_name = params.text("InitCondFile")
    mass, mass_src = None, "not known (no InitCondFile)"
    if ic_name is not None and read_ics:
        fmt = params.number("ICFormat", 1.0)
        path = directory / ic_name
        if fmt == 3 and not path.suffix:
            path = path.with_name(path.name + ".hdf5")
        if fmt == 3 or path.suffix in (".hdf5", ".h5"):
            units = {"length": params.number("UnitLength_in_cm", positive=True), "mass": mass_g,
                     "velocity": params.number("UnitVelocity_in_cm_per_s", 1e5, positive=True)}
            mass, mass_src = ics.gadget_gas_mass(path, units, little_h)
        else:
            mass_src = f"not known: the initial conditions {ic_name} are not HDF5 (ICFormat {fmt:g})"
    sources["particle_mass"] = mass_src
    return RunParameters(code, rule, softening, mass, kernel_name, eta, scale_factors, adaptive, GADGET_X_H,
                         sources, tuple(notes), name or Path(file).name)


def read_config_beside(path) -> tuple[dict, str | None]:
    """The ``Config.sh`` next to a parameter file, if there is one (options, its path)."""
    candidate = Path(path).parent / "Config.sh"
    if candidate.is_file():
        return parse_config(candidate), str(candidate)
    return {}, None


def looks_like_gadget(path) -> bool:
    """Whether the first non-comment line of a text file is a ``Name value`` pair (not ``name: value``)."""
    for raw in read_text(path, "parameter file"):
        words = raw.split()
        if not words or words[0].startswith(("%", "#")):
            continue
        return len(words) >= 2 and not words[0].endswith(":") and re.match(r"^[A-Za-z_]\w*$", words[0]) is not None
    return False
