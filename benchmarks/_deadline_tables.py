"""The tables of the deadline benchmark (benchmarks/bench_deadline.py): a row's statistics from
its episodes' per-step records, the paired ratio to the baseline, the goals measured and
scaled to a reference kernel throughput, and the steps grouped by their work."""

from __future__ import annotations

import argparse
import heapq
import statistics

from _common import percentile

#: The online controller's deadline: the control period dt = 0.05 s.
DEADLINE_MS = 50.0
#: The goal for the worst step of a capped re-solve.
CAPPED_GOAL_MS = 25.0
#: The full DDP rows' tag (``q_model="derivatives", second_order=True``: the compiled
#: second-order terms, :class:`rhddp.ddp.problem.SecondOrderTerms`).
FULL_DDP = "full DDP"
#: The kernel throughput the goals' times are also stated at (issue 30: the machines' 10-link
#: RK4 step measured 7.0e5 to 1.5e6 steps/s, one thread, from one day to the next).
REFERENCE_RATE = 1.0e6


def deadline_row(name: str, runs: list[dict], base: dict | None) -> tuple[str, dict]:
    """One markdown row from the repeats of one variant (steps pooled over repeats)."""
    wall = [t for r in runs for t in r["wall"]]
    cpu = [t for r in runs for t in r["cpu"]]
    sweeps = [s for r in runs for s in r["sweeps"]]
    st = {"p50": statistics.median(wall), "p95": percentile(wall, 95),
          "p99": percentile(wall, 99), "max": max(wall), "min": min(wall),
          "mean": statistics.mean(wall),
          "cpu_p50": statistics.median(cpu), "cpu_p99": percentile(cpu, 99), "cpu_max": max(cpu),
          "misses": sum(t > DEADLINE_MS for t in wall),
          "cpu_misses": sum(t > DEADLINE_MS for t in cpu),
          "steps": len(wall), "sweeps_max": max(sweeps),
          "sweeps_gt2": sum(s > 2 for s in sweeps) / len(sweeps)}
    bs = [c for r in runs for c in r.get("backward_sweeps", [])]
    fm = [c for r in runs for c in r.get("full_models", [])]
    st.update(backward_mean=statistics.mean(bs), backward_max=max(bs),
              models_mean=statistics.mean(fm), models_max=max(fm))
    # the step's CPU time in the Q-model builds (with everything else free, a step could not
    # be faster) and outside them (what no cheaper model could save); "-" for old files
    timed = [(c, m) for r in runs if "model_cpu" in r
             for c, m in zip(r["cpu"], r["model_cpu"], strict=True)]
    inside, rest = [m for _, m in timed], [c - m for c, m in timed]
    models = "-"
    if inside:
        st.update(model_p50=statistics.median(inside), model_p99=percentile(inside, 99),
                  model_max=max(inside), model_over_50=sum(t > DEADLINE_MS for t in inside))
        models = (f"{st['model_p50']:.1f} / {st['model_p99']:.1f} / {st['model_max']:.1f} "
                  f"({st['model_over_50']})")
    outside = "-"
    if rest:
        st.update(rest_p50=statistics.median(rest), rest_p99=percentile(rest, 99),
                  rest_max=max(rest), rest_over_50=sum(t > DEADLINE_MS for t in rest),
                  rest_over_25=sum(t > CAPPED_GOAL_MS for t in rest))
        outside = (f"{st['rest_p50']:.1f} / {st['rest_p99']:.1f} / {st['rest_max']:.1f} "
                   f"({st['rest_over_25']}, {st['rest_over_50']})")
    ratio = (f"{st['p50'] / base['p50']:.2f} / {st['p99'] / base['p99']:.2f}"
             if base is not None else "-")
    gaps = [g for r in runs for g in r["gaps"]]
    if gaps:
        scale = max(u for r in runs for u in r["u_ref_max"])
        worst = {r["gaps"].index(max(r["gaps"])) for r in runs if r["gaps"]}  # step of the max
        st.update(gap_max=max(gaps), gap_median=statistics.median(gaps),
                  gap_p95=percentile(gaps, 95), u_ref_max=scale, gap_worst_steps=sorted(worst))
        du = (f"{st['gap_median']:.1e} / {st['gap_p95']:.1e} / {st['gap_max']:.2f} "
              f"({st['gap_max'] / scale:.0%}; step {', '.join(map(str, sorted(worst)))})")
    else:
        du = "-"
    row = (f"| {name} | {st['p50']:.1f} | {st['p95']:.1f} | {st['p99']:.1f} | {st['max']:.1f} | "
           f"{st['min']:.1f} | {st['mean']:.1f} | {st['misses']} / {st['steps']} | "
           f"{st['cpu_p50']:.1f} / {st['cpu_p99']:.1f} / {st['cpu_max']:.1f} | "
           f"{st['cpu_misses']} | {st['sweeps_gt2']:.0%}, {st['sweeps_max']} | "
           f"{st['backward_mean']:.2f} / {st['backward_max']} | {st['models_mean']:.2f} / "
           f"{st['models_max']} | {models} | {outside} | {ratio} | {du} |")
    return row, st


def paired_ratio(runs: list[dict], base: list[dict]) -> float:
    """Median over steps of this row's wall time over the baseline's at the same step of the
    same repeat (run seconds apart): less sensitive to a load that changes between episodes
    than a ratio of two rows' percentiles."""
    return statistics.median(t / b for r, rb in zip(runs, base, strict=True)
                             for t, b in zip(r["wall"], rb["wall"], strict=True))


def deadline_table(args: argparse.Namespace, runs: dict[str, list[dict]], repeats: int,
                   throughput: dict | None = None) -> tuple[list[str], dict]:
    """The markdown tables from the episodes' records ``runs`` (name -> repeats); with the
    run's kernel ``throughput`` (:func:`deadline`'s, absent from older files) also the goals'
    table, measured and scaled to :data:`REFERENCE_RATE`."""
    base = deadline_row("", runs["baseline"], None)[1] if "baseline" in runs else None
    models = ("collocation and full DDP (compiled second order)"
              if any(FULL_DDP in name for name in runs) else "collocation")
    lines = [f"Deadline episode: {args.links} links, {models}, one swimmer, "
             f"{args.steps} warm steps, target jump at step {args.jump}, "
             f"{repeats} repeats pooled (interleaved); baseline: git {args.baseline_rev}; "
             f"deadline {DEADLINE_MS:.0f} ms; threads: {args.threads}.", "",
             "| variant | p50 (ms) | p95 | p99 | max | min | mean | over 50 ms | CPU p50 / p99 / "
             "max | CPU over 50 ms | sweeps > 2, most | backward sweeps per step: mean / most | "
             "full models per step: mean / most | CPU in the Q-models: p50 / p99 / max (steps "
             "over 50 ms) | CPU outside the Q-models: p50 / p99 / max (steps over 25, over "
             "50 ms) | p50 / p99 vs baseline | torque vs converged: median / p95 / max (share "
             "of the largest converged torque; step of the max) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    stats = {}
    for name in runs:
        row, st = deadline_row(name, runs[name], base)
        lines.append(row)
        stats[name] = st
        print(row, flush=True)
    if base is not None:
        paired = {name: paired_ratio(runs[name], runs["baseline"]) for name in runs
                  if name != "baseline"}
        for name, value in paired.items():
            stats[name]["paired_ratio"] = value
        lines += ["", "Median over steps of the time over the baseline's at the same step and "
                  "repeat: " + "; ".join(f"{name} {value:.3f}" for name, value in paired.items())
                  + "."]
        print(lines[-1], flush=True)
    if throughput is not None:
        lines += ["", *goal_table(runs, stats, throughput)]
    lines += ["", *floor_table(runs)]
    record = {"stats": stats, "runs": runs}
    return lines, record if throughput is None else {**record, "throughput": throughput}


def goal_table(runs: dict[str, list[dict]], stats: dict[str, dict], throughput: dict
               ) -> list[str]:
    """The goals of each row, as measured and scaled to :data:`REFERENCE_RATE` steps/s of the
    kernel (time × throughput / rate: the time on a machine whose kernel step is that fast):
    a converged row's p99 against :data:`DEADLINE_MS`, a capped row's worst step against
    :data:`CAPPED_GOAL_MS`; and the process's CPU time over the wall time over all steps (all
    threads: about 1 on one thread, up to the threads in use on more)."""
    rate = throughput["steps_per_s"]
    scale = rate / REFERENCE_RATE
    lines = [f"Kernel throughput (this run, its parent process, one thread, no episode running): "
             f"{throughput['links']}-link RK4 step {rate:.3g} steps/s (before the episodes "
             f"{throughput['before']:.3g}, after {throughput['after']:.3g}; "
             f"{throughput['coordinates']} states, {throughput['samples']} samples, median of "
             f"{throughput['calls']} calls each). The goals measured and scaled to "
             f"{REFERENCE_RATE:.1e} steps/s (time × {rate:.3g} / {REFERENCE_RATE:.1e} = "
             f"time × {scale:.3f}):", "",
             "| variant | goal | measured (ms) | scaled (ms) | met: measured / scaled | "
             "process CPU / wall, all steps |",
             "|---|---|---|---|---|---|"]
    for name, st in stats.items():
        capped = "≤" in name
        key, goal = ("max", CAPPED_GOAL_MS) if capped else ("p99", DEADLINE_MS)
        t, ts = st[key], st[key] * scale
        cpu = [c for r in runs[name] for c in r.get("process_cpu", [])]
        ratio = (f"{sum(cpu) / sum(w for r in runs[name] for w in r['wall']):.2f}"
                 if cpu else "-")
        lines.append(f"| {name} | {key} < {goal:.0f} ms | {t:.1f} | {ts:.1f} | "
                     f"{'yes' if t < goal else 'no'} / {'yes' if ts < goal else 'no'} | "
                     f"{ratio} |")
    return lines


def floor_table(runs: dict[str, list[dict]]) -> list[str]:
    """The steps of each row grouped by their work: full models, and whether the backward
    sweep had to be repeated with a larger regularization (backward sweeps beyond one per
    iteration and the final one). The load changes a group's times, not its membership (the
    episode is deterministic): how many steps must have at least a group's fastest time, and
    what its models alone cost."""
    lines = ["Steps by their work (the episode is deterministic: the same steps in every repeat; "
             "wall ms over all repeats, the Q-models' CPU ms alone):", "",
             "| variant | full models | regularization repeats | steps per repeat | min | "
             "p50 | max | p50 of each repeat: lowest / highest | over 25 / over 50 ms (all "
             "repeats) | Q-models alone: min / max |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    slowest = []
    for name, reps in runs.items():
        if not all("model_cpu" in r and "backward_sweeps" in r for r in reps):
            continue  # an old file without the per-step work
        groups: dict[tuple[int, bool], list[list[tuple[float, float]]]] = {}
        for i, r in enumerate(reps):
            for w, m, f, b, its in zip(r["wall"], r["model_cpu"], r["full_models"],
                                      r["backward_sweeps"], r["sweeps"], strict=True):
                groups.setdefault((f, b > its + 1), [[] for _ in reps])[i].append((w, m))
        for (f, rep), per_repeat in sorted(groups.items()):
            wall = [w for steps in per_repeat for w, _ in steps]
            model = [m for steps in per_repeat for _, m in steps]
            # (a repeat may lack a group if a changed solver made the episode differ)
            medians = [statistics.median(w for w, _ in steps) for steps in per_repeat if steps]
            lines.append(
                f"| {name} | {f} | {'yes' if rep else 'no'} | {len(wall) / len(reps):g} | "
                f"{min(wall):.1f} | {statistics.median(wall):.1f} | {max(wall):.1f} | "
                f"{min(medians):.1f} / {max(medians):.1f} | "
                f"{sum(w > CAPPED_GOAL_MS for w in wall)} / {sum(w > DEADLINE_MS for w in wall)}"
                f" | {min(model):.1f} / {max(model):.1f} |")
        # whether the same steps (the same work) are the slowest in every repeat, or the load
        # picks others: each repeat's slowest steps as step (full models)
        top = ["; ".join(f"{t} ({r['full_models'][t]})" for t in
                         heapq.nlargest(6, range(len(r["wall"])), key=r["wall"].__getitem__))
               for r in reps]
        slowest.append(f"- {name}: " + " | ".join(top))
    return [*lines, "", "The six slowest steps of each repeat, slowest first: step (full models)",
            "", *slowest]
