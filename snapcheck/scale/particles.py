"""Per-particle audit files of an audit (``--particles``): rows written chunk by chunk, files moved in at the end.

Each chunk (or the in-memory audit, as one chunk) turns its owned gas rows into the columns of
:data:`snapcheck.io.write_particles.GAS_FIELDS` (:func:`gas_columns`) and writes them, with each
row's (member file, row), as a record file of its own (:func:`save_rows`; into the checkpoint
directory when there is one, so a resumed audit reuses them). The clump stage then writes the
clump ID of its member stars the same way (:meth:`ParticleFiles.save_stars`, one record per batch
of clumps; the other stars keep -1). No process holds the rows of the whole snapshot: the driver
then creates the audit files in a staging directory and copies the records into them one at a
time (:meth:`ParticleFiles.assemble`), writes the overlay, and moves the files into
``particles_dir`` (each by an atomic rename). The files of a chunked audit hold the in-memory
audit's values bit for bit.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import unyt

from ..criteria import zones as crit_zones
from ..io.write_particles import (
    audit_file_name,
    audited_types,
    create_particle_files,
    stored_units,
    write_overlay,
    write_rows,
)
from ..outputs import checkpoint_dir
from ..sph import density_settings
from .checkpoint import read_record, record_bytes, write_record

__all__ = ["gas_columns", "save_rows", "ParticleFiles", "OVERLAY_SUFFIX"]

OVERLAY_SUFFIX = ".audit-overlay.hdf5"
"""The overlay of a snapshot ``snap_0000.hdf5`` is ``snap_0000.audit-overlay.hdf5``."""


def gas_columns(snap, info, options, gas, nH_recomputed, rho_Msun_pc3, h_pc) -> dict:
    """The per-particle audit columns of some gas rows: stage "read" ``gas``, and the solve's n_H, rho, h."""
    zone = crit_zones.runaway_zone(info.resolution, condition_ii=options.condition_ii, X_H=info.X_H)
    T = unyt.unyt_array(gas.temperatures, "K")

    def inside(nH):
        ok = np.isfinite(nH) & (nH > 0)
        out = np.zeros(nH.shape, np.uint8)
        if ok.any():
            out[ok] = np.asarray(zone.contains(unyt.unyt_array(nH[ok], "cm**-3"), T[ok]), np.uint8)
        return out

    gamma = density_settings(snap)["kernel"].gamma_k
    cols = stored_units(snap.metadata, rho_Msun_pc3, h_pc, gamma)
    h_min = info.h_min_pc
    cols["SmoothingLengthOverHMin"] = gas.h_stored / h_min if h_min > 0 else np.full(len(gas), np.inf)
    cols["InRunawayZoneStored"] = inside(gas.nH_stored)
    cols["InRunawayZoneRecomputed"] = inside(np.asarray(nH_recomputed, np.float64))
    cols["AtHMin"] = np.asarray(gas.at_h_min, np.uint8)
    return cols


def save_rows(directory, name: str, file_rows, columns: dict) -> Path:
    """Write one chunk's rows (``file_rows``: (member, row) each) and columns as a record file ``name``."""
    arrays = {"file_rows": np.asarray(file_rows, np.int64), **{k: np.asarray(v) for k, v in columns.items()}}
    return write_record(Path(directory) / name, record_bytes(arrays, {"kind": "rows", "digest": name}))


class ParticleFiles:
    """The per-particle audit files of one snapshot: a place for the chunks' row records, and their assembly.

    Parameters
    ----------
    snap : Snapshot
    directory : str
        ``particles_dir``: where the audit files and the overlay go (made if new).
    pieces : str or None
        Where the chunks write their row records (the checkpoint directory); None: a staging
        directory inside ``directory``, removed at the end.
    key : str
        Prefix of this snapshot's record names (its checkpoint run key).
    """

    def __init__(self, snap, directory, pieces=None, key: str = "rows"):
        self.snap = snap
        self.directory = _owned(directory)
        self._own_pieces = pieces is None
        self.pieces = pieces if pieces is not None else tempfile.mkdtemp(prefix=".snapcheck-tmp-rows-",
                                                                           dir=self.directory)
        self.key = key[:16]
        self.star_batches = 0  # star records saved by the clump stage (:meth:`save_stars`)
        self.star_maps = None  # batch -> its clump ids in the combined catalogue (:meth:`renumber_stars`)

    def name(self, index: int) -> str:
        """The record name of chunk ``index``'s rows."""
        return f"{self.key}-rows-{int(index):06d}.sccr"

    def has(self, index: int) -> bool:
        """Whether chunk ``index``'s rows were written (a resumed audit does not write them again)."""
        return read_record(Path(self.pieces) / self.name(index), self.name(index)) is not None

    def star_name(self, index: int) -> str:
        """The record name of the clump stage's batch ``index`` of member stars."""
        return f"{self.key}-stars-{int(index):06d}.sccr"

    def save_stars(self, index: int, file_rows, clump_ids) -> None:
        """Record the clump IDs of some stars (``file_rows``: (member, row) each): batch ``index`` of the clump stage."""
        save_rows(self.pieces, self.star_name(index), file_rows, {"ClumpIDs": np.asarray(clump_ids, np.int64)})
        self.star_batches = max(self.star_batches, int(index) + 1)

    def renumber_stars(self, maps) -> None:
        """Map batch b's clump IDs k to ``maps[b][k]`` when the files are assembled (the combined catalogue's ids)."""
        self.star_maps = [np.asarray(m, np.int64) for m in maps]

    def assemble(self, indices) -> list:
        """Create the audit files from the gas records of chunks ``indices``, the star records and the overlay; move them in.

        Returns the paths.
        """
        meta = self.snap.metadata
        groups = {t: meta.particle_types[t].group for t in audited_types(meta)}
        names = [("gas", None, self.name(i)) for i in indices]
        names += [("stars", b, self.star_name(b)) for b in range(self.star_batches)]
        stage = Path(tempfile.mkdtemp(prefix=".snapcheck-tmp-", dir=self.directory))
        try:
            staged = create_particle_files(meta, stage)
            for ptype, batch, name in names:
                rec = read_record(Path(self.pieces) / name, name)
                if rec is None:
                    raise RuntimeError(f"per-particle rows {name} are missing")
                arrays, _ = rec
                rows = arrays.pop("file_rows")
                if ptype == "stars" and self.star_maps is not None:
                    ids, batch_map = arrays["ClumpIDs"], self.star_maps[batch]
                    if batch_map.size:  # a batch without a clump keeps its -1s
                        arrays["ClumpIDs"] = np.where(ids >= 0, batch_map[np.maximum(ids, 0)], -1)
                if rows.size:
                    write_rows(staged, groups[ptype], rows, arrays)
            final = [self.directory / p.name for p in staged]
            overlay_name = audit_file_name(meta.filename).replace(".audit.hdf5", OVERLAY_SUFFIX)
            write_overlay(meta, final, stage / overlay_name, template=staged[0])
            for p in [*staged, stage / overlay_name]:
                os.replace(p, self.directory / p.name)
            return [*final, self.directory / overlay_name]
        finally:
            shutil.rmtree(stage, ignore_errors=True)
            if self._own_pieces:
                shutil.rmtree(self.pieces, ignore_errors=True)


def _owned(directory) -> Path:
    """``directory``, new, empty or one snapcheck made for per-particle files (:func:`snapcheck.outputs.checkpoint_dir`)."""
    return checkpoint_dir(directory, option="particles_dir", kind="particles")
