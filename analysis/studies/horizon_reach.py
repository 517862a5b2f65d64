"""How fast receding-horizon DDP swims to a far target, against its horizon
(docs/studies/library_growth.md, "Far targets and the horizon").

Every library trajectory is a receding-horizon run (:func:`rhddp.swimmer.tasks.receding_solver`)
and online RH-DDP (:class:`rhddp.mpc.MPCController`) is the same solver run in the loop, so
the speed a receding-horizon run reaches caps both. This module runs, for each horizon of
``--horizons``, the same batch of tasks: a straight swimmer at rest, its target
``--distances`` metres from the nose at each angle of ``--angles`` (degrees from straight
ahead), each task from its own noise seed (0, 1, …), ``--steps`` receding steps, without
limits and under the 2 rad/s angular-velocity limit (``--limits``). Per task it reports the
distance left at a few steps, the first step within ``REACH`` m of the target (the
episodes' reach radius; None if never) and the mean approach speed (metres of distance
closed per second) up to it; the JSON file also holds each batch's wall time beside the
batched torch swimmer step's throughput measured in the same process (``kernel_steps_per_s``,
RK4 steps per second of a batch of 256 on one thread; a machine's load moves both).

    python -m analysis.studies.horizon_reach [--links 10] [--horizons 40 80]
        [--distances 6 8] [--angles 0 45 90] [--steps 180]
        [--write docs/results/horizon_reach_d10.json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

#: "reached the target": within this many metres of it (experiments.config.EvaluateConfig's
#: reach_radius)
REACH = 0.3
#: The steps at which the distance left is reported (those below ``--steps``).
REPORT_STEPS = (60, 120, 180)
LIMITS = {"none": None, "angular_velocity": 2.0}


def tasks(swimmer, distances, angles_deg):
    """Straight swimmers at rest ``(K, n)`` and their targets ``(K, 2)``: each distance at each
    angle from straight ahead (the nose points along −t̂_1, :func:`rhddp.swimmer.tasks.
    surprise_starts`), and the ``(distance, angle)`` of each."""
    import torch

    pairs = [(float(d), float(a)) for d in distances for a in angles_deg]
    x0 = swimmer.straight_state(batch_shape=(len(pairs),))
    phi = torch.tensor([math.radians(a) for _, a in pairs], dtype=torch.float64)
    r = torch.tensor([d for d, _ in pairs], dtype=torch.float64)
    ahead = torch.stack((-torch.cos(phi), -torch.sin(phi)), -1)
    return x0, swimmer.nose(x0) + (r[:, None] * ahead).to(swimmer.dtype), pairs


def run(links: int, horizon: int, steps: int, distances, angles, limit: float | None) -> dict:
    """One batch (module docstring): per task the distances left, first reach and speed."""
    import torch

    from rhddp.settings import Limits, RecedingSettings
    from rhddp.swimmer import Swimmer
    from rhddp.swimmer.tasks import receding_solver

    sw = Swimmer(links)
    x0, tg, pairs = tasks(sw, distances, angles)
    st = RecedingSettings(horizon=horizon, steps=steps, seed=0)
    lim = None if limit is None else Limits(angular_velocity=limit)
    t0 = time.perf_counter()
    res = receding_solver(sw, st, limits=lim)(x0, tg, list(range(len(pairs))))
    wall = time.perf_counter() - t0
    X = res.X
    nose = sw.nose(X.reshape(-1, X.shape[-1])).reshape(X.shape[0], X.shape[1], 2)
    d = torch.linalg.vector_norm(nose - tg[:, None], dim=-1)
    rows = []
    for i, (dist, ang) in enumerate(pairs):
        hit = torch.nonzero(d[i] <= REACH).flatten()
        first = int(hit[0]) if len(hit) else None
        end = first if first is not None else steps
        rows.append({"distance_m": dist, "angle_deg": ang,
                     "left_m": {str(s): round(float(d[i, s]), 3) for s in REPORT_STEPS
                                if s <= steps},
                     "first_within_step": first,
                     "approach_m_per_s": round(float(d[i, 0] - d[i, end]) / (end * sw.dt), 3)})
    return {"horizon": horizon, "limits": "none" if limit is None else f"angular velocity "
            f"{limit:g} rad/s", "wall_s": round(wall, 1), "tasks": rows,
            "reached": sum(r["first_within_step"] is not None for r in rows)}


def kernel_throughput(links: int) -> float:
    """RK4 steps per second of the batched torch swimmer step (``Swimmer.step``, batch 256,
    one thread) on this machine now."""
    import torch

    from rhddp.swimmer import Swimmer

    sw = Swimmer(links)
    x = sw.straight_state(batch_shape=(256,))
    u = torch.zeros(256, links - 1, dtype=sw.dtype)
    sw.step(x, u)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < 1.0:
        x = sw.step(x, u)
        n += 256
    return n / (time.perf_counter() - t0)


def markdown(data: dict) -> str:
    steps = [s for s in REPORT_STEPS if s <= data["steps"]]
    out = [f"<!-- Written by `{data['command']}`. -->", "",
           f"{data['links']} links, from rest, {data['steps']} receding steps "
           f"({data['steps'] * data['dt']:g} s), each task from its own noise seed.", "",
           "| " + " | ".join(["horizon", "limits", "target", *(f"left at {s}" for s in steps),
                              "first within 0.3 m", "approach m/s"]) + " |",
           "|---:|---|---|" + "---:|" * (len(steps) + 2)]
    for b in data["runs"]:
        for r in b["tasks"]:
            first = "—" if r["first_within_step"] is None else str(r["first_within_step"])
            out.append(f"| {b['horizon']} | {b['limits']} | {r['distance_m']:g} m at "
                       f"{r['angle_deg']:g}° | "
                       + "".join(f"{r['left_m'][str(s)]:.2f} m | " for s in steps)
                       + f"{first} | {r['approach_m_per_s']:.2f} |")
    out += ["", "| horizon | limits | tasks reached |", "|---:|---|---:|"]
    for b in data["runs"]:
        out.append(f"| {b['horizon']} | {b['limits']} | {b['reached']} of {len(b['tasks'])} |")
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m analysis.studies.horizon_reach",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--links", type=int, default=10)
    ap.add_argument("--horizons", type=int, nargs="+", default=[40, 80])
    ap.add_argument("--distances", type=float, nargs="+", default=[6.0, 8.0])
    ap.add_argument("--angles", type=float, nargs="+", default=[0.0, 45.0, 90.0])
    ap.add_argument("--steps", type=int, default=180)
    ap.add_argument("--limits", nargs="+", choices=sorted(LIMITS), default=["none",
                                                                           "angular_velocity"])
    ap.add_argument("--write", type=Path)
    a = ap.parse_args(argv)
    for name, v in (("--links", a.links), ("--steps", a.steps)):
        if v < (3 if name == "--links" else 1):
            ap.error(f"{name} must be >= {3 if name == '--links' else 1}, got {v}")
    for h in a.horizons:
        if h < 1:
            ap.error(f"--horizons must be >= 1, got {h}")
    for dist in a.distances:
        if not dist > 0:
            ap.error(f"--distances must be > 0, got {dist}")
    import torch

    from rhddp.swimmer import Swimmer

    torch.set_num_threads(1)
    data = {"links": a.links, "steps": a.steps, "dt": Swimmer(a.links).dt,
            "kernel_steps_per_s": round(kernel_throughput(a.links)), "runs": []}
    for lim in a.limits:
        for h in a.horizons:
            data["runs"].append(run(a.links, h, a.steps, a.distances, a.angles, LIMITS[lim]))
            print(json.dumps(data["runs"][-1]), file=sys.stderr)
    cmd = ("python -m analysis.studies.horizon_reach --links {} --horizons {} --distances {} "
           "--angles {} --steps {} --limits {}").format(
        a.links, " ".join(map(str, a.horizons)), " ".join(f"{d:g}" for d in a.distances),
        " ".join(f"{x:g}" for x in a.angles), a.steps, " ".join(a.limits))
    if a.write is not None:
        cmd += f" --write {a.write}"
    data["command"] = cmd
    print(json.dumps(data, indent=1))
    if a.write is not None:
        a.write.parent.mkdir(parents=True, exist_ok=True)
        a.write.write_text(json.dumps(data, indent=1) + "\n")
        a.write.with_suffix(".md").write_text(markdown(data))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
