"""The pipeline's stages on validated configs: build a library, evaluate it, write the outputs.

The entry points (:mod:`experiments.build_library`, :mod:`experiments.evaluate`,
:mod:`experiments.run`) compose these. Each stage takes the :class:`RunConfig` and returns
records; :func:`write_build` and :func:`write_evaluation` turn records into parquet tables
(:mod:`experiments.sinks.parquet_sink`) and Rerun logs (:mod:`experiments.sinks.rerun_sink`).

Files of a run directory: ``library.npz``, ``recording.rrd``, ``tables/*.parquet``,
``config.yaml`` (the resolved config), then ``done.json`` (:mod:`experiments.rundir`).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import OmegaConf

from experiments import library_builder
from experiments.config import (
    LIMIT_RULES,
    STEPS_OF,
    RunConfig,
    TargetKind,
    receding_settings,
    to_library,
)
from experiments.rundir import RunContext, atomic_path
from experiments.sinks import parquet_sink as pqs
from rhddp.controller import LibraryController
from rhddp.ddp import DDPStatus
from rhddp.library import DEFAULT_METRIC, TrajectoryLibrary
from rhddp.receding import STATIONARY_TORQUE, RecedingResult
from rhddp.simulate import (
    FixedTargets,
    JumpingTargets,
    MovingTargets,
    SimulationResult,
    simulate,
)
from rhddp.swimmer import Swimmer
from rhddp.swimmer.coordinates import internal_slices
from rhddp.swimmer.reward import swimmer_reward

log = logging.getLogger(__name__)

LIBRARY_FILE = "library.npz"
RECORDING_FILE = "recording.rrd"
_STATUS = [s.name for s in DDPStatus]


# ---------------------------------------------------------------------- set-up
def set_threads(n: int) -> None:
    """Use ``n`` threads in torch and in the numba swimmer kernels."""
    torch.set_num_threads(n)
    try:
        import numba

        numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))
    except ImportError:  # pragma: no cover - numba is a dependency
        pass


def config_columns(spec: RunConfig, ctx: RunContext, *, horizon: int, library_size: int,
                   q_model: str) -> dict[str, Any]:
    """The config columns every table row carries (:data:`parquet_sink.CONFIG_SCHEMA`)."""
    lim = spec.evaluate.limits
    return {
        "run_id": ctx.run_id, "experiment": spec.name, "config_hash": ctx.config_hash,
        "n_links": spec.swimmer.n_links, "horizon": int(horizon),
        "library_size": int(library_size), "seed": spec.seed, "q_model": q_model,
        "targets": episode_spec(spec).targets.kind.value, "torque_limit": lim.torque,
        "angular_velocity_limit": lim.angular_velocity, "library_seed": spec.library.seed,
        "library_base": spec.library.base, "metric": spec.evaluate.metric,
        "substeps": episode_substeps(spec), "target_weight": spec.evaluate.target_weight,
    }


def episode_substeps(spec: RunConfig) -> int:
    """The plant's RK4 substeps in the episodes (``evaluate.substeps``, else the swimmer's)."""
    s = spec.evaluate.substeps
    return spec.swimmer.substeps if s is None else int(s)


def episode_plant(spec: RunConfig, swimmer: Swimmer) -> Swimmer:
    """The swimmer the episodes run on: ``swimmer`` itself, or with ``evaluate.substeps`` RK4
    substeps (the library stays the one built with ``swimmer.substeps``)."""
    if episode_substeps(spec) == swimmer.substeps:
        return swimmer
    from experiments.config import run_swimmer

    return run_swimmer(spec, dataclasses.replace(spec.swimmer, substeps=episode_substeps(spec)))


def save_config(cfg, ctx: RunContext) -> None:
    with atomic_path(ctx.dir / "config.yaml") as tmp:
        OmegaConf.save(cfg, tmp, resolve=True)


def _np(t: torch.Tensor) -> np.ndarray:
    return t.detach().cpu().numpy()


# ---------------------------------------------------------------------- build
def build(spec: RunConfig, swimmer: Swimmer) -> tuple[TrajectoryLibrary, RecedingResult]:
    """The library of ``library.size`` receding-horizon trajectories: the base and rest starts
    (and branches) in one batch, then ``library.refine_fraction``'s refined ones in
    ``library.refine_rounds`` rounds on :func:`refine_episodes`
    (:func:`experiments.library_builder.build`)."""
    L = spec.library
    lib, res = library_builder.build(swimmer, L, receding_settings(spec),
                                     episodes=refine_episodes(spec, swimmer, L.seed),
                                     episodes_spec=refine_episodes_spec(spec, swimmer, L.seed),
                                     store=library_builder.open_store(spec.runtime.store),
                                     progress=spec.runtime.progress)
    log.info("library: %d trajectories x %d receding steps = %d points (horizon %d); %s",
             spec.library.size, spec.receding.steps, len(lib), spec.receding.horizon,
             describe_sweeps(sweep_stats(res.sweeps)))
    still = res.stationary().nonzero().flatten().tolist()
    if still:  # rhddp.receding.stationary: torques <= 1e-3 N m and no progress to the target
        log.warning("library trajectories %s never moved (torques <= %.0e N m, no progress "
                    "toward the target): at horizon %d standing still is the finite-horizon "
                    "optimum (3 links swim from N ~ 32; receding.horizon=40 swims at 3-10 "
                    "links)", still, STATIONARY_TORQUE, spec.receding.horizon)
    return lib, res


def sweep_stats(sweeps: torch.Tensor) -> dict[str, Any]:
    """DDP sweeps of a library build, ``sweeps: (B, T)`` (:class:`RecedingResult`).

    ``mean_sweeps`` and the fractions with 0, 1–2 and more sweeps count the warm re-solves
    (receding steps 1 … T−1) only; the cold solve of step 0 has its own budget
    (``receding.first_iterations``), its mean is ``cold_sweeps``. ``mean_sweeps`` is None
    without warm re-solves (``receding.steps=1``).
    """
    warm, cold = sweeps[:, 1:].double(), sweeps[:, 0].double()
    n = warm.numel()
    frac = (lambda mask: float(mask.double().mean())) if n else (lambda mask: 0.0)
    return {"warm_solves": n, "mean_sweeps": float(warm.mean()) if n else None,
            "cold_sweeps": float(cold.mean()), "zero": frac(warm == 0),
            "one_two": frac((warm >= 1) & (warm <= 2)), "more": frac(warm > 2)}


def describe_sweeps(st: dict[str, Any]) -> str:
    """The build log's account of :func:`sweep_stats` (the numbers ``done.json`` keeps)."""
    cold = f"the cold solves at step 0 took {st['cold_sweeps']:.1f} on average"
    if not st["warm_solves"]:
        return f"no warm re-solves (1 receding step); {cold}"
    return (f"its {st['warm_solves']} warm re-solves took {st['mean_sweeps']:.2f} DDP sweeps on "
            f"average ({100 * st['zero']:.0f}% 0: already converged, {100 * st['one_two']:.0f}% "
            f"1-2, {100 * st['more']:.0f}% more); {cold}")


def build_summary(lib: TrajectoryLibrary, res: RecedingResult, swimmer: Swimmer) -> dict:
    dist = torch.linalg.vector_norm(swimmer.nose(res.X[:, -1]) - res.targets, dim=-1)
    return {"library_points": len(lib), "library_trajectories": lib.n_trajectories,
            # the same numbers as the build's log line: warm re-solves, cold solves apart
            **{k: v for k, v in sweep_stats(res.sweeps).items() if k.endswith("_sweeps")},
            "receding_final_distance": [round(float(v), 4) for v in dist],
            # the library trajectories whose swimmer never moved (logged by build)
            "stationary_trajectories": res.stationary().nonzero().flatten().tolist(),
            # trajectories solved by this run; the others were read from the store
            "trajectories_computed": int(lib.metadata.get("trajectories_computed", 0))}


def write_build(ctx: RunContext, config: dict, spec: RunConfig, swimmer: Swimmer,
                lib: TrajectoryLibrary, res: RecedingResult) -> dict[str, Path]:
    """Library file and the ``receding``/``plans`` tables (those of them ``outputs`` names)."""
    paths = {"library": lib.save(ctx.dir / LIBRARY_FILE)} if "library" in spec.outputs else {}
    if "receding" in spec.outputs:
        paths["receding"] = _write_receding(ctx, config, spec, swimmer, res)
    if "plans" in spec.outputs:
        paths["plans"] = _write_plans(ctx, config, swimmer, res)
    return paths


def _write_receding(ctx: RunContext, config: dict, spec: RunConfig, swimmer: Swimmer,
                    res: RecedingResult) -> Path:
    B, T = res.U.shape[:2]
    d = swimmer.n_links
    X = res.X[:, :T]
    nose = _np(swimmer.nose(X))
    w = _np(X[..., swimmer.ANGVEL])
    reward = _np(swimmer_reward(swimmer, X, res.U, res.targets[:, None].expand(B, T, 2),
                                spec.reward.cx, spec.reward.cu))
    cols = {
        "trajectory": np.repeat(np.arange(B), T), "step": np.tile(np.arange(T), B),
        "time": np.tile(np.arange(T) * swimmer.dt, B), "reward": reward.reshape(-1),
        "V0": _np(res.V0).reshape(-1), "sweeps": _np(res.sweeps).reshape(-1),
        "status": [_STATUS[i] for i in _np(res.status).reshape(-1)],
        "target_x": np.repeat(_np(res.targets[:, 0]), T),
        "target_y": np.repeat(_np(res.targets[:, 1]), T),
        "nose_x": nose[..., 0].reshape(-1), "nose_y": nose[..., 1].reshape(-1),
        "torque": _np(res.U).reshape(B * T, -1), "angular_velocity": w.reshape(B * T, d),
        "state": _np(X).reshape(B * T, -1), "internal": _np(res.Z[:, :T]).reshape(B * T, -1),
    }
    return pqs.write_table(ctx.dir, "receding", pqs.make_table("receding", config, cols))


def _write_plans(ctx: RunContext, config: dict, swimmer: Swimmer, res: RecedingResult) -> Path:
    B = res.U.shape[0]
    d = swimmer.n_links
    rows: dict[str, list] = {k: [] for k in ("trajectory", "plan_step", "k", "time", "state",
                                             "internal", "angular_velocity")}
    wz = internal_slices(d)["ANGVEL"]
    for t in sorted(res.plans):
        Zp, Xp = _np(res.plans[t]), _np(res.plans_abs[t])
        N1 = Zp.shape[1]
        rows["trajectory"].append(np.repeat(np.arange(B), N1))
        rows["plan_step"].append(np.full(B * N1, t))
        rows["k"].append(np.tile(np.arange(N1), B))
        rows["time"].append(np.tile((t + np.arange(N1)) * swimmer.dt, B))
        rows["state"].append(Xp.reshape(B * N1, -1))
        rows["internal"].append(Zp.reshape(B * N1, -1))
        rows["angular_velocity"].append(Zp[..., wz].reshape(B * N1, -1))
    nz, n = res.Z.shape[-1], res.X.shape[-1]
    empty = {"state": (0, n), "internal": (0, nz), "angular_velocity": (0, d)}
    cols = {k: (np.concatenate(v) if v else np.zeros(empty.get(k, (0,)))) for k, v in
            rows.items()}
    return pqs.write_table(ctx.dir, "plans", pqs.make_table("plans", config, cols))


# ---------------------------------------------------------------------- evaluate
def episode_spec(spec: RunConfig) -> RunConfig:
    """``spec`` with ``targets`` the schedule of its evaluation episodes: ``evaluate.targets``
    where set (a schedule the library was not refined on), else ``spec`` itself."""
    tg = spec.evaluate.targets
    return spec if tg is None else dataclasses.replace(spec, targets=tg)


def episode_starts(spec: RunConfig, swimmer: Swimmer, seed: int):
    """Straight swimmers at rest and their first targets: ``(E, n)``, ``(E, 2)``."""
    from rhddp.swimmer.tasks import surprise_starts

    tg = spec.targets
    return surprise_starts(swimmer, spec.evaluate.episodes, seed=seed,
                           distance=tuple(tg.distance), angle=tg.angle)


def refine_episodes(spec: RunConfig, swimmer: Swimmer, seed: int):
    """The refinement rounds' training episodes (:data:`rhddp.refine.Episodes`): round ``r``
    draws ``library.refine_episodes`` episodes as :func:`evaluate` draws its own (starts,
    first targets and ``targets`` schedule, ``evaluate.steps`` steps), from
    ``SeedSequence([seed, TRAINING, r])`` instead of ``evaluate.seed``: with the divergence
    study's targets, :func:`rhddp.swimmer.tasks.jump_episodes`, the training episodes of
    :func:`rhddp.build_library`'s default growth."""
    from rhddp.swimmer.tasks import TRAINING

    sp = dataclasses.replace(spec, evaluate=dataclasses.replace(
        spec.evaluate, episodes=spec.library.refine_episodes))

    def episodes(r: int):
        start_seed, jump_seed = (int(s.generate_state(1)[0]) for s in
                                 np.random.SeedSequence([int(seed), TRAINING, int(r)]).spawn(2))
        x0, first = episode_starts(sp, swimmer, start_seed)
        return x0, target_schedule(sp, swimmer, first, jump_seed), sp.evaluate.steps

    return episodes


def refine_episodes_spec(spec: RunConfig, swimmer: Swimmer, seed: int) -> dict[str, Any]:
    """What :func:`refine_episodes` depends on (a refinement step's store key,
    :func:`experiments.library_builder.build`)."""
    return {"draw": "experiments.pipeline.refine_episodes/1",
            "swimmer": library_builder.system_spec(swimmer), "targets": spec.targets,
            "steps": spec.evaluate.steps, "episodes": spec.library.refine_episodes,
            "seed": int(seed)}


def target_schedule(spec: RunConfig, swimmer: Swimmer, initial: torch.Tensor, seed: int):
    tg = spec.targets
    if tg.kind == TargetKind.fixed:
        return FixedTargets(initial)
    if tg.kind == TargetKind.jumps:
        return JumpingTargets(initial, jump_steps=tuple(tg.jump_steps), batch=initial.shape[0],
                              seed=seed, radius=tuple(tg.jump_radius), angle=tg.jump_angle)
    centre = initial - torch.tensor([tg.radius, 0.0], dtype=initial.dtype)
    return MovingTargets(centre, radius=tg.radius, speed=tg.speed, dt=swimmer.dt)


@dataclass
class Evaluation:
    """Closed-loop episodes: the simulation, the library value model along them ``(E, T)``,
    the first targets' distances ``(E,)`` and, with ``evaluate.blow_up_factor``, which
    episodes blew up ``(E,)`` bool and why (``Divergence`` names, ``""`` for none)."""

    sim: SimulationResult
    value: np.ndarray
    start_distance: np.ndarray
    blow_up: np.ndarray | None = None
    blow_up_reason: list[str] | None = None
    #: the episodes' numbers in the whole set drawn (:func:`episode_ids`; None: 0 … E − 1)
    episode: np.ndarray | None = None


def library_value(lib: TrajectoryLibrary, z: torch.Tensor, index: torch.Tensor,
                  metric: str = DEFAULT_METRIC, **fold: Any) -> np.ndarray:
    """``V0_j + V_z,j·dz + ½ dzᵀ V_zz,j dz`` at ``z (E, T, nz)`` for the nearest points ``j``
    (:meth:`TrajectoryLibrary.predict_value`, ``dz`` measured in the controller's metric)."""
    ok = index >= 0
    j = index.clamp(min=0)
    z = z.to(lib.z.dtype)
    z = torch.where(torch.isfinite(z), z, lib.z[j])  # a non-finite entry counts as dz = 0
    v = lib.predict_value(z, j, metric, **fold)
    return _np(torch.where(ok, v, torch.full_like(v, math.nan)))


def evaluate(spec: RunConfig, swimmer: Swimmer, lib: TrajectoryLibrary) -> Evaluation:
    """Run ``evaluate.episodes`` closed-loop episodes together, and with
    ``evaluate.blow_up_factor`` again under bounds that many times larger when any diverged
    (:func:`blow_ups`)."""
    out = _episodes(spec, swimmer, lib)
    if spec.evaluate.blow_up_factor is not None:
        out.blow_up, out.blow_up_reason = blow_ups(spec, swimmer, lib, out)
    return out


def blow_ups(spec: RunConfig, swimmer: Swimmer, lib: TrajectoryLibrary, ev: Evaluation):
    """Which episodes of ``ev`` also cross bounds ``evaluate.blow_up_factor`` times larger
    (or become non-finite): ``(E,)`` bool and the reasons. Simulated only when some episode
    crossed the ordinary bounds (a blow-up crosses them first, or is non-finite, which they
    report too), and then only those episodes: an episode that stayed within the ordinary
    bounds runs the same under larger ones. The diverged episodes alone must run as they did
    in the whole batch up to their divergence (checked, state for state); where they do not,
    all ``E`` are simulated again, as before (docs/design.md §5, "Blow-ups")."""
    E = ev.sim.diverged.shape[0]
    if not bool(ev.sim.diverged.any()):
        return np.zeros(E, dtype=bool), [""] * E
    f = float(spec.evaluate.blow_up_factor)
    b = spec.evaluate.bounds
    bounds = dataclasses.replace(b, max_torque=b.max_torque * f,
                                 max_angular_velocity=b.max_angular_velocity * f,
                                 max_energy=b.max_energy * f)
    big_spec = dataclasses.replace(spec, evaluate=dataclasses.replace(spec.evaluate,
                                                                      bounds=bounds))
    rows = torch.nonzero(ev.sim.diverged).flatten()
    # padded to a multiple of _BLOW_UP_ROWS plants (copies of the first, dropped after):
    # torch's vectorized loops take a tensor's last few elements one by one, which rounds
    # them differently, so a batch of 3 would not run as those 3 ran among 256
    n = -(-len(rows) // _BLOW_UP_ROWS) * _BLOW_UP_ROWS
    drawn = (_draw(big_spec, swimmer, torch.cat((rows, rows[:1].expand(n - len(rows)))))
             if n < E else None)
    sim = None if drawn is None else _simulate(big_spec, swimmer, lib, drawn)
    if sim is None or not _same_until_divergence(ev.sim, sim, rows):
        rows, sim = torch.arange(E), _simulate(big_spec, swimmer, lib, _draw(big_spec, swimmer))
    div = np.zeros(E, dtype=bool)
    reasons = [""] * E
    crossed = _np(sim.diverged).astype(bool)
    for i, r, d in zip(_np(rows).tolist(), sim.reasons(), crossed, strict=False):
        div[i], reasons[i] = d, (r if d else "")
    return div, reasons


#: :func:`blow_ups` simulates the diverged episodes again in batches of a multiple of this
#: many plants (a multiple of every CPU vector width torch uses, in doubles)
_BLOW_UP_ROWS = 32


def _same_until_divergence(full, part, rows: torch.Tensor) -> bool:
    """Whether the plants ``rows`` of simulation ``full``, simulated alone in ``part``, took
    the same states and actions up to the step where ``full`` stopped them."""
    R, T = len(rows), full.actions.shape[1]
    stop = full.diverged_step[rows]
    steps = torch.arange(T)[None, :] < stop[:, None]  # (R, T): the steps they were alive
    states = torch.cat((torch.ones_like(steps[:, :1]), steps), 1)  # the state before each
    return bool(torch.equal(torch.where(steps[..., None], full.actions[rows], 0),
                            torch.where(steps[..., None], part.actions[:R], 0))
                and torch.equal(torch.where(states[..., None], full.states[rows], 0),
                                torch.where(states[..., None], part.states[:R], 0)))


def weighted(lib: TrajectoryLibrary, weight: float) -> TrajectoryLibrary:
    """``lib`` with the target offset (internal coordinates 0 and 1) weighted ``weight`` times
    more in every metric (``evaluate.target_weight``); ``lib`` itself for 1."""
    if weight == 1.0:
        return lib
    scale = lib.scale.clone()
    scale[:2] = scale[:2] * weight
    return TrajectoryLibrary(z=lib.z, u=lib.u, K=lib.K, V0=lib.V0, Vz=lib.Vz, Vzz=lib.Vzz,
                             trajectory=lib.trajectory, scale=scale, period=lib.period,
                             metadata=dict(lib.metadata))


def _episode_seeds(spec: RunConfig) -> tuple[int, int]:
    """The episodes' start and jump seeds, from ``evaluate.seed``."""
    return tuple(int(s.generate_state(1)[0])
                 for s in np.random.SeedSequence(spec.evaluate.seed).spawn(2))


def episode_ids(spec: RunConfig) -> np.ndarray:
    """The episodes a run simulates, numbered in the ``evaluate.episodes`` drawn: all of them,
    or an ``online`` run's slice (:class:`experiments.config.OnlineConfig`)."""
    E = spec.evaluate.episodes
    if spec.online is None:
        return np.arange(E)
    first = spec.online.first
    stop = E if spec.online.count is None else first + spec.online.count
    return np.arange(first, stop)


def _controller(spec: RunConfig, swimmer: Swimmer, lib: TrajectoryLibrary | None):
    """The episodes' controller: the library's (``evaluate.metric``, ``k``, ``target_weight``,
    ``gain_cap``, ``limits`` with ``limit_rule``), or an ``online`` run's receding-horizon DDP
    (``MPCController``)."""
    ev = spec.evaluate
    if spec.online is not None:
        from rhddp.mpc import MPCController

        return MPCController(swimmer, receding_settings(spec), to_library(ev.limits))
    ruled = ev.limit_rule != LIMIT_RULES[0]
    ctl = LibraryController(weighted(lib, ev.target_weight),
                            None if ruled else to_library(ev.limits),
                            metric=ev.metric, k=ev.k, fold_from=ev.fold_from, fold=ev.fold,
                            gain_cap=ev.gain_cap)
    if not ruled:
        return ctl
    from rhddp.swimmer.limit_rules import RuledController

    return RuledController(ctl, swimmer, to_library(ev.limits), ev.limit_rule)


def _draw(spec: RunConfig, swimmer: Swimmer, rows: torch.Tensor | None = None):
    """The run's episodes (:func:`episode_ids`), or the episodes ``rows`` of them: their starts
    ``(E, n)``, first targets ``(E, 2)`` and target schedule; None where the schedule cannot
    pick rows."""
    start_seed, jump_seed = _episode_seeds(spec)
    sp = episode_spec(spec)
    x0, first = episode_starts(sp, swimmer, start_seed)
    schedule = target_schedule(sp, swimmer, first, jump_seed)
    pick = torch.from_numpy(episode_ids(spec))
    if len(pick) < spec.evaluate.episodes:
        rows = pick if rows is None else pick[rows]
    if rows is None:
        return x0, first, schedule
    if not hasattr(schedule, "rows"):
        return None
    return x0[rows], first[rows], schedule.rows(rows)


def _simulate(spec: RunConfig, swimmer: Swimmer, lib: TrajectoryLibrary | None, drawn):
    """The episodes ``drawn`` (:func:`_draw`) in closed loop."""
    ev = spec.evaluate
    x0, _, schedule = drawn
    return simulate(swimmer, _controller(spec, swimmer, lib), x0, schedule, ev.steps,
                    bounds=to_library(ev.bounds), cx=spec.reward.cx, cu=spec.reward.cu,
                    progress=spec.runtime.progress)


def _episodes(spec: RunConfig, swimmer: Swimmer, lib: TrajectoryLibrary | None) -> Evaluation:
    ev = spec.evaluate
    drawn = _draw(spec, swimmer)
    if drawn is None:
        raise ValueError(f"the {episode_spec(spec).targets.kind.value} target schedule cannot "
                         "run a slice of its episodes (online.first, online.count)")
    sim = _simulate(spec, swimmer, lib, drawn)
    x0, first, _ = drawn
    start = _np(torch.linalg.vector_norm(first - swimmer.nose(x0), dim=-1))
    if lib is None:  # online: no value model
        value = np.full(tuple(sim.rewards.shape), math.nan)
    else:
        value = library_value(weighted(lib, ev.target_weight), sim.internal, sim.index,
                              ev.metric, fold_from=ev.fold_from, fold=ev.fold)
    return Evaluation(sim=sim, value=value, start_distance=start, episode=episode_ids(spec))


def evaluation_summary(spec: RunConfig, ev: Evaluation) -> dict[str, Any]:
    m = ev.sim.metrics(spec.evaluate.reach_radius)
    reached = torch.isfinite(m["time_to_target"])
    summary = {
        "episodes": int(m["diverged"].numel()),
        "diverged_fraction": float(m["diverged"].float().mean()),
        "reached_fraction": float(reached.float().mean()),
        "median_final_distance": float(m["final_distance"].median()),
        "mean_total_reward": float(m["total_reward"].mean()),
    }
    log.info("evaluation: %d episodes of %d steps: %.0f%% reached the target (%.1f m), "
             "%.0f%% diverged, median final distance %.3f m", summary["episodes"],
             spec.evaluate.steps, 100 * summary["reached_fraction"], spec.evaluate.reach_radius,
             100 * summary["diverged_fraction"], summary["median_final_distance"])
    return summary


def write_evaluation(ctx: RunContext, config: dict, spec: RunConfig, swimmer: Swimmer,
                     lib: TrajectoryLibrary, ev: Evaluation) -> dict[str, Path]:
    """The ``episodes`` and ``steps`` tables."""
    sim = ev.sim
    E, T = sim.rewards.shape
    m = sim.metrics(spec.evaluate.reach_radius)
    ids = np.arange(E) if ev.episode is None else ev.episode
    size = 0 if lib is None else len(lib)
    cols = {
        "episode": ids, "steps": np.full(E, T), "start_distance": ev.start_distance,
        **{k: _np(m[k]) for k in ("final_distance", "final_speed", "time_to_target",
                                  "total_reward", "diverged", "diverged_time")},
        "diverged_step": _np(sim.diverged_step), "reason": sim.reasons(),
        "library_points": np.full(E, size),
        "blow_up": np.zeros(E, dtype=bool) if ev.blow_up is None else ev.blow_up,
        "blow_up_reason": [""] * E if ev.blow_up_reason is None else ev.blow_up_reason,
    }
    paths = {}
    if "episodes" in spec.outputs:
        paths["episodes"] = pqs.write_table(ctx.dir, "episodes",
                                            pqs.make_table("episodes", config, cols))
    if "steps" not in spec.outputs:
        return paths
    keep = steps_episodes(spec, ev)
    if keep is not None:  # evaluate.steps_of: the steps of some episodes only
        sim, ids = sim.rows(torch.from_numpy(keep)), ids[keep]
        ev = dataclasses.replace(ev, value=ev.value[keep])
        E = len(keep)
    X = sim.states[:, :T]
    alive = _np(sim.alive)
    nose, tgt = _np(sim.noses[:, :T]), _np(sim.targets)
    idx = _np(sim.index)
    traj = (np.full_like(idx, -1) if lib is None else
            np.where(idx >= 0, _np(lib.trajectory)[np.clip(idx, 0, None)], -1))
    flat = lambda a: a.reshape(E * T, *a.shape[2:])  # noqa: E731
    cols = {
        "episode": np.repeat(ids, T), "step": np.tile(np.arange(T), E),
        "time": np.tile(np.arange(T) * swimmer.dt, E), "alive": flat(alive),
        "reward": flat(np.where(alive, _np(sim.rewards), np.nan)), "value": flat(ev.value),
        "nn_index": flat(idx), "nn_trajectory": flat(traj),
        "distance": flat(np.linalg.norm(tgt - nose, axis=-1)),
        "nose_x": flat(nose[..., 0]), "nose_y": flat(nose[..., 1]),
        "target_x": flat(tgt[..., 0]), "target_y": flat(tgt[..., 1]),
        "com_x": flat(_np(X[..., 0])), "com_y": flat(_np(X[..., 1])),
        "heading": flat(_np(X[..., 2])),
        "speed": flat(_np(torch.linalg.vector_norm(X[..., swimmer.VEL], dim=-1))),
        "torque": flat(_np(sim.actions)), "angular_velocity": flat(_np(X[..., swimmer.ANGVEL])),
        "state": flat(_np(X)), "internal": flat(_np(sim.internal)),
    }
    paths["steps"] = pqs.write_table(ctx.dir, "steps", pqs.make_table("steps", config, cols))
    return paths


def steps_episodes(spec: RunConfig, ev: Evaluation) -> np.ndarray | None:
    """The rows of the episodes the ``steps`` table holds (``evaluate.steps_of``): None for
    all, else those that diverged or (``torque``) whose torque crossed
    ``evaluate.steps_torque`` at some step, in order."""
    how = spec.evaluate.steps_of
    if how == STEPS_OF[0]:
        return None
    if how == "diverged":
        return np.flatnonzero(_np(ev.sim.diverged))
    over = torch.nan_to_num(ev.sim.actions.abs(), nan=0.0).amax((1, 2))
    return np.flatnonzero(_np(over > spec.evaluate.steps_torque))


# ---------------------------------------------------------------------- recording
def recorded_episodes(spec: RunConfig, ev: Evaluation) -> list[int]:
    """The episodes the recording holds (``evaluate.record``): the first
    ``record_episodes``, or (``outcomes``) the first diverged, the first that missed its last
    target and the first that reached it, in that order, those that exist."""
    E = ev.sim.rewards.shape[0]
    if spec.evaluate.record == "first":
        return list(range(min(spec.evaluate.record_episodes, E)))
    m = ev.sim.metrics(spec.evaluate.reach_radius)
    div = _np(ev.sim.diverged).astype(bool)
    reached = np.isfinite(_np(m["time_to_target"])) & ~div
    out = []
    for mask in (div, ~div & ~reached, reached):
        hit = np.flatnonzero(mask)
        if hit.size:
            out.append(int(hit[0]))
    return out


def write_recording(ctx: RunContext, spec: RunConfig, swimmer: Swimmer, *,
                    res: RecedingResult | None = None, lib: TrajectoryLibrary | None = None,
                    ev: Evaluation | None = None) -> Path:
    """``recording.rrd``: the library's trajectories (``res``) and/or the episodes (``ev``)."""
    from experiments.sinks import rerun_sink as rs

    path = ctx.dir / RECORDING_FILE
    with rs.recording(path, application_id=f"rhddp-{spec.name}", recording_id=ctx.run_id,
                      default_blueprint=rs.blueprint(
                          library=res is not None,
                          study=res is None and spec.evaluate.record == "outcomes")) as rec:
        if res is not None:
            rs.log_library(rec, joints=_np(swimmer.joints(res.X)), targets=_np(res.targets),
                           V0=_np(res.V0), sweeps=_np(res.sweeps), dt=swimmer.dt)
        if ev is not None:
            sim = ev.sim
            pick = recorded_episodes(spec, ev)
            if pick:
                k = torch.tensor(pick)
                rs.log_episodes(
                    rec, joints=_np(swimmer.joints(sim.states[k])), targets=_np(sim.targets[k]),
                    torque=_np(sim.actions[k]),
                    angular_velocity=_np(sim.states[k, :-1][..., swimmer.ANGVEL]),
                    reward=_np(sim.rewards[k]), value=ev.value[pick], nn_index=_np(sim.index[k]),
                    alive=_np(sim.alive[k]), dt=swimmer.dt,
                    reach_radius=spec.evaluate.reach_radius,
                    trail_steps=spec.evaluate.trail_steps,
                    episode_ids=pick if ev.episode is None else ev.episode[pick].tolist(),
                    reasons=[sim.reasons()[i] for i in pick],
                )
    return path
