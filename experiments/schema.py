"""The machinery of the pipeline's config schemas: the error type, the range-check helpers
(``require*``, each raising :class:`ConfigError` that names the key), structured-config schemas
generated from the library's dataclasses, and turning a composed config into a validated
schema object. The groups themselves are in :mod:`experiments.config` (the pipeline's) and
:mod:`experiments.interact.config` (the interaction's); both import this module, never each
other's helpers.

Imports neither torch nor the library.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Callable, Mapping
from dataclasses import field
from functools import partial
from typing import Any

from hydra.errors import CompactHydraException
from omegaconf import DictConfig, OmegaConf, open_dict

from rhddp.settings import (  # noqa: F401 (re-exported: the config checks use them)
    grow_schedule,
    step_refined,
)


class ConfigError(CompactHydraException, ValueError):
    """An invalid configuration value. Hydra prints just the message and exits with 1."""


def require(ok: bool, key: str, message: str, value: Any) -> None:
    """Raise :class:`ConfigError` naming ``key`` and the bad ``value`` unless ``ok``."""
    if not ok:
        raise ConfigError(f"invalid config: {key} {message}, got {value!r}")


def require_at_least_one(obj: Any, prefix: str, *names: str) -> None:
    for name in names:
        v = getattr(obj, name)
        require(v >= 1, f"{prefix}.{name}", "must be >= 1", v)


def require_positive(obj: Any, prefix: str, *names: str) -> None:
    for name in names:
        v = getattr(obj, name)
        require(v is not None and math.isfinite(v) and v > 0, f"{prefix}.{name}",
                "must be positive and finite", v)


def require_fraction(obj: Any, key: str, name: str) -> None:
    v = getattr(obj, name)
    ok = (isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
          and 0 <= v <= 1)
    require(ok, key, "must be a number in [0, 1]", v)


def branch_count(size: int, fraction: float) -> int:
    """Branch trajectories of a library of ``size``: ``floor(fraction · (size − 1))``
    (docs/design.md §5, "Branch trajectories")."""
    return int(math.floor(fraction * (size - 1) + 1e-9))


def refine_count(size: int, fraction: float) -> int:
    """Refined trajectories of a library of ``size``: ``floor(fraction · (size − 1))``
    (docs/design.md §5, "Refined trajectories")."""
    return branch_count(size, fraction)


def round_counts(total: int, rounds: int) -> list[int]:
    """``total`` refined trajectories over at most ``rounds`` rounds, as evenly as possible,
    the earlier rounds taking the remainder: ``round_counts(5, 2) == [3, 2]``; no empty
    rounds (``round_counts(1, 3) == [1]``)."""
    k = max(1, min(int(rounds), int(total))) if total > 0 else 0
    return [total // k + (1 if i < total % k else 0) for i in range(k)]


def require_range(obj: Any, prefix: str, name: str) -> None:
    v = list(getattr(obj, name))
    require(len(v) == 2 and 0 < v[0] <= v[1] and math.isfinite(v[1]), f"{prefix}.{name}",
            "must be [low, high] with 0 < low <= high, finite", v)


#: Seeds go to ``torch.Generator.manual_seed`` and ``numpy.random.SeedSequence``; the latter
#: rejects negative seeds, and the ``seed`` column of the tables is an int64.
SEED_MAX = 2**63 - 1


def require_seed(obj: Any, key: str, name: str = "seed") -> None:
    v = getattr(obj, name)
    require(isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= SEED_MAX, key,
            "must be an integer in [0, 2**63 - 1]", v)


#: The library's field annotations (strings, PEP 563) that OmegaConf can type as they are.
#: Any other annotation (a union OmegaConf cannot type, such as ``float | list[float]``)
#: needs its config type given to :func:`schema_of`.
_OMEGACONF_TYPES: dict[str, Any] = {"int": int, "float": float, "bool": bool, "str": str,
                                    "float | None": float | None, "int | None": int | None}


def schema_of(library: type, name: str, *, doc: str, check: Callable[[Any], None],
              defaults: Any = None, exclude: tuple[str, ...] = (),
              types: Mapping[str, Any] | None = None,
              convert: Mapping[str, Callable[[Any], Any]] | None = None) -> type:
    """A structured-config dataclass with the fields and defaults of the library dataclass
    ``library``, so that a default is written only there.

    doc: the group's docstring; check: its range checks (``__post_init__``, raising
    :class:`ConfigError` with the config key); defaults: an instance whose values are the
    defaults (default ``library()``); exclude: fields the config sets elsewhere;
    types: the config type of each field whose annotation OmegaConf cannot type;
    convert: how such a field's config value turns back into the library's type (for
    :func:`to_library`, e.g. ``tuple`` for a ``tuple[int, ...]`` configured as a list).
    """
    defaults = library() if defaults is None else defaults
    types = dict(types or {})
    specs = []
    for f in dataclasses.fields(library):
        if f.name in exclude:
            continue
        if f.name in types:
            kind = types.pop(f.name)
        elif f.type in _OMEGACONF_TYPES:
            kind = _OMEGACONF_TYPES[f.type]
        else:
            raise TypeError(f"{library.__name__}.{f.name}: OmegaConf cannot type {f.type!r}; "
                            f"give {name} its config type (types=...)")
        value = getattr(defaults, f.name)
        default = (field(default_factory=partial(list, value)) if isinstance(value, list | tuple)
                   else field(default=value))
        specs.append((f.name, kind, default))
    if types:
        raise TypeError(f"{name}: {library.__name__} has no fields {sorted(types)}")
    namespace = {"__doc__": doc, "__module__": __name__, "__post_init__": check,
                 "library_class": library, "library_convert": dict(convert or {})}
    return dataclasses.make_dataclass(name, specs, namespace=namespace)


def to_library(node: Any, **extra: Any) -> Any:
    """The library dataclass that the validated group ``node`` (an instance of a
    :func:`schema_of` schema) configures, with the fields the config sets elsewhere in
    ``extra``."""
    cls = type(node)
    values = {f.name: getattr(node, f.name) for f in dataclasses.fields(node)}
    for name, convert in cls.library_convert.items():
        values[name] = convert(values[name])
    return cls.library_class(**values, **extra)


def from_mapping(schema: type, values: Mapping[str, Any]) -> Any:
    """An instance of ``schema`` from a plain mapping (e.g. a group of a run's saved
    ``config.yaml``): missing keys take the schema's defaults, and the checks run."""
    try:
        obj = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(schema), dict(values)))
    except ConfigError:
        raise
    except Exception as exc:  # an OmegaConf error (unknown key, wrong type, ...)
        raise ConfigError(f"invalid config: {exc}") from exc
    return obj


def task_part(cfg: DictConfig) -> DictConfig:
    """``cfg`` without Hydra's own ``hydra`` node (a copy)."""
    c = cfg.copy()
    if "hydra" in c:
        with open_dict(c):
            del c["hydra"]
    return c


def task_view(cfg: DictConfig) -> DictConfig:
    """``cfg`` without its ``hydra`` node, for reading only: ``cfg`` itself when it has none
    (a job's task config: no copy, which costs milliseconds per job of a large sweep), else
    :func:`task_part`."""
    return cfg if "hydra" not in cfg else task_part(cfg)


def to_schema(cfg: DictConfig, schema: type, schema_name: str, config_file: str) -> Any:
    """``cfg`` (without its ``hydra`` node) as an instance of ``schema`` with every range check
    run (``__post_init__``); an OmegaConf error or a config of another type is a ConfigError.
    schema_name / config_file: how the schema is registered and the yaml that lists it."""
    task = task_view(cfg)
    try:
        obj = OmegaConf.to_object(task)
    except ConfigError:
        raise
    except Exception as exc:  # an OmegaConf error (missing value, bad interpolation, ...)
        raise ConfigError(f"invalid config: {exc}") from exc
    if not isinstance(obj, schema):
        raise ConfigError(f"the config is not a {schema.__name__} (got {type(obj).__name__}); "
                          f"does {config_file} list {schema_name} first in its defaults?")
    reject_unknown_keys(task, schema)
    return obj


def reject_unknown_keys(cfg: DictConfig, schema: type, prefix: str = "") -> None:
    """ConfigError for a key the schema lacks. OmegaConf rejects ``key=value`` for such a
    key, but ``+key=value`` (Hydra's own hint) adds it, and ``to_object`` drops it silently:
    the run would go on without the setting the user meant."""
    fields = {f.name: f for f in dataclasses.fields(schema)}
    for key in cfg:
        if key not in fields:
            near = difflib.get_close_matches(str(key), fields, n=1)
            hint = f" (did you mean {prefix}{near[0]}?)" if near else ""
            raise ConfigError(f"invalid config: unknown key {prefix}{key}{hint}; "
                              f"{schema.__name__} has: {', '.join(fields)}")
        sub = OmegaConf.get_type(cfg, key)
        if dataclasses.is_dataclass(sub) and isinstance(cfg[key], DictConfig):
            reject_unknown_keys(cfg[key], sub, f"{prefix}{key}.")
