"""The package's import structure: layers point down, no circle, heavy imports stay lazy.

The scan reads every module's syntax tree and counts every import of our own modules:
at module top, inside functions (lazy) and under ``TYPE_CHECKING`` (type-only). See
``docs/architecture.md`` for the layers.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import pytest

PACKAGE = "stlmission"
ROOT = Path(__file__).resolve().parents[1] / PACKAGE

#: Layers from the bottom; a module may import only from its own layer or those below.
LAYERS = ("kernel", "maths", "model", "spec", "algorithms", "application", "cli")
#: Module prefix -> layer; the longest matching prefix wins.
LAYER_OF_PREFIX = {
    "stlmission.kernel": "kernel",
    "stlmission.maths": "maths",
    "stlmission.model": "model",
    "stlmission.spec": "spec",
    "stlmission.geometry": "algorithms",
    "stlmission.allocation": "algorithms",
    "stlmission.refinement": "algorithms",
    "stlmission.certificate": "algorithms",
    "stlmission.report": "algorithms",
    "stlmission.export": "algorithms",
    "stlmission.replanning": "algorithms",
    "stlmission.simulation": "algorithms",
    "stlmission.fly": "algorithms",
    "stlmission.camera": "algorithms",
    "stlmission.plots": "algorithms",
    "stlmission.plot_parts": "algorithms",
    "stlmission.farm": "algorithms",
    "stlmission.application": "application",
    "stlmission.cli": "cli",
    "stlmission.__main__": "cli",
    # The package root re-exports the public API lazily (PEP 562): the top of the stack.
    "stlmission": "cli",
}
#: The one circle allowed: a syntax tree and its printer.
ALLOWED_PAIRS = {frozenset({"stlmission.maths.stl.formula", "stlmission.maths.stl.printer"})}
#: Where our own modules may be imported inside functions besides the CLI layer (each
#: command loads its implementation when it runs, so that ``stlmission --help`` loads only
#: the CLI) and besides imports of a module that loads a heavy library at import: the
#: formula's printer (the allowed circle).
LAZY_ALLOWED = {"stlmission.maths.stl.formula"}
HEAVY = ("casadi", "cvxpy", "trimesh", "matplotlib", "pyvrp", "rotorpy", "scipy")


@dataclass(frozen=True)
class Edge:
    """``source`` imports ``target``; ``kind`` is ``top``, ``lazy`` or ``type``."""

    source: str
    target: str
    kind: str
    line: int


def module_files() -> dict[str, Path]:
    """Every module of the package by dotted name (a package by its ``__init__``)."""
    out = {}
    for path in sorted(ROOT.rglob("*.py")):
        parts = path.relative_to(ROOT.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _is_type_checking(node: ast.If) -> bool:
    return "TYPE_CHECKING" in ast.unparse(node.test)


def _imports(tree: ast.Module) -> list[tuple[ast.Import | ast.ImportFrom, str]]:
    """Every import statement of a module with its kind."""
    found: list[tuple[ast.Import | ast.ImportFrom, str]] = []

    def visit(node: ast.AST, kind: str) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node):
            for child in node.body:
                visit(child, "type")
            for child in node.orelse:
                visit(child, kind)
            return
        if isinstance(node, ast.Import | ast.ImportFrom):
            found.append((node, kind))
        inner = "lazy" if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) else kind
        for child in ast.iter_child_nodes(node):
            visit(child, inner)

    for statement in tree.body:
        visit(statement, "top")
    return found


def scan() -> tuple[dict[str, Path], list[Edge]]:
    """The modules and every import edge between two of them."""
    modules = module_files()

    def resolve(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    edges = []
    for module, path in modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        is_package = path.name == "__init__.py"
        for node, kind in _imports(tree):
            targets: list[str | None] = []
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = module.split(".") if is_package else module.split(".")[:-1]
                    base = base[: len(base) - node.level + 1]
                    origin = ".".join([*base, *([node.module] if node.module else [])])
                else:
                    origin = node.module or ""
                if origin.split(".")[0] != PACKAGE:
                    continue
                for alias in node.names:
                    full = f"{origin}.{alias.name}"
                    targets.append(full if full in modules else resolve(origin))
            else:
                targets = [resolve(a.name) for a in node.names if a.name.split(".")[0] == PACKAGE]
            for target in targets:
                if target is not None and target != module:
                    edges.append(Edge(module, target, kind, node.lineno))
    return modules, edges


def circles(edges: list[Edge]) -> list[set[str]]:
    """Strongly connected components of more than one module (Tarjan), minus allowed pairs."""
    graph: dict[str, set[str]] = defaultdict(set)
    for edge in edges:
        if frozenset({edge.source, edge.target}) not in ALLOWED_PAIRS:
            graph[edge.source].add(edge.target)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[set[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for succ in graph.get(node, ()):
            if succ not in index:
                visit(succ)
                low[node] = min(low[node], low[succ])
            elif succ in on_stack:
                low[node] = min(low[node], index[succ])
        if low[node] == index[node]:
            component = set()
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.add(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(component)

    for node in sorted(set(graph) | {t for s in graph.values() for t in s}):
        if node not in index:
            visit(node)
    return found


def layer_of(module: str) -> str | None:
    for prefix in sorted(LAYER_OF_PREFIX, key=len, reverse=True):
        if module == prefix or module.startswith(prefix + "."):
            return LAYER_OF_PREFIX[prefix]
    return None


@pytest.fixture(scope="module")
def scanned() -> tuple[dict[str, Path], list[Edge]]:
    return scan()


def test_the_scan_sees_every_kind_of_import(scanned: tuple[dict[str, Path], list[Edge]]) -> None:
    modules, edges = scanned
    assert len(modules) > 100
    kinds = {(e.source, e.target): e.kind for e in edges}
    # Known edges of each kind, so that the checks below cannot pass on an empty scan.
    assert kinds[("stlmission.maths.stl.formula", "stlmission.maths.stl.printer")] == "lazy"
    assert kinds[("stlmission", "stlmission.model.plan")] == "type"
    assert kinds[("stlmission.model.plan", "stlmission.maths.dynamics")] == "top"


def test_circles_are_found() -> None:
    edges = [Edge("a", "b", "lazy", 1), Edge("b", "c", "top", 1), Edge("c", "a", "type", 1)]
    assert circles(edges) == [{"a", "b", "c"}]
    assert circles(edges[:2]) == []


def test_no_import_circle(scanned: tuple[dict[str, Path], list[Edge]]) -> None:
    _, edges = scanned
    assert circles(edges) == []


def test_nothing_imports_the_package_root(scanned: tuple[dict[str, Path], list[Edge]]) -> None:
    _, edges = scanned
    assert [e for e in edges if e.target == PACKAGE] == []


def test_every_module_has_a_layer(scanned: tuple[dict[str, Path], list[Edge]]) -> None:
    modules, _ = scanned
    assert [m for m in modules if layer_of(m) is None] == []


def test_layers_point_down(scanned: tuple[dict[str, Path], list[Edge]]) -> None:
    _, edges = scanned
    rank = {layer: i for i, layer in enumerate(LAYERS)}
    upward = [
        f"{e.source} ({layer_of(e.source)}) imports {e.target} ({layer_of(e.target)}), "
        f"line {e.line}, {e.kind}"
        for e in edges
        if rank[layer_of(e.target) or ""] > rank[layer_of(e.source) or ""]
    ]
    assert upward == []


def loads_heavy(modules: dict[str, Path], edges: list[Edge]) -> set[str]:
    """The modules whose import loads a heavy library: one imports it at its top, or
    imports at its top (or sits in a package whose ``__init__`` imports) such a module."""
    heavy = {m for m, path in modules.items() if _top_level_heavy_imports(path)}
    top = defaultdict(set)
    for e in edges:
        if e.kind == "top":
            top[e.source].add(e.target)
    for m in modules:  # importing a module runs its packages' __init__ first
        parts = m.split(".")
        top[m] |= {".".join(parts[:i]) for i in range(1, len(parts))} - {m}
    changed = True
    while changed:
        changed = False
        for m in modules:
            if m not in heavy and top[m] & heavy:
                heavy.add(m)
                changed = True
    return heavy


def test_our_own_imports_are_at_module_top(scanned: tuple[dict[str, Path], list[Edge]]) -> None:
    """Inside a function only where the module would load a heavy library at import."""
    modules, edges = scanned
    heavy = loads_heavy(modules, edges)
    lazy = [
        f"{e.source}:{e.line} imports {e.target} inside a function"
        for e in edges
        if e.kind == "lazy"
        and layer_of(e.source) != "cli"
        and e.source not in LAZY_ALLOWED
        and e.target not in heavy
    ]
    assert lazy == []
    assert "stlmission.geometry.extract" in heavy and "stlmission.model.plan" not in heavy


def _top_level_heavy_imports(path: Path) -> list[str]:
    found = []
    for node, kind in _imports(ast.parse(path.read_text(encoding="utf-8"))):
        if kind != "top":
            continue
        if isinstance(node, ast.ImportFrom):
            names = [node.module or ""] if not node.level else []
        else:
            names = [a.name for a in node.names]
        found += [f"{path.name}:{node.lineno} {n}" for n in names if n.split(".")[0] in HEAVY]
    return found


def test_help_loads_no_module_that_imports_a_heavy_library_at_its_top(tmp_path: Path) -> None:
    code = (
        "import json, runpy, sys\n"
        "sys.argv = ['stlmission', '--help']\n"
        "try:\n"
        "    runpy.run_module('stlmission', run_name='__main__')\n"
        "except SystemExit:\n"
        "    pass\n"
        "print(json.dumps(sorted(sys.modules)), file=sys.stderr)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    loaded = json.loads(done.stderr.strip().splitlines()[-1])
    ours = [m for m in loaded if m == PACKAGE or m.startswith(PACKAGE + ".")]
    assert "stlmission.cli.planning" in ours
    modules = module_files()
    heavy_at_top = [hit for m in ours for hit in _top_level_heavy_imports(modules[m])]
    assert heavy_at_top == []
    assert sorted({m.split(".")[0] for m in loaded} & set(HEAVY)) == []


def test_the_heavy_import_check_sees_a_top_level_import(tmp_path: Path) -> None:
    module = tmp_path / "m.py"
    module.write_text(
        "from typing import TYPE_CHECKING\nimport trimesh.creation\nif TYPE_CHECKING:\n"
        "    import casadi\ndef f():\n    import cvxpy\n"
    )
    assert _top_level_heavy_imports(module) == ["m.py:2 trimesh.creation"]
