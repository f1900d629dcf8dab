"""
The import graph of the workspace's Python packages: no cycles, and every import declared.

Read from the sources (ast), not by importing them, so type-checking-only imports count too:
a cycle that only a type checker follows still ties two modules into one unit of change.
Every project package another one imports must be an exec_depend (or depend) of the importing
package's package.xml, or an apt or rosdep install would miss it.
"""

from __future__ import annotations

import ast
from pathlib import Path
import xml.etree.ElementTree as ElementTree

import networkx as nx

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = sorted(p.name for p in ROOT.iterdir()
                  if p.name.startswith('achord_') and (p / p.name / '__init__.py').is_file())


def _module_name(package: str, path: Path) -> str:
    parts = path.relative_to(ROOT / package).with_suffix('').parts
    return '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)


def _imports(path: Path) -> set[str]:
    """Return the absolute project modules (or packages) one source file imports."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found.update(f'{node.module}.{alias.name}' for alias in node.names)
    return {name for name in found if name.split('.')[0] in PACKAGES}


def _graph() -> nx.DiGraph:
    graph = nx.DiGraph()
    for package in PACKAGES:
        for path in sorted((ROOT / package / package).rglob('*.py')):
            graph.add_node(_module_name(package, path), path=path)
    for package in PACKAGES:
        for path in sorted((ROOT / package / package).rglob('*.py')):
            source = _module_name(package, path)
            for target in _imports(path):
                # `from pkg.mod import name`: the module is the longest known prefix.
                while target and target not in graph:
                    target = target.rpartition('.')[0]
                if target and target != source:
                    graph.add_edge(source, target)
    return graph


def _declared(package: str) -> set[str]:
    tree = ElementTree.parse(ROOT / package / 'package.xml')
    return {e.text.strip() for tag in ('depend', 'exec_depend')
            for e in tree.getroot().iter(tag) if e.text}


def test_the_graph_covers_every_package():
    graph = _graph()
    assert len(PACKAGES) >= 6, PACKAGES
    for package in PACKAGES:
        assert any(node.startswith(package) for node in graph), package


def test_no_module_imports_itself_back():
    cycles = list(nx.simple_cycles(_graph()))
    assert not cycles, f'import cycles: {cycles}'


def test_packages_depend_on_each_other_without_cycles_and_as_declared():
    graph = _graph()
    declared = {package: _declared(package) for package in PACKAGES}
    by_package = nx.DiGraph()
    undeclared = []
    for source, target in graph.edges:
        a, b = source.split('.')[0], target.split('.')[0]
        if a != b:
            by_package.add_edge(a, b)
            if b not in declared[a]:
                undeclared.append(f'{source} imports {target}: {b} is not in {a}/package.xml')
    assert not list(nx.simple_cycles(by_package)), sorted(by_package.edges)
    assert not undeclared, sorted(set(undeclared))


def test_what_every_node_shares_is_in_the_base_package_alone():
    """achord_common imports no project package; only the bring-up imports the reporter."""
    edges = {(s.split('.')[0], t.split('.')[0]) for s, t in _graph().edges}
    assert not {b for a, b in edges if a == 'achord_common' and b != a}, sorted(edges)
    users = {a for a, b in edges if b == 'achord_data_reporter' and a != b}
    assert users <= {'achord_bringup'}, users
