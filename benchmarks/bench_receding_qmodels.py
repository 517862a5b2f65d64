"""The paper's case for collocation (§2.2) on receding-horizon episodes: collocation, full DDP
with the compiled second-order terms (``second_order=True``) and Gauss–Newton
(``second_order=False``) as the Q-model of ``rhddp.receding_horizon``, the receding defaults
otherwise (N = 40, warm tolerance 1e-8, at most 10 iterations per warm re-solve), one swimmer
from the base task's start (straight, at rest, the target 5 m ahead).

Per warm step (the cold first solve excluded): the thread CPU time of the step's ``solve``
call (median and p95 over the steps of all repeats; the spread of the repeats' medians),
the same in RK4-step equivalents (the compiled kernel's single-thread internal-coordinate
step of the same link count, measured in the same run, so that the figure does not depend on
the machine's speed), the time in the Q-models alone (every model build, and full DDP's
second-order terms, which its compiled sweep computes at each sweep's ``V'_x``: that column
holds the whole second-order sweep, its Riccati recursion included), DDP iterations and
backward sweeps per step (regularization repeats included; Gauss–Newton's compiled sweep
repeats inside one call and counts once), the warm re-solves that stopped without converging,
and whether the models' trajectories agree: final distance, total reward of the executed
trajectory, and the largest torque difference from collocation's. The 10-link kernel
throughput is printed beside them.

    OMP_WAIT_POLICY=PASSIVE .venv/bin/python benchmarks/bench_receding_qmodels.py
        [--links 3 5 10] [--steps 150] [--repeats 3] [--out FILE]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import sys
import time

os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")

from _common import percentile, report, set_threads  # noqa: E402
from bench_deadline import _count_work  # noqa: E402
from bench_qmodel_cost import MODELS, step_seconds  # noqa: E402

import rhddp.receding as receding  # noqa: E402
from rhddp import RecedingSettings, receding_horizon  # noqa: E402
from rhddp.ddp import DDPStatus  # noqa: E402
from rhddp.settings import default_ddp  # noqa: E402
from rhddp.swimmer import Swimmer, base_task  # noqa: E402

#: The table's columns (:func:`row` fills them in this order).
COLUMNS = ("links", "Q-model", "kernel step (µs)", "p50 (ms)", "p95", "p50 of each repeat",
           "p50 (steps)", "Q-models p50 (ms)", "p50 / collocation", "iterations: mean / most",
           "backward sweeps: mean", "warm re-solves not converged", "final distance (m)",
           "total reward", "max abs(Δu) vs collocation (N·m)")


def settings(model, steps: int) -> RecedingSettings:
    """The receding defaults with ``model``'s Q-model fields (``q_model``, ``second_order``)."""
    ddp = dataclasses.replace(default_ddp(), q_model=model.q_model,
                              second_order=model.second_order)
    return RecedingSettings(ddp=ddp, steps=steps)


def episode(d: int, steps: int, model) -> dict:
    """One ``receding_horizon`` run of ``steps`` steps from the base task's start with
    ``model``'s Q-model: per warm step the ``solve`` call's thread CPU ms, the Q-models' CPU ms
    in it, backward sweeps and iterations; whether each warm re-solve converged; the applied
    torques ``(T, m)``, the final distance and the executed trajectory's total reward."""
    sw = Swimmer(d)
    st = settings(model, steps)
    x0, target = base_task(sw)
    work = _count_work()
    calls = []
    solve = receding.solve

    def timed(*a, **k):
        work.update(sweeps=0, models=0, model_cpu=0.0)
        c0 = time.thread_time()
        res = solve(*a, **k)
        calls.append((1e3 * (time.thread_time() - c0), 1e3 * work["model_cpu"],
                      work["sweeps"]))
        return res

    receding.solve = timed
    try:
        res = receding_horizon(sw, x0, target, st)
    finally:
        receding.solve = solve
    warm = calls[-(steps - 1):]  # one solve per warm step; the cold step may make two
    task = receding._task(sw, st)
    converged = DDPStatus.CONVERGED
    statuses = res.statuses()[0][1:]
    return {"cpu": [c for c, _, _ in warm], "model_cpu": [m for _, m, _ in warm],
            "backward_sweeps": [b for _, _, b in warm],
            "sweeps": res.sweeps[0, 1:].tolist(),
            "not_converged": sum(s != converged for s in statuses),
            "U": res.U[0], "final_distance": float(res.distance[0, -1]),
            "total_reward": float(task.reward(res.Z[:, :-1], res.U).sum())}


def summary(runs: list[dict], step_s: float) -> dict:
    """The table's figures from one model's repeats (steps pooled; thread ms)."""
    cpu = [t for r in runs for t in r["cpu"]]
    model = [t for r in runs for t in r["model_cpu"]]
    medians = [statistics.median(r["cpu"]) for r in runs]
    first = runs[0]
    return {"p50": statistics.median(cpu), "p95": percentile(cpu, 95),
            "p50_lo": min(medians), "p50_hi": max(medians),
            "steps_p50": statistics.median(cpu) * 1e-3 / step_s,
            "model_p50": statistics.median(model),
            "iterations": statistics.mean(first["sweeps"]), "iterations_max": max(first["sweeps"]),
            "backward": statistics.mean(first["backward_sweeps"]),
            "not_converged": first["not_converged"], "warm_steps": len(first["sweeps"]),
            "final_distance": first["final_distance"], "total_reward": first["total_reward"]}


def row(d: int, name: str, s: dict, ref: dict | None, du: float | None, step_s: float
        ) -> str:
    """One markdown row; ``ref``: collocation's summary (the ratio column), ``du``: the
    largest torque difference from collocation's run."""
    ratio = f"{s['p50'] / ref['p50']:.2f}" if ref is not None else "1"
    gap = "-" if du is None else f"{du:.1e}"
    return (f"| {d} | {name} | {step_s * 1e6:.3f} | {s['p50']:.1f} | {s['p95']:.1f} | "
            f"{s['p50_lo']:.1f} – {s['p50_hi']:.1f} | {s['steps_p50']:,.0f} | "
            f"{s['model_p50']:.1f} | {ratio} | {s['iterations']:.2f} / {s['iterations_max']} | "
            f"{s['backward']:.2f} | {s['not_converged']} / {s['warm_steps']} | "
            f"{s['final_distance']:.4f} | {s['total_reward']:.4f} | {gap} |")


def table(links, steps: int, repeats: int) -> list[str]:
    """One row per link count and Q-model; the models' episodes interleaved per repeat."""
    lines = [f"Receding-horizon runs: base task (target 5 m ahead), one swimmer, {steps} steps "
             f"({steps - 1} warm), the receding defaults with the Q-model swapped, {repeats} "
             "repeats (interleaved), one thread. Warm-step thread CPU ms of the step's solve; "
             "steps: the p50 in compiled internal-coordinate RK4 steps of the same link count "
             "(this run); iterations and backward sweeps per warm step (the first repeat; the "
             "episodes are deterministic); |Δu|: the largest applied-torque difference from "
             "collocation's run.", "",
             "| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for d in links:
        step_s = step_seconds(Swimmer(d), True, 5)
        for _, model in MODELS:  # compile every path before timing
            episode(d, 3, model)
        runs = {name: [] for name, _ in MODELS}
        for rep in range(repeats):
            for name, model in MODELS:
                runs[name].append(episode(d, steps, model))
                print(f"  {d} links, repeat {rep + 1}/{repeats}, {name}: median "
                      f"{statistics.median(runs[name][-1]['cpu']):.1f} ms", flush=True)
        ref_name = MODELS[0][0]
        ref = summary(runs[ref_name], step_s)
        for name, _ in MODELS:
            s = summary(runs[name], step_s)
            du = (None if name == ref_name else
                  float((runs[name][0]["U"] - runs[ref_name][0]["U"]).abs().max()))
            lines.append(row(d, name, s, None if name == ref_name else ref, du, step_s))
            print(lines[-1], flush=True)
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--links", type=int, nargs="+", default=[3, 5, 10])
    ap.add_argument("--steps", type=int, default=150, help="receding steps per episode")
    ap.add_argument("--repeats", type=int, default=3, help="episodes per model")
    ap.add_argument("--out", default=None, help="write the table here (markdown)")
    args = ap.parse_args()
    set_threads(1)
    rate = 1.0 / step_seconds(Swimmer(10), False, 5)
    head = ["command: " + " ".join(["benchmarks/bench_receding_qmodels.py", *sys.argv[1:]]),
            "", f"Kernel throughput (this run): 10-link RK4 step {rate:.3g} steps/s, one thread."]
    print(head[-1], flush=True)
    report([head, table(args.links, args.steps, args.repeats)], 1, args.out)


if __name__ == "__main__":
    main()
