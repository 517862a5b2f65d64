"""Dataclass schemas of the pipeline's Hydra configs (one per config group), and validation.

Every group under ``conf/`` merges into one field of :class:`RunConfig`, registered in Hydra's
ConfigStore as ``run_schema`` and listed first in ``conf/config.yaml``'s defaults. OmegaConf
then rejects, at composition, an unknown key (``swimmer.nlinks=3``), a value of the wrong
type (``swimmer.n_links=three``) and an unknown enum value (``solver.q_model=newton``);
Hydra itself rejects an unknown group or option. Ranges (``3 <= n_links <= 10``, ``dt > 0``,
...) are checked by each dataclass's ``__post_init__``, which runs in :func:`validate`
(``OmegaConf.to_object``). The entry points validate every job before any work starts
(:mod:`experiments.callbacks`).

The groups that configure a library object do not restate its defaults: their schemas are
generated from the library's dataclasses (:func:`schema_of`, :mod:`experiments.schema`), and
:func:`to_library` turns a validated group back into one. So each default lives in one place:

- ``swimmer``: :class:`rhddp.swimmer.params.SwimmerParams`;
- ``solver``: :func:`rhddp.receding.default_ddp`, the rest :class:`rhddp.ddp.DDPSettings`;
- ``receding``: :class:`rhddp.receding.RecedingSettings`;
- ``reward``: :class:`rhddp.swimmer.params.RewardWeights`;
- ``evaluate.limits``: :class:`rhddp.controller.Limits`;
- ``evaluate.bounds``: :class:`rhddp.swimmer.params.DivergenceBounds`.

The other groups (``library``, ``targets``, ``evaluate``, ``runtime``) are the pipeline's own
and have their defaults here. This module imports neither torch nor the rest of the library
(only its torch-free settings modules), so that a bad override fails in about a second.
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import hashlib
import json
import math
import types
from dataclasses import dataclass, field
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

from experiments.schema import (  # noqa: F401  (the public schema machinery, re-exported)
    SEED_MAX,
    ConfigError,
    branch_count,
    from_mapping,
    grow_schedule,
    refine_count,
    require,
    require_at_least_one,
    require_fraction,
    require_positive,
    require_range,
    require_seed,
    schema_of,
    step_refined,
    task_part,
    task_view,
    to_library,
    to_schema,
)
from rhddp.ddp.settings import DDPSettings, QModel
from rhddp.settings import Limits, RecedingSettings, default_ddp, valid_gain_cap
from rhddp.swimmer.params import DivergenceBounds, RewardWeights, SwimmerParams

#: Link counts the pipeline accepts (the paper's range).
MIN_LINKS, MAX_LINKS = 3, 10

#: The base trajectory's target directions (:data:`rhddp.swimmer.tasks.BASES`, restated here
#: so that validating a config does not import torch; a test checks they agree).
BASE_NAMES = ("ahead", "aside", "behind")
#: The files a run can write (``outputs``): the library, its tables, the episodes' tables.
OUTPUTS = ("library", "receding", "plans", "episodes", "steps")
#: What goes into the recording of the episodes (``evaluate.record``).
RECORD_CHOICES = ("first", "outcomes")

#: The library controller's metrics, default first: :data:`rhddp.library.METRICS` (restated
#: so that this module stays torch-free; tests/test_periodic.py checks that they agree).
LIBRARY_METRICS = ("folded", "wrapped", "raw")
#: How refinement picks its training episodes (``library.refine_pick``): those of
#: :data:`rhddp.refine.PICKS`, restated so that this module stays torch-free
#: (tests/test_study_checks.py checks that they agree)
REFINE_PICKS = ("worst", "random")
#: The folded metric's fold shapes and default fold start (``evaluate.fold``,
#: ``evaluate.fold_from``): :data:`rhddp.library.FOLDS` and :data:`rhddp.library.FOLD_FROM`,
#: restated likewise (tests/test_fold_check.py checks them)
FOLDS = ("fold", "clip")
FOLD_FROM = 0.6
#: The library controller's default gain cap (``evaluate.gain_cap``):
#: :data:`rhddp.library.GAIN_CAP`, restated likewise (tests/test_gain_cap.py checks it)
GAIN_CAP = 5.0
#: The angular-velocity limit's rules (``evaluate.limit_rule``), default first: those of
#: :data:`rhddp.swimmer.limit_rules.RULES`, restated likewise (tests/test_limits_rules.py
#: checks them)
LIMIT_RULES = ("zero", "scaled", "lookahead")
#: Which episodes the ``steps`` table holds (``evaluate.steps_of``), default first.
STEPS_OF = ("all", "diverged", "torque")
#: The torque (N m) over which ``evaluate.steps_of=torque`` keeps an episode's steps: the
#: divergence bound's default (:class:`rhddp.swimmer.params.DivergenceBounds`).
STEPS_TORQUE = DivergenceBounds().max_torque

#: Top-level keys that do not change a run's results: left out of the config hash and of
#: the run directory's name (see :func:`config_hash`).
NON_RESULT_KEYS = ("name", "out_dir", "runtime")
#: Optional sections, null unless a run sets them: left out of the config hash while null, so
#: that adding one leaves every earlier run's hash (and directory) as it was.
OPTIONAL_KEYS = ("measure", "variant", "online")
#: Keys added after runs had been made, with the value those runs had: left out of the
#: config hash while they have it, so that every earlier run keeps its hash (and directory).
LATER_KEYS = {("library", "refine_pick"): REFINE_PICKS[0], ("evaluate", "fold_from"): FOLD_FROM,
              ("evaluate", "fold"): FOLDS[0], ("evaluate", "limit_rule"): LIMIT_RULES[0],
              ("evaluate", "steps_of"): STEPS_OF[0], ("evaluate", "steps_torque"): STEPS_TORQUE,
              ("library", "limits"): {"torque": None, "angular_velocity": None},
              ("evaluate", "targets"): None, ("library", "refine_limits"): [],
              ("evaluate", "gain_cap"): None, ("library", "refine_gain_cap"): None}
#: The swimmer's equations and the receding reward's forms (``variant``): those of
#: :class:`rhddp.swimmer.Swimmer` and :class:`rhddp.settings.RecedingSettings`, restated so
#: that this module stays torch-free (tests/test_variant_pipeline.py checks that they agree).
EQUATIONS = ("exact", "rlpy")
REWARD_FORMS = ("paper", "rlpy")
#: The tables a solver run measures (``measure.table``, :mod:`experiments.solver_runs`).
MEASURE_TABLES = ("ddp_convergence", "solver_speed", "receding_speed")


class TargetKind(enum.Enum):
    fixed = "fixed"
    jumps = "jumps"
    moving = "moving"


# ---------------------------------------------------------------------- library schemas
def _check_swimmer(self: Any) -> None:
    require(MIN_LINKS <= self.n_links <= MAX_LINKS, "swimmer.n_links",
            f"must be between {MIN_LINKS} and {MAX_LINKS}", self.n_links)
    require_positive(self, "swimmer", "kn", "kt", "dt")
    require(self.substeps >= 1, "swimmer.substeps", "must be >= 1", self.substeps)
    require(self.kn > self.kt, "swimmer.kn", f"must exceed swimmer.kt={self.kt}", self.kn)
    for name in ("link_length", "link_mass"):
        v = getattr(self, name)
        values = list(v) if isinstance(v, list | tuple) else [v]
        ok = (len(values) in (1, self.n_links) and all(
            isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
            and x > 0 for x in values))
        require(ok, f"swimmer.{name}",
                f"must be a positive number or {self.n_links} positive numbers", v)


SwimmerConfig = schema_of(
    SwimmerParams, "SwimmerConfig", check=_check_swimmer,
    # a number or one per link: OmegaConf types neither union, the check above does
    types={"link_length": Any, "link_mass": Any},
    doc="``swimmer/``: the plant, :class:`rhddp.swimmer.params.SwimmerParams` "
        "(docs/design.md §2). Lengths and masses: a number or one per link.")


def _check_solver(self: Any) -> None:
    require_at_least_one(self, "solver", "max_iterations", "line_search_steps")
    require_positive(self, "solver", "collocation_scale", "mu_max", "alpha_min", "tol_expected",
                     "tol_control")
    require(self.mu_init >= 0 and self.mu_min >= 0, "solver.mu_init/mu_min",
            "must be >= 0", (self.mu_init, self.mu_min))
    require(self.mu_growth > 1, "solver.mu_growth", "must be > 1", self.mu_growth)
    require(0 < self.mu_shrink < 1, "solver.mu_shrink", "must be in (0, 1)", self.mu_shrink)
    require(0 < self.alpha_min <= 1, "solver.alpha_min", "must be in (0, 1]", self.alpha_min)
    require(self.collocation_pattern in ("minimal", "symmetric"), "solver.collocation_pattern",
            "must be 'minimal' or 'symmetric'", self.collocation_pattern)


SolverConfig = schema_of(
    DDPSettings, "SolverConfig", defaults=default_ddp(), check=_check_solver,
    # the library also takes per-dimension scales and an explicit pattern tensor
    types={"q_model": QModel, "collocation_scale": float, "collocation_pattern": str},
    doc="""``solver/``: DDP settings, :class:`rhddp.ddp.DDPSettings` with the
    receding-horizon defaults of :func:`rhddp.receding.default_ddp`.

    max_iterations: iterations of a solve from scratch (the first receding-horizon step);
    warm re-solves get ``receding.warm_iterations``.
    """)


def _check_receding(self: Any) -> None:
    require_at_least_one(self, "receding", "horizon", "steps", "warm_iterations")
    require(math.isfinite(self.init_noise) and self.init_noise >= 0, "receding.init_noise",
            "must be >= 0 and finite", self.init_noise)
    require_seed(self, "receding.seed")
    bad = [s for s in self.plan_steps if not 0 <= s < self.steps]
    require(not bad, "receding.plan_steps", f"must lie in [0, receding.steps={self.steps})",
            list(self.plan_steps))


RecedingConfig = schema_of(
    RecedingSettings, "RecedingConfig", check=_check_receding,
    # the cold solve's iterations are solver.max_iterations, the weights reward.cx/cu
    exclude=("first_iterations", "ddp", "cx", "cu", "reward_form", "warm_regularization"),
    types={"plan_steps": list[int]}, convert={"plan_steps": tuple},
    doc="""``receding/``: receding-horizon DDP (:class:`rhddp.receding.RecedingSettings`).

    horizon: ``N``; steps: receding steps ``T`` per library trajectory; warm_iterations: DDP
    iterations of each warm re-solve; init_noise/seed: the cold start's control noise;
    plan_steps: receding steps whose whole finite-horizon plan is recorded (Fig. 1a).
    """)


def _limits_check(section: str):
    def check(self: Any) -> None:
        for name in ("torque", "angular_velocity"):
            v = getattr(self, name)
            require(v is None or (math.isfinite(v) and v > 0), f"{section}.{name}",
                    "must be positive or null", v)

    return check


LimitsConfig = schema_of(
    Limits, "LimitsConfig", check=_limits_check("evaluate.limits"),
    doc="Hard limits on the controller's output (:class:`rhddp.controller.Limits`); null: off.")

LibraryLimitsConfig = schema_of(
    Limits, "LibraryLimitsConfig", check=_limits_check("library.limits"),
    doc="Limits on the control the library's trajectories are swum with "
        "(:func:`rhddp.receding.receding_horizon`'s ``limits``); null: off.")


RefineLimitsConfig = schema_of(
    Limits, "RefineLimitsConfig", check=_limits_check("library.refine_limits"),
    doc="Limits of one simulation of the refinement training episodes "
        "(:class:`rhddp.settings.RefineSettings`' ``limits``); null: off.")


def _check_bounds(self: Any) -> None:
    require_positive(self, "evaluate.bounds", "max_torque", "max_angular_velocity", "max_energy")


BoundsConfig = schema_of(
    DivergenceBounds, "BoundsConfig", check=_check_bounds,
    doc="Divergence bounds (:class:`rhddp.swimmer.params.DivergenceBounds`).")


def _check_reward(self: Any) -> None:
    require_positive(self, "reward", "cx", "cu")


RewardConfig = schema_of(
    RewardWeights, "RewardConfig", check=_check_reward,
    doc="Reward weights of eq. (8), ``r = −cx |p|²/sqrt(|p|²+1) − cu |u|²`` "
        "(:class:`rhddp.swimmer.params.RewardWeights`).")


# ---------------------------------------------------------------------- the pipeline's groups
@dataclass
class LibraryConfig:
    """``library/``: how many receding-horizon trajectories, and how the extra ones are drawn.

    size: trajectories (1: only the base one, a straight swimmer with its target 5 m ahead);
    the ``size − 1`` others start at rest with a random heading and jittered shape, target at
    a distance uniform in ``distance`` in a random direction (:func:`rhddp.swimmer.sample_tasks`),
    drawn from ``seed``. ``branch_fraction``: ``floor(branch_fraction · (size − 1))`` of those
    instead start on the rest starts' trajectories, swimming, at a step ``>= 20``, with a new
    target drawn the same way (:func:`rhddp.swimmer.branch_starts`); 0 (the default): every
    extra at rest (0.5, every second extra, did not reach or diverge better over three
    library seeds: docs/results.md, "Where we differ").

    ``refine_fraction``: ``floor(refine_fraction · (size − 1))`` of the extras are *refined*
    trajectories instead, added after the others in ``refine_rounds`` rounds: each round runs
    the library built so far on ``refine_episodes`` training episodes, drawn as the
    evaluation's are (``targets``, ``evaluate.steps``) from seeds of their own (``seed``,
    round), and starts one trajectory at each of the worst episodes, at its state and target
    of the last target change before it failed (:func:`rhddp.refine.refine_library`). 0 here;
    ``experiment=divergence_paper`` sets 0.5 (docs/results.md, divergence vs. library size).
    ``refine_metric``: the metric of the controller whose failures place the refined starts.
    ``refine_pick``: ``worst`` (the default: the worst training episodes) or ``random``
    (uniformly drawn ones, from ``SeedSequence([seed, round])``: the control that tells whether
    looking at the failures matters, ``python -m analysis.studies.divergence.refine_check``).

    ``limits``: the limits the trajectories are swum under (``receding_horizon(...,
    limits=...)``: the planner unchanged, the plant given the limited first control, so every
    stored state is one the limited swimmer reached); null (the default): none. They are
    part of every trajectory's store key when set. Refinement still places its starts where
    the library fails without limits unless ``refine_limits`` names them too (what
    :func:`rhddp.swimmer.tasks.build_library`'s ``limits=`` does).

    ``refine_limits``: the limits the growth steps' training episodes are run under, each
    entry one simulation of them, a step's refined starts split among the entries
    (:class:`rhddp.settings.RefineSettings`' ``limits``; the trajectories are still swum under
    ``limits``); empty (the default): one simulation without limits. Set, it is part of every
    step's store key.

    ``refine_gain_cap``: the gain cap of the controller that runs the growth steps' training
    episodes (:class:`rhddp.settings.RefineSettings`' ``gain_cap``); null (the default): the
    stored gains as they are. Set, it is part of every step's store key.

    ``grow``: library sizes to grow through (the ones below ``size``, then ``size``), one
    refinement round per step, each refining ``⌊refine_fraction · Δ⌋`` of the step's ``Δ``
    new trajectories on the library of the steps before (:func:`rhddp.settings.
    grow_schedule`): with the same ``grow``, the library of 21 is inside the library of 41,
    so a sweep over ``library.size`` costs what its largest library costs (the trajectory
    store, ``runtime.store``, keeps every trajectory and step). Empty (the default):
    ``refine_rounds`` rounds. ``base``: where the base trajectory's target lies, 5 m from the
    nose: ``ahead`` (the default), ``aside`` or ``behind`` (:data:`rhddp.swimmer.tasks.BASES`).
    """

    size: int = 6
    seed: int = 0
    distance: list[float] = field(default_factory=lambda: [2.0, 8.0])
    branch_fraction: float = 0.0
    refine_fraction: float = 0.0
    refine_rounds: int = 2
    refine_episodes: int = 64
    refine_metric: str = LIBRARY_METRICS[0]
    grow: list[int] = field(default_factory=list)
    base: str = "ahead"
    refine_pick: str = REFINE_PICKS[0]
    limits: LibraryLimitsConfig = field(default_factory=LibraryLimitsConfig)
    refine_limits: list[RefineLimitsConfig] = field(default_factory=list)
    refine_gain_cap: float | None = None

    def __post_init__(self) -> None:
        require(self.size >= 1, "library.size", "must be >= 1", self.size)
        require(valid_gain_cap(self.refine_gain_cap), "library.refine_gain_cap",
                "must be null or a finite number >= 1", self.refine_gain_cap)
        require(self.refine_metric in LIBRARY_METRICS, "library.refine_metric",
                f"must be one of {list(LIBRARY_METRICS)}", self.refine_metric)
        require(self.refine_pick in REFINE_PICKS, "library.refine_pick",
                f"must be one of {list(REFINE_PICKS)}", self.refine_pick)
        require(all(isinstance(g, int) and not isinstance(g, bool) and g >= 1
                    for g in self.grow), "library.grow", "must be a list of sizes >= 1",
                self.grow)
        require(self.base in BASE_NAMES, "library.base", f"must be one of {list(BASE_NAMES)}",
                self.base)
        require(not self.refine_limits or bool(self.grow), "library.refine_limits",
                "sets the limits of growth steps' training episodes: set library.grow with it",
                self.refine_limits)
        lims = [(lim.torque, lim.angular_velocity) for lim in self.refine_limits]
        lims = [(None, None) if lim == (None, None) else lim for lim in lims]
        require(len(set(lims)) == len(lims), "library.refine_limits",
                "names a limit setting twice", self.refine_limits)
        require(not (self.grow and self.branch_fraction > 0), "library.grow",
                "grows rest starts and refined trajectories: set library.branch_fraction=0 "
                "with it", self.grow)
        require_seed(self, "library.seed")
        require_range(self, "library", "distance")
        require_fraction(self, "library.branch_fraction", "branch_fraction")
        require_fraction(self, "library.refine_fraction", "refine_fraction")
        for name in ("refine_rounds", "refine_episodes"):
            v = getattr(self, name)
            require(isinstance(v, int) and not isinstance(v, bool) and v >= 1,
                    f"library.{name}", "must be an integer >= 1", v)
        b = branch_count(self.size, self.branch_fraction)
        r = refine_count(self.size, self.refine_fraction)
        require(b + r <= self.size - 1, "library.refine_fraction",
                f"leaves no room: {b} branch + {r} refined trajectories > the size - 1 = "
                f"{self.size - 1} extras (lower library.branch_fraction or refine_fraction)",
                self.refine_fraction)
        if self.grow and self.refine_fraction > 0:  # one round per size step
            r = max(step_refined(grow_schedule(self.size, self.grow, self.refine_fraction)))
            what = f"the {r} refined trajectories of the largest step of library.grow"
        else:
            what = f"the {r} refined trajectories"
        require(r <= self.refine_episodes, "library.refine_episodes",
                f"must be >= {what} (one start per training episode)", self.refine_episodes)


@dataclass
class TargetsConfig:
    """``targets/``: the target schedule of the closed-loop episodes.

    Every episode starts from a straight swimmer at rest; its first target lies at a distance
    uniform in ``distance`` from the nose, in a direction uniform within ``±angle`` (rad) of
    straight ahead. Then, by ``kind``:

    - ``fixed``: the target stays.
    - ``jumps``: at each of ``jump_steps`` it jumps to a distance uniform in ``jump_radius``
      from the nose, at an angle uniform within ``±jump_angle`` of straight *behind*
      (:class:`rhddp.simulate.JumpingTargets`).
    - ``moving``: it moves on a circle of radius ``radius`` at ``speed`` m/s, starting from
      the first target (:class:`rhddp.simulate.MovingTargets`).
    """

    kind: TargetKind = TargetKind.fixed
    distance: list[float] = field(default_factory=lambda: [5.0, 5.0])
    angle: float = 0.0
    jump_steps: list[int] = field(default_factory=list)
    jump_radius: list[float] = field(default_factory=lambda: [2.0, 5.0])
    jump_angle: float = math.pi
    radius: float = 3.0
    speed: float = 0.1

    def check(self, prefix: str = "targets") -> None:
        """Raise :class:`ConfigError` naming ``<prefix>.<key>`` for a bad value (the schedule
        is ``targets`` or ``evaluate.targets``: :meth:`RunConfig.__post_init__` checks both)."""
        require_range(self, prefix, "distance")
        require_range(self, prefix, "jump_radius")
        require(0 <= self.angle <= math.pi + 1e-9, f"{prefix}.angle", "must be in [0, pi]",
                self.angle)
        require(0 <= self.jump_angle <= math.pi + 1e-9, f"{prefix}.jump_angle",
                "must be in [0, pi]", self.jump_angle)
        require_positive(self, prefix, "radius", "speed")
        require(self.kind != TargetKind.jumps or len(self.jump_steps) > 0,
                f"{prefix}.jump_steps", f"must not be empty for {prefix}.kind=jumps",
                list(self.jump_steps))
        require(all(s >= 1 for s in self.jump_steps), f"{prefix}.jump_steps", "must be >= 1",
                list(self.jump_steps))
        # JumpingTargets draws one offset per listed step: a repeated step would waste one
        require(len(set(self.jump_steps)) == len(self.jump_steps), f"{prefix}.jump_steps",
                "must not repeat a step", list(self.jump_steps))


@dataclass
class EvaluateConfig:
    """``evaluate/``: closed-loop episodes of the library's nearest-neighbour controller.

    library_file: for ``experiments.evaluate``: the library to evaluate (``experiments.run``
    evaluates the library it has just built and ignores this); record_episodes: how many of
    the episodes go into the Rerun recording (the tables hold all); trail_steps: length of
    the nose trail drawn there; reach_radius: "reached the target" radius (m) of the metrics.
    metric: the controller's nearest-neighbour metric, ``folded`` (default: relative angles
    modulo 2π in the search, and their differences folded back to 0 at half a turn in the
    policy and the value model), ``wrapped`` (modulo 2π everywhere) or ``raw`` (the paper's
    plain differences), see :mod:`rhddp.library`; k: 1 (the nearest point), or the number of
    nearest points among which the controller takes the one of highest predicted value.

    record: which episodes the recording holds: ``first`` (the first ``record_episodes``) or
    ``outcomes`` (the first diverged, the first that missed its last target and the first that
    reached it, those that exist; a study's recording). blow_up_factor: when set (the
    divergence study: 1000) and an episode diverged, the episodes are simulated again with
    bounds that many times larger, and ``blow_up`` in the episodes table says which crossed
    those too (or became non-finite): a numerical blow-up, not a brief crossing of a bound.
    substeps: the plant's RK4 substeps in the episodes (null: ``swimmer.substeps``); the
    library stays the one built with ``swimmer.substeps`` (is a divergence the integrator's or
    the controller's?). target_weight: the weight of the target offset (the first two internal
    coordinates) in the controller's metric, times the library's own scale (1: unchanged; the
    study's check of "the target offset dominates the nearest neighbour"). fold_from, fold:
    the ``folded`` metric's fold (:func:`rhddp.library.folded_difference`: the policy's
    relative-angle difference kept up to ``fold_from`` of a half turn, then brought back to 0
    at half a turn, ``fold``, or held there, ``clip``; the study's fold check). limit_rule:
    how the angular-velocity limit acts (:mod:`rhddp.swimmer.limit_rules`): ``zero`` (the
    default, :func:`rhddp.controller.apply_limits`: a torque that speeds up a joint already
    beyond the limit is zeroed), ``scaled`` or ``lookahead`` (rules that act before a joint is
    fast; need ``evaluate.limits.angular_velocity``). steps_of: the episodes the ``steps``
    table holds: ``all`` (the default), ``diverged`` or ``torque`` (those whose torque
    crossed ``steps_torque`` N m at some step; default 100, the divergence bound's).
    targets: the episodes' target schedule (a :class:`TargetsConfig`) where it differs from
    ``targets``, which stays the schedule the library is refined on (its training episodes):
    a library's reach on a schedule it was not trained for (null: ``targets``). gain_cap: no
    library point's gain acts with a spectral norm above ``gain_cap`` times the library's
    median (:class:`rhddp.controller.LibraryController`; default 10, null: the gains as
    stored; runs made before the key existed had null).
    """

    episodes: int = 16
    steps: int = 300
    seed: int = 0
    limits: LimitsConfig = field(default_factory=LimitsConfig)
    bounds: BoundsConfig = field(default_factory=BoundsConfig)
    reach_radius: float = 0.3
    record_episodes: int = 8
    trail_steps: int = 100
    library_file: str | None = None
    metric: str = LIBRARY_METRICS[0]
    k: int = 1
    record: str = "first"
    blow_up_factor: float | None = None
    substeps: int | None = None
    target_weight: float = 1.0
    fold_from: float = FOLD_FROM
    fold: str = FOLDS[0]
    limit_rule: str = LIMIT_RULES[0]
    steps_of: str = STEPS_OF[0]
    steps_torque: float = STEPS_TORQUE
    targets: TargetsConfig | None = None
    gain_cap: float | None = GAIN_CAP

    def __post_init__(self) -> None:
        require_at_least_one(self, "evaluate", "episodes", "steps", "k")
        require(valid_gain_cap(self.gain_cap), "evaluate.gain_cap",
                "must be null (no cap) or a finite number >= 1", self.gain_cap)
        require(self.limit_rule in LIMIT_RULES, "evaluate.limit_rule",
                f"must be one of {list(LIMIT_RULES)}", self.limit_rule)
        require(self.limit_rule == LIMIT_RULES[0] or self.limits.angular_velocity is not None,
                "evaluate.limit_rule", "is a rule of the angular-velocity limit: set "
                "evaluate.limits.angular_velocity (or limits=angular_velocity) with it",
                self.limit_rule)
        require(self.steps_of in STEPS_OF, "evaluate.steps_of",
                f"must be one of {list(STEPS_OF)}", self.steps_of)
        require_positive(self, "evaluate", "steps_torque")
        require(isinstance(self.fold_from, (int, float)) and 0.0 < self.fold_from < 1.0,
                "evaluate.fold_from", "must lie in (0, 1)", self.fold_from)
        require(self.fold in FOLDS, "evaluate.fold", f"must be one of {list(FOLDS)}", self.fold)
        require_positive(self, "evaluate", "target_weight")
        require(self.record in RECORD_CHOICES, "evaluate.record",
                f"must be one of {list(RECORD_CHOICES)}", self.record)
        require(self.blow_up_factor is None or (isinstance(self.blow_up_factor, (int, float))
                                                and self.blow_up_factor > 1),
                "evaluate.blow_up_factor", "must be null or a number > 1", self.blow_up_factor)
        require(self.substeps is None or (isinstance(self.substeps, int)
                                          and not isinstance(self.substeps, bool)
                                          and self.substeps >= 1),
                "evaluate.substeps", "must be null or an integer >= 1", self.substeps)
        require(self.metric in LIBRARY_METRICS, "evaluate.metric",
                f"must be one of {list(LIBRARY_METRICS)}", self.metric)
        require(self.record_episodes >= 0, "evaluate.record_episodes", "must be >= 0",
                self.record_episodes)
        require(self.trail_steps >= 1, "evaluate.trail_steps", "must be >= 1", self.trail_steps)
        require_positive(self, "evaluate", "reach_radius")
        require_seed(self, "evaluate.seed")


@dataclass
class RuntimeConfig:
    """How to run, not what: left out of the config hash and the run directory's name.

    threads: torch and numba threads per run (1 on shared machines and in parallel sweeps);
    progress: tqdm bars (null: only on a terminal; TQDM_DISABLE=1 silences them);
    record: write the Rerun recording; wait_for_lock: wait for another process that holds the
    run (or sweep) directory's lock instead of refusing (experiments.rundir.acquire);
    store: the trajectory store's directory (``conf/config.yaml``: ``$RHDDP_STORE`` if set,
    else ``${out_dir}/store``; null: no store, every trajectory computed),
    :mod:`experiments.store`.
    """

    threads: int = 1
    progress: bool | None = None
    record: bool = True
    wait_for_lock: bool = False
    store: str | None = None

    def __post_init__(self) -> None:
        require(self.threads >= 1, "runtime.threads", "must be >= 1", self.threads)


@dataclass
class VariantConfig:
    """``variant``: the RLPy/GRL variant the divergence study is checked against
    (``experiment=divergence_rlpy``; docs/design.md, "A studied variant"). Null in every
    other run: the exact equations and eq. (8).

    equations: the swimmer's (``exact``: the Euler–Lagrange equations; ``rlpy``: the RLPy/GRL
    ports', with their extra generalized force);
    reward_form: the receding-horizon reward's (``paper``: eq. (8); ``rlpy``: RLPy's
    ``|p|²/(|p| + 1)``). Both are in the trajectory store's keys.
    """

    equations: str = "exact"
    reward_form: str = "paper"

    def __post_init__(self) -> None:
        require(self.equations in EQUATIONS, "variant.equations",
                f"must be one of {list(EQUATIONS)}", self.equations)
        require(self.reward_form in REWARD_FORMS, "variant.reward_form",
                f"must be one of {list(REWARD_FORMS)}", self.reward_form)


#: The outputs an ``online`` run can write: it builds no library.
ONLINE_OUTPUTS = ("episodes", "steps")


@dataclass
class OnlineConfig:
    """``online``: the episodes controlled by online receding-horizon DDP
    (:class:`rhddp.mpc.MPCController`: the ``receding`` group's settings, re-solved at every
    step, the ``evaluate.limits`` applied) instead of a library; no library is built
    (``experiment=divergence_online``; null in every other run). About 30 times slower than a
    library's episodes, so a run can take a slice of them: episodes ``first`` to ``first +
    count − 1`` of the ``evaluate.episodes`` drawn (``count`` null: to the last). They are the
    same episodes, starts and jumps, as those of a library run with the same ``evaluate`` and
    ``targets`` (the tables' ``episode`` column numbers them in the whole set), so chunks in
    a sweep over ``online.first`` add up to the whole set and compare with a library's
    episode by episode.
    """

    first: int = 0
    count: int | None = None

    def __post_init__(self) -> None:
        require(isinstance(self.first, int) and not isinstance(self.first, bool)
                and self.first >= 0, "online.first", "must be an integer >= 0", self.first)
        require(self.count is None or (isinstance(self.count, int)
                                       and not isinstance(self.count, bool) and self.count >= 1),
                "online.count", "must be null or an integer >= 1", self.count)


@dataclass
class MeasureConfig:
    """``measure``: what a solver run measures (``python -m experiments.solver_runs``,
    :mod:`experiments.solver_runs`; null in every other run). The task is the DDP
    benchmark's: a straight swimmer (``swimmer``) at rest, a target 5 m from its nose at
    angle ``2 + 2 pi b / problems`` for problem ``b``, ``horizon`` steps, zero initial
    controls, DDP with the ``solver`` group's settings.

    table: ``ddp_convergence`` (DDP from scratch, every iteration's reward, ``iterations``
    at most), ``solver_speed`` (seconds per iteration over ``iterations`` iterations, after
    an untimed warm-up) or ``receding_speed`` (seconds per warm receding-horizon step,
    ``MPCController``, over ``steps`` steps after an untimed pass; the ``receding`` group's
    warm-up and horizon are not used: ``horizon`` and the solver's settings are);
    problems: the batch of problems solved together; method: the measurement's version, in
    the config hash so that runs measured the old way are not reused after it changes (3:
    measured after the vectorized blocked kernels and the compiled line-search and cloud
    hooks; 2: warm receding steps timed one by one; docs/performance.md).
    """

    table: str = "ddp_convergence"
    problems: int = 2
    iterations: int = 100
    horizon: int = 40
    steps: int = 6
    method: int = 3

    def __post_init__(self) -> None:
        require(self.table in MEASURE_TABLES, "measure.table", f"must be one of "
                f"{list(MEASURE_TABLES)}", self.table)
        require_at_least_one(self, "measure", "problems", "iterations", "horizon", "steps")


@dataclass
class RunConfig:
    """The whole configuration of one run (``conf/config.yaml``).

    name: experiment name, the directory under ``out_dir/<entry point>/`` its runs go to;
    seed: the default of ``library.seed`` and ``evaluate.seed`` (and the ``seed`` column);
    outputs: the files the run writes besides ``config.yaml`` and ``done.json`` (default all
    of :data:`OUTPUTS`: ``library.npz`` and the ``receding``, ``plans``, ``episodes`` and
    ``steps`` tables; the divergence study keeps ``[episodes]``).
    """

    swimmer: SwimmerConfig = field(default_factory=SwimmerConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)
    receding: RecedingConfig = field(default_factory=RecedingConfig)
    library: LibraryConfig = field(default_factory=LibraryConfig)
    targets: TargetsConfig = field(default_factory=TargetsConfig)
    evaluate: EvaluateConfig = field(default_factory=EvaluateConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    runtime: RuntimeConfig = field(default_factory=RuntimeConfig)
    name: str = "main"
    seed: int = 0
    out_dir: str = "outputs"
    outputs: list[str] = field(default_factory=lambda: list(OUTPUTS))
    measure: MeasureConfig | None = None
    variant: VariantConfig | None = None
    online: OnlineConfig | None = None

    def __post_init__(self) -> None:
        bad = [o for o in self.outputs if o not in OUTPUTS]
        require(not bad and len(set(self.outputs)) == len(self.outputs), "outputs",
                f"must be distinct names among {list(OUTPUTS)}", list(self.outputs))
        require(bool(self.name) and "/" not in self.name and self.name not in (".", ".."),
                "name", "must be a non-empty name without '/'", self.name)
        require_seed(self, "seed")
        require(bool(self.out_dir), "out_dir", "must be a directory", self.out_dir)
        if self.online is not None:
            o, E = self.online, self.evaluate.episodes
            require(o.first < E, "online.first", f"must be < evaluate.episodes={E}", o.first)
            require(o.count is None or o.first + o.count <= E, "online.count",
                    f"must be <= evaluate.episodes - online.first = {E - o.first}", o.count)
            bad = [x for x in self.outputs if x not in ONLINE_OUTPUTS]
            require(not bad, "outputs", f"must be among {list(ONLINE_OUTPUTS)} in an online "
                    "run (it builds no library)", list(self.outputs))
            require(self.evaluate.limit_rule == LIMIT_RULES[0], "evaluate.limit_rule",
                    "is the library controller's: an online run takes the default "
                    f"{LIMIT_RULES[0]!r}", self.evaluate.limit_rule)
        schedules = [("targets", self.targets)]
        if self.evaluate.targets is not None:
            schedules.append(("evaluate.targets", self.evaluate.targets))
        for prefix, tg in schedules:
            tg.check(prefix)
            late = [s for s in tg.jump_steps if s >= self.evaluate.steps]
            require(not late, f"{prefix}.jump_steps",
                    f"must be < evaluate.steps={self.evaluate.steps}", list(tg.jump_steps))


def register() -> None:
    """Register the schema in Hydra's ConfigStore (idempotent)."""
    ConfigStore.instance().store(name="run_schema", node=RunConfig)


register()


# ---------------------------------------------------------------------- to the library
def receding_settings(spec: RunConfig) -> RecedingSettings:
    """The receding-horizon settings of a validated config: ``receding``, with the DDP
    settings of ``solver`` (whose ``max_iterations`` is the cold solve's budget) and the
    weights of ``reward``."""
    extra = {"reward_form": spec.variant.reward_form} if spec.variant is not None else {}
    return to_library(spec.receding, first_iterations=spec.solver.max_iterations,
                      ddp=to_library(spec.solver),
                      **dataclasses.asdict(to_library(spec.reward)), **extra)


def make_swimmer(swimmer: SwimmerConfig, **kwargs: Any):
    """The :class:`rhddp.swimmer.Swimmer` of a validated ``swimmer`` group (imports torch).

    kwargs: the constructor's other arguments (``dtype``, ``backend``)."""
    from rhddp.swimmer import Swimmer

    return Swimmer(**dataclasses.asdict(to_library(swimmer)), **kwargs)


def run_swimmer(spec: RunConfig, swimmer: SwimmerConfig | None = None):
    """The swimmer of a validated run config: :func:`make_swimmer` of its ``swimmer`` group
    (or of ``swimmer``), with the ``variant``'s equations if it has one."""
    extra = {"equations": spec.variant.equations} if spec.variant is not None else {}
    return make_swimmer(spec.swimmer if swimmer is None else swimmer, **extra)


# ---------------------------------------------------------------------- validation
def validate(cfg: DictConfig, job: str | None = None, *, files: bool = False) -> RunConfig:
    """The config as a :class:`RunConfig`, with every range check run; else ConfigError.

    job: the entry point (``run``, ``build_library``, ``evaluate``, ``solver_runs``), for its
    own requirements;
    files: also read the files the job will read (``evaluate.library_file``,
    :func:`experiments.library_file.check_library_file`; imports torch). A single run's callback
    does, before Hydra creates its directory; a sweep does not, so that one bad file fails
    its own job only.
    """
    if isinstance(cfg, DictConfig) and "seed" in cfg:
        # checked first: library.seed and evaluate.seed are ${seed}, and would be named instead
        seed = None
        with contextlib.suppress(Exception):  # an odd value: the schema's checks report it
            seed = types.SimpleNamespace(seed=cfg.seed)
        if seed is not None:
            require_seed(seed, "seed")
    obj = to_schema(cfg, RunConfig, "run_schema", "conf/config.yaml")
    _library_objects(obj)
    if (job == "solver_runs") != (obj.measure is not None):
        raise ConfigError(
            "invalid config: experiments.solver_runs needs a measure section (e.g. "
            "experiment=solver_convergence)" if job == "solver_runs" else
            f"invalid config: measure is set ({obj.measure.table}); it is what "
            "python -m experiments.solver_runs measures, not a key of this entry point")
    if job == "evaluate" and not obj.evaluate.library_file:
        raise ConfigError("invalid config: experiments.evaluate needs a library: pass "
                          "evaluate.library_file=path/to/library.npz")
    if files and job == "evaluate":
        from experiments.library_file import check_library_file

        check_library_file(obj.evaluate.library_file, obj.swimmer, obj.reward,
                           key="evaluate.library_file")
    return obj


def _library_objects(spec: RunConfig) -> None:
    """Build the library's settings objects of ``spec``: whatever their own checks reject
    is a ConfigError now, not an error after the library build."""
    try:
        receding_settings(spec)
        to_library(spec.swimmer)
        to_library(spec.evaluate.limits)
        to_library(spec.evaluate.bounds)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"invalid config: {exc}") from exc


def config_hash(cfg: DictConfig, length: int = 8) -> str:
    """A short stable hash of everything that changes a run's results.

    The resolved config without ``hydra`` and :data:`NON_RESULT_KEYS`, as sorted JSON.
    """
    data = OmegaConf.to_container(task_view(cfg), resolve=True, enum_to_str=True)
    for key in NON_RESULT_KEYS:
        data.pop(key, None)
    for key in OPTIONAL_KEYS:
        if data.get(key, 0) is None:
            del data[key]
    for (section, key), value in LATER_KEYS.items():
        if isinstance(data.get(section), dict) and data[section].get(key, value) == value:
            data[section].pop(key, None)
    text = json.dumps(data, sort_keys=True, default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:length]


def run_key(override_dirname: str, cfg: DictConfig) -> str:
    """The run directory's name: the overrides that define it, then the config hash.

    ``receding.horizon=20,swimmer.n_links=4_1a2b3c4d``, or ``defaults_1a2b3c4d`` without
    overrides. Deterministic, so a restarted sweep finds its finished runs; the hash keeps a
    run from landing in the directory of a run with the same overrides but other defaults.
    """
    key = override_dirname.replace("/", "%2F") or "defaults"
    if len(key) > 180:
        key = key[:180]
    return f"{key}_{config_hash(cfg)}"


def _run_key_resolver(override_dirname: str, *, _root_: DictConfig) -> str:
    return run_key(str(override_dirname), _root_)


if not OmegaConf.has_resolver("rhddp_run_key"):
    OmegaConf.register_new_resolver("rhddp_run_key", _run_key_resolver)
