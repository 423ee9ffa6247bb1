"""Outputs of one run, as a series against redshift (cosmological runs) or time.

Two outputs belong to one run when they come from one simulation, not when their physical
resolution agrees: with a comoving softening, the softening and h_min in effect change with the
scale factor a (comoving value x a, until the maximal physical value; h_min = h_min_ratio x 3 eps
/ gamma_k follows it), so the outputs of one cosmological run have different physical values. The
run key (:func:`run_identity`) is

* the code, and the run's identity from its metadata: the header's run name and code revision
  (:func:`snapcheck.io.runs.run_identity`) and the run-time parameters that define the run (initial
  conditions file, cosmology, box in comoving code units, output base name);
* the baryon particle mass (to 1e-6 relative; 5 % when it is a median of the gas masses, which
  change with enrichment);
* the softening and h_min *rules*: the comoving and maximal physical softening parameters, the
  h_min ratio (SWIFT ``Gravity:comoving_baryon_softening``, ``Gravity:max_physical_baryon_softening``,
  ``SPH:h_min_ratio``; GADGET-4 ``SofteningComovingClassN``, ``SofteningMaxPhysClassN``,
  ``MinGasHsmlFractional``...), or, without them (or overridden on the command line), the
  physical values themselves, to 1e-6.

Outputs with equal keys and distinct times form a :class:`Series`, ordered by scale factor (or
time), drawn against redshift when cosmological. The softening switches from comoving to maximal
physical at a = eps_max,phys / eps_comoving (SWIFT ``gravity_props_update``; GADGET-4
``set_softenings``): the series states that redshift.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import pandas as pd

from ..io.runs import run_identity as header_identity

__all__ = ["run_identity", "same_run", "same_resolution", "group_series", "Series", "IDENTITY_PARAMETERS",
           "RULE_PARAMETERS"]

IDENTITY_PARAMETERS = {
    "SWIFT": ("InitialConditions:file_name", "Cosmology:h", "Cosmology:Omega_cdm", "Cosmology:Omega_b",
              "Cosmology:Omega_lambda", "Cosmology:a_begin", "Snapshots:basename"),
    "Gadget": ("InitCondFile", "OutputDir", "SnapshotFileBase", "HubbleParam", "Omega0", "OmegaBaryon", "OmegaLambda",
               "BoxSize", "TimeBegin"),
}
"""Run-time parameters that name the run, per code family (``/Parameters`` of the file)."""
RULE_PARAMETERS = {
    "SWIFT": ((("Gravity:comoving_baryon_softening", "Gravity:comoving_softening"),
               ("Gravity:max_physical_baryon_softening", "Gravity:max_physical_softening"), ("SPH:h_min_ratio",))),
    "Gadget-4": ((("SofteningComovingClass{c}",), ("SofteningMaxPhysClass{c}",), ("MinGasHsmlFractional",))),
    "Arepo": ((("SofteningComovingType{c}",), ("SofteningMaxPhysType{c}",), ("MinGasHsmlFractional",))),
    "Gadget": ((("SofteningGas", "Softening_Type0"), ("SofteningGasMaxPhys", "Softening_Type0_MaxPhysLimit"),
                ("MinGasHsmlFractional",))),
}
"""(comoving softening, maximal physical softening, h_min rule) parameter names, first found wins."""
MASS_RTOL = 1e-6
MEDIAN_MASS_RTOL = 0.05
VALUE_RTOL = 1e-6


def _family(code: str) -> str:
    return "SWIFT" if code == "SWIFT" else "Gadget"


def _first(params, names, cls) -> tuple:
    for name in names:
        key = name.format(c=cls)
        if key in params:
            try:
                return key, float(params[key])
            except (TypeError, ValueError):
                return key, None
    return None, None


def run_identity(snap) -> dict:
    """The run key of one output: code, identity, particle mass, rules, and a, z, t (see the module docstring)."""
    code = str(getattr(snap, "code", ""))
    params = dict(getattr(snap, "parameters", {}) or {})
    res = snap.resolution
    sources = dict(res.sources or {})
    identity = {}
    metadata = getattr(snap, "metadata", None)
    if metadata is not None and getattr(metadata, "files", None):
        identity.update(header_identity(metadata))
    for key in IDENTITY_PARAMETERS[_family(code)]:
        if key in params:
            identity[key] = str(params[key])
    cls = params.get("SofteningClassOfPartType0", params.get("SofteningTypeOfPartType0", 0))
    names = RULE_PARAMETERS.get(code, RULE_PARAMETERS["SWIFT" if code == "SWIFT" else "Gadget"])
    rules = {}
    comoving = max_phys = None
    for kind, keys in zip(("comoving_softening", "max_physical_softening", "h_min_rule"), names, strict=True):
        key, value = _first(params, keys, cls)
        if key is not None:
            rules[kind] = (key, value)
        comoving = value if kind == "comoving_softening" else comoving
        max_phys = value if kind == "max_physical_softening" else max_phys
    overridden = [k for k in ("softening", "h_min") if "command line" in str(sources.get(k, ""))
                  or "override" in str(sources.get(k, ""))]
    physical = {"softening_pc": float(res.softening.to_value("pc")),
                "h_min_pc": float(res.h_min.to_value("pc")) if res.h_min is not None else None}
    a = float(getattr(snap, "scale_factor", 1.0) or 1.0)
    z = getattr(snap, "redshift", None)
    a_switch = None
    if z is not None and comoving and max_phys and comoving > 0 and max_phys > 0:
        a_switch = max_phys / comoving
    time = getattr(snap, "time", None)
    return {"code": code, "identity": identity, "rules": rules, "overridden": overridden, "physical": physical,
            "particle_mass_Msun": float(res.particle_mass.to_value("Msun")),
            "particle_mass_is_median": str(sources.get("particle_mass", "")).startswith("median"),
            "scale_factor": a, "redshift": None if z is None else float(z),
            "time_Myr": None if time is None else float(time.to_value("Myr")), "switch_scale_factor": a_switch}


def _close(x, y, rtol) -> bool:
    return x is not None and y is not None and math.isclose(float(x), float(y), rel_tol=rtol, abs_tol=1e-300)


def same_run(a: dict, b: dict) -> bool:
    """Whether two run keys (:func:`run_identity`) are outputs of one run (the module docstring's rule).

    Examples
    --------
    Two outputs of one SWIFT run, at z = 9 and z = 2.5: their physical softenings differ (1.5 and
    3 kpc), their rules do not; another h_min ratio is another run.

    >>> rules = {"comoving_softening": ("Gravity:comoving_baryon_softening", 0.015),
    ...          "max_physical_softening": ("Gravity:max_physical_baryon_softening", 0.003),
    ...          "h_min_rule": ("SPH:h_min_ratio", 0.1)}
    >>> z9 = {"code": "SWIFT", "identity": {"RunName": "L8N24"}, "rules": rules, "overridden": [],
    ...       "particle_mass_Msun": 2.278e8, "particle_mass_is_median": False,
    ...       "physical": {"softening_pc": 1500.0, "h_min_pc": 232.4}}
    >>> z25 = dict(z9, physical={"softening_pc": 3000.0, "h_min_pc": 464.8})
    >>> same_run(z9, z25), same_run(z9, dict(z25, rules={**rules, "h_min_rule": ("SPH:h_min_ratio", 0.01)}))
    (True, False)
    """
    if a["code"] != b["code"]:
        return False
    shared = set(a["identity"]) & set(b["identity"])
    if any(a["identity"][k] != b["identity"][k] for k in shared):
        return False
    rtol = MEDIAN_MASS_RTOL if a["particle_mass_is_median"] or b["particle_mass_is_median"] else MASS_RTOL
    if not _close(a["particle_mass_Msun"], b["particle_mass_Msun"], rtol):
        return False
    use_rules = a["rules"] and b["rules"] and not a["overridden"] and not b["overridden"] and \
        set(a["rules"]) == set(b["rules"])
    if use_rules:
        return all(a["rules"][k][0] == b["rules"][k][0] and _close(a["rules"][k][1], b["rules"][k][1], VALUE_RTOL)
                   for k in a["rules"])
    pa, pb = a["physical"], b["physical"]
    return all(_close(pa.get(k), pb.get(k), VALUE_RTOL) or pa.get(k) == pb.get(k) for k in set(pa) | set(pb))


@dataclass(frozen=True)
class Series:
    """Outputs of one run: their positions in the audit, ordered by scale factor (or time).

    Attributes
    ----------
    indices : tuple of int
        Positions of the outputs in ``AuditResult.snapshots``, in time order.
    against : {"redshift", "time"}
        What the series is drawn against (redshift for a cosmological run).
    switch_redshift : float or None
        Where the softening switches from comoving to maximal physical (None: no switch).
    rules : dict
        The softening and h_min rules of the run (parameter -> value), or the physical values.
    """

    indices: tuple
    against: str
    switch_redshift: float | None = None
    rules: dict = field(default_factory=dict)

    def table(self, audits) -> pd.DataFrame:
        """One row per output, in order: z, a, t, softening and h_min in effect, regime, zone masses, h_min fraction, clumps, haloes."""
        rows = []
        for i in self.indices:
            s = audits[i]
            run = _key(s)
            a_sw = run.get("switch_scale_factor")
            regime = None if a_sw is None else ("comoving" if run.get("scale_factor", 1.0) < a_sw else "maximal physical")
            halo, res = s.haloes, s.info.resolution.to_dict()
            rows.append({
                "snapshot": s.name, "redshift": s.info.redshift, "scale_factor": run.get("scale_factor", 1.0),
                "time_Myr": s.info.time_Myr, "softening_pc": res.get("softening_pc"),
                "h_min_pc": res.get("h_min_pc"), "softening_regime": regime,
                "zone_mass_stored_Msun": s.gas.zone_mass_Msun("stored"),
                "zone_mass_recomputed_Msun": s.gas.zone_mass_Msun("recomputed"),
                "fraction_at_h_min": s.gas.fraction_at_h_min_mass, "gas_count": s.gas.count,
                "clumps": s.clumps.counts.get("count", 0),
                "haloes": None if halo is None else len(halo.haloes),
                "haloes_with_zone_gas": None if halo is None else int((halo.haloes["zone_mass_recomputed_Msun"] > 0).sum()),
                "zone_mass_in_haloes_Msun": None if halo is None else float(halo.haloes["zone_mass_recomputed_Msun"].sum()),
            })
        return pd.DataFrame(rows)

    def summary(self, audits) -> dict:
        """summary.json's entry of the series."""
        table = self.table(audits)
        return {"outputs": [audits[i].name for i in self.indices], "against": self.against,
                "softening_switch_redshift": self.switch_redshift,
                "rules": {k: v for k, v in self.rules.items()},
                "rows": [{k: _plain(v) for k, v in r.items()} for r in table.to_dict(orient="records")]}


def _plain(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if hasattr(v, "item"):
        v = v.item()
        return None if isinstance(v, float) and not math.isfinite(v) else v
    return v


def _key(s) -> dict:
    """The run key of a SnapshotAudit: its own, or (an audit built without a snapshot) one from its resolution.

    The latter compares the physical softening and h_min, or for a cosmological output the h_min
    ratio (its physical values change with a).
    """
    if getattr(s, "run", None):
        return s.run
    info = s.info
    res = info.resolution.to_dict()
    z = info.redshift
    ratio = getattr(info.resolution, "h_min_ratio", None)
    # a cosmological output's physical softening follows a; without the run's parameters its h_min ratio is the rule
    rules = {"h_min_rule": ("h_min_ratio", float(ratio))} if z is not None and ratio is not None else {}
    return {"code": info.code, "identity": {}, "rules": rules, "overridden": [], "particle_mass_is_median": False,
            "physical": {"softening_pc": res.get("softening_pc"), "h_min_pc": res.get("h_min_pc")},
            "particle_mass_Msun": res.get("particle_mass_Msun"), "scale_factor": 1.0 / (1.0 + z) if z is not None else 1.0,
            "redshift": z, "time_Myr": info.time_Myr, "switch_scale_factor": None}


def group_series(audits) -> list[Series]:
    """The runs among the audited outputs: each a :class:`Series` (a single output is a series of one)."""
    groups: list[list[int]] = []
    keys = [_key(s) for s in audits]
    for i, key in enumerate(keys):
        for g in groups:
            if same_run(keys[g[0]], key):
                g.append(i)
                break
        else:
            groups.append([i])
    out = []
    for g in groups:
        runs = [keys[i] for i in g]
        cosmological = all(r.get("redshift") is not None for r in runs)
        order = sorted(g, key=lambda i: keys[i].get("scale_factor", 1.0) if cosmological
                       else (audits[i].info.time_Myr if audits[i].info.time_Myr is not None else math.inf))
        first = runs[0]
        a_sw = first.get("switch_scale_factor")
        rules = {v[0]: v[1] for v in first.get("rules", {}).values()} if not first.get("overridden") else {}
        if not rules:
            rules = dict(first.get("physical", {}))
        out.append(Series(tuple(order), "redshift" if cosmological else "time",
                          None if a_sw is None or a_sw >= 1.0 else 1.0 / a_sw - 1.0, rules))
    return out


def same_resolution(a, b) -> bool:
    """Same particle mass, softening and h_min in effect (to 1e-6 relative): two audits' physical values.

    Outputs of one run with a comoving softening differ here; :func:`same_run` compares the
    run's rules instead.
    """
    ra, rb = a.info.resolution, b.info.resolution
    for x, y in ((ra.particle_mass, rb.particle_mass), (ra.softening, rb.softening), (ra.h_min, rb.h_min)):
        if x is None or y is None or not math.isclose(float(x.v), float(y.to_value(x.units)), rel_tol=1e-6,
                                                      abs_tol=1e-12):
            return False
    return True
