"""The kernels' threads: one and two threads of the compiled 10-link kernels, this checkout
against a baseline revision in the same run (default: the last one whose kernels threaded
through numba ``parallel=True`` loops; these thread through ``rhddp._threads.run_parallel``).

Calls, internal coordinates, float64: one blocked step of 4096 states, one collocation cloud
(N = 40 steps × 561 points = 22,440 states) and the complex-step Jacobians of 256 states.
Each tree runs in its own subprocess (importing ``rhddp`` from the baseline's git worktree or
from this checkout), the trees interleaved ``--repeats`` times; a cell is the median
wall-clock ms of 15 calls after two untimed ones (the first compiles or loads the kernels;
``_common.median_time``),
the median over the repeats. The 10-link step's one-thread throughput of each subprocess is
printed beside them.

    OMP_WAIT_POLICY=PASSIVE .venv/bin/python benchmarks/bench_threads.py
        [--baseline-rev 937f7d9] [--repeats 2] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

from _common import median_time, set_threads

#: The last revision whose kernels threaded through numba ``parallel=True`` loops.
BASELINE_REV = "937f7d9"
CALLS = ("step 4096", "cloud 22,440", "Jacobians 256")


def measure() -> dict:
    """This process's medians (ms) of each call at one and two threads, and the throughput."""
    import numpy as np

    import rhddp
    from rhddp.swimmer import Swimmer

    k = Swimmer(10).kernel
    n, m = 23, 9
    rng = np.random.default_rng(0)
    X, U = 0.1 * rng.normal(size=(4096, n)), 0.1 * rng.normal(size=(4096, m))
    XN, UN = 0.1 * rng.normal(size=(1, 41, n)), 0.1 * rng.normal(size=(1, 40, m))
    offs = 1e-3 * rng.normal(size=(561, n + m))
    calls = dict(zip(CALLS, (lambda: k.step(X, U, internal=True),
                             lambda: k.cloud_residuals(XN, UN, offs, internal=True),
                             lambda: k.step_jacobian(X[:256], U[:256], internal=True)),
                     strict=True))
    out: dict = {}
    for threads in (1, 2):
        set_threads(threads)
        for name, fn in calls.items():
            fn()  # compiles or loads the kernels
            out[f"{name} @{threads}"] = 1e3 * median_time(fn, 15)
    out["throughput"] = 4096 / (out["step 4096 @1"] * 1e-3)
    out["rhddp"] = rhddp.__file__  # which tree this process imported
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline-rev", default=BASELINE_REV)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--out", default=None, help="also write the table here (markdown)")
    ap.add_argument("--measure", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.measure:
        print(json.dumps(measure()))
        return
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_deadline import baseline_tree

    trees = {f"baseline ({args.baseline_rev})": baseline_tree(args.baseline_rev),
             "rhddp (this checkout)": Path(__file__).resolve().parent.parent}
    runs: dict[str, list[dict]] = {name: [] for name in trees}
    for _ in range(args.repeats):
        for name, tree in trees.items():
            env = {**os.environ, "PYTHONPATH": str(tree), "OMP_WAIT_POLICY": "PASSIVE"}
            done = subprocess.run([sys.executable, __file__, "--measure"], env=env, check=True,
                                  capture_output=True, text=True, cwd=tree)
            result = json.loads(done.stdout.strip().splitlines()[-1])
            where = Path(result.pop("rhddp")).resolve()
            if not where.is_relative_to(tree.resolve()):
                raise SystemExit(f"{name}: imported rhddp from {where}, not from {tree}")
            runs[name].append(result)
    head = "| tree | 10-link step, one thread (steps/s) | " + " | ".join(
        f"{c}: 1 / 2 threads (ms)" for c in CALLS) + " |"
    lines = [f"10-link kernels, internal coordinates, float64; medians of {args.repeats} "
             "interleaved repeats of 15 calls each.", "", head,
             "|---|---|" + "---|" * len(CALLS)]
    for name, rs in runs.items():
        med = {key: statistics.median(r[key] for r in rs) for key in rs[0]}
        cells = [f"{med[f'{c} @1']:.2f} / {med[f'{c} @2']:.2f}" for c in CALLS]
        lines.append(f"| {name} | {med['throughput']:.3g} | " + " | ".join(cells) + " |")
    text = "\n".join(lines) + "\n"  # not _common.report: its "threads: N" header is one count
    print(text, end="")
    if args.out:
        Path(args.out).write_text(text)

if __name__ == "__main__":
    main()
