"""RL reference scores on ``rhddp/Swimmer-v0``: Stable-Baselines3 PPO and SAC.

Each algorithm trains for a fixed budget of environment steps (``BUDGET``) at 3 and 5 links,
3 seeds, through SB3's standard API on the single env, and is evaluated on the episodes of
``benchmarks/bench_envs.py``'s reference scores (episode ``i``: the env reset with
``seed=1000 + i``; 64 episodes of 200 steps; its ``evaluate`` is imported, not copied), so
its rows stand beside the zero, random, RH-DDP library and online RH-DDP rows of
docs/envs.md. The same 64 episodes are run at ``--curve-points`` points during training
for the learning curve (the deterministic policy; the numbers reported are the policy at
the end of the budget, never the best point of the curve).

Set-up (SB3 defaults otherwise: ``"MlpPolicy"``, default hyperparameters, one env):

- Both: ``gymnasium.wrappers.RescaleAction(env, -1, 1)``: SB3 docs ("Tips and Tricks")
  recommend a normalized, symmetric action space for continuous actions; the env's
  torques are in ``±max_torque`` N m. SB3 wraps the env in its ``Monitor``.
- PPO: ``VecNormalize`` (running mean/std of observations and of the discounted return;
  its defaults), which SB3 docs call usually crucial for PPO and A2C and which the
  rl-baselines3-zoo PPO settings for the MuJoCo swimmer use. The evaluation normalizes
  observations with the statistics at that point (never updating them). SAC: none (not
  needed for SAC, same sources).

Results per (algorithm, links, seed) go to ``OUT/<algo>_d<links>_s<seed>.json`` (plus the
model ``.zip`` and PPO's ``_vecnormalize.pkl``); finished runs are reused, so a killed run
resumes at the next unfinished one. Runs go seed by seed, so a partial run covers every
(algorithm, links) cell.

    OMP_WAIT_POLICY=PASSIVE python benchmarks/bench_rl.py                  # full (see docs/envs.md)
    OMP_WAIT_POLICY=PASSIVE python benchmarks/bench_rl.py --quick          # ~1 min smoke run
    OMP_WAIT_POLICY=PASSIVE python benchmarks/bench_rl.py --report-only    # tables from files
    ... --reference FILE   # add the RH-DDP rows of a bench_envs.py output (.json or .md)

Writes ``--table`` (markdown) and ``--figure`` (learning curves: mean over seeds of the
evaluation's mean return, min-max band over seeds).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import re
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import stable_baselines3
import torch
from gymnasium.wrappers import RescaleAction
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize
from tqdm.auto import tqdm

import rhddp.envs  # noqa: F401  (registers rhddp/Swimmer-v0)
from rhddp.envs import ENV_ID

REPO = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("bench_envs", REPO / "benchmarks" / "bench_envs.py")
bench_envs = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("bench_envs", bench_envs)  # its dataclass looks its module up
_spec.loader.exec_module(bench_envs)

ALGOS: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC}
NORMALIZE = {"ppo": True, "sac": False}  # VecNormalize (module docstring)
# Environment steps per run. PPO's is a whole number of its 2048-step rollouts, so that
# SB3 stops exactly there; on this project's 2-core machine the two cost about the same.
BUDGET = {"ppo": 50 * 2048, "sac": 15_000}
QUICK_BUDGET = {"ppo": 2048, "sac": 300}
SEED = bench_envs.SEED


def make_env(n_links: int) -> gym.Env:
    """The default task with actions rescaled to ``[-1, 1]`` (float32 bounds, exact)."""
    env = gym.make(ENV_ID, n_links=n_links)
    one = np.ones(env.action_space.shape, dtype=np.float32)
    return RescaleAction(env, -one, one)


def max_torque(n_links: int) -> float:
    env = gym.make(ENV_ID, n_links=n_links)
    limit = float(env.unwrapped.task.config.max_torque)
    env.close()
    return limit


def build(algo: str, n_links: int, seed: int, **kwargs) -> BaseAlgorithm:
    """An SB3 model on one seeded env (``VecNormalize`` for PPO); ``kwargs`` override SB3's
    defaults (the smoke test's small rollouts only)."""
    venv = make_vec_env(lambda: make_env(n_links), n_envs=1, seed=seed)
    if NORMALIZE[algo]:
        venv = VecNormalize(venv)
    return ALGOS[algo]("MlpPolicy", venv, seed=seed, device="cpu", verbose=0, **kwargs)


def policy(model: BaseAlgorithm, limit: float):
    """``obs (E, nz) float64 -> torques (E, m) float64`` for ``bench_envs.evaluate``: the
    deterministic action, observations normalized as in training, ``[-1, 1]`` scaled back
    to ``±limit`` (``RescaleAction``'s map for a symmetric box)."""
    norm = model.get_vec_normalize_env()

    def act(obs: np.ndarray) -> np.ndarray:
        o = obs.astype(np.float32)
        if norm is not None:
            o = norm.normalize_obs(o)
        a, _ = model.predict(o, deterministic=True)
        return limit * np.asarray(a, dtype=np.float64)
    return act


def evaluate(model: BaseAlgorithm, n_links: int, episodes: int, name: str):
    """``bench_envs.evaluate`` on the reference episodes: a ``bench_envs.Score``."""
    return bench_envs.evaluate(policy(model, max_torque(n_links)), n_links, episodes, name)


class Curve(BaseCallback):
    """Progress bar over the budget and the evaluation every ``every`` env steps."""

    def __init__(self, total: int, every: int, measure, desc: str):
        super().__init__()
        self.total, self.every, self.measure, self.desc = total, every, measure, desc
        self.points: list[dict] = []
        self.eval_seconds = 0.0

    def record(self):
        """Evaluate now, keep the point, return the ``bench_envs.Score``."""
        t0 = time.perf_counter()
        s = self.measure()
        self.eval_seconds += time.perf_counter() - t0
        self.points.append({"steps": int(self.num_timesteps),
                            "return_mean": float(s.returns.mean()),
                            "success_rate": float(s.success.mean()),
                            "divergence_rate": float(s.diverged.mean())})
        return s

    def _on_training_start(self) -> None:
        self.bar = tqdm(total=self.total, desc=self.desc, disable=None, leave=False,
                        mininterval=1.0)
        self.record()

    def _on_step(self) -> bool:
        self.bar.update(self.training_env.num_envs)
        # the last point is the final policy, after the last update (run_one)
        if self.num_timesteps % self.every == 0 and self.num_timesteps < self.total:
            self.record()
        return True

    def _on_training_end(self) -> None:
        self.bar.close()


def run_one(algo: str, n_links: int, seed: int, budget: int, points: int, episodes: int,
            out: Path) -> dict:
    """Train one (algorithm, links, seed), evaluate along the way, write its json."""
    if budget % points:
        raise ValueError(f"budget {budget} is not a multiple of --curve-points {points}")
    model = build(algo, n_links, seed)
    cb = Curve(budget, budget // points,
               lambda: evaluate(model, n_links, episodes, algo), f"{algo} d={n_links} s={seed}")
    t0 = time.perf_counter()
    model.learn(budget, callback=cb)
    if model.num_timesteps != budget:
        raise RuntimeError(f"{algo} ran {model.num_timesteps} steps, asked {budget}")
    final = cb.record()
    wall = time.perf_counter() - t0
    stem = out / f"{algo}_d{n_links}_s{seed}"
    model.save(stem.with_suffix(".zip"))
    if model.get_vec_normalize_env() is not None:
        model.get_vec_normalize_env().save(str(stem) + "_vecnormalize.pkl")
    res = {"algo": algo, "n_links": n_links, "seed": seed, "budget": budget,
           "episodes": episodes, "eval_seed": SEED, "num_timesteps": int(model.num_timesteps),
           "train_seconds": wall - cb.eval_seconds, "eval_seconds": cb.eval_seconds,
           "curve": cb.points, "returns": final.returns.tolist(),
           "success": final.success.tolist(), "diverged": final.diverged.tolist(),
           "normalize": NORMALIZE[algo], "sb3": stable_baselines3.__version__,
           "torch_threads": torch.get_num_threads()}
    tmp = stem.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(res))
    tmp.replace(stem.with_suffix(".json"))  # a killed run leaves no half-written result
    return res


def load(out: Path, algo: str, n_links: int, seed: int, budget: int, episodes: int):
    f = out / f"{algo}_d{n_links}_s{seed}.json"
    if not f.exists():
        return None
    r = json.loads(f.read_text())
    same = (r["budget"], r["episodes"], r["eval_seed"]) == (budget, episodes, SEED)
    return r if same else None


# ---------------------------------------------------------------------- reference rows
_ROW = re.compile(r"^\| (\d+) \| (RH-DDP library|online RH-DDP) \| (\d+) \| (-?[\d.]+) ± "
                  r"([\d.]+) \| (\d+) % \| (\d+) % \| (.*) \|$")


def reference_rows(path: Path, links: list[int]) -> list[dict]:
    """The RH-DDP library and online RH-DDP rows of a ``bench_envs.py`` output: its
    ``--out x.json`` file, or markdown with its table rows (its ``--out x.md``, or
    docs/envs.md); the first row per (links, policy)."""
    if path.suffix == ".json":
        rows = [r for r in json.loads(path.read_text())["scores"]
                if r["policy"] in ("RH-DDP library", "online RH-DDP")]
    else:
        rows = []
        for line in path.read_text().splitlines():
            m = _ROW.match(line.strip())
            if m:
                rows.append({"n_links": int(m[1]), "policy": m[2], "episodes": int(m[3]),
                             "return_mean": float(m[4]), "return_std": float(m[5]),
                             "success_rate": int(m[6]) / 100, "divergence_rate": int(m[7]) / 100,
                             "note": m[8].strip()})
    seen, out = set(), []
    for r in rows:
        key = (r["n_links"], r["policy"])
        if r["n_links"] in links and key not in seen:
            seen.add(key)
            out.append(r)
    return out


def source(path: Path) -> str:
    """``path`` and, where git has it unchanged, its last commit (the reference rows may be
    re-measured later)."""
    try:
        git = ["git", "-C", str(REPO)]
        changed = subprocess.run(git + ["status", "--porcelain", "--", str(path)],
                                 capture_output=True, text=True, check=True).stdout.strip()
        commit = subprocess.run(git + ["log", "-1", "--format=%h %cs", "--", str(path)],
                                capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return str(path)
    if commit and not changed:
        return f"{path} at {commit}"
    return f"{path} (uncommitted, {time.strftime('%Y-%m-%d')})"


# ---------------------------------------------------------------------- output
def pooled_row(algo: str, n_links: int, runs: list[dict], seeds: list[int]) -> dict:
    R = np.concatenate([r["returns"] for r in runs])
    seed_means = [float(np.mean(r["returns"])) for r in runs]
    train = [r["train_seconds"] for r in runs]
    done = f"{len(runs)} of {len(seeds)} seeds" if len(runs) < len(seeds) else ""
    spread = f" (std {np.std(seed_means, ddof=1):.0f})" if len(runs) > 1 else ""
    note = (f"{runs[0]['budget']:,} steps/seed; seed means "
            + ", ".join(f"{m:.0f}" for m in seed_means) + spread
            + f"; training {np.median(train):.0f} s/seed (median)"
            + (f"; PARTIAL: {done}" if done else ""))
    return {"policy": f"SB3 {algo.upper()}", "n_links": n_links, "episodes": len(R),
            "return_mean": float(R.mean()), "return_std": float(R.std(ddof=1)),
            "success_rate": float(np.mean(np.concatenate([r["success"] for r in runs]))),
            "divergence_rate": float(np.mean(np.concatenate([r["diverged"] for r in runs]))),
            "note": note}


def table(rows: list[dict], header: str) -> str:
    lines = [header, "", "| links | policy | episodes | return (mean ± std) | success | diverged "
             "| notes |", "|---:|---|---:|---:|---:|---:|---|"]
    lines += [bench_envs.fmt_row(r) for r in rows]
    return "\n".join(lines) + "\n"


def figure(runs: dict, links: list[int], baselines: list[dict], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(links), figsize=(5.2 * len(links), 3.8), squeeze=False)
    styles = {"zero": ("0.5", ":"), "random": ("0.7", "-."), "RH-DDP library": ("C2", "--"),
              "online RH-DDP": ("C3", "--")}
    for ax, d in zip(axes[0], links, strict=True):
        for k, algo in enumerate(ALGOS):
            rs = runs.get((algo, d), [])
            if not rs:
                continue
            steps = np.array([p["steps"] for p in rs[0]["curve"]])
            Y = np.array([[p["return_mean"] for p in r["curve"]] for r in rs])
            ax.plot(steps, Y.mean(0), color=f"C{k}", label=f"SB3 {algo.upper()}, mean of "
                    f"{len(rs)} seed" + "s" * (len(rs) > 1))
            ax.fill_between(steps, Y.min(0), Y.max(0), color=f"C{k}", alpha=0.2)
        for b in baselines:
            if b["n_links"] == d and b["policy"] in styles:
                c, ls = styles[b["policy"]]
                ax.axhline(b["return_mean"], color=c, ls=ls, lw=1, label=b["policy"])
        ax.set_title(f"{d} links (band: min-max over seeds)")
        ax.set_xlabel("environment steps")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel(f"mean return, {baselines[0]['episodes'] if baselines else ''} "
                          "evaluation episodes")
    for ax in axes[0]:
        ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="1 seed, 8 episodes, tiny budgets: a smoke run (~1 min)")
    ap.add_argument("--links", type=int, nargs="+", default=[3, 5])
    ap.add_argument("--seeds", type=int, nargs="+", default=None)
    ap.add_argument("--algos", nargs="+", default=list(ALGOS), choices=list(ALGOS))
    ap.add_argument("--episodes", type=int, default=None, help="evaluation episodes (64)")
    ap.add_argument("--curve-points", type=int, default=None,
                    help="evaluations along the budget (10; it must divide the budget)")
    ap.add_argument("--out", type=Path, default=None, help="per-run results (outputs/bench_rl)")
    ap.add_argument("--table", type=Path, default=None, help="markdown table")
    ap.add_argument("--figure", type=Path, default=None, help="learning curves (.png)")
    ap.add_argument("--reference", type=Path, default=None,
                    help="a bench_envs.py output (.json/.md) whose RH-DDP rows join the table")
    ap.add_argument("--report-only", action="store_true",
                    help="train nothing: tables and figure from the finished runs")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    q = args.quick
    budget = QUICK_BUDGET if q else BUDGET
    seeds = args.seeds or ([0] if q else [0, 1, 2])
    episodes = args.episodes or (8 if q else 64)
    points = args.curve_points or (4 if q else 10)
    out = args.out or REPO / "outputs" / ("bench_rl_quick" if q else "bench_rl")
    tab = args.table or (out / "rl_scores.md" if q else REPO / "docs/results/rl_scores.md")
    fig = args.figure or (out / "rl_learning_curves.png" if q
                          else REPO / "docs/figures/rl_learning_curves.png")
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(args.threads)

    runs: dict[tuple[str, int], list[dict]] = {}
    t_start = time.perf_counter()
    for seed in seeds:  # seed by seed: a partial run covers every cell
        for d in args.links:
            for algo in args.algos:
                r = load(out, algo, d, seed, budget[algo], episodes)
                if r is None and not args.report_only:
                    r = run_one(algo, d, seed, budget[algo], points, episodes, out)
                    print(f"  {algo} d={d} seed={seed}: return {np.mean(r['returns']):.1f}, "
                          f"success {100 * np.mean(r['success']):.0f} %, training "
                          f"{r['train_seconds']:.0f} s ({r['budget'] / r['train_seconds']:.0f} "
                          f"steps/s)", flush=True)
                if r is not None:
                    runs.setdefault((algo, d), []).append(r)
    wall = time.perf_counter() - t_start

    rows, baselines = [], []
    refs = reference_rows(args.reference, args.links) if args.reference else []
    src = source(args.reference) if args.reference else ""
    for d in args.links:
        m, E = d - 1, episodes
        base = [bench_envs.evaluate(bench_envs.zero_policy(m), d, E, "zero").row(),
                bench_envs.evaluate(bench_envs.random_policy(max_torque(d), m), d, E,
                                    "random").row()]
        ref = [dict(r, note=f"from {src}" + (f"; {r['note']}" if r["note"] else ""))
               for r in refs if r["n_links"] == d]
        rl = [pooled_row(a, d, runs[(a, d)], seeds) for a in args.algos if (a, d) in runs]
        rows += base + ref + rl
        baselines += base + ref
    cmd = "python benchmarks/bench_rl.py " + " ".join(sys.argv[1:] if argv is None else argv)
    total = sum(r["train_seconds"] + r["eval_seconds"] for rs in runs.values() for r in rs)
    header = (f"## rhddp/Swimmer-v0: SB3 PPO and SAC\n\n`OMP_WAIT_POLICY=PASSIVE {cmd.strip()}` "
              f"(stable-baselines3 {stable_baselines3.__version__}, torch threads "
              f"{args.threads}; budget per seed: "
              + ", ".join(f"{a.upper()} {budget[a]:,} env steps" for a in args.algos)
              + f"; seeds {seeds}; {episodes} evaluation episodes, env seeds {SEED} + i, the same "
              f"for every row; RL rows pool the seeds' episodes; training and evaluation of the "
              f"runs: {total / 60:.0f} min in all)")
    text = table(rows, header)
    tab.parent.mkdir(parents=True, exist_ok=True)
    tab.write_text(text)
    figure(runs, args.links, baselines, fig)
    print()
    print(text)
    print(f"wrote {tab} and {fig} ({wall:.0f} s this call)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
