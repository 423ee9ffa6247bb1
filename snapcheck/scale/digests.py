"""Digests of plans, chunks and parts: sha256 over numbers and arrays, for checkpoints and chunk specs.

A chunk record (:mod:`snapcheck.scale.checkpoint`) is reused only when the cell table, the chunk
and the inputs it was computed from hash alike; a chunk task's plan (:mod:`snapcheck.scale.specs`),
which holds no table, carries the digests made on the driver.

Examples
--------
>>> hash_parts(1, "a") == hash_parts(1, "a") != hash_parts("1", "a")
True
"""

from __future__ import annotations

import dataclasses
import hashlib

import numpy as np

__all__ = ["hash_parts", "chunk_parts", "table_digest", "chunks_digest"]


def hash_parts(*parts) -> str:
    """sha256 of ``parts``: arrays by dtype, shape and bytes, anything else by its repr."""
    h = hashlib.sha256()
    for p in parts:
        if isinstance(p, np.ndarray):
            a = np.ascontiguousarray(p)
            h.update(f"{a.dtype.str}{a.shape}".encode())
            h.update(a.tobytes())
        else:
            h.update(repr(p).encode())
        h.update(b"\x00")
    return h.hexdigest()


def chunk_parts(chunk) -> tuple:
    """A chunk's fields for its digest (``index`` left out: chunks are renumbered by a region)."""
    # a chunk task's chunk (snapcheck.scale.specs.LocalChunk) is described by the plan's cell ids
    own = getattr(chunk, "global_cells", None)

    def value(name):
        v = own if name == "cells" and own is not None else getattr(chunk, name)
        return np.asarray(v, np.int64) if name == "cells" else (v if isinstance(v, np.ndarray) else repr(v))

    return tuple((f.name, value(f.name)) for f in dataclasses.fields(chunk) if f.name not in ("index", "global_cells"))


def table_digest(plan) -> str:
    """sha256 of the plan's cell table (cached on the table)."""
    t = plan.table
    cached = getattr(t, "_snapcheck_digest", None)
    if cached is not None:
        return cached
    parts = [t.source, t.ncells, np.asarray(t.dims), np.asarray(t.ijk)]
    for name in sorted(t.types):
        tc = t.types[name]
        parts += [name, np.asarray(tc.counts)] + [np.asarray(a) for a in (tc.lo, tc.hi) if a is not None]
        if tc.hmax is not None:
            parts.append(np.asarray(tc.hmax))
    digest = hash_parts(*parts)
    try:
        object.__setattr__(t, "_snapcheck_digest", digest)
    except (AttributeError, TypeError):
        pass
    return digest


def chunks_digest(plan) -> str:
    """sha256 of every chunk of the plan (a chunk task's plan, which holds none, carries it: ``plan.chunks_digest``)."""
    if getattr(plan, "chunks_digest", None) is not None:
        return plan.chunks_digest
    return hash_parts(*(p for c in plan.chunks for p in chunk_parts(c)))
