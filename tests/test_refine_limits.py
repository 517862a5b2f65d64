"""Refinement trained under limits (docs/design.md §5, "Growing a library"):
``RefineSettings.limits`` runs each growth step's training episodes under every limit
setting it names and splits the step's refined starts among them; the pipeline's
``library.refine_limits`` is the same, a store key of its own.

Ground truths: the ladder composed by hand from the primitives (:func:`library_tasks`,
:func:`receding_horizon`, :func:`simulate` with a limited :class:`LibraryController`,
:func:`failure_starts`, :func:`refined_seeds`); the pipeline's library built without a store;
the default configuration's hash and store keys from before the key existed."""

from __future__ import annotations

import pytest
import torch
from omegaconf import OmegaConf
from test_growth_defaults import EPISODES, ST
from test_growth_defaults import _by_hand as by_hand
from test_study_checks import TINY, cfg

from experiments import library_builder
from experiments import pipeline as pl
from experiments.config import ConfigError, config_hash, receding_settings, run_swimmer, validate
from rhddp.controller import LibraryController
from rhddp.receding import receding_horizon
from rhddp.refine import failure_starts, step_starts
from rhddp.settings import Limits, RecedingSettings, RefineSettings
from rhddp.simulate import simulate
from rhddp.swimmer import Swimmer
from rhddp.swimmer.tasks import build_library, jump_episodes, library_tasks

SLOW = Limits(angular_velocity=0.5)  # slow enough for 3 links' training episodes to differ
MIXED = (None, SLOW)
MIXED_CFG = "library.refine_limits=[{angular_velocity: null},{angular_velocity: 0.5}]"


@pytest.fixture(scope="module")
def sw():
    return Swimmer(3)


def _by_hand(sw, size, grow, n_episodes, seed, limits, gain_cap=None):
    """The grown library's runs (:func:`test_growth_defaults._by_hand`) with each step's
    training episodes simulated under each limit setting (by the controller capped at
    ``gain_cap``), the step's refined starts split among them (the first takes the odd one),
    the worst of each setting's episodes first, passing over a start an earlier setting took,
    the settings' starts in their order."""
    def starts(lib, xe, te, T, count):
        n = len(limits)
        xs, ts = [], []
        for i, lim in enumerate(limits):
            c = count // n + (1 if i < count % n else 0)
            if c:
                sim = simulate(sw, LibraryController(lib, limits=lim, gain_cap=gain_cap), xe, te,
                               T)
                a, b, _, _ = failure_starts(sim, xe.shape[0])
                new = [j for j in range(a.shape[0]) if not any(
                    torch.equal(a[j], x) and torch.equal(b[j], t)
                    for x, t in zip(xs, ts, strict=True))]
                for j in new[:c]:
                    xs.append(a[j])
                    ts.append(b[j])
        return torch.stack(xs), torch.stack(ts)

    return by_hand(sw, size, grow, n_episodes, seed, starts=starts)


@pytest.mark.parametrize("given,meta", [
    ({"limits": MIXED}, {"refine_limits": [None, {"torque": None, "angular_velocity": 0.5}]}),
    # refinement by the capped controller (tests/test_refine_gain_cap.py); 1: the tightest cap
    ({"gain_cap": 1.0}, {"refine_gain_cap": 1.0}),
])
def test_refinement_under_limits_or_a_cap_is_the_ladder_composed_by_hand(sw, given, meta):
    eps = jump_episodes(sw, 8, seed=2, **EPISODES)
    lib, res = build_library(sw, 11, ST, limits=Limits(), seed=2, episodes=eps,
                             refine=RefineSettings(grow=(3, 6), episodes=8, **given))
    ref = _by_hand(sw, 11, [3, 6], 8, seed=2, limits=given.get("limits", (None,)),
                   gain_cap=given.get("gain_cap"))
    assert torch.equal(res.X, ref.X) and torch.equal(res.U, ref.U)
    assert {k: lib.metadata[k] for k in meta} == meta
    # the limited (capped) simulations placed starts of their own: not the default ladder's
    plain_lib, plain = build_library(sw, 11, ST, limits=Limits(), seed=2, episodes=eps,
                                     refine=RefineSettings(grow=(3, 6), episodes=8))
    assert torch.equal(plain.X[:6], res.X[:6])  # base and rest starts untouched
    assert not torch.equal(plain.X[6:], res.X[6:])
    assert not set(meta) & set(plain_lib.metadata)
    if "limits" not in given:
        return
    only = _by_hand(sw, 11, [3, 6], 8, seed=2, limits=(SLOW,))
    _, lim = build_library(sw, 11, ST, limits=Limits(), seed=2, episodes=eps,
                           refine=RefineSettings(grow=(3, 6), episodes=8, limits=(SLOW,)))
    assert torch.equal(lim.X, only.X)


def test_the_default_refines_without_limits(sw):
    assert RefineSettings().limits == (None,)
    assert RefineSettings(limits=(Limits(),)).limits == (None,)  # inactive is no limit
    eps = jump_episodes(sw, 8, seed=1, **EPISODES)
    lib, res = build_library(sw, 6, ST, limits=Limits(), seed=1, episodes=eps,
                             refine=RefineSettings(grow=(3,), episodes=8, limits=(None,)))
    assert torch.equal(res.X, _by_hand(sw, 6, [3], 8, seed=1, limits=(None,)).X)
    assert "refine_limits" not in lib.metadata


def test_step_starts_reports_the_mean_over_the_settings(sw, monkeypatch):
    import rhddp.refine as refine_module

    lib, _ = build_library(sw, 3, ST, seed=0, refine=None)
    eps = jump_episodes(sw, 8, seed=0, **EPISODES)
    both = step_starts(sw, lib, 3, eps, 0, limits=MIXED)
    a = step_starts(sw, lib, 2, eps, 0)
    b = step_starts(sw, lib, 1, eps, 0, limits=(SLOW,))
    assert torch.equal(both.x0, torch.cat([a.x0, b.x0]))
    assert both.episodes == a.episodes + b.episodes and both.steps == a.steps + b.steps
    assert both.reached == pytest.approx((a.reached + b.reached) / 2)
    assert both.diverged == pytest.approx((a.diverged + b.diverged) / 2)
    # one start: only the first setting is simulated
    calls = []

    def counted(swimmer, controller, *args, **kwargs):
        calls.append(controller.limits)
        return simulate(swimmer, controller, *args, **kwargs)

    monkeypatch.setattr(refine_module, "simulate", counted)
    one = step_starts(sw, lib, 1, eps, 0, limits=MIXED)
    assert calls == [None]
    first = step_starts(sw, lib, 1, eps, 0)
    assert torch.equal(one.x0, first.x0) and one.reached == first.reached
    assert one.diverged == first.diverged


def test_a_later_setting_passes_over_the_starts_an_earlier_one_took(sw):
    """A limit that never acts simulates the same episodes: the second setting's starts are
    then the next worst, not the first setting's again."""
    lib, _ = build_library(sw, 3, ST, seed=0, refine=None)
    eps = jump_episodes(sw, 8, seed=0, **EPISODES)
    never = Limits(angular_velocity=1e6)
    both = step_starts(sw, lib, 4, eps, 0, limits=(None, never))
    worst = step_starts(sw, lib, 4, eps, 0)
    assert torch.equal(both.x0, worst.x0) and torch.equal(both.targets, worst.targets)
    assert both.episodes == worst.episodes and len(set(both.episodes)) == 4


@pytest.mark.parametrize("count,n,want", [(5, 2, [3, 2]), (1, 2, [1, 0]), (4, 1, [4]),
                                           (7, 3, [3, 2, 2])])
def test_a_steps_starts_are_split_among_the_settings(count, n, want):
    three = (None, Limits(angular_velocity=1.0), Limits(angular_velocity=2.0))
    assert RefineSettings(limits=three[:n]).split(count) == want


@pytest.mark.parametrize("limits", [(), ("angular_velocity",), None, (None, 2.0)])
def test_bad_refine_limits_are_named(limits):
    with pytest.raises(ValueError, match="refine limits must be a non-empty tuple"):
        RefineSettings(limits=limits)


@pytest.mark.parametrize("limits", [(SLOW, Limits(angular_velocity=0.5)), (None, Limits())])
def test_a_setting_named_twice_is_refused(limits):
    with pytest.raises(ValueError, match="refine limits name a setting twice"):
        RefineSettings(limits=limits)


# ---------------------------------------------------------------------- the pipeline
def test_the_pipelines_refine_limits_are_build_librarys(tmp_path):
    spec = validate(cfg(*TINY, "runtime.store=null", "library.size=11", "library.grow=[3,6]",
                        MIXED_CFG))
    sw = run_swimmer(spec)
    lib, res = pl.build(spec, sw)
    ref_lib, ref = build_library(
        sw, 11, receding_settings(spec), limits=Limits(), seed=spec.library.seed,
        refine=RefineSettings(grow=(3, 6), episodes=spec.library.refine_episodes, limits=MIXED),
        episodes=pl.refine_episodes(spec, sw, spec.library.seed))
    assert torch.equal(res.X, ref.X) and torch.equal(lib.z, ref_lib.z)
    # through a store, filed under keys of their own: a default build after it reads none of
    # the limited steps (it is the default built without a store)
    store = f"runtime.store={tmp_path / 'store'}"
    over = (*TINY, store, "library.size=11", "library.grow=[3,6]")
    mixed = validate(cfg(*over, MIXED_CFG))
    _, stored = pl.build(mixed, sw)
    assert torch.equal(stored.X, res.X)
    _, plain = pl.build(validate(cfg(*over)), sw)
    _, fresh = pl.build(validate(cfg(*TINY, "runtime.store=null", "library.size=11",
                                     "library.grow=[3,6]")), sw)
    assert torch.equal(plain.X, fresh.X) and not torch.equal(plain.X, res.X)
    again, _ = pl.build(mixed, sw)  # everything from the store now
    assert again.metadata["trajectories_computed"] == 0


def test_refine_limits_hash_as_before_them_when_empty():
    c = cfg("experiment=divergence_study", "limits=angular_velocity")
    bare = OmegaConf.create(OmegaConf.to_container(c, resolve=True))
    del bare.library["refine_limits"]
    assert config_hash(c) == config_hash(bare)
    assert config_hash(cfg("experiment=divergence_study", MIXED_CFG)) != config_hash(
        cfg("experiment=divergence_study"))


def test_a_bad_refine_limit_is_named():
    with pytest.raises(ConfigError, match=r"library\.refine_limits\.angular_velocity"):
        validate(cfg(*TINY, "library.refine_limits=[{angular_velocity: -1.0}]"))


@pytest.mark.parametrize("extra,match", [
    (("library.grow=[]", MIXED_CFG), "set library.grow with it"),
    (("library.refine_limits=[{angular_velocity: 0.5},{angular_velocity: 0.5}]",),
     "names a limit setting twice"),
])
def test_bad_refine_limits_configs_are_named(extra, match):
    with pytest.raises(ConfigError, match=r"library\.refine_limits .*" + match):
        validate(cfg(*TINY, *extra))


def test_refine_limits_are_read_as_the_settings():
    spec = validate(cfg(*TINY, MIXED_CFG))
    assert library_builder.refine_limits(spec.library) == MIXED
    assert library_builder.refine_limits(validate(cfg(*TINY)).library) == (None,)


# ---------------------------------------------------------------------- build_library(limits=)
def test_build_library_limits_swims_and_refines_under_them(sw):
    """``limits=``: every trajectory ``receding_horizon(..., limits=...)`` of its task and the
    refined starts placed where the library fails under them: the ladder composed by hand with
    the limited solver and refinement."""
    from rhddp.swimmer.tasks import receding_solver

    eps = jump_episodes(sw, 8, seed=2, **EPISODES)
    refine = RefineSettings(grow=(3, 6), episodes=8)
    lib, res = build_library(sw, 11, ST, seed=2, episodes=eps, refine=refine, limits=SLOW)
    ref, ref_res = build_library(sw, 11, ST, seed=2, episodes=eps, solve=receding_solver(
        sw, ST, limits=SLOW), refine=RefineSettings(grow=(3, 6), episodes=8, limits=(SLOW,)))
    assert torch.equal(res.X, ref_res.X) and torch.equal(res.U, ref_res.U)
    assert torch.equal(lib.z, ref.z)
    assert lib.metadata["swum_angular_velocity_limit"] == 0.5
    assert lib.metadata["swum_torque_limit"] is None
    # the base trajectory is receding_horizon under the limits itself
    x0, tg, seeds = library_tasks(sw, 0, ST, seed=2)
    base = receding_horizon(sw, x0, tg, ST, task_seeds=seeds, limits=SLOW)
    assert torch.equal(res.X[:1], base.X)
    _, free = build_library(sw, 11, ST, limits=Limits(), seed=2, episodes=eps, refine=refine)
    assert not torch.equal(free.X, res.X)  # the limits changed the library
    # a refine that names its own limits keeps them
    _, mixed = build_library(sw, 11, ST, seed=2, episodes=eps, limits=SLOW,
                             refine=RefineSettings(grow=(3, 6), episodes=8, limits=MIXED))
    assert torch.equal(mixed.X[:6], res.X[:6]) and not torch.equal(mixed.X[6:], res.X[6:])
    # without refinement: the rest starts swum under the limits
    lib0, res0 = build_library(sw, 3, ST, seed=2, refine=None, limits=SLOW)
    x0, tg, seeds = library_tasks(sw, 2, ST, seed=2)
    assert torch.equal(res0.X, receding_horizon(sw, x0, tg, ST, task_seeds=seeds,
                                                limits=SLOW).X)
    assert lib0.metadata["swum_angular_velocity_limit"] == 0.5


def test_by_default_build_library_swims_under_the_2_rad_s_limit_from_4_links_on(sw):
    """The default ``limits``: :func:`default_limits` (2 rad/s on the joints from 4 links on,
    none at 3) with the default solver, the same library as those limits given; with a
    ``solve`` of the caller's, no limits (that solver swims the trajectories)."""
    from rhddp.swimmer.tasks import (
        LIBRARY_LIMITS,
        LIMITED_FROM_LINKS,
        default_limits,
        receding_solver,
    )

    assert LIBRARY_LIMITS == Limits(angular_velocity=2.0) and LIMITED_FROM_LINKS == 4
    assert default_limits(Swimmer(3)) == Limits()
    assert all(default_limits(Swimmer(d)) == LIBRARY_LIMITS for d in (4, 5, 10))
    sw4 = Swimmer(4)
    st = RecedingSettings(horizon=8, steps=4)
    lib, res = build_library(sw4, 2, st, seed=2, refine=None)
    ref, ref_res = build_library(sw4, 2, st, seed=2, refine=None,
                                 limits=Limits(angular_velocity=2.0))
    assert torch.equal(res.X, ref_res.X) and torch.equal(lib.z, ref.z)
    assert lib.metadata["swum_angular_velocity_limit"] == 2.0
    _, free = build_library(sw4, 2, st, seed=2, refine=None, limits=Limits())
    assert not torch.equal(free.X, res.X)
    _, own = build_library(sw4, 2, st, seed=2, refine=None, solve=receding_solver(sw4, st))
    assert torch.equal(own.X, free.X)
    # 3 links: none by default
    _, three = build_library(sw, 2, ST, seed=2, refine=None)
    _, three_free = build_library(sw, 2, ST, seed=2, refine=None, limits=Limits())
    assert torch.equal(three.X, three_free.X)
    assert LIBRARY_LIMITS == Limits(angular_velocity=2.0)  # the default was not mutated


def test_the_pipelines_limited_library_is_build_librarys_limits():
    spec = validate(cfg(*TINY, "runtime.store=null", "library.size=11", "library.grow=[3,6]",
                        "library.limits.angular_velocity=0.5",
                        "library.refine_limits=[{angular_velocity: 0.5}]"))
    sw = run_swimmer(spec)
    lib, res = pl.build(spec, sw)
    ref_lib, ref = build_library(
        sw, 11, receding_settings(spec), seed=spec.library.seed, limits=SLOW,
        refine=RefineSettings(grow=(3, 6), episodes=spec.library.refine_episodes),
        episodes=pl.refine_episodes(spec, sw, spec.library.seed))
    assert torch.equal(res.X, ref.X) and torch.equal(lib.z, ref_lib.z)


@pytest.mark.parametrize("kwargs,match", [
    (dict(limits=2.0), "limits must be a Limits or None, got 2.0"),
    (dict(limits=SLOW, solve=lambda *a: None), "limits= swims the trajectories"),
])
def test_bad_build_limits_are_named(sw, kwargs, match):
    with pytest.raises(ValueError, match=match):
        build_library(sw, 3, ST, refine=None, **kwargs)
