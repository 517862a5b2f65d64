"""Timing of one receding-horizon step and of the nearest-neighbour controller (issue 4), and
the online controller against its 50 ms deadline (issue 16).

1. One RH-DDP step = warm start + DDP sweeps from the plant's current state, for one swimmer
   (B = 1), N = 40: mean, median and 95th percentile over a run swimming to a target 5 m
   away, after the cold first solve. Compared with the control period dt = 0.05 s, and with
   a baseline in the same run: no cross-step model reuse, the torch backward sweep, and the
   solver's generic torch loops for the line search and the collocation cloud instead of the
   swimmer task's compiled hooks (``policy_rollout``, ``cloud_samples``).
2. The library controller for 1024 swimmers against a 10,000-point library (built by
   pooling receding-horizon points), brute force vs KD-tree, per control step.
3. ``--deadline``: the online controller (``MPCController``, one swimmer, 10 links,
   collocation, the receding defaults) over an episode of ``--deadline-steps`` warm steps
   (default 220) from the straight start 5 m from its target, whose target jumps 3 m to the
   side of the nose at step ``--deadline-jump`` (default 110) without warning. Per step: the
   wall-clock time of the call (the deadline's measure) and the thread's CPU time (what the
   step costs without preemption by other processes); p50 / p95 / p99 / max / min and the
   steps over 50 ms; and the step's work, which the machine's load does not change: backward
   sweeps (regularization repeats included) and full collocation models; and its CPU time in
   the Q-model builds (a floor: no step can be faster than its models with everything else
   free) and outside them (what no cheaper Q-model could save). Rows: converged re-solves
   (``warm_iterations`` 10, run to the tolerance) and capped ones (``--deadline-caps``,
   ``warm_iterations`` k; ``--deadline-warm-mu``: k with ``warm_regularization``), whose
   applied torques are compared with a converged re-solve from the same state and warm start
   (in one more run of the same, deterministic episode, not timed: the reference solves would
   evict the timed steps' data from the caches). The
   baseline row is today's implementation in the same run: the package at git revision
   ``--baseline-rev`` (default :data:`BASELINE_REV`), checked out in a git worktree. Every
   episode runs in a fresh subprocess of this script (importing ``rhddp`` from the worktree or
   from this checkout), the rows' episodes interleaved ``--repeats`` times.

    python benchmarks/bench_receding.py [--links 3 5 10] [--steps 100] [--threads 1]
        [--warm-iterations 10 2] [--q-models collocation] [--no-baseline]
    python benchmarks/bench_receding.py --deadline --skip-issue4 [--deadline-caps 1 2]
        [--repeats 2] [--baseline-rev REV] [--out FILE]
    python benchmarks/bench_receding.py --breakdown --skip-issue4

4. ``--breakdown``: where a warm 10-link re-solve's CPU time goes, part by part.
5. ``--model-check``: iterations of cheaper Q-models (Gauss–Newton, with part of the
   second-order term) against collocation on the deadline episode's warm re-solves.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import heapq
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from unittest import mock

import torch

from rhddp.controller import LibraryController, apply_limits
from rhddp.coordinates import to_internal
from rhddp.ddp import ModelCache, solve
from rhddp.ddp.qmodel import CollocationModel
from rhddp.library import TrajectoryLibrary
from rhddp.problem import SwimmerTask
from rhddp.receding import MPCController, RecedingSettings, base_task, default_ddp
from rhddp.swimmer import Swimmer
from rhddp.swimmer.coordinates import internal_dim

#: The receding default of iterations per warm re-solve, enough to converge to the tolerance.
_CONVERGED = RecedingSettings().warm_iterations

#: Today's implementation for the deadline benchmark's baseline: the solver as issue 16 found
#: it (the commit before its part-3 work).
BASELINE_REV = "e4b8568"
#: The online controller's deadline: the control period dt = 0.05 s.
DEADLINE_MS = 50.0
#: Issue 16's goal for the worst step of a capped re-solve.
CAPPED_GOAL_MS = 25.0


class _NoReuse(ModelCache):
    """Baseline: every re-solve builds its first model in full."""

    def shifted_model(self, *args, **kwargs):
        return None


def rh_step_times(d: int, steps: int, q_model: str, fast: bool = True,
                  warm: int = _CONVERGED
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
            stack.enter_context(mock.patch.object(CollocationModel, "fused_sweep", None))
            for hook in ("policy_rollout", "cloud_samples"):
                stack.enter_context(mock.patch.object(SwimmerTask, hook, None))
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
    converged = dataclasses.replace(st.ddp, max_iterations=_CONVERGED)
    for _ in range(steps):
        z = to_internal(sw, x, tg)
        U_warm = mpc.U.clone()
        t0 = time.perf_counter()
        u = mpc(z).u
        times.append(time.perf_counter() - t0)
        sweeps.append(int(mpc.last_sweeps[0]))
        if st.warm_iterations < _CONVERGED:
            ref = solve(mpc.task, z, U_warm, converged)
            u_ref = apply_limits(ref.U[:, 0], z, mpc.limits, sw.n_links)  # as mpc(z) applies
            gaps.append(float((u - u_ref).abs().max()))
        x = sw.step(x, u)
    return times, sweeps, cold, gaps


def trajectory_library(points: int, queries: int, d: int
                       ) -> tuple[TrajectoryLibrary, torch.Tensor]:
    """A trajectory-like library (100 seeded random walks of ``points // 100`` internal states)
    and ``queries`` query states near its points."""
    g = torch.Generator().manual_seed(0)
    nz, m = internal_dim(d), d - 1
    walks = torch.randn(100, points // 100, nz, generator=g, dtype=torch.float64) * 0.1
    z = torch.cumsum(walks, 1).reshape(-1, nz)
    lib = TrajectoryLibrary(z=z, u=torch.randn(len(z), m, generator=g, dtype=torch.float64),
                            K=torch.randn(len(z), m, nz, generator=g, dtype=torch.float64),
                            metadata={"n_links": d})
    q = z[torch.randint(0, len(z), (queries,), generator=g)]
    return lib, q + 0.05 * torch.randn(queries, nz, generator=g, dtype=torch.float64)


def median_time(fn, repeats: int = 20) -> float:
    """Median seconds of ``repeats`` calls of ``fn()`` after one untimed call."""
    fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def nn_times(points: int, queries: int, d: int, method: str, repeats: int = 20) -> float:
    lib, q = trajectory_library(points, queries, d)
    ctl = LibraryController(lib, method=method)
    return median_time(lambda: ctl(q), repeats)


# ---------------------------------------------------------------------- 3. the deadline
def jumped_target(sw, x: torch.Tensor) -> torch.Tensor:
    """The deadline episode's surprise: 3 m to the side of the nose, in the world frame."""
    return sw.nose(x) + torch.tensor([[0.0, 3.0]], dtype=sw.dtype)


def deadline_episode(d: int, steps: int, jump: int, warm: int, compare: bool,
                     warm_mu: bool = False) -> dict:
    """The online episode of module docstring item 3: ``steps`` warm calls of a fresh
    ``MPCController(warm_iterations=warm)`` (with ``warm_regularization`` when ``warm_mu``)
    after its cold one and the plant's step with that control (untimed), the target moved
    3 m to the side of the nose before call ``jump``. Returns per-step wall and CPU times
    (ms), sweeps, and with ``compare`` the largest ``|u − u*|`` per step against a converged
    re-solve from the same state and warm start, and ``max |u*|``."""
    sw = Swimmer(d)
    extra = {"warm_regularization": True} if warm_mu else {}  # a baseline may predate it
    mpc = MPCController(sw, RecedingSettings(warm_iterations=warm, **extra))
    work = _count_work()
    x, tg = base_task(sw)
    x = sw.step(x, mpc(to_internal(sw, x, tg)).u)  # the cold start and its step, not timed
    converged = dataclasses.replace(mpc.settings.ddp, max_iterations=_CONVERGED)
    out = {"wall": [], "cpu": [], "sweeps": [], "gaps": [], "u_ref_max": [],
           "backward_sweeps": [], "full_models": [], "model_cpu": []}
    for t in range(steps):
        if t == jump:
            tg = jumped_target(sw, x)
        z = to_internal(sw, x, tg)
        U_warm = mpc.U.clone()
        work.update(sweeps=0, models=0, model_cpu=0.0)
        w0, c0 = time.perf_counter(), time.thread_time()
        u = mpc(z).u
        out["cpu"].append(1e3 * (time.thread_time() - c0))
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
    regularization repeats included) and the full collocation models (built for more than one
    step: not the one-step tail of a reused model) into the returned dict: the work of a step,
    independent of the machine's load. Also the thread time (s) spent building Q-models (every
    ``CollocationModel``, tails included, and moving one's target), so that a step's time
    outside them, what no cheaper model can save, is known. Works on the baseline's tree too
    (same names)."""
    import rhddp.ddp.qmodel as qmodel
    import rhddp.ddp.solver as solver

    counts = {"sweeps": 0, "models": 0, "model_cpu": 0.0}
    sweep, init = solver.backward_sweep, qmodel.CollocationModel.__init__
    moved = getattr(qmodel.CollocationModel, "target_moved", None)  # newer than the baseline

    def counted_sweep(*a, **k):
        counts["sweeps"] += 1
        return sweep(*a, **k)

    def model_timed(f):
        def g(*a, **k):
            t0 = time.thread_time()
            try:
                return f(*a, **k)
            finally:
                counts["model_cpu"] += time.thread_time() - t0
        return g

    def counted_init(self, problem, X, U, *a, **k):
        counts["models"] += int(U.shape[1] > 1)
        return init(self, problem, X, U, *a, **k)

    solver.backward_sweep = counted_sweep
    qmodel.CollocationModel.__init__ = model_timed(counted_init)
    if moved is not None:
        qmodel.CollocationModel.target_moved = model_timed(moved)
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
                       compare: bool = False, warm_mu: bool = False) -> dict:
    """:func:`deadline_episode` in a fresh subprocess of this script that imports ``rhddp``
    from ``tree`` (the baseline's worktree or this checkout), with the same thread settings:
    every row's episodes start from the same state of a new process (heap, caches)."""
    spec = {"d": args.deadline_links, "steps": args.deadline_steps, "jump": args.deadline_jump,
            "warm": warm, "compare": compare, **({"warm_mu": True} if warm_mu else {})}
    env = {**os.environ, "PYTHONPATH": str(tree)}
    cmd = [sys.executable, __file__, "--threads", str(args.threads), "--episode-json",
           json.dumps(spec)]
    res = subprocess.run(cmd, check=True, capture_output=True, text=True, env=env,
                         cwd=str(tree))
    out = json.loads(res.stdout.strip().splitlines()[-1])
    if not out.pop("rhddp_file").startswith(str(tree.resolve())):
        raise RuntimeError(f"the episode's subprocess did not import rhddp from {tree}")
    return out


def percentile(values: list[float], q: float) -> float:
    """Nearest-rank percentile: the smallest value with at least ``q`` % of the values at or
    below it (p99 of 220 steps: the third largest)."""
    v = sorted(values)
    return v[max(0, math.ceil(q / 100 * len(v)) - 1)]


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
    """Item 3 of the module docstring: the rows and their statistics."""
    variants = [("baseline", _CONVERGED, False)] if args.baseline else []
    variants += ([("rhddp", _CONVERGED, False)]
                 + [(f"rhddp, ≤ {k} sweeps", k, False) for k in args.deadline_caps]
                 + [(f"rhddp, ≤ {k} sweeps, warm regularization", k, True)
                    for k in args.deadline_warm_mu])
    here = Path(__file__).resolve().parent.parent
    trees = {name: (baseline_tree(args.baseline_rev) if name == "baseline" else here)
             for name, _, _ in variants}
    runs: dict[str, list[dict]] = {name: [] for name, _, _ in variants}
    if args.deadline_json:  # re-render an earlier run's table from its JSON file
        with open(args.deadline_json) as fh:
            runs = json.load(fh)["runs"]
        return deadline_table(args, runs, len(next(iter(runs.values()))))
    for rep in range(args.repeats):
        for name, warm, warm_mu in variants:  # interleaved: a change of load hits all alike
            t0 = time.perf_counter()
            out = episode_subprocess(trees[name], args, warm, warm_mu=warm_mu)
            runs[name].append(out)
            print(f"  repeat {rep + 1}/{args.repeats} {name}: median "
                  f"{statistics.median(out['wall']):.1f} ms, max {max(out['wall']):.1f} ms "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
    # the capped rows' torques against converged re-solves: the same (deterministic) episode
    # once more, not timed, so that the reference solves do not disturb the timed steps' caches
    for name, warm, warm_mu in variants:
        if warm < _CONVERGED:
            ref = episode_subprocess(trees[name], args, warm, compare=True, warm_mu=warm_mu)
            if ref["sweeps"] != runs[name][0]["sweeps"]:
                raise RuntimeError(f"{name}: the comparison episode did not repeat the timed one")
            runs[name][0].update(gaps=ref["gaps"], u_ref_max=ref["u_ref_max"])
    return deadline_table(args, runs, args.repeats)


def paired_ratio(runs: list[dict], base: list[dict]) -> float:
    """Median over steps of this row's wall time over the baseline's at the same step of the
    same repeat (run seconds apart): less sensitive to a load that changes between episodes
    than a ratio of two rows' percentiles."""
    return statistics.median(t / b for r, rb in zip(runs, base, strict=True)
                             for t, b in zip(r["wall"], rb["wall"], strict=True))


def deadline_table(args: argparse.Namespace, runs: dict[str, list[dict]], repeats: int
                   ) -> tuple[list[str], dict]:
    """The markdown table of item 3 from the episodes' records ``runs`` (name -> repeats)."""
    base = deadline_row("", runs["baseline"], None)[1] if "baseline" in runs else None
    lines = [f"Deadline episode: {args.deadline_links} links, collocation, one swimmer, "
             f"{args.deadline_steps} warm steps, target jump at step {args.deadline_jump}, "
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
    lines += ["", *floor_table(runs)]
    return lines, {"stats": stats, "runs": runs}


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


# ---------------------------------------------------------------------- 4. where the time goes
#: What ``--breakdown`` times: (owner, attribute, label); the compiled kernels first.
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


def breakdown(d: int, warmup: int, steps: int) -> list[str]:
    """Self CPU time per warm step (thread time, ms) of the parts of a converged re-solve
    (:data:`_TIMED`, each part without the timed parts it calls), over ``steps`` warm steps
    after ``warmup`` of the base task's episode. The parts are wrapped for the measurement
    (a few µs per call of wrapping)."""
    import importlib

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
        # the solver's and the receding module's own references to the wrapped functions
        import rhddp.ddp.backward as backward
        import rhddp.ddp.solver as solver
        import rhddp.receding as receding
        es.enter_context(mock.patch.object(solver, "final_value",
                                           importlib.import_module("rhddp.ddp.qmodel").final_value))
        es.enter_context(mock.patch.object(receding, "solve", solver.solve))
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


def _second_order_model(part: str):
    """A :class:`DerivativeModel` with the ``V'_x · F_zz`` term of the next state's entries
    ``part`` (``"all"`` or ``"target"``: only ``z'[:2]``), ``F_zz`` by central differences
    (h = 1e-5) of the swimmer task's complex-step Jacobians."""
    from rhddp.ddp.qmodel import DerivativeModel

    class Model(DerivativeModel):
        @classmethod
        def build(cls, problem, X, U, settings, context):
            return cls(problem, X, U)

        def __init__(self, problem, X, U, *, second_order=False):
            super().__init__(problem, X, U)
            n, h = X.shape[-1], 1e-5
            Z = torch.cat([X[:, :-1], U], -1)
            eye = torch.eye(Z.shape[-1], dtype=Z.dtype)

            def jac(Zs):
                _, F_x, F_u = problem.step_jacobians(Zs[..., :n].contiguous(),
                                                     Zs[..., n:].contiguous())
                return torch.cat([F_x, F_u], -1)

            F_zz = ((jac(Z.unsqueeze(2) + h * eye) - jac(Z.unsqueeze(2) - h * eye)) / (2 * h))
            F_zz = F_zz.permute(0, 1, 3, 4, 2)  # (B, N, n, n+m, n+m)
            self.F_zz = 0.5 * (F_zz + F_zz.transpose(-1, -2))
            if part == "target":
                self.F_zz[:, :, 2:] = 0.0
    return Model


def model_check(d: int, steps: tuple[int, ...], jump: int) -> list[str]:
    """Item 5: does a Q-model cheaper than the full quadratic fit converge like it? At the
    warm re-solves ``steps`` of the deadline episode (converged MPC, target jump at ``jump``),
    each model solves the same problem (state and warm start) to the receding tolerance, at
    most 30 iterations: collocation (the default), Gauss–Newton derivatives, derivatives with
    the full second-order term, and Gauss–Newton plus the second-order term of the target
    entries only (whose dependence on the state is known in closed form)."""
    from rhddp.ddp.qmodel import Q_MODELS
    from rhddp.ddp.settings import QModel

    sw = Swimmer(d)
    mpc = MPCController(sw, RecedingSettings())
    x, tg = base_task(sw)
    x = sw.step(x, mpc(to_internal(sw, x, tg)).u)
    cases = []
    for t in range(max(steps) + 1):
        if t == jump:
            tg = jumped_target(sw, x)
        z = to_internal(sw, x, tg)
        U_warm = mpc.U.clone()
        u = mpc(z).u
        if t in steps:
            cases.append((t, z, U_warm))
        x = sw.step(x, u)
    base = dataclasses.replace(default_ddp(), max_iterations=30)
    models = (("collocation", "collocation", None), ("Gauss–Newton", "derivatives", None),
              ("full second order", "derivatives", "all"),
              ("Gauss–Newton + target part", "derivatives", "target"))
    lines = [f"Iterations to the receding tolerance (at most 30) of warm re-solves of the {d}-link "
             f"deadline episode (target jump at step {jump}); the objective J reached.", "",
             "| step | " + " | ".join(name for name, _, _ in models) + " |",
             "|---|" + "---|" * len(models)]
    for t, z, U_warm in cases:
        cells = []
        for _, q_model, part in models:
            patch = (mock.patch.dict(Q_MODELS, {QModel.derivatives: _second_order_model(part)})
                     if part else contextlib.nullcontext())
            with patch:
                r = solve(mpc.task, z, U_warm, dataclasses.replace(base, q_model=q_model))
            tag = "" if r.status[0].name == "CONVERGED" else " (not converged)"
            cells.append(f"{int(r.iterations[0])}{tag}, J = {float(r.total_reward[0]):.6f}")
        lines.append(f"| {t} | " + " | ".join(cells) + " |")
        print(lines[-1], flush=True)
    return lines


def issue4(args: argparse.Namespace) -> list[str]:
    """Items 1 and 2 of the module docstring: the table lines."""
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
                    "rhddp" if warm == _CONVERGED else f"rhddp, ≤ {warm} sweeps")
                du = (f"{statistics.median(gaps):.1e} / {max(gaps):.1e}" if gaps else "-")
                lines.append(f"| {d} | {qm} | {variant} | {cold:.2f} | "
                             f"{statistics.mean(ts_ms):.1f} | {med:.1f} | {p95:.1f} | "
                             f"{statistics.median(sw):.0f} | {frac:.0%} | {ratio} | {du} |")
                print(lines[-1], flush=True)
    lines += ["", "torque vs converged: per step, the largest |u − u*| of the applied torques "
              "against a re-solve from the same state and warm start run to the tolerance "
              "(≤ 10 iterations); only for capped re-solves (≤ 2 sweeps)."]
    lines += ["", "| controller | swimmers | library points | median per step (ms) |",
              "|---|---|---|---|"]
    for method in ("kdtree", "brute"):
        t = nn_times(10_000, 1024, 10, method)
        lines.append(f"| nearest neighbour ({method}), 10 links | 1024 | 10,000 | {1e3 * t:.2f} |")
        print(lines[-1], flush=True)
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--links", type=int, nargs="+", default=[3, 5, 10])
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--q-models", nargs="+", default=["collocation", "derivatives"])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default=None, help="write the tables here (markdown; with "
                    "--deadline also FILE.json with every step's times)")
    ap.add_argument("--baseline", action=argparse.BooleanOptionalAction, default=True,
                    help="also time the baseline in the same run (items 1 and 3 of the module "
                         "docstring)")
    ap.add_argument("--warm-iterations", type=int, nargs="+", default=[_CONVERGED],
                    help="most DDP iterations per warm re-solve (one row each; the default "
                         "10 lets re-solves converge to the tolerance, 2 bounds a step's "
                         "time); the baseline uses the first")
    ap.add_argument("--skip-issue4", action="store_true", help="skip items 1 and 2")
    ap.add_argument("--deadline", action="store_true", help="run item 3 (the deadline episode)")
    ap.add_argument("--deadline-links", type=int, default=10)
    ap.add_argument("--deadline-steps", type=int, default=220)
    ap.add_argument("--deadline-jump", type=int, default=110)
    ap.add_argument("--deadline-caps", type=int, nargs="*", default=[1, 2],
                    help="warm_iterations of the capped rows")
    ap.add_argument("--deadline-warm-mu", type=int, nargs="*", default=[1],
                    help="warm_iterations of the capped rows with warm_regularization")
    ap.add_argument("--repeats", type=int, default=2, help="episodes per deadline row")
    ap.add_argument("--deadline-json", default=None,
                    help="re-render the deadline table from this earlier --out JSON file")
    ap.add_argument("--baseline-rev", default=BASELINE_REV,
                    help="git revision of the deadline baseline (today's implementation)")
    ap.add_argument("--breakdown", action="store_true",
                    help="item 4: where a warm 10-link re-solve's CPU time goes")
    ap.add_argument("--model-check", action="store_true",
                    help="item 5: cheaper Q-models against collocation on warm re-solves")
    ap.add_argument("--episode-json", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    try:
        import numba

        numba.set_num_threads(args.threads)
    except ImportError:
        pass
    if args.episode_json is not None:  # one baseline episode, in its worktree's subprocess
        import rhddp

        out = deadline_episode(**json.loads(args.episode_json))
        print(json.dumps({**out, "rhddp_file": rhddp.__file__}))
        return
    lines, record = [f"threads: {args.threads}", ""], None
    if not args.skip_issue4:
        lines += issue4(args)
    if args.deadline:
        rows, record = deadline(args)
        lines += ([""] if len(lines) > 2 else []) + rows
    if args.breakdown:
        lines += ([""] if len(lines) > 2 else []) + breakdown(args.deadline_links, 15, 40)
    if args.model_check:
        lines += ([""] if len(lines) > 2 else []) + model_check(
            args.deadline_links, (1, 5, 20, 60, 110, 111, 115, 152, 153, 155), args.deadline_jump)
    text = "\n".join(lines)
    print("\n" + text)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(text + "\n")
        if record is not None and not args.deadline_json:  # a re-render keeps its source
            with open(Path(args.out).with_suffix(".json"), "w") as fh:
                json.dump({"command": " ".join(sys.argv), **record}, fh)


if __name__ == "__main__":
    main()
