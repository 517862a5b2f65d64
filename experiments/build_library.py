"""Build a trajectory library (receding-horizon DDP runs) and record its trajectories.

    python -m experiments.build_library swimmer.n_links=5 library.size=21

Writes ``library.npz``, ``tables/{receding,plans}.parquet``, ``recording.rrd``,
``config.yaml``, ``done.json`` into its run directory. See docs/pipeline.md.
"""

from __future__ import annotations

import logging
import os
from typing import Any

import hydra
from omegaconf import DictConfig

from experiments import rundir
from experiments.config import validate
from experiments.run import report

log = logging.getLogger(__name__)


def run(cfg: DictConfig, output_dir: str | os.PathLike | None = None) -> dict[str, Any]:
    spec = validate(cfg, job="build_library")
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
    if spec.runtime.record:
        paths["recording"] = pl.write_recording(ctx, spec, swimmer, res=res, lib=lib)
    return {**pl.build_summary(lib, res, swimmer),
            "outputs": {k: str(p.relative_to(ctx.dir)) for k, p in paths.items()}}


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    run(cfg)


if __name__ == "__main__":
    main()
