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

import dataclasses
import math
from collections.abc import Callable

import numpy as np
import torch

from rhddp.library import TrajectoryLibrary
from rhddp.receding import RecedingResult, concat_results, receding_horizon
from rhddp.settings import Limits, RecedingSettings, RefineSettings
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
    return x, swimmer.nose(x) + off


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


#: The receding horizon (steps of ``dt``) of :func:`build_library`'s trajectories from
#: :data:`LONG_HORIZON_FROM_LINKS` links on (:func:`library_settings`): 4 s, twice the paper's
#: 2 s (:class:`rhddp.settings.RecedingSettings`' default, kept below). At 10 links a 2 s
#: horizon swims too slowly for targets that jump far away (docs/design.md §5, "The library's
#: horizon").
LONG_HORIZON = 80
#: From this many links on :func:`build_library` solves its trajectories at
#: :data:`LONG_HORIZON` by default: past 7 and 8, where it did not pay, and short of 10, where
#: it did (9 links was not measured; docs/design.md §5, "The library's horizon").
LONG_HORIZON_FROM_LINKS = 9


def library_settings(swimmer, **changes) -> RecedingSettings:
    """:func:`build_library`'s receding settings for ``swimmer`` when it is given none:
    :class:`rhddp.settings.RecedingSettings`' defaults with the horizon :data:`LONG_HORIZON`
    from :data:`LONG_HORIZON_FROM_LINKS` links on, then ``changes`` (any of its fields:
    ``library_settings(sw, steps=150)`` keeps the swimmer's default horizon and sets the
    rest)."""
    fields = {f.name for f in dataclasses.fields(RecedingSettings)}
    bad = sorted(set(changes) - fields)
    if bad:
        raise ValueError(f"library_settings: not a RecedingSettings field: {', '.join(bad)}")
    if int(swimmer.n_links) >= LONG_HORIZON_FROM_LINKS:
        changes = {"horizon": LONG_HORIZON, **changes}
    return RecedingSettings(**changes)


def receding_solver(swimmer, settings: RecedingSettings | None = None, *,
                    progress: bool | None = False, limits: Limits | None = None) -> Solve:
    """The default :data:`Solve`: the tasks in one :func:`receding_horizon` batch, each run's
    cold start from its own seed; ``limits``: on the executed control (the trajectories swum
    under them, :func:`receding_horizon`); ``settings`` None: :func:`library_settings`."""
    st = library_settings(swimmer) if settings is None else settings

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


#: The training episodes' schedule of :func:`jump_episodes` (the divergence study's surprise
#: jumps, docs/design.md §5): first target 3-6 m from the nose in any direction, then at
#: steps 150 and 250 a jump to 2-5 m from the nose within 1 rad of straight behind; 400 steps.
JUMP_DISTANCE = (3.0, 6.0)
JUMP_STEPS = (150, 250)
JUMP_RADIUS = (2.0, 5.0)
JUMP_ANGLE = 1.0
JUMP_EPISODE_STEPS = 400
#: The seed stream of refinement's training episodes (beside :func:`task_seed`'s ``REST`` and
#: ``BRANCH``): round ``r`` draws from ``SeedSequence([seed, TRAINING, r])``
#: (:func:`jump_episodes`, :func:`experiments.pipeline.refine_episodes`).
TRAINING = 2


def surprise_starts(swimmer, count: int, *, seed: int,
                    distance: tuple[float, float] = JUMP_DISTANCE, angle: float = math.pi
                    ) -> tuple[torch.Tensor, torch.Tensor]:
    """Episode starts: ``count`` straight swimmers at rest ``(count, n)`` and their first
    targets ``(count, 2)``, each at a distance uniform in ``distance`` from the nose, in a
    direction uniform within ``±angle`` (rad) of straight ahead, from ``torch`` generator
    ``seed`` (the pipeline's episodes, :func:`experiments.pipeline.episode_starts`)."""
    g = torch.Generator().manual_seed(int(seed))
    x0 = swimmer.straight_state(batch_shape=(count,))
    lo, hi = distance
    r = lo + (hi - lo) * torch.rand(count, generator=g, dtype=torch.float64)
    phi = (2 * torch.rand(count, generator=g, dtype=torch.float64) - 1) * angle
    # the nose points along −t̂_1 = (−1, 0) for a straight swimmer with heading 0
    ahead = torch.stack((-torch.cos(phi), -torch.sin(phi)), -1)
    return x0, swimmer.nose(x0) + (r[:, None] * ahead).to(swimmer.dtype)


def jump_episodes(swimmer, count: int = 64, *, seed: int = 0,
                  steps: int = JUMP_EPISODE_STEPS, distance: tuple[float, float] = JUMP_DISTANCE,
                  angle: float = math.pi, jump_steps: tuple[int, ...] = JUMP_STEPS,
                  jump_radius: tuple[float, float] = JUMP_RADIUS, jump_angle: float = JUMP_ANGLE):
    """Refinement's training episodes (:data:`rhddp.refine.Episodes`): round ``r`` draws
    ``count`` episodes of ``steps`` steps, :func:`surprise_starts` and
    :class:`rhddp.simulate.JumpingTargets` (``jump_steps``, ``jump_radius``, ``jump_angle``),
    from the two seeds ``SeedSequence([seed, 2, r]).spawn(2)`` (the pipeline's
    :func:`experiments.pipeline.refine_episodes` with the divergence study's targets)."""
    from rhddp.simulate import JumpingTargets

    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise ValueError(f"count (training episodes) must be an int >= 1, got {count!r}")

    def episodes(r: int):
        start_seed, jump_seed = (int(q.generate_state(1)[0]) for q in
                                 np.random.SeedSequence([int(seed), TRAINING, int(r)]).spawn(2))
        x0, first = surprise_starts(swimmer, count, seed=start_seed, distance=distance,
                                    angle=angle)
        return x0, JumpingTargets(first, jump_steps=tuple(jump_steps), batch=count,
                                  seed=jump_seed, radius=tuple(jump_radius),
                                  angle=jump_angle), steps

    return episodes


#: :func:`build_library`'s default growth: along the default ladder, half of each step refined
#: on 64 training episodes (:class:`rhddp.settings.RefineSettings`).
DEFAULT_REFINE = RefineSettings()
#: The limits :func:`build_library` swims a library of :data:`LIMITED_FROM_LINKS` or more links
#: under by default, and places its refined starts under: the paper's 2 rad/s angular-velocity
#: limit (docs/design.md §5, "A library of the limited swimmer"). ``limits=Limits()``: none.
LIBRARY_LIMITS = Limits(angular_velocity=2.0)
#: From this many links on, :func:`build_library` swims under :data:`LIBRARY_LIMITS` by
#: default: at 4, 5 and 10 links such libraries reached the last target more often under the
#: limit than the ones swum without limits, and without it no more than 0.4 points less often
#: from 21 trajectories on; at 3 links 4-8 points less often without it
#: (docs/studies/library_growth.md, "Gain cap; libraries of the limited swimmer").
LIMITED_FROM_LINKS = 4


def default_limits(swimmer) -> Limits:
    """:func:`build_library`'s default limits for ``swimmer``: :data:`LIBRARY_LIMITS` from
    :data:`LIMITED_FROM_LINKS` links on, none (``Limits()``) below."""
    if int(swimmer.n_links) >= LIMITED_FROM_LINKS:
        return dataclasses.replace(LIBRARY_LIMITS)
    return Limits()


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
    refine: RefineSettings | None = DEFAULT_REFINE,
    episodes=None,
    progress: bool | None = False,
    solve: Solve | None = None,
    choose=None,
    limits: Limits | None = None,
) -> tuple[TrajectoryLibrary, RecedingResult]:
    """A library of ``size`` receding-horizon trajectories, grown and refined by default, and
    from 4 links on swum under the 2 rad/s angular-velocity limit by default.

    ``settings``: the trajectories' receding settings; None: :func:`library_settings` (the
    horizon of :data:`LONG_HORIZON` = 4 s from :data:`LONG_HORIZON_FROM_LINKS` links on, the
    paper's 2 s below; ``library_settings(swimmer, steps=150)`` changes other fields and keeps
    that horizon).

    The base trajectory (target ``base_distance`` from the nose at ``base_angle`` from
    straight ahead, :func:`base_task`), rest starts (:func:`sample_tasks`, seeded) and, with
    ``refine`` (the default, :data:`DEFAULT_REFINE`), refined trajectories: the library grows
    through the sizes of ``refine.grow`` (the default ladder 6, 11, 21, 41, 81, 121, …) below
    ``size``, then ``size``; each step up by ``Δ`` adds ``⌊refine.fraction · Δ⌋`` trajectories
    started where the library so far fails on ``refine.episodes`` training episodes
    (``episodes``, :data:`rhddp.refine.Episodes`; default :func:`jump_episodes` of ``seed``:
    surprise jumps) and the rest as rest starts (:func:`rhddp.refine.grow_library`;
    docs/design.md §5, "Growing a library"). The libraries of one seed at sizes on the ladder
    are nested: the one of 21 is inside the one of 41.

    ``refine=None``: the base and ``size − 1 − branches`` rest starts in one batch; then,
    with ``branches > 0`` (``refine=None`` only), ``branches`` more in a second batch,
    started on the rest starts' trajectories (on the base's when there are none) at steps
    ``>= min_step`` (default :func:`branch_min_step`; :func:`branch_starts`: branch ``j`` on
    one of the first ``j + 1``, seeded from ``seed``); these libraries are nested at every
    size (with ``branches=0``).

    Every task has its own noise seed (the base ``settings.seed``, the others
    :func:`rest_seeds`, :func:`branch_seeds` and :func:`rhddp.refine.refined_seeds`), so a
    trajectory does not depend on the other tasks of its batch (bitwise only in batches of up
    to 3: docs/design.md §5, "Task seeds"). ``solve``: how the batches are solved
    (:data:`Solve`, default :func:`receding_solver`); ``choose``: a growth step's choice of
    starts (:data:`rhddp.refine.Choose`; a trajectory store's). The result holds the runs in
    the order base, rest starts, branches or refined runs.

    ``limits``: the limits the library's trajectories are swum under
    (:class:`rhddp.settings.Limits`). Every trajectory is swum under them (the default
    ``solve``, :func:`receding_solver` with ``limits``) and, where ``refine`` leaves its
    ``limits`` at the default, refinement places its starts where the library fails under
    them (``RefineSettings.limits = (limits,)``): a library of the limited swimmer
    throughout. None (the default): :func:`default_limits` (the 2 rad/s angular-velocity
    limit from 4 links on, none at 3) with the default ``solve``; none with a ``solve`` of
    your own (it swims the trajectories). ``Limits()``: none. Why from 4 links on:
    :data:`LIMITED_FROM_LINKS` (docs/design.md §5, "A library of the limited swimmer";
    docs/studies/library_growth.md)."""
    st = library_settings(swimmer) if settings is None else settings
    if limits is not None and not isinstance(limits, Limits):
        raise ValueError(f"limits must be a Limits or None, got {limits!r}")
    if limits is None:
        limits = default_limits(swimmer) if solve is None else Limits()
    limits = limits if limits.active else None
    if limits is not None and solve is not None:
        raise ValueError("limits= swims the trajectories with the default solver; a solve= "
                         "of your own must apply the limits itself (receding_solver(..., "
                         "limits=...)) and leave limits= unset")
    if isinstance(size, bool) or not isinstance(size, int) or size < 1:
        raise ValueError(f"library size must be an int >= 1, got {size!r}")
    if isinstance(branches, bool) or not isinstance(branches, int) or not 0 <= branches < size:
        raise ValueError(f"branches must be an int in [0, size) = [0, {size}) (the base "
                         f"trajectory is never a branch), got {branches!r}")
    if refine is not None and not isinstance(refine, RefineSettings):
        raise ValueError(f"refine must be a RefineSettings or None, got {refine!r}")
    grows = refine is not None and refine.fraction > 0
    if not grows and (episodes is not None or choose is not None):
        raise ValueError("episodes= and choose= are a grown library's (refine=RefineSettings"
                         f"(fraction > 0)); got refine={refine!r}")
    if grows and branches:
        raise ValueError(f"branches={branches} needs refine=None (a grown library holds rest "
                         "starts and refined trajectories)")
    if limits is not None and grows and refine.limits == (None,):
        refine = dataclasses.replace(refine, limits=(limits,))
    solve = (receding_solver(swimmer, st, progress=progress, limits=limits) if solve is None
             else solve)
    if grows:
        lib, res = _grow(swimmer, size, st, refine, episodes, solve, choose, seed=seed,
                         distance=distance, base_distance=base_distance,
                         base_angle=base_angle)
        return _swum(lib, limits), res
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
    meta.update(horizon=st.horizon, steps=st.steps, size=size, seed=seed, branches=branches,
                refined=0)
    return _swum(res.to_library(meta), limits), res


def swum_metadata(limits: Limits | None) -> dict:
    """A library's metadata keys naming the limits its trajectories were swum under (none
    for None): this function's and the pipeline's (:func:`experiments.library_builder.build`)."""
    if limits is None:
        return {}
    return {"swum_torque_limit": limits.torque,
            "swum_angular_velocity_limit": limits.angular_velocity}


def _swum(lib: TrajectoryLibrary, limits: Limits | None) -> TrajectoryLibrary:
    lib.metadata.update(swum_metadata(limits))
    return lib


def _grow(swimmer, size: int, st: RecedingSettings, refine: RefineSettings, episodes, solve,
          choose, *, seed: int, distance, base_distance: float, base_angle: float,
          ) -> tuple[TrajectoryLibrary, RecedingResult]:
    """:func:`build_library` with ``refine``: the base and every rest start in one batch,
    then :func:`rhddp.refine.grow_library` along ``refine.schedule(size)``."""
    from rhddp.library import check_metric
    from rhddp.refine import grow_library, pick_order

    check_metric(refine.metric)
    pick_order(refine.pick, seed, 0, 0)  # a bad pick fails before any work
    if episodes is None:
        episodes = jump_episodes(swimmer, refine.episodes, seed=seed)
        steps = refine.schedule(size)
    else:  # the caller's episodes: check against what they draw, before any solve
        steps = refine.schedule(size, available=int(episodes(0)[0].shape[0]))
    x0, tg, seeds = library_tasks(swimmer, steps[-1][1], st, seed=seed, distance=distance,
                                  base_distance=base_distance, base_angle=base_angle)
    res, rounds = grow_library(swimmer, solve(x0, tg, seeds), steps, episodes, st,
                               metric=refine.metric, pick=refine.pick, seed=seed,
                               solve=solve, choose=choose, limits=refine.limits,
                               gain_cap=refine.gain_cap)
    meta = swimmer_metadata(swimmer, cx=st.cx, cu=st.cu)
    meta.update(horizon=st.horizon, steps=st.steps, size=size, seed=seed, branches=0,
                refined=steps[-1][2], grow=[s for s, _, _ in steps], refine_rounds=len(rounds))
    if refine.limits != (None,):  # a default library's metadata as it was before
        meta.update(refine_limits=[None if lim is None else dataclasses.asdict(lim)
                                   for lim in refine.limits])
    if refine.gain_cap is not None:  # likewise
        meta.update(refine_gain_cap=float(refine.gain_cap))
    return res.to_library(meta), res
