"""Hydra callback of the pipeline: validate every job before any work, summarize a sweep.

Registered in ``conf/config.yaml`` under ``hydra.callbacks``. It runs in the launching
process:

- ``on_run_start``: validates the run's config (:func:`experiments.config.validate`) before
  Hydra creates the run directory, so a bad value leaves nothing behind.
- ``on_multirun_start``: expands the sweep the way Hydra's basic sweeper does (the sweep
  preset's ``hydra.sweeper.params`` plus the command line), composes and validates every
  job, and only then lets the sweep start; it also keeps an earlier ``multirun.yaml`` of the
  same sweep directory (``.sweeps/multirun-<time>.yaml``) before Hydra rewrites it.
- ``on_multirun_end``: logs how many runs finished, were skipped as already finished, or
  failed (each failed run has an ``error.txt``).
"""

from __future__ import annotations

import contextlib
import logging
import time
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from experiments.config import ConfigError, task_part, validate
from experiments.rundir import DONE, ERROR

log = logging.getLogger(__name__)


def sweep_jobs(config: DictConfig) -> list[list[str]] | None:
    """The jobs' override lists of a multirun with the basic sweeper (None for others)."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.overrides_parser import OverridesParser

    target = str(config.hydra.sweeper.get("_target_", ""))
    if not target.endswith("BasicSweeper"):
        return None
    params = config.hydra.sweeper.get("params") or {}
    args = [f"{k}={v}" for k, v in params.items()]
    args += list(OmegaConf.to_container(config.hydra.overrides.task, resolve=False))
    loader = GlobalHydra.instance().hydra.config_loader
    overrides = OverridesParser.create(config_loader=loader).parse_overrides(args)
    return [job for batch in BasicSweeper.split_arguments(overrides, None) for job in batch]


def job_config(master: DictConfig, job: list[str]) -> DictConfig | None:
    """A job's task config from the multirun's master config, cheaply.

    When every override of the job that the master lacks sets a leaf value (``key=value``),
    those are applied to a copy, as Hydra applies command-line values last (a composition
    costs ~0.1 s, this ~1 ms). None if the job needs a full composition: a config-group
    choice such as ``library=paper``, or ``+key``/``~key``.
    """
    from hydra.core.override_parser.overrides_parser import OverridesParser

    cfg = task_part(master)
    applied = set(master.hydra.overrides.task)  # the master config has these already
    for ov in OverridesParser.create().parse_overrides([o for o in job if o not in applied]):
        if ov.key_or_group.startswith("hydra") or not ov.is_force_add() and (
                ov.is_add() or ov.is_delete()) or ov.package is not None:
            return None
        key = ov.key_or_group
        node = OmegaConf.select(cfg, key, default=_MISSING, throw_on_missing=False)
        if node is _MISSING or isinstance(node, DictConfig):
            return None
        OmegaConf.update(cfg, key, ov.value(), merge=False)
    return cfg


_MISSING = object()


class PipelineCallback(Callback):
    # Hydra turns an exception raised by a callback into a warning and goes on; SystemExit
    # is not an Exception, so it ends the command (exit status 1, the message on stderr).
    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        try:
            validate(config, job=config.hydra.job.name)
        except ConfigError as exc:
            raise SystemExit(f"error: {exc}") from None

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        from hydra.core.global_hydra import GlobalHydra

        jobs = sweep_jobs(config)
        if jobs is None:
            log.warning("sweeper %s: jobs are validated when they start",
                        config.hydra.sweeper.get("_target_"))
        else:
            loader = GlobalHydra.instance().hydra.config_loader
            tic = time.perf_counter()
            for job in jobs:
                try:
                    cfg = None
                    with contextlib.suppress(Exception):  # anything odd: compose it
                        cfg = job_config(config, list(job))
                    if cfg is None:
                        cfg = loader.load_sweep_config(config, list(job))
                    validate(cfg, job=config.hydra.job.name)
                except ConfigError as exc:
                    raise SystemExit(f"error: sweep job [{' '.join(job)}]: {exc}; no job was "
                                     "started") from None
            log.info("validated the configs of %d jobs in %.1f s", len(jobs),
                     time.perf_counter() - tic)
        sweep_dir = Path(str(config.hydra.sweep.dir))
        old = sweep_dir / "multirun.yaml"
        if old.is_file():
            keep = sweep_dir / ".sweeps" / f"multirun-{time.strftime('%Y%m%d-%H%M%S')}.yaml"
            keep.parent.mkdir(exist_ok=True)
            old.replace(keep)

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        sweep_dir = Path(str(config.hydra.sweep.dir))
        runs = [p for p in sorted(sweep_dir.iterdir()) if p.is_dir() and not
                p.name.startswith(".")] if sweep_dir.is_dir() else []
        done = [p for p in runs if (p / DONE).is_file()]
        failed = [p for p in runs if (p / ERROR).is_file() and not (p / DONE).is_file()]
        log.info("sweep %s: %d runs finished, %d failed", sweep_dir, len(done), len(failed))
        for p in failed:
            log.warning("failed run: %s (see %s)", p.name, p / ERROR)
        log.info("read the sweep with experiments.sinks.parquet_sink.read_sweep(%r)",
                 str(sweep_dir))
