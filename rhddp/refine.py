"""Library refinement: extra trajectories started where the library's own controller fails
(docs/design.md §5, "Refined trajectories").

Generic (:mod:`rhddp.system`); the swimmer's example. A library built from starts at rest
(:func:`rhddp.swimmer.tasks.build_library`) has never seen the
states its closed loop actually visits after a surprise: a swimmer already swimming, turned
the wrong way, whose target has just moved. Refinement runs the library controller on
*training* episodes (drawn like the evaluation's, with seeds of their own), picks the worst of
them (diverged first, then those that never reached their last target, then by final
distance), and starts one new receding-horizon trajectory at each, at the state and target of
the last target change before it failed. The new trajectories join the library and the next
round looks for failures of the larger library: the DAgger pattern (Ross, Gordon & Bagnell
2011) for trajectory libraries.

Shapes: ``E`` training episodes of ``T`` steps; ``n`` absolute state dimension.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from rhddp.controller import LibraryController
from rhddp.library import TrajectoryLibrary
from rhddp.receding import RecedingResult, concat_results, receding_horizon
from rhddp.settings import Limits, RecedingSettings, RefineSettings
from rhddp.simulate import SimulationResult, TargetSchedule, simulate
from rhddp.system import as_system

#: A training episode batch: ``(x0 (E, n), target schedule, steps)``; see :func:`refine_library`.
Episodes = Callable[[int], tuple[torch.Tensor, TargetSchedule, int]]


#: :func:`refined_seeds`' stream (the swimmer's rest starts and branches use 0 and 1,
#: refinement's training episodes 2: :func:`rhddp.swimmer.tasks.task_seed`).
REFINED = 3


def refined_seeds(seed: int, r: int, count: int) -> list[int]:
    """The cold-start noise seeds of round ``r``'s ``count`` refined runs: the first word of
    ``SeedSequence([seed, REFINED, r, i])`` for run ``i``."""
    return [int(np.random.SeedSequence([int(seed), REFINED, int(r), i]).generate_state(1)[0])
            for i in range(count)]


def failure_order(sim: SimulationResult, reach_radius: float = 0.3) -> np.ndarray:
    """Episode indices from worst to best: diverged (earliest divergence first), then those
    that never came within ``reach_radius`` of their last target (farthest at the end first),
    then the rest (farthest first). Ties keep the episodes' order."""
    m = sim.metrics(reach_radius)
    div = sim.diverged.numpy()
    missed = ~np.isfinite(m["time_to_target"].numpy()) & ~div
    dist = np.nan_to_num(m["final_distance"].numpy(), nan=np.inf)
    step = sim.diverged_step.numpy()
    group = np.where(div, 0, np.where(missed, 1, 2))
    # lexsort: last key is primary
    key2 = np.where(div, step.astype(float), -dist)
    return np.lexsort((np.arange(div.size), key2, group))


#: How refinement picks its training episodes (:func:`refine_library`'s ``pick``).
PICKS = ("worst", "random")


def pick_order(pick: str, seed: int, r: int, episodes: int) -> np.ndarray | None:
    """The order in which round ``r`` takes its ``episodes`` training episodes: None for
    ``pick="worst"`` (:func:`failure_order`'s), or a uniform permutation from
    ``SeedSequence([seed, r])`` for ``pick="random"``; ValueError for another ``pick``."""
    if pick not in PICKS:
        raise ValueError(f"pick must be {' or '.join(map(repr, PICKS))}, got {pick!r}")
    if pick == "worst":
        return None
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(r)])).permutation(
        episodes)


def failure_starts(sim: SimulationResult, count: int, reach_radius: float = 0.3, *,
                   order: np.ndarray | None = None
                   ) -> tuple[torch.Tensor, torch.Tensor, np.ndarray, np.ndarray]:
    """Starts for ``count`` refined trajectories: the plant state and target at the last target
    change at or before each of the ``count`` worst episodes (:func:`failure_order`) failed
    (its divergence step if it diverged, else the end). The state there is one the swimmer
    had while alive: a divergence is recorded on the step whose torques or next state crossed
    a bound, so the state *at* that step is the last good one.

    ``order``: the episodes to take, first first, instead of :func:`failure_order` (the
    random control of docs/results.md). Returns ``x0 (count, n)``, ``targets (count, 2)``,
    the episodes and the steps."""
    if isinstance(count, bool) or not isinstance(count, int) or count < 0:
        raise ValueError(f"count must be an int >= 0, got {count!r}")
    E = sim.states.shape[0]
    if count > E:
        raise ValueError(f"cannot pick {count} refinement starts from {E} training episodes")
    order = (failure_order(sim, reach_radius) if order is None else np.asarray(order))[:count]
    changes = np.asarray(sorted(set(sim.change_steps) | {0}))
    T = sim.actions.shape[1]
    changes = changes[changes < max(T, 1)]
    div_step = sim.diverged_step.numpy()
    steps = np.empty(count, dtype=np.int64)
    for i, e in enumerate(order):
        end = div_step[e] if div_step[e] >= 0 else T
        steps[i] = changes[changes <= end].max()
    e_t = torch.as_tensor(order, dtype=torch.long)
    s_t = torch.as_tensor(steps, dtype=torch.long)
    return sim.states[e_t, s_t].clone(), sim.targets[e_t, s_t].clone(), order, steps


@dataclass
class RefineRound:
    """One round's record: training episodes reached / diverged fractions before the round's
    trajectories were added, and where those started (episode, step)."""

    reached: float
    diverged: float
    episodes: list[int]
    steps: list[int]


def refine_library(
    swimmer,
    library: TrajectoryLibrary,
    counts: list[int] | tuple[int, ...],
    episodes: Episodes,
    settings: RecedingSettings | None = None,
    *,
    controller: Callable[[TrajectoryLibrary], Callable] | None = None,
    reach_radius: float = 0.3,
    pick: str = "worst",
    seed: int = 0,
    progress: bool | None = False,
    solve: Callable[[torch.Tensor, torch.Tensor, list[int]], RecedingResult] | None = None,
) -> tuple[TrajectoryLibrary, RecedingResult | None, list[RefineRound]]:
    """Grow ``library`` by ``sum(counts)`` refined trajectories, ``counts[r]`` in round ``r``.

    Round ``r`` runs the current library's controller (``controller(library)``, default
    :class:`rhddp.controller.LibraryController` with no limits and no gain cap) on
    ``episodes(r)``, takes
    :func:`failure_starts` of the result and runs :func:`rhddp.receding.receding_horizon` from
    them (``settings``), then adds those runs to the library. ``pick="random"`` takes
    uniformly drawn episodes instead of the worst (from ``SeedSequence([seed, r])``): the
    control that tells whether looking at failures matters. Round ``r``'s ``i``-th new run
    has its own cold-start noise seed (:func:`refined_seeds`), so it does not depend on the
    batch; ``solve(x0, targets, task_seeds)`` solves a round's runs (default
    :func:`rhddp.receding.receding_horizon` with ``settings``; a trajectory store can stand in,
    :mod:`experiments.store`). Deterministic given ``episodes``. Returns the grown library
    (its points in round order after the original ones), the rounds' runs concatenated (None
    if no round added any) and a :class:`RefineRound` per round."""
    st = RecedingSettings() if settings is None else settings
    counts = list(counts)
    for c in counts:
        if isinstance(c, bool) or not isinstance(c, int) or c < 0:
            raise ValueError(f"refinement counts must be ints >= 0, got {counts!r}")
    pick_order(pick, seed, 0, 0)  # a bad pick fails before any work
    if not len(library):
        raise ValueError("refine_library needs a library with at least one trajectory (its "
                         "controller finds the failures)")
    # training episodes run the stored gains as they are (docs/design.md §5, "Gain cap")
    make = controller or (lambda lib: LibraryController(lib, gain_cap=None))
    meta = as_system(swimmer).coordinates.metadata(st)
    library.check_compatible(meta)
    runs: RecedingResult | None = None
    log: list[RefineRound] = []
    for r, count in enumerate(counts):
        if count == 0:
            log.append(RefineRound(float("nan"), float("nan"), [], []))
            continue
        x0, targets, steps = episodes(r)
        sim = simulate(swimmer, make(library), x0, targets, steps, progress=progress)
        m = sim.metrics(reach_radius)
        reached = np.isfinite(m["time_to_target"].numpy()) & ~sim.diverged.numpy()
        order = pick_order(pick, seed, r, x0.shape[0])
        xs, ts, eps, at = failure_starts(sim, count, reach_radius, order=order)
        seeds = refined_seeds(seed, r, xs.shape[0])
        res = (receding_horizon(swimmer, xs, ts, st, task_seeds=seeds, progress=progress)
               if solve is None else solve(xs, ts, seeds))
        library = library.merge(res.to_library(meta))
        runs = res if runs is None else concat_results(runs, res)
        log.append(RefineRound(float(reached.mean()), float(sim.diverged.float().mean()),
                               eps.tolist(), at.tolist()))
    return library, runs, log


@dataclass
class StepStarts:
    """A growth step's refined starts (:func:`step_starts`): ``x0 (count, n)``, ``targets
    (count, 2)``, the training episodes' reached and diverged fractions, and the episodes
    and steps the starts were taken at."""

    x0: torch.Tensor
    targets: torch.Tensor
    reached: float
    diverged: float
    episodes: list[int]
    steps: list[int]


#: A growth step's choice of refined starts (:func:`grow_library`'s ``choose``):
#: ``choose(r, library, count, rows)`` -> :class:`StepStarts` for step ``r`` on ``library``,
#: whose trajectories are the rows ``rows`` of the growing library's runs (a trajectory store
#: keys the choice by them, :mod:`experiments.library_builder`).
Choose = Callable[[int, TrajectoryLibrary, int, list[int]], StepStarts]


def step_starts(swimmer, library: TrajectoryLibrary, count: int, episodes: Episodes, r: int,
                *, metric: str = "folded", pick: str = "worst", seed: int = 0,
                reach_radius: float = 0.3,
                limits: tuple[Limits | None, ...] | None = (None,),
                gain_cap: float | None = None) -> StepStarts:
    """One growth step's refined starts: the library controller (``metric``; ``gain_cap``, None by
    default: no cap) on ``episodes(r)`` under each of ``limits`` (None: no limits;
    ``limits=None``: ``(None,)``), then :func:`failure_starts` of the worst (``pick="random"``:
    :func:`pick_order`'s) of each, ``count`` split among the settings as
    :meth:`rhddp.settings.RefineSettings.split` does; the starts in the order of ``limits``. A
    later setting passes over a start (state and target) an earlier one took, for instance an
    episode that failed before any limit acted, and takes its next one (it repeats one only when
    it has no other). A setting given no start is not simulated, except the first; the reached
    and diverged fractions are the means over the settings simulated."""
    settings = RefineSettings(limits=(None,) if limits is None else tuple(limits))
    x0, targets, steps = episodes(r)
    order = pick_order(pick, seed, r, x0.shape[0])
    xs, ts, eps, at, reached, diverged = [], [], [], [], [], []
    for lim, c in zip(settings.limits, settings.split(count), strict=True):
        if c == 0 and xs:
            continue
        sim = simulate(swimmer, LibraryController(library, limits=lim, metric=metric,
                                                  gain_cap=gain_cap), x0, targets, steps)
        m = sim.metrics(reach_radius)
        ok = np.isfinite(m["time_to_target"].numpy()) & ~sim.diverged.numpy()
        reached.append(float(ok.mean()))
        diverged.append(float(sim.diverged.double().mean()))
        # every episode's start, worst first: the first c not taken yet
        cx, ct, ce, cs = failure_starts(sim, sim.states.shape[0], reach_radius, order=order)
        fresh = [i for i in range(cx.shape[0])
                 if not any(torch.equal(cx[i], x) and torch.equal(ct[i], t)
                            for x, t in zip(xs, ts, strict=True))]
        take = (fresh + [i for i in range(cx.shape[0]) if i not in fresh])[:c]
        for i in take:
            xs.append(cx[i])
            ts.append(ct[i])
            eps.append(int(ce[i]))
            at.append(int(cs[i]))
    if not xs:  # count 0: empty starts of the right shapes
        none = failure_starts(sim, 0, reach_radius)
        return StepStarts(none[0], none[1], float(np.mean(reached)), float(np.mean(diverged)),
                          [], [])
    return StepStarts(torch.stack(xs), torch.stack(ts), float(np.mean(reached)),
                      float(np.mean(diverged)), eps, at)


def grow_library(swimmer, first: RecedingResult, steps: list[tuple[int, int, int]],
                 episodes: Episodes | None, settings: RecedingSettings | None = None, *,
                 metric: str = "folded", pick: str = "worst", seed: int = 0,
                 solve: Callable[[torch.Tensor, torch.Tensor, list[int]], RecedingResult]
                 | None = None, choose: Choose | None = None, progress: bool | None = False,
                 limits: tuple[Limits | None, ...] = (None,), gain_cap: float | None = None,
                 ) -> tuple[RecedingResult, list[RefineRound]]:
    """Grow a library along ``steps`` (:func:`rhddp.settings.grow_schedule`'s ``(size, rest
    starts, refined)`` after each step), one refinement round per step (docs/design.md §5,
    "Growing a library").

    ``first``: the base and every rest start the largest step needs, ``1 + steps[-1][1]``
    runs. Step ``r`` takes the base, its ``rest`` first rest starts and the refined runs so
    far as the library, picks the step's new refined starts on ``episodes(r)``
    (:func:`step_starts` with ``metric``, ``pick``, ``seed``, ``limits``, ``gain_cap``; or
    ``choose``, :data:`Choose`) and solves them (``solve(x0, targets, seeds)``, default
    :func:`rhddp.receding.receding_horizon` with ``settings``) with :func:`refined_seeds`
    ``(seed, r, count)``. So the libraries of a ladder are nested: the one of 21 holds the
    first 11 rest starts and the refined runs of the steps up to 21, every one of them in the
    one of 41. Returns the runs in the order base, rest starts, refined runs (step by step),
    and a :class:`RefineRound` per step that added any."""
    st = RecedingSettings() if settings is None else settings
    n_rest = steps[-1][1] if steps else 0
    if first.X.shape[0] != 1 + n_rest:
        raise ValueError(f"first must hold the base and {n_rest} rest starts "
                         f"({1 + n_rest} runs), got {first.X.shape[0]}")
    if any(ref for _, _, ref in steps) and episodes is None and choose is None:
        raise ValueError("growing with refined trajectories needs training episodes "
                         "(episodes=...)")
    if solve is None:
        def solve(x0, targets, seeds):
            return receding_horizon(swimmer, x0, targets, st, task_seeds=seeds,
                                    progress=progress)
    meta = as_system(swimmer).coordinates.metadata(st)
    pool = first.to_library(meta)
    runs: RecedingResult | None = None
    log: list[RefineRound] = []
    for r, (_, rest, ref) in enumerate(steps):
        have = 0 if runs is None else runs.X.shape[0]
        if ref == have:
            continue
        lib = pool.subset(list(range(1 + rest)))
        if runs is not None:
            lib = lib.merge(runs.to_library(meta))
        rows = list(range(1 + rest)) + list(range(1 + n_rest, 1 + n_rest + have))
        count = ref - have
        got = (step_starts(swimmer, lib, count, episodes, r, metric=metric, pick=pick,
                           seed=seed, limits=limits, gain_cap=gain_cap) if choose is None
               else choose(r, lib, count, rows))
        new = solve(got.x0, got.targets, refined_seeds(seed, r, count))
        runs = new if runs is None else concat_results(runs, new)
        log.append(RefineRound(got.reached, got.diverged, got.episodes, got.steps))
    return (first if runs is None else concat_results(first, runs)), log
