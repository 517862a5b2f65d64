"""Receding-horizon DDP (paper §2.3, docs/design.md §5), in a system's stored coordinates.

From ``x[1]`` solve the ``N``-step problem; keep the local model at its first step
``(z, u, k, K, V0, V_z, V_zz)``; apply ``u[1]`` to the plant; warm-start the next problem with
the shifted controls ``[u[2] … u[N], u[N]]``; re-solve (1–2 sweeps); repeat. All problems are
posed in the system's stored coordinates (:class:`rhddp.system.StoredCoordinates`; for the
swimmer its internal coordinates, :class:`rhddp.swimmer.task.SwimmerTask` with
``coordinates="internal"``), so the kept models do not depend on where the swimmer is or
which way it faces. ``B`` runs (different starts and targets) advance together: each DDP call
solves all of them at once. The system is a :class:`rhddp.system.System` or a plant with a
registered adapter (the swimmer, :func:`rhddp.system.as_system`).

Shapes: ``B`` runs, ``T`` receding steps, horizon ``N``; ``n`` absolute and ``nz`` stored
state dimensions (the swimmer's ``2d+3``), ``m`` actions (its ``d − 1`` torques), ``k``
target dimensions (its 2).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import torch

from rhddp.ddp import DDPStatus, ModelCache, solve
from rhddp.library import TrajectoryLibrary
from rhddp.settings import Limits, RecedingSettings, default_ddp  # noqa: F401 (re-exported)
from rhddp.system import System, as_system

_STATUS = list(DDPStatus)


#: The per-run tensors of a :class:`RecedingResult` (all but the plans).
_RUN_FIELDS = ("X", "Z", "U", "targets", "k", "K", "V0", "Vz", "Vzz", "sweeps", "status",
               "distance")


@dataclass
class RecedingResult:
    """A batch of receding-horizon trajectories and the local models kept along them.

    X: (B, T+1, n) absolute plant states; Z: (B, T+1, nz) stored states; U: (B, T, m)
    applied actions; targets: (B, k) world targets; k: (B, T, m), K: (B, T, m, nz),
    V0: (B, T), Vz: (B, T, nz), Vzz: (B, T, nz, nz) the kept models at ``Z[:, :T]``;
    sweeps: (B, T) DDP iterations of each solve; status: (B, T) index into
    ``list(DDPStatus)``; plans: receding step -> (B, N+1, nz) stored plan and
    plans_abs: receding step -> (B, N+1, n) the same plan placed at the plant's pose;
    distance: (B, T+1) the stored states' distances to their targets
    (:meth:`rhddp.system.StoredCoordinates.distance`), or None (then ``|Z[..., :2]|``, the
    swimmer's).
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
    distance: torch.Tensor | None = None

    def statuses(self) -> list[list[DDPStatus]]:
        return [[_STATUS[i] for i in row] for row in self.status.tolist()]

    def stationary(self) -> torch.Tensor:
        """``(B,)`` bool: the runs whose plant never moved (:func:`stationary`)."""
        distance = (torch.linalg.vector_norm(self.Z[..., :2], dim=-1) if self.distance is None
                    else self.distance)
        return stationary(self.U, distance)

    def run_arrays(self, i: int) -> dict[str, np.ndarray]:
        """Run ``i`` as numpy arrays (its kept plans as ``plan_<t>``/``plan_abs_<t>``): what a
        trajectory store files (:mod:`experiments.store`); :meth:`from_runs` stacks them."""
        out = {f: getattr(self, f)[i].detach().cpu().numpy() for f in _RUN_FIELDS
               if getattr(self, f) is not None}
        for t in self.plans:
            out[f"plan_{t}"] = self.plans[t][i].detach().cpu().numpy()
            out[f"plan_abs_{t}"] = self.plans_abs[t][i].detach().cpu().numpy()
        return out

    @classmethod
    def from_runs(cls, runs: list[dict[str, np.ndarray]]) -> RecedingResult:
        """The batch of :meth:`run_arrays` results ``runs`` (in that order; at least one)."""
        if not runs:
            raise ValueError("from_runs needs at least one run")
        stack = lambda name: torch.from_numpy(np.stack([r[name] for r in runs]))  # noqa: E731
        steps = sorted(int(k[5:]) for k in runs[0] if k.startswith("plan_") and
                       not k.startswith("plan_abs_"))
        return cls(**{f: stack(f) for f in _RUN_FIELDS if f in runs[0]},
                   plans={t: stack(f"plan_{t}") for t in steps},
                   plans_abs={t: stack(f"plan_abs_{t}") for t in steps})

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


def _task(plant, st: RecedingSettings):
    """The DDP problem in ``plant``'s stored coordinates for the settings ``st``."""
    return as_system(plant).coordinates.problem(st)


def _cold_start(plant, B: int, st: RecedingSettings, noise: float | None = None,
                seed: int | None = None) -> torch.Tensor:
    """Seeded cold-start controls ``(B, N, m)``: ``init_noise`` (or ``noise``) times N(0, 1),
    one stream for the batch (row ``b`` depends on the rows before it)."""
    g = torch.Generator().manual_seed(int(st.seed if seed is None else seed))
    U = torch.randn(B, st.horizon, plant.action_dim, generator=g, dtype=torch.float64)
    return ((st.init_noise if noise is None else noise) * U).to(plant.dtype)


def check_task_seeds(task_seeds, B: int) -> list[int]:
    """``task_seeds`` as a list of ``B`` ints in ``[0, 2**63)``, or a ValueError naming it."""
    seeds = [task_seeds] if isinstance(task_seeds, int) else list(task_seeds)
    if len(seeds) != B or any(isinstance(s, bool) or not isinstance(s, (int, np.integer))
                              or not 0 <= int(s) < 2**63 for s in seeds):
        raise ValueError(f"task_seeds must be {B} ints in [0, 2**63) (one per run), got "
                         f"{task_seeds!r}")
    return [int(s) for s in seeds]


def task_noise(plant, seeds, st: RecedingSettings, noise: float | None = None,
               offset: int = 0) -> torch.Tensor:
    """Per-task cold-start controls ``(B, N, m)``: row ``b`` is ``init_noise`` (or ``noise``)
    times N(0, 1) from its own generator seeded ``seeds[b] + offset``, so a run depends on its
    own task only, never on the batch it is solved in (docs/design.md §5, "Task seeds"). For
    one run with ``seeds = [settings.seed]`` this is :func:`_cold_start`'s stream exactly."""
    rows = [torch.randn(st.horizon, plant.action_dim, dtype=torch.float64,
                        generator=torch.Generator().manual_seed(int(s) + offset))
            for s in seeds]
    U = torch.stack(rows) if rows else torch.zeros(0, st.horizon, plant.action_dim,
                                                   dtype=torch.float64)
    return ((st.init_noise if noise is None else noise) * U).to(plant.dtype)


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
    """Which trajectories never moved: ``(B,)`` bool from actions ``U (B, T, m)`` and
    distances to the target ``distance (B, T+1)`` (:data:`STATIONARY_TORQUE`,
    :data:`STATIONARY_PROGRESS`)."""
    tiny = U.abs().flatten(1).amax(1) <= STATIONARY_TORQUE
    no_progress = distance[:, 0] - distance[:, -1] <= STATIONARY_PROGRESS
    return tiny & no_progress


def _cold_solve(system: System, task, z0: torch.Tensor, U0: torch.Tensor, settings,
                st: RecedingSettings, cache: ModelCache, seeds: list[int] | None = None):
    """The first solve, and again from :data:`RESTART_NOISE` controls (seeded by
    ``st.seed + 1`` for the batch, or per task by ``seeds[b] + 1``, :func:`task_noise`) for the
    problems whose plan is :func:`stationary`; a re-solve is kept
    where it earns more reward. A straight swimmer at rest aimed at its target is a symmetric
    point of the reward, where every derivative with respect to the torques vanishes: from
    exactly zero controls (``init_noise = 0``) DDP stops there at once. (Below a horizon of
    about 1.6 s, N ~ 32 at dt = 0.05 for 3 links, standing still is the finite-horizon optimum
    itself: DDP returns to it from any start, a swimming gait included, and the run reports
    that its swimmer never moved.)"""
    res = solve(task, z0, U0, settings, cache=cache)
    still = stationary(res.U, system.coordinates.distance(res.X)).nonzero().flatten()
    if not len(still):
        return res
    if seeds is None:
        U1 = _cold_start(system, len(z0), st, noise=RESTART_NOISE, seed=int(st.seed) + 1)[still]
    else:
        U1 = task_noise(system, [seeds[i] for i in still.tolist()], st, noise=RESTART_NOISE,
                        offset=1)
    alt = solve(task, z0[still], U1, settings)
    J = res.total_reward[still]
    better = alt.total_reward > J + 1e-9 * (1 + J.abs())  # not a rounding-level tie
    rows, keep = still[better], better.nonzero().flatten()
    for name in ("X", "U", "k", "K", "V0", "Vx", "Vxx", "total_reward", "mu"):
        getattr(res, name)[rows] = getattr(alt, name)[keep]
    res.iterations[rows] = res.iterations[rows] + alt.iterations[keep]
    for r, j in zip(rows.tolist(), keep.tolist(), strict=True):
        res.status[r] = alt.status[j]
    return res


def plan_in_world(plant, x: torch.Tensor, U: torch.Tensor) -> torch.Tensor:
    """Absolute states ``(B, N+1, n)`` from ``x (B, n)`` under the controls ``U (B, N, m)``.

    For the swimmer, by rigid-motion equivariance, the internal plan placed at its pose.
    """
    system = as_system(plant)
    X = [x]
    for k in range(U.shape[1]):
        X.append(system.step(X[-1], U[:, k]))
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
    system,
    x0: torch.Tensor,
    targets: torch.Tensor,
    settings: RecedingSettings | None = None,
    *,
    U0: torch.Tensor | None = None,
    limits: Limits | None = None,
    task_seeds=None,
    progress: bool | None = False,
) -> RecedingResult:
    """Run ``B`` receding-horizon DDP trajectories together.

    Args:
        system: a :class:`rhddp.system.System` (the plant and the model), or a plant with a
            registered adapter (:class:`rhddp.swimmer.Swimmer`).
        x0: ``(B, n)`` absolute start states.
        targets: ``(B, k)`` or ``(k,)`` world targets, fixed during the run.
        settings: :class:`RecedingSettings`.
        U0: ``(B, N, m)`` controls for the cold start (default: seeded small noise).
        task_seeds: ``B`` ints, one noise seed per run (:func:`task_noise`): each run's cold
            start (and its restart, :func:`_cold_solve`) then comes from its own seed, so a
            run is the same bitwise alone or in any batch. ``None``: one stream for the batch
            from ``settings.seed`` (row ``b`` depends on ``B``). Not with ``U0``.
        limits: optional :class:`Limits` on the *executed* action: each step applies
            ``system.apply_limits(u[0])`` to the plant and records it as the step's control,
            so the trajectory is one the limited plant follows; the plans (and the gains ``K``)
            stay the unconstrained solver's. ``None``: the solver's ``u[0]``.
        progress: tqdm bar over receding steps (``None``: only on a terminal).
    """
    from tqdm.auto import tqdm

    st = RecedingSettings() if settings is None else settings
    system = as_system(system)
    coords = system.coordinates
    system.check_state(x0, "x0")
    if x0.ndim != 2:
        raise ValueError(f"x0 must have shape (B, {system.state_dim}), got {tuple(x0.shape)}")
    B, n = x0.shape
    targets = torch.as_tensor(targets, dtype=system.dtype).expand(B, coords.target_dim).clone()
    N, T, m = st.horizon, st.steps, system.action_dim
    nz = coords.stored_dim
    task = coords.problem(st)
    seeds = None if task_seeds is None else check_task_seeds(task_seeds, B)
    if seeds is not None and U0 is not None:
        raise ValueError("give receding_horizon U0 or task_seeds, not both (task_seeds draw "
                         "the cold start's controls)")
    if seeds is not None:
        U = task_noise(system, seeds, st)
    else:
        U = _cold_start(system, B, st) if U0 is None else U0.to(system.dtype).clone()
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
    Z[:, 0] = coords.to_stored(x, targets)
    cache = ModelCache()  # the plant is the model: each re-solve reuses N-1 steps of the model
    mu_fallback = None
    for t in tqdm(range(T), disable=None if progress is None else not progress,
                  desc="receding horizon", leave=False):
        res = (_cold_solve(system, task, Z[:, t], U, cold, st, cache, seeds) if t == 0 else
               solve(task, Z[:, t], U, warm, cache=cache, mu_fallback=mu_fallback))
        mu_fallback = warm_mu(res, st)
        u = system.apply_limits(res.U[:, 0], Z[:, t], limits)
        Ua[:, t], k[:, t], K[:, t] = u, res.k[:, 0], res.K[:, 0]
        V0[:, t], Vz[:, t], Vzz[:, t] = res.V0[:, 0], res.Vx[:, 0], res.Vxx[:, 0]
        sweeps[:, t] = res.iterations
        status[:, t] = torch.tensor([_STATUS.index(s) for s in res.status])
        if t in st.plan_steps:
            plans[t] = res.X.clone()
            plans_abs[t] = plan_in_world(system, x, res.U)
        x = system.step(x, u)
        X[:, t + 1] = x
        Z[:, t + 1] = coords.to_stored(x, targets)
        U = shift(res.U)
    return RecedingResult(
        X=X, Z=Z, U=Ua, targets=targets, k=k, K=K, V0=V0, Vz=Vz, Vzz=Vzz, sweeps=sweeps,
        status=status, plans=plans, plans_abs=plans_abs, distance=coords.distance(Z),
    )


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
        elif va is None or vb is None:
            fields[f.name] = None
        else:
            fields[f.name] = torch.cat((va, vb))
    return RecedingResult(**fields)
