"""Online receding-horizon DDP as pipeline runs (``online`` section,
``experiment=divergence_online``, ``+online=default``): a run's episodes are the ones a
library run draws (its slice of them, numbered in the whole set), controlled by
``MPCController`` simulated directly (the ground truth); no library is built; the preset's
episodes and receding settings are the divergence study's; bad values are named; runs
without the section hash as before it existed."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from experiments import config as C
from experiments import pipeline as pl
from experiments import run as main_job
from experiments.config import ConfigError, config_hash, receding_settings, run_swimmer, validate
from rhddp.mpc import MPCController
from rhddp.simulate import simulate

CONF = str(Path(C.__file__).resolve().parents[1] / "conf")
# a short problem: 3 links, N = 40 (shorter horizons stand still), 30 steps, 6 episodes
SMALL = ["experiment=tiny", "+online=default", "outputs=[episodes,steps]", "evaluate.episodes=6",
         "evaluate.steps=30", "targets.jump_steps=[12]", "receding.warm_iterations=3",
         "runtime.store=null", "runtime.record=false"]


def cfg(*overrides: str):
    with initialize_config_dir(version_base="1.3", config_dir=CONF):
        return compose("config", overrides=list(overrides))


def _direct(spec, rows):
    """The ground truth: every episode drawn as a library run draws them, the plants ``rows``
    taken out by plain indexing, ``MPCController`` on them through ``simulate``."""
    import numpy as np

    sw = run_swimmer(spec)
    start_seed, jump_seed = (int(s.generate_state(1)[0])
                             for s in np.random.SeedSequence(spec.evaluate.seed).spawn(2))
    x0, first = pl.episode_starts(spec, sw, start_seed)
    every = pl.target_schedule(spec, sw, first, jump_seed)
    out = simulate(sw, MPCController(sw, receding_settings(spec)), x0[rows],
                   every.rows(torch.as_tensor(rows)), spec.evaluate.steps)
    # the slice's targets are the whole batch's (rows() is checked on its own in
    # tests/test_study_pipeline.py; here against the whole batch's first and jumped targets)
    full = pl.target_schedule(spec, sw, first, jump_seed)
    assert torch.equal(full(0, x0, sw.nose(x0))[rows], out.targets[:, 0])
    return out


def test_an_online_run_is_mpc_on_its_slice_of_the_episodes(tmp_path):
    c = cfg(*SMALL, "online.first=2", "online.count=3", f"out_dir={tmp_path}")
    spec = validate(c)
    summary = main_job.run(c, tmp_path / "run")
    assert summary["status"] == "done" and summary["controller"] == "online"
    assert not (tmp_path / "run" / "library.npz").exists()
    ep = pd.read_parquet(tmp_path / "run" / "tables" / "episodes.parquet")
    steps = pd.read_parquet(tmp_path / "run" / "tables" / "steps.parquet")
    assert ep["episode"].tolist() == [2, 3, 4] and (ep["library_points"] == 0).all()
    assert sorted(steps["episode"].unique()) == [2, 3, 4] and (steps["nn_index"] == -1).all()
    ref = _direct(spec, [2, 3, 4])
    m = ref.metrics(spec.evaluate.reach_radius)
    assert ep["final_distance"].to_numpy() == pytest.approx(m["final_distance"].numpy(),
                                                            rel=1e-9, abs=1e-12)
    done = json.loads((tmp_path / "run" / "done.json").read_text())
    assert done["first_episode"] == 2 and done["episodes"] == 3


def test_the_online_preset_runs_the_studys_episodes():
    """experiment=divergence_online controls the divergence study's episodes with the study's
    receding settings: targets, evaluate (but the recording) and receding agree."""
    online = OmegaConf.to_container(cfg("experiment=divergence_online"), resolve=True)
    study = OmegaConf.to_container(cfg("experiment=divergence_study"), resolve=True)
    for key in ("targets", "evaluate", "swimmer", "solver", "reward"):
        assert online[key] == study[key], key
    keep = {k: v for k, v in study["receding"].items() if k != "seed"}
    assert {k: v for k, v in online["receding"].items() if k != "seed"} == keep
    assert online["online"] == {"first": 0, "count": 32} and study["online"] is None
    spec = validate(cfg("experiment=divergence_online"))
    assert pl.episode_ids(spec).tolist() == list(range(32))
    assert validate(cfg("experiment=divergence_study")).online is None


@pytest.mark.parametrize("override", ["online.first=-1", "online.first=6", "online.count=0",
                                      "online.count=5", "outputs=[library,episodes]"])
def test_bad_values_are_named(override):
    key = override.split("=")[0].replace("online.", "online\\.")
    with pytest.raises(ConfigError, match=key):
        validate(cfg(*SMALL, "online.first=2", override))


def test_runs_without_the_section_hash_as_before():
    c = cfg("experiment=divergence_study")
    bare = OmegaConf.create(OmegaConf.to_container(c, resolve=True))
    del bare["online"]
    assert config_hash(c) == config_hash(bare)
    on = cfg("experiment=divergence_online")
    off = on.copy()
    off.online = None
    assert config_hash(on) != config_hash(off)
