"""The time of one receding-horizon step: warm start + DDP sweeps from the plant's current
state, for one swimmer (B = 1), N = 40.

Mean, median and 95th percentile over a run swimming to a target 5 m away, after the cold
first solve, for each link count and Q-model; compared with the control period dt = 0.05 s
and with a baseline in the same run: no cross-step model reuse, the torch backward sweep, and
the solver's generic torch loops for the line search and the collocation cloud instead of the
swimmer task's compiled hooks (``policy_rollout``, ``cloud_samples``). Rows capped at fewer
warm iterations (``--warm-iterations 10 2``) compare each applied torque with a re-solve from
the same state and warm start run to the tolerance (not timed).

    python benchmarks/bench_receding.py [--links 3 5 10] [--steps 100] [--threads 1]
        [--warm-iterations 10 2] [--q-models collocation] [--no-baseline] [--out FILE]
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import statistics
import time
from unittest import mock

from _common import CONVERGED, report, set_threads

from rhddp import MPCController, RecedingSettings
from rhddp.ddp import ModelCache, solve
from rhddp.ddp.qmodel import CollocationModel
from rhddp.settings import default_ddp
from rhddp.swimmer import Swimmer, SwimmerTask, apply_limits, base_task, to_internal


def _decline(*args, **kwargs) -> None:
    """A compiled hook's stand-in that declines (the solver's protocols: None declines)."""
    return None


class _NoReuse(ModelCache):
    """Baseline: every re-solve builds its first model in full."""

    def shifted_model(self, *args, **kwargs):
        return None


def rh_step_times(d: int, steps: int, q_model: str, fast: bool = True,
                  warm: int = CONVERGED
                  ) -> tuple[list[float], list[int], float, list[float]]:
    """``fast=False``: the baseline without the cross-step model reuse (ModelCache), without
    the compiled collocation backward sweep (the torch sweep instead) and without the task's
    compiled line-search and cloud hooks. ``warm``: most DDP iterations per re-solve.
    Returns step times, sweeps, the cold solve's time and the applied torques (T, m)."""
    sw = Swimmer(d)
    st = RecedingSettings(ddp=dataclasses.replace(default_ddp(), q_model=q_model),
                          warm_iterations=warm)
    x, tg = base_task(sw)
    mpc = MPCController(sw, st)
    with contextlib.ExitStack() as stack:
        if not fast:
            mpc.cache = _NoReuse()
            # a hook that returns None declines: the solver runs its torch path instead
            stack.enter_context(mock.patch.object(CollocationModel, "fused_sweep", _decline))
            for hook in ("policy_rollout", "cloud_samples"):
                stack.enter_context(mock.patch.object(SwimmerTask, hook, _decline))
        return _run(sw, mpc, x, tg, steps)


def _run(sw, mpc, x, tg, steps):
    """Times of ``steps`` warm control steps after a cold one. With capped re-solves
    (``warm_iterations < 10``) each step's torque is also compared with a re-solve converged
    to the tolerance from the same state and warm start (not timed)."""
    times, sweeps, gaps = [], [], []
    t0 = time.perf_counter()
    mpc(to_internal(sw, x, tg))  # cold start, not counted
    cold = time.perf_counter() - t0
    st = mpc.settings
    converged = dataclasses.replace(st.ddp, max_iterations=CONVERGED)
    for _ in range(steps):
        z = to_internal(sw, x, tg)
        U_warm = mpc.U.clone()
        t0 = time.perf_counter()
        u = mpc(z).u
        times.append(time.perf_counter() - t0)
        sweeps.append(int(mpc.last_sweeps[0]))
        if st.warm_iterations < CONVERGED:
            ref = solve(mpc.task, z, U_warm, converged)
            u_ref = apply_limits(ref.U[:, 0], z, mpc.limits, sw.n_links)  # as mpc(z) applies
            gaps.append(float((u - u_ref).abs().max()))
        x = sw.step(x, u)
    return times, sweeps, cold, gaps


def step_table(args: argparse.Namespace) -> list[str]:
    """The table lines: one row per link count, Q-model and variant."""
    lines = ["| links | Q-model | variant | cold solve (s) | mean (ms) | median (ms) | p95 (ms) | "
             "sweeps median | sweeps ≤ 2 | median / baseline | torque vs converged: median / max |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    first = args.warm_iterations[0]
    for d in args.links:
        for qm in args.q_models:
            base = None
            runs = [(False, first)] if args.baseline else []
            runs += [(True, w) for w in args.warm_iterations]
            for fast, warm in runs:
                ts, sw, cold, gaps = rh_step_times(d, args.steps, qm, fast, warm)
                ts_ms = sorted(1e3 * t for t in ts)
                p95 = ts_ms[int(0.95 * (len(ts_ms) - 1))]
                frac = sum(s <= 2 for s in sw) / len(sw)
                med = statistics.median(ts_ms)
                base = med if not fast else base
                ratio = f"{med / base:.2f}" if base is not None else "-"
                variant = "baseline" if not fast else (
                    "rhddp" if warm == CONVERGED else f"rhddp, ≤ {warm} sweeps")
                du = (f"{statistics.median(gaps):.1e} / {max(gaps):.1e}" if gaps else "-")
                lines.append(f"| {d} | {qm} | {variant} | {cold:.2f} | "
                             f"{statistics.mean(ts_ms):.1f} | {med:.1f} | {p95:.1f} | "
                             f"{statistics.median(sw):.0f} | {frac:.0%} | {ratio} | {du} |")
                print(lines[-1], flush=True)
    lines += ["", "torque vs converged: per step, the largest |u − u*| of the applied torques "
              "against a re-solve from the same state and warm start run to the tolerance "
              "(≤ 10 iterations); only for capped re-solves (≤ 2 sweeps)."]
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--links", type=int, nargs="+", default=[3, 5, 10])
    ap.add_argument("--steps", type=int, default=100, help="warm steps timed per row")
    ap.add_argument("--q-models", nargs="+", default=["collocation", "derivatives"])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--warm-iterations", type=int, nargs="+", default=[CONVERGED],
                    help="most DDP iterations per warm re-solve (one row each; the default "
                         "10 lets re-solves converge to the tolerance, 2 bounds a step's "
                         "time); the baseline uses the first")
    ap.add_argument("--baseline", action=argparse.BooleanOptionalAction, default=True,
                    help="also time the baseline in the same run")
    ap.add_argument("--out", default=None, help="write the table here (markdown)")
    args = ap.parse_args()
    set_threads(args.threads)
    report([step_table(args)], args.threads, args.out)


if __name__ == "__main__":
    main()
