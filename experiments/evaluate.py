"""Evaluate a saved trajectory library in closed loop and record the episodes.

    python -m experiments.evaluate evaluate.library_file=outputs/.../library.npz \
        targets=jumps evaluate=divergence

The library must have been built for the configured swimmer and reward (checked on load).
Writes ``tables/{episodes,steps}.parquet``, ``recording.rrd``, ``config.yaml``,
``done.json`` into its run directory. See docs/pipeline.md.
"""

from __future__ import annotations

import logging
import os
from typing import Any

import hydra
from omegaconf import DictConfig

from experiments import rundir
from experiments.config import run_swimmer
from experiments.run import run_job

log = logging.getLogger(__name__)


def run(cfg: DictConfig, output_dir: str | os.PathLike | None = None) -> dict[str, Any]:
    return run_job(cfg, output_dir, "evaluate", _work)


def _work(cfg: DictConfig, spec, ctx: rundir.RunContext) -> dict[str, Any]:
    from experiments import pipeline as pl
    from rhddp.library import TrajectoryLibrary
    from rhddp.swimmer.system import swimmer_metadata

    pl.set_threads(spec.runtime.threads)
    pl.save_config(cfg, ctx)
    swimmer = run_swimmer(spec)
    lib = TrajectoryLibrary.load(spec.evaluate.library_file, expect=swimmer_metadata(
        swimmer, cx=spec.reward.cx, cu=spec.reward.cu))
    log.info("library %s: %d points from %d trajectories", spec.evaluate.library_file,
             len(lib), lib.n_trajectories)
    meta = lib.metadata
    config = pl.config_columns(spec, ctx, horizon=int(meta.get("horizon", -1)),
                               library_size=lib.n_trajectories,
                               q_model=str(meta.get("q_model", "")))
    plant = pl.episode_plant(spec, swimmer)
    ev = pl.evaluate(spec, plant, lib)
    paths = pl.write_evaluation(ctx, config, spec, plant, lib, ev)
    if spec.runtime.record:
        paths["recording"] = pl.write_recording(ctx, spec, plant, lib=lib, ev=ev)
    return {**pl.evaluation_summary(spec, ev), "library_file": str(spec.evaluate.library_file),
            "outputs": {k: str(p.relative_to(ctx.dir)) for k, p in paths.items()}}


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    run(cfg)


if __name__ == "__main__":
    from experiments.checks import start

    start(main)
