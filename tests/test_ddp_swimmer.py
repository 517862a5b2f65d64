"""DDP on the swimmer (issue 3): N = 40, dt = 0.05, target 5 m from the nose, from zero
controls. Also the swimmer task's coordinates and Jacobians, and the collocation model's
agreement with the derivative model as the cloud shrinks."""

from __future__ import annotations

import math

import pytest
import torch

from rhddp.ddp import DDPSettings, DDPStatus, solve
from rhddp.ddp.backward import backward_sweep
from rhddp.ddp.forward import rollout
from rhddp.ddp.qmodel import (
    CollocationCloud,
    CollocationModel,
    DerivativeModel,
    _jacobian,
    final_value,
)
from rhddp.swimmer import Swimmer
from rhddp.swimmer.task import SwimmerTask

DT = torch.float64
N = 40


def make_task(d: int, coordinates: str = "absolute", angle: float = 2.0):
    """A straight swimmer at rest and a target 5 m from its nose, off its axis (on the axis
    zero torques would be a stationary point by mirror symmetry)."""
    sw = Swimmer(d)
    x0 = sw.straight_state(batch_shape=(1,))
    target = sw.nose(x0)[0] + 5.0 * torch.tensor([math.cos(angle), math.sin(angle)], dtype=DT)
    task = SwimmerTask(sw, target, coordinates=coordinates)
    return task, task.initial_state(x0)


_SOLVED: dict = {}


def solved(d: int, q_model: str, coordinates: str = "absolute"):
    key = (d, q_model, coordinates)
    if key not in _SOLVED:
        task, z0 = make_task(d, coordinates)
        U0 = torch.zeros(1, N, d - 1, dtype=DT)
        _SOLVED[key] = solve(task, z0, U0, DDPSettings(q_model=q_model, max_iterations=150))
    return _SOLVED[key]


D_CASES = [3, 5, pytest.param(10, marks=pytest.mark.slow)]


@pytest.mark.parametrize("q_model", ["derivatives", "collocation"])
@pytest.mark.parametrize("d", D_CASES)
def test_converges_monotonically_from_zero_controls(d: int, q_model: str) -> None:
    res = solved(d, q_model)
    h = res.history
    assert res.status == [DDPStatus.CONVERGED]
    assert 1 <= int(res.iterations[0]) <= 100  # paper: 10-100 iterations
    rewards = torch.cat([res.initial_reward, h.reward[:, 0]])
    assert (rewards[1:] >= rewards[:-1]).all()
    assert float(res.total_reward[0]) > float(res.initial_reward[0]) + 10.0
    # the value model predicts the reward-to-go of the converged trajectory
    assert float(res.V0[0, 0]) == pytest.approx(float(res.total_reward[0]), rel=1e-9)


@pytest.mark.parametrize("d", D_CASES)
def test_both_q_models_reach_the_same_reward(d: int) -> None:
    a, b = solved(d, "derivatives"), solved(d, "collocation")
    assert float(a.total_reward[0]) == pytest.approx(float(b.total_reward[0]), rel=1e-7)
    torch.testing.assert_close(a.U, b.U, atol=1e-3, rtol=0)


def test_internal_coordinates_reach_the_absolute_optimum() -> None:
    """Same task, state in internal coordinates: collocation on the transformed cloud."""
    a = solved(3, "collocation")
    b = solved(3, "collocation", "internal")
    assert b.status == [DDPStatus.CONVERGED]
    assert float(b.total_reward[0]) == pytest.approx(float(a.total_reward[0]), rel=1e-7)
    torch.testing.assert_close(a.U, b.U, atol=1e-3, rtol=0)


@pytest.mark.parametrize("coordinates", ["absolute", "internal"])
def test_collocation_q_terms_agree_with_derivatives_as_the_cloud_shrinks(coordinates) -> None:
    d = 3
    task, z0 = make_task(d, coordinates)
    g = torch.Generator().manual_seed(0)
    U = 0.5 * torch.randn(1, N, d - 1, generator=g, dtype=DT)
    X, _, _ = rollout(task, z0, U)
    n, m = task.state_dim, task.action_dim
    # full second-order derivatives: what a vanishing cloud of the full F must reproduce
    exact = DerivativeModel(task, X, U, second_order=True)
    Vt = backward_sweep(exact, final_value(task, X[:, -1]), torch.ones(1, dtype=DT), n).Vt
    slices = {"Q_x": (0, slice(1, n + 1)), "Q_u": (0, slice(n + 1, None)),
              "Q_xx": (slice(1, n + 1), slice(1, n + 1)), "Q_uu": (slice(n + 1, None),) * 2,
              "Q_ux": (slice(n + 1, None), slice(1, n + 1))}  # fmt: skip
    for pattern, order in (("minimal", 1), ("symmetric", 2)):
        errors = []
        for s in (1e-1, 1e-2):
            cloud = CollocationCloud(n, m, scale=s, pattern=pattern, dtype=DT)
            fit = CollocationModel(task, X, U, cloud)
            err = {name: 0.0 for name in slices}
            for k in (0, 20, N - 1):
                A, B = exact.q_tilde(k, Vt[:, k + 1]), fit.q_tilde(k, Vt[:, k + 1])
                for name, (i, j) in slices.items():
                    scale = A[0, 1:, 1:].abs().max()
                    err[name] = max(err[name], float((A[0, i, j] - B[0, i, j]).abs().max() / scale))
            errors.append(err)
        for name in slices:
            # each term converges at the order of its stencil (a decade of s -> 10^order)
            assert errors[1][name] < 10.0 ** (-order) * errors[0][name] * 1.5 + 1e-9, name
            assert errors[1][name] < 10.0 ** (-2 * order), name


@pytest.mark.parametrize("coordinates", ["absolute", "internal"])
def test_task_jacobians_match_autodiff(coordinates: str) -> None:
    task, z0 = make_task(4, coordinates)
    g = torch.Generator().manual_seed(1)
    U = 0.3 * torch.randn(1, 6, task.action_dim, generator=g, dtype=DT)
    X, _, _ = rollout(task, z0, U)
    F, F_x, F_u = task.step_jacobians(X[:, :-1], U)
    _, J = _jacobian(task.step, X[:, :-1], U)
    n = task.state_dim
    torch.testing.assert_close(F, X[:, 1:], atol=1e-12, rtol=0)
    torch.testing.assert_close(F_x, J[..., :n], atol=1e-10, rtol=0)
    torch.testing.assert_close(F_u, J[..., n:], atol=1e-10, rtol=0)
    # a non-finite row gives NaN instead of an exception (the solver reports it)
    Xbad = X[:, :-1].clone()
    Xbad[0, 2, 0] = math.nan
    F, F_x, _ = task.step_jacobians(Xbad, U)
    assert torch.isnan(F_x[0, 2]).all() and torch.isfinite(F_x[0, 3]).all()


def test_internal_step_is_the_absolute_step_seen_from_the_body() -> None:
    task_abs, x0 = make_task(3)
    task_int = SwimmerTask(task_abs.swimmer, coordinates="internal")
    g = torch.Generator().manual_seed(2)
    x = x0 + 0.2 * torch.randn(3, x0.shape[-1], generator=g, dtype=DT)
    u = torch.randn(3, 2, generator=g, dtype=DT)
    target = task_abs.target
    z = task_int.initial_state(x, target)
    torch.testing.assert_close(
        task_int.step(z, u), task_int.initial_state(task_abs.step(x, u), target)
    )
    torch.testing.assert_close(task_int.reward(z, u), task_abs.reward(x, u))
    torch.testing.assert_close(task_int.final_reward(z), task_abs.final_reward(x))


def test_batch_of_targets_equals_one_at_a_time() -> None:
    d = 3
    sw = Swimmer(d)
    x0 = sw.straight_state(batch_shape=(2,))
    nose = sw.nose(x0)
    targets = nose + torch.tensor([[-3.0, 4.0], [2.0, -2.0]], dtype=DT)
    U0 = torch.zeros(2, 20, d - 1, dtype=DT)
    st = DDPSettings(q_model="derivatives", max_iterations=100)
    both = solve(SwimmerTask(sw, targets), x0, U0, st)
    for b in range(2):
        one = solve(SwimmerTask(sw, targets[b]), x0[b : b + 1], U0[b : b + 1], st)
        assert one.status[0] is both.status[b] is DDPStatus.CONVERGED
        torch.testing.assert_close(one.U[0], both.U[b], atol=1e-9, rtol=0)
        torch.testing.assert_close(one.K[0], both.K[b], atol=1e-7, rtol=1e-7)
