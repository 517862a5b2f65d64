"""The swimmer task shared by the single and the vector environment (batched, no Gymnasium).

Both environments hold ``B`` swimmers (``B = 1`` for :class:`~rhddp.envs.SwimmerEnv`) and
call the same two functions, so they have the same semantics by construction:

- :meth:`EnvTask.sample_start` draws one episode's start and target from a
  ``numpy.random.Generator`` (the seeded rule, one generator per sub-environment);
- :meth:`EnvTask.transition` steps ``B`` swimmers in one batched call.

Shapes: ``x (B, n)`` absolute states (float64, docs/design.md §2), ``target (B, 2)`` world targets,
``z (B, nz)`` internal states (docs/design.md §3, ``nz = 2d + 3``), ``u (B, m)`` torques, ``t (B,)``
steps taken in the episode, ``obs (B, obs_dim)`` observations. Rewards are maximized.

Observation (:meth:`EnvTask.observation`, ``TaskConfig.angles``): the internal state with its
relative angles ``θ̂`` (``REL_ANG``) as

- ``"wrapped"`` (default): wrapped to ``(−π, π]`` (the dynamics are 2π-periodic in each
  ``θ̂_j``: a coiled body is the same shape as its wrapped twin, docs/design.md §5);
  ``obs_dim = 2d + 3``;
- ``"raw"``: unwrapped, the plain differences ``θ_{j+1} − θ_j``; ``obs_dim = 2d + 3``;
- ``"sincos"``: ``cos θ̂_1 … cos θ̂_{d−1}, sin θ̂_1 … sin θ̂_{d−1}`` in their place;
  ``obs_dim = 3d + 2``.

The environments keep the raw internal state; the option changes only what they return.

The step (numbered as implemented):

1. Actions are cast to float64. A row with a non-finite entry terminates with
   ``NON_FINITE``; it keeps its state and its torque cost is that of the torque limit on
   every joint. Other actions are clipped to ``[-max_torque, max_torque]``. (Steps 1, 2 and 4
   are the checks of :func:`rhddp.swimmer.divergence.check_divergence`.)
2. A clipped torque beyond ``bounds.max_torque`` terminates with ``TORQUE`` (only possible
   when the action limit exceeds that bound); that swimmer keeps its state too.
3. Reward: eq. (8) at the state *before* the step, ``r(x_t, u_t)``, as in the paper's
   objective and :func:`rhddp.simulate.simulate`.
4. One RK4 step of all swimmers at once (:meth:`rhddp.swimmer.Swimmer.step`). A non-finite
   result terminates with ``NON_FINITE`` (the swimmer keeps its last finite state); then an
   angular velocity or kinetic energy beyond :class:`~rhddp.swimmer.params.DivergenceBounds`
   terminates with ``ANGULAR_VELOCITY`` / ``ENERGY`` (in that order of precedence).
5. A terminated swimmer is charged, on top of its last reward, the position term of eq. (8)
   at its final state for every step left in the episode: as if it stayed frozen there.
   All rewards are negative, so without this charge ending the episode early by diverging
   would pay.
6. Truncation once ``t`` reaches the time limit (also on a terminating step, as Gymnasium's
   ``TimeLimit`` does).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch

from rhddp.library import wrapped_difference
from rhddp.swimmer.coordinates import internal_dim, internal_slices, to_internal
from rhddp.swimmer.divergence import Divergence, check_divergence
from rhddp.swimmer.model import Swimmer
from rhddp.swimmer.params import CU, CX, DivergenceBounds
from rhddp.swimmer.reward import action_cost, target_reward

#: Observations of the relative angles (``TaskConfig.angles``, module docstring); default first.
ANGLES = ("wrapped", "raw", "sincos")

# Messages by Divergence code, for vectorised lookup.
REASONS = np.array([Divergence(c).message for c in range(len(Divergence))], dtype=object)


@dataclass(kw_only=True)
class TaskConfig:
    """Everything the environments share but the swimmer's own parameters.

    max_torque: action limit ``|τ_j| <= max_torque`` (N m); the action space's bounds.
    time_limit: episode length in seconds; truncation after ``round(time_limit / dt)`` steps.
    target_distance: ``(lo, hi)`` m, the start target's distance from the nose, uniform.
    target_angle: the target's direction is uniform within ``±target_angle`` of the
        direction the nose points; ``π`` (default) is any direction, behind included.
    shape_noise: the start's relative angles are uniform in ``±shape_noise`` (rad).
    cx, cu: reward weights of eq. (8).
    bounds: divergence bounds (terminate when exceeded).
    success_radius, success_speed: ``is_success`` when the nose is within
        ``success_radius`` m of the target and the centre of mass slower than
        ``success_speed`` m/s.
    angles: how the observation gives the relative angles: ``"wrapped"`` to ``(−π, π]``
        (default), ``"raw"`` (unwrapped) or ``"sincos"`` (module docstring).
    """

    max_torque: float = 10.0
    time_limit: float = 10.0
    target_distance: tuple[float, float] = (1.0, 4.0)
    target_angle: float = math.pi
    shape_noise: float = 0.1
    cx: float = CX
    cu: float = CU
    bounds: DivergenceBounds = field(default_factory=DivergenceBounds)
    success_radius: float = 0.3
    success_speed: float = 0.1
    angles: str = ANGLES[0]

    def __post_init__(self) -> None:
        if self.angles not in ANGLES:
            raise ValueError(f"angles must be one of {ANGLES}, got {self.angles!r}")
        for name in ("max_torque", "time_limit", "success_radius", "success_speed"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive finite number, got {v!r}")
        lo, hi = (float(v) for v in self.target_distance)
        if not 0.0 <= lo <= hi or not math.isfinite(hi):
            raise ValueError(f"target_distance must be (lo, hi) with 0 <= lo <= hi, "
                             f"got {self.target_distance!r}")
        self.target_distance = (lo, hi)
        if not 0.0 <= self.target_angle <= math.pi:
            raise ValueError(f"target_angle must lie in [0, π], got {self.target_angle!r}")
        if self.shape_noise < 0:
            raise ValueError(f"shape_noise must be >= 0, got {self.shape_noise!r}")


@dataclass
class Transition:
    """The result of :meth:`EnvTask.transition` for ``B`` swimmers.

    x: (B, n) next states (a terminated swimmer keeps its last finite state); z: (B, nz)
    their internal states; reward: (B,) float64; reason: (B,) :class:`Divergence` codes
    (0: none); terminated, truncated: (B,) bool; t: (B,) steps taken.
    """

    x: torch.Tensor
    z: torch.Tensor
    reward: np.ndarray
    reason: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    t: np.ndarray


class EnvTask:
    """The swimmer, the task's rules and the batched step (module docstring)."""

    def __init__(self, swimmer: Swimmer, config: TaskConfig) -> None:
        if swimmer.dtype != torch.float64:
            raise TypeError("the environments simulate in float64; pass a float64 Swimmer")
        self.swimmer = swimmer
        self.config = config
        self.max_steps = max(1, round(config.time_limit / swimmer.dt))
        sl = internal_slices(swimmer.n_links)
        self.Z_TARGET, self.Z_VEL, self.Z_ANGVEL = sl["TARGET"], sl["VEL"], sl["ANGVEL"]
        self.Z_REL_ANG = sl["REL_ANG"]
        extra = swimmer.n_links - 1 if config.angles == "sincos" else 0
        self.obs_dim = internal_dim(swimmer.n_links) + extra

    # ------------------------------------------------------------------ starts
    def sample_start(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """One episode's start: a swimmer at rest with its nose at the origin, heading
        uniform, relative angles uniform in ``±shape_noise``; the target at a uniform
        distance in ``target_distance`` and a uniform angle within ``±target_angle`` of the
        nose's direction. Returns ``x (n,)``, ``target (2,)`` as float64 arrays."""
        sw, cfg = self.swimmer, self.config
        d = sw.n_links
        heading = rng.uniform(-math.pi, math.pi)
        rel = rng.uniform(-cfg.shape_noise, cfg.shape_noise, size=d - 1)
        r = rng.uniform(*cfg.target_distance)
        phi = rng.uniform(-cfg.target_angle, cfg.target_angle)
        x = torch.zeros(sw.state_dim, dtype=torch.float64)
        x[sw.ANG] = heading + torch.cat((torch.zeros(1, dtype=torch.float64),
                                         torch.cumsum(torch.from_numpy(rel), 0)))
        x[sw.POS] = -sw.nose(x)
        # the nose points along −t̂_1 (docs/design.md §3)
        nose_dir = float(x[2]) + math.pi + phi
        target = np.array([r * math.cos(nose_dir), r * math.sin(nose_dir)])
        return x.numpy(), target

    def check_start(self, x, target) -> tuple[torch.Tensor, torch.Tensor]:
        """Validate user-given starts ``x (B, n)``, ``target (B, 2)`` -> float64 tensors."""
        x = torch.as_tensor(np.asarray(x, dtype=np.float64))
        target = torch.as_tensor(np.asarray(target, dtype=np.float64))
        self.swimmer.check_state(x, "options['state']")
        if target.shape != (*x.shape[:-1], 2) or not bool(torch.isfinite(target).all()):
            raise ValueError(f"options['target'] must be finite with shape "
                             f"{(*x.shape[:-1], 2)}, got {tuple(target.shape)}")
        return x, target

    def internal(self, x: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """Internal coordinates ``(B, nz)`` float64 of ``x (B, n)`` with targets ``(B, 2)``
        (relative angles unwrapped: the task's own state)."""
        return to_internal(self.swimmer, x, target, check=False)

    def observation(self, z: torch.Tensor) -> torch.Tensor:
        """The observation ``(B, obs_dim)`` float64 of internal states ``z (B, nz)``, with
        the relative angles as ``config.angles`` says (module docstring)."""
        angles = self.config.angles
        if angles == "raw":
            return z
        sl = self.Z_REL_ANG
        rel = z[:, sl]
        if angles == "wrapped":
            mid = wrapped_difference(rel, torch.zeros_like(rel), 2 * math.pi)
        else:
            mid = torch.cat((torch.cos(rel), torch.sin(rel)), -1)
        return torch.cat((z[:, :sl.start], mid, z[:, sl.stop:]), -1)

    def observe(self, x: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """The observation ``(B, obs_dim)`` of ``x (B, n)`` with targets ``(B, 2)``."""
        return self.observation(self.internal(x, target))

    def measures(self, z: torch.Tensor) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Nose-to-target distance, CoM speed and success, each ``(B,)``, from ``z (B, nz)``."""
        dist = torch.linalg.vector_norm(z[:, self.Z_TARGET], dim=-1).numpy()
        speed = torch.linalg.vector_norm(z[:, self.Z_VEL], dim=-1).numpy()
        cfg = self.config
        return dist, speed, (dist <= cfg.success_radius) & (speed <= cfg.success_speed)

    # ------------------------------------------------------------------ step
    def transition(
        self,
        x: torch.Tensor,
        z: torch.Tensor,
        target: torch.Tensor,
        t: np.ndarray,
        actions: np.ndarray,
    ) -> Transition:
        """Step ``B`` swimmers (module docstring, steps 1-6).

        Args:
            x: (B, n) states; z: (B, nz) their internal states; target: (B, 2);
            t: (B,) steps taken so far; actions: (B, m) torques, any real dtype.
        """
        sw, cfg, bounds = self.swimmer, self.config, self.config.bounds
        # bookkeeping in numpy: masked assignment on tiny torch tensors costs more than a step
        u = np.asarray(actions, dtype=np.float64).reshape(-1, sw.action_dim)
        # 1. clip the finite actions; a row with a non-finite one is charged the limit
        lim = float(cfg.max_torque)
        finite = np.isfinite(u)
        u = np.where(finite, np.minimum(np.maximum(u, -lim), lim), u)
        u_checked = torch.from_numpy(u)
        finite_u = finite.all(-1)
        if not finite_u.all():
            u = np.where(finite_u[:, None], u, lim)
        # 3. eq. (8) at the state before the step; |p| does not depend on the frame
        ut = torch.from_numpy(u)
        reward = (target_reward(z[:, self.Z_TARGET], cfg.cx) - action_cost(ut, cfg.cu)).numpy()
        # 4. one batched RK4 step of all rows (fewer operations than stepping only the rows
        # that may move); 1, 2, 4: the divergence checks, in their order of precedence
        x_next = sw.step(x, ut, check=False)
        reason = check_divergence(sw, u_checked, x_next, bounds).numpy()
        # rows stopped by their torques (1, 2) or a non-finite step keep their state
        frozen = (reason == int(Divergence.NON_FINITE)) | (reason == int(Divergence.TORQUE))
        if frozen.any():
            x_next = torch.where(torch.from_numpy(frozen)[:, None], x, x_next)
        z_next = self.internal(x_next, target)
        t_next = t + 1
        terminated = reason != 0
        # 5. charge the steps left to a terminated swimmer, frozen where it stopped
        if terminated.any():
            left = np.maximum(self.max_steps - t_next, 0).astype(np.float64)
            frozen = target_reward(z_next[:, self.Z_TARGET], cfg.cx).numpy() * left
            reward = np.where(terminated, reward + frozen, reward)
        # 6. time limit
        truncated = t_next >= self.max_steps
        return Transition(x=x_next, z=z_next, reward=reward, reason=reason.astype(np.int64),
                          terminated=terminated, truncated=truncated, t=t_next)
