"""Solver runs: the DDP measurements behind the convergence and speed figures, as pipeline runs.

    python -m experiments.solver_runs -m experiment=solver_convergence sweep=solver_convergence
    python -m experiments.solver_runs -m experiment=solver_speed sweep=solver_speed
    python -m experiments.solver_runs -m experiment=receding_speed sweep=receding_speed

One run measures one table (``measure.table``, :class:`experiments.config.MeasureConfig`) for
one link count (``swimmer.n_links``) and one Q-model (the ``solver`` group) and writes
``tables/<measure.table>.parquet``, ``config.yaml`` and ``done.json`` into its run directory
(locked, resumable, reused when finished: :mod:`experiments.rundir`), like every pipeline run.
The tables (one row per ... ; every row also carries ``run_id, experiment, config_hash``):

- ``ddp_convergence``: per (problem, iteration): ``n_links, state_dim, q_model, problem,
  iteration`` (0 = the initial controls), ``reward`` (total reward J after it), ``accepted,
  mu, alpha``, and per problem the final ``status``, ``iterations`` and ``wall_s`` (the whole
  batched solve);
- ``solver_speed``: one row: ``n_links, state_dim, q_model, batch, horizon, iterations,
  wall_s, s_per_iteration``;
- ``receding_speed``: one row: ``n_links, internal_dim, q_model, horizon, steps,
  s_per_step_mean, mean_sweeps, cold_s`` (the cold solve alone).

The timed tables are measured on one thread (``runtime.threads``); run their sweeps on the
basic launcher (one run at a time), not side by side, or the runs time each other's load.
docs/pipeline.md "Solver runs".
"""

from __future__ import annotations

import logging
import math
import os
import time
from dataclasses import replace
from typing import Any

os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")  # see benchmarks/bench_ddp.py

import hydra  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from omegaconf import DictConfig  # noqa: E402

from experiments import rundir  # noqa: E402
from experiments.config import MeasureConfig, RunConfig, to_library  # noqa: E402
from experiments.run import run_job  # noqa: E402

log = logging.getLogger(__name__)


def problem(n_links: int, problems: int, horizon: int):
    """The DDP benchmark's task: a straight swimmer at rest, target 5 m from its nose at
    angle ``2 + 2 pi b / B`` for problem ``b`` (not straight ahead, where zero controls are a
    symmetric saddle); the task, the initial states and zero initial controls."""
    import torch

    from rhddp.swimmer import Swimmer, SwimmerTask

    sw = Swimmer(n_links)
    x0 = sw.straight_state(batch_shape=(problems,))
    ang = 2.0 + 2.0 * math.pi * torch.arange(problems, dtype=torch.float64) / problems
    target = sw.nose(x0) + 5.0 * torch.stack([torch.cos(ang), torch.sin(ang)], -1)
    U0 = torch.zeros(problems, horizon, n_links - 1, dtype=torch.float64)
    return SwimmerTask(sw, target), x0, U0


def settings(spec: RunConfig, iterations: int):
    """The ``solver`` group's DDP settings with ``iterations`` at most."""
    return replace(to_library(spec.solver), max_iterations=iterations)


def convergence(spec: RunConfig) -> pd.DataFrame:
    from rhddp.ddp import solve

    m, d, q = spec.measure, spec.swimmer.n_links, spec.solver.q_model.value
    task, x0, U0 = problem(d, m.problems, m.horizon)
    tic = time.perf_counter()
    res = solve(task, x0, U0, settings(spec, m.iterations))
    wall = time.perf_counter() - tic
    h = res.history
    rows = []
    for b in range(h.reward.shape[1]):
        J = np.concatenate([[res.initial_reward[b].item()], h.reward[:, b].numpy()])
        running = np.concatenate([[True], h.running[:, b].numpy()])
        n = int(running.sum())  # iterations while running, + the initial point
        rows.append(pd.DataFrame({
            "n_links": d, "state_dim": 4 + 2 * d, "q_model": q, "problem": b,
            "iteration": np.arange(n), "reward": J[:n],
            "accepted": np.concatenate([[False], h.accepted[:, b].numpy()])[:n],
            "mu": np.concatenate([[np.nan], h.mu[:, b].numpy()])[:n],
            "alpha": np.concatenate([[np.nan], h.alpha[:, b].numpy()])[:n],
            "status": res.status[b].name, "iterations": int(res.iterations[b]), "wall_s": wall,
        }))
    return pd.concat(rows, ignore_index=True)


def speed(spec: RunConfig) -> pd.DataFrame:
    from rhddp.ddp import solve

    m, d = spec.measure, spec.swimmer.n_links
    task, x0, U0 = problem(d, m.problems, m.horizon)
    solve(task, x0, U0, settings(spec, 1))  # JIT and caches warm-up, not timed
    tic = time.perf_counter()
    res = solve(task, x0, U0, settings(spec, m.iterations))
    wall = time.perf_counter() - tic
    its = max(int(res.iterations.max()), 1)
    return pd.DataFrame([{"n_links": d, "state_dim": 4 + 2 * d,
                          "q_model": spec.solver.q_model.value, "batch": m.problems,
                          "horizon": m.horizon, "iterations": its, "wall_s": wall,
                          "s_per_iteration": wall / its}])


def receding_speed(spec: RunConfig) -> pd.DataFrame:
    """Each warm receding-horizon step timed on its own (``MPCController``, the plant stepped
    between calls), after a cold solve that is timed separately: the mean of the warm steps
    (a whole run's time minus a cold solve's would be dominated by noise). The first pass
    pays JIT and cache warm-up and is not timed."""
    from rhddp.mpc import MPCController
    from rhddp.receding import RecedingSettings
    from rhddp.swimmer import Swimmer
    from rhddp.swimmer.coordinates import internal_dim, to_internal
    from rhddp.swimmer.tasks import base_task

    m, d = spec.measure, spec.swimmer.n_links
    sw = Swimmer(d)
    st = RecedingSettings(horizon=m.horizon, ddp=settings(spec, 100))
    times, sweeps, cold = [], [], 0.0
    for warm_up in (True, False):
        mpc = MPCController(sw, st)
        x, tg = base_task(sw)
        tic = time.perf_counter()
        u = mpc(to_internal(sw, x, tg)).u
        cold = time.perf_counter() - tic
        for _ in range(m.steps):
            x = sw.step(x, u)
            tic = time.perf_counter()
            u = mpc(to_internal(sw, x, tg)).u
            if not warm_up:
                times.append(time.perf_counter() - tic)
                sweeps.append(float(mpc.last_sweeps[0]))
    return pd.DataFrame([{"n_links": d, "internal_dim": internal_dim(d),
                          "q_model": spec.solver.q_model.value, "horizon": m.horizon,
                          "steps": m.steps, "s_per_step_mean": float(np.mean(times)),
                          "mean_sweeps": float(np.mean(sweeps)), "cold_s": cold}])


#: ``measure.table`` -> what measures it
TABLES = {"ddp_convergence": convergence, "solver_speed": speed,
          "receding_speed": receding_speed}


def _work(cfg: DictConfig, spec: RunConfig, ctx: rundir.RunContext) -> dict[str, Any]:
    from experiments import pipeline as pl

    pl.set_threads(spec.runtime.threads)
    pl.save_config(cfg, ctx)
    m: MeasureConfig = spec.measure
    table = TABLES[m.table](spec)
    table.insert(0, "config_hash", ctx.config_hash)
    table.insert(0, "experiment", spec.name)
    table.insert(0, "run_id", ctx.run_id)
    path = ctx.dir / "tables" / f"{m.table}.parquet"
    with rundir.atomic_path(path) as tmp:
        table.to_parquet(tmp, index=False)
    return {"table": m.table, "rows": len(table),
            "outputs": {m.table: str(path.relative_to(ctx.dir))}}


def run(cfg: DictConfig, output_dir: str | os.PathLike | None = None) -> dict[str, Any]:
    """Measure and write one solver run's table (skipped if its directory holds a finished
    run). output_dir: where to write (default: Hydra's run directory)."""
    return run_job(cfg, output_dir, "solver_runs", _work)


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    run(cfg)


if __name__ == "__main__":
    from experiments.checks import start

    start(main)
