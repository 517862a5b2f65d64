"""How should the library policy treat a relative angle far from the stored point's? A
diagnostic of the divergence study (docs/studies/divergence.md), behind the default
``"folded"`` metric and its :data:`rhddp.library.FOLD_FROM`; all of it pipeline runs.

    python -m analysis.studies.divergence.fold_check [--out outputs] [--no-run]
        [--write docs/results/fold_check_d10_s0.json]

On the study's 10-link libraries of seed 0 (every base and size) and its episodes, without
limits and under the paper's angular-velocity limit (2 rad/s at the joints), the nearest point
is the wrapped metric's and the policy ``u_j + K_j g(dz)`` differs only in ``g``, applied to
each wrapped relative-angle difference ``w`` (the other coordinates are untouched):

- ``wrapped``: ``g(w) = w`` (jumps by ``2π`` at half a turn, largest there): the study's runs
  with ``evaluate.metric=wrapped``;
- ``folded:c``: :func:`rhddp.library.folded_difference` with ``fold_from = c``: ``w`` up to
  ``c·π``, then linearly back to 0 at ``π`` (continuous, at most ``c·π``): ``c = 0.6``, the
  default, is the study's own runs; 0.5 and 0.75 are ``sweep=divergence_check_fold``
  (:mod:`.checks`, ``evaluate.fold_from``);
- ``clipped:c``: ``w`` clipped to ``±c·π`` (bounded like ``folded:c`` but still jumping by
  ``2cπ`` at half a turn; ``evaluate.fold=clip``): tells the size of the correction from its
  jump.

The check's sweep runs first (finished runs reused; ``--no-run``: read what has finished).
Prints (and with ``--write`` writes) one JSON object: per variant and limit, the diverged
episodes in all, and per library size the diverged count and the fraction that reached the
last target.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

LINKS, SEED = 10, 0
LIMITS = ("none", "angular velocity 2 rad/s")


def variants(out: Path):
    """``{variant: rows}`` of the study's 10-link seed-0 rows and the check's."""
    from analysis.studies.divergence import checks

    study = checks.study_rows(out)
    study = study[(study.n_links == LINKS) & (study.seed == SEED)
                  & study.limits.isin(LIMITS)]
    got = {"wrapped": study[study.metric == "wrapped"],
           "folded:0.6": study[study.metric == "folded"]}
    fold = checks.rows("divergence_check_fold", out, ("evaluate.fold", "evaluate.fold_from"))
    for (shape, c), g in fold.groupby(["fold", "fold_from"]):
        got[f"{'folded' if shape == 'fold' else 'clipped'}:{c:g}"] = g
    return dict(sorted(got.items(), key=lambda kv: (kv[0] != "wrapped", kv[0])))


def table(out: Path) -> dict:
    """The JSON object the module docstring describes, from the finished runs in ``out``."""
    from rhddp.library import FOLD_FROM

    res = {}
    for name, f in variants(out).items():
        per = {}
        for lim in LIMITS:
            g = f[f.limits == lim]
            by = {str(int(s)): {"diverged": int(gs.diverged.sum()), "episodes": int(len(gs)),
                                "reached_fraction": round(float(gs.reached.mean()), 4)}
                  for s, gs in g.groupby("library_size")}
            per[lim] = {"diverged": int(g.diverged.sum()), "episodes": int(len(g)),
                        "by_size": by}
        res[name] = per
    return {"links": LINKS, "seed": SEED, "fold_from_default": FOLD_FROM, "limit": LIMITS[1],
            "variants": res}


def main(argv: list[str] | None = None) -> None:
    from analysis.studies.divergence import checks

    ap = argparse.ArgumentParser(prog="python -m analysis.studies.divergence.fold_check",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("outputs"), help="the pipeline's out_dir")
    ap.add_argument("--no-run", action="store_true", help="read the finished runs only")
    ap.add_argument("--write", type=Path, default=None)
    a = ap.parse_args(argv)
    out = a.out.resolve()
    if not a.no_run:
        checks.run(["divergence_check_fold"], out)
    text = json.dumps(table(out), indent=1)
    print(text)
    if a.write is not None:
        a.write.parent.mkdir(parents=True, exist_ok=True)
        a.write.write_text(text + "\n")


if __name__ == "__main__":
    main()
