"""``snapcheck criteria``: the paper's resolution criteria for a set of resolution parameters.

Prints the inputs, the derived scales (n_H,hmin, the runaway collapse zone, l_soft, l_smooth) and
the recommendations of Ploeckinger et al. (2023) (eqs. 11/15 and 13), each with its unit and where
it comes from; optionally writes them as JSON and draws the density-temperature plane.
"""

from __future__ import annotations

import argparse
import math

from .._lazy import lazy_module
from ..errors import InvalidParameterError, MissingResolutionError
from ..units import format_number, parse_quantity
from ._common import add_force, check_range, number_density_type, write_json

unyt = lazy_module("unyt")  # imported on first use: building the parser needs no unyt

__all__ = ["register", "run", "criteria_summary"]

_EPILOG = """\
examples:
  snapcheck criteria --preset EAGLE
      the criteria for the EAGLE (100 Mpc)^3 parameters (Table 2 of the paper)
  snapcheck criteria --particle-mass 1e5Msun --softening 250pc --h-min-ratio 0.2 --plot plane.png
      your own run (SWIFT's SPH:h_min_ratio), and its density-temperature plane (Figs. 3-8)
  snapcheck criteria --preset ISOLATED-FIDUCIAL --h-min 7.75pc --json -
      a preset with h_min changed on the command line, as JSON on stdout
  snapcheck criteria --list-presets
      the literature parameter sets snapcheck knows
  snapcheck criteria --params run/params.yml --kernel wendland_c2
      pre-flight of a SWIFT parameter file: softening, h_min and the runaway zone over the run's outputs,
      and the one recommendation in SWIFT's own SPH:h_min_ratio (m_B from the ICs the file names)
  snapcheck criteria --params param.txt --particle-mass 1.2e6Msun
      the same for GADGET-2/4 or GIZMO (Config.sh read from beside the file, or --config)

Lengths and masses take units: 250pc, 0.25kpc, 1e5Msun. h_min is SWIFT's smoothing length h
(the kernel support is gamma_k h; Gadget, EAGLE and GIZMO store the support: divide by gamma_k).
exit status: 0 success, 2 bad input (one line on stderr). See docs/cli.md and docs/science.md.
"""

_CONDITIONS = ("fit", "root", "exact", "paper_eq10")

_RESOLUTION_OPTIONS = (  # (flag, metavar, help) of the resolution parameters, all strings checked in run()
    ("--preset", "NAME", "a literature parameter set, case-insensitive (EAGLE, EAGLE-HIGH-RES, APOSTLE-L1, "
     "ALTERNATIVE, ISOLATED-FIDUCIAL, FIREBOX, TNG50, ...; see --list-presets)"),
    ("--particle-mass", "M", "baryon particle mass m_B with a unit, e.g. 1e5Msun"),
    ("--softening", "L", "Plummer-equivalent gravitational softening epsilon, e.g. 250pc (the floor epsilon_min "
     "for adaptive softening)"),
    ("--h-min", "L", "minimum smoothing length in SWIFT's h convention, e.g. 77.5pc (0 for none)"),
    ("--h-min-ratio", "R", "SWIFT's SPH:h_min_ratio instead of --h-min: h_min = R x 3 epsilon / gamma_k"),
    ("--eta", "ETA", "eta_res, smoothing length over mean particle separation (default 1.2348, about 58 "
     "neighbours with Wendland C2)"),
    ("--kernel", "NAME", "SPH kernel (default wendland_c2; also cubic_spline, quintic_spline, wendland_c4, "
     "wendland_c6)"),
)


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``criteria`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "criteria",
        help="resolution criteria (runaway collapse zone, recommended h_min and softening) for a set of parameters",
        description="Compute the resolution criteria of Ploeckinger et al. (2023) for a particle mass, a "
        "gravitational softening and a minimum smoothing length: the density n_H,hmin above which h is held "
        "at h_min (eq. 8), the runaway collapse zone (sec. 3.1), the softening and smoothing scales of sec. "
        "3.2, and the recommended h_min (eqs. 11/15) and minimum constant softening (eq. 13).",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    src = p.add_argument_group("resolution parameters (a preset, or your own; options given with a preset "
                               "replace the preset's values)")
    for flag, metavar, text in _RESOLUTION_OPTIONS:
        src.add_argument(flag, metavar=metavar, help=text)
    src.add_argument("--adaptive-softening", action="store_true", help="the softening is adaptive "
                     "(l_soft = l_smooth) down to --softening")
    pre = p.add_argument_group("pre-flight of a run's parameter file (instead of the values above; --particle-mass "
                               "and --kernel still apply)")
    pre.add_argument("--params", metavar="FILE", help="a SWIFT .yml (or used_parameters.yml), a GADGET-2/4 or GIZMO "
                     "parameter file: read softening, h_min rule, eta and outputs from it, and m_B from the initial "
                     "conditions it names when they exist (else give --particle-mass)")
    pre.add_argument("--config", metavar="FILE", help="the run's Config.sh (GADGET-4, GIZMO; default: the one beside "
                     "--params, if any)")
    pre.add_argument("--code", metavar="NAME", help="the code the parameter file is for, when its names do not say "
                     "(SWIFT, Gadget-2, Gadget-4, GIZMO; default: detected)")
    crit = p.add_argument_group("criteria")
    crit.add_argument("--condition-ii", metavar="HOW", default="fit", help="how condition (ii) of the runaway "
                      "zone, lambda_J,s < h_min, is evaluated: fit (eq. A36, default), root (eq. A35), exact "
                      "(exact free fall), or paper_eq10 (the paper's eq. 10 with its 27 K)")
    crit.add_argument("--n-sim-max", "--n-max", dest="n_max", metavar="N", default="1e4",
                      type=number_density_type("--n-sim-max"), help="highest gas density expected in the run, "
                      "n_sim,max, in cm^-3 (1e4) or with a unit (1e4cm**-3), as for snapcheck audit, for the h_min "
                      "recommendation of eqs. 11/15 (default 1e4)")
    crit.add_argument("--n-max-subk", metavar="N", default="10", type=number_density_type("--n-max-subk"),
                      help="density (cm^-3, or with a unit) below which sub-kernel "
                      "collapse (zone D) is tolerated, for the softening recommendation of eq. 13 (default 10)")
    out = p.add_argument_group("output")
    out.add_argument("--json", metavar="FILE", help="write the numbers as JSON to FILE ('-' for stdout, which "
                     "then replaces the table)")
    out.add_argument("--plot", metavar="FILE", help="draw the density-temperature plane (runaway zone, softened "
                     "Jeans mass contours, lambda = l_smooth lines, ...) to FILE (.png, .pdf, .svg)")
    out.add_argument("--list-presets", action="store_true", help="list the presets and exit")
    out.add_argument("-q", "--quiet", action="store_true", help="do not print the table")
    add_force(out)
    # values such as "-250pc" reach the checks in run() (which then say "must be positive"):
    # snapcheck.cli.main passes them as "--softening=-250pc"
    p.set_defaults(func=run)
    return p


# ----------------------------------------------------------------------------------------------
def _positive_float(text: str, option: str, allow_zero: bool = False) -> float:
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise InvalidParameterError(option, text, "must be a number") from None
    if not math.isfinite(value):
        raise InvalidParameterError(option, text, "must be finite")
    if value < 0 or (value == 0 and not allow_zero):
        raise InvalidParameterError(option, text, "must be >= 0" if allow_zero else "must be positive")
    if value != 0 and not 1e-20 <= value <= 1e30:
        raise InvalidParameterError(option, text, "out of range: give between 1e-20 and 1e30")
    return value


def _quantity(text: str, kind: str, option: str, allow_zero: bool = False):
    text = str(text).strip()
    if allow_zero:
        try:
            if float(text) == 0.0:
                return unyt.unyt_quantity(0.0, "pc" if kind == "length" else "Msun")
        except ValueError:
            pass
    q = parse_quantity(text, kind, option)
    if not math.isfinite(float(q.v)):
        raise InvalidParameterError(option, text, "must be finite")
    if q.v < 0 or (q.v == 0 and not allow_zero):
        raise InvalidParameterError(option, text, "must be >= 0" if allow_zero else "must be positive")
    check_range(q, kind, option, text)
    return q


def _resolution(args):
    """Build the Resolution from a preset and/or the command-line values (every input checked first)."""
    from ..criteria.resolution import Resolution

    if args.h_min is not None and args.h_min_ratio is not None:
        raise InvalidParameterError("--h-min-ratio", args.h_min_ratio, "give --h-min or --h-min-ratio, not both")
    changes = {}
    if args.particle_mass is not None:
        changes["particle_mass"] = _quantity(args.particle_mass, "mass", "--particle-mass")
    if args.softening is not None:
        changes["softening"] = _quantity(args.softening, "length", "--softening")
    if args.h_min is not None:
        changes["h_min"] = _quantity(args.h_min, "length", "--h-min", allow_zero=True)
    if args.h_min_ratio is not None:
        changes["h_min_ratio"] = _positive_float(args.h_min_ratio, "--h-min-ratio", allow_zero=True)
    if args.eta is not None:
        changes["eta"] = _positive_float(args.eta, "--eta")
    if args.kernel is not None:
        from ..sph.kernels import get_kernel

        changes["kernel"] = get_kernel(args.kernel).name
    if args.adaptive_softening:
        changes["softening_mode"] = "adaptive"

    if args.preset is not None:
        return Resolution.preset(args.preset).replace(source="command line", **changes)
    missing = [opt for opt, key in (("--particle-mass", "particle_mass"), ("--softening", "softening"))
               if key not in changes]
    if "h_min" not in changes and "h_min_ratio" not in changes:
        missing.append("--h-min (or --h-min-ratio)")
    if missing:
        raise MissingResolutionError(", ".join(missing), "give it on the command line (e.g. --particle-mass 1e5Msun "
                                     "--softening 250pc --h-min 7.75pc), or --preset NAME (e.g. --preset EAGLE)")
    ratio = changes.pop("h_min_ratio", None)
    sources = {k: "command line" for k in changes}
    if ratio is not None:
        sources["h_min"] = f"command line (--h-min-ratio {ratio:g})"
        kw = {k: v for k, v in changes.items() if k not in ("particle_mass", "softening")}
        return Resolution.from_h_min_ratio(changes["particle_mass"], changes["softening"], ratio,
                                           sources=sources, **kw)
    return Resolution(**changes, sources=sources)


def _version() -> str:
    from .. import __version__

    return __version__


def _finite(x):
    x = float(x)
    return x if math.isfinite(x) else None


def _messages(res, *, h_min, h_max, eps, eps_min, l_soft_min, n_max_cm3, n_max_subk_cm3, h_ok, eps_ok) -> list:
    """What to change, one sentence for h_min (eqs. 11/15) and one for the softening (eq. 13); lengths in pc."""
    pc = lambda x: format_number(x, unit="pc")  # noqa: E731
    n_max, n_subk = format_number(n_max_cm3, unit="cm^-3"), format_number(n_max_subk_cm3, unit="cm^-3")
    if h_ok:
        messages = [f"h_min = {pc(h_min)} is below h(n_max = {n_max}) = {pc(h_max)}: the smoothing length is not "
                    "held at h_min up to n_max (eqs. 11/15)."]
    else:
        messages = [f"h_min = {pc(h_min)} is too large for densities up to {n_max}: set h_min below {pc(h_max)} "
                    f"(eqs. 11/15), e.g. h_min_ratio {format_number(h_max * res.gamma_k / (3 * eps))} in SWIFT."]
    if res.softening_mode == "adaptive":
        messages.append("adaptive softening: sub-kernel collapse is suppressed by design (sec. 3.2.2.2); "
                        "eq. 13 applies to constant softening only.")
    elif eps_ok:
        messages.append(f"epsilon = {pc(eps)} keeps l_soft = 1.5 epsilon above l_smooth for n_H > {n_subk} "
                        f"(eq. 13 needs epsilon >= {pc(eps_min)}).")
    else:
        messages.append(f"epsilon = {pc(eps)} allows sub-kernel collapse (zone D) above {n_subk}: eq. 13 needs "
                        f"epsilon >= {pc(eps_min)} (l_soft = 1.5 epsilon >= {pc(l_soft_min)}).")
    return messages


def criteria_summary(res, condition_ii: str = "fit", n_max_cm3: float = 1e4, n_max_subk_cm3: float = 10.0) -> dict:
    """The numbers ``snapcheck criteria`` prints, as a JSON-ready dict.

    Parameters
    ----------
    res : Resolution
    condition_ii : str
        Condition (ii) of the runaway zone.
    n_max_cm3, n_max_subk_cm3 : float
        n_sim,max for eqs. (11)/(15) and n_max,subk for eq. (13), in cm^-3.

    Returns
    -------
    dict
        The resolution (``Resolution.to_dict()`` keys), ``n_H_hmin_cm3``, ``runaway_zone``,
        ``scales``, ``recommendations``.
    """
    from ..criteria import zones

    if res.h_min is None:
        raise MissingResolutionError("h_min", "pass --h-min or --h-min-ratio")
    n100 = unyt.unyt_quantity(100.0, "cm**-3")
    zone = zones.runaway_zone(res, condition_ii=condition_ii)
    zone_eq10 = zones.runaway_zone(res, condition_ii="paper_eq10")
    n_hmin = float(zone.nH_min.v)
    h_max = float(zones.max_h_min(res, unyt.unyt_quantity(n_max_cm3, "cm**-3")).v)
    eps_min = float(zones.min_softening_subk(res, unyt.unyt_quantity(n_max_subk_cm3, "cm**-3")).v)
    l_soft_min = float(zones.min_l_soft_subk(res, unyt.unyt_quantity(n_max_subk_cm3, "cm**-3")).v)
    h_min = float(res.h_min.v)
    eps = float(res.softening.v)
    h_ok = h_min <= h_max
    eps_ok = eps >= eps_min if res.softening_mode == "constant" else True
    messages = _messages(res, h_min=h_min, h_max=h_max, eps=eps, eps_min=eps_min, l_soft_min=l_soft_min,
                         n_max_cm3=n_max_cm3, n_max_subk_cm3=n_max_subk_cm3, h_ok=h_ok, eps_ok=eps_ok)
    n_cross = (float(zones.nH_at_l_soft_equals_l_smooth(res).v) if res.softening_mode == "constant" else math.nan)
    out = res.to_dict()
    from ..criteria import run_parameters as rp  # scipy's solvers load only when criteria runs
    from ..params.snapshot import from_resolution

    advice = rp.advise(from_resolution(res, 0.74), n_max_cm3, n_max_subk_cm3)
    out.update({
        "n_H_hmin_cm3": _finite(n_hmin),
        "runaway_zone": {
            "condition_ii": zone.condition_ii,
            "kernel": zone.kernel,
            "softening_pc": float(zone.softening.v),
            "T_boundary_at_nH100_K": float(zone.T_boundary(n100).v),
            "T_boundary_at_nH100_paper_eq10_K": float(zone_eq10.T_boundary(n100).v),
            "contains_nH100_T10": bool(zone.contains(n100, unyt.unyt_quantity(10.0, "K"))),
        },
        "scales": {
            "gamma_k": res.gamma_k,
            "l_soft_pc": float(res.l_soft.v),
            "l_smooth_min_pc": float(res.l_smooth_min.v),
            "H_grav_pc": float(res.H_grav.v),
            "h_at_nH100_pc": float(zones.smoothing_length(n100, res.particle_mass, res.eta).v),
            "nH_l_soft_eq_l_smooth_cm3": _finite(n_cross),
        },
        "recommendations": {
            "n_max_cm3": float(n_max_cm3),
            "h_min_max_pc": h_max,
            "h_min_ok": bool(h_ok),
            "n_max_subk_cm3": float(n_max_subk_cm3),
            "softening_min_subk_pc": eps_min,
            "l_soft_min_subk_pc": l_soft_min,
            "softening_ok": bool(eps_ok),
            "messages": messages,
        },
        "recommendation": advice.to_dict(),
    })
    return out


def _fmt(x, unit: str = "") -> str:
    """A table value: :func:`snapcheck.units.format_number`, 4 figures in plain notation, 3 with an exponent."""
    if x is None:
        return "none" if unit else "-"
    if isinstance(x, str):
        return x
    if x == math.inf:
        return f"inf {unit}".rstrip()
    return format_number(x, 4 if 1e-2 <= abs(x) < 1e4 else 3, unit or None)


def _table(summary: dict, res) -> str:
    src = summary["source"]
    z = summary["runaway_zone"]
    s = summary["scales"]
    r = summary["recommendations"]
    cond = {"fit": "fit, eq. A36", "root": "root of eq. A35", "exact": "exact free fall",
            "paper_eq10": "paper's eq. 10"}[z["condition_ii"]]
    rows = [
        ("inputs" + (f" ({summary['name']})" if summary.get("name") else ""), None, None),
        ("particle mass m_B", _fmt(summary["particle_mass_Msun"], "Msun"), src["particle_mass"]),
        ("softening epsilon (Plummer-equivalent)", _fmt(summary["softening_pc"], "pc"), src["softening"]),
        ("softening mode", summary["softening_mode"], src["softening_mode"]),
        ("h_min (SWIFT's h)", _fmt(summary["h_min_pc"], "pc"), src["h_min"]),
        ("h_min_ratio = gamma_k h_min / (3 epsilon)", _fmt(summary["h_min_ratio"]), "derived (SWIFT's definition)"),
        ("eta_res", format_number(summary["eta"], 5), src["eta"]),
        ("SPH kernel", summary["kernel"], src["kernel"]),
        ("derived", None, None),
        ("gamma_k (support / h)", f"{s['gamma_k']:.6g}", "Dehnen & Aly (2012)"),
        ("l_soft = 1.5 epsilon", _fmt(s["l_soft_pc"], "pc"), "sec. 3.2"),
        ("l_smooth,min = gamma_k h_min", _fmt(s["l_smooth_min_pc"], "pc"), "sec. 3.2"),
        ("gravity support H = 3 epsilon", _fmt(s["H_grav_pc"], "pc"), "Appendix A3"),
        ("h at n_H = 100 cm^-3", _fmt(s["h_at_nH100_pc"], "pc"), "eq. 7"),
        ("n_H,hmin (h = h_min above)", _fmt(summary["n_H_hmin_cm3"] if summary["n_H_hmin_cm3"] is not None
                                             else math.inf, "cm^-3"), "eq. 8, zone condition (i)"),
        ("zone: T below which lambda_J,s < h_min, n_H = 100", _fmt(z["T_boundary_at_nH100_K"], "K"),
         f"condition (ii), {cond}, T ~ n_H"),
        ("  same with the paper's eq. 10 (27 K form)", _fmt(z["T_boundary_at_nH100_paper_eq10_K"], "K"),
         "eq. 10, for comparison"),
        ("n_H where l_soft = l_smooth", _fmt(s["nH_l_soft_eq_l_smooth_cm3"], "cm^-3")
         if res.softening_mode == "constant" else "n/a (adaptive)", "Fig. 7; zone D below it"),
        ("recommendations", None, None),
        (f"h_min below h(n_max = {format_number(r['n_max_cm3'], unit='cm^-3')})", _fmt(r["h_min_max_pc"], "pc"),
         "eqs. 11/15: " + ("ok" if r["h_min_ok"] else "h_min TOO LARGE")),
        (f"epsilon at least (zone D only below {format_number(r['n_max_subk_cm3'], unit='cm^-3')})", _fmt(r["softening_min_subk_pc"], "pc"),
         f"eq. 13 (l_soft >= {format_number(r['l_soft_min_subk_pc'], unit='pc')}): "
         + ("n/a (adaptive)" if res.softening_mode == "adaptive" else ("ok" if r["softening_ok"] else "epsilon too small"))),
    ]
    width = max(len(r[0]) for r in rows if r[1] is not None) + 2
    vwidth = max(len(r[1]) for r in rows if r[1] is not None) + 2
    lines = []
    for label, value, source in rows:
        if value is None:
            lines.append(("" if not lines else "\n") + label)
            continue
        lines.append(f"  {label:<{width}}{value:<{vwidth}}{source}")
    lines.append("")
    lines.append(f"recommendation: {summary['recommendation']['headline']}")
    lines.extend(f"* {m}" for m in r["messages"])
    return "\n".join(lines)


def _list_presets() -> str:
    from ..criteria.resolution import Resolution, load_presets

    rows = [("name", "m_B [Msun]", "eps [pc]", "h_min [pc]", "mode", "reference")]
    for name, row in load_presets().items():
        r = Resolution.preset(name)
        rows.append((name, format_number(float(r.particle_mass.v)), format_number(float(r.softening.v), 4),
                     format_number(float(r.h_min.v), 4), r.softening_mode, row["reference"]))
    widths = [max(len(r[i]) for r in rows) + 2 for i in range(len(rows[0]) - 1)]
    return "\n".join("".join(f"{c:<{w}}" for c, w in zip(r[:-1], widths, strict=False)) + r[-1] for r in rows)


def _check_plot_format(target: str) -> None:
    """Refuse a figure file name whose suffix matplotlib cannot write."""
    import os

    from matplotlib.backend_bases import FigureCanvasBase

    suffix = os.path.splitext(target)[1].lstrip(".").lower()
    formats = FigureCanvasBase.get_supported_filetypes()
    if suffix not in formats:
        raise InvalidParameterError("--plot", target, f"unknown figure format {suffix!r}; use one of "
                                    f"{', '.join(sorted(formats))}")


_NOT_WITH_PARAMS = ("preset", "softening", "h_min", "h_min_ratio", "eta", "adaptive_softening")


def _check_outputs(args) -> None:
    """Every output location (--plot, --json) checked before any work."""
    from .. import outputs

    if args.plot is not None:
        if args.plot == "-":
            raise InvalidParameterError("--plot", args.plot, "give a file name (.png, .pdf, .svg)")
        outputs.check_file(args.plot, option="--plot", kind="figure", force=args.force)
        _check_plot_format(args.plot)
    if args.json is not None:
        outputs.check_file(args.json, option="--json", kind="criteria", force=args.force)
    if args.plot and args.json and args.json != "-" and outputs.same_file(args.plot, args.json):
        raise InvalidParameterError("--json", args.json, "is also the --plot file; give two different files")


def _run_params(args, cond: str, n_max: float, n_subk: float) -> int:
    """``snapcheck criteria --params FILE``: the pre-flight of a run's parameter file."""
    import unyt

    from ..params import check_parameters

    for key in _NOT_WITH_PARAMS:
        if getattr(args, key) not in (None, False):
            flag = "--" + key.replace("_", "-")
            raise InvalidParameterError(flag, getattr(args, key), "comes from the --params file; edit the file, or "
                                        "leave out --params")
    mass = None if args.particle_mass is None else _quantity(args.particle_mass, "mass", "--particle-mass")
    kernel = None
    if args.kernel is not None:
        from ..sph.kernels import get_kernel

        kernel = get_kernel(args.kernel).name
    _check_outputs(args)
    check = check_parameters(args.params, particle_mass=mass, kernel=kernel, code=args.code, config=args.config,
                             n_sim_max=n_max * unyt.cm**-3, n_max_subk=n_subk * unyt.cm**-3, condition_ii=cond)
    summary = {"snapcheck_output": "criteria", "snapcheck_version": _version(), **check.summary}
    if args.plot:
        _write_plot(args.plot, check.run.resolution(check.run.binding_scale_factor), cond)
    if args.json:
        _write(summary, args.json)
    if not args.quiet and args.json != "-":
        print(check.text())
        if args.plot:
            print(f"\nplot written to {args.plot}")
    return 0


def _write_plot(target: str, res, cond: str) -> None:
    import os

    from .. import outputs
    from ..report.criteria_plane import criteria_plane_figure

    fig, _ = criteria_plane_figure(res, condition_ii=cond)
    fmt = os.path.splitext(target)[1].lstrip(".").lower()
    try:
        outputs.atomic_write(target, lambda p: fig.savefig(p, format=fmt, metadata=outputs.figure_metadata(fmt)),
                             option="--plot")
    except OSError as exc:
        raise InvalidParameterError("--plot", target, f"cannot write the figure: {exc.strerror or exc}") from None
    except ValueError as exc:  # matplotlib: unknown file format
        raise InvalidParameterError("--plot", target, f"cannot write the figure: {exc}") from None


def _write(summary: dict, target: str) -> None:
    try:
        write_json(summary, target)
    except BrokenPipeError:  # --json - into a closed pipe: main() ends quietly
        raise
    except OSError as exc:
        raise InvalidParameterError("--json", target, f"cannot write: {exc.strerror or exc}") from None


def run(args) -> int:
    """Run ``snapcheck criteria``; returns the exit status."""
    if args.list_presets:
        print(_list_presets())
        return 0
    cond = str(args.condition_ii).strip().lower()
    if cond not in _CONDITIONS:
        raise InvalidParameterError("--condition-ii", args.condition_ii, f"must be one of {', '.join(_CONDITIONS)}")
    n_max = _positive_float(str(args.n_max).replace("cm**-3", "").replace("cm^-3", "").strip(), "--n-max")
    n_subk = _positive_float(str(args.n_max_subk).replace("cm**-3", "").replace("cm^-3", "").strip(), "--n-max-subk")
    if args.params is not None:
        return _run_params(args, cond, n_max, n_subk)
    for flag in ("config", "code"):
        if getattr(args, flag) is not None:
            raise InvalidParameterError(f"--{flag}", getattr(args, flag), "goes with --params FILE")
    res = _resolution(args)
    _check_outputs(args)
    try:
        summary = criteria_summary(res, cond, n_max, n_subk)
    except (OverflowError, ZeroDivisionError, FloatingPointError) as exc:
        raise InvalidParameterError("resolution parameters", res.name or "command line",
                                    f"the criteria cannot be evaluated ({exc}); check the values") from None
    summary = {"snapcheck_output": "criteria", "snapcheck_version": _version(), **summary}
    if args.plot:
        _write_plot(args.plot, res, cond)
    if args.json:
        _write(summary, args.json)
    if not args.quiet and args.json != "-":
        print(_table(summary, res))
        if args.plot:
            print(f"\nplot written to {args.plot}")
    return 0
