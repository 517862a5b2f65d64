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
   are the checks of :func:`rhddp.swimmer.divergence.check_divergence`, in the same order:
   its compiled ``torque_code`` and ``state_codes``, called by :mod:`rhddp.envs.fast`.)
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

from rhddp.envs import fast
from rhddp.swimmer.coordinates import internal_dim, internal_slices
from rhddp.swimmer.divergence import Divergence
from rhddp.swimmer.model import Swimmer
from rhddp.swimmer.params import CU, CX, DivergenceBounds

#: Observations of the relative angles (``TaskConfig.angles``, module docstring); default first.
ANGLES = ("wrapped", "raw", "sincos")

NON_FINITE, TORQUE = int(Divergence.NON_FINITE), int(Divergence.TORQUE)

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
    """The result of :meth:`EnvTask.transition` for ``B`` swimmers, all numpy.

    x: (B, n) next states (a terminated swimmer keeps its last finite state); z: (B, nz)
    their internal states; obs: (B, obs_dim) float64 observations; measures: (B, 3)
    (:meth:`EnvTask.describe`); reward: (B,) float64; reason: (B,) :class:`Divergence` codes
    (0: none); terminated, truncated: (B,) bool; t: (B,) steps taken.
    """

    x: np.ndarray
    z: np.ndarray
    obs: np.ndarray
    measures: np.ndarray
    reward: np.ndarray
    reason: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    t: np.ndarray


class EnvTask:
    """The swimmer, the task's rules and the batched step (module docstring).

    States are float64 numpy arrays; the step runs the swimmer's compiled kernel and the
    compiled loops of :mod:`rhddp.envs.fast` (no torch tensors but for the trigonometry).
    """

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
        self.nz = internal_dim(swimmer.n_links)
        self.obs_dim = self.nz + extra
        # the constants of the compiled loops, converted once
        self._geometry = (
            torch.stack((swimmer.link_length, swimmer.link_mass, swimmer.inertia)).numpy(),
            swimmer.constants.Bt.numpy(), swimmer.total_mass, fast.ANGLE_CODES[config.angles])
        self._workspaces: dict[int, fast.Workspace] = {}
        kernel = swimmer.kernel  # the compiled RK4 step that Swimmer.step dispatches to
        self._rk4 = kernel.step if kernel is not None else self._torch_step

    def _torch_step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """A swimmer without the kernel (``backend="torch"``) steps with torch."""
        return self.swimmer.step(torch.from_numpy(x), torch.from_numpy(u), check=False).numpy()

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

    def check_start(self, x, target) -> tuple[np.ndarray, np.ndarray]:
        """Validate user-given starts ``x (B, n)``, ``target (B, 2)`` -> float64 arrays."""
        x = np.array(x, dtype=np.float64)
        target = np.array(target, dtype=np.float64)
        self.swimmer.check_state(torch.from_numpy(x), "options['state']")
        if target.shape != (*x.shape[:-1], 2) or not np.isfinite(target).all():
            raise ValueError(f"options['target'] must be finite with shape "
                             f"{(*x.shape[:-1], 2)}, got {tuple(target.shape)}")
        return x, target

    # ------------------------------------------------------------------ what is observed
    def workspace(self, B: int) -> fast.Workspace:
        """The buffers of :mod:`rhddp.envs.fast` for ``B`` swimmers, kept for the few batch
        sizes last used (the single env: always 1; a vector env: ``N`` and its live subsets)."""
        ws = self._workspaces.pop(B, None)
        if ws is None:
            ws = fast.Workspace(B, self.swimmer.n_links, self.swimmer.constants.nose_row,
                                relative=self.config.angles == "sincos")
            if len(self._workspaces) >= 4:
                del self._workspaces[next(iter(self._workspaces))]
        self._workspaces[B] = ws  # most recent last
        return ws

    def describe(self, x: np.ndarray, target: np.ndarray, ws: fast.Workspace | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``z (B, nz)`` internal states of ``x (B, n)`` with targets ``(B, 2)`` (relative
        angles unwrapped: the task's own state), the observation ``(B, obs_dim)`` float64
        with the relative angles as ``config.angles`` says (module docstring), and
        ``measures (B, 3)``: nose-to-target distance, CoM speed, kinetic energy.

        ``ws``: the :meth:`workspace` to use (default: that of ``B``)."""
        B = x.shape[0]
        ws = self.workspace(B) if ws is None else ws
        fast.angles(x, ws.ang)
        ws.trig()
        z = np.empty((B, self.nz))
        obs = np.empty((B, self.obs_dim))
        measures = np.empty((B, 3))
        fast.describe(x, target, ws.c, ws.s, ws.nose, *self._geometry, z, obs, measures)
        return z, obs, measures

    def success(self, measures: np.ndarray) -> np.ndarray:
        """``is_success`` ``(B,)`` of :meth:`describe`'s ``measures``."""
        cfg = self.config
        return (measures[:, 0] <= cfg.success_radius) & (measures[:, 1] <= cfg.success_speed)

    # ------------------------------------------------------------------ step
    def transition(
        self,
        x: np.ndarray,
        z: np.ndarray,
        target: np.ndarray,
        t: np.ndarray,
        actions: np.ndarray,
    ) -> Transition:
        """Step ``B`` swimmers (module docstring, steps 1-6).

        Args:
            x: (B, n) states; z: (B, nz) their internal states; target: (B, 2), all
            float64 and C-contiguous; t: (B,) steps taken so far; actions: (B, m) torques,
            any real dtype.
        """
        sw, cfg, bounds = self.swimmer, self.config, self.config.bounds
        u = np.asarray(actions, dtype=np.float64).reshape(-1, sw.action_dim)
        B = u.shape[0]
        ws = self.workspace(B)
        reason, reward = np.empty(B, dtype=np.int64), np.empty(B)
        # 1-2: clip (non-finite rows charged the limit), the torque checks; 3. eq. (8) at the
        # state before the step, its torch parts in place
        fast.prepare(u, z, float(cfg.max_torque), bounds.max_torque, ws.U, reason, ws.q,
                     ws.own_sum)
        ws.reward_terms()
        # 4. one batched RK4 step of all rows (fewer operations than stepping only the rows
        # that may move), the same kernel call as Swimmer.step; then the state's checks
        x_next = self._rk4(x, ws.U)
        z_next, obs, measures = self.describe(x_next, target, ws)
        terminated = np.empty(B, dtype=np.bool_)
        ended = fast.finish(x_next, measures[:, 2], sw.ANGVEL.start, bounds.max_angular_velocity,
                            bounds.max_energy, reason, ws.q, cfg.cx, cfg.cu, reward, terminated)
        t_next = t + 1
        if ended:
            # rows stopped by their torques or a non-finite step keep their state (rare: the
            # episode ends, so describing those rows twice costs nothing that matters)
            frozen = (reason == NON_FINITE) | (reason == TORQUE)
            if frozen.any():
                x_next[frozen] = x[frozen]
                z_next, obs, measures = self.describe(x_next, target, ws)
            # 5. charge the steps left to a terminated swimmer, frozen where it stopped
            left = np.maximum(self.max_steps - t_next, 0).astype(np.float64)
            p = z_next[:, self.Z_TARGET]
            charge = target_reward(p, cfg.cx) * left
            reward = np.where(terminated, reward + charge, reward)
        # 6. time limit
        truncated = t_next >= self.max_steps
        return Transition(x=x_next, z=z_next, obs=obs, measures=measures, reward=reward,
                          reason=reason, terminated=terminated, truncated=truncated, t=t_next)


def target_reward(p: np.ndarray, cx: float) -> np.ndarray:
    """:func:`rhddp.swimmer.reward.target_reward` of ``p (B, 2)`` in numpy, the same
    operations, with torch's square root (its last bit differs from numpy's)."""
    p2 = p[:, 0] * p[:, 0] + p[:, 1] * p[:, 1]
    return -cx * p2 / torch.sqrt(torch.from_numpy(p2 + 1.0)).numpy()
