"""The solver runs (``python -m experiments.solver_runs``): the measurements behind the
convergence and speed figures as pipeline runs. Each table's run writes its table with the
columns the figure scripts read and ``done.json``; the convergence table is the library's own
solve of the same problem (ground truth: :func:`rhddp.ddp.solve` called directly); a finished
run is reused; a bad or missing ``measure`` is named before any work; the optional section
leaves every other run's config hash as it was."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from analysis.jobs import compose_config, run_job
from experiments.config import ConfigError, config_hash, task_part, validate
from experiments.readers import read_runs

COLUMNS = {
    "ddp_convergence": {"n_links", "state_dim", "q_model", "problem", "iteration", "reward",
                        "accepted", "mu", "alpha", "status", "iterations", "wall_s"},
    "solver_speed": {"n_links", "state_dim", "q_model", "batch", "horizon", "iterations",
                     "wall_s", "s_per_iteration"},
    "receding_speed": {"n_links", "internal_dim", "q_model", "horizon", "steps",
                       "s_per_step_mean", "mean_sweeps", "cold_s"},
}
SMALL = {"solver_convergence": ["measure.problems=2", "measure.iterations=6",
                                "measure.horizon=10"],
         "solver_speed": ["measure.iterations=1", "measure.horizon=10"],
         "receding_speed": ["measure.steps=2", "measure.horizon=10"]}


def _overrides(experiment: str, out, *more: str) -> list[str]:
    return [f"experiment={experiment}", "swimmer.n_links=3", *SMALL[experiment], *more,
            f"out_dir={out}"]


@pytest.mark.parametrize("experiment, table", [
    ("solver_convergence", "ddp_convergence"), ("solver_speed", "solver_speed"),
    ("receding_speed", "receding_speed")])
def test_each_table_is_a_finished_pipeline_run(tmp_path, experiment, table):
    path = run_job("solver_runs", _overrides(experiment, tmp_path))
    done = json.loads((path / "done.json").read_text())
    assert done["status"] == "done" and done["table"] == table
    df = read_runs([path], table)
    assert COLUMNS[table] <= set(df.columns)
    assert (df.run_id == done["run_id"]).all() and (df.config_hash == done["config_hash"]).all()
    assert (df.n_links == 3).all()
    times = df[[c for c in df.columns if c.endswith("_s") or c.startswith("s_per")]]
    assert not times.empty and np.isfinite(times.to_numpy(float)).all()
    assert (times.to_numpy(float) > 0).all()
    # a second call reuses the run: the table is not rewritten
    stamp = (path / "tables" / f"{table}.parquet").stat().st_mtime_ns
    assert run_job("solver_runs", _overrides(experiment, tmp_path)) == path
    assert (path / "tables" / f"{table}.parquet").stat().st_mtime_ns == stamp


@pytest.mark.parametrize("q_model", ["derivatives", "collocation"])
def test_the_convergence_table_is_the_solvers_own_history(tmp_path, q_model):
    """Ground truth: ``rhddp.ddp.solve`` on the same problem with the solver group's settings,
    called here directly; the table's rewards, acceptances and statuses are its history."""
    from experiments.solver_runs import problem, settings
    from rhddp.ddp import solve

    path = run_job("solver_runs", _overrides("solver_convergence", tmp_path, f"solver={q_model}"))
    df = read_runs([path], "ddp_convergence")
    assert (df.q_model == q_model).all()
    spec = validate(task_part(compose_config("solver_runs", _overrides(
        "solver_convergence", tmp_path, f"solver={q_model}"))), job="solver_runs")
    torch.set_num_threads(1)
    task, x0, U0 = problem(3, 2, 10)
    res = solve(task, x0, U0, settings(spec, 6))
    for b in range(2):
        rows = df[df.problem == b].sort_values("iteration")
        n = len(rows)
        expect = np.concatenate([[res.initial_reward[b].item()],
                                 res.history.reward[:, b].numpy()])[:n]
        np.testing.assert_allclose(rows.reward.to_numpy(), expect, rtol=1e-12)
        assert (rows.accepted.to_numpy()[1:] == res.history.accepted[: n - 1, b].numpy()).all()
        assert (rows.status == res.status[b].name).all()
        assert (rows.iterations == int(res.iterations[b])).all()
        assert n == int(res.history.running[:, b].sum()) + 1


@pytest.mark.parametrize("entry, overrides, message", [
    ("solver_runs", [], "needs a measure section"),
    ("run", ["experiment=solver_speed"], "measure is set"),
    ("solver_runs", ["experiment=solver_speed", "measure.table=speeds"], r"measure\.table"),
    ("solver_runs", ["experiment=solver_speed", "measure.problems=0"], r"measure\.problems"),
    ("solver_runs", ["experiment=receding_speed", "measure.steps=0"], r"measure\.steps"),
])
def test_bad_measure_is_named(entry, overrides, message):
    cfg = task_part(compose_config(entry, overrides))
    with pytest.raises(ConfigError, match=message):
        validate(cfg, job=None if entry == "run" else entry)


def test_the_optional_section_leaves_other_runs_hashes_alone():
    """A run without ``measure`` hashes as if the key did not exist (so adding the section did
    not rename any earlier run's directory); a measured run's section is in its hash."""
    cfg = task_part(compose_config("run", ["experiment=tiny"]))
    assert OmegaConf.select(cfg, "measure") is None
    bare = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))
    del bare["measure"]
    assert config_hash(cfg) == config_hash(bare)
    a = task_part(compose_config("solver_runs", ["experiment=solver_speed"]))
    b = task_part(compose_config("solver_runs", ["experiment=solver_speed", "measure.method=2"]))
    assert config_hash(a) != config_hash(b)
