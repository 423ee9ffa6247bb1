"""The pre-flight check of a parameter file: :func:`check_parameters` and its :class:`ParameterCheck`.

From the parameter file alone (and the initial conditions' header, when the file names them and
they exist): the particle mass, the softening and h_min in effect over the run's outputs, the
kernel and eta, adaptive softening, the runaway collapse zone at each output (eqs. 8-10), and the
one recommendation in the code's own parameter (eqs. 11/15, with eq. 13 for the softening).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..criteria import run_parameters as rp
from ..criteria.zones import CONDITION_II
from ..errors import InvalidParameterError, MissingResolutionError
from ..units import format_number, to_internal
from .detect import read_parameters

__all__ = ["check_parameters", "ParameterCheck", "ADAPTIVE_EQUATIONS"]

ADAPTIVE_EQUATIONS = (
    "eqs. 8/9 (n_H,hmin) and 11/15 (the h_min bound) do not depend on the softening and are unchanged "
    "(sec. 3.1: 'Equation 11 does not depend on epsilon')",
    "condition (ii) of the runaway zone (eq. 10 / lambda_J,s < h_min) is evaluated with the softening the gas has at "
    "h = h_min: SWIFT epsilon = gamma_k h_min / 3 within min/max_adaptive_softening (src/adaptive_softening.h:66-77)",
    "eq. 13 (a minimum constant softening) does not apply while the softening follows h: sub-kernel collapse is "
    "suppressed by design (sec. 3.2.2.2); it applies only where the softening sits at its floor",
)
"""What adaptive softening changes in the criteria (Ploeckinger et al. 2023; SWIFT's documentation,
doc/RTD/source/HydroSchemes/adaptive_softening.rst)."""


@dataclass(frozen=True)
class ParameterCheck:
    """The pre-flight of one parameter file.

    Attributes
    ----------
    path : str
    run : RunParameters
    advice : ParameterAdvice
        The one recommendation (eqs. 11/15, 13).
    rows : list of dict
        Softening, h_min and the runaway zone at the run's outputs (:func:`~snapcheck.criteria.run_parameters.zone_rows`).
    condition_ii : str
    """

    path: str
    run: rp.RunParameters
    advice: rp.ParameterAdvice
    rows: tuple
    condition_ii: str = "fit"

    @property
    def headline(self) -> str:
        """The recommendation in the code's own parameter."""
        return self.advice.headline

    @property
    def summary(self) -> dict:
        """JSON-ready: the run, the zone at each output, the recommendation, every source."""
        run = self.run
        outputs = None
        if run.cosmological:
            outputs = {"count": len(run.scale_factors), "z_first": 1 / run.scale_factors[0] - 1,
                       "z_last": 1 / run.scale_factors[-1] - 1, "source": run.sources.get("outputs")}
        return {
            "parameter_file": self.path, "code": run.code, "particle_mass_Msun": run.particle_mass_Msun,
            "kernel": run.kernel, "eta": run.eta, "X_H": run.X_H,
            "softening": {"comoving_pc": run.softening.comoving_pc, "max_physical_pc": run.softening.max_physical_pc,
                          "switch_redshift": (None if run.softening.switch_scale_factor is None
                                              else 1 / run.softening.switch_scale_factor - 1)},
            "h_min_rule": {"parameter": run.h_min.parameter, "value": run.h_min.value, "kind": run.h_min.kind,
                           "convention": run.h_min.source},
            "adaptive_softening": None if run.adaptive is None else {
                "min_pc": run.adaptive.min_pc, "max_pc": run.adaptive.max_pc if math.isfinite(run.adaptive.max_pc)
                else None, "source": run.adaptive.source, "what_changes": list(ADAPTIVE_EQUATIONS)},
            "outputs": outputs, "condition_ii": self.condition_ii,
            "by_output": [{k: (float(v) if isinstance(v, float) else v) for k, v in row.items()} for row in self.rows],
            "recommendation": self.advice.to_dict(), "sources": dict(run.sources), "notes": list(run.notes),
        }

    def text(self) -> str:
        """The table ``snapcheck criteria --params`` prints."""
        run, adv = self.run, self.advice
        src = run.sources
        rule = run.h_min
        pc = lambda x: format_number(x, 4, "pc")  # noqa: E731
        if rule.kind == "none":
            h_text = "none"
        elif rule.kind == "physical":
            h_text = pc(rule.value)
        else:
            h_text = f"{rule.parameter} = {format_number(rule.value, 4)}"
        rows = [("particle mass m_B", format_number(run.particle_mass_Msun, 3, "Msun"), src.get("particle_mass", "")),
                ("SPH kernel", run.kernel, src.get("kernel", "")),
                ("eta_res", format_number(run.eta, 5), src.get("eta", "")),
                ("hydrogen mass fraction X_H", format_number(run.X_H, 4), src.get("X_H", "")),
                ("softening epsilon (Plummer)", _softening_text(run), src.get("softening", "")),
                ("minimum smoothing length", h_text, rule.source),
                ("adaptive softening", "no" if run.adaptive is None else "yes", src.get("adaptive", "not in the file")),
                ("outputs", _outputs_text(run), src.get("outputs", ""))]
        width = max(len(r[0]) for r in rows) + 2
        vwidth = max(len(r[1]) for r in rows) + 2
        lines = [f"parameter file {self.path} ({run.code})"]
        lines += [f"  {a:<{width}}{b:<{vwidth}}{c}" for a, b, c in rows]
        lines.append("")
        lines.append("softening, h_min and the runaway zone over the run's outputs (eqs. 8-10, condition (ii): "
                     f"{self.condition_ii})")
        header = ("z", "epsilon [pc]", "h_min [pc]", "n_H,hmin [cm^-3]", "zone: T below [K] at n_H = 100 cm^-3")
        table = [header] + [(("-" if r["z"] is None else format_number(r["z"], 3)),
                             format_number(r["zone_softening_pc"], 4), format_number(r["h_min_pc"], 4),
                             format_number(r["n_H_hmin_cm3"]) if r["n_H_hmin_cm3"] is not None else "inf (no h_min)",
                             format_number(r["T_boundary_at_nH100_K"], 3)) for r in self.rows]
        widths = [max(len(r[i]) for r in table) + 3 for i in range(len(header))]
        lines += ["  " + "".join(f"{c:<{w}}" for c, w in zip(r, widths, strict=True)).rstrip() for r in table]
        if run.adaptive is not None:
            lines.append("  (adaptive softening: epsilon is the one the gas has at h = h_min)")
            lines.append("")
            lines.append("adaptive softening changes the criteria:")
            lines += [f"  - {t}" for t in ADAPTIVE_EQUATIONS]
        lines.append("")
        lines.append(f"recommendation (n_sim,max = {format_number(adv.n_sim_max_cm3, unit='cm^-3')}): {adv.headline}")
        lines += [f"* {s}." for s in adv.sentences]
        lines += [f"note: {n}" for n in run.notes]
        return "\n".join(lines)


def _softening_text(run) -> str:
    s = run.softening
    if s.comoving_pc is None:
        return format_number(s.max_physical_pc, 4, "pc")
    if s.max_physical_pc is None:
        return f"a x {format_number(s.comoving_pc, 4)} pc"
    return (f"min(a x {format_number(s.comoving_pc, 4)}, {format_number(s.max_physical_pc, 4)}) pc, "
            f"switch at z = {format_number(1 / s.switch_scale_factor - 1, 3)}")


def _outputs_text(run) -> str:
    if not run.cosmological:
        return "not cosmological"
    a = run.scale_factors
    return f"{len(a)}, z = {format_number(1 / a[0] - 1, 3)} to {format_number(1 / a[-1] - 1, 3)}"


def _density(value, name: str) -> float:
    """A number density in cm^-3: a unyt quantity, or a plain number taken as cm^-3."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    return float(to_internal(value, "number_density", name))


def check_parameters(path, *, particle_mass=None, kernel: str | None = None, code: str | None = None,
                     config=None, n_sim_max=rp.DEFAULT_N_SIM_MAX_CM3, n_max_subk=rp.DEFAULT_N_MAX_SUBK_CM3,
                     condition_ii: str = "fit") -> ParameterCheck:
    r"""Check a run's parameter file before the run: the runaway zone at each output and the one recommendation.

    Parameters
    ----------
    path : str or os.PathLike
        A SWIFT ``.yml`` (or ``used_parameters.yml``), a GADGET-2/4 or GIZMO parameter file.
    particle_mass : unyt_quantity, mass, optional
        m_B, when the initial conditions the file names are not there (or to override them).
    kernel : str, optional
        The SPH kernel (SWIFT: the ``--with-kernel`` the run was configured with; default SWIFT's
        cubic spline).
    code : str, optional
        Force the code (``"GIZMO"`` for a GIZMO file written with GADGET-2's names).
    config : str or os.PathLike, optional
        ``Config.sh`` (GADGET-4, GIZMO); default the one beside the file.
    n_sim_max, n_max_subk : unyt_quantity (number density) or float [cm^-3]
        n_sim,max of eq. (11) (default 1e4) and n_max,subk of eq. (13) (default 10).
    condition_ii : str
        How condition (ii) of the runaway zone is evaluated (default the fit, eq. A36).

    Returns
    -------
    ParameterCheck

    Raises
    ------
    ParameterFileError
        The file cannot be read or lacks what the criteria need (file and line named).
    MissingResolutionError
        The particle mass is not known: give ``particle_mass``.

    Examples
    --------
    A GADGET-4 file: no minimum smoothing length, so nothing to set; eq. (13) still checks the
    softening: l_soft = 1.5 x 50 pc is below l_smooth = gamma_k h(10 cm^-3) = 1.8257 x 197 pc = 360 pc
    for m_B = 1e6 Msun and 64 neighbours (eq. 7), so eq. (13) needs epsilon >= 360 / 1.5 = 241 pc:

    >>> import os, pathlib, tempfile, unyt
    >>> path = os.path.join(tempfile.mkdtemp(), "param.txt")
    >>> _ = pathlib.Path(path).write_text("UnitLength_in_cm 3.085678e21\nUnitMass_in_g 1.989e43\n"
    ...                                   "ComovingIntegrationOn 0\nSofteningComovingClass0 0.05\n"
    ...                                   "SofteningClassOfPartType0 0\nDesNumNgb 64\n")
    >>> check = check_parameters(path, particle_mass=1e6 * unyt.Msun)
    >>> check.run.code, check.headline
    ('Gadget-4', 'nothing to set: Gadget-4 applies no minimum smoothing length (h_min = 0)')
    >>> check.advice.softening_ok, round(check.advice.softening_min_subk_pc)
    (False, 241)
    """
    if condition_ii not in CONDITION_II:
        raise InvalidParameterError("condition_ii", condition_ii, f"must be one of {', '.join(CONDITION_II)}")
    n_sim, n_subk = _density(n_sim_max, "n_sim_max"), _density(n_max_subk, "n_max_subk")
    for name, n in (("n_sim_max", n_sim), ("n_max_subk", n_subk)):
        if not (math.isfinite(n) and n > 0):
            raise InvalidParameterError(name, n_sim_max if name == "n_sim_max" else n_max_subk,
                                        "must be a positive, finite number density")
    run = read_parameters(path, code=code, config=config, kernel=kernel)
    if particle_mass is not None:
        m = float(to_internal(particle_mass, "mass", "particle_mass"))
        if not (math.isfinite(m) and m > 0):
            raise InvalidParameterError("particle_mass", particle_mass, "must be positive")
        run = run.with_particle_mass(m, "given (--particle-mass)")
    if run.particle_mass_Msun is None:
        why = str(run.sources.get("particle_mass", "")).removeprefix("not known").lstrip(": ")
        raise MissingResolutionError("particle mass m_B", f"{path}: {why or 'not in the file'}; "
                                     "pass --particle-mass 1e5Msun")
    advice = rp.advise(run, n_sim, n_subk)
    rows = tuple(rp.zone_rows(run, condition_ii=condition_ii))
    return ParameterCheck(str(path), run, advice, rows, condition_ii)
