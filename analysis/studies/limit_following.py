"""Does the limited swimmer leave a library swum without the limit? For finished runs of the
library growth sweeps (docs/studies/library_growth.md), the episodes of each run simulated
again from its library (the same episodes, controller and limits as the run's) and, after the
last target jump, per episode:

- ``distance``: the median metric distance ``|scale ⊙ (z − z_j)|`` from the swimmer's state
  to the library point ``j`` its controller chose (the library's own metric, weights and
  fold): how far the swimmer is from every stored trajectory;
- ``zeroed``: the fraction of steps at which the angular-velocity limit zeroed some joint's
  torque (the controller's output before the limit differs from the action applied).

Pooled over the runs' library seeds, split by episodes that reached the last target and those
that missed (diverged ones left out of both). A library the limited swimmer cannot follow shows a
larger ``distance`` under the limit than without it, and more zeroed steps where it missed.

    python -m analysis.studies.limit_following [--out outputs] [--links 10] [--sizes 81 161 321]
        [--write docs/results/limit_following.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

#: The kinds compared (:func:`analysis.studies.library_growth._kind`).
KINDS = ("plain", "plain_trained_mixed", "swum_limited", "swum_limited_trained_limited")


def episode_measures(run_dir: Path, store: Path | None = None) -> dict:
    """Per episode of the run in ``run_dir``: reached, diverged, the median distance to the
    chosen point and the fraction of zeroed steps after the last jump (module docstring).
    ``reached``: came within the reach radius of the last target (diverged or not, as
    :mod:`analysis.studies.library_growth` counts it); ``store``: the trajectory store the
    library is read from (default the run's ``runtime.store``)."""
    import torch

    from experiments import pipeline as pl
    from experiments.config import run_swimmer
    from experiments.readers import run_config, run_library
    from rhddp.controller import LibraryController

    spec = run_config(run_dir)
    lib, _ = run_library(run_dir, store)
    sw = run_swimmer(spec)
    ev = pl._episodes(spec, sw, lib)
    sim = ev.sim
    m = sim.metrics(spec.evaluate.reach_radius)
    T = sim.actions.shape[1]
    start = max([s for s in sim.change_steps if s < T], default=0)
    z, j = sim.internal[:, start:], sim.index[:, start:]
    e = spec.evaluate
    dz = lib.difference(z, j, e.metric, fold_from=e.fold_from, fold=e.fold)
    dist = torch.linalg.vector_norm(lib.scale * dz, dim=-1)
    ctl = LibraryController(lib, metric=e.metric, fold_from=e.fold_from, fold=e.fold,
                            gain_cap=e.gain_cap)
    free = ctl.action(z, j, dz)  # the controller's output before the limit
    zeroed = (free != sim.actions[:, start:]).any(-1)
    alive = sim.alive[:, start:]
    nan = torch.full_like(dist, float("nan"))
    # per episode over its alive steps (NaN for an episode dead before the last jump)
    med = torch.where(alive, dist, nan).nanmedian(dim=1).values
    zer = torch.where(alive, zeroed.to(dist.dtype), nan).nanmean(dim=1)
    reached = torch.isfinite(m["time_to_target"])
    return {"reached": reached.numpy(), "diverged": sim.diverged.numpy(),
            "distance": med.numpy(), "zeroed": zer.numpy()}


def _summary(parts: list[dict]) -> dict:
    cat = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    out = {"episodes": int(cat["reached"].size)}
    for name, sel in (("reached", cat["reached"] & ~cat["diverged"]),
                      ("missed", ~cat["reached"] & ~cat["diverged"])):
        out[name] = {"episodes": int(sel.sum()),
                     "distance_median": round(float(np.nanmedian(cat["distance"][sel])), 3)
                     if sel.any() else None,
                     "zeroed_mean": round(float(np.nanmean(cat["zeroed"][sel])), 3)
                     if sel.any() else None}
    out["distance_median"] = round(float(np.nanmedian(cat["distance"][~cat["diverged"]])), 3)
    return out


def table(out: Path, sizes=(81, 161, 321), seeds=(0, 1), links: int = 10,
          store: Path | None = None) -> dict:
    from analysis.studies.library_growth import _kind, _label, runs

    groups: dict[tuple, list[dict]] = {}
    for r, c in runs(out, links, seeds, "study"):
        kind = _kind(c)
        if kind in KINDS and c.library.size in sizes:
            groups.setdefault((kind, _label(c), c.library.size), []).append(
                episode_measures(r, store))
    rows = [{"kind": k, "limits": lim, "size": s, "runs": len(p), **_summary(p)}
            for (k, lim, s), p in sorted(groups.items())]
    return {"links": links, "sizes": list(sizes), "seeds": list(seeds), "rows": rows}


def markdown(data: dict) -> str:
    lines = ["| kind | limits | size | distance, reached | distance, missed | zeroed, reached "
             "| zeroed, missed |", "|---|---|---:|---:|---:|---:|---:|"]
    def f(r, g, k):
        v = r[g][k]
        return "" if v is None else f"{v:.3f}"

    for r in data["rows"]:
        lines.append(f"| {r['kind']} | {r['limits']} | {r['size']} "
                     f"| {f(r, 'reached', 'distance_median')} "
                     f"| {f(r, 'missed', 'distance_median')} | {f(r, 'reached', 'zeroed_mean')} "
                     f"| {f(r, 'missed', 'zeroed_mean')} |")
    return "\n".join(lines) + "\n"


def cli(module: str, doc: str, table, markdown, sizes: list[int],
        argv: list[str] | None = None) -> None:
    """The command line of this module and :mod:`analysis.studies.library_union`:
    ``table(out, sizes, seeds, links, store)`` printed as ``markdown`` and, with ``--write``,
    written as JSON with the markdown beside it (``.md``)."""
    ap = argparse.ArgumentParser(prog=f"python -m {module}", description=doc.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("outputs"), help="the pipeline's out_dir")
    ap.add_argument("--sizes", type=int, nargs="+", default=list(sizes))
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--links", type=int, default=10)
    ap.add_argument("--store", type=Path, default=None,
                    help="the trajectory store (default: each run's runtime.store)")
    ap.add_argument("--write", type=Path, default=None)
    a = ap.parse_args(argv)
    data = table(a.out.resolve(), tuple(a.sizes), tuple(a.seeds), a.links, a.store)
    print(markdown(data))
    if a.write is not None:
        a.write.parent.mkdir(parents=True, exist_ok=True)
        a.write.write_text(json.dumps(data, indent=1) + "\n")
        a.write.with_suffix(".md").write_text(
            f"<!-- Written by `python -m {module} --sizes "
            f"{' '.join(map(str, a.sizes))} --write {a.write}`. -->\n\n" + markdown(data))


def main(argv: list[str] | None = None) -> None:
    cli("analysis.studies.limit_following", __doc__, table, markdown, [81, 161, 321], argv)


if __name__ == "__main__":
    main()
