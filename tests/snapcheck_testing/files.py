"""What a directory holds (file hashes, to prove nothing was written), and a tiny snapshot on disk."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np
import unyt

from snapcheck.io.write import write_swift


def tree_state(root) -> dict:
    """``{relative path: sha256 (files) or "dir" / "link -> target"}`` of everything under ``root``."""
    root = Path(root)
    state = {}
    for dirpath, dirnames, filenames in os.walk(root, followlinks=False):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            rel = str(p.relative_to(root))
            if p.is_symlink():
                state[rel] = f"link -> {os.readlink(p)}"
            elif p.is_dir():
                state[rel] = "dir"
            else:
                state[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
    return state


def write_tiny(path, n: int = 300, seed: int = 5, ids: bool = False, **write_options):
    """A small uniform SWIFT-like snapshot (n gas particles of 1e5 Msun in a 2 kpc box).

    ``ids``: also write ParticleIDs (the chunked and Dask audits need them). ``write_options`` go
    to :func:`snapcheck.io.write.write_swift` (``nfiles``, ``virtual``...).
    """
    rng = np.random.default_rng(seed)
    box = 2.0
    rho = n * 1e5 / box**3  # Msun / kpc^3, the mean density
    h = 1.2348 * (1e5 / rho) ** (1 / 3)
    gas = {"coordinates": unyt.unyt_array(rng.random((n, 3)) * box, "kpc"),
           "masses": unyt.unyt_array(np.full(n, 1e5), "Msun"),
           "densities": unyt.unyt_array(np.full(n, rho), "Msun/kpc**3"),
           "smoothing_lengths": unyt.unyt_array(np.full(n, h), "kpc"),
           "velocities": unyt.unyt_array(np.zeros((n, 3)), "km/s"),
           "internal_energies": unyt.unyt_array(np.full(n, 100.0), "km**2/s**2")}
    if ids:
        gas["particle_ids"] = unyt.unyt_array(np.arange(1, n + 1), "dimensionless")
    write_swift(path, boxsize=box * unyt.kpc, gas=gas, softening=200 * unyt.pc, h_min_ratio=0.1, **write_options)
    return Path(path)
