"""The solver's generic path on a user's own small system: the cart-pole swing-up.

A plain :class:`rhddp.ddp.problem.Problem` with no compiled hooks
(:class:`rhddp.cartpole.CartPoleSwingUp`: 4 states, 1 action, RK4 in torch), ``N = 60``,
``B = 4`` problems from the hanging rest state with small seeded initial forces, solved by
:func:`rhddp.ddp.solve` with each Q-model (docs/performance.md, "Solver: generic path").
Reports per Q-model the iterations, the worst final angle from the upright, the wall time
(median of ``--repeats`` solves after one warm-up solve, whose time, compilation included,
is reported as ``first``) and the time per iteration. Each solver runs in its own worker
process, and the timed solves are interleaved (every repeat runs each solver once), so that
the machine's load falls alike on all of them.

``--baseline REV`` also runs the same problem on the solver of git revision REV (checked
out with ``git worktree add`` into a temporary folder, this tree's ``rhddp/cartpole`` copied
into it, run in a subprocess importing that tree's ``rhddp``) and prints the ratio.
``--eager`` adds this tree's solver with its compiled step loops turned off
(:func:`rhddp.ddp.step_kernels.disabled`).

    OMP_WAIT_POLICY=PASSIVE python benchmarks/bench_generic.py --baseline 1212880 --eager
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
Q_MODELS = ("collocation", "derivatives")


def _setup(eager: bool):
    """The problem, its start and a function solving it with a Q-model (a closure)."""
    import torch

    from rhddp.cartpole import CartPoleSwingUp, angle_error, hanging
    from rhddp.ddp import DDPSettings, solve

    B, N = 4, 60
    problem = CartPoleSwingUp()
    x0 = hanging(B)
    g = torch.Generator().manual_seed(0)
    U0 = 0.1 * torch.randn(B, N, 1, generator=g, dtype=torch.float64)

    def run(q_model: str, iterations: int) -> dict:
        import contextlib

        off = contextlib.nullcontext()
        if eager:
            from rhddp.ddp.step_kernels import disabled

            off = disabled()
        settings = DDPSettings(q_model=q_model, max_iterations=iterations)
        with off:
            t = time.perf_counter()
            res = solve(problem, x0, U0, settings)
            wall = time.perf_counter() - t
        return {"q_model": q_model, "wall_s": wall, "iterations": int(res.iterations.max()),
                "iterations_each": res.iterations.tolist(),
                "angle_error_rad": float(angle_error(res.X[:, -1, 1]).max()),
                "status": [s.name for s in res.status],
                "total_reward": res.total_reward.tolist()}

    return run


def serve(args) -> None:
    """A worker: one warm-up solve per Q-model (its time reported as ``first``), then one
    timed solve per Q-model name read from stdin, each answered with a JSON line."""
    run = _setup(args.eager_worker)
    first = {q: run(q, args.iterations)["wall_s"] for q in args.q_models}
    print(json.dumps(first), flush=True)
    for line in sys.stdin:
        print(json.dumps(run(line.strip(), args.iterations)), flush=True)


class _Worker:
    def __init__(self, tree: Path, args, eager: bool = False) -> None:
        cmd = [sys.executable, str(Path(__file__).resolve()), "--worker",
               "--iterations", str(args.iterations), "--q-models", *args.q_models]
        if eager:
            cmd.append("--eager-worker")
        env = dict(os.environ, PYTHONPATH=str(tree), TQDM_DISABLE="1")
        env.setdefault("OMP_WAIT_POLICY", "PASSIVE")
        self.proc = subprocess.Popen(cmd, cwd=tree, env=env, stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True)
        self.first = self._answer()

    def _answer(self):
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"worker {self.proc.args} failed (exit {self.proc.wait()})")
        return json.loads(line)

    def solve(self, q_model: str) -> dict:
        self.proc.stdin.write(q_model + "\n")
        self.proc.stdin.flush()
        return self._answer()

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait()


def _summary(first: dict, runs: list[dict], q_model: str) -> dict:
    mine = [r for r in runs if r["q_model"] == q_model]
    wall = statistics.median(r["wall_s"] for r in mine)
    last = mine[-1]
    return {**last, "first_s": first[q_model], "times_s": [r["wall_s"] for r in mine],
            "wall_s": wall, "ms_per_iteration": 1e3 * wall / max(last["iterations"], 1)}


def _baseline_tree(rev: str, where: Path) -> Path:
    tree = where / "baseline"
    subprocess.run(["git", "worktree", "add", "--detach", str(tree), rev], cwd=ROOT,
                   check=True, capture_output=True)
    target = tree / "rhddp" / "cartpole"
    shutil.rmtree(target, ignore_errors=True)
    shutil.copytree(ROOT / "rhddp" / "cartpole", target,
                    ignore=shutil.ignore_patterns("__pycache__", "system.py"))
    return tree


def _table(rows: dict[str, list[dict]]) -> str:
    head = (f"{'solver':<12} {'Q-model':<12} {'iters':>5} {'angle err':>10} {'first s':>8} "
            f"{'wall s':>8} {'ms/iter':>8}")
    lines = [head, "-" * len(head)]
    for name, results in rows.items():
        for r in results:
            lines.append(f"{name:<12} {r['q_model']:<12} {r['iterations']:>5d} "
                         f"{r['angle_error_rad']:>10.4f} {r['first_s']:>8.2f} "
                         f"{r['wall_s']:>8.3f} {r['ms_per_iteration']:>8.2f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--iterations", type=int, default=200, help="max DDP iterations")
    ap.add_argument("--repeats", type=int, default=3,
                    help="timed solves per solver after a warm-up, interleaved")
    ap.add_argument("--q-models", nargs="+", default=list(Q_MODELS), choices=Q_MODELS)
    ap.add_argument("--baseline", metavar="REV", help="also run git revision REV's solver")
    ap.add_argument("--eager", action="store_true",
                    help="also run this tree with the compiled step loops off")
    ap.add_argument("--out", type=Path, help="write the results as JSON here")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--eager-worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        serve(args)
        return
    tmp = None
    workers: dict[str, _Worker] = {}
    try:
        workers["this tree"] = _Worker(ROOT, args)
        if args.eager:
            workers["this, eager"] = _Worker(ROOT, args, eager=True)
        if args.baseline:
            tmp = Path(tempfile.mkdtemp(prefix="bench_generic_"))
            tree = _baseline_tree(args.baseline, tmp)
            rev = subprocess.run(["git", "rev-parse", "--short", args.baseline], cwd=ROOT,
                                 capture_output=True, text=True, check=True).stdout.strip()
            workers[f"base {rev}"] = _Worker(tree, args)
        # interleaved: every repeat runs each solver once, so all see the same machine load
        runs: dict[str, list[dict]] = {name: [] for name in workers}
        for _ in range(args.repeats):
            for q in args.q_models:
                for name, w in workers.items():
                    runs[name].append(w.solve(q))
        rows = {name: [_summary(w.first, runs[name], q) for q in args.q_models]
                for name, w in workers.items()}
    finally:
        for w in workers.values():
            w.close()
        if tmp is not None:
            subprocess.run(["git", "worktree", "remove", "--force", str(tmp / "baseline")],
                           cwd=ROOT, check=False, capture_output=True)
            shutil.rmtree(tmp, ignore_errors=True)
    print(_table(rows))
    names = list(rows)
    for other in names[1:]:
        for new, old in zip(rows[names[0]], rows[other], strict=True):
            wall = old["wall_s"] / new["wall_s"]
            per = old["ms_per_iteration"] / new["ms_per_iteration"]
            print(f"{other} / this tree, {new['q_model']}: wall {wall:.1f}x, "
                  f"per iteration {per:.1f}x")
    if args.out:
        args.out.write_text(json.dumps({"command": " ".join(sys.argv), "results": rows},
                                       indent=1) + "\n")


if __name__ == "__main__":
    main()
