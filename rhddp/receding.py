"""Receding-horizon DDP (paper §2.3, docs/design.md §5), in internal coordinates.

From ``x[1]`` solve the ``N``-step problem; keep the local model at its first step
``(z, u, k, K, V0, V_z, V_zz)``; apply ``u[1]`` to the plant; warm-start the next problem with
the shifted controls ``[u[2] … u[N], u[N]]``; re-solve (1–2 sweeps); repeat. All problems are
posed in internal coordinates (:class:`rhddp.problem.SwimmerTask` with
``coordinates="internal"``), so the kept models do not depend on where the swimmer is or
which way it faces. ``B`` runs (different starts and targets) advance together: each DDP call
solves all of them at once.

Shapes: ``B`` runs, ``T`` receding steps, horizon ``N``; ``n`` absolute and ``nz = 2d+3``
internal state dimensions, ``m = d − 1`` torques.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import torch

from rhddp.controller import Control, apply_limits
from rhddp.ddp import DDPStatus, ModelCache, solve
from rhddp.library import TrajectoryLibrary, swimmer_metadata
from rhddp.settings import Limits, RecedingSettings, default_ddp  # noqa: F401 (re-exported)
from rhddp.swimmer.coordinates import internal_dim, to_internal
from rhddp.swimmer.task import SwimmerTask

_STATUS = list(DDPStatus)


@dataclass
class RecedingResult:
    """A batch of receding-horizon trajectories and the local models kept along them.

    X: (B, T+1, n) absolute plant states; Z: (B, T+1, nz) internal states; U: (B, T, m)
    applied torques; targets: (B, 2) world targets; k: (B, T, m), K: (B, T, m, nz),
    V0: (B, T), Vz: (B, T, nz), Vzz: (B, T, nz, nz) the kept models at ``Z[:, :T]``;
    sweeps: (B, T) DDP iterations of each solve; status: (B, T) index into
    ``list(DDPStatus)``; plans: receding step -> (B, N+1, nz) internal plan and
    plans_abs: receding step -> (B, N+1, n) the same plan placed at the plant's pose.
    """

    X: torch.Tensor
    Z: torch.Tensor
    U: torch.Tensor
    targets: torch.Tensor
    k: torch.Tensor
    K: torch.Tensor
    V0: torch.Tensor
    Vz: torch.Tensor
    Vzz: torch.Tensor
    sweeps: torch.Tensor
    status: torch.Tensor
    plans: dict[int, torch.Tensor]
    plans_abs: dict[int, torch.Tensor]

    def statuses(self) -> list[list[DDPStatus]]:
        return [[_STATUS[i] for i in row] for row in self.status.tolist()]

    def stationary(self) -> torch.Tensor:
        """``(B,)`` bool: the runs whose swimmer never moved (:func:`stationary`)."""
        return stationary(self.U, _target_distance(self.Z))

    def to_library(self, metadata: dict, *, trajectory_offset: int = 0) -> TrajectoryLibrary:
        """Pool the kept models of all runs (one trajectory id per run)."""
        B, T = self.U.shape[:2]
        nz = self.Z.shape[-1]
        ids = torch.arange(B).repeat_interleave(T) + trajectory_offset
        return TrajectoryLibrary(
            z=self.Z[:, :T].reshape(B * T, nz), u=self.U.reshape(B * T, -1),
            K=self.K.reshape(B * T, -1, nz), V0=self.V0.reshape(B * T),
            Vz=self.Vz.reshape(B * T, nz), Vzz=self.Vzz.reshape(B * T, nz, nz),
            trajectory=ids, metadata=dict(metadata),
        )


def _task(swimmer, st: RecedingSettings) -> SwimmerTask:
    return SwimmerTask(swimmer, cx=st.cx, cu=st.cu, coordinates="internal",
                       reward=st.reward_form)


def _cold_start(swimmer, B: int, st: RecedingSettings, noise: float | None = None,
                seed: int | None = None) -> torch.Tensor:
    g = torch.Generator().manual_seed(int(st.seed if seed is None else seed))
    U = torch.randn(B, st.horizon, swimmer.action_dim, generator=g, dtype=torch.float64)
    return ((st.init_noise if noise is None else noise) * U).to(swimmer.dtype)


#: A trajectory or plan is *stationary* when its largest torque is at most
#: ``STATIONARY_TORQUE`` (N m) **and** its nose came at most ``STATIONARY_PROGRESS`` (m)
#: closer to the target. Swimming torques are O(1) N m and a swimming N = 40 plan gains
#: 0.06-1.3 m (3-10 links); a plan stuck at the straight start has torques of 1e-10-1e-4 and
#: gains nothing, so both thresholds sit orders of magnitude from either case.
STATIONARY_TORQUE = 1e-3
STATIONARY_PROGRESS = 1e-3
#: Std (N m, the swimming torques' scale) of the seeded controls a stationary cold solve is
#: solved again from.
RESTART_NOISE = 1.0


def stationary(U: torch.Tensor, distance: torch.Tensor) -> torch.Tensor:
    """Which trajectories never moved: ``(B,)`` bool from torques ``U (B, T, m)`` and
    nose-to-target distances ``distance (B, T+1)`` (:data:`STATIONARY_TORQUE`,
    :data:`STATIONARY_PROGRESS`)."""
    tiny = U.abs().flatten(1).amax(1) <= STATIONARY_TORQUE
    no_progress = distance[:, 0] - distance[:, -1] <= STATIONARY_PROGRESS
    return tiny & no_progress


def _target_distance(Z: torch.Tensor) -> torch.Tensor:
    """Nose-to-target distances ``(..., T)`` of internal states ``Z (..., T, nz)``."""
    return torch.linalg.vector_norm(Z[..., :2], dim=-1)


def _cold_solve(task, z0: torch.Tensor, U0: torch.Tensor, settings, st: RecedingSettings,
                cache: ModelCache):
    """The first solve, and again from :data:`RESTART_NOISE` controls (seeded by
    ``st.seed + 1``) for the problems whose plan is :func:`stationary`; a re-solve is kept
    where it earns more reward. A straight swimmer at rest aimed at its target is a symmetric
    point of the reward, where every derivative with respect to the torques vanishes: from
    exactly zero controls (``init_noise = 0``) DDP stops there at once. (Below a horizon of
    about 1.6 s, N ~ 32 at dt = 0.05 for 3 links, standing still is the finite-horizon optimum
    itself: DDP returns to it from any start, a swimming gait included, and the run reports
    that its swimmer never moved.)"""
    res = solve(task, z0, U0, settings, cache=cache)
    still = stationary(res.U, _target_distance(res.X)).nonzero().flatten()
    if not len(still):
        return res
    U1 = _cold_start(task.swimmer, len(z0), st, noise=RESTART_NOISE, seed=int(st.seed) + 1)
    alt = solve(task, z0[still], U1[still], settings)
    J = res.total_reward[still]
    better = alt.total_reward > J + 1e-9 * (1 + J.abs())  # not a rounding-level tie
    rows, keep = still[better], better.nonzero().flatten()
    for name in ("X", "U", "k", "K", "V0", "Vx", "Vxx", "total_reward", "mu"):
        getattr(res, name)[rows] = getattr(alt, name)[keep]
    res.iterations[rows] = res.iterations[rows] + alt.iterations[keep]
    for r, j in zip(rows.tolist(), keep.tolist(), strict=True):
        res.status[r] = alt.status[j]
    return res


def plan_in_world(swimmer, x: torch.Tensor, U: torch.Tensor) -> torch.Tensor:
    """Absolute states ``(B, N+1, n)`` from ``x (B, n)`` under the controls ``U (B, N, m)``.

    By rigid-motion equivariance this is the internal plan placed at the plant's pose.
    """
    X = [x]
    for k in range(U.shape[1]):
        X.append(swimmer.step(X[-1], U[:, k], check=False))
    return torch.stack(X, 1)


def warm_mu(res, st: RecedingSettings) -> torch.Tensor | None:
    """The next warm re-solve's ``mu_fallback`` (:attr:`RecedingSettings.warm_regularization`):
    ``res.mu`` where that solve ended damped (``mu > mu_min``), else 0 (no fallback); None when
    the setting is off (the solver's default)."""
    if not st.warm_regularization:
        return None
    return torch.where(res.mu > st.ddp.mu_min, res.mu, torch.zeros_like(res.mu))


def shift(U: torch.Tensor) -> torch.Tensor:
    """Warm start: ``[u[2] … u[N], u[N]]`` for ``U (B, N, m)``."""
    return torch.cat((U[:, 1:], U[:, -1:]), 1)


def receding_horizon(
    swimmer,
    x0: torch.Tensor,
    targets: torch.Tensor,
    settings: RecedingSettings | None = None,
    *,
    U0: torch.Tensor | None = None,
    limits: Limits | None = None,
    progress: bool | None = False,
) -> RecedingResult:
    """Run ``B`` receding-horizon DDP trajectories together.

    Args:
        swimmer: :class:`rhddp.swimmer.Swimmer` (the plant and the model).
        x0: ``(B, n)`` absolute start states.
        targets: ``(B, 2)`` or ``(2,)`` world targets, fixed during the run.
        settings: :class:`RecedingSettings`.
        U0: ``(B, N, m)`` controls for the cold start (default: seeded small noise).
        limits: optional :class:`Limits` on the *executed* torque: each step applies
            ``apply_limits(u[0])`` to the plant and records it as the step's control, so the
            trajectory is one the limited swimmer swims; the plans (and the gains ``K``)
            stay the unconstrained solver's. ``None``: the solver's ``u[0]``.
        progress: tqdm bar over receding steps (``None``: only on a terminal).
    """
    from tqdm.auto import tqdm

    st = RecedingSettings() if settings is None else settings
    swimmer.check_state(x0, "x0")
    if x0.ndim != 2:
        raise ValueError(f"x0 must have shape (B, {swimmer.state_dim}), got {tuple(x0.shape)}")
    B, n = x0.shape
    targets = torch.as_tensor(targets, dtype=swimmer.dtype).expand(B, 2).clone()
    N, T, m = st.horizon, st.steps, swimmer.action_dim
    nz = internal_dim(swimmer.n_links)
    task = _task(swimmer, st)
    U = _cold_start(swimmer, B, st) if U0 is None else U0.to(swimmer.dtype).clone()
    if U.shape != (B, N, m):
        raise ValueError(f"U0 must have shape {(B, N, m)}, got {tuple(U.shape)}")
    cold = dataclasses.replace(st.ddp, max_iterations=st.first_iterations)
    warm = dataclasses.replace(st.ddp, max_iterations=st.warm_iterations)

    new = x0.new_zeros
    X, Z = new(B, T + 1, n), new(B, T + 1, nz)
    Ua, k, K = new(B, T, m), new(B, T, m), new(B, T, m, nz)
    V0, Vz, Vzz = new(B, T), new(B, T, nz), new(B, T, nz, nz)
    sweeps = torch.zeros(B, T, dtype=torch.long)
    status = torch.zeros(B, T, dtype=torch.long)
    plans: dict[int, torch.Tensor] = {}
    plans_abs: dict[int, torch.Tensor] = {}
    x = x0.clone()
    X[:, 0] = x
    Z[:, 0] = to_internal(swimmer, x, targets, check=False)
    cache = ModelCache()  # the plant is the model: each re-solve reuses N-1 steps of the model
    mu_fallback = None
    for t in tqdm(range(T), disable=None if progress is None else not progress,
                  desc="receding horizon", leave=False):
        res = (_cold_solve(task, Z[:, t], U, cold, st, cache) if t == 0 else
               solve(task, Z[:, t], U, warm, cache=cache, mu_fallback=mu_fallback))
        mu_fallback = warm_mu(res, st)
        u = apply_limits(res.U[:, 0], Z[:, t], limits, swimmer.n_links)
        Ua[:, t], k[:, t], K[:, t] = u, res.k[:, 0], res.K[:, 0]
        V0[:, t], Vz[:, t], Vzz[:, t] = res.V0[:, 0], res.Vx[:, 0], res.Vxx[:, 0]
        sweeps[:, t] = res.iterations
        status[:, t] = torch.tensor([_STATUS.index(s) for s in res.status])
        if t in st.plan_steps:
            plans[t] = res.X.clone()
            plans_abs[t] = plan_in_world(swimmer, x, res.U)
        x = swimmer.step(x, u, check=False)
        X[:, t + 1] = x
        Z[:, t + 1] = to_internal(swimmer, x, targets, check=False)
        U = shift(res.U)
    return RecedingResult(
        X=X, Z=Z, U=Ua, targets=targets, k=k, K=K, V0=V0, Vz=Vz, Vzz=Vzz, sweeps=sweeps,
        status=status, plans=plans, plans_abs=plans_abs,
    )


# ---------------------------------------------------------------------- libraries
def sample_tasks(
    swimmer, count: int, *, seed: int, distance: tuple[float, float] = (2.0, 8.0),
    angle_jitter: float = 0.3,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Seeded starts and targets for extra library trajectories: ``(count, n)``, ``(count, 2)``.

    Each start is a swimmer at rest at the origin with random heading and relative angles
    jittered by ``U(−angle_jitter, angle_jitter)``; its target lies at a uniform distance in
    ``distance`` from the nose in a uniformly random direction (so ahead, aside or behind).
    """
    g = torch.Generator().manual_seed(int(seed))
    dt = swimmer.dtype
    uni = lambda *s: torch.rand(*s, generator=g, dtype=torch.float64)  # noqa: E731
    heading = (uni(count) * 2 - 1) * torch.pi
    rel = (uni(count, swimmer.n_links - 1) * 2 - 1) * angle_jitter
    th = heading[:, None] + torch.cat((torch.zeros(count, 1, dtype=torch.float64),
                                       torch.cumsum(rel, -1)), -1)
    x = torch.zeros(count, swimmer.state_dim, dtype=torch.float64)
    x[:, swimmer.ANG] = th
    x = x.to(dt)
    r = distance[0] + (distance[1] - distance[0]) * uni(count)
    phi = (uni(count) * 2 - 1) * torch.pi
    targets = swimmer.nose(x) + (r[:, None] * torch.stack((phi.cos(), phi.sin()), -1)).to(dt)
    return x, targets


def branch_tasks(
    swimmer, states: torch.Tensor, count: int, *, seed: int,
    distance: tuple[float, float] = (2.0, 8.0), min_step: int = 20,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Seeded starts *on* earlier trajectories, with new targets: ``(count, n)``, ``(count, 2)``.

    ``states (B, S, n)``: the plant states of ``B`` runs (``RecedingResult.X``, ``S = T + 1``).
    Each start is ``states[b, t]`` of a uniformly drawn run ``b`` and step ``t`` in
    ``[min_step, S − 1)`` (never a run's last state): a swimmer already swimming, often fast,
    which a start at rest (:func:`sample_tasks`) never is. Its new target lies at a uniform
    distance in ``distance`` from the nose in a uniformly random direction, the way a user drags
    the target away from a swimming swimmer (docs/design.md §5, "Branch trajectories").
    """
    if not isinstance(states, torch.Tensor) or states.ndim != 3:
        raise ValueError(f"states must be a (B, S, n) tensor of runs' plant states, got "
                         f"{getattr(states, 'shape', type(states).__name__)}")
    B, S = states.shape[:2]
    if isinstance(count, bool) or not isinstance(count, int) or count < 0:
        raise ValueError(f"count must be an int >= 0, got {count!r}")
    if (isinstance(min_step, bool) or not isinstance(min_step, int)
            or not 0 <= min_step < S - 1):
        raise ValueError(f"min_step must be an int in [0, {S - 1}) (the runs' steps with a "
                         f"next state), got {min_step!r}")
    g = torch.Generator().manual_seed(int(seed))
    run = torch.randint(B, (count,), generator=g)
    step = torch.randint(min_step, S - 1, (count,), generator=g)
    x = states[run, step]
    r = distance[0] + (distance[1] - distance[0]) * torch.rand(count, generator=g,
                                                               dtype=torch.float64)
    phi = (torch.rand(count, generator=g, dtype=torch.float64) * 2 - 1) * torch.pi
    targets = swimmer.nose(x) + (r[:, None] * torch.stack((phi.cos(), phi.sin()), -1)).to(x.dtype)
    return x.clone(), targets


#: Branch trajectories start at a step >= this (past the start-up from rest) of their source
#: runs, or at half the runs' steps when those are shorter (:func:`branch_min_step`).
BRANCH_MIN_STEP = 20


def branch_min_step(steps: int) -> int:
    """The first step a branch may start at on runs of ``steps`` receding steps:
    ``min(BRANCH_MIN_STEP, steps // 2)``."""
    return min(BRANCH_MIN_STEP, steps // 2)


def branch_starts(
    swimmer, states: torch.Tensor, count: int, *, seed: int,
    distance: tuple[float, float] = (2.0, 8.0), min_step: int = 20,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The branches of a library: ``(count, n)`` starts and ``(count, 2)`` targets, branch ``j``
    (from 0) drawn by :func:`branch_tasks` on the first ``j + 1`` runs of ``states (B, S, n)``
    only, with its own seed from ``(seed, j)``.

    So a library's extras in the order rest 0, branch 0, rest 1, branch 1, … are
    prefix-closed: every prefix holds the runs its branches start on, and the branches drawn
    for more runs begin with those drawn for fewer (the divergence study's nested libraries,
    docs/design.md §5, "Branch trajectories").
    """
    if isinstance(count, bool) or not isinstance(count, int) or count < 0:
        raise ValueError(f"count must be an int >= 0, got {count!r}")
    n = swimmer.state_dim
    xs, ts = [torch.empty(0, n, dtype=states.dtype)], [torch.empty(0, 2, dtype=states.dtype)]
    for j in range(count):
        sj = int(np.random.SeedSequence([int(seed), 1, j]).generate_state(1)[0])
        x, t = branch_tasks(swimmer, states[: j + 1], 1, seed=sj, distance=distance,
                            min_step=min_step)
        xs.append(x)
        ts.append(t)
    return torch.cat(xs), torch.cat(ts)


def concat_results(a: RecedingResult, b: RecedingResult) -> RecedingResult:
    """Two batches of the same receding steps and horizon as one (runs of ``a`` first)."""
    if a.U.shape[1] != b.U.shape[1]:
        raise ValueError(f"cannot concatenate results of {a.U.shape[1]} and {b.U.shape[1]} "
                         f"receding steps")
    fields = {}
    for f in dataclasses.fields(RecedingResult):
        va, vb = getattr(a, f.name), getattr(b, f.name)
        if isinstance(va, dict):
            fields[f.name] = {k: torch.cat((va[k], vb[k])) for k in va if k in vb}
        else:
            fields[f.name] = torch.cat((va, vb))
    return RecedingResult(**fields)


def base_task(swimmer, distance: float = 5.0, angle: float = 0.0
              ) -> tuple[torch.Tensor, torch.Tensor]:
    """The library's first trajectory: a straight swimmer at rest, target ``distance`` from the
    nose at ``angle`` (rad) from straight ahead (0: ahead, π/2: aside, π: behind)."""
    x = swimmer.straight_state(batch_shape=(1,))
    # the nose points along −x for a straight swimmer with heading 0
    ahead = torch.tensor([[-distance * math.cos(angle), -distance * math.sin(angle)]],
                         dtype=swimmer.dtype)
    return x, swimmer.nose(x) + ahead


def build_library(
    swimmer,
    size: int,
    settings: RecedingSettings | None = None,
    *,
    seed: int = 0,
    distance: tuple[float, float] = (2.0, 8.0),
    base_distance: float = 5.0,
    base_angle: float = 0.0,
    branches: int = 0,
    min_step: int | None = None,
    progress: bool | None = False,
) -> tuple[TrajectoryLibrary, RecedingResult]:
    """A library of ``size`` receding-horizon trajectories: the base one (target
    ``base_distance`` from the nose at ``base_angle`` from straight ahead, :func:`base_task`)
    and ``size − 1 − branches`` from :func:`sample_tasks` (seeded), all run in one batch; then,
    with ``branches > 0``, ``branches`` more in a second batch, started on the rest starts'
    trajectories (on the base's when there are none) at steps ``>= min_step`` (default
    :func:`branch_min_step`; :func:`branch_starts`: branch ``j`` on one of the first ``j + 1``,
    seeded from ``seed``).
    The result holds the runs in that order."""
    st = RecedingSettings() if settings is None else settings
    if size < 1:
        raise ValueError(f"library size must be >= 1, got {size}")
    if isinstance(branches, bool) or not isinstance(branches, int) or not 0 <= branches < size:
        raise ValueError(f"branches must be an int in [0, size) = [0, {size}) (the base "
                         f"trajectory is never a branch), got {branches!r}")
    rest = size - 1 - branches
    x0, tg = base_task(swimmer, base_distance, base_angle)
    if rest > 0:
        xs, ts = sample_tasks(swimmer, rest, seed=seed, distance=distance)
        x0, tg = torch.cat((x0, xs)), torch.cat((tg, ts))
    min_step = branch_min_step(st.steps) if min_step is None else min_step
    if branches and not 0 <= min_step < st.steps:  # fail before the first batch
        raise ValueError(f"min_step must be in [0, receding steps = {st.steps}), got "
                         f"{min_step!r}")
    res = receding_horizon(swimmer, x0, tg, st, progress=progress)
    if branches:
        # branch off the rest starts (the base when there are none), so that libraries with
        # different base trajectories share their branches' sources
        src = res.X[1:] if rest > 0 else res.X
        xb, tb = branch_starts(swimmer, src, branches, seed=seed, distance=distance,
                               min_step=min_step)
        res = concat_results(res, receding_horizon(swimmer, xb, tb, st, progress=progress))
    meta = swimmer_metadata(swimmer, cx=st.cx, cu=st.cu)
    meta.update(horizon=st.horizon, steps=st.steps, size=size, seed=seed, branches=branches)
    return res.to_library(meta), res


# ---------------------------------------------------------------------- online MPC
class MPCController:
    """Online receding-horizon DDP as a controller (same interface as the library's).

    Each call solves the ``N``-step problem from the given internal states, warm-started by
    the previous call's shifted controls (cold start on the first call or when the batch
    size changes), and returns the first control.
    """

    def __init__(
        self, swimmer, settings: RecedingSettings | None = None, limits: Limits | None = None
    ) -> None:
        self.swimmer = swimmer
        self.settings = RecedingSettings() if settings is None else settings
        self.limits = limits
        self.task = _task(swimmer, self.settings)
        self.U: torch.Tensor | None = None
        self.last_sweeps: torch.Tensor | None = None
        self.cache = ModelCache()
        self.mu_fallback: torch.Tensor | None = None

    def reset(self) -> None:
        self.U = None
        self.mu_fallback = None
        self.cache.clear()

    def __call__(self, z: torch.Tensor) -> Control:
        st = self.settings
        B = z.shape[0]
        cold = self.U is None or self.U.shape[0] != B
        U = _cold_start(self.swimmer, B, st) if cold else self.U
        its = st.first_iterations if cold else st.warm_iterations
        settings = dataclasses.replace(st.ddp, max_iterations=its)
        z = z.to(self.swimmer.dtype)
        # a cold plan that never moves is solved again from seeded noise, as the first step
        # of receding_horizon is (_cold_solve)
        res = (_cold_solve(self.task, z, U, settings, st, self.cache) if cold
               else solve(self.task, z, U, settings, cache=self.cache,
                          mu_fallback=self.mu_fallback))
        self.U = shift(res.U)
        self.mu_fallback = warm_mu(res, st)
        self.last_sweeps = res.iterations
        u = apply_limits(res.U[:, 0], z, self.limits, self.swimmer.n_links)
        return Control(u=u, index=torch.full((B,), -1, dtype=torch.long))
