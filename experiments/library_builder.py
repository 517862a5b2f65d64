"""The one library builder: the pipeline's ``library`` section and the receding settings of its
``receding``/``solver``/``reward`` sections (:func:`experiments.config.receding_settings`) in,
a :class:`~rhddp.library.TrajectoryLibrary` and its :class:`~rhddp.receding.RecedingResult`
out (docs/design.md §5, "Trajectory libraries").

Its callers: :func:`experiments.pipeline.build` (a run's library),
:func:`experiments.interact.build.load_library` (the app's, cached), the divergence study
(:mod:`analysis.studies.divergence.libraries`: several base tasks in one batch, libraries
nested by size, cached) and ``benchmarks/bench_envs.py``.

- :func:`build`: ``library.size`` trajectories, the base one and ``size − 1`` seeded extras
  (:func:`rhddp.build_library`; ``library.branch_fraction`` of them branches), then
  ``library.refine_fraction`` of them refined in ``library.refine_rounds`` rounds
  (:func:`rhddp.refine.refine_library` on the caller's training episodes);
- :func:`pool`: the same extras after several base tasks, in one batch (each base with the
  extras is a library, :meth:`TrajectoryLibrary.subset`);
- :func:`refine_nested`: the refined runs of one base of a pool, grown one size step at a
  time, each step refining the library of that step's rest starts;
- :func:`load_or_build`: a library read from its ``.npz`` when there is one, else built and
  saved there.

Libraries are bitwise those the callers built before they shared this module: the same calls
in the same order.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from experiments.schema import branch_count, refine_count, round_counts
from rhddp.controller import LibraryController
from rhddp.ddp.settings import QModel
from rhddp.library import TrajectoryLibrary
from rhddp.receding import RecedingResult, concat_results, receding_horizon
from rhddp.refine import Episodes, refine_library
from rhddp.settings import RecedingSettings
from rhddp.swimmer.system import swimmer_metadata
from rhddp.swimmer.tasks import (
    base_task,
    branch_min_step,
    branch_starts,
    build_library,
    sample_tasks,
)

log = logging.getLogger(__name__)

#: The base task's target distance from the nose (m), :func:`rhddp.swimmer.tasks.base_task`'s.
BASE_DISTANCE = 5.0


def build(swimmer, library: Any, settings: RecedingSettings, *,
          episodes: Episodes | None = None, progress: bool | None = None,
          ) -> tuple[TrajectoryLibrary, RecedingResult]:
    """The library of ``library.size`` receding-horizon trajectories.

    swimmer: the :class:`rhddp.swimmer.Swimmer`; library: the ``library`` section
    (:class:`experiments.config.LibraryConfig`, or any object with its fields ``size``,
    ``seed``, ``distance``, ``branch_fraction``, ``refine_fraction``, ``refine_rounds``,
    ``refine_episodes``); settings: the receding settings; episodes: the refinement rounds'
    training episodes (:data:`rhddp.refine.Episodes`, e.g.
    :func:`experiments.pipeline.refine_episodes`), needed when ``library.refine_fraction``
    refines any. The base and rest starts (and branches) run in one batch, then the refined
    ones round by round; the result holds the runs in that order, ``res.X: (size, T + 1, n)``.
    The library's metadata also names its Q-model, receding seed, size and refinement."""
    L = library
    refined = refine_count(L.size, L.refine_fraction)
    lib, res = build_library(
        swimmer, L.size - refined, settings, seed=L.seed, distance=tuple(L.distance),
        branches=branch_count(L.size, L.branch_fraction), progress=progress,
    )
    counts = round_counts(refined, L.refine_rounds)
    if refined:
        if episodes is None:
            raise ValueError(f"library.refine_fraction={L.refine_fraction} refines {refined} "
                             "trajectories: pass their training episodes (episodes=...)")
        lib, runs, rounds = refine_library(swimmer, lib, counts, episodes, settings,
                                           progress=progress)
        res = concat_results(res, runs)
        for r, rd in enumerate(rounds):
            log.info("refinement round %d: %d training episodes reached %.0f%%, diverged "
                     "%.0f%%; %d trajectories added", r, L.refine_episodes, 100 * rd.reached,
                     100 * rd.diverged, counts[r])
    lib.metadata.update(q_model=QModel(settings.ddp.q_model).value,
                        receding_seed=settings.seed, size=L.size, refined=refined,
                        refine_rounds=len(counts))
    return lib, res


def pool(swimmer, library: Any, settings: RecedingSettings, base_angles: Sequence[float],
         ) -> tuple[TrajectoryLibrary, RecedingResult]:
    """One batch of receding-horizon runs: a base task per entry of ``base_angles`` (rad from
    straight ahead, target :data:`BASE_DISTANCE` from the nose,
    :func:`rhddp.swimmer.tasks.base_task`) in that order, then the ``library.size − 1``
    extras :func:`build` would draw for one base (``library.seed``, ``library.distance``;
    ``library.branch_fraction`` of them branches, run in a second batch from the rest
    starts' trajectories). No refinement (``library.refine_fraction`` is not read:
    :func:`refine_nested`). The library's metadata is the swimmer's
    (:func:`rhddp.swimmer.system.swimmer_metadata`); trajectory ids follow the runs: bases
    ``0 … B−1``, rest starts, then branches."""
    L = library
    branches = branch_count(L.size, L.branch_fraction)
    rest = L.size - 1 - branches
    distance = tuple(L.distance)
    bases = [base_task(swimmer, BASE_DISTANCE, a) for a in base_angles]
    xs, ts = sample_tasks(swimmer, rest, seed=L.seed, distance=distance)
    x0 = torch.cat([x for x, _ in bases] + [xs])
    tg = torch.cat([t for _, t in bases] + [ts])
    res = receding_horizon(swimmer, x0, tg, settings)
    if branches:
        xb, tb = branch_starts(swimmer, res.X[len(bases):], branches, seed=L.seed,
                               distance=distance, min_step=branch_min_step(settings.steps))
        res = concat_results(res, receding_horizon(swimmer, xb, tb, settings))
    return res.to_library(swimmer_metadata(swimmer, cx=settings.cx, cu=settings.cu)), res


def refine_nested(swimmer, pooled: TrajectoryLibrary, base: int, n_bases: int,
                  steps: Sequence[tuple[int, int]], episodes: Episodes,
                  settings: RecedingSettings, *, metric: str, pick: str = "worst",
                  seed: int = 0, label: str = "") -> RecedingResult | None:
    """The refined runs of base ``base`` of a :func:`pool` with ``n_bases`` bases, grown one
    step at a time: step ``r`` with ``steps[r] = (n_rest, n_ref)`` refines the library of the
    base, the first ``n_rest`` rest starts and the refined runs so far up to ``n_ref`` refined
    runs in all (:func:`rhddp.refine.refine_library`, one round on ``episodes(r)``, the
    controller :class:`~rhddp.controller.LibraryController` with ``metric``, ``pick``'s
    random order from ``SeedSequence([seed, base, r])``); a step that adds none is skipped.
    Returns the refined runs in step order (None if no step added any); ``label`` prefixes
    each step's log line."""
    meta = swimmer_metadata(swimmer, cx=settings.cx, cu=settings.cu)
    runs = None
    for r, (n_rest, n_ref) in enumerate(steps):
        have = 0 if runs is None else runs.X.shape[0]
        if n_ref == have:
            continue
        lib = pooled.subset([base, *range(n_bases, n_bases + n_rest)])
        if runs is not None:
            lib = lib.merge(runs.to_library(meta))
        _, new, rounds = refine_library(
            swimmer, lib, [n_ref - have], lambda _k, r=r: episodes(r), settings, pick=pick,
            controller=lambda lb: LibraryController(lb, metric=metric),
            seed=int(np.random.SeedSequence([seed, base, r]).generate_state(1)[0]))
        runs = new if runs is None else concat_results(runs, new)
        log.info("%srefinement round %d: training episodes reached %.0f%%, diverged %.0f%%; "
                 "%d trajectories added", label, r, 100 * rounds[0].reached,
                 100 * rounds[0].diverged, n_ref - have)
    return runs


def load_or_build(path: str | Path | None, make: Callable[[], TrajectoryLibrary], *,
                  expect: dict[str, Any] | None = None) -> tuple[TrajectoryLibrary, bool]:
    """The library in ``path`` (checked against ``expect``,
    :meth:`TrajectoryLibrary.load`) if that file exists, else ``make()``, saved to ``path``
    (None: no file). Returns the library and whether it was built."""
    path = None if path is None else Path(path)
    if path is not None and path.is_file():
        return TrajectoryLibrary.load(path, expect=expect), False
    lib = make()
    if path is not None:
        lib.save(path)
    return lib, True
