"""Run the docstring examples of every snapcheck module (they carry the paper's numbers)."""

import doctest
import importlib
import pkgutil

import pytest

import snapcheck


def _modules():
    names = ["snapcheck"]
    for info in pkgutil.walk_packages(snapcheck.__path__, prefix="snapcheck."):
        if ".cli" in info.name and not info.name.endswith("_common"):
            continue
        names.append(info.name)
    return names


@pytest.mark.parametrize("name", _modules())
def test_docstring_examples_run(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0, f"{result.failed} docstring example(s) failed in {name}"
