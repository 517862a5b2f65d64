"""Settings of the receding-horizon loop and of the controllers' limits (docs/design.md §5).

Plain dataclasses, no torch: the Hydra pipeline's schemas (``experiments/config.py``) are built
from them, so that a bad override fails before any heavy import. :mod:`rhddp.receding` and
:mod:`rhddp.controller` re-export them; the DDP solver's own settings are
:class:`rhddp.ddp.DDPSettings`, the swimmer's :mod:`rhddp.swimmer.params`; the reward's
weights (:class:`RewardWeights`) are here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from rhddp.ddp.settings import DDPSettings, QModel


def valid_gain_cap(cap) -> bool:
    """Whether ``cap`` is a gain cap (:class:`rhddp.controller.LibraryController`'s
    ``gain_cap``): None (no cap) or a finite number >= 1 (not a bool)."""
    return cap is None or (isinstance(cap, int | float) and not isinstance(cap, bool)
                           and math.isfinite(cap) and cap >= 1.0)


def check_gain_cap(cap) -> None:
    """A gain cap (:meth:`rhddp.library.TrajectoryLibrary.gain_factors`) is None or a finite
    number >= 1 (:func:`valid_gain_cap`); ValueError naming it otherwise."""
    if not valid_gain_cap(cap):
        raise ValueError(f"gain cap must be None (no cap) or a finite number >= 1 (a "
                         f"multiple of the library's median gain norm), got {cap!r}")


@dataclass(kw_only=True)
class RewardWeights:
    """The weights of the reward, paper eq. (8) (docs/design.md §3):
    ``r = −cx |p|² / sqrt(|p|² + 1) − cu |u|²``.

    Their home is here, with the receding-horizon settings that carry them
    (:attr:`RecedingSettings.cx`, ``cu``), so that the method's settings import nothing of
    a system; :mod:`rhddp.swimmer.params` re-exports them. Another system's problem may read
    ``cx, cu`` as it likes (the cart-pole's ignores them)."""

    cx: float = 2.0
    cu: float = 0.04


CX = RewardWeights().cx
CU = RewardWeights().cu


def default_ddp() -> DDPSettings:
    """The DDP settings of the receding-horizon loop (the other fields: :class:`DDPSettings`).

    Collocation (the paper's Q-model: second order, converges in ~10 iterations where
    Gauss–Newton needs ~70 and stalls in internal coordinates), with stopping tolerances for
    warm-started re-solves: a relative expected improvement of 1e-8 is far below what one
    more sweep changes in the closed loop, and makes the re-solves stop after 1–2 sweeps.
    ``max_iterations`` is the cold solve's budget (:attr:`RecedingSettings.first_iterations`).
    """
    return DDPSettings(q_model=QModel.collocation, max_iterations=100, tol_expected=1e-8,
                       tol_control=1e-4)


@dataclass(kw_only=True)
class RecedingSettings:
    """Settings of :func:`rhddp.receding.receding_horizon`.

    horizon: ``N`` steps of each finite-horizon problem.
    steps: ``T`` receding steps (plant steps of ``dt``).
    first_iterations: DDP iterations allowed for the first (cold) solve.
    warm_iterations: DDP iterations allowed for each warm-started re-solve.
    init_noise: std of seeded Gaussian noise on the cold start's zero controls: a straight
        swimmer aimed at its target is a symmetric saddle of the reward, where every
        derivative with respect to the torques vanishes.
    seed: seed of that noise.
    plan_steps: receding steps at which to keep the whole finite-horizon plan (Fig. 1a).
    ddp: the DDP settings (``max_iterations`` is overridden by the two fields above).
    cx, cu: reward weights (eq. 8; defaults: :class:`RewardWeights`).
    reward_form: ``"paper"`` (eq. 8) or ``"rlpy"`` (the RLPy port's ``|p|²/(|p|+1)``, a
        studied non-default variant, :class:`rhddp.swimmer.task.SwimmerTask`); in the
        pipeline ``variant.reward_form``, not a key of the ``receding`` group.
    warm_regularization: when a warm re-solve's regularization must grow (a failed backward
        sweep or a rejected step), let it jump straight to the ``mu`` the previous solve ended
        with, for the problems whose previous solve ended damped (``mu > ddp.mu_min``;
        ``solve(..., mu_fallback=...)``); every re-solve still starts undamped. A re-solve that
        converged ends undamped, so converged re-solves are unchanged; capped ones
        (``warm_iterations`` 1-2) after a target jump skip the climb of ``mu`` from 0 that each
        step otherwise repeats (6-7 failed backward sweeps, docs/design.md §5). Off by
        default; not a pipeline config key (the pipeline's libraries re-solve to convergence).
    """

    horizon: int = 40
    steps: int = 100
    first_iterations: int = default_ddp().max_iterations
    warm_iterations: int = 10
    init_noise: float = 1e-2
    seed: int = 0
    plan_steps: tuple[int, ...] = ()
    ddp: DDPSettings = field(default_factory=default_ddp)
    cx: float = CX
    cu: float = CU
    reward_form: str = "paper"
    warm_regularization: bool = False

    def __post_init__(self) -> None:
        for name in ("horizon", "first_iterations", "warm_iterations"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)!r}")
        if int(self.steps) < 0:
            raise ValueError(f"steps must be >= 0, got {self.steps!r}")


@dataclass(kw_only=True)
class Limits:
    """Hard limits applied to a controller's output (:func:`rhddp.controller.apply_limits`).
    ``None`` disables a limit."""

    torque: float | None = None
    angular_velocity: float | None = None

    def __post_init__(self) -> None:
        for name in ("torque", "angular_velocity"):
            v = getattr(self, name)
            if v is not None and not (float(v) > 0.0):
                raise ValueError(f"limit {name} must be positive or None, got {v!r}")

    @property
    def active(self) -> bool:
        return self.torque is not None or self.angular_velocity is not None


# ---------------------------------------------------------------------- library growth
#: The library sizes a growing library passes through (docs/design.md §5, "Growing a
#: library"): 6, 11, 21, 41, then every 40 (81, 121, 161, …); :func:`growth_ladder`.
LADDER_START = (6, 11, 21, 41)
LADDER_STEP = 40


def growth_ladder(size: int) -> list[int]:
    """The sizes of the default ladder below ``size``: ``6, 11, 21, 41, 81, 121, …``
    (:data:`LADDER_START`, then steps of :data:`LADDER_STEP`); a library grown along it to a
    size on it holds the libraries of every smaller size on it."""
    out = [s for s in LADDER_START if s < size]
    s = LADDER_START[-1] + LADDER_STEP
    while s < size:
        out.append(s)
        s += LADDER_STEP
    return out


def grow_schedule(size: int, grow, fraction: float) -> list[tuple[int, int, int]]:
    """``(size, rest starts, refined)`` after each step of a library grown through the sizes
    of ``grow`` below ``size``, then ``size``: a step up by ``Δ`` adds
    ``⌊fraction · Δ⌋`` refined trajectories and the other ``Δ − ⌊fraction · Δ⌋`` as rest starts
    (from 1, the base; ``grow=[6, 11, 21, 41]``, fraction 0.5: 6: 3/2, 11: 6/4, 21: 11/9,
    41: 21/19)."""
    out, rest, ref, prev = [], 0, 0, 1
    for s in [*sorted({int(g) for g in grow if 1 < g < size}), size]:
        step = s - prev
        add = math.floor(fraction * step + 1e-12)
        rest, ref, prev = rest + step - add, ref + add, s
        out.append((s, rest, ref))
    return out


@dataclass(frozen=True, kw_only=True)
class RefineSettings:
    """How :func:`rhddp.swimmer.tasks.build_library` grows a library (docs/design.md §5,
    "Growing a library"): through the sizes of ``grow`` below the size (None: the default
    ladder, :func:`growth_ladder`), each step up by ``Δ`` adding ``⌊fraction · Δ⌋`` refined
    trajectories (started where the library so far fails on its training episodes,
    :func:`rhddp.refine.grow_library`) and the rest as rest starts. ``episodes``: how many
    training episodes the default ones draw per step (:func:`rhddp.swimmer.tasks.
    jump_episodes`; a caller's own ``episodes=`` are checked by what they draw). ``metric``:
    the metric of the controller whose failures place the refined starts
    (:data:`rhddp.library.METRICS`); ``pick``: ``"worst"`` (the worst training episodes) or
    ``"random"`` (:data:`rhddp.refine.PICKS`). ``limits``: the limit settings that controller
    runs the training episodes under, one simulation each, a step's refined starts split
    among them (:meth:`split`; the trajectories themselves are swum as the library's are);
    ``(None,)``, the default: no limits. ``(None, Limits(angular_velocity=2.0))`` places
    half of them where the library fails without limits and half where it fails under the
    angular-velocity limit (docs/design.md §5, "Growing a library"). ``gain_cap``: that
    controller's gain cap (:class:`rhddp.controller.LibraryController`'s ``gain_cap``; None,
    the default: the stored gains as they are)."""

    fraction: float = 0.5
    grow: tuple[int, ...] | None = None
    episodes: int = 64
    metric: str = "folded"
    pick: str = "worst"
    limits: tuple[Limits | None, ...] = (None,)
    gain_cap: float | None = None

    def __post_init__(self) -> None:
        if not valid_gain_cap(self.gain_cap):
            raise ValueError(f"refine gain_cap must be None or a finite number >= 1, got "
                             f"{self.gain_cap!r}")
        if not 0.0 <= float(self.fraction) < 1.0:
            raise ValueError(f"refine fraction must lie in [0, 1), got {self.fraction!r}")
        if isinstance(self.episodes, bool) or not isinstance(self.episodes, int) or \
                self.episodes < 1:
            raise ValueError(f"refine episodes must be an int >= 1, got {self.episodes!r}")
        if self.grow is not None:
            bad = [g for g in self.grow if isinstance(g, bool) or not isinstance(g, int)
                   or g < 1]
            if bad:
                raise ValueError(f"grow must hold sizes (ints >= 1), got {bad!r} in "
                                 f"{list(self.grow)!r}")
        lims = self.limits
        if not isinstance(lims, tuple | list) or not lims or \
                not all(lim is None or isinstance(lim, Limits) for lim in lims):
            raise ValueError(f"refine limits must be a non-empty tuple of Limits or None, got "
                             f"{lims!r}")
        # an inactive Limits is no limit: one spelling per setting
        lims = tuple(None if lim is None or not lim.active else lim for lim in lims)
        twice = [lim for i, lim in enumerate(lims) if lim in lims[:i]]
        if twice:
            raise ValueError(f"refine limits name a setting twice: {twice[0]!r} in {lims!r}")
        object.__setattr__(self, "limits", lims)

    def split(self, count: int) -> list[int]:
        """How many of a step's ``count`` refined starts each of :attr:`limits` places:
        ``count // n`` each, the first ``count % n`` settings one more."""
        n = len(self.limits)
        return [count // n + (1 if i < count % n else 0) for i in range(n)]

    def schedule(self, size: int, available: int | None = None) -> list[tuple[int, int, int]]:
        """:func:`grow_schedule` of a library of ``size`` trajectories; ValueError where a
        step refines more trajectories than there are training episodes (``available``, by
        default :attr:`episodes`: one start each)."""
        grow = growth_ladder(size) if self.grow is None else list(self.grow)
        steps = grow_schedule(size, grow, self.fraction)
        have = self.episodes if available is None else int(available)
        added = max(step_refined(steps))
        if added > have:
            raise ValueError(f"a growth step refines {added} trajectories, more than the "
                             f"{have} training episodes (one start each): draw more "
                             f"episodes or add sizes to grow")
        return steps


def step_refined(steps: list[tuple[int, int, int]]) -> list[int]:
    """How many refined trajectories each step of a :func:`grow_schedule` adds."""
    return [b[2] - a[2] for a, b in zip([(1, 0, 0), *steps[:-1]], steps, strict=True)]
