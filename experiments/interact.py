"""Real-time interaction (issue 7): drag the target with the mouse, the swimmer follows.

    python -m experiments.interact                          # 3 links, library built on start
    python -m experiments.interact swimmer.n_links=5 library.file=path/to/library.npz
    python -m experiments.interact controller=mpc limits.enabled=true record=session.rrd

Keys: space pause, r reset, + / - speed, l limits, m controller, c clear trail, q quit.
Config: ``conf/interact.yaml`` (schema :class:`InteractConfig` below, registered in Hydra's
ConfigStore as ``interact_schema``). See docs/interact.md.
"""

from __future__ import annotations

import enum
import hashlib
import json
import logging
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import hydra
from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

from experiments.config import ConfigError, QModel, RewardConfig, SwimmerConfig, task_part

log = logging.getLogger(__name__)


def _check(ok: bool, key: str, message: str, value: Any) -> None:
    if not ok:
        raise ConfigError(f"invalid config: {key} {message}, got {value!r}")


class ControllerMode(enum.Enum):
    library = "library"
    mpc = "mpc"


# ---------------------------------------------------------------------- schema
@dataclass
class InteractLibraryConfig:
    """``library``: the nearest-neighbour controller's library.

    file: a library ``.npz`` to load (it must match the swimmer); null: build one on start
    from ``size`` receding-horizon trajectories of ``steps`` steps (the base one, a straight
    swimmer with its target 5 m ahead, and ``size − 1`` seeded others), horizon ``horizon``,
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
    cache: bool = True

    def __post_init__(self) -> None:
        for name in ("size", "steps", "horizon", "warm_iterations"):
            _check(getattr(self, name) >= 1, f"library.{name}", "must be >= 1",
                   getattr(self, name))


@dataclass
class MPCConfig:
    """``mpc``: online receding-horizon DDP (:class:`rhddp.receding.MPCController`).

    first_iterations: DDP iterations of a cold solve (on switching to MPC and on reset);
    warm_iterations: per control step, warm-started from the shifted plan.
    """

    horizon: int = 40
    first_iterations: int = 30
    warm_iterations: int = 1
    q_model: QModel = QModel.collocation

    def __post_init__(self) -> None:
        for name in ("horizon", "first_iterations", "warm_iterations"):
            _check(getattr(self, name) >= 1, f"mpc.{name}", "must be >= 1", getattr(self, name))


@dataclass
class InteractLimitsConfig:
    """``limits``: the angular-velocity limit on the joints (the ``l`` key toggles it)."""

    enabled: bool = False
    angular_velocity: float = 2.0

    def __post_init__(self) -> None:
        v = self.angular_velocity
        _check(math.isfinite(v) and v > 0, "limits.angular_velocity", "must be positive", v)


@dataclass
class InteractBoundsConfig:
    """``bounds``: the divergence indicator's bounds (:class:`rhddp.simulate.DivergenceBounds`)."""

    max_torque: float = 100.0
    max_angular_velocity: float = 30.0
    max_energy: float = 1e3

    def __post_init__(self) -> None:
        for name in ("max_torque", "max_angular_velocity", "max_energy"):
            v = getattr(self, name)
            _check(math.isfinite(v) and v > 0, f"bounds.{name}", "must be positive", v)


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
        for name in ("width", "height", "dpi", "half_width", "target_radius"):
            v = getattr(self, name)
            _check(math.isfinite(v) and v > 0, f"view.{name}", "must be positive", v)
        _check(self.trail >= 1, "view.trail", "must be >= 1", self.trail)


@dataclass
class InteractConfig:
    """The whole configuration of ``python -m experiments.interact`` (``conf/interact.yaml``).

    controller: the controller at the start (the ``m`` key switches); speed: the speed-up
    factor at the start (one of :data:`rhddp.interact.SPEEDS`); start_distance: the first
    target lies this far straight ahead of the nose (m); record: a ``.rrd`` path to record
    the session to (relative paths: in Hydra's run directory), null: no recording;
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
        from rhddp.interact import SPEEDS

        _check(self.speed in SPEEDS, "speed", f"must be one of {list(SPEEDS)}", self.speed)
        _check(self.max_frames is None or self.max_frames >= 1, "max_frames",
               "must be >= 1 or null", self.max_frames)
        _check(self.threads >= 1, "threads", "must be >= 1", self.threads)
        _check(math.isfinite(self.start_distance) and self.start_distance >= 0,
               "start_distance", "must be >= 0", self.start_distance)


def register() -> None:
    ConfigStore.instance().store(name="interact_schema", node=InteractConfig)


register()


CONF_DIR = Path(__file__).resolve().parents[1] / "conf"


def compose_spec(overrides: list[str] | tuple[str, ...] = ()) -> InteractConfig:
    """``conf/interact.yaml`` with ``overrides``, validated (Hydra's compose API; for scripts)."""
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return validate(compose("interact", overrides=list(overrides)))


def validate(cfg: DictConfig) -> InteractConfig:
    """The config as an :class:`InteractConfig` with every range check run; else ConfigError."""
    try:
        obj = OmegaConf.to_object(task_part(cfg))
    except ConfigError:
        raise
    except Exception as exc:  # an OmegaConf error (missing value, bad interpolation, ...)
        raise ConfigError(f"invalid config: {exc}") from exc
    if not isinstance(obj, InteractConfig):
        raise ConfigError(f"the config is not an InteractConfig (got {type(obj).__name__}); "
                          "does conf/interact.yaml list interact_schema first in its defaults?")
    return obj


# ---------------------------------------------------------------------- set-up
def make_swimmer(spec: InteractConfig):
    from rhddp.swimmer import Swimmer

    s = spec.swimmer
    return Swimmer(s.n_links, link_length=s.link_length, link_mass=s.link_mass, kn=s.kn,
                   kt=s.kt, dt=s.dt)


def cache_path(spec: InteractConfig) -> Path:
    """Where a built library is cached: named by a hash of what it depends on."""
    lib = asdict(spec.library)
    for key in ("file", "cache"):
        lib.pop(key)
    key = json.dumps({"swimmer": asdict(spec.swimmer), "reward": asdict(spec.reward),
                      "library": lib}, sort_keys=True, default=str)
    digest = hashlib.sha1(key.encode()).hexdigest()[:10]
    return Path(spec.out_dir) / "interact" / "cache" / (
        f"library_d{spec.swimmer.n_links}_{digest}.npz")


def load_library(spec: InteractConfig, swimmer):
    """The library: ``library.file``, else the cached build, else a build (then cached)."""
    from rhddp.library import TrajectoryLibrary, swimmer_metadata
    from rhddp.receding import RecedingSettings, build_library

    expect = swimmer_metadata(swimmer, cx=spec.reward.cx, cu=spec.reward.cu)
    if spec.library.file:
        lib = TrajectoryLibrary.load(spec.library.file, expect=expect)
        log.info("library %s: %d points, %d trajectories", spec.library.file, len(lib),
                 lib.n_trajectories)
        return lib
    cache = cache_path(spec)
    if spec.library.cache and cache.is_file():
        lib = TrajectoryLibrary.load(cache, expect=expect)
        log.info("library from the cache %s: %d points", cache, len(lib))
        return lib
    L = spec.library
    log.info("building a library: %d trajectories x %d steps, horizon %d (pass library.file= "
             "to skip this)", L.size, L.steps, L.horizon)
    st = RecedingSettings(horizon=L.horizon, steps=L.steps, warm_iterations=L.warm_iterations,
                          cx=spec.reward.cx, cu=spec.reward.cu)
    lib, _ = build_library(swimmer, L.size, st, seed=L.seed, distance=tuple(L.distance),
                           progress=None)
    if L.cache:
        lib.save(cache)
        log.info("library cached in %s", cache)
    return lib


def make_session(spec: InteractConfig, swimmer, library):
    """The :class:`rhddp.interact.InteractionSession` of the config."""
    import torch

    from rhddp.controller import LibraryController
    from rhddp.ddp import DDPSettings
    from rhddp.interact import Camera, InteractionSession
    from rhddp.receding import MPCController, RecedingSettings
    from rhddp.simulate import DivergenceBounds

    m = spec.mpc
    mpc = MPCController(swimmer, RecedingSettings(
        horizon=m.horizon, first_iterations=m.first_iterations,
        warm_iterations=m.warm_iterations, ddp=DDPSettings(q_model=m.q_model.value),
        cx=spec.reward.cx, cu=spec.reward.cu))
    controllers = {"library": LibraryController(library), "mpc": mpc}
    x0 = swimmer.straight_state()
    nose = swimmer.nose(x0)
    target = nose + torch.tensor([-spec.start_distance, 0.0], dtype=swimmer.dtype)
    v = spec.view
    half_h = v.half_width * v.height / v.width
    camera = Camera(centre=(0.5 * (nose + target)).numpy(), half_width=v.half_width,
                    half_height=half_h)
    b = spec.bounds
    return InteractionSession(
        swimmer, controllers, mode=spec.controller.value,
        angular_velocity_limit=spec.limits.angular_velocity, limits_on=spec.limits.enabled,
        bounds=DivergenceBounds(max_torque=b.max_torque,
                                max_angular_velocity=b.max_angular_velocity,
                                max_energy=b.max_energy),
        x0=x0, target=target, trail_length=v.trail, speed=spec.speed, camera=camera)


def _output_dir() -> Path:
    from hydra.core.hydra_config import HydraConfig

    try:
        return Path(HydraConfig.get().runtime.output_dir)
    except ValueError:  # not under @hydra.main (tests, the compose API)
        return Path.cwd()


def _resolve(path: str) -> Path:
    p = Path(path)
    return p if p.is_absolute() else _output_dir() / p


def _write_status(path: Path, data: dict) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data))
    os.replace(tmp, path)


# ---------------------------------------------------------------------- run
def run(cfg: DictConfig) -> dict[str, Any]:
    """Open the window (or, headless, draw ``max_frames`` frames); return a summary."""
    spec = validate(cfg)
    import matplotlib.pyplot as plt

    try:  # before the library is built: no display should fail in a second, not a minute
        plt.switch_backend(spec.view.backend)
    except ImportError as exc:
        raise ConfigError(f"cannot use view.backend={spec.view.backend} ({exc}); without a "
                          "display pass view.backend=Agg max_frames=N, or run under "
                          "xvfb-run") from exc
    import torch

    torch.set_num_threads(spec.threads)
    swimmer = make_swimmer(spec)
    session = make_session(spec, swimmer, load_library(spec, swimmer))

    from experiments.interact_view import InteractView

    recorder = rec = None
    if spec.record:
        from experiments.sinks import interact_rerun

        record_path = _resolve(spec.record)
        rec = interact_rerun.open_recording(record_path)
        recorder = interact_rerun.SessionRecorder(rec, target_radius=spec.view.target_radius)
    status = _resolve(spec.status_file) if spec.status_file else None

    def on_frame(frame, view) -> None:
        if recorder is not None:
            recorder.log(frame)
        if status is not None:
            _write_status(status, {"frame": view.frames, **frame.as_dict(),
                                   **view.geometry()})

    try:
        view = InteractView(session, figsize=(spec.view.width, spec.view.height),
                            dpi=spec.view.dpi, target_radius=spec.view.target_radius,
                            on_frame=on_frame, max_frames=spec.max_frames)
    except Exception as exc:
        if type(exc).__name__ == "TclError":
            raise ConfigError(f"cannot open a window with view.backend={spec.view.backend} "
                              f"({exc}); without a display pass view.backend=Agg "
                              "max_frames=N") from exc
        raise
    try:
        view.run()
    finally:
        if spec.save_figure:
            view.savefig(_resolve(spec.save_figure))
        if rec is not None:
            interact_rerun.close_recording(rec)
    f = view.last
    stats = view.frame_stats()
    log.info("%d frames, %.1f s simulated; frame time median %.1f ms, p95 %.1f ms, max %.1f "
             "ms (budget %.0f ms)", stats["frames"], f.t, 1e3 * stats["median"],
             1e3 * stats["p95"], 1e3 * stats["max"], 1e3 * swimmer.dt)
    if spec.record:
        log.info("recording: %s (view it with: rerun %s)", record_path, record_path)
    return {**f.as_dict(), "frame_time": stats}


@hydra.main(version_base="1.3", config_path="../conf", config_name="interact")
def main(cfg: DictConfig) -> None:
    run(cfg)


if __name__ == "__main__":
    main()
