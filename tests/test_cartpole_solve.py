"""The cart-pole swing-up through rhddp.ddp.solve (issue 28 item 8): a user's own small system,
a plain Problem without compiled hooks, swung up from hanging by either Q-model; the solver's
compiled loops over its step (rhddp.ddp.step_kernels) against its eager torch loops."""

from __future__ import annotations

import pytest
import torch

from rhddp.cartpole import CartPoleSwingUp, angle_error, hanging
from rhddp.ddp import DDPSettings, DDPStatus, solve
from rhddp.ddp.step_kernels import disabled, step_kernels

B, N = 4, 60


def _start() -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    return hanging(B), 0.1 * torch.randn(B, N, 1, generator=g, dtype=torch.float64)


@pytest.mark.parametrize("q_model", ["collocation", "derivatives"])
def test_swings_up_from_hanging(q_model):
    problem = CartPoleSwingUp()
    x0, U0 = _start()
    assert step_kernels(problem, x0, U0) is not None  # the compiled generic path is taken
    res = solve(problem, x0, U0, DDPSettings(q_model=q_model, max_iterations=200))
    err = angle_error(res.X[:, -1, 1])
    print(f"{q_model}: iterations {res.iterations.tolist()}, final angle error {err.tolist()}")
    assert bool((err < 0.04).all()), err
    assert all(s in (DDPStatus.CONVERGED, DDPStatus.MAX_ITERATIONS,
                     DDPStatus.REGULARIZATION_LIMIT) for s in res.status)
    assert bool((res.total_reward > res.initial_reward).all())
    # the reward never decreases (rule 5)
    J = res.history.reward
    assert bool((J[1:] >= J[:-1] - 1e-12 * J[:-1].abs()).all())


@pytest.mark.parametrize(("q_model", "iterations", "tol"),
                         [("collocation", 3, 1e-8), ("derivatives", 10, 1e-8)])
def test_compiled_loops_agree_with_the_eager_solver(q_model, iterations, tol):
    """The same iterations to rounding (the collocation fit divides rounding by s^2 = 1e-6,
    and a swing-up amplifies it, so a few iterations)."""
    problem = CartPoleSwingUp()
    x0, U0 = _start()
    st = DDPSettings(q_model=q_model, max_iterations=iterations)
    fast = solve(problem, x0, U0, st)
    with disabled():
        assert step_kernels(problem, x0, U0) is None
        ref = solve(problem, x0, U0, st)
    assert torch.equal(fast.iterations, ref.iterations)
    assert torch.equal(fast.history.accepted, ref.history.accepted)
    scale = 1.0 + ref.X.abs().max()
    assert float((fast.X - ref.X).abs().max()) < tol * scale
    torch.testing.assert_close(fast.total_reward, ref.total_reward, rtol=tol, atol=0)


def test_per_problem_targets_keep_torch_rewards():
    """A per-problem cart target: the step is compiled, the rewards stay the problem's."""
    target = torch.tensor([0.0, 0.5, -0.5, 1.0], dtype=torch.float64)
    problem = CartPoleSwingUp(target=target)
    x0, U0 = _start()
    kernels = step_kernels(problem, x0, U0)
    assert kernels is not None and not kernels.rewards
    st = DDPSettings(q_model="derivatives", max_iterations=5)
    fast = solve(problem, x0, U0, st)
    with disabled():
        ref = solve(problem, x0, U0, st)
    torch.testing.assert_close(fast.X, ref.X, rtol=1e-9, atol=1e-9)
