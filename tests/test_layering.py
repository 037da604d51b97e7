"""The tree's shape: controllers/ knows no plant, and the project's import graph has no cycle.

Read from the sources (ast), not by importing them: a module-level import is an edge of the
graph; an import inside a function (a lazy import, taken when the function runs) is not, but
it still counts for the controllers' rule, since it would make the flight software depend on
the facility. docs/architecture.md: "controllers/ imports only numpy, scipy, numba and
pinocchio".
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("facility", "controllers")


def _modules(root: Path) -> dict[str, Path]:
    mods = {}
    for top in PACKAGES:
        for path in (root / top).rglob("*.py"):
            rel = path.relative_to(root).with_suffix("")
            parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
            mods[".".join(parts)] = path
    return mods


def _imports(name: str, path: Path, mods: dict[str, Path]) -> tuple[set[str], set[str]]:
    """(module-level, inside-functions) project modules that ``name`` imports."""
    tree = ast.parse(path.read_text(), str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    top_nodes = set()
    for node in tree.body:  # module level, including under if/try (TYPE_CHECKING, optional deps)
        top_nodes.add(node)
        if isinstance(node, (ast.If, ast.Try)):
            top_nodes.update(ast.walk(node))
    eager, lazy = set(), set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(parts + ([base] if base else []))
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names]
        else:
            continue
        for target in targets:
            while target and target not in mods:  # a name inside a module -> that module
                target = target.rpartition(".")[0]
            if target and target != name:
                (eager if node in top_nodes else lazy).add(target)
    return eager, lazy


def _graph(root: Path = ROOT):
    mods = _modules(root)
    return mods, {name: _imports(name, path, mods) for name, path in mods.items()}


def _cycles(graph) -> list[list[str]]:
    """Cycles of the module-level graph (depth-first search, one per back edge)."""
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(u: str) -> None:
        state[u] = 1
        stack.append(u)
        for v in sorted(graph[u][0]):
            if state.get(v) == 1:
                cycles.append(stack[stack.index(v):] + [v])
            elif v not in state:
                visit(v)
        stack.pop()
        state[u] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name)
    return cycles


def test_controllers_import_no_facility_code():
    _, graph = _graph()
    bad = sorted((m, t) for m, (eager, lazy) in graph.items() if m.split(".")[0] == "controllers"
                 for t in eager | lazy if t.split(".")[0] == "facility")
    assert not bad, f"controllers/ must not import facility/: {bad}"


def test_module_level_import_graph_has_no_cycle():
    mods, graph = _graph()
    assert len(mods) > 50 and sum(len(e) for e, _ in graph.values()) > 100  # the scan sees the tree
    cycles = _cycles(graph)
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles[:5])


def test_the_scan_sees_a_cycle_and_a_lazy_import(tmp_path):
    """The scan itself, on a made-up tree: two modules importing each other at module level
    are a cycle; an import inside a function is lazy (no edge), and counts for controllers/."""
    pkg = tmp_path / "facility"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from facility.b import thing\n")
    (pkg / "b.py").write_text("import facility.a\n\ndef f():\n    from . import c\n")
    (pkg / "c.py").write_text("")
    (tmp_path / "controllers").mkdir()
    (tmp_path / "controllers" / "__init__.py").write_text("def g():\n    import facility.a\n")
    _, graph = _graph(tmp_path)
    assert graph["facility.a"] == ({"facility.b"}, set())
    assert graph["facility.b"] == ({"facility.a"}, {"facility.c"})
    assert graph["controllers"] == (set(), {"facility.a"})
    assert _cycles(graph) == [["facility.a", "facility.b", "facility.a"]]
