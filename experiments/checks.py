"""The entry points' front door: checks of the command line that run before Hydra creates
anything, and :func:`start`, which runs them and then the Hydra ``main``.

:func:`check_command_line`: an override whose first key is neither a config group nor a key
of the schema (``solvr=derivatives``) gets Hydra's hint "To append to your config use
+solvr=..." - and ``+solvr=...`` would then be dropped without a word. This check names the
groups and keys that exist instead; the entry points call it before ``hydra.main``. Then
(outside sweeps) :func:`composition_error` composes the config once, so that Hydra's own
composition errors (an unknown option ``solver=derivativs``, a value of the wrong type or
outside an enum) are one line too. Each failure exits with status 1 and one line on stderr.

The check of a library file an entry point reads is :mod:`experiments.library_file`. No
library module imports this one: it imports the schemas it checks against (in :func:`start`).
"""

from __future__ import annotations

import dataclasses
import difflib
import sys
from pathlib import Path
from typing import Any

from omegaconf import OmegaConf

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"


# ---------------------------------------------------------------------- command line
def config_groups(config_name: str) -> list[str]:
    """The config groups the defaults list of ``conf/<config_name>.yaml`` selects, in order."""
    groups = []
    for entry in OmegaConf.load(CONF_DIR / f"{config_name}.yaml").get("defaults", []):
        if isinstance(entry, dict | type(OmegaConf.create({}))):
            for key in entry:
                group = str(key).removeprefix("override ").strip().lstrip("/")
                if group and not group.startswith("hydra"):
                    groups.append(group)
    return groups


def unknown_override(override: str, schema: type, groups: list[str]) -> str | None:
    """Why ``override`` names nothing that exists (None if it does, or if Hydra should judge
    it: a ``hydra`` key, a package ``@``, a syntax error)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    try:
        (ov,) = OverridesParser.create().parse_overrides([override])
    except HydraException:
        return None
    key = ov.key_or_group
    if ov.package is not None or key.split("/")[0].split(".")[0] == "hydra":
        return None
    path = key.replace("/", ".").split(".")
    fields = [f.name for f in dataclasses.fields(schema)]
    head = path[0]
    if head not in fields and head not in groups:
        near = difflib.get_close_matches(head, [*groups, *fields], n=1)
        hint = f" (did you mean '{near[0]}'?)" if near else ""
        others = [f for f in fields if f not in groups]
        return (f"Could not override '{key}': unknown config group or key '{head}'{hint}; "
                f"groups: {', '.join(groups)}; other top-level keys: {', '.join(others)}")
    node, where = _dataclass_of(_field(schema, head)), head
    for name in path[1:]:  # a dotted key: every part must be a field
        if node is None:
            return None  # below a leaf, or a group that is no field: Hydra judges it
        names = [f.name for f in dataclasses.fields(node)]
        if name not in names:
            near = difflib.get_close_matches(name, names, n=1)
            hint = f" (did you mean '{where}.{near[0]}'?)" if near else ""
            return (f"Could not override '{key}': '{where}' has no key '{name}'{hint}; its "
                    f"keys: {', '.join(names)}")
        node, where = _dataclass_of(_field(node, name)), f"{where}.{name}"
    return None


def _field(schema: type, name: str) -> dataclasses.Field | None:
    return {f.name: f for f in dataclasses.fields(schema)}.get(name)


def _dataclass_of(f: dataclasses.Field | None) -> type | None:
    if f is None:
        return None
    if f.default_factory is not dataclasses.MISSING:  # the nested groups are default factories
        t = type(f.default_factory())
        return t if dataclasses.is_dataclass(t) else None
    return None


def check_command_line(schema: type, config_name: str, argv: list[str] | None = None) -> None:
    """Exit with one line (status 1) if an override of ``argv`` (default ``sys.argv[1:]``)
    names no config group and no key of ``schema``; else return and let Hydra go on."""
    from hydra._internal.utils import get_args_parser

    argv = sys.argv[1:] if argv is None else argv
    try:
        overrides = get_args_parser().parse_known_args(argv)[0].overrides
    except SystemExit:  # --help, a bad flag: Hydra reports it
        return
    groups = config_groups(config_name)
    for override in overrides:
        message = unknown_override(override, schema, groups)
        if message:
            raise SystemExit(f"error: {message}")
    if not ({"-m", "--multirun"} & set(argv)):  # a sweep's jobs: its callback checks each
        message = composition_error(config_name, overrides)
        if message:
            raise SystemExit(f"error: {message}")


def start(main: Any, config_name: str = "config") -> None:
    """An entry point's ``__main__``: :func:`check_command_line` against the schema of
    ``conf/<config_name>.yaml``, then the Hydra ``main``."""
    if config_name == "interact":
        from experiments.interact.config import InteractConfig as Schema
    else:
        from experiments.config import RunConfig as Schema
    check_command_line(Schema, config_name)  # a typo: name what exists
    main()


def composition_error(config_name: str, overrides: list[str]) -> str | None:
    """Hydra's own composition error for ``overrides`` (an unknown option of a group, a
    value of the wrong type or not in an enum), as one line; None when they compose (or
    include a sweep, which only the sweep's launch can expand)."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    try:
        parsed = OverridesParser.create().parse_overrides(list(overrides))
    except HydraException:
        return None  # a syntax error: Hydra reports it in its own words
    if any(o.is_sweep_override() for o in parsed):
        return None
    if GlobalHydra.instance().is_initialized():  # e.g. called inside a Hydra app
        return None
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            compose(config_name, overrides=list(overrides), return_hydra_config=True)
    except Exception as exc:  # the message Hydra would print over several lines
        text = str(exc).split("Config search path")[0]
        cause = exc.__cause__
        if cause is not None:  # OmegaConf's reason: the value and the expected type
            text += ": " + str(cause).split("full_key:")[0]
        return " ".join(text.split()) or type(exc).__name__
    return None
