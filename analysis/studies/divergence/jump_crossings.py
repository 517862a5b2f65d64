"""When do episodes under the angular-velocity limit diverge? A diagnostic of the divergence
study (docs/studies/divergence.md): for one link count and library seed, every library
of the study is evaluated under the paper's limit (2 rad/s at the joints), and each diverged
episode's step and reason are set against the surprise jumps of the target.

    python -m analysis.studies.divergence.jump_crossings [--links 10] [--seed 0] [--cache DIR]
        [--window 2] [--angular-velocity 2] [--metric wrapped]

The pooled library is built once into ``--cache`` (``lib_d<links>_s<seed>.npz``, the study's
own cache format: pass the study's directory to reuse its library). Prints one JSON object:
diverged episodes per reason, how many reached the last target, how many crossed their bound
within ``window`` steps after a jump (the step on which the target moved included), and, from
the same episodes run again with the torque bound lifted to 1e12 N m (the other bounds kept),
how many crossed 100 N m, for how many consecutive steps at most, how high, and how many of
those then crossed another bound; the study's blow-ups (bounds 1000 times larger crossed, or
a value non-finite) and how many of them stay when the plant is integrated in ``--substeps``
RK4 substeps (those that do not are the integrator's). For each crossing, the first step over
100 N m is taken apart (:func:`crossing_parts`): which part of the policy's correction
``K_j (z − z_j)`` (target offset, relative joint angles, velocity, angular velocities) is the
largest there, whether the nearest point belongs to another trajectory than on the step
before, and how far the body's shape is from the point's (the largest wrapped relative-angle
difference).
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import json
from pathlib import Path


def main(argv: list[str] | None = None) -> None:
    import numpy as np
    import torch

    from analysis.studies.divergence.episodes import run_episodes
    from analysis.studies.divergence.libraries import base_library, over_limit_share, pooled
    from analysis.studies.divergence.study import BLOW_UP_FACTOR, LIMITS, MAIN, extras
    from experiments.config import make_swimmer
    from experiments.pipeline import evaluate
    from rhddp.swimmer.divergence import Divergence

    ap = argparse.ArgumentParser(prog="python -m analysis.studies.divergence.jump_crossings",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--links", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cache", type=Path, default=Path("outputs/analysis/jump-crossings"))
    ap.add_argument("--window", type=int, default=2)
    ap.add_argument("--substeps", type=int, default=5,
                    help="RK4 substeps of the plant for the blow-ups' integrator check")
    ap.add_argument("--angular-velocity", type=float, default=None,
                    help="the joint angular-velocity limit in rad/s (default: the study's, "
                         "2 rad/s)")
    ap.add_argument("--metric", choices=["folded", "wrapped", "raw"], default="wrapped",
                    help="the controller's metric (default: wrapped, the one the JSON files "
                         "in docs/results were measured with)")
    a = ap.parse_args(argv)
    if a.substeps < 1:
        ap.error(f"--substeps must be >= 1, got {a.substeps}")
    torch.set_num_threads(1)
    study = MAIN
    a.cache.mkdir(parents=True, exist_ok=True)
    pool = pooled(study, a.links, a.seed, a.cache)
    sw, spec = pool[:2]
    spec = dataclasses.replace(spec, evaluate=dataclasses.replace(spec.evaluate,
                                                                  metric=a.metric))
    _, torque, angvel = next(lim for lim in LIMITS if lim[0].startswith("angular"))
    if a.angular_velocity is not None:
        if not a.angular_velocity > 0:
            ap.error(f"--angular-velocity must be positive, got {a.angular_velocity}")
        angvel = a.angular_velocity
    lib_fast = over_limit_share(pool[3], angvel)  # the pooled rest starts, all bases
    reasons, at_jump, total, episodes, reached = collections.Counter(), 0, 0, 0, 0
    spikes = {"episodes": 0, "longest_steps": 0, "max_torque": 0.0, "later_diverged": 0}
    part_rows = []
    blow = {"blow_ups": 0, "blow_ups_with_substeps": 0}
    fine = make_swimmer(dataclasses.replace(spec.swimmer, substeps=a.substeps),
                        equations=study.equations)
    lim = ("angular velocity", torque, angvel)
    jumps = np.asarray(study.jump_steps)
    for bi, _base in enumerate(study.bases):
        lib_all, _ = base_library(study, a.links, a.seed, bi, a.cache, pool)
        for size in study.sizes:
            lib = lib_all.subset([bi, *extras(study, size)])
            ev = dataclasses.replace(spec.evaluate)
            ev.limits = dataclasses.replace(ev.limits, torque=torque, angular_velocity=angvel)
            sim = evaluate(dataclasses.replace(spec, evaluate=ev), sw, lib).sim
            # the same episodes with the torque bound lifted: does a crossing recover?
            ev.bounds = dataclasses.replace(ev.bounds, max_torque=1e12)  # lifted (finite)
            free = evaluate(dataclasses.replace(spec, evaluate=ev), sw, lib).sim
            over = (torch.nan_to_num(free.actions.abs().amax(-1), nan=0.0)
                    > spec.evaluate.bounds.max_torque)
            crossed = over.any(1)
            spikes["episodes"] += int(crossed.sum())
            spikes["later_diverged"] += int((crossed & free.diverged).sum())
            if bool(crossed.any()):
                spikes["max_torque"] = max(spikes["max_torque"], float(
                    torch.nan_to_num(free.actions.abs(), nan=0.0)[crossed].max()))
                spikes["longest_steps"] = max(spikes["longest_steps"], _longest_run(over))
            part_rows += crossing_parts(free, lib, spec.evaluate.metric,
                                        spec.evaluate.bounds.max_torque, jumps, a.window)
            reached += int(torch.isfinite(
                sim.metrics(spec.evaluate.reach_radius)["time_to_target"]).sum())
            div = sim.diverged.numpy()
            if div.any():  # blow-ups (the study's: bounds 1000x), and with substeps
                big = run_episodes(spec, sw, lib, lim, spec.evaluate.metric, BLOW_UP_FACTOR)
                blow["blow_ups"] += int(big["diverged"].sum())
                if big["diverged"].any():
                    blow["blow_ups_with_substeps"] += int(run_episodes(
                        spec, fine, lib, lim, spec.evaluate.metric,
                        BLOW_UP_FACTOR)["diverged"].sum())
            steps, why = sim.diverged_step.numpy()[div], sim.reason.numpy()[div]
            episodes += div.size
            total += int(div.sum())
            reasons.update(Divergence(int(r)).name for r in why)
            after = steps[:, None] - jumps[None, :]
            at_jump += int(((after >= 0) & (after <= a.window)).any(1).sum())
    print(json.dumps({"links": a.links, "seed": a.seed, "metric": spec.evaluate.metric,
                      "limit": f"angular velocity {angvel:g} rad/s", "episodes": episodes,
                      "diverged": total, "reached": reached, "reasons": dict(reasons),
                      "within_window_after_a_jump": at_jump, "window": a.window,
                      "jump_steps": list(study.jump_steps),
                      "library_points_over_limit": round(lib_fast, 3),
                      **blow, "substeps": a.substeps,
                      "torque_bound_lifted": {
                          "crossed_episodes": spikes["episodes"],
                          "longest_crossing_steps": spikes["longest_steps"],
                          "max_torque": round(spikes["max_torque"], 1),
                          "crossed_then_diverged": spikes["later_diverged"]},
                      "first_crossing_step": _summary(part_rows)}))


def crossing_parts(sim, lib, metric: str, bound: float, jumps, window: int) -> list[dict]:
    """Each episode of ``sim`` whose torque crosses ``bound``, taken apart at its first step
    over it, at the joint whose torque is the largest: the largest part of that joint's
    ``K_j (z − z_j)`` by block of the internal coordinates (``"TARGET"``, ``"REL_ANG"``,
    ``"VEL"``, ``"ANGVEL"``), each block's contribution ``|K_j,block · dz_block|`` (N m),
    ``switched`` (the nearest point's trajectory differs from the step before's), ``shape_rad`` (the
    largest wrapped relative-angle difference ``|z − z_j|``), and ``after_jump`` (the step is
    a jump's or within ``window`` steps after one)."""
    import numpy as np
    import torch

    from rhddp.swimmer.coordinates import internal_slices

    blocks = internal_slices(lib.n_links)
    over = torch.nan_to_num(sim.actions.abs().amax(-1), nan=0.0) > bound
    rows = []
    for e in over.any(1).nonzero().flatten().tolist():
        t = int(over[e].nonzero()[0])
        j = sim.index[e, t:t + 1]
        dz = lib.difference(sim.internal[e, t:t + 1].to(lib.z.dtype), j, metric)[0]
        i = int(sim.actions[e, t].abs().argmax())  # the joint that crossed
        K = lib.K[int(j), i]
        size = {name: float((K[sl] @ dz[sl]).abs()) for name, sl in blocks.items()}
        prev = int(sim.index[e, t - 1]) if t > 0 else -1
        switched = prev >= 0 and int(lib.trajectory[prev]) != int(lib.trajectory[int(j)])
        after = t - np.asarray(jumps)
        rows.append({"episode": e, "step": t, "largest": max(size, key=size.get),
                     **{f"{k}_Nm": v for k, v in size.items()}, "switched": switched,
                     "shape_rad": float(dz[blocks["REL_ANG"]].abs().max()),
                     "after_jump": bool(((after >= 0) & (after <= window)).any())})
    return rows


def _summary(rows: list[dict]) -> dict:
    """:func:`crossing_parts`' rows pooled: counts by largest part, by switch and by jump,
    and the median shape distance."""
    import numpy as np

    shape = [r["shape_rad"] for r in rows]
    parts = collections.Counter((r["largest"], r["switched"], r["after_jump"]) for r in rows)
    return {"crossings": len(rows),
            "largest_part": dict(collections.Counter(r["largest"] for r in rows)),
            "switched_trajectory": sum(r["switched"] for r in rows),
            "after_a_jump": sum(r["after_jump"] for r in rows),
            "by_largest_switched_after_jump": {f"{k[0]}, switched={k[1]}, after_jump={k[2]}": v
                                               for k, v in sorted(parts.items())},
            "shape_rad_median": round(float(np.median(shape)), 2) if shape else None,
            "shape_rad_over_pi_half": sum(s > np.pi / 2 for s in shape)}


def _longest_run(mask) -> int:
    """The longest run of consecutive True steps in any row of ``mask (B, T)``."""
    import torch

    run = torch.zeros(mask.shape[0], dtype=torch.long)
    best = 0
    for t in range(mask.shape[1]):
        run = torch.where(mask[:, t], run + 1, torch.zeros_like(run))
        best = max(best, int(run.max()))
    return best


if __name__ == "__main__":
    main()
