"""The check of a library file an entry point will read, before it reads it.

:func:`check_library_file`: a missing, non-zip, truncated, corrupt or mismatched library
``.npz`` is one line naming the file and what is wrong (a :class:`experiments.schema.ConfigError`).
``experiments.evaluate`` runs it in its Hydra callback (:func:`experiments.config.validate` with
``files=True``) and ``experiments.interact`` in its own, both before the run directory exists.

It takes validated config groups, so it depends on the schema machinery only
(:mod:`experiments.schema`), not on the groups of :mod:`experiments.config`, which call it.
"""

from __future__ import annotations

import dataclasses
import zipfile
from pathlib import Path
from typing import Any

from experiments.schema import ConfigError, to_library


def check_library_file(path: str | Path, swimmer: Any, reward: Any, *, key: str) -> None:
    """ConfigError (one line naming the file) unless ``path`` is a library built for the
    validated ``swimmer`` and ``reward`` groups. Reads the whole file (imports torch).

    key: the config key that named the file (``evaluate.library_file``, ``library.file``).
    """
    p = Path(path)
    if not p.exists():
        raise ConfigError(f"invalid {key}: no library file at {p}")
    if not p.is_file():
        raise ConfigError(f"invalid {key}: {p} is not a file")
    if not zipfile.is_zipfile(p):
        # before numpy, which takes any other file for a pickle and advises allow_pickle
        what = "an empty file" if p.stat().st_size == 0 else "not an .npz (zip) archive"
        # a zip file cut short loses its directory (at the end): a truncated library too
        raise ConfigError(f"invalid {key}: {p} is not a library file: {what}, or one cut "
                          "short")
    from rhddp.library import TrajectoryLibrary
    from rhddp.swimmer import Swimmer
    from rhddp.swimmer.system import swimmer_metadata

    # the swimmer of the group, as experiments.config.make_swimmer builds it
    plant = Swimmer(**dataclasses.asdict(to_library(swimmer)))
    expect = swimmer_metadata(plant, cx=reward.cx, cu=reward.cu)
    try:
        TrajectoryLibrary.load(p, expect=expect)
    except Exception as exc:  # anything the loader rejects, in its words
        lines = str(exc).strip().splitlines() or [type(exc).__name__]
        message = lines[0]
        if str(p) not in message:
            message = f"library file {p}: {message}"
        raise ConfigError(f"invalid {key}: {message}") from exc
