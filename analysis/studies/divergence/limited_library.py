"""Would trajectories swum under the angular-velocity limit avoid the limit's torque crossings?
A check of the divergence study's explanation (docs/studies/divergence.md: under the
limit the body leaves the library's shapes, whose trajectories move joints faster than the
limit allows) against its obvious remedy.

    python -m analysis.studies.divergence.limited_library [--links 10] [--seeds 0 1 2]
        [--rest 20] [--angular-velocity 2] [--cache DIR]
        [--out docs/results/limited_library.json]

For each library seed, two libraries of the base trajectory (target ahead) and the study's
first ``--rest`` rest starts control the study's episodes (``experiment=divergence_paper``:
256 episodes, 400 steps, two surprise jumps), with no limits and under the limit:

- ``plain``: the study's own trajectories (its pooled cache), solved and swum without the
  limit;
- ``limited``: the same starts and targets, the receding-horizon run with the limit on the
  executed torque (``receding_horizon(..., limits=Limits(angular_velocity=...))``: the
  planner is unchanged, the plant gets the limited first control), so every stored state
  is one the limited swimmer reached.

If the crossings come from library shapes the limited swimmer cannot follow, ``limited``
crosses less under the limit. The limited library is kept in
``<cache>/limited-library/``; each seed's result too (an interrupted check resumes).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def libraries(links: int, seed: int, rest: int, limit: float, cache: Path):
    """``(swimmer, spec, {"plain": library, "limited": library})`` of one seed."""
    import torch

    from analysis.studies.divergence.libraries import pooled
    from analysis.studies.divergence.study import BASES, MAIN
    from rhddp.library import TrajectoryLibrary
    from rhddp.receding import receding_horizon
    from rhddp.settings import Limits
    from rhddp.swimmer.system import swimmer_metadata
    from rhddp.swimmer.tasks import base_task, sample_tasks

    study = MAIN
    sw, spec, st, lib_all, _ = pooled(study, links, seed, cache)
    nb = len(study.bases)
    extras = len(lib_all.trajectory.unique()) - nb  # the study's rest starts
    if not 0 <= rest <= extras:
        raise ValueError(f"rest must be in [0, {extras}] (the study's rest starts), got {rest}")
    plain = lib_all.subset([study.bases.index("ahead"), *range(nb, nb + rest)])
    path = cache / "limited-library" / f"lib_d{links}_s{seed}_r{rest}_w{limit:g}.npz"
    if path.is_file():
        limited = TrajectoryLibrary.load(path)
    else:
        x0, tg = base_task(sw, 5.0, BASES["ahead"])
        xs, ts = sample_tasks(sw, extras, seed=seed,
                              distance=tuple(spec.library.distance))  # the study's draws
        x0, tg = torch.cat([x0, xs[:rest]]), torch.cat([tg, ts[:rest]])
        res = receding_horizon(sw, x0, tg, st, limits=Limits(angular_velocity=limit))
        limited = res.to_library(swimmer_metadata(sw, cx=st.cx, cu=st.cu))
        limited.save(path)
    return sw, spec, {"plain": plain, "limited": limited}


def one(links: int, seed: int, rest: int, limit: float, cache: Path) -> dict:
    """Both libraries' diverged / reached counts with no limits and under the limit."""
    from analysis.studies.divergence.episodes import run_episodes
    from analysis.studies.divergence.libraries import over_limit_share
    from analysis.studies.divergence.study import LIMITS

    sw, spec, libs = libraries(links, seed, rest, limit, cache)
    out = {"links": links, "seed": seed, "rest": rest, "limit_rad_s": limit}
    for name, lib in libs.items():
        row = {"points": len(lib), "points_over_limit": round(over_limit_share(lib, limit), 3)}
        for label, lims in (("none", LIMITS[0]), ("limit", ("angular velocity", None, limit))):
            ep = run_episodes(spec, sw, lib, lims, "wrapped")
            row[label] = {"diverged": int(ep["diverged"].sum()),
                          "reached": int(ep["reached"].sum()), "episodes": len(ep["reached"])}
        out[name] = row
    return out


def main(argv: list[str] | None = None) -> None:
    import torch

    from experiments.rundir import write_text

    ap = argparse.ArgumentParser(prog="python -m analysis.studies.divergence.limited_library",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--links", type=int, default=10)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--rest", type=int, default=20, help="rest starts besides the base")
    ap.add_argument("--angular-velocity", type=float, default=2.0)
    ap.add_argument("--cache", type=Path, default=Path("outputs/analysis/divergence-study"))
    ap.add_argument("--out", type=Path, default=Path("docs/results/limited_library.json"))
    a = ap.parse_args(argv)
    if not a.angular_velocity > 0:
        ap.error(f"--angular-velocity must be positive, got {a.angular_velocity}")
    if a.rest < 0:
        ap.error(f"--rest must be >= 0, got {a.rest}")
    torch.set_num_threads(1)
    keep = a.cache / "limited-library"
    keep.mkdir(parents=True, exist_ok=True)
    rows = []
    for seed in a.seeds:
        path = keep / f"d{a.links}_s{seed}_r{a.rest}_w{a.angular_velocity:g}.json"
        if not path.is_file():
            write_text(path, json.dumps(one(a.links, seed, a.rest, a.angular_velocity, a.cache)))
        rows.append(json.loads(path.read_text()))
        print(json.dumps(rows[-1]), flush=True)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps({"rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
