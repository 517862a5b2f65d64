"""Timing of the parts of one receding-horizon step, each against its alternative in the same run.

For a 10-link swimmer in internal coordinates (the receding-horizon base task, N = 40, one
thread), median of ``--repeats`` calls:

1. one blocked internal-coordinate step of a whole collocation cloud (N p = 22,440 states);
2. one collocation Q-model: the task's compiled ``cloud_samples`` hook vs the solver's generic
   path (``problem.step`` / ``problem.reward`` on the materialized cloud);
3. one line search (11 step sizes): the task's compiled ``policy_rollout`` hook vs the
   solver's loop over ``problem.step``;
4. the nearest-neighbour query of 1024 states in a 10,000-point trajectory-like library:
   scipy's cKDTree with sliding-midpoint splits (what ``TrajectoryLibrary`` builds) vs
   median splits (``balanced_tree=True``, scipy's default).

    python benchmarks/bench_components.py [--links 10] [--repeats 15] [--out FILE]
"""

from __future__ import annotations

import argparse
from unittest import mock

import numba
import torch
from _common import median_time, trajectory_library
from scipy.spatial import cKDTree

from rhddp.ddp.forward import line_search, rollout
from rhddp.ddp.qmodel import CollocationCloud, CollocationModel
from rhddp.receding import RecedingSettings, _cold_start, _task
from rhddp.swimmer import Swimmer, SwimmerTask, base_task, to_internal


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--links", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    numba.set_num_threads(1)
    d, r = args.links, args.repeats
    sw = Swimmer(d)
    st = RecedingSettings()
    x, tg = base_task(sw)
    task = _task(sw, st)
    U = _cold_start(sw, 1, st)
    X, _, _ = rollout(task, to_internal(sw, x, tg), U)
    n, m = X.shape[-1], U.shape[-1]
    cloud = CollocationCloud.cached(n, m, scale=st.ddp.collocation_scale,
                                    pattern=st.ddp.collocation_pattern, dtype=torch.float64)
    g = torch.Generator().manual_seed(0)
    k = 0.1 * torch.randn(U.shape, generator=g, dtype=torch.float64)
    K = 0.1 * torch.randn(1, U.shape[1], m, n, generator=g, dtype=torch.float64)
    alphas = torch.logspace(0.0, -3.0, st.ddp.line_search_steps, dtype=torch.float64)
    Xc = (X[:, :-1].unsqueeze(2) + cloud.offsets[:, :n]).reshape(-1, n)
    Uc = (U.unsqueeze(2) + cloud.offsets[:, n:]).reshape(-1, m)

    def generic(hook: str):
        # a hook that returns None declines (the solver's protocols): its torch path runs
        return mock.patch.object(SwimmerTask, hook, lambda *a, **k: None)

    rows = [("internal step of the cloud", f"{len(Xc):,} states",
             median_time(lambda: sw.step_internal(Xc, Uc, check=False), r), None)]
    fused = median_time(lambda: CollocationModel(task, X, U, cloud), r)
    with generic("cloud_samples"):
        plain = median_time(lambda: CollocationModel(task, X, U, cloud), r)
    rows.append(("collocation Q-model", "cloud_samples hook vs generic", fused, plain))
    fused = median_time(lambda: line_search(task, X, U, k, K, alphas), r)
    with generic("policy_rollout"):
        plain = median_time(lambda: line_search(task, X, U, k, K, alphas), r)
    rows.append(("line search", f"{len(alphas)} step sizes: policy_rollout hook vs generic",
                 fused, plain))
    lib, q = trajectory_library(10_000, 1024, d)
    data, qs = (lib.z * lib.scale).numpy(), (q * lib.scale).numpy()
    trees = {b: cKDTree(data, balanced_tree=b) for b in (False, True)}
    t = {b: median_time(lambda b=b: trees[b].query(qs, k=1), r) for b in trees}
    rows.append(("KD-tree query", "1024 × 10,000: sliding midpoint vs median splits",
                 t[False], t[True]))

    lines = [f"{d} links, N = {X.shape[1] - 1}, one thread, median of {r}", "",
             "| part | what | ms | alternative (ms) | alternative / ms |", "|---|---|---|---|---|"]
    for name, what, a, b in rows:
        alt = "-" if b is None else f"{1e3 * b:.2f}"
        ratio = "-" if b is None else f"{b / a:.2f}"
        lines.append(f"| {name} | {what} | {1e3 * a:.2f} | {alt} | {ratio} |")
    text = "\n".join(lines)
    print(text)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(text + "\n")


if __name__ == "__main__":
    main()
