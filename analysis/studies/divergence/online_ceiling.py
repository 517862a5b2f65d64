"""Online receding-horizon DDP on the divergence study's episodes: what a controller that
re-solves at every step reaches, the ceiling for a library's reach (docs/studies/divergence.md).

    python -m analysis.studies.divergence.online_ceiling [--links 10] [--episodes 32]

``--episodes`` evaluation episodes drawn as the study's are (``experiment=divergence_paper``,
its seed: starts at rest, first targets 3-6 m away, two surprise jumps within 1 rad of
straight behind, 400 steps; with fewer episodes than the study's 256 the draws are not the
study's first ones, but come from the same distribution), controlled
by :class:`rhddp.mpc.MPCController` with the study's receding settings (horizon N = 40,
the collocation Q-model run to its tolerances), no limits. Prints one JSON object: the
fraction that reached the last target (0.3 m), diverged, and the wall time.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time


def main(argv: list[str] | None = None) -> None:
    import numpy as np
    import torch

    from analysis.studies.divergence.libraries import setup
    from analysis.studies.divergence.study import Study
    from experiments.pipeline import episode_starts, target_schedule
    from experiments.schema import to_library
    from rhddp.mpc import MPCController
    from rhddp.simulate import simulate

    ap = argparse.ArgumentParser(prog="python -m analysis.studies.divergence.online_ceiling",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--links", type=int, default=10)
    ap.add_argument("--episodes", type=int, default=32)
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    sw, spec, st = setup(dataclasses.replace(Study(), episodes=a.episodes), a.links, 0)
    ev = spec.evaluate
    start_seed, jump_seed = (int(s.generate_state(1)[0])
                             for s in np.random.SeedSequence(ev.seed).spawn(2))
    x0, first = episode_starts(spec, sw, start_seed)
    tic = time.perf_counter()
    sim = simulate(sw, MPCController(sw, st), x0, target_schedule(spec, sw, first, jump_seed),
                   ev.steps, bounds=to_library(ev.bounds), cx=spec.reward.cx, cu=spec.reward.cu)
    m = sim.metrics(ev.reach_radius)
    print(json.dumps({
        "links": a.links, "episodes": a.episodes,
        "reached": float(torch.isfinite(m["time_to_target"]).float().mean()),
        "diverged": float(m["diverged"].float().mean()),
        "q_model": str(st.ddp.q_model), "warm_iterations": st.warm_iterations,
        "seconds": round(time.perf_counter() - tic, 1)}))


if __name__ == "__main__":
    main()
