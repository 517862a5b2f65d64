"""The method stands apart from the swimmer (issue 28, docs/design.md §1): the generic
modules import nothing of :mod:`rhddp.swimmer`, read from the source's import graph.

The graph is parsed with :mod:`ast`, never by importing: every ``import`` and ``from ...
import`` of a module (at the top, inside functions, under ``TYPE_CHECKING``) is an edge, to
the module and to the packages above it (which run first). ``from package import name`` is
also an edge to the submodule ``name``, or, where ``name`` is one of the package's lazy
exports (``_EXPORTS``, :mod:`rhddp._lazy`), to the module it lives in. The edges are
followed transitively within the package.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "rhddp"

#: The modules written against rhddp.system / rhddp.ddp.problem only.
GENERIC = (
    "rhddp.system", "rhddp.settings", "rhddp.receding", "rhddp.mpc", "rhddp.library",
    "rhddp.controller", "rhddp.simulate", "rhddp.refine", "rhddp.interact", "rhddp._lazy",
    *sorted(f"rhddp.ddp.{p.stem}" for p in (PACKAGE / "ddp").glob("*.py")
            if p.stem != "__init__"),
    "rhddp.ddp",
)


def _module_path(name: str) -> Path | None:
    parts = name.split(".")
    base = ROOT.joinpath(*parts)
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    if base.with_suffix(".py").is_file():
        return base.with_suffix(".py")
    return None


def _resolve(module: str | None, level: int, here: str, is_package: bool) -> str:
    if not level:
        return module or ""
    base = here.split(".") if is_package else here.split(".")[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([module] if module else []))


def lazy_exports(package: str) -> dict[str, str]:
    """A package's lazy export table (``_EXPORTS``: name -> absolute module), or empty."""
    path = _module_path(package)
    if path is None or path.name != "__init__.py":
        return {}
    for node in ast.walk(ast.parse(path.read_text())):
        if (isinstance(node, ast.Assign) and len(node.targets) == 1
                and isinstance(node.targets[0], ast.Name) and node.targets[0].id == "_EXPORTS"
                and isinstance(node.value, ast.Dict)):
            return {k.value: (_resolve(v.value.lstrip("."), 1, package, True)
                              if v.value.startswith(".") else v.value)
                    for k, v in zip(node.value.keys, node.value.values, strict=True)
                    if isinstance(k, ast.Constant) and isinstance(v, ast.Constant)}
    return {}


def imports_of(name: str) -> set[str]:
    """The rhddp modules ``name`` imports (module docstring's edges)."""
    path = _module_path(name)
    if path is None:
        return set()
    is_package = path.name == "__init__.py"
    tree = ast.parse(path.read_text(), filename=str(path))
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            mod = _resolve(node.module, node.level, name, is_package)
            out.add(mod)
            lazy = lazy_exports(mod)
            for a in node.names:
                if _module_path(f"{mod}.{a.name}") is not None:  # a submodule
                    out.add(f"{mod}.{a.name}")
                elif a.name in lazy:  # a lazy export: importing it imports its module
                    out.add(lazy[a.name])
    # importing a.b.c runs the packages a and a.b first (their own imports, not their lazy
    # tables: those import a module only when one of its names is asked for)
    expanded = set()
    for mod in out:
        parts = mod.split(".")
        expanded.update(".".join(parts[:i]) for i in range(1, len(parts) + 1))
    return {m for m in expanded if m.startswith("rhddp") and m != name}


def reachable(name: str) -> dict[str, str]:
    """Every rhddp module ``name`` imports, transitively: module -> the module importing it."""
    seen: dict[str, str] = {}
    stack = [name]
    while stack:
        mod = stack.pop()
        for dep in imports_of(mod):
            if dep not in seen and dep != name:
                seen[dep] = mod
                stack.append(dep)
    return seen


def _chain(seen: dict[str, str], start: str, end: str) -> str:
    path = [end]
    while path[-1] != start:
        path.append(seen[path[-1]])
    return " -> ".join(reversed(path))


def test_the_graph_reader_sees_the_swimmer_where_it_is_imported():
    """The reader's ground truth: modules that do import the swimmer are caught, through a
    lazy export table too."""
    assert "rhddp.swimmer.model" in reachable("rhddp.swimmer.task")
    assert lazy_exports("rhddp")["build_library"] == "rhddp.swimmer.tasks"
    assert lazy_exports("rhddp.swimmer")["Swimmer"] == "rhddp.swimmer.model"
    assert "rhddp.swimmer" in imports_of("rhddp.swimmer.system")


@pytest.mark.parametrize("name", GENERIC)
def test_generic_modules_import_nothing_of_the_swimmer(name):
    assert _module_path(name) is not None, name
    seen = reachable(name)
    swimmer = sorted(m for m in seen if m == "rhddp.swimmer" or m.startswith("rhddp.swimmer."))
    assert not swimmer, _chain(seen, name, swimmer[0])
    cartpole = sorted(m for m in seen if m.startswith("rhddp.cartpole"))
    assert not cartpole, _chain(seen, name, cartpole[0])
