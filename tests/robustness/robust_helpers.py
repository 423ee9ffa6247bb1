"""Shared pieces of the bad-input suite: run the CLI, record a directory and its files' hashes."""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

import numpy as np
import unyt


class ReachedWork(BaseException):
    """Raised by the stand-in audit: every check passed and the work would start now."""


def audit_probe(snaps, **kwargs):
    """Stand-in for :func:`snapcheck.pipeline.audit`: read what the audit reads first, then stop.

    Reading the gas arrays gives the reader the chance to reject bad values where they are used.
    """
    for snap in snaps:
        gas = snap.gas
        for name in ("coordinates", "masses", "densities", "smoothing_lengths"):
            np.asarray(getattr(gas, name))
    raise ReachedWork()


def run_cli(capsys, argv, *, probe=None):
    """Run ``snapcheck argv`` in-process; return (status, stdout, stderr).

    ``status`` is the exit status, ``"work"`` if the stand-in audit was reached (with ``probe``,
    a monkeypatch fixture), or the SystemExit code of a usage error.
    """
    from snapcheck.cli import main

    if probe is not None:
        probe.setattr("snapcheck.pipeline.audit", audit_probe)
    try:
        status = main([str(a) for a in argv])
    except ReachedWork:
        status = "work"
    except SystemExit as exc:
        status = exc.code
    out, err = capsys.readouterr()
    return status, out, err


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


def assert_one_error_line(err: str, *, names=(), code_line="snapcheck"):
    """stderr is exactly one line, no traceback, and (for input problems) names one of ``names``."""
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(code_line), lines[0]
    if names:
        assert any(str(n) in lines[0] for n in names), (lines[0], names)
    return lines[0]


def write_tiny(path, n: int = 300, seed: int = 5):
    """A small uniform SWIFT-like snapshot (n gas particles of 1e5 Msun in a 2 kpc box)."""
    from snapcheck.io.write import write_swift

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
    write_swift(path, boxsize=box * unyt.kpc, gas=gas, softening=200 * unyt.pc, h_min_ratio=0.1)
    return Path(path)


def subprocess_env() -> dict:
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


SNAPCHECK = [sys.executable, "-m", "snapcheck"]
