"""Stable-Baselines3 on ``rhddp/Swimmer-v0`` (issue 16): SB3's env checker accepts the env as
benchmarks/bench_rl.py trains it, PPO and SAC (SB3 defaults but PPO's rollout length) run a
few hundred steps through the standard API, and the benchmark's evaluation policy gives
torques of the env's shape inside its box, the same after a save/load round trip. Needs the
``rl`` extra (skipped without it)."""

from __future__ import annotations

import importlib.util
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.env_checker import check_env  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("bench_rl", REPO / "benchmarks" / "bench_rl.py")
bench_rl = importlib.util.module_from_spec(spec)
sys.modules["bench_rl"] = bench_rl
spec.loader.exec_module(bench_rl)

STEPS = {"ppo": 256, "sac": 200}
SMALL = {"ppo": {"n_steps": 128, "batch_size": 64}, "sac": {}}  # PPO's default rollout: 2048


@pytest.mark.parametrize("n_links", [3, 5])
def test_sb3_check_env_passes_without_warnings(n_links):
    env = bench_rl.make_env(n_links)
    assert env.action_space.shape == (n_links - 1,)
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # SB3's advice (e.g. an unnormalized box) is a warning
        check_env(env)
    env.close()


@pytest.fixture(scope="module", params=["ppo", "sac"])
def trained(request, tmp_path_factory):
    algo = request.param
    model = bench_rl.build(algo, 3, seed=0, **SMALL[algo])
    model.learn(STEPS[algo])
    return algo, model, tmp_path_factory.mktemp(algo)


def test_learn_runs_the_steps_asked(trained):
    algo, model, _ = trained
    assert model.num_timesteps == STEPS[algo]
    assert (model.get_vec_normalize_env() is not None) == bench_rl.NORMALIZE[algo]


def test_policy_torques_have_the_action_shape_and_lie_in_the_box(trained):
    _, model, _ = trained
    limit = bench_rl.max_torque(3)
    rng = np.random.default_rng(0)
    obs = rng.normal(0.0, 5.0, (16, 9))  # float64, as bench_envs.evaluate passes them
    u = bench_rl.policy(model, limit)(obs)
    assert u.shape == (16, 2) and u.dtype == np.float64
    assert np.all(np.abs(u) <= limit) and np.all(np.isfinite(u))
    # the torques are what the training env's RescaleAction passes on for the same action
    norm = model.get_vec_normalize_env()
    o = obs.astype(np.float32)
    a, _ = model.predict(norm.normalize_obs(o) if norm else o, deterministic=True)
    env = bench_rl.make_env(3)
    np.testing.assert_allclose(u, np.stack([env.action(x) for x in a]), rtol=1e-6, atol=1e-6)
    env.close()
    score = bench_rl.evaluate(model, 3, 2, "smoke")
    assert score.returns.shape == (2,) and np.all(np.isfinite(score.returns))
    assert np.all(score.returns < 0)  # every step reward is negative (docs/envs.md)


def test_save_load_round_trip_gives_identical_actions(trained):
    algo, model, tmp = trained
    model.save(tmp / "model.zip")
    loaded = bench_rl.ALGOS[algo].load(tmp / "model.zip", device="cpu")
    obs = np.random.default_rng(1).normal(0.0, 1.0, (8, 9)).astype(np.float32)
    a, _ = model.predict(obs, deterministic=True)
    b, _ = loaded.predict(obs, deterministic=True)
    np.testing.assert_array_equal(a, b)


def test_reference_rows_read_back_what_bench_envs_writes(tmp_path):
    rows = [{"policy": p, "n_links": d, "episodes": 64, "return_mean": -225.9 - d,
             "return_std": 159.4, "success_rate": 0.98, "divergence_rate": 0.0, "seconds": 1.0,
             "note": "21 trajectories"} for d in (3, 5, 10)
            for p in ("zero", "RH-DDP library", "online RH-DDP")]
    md = tmp_path / "scores.md"
    md.write_text(bench_rl.table(rows, "## scores"))
    js = tmp_path / "scores.json"
    js.write_text(bench_rl.json.dumps({"scores": rows}))
    for path in (md, js):
        got = bench_rl.reference_rows(path, [3, 5])
        assert [(r["n_links"], r["policy"]) for r in got] == [
            (3, "RH-DDP library"), (3, "online RH-DDP"), (5, "RH-DDP library"),
            (5, "online RH-DDP")]
        assert got[2]["return_mean"] == pytest.approx(-230.9)
        assert got[2]["success_rate"] == pytest.approx(0.98)
        assert got[2]["note"] == "21 trajectories"
