"""The divergence study's episodes: one library on the pipeline's divergence episodes
(:func:`experiments.pipeline.evaluate`) under one limit setting and metric, and the same
episodes with :data:`.study.BLOW_UP_FACTOR` times larger bounds (a blow-up, not a brief
crossing of a bound)."""

from __future__ import annotations

import dataclasses

import numpy as np

from analysis.studies.divergence.study import BLOW_UP_FACTOR


def run_episodes(spec, sw, lib, limits, metric: str, bounds_factor: float = 1.0):
    """One evaluation's per-episode metrics (numpy arrays ``(E,)``: ``diverged``, ``reason``,
    ``diverged_step``, ``reached``, ``final_distance``), through the pipeline's evaluate:
    ``spec``'s episodes with ``limits = (label, torque, angular velocity)``
    (:data:`.study.LIMITS`), the controller's ``metric`` and the divergence bounds times
    ``bounds_factor``."""
    from experiments.pipeline import evaluate

    ev = dataclasses.replace(spec.evaluate, metric=metric)
    ev.limits = dataclasses.replace(ev.limits, torque=limits[1], angular_velocity=limits[2])
    b = ev.bounds
    ev.bounds = dataclasses.replace(b, max_torque=b.max_torque * bounds_factor,
                                    max_angular_velocity=b.max_angular_velocity * bounds_factor,
                                    max_energy=b.max_energy * bounds_factor)
    out = evaluate(dataclasses.replace(spec, evaluate=ev), sw, lib)
    m = out.sim.metrics(spec.evaluate.reach_radius)
    return {"diverged": m["diverged"].numpy(), "reason": out.sim.reason.numpy(),
            "diverged_step": out.sim.diverged_step.numpy(),
            "reached": np.isfinite(m["time_to_target"].numpy()),
            "final_distance": m["final_distance"].numpy()}


def blow_ups(spec, sw, lib, limits, metric: str, std: dict) -> dict:
    """The episodes simulated with bounds ``BLOW_UP_FACTOR`` times larger; only run when some
    episode crossed the ordinary bounds (a blow-up crosses them first, or is non-finite, which
    they report too)."""
    if not std["diverged"].any():
        return {"diverged": np.zeros_like(std["diverged"]),
                "reason": np.zeros_like(std["reason"])}
    return run_episodes(spec, sw, lib, limits, metric, BLOW_UP_FACTOR)
