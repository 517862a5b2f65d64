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

from experiments.run import _work, run_job

log = logging.getLogger(__name__)


def run(cfg: DictConfig, output_dir: str | os.PathLike | None = None) -> dict[str, Any]:
    """Build and record a library only (no closed-loop evaluation)."""
    return run_job(cfg, output_dir, "build_library",
                   lambda cfg, spec, ctx: _work(cfg, spec, ctx, evaluate=False))


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    run(cfg)


if __name__ == "__main__":
    from experiments.checks import start

    start(main)
