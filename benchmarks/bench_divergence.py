"""The paper's divergence result, measured (docs/design.md §5, issue 4).

For each link count: build a library of ``1 + extra`` receding-horizon trajectories (the base
task: straight swimmer, target 5 m ahead; the extras from seeded random starts/targets), then
run ``episodes`` closed-loop episodes in which the target jumps to surprising places (anywhere
within 2–5 m of the nose) at two moments, with the single-trajectory library and with the full
one, each without limits, with the angular-velocity limit, with a torque limit and with both.
Prints the fraction of diverging episodes with a 95% Wilson interval and their reasons.

    python benchmarks/bench_divergence.py --links 3 5 --episodes 200 --extra 20
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from pathlib import Path

import torch

from rhddp.controller import LibraryController, Limits
from rhddp.library import TrajectoryLibrary
from rhddp.receding import RecedingSettings, build_library
from rhddp.simulate import DivergenceBounds, JumpingTargets, simulate
from rhddp.swimmer import Swimmer

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # for `analysis`
from analysis.metrics import wilson_interval  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--links", type=int, nargs="+", default=[3, 5])
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--extra", type=int, default=20, help="trajectories added to the base one")
    ap.add_argument("--build-steps", type=int, default=300)
    ap.add_argument("--episode-steps", type=int, default=300)
    ap.add_argument("--jumps", type=int, nargs="+", default=[100, 200])
    ap.add_argument("--angvel-limit", type=float, default=6.0)
    ap.add_argument("--torque-limit", type=float, default=10.0)
    ap.add_argument("--save-dir", default=None, help="save the libraries here")
    ap.add_argument("--load-dir", default=None, help="reuse libraries saved by --save-dir")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", default=None, help="also write the markdown table here")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    rows = ["| links | library | limits | diverged | fraction | 95% CI | reasons | "
            "reached (of non-diverged) |", "|---|---|---|---|---|---|---|---|"]
    for d in args.links:
        sw = Swimmer(d)
        t0 = time.perf_counter()
        name = f"library_{d}links_{1 + args.extra}.npz"
        if args.load_dir:
            full = TrajectoryLibrary.load(Path(args.load_dir) / name)
        else:
            full, rh = build_library(sw, 1 + args.extra, RecedingSettings(steps=args.build_steps),
                                     seed=args.seed, progress=None)
            dist = torch.linalg.vector_norm(rh.targets - sw.nose(rh.X[:, -1]), dim=-1)
            print(f"[{d} links] built {full.n_trajectories} trajectories ({len(full)} points) "
                  f"in {time.perf_counter() - t0:.0f} s; final distances of the receding-horizon "
                  f"runs: median {dist.median():.3f} m, max {dist.max():.3f} m", flush=True)
            if args.save_dir:
                full.save(Path(args.save_dir) / name)
        single = full.subset([0])
        x0 = sw.straight_state(batch_shape=(args.episodes,))
        start_target = sw.nose(x0) + torch.tensor([-5.0, 0.0], dtype=sw.dtype)
        bounds = DivergenceBounds()
        for lib_name, lib in (("1", single), (f"1+{args.extra}", full)):
            for limits in (None, Limits(angular_velocity=args.angvel_limit),
                           Limits(torque=args.torque_limit),
                           Limits(angular_velocity=args.angvel_limit, torque=args.torque_limit)):
                targets = JumpingTargets(start_target, tuple(args.jumps), args.episodes,
                                         seed=args.seed + 1)
                res = simulate(sw, LibraryController(lib, limits), x0, targets,
                               args.episode_steps, bounds=bounds, progress=None)
                m = res.metrics()
                k = int(m["diverged"].sum())
                lo, hi = wilson_interval(k, args.episodes)
                ok = ~m["diverged"]
                reached = int((m["final_distance"][ok] < 0.3).sum())
                parts = [] if limits is None else [
                    *([f"|θ̂̇| ≤ {limits.angular_velocity:g}"] if limits.angular_velocity else []),
                    *([f"|τ| ≤ {limits.torque:g}"] if limits.torque else [])]
                lim = ", ".join(parts) or "none"
                why = Counter(r for r in res.reasons() if r)
                why_s = "; ".join(f"{v}× {k}" for k, v in why.items()) or "—"
                rows.append(f"| {d} | {lib_name} | {lim} | {k}/{args.episodes} | "
                            f"{k / args.episodes:.3f} | [{lo:.3f}, {hi:.3f}] | {why_s} | "
                            f"{reached}/{int(ok.sum())} |")
                print(rows[-1], flush=True)
    table = "\n".join(rows)
    print("\n" + table)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(table + "\n")


if __name__ == "__main__":
    main()
