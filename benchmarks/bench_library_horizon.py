"""What ``build_library``'s long horizon costs: the default's receding-horizon trajectories
(swum under the 2 rad/s angular-velocity limit, :data:`rhddp.swimmer.tasks.LIBRARY_LIMITS`)
solved at the paper's horizon of 40 steps and at :data:`rhddp.swimmer.tasks.LONG_HORIZON`, the
default from :data:`rhddp.swimmer.tasks.LONG_HORIZON_FROM_LINKS` links on, in one run
(docs/design.md §5, "The library's horizon").

    python benchmarks/bench_library_horizon.py [--links 10] [--trajectories 2]
        [--steps 150] [--repeats 3] [--threads 1] [--seed 0] [--write FILE]

Per link count: ``--trajectories`` rest starts of :func:`rhddp.swimmer.tasks.library_tasks`
(the base left out) solved in one :func:`rhddp.receding.receding_horizon` batch under the
limit, at each horizon, alternating, ``--repeats`` times each after an untimed short run of
each; the median time per trajectory, the ratio long / short and the mean DDP sweeps of the
warm re-solves (steps 1 on). The 10-link kernel's RK4 throughput of this run is printed beside
the times.
"""

from __future__ import annotations

import dataclasses
import statistics
import sys
import time

from _common import report, set_threads, step_times, trajectory_args, write_json_beside


def main(argv: list[str] | None = None) -> None:
    a = trajectory_args(__doc__, argv, links=[10], trajectories=2)
    set_threads(a.threads)
    import torch

    from rhddp.receding import receding_horizon
    from rhddp.settings import RecedingSettings
    from rhddp.swimmer import Swimmer
    from rhddp.swimmer.tasks import LIBRARY_LIMITS, LONG_HORIZON, library_tasks

    short = RecedingSettings().horizon
    kernel = 1.0 / float(torch.tensor(step_times(Swimmer(10), False, 5)).median())
    rows = []
    for d in a.links:
        sw = Swimmer(d)
        st = {h: RecedingSettings(horizon=h, steps=a.steps, seed=a.seed)
              for h in (short, LONG_HORIZON)}
        x0, tg, seeds = library_tasks(sw, a.trajectories, st[short], seed=10_000 + a.seed)
        x0, tg, seeds = x0[1:], tg[1:], seeds[1:]  # the rest starts, not the base
        for s in st.values():  # untimed: compilations and caches
            receding_horizon(sw, x0[:1], tg[:1], dataclasses.replace(s, steps=2),
                             task_seeds=seeds[:1], limits=LIBRARY_LIMITS)
        times: dict[int, list[float]] = {h: [] for h in st}
        sweeps = {}
        for _ in range(a.repeats):
            for h, s in st.items():
                tic = time.perf_counter()
                res = receding_horizon(sw, x0, tg, s, task_seeds=seeds, limits=LIBRARY_LIMITS)
                times[h].append((time.perf_counter() - tic) / len(x0))
                sweeps[h] = float(res.sweeps[:, 1:].double().mean())
        per = {h: statistics.median(v) for h, v in times.items()}
        rows.append({"links": d, "per_trajectory_s": {str(h): round(v, 3) for h, v in per.items()},
                     "ratio": round(per[LONG_HORIZON] / per[short], 2),
                     "mean_warm_sweeps": {str(h): round(v, 2) for h, v in sweeps.items()}})
        print(rows[-1], flush=True)
    lines = [f"Receding-horizon trajectories under the 2 rad/s angular-velocity limit at horizons "
             f"{short} and {LONG_HORIZON}: {a.trajectories} rest starts per batch, {a.steps} "
             f"receding steps, median of {a.repeats}, {a.threads} thread(s); the 10-link kernel "
             f"at {kernel:.3g} RK4 steps/s in this run", "",
             f"| links | per trajectory, horizon {short} (s) | horizon {LONG_HORIZON} (s) | "
             f"{LONG_HORIZON} / {short} | warm re-solve sweeps, {short} | {LONG_HORIZON} |",
             "|---:|---:|---:|---:|---:|---:|",
             *(f"| {r['links']} | {r['per_trajectory_s'][str(short)]:.2f} | "
               f"{r['per_trajectory_s'][str(LONG_HORIZON)]:.2f} | {r['ratio']:.2f} | "
               f"{r['mean_warm_sweeps'][str(short)]:.2f} | "
               f"{r['mean_warm_sweeps'][str(LONG_HORIZON)]:.2f} |" for r in rows)]
    cmd = "python benchmarks/bench_library_horizon.py " + " ".join(
        sys.argv[1:] if argv is None else argv)
    report([[*lines, "", f"Command: `{cmd}`"]], a.threads, a.write)
    if a.write:
        write_json_beside(a.write, {
            "kernel_steps_s": kernel, "threads": a.threads, "trajectories": a.trajectories,
            "steps": a.steps, "repeats": a.repeats, "short": short, "long": LONG_HORIZON,
            "rows": rows, "command": cmd})


if __name__ == "__main__":
    main()
