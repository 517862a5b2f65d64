"""One library for both limit settings? The grown library of the default (swum without
limits, ``sweep=library_growth``) merged with the library of the limited swimmer of the same
size and seed (swum and refined under the angular-velocity limit, ``sweep=library_growth_
limited``), evaluated on the divergence study's episodes with and without the limit: the
controller picks, by the same nearest-neighbour metric, from trajectories the swimmer can
follow in either setting (docs/studies/library_growth.md, "Refinement trained under the
limit").

The episodes, controller and limits are each run's own (:func:`experiments.pipeline.
_episodes` with the default library's run config); both libraries come back from the
trajectory store (:func:`experiments.readers.run_library`).

    python -m analysis.studies.library_union [--out outputs] [--sizes 81 161]
        [--write docs/results/library_union.json]
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: the two libraries merged (analysis.studies.library_growth's kinds)
KINDS = ("plain", "swum_limited_trained_limited")


def evaluate(run_dir: Path, other_dir: Path, store: Path | None = None) -> dict:
    """The episodes of the run in ``run_dir`` with its library merged with the library of
    ``other_dir``: reached, diverged and the share of steps whose chosen point is the other
    library's. ``reached``: came within the reach radius of the last target, as
    :mod:`analysis.studies.library_growth` counts it; ``store``: the trajectory store both
    libraries are read from (default each run's ``runtime.store``)."""
    import torch

    from experiments import pipeline as pl
    from experiments.config import run_swimmer
    from experiments.readers import run_config, run_library

    spec = run_config(run_dir)
    lib, _ = run_library(run_dir, store)
    other, _ = run_library(other_dir, store)
    merged = lib.merge(other)
    ev = pl._episodes(spec, run_swimmer(spec), merged)
    sim = ev.sim
    m = sim.metrics(spec.evaluate.reach_radius)
    reached = torch.isfinite(m["time_to_target"])
    alive = sim.alive
    theirs = (sim.index >= len(lib)) & alive
    return {"episodes": int(reached.numel()), "reached": int(reached.sum()),
            "diverged": int(sim.diverged.sum()),
            "other_share": round(float(theirs.sum() / max(int(alive.sum()), 1)), 4),
            "points": len(merged)}


def table(out: Path, sizes=(81, 161), seeds=(0, 1), links: int = 10,
          store: Path | None = None) -> dict:
    from analysis.studies.library_growth import _kind, _label, runs

    by: dict[tuple, Path] = {}
    for r, c in runs(out, links, seeds, "study"):
        k = _kind(c)
        if k in KINDS and c.library.size in sizes:
            by[(k, _label(c), c.library.size, c.library.seed)] = r
    rows = []
    for (k, lim, size, seed), r in sorted(by.items()):
        other = by.get((KINDS[1], lim, size, seed))
        if k != KINDS[0] or other is None:
            continue
        rows.append({"limits": lim, "size": size, "seed": seed, **evaluate(r, other, store)})
    pooled = {}
    for row in rows:
        p = pooled.setdefault((row["limits"], row["size"]), {
            "limits": row["limits"], "size": row["size"], "episodes": 0, "reached": 0,
            "diverged": 0, "seeds": []})
        for key in ("episodes", "reached", "diverged"):
            p[key] += row[key]
        p["seeds"].append(row["seed"])
    for p in pooled.values():
        p["reached_fraction"] = round(p["reached"] / p["episodes"], 4)
        p["other_share_mean"] = round(float(np.mean(
            [r["other_share"] for r in rows if (r["limits"], r["size"]) ==
             (p["limits"], p["size"])])), 4)
    return {"links": links, "sizes": list(sizes), "seeds": list(seeds), "runs": rows,
            "rows": list(pooled.values())}


def markdown(data: dict) -> str:
    lines = ["| size | limits | reached | diverged | steps on the limited library's points |",
             "|---:|---|---:|---:|---:|"]
    for r in data["rows"]:
        lines.append(f"| {r['size']} | {r['limits']} | {100 * r['reached_fraction']:.1f} % | "
                     f"{r['diverged']} of {r['episodes']} | {100 * r['other_share_mean']:.0f} % |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    from analysis.studies.limit_following import cli

    cli("analysis.studies.library_union", __doc__, table, markdown, [81, 161], argv)


if __name__ == "__main__":
    main()
