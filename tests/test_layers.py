"""The code's structure: no import cycle between the modules of ``harness`` and ``controllers``,
no module using another's private names, and none longer than :data:`MAX_LINES`.

The layers themselves (which package may import which) are ``lint-imports``' contract in
``pyproject.toml``, run by ``.ci/run``; a cycle inside one layer is beyond it, so it is checked
here on grimp's import graph (the one import-linter builds on).
"""

from __future__ import annotations

import ast
from pathlib import Path

import grimp


def import_cycles(graph: grimp.ImportGraph) -> list[list[str]]:
    """The strongly connected components of more than one module (and the modules importing
    themselves): every module of such a component imports every other through a chain."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []
    counter = 0
    for root in sorted(graph.modules):
        if root in index:
            continue
        # Tarjan's algorithm, iterative: (module, its imports still to visit).
        work = [(root, iter(sorted(graph.find_modules_directly_imported_by(root))))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            module, imported = work[-1]
            step = next(imported, None)
            if step is not None:
                if step not in index:
                    index[step] = low[step] = counter
                    counter += 1
                    stack.append(step)
                    on_stack.add(step)
                    work.append((step, iter(sorted(graph.find_modules_directly_imported_by(step)))))
                elif step in on_stack:
                    low[module] = min(low[module], index[step])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[module])
            if low[module] == index[module]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == module:
                        break
                if len(component) > 1 or graph.direct_import_exists(importer=module, imported=module):
                    components.append(sorted(component))
    return components


def test_the_cycle_finder_finds_a_cycle() -> None:
    """A graph with a three-module cycle and a tail gives exactly that cycle, so that the test
    below can fail."""
    graph = grimp.ImportGraph()
    for module in ("p", "p.a", "p.b", "p.c", "p.d"):
        graph.add_module(module)
    for importer, imported in (("p.a", "p.b"), ("p.b", "p.c"), ("p.c", "p.a"), ("p.d", "p.a")):
        graph.add_import(importer=importer, imported=imported)
    assert import_cycles(graph) == [["p.a", "p.b", "p.c"]]


def test_no_import_cycle() -> None:
    """No module of ``harness`` or ``controllers`` imports itself through other modules, counting
    function-local imports and those under ``TYPE_CHECKING``: the modules form layers that can
    be read, tested and moved bottom up."""
    graph = grimp.build_graph("harness", "controllers", cache_dir=None)
    assert len(graph.modules) > 100  # the whole project was read
    assert import_cycles(graph) == []


# The packages whose modules are scanned, and whose names count as the project's.
PACKAGES = ("harness", "controllers")


def _private(name: str) -> bool:
    """``_name`` but not ``__name__``."""
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _ours(module: str) -> bool:
    return module.split(".")[0] in PACKAGES


def private_uses(source: str, filename: str = "<module>") -> list[str]:
    """Where a module's source uses a private name of another of the project's modules:
    ``from m import _name``, ``import m._sub``, ``m._name`` or ``Imported._name`` for a name
    ``m`` or ``Imported`` bound by an import of the project."""
    tree = ast.parse(source, filename)
    uses: list[str] = []
    imported: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if not _ours(alias.name):
                    continue
                if any(_private(part) for part in alias.name.split(".")):
                    uses.append(f"{filename}:{node.lineno}: import {alias.name}")
                imported.add(alias.asname or alias.name.split(".")[0])
        elif isinstance(node, ast.ImportFrom):
            module = node.module or ""
            if node.level == 0 and not _ours(module):
                continue
            if any(_private(part) for part in module.split(".")):
                uses.append(f"{filename}:{node.lineno}: from {module} import ...")
            for alias in node.names:
                if _private(alias.name):
                    uses.append(f"{filename}:{node.lineno}: from {module} import {alias.name}")
                imported.add(alias.asname or alias.name)
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and _private(node.attr):
            root: ast.expr = node.value
            while isinstance(root, ast.Attribute):
                root = root.value
            if isinstance(root, ast.Name) and root.id in imported:
                uses.append(f"{filename}:{node.lineno}: {ast.unparse(node)}")
    return uses


def test_the_scan_finds_private_names() -> None:
    """Each form of a private name taken from another module is found; a module's own private
    names, dunders and other libraries' names are not."""
    source = """
import numpy as np
from harness.analysis import figures
from harness.analysis.report import _e, table
import harness.campaign._private
from controllers import Controller
def _own(): pass
_own(); figures.__name__; np._NoValue; table.header
figures._styled(); Controller._hidden; harness.campaign.store._atomic_target
"""
    assert sorted(use.split(": ", 1)[1] for use in private_uses(source)) == [
        "Controller._hidden",
        "figures._styled",
        "from harness.analysis.report import _e",
        "harness.campaign.store._atomic_target",
        "import harness.campaign._private",
    ]


def test_no_private_name_across_modules() -> None:
    """No module of ``harness`` or ``controllers`` uses another module's private (``_name``)
    names: what one module needs of another is that module's public interface."""
    root = Path(__file__).resolve().parent.parent
    uses = [
        use
        for package in PACKAGES
        for path in sorted((root / package).rglob("*.py"))
        for use in private_uses(path.read_text(), str(path.relative_to(root)))
    ]
    assert uses == []


# A module longer than this holds more than one concept: split it along the data flow.
MAX_LINES = 500


def test_no_module_above_500_lines() -> None:
    """Every module of ``harness`` and ``controllers`` is at most MAX_LINES lines long."""
    root = Path(__file__).resolve().parent.parent
    lengths = {
        str(path.relative_to(root)): len(path.read_text().splitlines())
        for package in PACKAGES
        for path in (root / package).rglob("*.py")
    }
    assert len(lengths) > 100  # the whole project was read
    assert {path: n for path, n in lengths.items() if n > MAX_LINES} == {}
