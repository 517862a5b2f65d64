"""The cart-pole's physics and swing-up problem (rhddp.cartpole; STYLE §11).

Ground truths: the equations of motion against the Euler-Lagrange equations of the
Lagrangian in the model's docstring (autograd, residual reported); energy conservation
without force and friction, the RK4 energy drift's order as a log-log slope; the upright and
hanging equilibria; the reward's maximum at the upright at rest on target.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from rhddp.cartpole import (
    CartPoleParams,
    CartPoleSwingUp,
    angle_error,
    cartpole_dynamics,
    cartpole_energy,
    hanging,
)
from rhddp.ddp.problem import Problem, Restrictable
from rhddp.integrators import rk4_step

PARAMS = [CartPoleParams(), CartPoleParams(m_c=2.0, m_p=0.7, l=1.3, g=9.0, b_c=0.4, b_p=0.1)]


def _random_states(rng: np.random.Generator, batch: int) -> torch.Tensor:
    x = rng.normal(size=(batch, 4))
    x[:, 1] = rng.uniform(-math.pi, math.pi, batch)
    return torch.tensor(x)


def _lagrangian(P: CartPoleParams, q: torch.Tensor, qd: torch.Tensor) -> torch.Tensor:
    """L = T - V written from the tip's position (p - l sin theta, l cos theta), independently
    of the model's closed form."""
    p, th = q[..., 0], q[..., 1]
    tip_vx = qd[..., 0] - P.l * torch.cos(th) * qd[..., 1]
    tip_vy = -P.l * torch.sin(th) * qd[..., 1]
    T = 0.5 * P.m_c * qd[..., 0]**2 + 0.5 * P.m_p * (tip_vx**2 + tip_vy**2)
    V = P.m_p * P.g * P.l * torch.cos(th)
    del p
    return T - V


@pytest.mark.parametrize("P", PARAMS)
def test_dynamics_satisfy_euler_lagrange(P):
    """d/dt dL/dqd - dL/dq = [F - b_c pdot, -b_p thetadot] with the model's accelerations."""
    rng = np.random.default_rng(1)
    x = _random_states(rng, 16)
    u = torch.tensor(rng.normal(size=(16, 1)))
    qdd = cartpole_dynamics(P, x, u)[..., 2:]
    q, qd = x[..., :2], x[..., 2:]
    L = lambda q, qd: _lagrangian(P, q, qd)  # noqa: E731
    # d/dt dL/dqd = (d2L/dqd2) qdd + (d2L/dqd dq) qd, per row by torch.func
    H_dd = torch.func.vmap(torch.func.hessian(L, argnums=1))(q, qd)
    H_dq = torch.func.vmap(torch.func.jacfwd(torch.func.grad(L, argnums=1), argnums=0))(q, qd)
    dL_dq = torch.func.vmap(torch.func.grad(L, argnums=0))(q, qd)
    lhs = (H_dd @ qdd[..., None])[..., 0] + (H_dq @ qd[..., None])[..., 0] - dL_dq
    rhs = torch.stack([u[:, 0] - P.b_c * qd[:, 0], -P.b_p * qd[:, 1]], -1)
    residual = float((lhs - rhs).abs().max())
    print(f"Euler-Lagrange residual {residual:.2e}")
    assert residual < 1e-12


def test_energy_function_matches_the_lagrangian():
    P = PARAMS[1]
    x = _random_states(np.random.default_rng(2), 16)
    T_plus_V = _lagrangian(P, x[:, :2], x[:, 2:]) + 2 * P.m_p * P.g * P.l * torch.cos(x[:, 1])
    torch.testing.assert_close(cartpole_energy(P, x), T_plus_V, rtol=1e-13, atol=1e-13)


def test_rk4_energy_drift_is_small_and_fourth_order():
    """Unforced, frictionless: the energy after 1 s of RK4 drifts by O(dt^4) or less (the
    energy error of these coarse steps falls faster, ~dt^4.7), the state error by O(dt^4)."""
    P = CartPoleParams()
    x0 = _random_states(np.random.default_rng(3), 8)
    u = torch.zeros(8, 1)
    f = lambda x, u: cartpole_dynamics(P, x, u)  # noqa: E731
    E0 = cartpole_energy(P, x0)
    steps = np.array([100, 200, 400])
    dts = 1.0 / steps

    def integrate(h: float, n: int) -> torch.Tensor:
        x = x0
        for _ in range(n):
            x = rk4_step(f, x, u, h)
        return x

    ref = integrate(1.0 / 3200, 3200)  # 8x the finest step
    drift, error = [], []
    for h, n in zip(dts, steps, strict=True):
        x = integrate(float(h), int(n))
        drift.append(float((cartpole_energy(P, x) - E0).abs().max()))
        error.append(float((x - ref).abs().max()))
    s_E = float(np.polyfit(np.log(dts), np.log(drift), 1)[0])
    s_x = float(np.polyfit(np.log(dts), np.log(error), 1)[0])
    print(f"energy drift {drift}, slope {s_E:.2f}; state error slope {s_x:.2f}")
    assert drift[0] < 1e-4 * float(E0.abs().max() + 1.0)
    assert 3.7 < s_E < 5.5
    assert 3.7 < s_x < 4.3, error


def test_friction_dissipates_energy():
    P = CartPoleParams(b_c=0.5, b_p=0.2)
    x = _random_states(np.random.default_rng(4), 8)
    pb = CartPoleSwingUp(P, dt=0.01)
    E0 = cartpole_energy(P, x)
    for _ in range(100):
        x = pb.step(x, torch.zeros(8, 1, dtype=x.dtype))
    assert bool((cartpole_energy(P, x) < E0).all())


@pytest.mark.parametrize("P", PARAMS)
def test_upright_and_hanging_are_equilibria(P):
    rest = torch.tensor([[0.3, 0.0, 0.0, 0.0], [-1.0, math.pi, 0.0, 0.0]], dtype=torch.float64)
    xdot = cartpole_dynamics(P, rest, torch.zeros(2, 1, dtype=torch.float64))
    assert float(xdot.abs().max()) < 1e-14
    # upright unstable, hanging stable: the linearized pole's acceleration pushes away / back
    tilt = rest + torch.tensor([0.0, 1e-4, 0.0, 0.0])
    thetaddot = cartpole_dynamics(P, tilt, torch.zeros(2, 1, dtype=torch.float64))[:, 3]
    assert float(thetaddot[0]) > 0 and float(thetaddot[1]) < 0


def test_step_is_rk4_of_the_dynamics_and_batched_over_leading_dims():
    pb = CartPoleSwingUp(dt=0.05)
    rng = np.random.default_rng(5)
    x = _random_states(rng, 12).view(3, 4, 4)
    u = torch.tensor(rng.normal(size=(3, 4, 1)))
    ref = rk4_step(pb.dynamics, x, u, 0.05)
    torch.testing.assert_close(pb.step(x, u), ref, rtol=0, atol=0)
    flat = pb.step(x.reshape(12, 4), u.reshape(12, 1)).view(3, 4, 4)
    torch.testing.assert_close(pb.step(x, u), flat, rtol=1e-15, atol=1e-15)


def test_reward_is_largest_upright_at_rest_on_target():
    target = torch.tensor([0.0, 1.5], dtype=torch.float64)
    pb = CartPoleSwingUp(target=target)
    best = torch.tensor([[0.0, 0.0, 0.0, 0.0], [1.5, 2 * math.pi, 0.0, 0.0]],
                        dtype=torch.float64)
    zero_u = torch.zeros(2, 1, dtype=torch.float64)
    assert torch.equal(pb.reward(best, zero_u), torch.zeros(2, dtype=torch.float64))
    assert torch.equal(pb.final_reward(best), torch.zeros(2, dtype=torch.float64))
    rng = np.random.default_rng(6)
    x = best[:, None] + 0.3 * torch.tensor(rng.normal(size=(2, 50, 4)))
    u = torch.tensor(rng.normal(size=(2, 50, 1)))
    assert bool((pb.reward(x, u) < 0).all()) and bool((pb.final_reward(x) < 0).all())
    # per-problem targets align with the first batch dimension
    swapped = CartPoleSwingUp(target=target.flip(0))
    assert bool((swapped.reward(best, zero_u) < 0).all())


def test_take_restricts_the_targets():
    pb = CartPoleSwingUp(target=torch.tensor([0.0, 1.0, 2.0], dtype=torch.float64))
    assert isinstance(pb, Problem) and isinstance(pb, Restrictable)
    sub = pb.take(torch.tensor([2, 0]))
    x = torch.tensor([[2.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]], dtype=torch.float64)
    assert torch.equal(sub.final_reward(x), torch.zeros(2, dtype=torch.float64))
    assert CartPoleSwingUp().take(torch.tensor([0])) is not None


def test_hanging_and_angle_error():
    x0 = hanging(3)
    assert x0.shape == (3, 4) and torch.equal(angle_error(x0[:, 1]),
                                              torch.full((3,), math.pi, dtype=torch.float64))
    th = torch.tensor([0.01, 2 * math.pi - 0.02, -0.03, 4 * math.pi + 0.04], dtype=torch.float64)
    torch.testing.assert_close(angle_error(th), torch.tensor([0.01, 0.02, 0.03, 0.04],
                                                             dtype=torch.float64))


def test_invalid_arguments():
    with pytest.raises(ValueError):
        CartPoleParams(m_p=0.0)
    with pytest.raises(ValueError):
        CartPoleParams(b_c=-1.0)
    with pytest.raises(ValueError):
        CartPoleSwingUp(dt=0.0)
    with pytest.raises(ValueError):
        CartPoleSwingUp(target=torch.zeros(2, 1))
