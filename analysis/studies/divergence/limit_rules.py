"""Angular-velocity limit rules that act before a joint is fast, against the pipeline's (a
diagnostic of the divergence study, docs/studies/divergence.md). Also re-runs the
torque-limited episodes of one library that diverged with the plant in RK4 substeps.

    python -m analysis.studies.divergence.limit_rules [--links 10] [--seed 0] [--base ahead]
        [--sizes 1 6 21 41] [--cache outputs/analysis/divergence-study]

On the study's episodes and its rest-start libraries (base and the first ``size − 1`` rest
starts of the pooled library, no refined ones), under the paper's limit (2 rad/s at the
joints), three rules:

(The controller's metric is the wrapped one, what the results page's numbers were measured
with.)

- ``pipeline``: :func:`rhddp.controller.apply_limits` (zero a joint torque that speeds up a
  joint already beyond the limit);
- ``scaled``: all torques scaled by the largest factor in [0, 1] that keeps every joint's
  relative angular velocity after the step within ``max(L, |passive|)``, the step linearised
  in the torques at zero torque (:meth:`rhddp.swimmer.Swimmer.step_internal_jacobians`);
- ``lookahead``: the pipeline's rule applied also to the relative velocities the step with
  the commanded torques would reach.

Prints one JSON object: per rule and size, the fraction that reached the last target and the
diverged count; and, for ``--integrator-base`` (default: behind) with a single trajectory
under the 10 N m torque limit, the diverged episodes with 1 and with 5 RK4 substeps.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path


def _rel(w):
    return w[..., 1:] - w[..., :-1]


def scaled(sw, z, u, limit):
    """The ``scaled`` rule (module docstring)."""
    import torch

    from rhddp.swimmer.coordinates import internal_slices

    s = internal_slices(sw.n_links)["ANGVEL"]
    zn, _, Fu = sw.step_internal_jacobians(z, torch.zeros_like(u))
    y0 = _rel(zn[..., s])
    J = Fu[..., s, :]
    g = ((J[..., 1:, :] - J[..., :-1, :]) @ u[..., None])[..., 0]  # y(a) = y0 + a g
    hi, lo = y0.clamp(min=limit), y0.clamp(max=-limit)
    inf = torch.full_like(g, float("inf"))
    a = torch.minimum(torch.where(g > 0, (hi - y0) / g, inf),
                      torch.where(g < 0, (lo - y0) / g, inf)).amin(-1).clamp(0, 1)
    return u * a[..., None]


def lookahead(sw, z, u, limit):
    """The ``lookahead`` rule (module docstring)."""
    import torch

    from rhddp.swimmer.coordinates import internal_slices

    s = internal_slices(sw.n_links)["ANGVEL"]
    r = _rel(sw.step_internal(z, u, check=False)[..., s])
    r0 = _rel(z[..., s])
    pump = ((r.abs() > limit) & (u * r < 0)) | ((r0.abs() > limit) & (u * r0 < 0))
    return torch.where(pump | ~torch.isfinite(r), torch.zeros_like(u), u)


def main(argv: list[str] | None = None) -> None:
    import numpy as np
    import torch

    from analysis.studies.divergence.episodes import run_episodes
    from analysis.studies.divergence.libraries import pooled
    from analysis.studies.divergence.study import LIMITS, MAIN
    from experiments.config import make_swimmer
    from experiments.pipeline import episode_starts, target_schedule
    from experiments.schema import to_library
    from rhddp.controller import Control, LibraryController
    from rhddp.settings import Limits
    from rhddp.simulate import simulate

    ap = argparse.ArgumentParser(prog="python -m analysis.studies.divergence.limit_rules",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--links", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--base", default="ahead")
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 6, 21, 41])
    ap.add_argument("--integrator-base", default="behind")
    ap.add_argument("--integrator-seed", type=int, default=2)
    ap.add_argument("--cache", type=Path, default=Path("outputs/analysis/divergence-study"))
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    study, limit = MAIN, 2.0
    a.cache.mkdir(parents=True, exist_ok=True)
    sw, spec, _, lib_all, _ = pooled(study, a.links, a.seed, a.cache)
    ev = spec.evaluate
    start_seed, jump_seed = (int(s.generate_state(1)[0])
                             for s in np.random.SeedSequence(ev.seed).spawn(2))
    x0, first = episode_starts(spec, sw, start_seed)
    bi, nb = study.bases.index(a.base), len(study.bases)

    class Rule:
        def __init__(self, lib, fn):
            self.ctl, self.fn = LibraryController(lib, metric="wrapped"), fn

        def __call__(self, z):
            out = self.ctl(z)
            return Control(u=self.fn(sw, z.to(torch.float64), out.u, limit), index=out.index)

    rules = {"pipeline": None, "scaled": scaled, "lookahead": lookahead}
    out: dict = {"links": a.links, "seed": a.seed, "base": a.base, "limit": limit, "rules": {}}
    for name, fn in rules.items():
        for size in a.sizes:
            lib = lib_all.subset([bi, *range(nb, nb + size - 1)])
            ctl = (LibraryController(lib, Limits(angular_velocity=limit), metric="wrapped")
                   if fn is None
                   else Rule(lib, fn))
            sim = simulate(sw, ctl, x0, target_schedule(spec, sw, first, jump_seed), ev.steps,
                           bounds=to_library(ev.bounds))
            m = sim.metrics(ev.reach_radius)
            out["rules"].setdefault(name, {})[size] = {
                "reached": round(float(np.isfinite(m["time_to_target"].numpy()).mean()), 4),
                "diverged": int(sim.diverged.sum())}
            print(name, size, out["rules"][name][size], flush=True)
    # the torque limit's divergences: the integrator's or the controller's?
    sw2, spec2, _, lib2, _ = pooled(study, a.links, a.integrator_seed, a.cache)
    lib = lib2.subset([study.bases.index(a.integrator_base)])
    torque = next(lim for lim in LIMITS if lim[0].startswith("torque"))
    fine = make_swimmer(dataclasses.replace(spec2.swimmer, substeps=5))
    out["torque_limit_single_trajectory"] = {
        "seed": a.integrator_seed, "base": a.integrator_base,
        "diverged_1_substep": np.flatnonzero(
            run_episodes(spec2, sw2, lib, torque, "wrapped")["diverged"]).tolist(),
        "diverged_5_substeps": np.flatnonzero(
            run_episodes(spec2, fine, lib, torque, "wrapped")["diverged"]).tolist()}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
