"""Helpers shared by the test suite, one package: ``from snapcheck_testing import ...``.

This module: where the fixtures are, skip-or-fail, the docs stash key, and running ``snapcheck``
in a process of its own. The submodules hold the rest, each imported only by the tests that need it:

``fakes``
    SnapshotAudit / AuditResult objects and in-memory snapshots built from hand-made arrays.
``in_process``
    ``snapcheck.cli.main`` run in the test process, with a stand-in audit; the one-error-line check.
``files``
    A directory's state (file hashes), a tiny SWIFT snapshot on disk.
``transactions``
    A report directory's state and a simulated death at any file operation of a report rewrite.
``signal_child``
    The child process the signal tests stop (``python -m snapcheck_testing.signal_child``).
``scale``, ``zones``
    The synthetic multi-file snapshots of tests/scale.
``soap``
    A SOAP halo catalogue written with SOAP's layout.

A package with its own name: ``from conftest import`` is ambiguous as soon as a test directory has
a conftest.py of its own. It is found because tests/ (the directory of the top conftest.py) is on
``sys.path`` under pytest's default import mode.
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

FIXTURES_ENV = "SNAPCHECK_FIXTURES"
REPOSITORY = Path(__file__).resolve().parents[2]
TESTS = REPOSITORY / "tests"
SNAPCHECK = [sys.executable, "-m", "snapcheck"]


def require_or_skip(config, reason: str):
    """Skip with ``reason``, or fail under ``--require-fixtures``: what is required is missing."""
    if config.getoption("--require-fixtures"):
        pytest.fail(f"required by --require-fixtures: {reason}", pytrace=False)
    pytest.skip(reason)


def fixtures_path() -> Path:
    """``$SNAPCHECK_FIXTURES`` if set, else the repository's ``fixtures/`` (not checked to exist)."""
    return Path(os.environ.get(FIXTURES_ENV) or REPOSITORY / "fixtures")


DOC_BLOCKS_NOT_RUN = pytest.StashKey[list]()
"""tests/test_docs.py stores here the documentation blocks marked ``skip-test``, with their reasons."""


def run_cli(args, *, timeout: float = 600, env: dict | None = None):
    """``snapcheck ARGS`` in a process of its own, as a user runs it: a CompletedProcess with text output.

    For what depends on the process itself (its memory, signals, exit codes of the interpreter),
    which an in-process ``snapcheck.cli.main`` call inside the test process would not show.
    """
    return subprocess.run([*SNAPCHECK, *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env=None if env is None else {**os.environ, **env})


def subprocess_env() -> dict:
    """The environment for a child process: this repository's snapcheck, and this package, importable."""
    env = dict(os.environ)
    roots = os.pathsep.join([str(REPOSITORY), str(TESTS)])
    env["PYTHONPATH"] = roots + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env
