"""``SwimmerVectorEnv``: ``N`` swimmers stepped by one batched call, Gymnasium's vector API.

The semantics are those of ``N`` :class:`~rhddp.envs.SwimmerEnv` in a
``gymnasium.vector.SyncVectorEnv`` (both run :class:`rhddp.envs.core.EnvTask`): the same
spaces, rewards, terminations, truncations and info keys; ``reset(seed=s)`` seeds
sub-environment ``i`` with ``s + i``, and each sub-environment draws its later starts from its
own generator, so episode ``k`` of sub-environment ``i`` equals episode ``k`` of a single env
reset with seed ``s + i``. What differs is the cost: one :meth:`rhddp.swimmer.Swimmer.step`
on a ``(N, n)`` batch (the numba kernel on CPU) instead of ``N`` Python steps.

Autoreset (``metadata["autoreset_mode"]``, Gymnasium 1.x):

- ``NEXT_STEP`` (default): the step after a sub-environment terminated or truncated resets it,
  ignoring its action, with reward 0 and both flags false; its info is the reset's.
- ``SAME_STEP``: a sub-environment that ends is reset in the same step; its last observation
  and info are in ``info["final_obs"]`` / ``info["final_info"]`` (masks ``_final_obs``, ...).
- ``DISABLED``: reset ended sub-environments yourself with
  ``reset(options={"reset_mask": mask})``; stepping one that has ended is an error.

Shapes: observations ``(N, 2d+3)`` (``(N, 3d+2)`` with ``angles="sincos"``), actions
``(N, d−1)``, rewards ``(N,)`` float64; each info entry is an ``(N,)`` array with its ``_key``
mask.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from rhddp.envs.swimmer_env import make_task, render_frame, spaces, step_info
from rhddp.swimmer.coordinates import internal_dim


class SwimmerVectorEnv(VectorEnv):
    """``num_envs`` swimmers (module docstring); the other arguments are SwimmerEnv's.

    Args:
        num_envs: ``N`` sub-environments.
        n_links: ``d``.
        dtype: observation and action dtype.
        render_mode: ``None`` or ``"rgb_array"`` (``render()`` returns one frame per
            sub-environment).
        autoreset_mode: an :class:`gymnasium.vector.AutoresetMode` or its value.
        **kwargs: swimmer and task parameters, as for :class:`~rhddp.envs.SwimmerEnv`.

    ``reset(options=...)`` accepts ``reset_mask`` (``(N,)`` bool numpy array: reset only
    those) and ``state (N, 4+2d)`` with ``target (N, 2)`` (rows outside the mask are ignored).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20,
                "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        n_links: int = 5,
        *,
        dtype: Any = np.float32,
        render_mode: str | None = None,
        render_size: tuple[int, int] = (480, 480),
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        **kwargs: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive int, got {num_envs!r}")
        if "max_episode_steps" in kwargs:
            raise TypeError("SwimmerVectorEnv has no max_episode_steps: pass time_limit= "
                            "(seconds) instead")
        self.task = make_task(n_links, **kwargs)
        self.swimmer = self.task.swimmer
        self.num_envs = N = num_envs
        self.single_observation_space, self.single_action_space = spaces(self.task, dtype)
        self.observation_space = batch_space(self.single_observation_space, N)
        self.action_space = batch_space(self.single_action_space, N)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.render_size = (int(render_size[0]), int(render_size[1]))
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.swimmer.dt),
                         "autoreset_mode": self.autoreset_mode}
        n, nz = self.swimmer.state_dim, internal_dim(self.swimmer.n_links)
        self._x = np.zeros((N, n))
        self._z = np.zeros((N, nz))
        self._obs = np.zeros((N, self.task.obs_dim))
        self._measures = np.zeros((N, 3))
        self._target = np.zeros((N, 2))
        self._t = np.zeros(N, dtype=np.int64)
        self._ended = np.zeros(N, dtype=np.bool_)
        self._rngs: list[np.random.Generator | None] = [None] * N
        self._camera: dict[int, Any] = {}
        self._started = False
        self._dtype = self.single_observation_space.dtype

    @property
    def np_random(self) -> tuple[np.random.Generator, ...]:
        """The sub-environments' generators (as SyncVectorEnv's ``np_random``)."""
        return tuple(self._rngs)

    # ------------------------------------------------------------------ helpers
    def _reset_rows(self, rows: np.ndarray, seeds: list, options: dict) -> None:
        """Draw (or take from ``options``) new starts for the sub-environments ``rows``."""
        if "state" in options or "target" in options:
            if not ("state" in options and "target" in options):
                raise ValueError("reset options need both 'state' and 'target', or neither")
            x, tg = self.task.check_start(options["state"], options["target"])
            if x.shape[0] != self.num_envs:
                raise ValueError(f"options['state'] must have shape "
                                 f"({self.num_envs}, {self.swimmer.state_dim})")
            self._x[rows], self._target[rows] = x[rows], tg[rows]
        else:
            for i in rows:
                self._seed(i, seeds[i])
                self._x[i], self._target[i] = self.task.sample_start(self._rngs[i])
        self._z[rows], self._obs[rows], self._measures[rows] = self.task.describe(
            self._x[rows], self._target[rows])
        self._t[rows] = 0
        self._ended[rows] = False
        for i in rows:
            self._camera.pop(int(i), None)

    def _seed(self, i: int, seed: int | None) -> None:
        if seed is not None or self._rngs[i] is None:
            self._rngs[i], _ = seeding.np_random(seed)

    def _infos(self, reason: np.ndarray, mask: np.ndarray | None = None) -> dict[str, Any]:
        info = step_info(self.task, self._measures, reason)
        mask = np.ones(self.num_envs, dtype=np.bool_) if mask is None else mask
        out: dict[str, Any] = {}
        for key, value in info.items():
            out[key], out[f"_{key}"] = value, mask.copy()
        return out

    def _observation(self) -> np.ndarray:
        return self._obs.astype(self._dtype)

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None):
        N = self.num_envs
        if seed is None:
            seeds = [None] * N
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(N)]
        else:
            seeds = list(seed)
            if len(seeds) != N:
                raise ValueError(f"a list of seeds must have num_envs={N} entries, "
                                 f"got {len(seeds)}")
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(N, dtype=np.bool_)
        elif not (isinstance(mask, np.ndarray) and mask.dtype == np.bool_
                  and mask.shape == (N,) and mask.any()):
            raise ValueError(f"options['reset_mask'] must be a bool numpy array of shape "
                             f"({N},) with at least one True, got {mask!r}")
        elif not self._started and not mask.all():
            raise RuntimeError("the first reset() must reset every sub-environment")
        self._reset_rows(np.flatnonzero(mask), seeds, options)
        self._started = True
        return self._observation(), self._infos(np.zeros(N, dtype=np.int64), mask)

    def step(self, actions):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        N, mode = self.num_envs, self.autoreset_mode
        actions = np.asarray(actions)
        if actions.shape != self.action_space.shape:
            raise ValueError(f"actions must have shape {self.action_space.shape}, "
                             f"got {actions.shape}")
        any_ended = self._ended.any()
        if mode == AutoresetMode.DISABLED and any_ended:
            raise RuntimeError(
                f"sub-environments {np.flatnonzero(self._ended).tolist()} have ended; with "
                "autoreset_mode=DISABLED reset them with reset(options={'reset_mask': ...})")
        if mode == AutoresetMode.NEXT_STEP and any_ended:
            restart = self._ended
            reward = np.zeros(N, dtype=np.float64)
            terminated = np.zeros(N, dtype=np.bool_)
            truncated = np.zeros(N, dtype=np.bool_)
            reason = np.zeros(N, dtype=np.int64)
            live = np.flatnonzero(~restart)
            if live.size:
                tr = self.task.transition(self._x[live], self._z[live], self._target[live],
                                          self._t[live], actions[live])
                self._x[live], self._z[live], self._t[live] = tr.x, tr.z, tr.t
                self._obs[live], self._measures[live] = tr.obs, tr.measures
                reward[live], reason[live] = tr.reward, tr.reason
                terminated[live], truncated[live] = tr.terminated, tr.truncated
            self._reset_rows(np.flatnonzero(restart), [None] * N, {})
        else:
            tr = self.task.transition(self._x, self._z, self._target, self._t, actions)
            self._x, self._z, self._t = tr.x, tr.z, tr.t
            self._obs, self._measures = tr.obs, tr.measures
            reward, reason = tr.reward, tr.reason
            terminated, truncated = tr.terminated, tr.truncated
        ended = terminated | truncated
        final: dict[str, Any] = {}
        if mode == AutoresetMode.SAME_STEP and ended.any():
            rows = np.flatnonzero(ended)
            final_obs = np.full(N, None, dtype=object)
            last = self._observation()
            for i in rows:
                final_obs[i] = last[i]
            final = {"final_obs": final_obs, "_final_obs": ended.copy(),
                     "final_info": self._infos(reason, ended), "_final_info": ended.copy()}
            self._reset_rows(rows, [None] * N, {})
            reason = np.where(ended, 0, reason)
            self._ended = np.zeros(N, dtype=np.bool_)
        else:
            self._ended = ended
        infos = self._infos(reason)
        infos.update(final)
        return self._observation(), reward, terminated, truncated, infos

    def render(self):
        if self.render_mode is None:
            return None
        return tuple(render_frame(self, i) for i in range(self.num_envs))
