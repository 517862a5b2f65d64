"""Tests of the Gymnasium environments (rhddp.envs, issue 8)."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import rhddp.envs
from rhddp.envs import ENV_ID, SwimmerEnv, SwimmerVectorEnv
from rhddp.swimmer.divergence import Divergence
from rhddp.swimmer.params import DivergenceBounds
from rhddp.swimmer.reward import swimmer_reward

INFO_KEYS = ("distance", "speed", "is_success", "divergence", "divergence_code")


pytestmark = pytest.mark.usefixtures("one_thread")  # tests/conftest.py


@pytest.mark.parametrize("n_links", [3, 5, 10])
def test_check_env(n_links):
    env = gym.make(ENV_ID, n_links=n_links, render_mode="rgb_array", render_size=(64, 48))
    with warnings.catch_warnings():
        # the checker recommends [-1, 1] actions and finite observation bounds; the torques
        # keep their physical units and internal coordinates are unbounded by nature
        warnings.filterwarnings("ignore", message=".*(normalized|infinity).*")
        check_env(env.unwrapped)
    assert env.observation_space.shape == (2 * n_links + 3,)
    assert env.action_space.shape == (n_links - 1,)
    assert env.observation_space.dtype == np.float32


@pytest.mark.parametrize("angles", ["raw", "sincos"])
def test_check_env_angle_options(angles):
    """The observation options (wrapped, the default, is checked above); tests/test_periodic.py
    checks their values."""
    env = gym.make(ENV_ID, n_links=4, angles=angles)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*(normalized|infinity).*")
        check_env(env.unwrapped)
    assert env.observation_space.shape == ((11,) if angles == "raw" else (14,))


def test_registered_entry_points():
    spec = gym.spec(ENV_ID)
    assert spec.entry_point == "rhddp.envs.swimmer_env:SwimmerEnv"
    assert spec.vector_entry_point == "rhddp.envs.vector_env:SwimmerVectorEnv"
    envs = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", n_links=4)
    assert isinstance(envs.unwrapped, SwimmerVectorEnv)
    assert envs.observation_space.shape == (3, 11) and envs.action_space.shape == (3, 3)
    obs, _ = envs.reset(seed=0)
    obs2, reward, term, trunc, info = envs.step(envs.action_space.sample())
    assert obs2.shape == (3, 11) and reward.shape == (3,) and set(INFO_KEYS) <= set(info)
    envs.close()


def _episodes(env, seed, steps):
    rng = np.random.default_rng(7)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        obs, r, term, trunc, _ = env.step(rng.uniform(-3, 3, env.action_space.shape))
        out += [obs, np.array([r, term, trunc], dtype=np.float64)]
        if term or trunc:
            obs, _ = env.reset()
            out.append(obs)
    return np.concatenate([np.ravel(o) for o in out])


def test_seeding_gives_identical_episodes():
    kw = dict(n_links=5, time_limit=0.5)  # 10 steps: three episodes in 30 steps
    a = _episodes(gym.make(ENV_ID, **kw), 123, 30)
    b = _episodes(gym.make(ENV_ID, **kw), 123, 30)
    c = _episodes(gym.make(ENV_ID, **kw), 124, 30)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a[:13], c[:13])


def test_starts_follow_the_rule():
    env = SwimmerEnv(3, target_distance=(2.0, 3.0), shape_noise=0.2)
    behind = 0
    for seed in range(200):
        obs, info = env.reset(seed=seed)
        assert 2.0 <= info["distance"] <= 3.0
        assert np.all(np.abs(obs[2:4]) <= 0.2 + 1e-6) and np.all(obs[4:] == 0)
        np.testing.assert_allclose(env.unwrapped.swimmer.nose(torch.from_numpy(env.state)),
                                   [0, 0], atol=1e-12)
        behind += obs[0] > 0  # target along +t̂_1: behind the nose, which points along −t̂_1
    assert 60 < behind < 140  # uniform direction: about half behind


def _run_pair(vec, single, actions, reset_disabled=False):
    """Step both vector envs with the same actions; compare everything each step."""
    o1, i1 = vec.reset(seed=11)
    o2, i2 = single.reset(seed=11)
    np.testing.assert_allclose(o1, o2, rtol=1e-6, atol=1e-6)
    seen = {"term": 0, "trunc": 0}
    for a in actions:
        r1 = vec.step(a)
        r2 = single.step(a)
        for k in range(4):
            np.testing.assert_allclose(r1[k], r2[k], rtol=1e-6, atol=1e-6)
        info1, info2 = r1[4], r2[4]
        for key in INFO_KEYS:
            mask = info2[f"_{key}"]
            np.testing.assert_array_equal(info1[f"_{key}"], mask)
            v1, v2 = info1[key][mask], info2[key][mask]
            if key == "divergence":
                assert list(v1) == list(v2)
            else:
                np.testing.assert_allclose(v1.astype(float), v2.astype(float), atol=1e-6)
        if "final_obs" in info2:
            m = info2["_final_obs"]
            np.testing.assert_array_equal(info1["_final_obs"], m)
            np.testing.assert_allclose(np.stack(info1["final_obs"][m]),
                                       np.stack(info2["final_obs"][m]), atol=1e-6)
            for key in ("divergence_code", "distance"):
                np.testing.assert_allclose(info1["final_info"][key][m],
                                           info2["final_info"][key][m], atol=1e-6)
        seen["term"] += int(r2[2].sum())
        seen["trunc"] += int(r2[3].sum())
        ended = r2[2] | r2[3]
        if reset_disabled and ended.any():
            o1, _ = vec.reset(options={"reset_mask": ended.copy()})
            o2, _ = single.reset(options={"reset_mask": ended.copy()})
            np.testing.assert_allclose(o1[ended], o2[ended], rtol=1e-6, atol=1e-6)
    return seen


@pytest.mark.parametrize("mode", list(AutoresetMode))
def test_vector_env_equals_single_envs(mode):
    N = 5
    # a short time limit and a tight angular-velocity bound: episodes both truncate and
    # terminate (diverge) within the run
    kw = dict(n_links=3, time_limit=0.6, max_torque=6.0,
              bounds=DivergenceBounds(max_angular_velocity=4.0))
    vec = SwimmerVectorEnv(N, autoreset_mode=mode, **kw)
    single = SyncVectorEnv([lambda: SwimmerEnv(**kw) for _ in range(N)], autoreset_mode=mode)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-6, 6, (40, N, 2)).astype(np.float32)
    actions[:, 1] *= 0.1  # one gentle swimmer, which only truncates
    # one bang-bang swimmer, which spins its joints past the bound
    actions[:, 0] = np.array([6.0, -6.0]) * (-1.0) ** (np.arange(40)[:, None] // 3)
    seen = _run_pair(vec, single, actions, reset_disabled=mode == AutoresetMode.DISABLED)
    assert seen["term"] > 0 and seen["trunc"] > 0
    assert vec.metadata["autoreset_mode"] == mode


def test_vector_env_disabled_mode_refuses_stepping_ended_envs():
    vec = SwimmerVectorEnv(2, n_links=3, time_limit=0.1, autoreset_mode="Disabled")
    vec.reset(seed=0)
    zero = np.zeros((2, 2), np.float32)
    vec.step(zero)
    *_, trunc, _ = vec.step(zero)
    assert trunc.all()
    with pytest.raises(RuntimeError, match="reset_mask"):
        vec.step(zero)


def _rigid(sw, x, target, angle, shift):
    """Rotate swimmer state and target by ``angle`` about the origin, then translate."""
    c, s = math.cos(angle), math.sin(angle)
    R = torch.tensor([[c, -s], [s, c]], dtype=torch.float64)
    x = x.clone()
    x[sw.POS] = R @ x[sw.POS] + shift
    x[sw.ANG] += angle
    x[sw.VEL] = R @ x[sw.VEL]
    return x, R @ target + shift


@pytest.mark.parametrize("n_links", [3, 6])
def test_observation_invariance_under_rigid_motion(n_links):
    kw = dict(n_links=n_links, dtype=np.float64)
    a, b = SwimmerEnv(**kw), SwimmerEnv(**kw)
    a.reset(seed=5)
    for _ in range(7):  # a moving, bent swimmer
        a.step(np.full(n_links - 1, 2.0))
    x, target = torch.from_numpy(a.state), torch.from_numpy(a.target)
    x2, target2 = _rigid(a.swimmer, x, target, 2.1, torch.tensor([3.0, -7.5], dtype=torch.float64))
    o1, _ = a.reset(options={"state": x.numpy(), "target": target.numpy()})
    o2, _ = b.reset(options={"state": x2.numpy(), "target": target2.numpy()})
    np.testing.assert_allclose(o1, o2, atol=1e-12)
    rng = np.random.default_rng(3)
    for _ in range(20):
        u = rng.uniform(-5, 5, n_links - 1)
        s1, s2 = a.step(u), b.step(u)
        np.testing.assert_allclose(s1[0], s2[0], atol=1e-9)
        assert s1[1] == pytest.approx(s2[1], abs=1e-9)


def test_reward_is_eq8_before_the_step():
    env = SwimmerEnv(4, dtype=np.float64, cx=1.5, cu=0.1)
    env.reset(seed=2)
    sw = env.swimmer
    for u in np.random.default_rng(1).uniform(-4, 4, (10, 3)):
        x, target = torch.from_numpy(env.state), torch.from_numpy(env.target)
        expected = float(swimmer_reward(sw, x, torch.from_numpy(u), target, 1.5, 0.1))
        _, r, *_ = env.step(u)
        assert r == pytest.approx(expected, rel=1e-12)


def test_actions_are_clipped():
    a, b = SwimmerEnv(3, max_torque=2.0), SwimmerEnv(3, max_torque=2.0)
    a.reset(seed=0)
    b.reset(seed=0)
    ra = a.step(np.array([50.0, -3.0]))
    rb = b.step(np.array([2.0, -2.0]))
    np.testing.assert_array_equal(ra[0], rb[0])
    assert ra[1] == rb[1]


def test_divergence_terminates_with_reason():
    # a constant full torque spins the joints (which have no limits) past the bound
    env = SwimmerEnv(3, max_torque=60.0, time_limit=5.0)
    env.reset(seed=0)
    for _ in range(100):
        obs, r, term, trunc, info = env.step(np.array([60.0, 60.0]))
        if term:
            break
    assert term and not trunc
    assert info["divergence"] == Divergence.ANGULAR_VELOCITY.message
    assert info["divergence_code"] == Divergence.ANGULAR_VELOCITY
    assert np.isfinite(obs).all() and obs in env.observation_space
    # the steps left are charged at the frozen state's position term
    left = env.task.max_steps - env.elapsed_steps
    assert left > 0
    p2 = info["distance"] ** 2
    assert r < -2.0 * p2 / math.sqrt(p2 + 1.0) * left


@pytest.mark.parametrize(
    ("kwargs", "action", "why"),
    [
        ({}, [math.nan, 0.0], Divergence.NON_FINITE),
        ({"max_torque": 150.0}, [120.0, 0.0], Divergence.TORQUE),
        ({"bounds": {"max_energy": 1e-3}}, [5.0, 5.0], Divergence.ENERGY),
    ],
)
def test_other_divergence_reasons(kwargs, action, why):
    env = SwimmerEnv(3, **kwargs)
    env.reset(seed=0)
    before = env.state
    obs, r, term, trunc, info = env.step(np.array(action))
    assert term and info["divergence"] == why.message and np.isfinite(r)
    if why in (Divergence.NON_FINITE, Divergence.TORQUE):
        np.testing.assert_array_equal(env.state, before)  # not simulated


def test_rgb_array_render():
    env = gym.make(ENV_ID, n_links=5, render_mode="rgb_array", render_size=(160, 120))
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    # the body (dark blue), the nose (red) and the target ring (green) are drawn
    px = frame.reshape(-1, 3).astype(int)
    assert ((px[:, 2] > 90) & (px[:, 0] < 80)).sum() > 20
    assert ((px[:, 0] > 180) & (px[:, 1] < 110)).sum() > 3
    assert ((px[:, 1] > 130) & (px[:, 0] < 90) & (px[:, 2] < 120)).sum() > 3
    env.step(env.action_space.sample())
    assert env.render().shape == (120, 160, 3)
    vec = SwimmerVectorEnv(2, n_links=3, render_mode="rgb_array", render_size=(40, 30))
    vec.reset(seed=0)
    frames = vec.render()
    assert len(frames) == 2 and all(f.shape == (30, 40, 3) for f in frames)


def test_human_render_headless():
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    env = SwimmerEnv(3, render_mode="human", render_size=(64, 64))
    env.metadata["render_fps"] = 1000  # no pauses worth waiting for
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Agg cannot show a window
        env.reset(seed=0)
        env.step(np.zeros(2))
        assert env.render() is None
    env.close()


def test_registration_is_idempotent():
    import importlib

    importlib.reload(rhddp.envs)
    assert ENV_ID in gym.registry
