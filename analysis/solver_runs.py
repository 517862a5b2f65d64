"""Tables no pipeline run records: DDP from scratch, iteration by iteration, and solver speed.

    python -m analysis.solver_runs --out outputs/analysis/solver [--links 3 5 10]

Writes, into ``--out``:

- ``tables/ddp_convergence.parquet``: one row per (link count, Q-model, problem, iteration):
  ``n_links, state_dim, q_model, problem, iteration`` (0 = the initial controls),
  ``reward`` (total reward J after it), ``accepted, mu, alpha``, and per problem the final
  ``status``, ``iterations`` and ``wall_s`` (the whole batched solve).
- ``tables/solver_speed.parquet``: one row per (link count, Q-model, batch):
  ``n_links, state_dim, q_model, batch, horizon, iterations, wall_s, s_per_iteration``.
- ``tables/receding_speed.parquet``: one row per link count: seconds per warm-started
  receding-horizon step of one swimmer (``rhddp.receding``, internal coordinates,
  collocation, the base task): ``n_links, internal_dim, horizon, steps, s_per_step_mean,
  mean_sweeps, cold_s`` (the cold solve alone).
- ``params.json`` and, last, ``done.json``: a directory with a ``done.json`` of the same
  parameters is reused.

The task is the swimmer benchmark's (``benchmarks/bench_ddp.py``): a straight swimmer at rest,
a target 5 m from its nose at angle ``2 + 2 pi b / B`` for problem ``b`` (not straight ahead,
where zero controls are a symmetric saddle), ``N`` steps, zero initial controls, absolute
coordinates, each Q-model with the pipeline's solver settings (``conf/solver/<q>.yaml`` over
the schema's defaults, read at run time and kept in ``params.json``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")  # see benchmarks/bench_ddp.py

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

Q_MODELS = ("derivatives", "collocation")
CONF = Path(__file__).resolve().parents[1] / "conf"
#: Bumped when what the tables measure changes, so that older tables are not reused
#: (2: warm receding steps timed one by one; 3: re-measured after the vectorized blocked
#: kernels and the compiled line-search and cloud hooks; docs/performance.md).
METHOD = 3


@dataclass(frozen=True)
class SolverRuns:
    """What to measure. convergence_*: DDP from scratch; speed_*: seconds per iteration."""

    convergence_links: tuple[int, ...] = (3, 5, 10)
    convergence_batch: int = 2
    convergence_iterations: int = 100
    horizon: int = 40
    speed_links: tuple[int, ...] = (3, 4, 5, 6, 7, 8, 9, 10)
    speed_batches: tuple[int, ...] = (1,)
    speed_iterations: int = 3
    receding_links: tuple[int, ...] = (3, 4, 5, 6, 7, 8, 9, 10)
    receding_steps: int = 6
    q_models: tuple[str, ...] = field(default=Q_MODELS)


def _problem(d: int, B: int, N: int):
    import torch

    from rhddp.swimmer import Swimmer, SwimmerTask

    sw = Swimmer(d)
    x0 = sw.straight_state(batch_shape=(B,))
    ang = 2.0 + 2.0 * math.pi * torch.arange(B, dtype=torch.float64) / B
    target = sw.nose(x0) + 5.0 * torch.stack([torch.cos(ang), torch.sin(ang)], -1)
    return SwimmerTask(sw, target), x0, torch.zeros(B, N, d - 1, dtype=torch.float64)


def solver_settings(q_model: str):
    """The DDP settings of the pipeline's solver group ``conf/solver/<q_model>.yaml``: the
    file's values over the schema's defaults (:class:`experiments.config.SolverConfig`)."""
    from omegaconf import OmegaConf

    from experiments.config import SolverConfig, from_mapping, to_library

    group = OmegaConf.to_container(OmegaConf.load(CONF / "solver" / f"{q_model}.yaml"))
    return to_library(from_mapping(SolverConfig, group))


def _settings(q_model: str, iterations: int):
    return replace(solver_settings(q_model), max_iterations=iterations)


def convergence(p: SolverRuns) -> pd.DataFrame:
    from rhddp.ddp import solve

    rows = []
    for d in p.convergence_links:
        for q in p.q_models:
            task, x0, U0 = _problem(d, p.convergence_batch, p.horizon)
            tic = time.perf_counter()
            res = solve(task, x0, U0, _settings(q, p.convergence_iterations))
            wall = time.perf_counter() - tic
            h = res.history
            I, B = h.reward.shape
            for b in range(B):
                J = np.concatenate([[res.initial_reward[b].item()], h.reward[:, b].numpy()])
                run = np.concatenate([[True], h.running[:, b].numpy()])
                n = int(run.sum())  # iterations while running, + the initial point
                rows.append(pd.DataFrame({
                    "n_links": d, "state_dim": 4 + 2 * d, "q_model": q, "problem": b,
                    "iteration": np.arange(n), "reward": J[:n],
                    "accepted": np.concatenate([[False], h.accepted[:, b].numpy()])[:n],
                    "mu": np.concatenate([[np.nan], h.mu[:, b].numpy()])[:n],
                    "alpha": np.concatenate([[np.nan], h.alpha[:, b].numpy()])[:n],
                    "status": res.status[b].name, "iterations": int(res.iterations[b]),
                    "wall_s": wall,
                }))
    return pd.concat(rows, ignore_index=True)


def speed(p: SolverRuns) -> pd.DataFrame:
    from rhddp.ddp import solve

    rows = []
    for q in p.q_models:
        for d in p.speed_links:
            for B in p.speed_batches:
                task, x0, U0 = _problem(d, B, p.horizon)
                solve(task, x0, U0, _settings(q, 1))  # JIT and caches warm-up, not timed
                tic = time.perf_counter()
                res = solve(task, x0, U0, _settings(q, p.speed_iterations))
                wall = time.perf_counter() - tic
                its = max(int(res.iterations.max()), 1)
                rows.append({"n_links": d, "state_dim": 4 + 2 * d, "q_model": q, "batch": B,
                             "horizon": p.horizon, "iterations": its, "wall_s": wall,
                             "s_per_iteration": wall / its})
    return pd.DataFrame(rows)


def receding_speed(p: SolverRuns) -> pd.DataFrame:
    """Each warm receding-horizon step timed on its own (``MPCController``, the plant stepped
    between calls), after a cold solve that is timed separately: the mean of the warm steps
    (a whole run's time minus a cold solve's would be dominated by noise)."""
    from rhddp.mpc import MPCController
    from rhddp.receding import RecedingSettings
    from rhddp.swimmer import Swimmer
    from rhddp.swimmer.coordinates import internal_dim, to_internal
    from rhddp.swimmer.tasks import base_task

    rows = []
    for d in p.receding_links:
        sw = Swimmer(d)
        st = RecedingSettings(horizon=p.horizon, ddp=_settings("collocation", 100))
        times, sweeps, cold = [], [], 0.0
        for warm_up in (True, False):  # the first pass pays JIT and cache warm-up
            mpc = MPCController(sw, st)
            x, tg = base_task(sw)
            tic = time.perf_counter()
            u = mpc(to_internal(sw, x, tg)).u
            cold = time.perf_counter() - tic
            for _ in range(p.receding_steps):
                x = sw.step(x, u)
                tic = time.perf_counter()
                u = mpc(to_internal(sw, x, tg)).u
                if not warm_up:
                    times.append(time.perf_counter() - tic)
                    sweeps.append(float(mpc.last_sweeps[0]))
        rows.append({"n_links": d, "internal_dim": internal_dim(d), "horizon": p.horizon,
                     "steps": p.receding_steps, "s_per_step_mean": float(np.mean(times)),
                     "mean_sweeps": float(np.mean(sweeps)), "cold_s": cold})
    return pd.DataFrame(rows)


def run(out: Path, p: SolverRuns) -> Path:
    """Write both tables into ``out`` (reused when ``out/done.json`` has the same params)."""
    import torch

    out = Path(out)
    # the solver groups are part of what was measured: a change there re-measures
    params = json.loads(json.dumps({**asdict(p), "method": METHOD,
                                    "solver": {q: asdict(solver_settings(q)) for q in Q_MODELS}}))
    done = out / "done.json"
    if done.is_file() and json.loads(done.read_text()).get("params") == params:
        return out
    torch.set_num_threads(1)
    (out / "tables").mkdir(parents=True, exist_ok=True)
    done.unlink(missing_ok=True)
    tic = time.perf_counter()
    for name, table in (("ddp_convergence", convergence(p)), ("solver_speed", speed(p)),
                        ("receding_speed", receding_speed(p))):
        tmp = out / "tables" / f".{name}.parquet.tmp"
        table.to_parquet(tmp, index=False)
        os.replace(tmp, out / "tables" / f"{name}.parquet")
    (out / "params.json").write_text(json.dumps(params, indent=2) + "\n")
    done.write_text(json.dumps({"status": "done", "params": params,
                                "wall_time_s": round(time.perf_counter() - tic, 2)}) + "\n")
    return out


def main(argv: list[str] | None = None) -> None:
    d = SolverRuns()
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--links", type=int, nargs="+", default=list(d.convergence_links),
                    help="link counts of the convergence runs")
    ap.add_argument("--speed-links", type=int, nargs="+", default=list(d.speed_links))
    ap.add_argument("--batch", type=int, default=d.convergence_batch)
    ap.add_argument("--iterations", type=int, default=d.convergence_iterations)
    ap.add_argument("--horizon", type=int, default=d.horizon)
    a = ap.parse_args(argv)
    print(run(a.out, SolverRuns(convergence_links=tuple(a.links), convergence_batch=a.batch,
                                convergence_iterations=a.iterations, horizon=a.horizon,
                                speed_links=tuple(a.speed_links))))


if __name__ == "__main__":
    main()
