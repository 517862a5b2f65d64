"""Parquet tables of a run, and reading a whole sweep as one dataset.

Layout: ``<run_dir>/tables/<table>.parquet``, one file per table and run, written atomically
(temporary file beside it, then rename). Every row starts with the run's config columns, so
a sweep's files concatenate into one tidy dataset:

>>> read_sweep("outputs/run/paper")                        # finished runs only   # doctest: +SKIP
>>> pd.read_parquet(sorted(Path(d).glob("*/tables/episodes.parquet")))            # doctest: +SKIP

Schemas (pyarrow types; ``list`` is ``list<double>``; per-link lengths vary with the link
count ``d``: torques ``m = d − 1``, angular velocities ``d``, states ``n = 4 + 2d``, internal
states ``nz = 2d + 3``):

config columns (every table):
    run_id string, experiment string, config_hash string, n_links int64, horizon int64,
    library_size int64 (trajectories in the library), seed int64, q_model string,
    targets string (fixed | jumps | moving), torque_limit double,
    angular_velocity_limit double (NaN: no limit)

``episodes`` (one row per closed-loop episode):
    episode int64, steps int64, start_distance double, final_distance double (m, nose to
    target), final_speed double (m/s, CoM), time_to_target double (s from the last target
    change until the nose is within ``reach_radius``; NaN if never), total_reward double,
    diverged bool, diverged_step int64 (−1: never), diverged_time double (s; NaN),
    reason string ("" or why it was stopped), library_points int64

``steps`` (one row per episode and control step ``t = 0 … T−1``; the state is the one the
action was computed from):
    episode int64, step int64, time double (s), alive bool, reward double, value double
    (the nearest library point's quadratic value model at the state), nn_index int64,
    nn_trajectory int64 (−1 when not alive), distance double, nose_x, nose_y, target_x,
    target_y, com_x, com_y, heading, speed double, torque list (m), angular_velocity list
    (d), state list (n), internal list (nz)

``receding`` (the library's receding-horizon trajectories, one row per trajectory and step):
    trajectory int64, step int64, time double, reward double, V0 double, sweeps int64,
    status string (DDP status name), target_x, target_y, nose_x, nose_y double,
    torque list (m), angular_velocity list (d), state list (n), internal list (nz)

``plans`` (finite-horizon plans kept at ``receding.plan_steps``; empty without them):
    trajectory int64, plan_step int64, k int64 (0 … N), time double (s, from the start of the
    receding run), state list (n, placed at the plant's pose), internal list (nz),
    angular_velocity list (d)
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from experiments.rundir import DONE, atomic_path

TABLES = ("episodes", "steps", "receding", "plans")

F64, I64, STR, BOOL = pa.float64(), pa.int64(), pa.string(), pa.bool_()
LIST = pa.list_(pa.float64())

CONFIG_SCHEMA = pa.schema([
    ("run_id", STR), ("experiment", STR), ("config_hash", STR), ("n_links", I64),
    ("horizon", I64), ("library_size", I64), ("seed", I64), ("q_model", STR),
    ("targets", STR), ("torque_limit", F64), ("angular_velocity_limit", F64),
    ("library_seed", I64), ("library_base", STR), ("metric", STR), ("substeps", I64),
    ("target_weight", F64),
])


def _schema(*fields: tuple[str, pa.DataType]) -> pa.Schema:
    return pa.schema(list(CONFIG_SCHEMA) + [pa.field(n, t) for n, t in fields])


_XY = [(k, F64) for k in ("target_x", "target_y", "nose_x", "nose_y")]
SCHEMAS: dict[str, pa.Schema] = {
    "episodes": _schema(
        ("episode", I64), ("steps", I64), ("start_distance", F64), ("final_distance", F64),
        ("final_speed", F64), ("time_to_target", F64), ("total_reward", F64),
        ("diverged", BOOL), ("diverged_step", I64), ("diverged_time", F64), ("reason", STR),
        ("library_points", I64), ("blow_up", BOOL), ("blow_up_reason", STR),
    ),
    "steps": _schema(
        ("episode", I64), ("step", I64), ("time", F64), ("alive", BOOL), ("reward", F64),
        ("value", F64), ("nn_index", I64), ("nn_trajectory", I64), ("distance", F64),
        ("nose_x", F64), ("nose_y", F64), ("target_x", F64), ("target_y", F64),
        ("com_x", F64), ("com_y", F64), ("heading", F64), ("speed", F64), ("torque", LIST),
        ("angular_velocity", LIST), ("state", LIST), ("internal", LIST),
    ),
    "receding": _schema(
        ("trajectory", I64), ("step", I64), ("time", F64), ("reward", F64), ("V0", F64),
        ("sweeps", I64), ("status", STR), *_XY, ("torque", LIST), ("angular_velocity", LIST),
        ("state", LIST), ("internal", LIST),
    ),
    "plans": _schema(
        ("trajectory", I64), ("plan_step", I64), ("k", I64), ("time", F64), ("state", LIST),
        ("internal", LIST), ("angular_velocity", LIST),
    ),
}


def _column(values: Any, typ: pa.DataType, rows: int) -> pa.Array:
    if pa.types.is_list(typ):
        a = np.asarray(values, dtype=np.float64)
        a = a.reshape(rows, -1) if rows else a.reshape(0, 0)
        offsets = np.arange(rows + 1, dtype=np.int32) * a.shape[1]
        return pa.ListArray.from_arrays(pa.array(offsets), pa.array(a.reshape(-1)))
    if np.isscalar(values) or values is None:
        values = [values] * rows
    if pa.types.is_string(typ):
        return pa.array([str(v) for v in values], type=typ)
    arr = np.asarray(values)
    if arr.shape != (rows,):
        raise ValueError(f"column of shape {arr.shape}, expected ({rows},)")
    if pa.types.is_floating(typ):
        arr = arr.astype(np.float64)
    return pa.array(arr, type=typ)


def make_table(name: str, config: Mapping[str, Any], columns: Mapping[str, Any]) -> pa.Table:
    """Table ``name`` from the run's config values and per-row columns (arrays of ``rows``).

    ``config`` holds one value per :data:`CONFIG_SCHEMA` field (broadcast to every row; None
    becomes NaN); list columns take ``(rows, k)`` arrays.
    """
    schema = SCHEMAS[name]
    missing = [f.name for f in schema if f.name not in config and f.name not in columns]
    extra = [k for k in columns if k not in schema.names]
    if missing or extra:
        raise ValueError(f"table {name}: missing columns {missing}, unknown columns {extra}")
    rows = len(next(iter(columns.values()))) if columns else 0
    arrays = []
    for f in schema:
        if f.name in columns:
            arrays.append(_column(columns[f.name], f.type, rows))
        else:
            v = config[f.name]
            arrays.append(_column(np.nan if v is None and pa.types.is_floating(f.type) else v,
                                  f.type, rows))
    return pa.Table.from_arrays(arrays, schema=schema)


def table_path(run_dir: str | os.PathLike, name: str) -> Path:
    return Path(run_dir) / "tables" / f"{name}.parquet"


def write_table(run_dir: str | os.PathLike, name: str, table: pa.Table) -> Path:
    """Write ``table`` to ``<run_dir>/tables/<name>.parquet`` atomically."""
    if table.schema != SCHEMAS[name]:
        raise ValueError(f"table {name} does not have the documented schema")
    path = table_path(run_dir, name)
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
    return path


def sweep_files(sweep_dir: str | os.PathLike, name: str = "episodes", *,
                finished_only: bool = True) -> list[Path]:
    """The table files of the runs under ``sweep_dir`` (one level down), sorted."""
    if name not in TABLES:
        raise ValueError(f"unknown table {name!r}; tables are {TABLES}")
    files = sorted(Path(sweep_dir).glob(f"*/tables/{name}.parquet"))
    if finished_only:
        files = [f for f in files if (f.parent.parent / DONE).is_file()]
    return files


def read_sweep(sweep_dir: str | os.PathLike, name: str = "episodes", *,
               finished_only: bool = True) -> pd.DataFrame:
    """One DataFrame of table ``name`` over every (finished) run of a sweep directory."""
    files = sweep_files(sweep_dir, name, finished_only=finished_only)
    if not files:
        raise FileNotFoundError(f"no {'finished ' if finished_only else ''}run under "
                                f"{sweep_dir} has tables/{name}.parquet")
    return pd.read_parquet([str(f) for f in files])
