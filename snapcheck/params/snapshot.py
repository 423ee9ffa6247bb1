"""The run a snapshot belongs to, described as its parameter file would describe it (for the audit's advice).

:func:`run_parameters_of` reads the snapshot's own run-time parameters (``snap.metadata.parameters``:
SWIFT's and GADGET-4's ``/Parameters`` group) with the same readers as the pre-flight
(:mod:`snapcheck.params.swift`, :mod:`snapcheck.params.gadget`), so that the audit's recommendation
and ``snapcheck criteria --params`` of the same run are one computation. The particle mass, kernel,
eta and X_H are the audit's (the snapshot's, with any overrides). When the snapshot carries no
usable parameters, or the audit's h_min or softening is not the one its parameters give (an
override on the command line), the run is described by the audit's :class:`Resolution` alone:
the code's own rule at that softening, or the physical h_min for other codes.

Examples
--------
A cosmological SWIFT-layout snapshot at z = 3 with SWIFT's softening rule in its ``/Parameters``
(comoving 2 kpc, at most 500 pc physical: 500 pc from z = 3 on) and ``h_min_ratio`` 0.1:

>>> import numpy as np, unyt, tempfile, os, snapcheck
>>> from snapcheck.io.write import write_swift
>>> rng = np.random.default_rng(1)
>>> gas = {"coordinates": unyt.unyt_array(rng.random((100, 3)), "Mpc"),
...        "masses": unyt.unyt_array(np.full(100, 1e6), "Msun"),
...        "smoothing_lengths": unyt.unyt_array(np.full(100, 0.01), "Mpc")}
>>> path = os.path.join(tempfile.mkdtemp(), "snap_0010.hdf5")
>>> write_swift(path, boxsize=1 * unyt.Mpc, gas=gas, scale_factor=0.25, softening=500 * unyt.pc,
...             comoving_softening=2 * unyt.kpc, h_min_ratio=0.1,
...             parameters={"Cosmology:a_begin": 0.01, "Cosmology:a_end": 0.5})
>>> run = run_parameters_of(snapcheck.open(path))
>>> run.code, run.h_min.parameter, round(run.softening_pc(), 1), run.scale_factors
('SWIFT', 'SPH:h_min_ratio', 500.0, (0.01, 0.5))
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

from ..criteria.run_parameters import (
    GADGET_SUPPORT_PER_EPS,
    GIZMO_KERNEL_FUNCTIONS,
    AdaptiveSoftening,
    HMinRule,
    RunParameters,
    SofteningRule,
)
from ..errors import ParameterFileError
from ..units import L_SOFT_PER_EPS
from . import gadget, swift
from ._text import Parameters, Value

__all__ = ["run_parameters_of", "from_resolution", "CONSISTENCY_RTOL"]

CONSISTENCY_RTOL = 1e-2
"""The parameters' h_min and softening at the snapshot's scale factor must match the audit's to this
(SWIFT updates them once per step, up to ~1e-4 away from the output's a: io/swift.py), else the
audit's values were overridden and the run is described by them."""


def _as_parameters(filename: str, mapping) -> Parameters:
    return Parameters(filename, {str(k): Value(str(v), None) for k, v in dict(mapping or {}).items()})


def _from_resolution(code: str, res, X_H: float, name: str, why: str) -> RunParameters:
    """The run described by the audit's Resolution: the code's rule at the resolution's (fixed) softening."""
    eps = float(res.softening.v)
    h_min = 0.0 if res.h_min is None else float(res.h_min.v)
    gamma_k = res.gamma_k
    if code == "SWIFT":
        rule = HMinRule.swift(res.h_min_ratio or 0.0, res.kernel)
    elif code in ("Gadget-2", "EAGLE"):
        rule = HMinRule.gadget2(h_min * gamma_k / (GADGET_SUPPORT_PER_EPS * eps), res.kernel)
        rule = replace(rule, code=code)
    elif code == "GIZMO" and any(k == res.kernel for k, _ in GIZMO_KERNEL_FUNCTIONS.values()):
        number = next(n for n, (k, _) in GIZMO_KERNEL_FUNCTIONS.items() if k == res.kernel)
        per_eps = GIZMO_KERNEL_FUNCTIONS[number][1]
        rule = HMinRule.gizmo(h_min * gamma_k / (per_eps * eps), number)
        if rule.h_min_pc(eps) > h_min * (1 + CONSISTENCY_RTOL) + 1e-12:  # below GIZMO's floor: a given h_min
            rule = HMinRule.physical(h_min, code, res.kernel)
    elif code in ("Gadget-4", "Arepo") and h_min == 0.0:
        rule = replace(HMinRule.gadget4(res.kernel), code=code)
        if code == "Arepo":
            rule = replace(rule, source="AREPO (a moving mesh) has no minimum smoothing length")
    else:
        rule = HMinRule.physical(h_min, code, res.kernel)
    sources = {"particle_mass": res.sources.get("particle_mass", ""), "softening": res.sources.get("softening", ""),
               "h_min": res.sources.get("h_min", ""), "kernel": res.sources.get("kernel", ""),
               "eta": res.sources.get("eta", "")}
    adaptive = None
    if res.softening_mode == "adaptive":  # snapcheck's convention: l_soft = max(l_soft,min, l_smooth), sec. 3.2.1.2
        adaptive = AdaptiveSoftening(None, math.inf, res.sources.get("softening_mode", "adaptive softening"),
                                     support_per_eps=L_SOFT_PER_EPS)
    return RunParameters(code, rule, SofteningRule(None, eps, sources["softening"]), float(res.particle_mass.v),
                         res.kernel, res.eta, (), adaptive, X_H, sources, (why,) if why else (), name)


def from_resolution(resolution, X_H: float, code: str | None = None, name: str = "") -> RunParameters:
    """The run as a :class:`Resolution` alone describes it: the code's rule at its (fixed) softening.

    Without ``code``, the code is read from where the resolution's values came from: SWIFT's
    ``SPH:`` parameters (``SPH:h_min_ratio``, ``SPH:resolution_eta``), GADGET-2's
    ``MinGasHsmlFractional``, GADGET-4's "no minimum"; other sources (the command line, a preset)
    give the physical h_min. A snapshot's run is better
    described by :func:`run_parameters_of`, which reads its parameters.
    """
    if code is None:
        source = str(resolution.sources.get("h_min", ""))
        swift_names = any("SPH:" in str(v) for v in resolution.sources.values())  # SWIFT's Section:name
        code = ("SWIFT" if ("h_min_ratio" in source or "h-min-ratio" in source or swift_names) else
                "Gadget-2" if "MinGasHsmlFractional =" in source else "Gadget-4" if "Gadget-4" in source else "unknown")
    return _from_resolution(code, resolution, float(X_H), name, "")


def _consistent(run: RunParameters, res, a: float | None) -> bool:
    h_run, h_res = run.h_min_pc(a), (0.0 if res.h_min is None else float(res.h_min.v))
    eps_run, eps_res = run.softening_pc(a), float(res.softening.v)
    same_h = math.isclose(h_run, h_res, rel_tol=CONSISTENCY_RTOL, abs_tol=1e-9)
    return same_h and math.isclose(eps_run, eps_res, rel_tol=CONSISTENCY_RTOL)


def run_parameters_of(snap, resolution=None, X_H: float | None = None) -> RunParameters:
    """The run a snapshot belongs to, for the audit's recommendation in the code's own parameter.

    Parameters
    ----------
    snap : Snapshot
        Its ``code``, ``redshift`` and ``metadata.parameters`` are read (nothing from disk).
    resolution : Resolution, optional
        The audit's (after overrides); default ``snap.resolution``.
    X_H : float, optional
        The audit's hydrogen mass fraction; default the snapshot's one X_H (``snap.hydrogen_mass_fraction``).

    Returns
    -------
    RunParameters
        Its particle mass, kernel, eta and X_H are the audit's. ``notes`` say when the snapshot's
        parameters could not be used.
    """
    res = snap.resolution if resolution is None else resolution
    code = str(getattr(snap, "code", "unknown") or "unknown")
    name = Path(str(getattr(snap, "filename", "snapshot"))).name
    x_h = float(X_H if X_H is not None else snap.hydrogen_mass_fraction)
    meta = getattr(snap, "metadata", None)
    mapping = getattr(meta, "parameters", None) or {}
    redshift = getattr(snap, "redshift", None)
    a = None if redshift is None else 1.0 / (1.0 + float(redshift))
    directory = Path(str(getattr(snap, "filename", "."))).parent
    run, why = None, ""
    if mapping and code in ("SWIFT", "Gadget-4", "Gadget-2", "GIZMO"):
        mapping = dict(mapping)
        units = getattr(meta, "units", None) or {}
        if code == "SWIFT":  # the internal units, from the reader when /Parameters lacks them
            for key, unit in (("UnitMass_in_cgs", "internal_mass_g"), ("UnitLength_in_cgs", "internal_length_cm")):
                if units.get(unit) is not None:
                    mapping.setdefault(f"InternalUnitSystem:{key}", units[unit])
        params = _as_parameters(str(getattr(snap, "filename", "snapshot")), mapping)
        try:
            if code == "SWIFT":
                run = swift.run_parameters(params, directory=directory, kernel=res.kernel, read_ics=False, name=name,
                                           adaptive=res.softening_mode == "adaptive")
            else:
                run = gadget.run_parameters(params, code=code, kernel=res.kernel, directory=directory, name=name,
                                            read_ics=False)
        except ParameterFileError as exc:
            run, why = None, f"the snapshot's /Parameters do not describe the run's h_min rule ({exc.problem})"
        if run is not None and not _consistent(run, res, a if run.softening.cosmological else None):
            run, why = None, ("the audit's h_min or softening is not the one the snapshot's /Parameters give (given "
                              "on the command line?): the recommendation uses the audit's")
    if run is None:
        return _from_resolution(code, res, x_h, name, why)
    sources = {**run.sources, "particle_mass": res.sources.get("particle_mass", run.sources.get("particle_mass", "")),
               "eta": res.sources.get("eta", run.sources.get("eta", "")),
               "kernel": res.sources.get("kernel", run.sources.get("kernel", ""))}
    return replace(run, particle_mass_Msun=float(res.particle_mass.v), eta=res.eta, kernel=res.kernel, X_H=x_h,
                   sources=sources)
