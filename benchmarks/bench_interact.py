"""Frame budget of the real-time interaction: control + draw time per frame.

For each link count and controller mode, a scripted user drags the target to a new place
every ``--drag-every`` frames (press, a few motion events, release) while the session runs
one control step per frame (the 20 Hz control period) and the view draws it (blitting, as in
the window). Reported per configuration: the controller's time per call, the whole frame's
time (control step + plant step + draw) as median / 95th percentile / max, and the share of
frames within the control period (50 ms). MPC's cold start (on switching to it) is timed
separately: it is not part of the steady frame time.

Library mode uses a synthetic library of ``--points`` stored points (a paper-sized library:
21 trajectories x 200 steps) whose controls are a travelling wave and gains are zero: its
cost per frame (one nearest-neighbour query and one affine map) is that of a real library of
that size, and it builds instantly (a real 10-link library takes minutes). MPC mode runs
the real online receding-horizon DDP with the app's defaults (``conf/interact.yaml``:
horizon 40, one warm DDP iteration, collocation).

    python benchmarks/bench_interact.py                       # Agg, 3 5 10 links, both modes
    xvfb-run -a python benchmarks/bench_interact.py --backend TkAgg   # with a real Tk canvas
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # for `experiments`


def synthetic_library(d: int, points: int, seed: int = 0):
    """``points`` trajectory-like internal states with travelling-wave controls, zero gains."""
    from rhddp.library import TrajectoryLibrary
    from rhddp.swimmer import Swimmer
    from rhddp.swimmer.coordinates import internal_dim
    from rhddp.swimmer.params import CU, CX
    from rhddp.swimmer.system import swimmer_metadata

    g = torch.Generator().manual_seed(seed)
    nz, m = internal_dim(d), d - 1
    walks = torch.randn(21, math.ceil(points / 21), nz, generator=g, dtype=torch.float64)
    z = torch.cumsum(0.1 * walks, 1).reshape(-1, nz)[:points]
    phase = torch.rand(points, 1, generator=g, dtype=torch.float64) * 2 * math.pi
    u = torch.sin(phase - 2 * math.pi * torch.arange(m, dtype=torch.float64) / d)
    meta = swimmer_metadata(Swimmer(d), cx=CX, cu=CU)
    return TrajectoryLibrary(z=z, u=u, K=torch.zeros(points, m, nz, dtype=torch.float64),
                             trajectory=torch.arange(points) // math.ceil(points / 21),
                             metadata=meta)


def drag_to(bindings, goal: np.ndarray, moves: int = 5) -> None:
    """Press on the target, drag it to ``goal (2,)`` in ``moves`` motion events, release."""
    start = bindings.session.target.numpy()
    bindings.press(*start)
    for k in range(1, moves + 1):
        bindings.drag(*(start + k / moves * (goal - start)))
    bindings.release()


def run_config(d: int, mode: str, frames: int, points: int, drag_every: int, flush: bool):
    import matplotlib.pyplot as plt

    from experiments.interact import compose_spec, make_camera, make_session
    from experiments.interact.view import InteractView
    from rhddp.swimmer import Swimmer

    spec = compose_spec([f"swimmer.n_links={d}", f"controller={mode}"])
    sw = Swimmer(d)
    session = make_session(spec, sw, synthetic_library(d, points))
    view = InteractView(session, camera=make_camera(spec, session))
    view.frame(paced=False)  # the first full draw, and (MPC) the cold start
    cold = session.frame().control_time if mode == "mpc" else math.nan
    rng = np.random.default_rng(d)
    control, frame = [], []
    for k in range(frames):
        if k % drag_every == drag_every // 2:  # a new target 2-6 m from the nose, anywhere
            r, phi = rng.uniform(2.0, 6.0), rng.uniform(-math.pi, math.pi)
            drag_to(view.bindings, session.nose_np() + r * np.array([math.cos(phi), math.sin(phi)]))
        t0 = time.perf_counter()
        f = session.tick()
        view.draw(f)
        view.render()
        if flush:
            view.fig.canvas.flush_events()  # Tk: let it put the image on the screen
        frame.append(time.perf_counter() - t0)
        control.append(f.control_time)
        if f.diverged:  # a frozen swimmer would make the frames cheap: start again
            session.reset()
    plt.close(view.fig)
    ft = np.array(frame)
    return {
        "links": d, "mode": mode, "frames": frames,
        "control_ms": 1e3 * statistics.median(c for c in control if math.isfinite(c)),
        "median_ms": 1e3 * float(np.median(ft)), "p95_ms": 1e3 * float(np.percentile(ft, 95)),
        "max_ms": 1e3 * float(ft.max()), "within_budget": float((ft <= sw.dt).mean()),
        "cold_start_s": cold,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--links", type=int, nargs="+", default=[3, 5, 10])
    ap.add_argument("--modes", nargs="+", default=["library", "mpc"])
    ap.add_argument("--frames", type=int, default=200, help="frames per library config")
    ap.add_argument("--mpc-frames", type=int, default=40, help="frames per MPC config")
    ap.add_argument("--points", type=int, default=4200, help="synthetic library size")
    ap.add_argument("--drag-every", type=int, default=40)
    ap.add_argument("--backend", default="Agg")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default=None, help="write the rows as JSON here")
    args = ap.parse_args()
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    import matplotlib

    matplotlib.use(args.backend, force=True)
    torch.set_num_threads(args.threads)
    flush = args.backend.lower() != "agg"
    rows = []
    for d in args.links:
        for mode in args.modes:
            n = args.frames if mode == "library" else args.mpc_frames
            rows.append(run_config(d, mode, n, args.points, args.drag_every, flush))
            r = rows[-1]
            print(f"{d:>2} links {mode:<8} frame median {r['median_ms']:6.1f} ms  p95 "
                  f"{r['p95_ms']:6.1f}  max {r['max_ms']:6.1f}  within 50 ms "
                  f"{100 * r['within_budget']:5.1f}%  (controller {r['control_ms']:.1f} ms)",
                  flush=True)
    print(f"\nbackend {args.backend}, {args.threads} thread(s), library of {args.points} "
          "points (synthetic), budget 50 ms per frame (dt = 0.05 s)\n")
    print("| links | mode | frames | controller median (ms) | frame median (ms) | "
          "frame p95 (ms) | frame max (ms) | frames within 50 ms | MPC cold start (s) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        cold = "" if math.isnan(r["cold_start_s"]) else f"{r['cold_start_s']:.2f}"
        print(f"| {r['links']} | {r['mode']} | {r['frames']} | {r['control_ms']:.1f} | "
              f"{r['median_ms']:.1f} | {r['p95_ms']:.1f} | {r['max_ms']:.1f} | "
              f"{100 * r['within_budget']:.0f}% | {cold} |")
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
