"""The divergence study's libraries (:mod:`.study`): per link count and library seed one
pool of receding-horizon runs, the study's base tasks and its extras in one batch
(:func:`pooled`), and per base the refined runs that grow its libraries size step by size
step (:func:`base_library`); both built by :mod:`experiments.library_builder` and kept in the
study's directory. The diagnostics of :mod:`analysis.studies.divergence` read the same
libraries through these functions.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

from analysis.studies.divergence.study import BASES, Study, schedule


def spec(study: Study, d: int):
    """The pipeline's divergence-study config (:class:`experiments.config.RunConfig`) for
    ``d`` links with the study's episodes."""
    from analysis.jobs import compose_config
    from experiments.config import validate

    cfg = compose_config("evaluate", [
        "experiment=divergence_paper", f"swimmer.n_links={d}",
        f"receding.horizon={study.horizon}", f"receding.steps={study.receding_steps}",
        f"evaluate.episodes={study.episodes}", f"evaluate.steps={study.episode_steps}",
        f"targets.jump_steps=[{','.join(map(str, study.jump_steps))}]",
        "evaluate.library_file=unused.npz"])
    return validate(cfg)


def setup(study: Study, d: int, seed: int):
    """``(swimmer, spec, settings)`` of one link count and seed: the swimmer of the study's
    equations, the pipeline's config (:func:`spec`) and its receding settings with the
    library seed as the receding seed and the study's reward."""
    from experiments.config import make_swimmer, receding_settings

    sp = spec(study, d)
    sw = make_swimmer(sp.swimmer, equations=study.equations)
    st = dataclasses.replace(receding_settings(sp), seed=seed, reward_form=study.reward_form)
    return sw, sp, st


def pool_section(study: Study, library, seed: int):
    """The pipeline's ``library`` section of a pool (:func:`experiments.library_builder.pool`):
    ``max(study.sizes) − 1`` extras from ``seed``, every second one a branch with
    ``study.branches``, no refinement (the study refines per base: :func:`base_library`)."""
    return dataclasses.replace(library, size=max(study.sizes), seed=seed,
                               branch_fraction=0.5 if study.branches else 0.0,
                               refine_fraction=0.0)


def pooled(study: Study, d: int, seed: int, cache: Path | None = None):
    """``(swimmer, spec, settings, library, seconds)`` of one link count and seed: the library
    of every trajectory, the bases first (in ``study.bases`` order), then the rest-start
    extras, then (``study.branches``) the branch ones; with ``cache`` kept in
    ``cache/lib_d<links>_s<seed>.npz`` (``..._branches.npz``) and built only once. seconds:
    the build's (0 when read from the cache)."""
    from experiments.library_builder import load_or_build, pool

    tic = time.perf_counter()
    sw, sp, st = setup(study, d, seed)
    tag = "_branches" if study.branches else ""
    path = None if cache is None else Path(cache) / f"lib_d{d}_s{seed}{tag}.npz"
    section = pool_section(study, sp.library, seed)
    lib, built = load_or_build(
        path, lambda: pool(sw, section, st, [BASES[b] for b in study.bases])[0])
    return sw, sp, st, lib, (time.perf_counter() - tic if built else 0.0)


def base_library(study: Study, d: int, seed: int, base: int, cache: Path | None = None,
                 pool=None, pick: str = "worst"):
    """The pooled library of one link count and seed (:func:`pooled`), with ``study.refine``
    followed by the refined trajectories of base ``base`` (an index into ``study.bases``): the
    library ``study.sizes`` says, grown one :func:`.study.schedule` step at a time, each
    step's refined trajectories started where the library of that step's rest starts fails
    on training episodes (:func:`experiments.library_builder.refine_nested`, round ``r`` on
    :func:`experiments.pipeline.refine_episodes` of ``seed``, the episodes of the pipeline's
    ``library.refine_episodes``). With ``cache`` the refined runs are kept in
    ``lib_d<links>_s<seed>_refined_<base>.npz``. ``pool``: :func:`pooled`'s result, if the
    caller has it. ``pick="random"``: the control, refined starts at uniformly drawn training
    episodes instead of the worst (``lib_d<links>_s<seed>_random_<base>.npz``). Returns the
    library and the seconds spent refining it; :func:`.study.extras` gives the ids of each
    size's library."""
    from experiments.library_builder import refine_nested
    from experiments.pipeline import refine_episodes
    from rhddp.library import TrajectoryLibrary
    from rhddp.swimmer.system import swimmer_metadata

    sw, sp, st, lib_all, _ = pooled(study, d, seed, cache) if pool is None else pool
    if not study.refine:
        return lib_all, 0.0
    name = study.bases[base]
    kind = "refined" if pick == "worst" else pick
    path = None if cache is None else Path(cache) / f"lib_d{d}_s{seed}_{kind}_{name}.npz"
    if path is not None and path.is_file():
        return lib_all.merge(TrajectoryLibrary.load(path)), 0.0
    tic = time.perf_counter()
    runs = refine_nested(sw, lib_all, base, len(study.bases),
                         [(n_rest, n_ref) for _size, n_rest, n_ref in schedule(study)],
                         refine_episodes(sp, sw, seed), st, metric=study.refine_metric,
                         pick=pick, seed=seed, label=f"{d} links, seed {seed}, base {name}: ")
    if runs is None:
        return lib_all, 0.0
    # trajectory ids 0, 1, ... in round order
    refined = runs.to_library(swimmer_metadata(sw, cx=st.cx, cu=st.cu))
    if path is not None:
        refined.save(path)
    return lib_all.merge(refined), time.perf_counter() - tic


def over_limit_share(lib, limit: float) -> float:
    """The share of ``lib``'s points at which some joint's relative angular velocity is above
    ``limit``: how often the library's own trajectories move faster than the limit allows."""
    from rhddp.swimmer.coordinates import internal_slices

    w = lib.z[:, internal_slices(lib.n_links)["ANGVEL"]]
    return float(((w[:, 1:] - w[:, :-1]).abs().amax(1) > limit).double().mean())
