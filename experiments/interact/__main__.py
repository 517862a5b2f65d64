"""``python -m experiments.interact [overrides]``: the Hydra entry point (docs/interact.md)."""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from experiments.interact.app import run


@hydra.main(version_base="1.3", config_path="../../conf", config_name="interact")
def main(cfg: DictConfig) -> None:
    run(cfg)


if __name__ == "__main__":
    from experiments.checks import start

    start(main, "interact")
