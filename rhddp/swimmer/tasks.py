"""The swimmer's library tasks (docs/design.md §5): the starts and targets of its trajectory
libraries and the library builder with the swimmer's defaults.

- :func:`base_task`: the library's first trajectory, a straight swimmer at rest;
- :func:`sample_tasks`: seeded starts at rest with targets around them;
- :func:`branch_tasks`, :func:`branch_starts`: starts on earlier trajectories, new targets
  ("Branch trajectories");
- :func:`build_library`: all of them run by :func:`rhddp.receding.receding_horizon` and
  pooled into a :class:`rhddp.library.TrajectoryLibrary`.

Shapes: ``n = 4 + 2d`` absolute states, targets ``(…, 2)`` world points.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import torch

from rhddp.library import TrajectoryLibrary
from rhddp.receding import RecedingResult, concat_results, receding_horizon
from rhddp.settings import Limits, RecedingSettings
from rhddp.swimmer.system import swimmer_metadata

#: The streams of :func:`task_seed`: rest starts, branches, refinement's training episodes
#: (:func:`experiments.pipeline.refine_episodes`) and refined trajectories
#: (:func:`rhddp.refine.refined_seeds`).
REST, BRANCH = 0, 1


def task_seed(seed: int, stream: int, j: int) -> tuple[int, int]:
    """The two seeds of task ``j`` of a stream: ``(draw, noise)``, the first two words of
    ``SeedSequence([seed, stream, j])``. ``draw`` places its start and target, ``noise`` its
    cold-start controls (:func:`rhddp.receding.task_noise`): task ``j`` depends on ``(seed, j)``
    alone, so the tasks drawn for more trajectories begin with those drawn for fewer
    (docs/design.md §5, "Task seeds")."""
    a, b = np.random.SeedSequence([int(seed), int(stream), int(j)]).generate_state(2)
    return int(a), int(b)


def rest_seeds(seed: int, count: int) -> list[int]:
    """The noise seeds of :func:`sample_tasks`'s ``count`` tasks (``task_seed(seed, REST, j)``)."""
    return [task_seed(seed, REST, j)[1] for j in range(count)]


def branch_seeds(seed: int, count: int) -> list[int]:
    """The noise seeds of :func:`branch_starts`'s ``count`` tasks."""
    return [task_seed(seed, BRANCH, j)[1] for j in range(count)]


def sample_tasks(
    swimmer, count: int, *, seed: int, distance: tuple[float, float] = (2.0, 8.0),
    angle_jitter: float = 0.3,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Seeded starts and targets for extra library trajectories: ``(count, n)``, ``(count, 2)``.

    Each start is a swimmer at rest at the origin with random heading and relative angles
    jittered by ``U(−angle_jitter, angle_jitter)``; its target lies at a uniform distance in
    ``distance`` from the nose in a uniformly random direction (so ahead, aside or behind).
    Task ``j`` is drawn from its own generator (:func:`task_seed` ``(seed, REST, j)``), so the
    tasks are prefix-closed: ``sample_tasks(sw, 21, seed=s)`` is the first 21 of
    ``sample_tasks(sw, 41, seed=s)``. Their cold-start noise seeds: :func:`rest_seeds`.
    """
    if isinstance(count, bool) or not isinstance(count, int) or count < 0:
        raise ValueError(f"count must be an int >= 0, got {count!r}")
    d = swimmer.n_links
    draws = torch.empty(count, d + 2, dtype=torch.float64)  # heading, d − 1 angles, r, phi
    for j in range(count):
        g = torch.Generator().manual_seed(task_seed(seed, REST, j)[0])
        draws[j] = torch.rand(d + 2, generator=g, dtype=torch.float64)
    heading = (draws[:, 0] * 2 - 1) * torch.pi
    rel = (draws[:, 1:d] * 2 - 1) * angle_jitter
    th = heading[:, None] + torch.cat((torch.zeros(count, 1, dtype=torch.float64),
                                       torch.cumsum(rel, -1)), -1)
    x = torch.zeros(count, swimmer.state_dim, dtype=torch.float64)
    x[:, swimmer.ANG] = th
    x = x.to(swimmer.dtype)
    r = distance[0] + (distance[1] - distance[0]) * draws[:, d]
    phi = (draws[:, d + 1] * 2 - 1) * torch.pi
    off = (r[:, None] * torch.stack((phi.cos(), phi.sin()), -1)).to(swimmer.dtype)
    # the nose task by task: a batched nose can differ in the last bit with the batch's size
    nose = (torch.cat([swimmer.nose(x[j:j + 1]) for j in range(count)]) if count else
            torch.zeros(0, 2, dtype=swimmer.dtype))
    return x, nose + off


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
        sj = task_seed(seed, BRANCH, j)[0]
        x, t = branch_tasks(swimmer, states[: j + 1], 1, seed=sj, distance=distance,
                            min_step=min_step)
        xs.append(x)
        ts.append(t)
    return torch.cat(xs), torch.cat(ts)


#: The base trajectory's target directions by name, rad from straight ahead (:func:`base_task`).
BASES = {"ahead": 0.0, "aside": math.pi / 2, "behind": math.pi}


def base_task(swimmer, distance: float = 5.0, angle: float = 0.0
              ) -> tuple[torch.Tensor, torch.Tensor]:
    """The library's first trajectory: a straight swimmer at rest, target ``distance`` from the
    nose at ``angle`` (rad) from straight ahead (0: ahead, π/2: aside, π: behind)."""
    x = swimmer.straight_state(batch_shape=(1,))
    # the nose points along −x for a straight swimmer with heading 0
    ahead = torch.tensor([[-distance * math.cos(angle), -distance * math.sin(angle)]],
                         dtype=swimmer.dtype)
    return x, swimmer.nose(x) + ahead


#: How a library's trajectories are solved: ``solve(x0 (B, n), targets (B, 2), task_seeds)``
#: -> a :class:`~rhddp.receding.RecedingResult` of those ``B`` runs in that order (default:
#: :func:`rhddp.receding.receding_horizon`; a trajectory store, :mod:`experiments.store`,
#: reads the runs it has and solves the others).
Solve = Callable[[torch.Tensor, torch.Tensor, list[int]], RecedingResult]


def receding_solver(swimmer, settings: RecedingSettings | None = None, *,
                    progress: bool | None = False, limits: Limits | None = None) -> Solve:
    """The default :data:`Solve`: the tasks in one :func:`receding_horizon` batch, each run's
    cold start from its own seed; ``limits``: on the executed control (the trajectories swum
    under them, :func:`receding_horizon`)."""
    st = RecedingSettings() if settings is None else settings

    def solve(x0, targets, seeds):
        return receding_horizon(swimmer, x0, targets, st, task_seeds=seeds, progress=progress,
                                limits=limits)

    return solve


def library_tasks(swimmer, rest: int, settings: RecedingSettings, *, seed: int,
                  distance: tuple[float, float] = (2.0, 8.0), base_distance: float = 5.0,
                  base_angle: float = 0.0) -> tuple[torch.Tensor, torch.Tensor, list[int]]:
    """The first batch of :func:`build_library`: the base task (its noise seed
    ``settings.seed``) and ``rest`` rest starts (:func:`sample_tasks`, :func:`rest_seeds`):
    ``(x0 (1 + rest, n), targets (1 + rest, 2), task seeds)``."""
    x0, tg = base_task(swimmer, base_distance, base_angle)
    seeds = [int(settings.seed)]
    if rest > 0:
        xs, ts = sample_tasks(swimmer, rest, seed=seed, distance=distance)
        x0, tg = torch.cat((x0, xs)), torch.cat((tg, ts))
        seeds += rest_seeds(seed, rest)
    return x0, tg, seeds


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
    solve: Solve | None = None,
) -> tuple[TrajectoryLibrary, RecedingResult]:
    """A library of ``size`` receding-horizon trajectories: the base one (target
    ``base_distance`` from the nose at ``base_angle`` from straight ahead, :func:`base_task`)
    and ``size − 1 − branches`` from :func:`sample_tasks` (seeded), all run in one batch; then,
    with ``branches > 0``, ``branches`` more in a second batch, started on the rest starts'
    trajectories (on the base's when there are none) at steps ``>= min_step`` (default
    :func:`branch_min_step`; :func:`branch_starts`: branch ``j`` on one of the first ``j + 1``,
    seeded from ``seed``).
    Every task has its own noise seed (the base ``settings.seed``, the others
    :func:`rest_seeds` and :func:`branch_seeds`), so a trajectory does not depend on the batch
    and the libraries of one seed are nested: the library of 21 is the first 21 trajectories
    of the library of 41 (with ``branches=0``). ``solve``: how the batches are solved
    (:data:`Solve`, default :func:`receding_solver`).
    The result holds the runs in that order."""
    st = RecedingSettings() if settings is None else settings
    if isinstance(size, bool) or not isinstance(size, int) or size < 1:
        raise ValueError(f"library size must be an int >= 1, got {size!r}")
    if isinstance(branches, bool) or not isinstance(branches, int) or not 0 <= branches < size:
        raise ValueError(f"branches must be an int in [0, size) = [0, {size}) (the base "
                         f"trajectory is never a branch), got {branches!r}")
    solve = receding_solver(swimmer, st, progress=progress) if solve is None else solve
    rest = size - 1 - branches
    min_step = branch_min_step(st.steps) if min_step is None else min_step
    if branches and not 0 <= min_step < st.steps:  # fail before the first batch
        raise ValueError(f"min_step must be in [0, receding steps = {st.steps}), got "
                         f"{min_step!r}")
    x0, tg, seeds = library_tasks(swimmer, rest, st, seed=seed, distance=distance,
                                  base_distance=base_distance, base_angle=base_angle)
    res = solve(x0, tg, seeds)
    if branches:
        # branch off the rest starts (the base when there are none), so that libraries with
        # different base trajectories share their branches' sources
        src = res.X[1:] if rest > 0 else res.X
        xb, tb = branch_starts(swimmer, src, branches, seed=seed, distance=distance,
                               min_step=min_step)
        res = concat_results(res, solve(xb, tb, branch_seeds(seed, branches)))
    meta = swimmer_metadata(swimmer, cx=st.cx, cu=st.cu)
    meta.update(horizon=st.horizon, steps=st.steps, size=size, seed=seed, branches=branches)
    return res.to_library(meta), res
