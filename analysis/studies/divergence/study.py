"""The divergence study's own machinery, kept for the diagnostics; the study of the results
page is the pipeline's sweeps of ``experiment=divergence_study`` (:mod:`.sweep`) and its
RLPy/GRL variant those of ``experiment=divergence_rlpy`` (:data:`RLPY` is what this machinery
ran for it). The study
(paper §4): closed-loop divergence under surprise target jumps against
library size, with library seeds, the single trajectory's target direction, limits, the
library metric and the integrator as factors. This module defines what a study runs
(:class:`Study`, the study of the results page :data:`MAIN`) and which trajectories each of
its libraries holds (:func:`schedule`, :func:`extras`); its other modules build the libraries
(:mod:`.libraries`), run the episodes (:mod:`.episodes`), measure one link count and seed
(:mod:`.measure`) and keep the files (:mod:`.cache`, an interrupted study resumes).

For each link count and library seed one batch of receding-horizon trajectories is built
(:func:`rhddp.receding.receding_horizon`): the three *base* trajectories (a straight swimmer at
rest, its target 5 m from the nose straight ahead, aside or behind) and ``max(sizes) − 1``
extra ones from seeded random starts and targets (:func:`rhddp.swimmer.tasks.sample_tasks`;
:func:`experiments.library_builder.pool`). The
library of size ``k`` with base ``b`` is base ``b`` plus the first ``k − 1`` extras, so the
libraries of one seed are nested (a larger library only adds trajectories). With
``--branches`` every second extra is a branch trajectory instead (``library.branch_fraction
=0.5``), started on a rest start's trajectory, swimming, with a new target (:func:`extras`,
:func:`rhddp.swimmer.tasks.branch_starts`); the libraries stay nested. The study of the results
page (:data:`MAIN`, the CLI's default; ``--no-refine`` for rest starts only) *refines*: each
step up in size adds half its extras as trajectories started where the smaller library's
controller failed on training episodes (:func:`schedule`, :func:`.libraries.base_library`,
:mod:`rhddp.refine`); the refined ones differ by base, the rest starts are shared. Each library
controls the pipeline's divergence episodes (``experiment=divergence_paper``: start at rest,
first target 3-6 m away, two surprise jumps within 1 rad of straight behind, 400 steps, 256
episodes; :func:`experiments.pipeline.evaluate`) under each limit setting (none; joint angular
velocity 2 rad/s, the paper's; torque 10 N m).

Every episode is classified twice:

- ``diverged`` (the pipeline's definition): a torque, joint angular velocity or kinetic
  energy crossed :class:`~rhddp.swimmer.params.DivergenceBounds` (100 N m, 30 rad/s, 1e3 J)
  or a value became non-finite;
- ``blow_up``: the same episode, simulated on with bounds 1000 times larger, became
  non-finite or crossed those: a numerical blow-up, not a brief crossing of a bound.

Without limits, the episodes are also run with the plant integrated in 5 RK4 substeps
(``swimmer.substeps=5``; the library is the same): a blow-up that disappears there is the
integrator's, one that stays is the controller's. Every library is evaluated with each of the
study's ``metrics`` (:data:`MAIN`: the controller's default, folded, and the wrapped one it
replaced; the first is the one the verdict reads); with ``raw_metric`` the base-ahead
libraries also with the paper's raw Euclidean metric on unwrapped angles (no limits).

A last check tests the earlier explanation of divergence ("the target offset dominates the
nearest neighbour") against the periodic-angle one: the base-ahead 21-trajectory library of
the first seed (3 and 5 links) with the target offset weighted 0.1-3 in either metric
(:func:`.measure.weight_check`, ``weights.parquet``).

Writes ``<out>/d<links>_s<seed>.parquet`` (one row per episode and configuration),
``weights.parquet``, the pooled libraries ``lib_d<links>_s<seed>.npz`` (built once) and the
refined ones ``lib_d<links>_s<seed>_refined_<base>.npz``,
``params.json`` and, last, ``done.json``; a file whose parameters match is
reused, so an interrupted study resumes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: Bumped when what the study measures changes (older files are then not reused).
METHOD = 1
BASES = {"ahead": 0.0, "aside": math.pi / 2, "behind": math.pi}
#: (label, torque limit, joint angular-velocity limit)
LIMITS = (("none", None, None), ("angular velocity 2 rad/s", None, 2.0),
          ("torque 10 N m", 10.0, None))
BLOW_UP_FACTOR = 1000.0


@dataclass(frozen=True)
class Study:
    """What to run. ``episodes``/``episode_steps``/``jump_steps``: the evaluation episodes
    (defaults: ``experiment=divergence_paper``'s); ``receding_steps``: steps per library
    trajectory (long enough to brake and stop); ``raw_metric``: also evaluate the base-ahead
    libraries with the raw metric; ``substeps``: the plant's substeps for the integrator check
    (1: skip it); ``branches``: every second extra is a branch trajectory (:func:`extras`);
    ``refine``: each step up in size adds half its extras (rounded down) as *refined*
    trajectories, one refinement round per step (:func:`schedule`,
    :func:`.libraries.base_library`).
    ``refine`` defaults to False, what runs before it existed did (so their files are
    reused); the study of the results page is :data:`MAIN`, with refinement. ``metrics``:
    the controller metrics every library is evaluated with, under every limit setting (the
    first is the study's own, the one its verdict reads; :mod:`rhddp.library`);
    ``refine_metric``: the metric of the controller whose failures place the refined starts.
    Both default to ``"wrapped"``, what runs before they existed did."""

    links: tuple[int, ...] = (3, 5, 10)
    seeds: tuple[int, ...] = (0, 1, 2)
    bases: tuple[str, ...] = tuple(BASES)
    sizes: tuple[int, ...] = (1, 6, 11, 21, 41)
    horizon: int = 40
    receding_steps: int = 150
    episodes: int = 256
    episode_steps: int = 400
    jump_steps: tuple[int, ...] = (150, 250)
    raw_metric: bool = True
    substeps: int = 5
    equations: str = "exact"
    reward_form: str = "paper"
    weight_check: bool = True
    branches: bool = False
    method: int = METHOD
    refine: bool = False
    metrics: tuple[str, ...] = ("wrapped",)
    refine_metric: str = "wrapped"

    def __post_init__(self) -> None:
        from rhddp.library import check_metric

        if not self.metrics or len(set(self.metrics)) != len(self.metrics):
            raise ValueError(f"metrics must be distinct and not empty, got {self.metrics!r}")
        for m in (*self.metrics, self.refine_metric):
            check_metric(m)
        if self.branches and self.refine:
            raise ValueError("a study has branch or refined extras, not both "
                             "(branches=True and refine=True)")


#: The RLPy/GRL ports' equations and RLPy's reward (issue 14, item 4): does the paper's divergence
#: follow from them? Torch backend only (slow), so smaller: ~7 min at 3 links, ~25 at 5 here.
RLPY = Study(links=(3, 5), seeds=(0,), bases=("ahead", "behind"), sizes=(1, 6, 21),
             equations="rlpy", reward_form="rlpy", raw_metric=False, weight_check=False)

QUICK = Study(links=(3, 5), seeds=(0, 1), sizes=(1, 6, 21), receding_steps=80, episodes=64,
              episode_steps=300, jump_steps=(100, 200), refine=True,
              metrics=("folded", "wrapped"))

#: The study of docs/results.md: every default, with refined extras, evaluated with the
#: controller's default metric (folded) and the wrapped one it replaced. The refined starts
#: stay those the wrapped controller's failures placed (what they were built with).
MAIN = Study(refine=True, metrics=("folded", "wrapped"))

def _counts(study: Study) -> tuple[int, int]:
    """Rest-start and branch extras of the largest library."""
    n = max(study.sizes) - 1
    return (n - n // 2, n // 2) if study.branches else (n, 0)


def schedule(study: Study) -> list[tuple[int, int, int]]:
    """``(size, rest starts, refined)`` of each library size, in increasing size. Without
    ``study.refine`` every extra is a rest start; with it, each step up from the previous size
    (1 before the first) by ``Δ`` adds ``Δ − ⌊Δ/2⌋`` rest starts, then ``⌊Δ/2⌋`` refined
    trajectories found by one refinement round on the library with those rest starts
    (sizes 1, 6, 11, 21, 41: 0/0, 3/2, 6/4, 11/9, 21/19)."""
    out, rest, ref, prev = [], 0, 0, 1
    for size in sorted(set(study.sizes)):
        step = size - prev
        add = step // 2 if study.refine else 0
        rest, ref, prev = rest + step - add, ref + add, size
        out.append((size, rest, ref))
    return out


def extras(study: Study, size: int) -> list[int]:
    """The trajectory ids of the extras of the library of ``size`` (after its base): the rest
    starts in order, or with ``study.branches`` rest 0, branch 0, rest 1, branch 1, … —
    ``floor((size − 1) / 2)`` branches, each on a rest start the library holds
    (:func:`rhddp.swimmer.tasks.branch_starts`), so the libraries of a seed stay nested and each is
    drawn as ``build_library(size, branches=(size - 1) // 2)`` draws one. With
    ``study.refine``: the :func:`schedule`'s rest starts, then its refined trajectories, whose
    ids follow the pooled library's (:func:`.libraries.base_library`)."""
    nb = len(study.bases)
    rest, _ = _counts(study)
    if study.refine:
        n_rest, n_ref = next((r, f) for s, r, f in schedule(study) if s == size)
        return [*range(nb, nb + n_rest), *range(nb + rest, nb + rest + n_ref)]
    if not study.branches:
        return list(range(nb, nb + size - 1))
    return [nb + i // 2 if i % 2 == 0 else nb + rest + i // 2 for i in range(size - 1)]
