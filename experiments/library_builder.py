"""The one library builder: the pipeline's ``library`` section and the receding settings of its
``receding``/``solver``/``reward`` sections (:func:`experiments.config.receding_settings`) in,
a :class:`~rhddp.library.TrajectoryLibrary` and its :class:`~rhddp.receding.RecedingResult`
out (docs/design.md §5, "Trajectory libraries").

Its callers: :func:`experiments.pipeline.build` (a run's library, and through it every run
of the divergence study), :func:`experiments.interact.build.load_library` (the app's,
cached) and ``benchmarks/bench_envs.py``.

- :func:`build`: ``library.size`` trajectories, the base one and ``size − 1`` seeded extras
  (:func:`rhddp.build_library`; ``library.branch_fraction`` of them branches), then
  ``library.refine_fraction`` of them refined in ``library.refine_rounds`` rounds
  (:func:`rhddp.refine.refine_library` on the caller's training episodes);
- :func:`load_or_build`: a library read from its ``.npz`` when there is one, else built and
  saved there.

Libraries are bitwise those the callers built before they shared this module: the same calls
in the same order.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from experiments.schema import branch_count, refine_count, round_counts
from rhddp.controller import LibraryController
from rhddp.ddp.settings import QModel
from rhddp.library import DEFAULT_METRIC, TrajectoryLibrary
from rhddp.receding import RecedingResult, concat_results
from rhddp.refine import PICKS, Episodes, StepStarts, refine_library, step_starts
from rhddp.settings import Limits, RecedingSettings, RefineSettings
from rhddp.swimmer.system import swimmer_metadata
from rhddp.swimmer.tasks import (
    BASES,
    build_library,
    receding_solver,
    swum_metadata,
)

log = logging.getLogger(__name__)

#: The base task's target distance from the nose (m), :func:`rhddp.swimmer.tasks.base_task`'s.
BASE_DISTANCE = 5.0


# ---------------------------------------------------------------------- the store
def system_spec(swimmer) -> dict[str, Any]:
    """What a swimmer trajectory depends on of its swimmer: the library metadata's geometry,
    drag, ``dt`` and substeps, and the equations, number type and backend (the compiled
    kernels and torch agree to rounding, not bitwise)."""
    meta = swimmer_metadata(swimmer, cx=0.0, cu=0.0)
    del meta["cx"], meta["cu"]  # the reward's: in the receding settings
    return {"system": "swimmer", **meta, "equations": swimmer.equations,
            "dtype": str(swimmer.dtype).removeprefix("torch."),
            "backend": "kernel" if getattr(swimmer, "_kernel", None) is not None else "torch"}


def trajectory_spec(swimmer, settings: RecedingSettings, x0: torch.Tensor,
                    target: torch.Tensor, seed: int, limits: Limits | None = None
                    ) -> dict[str, Any]:
    """The spec a stored trajectory is keyed by (:func:`experiments.store.key_of`): the
    swimmer (:func:`system_spec`), the receding settings (their ``seed`` aside: a task's cold
    start comes from its own ``seed``, :func:`rhddp.receding.task_noise`), the start ``x0 (n,)``,
    the target ``(2,)``, the noise seed and, only when some are active, the limits the
    trajectory is swum under (so that a trajectory without limits keeps the key it had
    before limits existed)."""
    import dataclasses

    spec = {"kind": "receding_trajectory", "swimmer": system_spec(swimmer),
            "settings": dataclasses.replace(settings, seed=0), "x0": x0, "target": target,
            "noise_seed": int(seed)}
    if limits is not None and limits.active:
        spec["limits"] = {"torque": limits.torque, "angular_velocity": limits.angular_velocity}
    return spec


def library_limits(library: Any) -> Limits | None:
    """The limits the trajectories of the ``library`` section (``library.limits``: a
    :class:`rhddp.settings.Limits` or any object with its fields) are swum under; None when
    none is active or the section has none."""
    lim = getattr(library, "limits", None)
    if lim is None:
        return None
    if not isinstance(lim, Limits):
        lim = Limits(torque=lim.torque, angular_velocity=lim.angular_velocity)
    return lim if lim.active else None


class StoreSolver:
    """A :data:`rhddp.swimmer.tasks.Solve` through a trajectory store: the tasks it has are
    read, the others solved in one batch (:func:`rhddp.swimmer.tasks.receding_solver`) and
    filed, each at most once across concurrent jobs (:meth:`TrajectoryStore.compute`).
    ``store=None``: solve everything. ``limits``: the limits the trajectories are swum under
    (:func:`rhddp.receding.receding_horizon`'s; part of their keys). ``keys``: the store keys
    of every run solved so far, in order (a refinement step's key names the library it refines
    by them)."""

    def __init__(self, swimmer, settings: RecedingSettings, store=None, *,
                 progress: bool | None = False, limits: Limits | None = None) -> None:
        self.swimmer, self.settings, self.store = swimmer, settings, store
        self.limits = limits if limits is not None and limits.active else None
        self._solve = receding_solver(swimmer, settings, progress=progress, limits=self.limits)
        self.keys: list[str] = []
        self.computed = 0

    def specs(self, x0: torch.Tensor, targets: torch.Tensor, seeds) -> list[dict[str, Any]]:
        return [trajectory_spec(self.swimmer, self.settings, x0[i], targets[i], s, self.limits)
                for i, s in enumerate(seeds)]

    def __call__(self, x0: torch.Tensor, targets: torch.Tensor, seeds) -> RecedingResult:
        from experiments.store import key_of

        seeds = [int(s) for s in seeds]
        specs = self.specs(x0, targets, seeds)
        keys = [key_of(sp) for sp in specs]
        self.keys += keys
        if self.store is None:
            self.computed += len(keys)
            return self._solve(x0, targets, seeds)

        def solve(rows: list[int]):
            self.computed += len(rows)
            res = self._solve(x0[rows], targets[rows], [seeds[i] for i in rows])
            return [res.run_arrays(j) for j in range(len(rows))]

        runs = self.store.compute(keys, solve, specs=specs)
        res = RecedingResult.from_runs(runs)
        res.X, res.Z = res.X.to(self.swimmer.dtype), res.Z.to(self.swimmer.dtype)
        return res


def open_store(root: str | Path | None):
    """The :class:`experiments.store.TrajectoryStore` under ``root`` (None: no store)."""
    if root is None:
        return None
    from experiments.store import TrajectoryStore

    return TrajectoryStore(root)


# ---------------------------------------------------------------------- libraries
def build(swimmer, library: Any, settings: RecedingSettings, *,
          episodes: Episodes | None = None, progress: bool | None = None,
          store=None, episodes_spec: Any = None,
          ) -> tuple[TrajectoryLibrary, RecedingResult]:
    """The library of ``library.size`` receding-horizon trajectories.

    swimmer: the :class:`rhddp.swimmer.Swimmer`; library: the ``library`` section
    (:class:`experiments.config.LibraryConfig`, or any object with its fields ``size``,
    ``seed``, ``distance``, ``branch_fraction``, ``refine_fraction``, ``refine_rounds``,
    ``refine_episodes`` and optionally ``base``, ``grow``, ``refine_metric``); settings:
    the receding settings; episodes: the refinement rounds' training episodes
    (:data:`rhddp.refine.Episodes`, e.g. :func:`experiments.pipeline.refine_episodes`), needed
    when ``library.refine_fraction`` refines any; store: a
    :class:`experiments.store.TrajectoryStore` that every trajectory (and, with
    ``episodes_spec`` describing ``episodes``, every refinement step's choice of starts) is
    read from or filed in (:class:`StoreSolver`); None: everything is computed here.

    Without ``library.grow`` the base and rest starts (and branches) run in one batch, then
    the refined ones in ``library.refine_rounds`` rounds. With it, the library grows through
    the sizes of ``grow`` below ``size`` and then ``size``
    (:func:`rhddp.settings.grow_schedule`), one
    refinement round per step on the library of the steps so far: the libraries of one
    ladder are nested, the one of 21 inside the one of 41. The result holds the runs in the
    order base, rest starts (, branches), refined ones, ``res.X: (size, T + 1, n)``. The
    library's metadata also names its Q-model, receding seed, size and refinement."""
    L = library
    limits = library_limits(L)
    solver = StoreSolver(swimmer, settings, store, progress=progress, limits=limits)
    base_angle = BASES[getattr(L, "base", "ahead")]
    grow = list(getattr(L, "grow", None) or ())
    if grow and L.refine_fraction > 0:
        lib, res, n_rounds, refined = _grow(swimmer, L, settings, solver, episodes,
                                            episodes_spec, grow, base_angle)
    else:
        if refine_limits(L) != (None,) and refine_count(L.size, L.refine_fraction):
            raise ValueError(f"library.refine_limits={limits_spec(refine_limits(L))} sets the "
                             "limits of growth steps' training episodes: set library.grow "
                             "with it")
        refined = refine_count(L.size, L.refine_fraction)
        lib, res = build_library(
            swimmer, L.size - refined, settings, seed=L.seed, distance=tuple(L.distance),
            branches=branch_count(L.size, L.branch_fraction), base_angle=base_angle,
            refine=None, progress=progress, solve=solver,
        )
        counts = round_counts(refined, L.refine_rounds)
        n_rounds = len(counts)
        if refined:
            if episodes is None:
                raise ValueError(f"library.refine_fraction={L.refine_fraction} refines "
                                 f"{refined} trajectories: pass their training episodes "
                                 "(episodes=...)")
            metric = getattr(L, "refine_metric", None)
            cap = getattr(L, "refine_gain_cap", None)
            make = None if metric is None and cap is None else (
                lambda lb: LibraryController(lb, metric=metric or DEFAULT_METRIC, gain_cap=cap))
            lib, runs, rounds = refine_library(swimmer, lib, counts, episodes, settings,
                                               controller=make, seed=L.seed,
                                               pick=getattr(L, "refine_pick", PICKS[0]),
                                               progress=progress, solve=solver)
            res = concat_results(res, runs)
            for r, rd in enumerate(rounds):
                log.info("refinement round %d: %d training episodes reached %.0f%%, diverged "
                         "%.0f%%; %d trajectories added", r, L.refine_episodes,
                         100 * rd.reached, 100 * rd.diverged, counts[r])
    lib.metadata.update(swum_metadata(limits))
    lib.metadata.update(q_model=QModel(settings.ddp.q_model).value,
                        receding_seed=settings.seed, size=L.size, refined=refined,
                        refine_rounds=n_rounds, base=getattr(L, "base", "ahead"),
                        trajectories_computed=solver.computed)
    return lib, res


def _grow(swimmer, L, settings, solver: StoreSolver, episodes, episodes_spec, grow,
          base_angle: float):
    """:func:`build` along :func:`rhddp.settings.grow_schedule` (one refinement round a
    step): the public :func:`rhddp.build_library` with the section's
    :class:`rhddp.settings.RefineSettings`, each step's choice of starts read from the store
    when an earlier job made it (:func:`_store_choice`)."""
    if branch_count(L.size, L.branch_fraction):
        raise ValueError("library.grow grows a library of rest starts and refined "
                         "trajectories: set library.branch_fraction=0 with it")
    if episodes is None:
        raise ValueError("library.grow with library.refine_fraction > 0 refines: pass the "
                         "training episodes (episodes=...)")
    refine = refine_settings(L, grow)
    choose = _store_choice(swimmer, solver, episodes, episodes_spec, refine, L.seed)
    lib, res = build_library(swimmer, L.size, settings, seed=L.seed,
                             distance=tuple(L.distance), base_distance=BASE_DISTANCE,
                             base_angle=base_angle, refine=refine, episodes=episodes,
                             solve=solver, choose=choose)
    return lib, res, lib.metadata["refine_rounds"], lib.metadata["refined"]


def refine_settings(L, grow=None) -> RefineSettings:
    """The :class:`rhddp.settings.RefineSettings` of a ``library`` section that grows
    (``grow``: its sizes, default ``library.grow``)."""
    return RefineSettings(fraction=L.refine_fraction,
                          grow=tuple(int(g) for g in (L.grow if grow is None else grow)),
                          episodes=L.refine_episodes,
                          metric=getattr(L, "refine_metric", None) or DEFAULT_METRIC,
                          pick=getattr(L, "refine_pick", PICKS[0]),
                          limits=refine_limits(L),
                          gain_cap=getattr(L, "refine_gain_cap", None))


def refine_limits(library: Any) -> tuple[Limits | None, ...]:
    """The limit settings of the ``library`` section's refinement training episodes
    (``library.refine_limits``: a list of limits, each a :class:`rhddp.settings.Limits` or
    any object with its fields); ``(None,)``, no limits, when the list is empty or absent."""
    out = []
    for lim in getattr(library, "refine_limits", None) or ():
        if not isinstance(lim, Limits):
            lim = Limits(torque=lim.torque, angular_velocity=lim.angular_velocity)
        out.append(lim if lim.active else None)
    return tuple(out) or (None,)


def limits_spec(limits: tuple[Limits | None, ...]) -> list[dict[str, Any] | None]:
    """``limits`` as plain data (a store key's, a library's metadata)."""
    return [None if lim is None else dataclasses.asdict(lim) for lim in limits]


def _store_choice(swimmer, solver: StoreSolver, episodes, episodes_spec,
                  refine: RefineSettings, seed: int):
    """The growth steps' choice of starts (:data:`rhddp.refine.Choose`): :func:`rhddp.refine.
    step_starts`, read from ``solver``'s store when an earlier job chose them for the same
    library (its trajectories' store keys), episodes and pick, else filed there."""
    store = solver.store

    def choose(r: int, lib: TrajectoryLibrary, count: int, rows: list[int]) -> StepStarts:
        def compute(_rows=None):
            got = step_starts(swimmer, lib, count, episodes, r, metric=refine.metric,
                              pick=refine.pick, seed=seed, limits=refine.limits,
                              gain_cap=refine.gain_cap)
            return [{"x0": got.x0.numpy(), "targets": got.targets.numpy(),
                     "episodes": np.asarray(got.episodes), "at": np.asarray(got.steps),
                     "reached": np.array(got.reached), "diverged": np.array(got.diverged)}]

        if store is None or episodes_spec is None:
            got = compute()[0]
        else:
            from experiments.store import key_of

            spec = {"kind": "refine_step", "library": [solver.keys[i] for i in rows],
                    "episodes": episodes_spec, "round": int(r), "count": int(count),
                    "metric": refine.metric, "reach_radius": 0.3}
            if refine.pick != "worst":  # the worst picks' keys as they were before pick existed
                spec = {**spec, "pick": refine.pick, "pick_seed": int(seed)}
            if refine.limits != (None,):  # and the unlimited ones' as before limits existed
                spec = {**spec, "limits": limits_spec(refine.limits)}
            if refine.gain_cap is not None:  # and the uncapped ones' as before the cap
                spec = {**spec, "gain_cap": float(refine.gain_cap)}
            got = store.compute([key_of(spec)], compute, specs=[spec])[0]
        dt = swimmer.dtype
        log.info("library growth step %d: %d training episodes reached %.0f%%, diverged "
                 "%.0f%%; %d refined trajectories added", r, refine.episodes,
                 100 * float(got["reached"]), 100 * float(got["diverged"]), count)
        return StepStarts(torch.from_numpy(got["x0"]).to(dt),
                          torch.from_numpy(got["targets"]).to(dt), float(got["reached"]),
                          float(got["diverged"]), [int(e) for e in np.asarray(got["episodes"])],
                          [int(a) for a in np.asarray(got["at"])])

    return choose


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
