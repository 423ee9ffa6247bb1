"""``snapcheck info SNAP``: what a snapshot holds and the resolution parameters found in it."""

from __future__ import annotations

import argparse
import math
import os

import numpy as np

from ..errors import MissingResolutionError
from ..io import reader_notes
from ..units import format_number
from ._common import add_force, density_overrides, positive_quantity_type, reading, write_json

__all__ = ["register", "run", "describe"]

_EPILOG = """\
example:
  snapcheck info snap_0004.hdf5
  snapcheck info snapshot_009.hdf5 --json -          # machine-readable, to stdout
  snapcheck info snap_010.0.hdf5 --softening 250pc    # any member of a multi-file set

The file is opened read-only; only the gas coordinates are read (to check them and report the
extent), everything else comes from metadata. Missing resolution parameters are listed as missing.
"""


def register(subparsers) -> None:
    """Add the ``info`` subcommand."""
    parser = subparsers.add_parser(
        "info", help="show a snapshot's metadata, particle counts, fields and resolution parameters",
        description="Show a snapshot's code, time/redshift, box, particle counts per type, fields with "
        "units, the file's unit system, and the resolution parameters (particle mass, softening, h_min, "
        "eta, kernel) with where each came from.",
        epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("snapshot", metavar="SNAP", help="snapshot file, multi-file member or stem, "
                        "or SWIFT virtual file")
    parser.add_argument("--json", metavar="FILE", default=None,
                        help="also write the description as JSON to FILE ('-' for stdout, which then "
                        "replaces the text); default: no JSON")
    parser.add_argument("--particle-mass", type=positive_quantity_type("mass", "--particle-mass"), default=None,
                        help="override the gas particle mass, e.g. 1e5Msun (default: from the file)")
    parser.add_argument("--softening", type=positive_quantity_type("length", "--softening"), default=None,
                        help="override the Plummer-equivalent softening, e.g. 250pc (default: from the file)")
    parser.add_argument("--h-min", type=positive_quantity_type("length", "--h-min", allow_zero=True), default=None,
                        help="override the minimum smoothing length (SWIFT's h), e.g. 77.5pc (default: from the file)")
    parser.add_argument("--kernel", metavar="NAME", default=None,
                        help="override the SPH kernel, e.g. wendland_c2 (default: from the file)")
    parser.add_argument("--eta", metavar="ETA", type=float, default=None,
                        help="override eta_res (SWIFT's resolution_eta); give this or --neighbours (default: from the file)")
    parser.add_argument("--neighbours", metavar="N", type=float, default=None,
                        help="override the neighbour number N_ngb (DesNumNgb), e.g. 32 (default: from the file)")
    parser.add_argument("--params", metavar="FILE", default=None,
                        help="the run's parameter file (Gadget-2, GIZMO, AREPO), for what the snapshot does not record "
                        "(GIZMO's MinGasHsmlFractional, Gadget-2's softening and DesNumNgb); default: none")
    parser.add_argument("--config", metavar="FILE", default=None,
                        help="the run's Config.sh (compile options, e.g. GIZMO's BOX_PERIODIC); default: none")
    parser.add_argument("--no-check", action="store_true",
                        help="do not read the gas coordinates (faster on huge files; default: read and check them)")
    add_force(parser)
    parser.set_defaults(func=run)


def _float(x):
    return None if x is None else float(x)


def describe(snap, check: bool = True) -> dict:
    """A JSON-ready description of ``snap`` (what ``snapcheck info --json`` writes)."""
    from .. import __version__

    out = {
        "snapcheck_output": "info",
        "snapcheck_version": __version__,
        "snapshot": snap.filename,
        "files": snap.files,
        "virtual": bool(getattr(getattr(snap, "metadata", None), "virtual", False)),
        "code": snap.code,
        "time_Myr": float(snap.metadata.time_Myr),
        "redshift": snap.redshift,
        "scale_factor": snap.scale_factor,
        "little_h": snap.little_h,
        "boxsize_kpc": None if snap.metadata.boxsize_kpc is None else [float(v) for v in snap.metadata.boxsize_kpc],
        "periodic": snap.periodic,
        "particle_counts": snap.particle_counts,
        "units": {k: (v if isinstance(v, (str, bool)) else float(v)) for k, v in snap.units.items()},
        "periodic_source": snap.metadata.sources.get("periodic", ""),
        "hydro_method": snap.hydro_method,
        "hydro_method_source": _hydro_source(snap),
        "kernel": snap.kernel,
        "eta": snap.eta,
        "hydrogen_mass_fraction": snap.hydrogen_mass_fraction,
        "hydrogen_mass_fraction_source": snap.hydrogen_mass_fraction_source,
        "mean_molecular_weight": snap.mu_description("gas" in snap.particle_types and "electron_abundances"
                                                     in snap.gas.field_names),
        "cosmology": None if snap.metadata.cosmology is None else snap.metadata.cosmology.describe(),
        "notes": list(reader_notes(snap)),
        "fields": {}, "derived": {},
    }
    for name in snap.particle_types:
        if snap.particle_counts[name] == 0:
            continue
        ps = snap[name]
        out["fields"][name] = {f: ps.units_of(f) for f in ps.field_names if f not in ps.derived}
        out["derived"][name] = dict(ps.derived)
    if check and snap.particle_counts.get("gas"):
        coords = snap.gas.values("coordinates", "kpc")  # read and checked, not cached as a unyt column
        out["gas_extent_kpc"] = [[float(v) for v in coords.min(axis=0)], [float(v) for v in coords.max(axis=0)]]
    try:
        dd = snap.density_definition
        out["density_definition"] = {"kernel": dd.kernel, "neighbours": dd.n_ngb, "eta": dd.eta,
                                     "definition": dd.definition, "recompute": dd.recompute, "sources": dict(dd.sources)}
    except MissingResolutionError as exc:
        out["density_definition"] = {"error": str(exc)}
    try:
        res = snap.resolution.to_dict()
        if snap.softening_in_effect is not None:
            res["softening_in_effect"] = dict(snap.softening_in_effect)
        res["missing"] = [k for k in ("h_min",) if res.get("h_min_pc") is None]
    except MissingResolutionError as exc:
        # the median mass, the clamp, the neighbour number: what the data says (Msun and pc numbers)
        params = snap.resolved_parameters(quantities=False)
        res = {"missing": [k for k in ("particle_mass", "softening", "h_min", "kernel")
                           if params.get(k, (None,))[0] is None],
               "error": str(exc),
               "parameters": {k: {"value": _jsonable(v, _PARAMETER_UNITS.get(k)), "source": s}
                              for k, (v, s) in params.items()}}
    out["resolution"] = res
    return out


def _hydro_source(snap) -> str:
    """Where the hydro method comes from: the reader's source, else SWIFT's ``HydroScheme 'Scheme'``."""
    src = snap.metadata.sources.get("hydro_method")
    if src:
        return src
    scheme = snap.hydro_scheme.get("Scheme") if snap.hydro_scheme else None
    return f"HydroScheme 'Scheme' = {scheme}" if scheme else f"{snap.code}: SPH"


_PARAMETER_UNITS = {"particle_mass": "Msun", "softening": "pc", "h_min": "pc"}
"""The unit of the resolution numbers :meth:`Snapshot.resolved_parameters` gives as plain floats."""


def _jsonable(value, unit: str | None = None):
    if value is None or isinstance(value, (str, bool, int)):
        return value
    if hasattr(value, "units"):
        return format_number(float(value.v), 4, str(value.units))
    if unit is not None:
        return format_number(float(value), 4, unit)
    return format_number(float(value), 6)


def _text(d: dict) -> str:
    lines = [f"snapshot    {d['snapshot']}" + _files_text(d)]
    lines.append(f"code        {d['code']}")
    when = f"{format_number(d['time_Myr'], 4)} Myr"
    if d["redshift"] is not None:
        when += f"   redshift {d['redshift']:.4f}, scale factor {d['scale_factor']:.5f}, h {d['little_h']}"
    else:
        when += "   (not cosmological)"
    lines.append(f"time        {when}")
    lines.extend(f"note        {note}" for note in d.get("notes", ()))
    if d["boxsize_kpc"]:
        box = " x ".join(format_number(v, 6) for v in d["boxsize_kpc"])
        lines.append(f"box         {box} kpc (physical), {'periodic' if d['periodic'] else 'not periodic'}   "
                     f"[{d['periodic_source']}]")
    else:
        lines.append(f"box         none, not periodic   [{d['periodic_source']}]")
    lines.append(f"hydro       {d['hydro_method'].replace('_', ' ')}   [{d['hydro_method_source']}]")
    counts = ", ".join(f"{k} {v:,}" for k, v in d["particle_counts"].items())
    lines.append(f"particles   {counts}")
    u = d["units"]
    unit_text = ", ".join(f"{k.split('_')[0]} {format_number(v, 4)} {k.split('_', 1)[1].replace('_per_', '/')}"
                          for k, v in u.items() if k.endswith(("_cm", "_g", "_s", "_cm_per_s")) and
                          not k.startswith("internal"))
    lines.append(f"units       {unit_text}   [{u.get('system', '')}]")
    dd = d["density_definition"]
    if "error" in dd:
        lines.append(f"density     {dd['error']}")
    elif not dd["recompute"]:
        lines.append(f"density     not recomputed ({dd['sources']['definition']}); l_smooth = the cell radius, "
                     f"eta {format_number(dd['eta'], 4)} with {dd['kernel']}'s gamma_k")
    else:
        weighting = "unweighted" if dd["definition"] == "swift" else "mass-weighted"
        lines.append(f"density     kernel {dd['kernel']}   [{dd['sources']['kernel']}]")
        lines.append(f"            N_ngb {format_number(dd['neighbours'], 6)} ({weighting} count), "
                     f"eta {format_number(dd['eta'], 5)}   [{dd['sources']['neighbours']}]")
    x_h = d["hydrogen_mass_fraction"]
    lines.append(f"X_H         {format_number(x_h, 4) if x_h is not None else 'unknown'} for temperatures and n_H   "
                 f"[{d['hydrogen_mass_fraction_source']}]")
    if d.get("mean_molecular_weight"):
        lines.append(f"mu          {d['mean_molecular_weight']}")
    lines.append("fields")
    for name, fields in d["fields"].items():
        text = ", ".join(f"{f} [{unit}]" for f, unit in fields.items())
        lines.append(f"  {name}: {text}")
        for f, how in d["derived"].get(name, {}).items():
            lines.append(f"    derived {f}: {how}")
    if "gas_extent_kpc" in d:
        lo, hi = d["gas_extent_kpc"]
        extent = ", ".join(f"[{format_number(a, 4)}, {format_number(b, 4)}]" for a, b in zip(lo, hi, strict=True))
        lines.append(f"gas extent  {extent} kpc")
    lines.append("resolution")
    res = d["resolution"]
    if "error" in res:
        for key, info in res["parameters"].items():
            value = info["value"]
            lines.append(f"  {key:15s} {'MISSING' if value is None else value}   ({info['source']})")
        lines.append(f"  -> {res['error']}")
    else:
        src = res["source"]
        rows = [("particle_mass", f"{format_number(res['particle_mass_Msun'], 4, 'Msun')}"),
                ("softening", f"{format_number(res['softening_pc'], 4, 'pc')} (Plummer-equivalent, physical)"),
                ("h_min", "MISSING" if res["h_min_pc"] is None else
                 "none (moving mesh)" if d["hydro_method"] == "moving_mesh" else
                 f"{format_number(res['h_min_pc'], 4, 'pc')} (SWIFT h convention)" +
                 ("" if res["h_min_ratio"] is None else f", h_min_ratio {format_number(res['h_min_ratio'], 4)}")),
                ("eta", f"{format_number(res['eta'], 6)}"), ("kernel", res["kernel"]),
                ("softening_mode", res["softening_mode"])]
        dd = d["density_definition"]
        if "error" not in dd and dd["recompute"]:
            weighting = "unweighted" if dd["definition"] == "swift" else "mass-weighted"
            rows.insert(4, ("neighbours", f"{format_number(dd['neighbours'], 6)} ({weighting} count)"))
            src = {**src, "neighbours": dd["sources"]["neighbours"]}
        for key, value in rows:
            lines.append(f"  {key:15s} {value:45s} {src.get(key, '')}")
        eff = res.get("softening_in_effect")
        if eff:
            lines.append(f"  {'in effect':15s} {format_number(eff['min_pc'], 4)} to {format_number(eff['max_pc'], 4, 'pc')}"
                         f" (median {format_number(eff['median_pc'], 4, 'pc')}) over {eff['count']:,} gas "
                         f"particles: the softening above is the floor   [{eff['source']}]")
    return "\n".join(lines)


def _files_text(d: dict) -> str:
    """How the snapshot is stored: one file, a SWIFT virtual file over its members, or a multi-file set."""
    files = [os.path.basename(f) for f in d["files"]]
    if d.get("virtual"):
        return f"  (SWIFT virtual file over {len(files)} member files: {', '.join(files)})"
    if len(files) > 1:
        shown = ", ".join(files[:4]) + (f", ... ({len(files) - 4} more)" if len(files) > 4 else "")
        return f"  ({len(files)} files: {shown})"
    return ""


def run(args) -> int:
    """Print the description of one snapshot; 0 on success."""
    from .. import io, outputs

    # the output is checked before the file is read (and again against every member once opened)
    outputs.check_file(args.json, option="--json", kind="info", force=args.force, inputs=[args.snapshot])
    overrides = {}
    if args.particle_mass is not None:
        overrides["particle_mass"] = args.particle_mass
    if args.softening is not None:
        overrides["softening"] = args.softening
    if args.h_min is not None:
        overrides["h_min"] = args.h_min
    overrides.update(density_overrides(args))
    with reading(args.snapshot):
        snap = io.open(args.snapshot, parameter_file=args.params, config_file=args.config)
    outputs.check_file(args.json, option="--json", kind="info", force=args.force,
                       inputs=[args.snapshot, *outputs.input_files([snap])])
    with reading(args.snapshot):
        if overrides:
            snap = snap.with_resolution(source="command line", **overrides)
        d = describe(snap, check=not args.no_check)
    if args.json == "-":
        write_json(_clean(d), "-")
        return 0
    print(_text(d))
    if args.json:
        write_json(_clean(d), args.json)
    return 0


def _clean(obj):
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        return float(obj)
    return obj
