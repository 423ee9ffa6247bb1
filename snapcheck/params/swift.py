r"""SWIFT parameter files (``*.yml``, SWIFT's ``used_parameters.yml``) and SWIFT snapshots' ``/Parameters``.

SWIFT does not read YAML: it reads its own line format (src/parser.c of SWIFTSIM/SWIFT 8a8f0d7,
``parse_line``, ``parse_value``, ``parse_section_param``), and so does this reader, because 22 of
the 210 ``.yml`` files of SWIFT's ``examples/`` are not YAML (tabs, ``key:1``) and YAML reads
``1e-4`` as a string. The rules: everything after a ``#`` is a comment; a line without ``:`` is
ignored; an unindented ``Name:`` with nothing after it opens a section; an indented ``key: value``
belongs to it (every parameter of a section indented alike) and is named ``Section:key``; an
unindented ``key: value`` is a stand-alone parameter; a name appears once. Numbers are read as
C's ``sscanf("%lf")`` reads them, so ``FLT_MAX`` is not a number (SWIFT stops on it too).

What the run's resolution is made of (the conventions are in :mod:`snapcheck.criteria.run_parameters`):

- units: ``InternalUnitSystem:UnitMass_in_cgs``, ``UnitLength_in_cgs`` (required by SWIFT);
- softening: ``Gravity:comoving_baryon_softening`` and ``max_physical_baryon_softening``, Plummer
  equivalent, internal units (older SWIFT: ``comoving_softening``, ``max_physical_softening``); the
  run is taken as cosmological when ``Cosmology:a_begin`` is given (SWIFT's ``--cosmology`` is a
  command-line switch the file does not record);
- h_min: ``SPH:h_min_ratio`` (default 0, src/hydro_properties.c:44); eta: ``SPH:resolution_eta``;
  X_H: ``SPH:H_mass_fraction``, default 1 - 0.248 (src/hydro_properties.c:150-153,
  src/physical_constants_cgs.h:144);
- the kernel is a configure option (``--with-kernel``) that no parameter file records: SWIFT's
  default, the cubic spline (configure.ac), unless the caller says otherwise;
- adaptive softening: ``Gravity:min_adaptive_softening`` / ``max_adaptive_softening`` (used only by
  a SWIFT configured ``--with-adaptive-softening``, which the file cannot say);
- outputs: ``Cosmology:a_begin`` .. ``a_end``, and ``Snapshots:output_list`` (when
  ``output_list_on``) or ``scale_factor_first`` times powers of ``delta_time``;
- particle mass: the initial conditions ``InitialConditions:file_name`` (:mod:`snapcheck.params.ics`).

Examples
--------
A tab, no space after the colon and a trailing comment, as SWIFT's examples/ have them:

>>> import os, pathlib, tempfile
>>> path = os.path.join(tempfile.mkdtemp(), "p.yml")
>>> _ = pathlib.Path(path).write_text("SPH:\n  h_min_ratio:\t0.01   # in units of the softening\n  resolution_eta:1.2348\n")
>>> params = parse(path)
>>> params.number("SPH:h_min_ratio"), params.number("SPH:resolution_eta"), params.line("SPH:resolution_eta")
(0.01, 1.2348, 3)
"""

from __future__ import annotations

import math
from pathlib import Path

import unyt

from ..criteria.run_parameters import AdaptiveSoftening, HMinRule, RunParameters, SofteningRule
from ..errors import ParameterFileError
from ..io.mu import SWIFT_DEFAULT_X_H
from ..sph.kernels import get_kernel
from . import ics
from ._text import Parameters, Value, read_output_list, read_text

__all__ = ["parse", "run_parameters", "read", "looks_like_swift"]

SWIFT_DEFAULT_KERNEL = "cubic_spline"
"""SWIFT's SPH kernel without ``--with-kernel`` (configure.ac)."""

_FLT_MAX = 3.4028234663852886e38
_PC_CM = float(unyt.unyt_quantity(1.0, "pc").to("cm"))
_OUTPUT_KINDS = {"redshift": "redshift", "scale factor": "a", "scale-factor": "a", "time": "time"}


def _indentation(line: str) -> int:
    """Spaces after the first character (SWIFT's ``count_indentation``)."""
    n = 0
    for ch in line[1:]:
        if ch != " ":
            break
        n += 1
    return n


def _split(content: str) -> tuple[str, str]:
    """Name and value of a line: the name ends at the first ``:`` or tab (SWIFT's ``strtok`` on both)."""
    body = content.lstrip(":\t")
    cut = min((i for i in (body.find(":"), body.find("\t")) if i >= 0), default=len(body))
    return body[:cut].strip(" \t"), body[cut + 1:].strip(" \t")


def parse(path) -> Parameters:
    """Read a SWIFT parameter file into ``Section:name`` -> value, as SWIFT's parser does.

    Raises
    ------
    ParameterFileError
        The file is missing, binary, or breaks SWIFT's rules (the message names the line).
    """
    lines = read_text(path, "SWIFT parameter file")
    values: dict = {}
    sections: set = set()
    section, in_section, indent = "", False, None
    for number, raw in enumerate(lines, start=1):
        if raw.startswith("#"):
            continue
        content = raw.split("#", 1)[0].rstrip("\r\n")
        if not content.strip() or ":" not in content:
            continue
        content = content.rstrip()
        if content[0] in " \t":
            if not in_section:
                if content[0] == " ":
                    raise ParameterFileError(path, f"{content.strip()!r}: a parameter indented outside any section",
                                             number)
                continue
            if indent is None:
                indent = _indentation(content)
            elif _indentation(content) != indent:
                raise ParameterFileError(path, f"{content.strip()!r}: indented unlike the first parameter of "
                                         f"section {section.rstrip(':')}", number)
            name, value = _split(content)
            full = section + name
            if not value:
                raise ParameterFileError(path, f"{full}: no value", number)
            if full in values:
                raise ParameterFileError(path, f"{full} given twice (first on line {values[full].line})", number)
            values[full] = Value(value, number)
            continue
        name, value = _split(content)
        if not value:
            if name in sections or name in values:
                raise ParameterFileError(path, f"section {name} given twice", number)
            sections.add(name)
            section, in_section, indent = name + ":", True, None
        else:
            if name in values or name in sections:
                raise ParameterFileError(path, f"{name} given twice", number)
            values[name] = Value(value, number)
            in_section, indent = False, None
    return Parameters(path, values)


def looks_like_swift(params: Parameters) -> bool:
    """Whether the parameters have SWIFT's required ``InternalUnitSystem`` section."""
    return any(k.startswith("InternalUnitSystem:") for k in params.keys())


def _softening(params: Parameters, length_pc: float, cosmological: bool) -> tuple[SofteningRule, list]:
    notes = []
    comoving_key = next((k for k in ("Gravity:comoving_baryon_softening", "Gravity:comoving_softening")
                         if k in params), None)
    max_key = next((k for k in ("Gravity:max_physical_baryon_softening", "Gravity:max_physical_softening")
                    if k in params), None)
    if max_key is None and comoving_key is None:
        if not any(k.startswith("Gravity:") for k in params.keys()):
            raise ParameterFileError(params.filename, "no Gravity section: hydrodynamics without self-gravity, where "
                                     "h_min = h_min_ratio x softening is 0 and the softened-gravity criteria do not "
                                     "apply")
        raise ParameterFileError(params.filename, "no Gravity:max_physical_baryon_softening: SWIFT needs it for a run "
                                 "with gas and self-gravity (src/gravity_properties.c:185-190, 229)")
    for key in (comoving_key, max_key):
        if key is not None and key.endswith(("comoving_softening", "max_physical_softening")):
            notes.append(f"{key}: the softening name of SWIFT versions before the baryon/DM split")
    eps_max = None if max_key is None else params.number(max_key, positive=True) * length_pc
    eps_com = None if comoving_key is None else params.number(comoving_key, positive=True) * length_pc
    if not cosmological:
        if eps_max is None:
            raise ParameterFileError(params.filename, "no Gravity:max_physical_baryon_softening: SWIFT needs it "
                                     "without cosmology (src/gravity_properties.c:229)", params.line(comoving_key))
        return SofteningRule(None, eps_max, f"{max_key} (no Cosmology:a_begin: not cosmological)"), notes
    if eps_com is None or eps_max is None:
        missing = "Gravity:comoving_baryon_softening" if eps_com is None else "Gravity:max_physical_baryon_softening"
        raise ParameterFileError(params.filename, f"no {missing}: a cosmological run (Cosmology:a_begin) needs both "
                                 "softenings (src/gravity_properties.c:185-190)")
    return SofteningRule(eps_com, eps_max, f"min(a x {comoving_key}, {max_key})"), notes


def _outputs(params: Parameters, directory: Path, a_begin: float, a_end: float) -> tuple[tuple, str]:
    """Output scale factors of a cosmological run, and where they come from."""
    if params.flag("Snapshots:output_list_on"):
        name = params.text("Snapshots:output_list")
        if name is None:
            raise ParameterFileError(params.filename, "Snapshots:output_list_on = 1 but no Snapshots:output_list",
                                     params.line("Snapshots:output_list_on"))
        path = directory / name
        if path.exists():
            kind, values = read_output_list(path, _OUTPUT_KINDS)
            if kind == "time":
                raise ParameterFileError(path, "an output list of times in a cosmological run: scale factors or "
                                         "redshifts expected")
            a = [1.0 / (1.0 + v) if kind == "redshift" else v for v in values]
            a = [x for x in a if a_begin <= x <= a_end * (1 + 1e-12)]
            if a:
                return tuple(a), f"Snapshots:output_list {name} ({len(a)} outputs in a_begin..a_end)"
        return (a_begin, a_end), f"a_begin..a_end (the output list {name} is not next to the file)"
    first = params.number("Snapshots:scale_factor_first", a_begin, positive=True)
    delta = params.number("Snapshots:delta_time")
    if delta is not None and delta > 1.0:
        n = int(math.floor(math.log(a_end / first) / math.log(delta) + 1e-9)) if a_end > first else 0
        a = tuple(first * delta**k for k in range(min(n, 100000) + 1))
        return a, f"Snapshots:scale_factor_first x delta_time^k up to Cosmology:a_end ({len(a)} outputs)"
    return (max(first, a_begin), a_end), "Snapshots:scale_factor_first .. Cosmology:a_end"


def _adaptive(params: Parameters, length_pc: float, adaptive: bool | None) -> AdaptiveSoftening | None:
    """Adaptive softening limits, when the run has it.

    ``adaptive=None`` (a parameter file): the limits are taken to mean adaptive softening when one
    differs from SWIFT's default (min 0, max FLT_MAX / 3 as SWIFT writes it, or ``FLT_MAX`` as
    examples/parameter_example.yml documents it), since SWIFT writes the defaults into every
    used_parameters.yml and snapshot whether or not it was configured ``--with-adaptive-softening``.
    ``adaptive=True/False``: the caller knows (a snapshot's ``Code/Configuration options``).
    """
    has = "Gravity:max_adaptive_softening" in params or "Gravity:min_adaptive_softening" in params
    text = params.text("Gravity:max_adaptive_softening", "FLT_MAX").strip()
    max_value = math.inf if text == "FLT_MAX" else params.number("Gravity:max_adaptive_softening", positive=True)
    min_value = params.number("Gravity:min_adaptive_softening", 0.0, non_negative=True)
    default_max = not math.isfinite(max_value) or max_value >= _FLT_MAX / 3.0 * (1 - 1e-5)
    if adaptive is None:
        adaptive = has and (min_value > 0 or not default_max)
    if not adaptive:
        return None
    max_pc = math.inf if default_max else max_value * length_pc
    how = "set in the parameters" if has else "SWIFT's defaults"
    return AdaptiveSoftening(min_value * length_pc, max_pc, f"Gravity:min/max_adaptive_softening ({how}; "
                             "adaptive only when SWIFT is configured --with-adaptive-softening)")


def run_parameters(params: Parameters, *, directory=None, kernel: str | None = None, read_ics: bool = True,
                   name: str | None = None, adaptive: bool | None = None) -> RunParameters:
    """The run's resolution from SWIFT parameters (a file's, or a snapshot's ``/Parameters`` as :class:`Parameters`).

    Parameters
    ----------
    params : Parameters
    directory : path, optional
        Where relative file names (ICs, output list) are resolved: the parameter file's directory.
    kernel : str, optional
        The SPH kernel SWIFT was configured with; default SWIFT's cubic spline (see the module notes).
    read_ics : bool
        Read the particle mass from the initial conditions when they exist.
    name : str, optional
    adaptive : bool, optional
        Whether SWIFT was configured ``--with-adaptive-softening`` (a snapshot says so; a parameter
        file does not, see :func:`_adaptive`).

    Raises
    ------
    ParameterFileError
        For a missing unit, softening or a bad value (file and line named).
    """
    file = params.filename
    directory = Path(file).parent if directory is None else Path(directory)
    for key in ("InternalUnitSystem:UnitMass_in_cgs", "InternalUnitSystem:UnitLength_in_cgs"):
        params.require(key, "SWIFT needs the InternalUnitSystem section (not a SWIFT parameter file?)")
    if not any(k.startswith("SPH:") for k in params.keys()):
        raise ParameterFileError(file, "no SPH section: a run without SPH gas, so no smoothing length to check")
    params.number("InternalUnitSystem:UnitMass_in_cgs", positive=True)
    length_pc = params.number("InternalUnitSystem:UnitLength_in_cgs", positive=True) / _PC_CM
    cosmological = "Cosmology:a_begin" in params
    softening, notes = _softening(params, length_pc, cosmological)
    sources = {"softening": softening.source}
    kernel_name = get_kernel(kernel).name if kernel else SWIFT_DEFAULT_KERNEL
    sources["kernel"] = ("given" if kernel else
                         "SWIFT's default, the cubic spline (the kernel is a configure option, --with-kernel, that "
                         "the parameter file does not record; give the run's)")
    ratio = params.number("SPH:h_min_ratio", 0.0, non_negative=True)
    sources["h_min"] = "SPH:h_min_ratio" if "SPH:h_min_ratio" in params else "SPH:h_min_ratio not given: SWIFT's 0"
    eta = params.number("SPH:resolution_eta", None, positive=True)
    if eta is None:
        raise ParameterFileError(file, "no SPH:resolution_eta: SWIFT needs it (src/hydro_properties.c), and eq. 7 does")
    sources["eta"] = "SPH:resolution_eta"
    x_h = params.number("SPH:H_mass_fraction", SWIFT_DEFAULT_X_H, positive=True)
    sources["X_H"] = "SPH:H_mass_fraction" if "SPH:H_mass_fraction" in params else "SWIFT's default 1 - 0.248"
    adaptive = _adaptive(params, length_pc, adaptive)
    if adaptive is not None:
        sources["adaptive"] = adaptive.source
        if kernel_name != "wendland_c2":
            notes.append("SWIFT's adaptive softening exists for the Wendland C2 kernel only "
                         "(src/adaptive_softening.h:36-40): give the kernel as wendland_c2")
    elif "Gravity:max_adaptive_softening" in params or "Gravity:min_adaptive_softening" in params:
        sources["adaptive"] = ("Gravity:min/max_adaptive_softening at SWIFT's defaults, which SWIFT writes whether or "
                               "not it was configured --with-adaptive-softening: taken as fixed softening")
    scale_factors = ()
    if cosmological:
        a_begin = params.number("Cosmology:a_begin", positive=True)
        a_end = params.number("Cosmology:a_end", None, positive=True)
        if a_end is None:
            raise ParameterFileError(file, "no Cosmology:a_end: SWIFT needs it with Cosmology:a_begin",
                                     params.line("Cosmology:a_begin"))
        if not a_begin < a_end <= 1.0 + 1e-12:
            raise ParameterFileError(file, f"Cosmology:a_begin = {a_begin:g}, a_end = {a_end:g}: need "
                                     "0 < a_begin < a_end <= 1", params.line("Cosmology:a_end"))
        scale_factors, sources["outputs"] = _outputs(params, directory, a_begin, a_end)
    mass, mass_src = None, "not known"
    if read_ics:
        mass, mass_src = ics.swift_gas_mass(params, directory)
    sources["particle_mass"] = mass_src
    return RunParameters("SWIFT", HMinRule.swift(ratio, kernel_name), softening, mass, kernel_name, eta,
                         scale_factors, adaptive, x_h, sources, tuple(notes), name or Path(file).name)


def read(path, *, kernel: str | None = None) -> RunParameters:
    """Read a SWIFT parameter file: :func:`parse` then :func:`run_parameters`."""
    return run_parameters(parse(path), kernel=kernel)

