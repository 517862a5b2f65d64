"""Branch trajectories against rest starts on the divergence study's episodes
(docs/studies/divergence.md): does a library whose extras partly start on other trajectories,
swimming, reach and diverge differently from one whose extras all start at rest?

    python -m analysis.studies.divergence.branch_check --links 10 [--seeds 0 1 2]
        [--out outputs/analysis/branch-check]

For each library seed: the study's three base trajectories (target 5 m ahead, aside, behind)
and 20 rest-start extras (:func:`.libraries.pooled` with sizes 1 and 21, 150
receding steps, kept in ``<out>/lib_d<links>_s<seed>.npz``; the 20 are drawn anew, not the
study's first 20 of 40), and 10 branch trajectories, each started on one of the first 10
extras drawn uniformly (one :func:`rhddp.swimmer.tasks.branch_tasks` call, steps >= 20, seed
``SeedSequence([seed, 1])``; ``<out>/branch_d<links>_s<seed>.npz``). This is the rule before
:func:`rhddp.swimmer.tasks.branch_starts`, which ``build_library`` uses now (branch ``j`` on the
first ``j + 1`` rest starts); it was kept so that the numbers in docs/studies/divergence.md
reproduce.
Per base, two libraries of 21 trajectories: *rest* (base + the 20 rest extras) and *branch*
(base + the first 10 rest extras + the 10 branches), each on the study's 256 surprise-jump
episodes, without limits and under the 2 rad/s angular-velocity limit. Writes
``<out>/d<links>_s<seed>.json`` per seed (a finished seed is reused) and prints the pooled and
per-seed tables as JSON.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

BASES = ("ahead", "aside", "behind")


def _branch_library(sw, st, lib_all, seed: int, path: Path):
    import numpy as np
    import torch

    from rhddp.library import TrajectoryLibrary
    from rhddp.receding import receding_horizon
    from rhddp.swimmer.coordinates import from_internal
    from rhddp.swimmer.system import swimmer_metadata
    from rhddp.swimmer.tasks import branch_tasks

    if path.is_file():
        return TrajectoryLibrary.load(path)
    # the first 10 rest extras' plant states, placed at the origin (the kept models are in
    # internal coordinates, so the pose does not matter): (10, steps, n)
    z = torch.stack([lib_all.z[lib_all.trajectory == j] for j in range(3, 13)])
    x, _ = from_internal(sw, z.to(sw.dtype))
    branch_seed = int(np.random.SeedSequence([int(seed), 1]).generate_state(1)[0])
    xb, tb = branch_tasks(sw, x, 10, seed=branch_seed, min_step=20)
    lib = receding_horizon(sw, xb, tb, st).to_library(swimmer_metadata(sw, cx=st.cx, cu=st.cu))
    lib.save(path)
    return lib


def run_seed(d: int, seed: int, out: Path) -> dict:
    import torch

    from analysis.studies.divergence.episodes import run_episodes
    from analysis.studies.divergence.libraries import pooled
    from analysis.studies.divergence.study import LIMITS, Study

    path = out / f"d{d}_s{seed}.json"
    if path.is_file():
        return json.loads(path.read_text())
    torch.set_num_threads(1)
    tic = time.perf_counter()
    sw, spec, st, lib_all, _ = pooled(dataclasses.replace(Study(), sizes=(1, 21), branches=False),
                                   d, seed, out)
    blib = _branch_library(sw, st, lib_all, seed, out / f"branch_d{d}_s{seed}.npz")
    rows = []
    for bi, base in enumerate(BASES):
        libs = {"rest": lib_all.subset([bi, *range(3, 23)]),
                "branch": lib_all.subset([bi, *range(3, 13)]).merge(blib)}
        for kind, lib in libs.items():
            for label, torque, angvel in LIMITS[:2]:
                e = run_episodes(spec, sw, lib, (label, torque, angvel), "wrapped")
                rows.append({"base": base, "library": kind, "limits": label,
                             "episodes": int(e["reached"].size),
                             "diverged": int(e["diverged"].sum()),
                             "reached": int(e["reached"].sum())})
    res = {"links": d, "seed": seed, "rows": rows, "wall_s": round(time.perf_counter() - tic)}
    path.write_text(json.dumps(res, indent=1))
    return res


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m analysis.studies.divergence.branch_check",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--links", type=int, default=10)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--out", type=Path, default=Path("outputs/analysis/branch-check"))
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    pooled_rows: dict[str, dict[str, int]] = {}
    per_seed: dict[str, dict[str, dict[str, int]]] = {}
    for seed in a.seeds:
        for r in run_seed(a.links, seed, a.out)["rows"]:
            key = f"{r['library']}, {r['limits']}"
            for acc in (pooled_rows.setdefault(key, {}),
                        per_seed.setdefault(str(seed), {}).setdefault(key, {})):
                for k in ("episodes", "diverged", "reached"):
                    acc[k] = acc.get(k, 0) + r[k]

    def pct(table):
        return {k: {**v, "diverged_pct": round(100 * v["diverged"] / v["episodes"], 1),
                    "reached_pct": round(100 * v["reached"] / v["episodes"], 1)}
                for k, v in table.items()}

    print(json.dumps({"links": a.links, "seeds": a.seeds, "pooled": pct(pooled_rows),
                      "per_seed": {s: pct(t) for s, t in per_seed.items()}}, indent=1))


if __name__ == "__main__":
    main()
