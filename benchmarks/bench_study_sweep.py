"""A sweep of divergence-study runs with this checkout against a baseline revision, on the same
machine one after the other: the runs' own seconds per link count, whether every run's
outcome (reached and diverged fractions) is the same, and the seconds the launching process
takes to validate the study's 810 jobs.

    python benchmarks/bench_study_sweep.py --baseline-rev 8a78800 [--links 5 10]
        [--sizes 11 21 41] [--store outputs/store] [--out FILE]

The jobs: ``experiment=divergence_study``, library seed 0, base ahead, the given link counts
and sizes, no limits and the angular-velocity limit, the folded and wrapped metrics (24 runs
by default), every library read from the trajectory store (``--store``: only the evaluations,
blow-up checks included, are timed; the store must hold the study's libraries, as after
``python -m analysis.studies.divergence``). Each tree runs them with ``python -m
experiments.run -m`` on the basic launcher (one process) from its own directory (the
baseline's git worktree), after an untimed warm-up run (its numba compilations); the 10-link
kernel's RK4 throughput of this run is printed beside the times.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import report, step_times

REPO = Path(__file__).resolve().parent.parent
VALIDATE = """
import os, time
from hydra import compose, initialize_config_dir
import experiments.callbacks as cb
with initialize_config_dir(version_base="1.3", config_dir=os.path.abspath("conf")):
    m = compose("config", overrides=["experiment=divergence_study", "sweep=divergence_study",
                                     "out_dir=" + os.environ["BENCH_OUT"]],
                return_hydra_config=True)
    c = cb.PipelineCallback()
    t = time.perf_counter()
    c.on_multirun_start(m)
    print(time.perf_counter() - t)
    c.on_multirun_end(m)
"""


def _tree(rev: str) -> Path:
    path = Path(tempfile.gettempdir()) / f"rhddp-bench-{rev}"
    if not path.is_dir():
        subprocess.run(["git", "worktree", "add", "-f", str(path), rev], cwd=REPO, check=True,
                       capture_output=True)
    return path


def run_tree(tree: Path, jobs: list[str], store: str, out: Path) -> tuple[dict, float]:
    """The sweep in ``tree``: ``{run name: done.json}`` and the validation seconds."""
    env = {**os.environ, "TQDM_DISABLE": "1", "OMP_WAIT_POLICY": "PASSIVE",
           "PYTHONPATH": str(tree)}
    py = [sys.executable, "-m", "experiments.run"]
    common = ["experiment=divergence_study", f"runtime.store={store}", "runtime.threads=1"]
    subprocess.run([*py, *common, "swimmer.n_links=3", "library.size=1",
                    f"out_dir={out}/warm"], cwd=tree, env=env, check=True, capture_output=True)
    subprocess.run([*py, "-m", *common, *jobs, f"out_dir={out}/sweep"], cwd=tree, env=env,
                   check=True, capture_output=True)
    done = {p.parent.name: json.loads(p.read_text())
            for p in (out / "sweep" / "run" / "divergence_study").glob("*/done.json")}
    val = subprocess.run([sys.executable, "-c", VALIDATE], cwd=tree, capture_output=True,
                         text=True, check=True, env={**env, "BENCH_OUT": str(out / "val")})
    return done, float(val.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline-rev", required=True)
    ap.add_argument("--links", type=int, nargs="+", default=[5, 10])
    ap.add_argument("--sizes", type=int, nargs="+", default=[11, 21, 41])
    ap.add_argument("--store", default=str(REPO / "outputs" / "store"))
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args()
    import numba
    import torch

    from rhddp.swimmer import Swimmer

    torch.set_num_threads(1)
    numba.set_num_threads(1)
    kernel = 1.0 / sorted(step_times(Swimmer(10), False, 5))[2]
    jobs = ["swimmer.n_links=" + ",".join(map(str, a.links)), "library.seed=0",
            "library.base=ahead", "library.size=" + ",".join(map(str, a.sizes)),
            "limits=none,angular_velocity", "evaluate.metric=folded,wrapped"]
    trees = {f"baseline ({a.baseline_rev})": _tree(a.baseline_rev), "this checkout": REPO}
    got = {}
    with tempfile.TemporaryDirectory() as tmp:
        for i, (name, tree) in enumerate(trees.items()):
            tic = time.perf_counter()
            got[name] = run_tree(tree, jobs, a.store, Path(tmp) / str(i))
            print(f"{name}: {time.perf_counter() - tic:.0f} s", flush=True)
    (base, vb), (new, vn) = got.values()
    same = sorted(base) == sorted(new) and all(
        (base[k]["reached_fraction"], base[k]["diverged_fraction"])
        == (new[k]["reached_fraction"], new[k]["diverged_fraction"]) for k in base)
    head = [f"divergence-study runs, library seed 0, base ahead, sizes {a.sizes}, limits none "
             "and angular velocity, metrics folded and wrapped; the runs' own seconds "
             "(done.json), summed"]
    lines = [f"| links | runs | {' | '.join(trees)} | ratio |", "|---:|---:|---:|---:|---:|"]

    def total(done, d, div=None):
        return sum(v["wall_time_s"] for k, v in done.items() if f"swimmer.n_links={d}_" in k
                   and (div is None or (v["diverged_fraction"] > 0) == div))

    for d in a.links:
        tb, tn = total(base, d), total(new, d)
        runs = sum(f"swimmer.n_links={d}_" in k for k in base)
        lines.append(f"| {d} | {runs} | {tb:.1f} | {tn:.1f} | {tb / tn:.2f}x |")
    for div in (True, False):
        tb = sum(total(base, d, div) for d in a.links)
        tn = sum(total(new, d, div) for d in a.links)
        n = sum((v["diverged_fraction"] > 0) == div for v in base.values())
        lines.append(f"| runs {'with' if div else 'without'} a diverged episode | {n} | "
                     f"{tb:.1f} | {tn:.1f} | {tb / max(tn, 1e-9):.2f}x |")
    tail = [f"every run's reached and diverged fractions the same: {'yes' if same else 'NO'}",
            f"validating the study's 810 jobs (the pipeline callback): {vb:.1f} s against "
            f"{vn:.1f} s"]
    report([[f"10-link RK4 kernel: {kernel:.2e} steps/s (one thread, this run)"], head, lines,
            tail], 1, str(a.out) if a.out else None)


if __name__ == "__main__":
    main()
