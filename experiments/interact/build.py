"""What an :class:`~experiments.interact.config.InteractConfig` builds: the swimmer, the
library (loaded, cached or built), the session with its controllers, and the camera."""

from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import asdict
from pathlib import Path

from experiments import config
from experiments.interact.camera import Camera
from experiments.interact.config import InteractConfig
from experiments.library_file import check_library_file

log = logging.getLogger(__name__)


def make_swimmer(spec: InteractConfig):
    """The config's swimmer (:func:`experiments.config.make_swimmer`)."""
    return config.make_swimmer(spec.swimmer)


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
    """The library: ``library.file``, else the cached build, else a build (then cached;
    :func:`experiments.library_builder.build` of the pipeline's ``library`` section that
    ``spec.library`` describes, no refinement)."""
    from experiments import library_builder
    from rhddp.library import TrajectoryLibrary
    from rhddp.receding import RecedingSettings
    from rhddp.swimmer.system import swimmer_metadata

    expect = swimmer_metadata(swimmer, cx=spec.reward.cx, cu=spec.reward.cu)
    if spec.library.file:
        check_library_file(spec.library.file, spec.swimmer, spec.reward, key="library.file")
        lib = TrajectoryLibrary.load(spec.library.file, expect=expect)
        log.info("library %s: %d points, %d trajectories", spec.library.file, len(lib),
                 lib.n_trajectories)
        return lib
    L = spec.library
    st = RecedingSettings(horizon=L.horizon, steps=L.steps, warm_iterations=L.warm_iterations,
                          cx=spec.reward.cx, cu=spec.reward.cu)
    section = config.LibraryConfig(size=L.size, seed=L.seed, distance=list(L.distance),
                                   branch_fraction=L.branch_fraction)

    def make():
        log.info("building a library: %d trajectories x %d steps, horizon %d (pass "
                 "library.file= to skip this)", L.size, L.steps, L.horizon)
        return library_builder.build(swimmer, section, st)[0]

    cache = cache_path(spec) if L.cache else None
    lib, built = library_builder.load_or_build(cache, make, expect=expect)
    if not built:
        log.info("library from the cache %s: %d points", cache, len(lib))
    elif cache is not None:
        log.info("library cached in %s", cache)
    return lib


def make_session(spec: InteractConfig, swimmer, library):
    """The :class:`rhddp.interact.InteractionSession` of the config."""
    import torch

    from rhddp.controller import LibraryController
    from rhddp.ddp import DDPSettings
    from rhddp.interact import InteractionSession
    from rhddp.mpc import MPCController
    from rhddp.receding import RecedingSettings

    m = spec.mpc
    mpc = MPCController(swimmer, RecedingSettings(
        horizon=m.horizon, first_iterations=m.first_iterations,
        warm_iterations=m.warm_iterations, ddp=DDPSettings(q_model=m.q_model.value),
        cx=spec.reward.cx, cu=spec.reward.cu))
    controllers = {"library": LibraryController(library), "mpc": mpc}
    x0 = swimmer.straight_state()
    target = swimmer.nose(x0) + torch.tensor([-spec.start_distance, 0.0], dtype=swimmer.dtype)
    return InteractionSession(
        swimmer, controllers, mode=spec.controller.value,
        angular_velocity_limit=spec.limits.angular_velocity, limits_on=spec.limits.enabled,
        bounds=config.to_library(spec.bounds),
        x0=x0, target=target, trail_length=spec.view.trail, speed=spec.speed)


def make_camera(spec: InteractConfig, session) -> Camera:
    """The view's camera: ``view.half_width`` wide (the height follows the figure's shape),
    centred between the session's start nose and first target."""
    v = spec.view
    nose = session.swimmer.nose(session.x0).numpy()
    return Camera.between(nose, session.target0.numpy(), half_width=v.half_width,
                          half_height=v.half_width * v.height / v.width)
