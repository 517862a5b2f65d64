"""The configuration of ``python -m experiments.interact``: the schema, composition, validation.

``conf/interact.yaml`` lists ``interact_schema`` (:class:`InteractConfig`, registered in
Hydra's ConfigStore on import) first in its defaults, so that OmegaConf rejects an unknown
key or a value of the wrong type at composition; the ranges are checked by each dataclass's
``__post_init__``, which runs in :func:`validate`. See docs/interact.md for every key.

This module imports neither torch nor the solver (only the library's torch-free defaults), so
that a bad override fails at once.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig

from experiments.config import RewardConfig, SwimmerConfig
from experiments.interact.bindings import SPEEDS
from experiments.schema import (
    require,
    require_at_least_one,
    require_fraction,
    require_positive,
    require_range,
    require_seed,
    schema_of,
    to_schema,
)
from rhddp.ddp.settings import QModel
from rhddp.swimmer.params import DivergenceBounds

CONF_DIR = Path(__file__).resolve().parents[2] / "conf"


class ControllerMode(enum.Enum):
    library = "library"
    mpc = "mpc"


# ---------------------------------------------------------------------- schema
@dataclass
class InteractLibraryConfig:
    """``library``: the nearest-neighbour controller's library.

    file: a library ``.npz`` to load (it must match the swimmer); null: build one on start
    from ``size`` receding-horizon trajectories of ``steps`` steps (the base one, a straight
    swimmer with its target 5 m ahead, and ``size − 1`` seeded others, ``branch_fraction`` of
    them branch trajectories as in the pipeline's ``library``), horizon ``horizon``,
    ``warm_iterations`` DDP iterations per re-solve. cache: keep a built library in
    ``<out_dir>/interact/cache/`` (named by a hash of everything it depends on) and load it
    on the next start instead of building again.
    """

    file: str | None = None
    size: int = 1
    steps: int = 200
    horizon: int = 40
    warm_iterations: int = 2
    seed: int = 0
    distance: list[float] = field(default_factory=lambda: [2.0, 8.0])
    branch_fraction: float = 0.0
    cache: bool = True

    def __post_init__(self) -> None:
        require_at_least_one(self, "library", "size", "steps", "horizon", "warm_iterations")
        require_seed(self, "library.seed")
        require_range(self, "library", "distance")
        require_fraction(self, "library.branch_fraction", "branch_fraction")


@dataclass
class MPCConfig:
    """``mpc``: online receding-horizon DDP (:class:`rhddp.mpc.MPCController`).

    first_iterations: DDP iterations of a cold solve (on switching to MPC and on reset);
    warm_iterations: per control step, warm-started from the shifted plan.
    """

    horizon: int = 40
    first_iterations: int = 30
    warm_iterations: int = 1
    q_model: QModel = QModel.collocation

    def __post_init__(self) -> None:
        require_at_least_one(self, "mpc", "horizon", "first_iterations", "warm_iterations")


@dataclass
class InteractLimitsConfig:
    """``limits``: the angular-velocity limit on the joints (the ``l`` key toggles it)."""

    enabled: bool = False
    angular_velocity: float = 2.0

    def __post_init__(self) -> None:
        require_positive(self, "limits", "angular_velocity")


def _check_bounds(self: Any) -> None:
    require_positive(self, "bounds", "max_torque", "max_angular_velocity", "max_energy")


InteractBoundsConfig = schema_of(
    DivergenceBounds, "InteractBoundsConfig", check=_check_bounds,
    doc="``bounds``: the divergence indicator's bounds "
        "(:class:`rhddp.swimmer.params.DivergenceBounds`).")


@dataclass
class ViewConfig:
    """``view``: the window.

    backend: matplotlib backend (``TkAgg`` for the window, ``Agg`` headless, which then needs
    ``max_frames``); width/height: figure size (inches); half_width: half the visible world
    width (m; the height follows the figure's shape); trail: nose positions in the trail;
    target_radius: the target ring's radius (m).
    """

    backend: str = "TkAgg"
    width: float = 8.0
    height: float = 6.0
    dpi: float = 100.0
    half_width: float = 8.0
    trail: int = 200
    target_radius: float = 0.3

    def __post_init__(self) -> None:
        require_positive(self, "view", "width", "height", "dpi", "half_width", "target_radius")
        require_at_least_one(self, "view", "trail")


@dataclass
class InteractConfig:
    """The whole configuration of ``python -m experiments.interact`` (``conf/interact.yaml``).

    controller: the controller at the start (the ``m`` key switches); speed: the speed-up
    factor at the start (one of :data:`experiments.interact.bindings.SPEEDS`); start_distance:
    the first target lies this far straight ahead of the nose (m); record: a ``.rrd`` path to
    record the session to (relative paths: in Hydra's run directory), null: no recording;
    max_frames: close after this many frames (scripted runs); status_file: a JSON file
    rewritten after every frame with the frame's summary and the window's geometry (for
    scripting and tests); save_figure: save the canvas there on exit; threads: torch threads.
    """

    swimmer: SwimmerConfig = field(default_factory=SwimmerConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    library: InteractLibraryConfig = field(default_factory=InteractLibraryConfig)
    mpc: MPCConfig = field(default_factory=MPCConfig)
    limits: InteractLimitsConfig = field(default_factory=InteractLimitsConfig)
    bounds: InteractBoundsConfig = field(default_factory=InteractBoundsConfig)
    view: ViewConfig = field(default_factory=ViewConfig)
    controller: ControllerMode = ControllerMode.library
    speed: float = 1.0
    start_distance: float = 5.0
    record: str | None = None
    max_frames: int | None = None
    status_file: str | None = None
    save_figure: str | None = None
    threads: int = 1
    out_dir: str = "outputs"

    def __post_init__(self) -> None:
        require(self.speed in SPEEDS, "speed", f"must be one of {list(SPEEDS)}", self.speed)
        require(self.max_frames is None or self.max_frames >= 1, "max_frames",
                "must be >= 1 or null", self.max_frames)
        require(self.threads >= 1, "threads", "must be >= 1", self.threads)
        require(math.isfinite(self.start_distance) and self.start_distance >= 0,
                "start_distance", "must be >= 0", self.start_distance)


def register() -> None:
    ConfigStore.instance().store(name="interact_schema", node=InteractConfig)


register()


# ---------------------------------------------------------------------- composition
def compose_spec(overrides: list[str] | tuple[str, ...] = ()) -> InteractConfig:
    """``conf/interact.yaml`` with ``overrides``, validated (Hydra's compose API; for scripts)."""
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return validate(compose("interact", overrides=list(overrides)))


def validate(cfg: DictConfig) -> InteractConfig:
    """The config as an :class:`InteractConfig` with every range check run; else ConfigError."""
    return to_schema(cfg, InteractConfig, "interact_schema", "conf/interact.yaml")
