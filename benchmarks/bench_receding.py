"""Timing of one receding-horizon step and of the nearest-neighbour controller (issue 4).

1. One RH-DDP step = warm start + DDP sweeps from the plant's current state, for one swimmer
   (B = 1), N = 40: mean, median and 95th percentile over a run swimming to a target 5 m
   away, after the cold first solve. Compared with the control period dt = 0.05 s, and with
   a baseline in the same run: no cross-step model reuse, the torch backward sweep, and the
   solver's generic torch loops for the line search and the collocation cloud instead of the
   swimmer task's compiled hooks (``policy_rollout``, ``cloud_samples``).
2. The library controller for 1024 swimmers against a 10,000-point library (built by
   pooling receding-horizon points), brute force vs KD-tree, per control step.

    python benchmarks/bench_receding.py [--links 3 5 10] [--steps 100] [--threads 1]
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import statistics
import time
from unittest import mock

import torch

from rhddp.controller import LibraryController
from rhddp.coordinates import to_internal
from rhddp.ddp import ModelCache
from rhddp.ddp.qmodel import CollocationModel
from rhddp.library import TrajectoryLibrary
from rhddp.problem import SwimmerTask
from rhddp.receding import MPCController, RecedingSettings, base_task, default_ddp
from rhddp.swimmer import Swimmer


class _NoReuse(ModelCache):
    """Baseline: every re-solve builds its first model in full."""

    def shifted_model(self, *args, **kwargs):
        return None


def rh_step_times(d: int, steps: int, q_model: str, fast: bool = True
                  ) -> tuple[list[float], list[int], float]:
    """``fast=False``: the baseline without the cross-step model reuse (ModelCache), without
    the compiled collocation backward sweep (the torch sweep instead) and without the task's
    compiled line-search and cloud hooks."""
    sw = Swimmer(d)
    st = RecedingSettings(ddp=dataclasses.replace(default_ddp(), q_model=q_model))
    x, tg = base_task(sw)
    mpc = MPCController(sw, st)
    with contextlib.ExitStack() as stack:
        if not fast:
            mpc.cache = _NoReuse()
            stack.enter_context(mock.patch.object(CollocationModel, "fused_sweep", None))
            for hook in ("policy_rollout", "cloud_samples"):
                stack.enter_context(mock.patch.object(SwimmerTask, hook, None))
        return _run(sw, mpc, x, tg, steps)


def _run(sw, mpc, x, tg, steps):
    times, sweeps = [], []
    t0 = time.perf_counter()
    mpc(to_internal(sw, x, tg))  # cold start, not counted
    cold = time.perf_counter() - t0
    for _ in range(steps):
        z = to_internal(sw, x, tg)
        t0 = time.perf_counter()
        u = mpc(z).u
        times.append(time.perf_counter() - t0)
        sweeps.append(int(mpc.last_sweeps[0]))
        x = sw.step(x, u)
    return times, sweeps, cold


def nn_times(points: int, queries: int, d: int, method: str, repeats: int = 20) -> float:
    g = torch.Generator().manual_seed(0)
    nz, m = 2 * d + 3, d - 1
    # trajectory-like clouds: 100 random walks
    walks = torch.randn(100, points // 100, nz, generator=g, dtype=torch.float64) * 0.1
    z = torch.cumsum(walks, 1).reshape(-1, nz)
    lib = TrajectoryLibrary(z=z, u=torch.randn(len(z), m, generator=g, dtype=torch.float64),
                            K=torch.randn(len(z), m, nz, generator=g, dtype=torch.float64),
                            metadata={"n_links": d})
    ctl = LibraryController(lib, method=method)
    q = z[torch.randint(0, len(z), (queries,), generator=g)]
    q = q + 0.05 * torch.randn(queries, nz, generator=g, dtype=torch.float64)
    ctl(q)
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        ctl(q)
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--links", type=int, nargs="+", default=[3, 5, 10])
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--q-models", nargs="+", default=["collocation", "derivatives"])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default=None)
    ap.add_argument("--baseline", action=argparse.BooleanOptionalAction, default=True,
                    help="also time the baseline (no cross-step model reuse, torch backward "
                         "sweep) in the same run")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    try:
        import numba

        numba.set_num_threads(args.threads)
    except ImportError:
        pass
    lines = [f"threads: {args.threads}", "",
             "| links | Q-model | variant | cold solve (s) | mean (ms) | median (ms) | p95 (ms) | "
             "sweeps median | sweeps ≤ 2 | median / baseline |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for d in args.links:
        for qm in args.q_models:
            base = None
            for fast in (False, True) if args.baseline else (True,):
                ts, sw, cold = rh_step_times(d, args.steps, qm, fast)
                ts_ms = sorted(1e3 * t for t in ts)
                p95 = ts_ms[int(0.95 * (len(ts_ms) - 1))]
                frac = sum(s <= 2 for s in sw) / len(sw)
                med = statistics.median(ts_ms)
                base = med if not fast else base
                ratio = f"{med / base:.2f}" if base is not None else "-"
                variant = "rhddp" if fast else "baseline"
                lines.append(f"| {d} | {qm} | {variant} | {cold:.2f} | "
                             f"{statistics.mean(ts_ms):.1f} | {med:.1f} | {p95:.1f} | "
                             f"{statistics.median(sw):.0f} | {frac:.0%} | {ratio} |")
                print(lines[-1], flush=True)
    lines += ["", "| controller | swimmers | library points | median per step (ms) |",
              "|---|---|---|---|"]
    for method in ("kdtree", "brute"):
        t = nn_times(10_000, 1024, 10, method)
        lines.append(f"| nearest neighbour ({method}), 10 links | 1024 | 10,000 | {1e3 * t:.2f} |")
        print(lines[-1], flush=True)
    text = "\n".join(lines)
    print("\n" + text)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(text + "\n")


if __name__ == "__main__":
    main()
