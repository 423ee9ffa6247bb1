"""Run the docstring examples of the criteria modules (they hold the paper's numbers)."""

import doctest
import importlib

import pytest

MODULES = [
    "snapcheck.criteria.resolution",
    "snapcheck.criteria.jeans",
    "snapcheck.criteria.zones",
    "snapcheck.criteria.plane",
    "snapcheck.report.criteria_plane",
]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_hold(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0, f"{name} has no examples"
    assert result.failed == 0
