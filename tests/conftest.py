"""Test-suite settings shared by every area, and the one way to find the real fixtures.

The real SWIFT and Gadget-4 outputs live in the repository's ``fixtures/`` (see each directory's
README). Tests get that directory from the ``fixtures_dir`` fixture, never by building the path
themselves; ``SNAPCHECK_FIXTURES=/some/dir`` points the suite elsewhere. Without the data a test
skips, unless ``--require-fixtures`` is given (CI gives it): then a missing fixture, or a missing
browser for the report-rendering test, is an error.
"""

import os
from pathlib import Path

import pytest
from hypothesis import settings
from snapcheck_testing import DOC_BLOCKS_NOT_RUN, FIXTURES_ENV, fixtures_path, require_or_skip

# Numba compiles on first call and CI shares two cores, so example timings are meaningless:
# no per-example deadline. CI (CI=true) derandomizes so a run is reproducible from its log.
settings.register_profile("snapcheck", deadline=None)
settings.register_profile("ci", deadline=None, derandomize=True, print_blob=True)
settings.load_profile("ci" if os.environ.get("CI") else "snapcheck")

def pytest_addoption(parser):
    parser.addoption(
        "--require-fixtures", action="store_true", default=False,
        help="fail, instead of skipping, a test whose real fixture data or browser is missing",
    )


@pytest.fixture(scope="session")
def fixtures_dir(request) -> Path:
    """The directory of real SWIFT / Gadget-4 outputs (``fixtures/``, or ``$SNAPCHECK_FIXTURES``)."""
    path = fixtures_path()
    if not path.is_dir():
        require_or_skip(request.config, f"fixture directory {path} not found (set {FIXTURES_ENV})")
    return path


@pytest.fixture(scope="session")
def fixture_file(request, fixtures_dir):
    """``fixture_file("swift/x.hdf5")``: the path of one fixture file, checked to exist."""

    def find(relative: str) -> Path:
        path = fixtures_dir / relative
        if not path.exists():
            require_or_skip(request.config, f"fixture {path} not found")
        return path

    return find


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    listed = config.stash.get(DOC_BLOCKS_NOT_RUN, None)
    if listed:
        terminalreporter.section("documentation blocks not run (marked skip-test)")
        for line in listed:
            terminalreporter.line(line)
