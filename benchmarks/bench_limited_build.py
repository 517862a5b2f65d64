"""What ``build_library``'s default from 4 links on costs: receding-horizon trajectories swum
under the 2 rad/s angular-velocity limit (:data:`rhddp.swimmer.tasks.LIBRARY_LIMITS`) against
the same tasks swum without limits, in one run (docs/studies/library_growth.md, "Gain cap;
libraries of the limited swimmer").

    python benchmarks/bench_limited_build.py [--links 4 5 10] [--trajectories 4]
        [--steps 150] [--repeats 3] [--threads 1] [--seed 0] [--write FILE]

Per link count: ``--trajectories`` rest starts of :func:`rhddp.swimmer.tasks.library_tasks`
(the base left out) solved in one :func:`rhddp.receding.receding_horizon` batch with the
default :class:`rhddp.settings.RecedingSettings` (``--steps`` receding steps), without limits
and under the limit, alternating, ``--repeats`` times each after an untimed short run of
each; the median time per trajectory,
the ratio limited / unlimited and the mean DDP sweeps of the warm re-solves (steps 1 on).
The 10-link kernel's RK4 throughput of this run is printed beside the times.
"""

from __future__ import annotations

import dataclasses
import statistics
import sys
import time

from _common import report, set_threads, step_times, trajectory_args, write_json_beside


def main(argv: list[str] | None = None) -> None:
    a = trajectory_args(__doc__, argv, links=[4, 5, 10], trajectories=4)
    set_threads(a.threads)
    import torch

    from rhddp.receding import receding_horizon
    from rhddp.settings import RecedingSettings
    from rhddp.swimmer import Swimmer
    from rhddp.swimmer.tasks import LIBRARY_LIMITS, library_tasks

    kernel = 1.0 / float(torch.tensor(step_times(Swimmer(10), False, 5)).median())
    rows = []
    for d in a.links:
        sw = Swimmer(d)
        st = RecedingSettings(steps=a.steps, seed=a.seed)
        x0, tg, seeds = library_tasks(sw, a.trajectories, st, seed=10_000 + a.seed)
        x0, tg, seeds = x0[1:], tg[1:], seeds[1:]  # the rest starts, not the base
        for lim in (None, LIBRARY_LIMITS):  # untimed: compilations and caches
            receding_horizon(sw, x0[:1], tg[:1], dataclasses.replace(st, steps=2),
                             task_seeds=seeds[:1], limits=lim)
        times = {"none": [], "limited": []}
        sweeps = {}
        for _ in range(a.repeats):
            for name, lim in (("none", None), ("limited", LIBRARY_LIMITS)):
                tic = time.perf_counter()
                res = receding_horizon(sw, x0, tg, st, task_seeds=seeds, limits=lim)
                times[name].append((time.perf_counter() - tic) / a.trajectories)
                sweeps[name] = float(res.sweeps[:, 1:].double().mean())
        per = {k: statistics.median(v) for k, v in times.items()}
        rows.append({"links": d, "per_trajectory_s": {k: round(v, 3) for k, v in per.items()},
                     "ratio": round(per["limited"] / per["none"], 2),
                     "mean_warm_sweeps": {k: round(v, 2) for k, v in sweeps.items()}})
        print(rows[-1], flush=True)
    lines = [f"Receding-horizon trajectories without limits and under the 2 rad/s "
             f"angular-velocity limit: {a.trajectories} rest starts per batch, {a.steps} "
             f"receding steps, the default horizon, median of {a.repeats}, {a.threads} "
             f"thread(s); the 10-link kernel at {kernel:.3g} RK4 steps/s in this run", "",
             "| links | per trajectory, no limits (s) | under the limit (s) | limited / none | "
             "warm re-solve sweeps, no limits | under the limit |",
             "|---:|---:|---:|---:|---:|---:|",
             *(f"| {r['links']} | {r['per_trajectory_s']['none']:.2f} | "
               f"{r['per_trajectory_s']['limited']:.2f} | {r['ratio']:.2f} | "
               f"{r['mean_warm_sweeps']['none']:.2f} | {r['mean_warm_sweeps']['limited']:.2f} |"
               for r in rows)]
    cmd = "python benchmarks/bench_limited_build.py " + " ".join(
        sys.argv[1:] if argv is None else argv)
    report([[*lines, "", f"Command: `{cmd}`"]], a.threads, a.write)
    if a.write:
        write_json_beside(a.write, {
            "kernel_steps_s": kernel, "threads": a.threads, "trajectories": a.trajectories,
            "steps": a.steps, "repeats": a.repeats, "rows": rows, "command": cmd})


if __name__ == "__main__":
    main()
