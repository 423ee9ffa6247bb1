"""The import layers of docs/architecture.md hold: no upward import, no circle, imports at the top, h5py in io only.

The layer table is read from docs/architecture.md itself (its "layer | module" rows), so the page
and the code cannot drift apart: a module missing from the table, an import of a higher layer, an
import circle between modules, an import inside a function (beyond the optional dependencies and
the command line's lazy start) or h5py outside ``snapcheck.io`` fails here with the file and line.
"""

import ast
import re
from collections import defaultdict
from pathlib import Path

import pytest
from snapcheck_testing import REPOSITORY

PACKAGE = REPOSITORY / "snapcheck"
LAZY_ALLOWED_MODULES = ("snapcheck.cli",)  # the command line's lazy start
# optional dependencies, a bar shown on terminals only, and astropy's cosmology (1-2 s to import) for
# cosmological snapshots only, so that `snapcheck info` and non-cosmological audits do not pay it
LAZY_ALLOWED_IMPORTS = ("dask", "distributed", "jsonschema", "tqdm", "astropy")


def _layers() -> dict:
    text = (REPOSITORY / "docs" / "architecture.md").read_text()
    out = {}
    for line in text.splitlines():
        m = re.match(r"\|\s*(\d+)\s*\|(.*?)\|", line)
        if m:
            for name in re.findall(r"`(snapcheck[\w.]*)`", m.group(2)):
                out[name] = int(m.group(1))
    return out


LAYERS = _layers()


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(REPOSITORY).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path):
    """(line, imported module, at top level) for every import of ``path``."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    tree = ast.parse(path.read_text())
    top = {id(node) for node in tree.body}
    for node in tree.body:  # a platform's module imported in a top-level try (fcntl, else msvcrt) is at the top too
        if isinstance(node, ast.Try):
            top |= {id(n) for block in (node.body, *[h.body for h in node.handlers]) for n in block}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name, id(node) in top
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            if node.module is None or (node.level and target in _SUBPACKAGES):
                for alias in node.names:  # "from . import x": x may be a module
                    full = f"{target}.{alias.name}"
                    yield node.lineno, full if full in _MODULES else target, id(node) in top
            else:
                yield node.lineno, target, id(node) in top


_FILES = sorted(PACKAGE.rglob("*.py"))
_MODULES = {_module_name(p) for p in _FILES}
_SUBPACKAGES = {_module_name(p) for p in _FILES if p.name == "__init__.py"}


def _layer_of(module: str):
    """The layer of the table entry that ``module`` belongs to (its longest listed prefix)."""
    best = None
    for name, layer in LAYERS.items():
        if module == name or module.startswith(name + "."):
            if best is None or len(name) > len(best[0]):
                best = (name, layer)
    return best


def test_the_table_lists_every_module():
    missing = sorted(m for m in _MODULES if m != "snapcheck" and _layer_of(m) is None)
    assert not missing, f"modules not in docs/architecture.md's layer table: {missing}"


@pytest.mark.parametrize("path", _FILES, ids=lambda p: str(p.relative_to(REPOSITORY)))
def test_imports_go_down_the_layers(path):
    name = _module_name(path)
    if name == "snapcheck":
        return  # the lazy public namespace
    own = _layer_of(name)
    bad = []
    for line, target, _at_top in _imports(path):
        if not target.startswith("snapcheck") or target == "snapcheck":
            continue  # other packages; `from snapcheck import __version__`
        other = _layer_of(target)
        if other is None:
            bad.append(f"{path.name}:{line}: {target} is not in the table")
        elif other[1] > own[1]:
            bad.append(f"{path.name}:{line}: {name} (layer {own[1]}) imports {target} (layer {other[1]})")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("path", _FILES, ids=lambda p: str(p.relative_to(REPOSITORY)))
def test_imports_at_the_top(path):
    name = _module_name(path)
    if name.startswith(LAZY_ALLOWED_MODULES):
        return
    lazy = [f"{path.name}:{line}: {target}" for line, target, at_top in _imports(path)
            if not at_top and not target.startswith(LAZY_ALLOWED_IMPORTS)]
    assert not lazy, "imports inside functions:\n" + "\n".join(lazy)


def test_no_import_circles():
    graph = defaultdict(set)
    for path in _FILES:
        name = _module_name(path)
        for _, target, _ in _imports(path):
            if target in _MODULES and target != name and target != "snapcheck":
                graph[name].add(target)
    # a package importing its own submodules (its __init__ re-exporting them) is not a circle
    for name in list(graph):
        graph[name] = {t for t in graph[name] if not (name in _SUBPACKAGES and t.startswith(name + "."))}
    seen, stack, circles = {}, [], []

    def visit(node):
        seen[node] = "open"
        stack.append(node)
        for nxt in sorted(graph[node]):
            if seen.get(nxt) == "open":
                circles.append(stack[stack.index(nxt):] + [nxt])
            elif nxt not in seen:
                visit(nxt)
        stack.pop()
        seen[node] = "done"

    for node in sorted(graph):
        if node not in seen:
            visit(node)
    assert not circles, "import circles:\n" + "\n".join(" -> ".join(c) for c in circles)


def test_only_io_opens_hdf5_files():
    users = sorted(_module_name(p) for p in _FILES for _, target, _ in _imports(p)
                   if target == "h5py" and not _module_name(p).startswith("snapcheck.io"))
    assert not users, f"h5py used outside snapcheck.io: {users}"
