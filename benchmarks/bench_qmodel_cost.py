"""The paper's case for collocation (§2.2), first measurement: the cost of one backward model
(the Q-model's build and one backward sweep, the work of one DDP iteration without its line
search) and the iterations to the tolerance, for collocation, full DDP with the compiled
second-order terms (``second_order=True``, :class:`~rhddp.ddp.problem.SecondOrderTerms`) and
Gauss–Newton (``second_order=False``).

Problem: ``bench_ddp.py``'s (a straight swimmer at rest, the target 5 m from its nose at angle
2, N = 40, from zero controls), in absolute or internal coordinates. Times are thread CPU
seconds (the machine is shared), medians of ``--repeats``; "steps" is the time in units of the
compiled kernel's single-thread step of the same link count, measured in the same run (an
RK4-step equivalent that does not depend on the machine's speed), and the 10-link step
throughput is printed beside them.

    OMP_WAIT_POLICY=PASSIVE .venv/bin/python benchmarks/bench_qmodel_cost.py
        [--links 3 5 10] [--coordinates internal] [--repeats 5] [--solve]
        [--torch-links 3] [--out FILE]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import time

os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")

import torch  # noqa: E402
from _common import median_time, report, set_threads, step_times  # noqa: E402
from bench_ddp import N, make  # noqa: E402

from rhddp.ddp import DDPSettings, solve  # noqa: E402
from rhddp.ddp.backward import backward_sweep  # noqa: E402
from rhddp.ddp.qmodel import build_model, final_value, model_context  # noqa: E402
from rhddp.swimmer import Swimmer, SwimmerTask  # noqa: E402

DT = torch.float64
MODELS = (("collocation", DDPSettings(q_model="collocation")),
          ("full DDP (compiled)", DDPSettings(q_model="derivatives", second_order=True)),
          ("Gauss–Newton", DDPSettings(q_model="derivatives")))


def problem(d: int, coordinates: str):
    """bench_ddp.py's problem (:func:`bench_ddp.make`, B = 1) in ``coordinates``: task, start
    state, zero controls."""
    sw, task, x0, U0 = make(d, 1)
    task = SwimmerTask(sw, task.target, coordinates=coordinates)
    return task, task.initial_state(x0), U0


def thread_time(fn, repeats: int) -> float:
    """Median thread CPU seconds of ``repeats`` calls after one untimed call."""
    return median_time(fn, repeats, clock=time.thread_time)


def step_seconds(sw: Swimmer, internal: bool, repeats: int) -> float:
    """Thread seconds of one compiled step (blocked, one thread) per sample: the median of
    :func:`_common.step_times`."""
    return statistics.median(step_times(sw, internal, repeats))


def backward_model_seconds(task: SwimmerTask, X: torch.Tensor, U: torch.Tensor,
                           st: DDPSettings, repeats: int) -> float:
    """Thread seconds of the Q-model's build at ``(X, U)`` and one backward sweep (mu = 0)."""
    n, m = task.state_dim, task.action_dim
    context = model_context(n, m, st, DT, X.device)
    mu = torch.zeros(X.shape[0], dtype=DT)

    def one():
        model = build_model(task, X, U, st, context)
        return backward_sweep(model, final_value(task, X[:, -1]), mu, n)

    return thread_time(one, repeats)


def cost_table(links, coordinates: str, repeats: int) -> list[str]:
    """One backward model (build + one sweep at mu = 0) at the converged collocation nominal."""
    lines = [f"One backward model (build + one sweep, mu = 0) at the converged nominal, N = {N}, "
             f"{coordinates} coordinates, one thread: thread ms (kernel steps).", "",
             "| links | step (µs) | " + " | ".join(name for name, _ in MODELS) + " |",
             "|---|---|" + "---|" * len(MODELS)]
    for d in links:
        task, z0, U0 = problem(d, coordinates)
        nominal = solve(task, z0, U0, DDPSettings(q_model="collocation", max_iterations=100))
        X, U = nominal.X, nominal.U
        t_step = step_seconds(task.swimmer, coordinates == "internal", repeats)
        cells = []
        for _, st in MODELS:
            t = backward_model_seconds(task, X, U, st, repeats)
            cells.append(f"{t * 1e3:.2f} ({t / t_step:,.0f})")
        lines.append(f"| {d} | {t_step * 1e6:.3f} | " + " | ".join(cells) + " |")
        print(lines[-1], flush=True)
    return lines


class WithoutCompiledSecondOrder:
    """The task without its second-order hooks: full DDP's torch ``F_zz`` (forward over
    forward, ``DerivativeModel``'s fallback), the model ``second_order=True`` had before."""

    def __init__(self, task: SwimmerTask):
        self.task = task
        self.state_dim, self.action_dim = task.state_dim, task.action_dim
        for name in ("step", "reward", "final_reward", "step_jacobians", "reward_derivatives",
                     "final_reward_derivatives", "open_loop_rollout", "policy_rollout"):
            setattr(self, name, getattr(task, name))


def torch_rows(links, coordinates: str) -> list[str]:
    """Full DDP with torch's ``F_zz`` on the same problems (slow: only small link counts)."""
    lines = ["", f"The same solves, full DDP with torch's F_zz ({coordinates} coordinates):", "",
             "| links | full DDP (torch F_zz) |", "|---|---|"]
    for d in links:
        task, z0, U0 = problem(d, coordinates)
        st = DDPSettings(q_model="derivatives", second_order=True, max_iterations=200)
        t = time.thread_time()
        r = solve(WithoutCompiledSecondOrder(task), z0, U0, st)
        t = time.thread_time() - t
        lines.append(f"| {d} | {int(r.iterations[0])}, {float(r.total_reward[0]):.4f}, {t:.2f} s |")
        print(lines[-1], flush=True)
    return lines


def solve_table(links, coordinates: str) -> list[str]:
    """Iterations, objective and thread time to the solver's default tolerance, same start."""
    lines = [f"bench_ddp.py's problem ({coordinates} coordinates, from zero controls, at most 200 "
             "iterations): iterations, J, thread seconds.", "",
             "| links | " + " | ".join(name for name, _ in MODELS) + " |",
             "|---|" + "---|" * len(MODELS)]
    for d in links:
        cells = []
        for _, model in MODELS:
            task, z0, U0 = problem(d, coordinates)
            solve(task, z0, U0, dataclasses.replace(model, max_iterations=1))  # compilation
            t = time.thread_time()
            r = solve(task, z0, U0, dataclasses.replace(model, max_iterations=200))
            t = time.thread_time() - t
            tag = "" if r.status[0].name == "CONVERGED" else f" ({r.status[0].name.lower()})"
            cells.append(f"{int(r.iterations[0])}{tag}, {float(r.total_reward[0]):.4f}, {t:.2f} s")
        lines.append(f"| {d} | " + " | ".join(cells) + " |")
        print(lines[-1], flush=True)
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--links", type=int, nargs="+", default=[3, 5, 10])
    ap.add_argument("--coordinates", default="internal", choices=("absolute", "internal"))
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--solve", action="store_true", help="also the solves to the tolerance")
    ap.add_argument("--torch-links", type=int, nargs="*", default=[],
                    help="with --solve: also full DDP with torch's F_zz at these link counts")
    ap.add_argument("--out", default=None, help="write the tables here (markdown)")
    args = ap.parse_args()
    set_threads(1)
    sw10 = Swimmer(10)
    rate = 1.0 / step_seconds(sw10, False, args.repeats)
    head = [f"Kernel throughput (this run): 10-link RK4 step {rate:.3g} steps/s, one thread.", ""]
    print(head[0], flush=True)
    sections = [head, cost_table(args.links, args.coordinates, args.repeats)]
    if args.solve:
        sections.append(solve_table(args.links, args.coordinates)
                        + (torch_rows(args.torch_links, args.coordinates)
                           if args.torch_links else []))
    report(sections, 1, args.out)


if __name__ == "__main__":
    main()
