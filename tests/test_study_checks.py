"""The divergence study's library checks as pipeline runs (analysis.studies.divergence.checks,
refine_check, branch_check; docs/studies/divergence.md): their sweeps compose into the
libraries they name, apart from the study's runs; ``library.refine_pick=random`` changes the
refined starts and nothing else, and leaves every earlier run's hash; the checks' tables
equal the runs' episodes tables read directly."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from analysis.jobs import run_job
from analysis.studies.divergence import branch_check, checks, refine_check
from experiments import config as C
from experiments import pipeline as pl
from experiments.callbacks import sweep_jobs
from experiments.config import ConfigError, config_hash, run_swimmer, validate
from experiments.readers import finished_runs, read_runs

CONF = str(Path(C.__file__).resolve().parents[1] / "conf")
# the tiny profile's study: 3 links, 8 episodes of 40 steps, libraries of 12 receding steps
TINY = ["experiment=divergence_study", "swimmer.n_links=3", "receding.steps=12",
        "evaluate.episodes=8", "evaluate.steps=40", "targets.jump_steps=[15,30]",
        "library.refine_episodes=8", "library.seed=0", "library.size=3", "library.grow=[3]",
        "runtime.record=false"]


def cfg(*overrides: str):
    with initialize_config_dir(version_base="1.3", config_dir=CONF):
        return compose("config", overrides=list(overrides))


@pytest.mark.parametrize("name,expect", [
    ("divergence_check_rest", {"refine_fraction": 0.0, "grow": [], "branch_fraction": 0.0,
                               "refine_pick": "worst"}),
    ("divergence_check_branch", {"refine_fraction": 0.0, "grow": [], "branch_fraction": 0.5,
                                 "refine_pick": "worst"}),
    ("divergence_check_random", {"refine_fraction": 0.5, "grow": [6, 11, 21, 41],
                                 "branch_fraction": 0.0, "refine_pick": "random"}),
])
def test_each_checks_sweep_builds_its_libraries_apart_from_the_studys(name, expect):
    with initialize_config_dir(version_base="1.3", config_dir=CONF):
        master = compose("config", overrides=["experiment=divergence_study", f"sweep={name}"],
                         return_hydra_config=True)
        jobs = sweep_jobs(master)
    assert len(jobs) == {"divergence_check_random": 6}.get(name, 36)
    for job in jobs[:3]:
        spec = validate(cfg(*job))
        assert spec.name == name != "divergence_study"
        assert spec.library.size == 21
        assert {k: getattr(spec.library, k) for k in expect} == expect
    assert name in checks.CHECKS


def test_the_pipeline_names_the_librarys_picks():
    from rhddp.refine import PICKS

    assert C.REFINE_PICKS == PICKS


def test_refine_pick_random_moves_the_refined_starts_only():
    specs = {p: validate(cfg(*TINY, f"library.refine_pick={p}", "runtime.store=null"))
             for p in ("worst", "random")}
    built = {p: pl.build(s, run_swimmer(s))[1] for p, s in specs.items()}
    # base + 1 rest start (shared), then 1 refined trajectory started elsewhere
    assert built["worst"].X.shape[0] == built["random"].X.shape[0] == 3
    assert torch.equal(built["worst"].X[:2], built["random"].X[:2])
    assert not torch.equal(built["worst"].X[2, 0], built["random"].X[2, 0])


@pytest.mark.parametrize("section,key,other", [("library", "refine_pick", "random"),
                                               ("evaluate", "fold_from", "0.5"),
                                               ("evaluate", "fold", "clip")])
def test_keys_added_later_hash_as_before_them_at_their_old_value(section, key, other):
    c = cfg("experiment=divergence_study")
    bare = OmegaConf.create(OmegaConf.to_container(c, resolve=True))
    del bare[section][key]
    assert config_hash(c) == config_hash(bare)
    assert config_hash(cfg("experiment=divergence_study", f"{section}.{key}={other}")) != \
        config_hash(c)


@pytest.mark.parametrize("override", ["evaluate.fold_from=1.5", "evaluate.fold=sine",
                                      "library.refine_pick=best"])
def test_bad_values_are_named(override):
    with pytest.raises(ConfigError, match=override.split("=")[0].replace(".", r"\.")):
        validate(cfg("experiment=divergence_study", override))


def _run(out: Path, name: str, *overrides: str) -> Path:
    return run_job("run", [*TINY, f"name={name}", f"out_dir={out}", f"runtime.store={out}/store",
                           *overrides])


def _direct(run: Path) -> tuple[float, float]:
    ep = read_runs([run], "episodes")
    return float(np.isfinite(ep.time_to_target).mean()), float(ep.diverged.mean())


def test_the_checks_tables_are_their_runs_episodes(tmp_path):
    rest = ["library.refine_fraction=0", "library.grow=[]"]
    runs = {
        "rest": _run(tmp_path, "divergence_check_rest", *rest),
        "refined": _run(tmp_path, "divergence_study"),
        "random": _run(tmp_path, "divergence_check_random", "library.refine_pick=random"),
        "branch": _run(tmp_path, "divergence_check_branch", *rest,
                       "library.branch_fraction=0.5"),
        "rest_av": _run(tmp_path, "divergence_check_rest", *rest, "limits=angular_velocity"),
    }
    got = refine_check.table(tmp_path, 3, size=3)
    (row,) = got["rows"]
    assert (row["seed"], row["base"], got["summary"]["3"]["configurations"]) == (0, "ahead", 1)
    for kind in refine_check.KINDS:
        assert (row[kind]["reached"], row[kind]["diverged"]) == _direct(runs[kind]), kind
    br = branch_check.table(tmp_path, 3)
    for key, run in (("rest, none", "rest"), ("branch, none", "branch"),
                     ("rest, angular velocity 2 rad/s", "rest_av"), ("refined, none", "refined")):
        reached, diverged = _direct(runs[run])
        assert br["pooled"][key]["reached"] == round(8 * reached), key
        assert br["pooled"][key]["diverged"] == round(8 * diverged), key
        assert br["per_seed"]["0"][key]["episodes"] == 8
    assert len(finished_runs([checks.sweep_dir("divergence_check_rest", tmp_path)])) == 2
