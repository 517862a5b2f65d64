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
from _common import CONVERGED, jumped_target, report, set_threads, step_times
from _deadline_tables import (
    FULL_DDP,
    deadline_table,
)

#: The baseline's implementation: the solver before the deadline work (the commit before it).
BASELINE_REV = "e4b8568"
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
