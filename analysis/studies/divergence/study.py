"""The divergence study (paper §4): closed-loop divergence under surprise target jumps against
library size, with library seeds, the single trajectory's target direction, limits, the
library metric and the integrator as factors.

    python -m analysis.divergence_study --out outputs/analysis/divergence-study [--quick]

For each link count and library seed one batch of receding-horizon trajectories is built
(:func:`rhddp.receding.receding_horizon`): the three *base* trajectories (a straight swimmer at
rest, its target 5 m from the nose straight ahead, aside or behind) and ``max(sizes) − 1``
extra ones from seeded random starts and targets (:func:`rhddp.receding.sample_tasks`). The
library of size ``k`` with base ``b`` is base ``b`` plus the first ``k − 1`` extras, so the
libraries of one seed are nested (a larger library only adds trajectories). With
``--branches`` every second extra is a branch trajectory instead (``library.branch_fraction
=0.5``), started on a rest start's trajectory, swimming, with a new target (:func:`extras`,
:func:`rhddp.receding.branch_starts`); the libraries stay nested. The study of the results
page (:data:`MAIN`, the CLI's default; ``--no-refine`` for rest starts only) *refines*: each
step up in size adds half its extras as trajectories started where the smaller library's
controller failed on training episodes (:func:`schedule`, :func:`base_library`,
:mod:`rhddp.refine`); the refined ones differ by base, the rest starts are shared. Each library
controls the pipeline's divergence episodes (``experiment=divergence_paper``: start at rest,
first target 3-6 m away, two surprise jumps within 1 rad of straight behind, 400 steps, 256
episodes; :func:`experiments.pipeline.evaluate`) under each limit setting (none; joint angular
velocity 2 rad/s, the paper's; torque 10 N m).

Every episode is classified twice:

- ``diverged`` (the pipeline's definition): a torque, joint angular velocity or kinetic
  energy crossed :class:`~rhddp.swimmer.params.DivergenceBounds` (100 N m, 30 rad/s, 1e3 J)
  or a value became non-finite;
- ``blow_up``: the same episode, simulated on with bounds 1000 times larger, became
  non-finite or crossed those: a numerical blow-up, not a brief crossing of a bound.

Without limits, the episodes are also run with the plant integrated in 5 RK4 substeps
(``swimmer.substeps=5``; the library is the same): a blow-up that disappears there is the
integrator's, one that stays is the controller's. Every library is evaluated with each of the
study's ``metrics`` (:data:`MAIN`: the controller's default, folded, and the wrapped one it
replaced; the first is the one the verdict reads); with ``raw_metric`` the base-ahead
libraries also with the paper's raw Euclidean metric on unwrapped angles (no limits).

A last check tests the earlier explanation of divergence ("the target offset dominates the
nearest neighbour") against the periodic-angle one: the base-ahead 21-trajectory library of
the first seed (3 and 5 links) with the target offset weighted 0.1-3 in either metric
(:func:`weight_check`, ``weights.parquet``).

Writes ``<out>/d<links>_s<seed>.parquet`` (one row per episode and configuration),
``weights.parquet``, the pooled libraries ``lib_d<links>_s<seed>.npz`` (built once) and the
refined ones ``lib_d<links>_s<seed>_refined_<base>.npz``,
``params.json`` and, last, ``done.json``; a file whose parameters match is
reused, so an interrupted study resumes.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import math
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")  # see benchmarks/bench_ddp.py

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

log = logging.getLogger("analysis.divergence_study")

#: Bumped when what the study measures changes (older files are then not reused).
METHOD = 1
BASES = {"ahead": 0.0, "aside": math.pi / 2, "behind": math.pi}
#: (label, torque limit, joint angular-velocity limit)
LIMITS = (("none", None, None), ("angular velocity 2 rad/s", None, 2.0),
          ("torque 10 N m", 10.0, None))
BLOW_UP_FACTOR = 1000.0


@dataclass(frozen=True)
class Study:
    """What to run. ``episodes``/``episode_steps``/``jump_steps``: the evaluation episodes
    (defaults: ``experiment=divergence_paper``'s); ``receding_steps``: steps per library
    trajectory (long enough to brake and stop); ``raw_metric``: also evaluate the base-ahead
    libraries with the raw metric; ``substeps``: the plant's substeps for the integrator check
    (1: skip it); ``branches``: every second extra is a branch trajectory (:func:`extras`);
    ``refine``: each step up in size adds half its extras (rounded down) as *refined*
    trajectories, one refinement round per step (:func:`schedule`, :func:`base_library`).
    ``refine`` defaults to False, what runs before it existed did (so their files are
    reused); the study of the results page is :data:`MAIN`, with refinement. ``metrics``:
    the controller metrics every library is evaluated with, under every limit setting (the
    first is the study's own, the one its verdict reads; :mod:`rhddp.library`);
    ``refine_metric``: the metric of the controller whose failures place the refined starts.
    Both default to ``"wrapped"``, what runs before they existed did."""

    links: tuple[int, ...] = (3, 5, 10)
    seeds: tuple[int, ...] = (0, 1, 2)
    bases: tuple[str, ...] = tuple(BASES)
    sizes: tuple[int, ...] = (1, 6, 11, 21, 41)
    horizon: int = 40
    receding_steps: int = 150
    episodes: int = 256
    episode_steps: int = 400
    jump_steps: tuple[int, ...] = (150, 250)
    raw_metric: bool = True
    substeps: int = 5
    equations: str = "exact"
    reward_form: str = "paper"
    weight_check: bool = True
    branches: bool = False
    method: int = METHOD
    refine: bool = False
    metrics: tuple[str, ...] = ("wrapped",)
    refine_metric: str = "wrapped"

    def __post_init__(self) -> None:
        from rhddp.library import check_metric

        if not self.metrics or len(set(self.metrics)) != len(self.metrics):
            raise ValueError(f"metrics must be distinct and not empty, got {self.metrics!r}")
        for m in (*self.metrics, self.refine_metric):
            check_metric(m)
        if self.branches and self.refine:
            raise ValueError("a study has branch or refined extras, not both "
                             "(branches=True and refine=True)")


#: The RLPy/GRL ports' equations and reward (issue 14, item 4): does the paper's divergence
#: follow from them? Torch backend only (slow), so smaller: ~7 min at 3 links, ~25 at 5 here.
RLPY = Study(links=(3, 5), seeds=(0,), bases=("ahead", "behind"), sizes=(1, 6, 21),
             equations="rlpy", reward_form="rlpy", raw_metric=False, weight_check=False)

QUICK = Study(links=(3, 5), seeds=(0, 1), sizes=(1, 6, 21), receding_steps=80, episodes=64,
              episode_steps=300, jump_steps=(100, 200), refine=True,
              metrics=("folded", "wrapped"))

#: The study of docs/results.md: every default, with refined extras, evaluated with the
#: controller's default metric (folded) and the wrapped one it replaced. The refined starts
#: stay those the wrapped controller's failures placed (what they were built with).
MAIN = Study(refine=True, metrics=("folded", "wrapped"))


def _spec(study: Study, d: int):
    """The pipeline's divergence-study config for ``d`` links with the study's episodes."""
    from analysis.jobs import compose_config
    from experiments.config import validate

    cfg = compose_config("evaluate", [
        "experiment=divergence_paper", f"swimmer.n_links={d}",
        f"receding.horizon={study.horizon}", f"receding.steps={study.receding_steps}",
        f"evaluate.episodes={study.episodes}", f"evaluate.steps={study.episode_steps}",
        f"targets.jump_steps=[{','.join(map(str, study.jump_steps))}]",
        "evaluate.library_file=unused.npz"])
    return validate(cfg)


def _setup(study: Study, d: int, seed: int):
    """The swimmer, the pipeline's config and the receding settings of one link count, seed."""
    from experiments.config import make_swimmer, receding_settings

    spec = _spec(study, d)
    sw = make_swimmer(spec.swimmer, equations=study.equations)
    st = dataclasses.replace(receding_settings(spec), seed=seed, reward_form=study.reward_form)
    return sw, spec, st


def _counts(study: Study) -> tuple[int, int]:
    """Rest-start and branch extras of the largest library."""
    n = max(study.sizes) - 1
    return (n - n // 2, n // 2) if study.branches else (n, 0)


def schedule(study: Study) -> list[tuple[int, int, int]]:
    """``(size, rest starts, refined)`` of each library size, in increasing size. Without
    ``study.refine`` every extra is a rest start; with it, each step up from the previous size
    (1 before the first) by ``Δ`` adds ``Δ − ⌊Δ/2⌋`` rest starts, then ``⌊Δ/2⌋`` refined
    trajectories found by one refinement round on the library with those rest starts
    (sizes 1, 6, 11, 21, 41: 0/0, 3/2, 6/4, 11/9, 21/19)."""
    out, rest, ref, prev = [], 0, 0, 1
    for size in sorted(set(study.sizes)):
        step = size - prev
        add = step // 2 if study.refine else 0
        rest, ref, prev = rest + step - add, ref + add, size
        out.append((size, rest, ref))
    return out


def extras(study: Study, size: int) -> list[int]:
    """The trajectory ids of the extras of the library of ``size`` (after its base): the rest
    starts in order, or with ``study.branches`` rest 0, branch 0, rest 1, branch 1, … —
    ``floor((size − 1) / 2)`` branches, each on a rest start the library holds
    (:func:`rhddp.receding.branch_starts`), so the libraries of a seed stay nested and each is
    drawn as ``build_library(size, branches=(size - 1) // 2)`` draws one. With
    ``study.refine``: the :func:`schedule`'s rest starts, then its refined trajectories, whose
    ids follow the pooled library's (:func:`base_library`)."""
    nb = len(study.bases)
    rest, _ = _counts(study)
    if study.refine:
        n_rest, n_ref = next((r, f) for s, r, f in schedule(study) if s == size)
        return [*range(nb, nb + n_rest), *range(nb + rest, nb + rest + n_ref)]
    if not study.branches:
        return list(range(nb, nb + size - 1))
    return [nb + i // 2 if i % 2 == 0 else nb + rest + i // 2 for i in range(size - 1)]


def build(study: Study, d: int, seed: int):
    """The receding-horizon trajectories of one link count and seed: the bases first (in
    ``study.bases`` order), then the rest-start extras, then (``study.branches``) the branch
    extras, started on the rest starts' trajectories. Returns ``(swimmer, spec, settings,
    RecedingResult)``."""
    import torch

    from rhddp.receding import (
        base_task,
        branch_min_step,
        branch_starts,
        concat_results,
        receding_horizon,
        sample_tasks,
    )

    sw, spec, st = _setup(study, d, seed)
    bases = [base_task(sw, 5.0, BASES[b]) for b in study.bases]
    rest, branches = _counts(study)
    distance = tuple(spec.library.distance)
    xs, ts = sample_tasks(sw, rest, seed=seed, distance=distance)
    x0 = torch.cat([x for x, _ in bases] + [xs])
    tg = torch.cat([t for _, t in bases] + [ts])
    res = receding_horizon(sw, x0, tg, st)
    if branches:
        xb, tb = branch_starts(sw, res.X[len(bases):], branches, seed=seed, distance=distance,
                               min_step=branch_min_step(study.receding_steps))
        res = concat_results(res, receding_horizon(sw, xb, tb, st))
    return sw, spec, st, res


def pooled(study: Study, d: int, seed: int, cache: Path | None = None):
    """The swimmer, config, receding settings and the library of every trajectory of one link
    count and seed (:func:`build`); with ``cache``, the library is kept in
    ``cache/lib_d<links>_s<seed>.npz`` and built only once (the weight check reuses it).
    Also returns the build's seconds (0 when read from the cache)."""
    from rhddp.library import TrajectoryLibrary, swimmer_metadata

    tag = "_branches" if study.branches else ""
    path = None if cache is None else Path(cache) / f"lib_d{d}_s{seed}{tag}.npz"
    if path is not None and path.is_file():
        return (*_setup(study, d, seed), TrajectoryLibrary.load(path), 0.0)
    tic = time.perf_counter()
    sw, spec, st, res = build(study, d, seed)
    lib = res.to_library(swimmer_metadata(sw, cx=st.cx, cu=st.cu))
    if path is not None:
        lib.save(path)
    return sw, spec, st, lib, time.perf_counter() - tic


def _episodes(spec, sw, lib, limits, metric: str, bounds_factor: float = 1.0):
    """One evaluation's per-episode metrics (numpy), through the pipeline's evaluate."""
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


def _blow_ups(spec, sw, lib, limits, metric: str, std: dict) -> dict:
    """The episodes simulated with bounds ``BLOW_UP_FACTOR`` times larger; only run when some
    episode crossed the ordinary bounds (a blow-up crosses them first, or is non-finite, which
    they report too)."""
    if not std["diverged"].any():
        return {"diverged": np.zeros_like(std["diverged"]),
                "reason": np.zeros_like(std["reason"])}
    return _episodes(spec, sw, lib, limits, metric, BLOW_UP_FACTOR)


def base_library(study: Study, d: int, seed: int, base: int, cache: Path | None = None,
                 pool=None, pick: str = "worst"):
    """The pooled library of one link count and seed (:func:`pooled`), with ``study.refine``
    followed by the refined trajectories of base ``base`` (an index into ``study.bases``): the
    library ``study.sizes`` says, grown one :func:`schedule` step at a time, each step's
    refined trajectories started where the library of that step's rest starts fails on
    training episodes (:func:`rhddp.refine.refine_library`, round ``r`` on
    :func:`experiments.pipeline.refine_episodes` of ``seed``, the episodes of the pipeline's
    ``library.refine_episodes``). With ``cache`` the refined runs are kept in
    ``lib_d<links>_s<seed>_refined_<base>.npz``. ``pool``: :func:`pooled`'s result, if the
    caller has it. ``pick="random"``: the control, refined starts at uniformly drawn training
    episodes instead of the worst (``lib_d<links>_s<seed>_random_<base>.npz``). Returns the
    library and the seconds spent refining it; :func:`extras` gives the ids of each size's
    library."""
    from experiments.pipeline import refine_episodes
    from rhddp.controller import LibraryController
    from rhddp.library import TrajectoryLibrary, swimmer_metadata
    from rhddp.receding import concat_results
    from rhddp.refine import refine_library

    sw, spec, st, lib_all, _ = pooled(study, d, seed, cache) if pool is None else pool
    if not study.refine:
        return lib_all, 0.0
    name = study.bases[base]
    kind = "refined" if pick == "worst" else pick
    path = None if cache is None else Path(cache) / f"lib_d{d}_s{seed}_{kind}_{name}.npz"
    if path is not None and path.is_file():
        return lib_all.merge(TrajectoryLibrary.load(path)), 0.0
    tic = time.perf_counter()
    nb = len(study.bases)
    episodes = refine_episodes(spec, sw, seed)
    meta = swimmer_metadata(sw, cx=st.cx, cu=st.cu)
    runs = None  # the refined runs so far, in round order
    for r, (_size, n_rest, n_ref) in enumerate(schedule(study)):
        have = 0 if runs is None else runs.X.shape[0]
        if n_ref == have:
            continue
        lib = lib_all.subset([base, *range(nb, nb + n_rest)])
        if runs is not None:
            lib = lib.merge(runs.to_library(meta))
        _, new, rounds = refine_library(sw, lib, [n_ref - have],
                                        lambda _k, r=r: episodes(r), st, pick=pick,
                                        controller=lambda lb: LibraryController(
                                            lb, metric=study.refine_metric),
                                        seed=int(np.random.SeedSequence(
                                            [seed, base, r]).generate_state(1)[0]))
        runs = new if runs is None else concat_results(runs, new)
        log.info("%d links, seed %d, base %s: refinement round %d: training episodes reached "
                 "%.0f%%, diverged %.0f%%; %d trajectories added", d, seed, name, r,
                 100 * rounds[0].reached, 100 * rounds[0].diverged, n_ref - have)
    if runs is None:
        return lib_all, 0.0
    refined = runs.to_library(meta)  # trajectory ids 0, 1, … in round order
    if path is not None:
        refined.save(path)
    return lib_all.merge(refined), time.perf_counter() - tic


def run_one(study: Study, d: int, seed: int, cache: Path | None = None) -> pd.DataFrame:
    """Every configuration of one link count and seed (module docstring)."""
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
                    std = _episodes(spec, sw, lib, lim, metric)
                    big = _blow_ups(spec, sw, lib, lim, metric, std)
                    row = {"n_links": d, "seed": seed, "base": base, "library_size": size,
                           "metric": metric, "limits": label,
                           "episode": np.arange(study.episodes),
                           **std, "blow_up": big["diverged"], "blow_up_reason": big["reason"]}
                    if fine is not None and label == "none":
                        sub = (_episodes(spec, fine, lib, lim, metric) if std["diverged"].any()
                               else std)  # nothing to attribute: not run
                        row.update(diverged_substeps=sub["diverged"],
                                   blow_up_substeps=_blow_ups(spec, fine, lib, lim, metric,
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
            ep = _episodes(spec, sw, weighted, LIMITS[0], metric)
            rows.append(pd.DataFrame({"n_links": d, "seed": seed, "library_size": size,
                                      "target_weight": w, "metric": metric,
                                      "episode": np.arange(study.episodes), **ep}))
    return pd.concat(rows, ignore_index=True)


def _json(value):
    return json.loads(json.dumps(value))  # as JSON reads it back (tuples become lists)


#: Fields a file's name holds (``d<links>_s<seed>``): studies differing only in these share
#: files, so a study can be run in parts (``--links 10 --seeds 2`` in another process).
PER_FILE = ("links", "seeds")


def _same(old: dict, new: dict, ignore: tuple[str, ...] = ()) -> bool:
    """The parameters of an earlier run equal ``new`` (but for ``ignore``); a field added to
    :class:`Study` since counts as equal when ``new`` has its default (what the earlier run
    did)."""
    defaults = _json(asdict(Study()))
    old = {**{k: v for k, v in defaults.items() if k not in old}, **old}
    return ({k: v for k, v in old.items() if k not in ignore}
            == {k: v for k, v in new.items() if k not in ignore})


def run(out: Path, study: Study = Study(), *, compute: bool = True) -> Path:
    """Run (or reuse) the study into ``out``; returns ``out``. ``compute=False``: nothing is
    computed, the files finished so far are marked for reading (``done.json`` with
    ``"partial": true``; the next call with ``compute=True`` completes the study)."""
    import torch

    torch.set_num_threads(1)
    out.mkdir(parents=True, exist_ok=True)
    params = _json(asdict(study))
    pfile = out / "params.json"
    stored = json.loads(pfile.read_text()) if pfile.is_file() else None
    if stored is not None and not _same(stored, params, PER_FILE):
        for old in out.glob("d*_s*.parquet"):  # another study: its files are not ours
            old.unlink()
        stored = None
    union = dict(params)
    if stored is not None:  # the same study in parts: the files of every part
        union.update({k: sorted(set(stored.get(k, [])) | set(params[k])) for k in PER_FILE})
    pfile.write_text(json.dumps(union, indent=2) + "\n")
    done = out / "done.json"
    if done.is_file():
        marker = json.loads(done.read_text())
        if _same(marker.get("params", {}), params) and not marker.get("partial"):
            return out
    done.unlink(missing_ok=True)
    missing = []
    for d in study.links:  # fewest links first: early results while the rest runs
        for seed in study.seeds:
            path = out / f"d{d}_s{seed}.parquet"
            if path.is_file():
                continue
            if not compute:
                missing.append(path.name)
                continue
            df = run_one(study, d, seed, out)
            tmp = path.with_suffix(".tmp")
            df.to_parquet(tmp, index=False)
            os.replace(tmp, path)  # whole files only: an interrupted run resumes here
    weights = out / "weights.parquet"
    if study.weight_check and not weights.is_file() and compute:
        size = 21 if 21 in study.sizes else max(study.sizes)
        frames = [weight_check(study, d, study.seeds[0], size, out)
                  for d in study.links if d <= 5]
        if frames:
            tmp = weights.with_suffix(".tmp")
            pd.concat(frames, ignore_index=True).to_parquet(tmp, index=False)
            os.replace(tmp, weights)
    df = read(out)
    col = "wall_s" if "wall_s" in df else "build_s"  # files of an earlier version: builds only
    wall = float(df.groupby(["n_links", "seed"])[col].first().sum())
    # the pipeline's completion marker: analysis.common.run_dirs then reads this directory
    done.write_text(json.dumps({"params": params, "wall_time_s": round(wall, 1),
                                "rows": len(df), "partial": bool(missing),
                                "missing": missing}, indent=2) + "\n")
    if missing:
        log.warning("divergence study %s drawn without %s (not computed yet)", out, missing)
    return out


def read(out: Path) -> pd.DataFrame:
    """Every episode row of the study in ``out``."""
    return read_dirs([out])


def read_dirs(dirs) -> pd.DataFrame:
    """Every episode row of the studies in ``dirs``."""
    files = [p for d in dirs for p in sorted(Path(d).glob("d*_s*.parquet"))]
    if not files:
        raise SystemExit(f"no divergence-study files in {[str(d) for d in dirs]}")
    return pd.concat([pd.read_parquet(p) for p in files], ignore_index=True)


def read_weights(dirs) -> pd.DataFrame | None:
    """The target-weight check's rows (None if no study in ``dirs`` has one)."""
    files = [Path(d) / "weights.parquet" for d in dirs if (Path(d) / "weights.parquet").is_file()]
    return pd.concat([pd.read_parquet(p) for p in files], ignore_index=True) if files else None


def params_of(dirs) -> dict:
    """The :class:`Study` parameters of the first of ``dirs``."""
    return json.loads((Path(list(dirs)[0]) / "params.json").read_text())


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m analysis.divergence_study",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("outputs/analysis/divergence-study"))
    ap.add_argument("--quick", action="store_true", help="a small study (minutes)")
    ap.add_argument("--rlpy", action="store_true",
                    help="the RLPy/GRL equations and reward (torch backend; slow)")
    ap.add_argument("--equations", choices=["exact", "rlpy"],
                    help="override the study's equations (e.g. --rlpy --equations exact: "
                         "the variant's reward alone)")
    ap.add_argument("--reward-form", choices=["paper", "rlpy"],
                    help="override the study's reward")
    ap.add_argument("--branches", action=argparse.BooleanOptionalAction, default=None,
                    help="every second extra trajectory a branch (rhddp.receding."
                         "branch_starts); default: all extras start at rest")
    ap.add_argument("--refine", action=argparse.BooleanOptionalAction, default=None,
                    help="half of each size step's extras refined (rhddp.refine); default: "
                         "on for the main study, off for --rlpy")
    ap.add_argument("--links", type=int, nargs="+")
    ap.add_argument("--seeds", type=int, nargs="+")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="[%(asctime)s][%(name)s] %(message)s",
                        datefmt="%H:%M:%S")
    study = QUICK if a.quick else RLPY if a.rlpy else MAIN
    if a.links:
        study = dataclasses.replace(study, links=tuple(a.links))
    if a.seeds:
        study = dataclasses.replace(study, seeds=tuple(a.seeds))
    if a.equations:
        study = dataclasses.replace(study, equations=a.equations)
    if a.reward_form:
        study = dataclasses.replace(study, reward_form=a.reward_form)
    if a.branches is not None:
        study = dataclasses.replace(study, branches=a.branches,
                                    refine=study.refine and not a.branches)
    if a.refine is not None:
        study = dataclasses.replace(study, refine=a.refine)
    run(a.out, study)


if __name__ == "__main__":
    main()
