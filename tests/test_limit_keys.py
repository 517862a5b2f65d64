"""The pipeline keys behind the divergence study's limit diagnostics (docs/pipeline.md, "The
divergence study"; docs/studies/divergence.md): ``evaluate.limit_rule`` (the angular-velocity
limit's rules, :mod:`rhddp.swimmer.limit_rules`), ``library.limits`` (trajectories swum under
limits, a store key of their own), ``evaluate.steps_of`` / ``steps_torque`` (the steps of
chosen episodes) and :func:`experiments.readers.run_library`.

Ground truths: the rule applied by hand to the library controller's output and the episodes
simulated directly; ``receding_horizon(..., limits=...)`` called directly; the steps table of
every episode, of which a chosen one's rows are a subset; a run's own ``library.npz``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
from omegaconf import OmegaConf
from test_study_checks import cfg

from analysis.jobs import run_job
from experiments import config as C
from experiments import library_builder
from experiments import pipeline as pl
from experiments.config import ConfigError, config_hash, receding_settings, run_swimmer, validate
from experiments.readers import read_runs, run_library
from experiments.store import TrajectoryStore, key_of
from rhddp.controller import LibraryController
from rhddp.receding import receding_horizon
from rhddp.settings import Limits
from rhddp.swimmer import Swimmer
from rhddp.swimmer.limit_rules import RULES, RuledController, lookahead, scaled
from rhddp.swimmer.tasks import library_tasks

TINY = ["experiment=tiny", "evaluate.episodes=6", "evaluate.steps=30", "runtime.record=false"]




def test_the_pipeline_names_the_swimmers_rules():
    assert C.LIMIT_RULES == RULES and C.LIMIT_RULES[0] == "zero"
    assert C.STEPS_OF[0] == "all"


@pytest.mark.parametrize("section,key,other", [
    ("evaluate", "limit_rule", "scaled"), ("evaluate", "steps_of", "torque"),
    ("evaluate", "steps_torque", "50"), ("library", "limits", None)])
def test_keys_added_later_hash_as_before_them_at_their_old_value(section, key, other):
    over = ["experiment=divergence_study", "limits=angular_velocity"]
    c = cfg(*over)
    bare = OmegaConf.create(OmegaConf.to_container(c, resolve=True))
    del bare[section][key]
    assert config_hash(c) == config_hash(bare)
    changed = (f"{section}.{key}={other}" if other is not None
               else "library.limits.angular_velocity=2")
    assert config_hash(cfg(*over, changed)) != config_hash(c)


@pytest.mark.parametrize("overrides,key", [
    (["evaluate.limit_rule=brake", "limits=angular_velocity"], "evaluate.limit_rule"),
    (["evaluate.limit_rule=scaled"], "evaluate.limit_rule"),  # no angular-velocity limit
    (["evaluate.steps_of=some"], "evaluate.steps_of"),
    (["evaluate.steps_torque=-1"], "evaluate.steps_torque"),
    (["library.limits.angular_velocity=-2"], "library.limits.angular_velocity"),
    (["library.limits.torque=0"], "library.limits.torque"),
])
def test_bad_values_are_named(overrides, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        validate(cfg("experiment=tiny", *overrides))


# ---------------------------------------------------------------------- limit rules
@pytest.fixture(scope="module")
def tiny():
    spec = validate(cfg(*TINY, "runtime.store=null"))
    sw = run_swimmer(spec)
    return spec, sw, pl.build(spec, sw)[0]


@pytest.mark.parametrize("rule", ["scaled", "lookahead"])
def test_a_ruled_controller_is_its_rule_on_the_library_controllers_torques(tiny, rule):
    spec, sw, lib = tiny
    z = lib.z[::7][:5].clone()
    z[:, -sw.n_links:] *= 20.0  # fast joints, so that the rule acts
    plain = LibraryController(lib, metric="wrapped")
    u = plain(z).u
    fn = {"scaled": scaled, "lookahead": lookahead}[rule]
    want = fn(sw, z, u, 2.0)
    got = RuledController(plain, sw, Limits(angular_velocity=2.0), rule)(z)
    assert torch.equal(got.u, want) and torch.equal(got.index, plain(z).index)
    assert not torch.equal(want, u)  # the rule changed something
    clipped = RuledController(plain, sw, Limits(angular_velocity=2.0, torque=0.5), rule)(z)
    assert torch.equal(clipped.u, want.clamp(-0.5, 0.5))


def test_a_ruled_controller_refuses_what_is_not_a_rule(tiny):
    _, sw, lib = tiny
    ctl = LibraryController(lib)
    with pytest.raises(ValueError, match="'zero'"):
        RuledController(ctl, sw, Limits(angular_velocity=2.0), "zero")
    with pytest.raises(ValueError, match="needs an angular-velocity limit"):
        RuledController(ctl, sw, Limits(torque=1.0), "scaled")
    with pytest.raises(ValueError, match="'brake'"):
        RuledController(ctl, sw, Limits(angular_velocity=2.0), "brake")


def test_a_run_with_a_limit_rule_is_that_controller_simulated_directly(tiny):
    from rhddp.simulate import simulate

    base, sw, lib = tiny
    spec = validate(cfg(*TINY, "runtime.store=null", "limits=angular_velocity",
                        "evaluate.limit_rule=scaled", "evaluate.metric=wrapped"))
    ev = pl.evaluate(spec, sw, lib)
    x0, _, schedule = pl._draw(spec, sw)
    ctl = RuledController(LibraryController(lib, metric="wrapped"), sw,
                          Limits(angular_velocity=2.0), "scaled")
    sim = simulate(sw, ctl, x0, schedule, spec.evaluate.steps)
    assert torch.equal(ev.sim.actions, sim.actions)
    zero = pl.evaluate(validate(cfg(*TINY, "runtime.store=null", "limits=angular_velocity",
                                    "evaluate.metric=wrapped")), sw, lib)
    assert not torch.equal(zero.sim.actions, sim.actions)  # the rule is not the default's


# ---------------------------------------------------------------------- library.limits
def test_trajectories_without_limits_keep_their_store_key():
    sw = Swimmer(3)
    st = receding_settings(validate(cfg("experiment=tiny")))
    x0, tg = torch.zeros(sw.state_dim, dtype=torch.float64), torch.ones(2, dtype=torch.float64)
    plain = library_builder.trajectory_spec(sw, st, x0, tg, 3)
    assert "limits" not in plain
    for off in (None, Limits()):
        assert key_of(library_builder.trajectory_spec(sw, st, x0, tg, 3, off)) == key_of(plain)
    swum = library_builder.trajectory_spec(sw, st, x0, tg, 3, Limits(angular_velocity=2.0))
    assert key_of(swum) != key_of(plain)


def test_library_limits_swim_the_trajectories_under_them(tmp_path):
    """library.limits: each trajectory is receding_horizon(..., limits=...) of its task, filed
    under a key of its own (the trajectories without limits stay in the store as they were)."""
    over = [*TINY, "library.limits.angular_velocity=0.5", f"runtime.store={tmp_path}"]
    spec = validate(cfg(*over))
    sw = run_swimmer(spec)
    lib, res = pl.build(spec, sw)
    st = receding_settings(spec)
    x0, tg, seeds = library_tasks(sw, spec.library.size - 1, st, seed=spec.library.seed,
                                  distance=tuple(spec.library.distance))
    ref = receding_horizon(sw, x0, tg, st, task_seeds=seeds,
                           limits=Limits(angular_velocity=0.5))
    assert torch.equal(res.X, ref.X) and torch.equal(res.U, ref.U)
    free = receding_horizon(sw, x0, tg, st, task_seeds=seeds)
    assert not torch.equal(free.U, ref.U)  # the limit acted
    assert lib.metadata["swum_angular_velocity_limit"] == 0.5
    again, _ = pl.build(spec, sw)  # from the store
    assert again.metadata["trajectories_computed"] == 0 and torch.equal(again.z, lib.z)
    unlimited = validate(cfg(*TINY, f"runtime.store={tmp_path}"))
    got, _ = pl.build(unlimited, sw)
    assert got.metadata["trajectories_computed"] == spec.library.size  # not the limited ones
    assert sum(1 for _ in TrajectoryStore(tmp_path).entries()) == 2 * spec.library.size


# ---------------------------------------------------------------------- steps_of
def _steps(out: Path, *over: str) -> tuple[pd.DataFrame, pd.DataFrame]:
    run = run_job("run", [*TINY, f"out_dir={out}", f"runtime.store={out}/store",
                          "outputs=[episodes,steps]", *over])
    return read_runs([run]), read_runs([run], "steps")


def test_steps_of_keeps_the_rows_of_the_chosen_episodes(tmp_path):
    ep, every = _steps(tmp_path)
    peak = every.groupby("episode").torque.apply(lambda t: np.abs(np.stack(t.to_numpy())).max())
    cut = float(np.median(peak))
    _, some = _steps(tmp_path, "evaluate.steps_of=torque", f"evaluate.steps_torque={cut}")
    want = sorted(peak.index[peak > cut])
    assert 0 < len(want) < len(peak) and sorted(some.episode.unique()) == want
    same = every[every.episode.isin(want)].reset_index(drop=True)
    cols = ["episode", "step", "nn_index", "distance", "reward"]
    pd.testing.assert_frame_equal(some[cols].reset_index(drop=True), same[cols])
    assert all(np.array_equal(a, b) for a, b in zip(some.internal, same.internal, strict=True))
    tight = ["evaluate.bounds.max_torque=0.5", "evaluate.steps_of=diverged"]
    ep2, div = _steps(tmp_path, *tight)
    assert ep2.diverged.any()
    assert sorted(div.episode.unique()) == sorted(ep2.episode[ep2.diverged])


def test_simulation_rows_are_the_batchs_records(tiny):
    spec, sw, lib = tiny
    sim = pl.evaluate(spec, sw, lib).sim
    pick = torch.tensor([3, 0])
    part = sim.rows(pick)
    for name in ("states", "internal", "actions", "rewards", "index", "reason", "noses"):
        assert torch.equal(getattr(part, name), getattr(sim, name)[pick]), name
    assert part.change_steps == sim.change_steps and part.dt == sim.dt


# ---------------------------------------------------------------------- run_library
def test_run_library_reads_the_file_or_rebuilds_it_from_the_store(tmp_path):
    over = [*TINY, f"out_dir={tmp_path}", f"runtime.store={tmp_path}/store"]
    with_file = run_job("run", over)
    without = run_job("run", [*over, "outputs=[episodes]"])
    assert (with_file / "library.npz").is_file() and not (without / "library.npz").exists()
    a, _ = run_library(with_file)
    b, sw = run_library(without)
    assert b.metadata["trajectories_computed"] == 0 and sw.n_links == 3
    for name in ("z", "u", "K", "V0", "trajectory"):
        assert torch.equal(getattr(a, name), getattr(b, name)), name
    with pytest.raises(FileNotFoundError, match="not a finished run"):
        run_library(tmp_path)
