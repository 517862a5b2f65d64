"""Hydra callback of the pipeline: validate every job before any work, lock, summarize a sweep.

Registered in ``conf/config.yaml`` under ``hydra.callbacks``. It runs in the launching
process:

- ``on_run_start``: validates the run's config (:func:`experiments.config.validate`) before
  Hydra creates the run directory, so a bad value leaves nothing behind; then takes the run
  directory's lock (:func:`experiments.rundir.acquire`) before Hydra writes into it, so a
  second invocation of the same run stops here with one line naming the holder.
- ``on_multirun_start``: expands the sweep the way Hydra's basic sweeper does (the sweep
  preset's ``hydra.sweeper.params`` plus the command line), composes and validates every
  job, and only then creates the sweep directory, takes its lock (``.multirun.lock``: no two
  sweeps write one directory at a time) and keeps an earlier ``multirun.yaml``
  (``.sweeps/multirun-<time>.yaml``) before Hydra rewrites it. A job that fails to compose or
  validate ends the command with one line and exit status 1, with nothing written.
  With ``hydra/launcher=slurm`` it first lets submitit learn job states from ``squeue`` on a
  cluster without accounting (:mod:`experiments.slurm`).
- ``on_multirun_end``: logs how many of the sweep's own jobs (its job list, not whatever
  else sits in the sweep directory) finished (and how many of those had finished before),
  failed (each has an ``error.txt``), are held by another process, or did not finish.
"""

from __future__ import annotations

import contextlib
import logging
import time
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from experiments import rundir
from experiments.config import ConfigError, run_key, task_part, validate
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

    applied = set(master.hydra.overrides.task)  # the master config has these already
    ovs = OverridesParser.create().parse_overrides([o for o in job if o not in applied])
    for ov in ovs:  # read in the master itself: none of these keys is under hydra
        if ov.key_or_group.startswith("hydra") or not ov.is_force_add() and (
                ov.is_add() or ov.is_delete()) or ov.package is not None:
            return None
        node = OmegaConf.select(master, ov.key_or_group, default=_MISSING,
                                throw_on_missing=False)
        if node is _MISSING or isinstance(node, DictConfig):
            return None
    cfg = task_part(master)  # a copy (the one per job): the job's values go into it
    for ov in ovs:
        OmegaConf.update(cfg, ov.key_or_group, ov.value(), merge=False)
    return cfg


_MISSING = object()


def _by_group_choice(master: DictConfig, job: list[str], loader, bases: dict) -> DictConfig:
    """A job's config, composed once per distinct set of its config-group choices
    (``limits=torque``; ``bases`` caches them) and its leaf values applied to a copy as
    :func:`job_config` applies them; a full composition when a leaf cannot be applied so."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parsed = OverridesParser.create().parse_overrides(job)
    groups = tuple(o for o, p in zip(job, parsed, strict=True)
                   if OmegaConf.select(master, p.key_or_group, default=_MISSING,
                                       throw_on_missing=False) is _MISSING
                   or p.is_add() or p.is_delete() or p.package is not None
                   or p.key_or_group.startswith("hydra"))
    if groups not in bases:
        bases[groups] = loader.load_sweep_config(master, list(groups))
    base = bases[groups]
    cfg = None
    with contextlib.suppress(Exception):
        cfg = job_config(base, [o for o in job if o not in groups])
    return cfg if cfg is not None else loader.load_sweep_config(master, job)

#: hydra.sweep.subdir of conf/config.yaml: a job's run directory is its run key
SUBDIR = "${rhddp_run_key:${hydra.job.override_dirname}}"


def job_dir_name(master: DictConfig, job: list[str], cfg: DictConfig) -> str | None:
    """The run directory name Hydra gives the job with config ``cfg`` (None: another subdir
    than :data:`SUBDIR`)."""
    from hydra._internal.config_loader_impl import get_overrides_dirname
    from hydra.core.override_parser.overrides_parser import OverridesParser

    if OmegaConf.to_container(master.hydra.sweep, resolve=False).get("subdir") != SUBDIR:
        return None
    od = master.hydra.job.config.override_dirname
    name = get_overrides_dirname(OverridesParser.create().parse_overrides(list(job)),
                                 exclude_keys=list(od.exclude_keys), item_sep=od.item_sep,
                                 kv_sep=od.kv_sep)
    return run_key(name, cfg)


def one_line(exc: BaseException) -> str:
    """An exception and its causes as one line (Hydra's composition errors span several)."""
    parts, e = [], exc
    while e is not None:
        first = str(e).strip().splitlines()
        if first and first[0] not in parts:
            parts.append(first[0])
        e = e.__cause__
    return ": ".join(parts) or type(exc).__name__


#: The jobs (override tuples) whose configs :meth:`PipelineCallback.on_multirun_start` has
#: composed and validated in this process.
_VALIDATED: set[tuple[str, ...]] = set()


def _skip_hydra_recomposition() -> None:
    """Let Hydra's basic sweeper skip its own check of the jobs the callback has validated.

    Before launching, ``BasicSweeper.sweep`` composes every job once more
    (``validate_batch_is_legal``: does each compose?), ~0.2 s a job in the launching process
    while the workers wait (docs/performance.md, "The study's sweeps"). The callback has
    composed and validated each of them already, so the check keeps only the jobs it has not
    seen (none of a basic sweep's; any other job is still composed, as Hydra does)."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper

    if getattr(BasicSweeper.validate_batch_is_legal, "_rhddp", False):
        return
    hydra_check = BasicSweeper.validate_batch_is_legal

    def validate_batch_is_legal(self, batch):
        rest = [job for job in batch if tuple(job) not in _VALIDATED]
        if rest:
            hydra_check(self, rest)

    validate_batch_is_legal._rhddp = True
    BasicSweeper.validate_batch_is_legal = validate_batch_is_legal


class PipelineCallback(Callback):
    # Hydra turns an exception raised by a callback into a warning and goes on; SystemExit
    # is not an Exception, so it ends the command (exit status 1, the message on stderr).
    def __init__(self) -> None:
        self._lock: rundir.DirLock | None = None
        self._jobs: list[Path] | None = None  # the sweep's run directories
        self._started = 0.0

    def __getstate__(self) -> dict[str, Any]:
        # A process-pool launcher (joblib) pickles the callbacks along with each job; the
        # sweep's lock stays with the launching process, which alone releases it.
        return {**self.__dict__, "_lock": None}

    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        try:
            validate(config, job=config.hydra.job.name, files=True)  # the library file too
            self._lock = rundir.acquire(Path(str(config.hydra.run.dir)),
                                        wait=rundir.wait_for_lock(config))
        except (ConfigError, rundir.LockBusyError) as exc:
            raise SystemExit(f"error: {exc}") from None

    def on_run_end(self, config: DictConfig, **kwargs: Any) -> None:
        if self._lock is not None:
            self._lock.release()
            self._lock = None

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        from hydra.core.global_hydra import GlobalHydra

        self._started = time.time()
        if "SlurmLauncher" in str(config.hydra.launcher.get("_target_", "")):
            from experiments.slurm import use_squeue_fallback

            use_squeue_fallback()  # job states without SLURM accounting (experiments/slurm.py)
        sweep_dir = Path(str(config.hydra.sweep.dir))
        jobs = sweep_jobs(config)
        if jobs is None:
            log.warning("sweeper %s: jobs are validated when they start",
                        config.hydra.sweeper.get("_target_"))
        else:
            loader = GlobalHydra.instance().hydra.config_loader
            tic = time.perf_counter()
            names: list[str | None] = []
            bases: dict[tuple[str, ...], DictConfig] = {}  # composed per group choice
            for job in jobs:
                try:
                    cfg = None
                    with contextlib.suppress(Exception):  # anything odd: compose it
                        cfg = job_config(config, list(job))
                    if cfg is None:
                        cfg = _by_group_choice(config, list(job), loader, bases)
                    validate(cfg, job=config.hydra.job.name)
                    names.append(job_dir_name(config, list(job), cfg))
                except Exception as exc:  # a composition error too, not only ConfigError
                    raise SystemExit(f"error: sweep job [{' '.join(job)}]: {one_line(exc)}; "
                                     "no job was started, nothing was written") from None
            if None not in names:
                self._jobs = [sweep_dir / n for n in dict.fromkeys(names)]
            _VALIDATED.update(tuple(job) for job in jobs)
            _skip_hydra_recomposition()
            log.info("validated the configs of %d jobs in %.1f s", len(jobs),
                     time.perf_counter() - tic)
        try:
            self._lock = rundir.acquire(sweep_dir, name=rundir.SWEEP_LOCK, what="sweep directory",
                                        wait=rundir.wait_for_lock(config))
        except rundir.LockBusyError as exc:
            raise SystemExit(f"error: {exc}") from None
        old = sweep_dir / "multirun.yaml"
        if old.is_file():
            keep = sweep_dir / ".sweeps" / f"multirun-{time.strftime('%Y%m%d-%H%M%S')}.yaml"
            keep.parent.mkdir(exist_ok=True)
            old.replace(keep)

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        sweep_dir = Path(str(config.hydra.sweep.dir))
        runs, of = self._jobs, "jobs"
        if runs is None:  # another sweeper or subdir: count what the directory holds
            runs = [p for p in sorted(sweep_dir.iterdir()) if p.is_dir() and not
                    p.name.startswith(".")] if sweep_dir.is_dir() else []
            of = "run directories (its jobs are unknown)"
        done = [p for p in runs if (p / DONE).is_file()]
        before = [p for p in done if (p / DONE).stat().st_mtime < self._started]
        failed = [p for p in runs if (p / ERROR).is_file() and p not in done]
        rest = [p for p in runs if p not in done and p not in failed]
        held = {p: h for p in rest if (h := rundir.busy(p)) is not None}
        log.info("sweep %s: %d %s: %d runs finished, %d failed%s%s%s", sweep_dir, len(runs), of,
                 len(done), len(failed),
                 f" ({len(before)} had finished before and were skipped)" if before else "",
                 f", {len(held)} in use by another process" if held else "",
                 f", {len(rest) - len(held)} unfinished" if len(rest) > len(held) else "")
        for p in failed:
            log.warning("failed run: %s (see %s)", p.name, p / ERROR)
        for p, h in held.items():
            log.warning("run %s is in use by %s", p.name, rundir.describe_holder(h))
        log.info("read the sweep with experiments.sinks.parquet_sink.read_sweep(%r)",
                 str(sweep_dir))
        if self._lock is not None:
            self._lock.release()
            self._lock = None
