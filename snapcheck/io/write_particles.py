"""Per-particle audit files: one HDF5 file per snapshot member, in its particle order, plus a virtual overlay.

For every member file ``snap_0000.3.hdf5`` of a snapshot, ``snap_0000.3.audit.hdf5`` holds, per gas
particle and in the member's own row order (group ``/PartType0``, or the snapshot's gas group):

================================  ======================================================================
``RecomputedDensities``           the audit's density (h_min -> 0), in the snapshot's own density units
``RecomputedSmoothingLengths``    its smoothing length, in the snapshot's own convention and units
                                  (SWIFT's h; Gadget's kernel support H = gamma_k h)
``SmoothingLengthOverHMin``       stored h / h_min (1 at the floor)
``InRunawayZoneStored``           1 if in the runaway collapse zone with the stored density (uint8)
``InRunawayZoneRecomputed``       1 if in the zone with the recomputed density
``AtHMin``                        1 if the stored h is at h_min
================================  ======================================================================

and per star particle (group ``/PartType4``, when the snapshot has stars):

================================  ======================================================================
``ClumpIDs``                      the ``id`` of the star's clump in the audit's ``clumps.csv`` (FoF of
                                  the stars formed in the run, sec. 4 of the paper), -1 for none
================================  ======================================================================

The unit attributes of the two dimensional fields are the snapshot's own: the attributes of its
``Densities`` / ``SmoothingLengths`` datasets (SWIFT: ``U_L exponent``..., ``a-scale exponent``,
``Conversion factor to CGS...``; Gadget-4: ``a_scaling``, ``h_scaling``, ``to_cgs``) are copied,
and the values are written in the stored units (the inverse of the reader's factor,
:attr:`snapcheck.io.metadata.FieldSpec.factor`), so that a reader applies the same conversion
to both. Particles the audit did not look at (outside a ``region``) hold NaN and 0 (stars: -1).

:func:`write_overlay` writes a virtual file that holds every group of the snapshot's first member
but the particle groups, and per particle group one virtual dataset for each snapshot dataset
(mapped onto the member files) and each audit dataset (mapped onto the audit files): h5py or
swiftsimio then read the snapshot's and the audit's fields side by side.
"""

from __future__ import annotations

import os
from pathlib import Path

import h5py
import numpy as np
import unyt

__all__ = ["GAS_FIELDS", "STAR_FIELDS", "FIELDS", "audit_file_name", "audited_types", "create_particle_files",
           "write_rows", "write_overlay"]

DIMENSIONLESS = ("ParticleIDs",)
"""The snapshot dataset whose unit attributes a dimensionless audit field takes: in a SWIFT file its
unit exponents are all 0 and its conversion factors 1, the form swiftsimio needs to read a field.
Gadget-family files are read without unit attributes, so theirs are not copied."""

GAS_FIELDS = {  # name -> (dtype, fill value, description, snapshot dataset whose unit attributes it takes)
    "RecomputedDensities": (np.float32, np.nan, "SPH density recomputed by snapcheck as if h_min were 0",
                            ("Densities", "Density")),
    "RecomputedSmoothingLengths": (np.float32, np.nan, "smoothing length of that solve (the snapshot's convention)",
                                   ("SmoothingLengths", "SmoothingLength")),
    "SmoothingLengthOverHMin": (np.float32, np.nan, "stored smoothing length over h_min", DIMENSIONLESS),
    "InRunawayZoneStored": (np.uint8, 0, "1: in the runaway collapse zone with the stored density "
                            "(Ploeckinger et al. 2023, sec. 3.1)", DIMENSIONLESS),
    "InRunawayZoneRecomputed": (np.uint8, 0, "1: in the runaway collapse zone with the recomputed density",
                                DIMENSIONLESS),
    "AtHMin": (np.uint8, 0, "1: stored smoothing length at h_min", DIMENSIONLESS),
}
"""The per-gas-particle datasets of an audit file."""

STAR_FIELDS = {
    "ClumpIDs": (np.int64, -1, "id of the star's clump in the audit's clumps.csv (friends-of-friends of the stars "
                 "formed in the run, Ploeckinger et al. 2023, sec. 4); -1: in none", DIMENSIONLESS),
}
"""The per-star-particle datasets of an audit file."""

FIELDS = {"gas": GAS_FIELDS, "stars": STAR_FIELDS}
"""Particle type -> its audit datasets."""


def audit_file_name(member) -> str:
    """``snap_0000.3.hdf5`` -> ``snap_0000.3.audit.hdf5``."""
    name = Path(os.fspath(member)).name
    stem = name[:-5] if name.endswith(".hdf5") else name
    return f"{stem}.audit.hdf5"


def _unit_attrs(fh, group: str, fields: dict) -> dict:
    """``{audit field: the unit attributes it takes from the member's snapshot dataset}`` (``fh``: the open member)."""
    out = {}
    g = fh.get(group)
    for name, (_dtype, _fill, _text, source) in fields.items():
        found = next((n for n in source if g is not None and n in g), None)
        attrs = {} if found is None else {k: v for k, v in g[found].attrs.items() if k != "Description"}
        if source is DIMENSIONLESS and "U_L exponent" not in attrs:
            attrs = {}  # a Gadget-family ID's attributes say nothing about a dimensionless number
        out[name] = attrs
    return out


def audited_types(metadata) -> dict:
    """``{particle type: its audit fields}`` of the types an audit file of ``metadata`` holds: gas, and stars if any."""
    types = metadata.particle_types
    return {t: f for t, f in FIELDS.items() if t in types and (t == "gas" or int(types[t].count) > 0)}


def create_particle_files(metadata, directory) -> list:
    """Create the audit file of every member of ``metadata`` in ``directory``, filled with NaN, 0 and -1.

    Returns the paths, in member order.
    """
    kinds = audited_types(metadata)
    paths = []
    for i, member in enumerate(metadata.files):
        path = Path(directory) / audit_file_name(member)
        with h5py.File(path, "w") as fh, h5py.File(member, "r") as snapshot:
            fh.attrs["snapcheck_output"] = "particles"
            fh.attrs["snapshot_member"] = os.path.basename(os.fspath(member))
            for ptype, fields in kinds.items():
                info = metadata.particle_types[ptype]
                g = fh.create_group(info.group)
                units = _unit_attrs(snapshot, info.group, fields)
                for name, (dtype, fill, text, _source) in fields.items():
                    ds = g.create_dataset(name, shape=(int(info.counts[i]),), dtype=dtype, fillvalue=fill)
                    for k, v in units[name].items():
                        ds.attrs[k] = v
                    ds.attrs["Description"] = text
        paths.append(path)
    return paths


def stored_units(metadata, densities_Msun_pc3, h_pc, gamma_k: float) -> dict:
    """The recomputed density and h [Msun/pc^3, pc, SWIFT's h] in the snapshot's stored units and h convention."""
    fields = metadata.particle_types["gas"].fields
    out = {}
    spec = fields.get("densities")
    rho = unyt.unyt_array(densities_Msun_pc3, "Msun/pc**3")
    out["RecomputedDensities"] = rho.to_value(spec.unit) / spec.factor if spec is not None else rho.to_value(
        "Msun/pc**3")
    spec = fields.get("smoothing_lengths")
    if spec is None and "kernel_support" in fields:
        spec, h_pc = fields["kernel_support"], np.asarray(h_pc) * gamma_k
    h = unyt.unyt_array(h_pc, "pc")
    out["RecomputedSmoothingLengths"] = h.to_value(spec.unit) / spec.factor if spec is not None else h.to_value("pc")
    return out


def write_rows(paths, group: str, file_rows: np.ndarray, columns: dict) -> None:
    """Write ``columns`` (name -> values) of the rows ``file_rows`` ((file index, row) each) into the audit files."""
    file_rows = np.asarray(file_rows, np.int64).reshape(-1, 2)
    order = np.lexsort((file_rows[:, 1], file_rows[:, 0]))
    fr = file_rows[order]
    cuts = np.flatnonzero(np.diff(fr[:, 0])) + 1
    for part in np.split(np.arange(fr.shape[0]), cuts):
        if part.size == 0:
            continue
        f = int(fr[part[0], 0])
        rows = fr[part, 1]
        lo, hi = int(rows[0]), int(rows[-1]) + 1
        with h5py.File(paths[f], "r+") as fh:
            g = fh[group]
            for name, values in columns.items():
                ds = g[name]
                block = ds[lo:hi]
                block[rows - lo] = np.asarray(values)[order[part]]
                ds[lo:hi] = block


def write_overlay(metadata, paths, path, template=None) -> Path:
    """The virtual file ``path`` that overlays the audit files ``paths`` on the snapshot's members (see module).

    The audit files are named by their base names (they sit beside the overlay; HDF5 resolves
    them from the overlay's directory), the snapshot's members by absolute paths. ``template``:
    an audit file to take the datasets from (default ``paths[0]``, e.g. one not yet moved in).
    """
    members = [os.path.abspath(os.fspath(m)) for m in metadata.files]
    groups = {info.group: info for info in metadata.particle_types.values()}
    with h5py.File(path, "w") as out, h5py.File(members[0], "r") as first:
        for k, v in first.attrs.items():
            out.attrs[k] = v
        out.attrs["snapcheck_output"] = "particles-overlay"
        for name in first:
            link = first.get(name, getlink=True)
            if isinstance(link, h5py.SoftLink):
                out[name] = h5py.SoftLink(link.path)
            elif name not in groups:
                first.copy(first[name], out, name=name)
        if "Header" in out:  # one file now holds every particle
            total = np.zeros_like(np.asarray(out["Header"].attrs.get("NumPart_Total", [0])))
            for info in metadata.particle_types.values():
                k = int(info.group.replace("PartType", "")) if info.group.startswith("PartType") else None
                if k is not None and k < total.size:
                    total[k] = info.count
            for key in ("NumPart_ThisFile", "NumPart_Total"):
                if key in out["Header"].attrs:
                    out["Header"].attrs[key] = total.astype(out["Header"].attrs[key].dtype)
            if "NumFilesPerSnapshot" in out["Header"].attrs:
                out["Header"].attrs["NumFilesPerSnapshot"] = np.asarray(1).astype(
                    np.asarray(out["Header"].attrs["NumFilesPerSnapshot"]).dtype)
        for group, info in groups.items():
            g = out.create_group(group)
            _virtual_group(g, group, info.counts, members, first)
        with h5py.File(paths[0] if template is None else template, "r") as a:
            for group, info in groups.items():
                if group in a:
                    _virtual_group(out[group], group, info.counts, [os.path.basename(os.fspath(p)) for p in paths], a)
    return Path(path)


def _virtual_group(g, group, counts, sources, template) -> None:
    """One virtual dataset in ``g`` per dataset of ``template[group]``, the rows of each source file end to end."""
    tg = template[group]
    total = int(sum(counts))
    for name in tg:
        ds = tg[name]
        if not isinstance(ds, h5py.Dataset) or name in g:
            continue
        layout = h5py.VirtualLayout(shape=(total,) + ds.shape[1:], dtype=ds.dtype)
        start = 0
        for src, n in zip(sources, counts, strict=True):
            if n:
                layout[start:start + n] = h5py.VirtualSource(src, f"{group}/{name}", shape=(int(n),) + ds.shape[1:])
            start += int(n)
        v = g.create_virtual_dataset(name, layout, fillvalue=None)
        for k, val in ds.attrs.items():
            v.attrs[k] = val
