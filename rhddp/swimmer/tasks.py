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

import numpy as np
import torch

from rhddp.library import TrajectoryLibrary
from rhddp.receding import RecedingResult, concat_results, receding_horizon
from rhddp.settings import RecedingSettings
from rhddp.swimmer.system import swimmer_metadata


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


