"""The divergence study's measurements of one link count and seed: every library size,
base, metric and limit setting on the study's episodes (:func:`run_one`, the rows of
``d<links>_s<seed>.parquet``), and the target-offset weight check (:func:`weight_check`)."""

from __future__ import annotations

import dataclasses
import logging
import time
from pathlib import Path

import numpy as np
import pandas as pd

from analysis.studies.divergence.episodes import blow_ups, run_episodes
from analysis.studies.divergence.libraries import base_library, pooled
from analysis.studies.divergence.study import LIMITS, Study, extras

log = logging.getLogger("analysis.studies.divergence")

def run_one(study: Study, d: int, seed: int, cache: Path | None = None) -> pd.DataFrame:
    """Every configuration of one link count and seed (:mod:`.study`), one row per episode."""
    from experiments.config import make_swimmer

    tic = time.perf_counter()
    pool = pooled(study, d, seed, cache)
    sw, spec, st, _, t_build = pool
    fine = (make_swimmer(dataclasses.replace(spec.swimmer, substeps=study.substeps),
                         equations=study.equations) if study.substeps > 1 else None)
    rows = []
    for bi, base in enumerate(study.bases):
        lib_all, t_ref = base_library(study, d, seed, bi, cache, pool)
        t_build += t_ref
        for size in study.sizes:
            lib = lib_all.subset([bi, *extras(study, size)])
            # the raw-metric check: base ahead, no limits (unless a study metric already)
            check = (["raw"] if study.raw_metric and base == "ahead"
                     and "raw" not in study.metrics else [])
            for metric in (*study.metrics, *check):
                for label, torque, angvel in LIMITS:
                    if metric in check and label != "none":
                        continue
                    lim = (label, torque, angvel)
                    std = run_episodes(spec, sw, lib, lim, metric)
                    big = blow_ups(spec, sw, lib, lim, metric, std)
                    row = {"n_links": d, "seed": seed, "base": base, "library_size": size,
                           "metric": metric, "limits": label,
                           "episode": np.arange(study.episodes),
                           **std, "blow_up": big["diverged"], "blow_up_reason": big["reason"]}
                    if fine is not None and label == "none":
                        sub = (run_episodes(spec, fine, lib, lim, metric) if std["diverged"].any()
                               else std)  # nothing to attribute: not run
                        row.update(diverged_substeps=sub["diverged"],
                                   blow_up_substeps=blow_ups(spec, fine, lib, lim, metric,
                                                              sub)["diverged"])
                    rows.append(pd.DataFrame(row))
    df = pd.concat(rows, ignore_index=True)
    log.info("%d links, seed %d: build %.0f s, evaluation %.0f s", d, seed, t_build,
             time.perf_counter() - tic - t_build)
    df["build_s"] = t_build
    df["wall_s"] = time.perf_counter() - tic
    return df


#: Weights on the target offset (the first two internal coordinates) in the metric, for the
#: test of the "target offset dominates the nearest neighbour" explanation.
TARGET_WEIGHTS = (0.1, 0.3, 1.0, 3.0)


def weight_check(study: Study, d: int, seed: int, size: int,
                 cache: Path | None = None) -> pd.DataFrame:
    """The base-ahead library of ``size`` trajectories under both metrics with the target
    offset weighted by each of :data:`TARGET_WEIGHTS` (no limits): if the target offset
    dominated the nearest neighbour, a smaller weight would reduce divergence."""
    import torch

    from rhddp.library import TrajectoryLibrary

    bi = study.bases.index("ahead")
    pool = pooled(study, d, seed, cache)
    sw, spec, st, _, _ = pool
    lib_all, _ = base_library(study, d, seed, bi, cache, pool)
    lib = lib_all.subset([bi, *extras(study, size)])
    rows = []
    for w in TARGET_WEIGHTS:
        scale = torch.ones_like(lib.scale)
        scale[:2] = w
        weighted = TrajectoryLibrary(z=lib.z, u=lib.u, K=lib.K, V0=lib.V0, Vz=lib.Vz,
                                     Vzz=lib.Vzz, trajectory=lib.trajectory, scale=scale,
                                     period=lib.period, metadata=dict(lib.metadata))
        for metric in ("raw", "wrapped"):
            ep = run_episodes(spec, sw, weighted, LIMITS[0], metric)
            rows.append(pd.DataFrame({"n_links": d, "seed": seed, "library_size": size,
                                      "target_weight": w, "metric": metric,
                                      "episode": np.arange(study.episodes), **ep}))
    return pd.concat(rows, ignore_index=True)
