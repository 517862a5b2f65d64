"""The main job: build a trajectory library, evaluate it in closed loop, record everything.

    python -m experiments.run                  # the embedded defaults: 3 links, 6 trajectories
    python -m experiments.run experiment=tiny  # a few seconds
    python -m experiments.run -m swimmer.n_links=3,4 library.size=1,6 hydra/launcher=joblib

Writes into its run directory (printed at the end): ``library.npz``, ``recording.rrd``,
``tables/{receding,plans,episodes,steps}.parquet``, ``config.yaml``, ``done.json``.
See docs/pipeline.md.
"""

from __future__ import annotations

import logging
import os
from typing import Any

import hydra
from omegaconf import DictConfig

from experiments import rundir
from experiments.config import run_swimmer, validate

log = logging.getLogger(__name__)


def run(cfg: DictConfig, output_dir: str | os.PathLike | None = None) -> dict[str, Any]:
    """Build, evaluate and record one run (skipped if its directory holds a finished run).

    output_dir: where to write (default: Hydra's run directory).
    """
    return run_job(cfg, output_dir, None, _work)


def run_job(cfg: DictConfig, output_dir, job: str | None, work) -> dict[str, Any]:
    """Validate ``cfg`` (before any work), then ``work(cfg, spec, ctx)`` guarded by the run
    directory's completion marker, and report the outputs. Shared by the three entry points."""
    spec = validate(cfg) if job is None else validate(cfg, job=job)
    ctx = rundir.context(cfg, output_dir)
    summary = rundir.guarded(ctx, lambda: work(cfg, spec, ctx))
    report(ctx, summary)
    return summary


def _work(cfg: DictConfig, spec, ctx: rundir.RunContext, evaluate: bool = True) -> dict[str, Any]:
    """Build a library and, with ``evaluate``, evaluate it in closed loop; write and record."""
    from experiments import pipeline as pl

    pl.set_threads(spec.runtime.threads)
    pl.save_config(cfg, ctx)
    swimmer = run_swimmer(spec)
    if spec.online is not None:
        return _online(spec, ctx, swimmer)
    lib, res = pl.build(spec, swimmer)
    config = pl.config_columns(spec, ctx, horizon=spec.receding.horizon,
                               library_size=spec.library.size,
                               q_model=spec.solver.q_model.value)
    paths = pl.write_build(ctx, config, spec, swimmer, lib, res)
    ev, ev_summary = None, {}
    plant = pl.episode_plant(spec, swimmer)
    if evaluate:
        ev = pl.evaluate(spec, plant, lib)
        paths |= pl.write_evaluation(ctx, config, spec, plant, lib, ev)
        ev_summary = pl.evaluation_summary(spec, ev)
    if spec.runtime.record:
        # the library's trajectories go with its table (outputs: receding)
        paths["recording"] = pl.write_recording(
            ctx, spec, plant, res=res if "receding" in spec.outputs else None, lib=lib, ev=ev)
    return {**pl.build_summary(lib, res, swimmer), **ev_summary,
            "outputs": {k: str(p.relative_to(ctx.dir)) for k, p in paths.items()}}


def _online(spec, ctx: rundir.RunContext, swimmer) -> dict[str, Any]:
    """An ``online`` run: its episodes under online receding-horizon DDP, no library."""
    from experiments import pipeline as pl

    config = pl.config_columns(spec, ctx, horizon=spec.receding.horizon, library_size=0,
                               q_model=spec.solver.q_model.value)
    plant = pl.episode_plant(spec, swimmer)
    ev = pl.evaluate(spec, plant, None)
    paths = pl.write_evaluation(ctx, config, spec, plant, None, ev)
    if spec.runtime.record:
        paths["recording"] = pl.write_recording(ctx, spec, plant, ev=ev)
    return {**pl.evaluation_summary(spec, ev), "controller": "online",
            "first_episode": int(ev.episode[0]),
            "outputs": {k: str(p.relative_to(ctx.dir)) for k, p in paths.items()}}


def report(ctx: rundir.RunContext, summary: dict[str, Any]) -> None:
    """Log where a run's outputs are."""
    if summary.get("status") != "done":
        return
    where = ctx.dir.resolve()
    log.info("outputs of %s in %s:", ctx.run_id, where)
    for name, rel in summary.get("outputs", {}).items():
        log.info("  %-10s %s", name, where / rel)
    if "recording" in summary.get("outputs", {}):
        log.info("view the recording with: rerun %s", where / summary["outputs"]["recording"])


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    run(cfg)


if __name__ == "__main__":
    from experiments.checks import start

    start(main)
