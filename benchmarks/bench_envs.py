"""Benchmarks of the Gymnasium environment ``rhddp/Swimmer-v0`` (issue 8).

(a) Throughput: environment steps per second of the batched ``SwimmerVectorEnv``
    (``make_vec(..., vectorization_mode="vector_entry_point")``) against Gymnasium's
    ``SyncVectorEnv`` of the single env (``vectorization_mode="sync"``), at 1, 64 and 1024
    sub-environments, 10 links, in the same run: median over repeats of the steps/s of a
    block of steps with pre-drawn random actions.
(b) Reference scores with the default task (targets 1-4 m away in any direction, 10 s
    episodes): mean ± std of the episode return, success rate (nose within 0.3 m and CoM
    slower than 0.1 m/s at the end) and divergence rate, for 3, 5 and 10 links, for a random
    policy (uniform in the action box), the zero policy, the RH-DDP library controller (a
    small library from ``build_library``) and online RH-DDP (``MPCController``). Episode
    ``i`` is sub-environment ``i`` after ``reset(seed=SEED)``, i.e. the single env reset
    with ``seed=SEED + i``: every policy meets the same starts and targets.

    OMP_WAIT_POLICY=PASSIVE python benchmarks/bench_envs.py [--quick] [--out FILE]

``--out FILE`` writes the tables as markdown (or as JSON if FILE ends in ``.json``).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch

import rhddp.envs  # noqa: F401  (registers rhddp/Swimmer-v0)
from rhddp.controller import LibraryController, Limits
from rhddp.ddp import DDPSettings
from rhddp.envs import ENV_ID
from rhddp.receding import MPCController, RecedingSettings, build_library
from rhddp.swimmer import Swimmer

SEED = 1000


# ---------------------------------------------------------------------- (a) throughput
def steps_per_second(envs, steps: int, repeats: int, seed: int = 0) -> float:
    rng = np.random.default_rng(seed)
    low, high = envs.action_space.low, envs.action_space.high
    actions = rng.uniform(low, high, (steps, *envs.action_space.shape)).astype(
        envs.action_space.dtype)
    envs.reset(seed=seed)
    envs.step(actions[0])  # warm-up (numba dispatch, first-step checks)
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for a in actions:
            envs.step(a)
        rates.append(steps * envs.num_envs / (time.perf_counter() - t0))
    return statistics.median(rates)


def throughput(counts: tuple[int, ...], n_links: int, budget: float, repeats: int) -> list[dict]:
    """``budget``: seconds of stepping aimed at per repeat (steps per block are sized from a
    probe)."""
    rows = []
    for n in counts:
        row = {"num_envs": n}
        for mode in ("vector_entry_point", "sync"):
            envs = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode=mode, n_links=n_links)
            probe = steps_per_second(envs, 2, 1)
            steps = int(np.clip(budget * probe / n, 2, 2000))
            row[mode] = steps_per_second(envs, steps, repeats)
            row[f"{mode}_steps"] = steps
            envs.close()
        row["ratio"] = row["vector_entry_point"] / row["sync"]
        rows.append(row)
        print(f"  {n:5d} envs: vector {row['vector_entry_point']:10.0f} steps/s, "
              f"sync {row['sync']:8.0f} steps/s, ratio {row['ratio']:.1f}", flush=True)
    return rows


# ---------------------------------------------------------------------- (b) scores
@dataclass
class Score:
    policy: str
    n_links: int
    episodes: int
    returns: np.ndarray
    success: np.ndarray
    diverged: np.ndarray
    seconds: float
    note: str = ""

    def row(self) -> dict:
        return {"policy": self.policy, "n_links": self.n_links, "episodes": self.episodes,
                "return_mean": float(self.returns.mean()),
                "return_std": float(self.returns.std(ddof=1)) if self.episodes > 1 else 0.0,
                "success_rate": float(self.success.mean()),
                "divergence_rate": float(self.diverged.mean()),
                "seconds": self.seconds, "note": self.note}


def evaluate(policy, n_links: int, episodes: int, name: str, note: str = "") -> Score:
    """Run ``episodes`` episodes in one vector env; ``policy(obs (E, nz) float64) -> (E, m)``."""
    envs = gym.make_vec(ENV_ID, num_envs=episodes, vectorization_mode="vector_entry_point",
                        n_links=n_links, dtype=np.float64)
    T = envs.unwrapped.task.max_steps
    obs, _ = envs.reset(seed=SEED)
    returns = np.zeros(episodes)
    running = np.ones(episodes, dtype=bool)
    success = np.zeros(episodes, dtype=bool)
    diverged = np.zeros(episodes, dtype=bool)
    t0 = time.perf_counter()
    for _ in range(T):  # all episodes start together and last at most T steps
        obs, r, term, trunc, info = envs.step(policy(obs))
        returns += np.where(running, r, 0.0)
        ended = running & (term | trunc)
        success |= ended & info["is_success"] & ~term
        diverged |= ended & term
        running &= ~ended
        if not running.any():
            break
    envs.close()
    return Score(name, n_links, episodes, returns, success, diverged,
                 time.perf_counter() - t0, note)


def random_policy(limit: float, m: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    return lambda obs: rng.uniform(-limit, limit, (obs.shape[0], m))


def zero_policy(m: int):
    return lambda obs: np.zeros((obs.shape[0], m))


def torch_policy(controller):
    def act(obs: np.ndarray) -> np.ndarray:
        return controller(torch.from_numpy(obs)).u.numpy()
    return act


def rh_settings(steps: int, q_model: str, horizon: int, warm: int, first: int) -> RecedingSettings:
    return RecedingSettings(horizon=horizon, steps=steps, first_iterations=first,
                            warm_iterations=warm,
                            ddp=DDPSettings(q_model=q_model, max_iterations=first))


def scores(links: tuple[int, ...], args) -> list[Score]:
    out = []

    def done(score: Score) -> None:
        out.append(score)
        print("  " + fmt_row(score.row()), flush=True)

    for d in links:
        env = gym.make(ENV_ID, n_links=d)
        limit = float(env.unwrapped.task.config.max_torque)
        env.close()
        E, m = args.episodes, d - 1
        done(evaluate(random_policy(limit, m), d, E, "random"))
        done(evaluate(zero_policy(m), d, E, "zero"))
        # RH-DDP library: the base trajectory + (size - 1) sampled ones, targets 1-4 m away
        sw = Swimmer(d)
        st = rh_settings(args.build_steps, args.q_model, args.horizon, args.warm, args.first)
        t0 = time.perf_counter()
        lib, _ = build_library(sw, args.library_size, st, seed=0, distance=(1.0, 4.0))
        build = time.perf_counter() - t0
        ctl = LibraryController(lib, Limits(torque=limit))
        note = (f"{args.library_size} trajectories × {args.build_steps} steps "
                f"({len(lib)} points), built in {build:.0f} s")
        done(evaluate(torch_policy(ctl), d, E, "RH-DDP library", note))
        # online RH-DDP: one batched DDP solve for all episodes per step
        if d in args.mpc_links:
            mpc = MPCController(sw, st, Limits(torque=limit))
            s = evaluate(torch_policy(mpc), d, args.mpc_episodes, "online RH-DDP")
            s.note = f"{s.seconds / args.env_steps:.2f} s per step for {s.episodes} episodes"
            done(s)
    return out


# ---------------------------------------------------------------------- output
def fmt_row(r: dict) -> str:
    return (f"| {r['n_links']} | {r['policy']} | {r['episodes']} | "
            f"{r['return_mean']:.1f} ± {r['return_std']:.1f} | {100 * r['success_rate']:.0f} % | "
            f"{100 * r['divergence_rate']:.0f} % | {r['note']} |")


def markdown(tp: list[dict], sc: list[dict], header: str) -> str:
    lines = [header, "", "### Throughput (10 links, steps/s, median of repeats)", "",
             "| sub-envs | SwimmerVectorEnv | SyncVectorEnv(SwimmerEnv) | ratio |",
             "|---:|---:|---:|---:|"]
    for r in tp:
        lines.append(f"| {r['num_envs']} | {r['vector_entry_point']:,.0f} | {r['sync']:,.0f} | "
                     f"{r['ratio']:.0f}× |")
    lines += ["", "### Reference scores (default task, 10 s episodes)", "",
              "| links | policy | episodes | return (mean ± std) | success | diverged | notes |",
              "|---:|---|---:|---:|---:|---:|---|"]
    lines += [fmt_row(r) for r in sc]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small counts, for a smoke run")
    ap.add_argument("--out", help="write the tables here (.md, or .json)")
    ap.add_argument("--links", type=int, nargs="+", default=[3, 5, 10])
    ap.add_argument("--counts", type=int, nargs="+", default=[1, 64, 1024])
    ap.add_argument("--episodes", type=int, default=None, help="episodes per policy")
    ap.add_argument("--library-size", type=int, default=None)
    ap.add_argument("--build-steps", type=int, default=None)
    ap.add_argument("--mpc-links", type=int, nargs="*", default=None)
    ap.add_argument("--mpc-episodes", type=int, default=None)
    ap.add_argument("--q-model", default="derivatives", choices=["derivatives", "collocation"])
    ap.add_argument("--horizon", type=int, default=40)
    ap.add_argument("--warm", type=int, default=3, help="DDP iterations per warm re-solve")
    ap.add_argument("--first", type=int, default=50, help="DDP iterations of the cold solve")
    ap.add_argument("--skip-throughput", action="store_true")
    ap.add_argument("--skip-scores", action="store_true")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    q = args.quick
    args.episodes = args.episodes or (8 if q else 64)
    args.library_size = args.library_size or (2 if q else 4)
    args.build_steps = args.build_steps or (60 if q else 200)
    args.mpc_episodes = args.mpc_episodes or (2 if q else 8)
    if args.mpc_links is None:
        args.mpc_links = [3] if q else [3, 5, 10]
    torch.set_num_threads(args.threads)
    args.env_steps = gym.make(ENV_ID, n_links=3).unwrapped.task.max_steps

    cmd = "python benchmarks/bench_envs.py " + " ".join(sys.argv[1:] if argv is None else argv)
    header = (f"## rhddp/Swimmer-v0 benchmark\n\n`OMP_WAIT_POLICY=PASSIVE {cmd.strip()}` "
              f"(torch threads: {args.threads}; library and MPC: {args.q_model} Q-model, "
              f"N = {args.horizon}, {args.first} cold / {args.warm} warm DDP iterations)")
    tp, sc = [], []
    if not args.skip_throughput:
        print("throughput (10 links)", flush=True)
        tp = throughput(tuple(args.counts), 10, 0.3 if q else 1.5, 3 if q else 5)
    if not args.skip_scores:
        print("reference scores\n  | links | policy | episodes | return | success | diverged "
              "| notes |", flush=True)
        sc = [s.row() for s in scores(tuple(args.links), args)]
    text = markdown(tp, sc, header)
    print()
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            if args.out.endswith(".json"):
                json.dump({"command": cmd, "throughput": tp, "scores": sc}, f, indent=2)
            else:
                f.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
