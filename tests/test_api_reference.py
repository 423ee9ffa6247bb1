"""docs/reference.md is what tools/make_api_reference.py writes from the code: the API reference cannot drift."""

import importlib.util

from snapcheck_testing import REPOSITORY


def _tool():
    spec = importlib.util.spec_from_file_location("make_api_reference", REPOSITORY / "tools" / "make_api_reference.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_reference_is_current():
    tool = _tool()
    assert (REPOSITORY / "docs" / "reference.md").read_text() == tool.render(), (
        "docs/reference.md is stale: run python tools/make_api_reference.py")


def test_reference_lists_every_public_name_with_a_summary():
    tool = _tool()
    text = tool.render()
    for package_name, _ in tool.PACKAGES:
        package = importlib.import_module(package_name)
        assert f"## `{package_name}`" in text
        for name in package.__all__:
            row = next((line for line in text.splitlines() if line.startswith(f"| `{name}` |")), None)
            assert row is not None, f"{package_name}.{name} missing"
            assert not row.rstrip().endswith("| |"), f"{package_name}.{name} has no docstring summary"
