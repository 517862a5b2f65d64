"""The analytic reward derivatives of the swimmer task (used by the derivative Q-model)
against reverse-over-reverse autograd of the reward itself."""

from __future__ import annotations

import pytest
import torch

from rhddp.ddp.qmodel import value_grad_hessian
from rhddp.swimmer import Swimmer
from rhddp.swimmer.reward import target_reward, target_reward_derivatives
from rhddp.swimmer.task import SwimmerTask


def test_target_reward_derivatives_match_autograd_in_both_regimes():
    p = torch.tensor([[0.0, 0.0], [0.1, -0.2], [3.0, 4.0], [-40.0, 25.0]], dtype=torch.float64)
    value, grad, hess = target_reward_derivatives(p, cx=2.5)
    ref = value_grad_hessian(lambda q: target_reward(q, 2.5), p)
    for a, b in zip((value, grad, hess), ref, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-13, atol=1e-14)


@pytest.mark.parametrize("coordinates", ["absolute", "internal"])
@pytest.mark.parametrize("d", [3, 6])
def test_task_reward_derivatives_match_autograd(coordinates, d):
    g = torch.Generator().manual_seed(d)
    sw = Swimmer(d, link_length=0.5 + torch.rand(d, generator=g, dtype=torch.float64))
    targets = 3.0 * torch.randn(4, 2, generator=g, dtype=torch.float64)
    task = SwimmerTask(sw, targets if coordinates == "absolute" else None, cx=1.5, cu=0.07,
                       coordinates=coordinates, final_weight=1.7)
    x = torch.randn(4, 5, task.state_dim, generator=g, dtype=torch.float64)
    x[..., 2 : 2 + d] *= 3.0  # angles all round
    u = torch.randn(4, 5, task.action_dim, generator=g, dtype=torch.float64)
    got = task.reward_derivatives(x, u)
    ref = value_grad_hessian(task.reward, x, u)
    for a, b in zip(got, ref, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-12, atol=1e-12)
    got = task.final_reward_derivatives(x)
    ref = value_grad_hessian(task.final_reward, x)
    for a, b in zip(got, ref, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-12, atol=1e-12)
