"""Angular-velocity limit rules that act before a joint is fast, against the pipeline's (a
diagnostic of the divergence study, docs/studies/divergence.md), all of it pipeline runs.
Also runs the torque-limited single trajectories with the plant in RK4 substeps.

    python -m analysis.studies.divergence.limit_rules [--out outputs] [--no-run]
        [--write docs/results/limit_rules_d10.json]

On the study's episodes and 10-link rest-start libraries of seed 0 (the base ahead and the
first ``size − 1`` of the study's rest starts, no refined ones; sizes 1, 6, 21, 41), under
the paper's limit (2 rad/s at the joints) with the wrapped policy, the three rules of
:mod:`rhddp.swimmer.limit_rules` (``evaluate.limit_rule``, ``sweep=divergence_check_limit_rules``):

- ``zero``: the pipeline's, :func:`rhddp.controller.apply_limits` (zero a joint torque that
  speeds up a joint already beyond the limit);
- ``scaled``: all torques scaled by the largest factor in [0, 1] that keeps every joint's
  relative angular velocity after the step within ``max(L, |passive|)``, the step linearised
  in the torques at zero torque;
- ``lookahead``: the pipeline's rule applied also to the relative velocities the step with
  the commanded torques would reach.

And the 10-link single trajectories of seed 2 (every base) under the 10 N m torque limit, the
plant in 1 and in 5 RK4 substeps (``sweep=divergence_check_torque_substeps``): is a
torque-limited divergence the integrator's?

Prints (and with ``--write`` writes) one JSON object: per rule and size, the fraction that
reached the last target and the diverged count; per base, the diverged episodes with 1 and
with 5 substeps. Finished runs are reused.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

RULES_CHECK = "divergence_check_limit_rules"
TORQUE_CHECK = "divergence_check_torque_substeps"


def table(out: Path) -> dict:
    """The JSON object the module docstring describes, from the finished runs in ``out``."""
    import numpy as np

    from analysis.studies.divergence import checks
    from experiments.pipeline import episode_substeps
    from experiments.readers import read_runs

    rules: dict = {}
    first = None
    for r, c in sorted(checks.runs(RULES_CHECK, out),
                       key=lambda rc: rc[1].library.size):
        ep = read_runs([r])
        first = first or c
        rules.setdefault(c.evaluate.limit_rule, {})[str(c.library.size)] = {
            "reached": round(float(np.isfinite(ep.time_to_target.to_numpy()).mean()), 4),
            "diverged": int(ep.diverged.sum()), "episodes": int(len(ep))}
    if first is None:
        raise SystemExit(f"no finished runs of {RULES_CHECK} in {out}: run it first")
    torque: dict = {}
    seed = None
    for r, c in checks.runs(TORQUE_CHECK, out):
        ep = read_runs([r])
        seed = c.library.seed
        torque.setdefault(c.library.base, {})[f"diverged_{episode_substeps(c)}_substeps"] = \
            ep.episode[ep.diverged.to_numpy(bool)].astype(int).tolist()
    from rhddp.swimmer.limit_rules import RULES

    return {"links": first.swimmer.n_links, "seed": first.library.seed,
            "base": first.library.base, "metric": first.evaluate.metric,
            "limit": first.evaluate.limits.angular_velocity,
            "rules": {k: rules[k] for k in RULES if k in rules},
            "torque_limit_single_trajectory": {
                "seed": seed, "limit": 10.0,
                "bases": {b: torque[b] for b in sorted(torque)}}}


def main(argv: list[str] | None = None) -> None:
    from analysis.studies.divergence import checks

    ap = argparse.ArgumentParser(prog="python -m analysis.studies.divergence.limit_rules",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("outputs"), help="the pipeline's out_dir")
    ap.add_argument("--no-run", action="store_true", help="read the finished runs only")
    ap.add_argument("--write", type=Path, default=None)
    a = ap.parse_args(argv)
    out = a.out.resolve()
    if not a.no_run:
        checks.run([RULES_CHECK, TORQUE_CHECK], out)
    text = json.dumps(table(out), indent=1)
    print(text)
    if a.write is not None:
        a.write.parent.mkdir(parents=True, exist_ok=True)
        a.write.write_text(text + "\n")


if __name__ == "__main__":
    main()
