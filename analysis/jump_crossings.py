"""When do episodes under the angular-velocity limit diverge? A diagnostic of the divergence
study (docs/results.md, "Where we differ"): for one link count and library seed, every library
of the study is evaluated under the paper's limit (2 rad/s at the joints), and each diverged
episode's step and reason are set against the surprise jumps of the target.

    python -m analysis.jump_crossings [--links 10] [--seed 0] [--cache DIR] [--window 2]

The pooled library is built once into ``--cache`` (``lib_d<links>_s<seed>.npz``, the study's
own cache format: pass the study's directory to reuse its library). Prints one JSON object:
diverged episodes per reason, and how many crossed their bound within ``window`` steps after
a jump (the step on which the target moved included).
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import json
import os
from pathlib import Path

os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")  # see benchmarks/bench_ddp.py


def main(argv: list[str] | None = None) -> None:
    import numpy as np
    import torch

    from analysis.divergence_study import LIMITS, Study, extras, pooled
    from experiments.pipeline import evaluate
    from rhddp.swimmer.divergence import Divergence

    ap = argparse.ArgumentParser(prog="python -m analysis.jump_crossings",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--links", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cache", type=Path, default=Path("outputs/analysis/jump-crossings"))
    ap.add_argument("--window", type=int, default=2)
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    study = Study()
    a.cache.mkdir(parents=True, exist_ok=True)
    sw, spec, _, lib_all, _ = pooled(study, a.links, a.seed, a.cache)
    _, torque, angvel = next(lim for lim in LIMITS if lim[0].startswith("angular"))
    reasons, at_jump, total, episodes = collections.Counter(), 0, 0, 0
    jumps = np.asarray(study.jump_steps)
    for bi, _base in enumerate(study.bases):
        for size in study.sizes:
            lib = lib_all.subset([bi, *extras(study, size)])
            ev = dataclasses.replace(spec.evaluate)
            ev.limits = dataclasses.replace(ev.limits, torque=torque, angular_velocity=angvel)
            sim = evaluate(dataclasses.replace(spec, evaluate=ev), sw, lib).sim
            div = sim.diverged.numpy()
            steps, why = sim.diverged_step.numpy()[div], sim.reason.numpy()[div]
            episodes += div.size
            total += int(div.sum())
            reasons.update(Divergence(int(r)).name for r in why)
            after = steps[:, None] - jumps[None, :]
            at_jump += int(((after >= 0) & (after <= a.window)).any(1).sum())
    print(json.dumps({"links": a.links, "seed": a.seed, "limit": "angular velocity 2 rad/s",
                      "episodes": episodes, "diverged": total, "reasons": dict(reasons),
                      "within_window_after_a_jump": at_jump, "window": a.window,
                      "jump_steps": list(study.jump_steps)}))


if __name__ == "__main__":
    main()
