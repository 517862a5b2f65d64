"""What a larger 10-link library costs: build time and nearest-neighbour time against its size
(docs/studies/library_growth.md).

    python benchmarks/bench_library_growth.py [--links 10] [--seed 0]
        [--sizes 1 6 11 21 41 81 161 321] [--out outputs] [--trajectories 4] [--repeats 5]
        [--threads 1] [--write FILE]

The libraries are the runs' (``sweep=divergence_study`` up to 41 trajectories, then
``sweep=library_growth``; base ahead, read back through the trajectory store with
:func:`experiments.readers.run_library`, so nothing is rebuilt); a size without a finished run
is skipped. Per size:

- ``lookup``: one :meth:`TrajectoryLibrary.nearest` call on 256 states (the library's own
  points, shifted), median of ``--repeats``;
- ``control``: one :class:`rhddp.controller.LibraryController` call on the same states (the
  lookup, the policy and the folded difference), median of ``--repeats``;
- ``episodes``: the study's 256 episodes of 400 steps in closed loop without limits and
  without the blow-up check (one call of :func:`experiments.pipeline.evaluate`, after one
  untimed call): what each refinement round (64 such episodes) and each evaluation cost;

and, independent of the size, ``per trajectory``: ``--trajectories`` new rest-start
trajectories (150 receding steps, horizon 40) solved in one batch without the store, divided
by their number. A library of ``S`` trajectories grown through ``R`` size steps costs about
``S × per trajectory + R × (64/256) × episodes``. The 10-link kernel's RK4 throughput of this
run is printed beside the times. With ``--write FILE.md`` the numbers also go to
``FILE.json`` (the growth figure's, ``analysis/library_growth.py``).

``--kdtree-sizes``: for these sizes, the same episodes (without the pipeline's bounds) with
the library's search forced to the KD-tree and left to ``method="auto"`` (the compiled
search up to ``rhddp.library._COMPILED_BRUTE_MAX`` points), one timed call each, and
whether both gave the same torques: why the compiled search serves the grown libraries.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

from _common import median_time, report, set_threads, step_times


def _library(out: Path, links: int, seed: int, size: int):
    from experiments.readers import finished_runs, run_config, run_library

    for sweep in ("divergence_study", "library_growth"):
        for r in finished_runs([out / "run" / sweep]):
            if f"library.size={size}," not in r.name or f"library.seed={seed}," not in r.name:
                continue  # (the run key names both; reading every config takes minutes)
            c = run_config(r)
            if (c.swimmer.n_links, c.library.seed, c.library.size, c.library.base) == \
                    (links, seed, size, "ahead") and c.library.limits.angular_velocity is None:
                # the study's episodes without limits or the blow-up check (what the grid's
                # plainest run does), with the nearest point's controller, whatever the run
                # found first had (evaluate.k, .targets, .target_weight, .metric)
                free = dataclasses.replace(c.evaluate.limits, torque=None, angular_velocity=None)
                ev = dataclasses.replace(c.evaluate, blow_up_factor=None, limits=free, k=1,
                                         targets=None, target_weight=1.0, metric="folded")
                return run_library(r)[0], dataclasses.replace(c, evaluate=ev)
    return None, None


def _search_methods(c, sw, lib, size: int) -> dict:
    """The run's episodes with ``method="auto"`` and with ``method="kdtree"``: one timed call
    each (after an untimed one with auto), and whether the torques agree."""
    import torch

    from experiments.pipeline import _draw
    from rhddp.controller import LibraryController
    from rhddp.simulate import simulate

    x0, _, schedule = _draw(c, sw)
    got = {}
    for method in ("auto", "auto", "kdtree"):
        ctl = LibraryController(lib, method=method, metric=c.evaluate.metric)
        tic = time.perf_counter()
        sim = simulate(sw, ctl, x0, schedule, c.evaluate.steps)
        got[method] = (time.perf_counter() - tic, sim.actions)
    return {"size": size, "points": len(lib), "auto_s": round(got["auto"][0], 2),
            "kdtree_s": round(got["kdtree"][0], 2),
            "same_torques": bool(torch.allclose(got["auto"][1], got["kdtree"][1], rtol=0.0,
                                                atol=0.0, equal_nan=True))}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--links", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 6, 11, 21, 41, 81, 161, 321])
    ap.add_argument("--out", type=Path, default=Path("outputs"))
    ap.add_argument("--trajectories", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--kdtree-sizes", type=int, nargs="*", default=[])
    ap.add_argument("--write", default=None)
    a = ap.parse_args(argv)
    for name in ("trajectories", "repeats", "threads"):
        if getattr(a, name) < 1:
            ap.error(f"--{name} must be >= 1, got {getattr(a, name)}")
    set_threads(a.threads)
    import torch

    from experiments.config import receding_settings, run_swimmer
    from experiments.pipeline import evaluate
    from rhddp.controller import LibraryController
    from rhddp.receding import receding_horizon
    from rhddp.swimmer import Swimmer
    from rhddp.swimmer.tasks import library_tasks

    kernel = 1.0 / float(torch.tensor(step_times(Swimmer(10), False, 5)).median())
    rows, spec, data, trees = [], None, [], []
    for size in a.sizes:
        lib, c = _library(a.out.resolve(), a.links, a.seed, size)
        if lib is None:
            print(f"size {size}: no finished run, skipped", file=sys.stderr)
            continue
        spec = c
        g = torch.Generator().manual_seed(0)
        pick = torch.randint(len(lib), (256,), generator=g)
        z = lib.z[pick] + 0.05 * torch.randn(256, lib.z.shape[1], generator=g, dtype=lib.z.dtype)
        ctl = LibraryController(lib)
        look = median_time(lambda lib=lib, z=z: lib.nearest(z), repeats=a.repeats)
        control = median_time(lambda ctl=ctl, z=z: ctl(z), repeats=a.repeats)
        sw = run_swimmer(c)
        evaluate(c, sw, lib)  # untimed: the compiled search's first call
        tic = time.perf_counter()
        evaluate(c, sw, lib)
        episodes = time.perf_counter() - tic
        rows.append(f"| {size} | {len(lib)} | {1e3 * look:.2f} | {1e3 * control:.2f} | "
                    f"{episodes:.1f} |")
        if size in a.kdtree_sizes:
            trees.append(_search_methods(c, sw, lib, size))
            print(trees[-1], flush=True)
        data.append({"size": size, "points": len(lib), "lookup_ms": round(1e3 * look, 3),
                     "control_ms": round(1e3 * control, 3), "episodes_s": round(episodes, 2)})
        print(rows[-1], flush=True)
    if spec is None:
        raise SystemExit(f"no finished runs of the sizes {a.sizes} under {a.out}/run")
    sw = run_swimmer(spec)
    st = receding_settings(spec)
    x0, tg, seeds = library_tasks(sw, a.trajectories, st, seed=10_000 + a.seed)
    x0, tg, seeds = x0[1:], tg[1:], seeds[1:]  # the rest starts, not the base
    tic = time.perf_counter()
    receding_horizon(sw, x0, tg, st, task_seeds=seeds)
    per = (time.perf_counter() - tic) / a.trajectories
    head = [f"{a.links}-link libraries of seed {a.seed} (base ahead), {a.threads} thread(s); "
            f"the 10-link kernel at {kernel:.3g} RK4 steps/s in this run",
            "", "| trajectories | points | lookup of 256 states (ms) | controller on 256 "
            "states (ms) | 256 episodes of 400 steps (s) |", "|---:|---:|---:|---:|---:|",
            *rows, "", f"Per trajectory (a batch of {a.trajectories} rest starts, "
            f"{st.steps} receding steps, horizon {st.horizon}): {per:.1f} s."]
    if trees:
        head += ["", "The same episodes with the search forced to the KD-tree (no bounds, one "
                 "timed call each):", "", "| trajectories | points | compiled search (s) | "
                 "KD-tree (s) | KD-tree / compiled | same torques |", "|---:|---:|---:|---:|"
                 "---:|---|", *(f"| {t['size']} | {t['points']} | {t['auto_s']:.1f} | "
                               f"{t['kdtree_s']:.1f} | {t['kdtree_s'] / t['auto_s']:.1f} | "
                               f"{t['same_torques']} |" for t in trees)]
    cmd = "python benchmarks/bench_library_growth.py " + " ".join(
        sys.argv[1:] if argv is None else argv)
    report([[*head, "", f"Command: `{cmd}`"]], a.threads, a.write)
    if a.write:
        Path(a.write).with_suffix(".json").write_text(json.dumps({
            "links": a.links, "seed": a.seed, "threads": a.threads, "kernel_steps_s": kernel,
            "per_trajectory_s": round(per, 2), "trajectories": a.trajectories,
            "receding_steps": st.steps, "horizon": st.horizon,
            "episodes": spec.evaluate.episodes, "lookup_states": 256,
            "rows": data, "kdtree": trees, "command": cmd}, indent=1) + "\n")


if __name__ == "__main__":
    main()
