"""``build_library``'s default growth (docs/design.md §5, "Growing a library"): the ladder,
the refined steps, the training episodes, and the pipeline's study libraries being exactly
what the public defaults build; ``evaluate.targets`` (episodes of a schedule the library was
not refined on).

Ground truths: the ladder composed by hand from the lower-level primitives
(:func:`library_tasks`, :func:`receding_horizon`, :func:`simulate`, :func:`failure_starts`,
:func:`refined_seeds`); the pipeline's own training episodes; the config's targets."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from test_study_checks import TINY, cfg

from experiments import pipeline as pl
from experiments.config import config_hash, receding_settings, run_swimmer, validate
from rhddp.controller import LibraryController
from rhddp.receding import RecedingSettings, concat_results, receding_horizon
from rhddp.refine import failure_starts, refined_seeds
from rhddp.settings import Limits, RefineSettings, grow_schedule, growth_ladder
from rhddp.simulate import simulate
from rhddp.swimmer import Swimmer
from rhddp.swimmer.system import swimmer_metadata
from rhddp.swimmer.tasks import DEFAULT_REFINE, build_library, jump_episodes, library_tasks

ST = RecedingSettings(horizon=12, steps=6)
EPISODES = dict(steps=40, jump_steps=(15, 30))


@pytest.fixture(scope="module")
def sw():
    return Swimmer(3)


def _by_hand(sw, size, grow, n_episodes, seed, starts=None):
    """The grown library's runs composed from the primitives: the base and every rest start
    in one batch, then per step the worst training episodes of the library so far
    (``starts(lib, x0, targets, steps, count)``: a step's starts chosen otherwise)."""
    steps = grow_schedule(size, grow, 0.5)
    n_rest = steps[-1][1]
    x0, tg, seeds = library_tasks(sw, n_rest, ST, seed=seed)
    first = receding_horizon(sw, x0, tg, ST, task_seeds=seeds)
    meta = swimmer_metadata(sw, cx=ST.cx, cu=ST.cu)
    episodes = jump_episodes(sw, n_episodes, seed=seed, **EPISODES)
    refined = None
    for r, (_, rest, ref) in enumerate(steps):
        have = 0 if refined is None else refined.X.shape[0]
        if ref == have:
            continue
        lib = first.to_library(meta).subset(range(1 + rest))
        if refined is not None:
            lib = lib.merge(refined.to_library(meta))
        xe, te, T = episodes(r)
        if starts is None:
            sim = simulate(sw, LibraryController(lib, gain_cap=None), xe, te, T)  # uncapped
            xs, ts, _, _ = failure_starts(sim, ref - have)
        else:
            xs, ts = starts(lib, xe, te, T, ref - have)
        new = receding_horizon(sw, xs, ts, ST, task_seeds=refined_seeds(seed, r, ref - have))
        refined = new if refined is None else concat_results(refined, new)
    return first if refined is None else concat_results(first, refined)


def test_the_default_ladder_is_the_studys_continued_every_40():
    assert growth_ladder(321) == [6, 11, 21, 41, 81, 121, 161, 201, 241, 281]
    assert growth_ladder(41) == [6, 11, 21] and growth_ladder(6) == [] and growth_ladder(1) == []
    assert growth_ladder(100) == [6, 11, 21, 41, 81]
    assert DEFAULT_REFINE == RefineSettings() and DEFAULT_REFINE.fraction == 0.5
    assert DEFAULT_REFINE.episodes == 64 and DEFAULT_REFINE.grow is None
    # half of each step refined: 41 = base + 21 rest starts + 19 refined
    assert RefineSettings().schedule(41)[-1] == (41, 21, 19)


def test_build_library_grows_by_default_as_the_ladder_composed_by_hand(sw):
    refine = RefineSettings(grow=(3, 6), episodes=8)
    lib, res = build_library(sw, 11, ST, limits=Limits(), seed=2, refine=refine,
                             episodes=jump_episodes(sw, 8, seed=2, **EPISODES))
    ref = _by_hand(sw, 11, [3, 6], 8, seed=2)
    assert torch.equal(res.X, ref.X) and torch.equal(res.U, ref.U)
    assert lib.n_trajectories == 11 and lib.metadata["refined"] == 4
    assert lib.metadata["grow"] == [3, 6, 11]


def test_libraries_on_the_ladder_are_nested(sw):
    refine = RefineSettings(grow=(3, 6), episodes=8)
    eps = jump_episodes(sw, 8, seed=0, **EPISODES)
    _, small = build_library(sw, 6, ST, refine=refine, episodes=eps)
    _, large = build_library(sw, 11, ST, refine=refine, episodes=eps)
    (_, rest6, ref6), (_, rest11, _) = grow_schedule(6, [3], 0.5)[-1], \
        grow_schedule(11, [3, 6], 0.5)[-1]
    # base and rest starts first, then the refined runs step by step
    assert torch.equal(small.X[: 1 + rest6], large.X[: 1 + rest6])
    assert torch.equal(small.X[1 + rest6:], large.X[1 + rest11: 1 + rest11 + ref6])


def test_without_refinement_it_is_the_base_and_rest_starts(sw):
    lib, res = build_library(sw, 3, ST, limits=Limits(), seed=1, refine=None)
    x0, tg, seeds = library_tasks(sw, 2, ST, seed=1)
    ref = receding_horizon(sw, x0, tg, ST, task_seeds=seeds)
    assert torch.equal(res.X, ref.X) and lib.metadata["refined"] == 0


def test_the_training_episodes_are_the_pipelines_on_the_studys_targets(sw):
    spec = validate(cfg(*TINY, "runtime.store=null"))
    ours = jump_episodes(sw, spec.library.refine_episodes, seed=5, steps=spec.evaluate.steps,
                         jump_steps=tuple(spec.targets.jump_steps))
    theirs = pl.refine_episodes(spec, run_swimmer(spec), 5)
    for r in (0, 1):
        (xa, ta, na), (xb, tb, nb) = ours(r), theirs(r)
        assert na == nb == spec.evaluate.steps and torch.equal(xa, xb)
        nose = sw.nose(xa)
        for t in (0, *spec.targets.jump_steps):
            assert torch.equal(ta(t, xa, nose), tb(t, xb, nose))


def test_the_studys_pipeline_library_is_build_librarys_default_growth():
    spec = validate(cfg(*TINY, "runtime.store=null", "library.size=11", "library.grow=[3,6]"))
    sw = run_swimmer(spec)
    lib, res = pl.build(spec, sw)
    st = receding_settings(spec)
    refine = RefineSettings(grow=(3, 6), episodes=spec.library.refine_episodes)
    ref, ref_res = build_library(
        sw, 11, st, limits=Limits(), seed=spec.library.seed, refine=refine,
        episodes=jump_episodes(sw, spec.library.refine_episodes, seed=spec.library.seed,
                               steps=spec.evaluate.steps,
                               jump_steps=tuple(spec.targets.jump_steps)))
    assert torch.equal(res.X, ref_res.X) and torch.equal(lib.z, ref.z)


@pytest.mark.parametrize("kwargs,match", [
    (dict(refine="yes"), "refine must be a RefineSettings"),
    (dict(branches=1), "branches=1 needs refine=None"),
    (dict(refine=RefineSettings(metric="cosine")), "metric"),
    (dict(refine=RefineSettings(pick="best")), "pick"),
    (dict(refine=None, episodes=lambda r: None), "episodes= and choose= are a grown"),
    (dict(refine=RefineSettings(fraction=0.0), choose=lambda *a: None), "choose="),
])
def test_bad_growth_arguments_are_named(sw, kwargs, match):
    with pytest.raises(ValueError, match=match):
        build_library(sw, 3, ST, **kwargs)


@pytest.mark.parametrize("kwargs,match", [
    (dict(fraction=1.0), "fraction"), (dict(fraction=-0.1), "fraction"),
    (dict(episodes=0), "episodes"), (dict(grow=(3, 0)), "grow"),
])
def test_bad_refine_settings_are_named(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RefineSettings(**kwargs)


def test_a_step_that_refines_more_than_the_training_episodes_is_refused():
    with pytest.raises(ValueError, match="refines 10 trajectories, more than the 8"):
        RefineSettings(grow=(), episodes=8).schedule(21)


# ---------------------------------------------------------------------- evaluate.targets

def _wide(*extra, jumps="[10,20]"):
    """The tiny study with the second schedule's episodes (``+evaluate/targets=wide``), made
    to fit its 40 steps and moved far away."""
    return cfg(*TINY, *extra, "+evaluate/targets=wide", f"evaluate.targets.jump_steps={jumps}",
               "evaluate.targets.distance=[7.0,8.0]")


def test_evaluate_targets_hashes_as_before_it_when_unset():
    from omegaconf import OmegaConf

    c = cfg("experiment=divergence_study")
    bare = OmegaConf.create(OmegaConf.to_container(c, resolve=True))
    del bare.evaluate["targets"]
    assert config_hash(c) == config_hash(bare)
    assert config_hash(_wide()) != config_hash(cfg(*TINY))


def test_evaluate_targets_moves_the_episodes_not_the_training_episodes():
    plain, wide = validate(cfg(*TINY, "runtime.store=null")), validate(_wide("runtime.store=null"))
    sw = run_swimmer(plain)
    x0, first, schedule = pl._draw(wide, sw)
    dist = torch.linalg.vector_norm(first - sw.nose(x0), dim=-1)
    assert bool(((dist >= 7.0 - 1e-9) & (dist <= 8.0 + 1e-9)).all())
    assert schedule.jump_steps == (10, 20)
    _, first_p, schedule_p = pl._draw(plain, sw)
    assert schedule_p.jump_steps == tuple(plain.targets.jump_steps) != (10, 20)
    # the library's training episodes, and so the library, stay those of ``targets``
    for r in (0, 1):
        a, b = pl.refine_episodes(plain, sw, 0)(r), pl.refine_episodes(wide, sw, 0)(r)
        assert torch.equal(a[0], b[0]) and a[1].jump_steps == b[1].jump_steps
    assert np.array_equal(pl.build(plain, sw)[1].X.numpy(), pl.build(wide, sw)[1].X.numpy())


@pytest.mark.parametrize("extra,match", [
    ((), r"evaluate\.targets\.jump_steps must not be empty"),
    (("evaluate.targets.distance=[0.0,1.0]",), r"evaluate\.targets\.distance"),
])
def test_a_bad_evaluate_schedule_is_named(extra, match):
    from experiments.config import ConfigError

    with pytest.raises(ConfigError, match=match):
        validate(cfg(*TINY, "+evaluate/targets=wide", "evaluate.targets.jump_steps=[]"
                     if not extra else "evaluate.targets.jump_steps=[10]", *extra))


def test_an_evaluate_jump_after_the_episodes_end_is_refused():
    from experiments.config import ConfigError

    # the tiny episodes have 40 steps: a jump at 220 would never happen
    with pytest.raises(ConfigError, match=r"evaluate\.targets\.jump_steps must be < "
                                          r"evaluate\.steps=40"):
        validate(cfg(*TINY, "+evaluate/targets=wide"))


def test_the_callers_episodes_are_counted_before_any_solve(sw):
    calls = []

    def solve(x0, targets, seeds):
        calls.append(len(seeds))
        raise AssertionError("solved before the check")

    with pytest.raises(ValueError, match="refines 5 trajectories, more than the 4 training"):
        build_library(sw, 11, ST, refine=RefineSettings(grow=()), solve=solve,
                      episodes=jump_episodes(sw, 4, seed=0, **EPISODES))
    assert calls == []


def test_the_default_training_schedule_is_the_studys():
    """``jump_episodes``' defaults restate the divergence study's targets and episodes, and
    ``RefineSettings``' the study's refinement: the public default is the study's library."""
    from rhddp.swimmer import tasks

    spec = validate(cfg("experiment=divergence_study"))
    tg = spec.targets
    assert (tuple(tg.distance), tg.angle) == (tasks.JUMP_DISTANCE, math.pi)
    assert tuple(tg.jump_steps) == tasks.JUMP_STEPS and tg.jump_angle == tasks.JUMP_ANGLE
    assert tuple(tg.jump_radius) == tasks.JUMP_RADIUS
    assert spec.evaluate.steps == tasks.JUMP_EPISODE_STEPS
    assert spec.library.refine_episodes == DEFAULT_REFINE.episodes
    assert spec.library.refine_fraction == DEFAULT_REFINE.fraction
    assert spec.library.refine_metric == DEFAULT_REFINE.metric
    assert growth_ladder(42) == spec.library.grow


def test_library_settings_lengthen_the_horizon_from_the_long_horizon_links_on():
    from rhddp.swimmer.tasks import LONG_HORIZON, LONG_HORIZON_FROM_LINKS, library_settings

    assert library_settings(Swimmer(LONG_HORIZON_FROM_LINKS - 1)) == RecedingSettings()
    assert LONG_HORIZON == 2 * RecedingSettings().horizon  # 4 s, the paper's 2 s doubled
    for d in (LONG_HORIZON_FROM_LINKS, 10):
        assert library_settings(Swimmer(d)) == RecedingSettings(horizon=LONG_HORIZON)
    # other fields change, the swimmer's horizon stays; a horizon given is the caller's
    assert library_settings(Swimmer(10), steps=150) == RecedingSettings(horizon=LONG_HORIZON,
                                                                        steps=150)
    assert library_settings(Swimmer(10), horizon=30).horizon == 30
    with pytest.raises(ValueError, match="not a RecedingSettings field: horizn"):
        library_settings(Swimmer(10), horizn=30)


def test_build_library_without_settings_solves_at_the_swimmers_library_horizon(sw, monkeypatch):
    # the long horizon moved down to 3 links (and shortened, for speed): a library built
    # without settings is solved at it, one built with settings at those
    from rhddp.swimmer import tasks

    monkeypatch.setattr(tasks, "LONG_HORIZON_FROM_LINKS", 3)
    monkeypatch.setattr(tasks, "LONG_HORIZON", 9)
    assert tasks.library_settings(sw).horizon == 9
    lib, res = build_library(sw, 1, refine=None)
    assert lib.metadata["horizon"] == 9 and lib.metadata["steps"] == RecedingSettings().steps
    lib, _ = build_library(sw, 1, ST, refine=None)
    assert lib.metadata["horizon"] == ST.horizon
