"""When do episodes under the angular-velocity limit diverge? A diagnostic of the divergence
study (docs/studies/divergence.md), all of it pipeline runs: for one link count and library
seed, every library of the study (each base and size, read from the trajectory store) is
evaluated under the angular-velocity limit (default the paper's, 2 rad/s at the joints) with
the wrapped policy, and each diverged episode's step and reason are set against the surprise
jumps of the target.

    python -m analysis.studies.divergence.jump_crossings [--links 10] [--seed 0]
        [--angular-velocity 2] [--window 2] [--substeps 5] [--out outputs] [--no-run]
        [--write docs/results/angvel_crossings_d10_s0.json]

The runs are ``sweep=divergence_check_crossings`` (:mod:`.checks`) with ``swimmer.n_links``,
``library.seed`` and ``evaluate.limits.angular_velocity`` set: once with the study's bounds
and once with the torque bound lifted to 1e12 N m (the other bounds kept), the steps table of
each keeping the episodes whose torque crossed 100 N m (``evaluate.steps_of=torque``). Then,
for the libraries whose episodes blew up (the study's blow-ups: bounds 1000 times larger
crossed, or a value non-finite), the same runs with the plant in ``--substeps`` RK4 substeps
(those that do not blow up there are the integrator's). Finished runs are reused
(``--no-run``: read only what has finished).

Prints (and with ``--write`` writes) one JSON object: diverged episodes per reason, how many
reached the last target, how many diverged within ``window`` steps after a jump (the step on
which the target moved included), the share of the largest libraries' points at which a joint
moves faster than the limit, the blow-ups with one substep and with ``--substeps``, and, from
the runs with the torque bound lifted, how many episodes crossed 100 N m, for how many
consecutive steps at most, how high, and how many of those then crossed another bound. For
each crossing, the first step over 100 N m is taken apart (:func:`crossing_parts`): which part
of the policy's correction ``K_j (z − z_j)`` (target offset, relative joint angles, velocity,
angular velocities) is the largest there, whether the nearest point belongs to another
trajectory than on the step before, and how far the body's shape is from the point's (the
largest wrapped relative-angle difference).
"""

from __future__ import annotations

import argparse
import collections
import json
from pathlib import Path

CHECK = "divergence_check_crossings"
#: The lifted torque bound (N m) of the check's second runs.
LIFTED = 1.0e12


def overrides(links: int, seed: int, angvel: float) -> tuple[str, ...]:
    """The check's sweep narrowed to one link count, library seed and limit."""
    return (f"swimmer.n_links={links}", f"library.seed={seed}",
            f"evaluate.limits.angular_velocity={float(angvel)}")


def _runs(out: Path, links: int, seed: int, angvel: float) -> list[tuple[Path, object]]:
    from analysis.studies.divergence import checks

    return [(r, c) for r, c in checks.runs(CHECK, out)
            if c.swimmer.n_links == links and c.library.seed == seed
            and c.evaluate.limits.angular_velocity == angvel]


def steps_sim(steps):
    """The per-step records :func:`crossing_parts` reads (``actions``, ``index``, ``internal``
    as ``(E, T, ·)`` tensors, and ``episode`` ids) from a ``steps`` table's rows."""
    import types

    import numpy as np
    import torch

    steps = steps.sort_values(["episode", "step"])
    ids = steps.episode.unique()
    T = int(steps.step.max()) + 1 if len(steps) else 0
    E = len(ids)

    def stack(col):
        return torch.from_numpy(np.stack(steps[col].to_numpy()).reshape(E, T, -1))

    if not E:
        return types.SimpleNamespace(actions=torch.zeros(0, 0, 1), index=torch.zeros(0, 0),
                                     internal=torch.zeros(0, 0, 1), episode=ids)
    return types.SimpleNamespace(
        actions=stack("torque").double(), internal=stack("internal").double(),
        index=torch.from_numpy(np.array(steps.nn_index.to_numpy()).reshape(E, T)).long(),
        episode=ids)


def over_limit_share(lib, limit: float) -> float:
    """The share of ``lib``'s points at which some joint's relative angular velocity is above
    ``limit``: how often the library's own trajectories move faster than the limit allows."""
    from rhddp.swimmer.coordinates import internal_slices

    w = lib.z[:, internal_slices(lib.n_links)["ANGVEL"]]
    return float(((w[:, 1:] - w[:, :-1]).abs().amax(1) > limit).double().mean())


def measure(out: Path, links: int, seed: int, angvel: float, window: int, substeps: int,
            run: bool = True) -> dict:
    """The JSON object the module docstring describes (running what has not finished when
    ``run``)."""
    import numpy as np
    import torch

    from analysis.studies.divergence import checks
    from experiments.pipeline import episode_spec, episode_substeps
    from experiments.readers import read_runs, run_library
    from rhddp.swimmer.divergence import Divergence

    if run:
        checks.run([CHECK], out, extra=overrides(links, seed, angvel))
    runs = _runs(out, links, seed, angvel)
    # the crossings are counted against the steps table's torque (the study's bound, 100 N m)
    bounded = [(r, c) for r, c in runs if c.evaluate.bounds.max_torque == c.evaluate.steps_torque
               and episode_substeps(c) == 1]
    lifted = [(r, c) for r, c in runs if c.evaluate.bounds.max_torque == LIFTED]
    if not bounded or len(bounded) != len(lifted):
        raise SystemExit(f"{CHECK}: {len(bounded)} runs with the study's bounds and "
                         f"{len(lifted)} with the torque bound lifted for {links} links, seed "
                         f"{seed}, {angvel:g} rad/s: run it first (without --no-run)")
    spec = bounded[0][1]
    bound = spec.evaluate.steps_torque
    jumps = np.asarray(episode_spec(spec).targets.jump_steps)  # the episodes' schedule
    by_name = {d.message: d.name for d in Divergence}
    reasons, at_jump, total, episodes, reached = collections.Counter(), 0, 0, 0, 0
    blow_libs = []
    for r, c in bounded:
        ep = read_runs([r])
        div = ep.diverged.to_numpy(bool)
        episodes += len(ep)
        total += int(div.sum())
        reached += int(np.isfinite(ep.time_to_target.to_numpy()).sum())
        reasons.update(by_name[m] for m in ep.reason[div])
        after = ep.diverged_step.to_numpy()[div][:, None] - jumps[None, :]
        at_jump += int(((after >= 0) & (after <= window)).any(1).sum())
        if ep.blow_up.to_numpy(bool).any():
            blow_libs.append((c.library.base, c.library.size, int(ep.blow_up.sum())))
    blow = {"blow_ups": sum(n for *_, n in blow_libs), "blow_ups_with_substeps": 0}
    if blow_libs:
        if run:
            for base in sorted({b for b, *_ in blow_libs}):
                sizes = ",".join(str(s) for b, s, _ in blow_libs if b == base)
                checks.run([CHECK], out, extra=(*overrides(links, seed, angvel),
                                                f"evaluate.bounds.max_torque={bound}",
                                                f"evaluate.substeps={substeps}",
                                                f"library.base={base}", f"library.size={sizes}"))
        fine = {(c.library.base, c.library.size): r for r, c in _runs(out, links, seed, angvel)
                if c.evaluate.bounds.max_torque == bound and episode_substeps(c) == substeps}
        missing = [(b, s) for b, s, _ in blow_libs if (b, s) not in fine]
        if missing:
            raise SystemExit(f"{CHECK}: no runs in {substeps} substeps of the libraries "
                             f"{missing} (run it first, without --no-run)")
        blow["blow_ups_with_substeps"] = int(sum(
            read_runs([fine[(b, s)]]).blow_up.sum() for b, s, _ in blow_libs))
    spikes = {"crossed_episodes": 0, "longest_crossing_steps": 0, "max_torque": 0.0,
              "crossed_then_diverged": 0}
    part_rows, largest = [], []
    for r, c in lifted:
        ep = read_runs([r]).set_index("episode")
        st = read_runs([r], "steps")
        lib, _ = run_library(r)
        if c.library.size == max(cc.library.size for _, cc in lifted):
            largest.append(lib)
        sim = steps_sim(st)
        over = torch.nan_to_num(sim.actions.abs().amax(-1), nan=0.0) > bound
        crossed = over.any(1).numpy()
        spikes["crossed_episodes"] += int(crossed.sum())
        spikes["crossed_then_diverged"] += int(
            ep.loc[sim.episode[crossed], "diverged"].astype(bool).sum())
        if crossed.any():
            spikes["max_torque"] = max(spikes["max_torque"], float(
                torch.nan_to_num(sim.actions.abs(), nan=0.0)[torch.from_numpy(crossed)].max()))
            spikes["longest_crossing_steps"] = max(spikes["longest_crossing_steps"],
                                                   _longest_run(over))
        part_rows += crossing_parts(sim, lib, c.evaluate.metric, bound, jumps, window)
    spikes["max_torque"] = round(spikes["max_torque"], 1)
    # the largest libraries' points pooled (each library's share weighted by its points)
    n = [len(lib) for lib in largest]
    share = sum(over_limit_share(lib, angvel) * k for lib, k in zip(largest, n, strict=True)) \
        / sum(n)
    return {"links": links, "seed": seed, "metric": spec.evaluate.metric,
            "limit": f"angular velocity {angvel:g} rad/s", "episodes": episodes,
            "diverged": total, "reached": reached, "reasons": dict(reasons),
            "within_window_after_a_jump": at_jump, "window": window,
            "jump_steps": [int(j) for j in jumps],
            "library_points_over_limit": round(share, 3),
            **blow, "substeps": substeps, "torque_bound_lifted": spikes,
            "first_crossing_step": _summary(part_rows)}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m analysis.studies.divergence.jump_crossings",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--links", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--window", type=int, default=2)
    ap.add_argument("--substeps", type=int, default=5,
                    help="RK4 substeps of the plant for the blow-ups' integrator check")
    ap.add_argument("--angular-velocity", type=float, default=2.0,
                    help="the joint angular-velocity limit in rad/s (default: the study's, "
                         "2 rad/s)")
    ap.add_argument("--out", type=Path, default=Path("outputs"), help="the pipeline's out_dir")
    ap.add_argument("--no-run", action="store_true", help="read the finished runs only")
    ap.add_argument("--write", type=Path, default=None)
    a = ap.parse_args(argv)
    if a.substeps < 2:
        ap.error(f"--substeps must be >= 2 (the runs have 1), got {a.substeps}")
    if not a.angular_velocity > 0:
        ap.error(f"--angular-velocity must be positive, got {a.angular_velocity}")
    if a.window < 0:
        ap.error(f"--window must be >= 0, got {a.window}")
    text = json.dumps(measure(a.out.resolve(), a.links, a.seed, a.angular_velocity, a.window,
                              a.substeps, run=not a.no_run), indent=4)
    print(text)
    if a.write is not None:
        a.write.parent.mkdir(parents=True, exist_ok=True)
        a.write.write_text(text + "\n")


def crossing_parts(sim, lib, metric: str, bound: float, jumps, window: int) -> list[dict]:
    """Each episode of ``sim`` whose torque crosses ``bound``, taken apart at its first step
    over it, at the joint whose torque is the largest: the largest part of that joint's
    ``K_j (z − z_j)`` by block of the internal coordinates (``"TARGET"``, ``"REL_ANG"``,
    ``"VEL"``, ``"ANGVEL"``), each block's contribution ``|K_j,block · dz_block|`` (N m),
    ``switched`` (the nearest point's trajectory differs from the step before's), ``shape_rad`` (the
    largest wrapped relative-angle difference ``|z − z_j|``), and ``after_jump`` (the step is
    a jump's or within ``window`` steps after one). ``sim``: ``actions (E, T, m)``, ``index
    (E, T)``, ``internal (E, T, nz)`` and optionally ``episode`` (the rows' ids; else 0 … E − 1),
    e.g. :func:`steps_sim`."""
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
        ep = int(sim.episode[e]) if hasattr(sim, "episode") else e
        rows.append({"episode": ep, "step": t, "largest": max(size, key=size.get),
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
