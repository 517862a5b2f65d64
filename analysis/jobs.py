"""Run the pipeline's entry points in this process, in the run directories Hydra would use.

``run_job("run", ["experiment=fig1"], out_dir="outputs")`` composes ``conf/config.yaml`` with
the overrides through Hydra's compose API, and calls :func:`experiments.run.run` (or
``build_library`` / ``evaluate`` / ``solver_runs``) on it with the output directory
``<out_dir>/<entry point>/<name>/<run key>``, the same one ``python -m experiments.run
experiment=fig1`` would use (:func:`experiments.config.run_key` of the overrides that name a
run). A finished run there is reused (the pipeline's completion marker); torch, numba and
their JIT warm-up are paid once for all the runs.
"""

from __future__ import annotations

import importlib
import logging
from collections.abc import Sequence
from pathlib import Path

from hydra import compose, initialize_config_dir
from omegaconf import DictConfig, OmegaConf

from analysis.common import REPO

CONF = REPO / "conf"
ENTRIES = ("run", "build_library", "evaluate", "solver_runs")

log = logging.getLogger(__name__)


def compose_config(entry: str, overrides: Sequence[str]) -> DictConfig:
    """The composed config of ``python -m experiments.<entry> <overrides>`` (with ``hydra``)."""
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF), job_name=entry):
        return compose("config", overrides=list(overrides), return_hydra_config=True)


def override_dirname(cfg: DictConfig, overrides: Sequence[str]) -> str:
    """Hydra's ``hydra.job.override_dirname``: the sorted overrides minus the excluded keys."""
    conf = cfg.hydra.job.config.override_dirname
    exclude = set(conf.exclude_keys)
    lines = sorted(o for o in overrides if o.split("=", 1)[0].lstrip("+~") not in exclude)
    return conf.item_sep.join(lines).replace("=", conf.kv_sep)


def run_dir(entry: str, overrides: Sequence[str]) -> tuple[Path, DictConfig]:
    """Where ``experiments.<entry>`` puts this run, and its task config (no ``hydra`` node)."""
    from experiments.config import run_key, task_part

    cfg = compose_config(entry, overrides)
    task = task_part(cfg)
    out = Path(str(task.out_dir))
    if not out.is_absolute():
        out = REPO / out
    return out / entry / str(task.name) / run_key(override_dirname(cfg, overrides), task), task


def run_job(entry: str, overrides: Sequence[str]) -> Path:
    """Run (or reuse) one pipeline run; returns its directory."""
    if entry not in ENTRIES:
        raise ValueError(f"entry must be one of {ENTRIES}, got {entry!r}")
    path, task = run_dir(entry, overrides)
    module = importlib.import_module(f"experiments.{entry}")
    summary = module.run(task, output_dir=path)
    if summary.get("status") != "done":
        raise RuntimeError(f"{entry} {' '.join(overrides)} failed: {summary.get('error')}")
    log.info("%s %s: %s (%s)", entry, " ".join(overrides), path,
             "reused" if summary.get("skipped") else f"{summary.get('wall_time_s', 0):.0f} s")
    return path


def describe(task: DictConfig) -> str:
    return OmegaConf.to_yaml(task)
