"""Lazy re-exports for package ``__init__`` modules (PEP 562).

A package lists its public names and the module each lives in; a name's module is imported on
first attribute access. So ``import rhddp.ddp.settings`` costs no torch import, and importing
the solver does not import the swimmer.
"""

from __future__ import annotations

import importlib
import sys
import types
from collections.abc import Callable, Mapping
from typing import Any


def lazy_exports(package: str, exports: Mapping[str, str]) -> tuple[Callable[[str], Any],
                                                                     Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package`` whose public ``name`` lives in the module
    ``exports[name]`` (absolute, or relative to the package when it starts with a dot).

    A name that is also a submodule of ``package`` (``rhddp.simulate``) is the submodule:
    Python's import system sets that attribute to the module whenever the submodule is
    imported, so anything else would change meaning with import order. Such a module makes
    itself callable instead (:func:`callable_module`)."""

    def __getattr__(name: str) -> Any:  # noqa: N807 (PEP 562 names)
        module = exports.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        imported = importlib.import_module(module, package)
        value = imported if imported.__name__ == f"{package}.{name}" else getattr(imported, name)
        globals_ = importlib.import_module(package).__dict__
        globals_[name] = value  # later look-ups skip __getattr__
        return value

    def __dir__() -> list[str]:  # noqa: N807
        return sorted(set(importlib.import_module(package).__dict__) | set(exports))

    return __getattr__, __dir__


def callable_module(module_name: str, function: Callable[..., Any]) -> None:
    """Make the module ``module_name`` callable as ``function`` (so that ``rhddp.simulate(...)``
    and ``rhddp.simulate.simulate(...)`` are the same call)."""
    module = sys.modules[module_name]

    class _CallableModule(types.ModuleType):
        def __call__(self, *args: Any, **kwargs: Any) -> Any:
            return function(*args, **kwargs)

    _CallableModule.__doc__ = function.__doc__
    module.__class__ = _CallableModule
