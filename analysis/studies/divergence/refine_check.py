"""Does refinement help because it looks at failures? A check of the divergence study's
refined libraries (docs/studies/divergence.md; docs/design.md §5, "Refined
trajectories") against two alternatives on the same episodes.

    python -m analysis.studies.divergence.refine_check [--links 3 5 10] [--seeds 0 1 2]
        [--bases ahead ...] [--cache DIR] [--out docs/results/refine_check.json]

For each link count, library seed and base trajectory, three 21-trajectory libraries control
the study's episodes (``experiment=divergence_paper``: 256 episodes, 400 steps, two surprise
jumps; no limits):

- ``rest``: the base and 20 rest starts (the study's library before refinement);
- ``refined``: the study's own (:data:`.study.MAIN`): the base, 11 rest
  starts and 9 refined trajectories started at the worst training episodes;
- ``random``: the same schedule, but the refined starts at uniformly drawn training episodes
  (``pick="random"``): closed-loop states with the task's targets, chosen blind.

If what matters is only that the extras start in closed-loop states with the task's targets,
``random`` does as well as ``refined``; if looking at the failures matters, it does not.
The libraries come from the study's cache (``--cache``, its output directory; built there if
missing). Each configuration's result is kept in ``<cache>/refine-check/`` (an interrupted
check resumes); the summary JSON goes to ``--out``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

KINDS = ("rest", "refined", "random")
SIZE = 21


def one(links: int, seed: int, base: int, cache: Path) -> dict:
    """The three libraries' reached / diverged fractions for one configuration."""
    from analysis.studies.divergence.episodes import run_episodes
    from analysis.studies.divergence.libraries import base_library, pooled
    from analysis.studies.divergence.study import LIMITS, MAIN, extras

    study = MAIN
    pool = pooled(study, links, seed, cache)
    sw, spec = pool[:2]
    nb = len(study.bases)
    out = {"links": links, "seed": seed, "base": study.bases[base]}
    for kind in KINDS:
        if kind == "rest":
            lib_all, ids = pool[3], list(range(nb, nb + SIZE - 1))
        else:
            lib_all, _ = base_library(study, links, seed, base, cache, pool,
                                      pick="worst" if kind == "refined" else "random")
            ids = extras(study, SIZE)
        ep = run_episodes(spec, sw, lib_all.subset([base, *ids]), LIMITS[0], "wrapped")
        out[kind] = {"reached": float(ep["reached"].mean()),
                     "diverged": float(ep["diverged"].mean())}
    return out


def main(argv: list[str] | None = None) -> None:
    import torch

    from experiments.rundir import write_text

    ap = argparse.ArgumentParser(prog="python -m analysis.studies.divergence.refine_check",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--links", type=int, nargs="+", default=[3, 5, 10])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--bases", nargs="+", default=["ahead", "aside", "behind"],
                    help="which of the study's base trajectories")
    ap.add_argument("--cache", type=Path, default=Path("outputs/analysis/divergence-study"))
    ap.add_argument("--out", type=Path, default=Path("docs/results/refine_check.json"))
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    from analysis.studies.divergence.study import MAIN

    keep = a.cache / "refine-check"
    keep.mkdir(parents=True, exist_ok=True)
    rows = []
    for d in a.links:
        for seed in a.seeds:
            for bi, name in enumerate(MAIN.bases):
                if name not in a.bases:
                    continue
                path = keep / f"d{d}_s{seed}_{name}.json"
                if not path.is_file():
                    write_text(path, json.dumps(one(d, seed, bi, a.cache)))
                rows.append(json.loads(path.read_text()))
                r = rows[-1]
                print(f"{d} links, seed {seed}, {name}: " + ", ".join(
                    f"{k} {100 * r[k]['reached']:.1f}% / {100 * r[k]['diverged']:.1f}%"
                    for k in KINDS), flush=True)
    summary = {}
    for d in a.links:
        sub = [r for r in rows if r["links"] == d]
        summary[str(d)] = {k: {m: sum(r[k][m] for r in sub) / len(sub)
                               for m in ("reached", "diverged")} for k in KINDS}
        summary[str(d)]["refined_beats_rest"] = sum(
            r["refined"]["reached"] > r["rest"]["reached"] for r in sub)
        summary[str(d)]["refined_beats_random"] = sum(
            r["refined"]["reached"] > r["random"]["reached"] for r in sub)
        summary[str(d)]["configurations"] = len(sub)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps({"size": SIZE, "episodes_per_configuration": MAIN.episodes,
                                 "rows": rows, "summary": summary}, indent=1) + "\n")
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
