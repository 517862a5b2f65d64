"""No import circle among the project's modules (``rhddp/``, ``experiments/``, ``analysis/``).

The graph is read from the source with :mod:`ast`, nothing is imported. Its rule:

- a node is a module of the three packages (``rhddp.swimmer.model``; a package is its
  ``__init__``);
- an edge ``a -> b`` is an ``import`` statement in ``a`` naming ``b``, wherever it stands:
  at module level *and* inside a function (a function-level import is a dependency all the
  same, only deferred; a circle through one is still a circle in the design). Imports under
  ``if TYPE_CHECKING:`` are no edge: they never run;
- ``from p import name`` is an edge to the submodule ``p.name`` when there is one; else, when
  ``p`` is a package whose ``__init__`` re-exports ``name`` lazily (its ``_EXPORTS`` table,
  :mod:`rhddp._lazy`), an edge to the module the table names; else an edge to ``p``;
- the implicit import of a module's parent packages is no edge, nor is a package's lazy
  export table itself (an index, loaded name by name on access).

A failure prints every circle found, as ``a -> b -> ... -> a``.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("rhddp", "experiments", "analysis")


def module_files(root: Path = ROOT) -> dict[str, Path]:
    """Every module of :data:`PACKAGES`: dotted name -> file."""
    out = {}
    for pkg in PACKAGES:
        for path in sorted((root / pkg).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST):
    """The import statements of ``tree``, outside ``if TYPE_CHECKING:`` blocks."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            stack.extend(node.orelse)
            continue
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
        stack.extend(ast.iter_child_nodes(node))


def _lazy_table(tree: ast.AST, package: str) -> dict[str, str]:
    """A package ``__init__``'s ``_EXPORTS`` table, its modules made absolute."""
    for node in ast.walk(tree):
        if (isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == "_EXPORTS" for t in node.targets)
                and isinstance(node.value, ast.Dict)):
            table = ast.literal_eval(node.value)
            return {k: (package + v if v.startswith(".") else v) for k, v in table.items()}
    return {}


def import_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """module -> the project's modules it imports (the rule of the module docstring)."""
    files = module_files(root)
    trees = {name: ast.parse(path.read_text(), str(path)) for name, path in files.items()}
    lazy = {name: _lazy_table(tree, name) for name, tree in trees.items()
            if files[name].name == "__init__.py"}

    def resolve(module: str, name: str | None) -> str | None:
        if name is not None and f"{module}.{name}" in files:
            return f"{module}.{name}"
        target = lazy.get(module, {}).get(name)
        if target is not None and target != module:  # a lazy re-export: where it lives
            return resolve(target, name)
        return module if module in files else None

    graph: dict[str, set[str]] = {name: set() for name in files}
    for name, tree in trees.items():
        package = name if files[name].name == "__init__.py" else name.rpartition(".")[0]
        for node in _imports(tree):
            if isinstance(node, ast.Import):
                targets = [resolve(a.name, None) for a in node.names]
            else:
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*up, *([base] if base else [])])
                targets = [resolve(base, a.name) for a in node.names]
            graph[name].update(t for t in targets if t is not None and t != name)
    return graph


def tangles(graph: dict[str, set[str]]) -> list[set[str]]:
    """The strongly connected components of more than one module (Tarjan): the sets of
    modules that all reach each other."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[set[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                components.append(comp)

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return components


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One circle per :func:`tangles` component, as a closed path ``[a, b, ..., a]``."""
    return [_circle(graph, comp) for comp in tangles(graph)]


def _circle(graph: dict[str, set[str]], comp: set[str]) -> list[str]:
    """A shortest closed path through the first module of ``comp`` (breadth first)."""
    start = min(comp)
    parent = {start: None}
    queue = [start]
    while queue:
        v = queue.pop(0)
        for w in sorted(graph[v] & comp):
            if w == start:
                path = [v]
                while parent[path[-1]] is not None:
                    path.append(parent[path[-1]])
                return [start, *reversed(path[:-1]), start] if len(path) > 1 else [start, start]
            if w not in parent:
                parent[w] = v
                queue.append(w)
    return sorted(comp)


def test_the_graph_sees_known_edges():
    """The reader itself: a module-level, a function-level and a lazily re-exported import."""
    graph = import_graph()
    assert "rhddp.swimmer.dynamics" in graph["rhddp.swimmer.model"]  # module level
    assert "experiments.library_file" in graph["experiments.config"]  # inside validate()
    assert "rhddp.ddp.settings" in graph["experiments.config"]


def test_cycles_finds_a_circle():
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(g) == [["a", "b", "c", "a"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles():
    graph = import_graph()
    found = tangles(graph)
    text = "\n".join(f"{' -> '.join(_circle(graph, comp))}  (all of: {', '.join(sorted(comp))})"
                     for comp in found)
    assert not found, f"import circles:\n{text}"
