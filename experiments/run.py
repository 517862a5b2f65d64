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
from experiments.config import validate

log = logging.getLogger(__name__)


def run(cfg: DictConfig, output_dir: str | os.PathLike | None = None) -> dict[str, Any]:
    """Build, evaluate and record one run (skipped if its directory holds a finished run).

    output_dir: where to write (default: Hydra's run directory).
    """
    spec = validate(cfg)
    ctx = rundir.context(cfg, output_dir)
    summary = rundir.guarded(ctx, lambda: _work(cfg, spec, ctx))
    report(ctx, summary)
    return summary


def _work(cfg: DictConfig, spec, ctx: rundir.RunContext) -> dict[str, Any]:
    from experiments import pipeline as pl

    pl.set_threads(spec.runtime.threads)
    pl.save_config(cfg, ctx)
    swimmer = pl.make_swimmer(spec)
    lib, res = pl.build(spec, swimmer)
    config = pl.config_columns(spec, ctx, horizon=spec.receding.horizon,
                               library_size=spec.library.size,
                               q_model=spec.solver.q_model.value)
    paths = pl.write_build(ctx, config, spec, swimmer, lib, res)
    ev = pl.evaluate(spec, swimmer, lib)
    paths |= pl.write_evaluation(ctx, config, spec, swimmer, lib, ev)
    if spec.runtime.record:
        paths["recording"] = pl.write_recording(ctx, spec, swimmer, res=res, lib=lib, ev=ev)
    return {**pl.build_summary(lib, res, swimmer), **pl.evaluation_summary(spec, ev),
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
    main()
