"""A sweep of divergence-study runs with this checkout against a baseline revision, on the same
machine one after the other: the runs' own seconds per link count, whether every run's
outcome (reached and diverged fractions) is the same, and the seconds the launching process
spends on the study's 810 jobs before the first starts (the pipeline callback's validation,
Hydra's basic sweeper's check; ``--validation-only``: only those).

    python benchmarks/bench_study_sweep.py --baseline-rev 8a78800 [--links 5 10]
        [--sizes 11 21 41] [--store outputs/store] [--validation-only] [--out FILE]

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
# What the launching process does before the first job starts, timed: the pipeline
# callback's validation of every job, then Hydra's basic sweeper's own check of the jobs
# (validate_batch_is_legal, which composes each job again where nothing skips it)
VALIDATE = """
import os, time
from types import SimpleNamespace
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
import experiments.callbacks as cb
with initialize_config_dir(version_base="1.3", config_dir=os.path.abspath("conf")):
    # imported after Hydra's plugin scan, which executes the module again: its class is the
    # one Hydra instantiates (and the callback patches)
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    m = compose("config", overrides=["experiment=divergence_study", "sweep=divergence_study",
                                     "out_dir=" + os.environ["BENCH_OUT"]],
                return_hydra_config=True)
    c = cb.PipelineCallback()
    t = time.perf_counter()
    c.on_multirun_start(m)
    t1 = time.perf_counter()
    sweeper = SimpleNamespace(hydra_context=SimpleNamespace(
        config_loader=GlobalHydra.instance().hydra.config_loader), config=m)
    BasicSweeper.validate_batch_is_legal(sweeper, cb.sweep_jobs(m))
    print(t1 - t, time.perf_counter() - t1)
    c.on_multirun_end(m)
"""


def run_tree(tree: Path, jobs: list[str], store: str, out: Path, sweep: bool = True
             ) -> tuple[dict, tuple[float, float]]:
    """The sweep in ``tree`` (``sweep=False``: none): ``{run name: done.json}``, and the
    seconds of the callback's validation and of Hydra's check (:data:`VALIDATE`)."""
    env = {**os.environ, "TQDM_DISABLE": "1", "OMP_WAIT_POLICY": "PASSIVE",
           "PYTHONPATH": str(tree)}
    done = {}
    if sweep:
        py = [sys.executable, "-m", "experiments.run"]
        common = ["experiment=divergence_study", f"runtime.store={store}", "runtime.threads=1"]
        subprocess.run([*py, *common, "swimmer.n_links=3", "library.size=1",
                        f"out_dir={out}/warm"], cwd=tree, env=env, check=True,
                       capture_output=True)
        subprocess.run([*py, "-m", *common, *jobs, f"out_dir={out}/sweep"], cwd=tree, env=env,
                       check=True, capture_output=True)
        done = {p.parent.name: json.loads(p.read_text())
                for p in (out / "sweep" / "run" / "divergence_study").glob("*/done.json")}
    val = subprocess.run([sys.executable, "-c", VALIDATE], cwd=tree, capture_output=True,
                         text=True, check=True, env={**env, "BENCH_OUT": str(out / "val")})
    callback, hydra = map(float, val.stdout.strip().splitlines()[-1].split())
    return done, (callback, hydra)


def _runs_table(a, trees, base: dict, new: dict) -> tuple[list[str], list[str], bool]:
    """The runs' seconds per link count and by whether a run had a diverged episode, and
    whether every run's outcome is the same in both trees."""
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
    return head, lines, same


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline-rev", required=True)
    ap.add_argument("--links", type=int, nargs="+", default=[5, 10])
    ap.add_argument("--sizes", type=int, nargs="+", default=[11, 21, 41])
    ap.add_argument("--store", default=str(REPO / "outputs" / "store"))
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--validation-only", action="store_true",
                    help="time only what the launching process does before the first job")
    a = ap.parse_args()
    import numba
    import torch
    from bench_deadline import baseline_tree

    from rhddp.swimmer import Swimmer

    torch.set_num_threads(1)
    numba.set_num_threads(1)
    kernel = 1.0 / sorted(step_times(Swimmer(10), False, 5))[2]
    jobs = ["swimmer.n_links=" + ",".join(map(str, a.links)), "library.seed=0",
            "library.base=ahead", "library.size=" + ",".join(map(str, a.sizes)),
            "limits=none,angular_velocity", "evaluate.metric=folded,wrapped"]
    trees = {f"baseline ({a.baseline_rev})": baseline_tree(a.baseline_rev),
             "this checkout": REPO}
    got = {}
    with tempfile.TemporaryDirectory() as tmp:
        for i, (name, tree) in enumerate(trees.items()):
            tic = time.perf_counter()
            got[name] = run_tree(tree, jobs, a.store, Path(tmp) / str(i),
                                 sweep=not a.validation_only)
            print(f"{name}: {time.perf_counter() - tic:.0f} s", flush=True)
    (base, vb), (new, vn) = got.values()
    tail = [f"before the first of the study's 810 jobs starts (seconds): the pipeline "
            f"callback's validation {vb[0]:.1f} against {vn[0]:.1f}, Hydra's basic sweeper's "
            f"check of the jobs {vb[1]:.1f} against {vn[1]:.1f}"]
    head, lines = [], []
    if not a.validation_only:
        head, lines, same = _runs_table(a, trees, base, new)
        tail.insert(0, "every run's reached and diverged fractions the same: "
                    + ("yes" if same else "NO"))
    report([[f"10-link RK4 kernel: {kernel:.2e} steps/s (one thread, this run)"],
            *([head, lines] if lines else []), tail], 1, str(a.out) if a.out else None)


if __name__ == "__main__":
    main()
