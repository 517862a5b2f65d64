"""The online controller against its 50 ms deadline: ``MPCController`` (one swimmer, 10 links,
collocation, the receding defaults) over an episode of ``--steps`` warm steps (default 220)
from the straight start 5 m from its target, whose target jumps 3 m to the side of the nose
at step ``--jump`` (default 110) without warning.

Per step: the wall-clock time of the call (the deadline's measure) and the thread's CPU time
(what the step costs without preemption by other processes); p50 / p95 / p99 / max / min and
the steps over 50 ms; and the step's work, which the machine's load does not change: backward
sweeps (regularization repeats included) and full collocation models; and its CPU time in the
Q-model builds (a floor: no step can be faster than its models with everything else free) and
outside them (what no cheaper Q-model could save). Rows: converged re-solves
(``warm_iterations`` 10, run to the tolerance) and capped ones (``--caps``,
``warm_iterations`` k; ``--caps-warm-regularization``: k with ``warm_regularization``), whose
applied torques are compared with a converged re-solve from the same state and warm start (in
one more run of the same, deterministic episode, not timed: the reference solves would evict
the timed steps' data from the caches). ``--q-models full`` adds the same rows for full DDP
(``q_model="derivatives", second_order=True``, the compiled second-order terms): converged and
capped at ``--full-caps``; its Q-model time is the models' builds and the second-order terms
that each of its backward sweeps computes. The baseline row is an earlier implementation in the
same run: the package at git revision ``--baseline-rev`` (default :data:`BASELINE_REV`),
checked out in a git worktree. Every episode runs in a fresh subprocess of this script
(importing ``rhddp`` from the worktree or from this checkout), the rows' episodes interleaved
``--repeats`` times. A second table groups each row's steps by their work.

The machines differ in speed from day to day, so the run measures the kernel's RK4 throughput
(the compiled ``--links`` step, one thread, :func:`_common.step_times`) in this, the parent,
process before and after the episodes, stores it in the JSON file (``throughput``) and states
each row's goal (converged: p99 < 50 ms; capped: worst step < 25 ms) measured and scaled to
1.0e6 steps/s (files without the key render without that table). ``--threads T`` sets torch's
and numba's threads in every episode's process: the kernels split their large batches (the
collocation cloud, the line search's rollouts, full DDP's adjoint directions) between ``T``
threads. The CPU columns are the calling thread's time (with ``T`` > 1 its share of the
split work, waits excluded: still a floor of the step's wall time); the goals' table gives the
process's CPU time (all threads) over the wall time.

    python benchmarks/bench_deadline.py [--caps 1 2] [--caps-warm-regularization 1]
        [--q-models collocation full] [--full-caps 1]
        [--repeats 2] [--threads 1] [--baseline-rev REV] [--no-baseline] [--out FILE]
    python benchmarks/bench_deadline.py --from-json FILE.json [--out FILE]

``--out FILE`` writes the tables (markdown) and ``FILE.json`` with every step's times and
work, from which ``--from-json`` re-renders the tables without running anything.
"""

from __future__ import annotations

import argparse
import dataclasses
import heapq
import importlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch
from _common import CONVERGED, jumped_target, percentile, report, set_threads, step_times

#: The baseline's implementation: the solver before the deadline work (the commit before it).
BASELINE_REV = "e4b8568"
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
#: Calls of the compiled step (8192 samples each) before and after the episodes.
THROUGHPUT_CALLS = 20


def _resolve(name: str, *modules: str):
    """``name`` from the first of ``modules`` that has it: the episode runs against this
    checkout and against the baseline's older tree, where some names lived elsewhere."""
    for mod in modules:
        try:
            return getattr(importlib.import_module(mod), name)
        except (ImportError, AttributeError):
            continue
    raise ImportError(f"{name} in none of {modules}")


def deadline_episode(d: int, steps: int, jump: int, warm: int, compare: bool,
                     warm_mu: bool = False, full: bool = False) -> dict:
    """The online episode of the module docstring: ``steps`` warm calls of a fresh
    ``MPCController(warm_iterations=warm)`` (with ``warm_regularization`` when ``warm_mu``; with
    full DDP's Q-model, ``q_model="derivatives", second_order=True``, when ``full``) after its
    cold one and the plant's step with that control (untimed), the target moved
    3 m to the side of the nose before call ``jump``. Returns per-step wall and CPU times
    (ms; the process's CPU time too, all its threads), sweeps, and with ``compare`` the
    largest ``|u − u*|`` per step against a converged re-solve from the same state and
    warm start, and ``max |u*|``."""
    from rhddp import MPCController, RecedingSettings
    from rhddp.ddp import solve
    from rhddp.swimmer import Swimmer, to_internal

    base_task = _resolve("base_task", "rhddp.swimmer", "rhddp.receding")
    apply_limits = _resolve("apply_limits", "rhddp.swimmer", "rhddp.controller")

    sw = Swimmer(d)
    extra = {"warm_regularization": True} if warm_mu else {}  # a baseline may predate it
    if full:
        from rhddp.settings import default_ddp

        extra["ddp"] = dataclasses.replace(default_ddp(), q_model="derivatives",
                                           second_order=True)
    mpc = MPCController(sw, RecedingSettings(warm_iterations=warm, **extra))
    work = _count_work()
    x, tg = base_task(sw)
    x = sw.step(x, mpc(to_internal(sw, x, tg)).u)  # the cold start and its step, not timed
    converged = dataclasses.replace(mpc.settings.ddp, max_iterations=CONVERGED)
    out = {"wall": [], "cpu": [], "sweeps": [], "gaps": [], "u_ref_max": [],
           "backward_sweeps": [], "full_models": [], "model_cpu": [], "process_cpu": []}
    for t in range(steps):
        if t == jump:
            tg = jumped_target(sw, x)
        z = to_internal(sw, x, tg)
        U_warm = mpc.U.clone()
        work.update(sweeps=0, models=0, model_cpu=0.0)
        w0, c0, p0 = time.perf_counter(), time.thread_time(), time.process_time()
        u = mpc(z).u
        out["cpu"].append(1e3 * (time.thread_time() - c0))
        out["process_cpu"].append(1e3 * (time.process_time() - p0))
        out["wall"].append(1e3 * (time.perf_counter() - w0))
        out["sweeps"].append(int(mpc.last_sweeps[0]))
        out["backward_sweeps"].append(work["sweeps"])
        out["full_models"].append(work["models"])
        out["model_cpu"].append(1e3 * work["model_cpu"])
        if compare:
            ref = solve(mpc.task, z, U_warm, converged)
            u_ref = apply_limits(ref.U[:, 0], z, mpc.limits, sw.n_links)
            out["gaps"].append(float((u - u_ref).abs().max()))
            out["u_ref_max"].append(float(u_ref.abs().max()))
        x = sw.step(x, u)
    out["final_distance"] = float(torch.linalg.vector_norm(to_internal(sw, x, tg)[0, :2]))
    return out


def _count_work() -> dict:
    """Count, from now on, the backward sweeps (every call of the solver's ``backward_sweep``,
    regularization repeats included; a compiled Gauss–Newton rule 2, whose repeats stay inside
    one call, counts once) and the full Q-models (built for more than one step: not the
    one-step tail of a reused model) into the returned dict: the work of a step, independent
    of the machine's load. Also the thread time (s) spent in the Q-models (every
    ``CollocationModel`` and ``DerivativeModel`` built, tails included, moving a collocation
    model's target, and full DDP's second-order terms, which its compiled sweep computes at
    each sweep's ``V'_x``: the whole ``fused_sweep`` of a second-order model), so that a step's
    time outside them, what no cheaper model can save, is known. Works on the baseline's tree
    too (same names; the newer ones are looked up)."""
    import rhddp.ddp.qmodel as qmodel
    import rhddp.ddp.solver as solver

    counts = {"sweeps": 0, "models": 0, "model_cpu": 0.0}
    sweep, init = solver.backward_sweep, qmodel.CollocationModel.__init__
    compiled = getattr(solver, "_compiled_sweep", None)  # newer than the baseline
    moved = getattr(qmodel.CollocationModel, "target_moved", None)  # newer than the baseline
    derivative = getattr(qmodel, "DerivativeModel", None)

    def counted_sweep(*a, **k):
        counts["sweeps"] += 1
        return sweep(*a, **k)

    def counted_compiled(*a, **k):
        counts["sweeps"] += 1
        return compiled(*a, **k)

    def model_timed(f):
        def g(*a, **k):
            t0 = time.thread_time()
            try:
                return f(*a, **k)
            finally:
                counts["model_cpu"] += time.thread_time() - t0
        return g

    def counted(f):
        def g(self, problem, X, U, *a, **k):
            counts["models"] += int(U.shape[1] > 1)
            return f(self, problem, X, U, *a, **k)
        return g

    solver.backward_sweep = counted_sweep
    if compiled is not None:
        solver._compiled_sweep = counted_compiled
    qmodel.CollocationModel.__init__ = model_timed(counted(init))
    if moved is not None:
        qmodel.CollocationModel.target_moved = model_timed(moved)
    if derivative is not None:
        derivative.__init__ = model_timed(counted(derivative.__init__))
        fused = getattr(derivative, "fused_sweep", None)
        if fused is not None:
            second = model_timed(fused)

            def fused_sweep(self, *a, **k):  # the second-order terms are computed in it
                return (second if getattr(self, "second", None) is not None else fused)(
                    self, *a, **k)

            derivative.fused_sweep = fused_sweep
    return counts


def baseline_tree(rev: str) -> Path:
    """A git worktree of revision ``rev`` (kept under the temp dir and reused, so that its numba
    cache survives between runs)."""
    repo = Path(__file__).resolve().parent.parent
    full = subprocess.run(["git", "-C", str(repo), "rev-parse", "--verify", f"{rev}^{{commit}}"],
                          check=True, capture_output=True, text=True).stdout.strip()
    path = Path(tempfile.gettempdir()) / f"rhddp-baseline-{full[:12]}"
    if not (path / "rhddp" / "__init__.py").exists():
        subprocess.run(["git", "-C", str(repo), "worktree", "add", "--detach", str(path), full],
                       check=True, capture_output=True, text=True)
    return path


def episode_subprocess(tree: Path, args: argparse.Namespace, warm: int,
                       compare: bool = False, warm_mu: bool = False, full: bool = False
                       ) -> dict:
    """:func:`deadline_episode` in a fresh subprocess of this script that imports ``rhddp``
    from ``tree`` (the baseline's worktree or this checkout), with the same thread settings:
    every row's episodes start from the same state of a new process (heap, caches)."""
    spec = {"d": args.links, "steps": args.steps, "jump": args.jump,
            "warm": warm, "compare": compare, **({"warm_mu": True} if warm_mu else {}),
            **({"full": True} if full else {})}
    env = {**os.environ, "PYTHONPATH": str(tree)}
    cmd = [sys.executable, __file__, "--threads", str(args.threads), "--episode-json",
           json.dumps(spec)]
    res = subprocess.run(cmd, check=True, capture_output=True, text=True, env=env,
                         cwd=str(tree))
    out = json.loads(res.stdout.strip().splitlines()[-1])
    if not out.pop("rhddp_file").startswith(str(tree.resolve())):
        raise RuntimeError(f"the episode's subprocess did not import rhddp from {tree}")
    return out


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


def deadline(args: argparse.Namespace) -> tuple[list[str], dict]:
    """The episodes of every row (or, with ``--from-json``, an earlier run's records) and
    their tables: ``(lines, {"stats": ..., "runs": ...})``."""
    if args.from_json:  # re-render an earlier run's tables from its JSON file
        with open(args.from_json) as fh:
            data = json.load(fh)
        runs = data["runs"]
        return deadline_table(args, runs, len(next(iter(runs.values()))),
                              data.get("throughput"))  # absent from files before it
    variants = rows_of(args)
    before = kernel_step_times(args)
    here = Path(__file__).resolve().parent.parent
    trees = {name: (baseline_tree(args.baseline_rev) if name == "baseline" else here)
             for name, _, _, _ in variants}
    runs: dict[str, list[dict]] = {name: [] for name, _, _, _ in variants}
    for rep in range(args.repeats):
        for name, warm, warm_mu, full in variants:  # interleaved: a load change hits all alike
            t0 = time.perf_counter()
            out = episode_subprocess(trees[name], args, warm, warm_mu=warm_mu, full=full)
            runs[name].append(out)
            print(f"  repeat {rep + 1}/{args.repeats} {name}: median "
                  f"{statistics.median(out['wall']):.1f} ms, max {max(out['wall']):.1f} ms "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
    # the capped rows' torques against converged re-solves: the same (deterministic) episode
    # once more, not timed, so that the reference solves do not disturb the timed steps' caches
    for name, warm, warm_mu, full in variants:
        if warm < CONVERGED:
            ref = episode_subprocess(trees[name], args, warm, compare=True, warm_mu=warm_mu,
                                     full=full)
            if ref["sweeps"] != runs[name][0]["sweeps"]:
                raise RuntimeError(f"{name}: the comparison episode did not repeat the timed one")
            runs[name][0].update(gaps=ref["gaps"], u_ref_max=ref["u_ref_max"])
    after = kernel_step_times(args)
    throughput = {"links": args.links, "coordinates": "absolute", "threads": 1,
                  "samples": 8192, "calls": THROUGHPUT_CALLS,
                  "before": 1 / statistics.median(before), "after": 1 / statistics.median(after),
                  "steps_per_s": 1 / statistics.median(before + after)}
    return deadline_table(args, runs, args.repeats, throughput)


def kernel_step_times(args: argparse.Namespace) -> list[float]:
    """The kernel's RK4 throughput in this (the parent) process, one thread whatever
    ``--threads``: thread seconds per sample of :data:`THROUGHPUT_CALLS` calls of the
    compiled ``--links`` step on 8192 absolute states (:func:`_common.step_times`, as
    ``bench_qmodel_cost.py`` prints it). Measured before and after the episodes, with no
    episode running."""
    from rhddp.swimmer import Swimmer

    set_threads(1)
    try:
        return step_times(Swimmer(args.links), False, THROUGHPUT_CALLS)
    finally:
        set_threads(args.threads)


def rows_of(args: argparse.Namespace) -> list[tuple[str, int, bool, bool]]:
    """The rows to run, ``(name, warm_iterations, warm_regularization, full DDP)``: the
    baseline (``--baseline``), then per ``--q-models`` entry collocation's rows (converged,
    ``--caps``, ``--caps-warm-regularization``) and full DDP's (converged, ``--full-caps``)."""
    rows = [("baseline", CONVERGED, False, False)] if args.baseline else []
    for q_model in args.q_models:
        if q_model == "collocation":
            rows += ([("rhddp", CONVERGED, False, False)]
                     + [(f"rhddp, ≤ {k} sweeps", k, False, False) for k in args.caps]
                     + [(f"rhddp, ≤ {k} sweeps, warm regularization", k, True, False)
                        for k in args.caps_warm_regularization])
        else:
            rows += ([(f"rhddp, {FULL_DDP}, converged", CONVERGED, False, True)]
                     + [(f"rhddp, {FULL_DDP}, ≤ {k} sweeps", k, False, True)
                        for k in args.full_caps])
    return rows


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


def parser() -> argparse.ArgumentParser:
    """The command line of the module docstring."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--links", type=int, default=10)
    ap.add_argument("--steps", type=int, default=220, help="warm steps of the episode")
    ap.add_argument("--jump", type=int, default=110, help="the step the target jumps at")
    ap.add_argument("--caps", type=int, nargs="*", default=[1, 2],
                    help="warm_iterations of the capped rows")
    ap.add_argument("--caps-warm-regularization", type=int, nargs="*", default=[1],
                    help="warm_iterations of the capped rows with warm_regularization")
    ap.add_argument("--q-models", nargs="+", default=["collocation"],
                    choices=("collocation", "full"),
                    help="whose rows run: collocation's (converged, --caps, "
                         "--caps-warm-regularization) and/or full DDP's (converged, "
                         "--full-caps); the baseline row is collocation's at --baseline-rev")
    ap.add_argument("--full-caps", type=int, nargs="*", default=[1],
                    help="warm_iterations of full DDP's capped rows")
    ap.add_argument("--repeats", type=int, default=2, help="episodes per row")
    ap.add_argument("--baseline", action=argparse.BooleanOptionalAction, default=True,
                    help="also run the baseline revision's episodes in the same run")
    ap.add_argument("--baseline-rev", default=BASELINE_REV,
                    help="git revision of the baseline (an earlier implementation)")
    ap.add_argument("--threads", type=int, default=1,
                    help="torch's and numba's threads in every episode's process")
    ap.add_argument("--from-json", default=None,
                    help="re-render the tables from this earlier --out JSON file")
    ap.add_argument("--out", default=None, help="write the tables here (markdown) and every "
                    "step's times and work to FILE.json")
    ap.add_argument("--episode-json", default=None, help=argparse.SUPPRESS)
    return ap


def main() -> None:
    args = parser().parse_args()
    set_threads(args.threads)
    if args.episode_json is not None:  # one episode, in a subprocess importing rhddp from a tree
        import rhddp

        out = deadline_episode(**json.loads(args.episode_json))
        print(json.dumps({**out, "rhddp_file": rhddp.__file__}))
        return
    rows, record = deadline(args)
    report([rows], args.threads, args.out)
    if args.out and not args.from_json:  # a re-render keeps its source
        with open(Path(args.out).with_suffix(".json"), "w") as fh:
            json.dump({"command": " ".join(sys.argv), **record}, fh)


if __name__ == "__main__":
    main()
