"""Where the 10-link libraries' divergences come from, and the gain cap that removes them
(docs/studies/library_growth.md, "Gain cap"; docs/design.md §5, "Gain cap").

Two measurements:

- ``outliers``: every receding-horizon trajectory in the trajectory store at ``--links``
  links, grouped by the limits it was swum under: how many of its points have a gain whose
  spectral norm ``|K_t|₂`` exceeds ``factor`` times the median of its own trajectory's, and
  the DDP status of the re-solves that produced them against all re-solves'
  (:class:`rhddp.ddp.result.DDPStatus`);
- ``caps``: finished runs of the growth sweeps made without a cap (``evaluate.gain_cap:
  null``; ``--kinds`` names others, e.g. the default's runs with a cap of 5), their episodes
  simulated again from the same library (read back through the trajectory store, computed
  again where the store lacks it), controller and limits with each cap of ``--caps``
  (``none``: the stored gains; the run's own cap reproduces the run): reached and diverged
  per library kind, limit setting, size and cap, pooled over the library seeds.

    python -m analysis.studies.gain_cap [--out outputs] [--links 10] [--sizes 81 321]
        [--caps none 5 10 20 50] [--kinds plain swum_limited_trained_limited]
        [--write docs/results/gain_cap.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections import Counter
from pathlib import Path

import numpy as np

#: The kinds re-simulated (:func:`analysis.studies.library_growth._kind`): the grown libraries
#: and those swum and refined under the angular-velocity limit, both uncapped.
KINDS = ("plain", "swum_limited_trained_limited")
#: Multiples of the trajectory's median gain norm counted as outliers.
FACTORS = (5, 10, 20, 50)


def _status_names() -> list[str]:
    from rhddp.ddp.result import DDPStatus

    return [s.name.lower() for s in DDPStatus]


def outliers(store: Path, links: int, factors=FACTORS, version: int | None = None
             ) -> list[dict]:
    """Per limits the trajectories were swum under: points, gain-norm quantiles and, per
    factor, the outliers and their re-solves' statuses (module docstring), of the store's
    entries of the code's result version ``version`` (default: the current,
    :data:`experiments.store.RESULT_VERSION`)."""
    from experiments.store import RESULT_VERSION

    version = RESULT_VERSION if version is None else version
    names = _status_names()
    groups: dict[str, list] = {}
    for js in sorted(Path(store).glob("objects/*/*.json")):
        meta = json.loads(js.read_text())
        if meta.get("result_version", 1) != version:
            continue
        spec = meta.get("spec", {})
        if spec.get("kind") != "receding_trajectory" or \
                spec.get("swimmer", {}).get("n_links") != links:
            continue
        with np.load(js.with_suffix(".npz")) as z:
            norm = np.linalg.norm(z["K"], ord=2, axis=(1, 2))
            status = z["status"].copy()
        groups.setdefault(json.dumps(spec.get("limits"), sort_keys=True), []).append(
            (norm, status))
    rows = []
    for lim, parts in sorted(groups.items()):
        norm = np.concatenate([p[0] for p in parts])
        status = np.concatenate([p[1] for p in parts])
        # a trajectory whose median gain is 0 (open-loop points) has no outliers, as
        # gain_factors leaves such a library alone
        rel = np.concatenate([p[0] / float(np.median(p[0])) if float(np.median(p[0])) > 0
                              else np.zeros_like(p[0]) for p in parts])
        row = {"limits": json.loads(lim), "trajectories": len(parts), "points": int(norm.size),
               "norm_median": round(float(np.median(norm)), 3),
               "norm_p999": round(float(np.quantile(norm, 0.999)), 3),
               "norm_max": round(float(norm.max()), 1),
               "status_all": {names[k]: int(v)
                              for k, v in sorted(Counter(status.tolist()).items())},
               "outliers": []}
        for f in factors:
            o = rel > f
            row["outliers"].append({
                "factor": f, "points": int(o.sum()), "fraction": round(float(o.mean()), 6),
                "status": {names[k]: int(v) for k, v in
                           sorted(Counter(status[o].tolist()).items())}})
        rows.append(row)
    return rows


def caps(out: Path, links: int, sizes, seeds, cap_values, store: Path | None = None,
         kinds=KINDS) -> list[dict]:
    """Reached and diverged per kind, limit setting, size and cap (module docstring)."""
    import torch

    from analysis.studies.library_growth import _kind, _label, runs
    from experiments import pipeline as pl
    from experiments.config import run_swimmer
    from experiments.readers import run_config, run_library

    cells: dict[tuple, dict] = {}
    for r, c in runs(out, links, tuple(seeds), "study"):
        kind = _kind(c)
        if kind not in kinds or c.library.size not in sizes:
            continue
        spec = run_config(r)
        lib, _ = run_library(r, store)
        sw = run_swimmer(spec)
        for cap in cap_values:
            s = dataclasses.replace(spec, evaluate=dataclasses.replace(spec.evaluate,
                                                                       gain_cap=cap))
            sim = pl._episodes(s, sw, lib).sim
            m = sim.metrics(s.evaluate.reach_radius)
            cell = cells.setdefault((kind, _label(c), c.library.size, cap),
                                    {"episodes": 0, "reached": 0, "diverged": 0, "capped": 0})
            cell["episodes"] += int(sim.diverged.numel())
            cell["reached"] += int(torch.isfinite(m["time_to_target"]).sum())
            cell["diverged"] += int(sim.diverged.sum())
            cell["capped"] += int((lib.gain_factors(cap) < 1).sum())
    return [{"kind": k, "limits": lim, "size": size, "cap": cap, **v,
             "reached_fraction": round(v["reached"] / max(v["episodes"], 1), 4)}
            for (k, lim, size, cap), v in sorted(cells.items(),
                                                  key=lambda kv: (*kv[0][:3], kv[0][3] or 0))]


def markdown(data: dict) -> str:
    lines = ["| limits swum under | trajectories | points | median \\|K\\|₂ | 99.9 % | max "
             "| over 10× the trajectory's median | their re-solves stopped at the iteration "
             "limit | all re-solves stopped there |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in data["outliers"]:
        o = next(x for x in r["outliers"] if x["factor"] == 10)
        lim = r["limits"] or {}
        name = "none" if not any(v is not None for v in lim.values()) else ", ".join(
            f"{k} {v:g}" for k, v in lim.items() if v is not None)
        share = o["status"].get("max_iterations", 0) / max(o["points"], 1)
        every = r["status_all"].get("max_iterations", 0) / max(r["points"], 1)
        lines.append(f"| {name} | {r['trajectories']} | {r['points']} | {r['norm_median']:g} "
                     f"| {r['norm_p999']:g} | {r['norm_max']:g} | {o['points']} "
                     f"({100 * o['fraction']:.3f} %) | {100 * share:.0f} % | {100 * every:.1f} % |")
    lines += ["", "| kind | limits | size | cap | reached | diverged | points capped |",
              "|---|---|---:|---:|---:|---:|---:|"]
    for r in data["caps"]:
        cap = "none" if r["cap"] is None else f"{r['cap']:g}"
        lines.append(f"| {r['kind']} | {r['limits']} | {r['size']} | {cap} "
                     f"| {100 * r['reached_fraction']:.1f} % | {r['diverged']} of "
                     f"{r['episodes']} | {r['capped']} |")
    return "\n".join(lines) + "\n"


def _cap(text: str) -> float | None:
    return None if text.lower() in ("none", "null") else float(text)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m analysis.studies.gain_cap",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("outputs"), help="the pipeline's out_dir")
    ap.add_argument("--store", type=Path, default=None,
                    help="the trajectory store (default: <out>/store)")
    ap.add_argument("--links", type=int, default=10)
    ap.add_argument("--sizes", type=int, nargs="+", default=[81, 321])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--caps", type=_cap, nargs="+", default=[None, 5.0, 10.0, 20.0, 50.0])
    ap.add_argument("--kinds", nargs="+", default=list(KINDS),
                    help="the runs' library kinds re-simulated (analysis.studies.library_growth's "
                         "_kind; e.g. swum_limited_trained_limited_cap5: the default's runs)")
    ap.add_argument("--write", type=Path, default=None)
    a = ap.parse_args(argv)
    out = a.out.resolve()
    store = (a.store or out / "store").resolve()
    from experiments.store import RESULT_VERSION

    data = {"links": a.links, "sizes": a.sizes, "seeds": a.seeds,
            "result_version": RESULT_VERSION, "outliers": outliers(store, a.links),
            "kinds": a.kinds,
            "caps": caps(out, a.links, set(a.sizes), a.seeds, a.caps, store, tuple(a.kinds))}
    text = markdown(data)
    print(text)
    if a.write is not None:
        a.write.parent.mkdir(parents=True, exist_ok=True)
        a.write.write_text(json.dumps(data, indent=1) + "\n")
        a.write.with_suffix(".md").write_text(
            f"<!-- Written by `python -m analysis.studies.gain_cap "
            f"{' '.join(sys.argv[1:] if argv is None else argv)}`. -->\n\n" + text)


if __name__ == "__main__":
    main()
