"""Checkpoints of a chunked audit: each chunk's results on disk as it finishes, reused by a resumed audit.

A chunk's results (its :class:`~snapcheck.stages.GasPartials` and stats, its local FoF, its clump
members, its per-particle rows) are written as one *record* file into the checkpoint directory
(:func:`snapcheck.outputs.checkpoint_dir`) as soon as the chunk is done, by the process that
computed it (a Dask worker writes its own: the directory must then be on a file system the
workers share). A resumed audit (``resume=True``, ``--resume``) loads every valid record and
computes only the chunks without one; the combined numbers are those of an uninterrupted run,
because the partials combine exactly (:mod:`snapcheck.stages.exact_sum`).

**Valid** means all of:

* the file is complete: it is written to a temporary name, flushed to disk and renamed into
  place (:func:`write_record`), and starts with a magic line and the sha256 of the rest, checked
  on reading (a truncated or damaged file is recomputed, never used);
* it holds the digest it was computed for, and that digest is the one this audit would write:
  sha256 of (a) the inputs: the path, size and modification time (ns) of every member file and
  of a virtual file (:func:`input_digest`); (b) the options that change a chunk's result: the
  resolution after overrides, X_H, the recomputation's h_min, tolerance, quick mode, condition
  (ii), region, linking length, minimum clump membership, snapcheck's version and the partials'
  bin layout (``stages.partials.PARTIALS_FORMAT``; :func:`options_digest`); (c) the plan:
  the cell table and the chunk's own description (its cells and the ghost margin), and, for the
  FoF records whose boundary reports depend on the neighbours, every chunk of the plan
  (:func:`chunk_digest`). A record of other inputs, options or chunks is never used. The
  worker count, memory limit and engine are not part of the digest: a resume may change them
  (chunks with the same cells are then reused).

Transport: a chunk function returns its record's bytes (compressed, sparse: a few hundred kB
where the partials' arrays hold ~10 MB), so the driver holds small records, not every chunk's
histograms.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from .. import __version__
from ..stages.exact_sum import ExactMass
from ..stages.gas import GasPartials
from ..stages.partials import PARTIALS_FORMAT, MassHistogram, PhaseHistogram, RatioHistogram, ZoneTally
from .digests import chunk_parts, chunks_digest, hash_parts, table_digest
from .fof import ChunkFoF

__all__ = ["ChunkStore", "write_record", "read_record", "record_bytes", "parse_record", "pack_partials",
           "unpack_partials", "pack_fof", "unpack_fof", "pack_members", "unpack_members", "input_digest", "options_digest", "chunk_digest", "plan_digest", "RECORD_SUFFIX"]

_MAGIC = b"snapcheck-chunk-record 1\n"
RECORD_SUFFIX = ".sccr"
"""File name suffix of a chunk record (the checkpoint directory holds nothing else but its mark)."""


# ----------------------------------------------------------------------------------------------
# records: a dict of arrays and a JSON header, with the sha256 of its bytes
RECORD_LEVEL = 1
"""zlib level of a record's npz: 1 compresses the 12 gas records of the galaxy in a box in 0.05 s instead of
numpy's default 0.38 s, to 1.59 MB instead of 1.44 MB (the partials' arrays are mostly zeros)."""


def record_bytes(arrays: dict, meta: dict) -> bytes:
    """The bytes of a record: magic line, sha256 of the payload, payload (an npz, zlib level :data:`RECORD_LEVEL`)."""
    buf = io.BytesIO()
    payload = {k: np.asarray(v) for k, v in arrays.items()}
    payload["__meta__"] = np.frombuffer(json.dumps(meta, sort_keys=True).encode(), np.uint8)
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=RECORD_LEVEL) as zf:
        for name, value in payload.items():  # what np.savez_compressed writes, one .npy member per array
            with zf.open(f"{name}.npy", "w", force_zip64=True) as fh:
                np.lib.format.write_array(fh, value, allow_pickle=False)
    body = buf.getvalue()
    return _MAGIC + hashlib.sha256(body).digest() + body


def parse_record(data: bytes, digest: str | None = None):
    """``(arrays, meta)`` of record bytes, or None if damaged, incomplete or of another ``digest``."""
    head = len(_MAGIC)
    if len(data) < head + 32 or not data.startswith(_MAGIC):
        return None
    body = data[head + 32:]
    if hashlib.sha256(body).digest() != data[head:head + 32]:
        return None
    try:
        with np.load(io.BytesIO(body), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        meta = json.loads(arrays.pop("__meta__").tobytes().decode())
    except (OSError, ValueError, KeyError, UnicodeDecodeError):
        return None
    if digest is not None and meta.get("digest") != digest:
        return None
    return arrays, meta


def write_record(path, data: bytes) -> Path:
    """Write record bytes atomically: a temporary sibling, flushed and fsynced, renamed to ``path``."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=".snapcheck-tmp-", suffix=RECORD_SUFFIX, dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def read_record(path, digest: str | None = None):
    """``(arrays, meta)`` of the record at ``path``, or None when it is missing, damaged or of another digest."""
    try:
        data = Path(path).read_bytes()
    except OSError:
        return None
    return parse_record(data, digest)


# ----------------------------------------------------------------------------------------------
# GasPartials <-> arrays (sparse: the histograms are mostly empty)
def _sparse(out: dict, name: str, a: np.ndarray, item_ndim: int = 0) -> None:
    a = np.asarray(a)
    flat = a.reshape((-1,) + a.shape[a.ndim - item_ndim:]) if item_ndim else a.reshape(-1)
    nz = flat.reshape(flat.shape[0], -1).any(axis=1)
    idx = np.flatnonzero(nz)
    out[f"{name}.shape"] = np.asarray(a.shape, np.int64)
    out[f"{name}.idx"] = idx.astype(np.int64)
    out[f"{name}.val"] = flat[idx]


def _dense(arrays: dict, name: str, dtype) -> np.ndarray:
    shape = tuple(int(v) for v in arrays[f"{name}.shape"])
    val = arrays[f"{name}.val"]
    out = np.zeros(shape, dtype)
    out.reshape((-1,) + val.shape[1:])[arrays[f"{name}.idx"]] = val
    return out


def pack_partials(p: GasPartials) -> tuple[dict, dict]:
    """``(arrays, meta)`` of a GasPartials with exact masses (from :func:`snapcheck.stages.gas_partials`)."""
    if p.exact_masses is None and p.count:
        raise ValueError("only partials with exact masses can be checkpointed")
    e = p.exact_masses.exponent if p.exact_masses is not None else 0
    arrays: dict = {}
    meta = {"count": p.count, "at_h_min_count": p.at_h_min_count, "nonconverged_count": p.nonconverged_count,
            "nH_max_recomputed_cm3": p.nH_max_recomputed_cm3, "nH_max_stored_cm3": p.nH_max_stored_cm3,
            "exponent": e, "empty": p.count == 0}
    if p.count == 0:
        return arrays, meta
    arrays["masses"] = p.exact_masses.limbs
    arrays["zones.count"] = p.zones.count
    arrays["zones.limbs"] = p.zones.exact.limbs
    for k in ZoneTally.SOURCES:
        ph = p.phase[k]
        _sparse(arrays, f"phase.{k}.count", ph.count)
        _sparse(arrays, f"phase.{k}.limbs", ph.exact.limbs, 1)
        if ph.exact_beyond is not None:  # where the gas off the grid lies (the report's marks)
            arrays[f"phase.{k}.beyond"] = ph.exact_beyond.limbs
        meta[f"phase.{k}.count_outside"] = ph.count_outside
        arrays[f"cumulative.{k}.limbs"] = p.cumulative[k].exact.limbs
    for name in ("ratio", "ratio_at_h_min"):
        r = getattr(p, name)
        _sparse(arrays, f"{name}.counts", r.counts)
        meta[f"{name}.count"], meta[f"{name}.min"], meta[f"{name}.max"] = r.count, r.min, r.max
    return arrays, meta


def unpack_partials(arrays: dict, meta: dict) -> GasPartials:
    """The GasPartials of :func:`pack_partials`' output (the same numbers, bit for bit)."""
    if meta["empty"]:
        return GasPartials.empty()
    e = int(meta["exponent"])
    exact = ExactMass(arrays["masses"], e)
    masses = exact.to_float()
    z = ExactMass(arrays["zones.limbs"], e)
    phase, cumulative = {}, {}
    for k in ZoneTally.SOURCES:
        beyond = arrays.get(f"phase.{k}.beyond")
        phase[k] = PhaseHistogram.from_exact(ExactMass(_dense(arrays, f"phase.{k}.limbs", np.int64), e),
                                             _dense(arrays, f"phase.{k}.count", np.int64),
                                             int(meta[f"phase.{k}.count_outside"]),
                                             None if beyond is None else ExactMass(np.asarray(beyond), e))
        cumulative[k] = MassHistogram.from_exact(ExactMass(arrays[f"cumulative.{k}.limbs"], e))
    ratios = {name: RatioHistogram(_dense(arrays, f"{name}.counts", np.int64), int(meta[f"{name}.count"]),
                                   float(meta[f"{name}.min"]), float(meta[f"{name}.max"]))
              for name in ("ratio", "ratio_at_h_min")}
    return GasPartials(count=int(meta["count"]), mass_Msun=float(masses[0]), at_h_min_count=int(meta["at_h_min_count"]),
                       at_h_min_mass_Msun=float(masses[1]), nonconverged_count=int(meta["nonconverged_count"]),
                       nonconverged_mass_Msun=float(masses[2]), nonconverged_zone_mass_Msun=float(masses[3]),
                       nH_max_recomputed_cm3=float(meta["nH_max_recomputed_cm3"]),
                       nH_max_stored_cm3=float(meta["nH_max_stored_cm3"]),
                       zones=ZoneTally(z.to_float(), arrays["zones.count"], z), phase=phase, cumulative=cumulative,
                       ratio=ratios["ratio"], ratio_at_h_min=ratios["ratio_at_h_min"], exact_masses=exact)


# ----------------------------------------------------------------------------------------------
# the FoF passes' results <-> arrays
_FOF_ARRAYS = ("link_ids", "link_labels", "count", "mass", "anchor", "moment", "min_id", "owned_ids", "owned_labels",
               "groups", "candidate_bits", "candidate_labels")
_SIDE = "side."  # the prefix of the star side's arrays (ChunkFoF.side) in a FoF record


def pack_fof(r) -> tuple[dict, dict]:
    """``(arrays, meta)`` of a :class:`~snapcheck.scale.fof.ChunkFoF`."""
    arrays = {k: getattr(r, k) for k in _FOF_ARRAYS if getattr(r, k) is not None}
    arrays.update({_SIDE + k: np.asarray(v) for k, v in (r.side or {}).items()})
    return arrays, {"chunk": int(r.chunk), "n_groups": int(r.n_groups), "n_read": int(r.n_read),
                    "side": r.side is not None}


def unpack_fof(arrays: dict, meta: dict):
    """The :class:`~snapcheck.scale.fof.ChunkFoF` of :func:`pack_fof`'s output."""
    side = {k[len(_SIDE):]: v for k, v in arrays.items() if k.startswith(_SIDE)} if meta.get("side") else None
    return ChunkFoF(chunk=int(meta["chunk"]), n_groups=int(meta["n_groups"]), n_read=int(meta["n_read"]),
                    side=side, **{k: arrays.get(k) for k in _FOF_ARRAYS})


def pack_members(members: dict | None) -> tuple[dict, dict]:
    """``(arrays, meta)`` of a clump-member pass's result (columns as (values, unit), or None)."""
    if members is None:
        return {}, {"none": True}
    arrays, units = {}, {}
    for k, v in members.items():
        if k == "_file_row":
            arrays[k] = v
        else:
            arrays[k], units[k] = v
    return arrays, {"none": False, "units": units}


def unpack_members(arrays: dict, meta: dict) -> dict | None:
    """The member pass's result of :func:`pack_members`' output."""
    if meta["none"]:
        return None
    return {k: (v if k == "_file_row" else (v, meta["units"][k])) for k, v in arrays.items()}


# ----------------------------------------------------------------------------------------------
# digests
def input_digest(snap) -> str:
    """sha256 of the path, size and modification time (ns) of every file of ``snap`` (members and virtual file).

    Raises
    ------
    ValueError
        For a snapshot built in memory (no files): nothing to tie a checkpoint to.
    """
    files = [str(getattr(snap, "filename", "") or "")] + [str(f) for f in (getattr(snap, "files", None) or ())]
    files = list(dict.fromkeys(f for f in files if f))
    if not files:
        raise ValueError("a snapshot without files has no checkpoints")
    parts = []
    for f in files:
        st = os.stat(f)
        parts.append((os.path.realpath(f), st.st_size, st.st_mtime_ns))
    return hash_parts(*parts)


def options_digest(options, info) -> str:
    """sha256 of what changes a chunk's result: resolution, X_H and the analysis options (not engine, limit, workers)."""
    res = info.resolution
    res_parts = tuple((f.name, repr(getattr(res, f.name))) for f in dataclasses.fields(res)) \
        if dataclasses.is_dataclass(res) else repr(res)
    region = None if options.region is None else options.region.describe()
    return hash_parts(__version__, PARTIALS_FORMAT, res_parts, info.X_H, options.h_min_recompute_pc, options.density_tolerance,
                 options.quick, options.condition_ii, region, options.linking_length_pc, options.min_members)


def chunk_digest(plan, chunk, run_key: str) -> str:
    """sha256 of ``run_key`` (inputs and options), the cell table, the ghost margin and the chunk's own description."""
    return hash_parts(run_key, table_digest(plan), plan.ghost_margin, plan.linking_length, *chunk_parts(chunk))


def plan_digest(plan, run_key: str) -> str:
    """sha256 of ``run_key`` and every chunk of the plan (for results that depend on the neighbours' cells)."""
    return hash_parts(run_key, table_digest(plan), plan.ghost_margin, plan.linking_length, chunks_digest(plan))


# ----------------------------------------------------------------------------------------------
# the store
@dataclasses.dataclass(frozen=True)
class ChunkStore:
    """The records of one snapshot's chunked audit in a checkpoint directory (picklable: sent to workers).

    ``run_key``: :func:`input_digest` and :func:`options_digest` combined; record names start with
    its first 16 hex digits, so that the records of several snapshots share one directory.
    """

    directory: str
    run_key: str
    resume: bool = False

    @classmethod
    def for_run(cls, directory, snap, options, info) -> ChunkStore:
        """The store of ``snap`` audited with ``options`` (``info``: its SnapshotInfo) in ``directory``.

        ``options.resume``: whether valid records are reused.
        """
        return cls(os.fspath(directory), hash_parts(input_digest(snap), options_digest(options, info)),
                   bool(options.resume))

    def path(self, kind: str, index: int) -> Path:
        """The record of chunk ``index`` for ``kind`` (``"gas"``, ``"fof"``, ``"members<batch>"``, ``"rows"``)."""
        return Path(self.directory) / f"{self.run_key[:16]}-{kind}-{int(index):06d}{RECORD_SUFFIX}"

    def digest(self, kind: str, plan, chunk) -> str:
        """The digest a record of ``kind`` for ``chunk`` of ``plan`` must hold."""
        if kind == "fof" or kind.startswith("members"):  # boundary reports and labels depend on the other chunks too
            return hash_parts(kind, plan_digest(plan, self.run_key), chunk.index)
        return hash_parts(kind, chunk_digest(plan, chunk, self.run_key))

    def load(self, kind: str, plan, chunk):
        """``(arrays, meta)`` of the chunk's valid record, or None."""
        return read_record(self.path(kind, chunk.index), self.digest(kind, plan, chunk))

    def has(self, kind: str, plan, chunk) -> bool:
        """Whether the chunk has a valid record of ``kind``."""
        return self.load(kind, plan, chunk) is not None

    def clear(self) -> int:
        """Remove this run's records (a fresh audit that does not resume); how many."""
        prefix = f"{self.run_key[:16]}-"
        n = 0
        for f in Path(self.directory).glob(f"{prefix}*{RECORD_SUFFIX}"):
            try:
                f.unlink()
                n += 1
            except OSError:
                pass
        return n

    def save(self, kind: str, plan, chunk, arrays: dict, meta: dict) -> bytes:
        """Write the chunk's record (atomically) and return its bytes."""
        data = record_bytes(arrays, {**meta, "digest": self.digest(kind, plan, chunk), "kind": kind,
                                     "chunk": int(chunk.index)})
        write_record(self.path(kind, chunk.index), data)
        return data
