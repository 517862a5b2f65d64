"""Where a warm receding-horizon re-solve's CPU time goes, part by part: the self thread time
per step of the compiled kernels, the task's torch work and the solver's rules (each part
without the timed parts it calls), over ``--steps`` warm steps (default 40) after
``--warmup`` (default 15) of the base task's episode (a straight 10-link swimmer, target 5 m
ahead; converged re-solves, the receding defaults).

    python benchmarks/bench_receding_breakdown.py [--links 10] [--warmup 15] [--steps 40]
        [--threads 1] [--out FILE]
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import time
from unittest import mock

from _common import report, set_threads

from rhddp import MPCController, RecedingSettings
from rhddp.swimmer import Swimmer, base_task, to_internal

#: What is timed: (owner, attribute, label); the compiled kernels first.
_TIMED = (
    ("rhddp.swimmer.kernel:Kernel", "cloud_residuals", "kernel: collocation clouds"),
    ("rhddp.ddp.backward_kernel", "collocation_sweep", "kernel: backward sweeps"),
    ("rhddp.swimmer.kernel:Kernel", "policy_rollout", "kernel: line-search rollouts"),
    ("rhddp.swimmer.kernel:Kernel", "step", "kernel: single steps"),
    ("rhddp.swimmer.kernel:Kernel", "rollout", "kernel: the initial rollout"),
    ("rhddp.swimmer.task:SwimmerTask", "cloud_samples", "task: cloud rewards (torch)"),
    ("rhddp.ddp.solver", "initial_iterate", "solver: initial rollout"),
    ("rhddp.ddp.solver", "build_or_reuse_model", "solver: rule 1 (model)"),
    ("rhddp.ddp.qmodel:CollocationModel", "__init__", "solver: rule 1 (model)"),
    ("rhddp.ddp.cache:ModelCache", "shifted_model", "solver: rule 1 (model)"),
    ("rhddp.ddp.solver", "regularized_sweep", "solver: rule 2 (sweep)"),
    ("rhddp.ddp.qmodel:CollocationModel", "fused_sweep", "solver: rule 2 (sweep)"),
    ("rhddp.ddp.qmodel", "final_value", "solver: rule 2 (sweep)"),
    ("rhddp.ddp.backward", "_finish", "solver: rule 2 (sweep)"),
    ("rhddp.ddp.solver", "converged", "solver: rule 3 (convergence)"),
    ("rhddp.ddp.solver", "try_steps", "solver: rule 5 (line search)"),
    ("rhddp.ddp.solver", "accept_or_reject", "solver: rule 5 (line search)"),
    ("rhddp.ddp.solver", "solve", "solver: the loop itself"),
)


#: The modules that call ``solve`` for a receding-horizon step (their imported reference is
#: pointed at the timed one).
RECEDING_MODULES = ("rhddp.receding", "rhddp.mpc")


def breakdown(d: int, warmup: int, steps: int) -> list[str]:
    """Self CPU time per warm step (thread time, ms) of the parts of a converged re-solve
    (:data:`_TIMED`, each part without the timed parts it calls), over ``steps`` warm steps
    after ``warmup`` of the base task's episode. The parts are wrapped for the measurement
    (a few µs per call of wrapping)."""
    import importlib
    import importlib.util

    self_time: dict[str, float] = {}
    stack: list[float] = []

    def timed(f, label):
        def g(*a, **k):
            t0 = time.thread_time()
            stack.append(0.0)
            try:
                return f(*a, **k)
            finally:
                dt, inner = time.thread_time() - t0, stack.pop()
                self_time[label] = self_time.get(label, 0.0) + dt - inner
                if stack:
                    stack[-1] += dt
        return g

    with contextlib.ExitStack() as es:
        for where, name, label in _TIMED:
            mod, _, cls = where.partition(":")
            owner = importlib.import_module(mod)
            owner = getattr(owner, cls) if cls else owner
            es.enter_context(mock.patch.object(owner, name, timed(getattr(owner, name), label)))
        # the solver's and the receding modules' own references to the wrapped functions
        import rhddp.ddp.backward as backward
        import rhddp.ddp.solver as solver
        es.enter_context(mock.patch.object(solver, "final_value",
                                           importlib.import_module("rhddp.ddp.qmodel").final_value))
        for name in RECEDING_MODULES:
            if importlib.util.find_spec(name) is None:
                continue
            caller = importlib.import_module(name)
            if hasattr(caller, "solve"):
                es.enter_context(mock.patch.object(caller, "solve", solver.solve))
        es.enter_context(mock.patch.dict(backward.backward_sweep.__globals__,
                                         {"_finish": backward._finish}))
        sw = Swimmer(d)
        mpc = MPCController(sw, RecedingSettings())
        x, tg = base_task(sw)
        mpc(to_internal(sw, x, tg))
        for _ in range(warmup):
            x = sw.step(x, mpc(to_internal(sw, x, tg)).u)
        self_time.clear()
        total, sweeps = 0.0, []
        for _ in range(steps):
            z = to_internal(sw, x, tg)
            t0 = time.thread_time()
            u = mpc(z).u
            total += time.thread_time() - t0
            sweeps.append(int(mpc.last_sweeps[0]))
            x = sw.step(x, u)
    lines = [f"Where a warm {d}-link re-solve's time goes: CPU (thread) time per step over steps "
             f"{warmup + 1}–{warmup + steps} of the base task (sweeps: median "
             f"{statistics.median(sweeps):.0f}, most {max(sweeps)}); {1e3 * total / steps:.1f} ms "
             "per step in all.", "", "| part | ms per step | share |", "|---|---:|---:|"]
    for label, t in sorted(self_time.items(), key=lambda kv: -kv[1]):
        lines.append(f"| {label} | {1e3 * t / steps:.2f} | {t / total:.0%} |")
    rest = total - sum(self_time.values())
    lines.append(f"| the controller and the rest | {1e3 * rest / steps:.2f} | {rest / total:.0%} |")
    for line in lines:
        print(line, flush=True)
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--links", type=int, default=10)
    ap.add_argument("--warmup", type=int, default=15, help="warm steps before the timed ones")
    ap.add_argument("--steps", type=int, default=40, help="warm steps timed")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default=None, help="write the table here (markdown)")
    args = ap.parse_args()
    set_threads(args.threads)
    report([breakdown(args.links, args.warmup, args.steps)], args.threads, args.out)


if __name__ == "__main__":
    main()
