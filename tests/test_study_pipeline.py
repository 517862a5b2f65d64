"""The divergence study's keys of the pipeline (docs/pipeline.md, "The divergence study"):
``limits=``, ``library.base``, ``library.grow``, ``evaluate.blow_up_factor``,
``evaluate.substeps``, ``evaluate.target_weight``, ``evaluate.record=outcomes``, ``outputs``,
``runtime.store``; each checked against the thing it names, computed another way (the library
built directly, the episodes simulated directly)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import rerun.chunk as rrc
import torch
from hydra import compose, initialize_config_dir

from experiments import pipeline as pl
from experiments import run as main_job
from experiments.config import ConfigError, make_swimmer, validate
from rhddp.controller import LibraryController, Limits
from rhddp.simulate import simulate
from rhddp.swimmer.params import DivergenceBounds
from rhddp.swimmer.tasks import BASES, base_task

CONF = Path(__file__).resolve().parents[1] / "conf"
TINY = ["experiment=tiny"]


def cfg(*overrides: str):
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        return compose("config", overrides=[*TINY, *overrides])


def test_the_limits_group_sets_the_evaluation_limits():
    assert validate(cfg()).evaluate.limits.torque is None
    for option, torque, angvel in (("none", None, None), ("torque", 10.0, None),
                                   ("angular_velocity", None, 2.0)):
        lim = validate(cfg(f"limits={option}")).evaluate.limits
        assert (lim.torque, lim.angular_velocity) == (torque, angvel)


def test_the_base_names_its_target_direction():
    from experiments.config import BASE_NAMES

    assert tuple(BASES) == BASE_NAMES  # restated for torch-free validation
    sw = make_swimmer(validate(cfg()).swimmer)
    for name, angle in BASES.items():
        spec = validate(cfg(f"library.base={name}", "library.size=1", "runtime.store=null"))
        lib, res = pl.build(spec, sw)
        x0, tg = base_task(sw, 5.0, angle)
        assert torch.equal(res.X[0, 0], x0[0]) and torch.equal(res.targets[0], tg[0])
        assert lib.metadata["base"] == name


def test_each_library_seed_solves_its_own_base_trajectory():
    """The study's single-trajectory libraries differ between library seeds: the base's
    cold-start noise is the library seed's (``receding.seed: ${library.seed}``), not one seed
    for all, which would make the seeds' one-trajectory runs copies of each other."""
    def base(seed: int):
        with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
            spec = validate(compose("config", overrides=[
                "experiment=divergence_study", f"library.seed={seed}", "library.size=1",
                "swimmer.n_links=3", "receding.horizon=10", "receding.steps=3",
                "runtime.store=null"]))
        assert spec.receding.seed == seed
        return pl.build(spec, make_swimmer(spec.swimmer))[1]

    r0, r1 = base(0), base(1)
    assert torch.equal(r0.X[0, 0], r1.X[0, 0]) and torch.equal(r0.targets, r1.targets)
    assert not torch.allclose(r0.U, r1.U)


@pytest.mark.parametrize("override", [
    "library.base=left", "evaluate.blow_up_factor=1", "evaluate.substeps=0",
    "evaluate.target_weight=0", "evaluate.record=all", "outputs=[episodes,video]",
    "library.grow=[0]", "library.refine_metric=cosine",
])
def test_bad_values_are_named(override):
    key = override.split("=")[0]
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        validate(cfg(override))


def _episode_result(spec, sw, lib, bounds=None, substeps=None):
    """The episodes simulated directly (not through pipeline.evaluate)."""
    ev = spec.evaluate
    start_seed, jump_seed = (int(s.generate_state(1)[0])
                             for s in np.random.SeedSequence(ev.seed).spawn(2))
    plant = sw if substeps is None else make_swimmer(dataclasses.replace(spec.swimmer,
                                                                         substeps=substeps))
    x0, first = pl.episode_starts(spec, plant, start_seed)
    b = bounds or DivergenceBounds()
    return simulate(plant, LibraryController(lib, Limits(), metric=ev.metric), x0,
                    pl.target_schedule(spec, plant, first, jump_seed), ev.steps, bounds=b,
                    cx=spec.reward.cx, cu=spec.reward.cu)


def test_blow_ups_are_the_episodes_that_also_cross_bounds_1000_times_larger():
    # tight bounds so that some episodes cross them
    over = ["evaluate.bounds.max_torque=0.5", "evaluate.episodes=6", "runtime.store=null"]
    spec = validate(cfg(*over, "evaluate.blow_up_factor=1000"))
    sw = make_swimmer(spec.swimmer)
    lib, _ = pl.build(spec, sw)
    ev = pl.evaluate(spec, sw, lib)
    assert ev.sim.diverged.any()
    big = _episode_result(spec, sw, lib, DivergenceBounds(max_torque=500.0,
                                                          max_angular_velocity=30e3,
                                                          max_energy=1e6))
    assert ev.blow_up.tolist() == big.diverged.tolist()
    assert [r for r, b in zip(ev.blow_up_reason, ev.blow_up, strict=True) if b] == \
        [r for r, d in zip(big.reasons(), big.diverged.tolist(), strict=True) if d]
    off = pl.evaluate(validate(cfg(*over)), sw, lib)
    assert off.blow_up is None and torch.equal(off.sim.reason, ev.sim.reason)


@pytest.mark.parametrize("alike", [True, False])
def test_only_the_diverged_episodes_run_again_and_blow_ups_stay_the_same(monkeypatch, alike):
    """Blow-ups re-simulate the diverged episodes alone (padded to a multiple of
    ``_BLOW_UP_ROWS``), and the answer is the all-episodes ground truth; where the diverged
    episodes would not run alone as they ran in the batch (``alike=False``: the check made
    to fail), all of them run again and the answer is the same."""
    over = ["evaluate.bounds.max_torque=10", "evaluate.episodes=64", "runtime.store=null"]
    # bounds 5 % larger: some of the episodes that crossed the ordinary ones cross those too
    spec = validate(cfg(*over, "evaluate.blow_up_factor=1.05"))
    sw = make_swimmer(spec.swimmer)
    lib, _ = pl.build(spec, sw)
    batches = []
    simulate_rows = pl._simulate

    def spy(spec, swimmer, lib, drawn):
        batches.append(len(drawn[0]))
        return simulate_rows(spec, swimmer, lib, drawn)

    monkeypatch.setattr(pl, "_simulate", spy)
    if not alike:
        monkeypatch.setattr(pl, "_same_until_divergence", lambda *a: False)
    ev = pl.evaluate(spec, sw, lib)
    crossed = int(ev.sim.diverged.sum())
    assert 0 < crossed < pl._BLOW_UP_ROWS  # the case it is for
    assert batches == ([64, pl._BLOW_UP_ROWS] if alike else [64, pl._BLOW_UP_ROWS, 64])
    b = DivergenceBounds()
    big = _episode_result(spec, sw, lib, DivergenceBounds(
        max_torque=10.5, max_angular_velocity=1.05 * b.max_angular_velocity,
        max_energy=1.05 * b.max_energy))
    assert ev.blow_up.tolist() == big.diverged.tolist()
    assert 0 < int(big.diverged.sum()) < crossed
    assert ev.blow_up_reason == [r if d else "" for r, d in
                                 zip(big.reasons(), big.diverged.tolist(), strict=True)]


def test_a_schedule_of_some_rows_is_those_rows_schedule():
    """``rows(index)`` of each target schedule: the targets the plants ``index`` get in the
    whole batch (the jumps drawn for the batch, not anew)."""
    from rhddp.simulate import FixedTargets, JumpingTargets, MovingTargets

    sw = make_swimmer(validate(cfg()).swimmer)
    x = sw.straight_state(batch_shape=(7,)) + 0.1 * torch.randn(7, sw.state_dim,
                                                                 dtype=torch.float64)
    nose = sw.nose(x)
    idx = torch.tensor([5, 1, 6])
    first = nose + torch.arange(14, dtype=torch.float64).reshape(7, 2)
    for sched in (FixedTargets(first), FixedTargets(torch.tensor([1.0, 2.0])),
                  JumpingTargets(first, jump_steps=(2, 4), batch=7, seed=3),
                  MovingTargets(first, radius=2.0)):
        part = sched.rows(idx)
        for t in range(6):
            assert torch.equal(sched(t, x, nose)[idx], part(t, x[idx], nose[idx])), (sched, t)


def test_substeps_change_the_episodes_plant_not_the_library():
    spec = validate(cfg("evaluate.substeps=3", "runtime.store=null"))
    sw = make_swimmer(spec.swimmer)
    assert sw.substeps == 1
    plant = pl.episode_plant(spec, sw)
    assert plant.substeps == 3 and pl.episode_plant(validate(cfg()), sw) is sw
    lib, _ = pl.build(spec, sw)
    ev = pl.evaluate(spec, plant, lib)
    ref = _episode_result(spec, sw, lib, substeps=3)
    assert torch.equal(ev.sim.states, ref.states)


def test_the_target_weight_scales_the_offset_in_the_metric():
    spec = validate(cfg("evaluate.target_weight=0.25", "runtime.store=null"))
    sw = make_swimmer(spec.swimmer)
    lib, _ = pl.build(spec, sw)
    w = pl.weighted(lib, 0.25)
    assert torch.equal(w.scale[:2], 0.25 * lib.scale[:2]) and torch.equal(w.scale[2:],
                                                                         lib.scale[2:])
    assert pl.weighted(lib, 1.0) is lib


def test_a_study_run_writes_its_episodes_table_and_an_outcomes_recording(tmp_path):
    over = ["outputs=[episodes]", "evaluate.record=outcomes", "limits=torque",
            "evaluate.episodes=6", "evaluate.blow_up_factor=1000", f"runtime.store={tmp_path}/s",
            "library.base=behind", "evaluate.bounds.max_torque=0.5"]
    out = tmp_path / "run"
    summary = main_job.run(cfg(*over), output_dir=out)
    files = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()
                   and ".hydra" not in p.parts)
    assert files == [".lock", "config.yaml", "done.json", "recording.rrd",
                     "tables/episodes.parquet"]
    ep = pd.read_parquet(out / "tables/episodes.parquet")
    assert set(ep.library_base) == {"behind"} and set(ep.torque_limit) == {10.0}
    assert set(ep.metric) == {"folded"} and set(ep.substeps) == {1}
    assert ep.blow_up.dtype == bool and (ep.blow_up <= ep.diverged).all()
    # the recording: the first diverged, missed and reached episodes that exist
    reached = np.isfinite(ep.time_to_target) & ~ep.diverged
    want = [int(np.flatnonzero(m)[0]) for m in (ep.diverged, ~ep.diverged & ~reached, reached)
            if m.any()]
    rows = {c.entity_path for c in rrc.RrdReader(out / "recording.rrd").stream().to_chunks()}
    got = sorted({int(p.split("/")[2]) for p in rows if p.startswith("/world/")})
    assert got == sorted(want) and any(p.startswith("/events/") for p in rows)
    assert summary["trajectories_computed"] == 2
    again = main_job.run(cfg(*over, "evaluate.seed=5"), output_dir=tmp_path / "run2")
    assert again["trajectories_computed"] == 0  # the library came from the store
    assert json.loads((out / "done.json").read_text())["status"] == "done"
