"""One divergence-study evaluation (``experiment=divergence_study``: 256 closed-loop episodes of
400 steps with two surprise target jumps) per library size, with this checkout's
nearest-neighbour search against a baseline revision's in the same run (default: the last
before the compiled search, ``rhddp/_nearest.py``), and whether both give the same episodes.

    python benchmarks/bench_study_eval.py [--links 10] [--sizes 1 6 11 21 41] [--seed 0]
        [--metric wrapped] [--baseline-rev d5e87f1] [--repeats 1] [--threads 1]
        [--store DIR] [--out FILE]

The libraries are the study's (``library.grow``, half of each size step refined), built once
through a trajectory store (``--store``, default a directory under the temp dir, reused) that
both trees read, so only the evaluation is timed. Each tree's evaluations run in a subprocess
importing ``rhddp`` from it (the baseline's git worktree, or this checkout). Wall seconds per
evaluation, median of ``--repeats`` after one untimed call; the 10-link kernel's RK4
throughput of this run is printed beside them.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import median_time, report, set_threads, step_times

BASELINE_REV = "d5e87f1"
REPO = Path(__file__).resolve().parent.parent


def _spec(links: int, size: int, seed: int, metric: str, store: str):
    from analysis.jobs import compose_config
    from experiments.config import validate

    return validate(compose_config("run", [
        "experiment=divergence_study", f"swimmer.n_links={links}", f"library.size={size}",
        f"library.seed={seed}", f"evaluate.metric={metric}", f"runtime.store={store}"]))


def child(job: dict) -> dict:
    """Build (from the store) and evaluate one library; the timings and a digest of the
    episodes (nearest-neighbour indices, divergence, reach)."""
    from experiments import pipeline as pl
    from experiments.config import make_swimmer

    set_threads(job["threads"])
    spec = _spec(job["links"], job["size"], job["seed"], job["metric"], job["store"])
    sw = make_swimmer(spec.swimmer)
    lib, _ = pl.build(spec, sw)
    out = {}

    def run():
        out["ev"] = pl.evaluate(spec, sw, lib)

    t = median_time(run, job["repeats"])
    sim = out["ev"].sim
    digest = hashlib.sha256(sim.index.numpy().tobytes() + sim.reason.numpy().tobytes())
    m = pl.evaluation_summary(spec, out["ev"])
    return {"seconds": t, "points": len(lib), "digest": digest.hexdigest()[:16],
            "diverged": m["diverged_fraction"], "reached": m["reached_fraction"]}


def in_tree(tree: Path, job: dict) -> dict:
    env = {**os.environ, "PYTHONPATH": f"{tree}:{REPO / 'benchmarks'}"}
    res = subprocess.run([sys.executable, __file__, "--child", json.dumps(job)], check=True,
                         capture_output=True, text=True, env=env, cwd=tree)
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--links", type=int, default=10)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 6, 11, 21, 41])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--metric", default="wrapped")
    ap.add_argument("--baseline-rev", default=BASELINE_REV)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--store", default=str(Path(tempfile.gettempdir()) / "rhddp-bench-store"))
    ap.add_argument("--out", default=None)
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(child(json.loads(args.child))))
        return
    from bench_deadline import baseline_tree

    import rhddp

    set_threads(1)
    ts = step_times(rhddp.Swimmer(10), True, 5)
    throughput = 1.0 / sorted(ts)[len(ts) // 2]
    trees = {f"baseline ({args.baseline_rev})": baseline_tree(args.baseline_rev),
             "this checkout": REPO}
    lines = [f"10-link RK4 kernel: {throughput:.3g} steps/s (one thread, this run)", "",
             f"{args.links} links, library seed {args.seed}, metric {args.metric}, "
             "256 episodes x 400 steps; wall seconds per evaluation", "",
             "| library size | points | " + " | ".join(trees) + " | ratio | same episodes |",
             "|---:|---:|" + "---:|" * len(trees) + "---:|---|"]
    for size in args.sizes:
        job = {"links": args.links, "size": size, "seed": args.seed, "metric": args.metric,
               "store": args.store, "repeats": args.repeats, "threads": args.threads}
        tic = time.perf_counter()
        got = {name: in_tree(tree, job) for name, tree in trees.items()}
        base, new = (got[k] for k in trees)
        same = base["digest"] == new["digest"]
        lines.append(f"| {size} | {new['points']:,} | "
                     + " | ".join(f"{g['seconds']:.2f}" for g in got.values())
                     + f" | {base['seconds'] / new['seconds']:.1f}x | {'yes' if same else 'NO'} |")
        print(lines[-1], f"({time.perf_counter() - tic:.0f} s)",
              "" if same else f"digests {base['digest']} {new['digest']}", flush=True)
    report([lines], args.threads, args.out)


if __name__ == "__main__":
    main()
