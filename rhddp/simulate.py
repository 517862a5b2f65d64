"""Batched closed-loop simulation: many plants, target schedules, divergence detection.

The runner owns time: at each control step ``t`` it asks the target schedule for the targets
``(B, k)``, maps the absolute states to the system's stored coordinates, asks the controller
for actions, checks for divergence, and steps the plants that are still alive. A plant that
diverges is frozen at its last finite state and its reason is recorded; the others go on.
The system is a :class:`rhddp.system.System` or a plant with a registered adapter (the
swimmer, :func:`rhddp.system.as_system`).

Shapes: ``B`` plants, ``T`` steps; records are ``(B, T+1, n)`` states,
``(B, T, nz)`` stored states, ``(B, T, m)`` actions, ``(B, T)`` rewards / indices,
``(B, T+1, k)`` markers (the swimmer's noses).

The divergence check is the system's (:meth:`rhddp.system.System.divergence`; the swimmer's
:func:`rhddp.swimmer.divergence.check_divergence`); :class:`Divergence` is re-exported here
from :mod:`rhddp.system`, the swimmer's bounds are :class:`rhddp.swimmer.DivergenceBounds`.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass, field
from typing import Protocol

import torch

from rhddp._lazy import callable_module
from rhddp.controller import Controller
from rhddp.settings import CU, CX
from rhddp.system import Divergence, Speed, as_system


# ---------------------------------------------------------------------- targets
class TargetSchedule(Protocol):
    def __call__(self, t: int, x: torch.Tensor, nose: torch.Tensor) -> torch.Tensor:
        """Targets ``(B, k)`` at step ``t`` given the states ``x (B, n)`` and markers ``(B, k)``
        (the swimmer's noses)."""
        ...


def _rows_of(a: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """``a[index]`` for a per-plant ``(B, k)`` tensor; a shared ``(k,)`` one as it is."""
    return a[index] if a.ndim == 2 else a


@dataclass
class FixedTargets:
    """The same target for the whole episode: ``targets (B, k)`` or ``(k,)``."""

    targets: torch.Tensor

    def __call__(self, t, x, nose):
        return self.targets.to(x.dtype).expand(x.shape[0], self.targets.shape[-1])

    def change_steps(self) -> list[int]:
        return [0]

    def rows(self, index: torch.Tensor) -> FixedTargets:
        """The schedule of the plants ``index`` alone (the same targets as in the batch)."""
        return FixedTargets(_rows_of(self.targets, index))


@dataclass
class JumpingTargets:
    """Targets that jump at the given steps to surprising places relative to the swimmer.

    At each jump the new target is placed at distance ``r ~ U(radius)`` from the nose, at an
    angle ``φ ~ U(−angle, angle)`` from the direction *opposite* to the nose's heading (so
    ``angle = π`` is anywhere, small angles are behind the swimmer). Offsets are drawn at
    construction from ``seed``: the schedule is deterministic. For a planar system whose
    state entry ``heading_index`` is the marker's heading (the swimmer's ``θ_1``, entry 2).
    """

    initial: torch.Tensor
    jump_steps: tuple[int, ...]
    batch: int
    seed: int = 0
    radius: tuple[float, float] = (2.0, 5.0)
    angle: float = math.pi
    heading_index: int = 2
    _offsets: torch.Tensor = field(init=False, repr=False)
    _current: torch.Tensor | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        g = torch.Generator().manual_seed(int(self.seed))
        k = len(self.jump_steps)
        r = torch.empty(self.batch, k, dtype=torch.float64).uniform_(*self.radius, generator=g)
        phi = torch.empty(self.batch, k, dtype=torch.float64).uniform_(
            -self.angle, self.angle, generator=g
        )
        self._offsets = torch.stack((r, phi), -1)

    @property
    def offsets(self) -> torch.Tensor:
        """``(batch, len(jump_steps), 2)``: each jump's distance from the nose and angle from
        straight behind, as drawn."""
        return self._offsets

    def __call__(self, t, x, nose):
        if t == 0 or self._current is None:
            self._current = self.initial.to(x.dtype).expand(x.shape[0], 2).clone()
        if t in self.jump_steps:
            r, phi = self._offsets[:, self.jump_steps.index(t)].to(x.dtype).unbind(-1)
            # the nose points along −t̂_1; "behind" is +t̂_1
            heading = x[:, self.heading_index] + phi
            self._current = nose + r[:, None] * torch.stack(
                (torch.cos(heading), torch.sin(heading)), -1
            )
        return self._current

    def change_steps(self) -> list[int]:
        return [0, *self.jump_steps]

    def rows(self, index: torch.Tensor) -> JumpingTargets:
        """The schedule of the plants ``index`` alone: their jumps are the ones they get in
        the whole batch (the offsets drawn for it), not a new draw for ``len(index)``."""
        out = copy.copy(self)
        out.initial = _rows_of(self.initial, index)
        out.batch = int(index.numel())
        out._offsets = self._offsets[index]
        out._current = None
        return out


@dataclass
class MovingTargets:
    """A target moving on a circle ``centre + radius (cos ωt, sin ωt)`` at ``speed`` m/s."""

    centre: torch.Tensor
    radius: float = 3.0
    speed: float = 0.1
    dt: float = 0.05  # the swimmer's default control period (rhddp.swimmer.SwimmerParams.dt)

    def __call__(self, t, x, nose):
        w = self.speed / self.radius * t * self.dt
        c = self.centre.to(x.dtype).expand(x.shape[0], 2)
        return c + self.radius * torch.tensor([math.cos(w), math.sin(w)], dtype=x.dtype)

    def change_steps(self) -> list[int]:
        return [0]

    def rows(self, index: torch.Tensor) -> MovingTargets:
        """The schedule of the plants ``index`` alone."""
        return MovingTargets(_rows_of(self.centre, index), self.radius, self.speed, self.dt)


# ---------------------------------------------------------------------- simulation
@dataclass
class SimulationResult:
    """Per-step records and per-swimmer outcome of a closed-loop simulation.

    states: (B, T+1, n); internal: (B, T, nz) stored states; actions: (B, T, m); rewards:
    (B, T); targets: (B, T, k); index: (B, T) nearest library point (−1 if none); alive:
    (B, T) the plant was simulated at that step; reason: (B,) :class:`Divergence` codes;
    diverged_step: (B,) step of divergence (−1 if none); noses: (B, T+1, k) the markers
    (:meth:`rhddp.system.System.marker`); change_steps: steps at which the target schedule
    changed the target; final_speed: (B,) the plant's speed at the end
    (:class:`rhddp.system.Speed`), or None (then that of a swimmer's state layout).
    """

    states: torch.Tensor
    internal: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    targets: torch.Tensor
    index: torch.Tensor
    alive: torch.Tensor
    reason: torch.Tensor
    diverged_step: torch.Tensor
    noses: torch.Tensor
    dt: float
    change_steps: list[int]
    final_speed: torch.Tensor | None = None

    @property
    def diverged(self) -> torch.Tensor:
        return self.reason != Divergence.NONE

    def reasons(self) -> list[str]:
        return [Divergence(int(r)).message for r in self.reason]

    def rows(self, index: torch.Tensor) -> SimulationResult:
        """The records of the episodes ``index`` (a 1-D index tensor), in its order."""
        pick = {f.name: getattr(self, f.name)[index] for f in dataclasses.fields(self)
                if isinstance(getattr(self, f.name), torch.Tensor)}
        return dataclasses.replace(self, **pick)

    def metrics(self, reach_radius: float = 0.3) -> dict[str, torch.Tensor]:
        """Per-episode metrics ``(B,)``.

        final_distance: marker (nose) to target at the end; final_speed: the plant's speed at
        the end (the swimmer's CoM speed; NaN where the system has no :class:`Speed`);
        time_to_target: seconds from the last target change until the marker first came
        within ``reach_radius`` (NaN if never); total_reward: sum of rewards while alive
        (rewards are negative, so compare it only between episodes that did not diverge);
        diverged, diverged_time (s, NaN if not).
        """
        T = self.actions.shape[1]
        dist = torch.linalg.vector_norm(self.targets - self.noses[:, 1:], dim=-1)  # (B, T)
        last = max(s for s in self.change_steps if s < max(T, 1)) if self.change_steps else 0
        within = (dist[:, last:] <= reach_radius) & self.alive[:, last:]
        # steps before the first one within reach (argmax would fail on an episode of 0 steps)
        first = torch.where(within.any(1), (within.cumsum(1) == 0).sum(1).double() + 1,
                            math.nan)
        speed = self.final_speed
        if speed is None:  # a swimmer's state [pos, θ (d), v, θ̇ (d)]: its CoM velocity
            n = self.states.shape[-1]
            d = (n - 4) // 2
            speed = torch.linalg.vector_norm(self.states[:, -1, 2 + d : 4 + d], dim=-1)
        return {
            "final_distance": dist[:, -1] if T else torch.full_like(first, math.nan),
            "final_speed": speed,
            "time_to_target": first * self.dt,
            "total_reward": (self.rewards * self.alive).sum(1),
            "diverged": self.diverged,
            "diverged_time": torch.where(
                self.diverged_step >= 0, self.diverged_step.double() * self.dt, math.nan
            ),
        }


def simulate(
    swimmer,
    controller: Controller,
    x0: torch.Tensor,
    targets: TargetSchedule,
    steps: int,
    *,
    bounds=None,
    cx: float = CX,
    cu: float = CU,
    progress: bool | None = False,
) -> SimulationResult:
    """Run ``B`` plants in closed loop for ``steps`` control steps.

    Args:
        swimmer: the plant: a :class:`rhddp.system.System` or a plant with a registered
            adapter (:class:`rhddp.swimmer.Swimmer`).
        controller: maps stored states ``(B, nz)`` to a :class:`rhddp.controller.Control`.
        x0: ``(B, n)`` initial absolute states.
        targets: a target schedule (:class:`FixedTargets`, :class:`JumpingTargets`, ...).
        bounds: the system's divergence bounds (None: its defaults; the swimmer's
            :class:`rhddp.swimmer.DivergenceBounds`).
        cx, cu: the recorded reward's weights.
        progress: show a tqdm bar (``None``: only on a terminal).
    """
    from tqdm.auto import tqdm

    if steps < 0:
        raise ValueError(f"steps must be >= 0, got {steps}")
    system = as_system(swimmer)
    coords = system.coordinates
    system.check_state(x0, "x0")
    if x0.ndim != 2:
        raise ValueError(f"x0 must have shape (B, {system.state_dim}), got {tuple(x0.shape)}")
    B, n = x0.shape
    m, nz, k = system.action_dim, coords.stored_dim, coords.target_dim
    dt = system.dtype
    states = x0.new_zeros(B, steps + 1, n)
    noses = x0.new_zeros(B, steps + 1, k)
    internal = x0.new_full((B, steps, nz), math.nan)
    actions = x0.new_full((B, steps, m), math.nan)
    rewards = x0.new_zeros(B, steps)
    tg = x0.new_zeros(B, steps, k)
    index = torch.full((B, steps), -1, dtype=torch.long)
    alive_rec = torch.zeros(B, steps, dtype=torch.bool)
    reason = torch.zeros(B, dtype=torch.long)
    div_step = torch.full((B,), -1, dtype=torch.long)
    x = x0.clone()
    states[:, 0] = x
    noses[:, 0] = system.marker(x)
    alive = torch.ones(B, dtype=torch.bool)

    def kill(why: torch.Tensor, t: int) -> None:
        """Stop the live plants with a divergence code ``why (B,)`` at step ``t``."""
        new = (why != Divergence.NONE) & alive
        reason[new] = why[new]
        div_step[new] = t
        alive.logical_and_(~new)

    disable = None if progress is None else not progress
    for t in tqdm(range(steps), disable=disable, desc="simulate", leave=False):
        nose = noses[:, t]
        target = targets(t, x, nose).to(dt)
        tg[:, t] = target
        if not bool(alive.any()):
            continue
        z = coords.to_stored(x, target)
        out = controller(z)
        u = out.u.to(dt)
        kill(system.divergence(u, None, bounds), t)  # torques: may it step at all?
        act = alive.clone()
        alive_rec[:, t] = act
        internal[act, t] = z[act]
        actions[act, t] = u[act]
        index[act, t] = out.index[act].long() if out.index.numel() else -1
        rewards[act, t] = system.reward(x[act], u[act], target[act], cx, cu)
        x_next = x.clone()
        if bool(act.any()):
            x_next[act] = system.step(x[act], u[act])
        kill(torch.where(act, system.divergence(u, x_next, bounds), 0), t)
        x = torch.where(alive[:, None], x_next, x)
        states[:, t + 1] = x
        noses[:, t + 1] = system.marker(x)

    change = targets.change_steps() if hasattr(targets, "change_steps") else [0]
    return SimulationResult(
        states=states, internal=internal, actions=actions, rewards=rewards, targets=tg,
        index=index, alive=alive_rec, reason=reason, diverged_step=div_step, noses=noses,
        dt=system.dt, change_steps=list(change),
        final_speed=(system.speed(states[:, -1]) if isinstance(system, Speed) else
                     torch.full((B,), math.nan, dtype=x0.dtype)),
    )


callable_module(__name__, simulate)  # ``rhddp.simulate(...)`` is this module's simulate()
