"""Would trajectories swum under the angular-velocity limit avoid the limit's torque crossings?
A check of the divergence study's explanation (docs/studies/divergence.md: under the
limit the body leaves the library's shapes, whose trajectories move joints faster than the
limit allows) against its obvious remedy; all of it pipeline runs.

    python -m analysis.studies.divergence.limited_library [--out outputs] [--no-run]
        [--write docs/results/limited_library.json]

For each library seed (0, 1, 2), two 10-link libraries of the base trajectory (target ahead)
and the study's first 20 rest starts (no refinement) control the study's episodes, with no
limits and under the limit (2 rad/s at the joints), with the folded and the wrapped policy
(``sweep=divergence_check_limited``):

- ``plain``: the study's own trajectories (from the trajectory store), swum without limits;
- ``limited``: the same starts and targets swum under the limit (``library.limits.
  angular_velocity=2``: :func:`rhddp.receding.receding_horizon` with ``limits``, the planner
  unchanged, the plant given the limited first control), so every stored state is one the
  limited swimmer reached.

If the crossings come from library shapes the limited swimmer cannot follow, ``limited``
crosses less under the limit. Prints (and with ``--write`` writes) one JSON object: per
seed and library, its points, the share of them at which a joint moves faster than the limit
(:func:`.jump_crossings.over_limit_share`), and per policy and limit setting the diverged and
reached counts. Finished runs are reused.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

CHECK = "divergence_check_limited"
#: The limit (rad/s) the check's libraries are swum under and its episodes run under; runs of
#: the same sweep with another ``library.limits`` (a tighter or looser one) are not read.
LIMIT = 2.0


def table(out: Path) -> dict:
    """The JSON object the module docstring describes, from the finished runs in ``out``."""
    import numpy as np

    from analysis.studies.divergence import checks
    from analysis.studies.divergence.jump_crossings import over_limit_share
    from experiments.readers import read_runs, run_library

    rows: dict = {}
    limit = None
    for r, c in checks.runs(CHECK, out):
        swum = c.library.limits.angular_velocity
        if swum not in (None, LIMIT) or c.evaluate.limits.angular_velocity not in (None, LIMIT):
            continue
        limit = limit or swum
        row = rows.setdefault(c.library.seed, {"links": c.swimmer.n_links,
                                               "seed": c.library.seed,
                                               "rest": c.library.size - 1})
        lib = row.setdefault("limited" if swum is not None else "plain", {})
        ep = read_runs([r])
        lim = "none" if c.evaluate.limits.angular_velocity is None else "limit"
        lib.setdefault(c.evaluate.metric, {})[lim] = {
            "diverged": int(ep.diverged.sum()),
            "reached": int(np.isfinite(ep.time_to_target.to_numpy()).sum()),
            "episodes": int(len(ep))}
        if "points" not in lib:
            library, _ = run_library(r)
            lib["points"] = len(library)
            lib["_library"] = library
    if not rows or limit is None:
        raise SystemExit(f"no finished runs of {CHECK} with both libraries in {out}: run it "
                         "first")
    for row in rows.values():
        row["limit_rad_s"] = limit
        for name in ("plain", "limited"):
            lib = row[name]
            lib["points_over_limit"] = round(over_limit_share(lib.pop("_library"), limit), 3)
    return {"rows": [rows[s] for s in sorted(rows)]}


def main(argv: list[str] | None = None) -> None:
    from analysis.studies.divergence import checks

    ap = argparse.ArgumentParser(prog="python -m analysis.studies.divergence.limited_library",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("outputs"), help="the pipeline's out_dir")
    ap.add_argument("--no-run", action="store_true", help="read the finished runs only")
    ap.add_argument("--write", type=Path, default=None)
    a = ap.parse_args(argv)
    out = a.out.resolve()
    if not a.no_run:
        checks.run([CHECK], out)
    text = json.dumps(table(out), indent=1)
    print(text)
    if a.write is not None:
        a.write.parent.mkdir(parents=True, exist_ok=True)
        a.write.write_text(text + "\n")


if __name__ == "__main__":
    main()
