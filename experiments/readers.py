"""Reading the pipeline's outputs back: run directories, parquet tables, a whole sweep.

The one reader that scripts, notebooks and the analysis figures share (docs/pipeline.md,
"Reading a sweep"; docs/design.md §7). It is part of the installed ``experiments`` package,
so it imports from any directory, not only the repository root::

    from experiments.readers import read_sweep, read_runs, finished_runs

    ep = read_sweep("outputs/run/paper")                    # every finished run's episodes
    st = read_runs(finished_runs(["outputs/run/tiny"]), "steps", columns=["episode", "step"])

Only finished runs (those with ``done.json``, written last) are read unless asked otherwise:
a run interrupted between its tables and its marker may hold tables of an unfinished
attempt. The tables' schemas are ``experiments.sinks.parquet_sink.SCHEMAS``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pandas as pd

from experiments.rundir import DONE
from experiments.sinks.parquet_sink import TABLES, read_sweep, sweep_files

__all__ = ["TABLES", "finished_runs", "read_done", "read_runs", "read_sweep", "run_config",
           "run_library", "sweep_files"]


def finished_runs(paths: Iterable[str | os.PathLike]) -> list[Path]:
    """Finished run directories: each path itself if it is one, else its finished subdirs
    (a sweep directory), in order, subdirectories sorted."""
    out: list[Path] = []
    for p in map(Path, paths):
        if (p / DONE).is_file():
            out.append(p)
        elif p.is_dir():
            out.extend(sorted(q.parent for q in p.glob(f"*/{DONE}")))
    return out


def read_runs(run_dirs: Iterable[str | os.PathLike], table: str = "episodes",
              columns: list[str] | None = None) -> pd.DataFrame:
    """Table ``table`` of the given run directories, concatenated (a run without it is
    skipped); ``columns``: only these (the ``steps`` tables are large). ``table`` is one of
    :data:`TABLES` or another run's table (the solver runs', :mod:`experiments.solver_runs`)."""
    files = [Path(d) / "tables" / f"{table}.parquet" for d in run_dirs]
    frames = [pd.read_parquet(f, columns=columns) for f in files if f.is_file()]
    if not frames:
        raise FileNotFoundError(f"none of {len(files)} runs has tables/{table}.parquet")
    return pd.concat(frames, ignore_index=True)


def read_done(run_dir: str | os.PathLike) -> dict[str, Any]:
    """A finished run's ``done.json`` (status, config hash, summary, output paths)."""
    path = Path(run_dir) / DONE
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir} is not a finished run (no {DONE})")
    return json.loads(path.read_text())


def run_config(run_dir: str | os.PathLike):
    """A run's validated config (:class:`experiments.config.RunConfig`) from its
    ``config.yaml``; a key added after the run was made (:data:`experiments.config.LATER_KEYS`)
    reads as the value such runs had, not today's default."""
    from omegaconf import OmegaConf

    from experiments.config import RunConfig, validate

    path = Path(run_dir) / "config.yaml"
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir} is not a run directory (no config.yaml)")
    from experiments.config import LATER_KEYS

    saved = OmegaConf.load(path)
    for (section, key), value in LATER_KEYS.items():  # a run made before the key existed
        if section in saved and key not in saved[section]:
            saved[section][key] = value
    return validate(OmegaConf.merge(OmegaConf.structured(RunConfig), saved))


def run_library(run_dir: str | os.PathLike, store: str | os.PathLike | None = None):
    """A finished run's library and its swimmer: ``library.npz`` if the run wrote one, else
    the library built again from the run's config through the trajectory store (``store``,
    default the run's ``runtime.store``): a study run that kept only its episodes table reads
    its trajectories back from the store; one that is missing there is computed again."""
    import dataclasses

    from experiments.config import run_swimmer
    from experiments.pipeline import LIBRARY_FILE, build
    from rhddp.library import TrajectoryLibrary

    read_done(run_dir)
    spec = run_config(run_dir)
    swimmer = run_swimmer(spec)
    path = Path(run_dir) / LIBRARY_FILE
    if path.is_file():
        return TrajectoryLibrary.load(path), swimmer
    if store is not None:
        spec = dataclasses.replace(spec, runtime=dataclasses.replace(spec.runtime,
                                                                      store=str(store)))
    return build(spec, swimmer)[0], swimmer
