"""Branch trajectories against rest starts on the divergence study's episodes
(docs/studies/divergence.md): does a library whose extras partly start on other trajectories,
swimming, reach and diverge differently from one whose extras all start at rest? Both are
pipeline runs.

    python -m analysis.studies.divergence.branch_check [--links 5 10] [--out outputs]
        [--no-run] [--results docs/results]

For each link count, library seed and base (ahead, aside, behind), two libraries of 21
trajectories, without refinement: *rest*, the base and 20 rest starts
(``sweep=divergence_check_rest``, :mod:`.checks`), and *branch*, the base, 10 rest starts and
10 branches started on the rest starts' trajectories while they swim, each with a new target
(``sweep=divergence_check_branch``, ``library.branch_fraction=0.5``,
:func:`rhddp.swimmer.tasks.branch_starts`), each on the study's 256 surprise-jump episodes
without limits and under the 2 rad/s angular-velocity limit (the folded metric); beside them
the study's own refined libraries of 21 (``refined``). The sweeps
run first (finished runs reused; ``--no-run``: read what has finished). Writes
``<results>/branch_check_d<links>.json`` per link count (pooled over seeds and bases, and per
seed; the study page quotes them) and prints them.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

KINDS = {"rest": "divergence_check_rest", "branch": "divergence_check_branch"}


def _pct(table: dict) -> dict:
    return {k: {**v, "diverged_pct": round(100 * v["diverged"] / v["episodes"], 1),
                "reached_pct": round(100 * v["reached"] / v["episodes"], 1)}
            for k, v in table.items()}


def table(out: Path, links: int) -> dict:
    """Pooled and per-seed counts at ``links`` links from the finished runs in ``out``."""
    from analysis.studies.divergence import checks

    pooled: dict[str, dict] = {}
    per_seed: dict[str, dict] = {}
    sizes: set[int] = set()
    for kind, name in KINDS.items():
        f = checks.rows(name, out)
        f = f[(f.n_links == links) & (f.metric == "folded")]
        if f.empty:
            raise SystemExit(f"branch_check: no finished {name} runs of {links} links in {out}")
        sizes |= {int(v) for v in f.library_size.unique()}
        for limits, g in f.groupby("limits"):
            pooled[f"{kind}, {limits}"] = checks.summary(g)
            for seed, gs in g.groupby("seed"):
                per_seed.setdefault(str(int(seed)), {})[f"{kind}, {limits}"] = checks.summary(gs)
    # the study's own refined libraries of the same size, seeds and bases, for comparison
    f = checks.study_rows(out)
    f = f[(f.n_links == links) & (f.metric == "folded") & f.library_size.isin(sizes)
          & f.seed.isin([int(s) for s in per_seed]) & f.limits.isin(
              {k.split(", ", 1)[1] for k in pooled})]
    for limits, g in f.groupby("limits"):
        pooled[f"refined, {limits}"] = checks.summary(g)
        for seed, gs in g.groupby("seed"):
            per_seed[str(int(seed))][f"refined, {limits}"] = checks.summary(gs)
    seeds = sorted(int(s) for s in per_seed)
    return {"links": links, "seeds": seeds, "metric": "folded", "pooled": _pct(pooled),
            "per_seed": {s: _pct(t) for s, t in per_seed.items()}}


def main(argv: list[str] | None = None) -> None:
    from analysis.studies.divergence import checks

    ap = argparse.ArgumentParser(prog="python -m analysis.studies.divergence.branch_check",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--links", type=int, nargs="+", default=[5, 10])
    ap.add_argument("--out", type=Path, default=Path("outputs"), help="the pipeline's out_dir")
    ap.add_argument("--no-run", action="store_true", help="read the finished runs only")
    ap.add_argument("--results", type=Path, default=Path("docs/results"),
                    help="where branch_check_d<links>.json go")
    a = ap.parse_args(argv)
    out = a.out.resolve()
    if not a.no_run:
        checks.run(list(KINDS.values()), out)
    a.results.mkdir(parents=True, exist_ok=True)
    for d in a.links:
        data = table(out, d)
        (a.results / f"branch_check_d{d}.json").write_text(json.dumps(data, indent=1) + "\n")
        print(json.dumps(data["pooled"], indent=1))


if __name__ == "__main__":
    main()
