"""The environments' compiled step (rhddp/envs/fast.py) against the torch step it replaced.

The oracle below is the torch implementation of ``EnvTask.transition`` and its observation as
they were before the compiled path (slow, written with the package's own torch functions:
``to_internal``, ``check_divergence``, ``target_reward``, ``wrapped_difference``). The single
environment must reproduce it bit for bit (observations in float64, rewards, flags, infos and
the next state), for every ``angles`` option, at 3 and 10 links, over episodes that end by
divergence as well as by the time limit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from rhddp.envs import SwimmerEnv, SwimmerVectorEnv
from rhddp.envs.core import ANGLES, REASONS
from rhddp.library import wrapped_difference
from rhddp.swimmer.coordinates import to_internal
from rhddp.swimmer.divergence import Divergence, check_divergence
from rhddp.swimmer.params import DivergenceBounds
from rhddp.swimmer.reward import action_cost, target_reward

pytestmark = pytest.mark.usefixtures("one_thread")  # tests/conftest.py


# ---------------------------------------------------------------------- the torch oracle
def ref_observation(task, z: torch.Tensor) -> torch.Tensor:
    angles = task.config.angles
    if angles == "raw":
        return z
    sl = task.Z_REL_ANG
    rel = z[:, sl]
    if angles == "wrapped":
        mid = wrapped_difference(rel, torch.zeros_like(rel), 2 * math.pi)
    else:
        mid = torch.cat((torch.cos(rel), torch.sin(rel)), -1)
    return torch.cat((z[:, :sl.start], mid, z[:, sl.stop:]), -1)


def ref_transition(task, x, target, t, actions) -> dict:
    """The torch step (module docstring of rhddp.envs.core, steps 1-6)."""
    sw, cfg, bounds = task.swimmer, task.config, task.config.bounds
    x, target = torch.from_numpy(x), torch.from_numpy(target)
    z = to_internal(sw, x, target, check=False)
    u = np.asarray(actions, dtype=np.float64).reshape(-1, sw.action_dim)
    lim = float(cfg.max_torque)
    finite = np.isfinite(u)
    u = np.where(finite, np.minimum(np.maximum(u, -lim), lim), u)
    u_checked = torch.from_numpy(u)
    finite_u = finite.all(-1)
    if not finite_u.all():
        u = np.where(finite_u[:, None], u, lim)
    ut = torch.from_numpy(u)
    reward = (target_reward(z[:, task.Z_TARGET], cfg.cx) - action_cost(ut, cfg.cu)).numpy()
    x_next = sw.step(x, ut, check=False)
    reason = check_divergence(sw, u_checked, x_next, bounds).numpy()
    frozen = (reason == int(Divergence.NON_FINITE)) | (reason == int(Divergence.TORQUE))
    if frozen.any():
        x_next = torch.where(torch.from_numpy(frozen)[:, None], x, x_next)
    z_next = to_internal(sw, x_next, target, check=False)
    t_next = t + 1
    terminated = reason != 0
    if terminated.any():
        left = np.maximum(task.max_steps - t_next, 0).astype(np.float64)
        frozen = target_reward(z_next[:, task.Z_TARGET], cfg.cx).numpy() * left
        reward = np.where(terminated, reward + frozen, reward)
    dist = torch.linalg.vector_norm(z_next[:, task.Z_TARGET], dim=-1).numpy()
    speed = torch.linalg.vector_norm(z_next[:, task.Z_VEL], dim=-1).numpy()
    return {"x": x_next.numpy(), "z": z_next.numpy(),
            "obs": ref_observation(task, z_next).numpy(), "reward": reward,
            "terminated": terminated, "truncated": t_next >= task.max_steps,
            "distance": dist, "speed": speed, "divergence_code": reason,
            "is_success": (dist <= cfg.success_radius) & (speed <= cfg.success_speed)}


# ---------------------------------------------------------------------- helpers
# Tight bounds and large torques: episodes end by every kind of divergence, and by time.
KW = dict(time_limit=1.5, max_torque=12.0, dtype=np.float64,
          bounds=DivergenceBounds(max_torque=11.0, max_angular_velocity=6.0, max_energy=6.0))


def random_action(rng, m: int, scale: float) -> np.ndarray:
    """Uniform torques within ``scale`` of the limit; now and then a non-finite torque or one
    beyond the torque bound (not in gentle episodes)."""
    a = rng.uniform(-12, 12, m) * scale
    if scale > 0.1 and rng.random() < 0.04:
        a[rng.integers(m)] = rng.choice([np.nan, np.inf, -11.5, 11.5])
    return a


# ---------------------------------------------------------------------- tests
@pytest.mark.parametrize("angles", ANGLES)
@pytest.mark.parametrize("n_links", [3, 10])
def test_single_env_equals_the_torch_step_bit_for_bit(n_links, angles):
    env = SwimmerEnv(n_links, angles=angles, **KW)
    task = env.task
    rng = np.random.default_rng(n_links)
    obs, info = env.reset(seed=3)
    np.testing.assert_array_equal(
        obs, ref_observation(task, to_internal(env.swimmer, torch.from_numpy(env.state[None]),
                                               torch.from_numpy(env.target[None])))[0])
    seen = {code: 0 for code in range(len(Divergence))}
    truncations = 0
    scale = 0.02  # a gentle first episode, which only truncates; later ones are random
    for _ in range(400):
        x, target, t = env.state[None], env.target[None], np.array([env.elapsed_steps])
        a = random_action(rng, n_links - 1, scale)
        ref = ref_transition(task, x, target, t, a[None])
        obs, reward, term, trunc, info = env.step(a)
        np.testing.assert_array_equal(obs, ref["obs"][0])
        np.testing.assert_array_equal(env.state, ref["x"][0])
        np.testing.assert_array_equal(env.unwrapped._z[0], ref["z"][0])
        assert reward == ref["reward"][0]
        assert (term, trunc) == (ref["terminated"][0], ref["truncated"][0])
        for key in ("distance", "speed", "is_success", "divergence_code"):
            assert info[key] == ref[key][0], key
        assert info["divergence"] == REASONS[ref["divergence_code"][0]]
        seen[info["divergence_code"]] += 1
        truncations += trunc
        if term or trunc:
            env.reset(seed=int(rng.integers(1 << 30)))
            scale = rng.choice([0.02, 0.5, 0.9])
    assert truncations > 0
    # episodes ended by at least two kinds of divergence (which ones depends on the draw)
    assert sum(seen[c] > 0 for c in range(1, len(Divergence))) >= 2, seen


@pytest.mark.parametrize("angles", ANGLES)
@pytest.mark.parametrize("n_links", [3, 10])
def test_vector_env_rows_equal_the_one_swimmer_torch_step(n_links, angles):
    """Each row of a batched step is what the single env (the torch step at B = 1) gives:
    bit for bit. The batched torch step itself differs from its B = 1 rows by rounding
    (vectorized reductions), so against it the check is a tight tolerance."""
    N = 24
    vec = SwimmerVectorEnv(N, n_links, angles=angles, **KW)
    task = vec.task
    rng = np.random.default_rng(0)
    vec.reset(seed=5)
    for _ in range(30):
        x, target, t = vec._x.copy(), vec._target.copy(), vec._t.copy()
        a = np.stack([random_action(rng, n_links - 1, 0.9) for _ in range(N)])
        live = ~vec._ended
        obs, reward, term, trunc, info = vec.step(a)
        batched = ref_transition(task, x[live], target[live], t[live], a[live])
        np.testing.assert_allclose(obs[live], batched["obs"], rtol=1e-12, atol=1e-12)
        for i in np.flatnonzero(live):
            ref = ref_transition(task, x[i:i + 1], target[i:i + 1], t[i:i + 1], a[i:i + 1])
            np.testing.assert_array_equal(obs[i], ref["obs"][0])
            assert reward[i] == ref["reward"][0]
            assert term[i] == ref["terminated"][0] and trunc[i] == ref["truncated"][0]
            for key in ("distance", "speed", "is_success", "divergence_code"):
                assert info[key][i] == ref[key][0], key


def test_wrong_action_size_is_refused():
    env = SwimmerEnv(4)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must have shape \(3,\), got \(4,\)"):
        env.step(np.zeros(4))


def test_a_swimmer_without_the_kernel_steps_with_torch():
    """``backend="torch"`` swimmers still work (EnvTask falls back to Swimmer.step)."""
    from rhddp.envs.core import EnvTask, TaskConfig
    from rhddp.swimmer import Swimmer

    fast = EnvTask(Swimmer(3), TaskConfig())
    slow = EnvTask(Swimmer(3, backend="torch"), TaskConfig())
    x, target = fast.sample_start(np.random.default_rng(0))
    x, target = x[None], target[None]
    z, _, _ = fast.describe(x, target)
    a, b = (task.transition(x, z, target, np.zeros(1, np.int64), np.ones((1, 2)))
            for task in (fast, slow))
    np.testing.assert_allclose(a.obs, b.obs, rtol=1e-12, atol=1e-12)


def ref_check_divergence(sw, u, x_next, bounds) -> np.ndarray:
    """The numpy check as it was before the compiled rules (the oracle of the next test)."""
    u_ = u.numpy()
    checks = [(~np.isfinite(u_).all(-1), Divergence.NON_FINITE),
              (np.abs(u_).max(-1) > bounds.max_torque, Divergence.TORQUE)]
    if x_next is not None:
        x_ = x_next.numpy()
        checks += [(~np.isfinite(x_).all(-1), Divergence.NON_FINITE),
                   (np.abs(x_[..., sw.ANGVEL]).max(-1) > bounds.max_angular_velocity,
                    Divergence.ANGULAR_VELOCITY),
                   (sw.kinetic_energy(x_next).numpy() > bounds.max_energy, Divergence.ENERGY)]
    reason = np.zeros(np.broadcast_shapes(*(f.shape for f, _ in checks)), dtype=np.int64)
    for failed, why in reversed(checks):
        reason = np.where(failed, int(why), reason)
    return reason


@pytest.mark.parametrize("u_batch, x_batch", [((40,), (40,)), ((5, 8), (5, 8)), ((), ()),
                                              ((1, 8), (5, 1)), ((8,), None)])
def test_compiled_divergence_rules_equal_the_numpy_check(u_batch, x_batch):
    """check_divergence (the compiled torque_codes / state_codes the environments call too)
    gives the old numpy check's codes, broadcast shapes and the torque-only call included,
    with every code present among the rows."""
    from rhddp.swimmer import Swimmer

    sw = Swimmer(4)
    rng = np.random.default_rng(1)
    bounds = DivergenceBounds(max_torque=5.0, max_angular_velocity=4.0, max_energy=3.0)
    u = rng.uniform(-6, 6, (*u_batch, 3))
    u[rng.random(u_batch) < 0.1, 1] = np.nan
    u = torch.from_numpy(u)
    x = None
    if x_batch is not None:
        xs = sw.straight_state(batch_shape=x_batch).numpy().copy()
        xs[..., sw.ANGVEL] = rng.uniform(-4.5, 4.5, (*x_batch, 4))
        xs[..., sw.VEL] = rng.uniform(-2, 2, (*x_batch, 2))
        xs[rng.random(x_batch) < 0.1, 0] = np.inf
        x = torch.from_numpy(xs)
    got = check_divergence(sw, u, x, bounds).numpy()
    np.testing.assert_array_equal(got, ref_check_divergence(sw, u, x, bounds))
    if u_batch == (40,):
        assert set(got.tolist()) == set(range(len(Divergence)))


def test_the_wrap_equals_torchs_remainder_bit_for_bit():
    """The compiled wrap of the observation's relative angles (fast._wrap_columns: libm's
    fmod replaced by one fused multiply-add, libm kept for huge and non-finite angles) against
    wrapped_difference, on angles near every multiple of π up to ±2000π (where the quotient's
    rounding is tight), random ones, huge ones and non-finite ones; -0.0 and +0.0 told apart."""
    from rhddp.envs import fast

    rng = np.random.default_rng(0)
    k = np.arange(-2000, 2001) * math.pi
    v = np.concatenate([k, np.nextafter(k, np.inf), np.nextafter(k, -np.inf),
                        rng.normal(0, 4, 20000), rng.uniform(-1e6, 1e6, 20000),
                        [0.0, -0.0, 1e15, -1e15, 3e17, -1e300, np.inf, -np.inf, np.nan]])
    obs = np.stack([v, v[::-1]], -1)
    ref = wrapped_difference(torch.from_numpy(obs), torch.zeros_like(torch.from_numpy(obs)),
                             2 * math.pi).numpy()
    fast._wrap_columns(obs, 0, 2, np.empty(obs.size))
    np.testing.assert_array_equal(obs, ref)
    finite = np.isfinite(ref)
    np.testing.assert_array_equal(np.signbit(obs[finite]), np.signbit(ref[finite]))


@pytest.mark.parametrize("n_links", [3, 10])
def test_torchs_products_where_the_compiled_order_is_not_used(n_links, monkeypatch):
    """Where fast.one_row_dot_matches / one_row_sum_matches say no (another BLAS or CPU), the
    workspace keeps torch's nose product and torque sum: the single env then still equals the
    torch step bit for bit, and the vector env's rows are within rounding of it."""
    from rhddp.envs import fast

    monkeypatch.setattr(fast, "one_row_dot_matches", lambda a: False)
    monkeypatch.setattr(fast, "one_row_sum_matches", lambda m: False)
    env = SwimmerEnv(n_links, **KW)
    vec = SwimmerVectorEnv(8, n_links, **KW)
    ws = vec.task.workspace(8)
    assert not ws._own_dot and not ws.own_sum
    rng = np.random.default_rng(2)
    env.reset(seed=4)
    vec.reset(seed=4)
    for _ in range(20):
        a = random_action(rng, n_links - 1, 0.5)
        ref = ref_transition(env.task, env.state[None], env.target[None],
                             np.array([env.elapsed_steps]), a[None])
        obs, reward, term, trunc, _ = env.step(a)
        np.testing.assert_array_equal(obs, ref["obs"][0])
        assert reward == ref["reward"][0]
        live = ~vec._ended
        x, target, t = vec._x[live], vec._target[live], vec._t[live]
        av = np.stack([random_action(rng, n_links - 1, 0.5) for _ in range(8)])
        obs_v, *_ = vec.step(av)
        batched = ref_transition(vec.task, x, target, t, av[live])
        np.testing.assert_allclose(obs_v[live], batched["obs"], rtol=1e-12, atol=1e-12)
        if term or trunc:
            env.reset(seed=int(rng.integers(1 << 30)))
