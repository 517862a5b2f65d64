"""Does refinement help because it looks at failures? A check of the divergence study's
refined libraries (docs/studies/divergence.md; docs/design.md §5, "Refined
trajectories") against two alternatives on the same episodes, all of them pipeline runs.

    python -m analysis.studies.divergence.refine_check [--links 5 10] [--out outputs]
        [--no-run] [--results docs/results]

For each link count and library seed, base ahead, three 21-trajectory libraries control the
study's episodes (``experiment=divergence_study``: 256 episodes, 400 steps, two surprise
jumps; no limits, the folded metric):

- ``rest``: the base and 20 rest starts (``sweep=divergence_check_rest``, :mod:`.checks`);
- ``refined``: the study's own (its runs of size 21): the base, 11 rest starts and 9
  refined trajectories started at the worst training episodes;
- ``random``: the same growth, but the refined starts at uniformly drawn training episodes
  (``sweep=divergence_check_random``, ``library.refine_pick=random``): closed-loop states
  with the task's targets, chosen blind.

If what matters is only that the extras start in closed-loop states with the task's targets,
``random`` does as well as ``refined``; if looking at the failures matters, it does not.
The check's sweeps run first (finished runs reused; ``--no-run``: read what has finished);
the study must have run. Writes ``<results>/refine_check_d<links>.json`` per link count (the
study page quotes them) and prints the summaries.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

KINDS = ("rest", "refined", "random")
SIZE = 21


def table(out: Path, links: int, size: int = SIZE) -> dict:
    """The check's rows and summary at ``links`` links and ``size`` trajectories from the
    finished runs in ``out``."""
    from analysis.studies.divergence import checks

    frames = {"rest": checks.rows("divergence_check_rest", out),
              "refined": checks.study_rows(out),
              "random": checks.rows("divergence_check_random", out)}
    keep = {k: f[(f.n_links == links) & (f.library_size == size) & (f.limits == "none")
                 & (f.metric == "folded")] for k, f in frames.items()}
    rows = []
    for (seed, base), _ in keep["random"].groupby(["seed", "base"]):
        row = {"links": links, "seed": int(seed), "base": str(base)}
        for kind in KINDS:
            g = keep[kind][(keep[kind].seed == seed) & (keep[kind].base == base)]
            if g.empty:
                raise SystemExit(f"refine_check: no {kind} runs for {links} links, seed {seed}, "
                                 f"base {base} in {out}")
            row[kind] = {"reached": float(g.reached.mean()), "diverged": float(g.diverged.mean())}
        rows.append(row)
    if not rows:
        raise SystemExit(f"refine_check: no finished divergence_check_random runs of {links} "
                         f"links in {out}")
    s = {k: {m: sum(r[k][m] for r in rows) / len(rows) for m in ("reached", "diverged")}
         for k in KINDS}
    s["refined_beats_rest"] = sum(r["refined"]["reached"] > r["rest"]["reached"] for r in rows)
    s["refined_beats_random"] = sum(r["refined"]["reached"] > r["random"]["reached"]
                                    for r in rows)
    s["configurations"] = len(rows)
    episodes = int(len(keep["refined"]) // max(len(keep["refined"].groupby(["seed", "base"])), 1))
    return {"size": size, "episodes_per_configuration": episodes, "metric": "folded",
            "rows": rows, "summary": {str(links): s}}


def main(argv: list[str] | None = None) -> None:
    from analysis.studies.divergence import checks

    ap = argparse.ArgumentParser(prog="python -m analysis.studies.divergence.refine_check",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--links", type=int, nargs="+", default=[5, 10])
    ap.add_argument("--out", type=Path, default=Path("outputs"), help="the pipeline's out_dir")
    ap.add_argument("--no-run", action="store_true", help="read the finished runs only")
    ap.add_argument("--results", type=Path, default=Path("docs/results"),
                    help="where refine_check_d<links>.json go")
    a = ap.parse_args(argv)
    out = a.out.resolve()
    if not a.no_run:
        checks.run(["divergence_check_rest", "divergence_check_random"], out)
    a.results.mkdir(parents=True, exist_ok=True)
    for d in a.links:
        data = table(out, d)
        (a.results / f"refine_check_d{d}.json").write_text(json.dumps(data, indent=1) + "\n")
        print(json.dumps(data["summary"], indent=1))


if __name__ == "__main__":
    main()
