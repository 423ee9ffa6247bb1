"""Helpers shared by the test suite: where the fixtures are, skip-or-fail, the docs stash key.

A module with its own name, imported as ``from snapcheck_testing import ...``: ``from conftest
import`` is ambiguous as soon as a test directory has a conftest.py of its own.
"""

import os
from pathlib import Path

import pytest

FIXTURES_ENV = "SNAPCHECK_FIXTURES"
REPOSITORY = Path(__file__).resolve().parents[1]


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
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "snapcheck", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env=None if env is None else {**os.environ, **env})
