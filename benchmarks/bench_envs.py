"""Benchmarks of the Gymnasium environment ``rhddp/Swimmer-v0``.

(a) Throughput: environment steps per second of the batched ``SwimmerVectorEnv``
    (``make_vec(..., vectorization_mode="vector_entry_point")``) against Gymnasium's
    ``SyncVectorEnv`` of the single env (``vectorization_mode="sync"``), at 1, 64 and 1024
    sub-environments, 10 links, in the same run: median over repeats of the steps/s of a
    block of steps with pre-drawn random actions.
(c) Single-env speed: steps per second of one ``rhddp/Swimmer-v0`` at 3 and 10 links,
    through ``gym.make`` (its wrappers) and ``env.unwrapped``, next to Gymnasium's MuJoCo
    ``Swimmer-v5`` (3 links) measured in the same run, and the ratios against it. MuJoCo is
    optional (``pip install -e '.[bench]'``); without it that column is skipped with a message.
    Also the vector env at 1024 ten-link swimmers against the raw batched kernel
    (``Swimmer.kernel.step`` on the same batch), in the same run.
(b) Reference scores with the default task (targets 1-4 m away in any direction, 10 s
    episodes): mean ± std of the episode return, success rate (nose within 0.3 m and CoM
    slower than 0.1 m/s at the end) and divergence rate, for 3, 5 and 10 links, for a random
    policy (uniform in the action box), the zero policy, the RH-DDP library controller (a
    small library from ``experiments.library_builder.build``) and online RH-DDP
    (``MPCController``). Episode ``i`` is sub-environment ``i`` after ``reset(seed=SEED)``,
    i.e. the single env reset with ``seed=SEED + i``: every policy meets the same starts and
    targets.

    OMP_WAIT_POLICY=PASSIVE python benchmarks/bench_envs.py [--quick] [--out FILE]
    OMP_WAIT_POLICY=PASSIVE python benchmarks/bench_envs.py --skip-throughput --skip-scores \
        --out docs/results/env_speed.md        # (c) only

``--out FILE`` writes the tables as markdown (and the same as JSON beside it, ``FILE`` with
``.json``), or only as JSON if FILE ends in ``.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import sys
import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch

import rhddp.envs  # noqa: F401  (registers rhddp/Swimmer-v0)
from experiments import library_builder
from experiments.config import LibraryConfig
from rhddp.controller import LibraryController, Limits
from rhddp.envs import ENV_ID
from rhddp.mpc import MPCController
from rhddp.receding import RecedingSettings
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


# ---------------------------------------------------------------------- (c) single env
def _rate(step, actions: np.ndarray, repeats: int) -> float:
    """Median over ``repeats`` of the steps/s of ``step`` over ``actions`` (no resets: the
    episodes are made long enough)."""
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for a in actions:
            step(a)
        rates.append(len(actions) / (time.perf_counter() - t0))
    return statistics.median(rates)


def _single(env, steps: int, repeats: int) -> dict:
    rng = np.random.default_rng(0)
    box = env.action_space
    actions = rng.uniform(box.low, box.high, (steps, *box.shape)).astype(box.dtype)
    env.reset(seed=0)
    env.step(actions[0])  # warm-up (numba dispatch, first-step checks)
    # interleaved, so that a change in the machine's load hits both alike
    wrapped, unwrapped = [], []
    for _ in range(repeats):
        wrapped.append(_rate(env.step, actions, 1))
        unwrapped.append(_rate(env.unwrapped.step, actions, 1))
    return {"wrapped": statistics.median(wrapped), "unwrapped": statistics.median(unwrapped)}


def single_env(steps: int, repeats: int) -> tuple[list[dict], str]:
    """Rows ``{"env", "links", "wrapped", "unwrapped"}`` (steps/s) and a note (MuJoCo absent)."""
    rows, note = [], ""
    try:
        mujoco = gym.make("Swimmer-v5", max_episode_steps=10 * steps)
    except Exception as exc:  # gymnasium[mujoco] not installed
        mujoco = None
        note = (f"Gymnasium's MuJoCo Swimmer-v5 is not available ({type(exc).__name__}: "
                f"{exc}); install the benchmark extra, pip install -e '.[bench]', for it")
        print("  " + note, flush=True)
    if mujoco is not None:
        rows.append({"env": "MuJoCo Swimmer-v5", "links": 3, **_single(mujoco, steps, repeats)})
        mujoco.close()
    for d in (3, 10):
        env = gym.make(ENV_ID, n_links=d, time_limit=1e9)  # one episode throughout
        rows.append({"env": ENV_ID, "links": d, **_single(env, steps, repeats)})
        env.close()
    base = rows[0] if mujoco is not None else None
    for r in rows:
        for k in ("wrapped", "unwrapped"):
            r[f"{k}_ratio"] = r[k] / base[k] if base else float("nan")
        print(f"  {r['env']:18s} {r['links']:2d} links: gym.make {r['wrapped']:8.0f} steps/s "
              f"({r['wrapped_ratio']:.2f}× MuJoCo), unwrapped {r['unwrapped']:8.0f} "
              f"({r['unwrapped_ratio']:.2f}×)", flush=True)
    return rows, note


def vector_vs_kernel(num_envs: int, n_links: int, steps: int, repeats: int) -> dict:
    """Steps/s of ``SwimmerVectorEnv`` and of the raw batched kernel on the same batch: the
    medians of ``repeats`` blocks of ``steps`` steps each, the two alternating block by block
    (so that a change of the machine's load hits both alike)."""
    envs = gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point",
                        n_links=n_links, time_limit=1e9)
    rng = np.random.default_rng(0)
    box = envs.action_space
    actions = rng.uniform(box.low, box.high, (steps, *box.shape)).astype(box.dtype)
    envs.reset(seed=0)
    envs.step(actions[0])
    kernel = envs.unwrapped.swimmer.kernel
    X = envs.unwrapped._x.copy()
    U = actions[0].astype(np.float64)
    vec, raw = [], []
    for _ in range(repeats):
        vec.append(num_envs * _rate(envs.step, actions, 1))
        raw.append(num_envs * _rate(lambda a: kernel.step(X, U), actions, 1))
    envs.close()
    row = {"num_envs": num_envs, "links": n_links, "vector": statistics.median(vec),
           "kernel": statistics.median(raw)}
    row["ratio"] = row["vector"] / row["kernel"]
    print(f"  {num_envs} × {n_links} links: vector env {row['vector']:,.0f} steps/s, raw kernel "
          f"{row['kernel']:,.0f} steps/s ({100 * row['ratio']:.0f} %)", flush=True)
    return row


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


def rh_settings(steps: int, q_model: str | None, horizon: int, warm: int | None,
                first: int | None) -> RecedingSettings:
    """The library's and the MPC's receding settings: :class:`RecedingSettings`' defaults (the
    collocation Q-model run to its tolerances, ``rhddp.settings.default_ddp``) unless a
    Q-model or iteration budget is given."""
    base = RecedingSettings(horizon=horizon, steps=steps)
    first = base.first_iterations if first is None else first
    ddp = base.ddp if q_model is None else dataclasses.replace(base.ddp, q_model=q_model)
    return dataclasses.replace(base, first_iterations=first,
                               warm_iterations=base.warm_iterations if warm is None else warm,
                               ddp=dataclasses.replace(ddp, max_iterations=first))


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
        lib, _ = library_builder.build(
            sw, LibraryConfig(size=args.library_size, seed=0, distance=[1.0, 4.0]), st,
            progress=False)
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


def markdown_single(single: list[dict], note: str, vk: dict | None) -> list[str]:
    lines = ["", "### Single env (steps/s, median of repeats; ratio: against MuJoCo Swimmer-v5 "
             "in the same run)", "",
             "| env | links | gym.make | ratio | env.unwrapped | ratio |",
             "|---|---:|---:|---:|---:|---:|"]
    for r in single:
        lines.append(f"| {r['env']} | {r['links']} | {r['wrapped']:,.0f} | "
                     f"{r['wrapped_ratio']:.2f}× | {r['unwrapped']:,.0f} | "
                     f"{r['unwrapped_ratio']:.2f}× |")
    if note:
        lines += ["", note + "."]
    if vk:
        lines += ["", f"Vector env, {vk['num_envs']} × {vk['links']} links: "
                  f"{vk['vector']:,.0f} steps/s; the raw batched kernel on the same batch "
                  f"{vk['kernel']:,.0f} steps/s: {100 * vk['ratio']:.0f} %."]
    return lines


def markdown(tp: list[dict], sc: list[dict], header: str, single: list[dict] = (),
             note: str = "", vk: dict | None = None) -> str:
    lines = [header]
    if single or vk:
        lines += markdown_single(list(single), note, vk)
    if tp:
        lines += ["", "### Throughput (10 links, steps/s, median of repeats)", "",
                  "| sub-envs | SwimmerVectorEnv | SyncVectorEnv(SwimmerEnv) | ratio |",
                  "|---:|---:|---:|---:|"]
        for r in tp:
            lines.append(f"| {r['num_envs']} | {r['vector_entry_point']:,.0f} | "
                         f"{r['sync']:,.0f} | {r['ratio']:.0f}× |")
    if sc:
        lines += ["", "### Reference scores (default task, 10 s episodes)", "",
                  "| links | policy | episodes | return (mean ± std) | success | diverged "
                  "| notes |", "|---:|---|---:|---:|---:|---:|---|"]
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
    ap.add_argument("--q-model", default=None, choices=["derivatives", "collocation"],
                    help="default: the library's (collocation, run to its tolerances)")
    ap.add_argument("--horizon", type=int, default=40)
    ap.add_argument("--warm", type=int, default=None,
                    help="DDP iterations per warm re-solve (default: the library's, 10)")
    ap.add_argument("--first", type=int, default=None,
                    help="DDP iterations of the cold solve (default: the library's, 100)")
    ap.add_argument("--skip-throughput", action="store_true")
    ap.add_argument("--skip-scores", action="store_true")
    ap.add_argument("--skip-single", action="store_true",
                    help="skip (c), the single-env speed and the vector env against the kernel")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    q = args.quick
    args.episodes = args.episodes or (8 if q else 64)
    args.library_size = args.library_size or (2 if q else 21)
    args.build_steps = args.build_steps or (60 if q else 200)
    args.mpc_episodes = args.mpc_episodes or (2 if q else 8)
    if args.mpc_links is None:
        args.mpc_links = [3] if q else [3, 5, 10]
    torch.set_num_threads(args.threads)
    args.env_steps = gym.make(ENV_ID, n_links=3).unwrapped.task.max_steps

    rs = rh_settings(args.build_steps, args.q_model, args.horizon, args.warm, args.first)
    cmd = "python benchmarks/bench_envs.py " + " ".join(sys.argv[1:] if argv is None else argv)
    header = (f"## rhddp/Swimmer-v0 benchmark\n\n`OMP_WAIT_POLICY=PASSIVE {cmd.strip()}` "
              f"(torch threads: {args.threads}; library and MPC: {rs.ddp.q_model} Q-model, "
              f"N = {rs.horizon}, {rs.first_iterations} cold / {rs.warm_iterations} warm DDP "
              f"iterations, tolerances {rs.ddp.tol_expected:g} / {rs.ddp.tol_control:g})")
    tp, sc, single, note, vk = [], [], [], "", None
    if not args.skip_single:
        print("single env", flush=True)
        single, note = single_env(500 if q else 4000, 3 if q else 7)
        vk = vector_vs_kernel(64 if q else 1024, 10, 5 if q else 60, 3 if q else 15)
    if not args.skip_throughput:
        print("throughput (10 links)", flush=True)
        tp = throughput(tuple(args.counts), 10, 0.3 if q else 1.5, 3 if q else 5)
    if not args.skip_scores:
        print("reference scores\n  | links | policy | episodes | return | success | diverged "
              "| notes |", flush=True)
        sc = [s.row() for s in scores(tuple(args.links), args)]
    text = markdown(tp, sc, header, single, note, vk)
    print()
    print(text)
    if args.out:
        record = {"command": cmd, "throughput": tp, "scores": sc, "single_env": single,
                  "single_env_note": note, "vector_vs_kernel": vk}
        with open(args.out, "w") as f:
            if args.out.endswith(".json"):
                json.dump(record, f, indent=2)
            else:
                f.write(text)
        if args.out.endswith(".md"):  # the same tables for programs (bench_rl.py reads them)
            with open(args.out.removesuffix(".md") + ".json", "w") as f:
                json.dump(record, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
