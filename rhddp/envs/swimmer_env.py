"""``rhddp/Swimmer-v0``: the d-link swimmer reaching a target, as a Gymnasium environment.

- Observation: the internal coordinates (docs/design.md §3), ``Box((2d+3,))``::

      [p_t, p_n, θ̂_1 … θ̂_{d−1}, v_t, v_n, θ̇_1 … θ̇_d]

  the nose-to-target offset and the CoM velocity in the nose-link frame, the relative
  angles and the angular velocities. Invariant to rigid motions of swimmer + target. The
  relative angles are wrapped to ``(−π, π]`` (bounds ``±π``) by default; ``angles="raw"``
  keeps them unwrapped, ``angles="sincos"`` gives ``cos θ̂, sin θ̂`` instead (bounds ``±1``,
  ``Box((3d+2,))``); :mod:`rhddp.envs.core`. The other entries are unbounded.
- Action: the ``d − 1`` joint torques, ``Box(-max_torque, max_torque, (d−1,))``; actions
  outside are clipped.
- Reward: eq. (8), ``−cx |p|²/sqrt(|p|²+1) − cu |u|²`` at the state before the step.
- Start: a swimmer at rest, random heading, slightly bent; the target at a seeded random
  distance and direction, behind the swimmer included (:meth:`EnvTask.sample_start`).
- Termination on divergence, with the reason in ``info["divergence"]``; truncation at
  ``time_limit`` seconds. The step's rules are listed in :mod:`rhddp.envs.core`.

The swimmer is simulated in float64 whatever the observation dtype.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch

from rhddp.envs.core import REASONS, EnvTask, TaskConfig
from rhddp.envs.render import HumanViewer, draw, episode_camera
from rhddp.swimmer.model import Swimmer
from rhddp.swimmer.params import DivergenceBounds, SwimmerParams

RENDER_MODES = ("human", "rgb_array")
_SWIMMER = SwimmerParams()


def make_task(
    n_links: int,
    *,
    link_length: Any = _SWIMMER.link_length,
    link_mass: Any = _SWIMMER.link_mass,
    kn: float = _SWIMMER.kn,
    kt: float = _SWIMMER.kt,
    dt: float = _SWIMMER.dt,
    bounds: DivergenceBounds | dict | None = None,
    **config: Any,
) -> EnvTask:
    """The :class:`EnvTask` of the environments' keyword arguments."""
    swimmer = Swimmer(n_links, link_length=link_length, link_mass=link_mass, kn=kn, kt=kt,
                      dt=dt, dtype=torch.float64)
    if isinstance(bounds, dict):
        bounds = DivergenceBounds(**bounds)
    return EnvTask(swimmer, TaskConfig(bounds=bounds or DivergenceBounds(), **config))


def spaces(task: EnvTask, dtype: Any) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    """Observation and action space of one swimmer."""
    dtype = np.dtype(dtype)
    if dtype not in (np.float32, np.float64):
        raise TypeError(f"dtype must be float32 or float64, got {dtype}")
    lim = float(task.config.max_torque)
    high = np.full(task.obs_dim, np.inf, dtype=dtype)  # float32(π) > π: wrapped values fit
    sl = task.Z_REL_ANG
    n_ang = sl.stop - sl.start
    if task.config.angles == "wrapped":
        high[sl] = np.pi
    elif task.config.angles == "sincos":
        high[sl.start:sl.start + 2 * n_ang] = 1.0
    obs = gym.spaces.Box(-high, high, (task.obs_dim,), dtype=dtype)
    act = gym.spaces.Box(-lim, lim, (task.swimmer.action_dim,), dtype=dtype)
    return obs, act


def step_info(task: EnvTask, measures: np.ndarray, reason: np.ndarray) -> dict[str, np.ndarray]:
    """The info entries ``(B,)`` after a step or reset (keys documented on SwimmerEnv), from
    :meth:`EnvTask.describe`'s ``measures (B, 3)``."""
    return {"distance": measures[:, 0].copy(), "speed": measures[:, 1].copy(),
            "is_success": task.success(measures), "divergence": REASONS[reason],
            "divergence_code": reason.astype(np.int64)}


class SwimmerEnv(gym.Env):
    """One d-link swimmer and its target (module docstring).

    Args:
        n_links: ``d``, 3 to 10 in the paper (any ``d >= 2`` works).
        link_length, link_mass, kn, kt, dt: swimmer parameters (:class:`rhddp.Swimmer`).
        max_torque: action limit (N m). time_limit: episode length (s).
        target_distance, target_angle, shape_noise: the start rule (:class:`TaskConfig`).
        cx, cu: eq. (8) weights. bounds: :class:`~rhddp.swimmer.DivergenceBounds` or a dict.
        success_radius, success_speed: what ``info["is_success"]`` means.
        angles: the observation's relative angles, ``"wrapped"`` (default), ``"raw"`` or
            ``"sincos"`` (:class:`~rhddp.envs.core.TaskConfig`).
        dtype: observation and action dtype, ``np.float32`` (default) or ``np.float64``.
        render_mode: ``None``, ``"rgb_array"`` or ``"human"`` (a matplotlib window).
        render_size: ``(width, height)`` of a frame in pixels.

    ``info`` after ``reset`` and every ``step``: ``distance`` (nose to target, m),
    ``speed`` (CoM, m/s), ``is_success`` (within ``success_radius`` and slower than
    ``success_speed``), ``divergence`` (the reason's message, ``""`` if none) and
    ``divergence_code`` (:class:`rhddp.simulate.Divergence`).

    ``reset(options=...)`` accepts ``{"state": x (4+2d,), "target": (2,)}`` (both) to start
    from a given absolute state and world target instead of the seeded rule.
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 20}

    def __init__(
        self,
        n_links: int = 5,
        *,
        dtype: Any = np.float32,
        render_mode: str | None = None,
        render_size: tuple[int, int] = (480, 480),
        **kwargs: Any,
    ) -> None:
        self.task = make_task(n_links, **kwargs)
        self.swimmer = self.task.swimmer
        self.observation_space, self.action_space = spaces(self.task, dtype)
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be None or one of {RENDER_MODES}, "
                             f"got {render_mode!r}")
        self.render_mode = render_mode
        self.render_size = (int(render_size[0]), int(render_size[1]))
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.swimmer.dt)}
        self._viewer: HumanViewer | None = None
        self._x: np.ndarray | None = None  # (1, n)
        self._z: np.ndarray | None = None  # (1, nz)
        self._target: np.ndarray | None = None  # (1, 2)
        self._t = np.zeros(1, dtype=np.int64)
        self._camera = None
        self._dtype = self.observation_space.dtype
        self._action_size = self.swimmer.action_dim

    # ------------------------------------------------------------------ state access
    @property
    def state(self) -> np.ndarray:
        """The absolute state ``(4+2d,)`` float64 (docs/design.md §2)."""
        return self._x[0].copy()

    @property
    def target(self) -> np.ndarray:
        """The world target ``(2,)`` float64."""
        return self._target[0].copy()

    @property
    def elapsed_steps(self) -> int:
        return int(self._t[0])

    def _info(self, measures: np.ndarray, reason: int) -> dict[str, Any]:
        m = measures[0]
        dist, speed = float(m[0]), float(m[1])
        cfg = self.task.config
        return {"distance": dist, "speed": speed,
                "is_success": dist <= cfg.success_radius and speed <= cfg.success_speed,
                "divergence": REASONS[reason], "divergence_code": reason}

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = options or {}
        if ("state" in options) != ("target" in options):
            raise ValueError("reset options need both 'state' and 'target', or neither")
        if "state" in options:
            x, target = self.task.check_start(np.asarray(options["state"])[None],
                                              np.asarray(options["target"])[None])
        else:
            x0, tg = self.task.sample_start(self.np_random)
            x, target = x0[None], tg[None]
        self._x, self._target = x, target
        self._z, obs, measures = self.task.describe(x, target)
        self._t = np.zeros(1, dtype=np.int64)
        self._camera = None
        if self.render_mode == "human":
            self.render()
        return obs[0].astype(self._dtype), self._info(measures, 0)

    def step(self, action):
        if self._x is None:
            raise RuntimeError("call reset() before step()")
        action = np.asarray(action)
        if action.size != self._action_size:
            raise ValueError(f"action must have shape ({self._action_size},), "
                             f"got {action.shape}")
        tr = self.task.transition(self._x, self._z, self._target, self._t, action)
        self._x, self._z, self._t = tr.x, tr.z, tr.t
        if self.render_mode == "human":
            self.render()
        return (tr.obs[0].astype(self._dtype), float(tr.reward[0]), bool(tr.terminated[0]),
                bool(tr.truncated[0]), self._info(tr.measures, int(tr.reason[0])))

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode= to make")
            return None
        if self._x is None:
            raise RuntimeError("call reset() before render()")
        frame = render_frame(self, 0)
        if self.render_mode == "rgb_array":
            return frame
        if self._viewer is None:
            self._viewer = HumanViewer(self.metadata["render_fps"])
        self._viewer.show(frame)
        return None

    def close(self) -> None:
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None


def render_frame(env, i: int) -> np.ndarray:
    """A frame of sub-environment ``i`` of ``env`` (a SwimmerEnv or SwimmerVectorEnv), with
    the camera fixed at the first frame of its episode."""
    sw = env.swimmer
    joints = sw.joints(torch.from_numpy(env._x[i])).numpy()
    target = env._target[i]
    if env._camera is None:
        env._camera = {}
    if i not in env._camera:
        length = float(sw.link_length.sum())
        env._camera[i] = episode_camera(joints[0], target, length)
    centre, half = env._camera[i]
    return draw(joints, target, centre, half, env.render_size,
                ring_radius=env.task.config.success_radius,
                body_radius=0.07 * float(sw.link_length.mean()))
