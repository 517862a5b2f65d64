"""Tests written for mutants of rhddp/swimmer/reward.py that the other tests let live
(docs/testing.md, "Mutation testing")."""

from __future__ import annotations

import pytest
import torch

from rhddp.ddp.qmodel import value_grad_hessian
from rhddp.swimmer.reward import target_reward, target_reward_derivatives

FORMS = ["paper", "rlpy"]


@pytest.mark.parametrize("form", FORMS)
def test_derivatives_keep_the_dtype_and_device_of_p(form):
    """The derivatives are in p's dtype and on p's device whatever torch's defaults are: a
    float32 offset on the CPU, while the default dtype is float64 and the default device is
    ``meta``, gives float32 CPU tensors equal to those computed under the usual defaults."""
    p = torch.tensor([[0.3, -0.4], [2.0, 1.5]], dtype=torch.float32)
    expected = target_reward_derivatives(p, cx=1.3, form=form)
    default = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    try:
        with torch.device("meta"):
            got = target_reward_derivatives(p, cx=1.3, form=form)
    finally:
        torch.set_default_dtype(default)
    for a, b in zip(got, expected, strict=True):
        assert a.dtype == torch.float32 and a.device == p.device
        torch.testing.assert_close(a, b, rtol=0, atol=0)


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("batch", [(), (2, 3)])
def test_derivatives_of_any_batch_shape_match_autograd(form, batch):
    """An unbatched offset ``(2,)`` and a ``(2, 3, 2)`` batch: the derivatives reduce over the
    last axis only, and match autograd of the reward row by row."""
    g = torch.Generator().manual_seed(7)
    p = 2.0 * torch.randn(*batch, 2, generator=g, dtype=torch.float64)
    value, grad, hess = target_reward_derivatives(p, cx=0.8, form=form)
    assert value.shape == batch and grad.shape == (*batch, 2) and hess.shape == (*batch, 2, 2)
    flat = p.reshape(-1, 2)
    ref = value_grad_hessian(lambda q: target_reward(q, 0.8, form=form), flat)
    for a, b in zip((value, grad, hess), ref, strict=True):
        torch.testing.assert_close(a.reshape(b.shape), b, rtol=1e-12, atol=1e-13)
